//! `N` f64 lanes with element-wise IEEE-754 arithmetic, and [`Pair`], two 4-lane halves
//! computed as one 8-lane value, the vector type of the packet kernel (`packet.rs`).
//!
//! A [`Lanes`] carries an [`Isa`] token that says how its operations are carried out:
//! - [`Portable`]: plain loops over `[f64; N]`, which the compiler vectorises for whatever
//!   target features the calling function is compiled with (SSE2 in the portable kernel);
//! - [`Avx2`]: for 4 lanes, the 256-bit AVX instructions themselves (`vaddpd`, `vcmppd`,
//!   `vblendvpd`, ...). Left to LLVM's vectoriser, the same loops in the AVX2 copy of the
//!   kernel came out partly as lane extractions, scalar operations and a branch per lane
//!   (docs/performance.md, "Changes measured"). Only [`Avx2::detect`] makes the token, so
//!   a value that executes AVX instructions exists only on a CPU that has them;
//! - [`Avx512`]: a [`Pair`]'s 8 lanes as one 512-bit vector (`vaddpd zmm`, `vcmppd` into a
//!   mask register, ...), 4 lanes as [`Avx2`]; made only by [`Avx512::detect`].
//!
//! Every operation is the correctly rounded IEEE one of its scalar counterpart, lane by
//! lane, whatever the token, so a lane gets the bits the one-ray code gets
//! (`tests::avx2_operations_give_the_portable_bits`,
//! `tests::avx512_pair_operations_give_the_portable_bits`).
//!
//! Masks are lanes whose bits are all ones (true) or all zeros (false), as the comparison
//! instructions produce them; `&`, `|`, `!` work on the bits, and selects go by the sign bit.
// Index loops over a constant `N`: the shape the loop and SLP vectorisers handle best.
#![allow(clippy::needless_range_loop)]

use std::ops::{Add, BitAnd, BitAndAssign, BitOr, BitOrAssign, Div, Mul, Neg, Not, Sub};

/// `N` lanes and the token of the instruction set that computes with them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lanes<const N: usize, I = Portable>(pub [f64; N], pub I);

/// The lane-wise operations of [`Lanes`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Op {
    Add,
    Sub,
    Mul,
    Div,
    And,
    Or,
    Xor,
    Lt,
    Le,
    Gt,
    Ge,
    Eq,
    /// True where the lanes differ or either is NaN (IEEE `!=`).
    Ne,
    /// `if a < b { a } else { b }`: `b` where either is NaN or both are zeros (x86's
    /// `minpd`, not IEEE `minimum`).
    Min,
    /// `if a > b { a } else { b }` (x86's `maxpd`).
    Max,
}

const TRUE: f64 = f64::from_bits(u64::MAX);

/// How the operations of [`Lanes`] are carried out. The provided methods are the
/// portable loops; an instruction set overrides those it does better, with the same bits.
pub trait Isa: Copy + std::fmt::Debug {
    /// `a op b`, lane by lane; comparisons give all-ones (true) or zero lanes.
    #[inline(always)]
    fn binary<const N: usize>(self, op: Op, a: [f64; N], b: [f64; N]) -> [f64; N] {
        let mut r = [0.0; N];
        let bits =
            |f: fn(u64, u64) -> u64, x: f64, y: f64| f64::from_bits(f(x.to_bits(), y.to_bits()));
        let mask = |m: bool| if m { TRUE } else { 0.0 };
        for i in 0..N {
            let (x, y) = (a[i], b[i]);
            r[i] = match op {
                Op::Add => x + y,
                Op::Sub => x - y,
                Op::Mul => x * y,
                Op::Div => x / y,
                Op::And => bits(|p, q| p & q, x, y),
                Op::Or => bits(|p, q| p | q, x, y),
                Op::Xor => bits(|p, q| p ^ q, x, y),
                Op::Lt => mask(x < y),
                Op::Le => mask(x <= y),
                Op::Gt => mask(x > y),
                Op::Ge => mask(x >= y),
                Op::Eq => mask(x == y),
                Op::Ne => mask(x != y),
                Op::Min => {
                    if x < y {
                        x
                    } else {
                        y
                    }
                }
                Op::Max => {
                    if x > y {
                        x
                    } else {
                        y
                    }
                }
            };
        }
        r
    }

    /// Correctly rounded square roots (IEEE-754 `squareRoot`).
    #[inline(always)]
    fn sqrt<const N: usize>(self, a: [f64; N]) -> [f64; N] {
        a.map(f64::sqrt)
    }

