//! Small vector helpers shared by every optics module: rays, reflection, angles.

use nalgebra::{Vector2, Vector3};

/// A 3-vector in millimetres (a point) or a direction (unitless); the frame is in the name
/// of the variable that holds it (`p_system`, `d_camera`).
pub type Vec3 = Vector3<f64>;
/// A 2-vector: a point on a plane perpendicular to the optical axis (mm) or a slope.
pub type Vec2 = Vector2<f64>;

/// A ray `origin + t * dir`, `t >= 0`. `dir` need not be normalised unless a function says so.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub origin: Vec3,
    pub dir: Vec3,
}

impl Ray {
    pub fn new(origin: Vec3, dir: Vec3) -> Self {
        Self { origin, dir }
    }

    pub fn at(&self, t: f64) -> Vec3 {
        self.origin + self.dir * t
    }

    /// True when origin and direction are finite and the direction is not zero.
    pub fn is_valid(&self) -> bool {
        self.origin.iter().all(|c| c.is_finite())
            && self.dir.iter().all(|c| c.is_finite())
            && self.dir.norm_squared() > 0.0
    }
}

/// Mirror reflection of direction `d` about the unit normal `n`: `d - 2 (d.n) n`
/// (Hecht, *Optics*, 5th ed., sec. 4.4, the law of reflection in vector form).
/// Keeps the length of `d` and the angle to the normal.
#[inline]
pub fn reflect(d: &Vec3, n: &Vec3) -> Vec3 {
    d - n * (2.0 * d.dot(n))
}

/// Elevation of a world direction in radians: `asin(-w_z / |w|)`, positive toward the camera
/// side of the plane through the origin perpendicular to the axis (BRIEF conventions).
#[inline]
pub fn elevation(w: &Vec3) -> f64 {
    let n = w.norm();
    (-w.z / n).clamp(-1.0, 1.0).asin()
}

/// Azimuth of a direction about the optical axis in radians, `atan2(w_y, w_x)` in (-pi, pi].
#[inline]
pub fn azimuth(w: &Vec3) -> f64 {
    w.y.atan2(w.x)
}

/// The unit direction with the given azimuth and elevation (radians), inverse of
/// [`azimuth`] and [`elevation`].
pub fn direction_from_az_el(azimuth_rad: f64, elevation_rad: f64) -> Vec3 {
    let (sa, ca) = azimuth_rad.sin_cos();
    let (se, ce) = elevation_rad.sin_cos();
    Vec3::new(ce * ca, ce * sa, -se)
}

/// `a.rem_euclid(b)`, bit for bit, without the `fmod` call when `|a| < 2 b` (`b > 0`).
///
/// `std`'s `rem_euclid` is `r = a % b; if r < 0 { r + |b| } else { r }`, and `%` is the exact
/// `fmod` (IEEE 754-2019 sec. 5.3.1 makes the remainder exact; C11 F.10.7.1). For
/// `|a| < b` the remainder is `a` itself. For `b <= |a| < 2 b` it is `a - sign(a) b`, which
/// Sterbenz's lemma makes exact (Goldberg, "What every computer scientist should know
/// about floating-point arithmetic", 1991, Theorem 11: `x - y` is exact for
/// `y / 2 <= x <= 2 y`), with the sign of `a` on a zero result as `fmod` gives it. Every
/// other input (large quotients, `b <= 0`, NaN, infinities) goes to `std`. The callers are
/// the world's patterns and the cylinder's azimuth, where the quotient is almost always 0
/// or 1, and `fmod` cost about 36 instructions a call (docs/performance.md).
#[inline]
pub fn rem_euclid(a: f64, b: f64) -> f64 {
    let m = a.abs();
    if b > 0.0 && m < 2.0 * b {
        let r = if m < b {
            a
        } else {
            let d = a - b.copysign(a);
            if d == 0.0 { 0.0f64.copysign(a) } else { d }
        };
        if r < 0.0 { r + b } else { r }
    } else {
        a.rem_euclid(b)
    }
}

/// Wraps an angle in radians to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let mut w = rem_euclid(a, TAU);
    if w > PI {
        w -= TAU;
    }
    w
}

/// An orthonormal pair `(u, v)` perpendicular to the unit vector `w`, continuous except near
/// `w = -z` (Duff et al., "Building an Orthonormal Basis, Revisited", JCGT 6(1), 2017).
pub fn orthonormal_basis(w: &Vec3) -> (Vec3, Vec3) {
    let sign = if w.z >= 0.0 { 1.0 } else { -1.0 };
    let a = -1.0 / (sign + w.z);
    let b = w.x * w.y * a;
    let u = Vec3::new(1.0 + sign * w.x * w.x * a, sign * b, -sign * w.x);
    let v = Vec3::new(b, sign + w.y * w.y * a, -w.y);
    (u, v)
}

