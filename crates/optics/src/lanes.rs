//! `N` f64 lanes with element-wise IEEE-754 arithmetic, the vector type of the packet
//! kernel (`packet.rs`).
//!
//! Written as plain loops over `[f64; N]` rather than with a SIMD crate's types so that the
//! compiler vectorises them for whatever target features the calling function is compiled
//! with: SSE2 in the portable kernel, 256-bit AVX2 in the copy `ConeChain::forward`
//! dispatches to at run time (a crate such as `wide` picks its instructions once, from the
//! crate's compile-time target). Every operation is the correctly rounded IEEE one of its
//! scalar counterpart, lane by lane, so a lane gets the bits the one-ray code gets.
//!
//! Masks are lanes whose bits are all ones (true) or all zeros (false), as the comparison
//! instructions produce them; `&`, `|`, `!` work on the bits.
// Index loops over a constant `N`: the shape the loop and SLP vectorisers handle best.
#![allow(clippy::needless_range_loop)]

use std::ops::{Add, BitAnd, BitAndAssign, BitOr, BitOrAssign, Div, Mul, Neg, Not, Sub};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lanes<const N: usize>(pub [f64; N]);

/// How a kernel picks lanes by a mask: generic so that one kernel source serves every
/// copy. LLVM turns [`Lanes::select`]'s loop into a `vblendvpd` only some of the time; where
/// it does not (selects between constants, long chains) it branches lane by lane, so the
/// AVX2 copy says `vblendvpd` itself ([`Avx2`]; docs/performance.md, "Changes measured").
pub trait Blend: Copy {
    /// `if_true` where `mask` is true (sign bit set), `if_false` elsewhere.
    fn select<const N: usize>(
        self,
        mask: Lanes<N>,
        if_true: Lanes<N>,
        if_false: Lanes<N>,
    ) -> Lanes<N>;
}

/// [`Lanes::select`] as written, for any target.
#[derive(Clone, Copy, Debug, Default)]
pub struct Portable;

impl Blend for Portable {
    #[inline(always)]
    fn select<const N: usize>(
        self,
        mask: Lanes<N>,
        if_true: Lanes<N>,
        if_false: Lanes<N>,
    ) -> Lanes<N> {
        mask.select(if_true, if_false)
    }
}

/// Proof that this CPU has AVX2 and FMA: only [`Avx2::detect`] makes one.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy, Debug)]
pub struct Avx2(());

#[cfg(target_arch = "x86_64")]
impl Avx2 {
    pub fn detect() -> Option<Self> {
        (std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma"))
            .then_some(Avx2(()))
    }
}

#[cfg(target_arch = "x86_64")]
impl Blend for Avx2 {
    /// `vblendvpd` for 4 lanes (which decides by the sign bit, as [`Lanes::select`] does:
    /// the same lanes are picked), the portable select otherwise.
    #[inline(always)]
    fn select<const N: usize>(
        self,
        mask: Lanes<N>,
        if_true: Lanes<N>,
        if_false: Lanes<N>,
    ) -> Lanes<N> {
        if N != 4 {
            return mask.select(if_true, if_false);
        }
        use std::arch::x86_64::{_mm256_blendv_pd, _mm256_loadu_pd, _mm256_storeu_pd};
        let mut r = [0.0; N];
        // The second `unsafe` of the workspace (after `ConeChain::forward`'s call).
        #[allow(unsafe_code)]
        // SAFETY: `self` exists, so the CPU has AVX (`Avx2::detect`); each pointer is to
        // an `[f64; N]` with `N == 4`, the 4 f64 that `_mm256_loadu_pd` reads and
        // `_mm256_storeu_pd` writes (no alignment required).
        unsafe {
            let m = _mm256_loadu_pd(mask.0.as_ptr());
            let t = _mm256_loadu_pd(if_true.0.as_ptr());
            let f = _mm256_loadu_pd(if_false.0.as_ptr());
            _mm256_storeu_pd(r.as_mut_ptr(), _mm256_blendv_pd(f, t, m));
        }
        Lanes(r)
    }
}

const TRUE: f64 = f64::from_bits(u64::MAX);

impl<const N: usize> Lanes<N> {
    pub const ZERO: Self = Self([0.0; N]);