    /// `t` where `m`'s sign bit is set, else `f` (as a blend instruction decides; the same
    /// as a bitwise blend for masks, whose bits are all equal).
    #[inline(always)]
    fn blend<const N: usize>(self, m: [f64; N], t: [f64; N], f: [f64; N]) -> [f64; N] {
        let mut r = f;
        for i in 0..N {
            if (m[i].to_bits() as i64) < 0 {
                r[i] = t[i];
            }
        }
        r
    }

    /// A hint that `x` will be read soon (a prefetch into every cache level); it changes
    /// no value. Nothing on the portable loops.
    #[inline(always)]
    fn prefetch<T>(self, x: &T) {
        let _ = x;
    }

    /// Bit `l` set where lane `l`'s sign bit is.
    #[inline(always)]
    fn sign_bits<const N: usize>(self, a: [f64; N]) -> u32 {
        let mut m = 0;
        for (l, x) in a.iter().enumerate() {
            m |= ((x.to_bits() >> 63) as u32) << l;
        }
        m
    }

    /// [`Self::binary`] of the two 4-lane halves of a [`Pair`]: the first, then the second,
    /// so that two packets' instructions alternate. An instruction set with 8-lane vectors
    /// computes both halves with one instruction.
    #[inline(always)]
    fn binary_pair(self, op: Op, a: [[f64; 4]; 2], b: [[f64; 4]; 2]) -> [[f64; 4]; 2] {
        [self.binary(op, a[0], b[0]), self.binary(op, a[1], b[1])]
    }

    /// [`Self::sqrt`] of a [`Pair`]'s halves.
    #[inline(always)]
    fn sqrt_pair(self, a: [[f64; 4]; 2]) -> [[f64; 4]; 2] {
        [self.sqrt(a[0]), self.sqrt(a[1])]
    }

    /// [`Self::blend`] of a [`Pair`]'s halves.
    #[inline(always)]
    fn blend_pair(self, m: [[f64; 4]; 2], t: [[f64; 4]; 2], f: [[f64; 4]; 2]) -> [[f64; 4]; 2] {
        [self.blend(m[0], t[0], f[0]), self.blend(m[1], t[1], f[1])]
    }

    /// [`Self::sign_bits`] of a [`Pair`]: bits 0 to 3 from the first half, 4 to 7 from the
    /// second.
    #[inline(always)]
    fn sign_bits_pair(self, a: [[f64; 4]; 2]) -> u32 {
        self.sign_bits(a[0]) | (self.sign_bits(a[1]) << 4)
    }
}

/// The portable loops, for any target.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Portable;

impl Isa for Portable {}

/// Proof that this CPU has AVX2 and FMA: only [`Avx2::detect`] makes one.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Avx2(());

#[cfg(target_arch = "x86_64")]
impl Avx2 {
    pub fn detect() -> Option<Self> {
        (std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma"))
            .then_some(Avx2(()))
    }
}

/// Proof that this CPU has AVX-512 F and DQ (and so AVX2 and FMA): only
/// [`Avx512::detect`] makes one.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Avx512(());

#[cfg(target_arch = "x86_64")]
impl Avx512 {
    pub fn detect() -> Option<Self> {
        (std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512dq")
            && Avx2::detect().is_some())
        .then_some(Avx512(()))
    }