/// Roots of `a t^2 + 2 b t + c = 0` (note the factor 2 on `b`), computed without
/// cancellation (Press et al., *Numerical Recipes*, 3rd ed., eq. 5.6.4); robust when `a`
/// vanishes (the equation is then linear) and returns `None` when there is no real root.
/// The roots are returned in no particular order; a missing one is `f64::INFINITY`.
#[inline]
pub fn solve_half_quadratic(a: f64, b: f64, c: f64) -> Option<(f64, f64)> {
    let disc = b * b - a * c;
    if disc < 0.0 || !disc.is_finite() {
        return None;
    }
    let q = -(b + disc.sqrt().copysign(b));
    if q == 0.0 {
        // b == 0 and disc == 0: either a == 0 (no equation) or c == 0 (double root at 0).
        if a != 0.0 {
            return Some((0.0, 0.0));
        }
        return None;
    }
    let t1 = if a != 0.0 { q / a } else { f64::INFINITY };
    let t2 = c / q;
    Some((t1, t2))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn az_el_round_trip() {
        for &(az, el) in &[(0.3, 0.1), (-2.0, -0.4), (3.0, 1.2)] {
            let w = direction_from_az_el(az, el);
            assert_relative_eq!(azimuth(&w), az, epsilon = 1e-12);
            assert_relative_eq!(elevation(&w), el, epsilon = 1e-12);
        }
    }

    #[test]
    fn quadratic_handles_vanishing_leading_coefficient() {
        // 0 t^2 + 2 * 1 t - 4 = 0  ->  t = 2
        let (t1, t2) = solve_half_quadratic(0.0, 1.0, -4.0).unwrap();
        assert!(t1.is_infinite());
        assert_relative_eq!(t2, 2.0);
        // t^2 - 2 t*1e8 + 1 = 0: small root 5e-9 without cancellation.
        let (t1, t2) = solve_half_quadratic(1.0, -1e8, 1.0).unwrap();
        let small = t1.min(t2);
        assert_relative_eq!(small, 5e-9, max_relative = 1e-12);
    }

    /// `rem_euclid` against `std`'s, bit for bit: the edges of both fast paths (`|a|` at
    /// and next to `b` and `2 b`, signed zeros), random quotients from 0 to 4 over 40 binary
    /// orders of magnitude of `b`, and the inputs that go to `std`.
    #[test]
    fn rem_euclid_matches_std_bit_for_bit() {
        use rand::{RngExt, SeedableRng};
        let same = |a: f64, b: f64| {
            let (got, want) = (rem_euclid(a, b), a.rem_euclid(b));
            assert!(
                got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
                "rem_euclid({a:e}, {b:e}) = {got:e}, std {want:e}"
            );
        };
        let up = |x: f64| f64::from_bits(x.to_bits() + 1);
        let down = |x: f64| {
            if x > 0.0 {
                f64::from_bits(x.to_bits() - 1)
            } else {
                x
            }
        };
        for b in [
            TAU_F,
            240.0,
            2.0,
            1e-300,
            1.5e300,
            f64::MAX,
            f64::MIN_POSITIVE,
        ] {
            for a in [0.0, b, 2.0 * b, 3.0 * b, b * 0.5] {
                for x in [a, up(a), down(a), f64::MIN_POSITIVE] {
                    same(x, b);
                    same(-x, b);
                }
            }
        }
        for (a, b) in [
            (1.0, 0.0),
            (1.0, -2.0),
            (f64::NAN, 1.0),
            (1.0, f64::NAN),
            (f64::INFINITY, 1.0),
            (-f64::INFINITY, 1.0),
            (3.0, f64::INFINITY),
            (-3.0, f64::INFINITY),
        ] {
            same(a, b);
        }
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
        for _ in 0..1_000_000 {
            let b = rng.random_range(0.5..1.0) * 2f64.powi(rng.random_range(-20..20));
            let a = rng.random_range(-4.0..4.0) * b;
            same(a, b);
        }
    }

    const TAU_F: f64 = std::f64::consts::TAU;

    #[test]
    fn basis_is_orthonormal() {
        for w in [Vec3::z(), -Vec3::z(), Vec3::new(0.3, -0.5, 0.8).normalize()] {
            let (u, v) = orthonormal_basis(&w);
            assert_relative_eq!(u.norm(), 1.0, epsilon = 1e-12);
            assert_relative_eq!(v.norm(), 1.0, epsilon = 1e-12);
            assert!(u.dot(&v).abs() < 1e-12 && u.dot(&w).abs() < 1e-12 && v.dot(&w).abs() < 1e-12);
        }
    }
}