    #[inline(always)]
    pub fn new(v: [f64; N]) -> Self {
        Self(v)
    }

    #[inline(always)]
    pub fn splat(x: f64) -> Self {
        Self([x; N])
    }

    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        let mut r = self.0;
        for x in &mut r {
            *x = f(*x);
        }
        Self(r)
    }

    #[inline(always)]
    fn zip(self, o: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        let mut r = self.0;
        for i in 0..N {
            r[i] = f(r[i], o.0[i]);
        }
        Self(r)
    }

    #[inline(always)]
    fn bits(self, o: Self, f: impl Fn(u64, u64) -> u64) -> Self {
        self.zip(o, |a, b| f64::from_bits(f(a.to_bits(), b.to_bits())))
    }

    #[inline(always)]
    fn mask(self, o: Self, f: impl Fn(f64, f64) -> bool) -> Self {
        self.zip(o, |a, b| if f(a, b) { TRUE } else { 0.0 })
    }

    #[inline(always)]
    pub fn abs(self) -> Self {
        self.map(f64::abs)
    }

    /// Correctly rounded square root (IEEE-754 `squareRoot`), lane by lane.
    #[inline(always)]
    pub fn sqrt(self) -> Self {
        self.map(f64::sqrt)
    }

    /// Mask: finite lanes.
    #[inline(always)]
    pub fn is_finite(self) -> Self {
        self.map(|x| if x.is_finite() { TRUE } else { 0.0 })
    }

    #[inline(always)]
    pub fn simd_lt(self, o: Self) -> Self {
        self.mask(o, |a, b| a < b)
    }

    #[inline(always)]
    pub fn simd_le(self, o: Self) -> Self {
        self.mask(o, |a, b| a <= b)
    }

    #[inline(always)]
    pub fn simd_gt(self, o: Self) -> Self {
        self.mask(o, |a, b| a > b)
    }

    #[inline(always)]
    pub fn simd_ge(self, o: Self) -> Self {
        self.mask(o, |a, b| a >= b)
    }

    #[inline(always)]
    pub fn simd_eq(self, o: Self) -> Self {
        self.mask(o, |a, b| a == b)
    }

    /// Mask: lanes not equal (true where either is NaN, as IEEE `!=`).
    #[inline(always)]
    pub fn simd_ne(self, o: Self) -> Self {
        self.mask(o, |a, b| a != b)
    }

    /// `self` as a mask: `if_true` where it is true, `if_false` elsewhere. Decided by the
    /// sign bit, as a blend instruction does (the same as a bitwise blend for masks, whose
    /// bits are all equal).
    #[inline(always)]
    pub fn select(self, if_true: Self, if_false: Self) -> Self {
        let mut r = if_false.0;
        for i in 0..N {
            if (self.0[i].to_bits() as i64) < 0 {
                r[i] = if_true.0[i];
            }
        }
        Self(r)
    }

    /// Bit `l` set where lane `l`'s sign bit is (a mask's true lanes).
    #[inline(always)]
    pub fn to_bitmask(self) -> u32 {
        let mut m = 0;
        for (l, x) in self.0.iter().enumerate() {
            m |= ((x.to_bits() >> 63) as u32) << l;
        }
        m
    }

    #[inline(always)]
    pub fn to_array(self) -> [f64; N] {
        self.0
    }

    #[inline(always)]
    pub fn as_array(&self) -> &[f64; N] {
        &self.0
    }
}