    /// The AVX2 token this CPU also earns.
    pub fn avx2(self) -> Avx2 {
        Avx2(())
    }
}

/// The 256-bit instructions on 4 lanes (`N == 4`; any other `N` takes the portable loops),
/// and the 512-bit ones on a [`Pair`]'s 8. The workspace's second of four `unsafe`s (after
/// `ConeChain::run_in`'s calls of its AVX2 and AVX-512 copies; the others are
/// `Cmj::sample_lanes` and `ParryMesh::cast_on` with `cast_many`).
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod avx {
    use super::{Avx2, Avx512, Isa, Op, Portable};
    use std::arch::x86_64::*;

    // SAFETY (every `unsafe` block of this module): only `Avx2`'s and `Avx512`'s methods
    // reach it. An `Avx2` exists only where `Avx2::detect` found AVX2 (which implies AVX),
    // an `Avx512` only where `Avx512::detect` found AVX-512 F and DQ besides, and each
    // token's methods use only its own instructions (`Avx512`'s 4-lane ones are `Avx2`'s),
    // so the CPU has every instruction used here (`prefetcht0` is SSE, every x86-64 CPU's,
    // and only reads a cache line, of a reference, so of valid memory). `load` and `store`
    // (which take the token too) touch exactly the 4 f64 of an `[f64; N]` with `N == 4`
    // (asserted; `N` is a constant, so the assertion folds away), and `load8` and `store8`
    // exactly the 8 of an `[[f64; 4]; 2]`, unaligned accesses being allowed; the other
    // intrinsics take and return values only.

    #[inline(always)]
    fn load<const N: usize>(_: Avx2, a: &[f64; N]) -> __m256d {
        assert!(N == 4);
        unsafe { _mm256_loadu_pd(a.as_ptr()) }
    }

    #[inline(always)]
    fn store<const N: usize>(_: Avx2, x: __m256d) -> [f64; N] {
        assert!(N == 4);
        let mut r = [0.0; N];
        unsafe { _mm256_storeu_pd(r.as_mut_ptr(), x) };
        r
    }

    impl Isa for Avx2 {
        /// The comparisons' predicates are the ordered, quiet ones of Rust's `<`, `<=`,
        /// `>`, `>=`, `==` (false with a NaN) and the unordered one of `!=`.
        #[inline(always)]
        fn binary<const N: usize>(self, op: Op, a: [f64; N], b: [f64; N]) -> [f64; N] {
            if N != 4 {
                return Portable.binary(op, a, b);
            }
            let (x, y) = (load(self, &a), load(self, &b));
            store(self, unsafe {
                match op {
                    Op::Add => _mm256_add_pd(x, y),
                    Op::Sub => _mm256_sub_pd(x, y),
                    Op::Mul => _mm256_mul_pd(x, y),
                    Op::Div => _mm256_div_pd(x, y),
                    Op::And => _mm256_and_pd(x, y),
                    Op::Or => _mm256_or_pd(x, y),
                    Op::Xor => _mm256_xor_pd(x, y),
                    Op::Lt => _mm256_cmp_pd::<_CMP_LT_OQ>(x, y),
                    Op::Le => _mm256_cmp_pd::<_CMP_LE_OQ>(x, y),
                    Op::Gt => _mm256_cmp_pd::<_CMP_GT_OQ>(x, y),
                    Op::Ge => _mm256_cmp_pd::<_CMP_GE_OQ>(x, y),
                    Op::Eq => _mm256_cmp_pd::<_CMP_EQ_OQ>(x, y),
                    Op::Ne => _mm256_cmp_pd::<_CMP_NEQ_UQ>(x, y),
                    // `x < y ? x : y` and `x > y ? x : y`, the second operand for a NaN or
                    // two zeros (Intel SDM, MINPD and MAXPD).
                    Op::Min => _mm256_min_pd(x, y),
                    Op::Max => _mm256_max_pd(x, y),
                }
            })
        }

        #[inline(always)]
        fn sqrt<const N: usize>(self, a: [f64; N]) -> [f64; N] {
            if N != 4 {
                return Portable.sqrt(a);
            }
            store(self, unsafe { _mm256_sqrt_pd(load(self, &a)) })
        }

        /// `vblendvpd`, which decides by the sign bit.
        #[inline(always)]
        fn blend<const N: usize>(self, m: [f64; N], t: [f64; N], f: [f64; N]) -> [f64; N] {
            if N != 4 {
                return Portable.blend(m, t, f);
            }
            store(self, unsafe {
                _mm256_blendv_pd(load(self, &f), load(self, &t), load(self, &m))
            })
        }

        /// `prefetcht0`.
        #[inline(always)]
        fn prefetch<T>(self, x: &T) {
            unsafe { _mm_prefetch::<_MM_HINT_T0>(std::ptr::from_ref(x).cast::<i8>()) }
        }

        #[inline(always)]
        fn sign_bits<const N: usize>(self, a: [f64; N]) -> u32 {
            if N != 4 {
                return Portable.sign_bits(a);
            }
            unsafe { _mm256_movemask_pd(load(self, &a)) as u32 }
        }
    }

    /// A [`super::Pair`]'s two halves as one 512-bit vector (they are 8 consecutive f64).
    #[inline(always)]
    fn load8(_: Avx512, a: &[[f64; 4]; 2]) -> __m512d {
        unsafe { _mm512_loadu_pd(a.as_ptr().cast::<f64>()) }
    }

    #[inline(always)]
    fn store8(_: Avx512, x: __m512d) -> [[f64; 4]; 2] {
        let mut r = [[0.0; 4]; 2];
        unsafe { _mm512_storeu_pd(r.as_mut_ptr().cast::<f64>(), x) };
        r
    }

    /// A mask register's lanes as all-ones (true) or zero lanes (`vpmovm2q`).
    #[inline(always)]
    fn lanes_of(_: Avx512, k: __mmask8) -> __m512d {
        unsafe { _mm512_castsi512_pd(_mm512_movm_epi64(k)) }
    }

    /// The sign bits of 8 lanes as a mask register (`vpmovq2m`).
    #[inline(always)]
    fn signs_of(_: Avx512, m: __m512d) -> __mmask8 {
        unsafe { _mm512_movepi64_mask(_mm512_castpd_si512(m)) }
    }

    /// A [`super::Pair`] with the 512-bit instructions (one for both halves), any other
    /// shape as [`Avx2`] computes it (AVX-512 F implies AVX2 and FMA).
    impl Isa for Avx512 {
        #[inline(always)]
        fn binary<const N: usize>(self, op: Op, a: [f64; N], b: [f64; N]) -> [f64; N] {
            self.avx2().binary(op, a, b)
        }

        #[inline(always)]
        fn sqrt<const N: usize>(self, a: [f64; N]) -> [f64; N] {
            self.avx2().sqrt(a)
        }

        #[inline(always)]
        fn blend<const N: usize>(self, m: [f64; N], t: [f64; N], f: [f64; N]) -> [f64; N] {
            self.avx2().blend(m, t, f)
        }

        #[inline(always)]
        fn prefetch<T>(self, x: &T) {
            self.avx2().prefetch(x)
        }

        #[inline(always)]
        fn sign_bits<const N: usize>(self, a: [f64; N]) -> u32 {
            self.avx2().sign_bits(a)
        }

        /// The predicates are [`Avx2::binary`]'s; a comparison's mask register becomes
        /// all-ones lanes (the compiler keeps it in the mask register where a blend reads it).
        #[inline(always)]
        fn binary_pair(self, op: Op, a: [[f64; 4]; 2], b: [[f64; 4]; 2]) -> [[f64; 4]; 2] {
            let (x, y) = (load8(self, &a), load8(self, &b));
            let k = |m: __mmask8| lanes_of(self, m);
            store8(self, unsafe {
                match op {
                    Op::Add => _mm512_add_pd(x, y),
                    Op::Sub => _mm512_sub_pd(x, y),
                    Op::Mul => _mm512_mul_pd(x, y),
                    Op::Div => _mm512_div_pd(x, y),
                    Op::And => _mm512_and_pd(x, y),
                    Op::Or => _mm512_or_pd(x, y),
                    Op::Xor => _mm512_xor_pd(x, y),
                    Op::Lt => k(_mm512_cmp_pd_mask::<_CMP_LT_OQ>(x, y)),
                    Op::Le => k(_mm512_cmp_pd_mask::<_CMP_LE_OQ>(x, y)),
                    Op::Gt => k(_mm512_cmp_pd_mask::<_CMP_GT_OQ>(x, y)),
                    Op::Ge => k(_mm512_cmp_pd_mask::<_CMP_GE_OQ>(x, y)),
                    Op::Eq => k(_mm512_cmp_pd_mask::<_CMP_EQ_OQ>(x, y)),
                    Op::Ne => k(_mm512_cmp_pd_mask::<_CMP_NEQ_UQ>(x, y)),
                    // The EVEX forms of MINPD and MAXPD: the second operand for a NaN or
                    // two zeros, as the 256-bit ones (Intel SDM, VMINPD and VMAXPD).
                    Op::Min => _mm512_min_pd(x, y),
                    Op::Max => _mm512_max_pd(x, y),
                }
            })
        }

        #[inline(always)]
        fn sqrt_pair(self, a: [[f64; 4]; 2]) -> [[f64; 4]; 2] {
            store8(self, unsafe { _mm512_sqrt_pd(load8(self, &a)) })
        }

        /// By the sign bit of `m`'s lanes, as `vblendvpd` decides.
        #[inline(always)]
        fn blend_pair(self, m: [[f64; 4]; 2], t: [[f64; 4]; 2], f: [[f64; 4]; 2]) -> [[f64; 4]; 2] {
            let k = signs_of(self, load8(self, &m));
            store8(self, unsafe {
                _mm512_mask_blend_pd(k, load8(self, &f), load8(self, &t))
            })
        }

        #[inline(always)]
        fn sign_bits_pair(self, a: [[f64; 4]; 2]) -> u32 {
            u32::from(signs_of(self, load8(self, &a)))
        }
    }
}

impl<const N: usize> Lanes<N, Portable> {
    pub const ZERO: Self = Self([0.0; N], Portable);

    #[inline(always)]
    pub fn new(v: [f64; N]) -> Self {
        Self(v, Portable)
    }

    #[inline(always)]
    pub fn splat(x: f64) -> Self {
        Self([x; N], Portable)
    }
}

impl<const N: usize, I: Isa> Lanes<N, I> {
    #[inline(always)]
    pub fn new_in(isa: I, v: [f64; N]) -> Self {
        Self(v, isa)
    }

    #[inline(always)]
    pub fn splat_in(isa: I, x: f64) -> Self {
        Self([x; N], isa)
    }

    /// `x` in every lane, computed with `self`'s instruction set.
    #[inline(always)]
    pub fn splat_like(self, x: f64) -> Self {
        Self([x; N], self.1)
    }

    #[inline(always)]
    fn op(self, op: Op, o: Self) -> Self {
        Self(self.1.binary(op, self.0, o.0), self.1)
    }

    /// `|x|`: the sign bit cleared, which is what `f64::abs` does.
    #[inline(always)]
    pub fn abs(self) -> Self {
        self & self.splat_like(f64::from_bits(!(1 << 63)))
    }

    /// Correctly rounded square root (IEEE-754 `squareRoot`), lane by lane.
    #[inline(always)]
    pub fn sqrt(self) -> Self {
        Self(self.1.sqrt(self.0), self.1)
    }