macro_rules! arith {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<const N: usize> $tr for Lanes<N> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                self.zip(o, |a, b| a $op b)
            }
        }
    };
}
arith!(Add, add, +);
arith!(Sub, sub, -);
arith!(Mul, mul, *);
arith!(Div, div, /);

impl<const N: usize> Neg for Lanes<N> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.map(|x| -x)
    }
}

impl<const N: usize> BitAnd for Lanes<N> {
    type Output = Self;
    #[inline(always)]
    fn bitand(self, o: Self) -> Self {
        self.bits(o, |a, b| a & b)
    }
}

impl<const N: usize> BitOr for Lanes<N> {
    type Output = Self;
    #[inline(always)]
    fn bitor(self, o: Self) -> Self {
        self.bits(o, |a, b| a | b)
    }
}

impl<const N: usize> Not for Lanes<N> {
    type Output = Self;
    #[inline(always)]
    fn not(self) -> Self {
        self.map(|x| f64::from_bits(!x.to_bits()))
    }
}

impl<const N: usize> BitAndAssign for Lanes<N> {
    #[inline(always)]
    fn bitand_assign(&mut self, o: Self) {
        *self = *self & o;
    }
}

impl<const N: usize> BitOrAssign for Lanes<N> {
    #[inline(always)]
    fn bitor_assign(&mut self, o: Self) {
        *self = *self | o;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    type L = Lanes<4>;

    #[test]
    fn arithmetic_and_masks_match_scalar_ieee() {
        let a = L::new([1.5, -0.0, f64::NAN, f64::INFINITY]);
        let b = L::new([3.0, 0.0, 1.0, -2.0]);
        // The same bits, or NaN for NaN (Rust leaves a NaN's sign and payload open).
        let same = |u: f64, v: f64| u.to_bits() == v.to_bits() || (u.is_nan() && v.is_nan());
        for i in 0..4 {
            let (x, y) = (a.0[i], b.0[i]);
            assert!(same((a / b).0[i], x / y));
            assert!(same((a * b + a).0[i], x * y + x));
            assert!(same((-a).0[i], -x));
            assert!(same(a.abs().sqrt().0[i], x.abs().sqrt()));
            assert_eq!(a.simd_ne(b).0[i].to_bits() != 0, x != y);
            assert_eq!(a.simd_le(b).0[i].to_bits() != 0, x <= y);
            assert_eq!(a.is_finite().0[i].to_bits() != 0, x.is_finite());
        }
        let m = a.simd_lt(b);
        assert_eq!(m.to_bitmask(), 0b0001);
        assert_eq!(m.select(a, b).0[0], 1.5);
        assert_eq!(m.select(a, b).0[3], -2.0);
        assert_eq!((!m & a.simd_eq(a)).to_bitmask(), 0b1010);
    }

    /// `vblendvpd` picks by the sign bit, as `Lanes::select` does, whatever the other bits
    /// of the mask lane: every sign and low-bit pattern, against the portable select.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_select_picks_the_lanes_the_portable_select_picks() {
        let Some(avx2) = Avx2::detect() else {
            return;
        };
        let t = L::new([1.0, 2.0, f64::NAN, -0.0]);
        let f = L::new([-1.0, f64::INFINITY, 3.0, 0.0]);
        let patterns = [
            0,
            1,
            u64::MAX >> 1,
            1 << 63,
            u64::MAX,
            0x8000_0000_0000_0001,
        ];
        for p in 0..patterns.len().pow(4) {
            let lane = |l: usize| {
                f64::from_bits(patterns[p / patterns.len().pow(l as u32) % patterns.len()])
            };
            let mask = L::new([lane(0), lane(1), lane(2), lane(3)]);
            let (a, b) = (avx2.select(mask, t, f), Portable.select(mask, t, f));
            for i in 0..4 {
                assert_eq!(
                    a.0[i].to_bits(),
                    b.0[i].to_bits(),
                    "mask {mask:?}, lane {i}"
                );
            }
        }
    }
}