    /// Mask: finite lanes (`|x| < inf`, false for NaN).
    #[inline(always)]
    pub fn is_finite(self) -> Self {
        self.abs().simd_lt(self.splat_like(f64::INFINITY))
    }

    #[inline(always)]
    pub fn simd_lt(self, o: Self) -> Self {
        self.op(Op::Lt, o)
    }

    #[inline(always)]
    pub fn simd_le(self, o: Self) -> Self {
        self.op(Op::Le, o)
    }

    #[inline(always)]
    pub fn simd_gt(self, o: Self) -> Self {
        self.op(Op::Gt, o)
    }

    #[inline(always)]
    pub fn simd_ge(self, o: Self) -> Self {
        self.op(Op::Ge, o)
    }

    #[inline(always)]
    pub fn simd_eq(self, o: Self) -> Self {
        self.op(Op::Eq, o)
    }

    /// Mask: lanes not equal (true where either is NaN, as IEEE `!=`).
    #[inline(always)]
    pub fn simd_ne(self, o: Self) -> Self {
        self.op(Op::Ne, o)
    }

    /// `if self < o { self } else { o }`, lane by lane ([`Op::Min`]): `o` where either is
    /// NaN, unlike `f64::min`.
    #[inline(always)]
    pub fn simd_min(self, o: Self) -> Self {
        self.op(Op::Min, o)
    }

    /// `if self > o { self } else { o }`, lane by lane ([`Op::Max`]).
    #[inline(always)]
    pub fn simd_max(self, o: Self) -> Self {
        self.op(Op::Max, o)
    }

    /// `self` as a mask: `if_true` where it is true, `if_false` elsewhere. Decided by the
    /// sign bit, as a blend instruction does (the same as a bitwise blend for masks, whose
    /// bits are all equal).
    #[inline(always)]
    pub fn select(self, if_true: Self, if_false: Self) -> Self {
        Self(self.1.blend(self.0, if_true.0, if_false.0), self.1)
    }

    /// Bit `l` set where lane `l`'s sign bit is (a mask's true lanes).
    #[inline(always)]
    pub fn to_bitmask(self) -> u32 {
        self.1.sign_bits(self.0)
    }

    #[inline(always)]
    pub fn to_array(self) -> [f64; N] {
        self.0
    }
}

macro_rules! binary {
    ($tr:ident, $f:ident, $op:ident) => {
        impl<const N: usize, I: Isa> $tr for Lanes<N, I> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                self.op(Op::$op, o)
            }
        }
    };
}
binary!(Add, add, Add);
binary!(Sub, sub, Sub);
binary!(Mul, mul, Mul);
binary!(Div, div, Div);
binary!(BitAnd, bitand, And);
binary!(BitOr, bitor, Or);

/// `-x`: the sign bit flipped, which is what IEEE negation (and Rust's `-`) does.
impl<const N: usize, I: Isa> Neg for Lanes<N, I> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.op(Op::Xor, self.splat_like(-0.0))
    }
}

impl<const N: usize, I: Isa> Not for Lanes<N, I> {
    type Output = Self;
    #[inline(always)]
    fn not(self) -> Self {
        self.op(Op::Xor, self.splat_like(TRUE))
    }
}

impl<const N: usize, I: Isa> BitAndAssign for Lanes<N, I> {
    #[inline(always)]
    fn bitand_assign(&mut self, o: Self) {
        *self = *self & o;
    }
}

impl<const N: usize, I: Isa> BitOrAssign for Lanes<N, I> {
    #[inline(always)]
    fn bitor_assign(&mut self, o: Self) {
        *self = *self | o;
    }
}

/// Two 4-lane halves that compute as one 8-lane value: every operation is applied to the
/// first half and then to the second, so that the instructions of two independent packets
/// alternate in the instruction stream. The packet kernel's chain of divisions and square
/// roots is long; a CPU overlaps the two halves' chains only when their instructions are
/// near each other, which the compiler does not arrange for two packets computed one after
/// the other (docs/performance.md, "Changes measured"). With [`Avx512`] both halves are one
/// 512-bit vector and every operation one instruction (the `*_pair` methods of [`Isa`]).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct Pair<I = Portable>(pub Lanes<4, I>, pub Lanes<4, I>);

impl<I: Isa> Pair<I> {
    #[inline(always)]
    pub fn new_in(isa: I, v: [f64; 8]) -> Self {
        let [a, b, c, d, e, f, g, h] = v;
        Self(Lanes([a, b, c, d], isa), Lanes([e, f, g, h], isa))
    }

    #[inline(always)]
    pub fn splat_in(isa: I, x: f64) -> Self {
        Self(Lanes([x; 4], isa), Lanes([x; 4], isa))
    }

    #[inline(always)]
    pub fn splat_like(self, x: f64) -> Self {
        Self::splat_in(self.isa(), x)
    }

    #[inline(always)]
    fn isa(self) -> I {
        self.0.1
    }

    #[inline(always)]
    fn halves(self) -> [[f64; 4]; 2] {
        [self.0.0, self.1.0]
    }

    #[inline(always)]
    fn from_halves(isa: I, [a, b]: [[f64; 4]; 2]) -> Self {
        Self(Lanes(a, isa), Lanes(b, isa))
    }

    #[inline(always)]
    fn op(self, op: Op, o: Self) -> Self {
        let isa = self.isa();
        Self::from_halves(isa, isa.binary_pair(op, self.halves(), o.halves()))
    }

    /// `|x|`: the sign bit cleared.
    #[inline(always)]
    pub fn abs(self) -> Self {
        self & self.splat_like(f64::from_bits(!(1 << 63)))
    }

    #[inline(always)]
    pub fn sqrt(self) -> Self {
        let isa = self.isa();
        Self::from_halves(isa, isa.sqrt_pair(self.halves()))
    }

    /// Mask: finite lanes (`|x| < inf`, false for NaN).
    #[inline(always)]
    pub fn is_finite(self) -> Self {
        self.abs().simd_lt(self.splat_like(f64::INFINITY))
    }

    /// As [`Lanes::select`]: decided by the sign bit.
    #[inline(always)]
    pub fn select(self, if_true: Self, if_false: Self) -> Self {
        let isa = self.isa();
        Self::from_halves(
            isa,
            isa.blend_pair(self.halves(), if_true.halves(), if_false.halves()),
        )
    }

    /// Bit `l` set where lane `l`'s sign bit is (lanes 0 to 3 the first half).
    #[inline(always)]
    pub fn to_bitmask(self) -> u32 {
        self.isa().sign_bits_pair(self.halves())
    }

    #[inline(always)]
    pub fn to_array(self) -> [f64; 8] {
        let ([a, b, c, d], [e, f, g, h]) = (self.0.0, self.1.0);
        [a, b, c, d, e, f, g, h]
    }
}

macro_rules! pair_compare {
    ($($f:ident $op:ident),*) => {
        impl<I: Isa> Pair<I> {
            $(
                #[inline(always)]
                pub fn $f(self, o: Self) -> Self {
                    self.op(Op::$op, o)
                }
            )*
        }
    };
}
pair_compare!(simd_lt Lt, simd_le Le, simd_gt Gt, simd_ge Ge, simd_eq Eq, simd_ne Ne);

macro_rules! pair_binary {
    ($($tr:ident $f:ident $op:ident),*) => {
        $(
            impl<I: Isa> $tr for Pair<I> {
                type Output = Self;
                #[inline(always)]
                fn $f(self, o: Self) -> Self {
                    self.op(Op::$op, o)
                }
            }
        )*
    };
}
pair_binary!(Add add Add, Sub sub Sub, Mul mul Mul, Div div Div, BitAnd bitand And, BitOr bitor Or);

/// `-x`: the sign bit flipped.
impl<I: Isa> Neg for Pair<I> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.op(Op::Xor, self.splat_like(-0.0))
    }
}

impl<I: Isa> Not for Pair<I> {
    type Output = Self;
    #[inline(always)]
    fn not(self) -> Self {
        self.op(Op::Xor, self.splat_like(TRUE))
    }
}

impl<I: Isa> BitAndAssign for Pair<I> {
    #[inline(always)]
    fn bitand_assign(&mut self, o: Self) {
        *self = *self & o;
    }
}

impl<I: Isa> BitOrAssign for Pair<I> {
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

    /// Every operation of the AVX2 token against the portable loops, bit for bit, on every
    /// pair of special values: signed zeros, subnormals, the extremes, infinities, NaNs of
    /// both signs, and mask patterns whose sign bit disagrees with their other bits (which
    /// `select` and `to_bitmask` must decide by the sign bit alone).
    /// Special values for the bit-for-bit tests: signed zeros, subnormals, the extremes,
    /// infinities, NaNs of both signs, and mask patterns whose sign bit disagrees with their
    /// other bits.
    const SPECIAL: [f64; 20] = [
        0.0,
        -0.0,
        1.0,
        -1.5,
        3.0,
        1e-310,
        -5e-324,
        f64::MIN_POSITIVE,
        f64::MAX,
        f64::MIN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NAN,
        -f64::NAN,
        f64::from_bits(u64::MAX),
        f64::from_bits(u64::MAX >> 1),
        f64::from_bits(1 << 63),
        f64::from_bits(0x8000_0000_0000_0001),
        0.1 + 0.2,
        std::f64::consts::SQRT_2,
    ];

    const OPS: [Op; 15] = [
        Op::Add,
        Op::Sub,
        Op::Mul,
        Op::Div,
        Op::And,
        Op::Or,
        Op::Xor,
        Op::Lt,
        Op::Le,
        Op::Gt,
        Op::Ge,
        Op::Eq,
        Op::Ne,
        Op::Min,
        Op::Max,
    ];

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_operations_give_the_portable_bits() {
        let Some(avx2) = Avx2::detect() else {
            return;
        };
        let (values, ops) = (SPECIAL, OPS);
        // IEEE leaves a NaN result's sign and payload open, but SSE2 and AVX produce the
        // same ones (the first NaN operand's, quieted, or the default NaN), so the bits of
        // the two copies are compared exactly.
        let n = values.len();
        for w in 0..n * n {
            let lane = |l: usize| values[(w + l * 7) % n];
            let a4 = [values[w / n], lane(1), lane(2), lane(3)];
            let b4 = [values[w % n], lane(3), lane(5), lane(0)];
            let c4 = [lane(4), lane(6), values[w % n], values[w / n]];
            // Opaque, so that the compiler cannot fold an operation on constants (its NaNs
            // need not be the hardware's).
            let (a4, b4, c4) = std::hint::black_box((a4, b4, c4));
            let (pa, pb, pc) = (Lanes::new(a4), Lanes::new(b4), Lanes::new(c4));
            let (xa, xb, xc) = (
                Lanes::new_in(avx2, a4),
                Lanes::new_in(avx2, b4),
                Lanes::new_in(avx2, c4),
            );
            let bits = |v: [f64; 4]| v.map(f64::to_bits);
            for op in ops {
                assert_eq!(
                    bits(avx2.binary(op, a4, b4)),
                    bits(Portable.binary(op, a4, b4)),
                    "{op:?} of {a4:?} and {b4:?}"
                );
            }
            assert_eq!(bits(xa.sqrt().0), bits(pa.sqrt().0), "sqrt {a4:?}");
            assert_eq!(bits((-xa).0), bits((-pa).0), "neg {a4:?}");
            assert_eq!(bits((!xa).0), bits((!pa).0), "not {a4:?}");
            assert_eq!(bits(xa.abs().0), bits(pa.abs().0), "abs {a4:?}");
            assert_eq!(bits(xa.is_finite().0), bits(pa.is_finite().0), "{a4:?}");
            assert_eq!(xa.to_bitmask(), pa.to_bitmask(), "bitmask {a4:?}");
            assert_eq!(
                bits(xa.select(xb, xc).0),
                bits(pa.select(pb, pc).0),
                "select by {a4:?}"
            );
            // The portable loops are Rust's own operators on each lane.
            for i in 0..4 {
                let same =
                    |u: f64, v: f64| u.to_bits() == v.to_bits() || (u.is_nan() && v.is_nan());
                assert!(same((pa + pb).0[i], a4[i] + b4[i]));
                assert!(same((pa / pb).0[i], a4[i] / b4[i]));
                assert!(same((-pa).0[i], -a4[i]));
                assert!(same(pa.abs().0[i], a4[i].abs()));
                assert_eq!(pa.is_finite().0[i].to_bits() != 0, a4[i].is_finite());
                assert_eq!(pa.simd_ne(pb).0[i].to_bits() != 0, a4[i] != b4[i]);
                assert_eq!(pa.simd_ge(pb).0[i].to_bits() != 0, a4[i] >= b4[i]);
            }
        }
    }

    /// Every operation of a [`Pair`] with the AVX-512 token (one 512-bit instruction for both
    /// halves) against the portable loops, bit for bit, on eight lanes drawn from the
    /// special values, every pair of them in the first lane of each half.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx512_pair_operations_give_the_portable_bits() {
        let Some(avx512) = Avx512::detect() else {
            return;
        };
        let n = SPECIAL.len();
        let bits = |v: Pair<_>| v.to_array().map(f64::to_bits);
        let bits_p = |v: Pair| v.to_array().map(f64::to_bits);
        for w in 0..n * n {
            let lane = |l: usize| SPECIAL[(w + l * 7) % n];
            let mut a: [f64; 8] = std::array::from_fn(|l| lane(l + 1));
            let mut b: [f64; 8] = std::array::from_fn(|l| lane(3 * l + 5));
            let c: [f64; 8] = std::array::from_fn(|l| lane(5 * l + 2));
            (a[0], b[0], a[4], b[4]) = (
                SPECIAL[w / n],
                SPECIAL[w % n],
                SPECIAL[w % n],
                SPECIAL[w / n],
            );
            let (a, b, c) = std::hint::black_box((a, b, c));
            let (pa, pb, pc) = (
                Pair::new_in(Portable, a),
                Pair::new_in(Portable, b),
                Pair::new_in(Portable, c),
            );
            let (xa, xb, xc) = (
                Pair::new_in(avx512, a),
                Pair::new_in(avx512, b),
                Pair::new_in(avx512, c),
            );
            for op in OPS {
                assert_eq!(
                    bits(xa.op(op, xb)),
                    bits_p(pa.op(op, pb)),
                    "{op:?} of {a:?} and {b:?}"
                );
            }
            assert_eq!(bits(xa.sqrt()), bits_p(pa.sqrt()), "sqrt {a:?}");
            assert_eq!(bits(-xa), bits_p(-pa), "neg {a:?}");
            assert_eq!(bits(!xa), bits_p(!pa), "not {a:?}");
            assert_eq!(bits(xa.abs()), bits_p(pa.abs()), "abs {a:?}");
            assert_eq!(bits(xa.is_finite()), bits_p(pa.is_finite()), "{a:?}");
            assert_eq!(xa.to_bitmask(), pa.to_bitmask(), "bitmask {a:?}");
            assert_eq!(
                bits(xa.select(xb, xc)),
                bits_p(pa.select(pb, pc)),
                "select by {a:?}"
            );
            // A comparison's mask as a blend reads it, where the compiler may keep it in a
            // mask register.
            assert_eq!(
                bits(xa.simd_lt(xb).select(xb, xc)),
                bits_p(pa.simd_lt(pb).select(pb, pc)),
                "select by {a:?} < {b:?}"
            );
            // The 4-lane operations of the token are AVX2's.
            let (a4, b4) = ([a[0], a[1], a[2], a[3]], [b[0], b[1], b[2], b[3]]);
            for op in OPS {
                assert_eq!(
                    avx512.binary(op, a4, b4).map(f64::to_bits),
                    Portable.binary(op, a4, b4).map(f64::to_bits),
                    "{op:?} of {a4:?} and {b4:?}"
                );
            }
        }
    }
}
