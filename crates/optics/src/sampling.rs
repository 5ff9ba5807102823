//! Warps from the unit square to the shapes the tracer samples. Callers supply the uniform
//! numbers, so this module stays free of random-number generators and threads.

use crate::math::{Vec2, Vec3, orthonormal_basis};
use std::f64::consts::FRAC_PI_4;

/// Shirley and Chiu's concentric map from `[0,1)^2` to the unit disk ("A Low Distortion Map
/// Between Disk and Square", JGT 2(3), 1997; pbrt-v4 `SampleUniformDiskConcentric`).
/// Area-preserving up to the constant `pi`, so uniform (and stratified) square samples stay
/// uniform (and stratified) on the disk.
///
/// The angle is `theta = phi` in the wedges about the x axis and `pi/2 - phi` in those about
/// the y axis, with `|phi| <= pi/4`; the second is written with `cos(pi/2 - phi) = sin phi`
/// and `sin(pi/2 - phi) = cos phi`, so the sine and cosine are only ever needed within
/// `pi/4` of 0. There the `libm` crate's `sincos` (FreeBSD msun's `__kernel_sin` and
/// `__kernel_cos`, errors below 1 ulp) needs no argument reduction: a third of the cost of
/// the platform's `sin_cos` in a render sample (docs/performance.md), and the same bits on
/// every platform, since it is Rust code and not the system's libm.
#[inline]
pub fn concentric_disk(u: Vec2) -> Vec2 {
    let ox = 2.0 * u.x - 1.0;
    let oy = 2.0 * u.y - 1.0;
    if ox == 0.0 && oy == 0.0 {
        return Vec2::zeros();
    }
    if ox.abs() > oy.abs() {
        let (s, c) = libm::sincos(FRAC_PI_4 * (oy / ox));
        Vec2::new(ox * c, ox * s)
    } else {
        let (s, c) = libm::sincos(FRAC_PI_4 * (ox / oy));
        Vec2::new(oy * s, oy * c)
    }
}

/// A gnomonic (central) chart of directions about a unit axis `w`: the direction of chart
/// point `(x, y)` is `normalize(x u + y v + w)`. The solid angle of a chart element is
/// `dOmega = dx dy / (1 + x^2 + y^2)^(3/2)` (the Jacobian of the central projection; e.g.
/// Snyder, *Map Projections: A Working Manual*, USGS PP 1395, 1987, ch. 22, with `R = 1`).
/// Only directions within 90 degrees of `w` are representable.
#[derive(Clone, Copy, Debug)]
pub struct GnomonicChart {
    pub w: Vec3,
    pub u: Vec3,
    pub v: Vec3,
}

impl GnomonicChart {
    /// `axis` need not be normalised.
    pub fn new(axis: Vec3) -> Self {
        let w = axis.normalize();
        let (u, v) = orthonormal_basis(&w);
        Self { w, u, v }
    }

    /// The unit direction of chart point `(x, y)`.
    #[inline]
    pub fn direction(&self, p: Vec2) -> Vec3 {
        (self.u * p.x + self.v * p.y + self.w).normalize()
    }

    /// The chart point of a direction, `None` when it is not in the open front hemisphere.
    #[inline]
    pub fn chart_point(&self, d: &Vec3) -> Option<Vec2> {
        let dw = d.dot(&self.w);
        if dw <= 0.0 {
            return None;
        }
        Some(Vec2::new(d.dot(&self.u) / dw, d.dot(&self.v) / dw))
    }

    /// Solid angle per unit chart area at chart point `p` (sr per unit^2).
    #[inline]
    pub fn jacobian(p: Vec2) -> f64 {
        let q = 1.0 + p.x * p.x + p.y * p.y;
        1.0 / (q * q.sqrt())
    }

    /// Exact solid angle of the axis-aligned chart rectangle `[x0,x1] x [y0,y1]`:
    /// `Omega = F(x1,y1) - F(x0,y1) - F(x1,y0) + F(x0,y0)` with
    /// `F(x, y) = atan(x y / sqrt(1 + x^2 + y^2))`, the antiderivative of the Jacobian.
    pub fn rect_solid_angle(x0: f64, x1: f64, y0: f64, y1: f64) -> f64 {
        let f = |x: f64, y: f64| (x * y / (1.0 + x * x + y * y).sqrt()).atan();
        f(x1, y1) - f(x0, y1) - f(x1, y0) + f(x0, y0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use rand::{RngExt, SeedableRng};

    #[test]
    fn concentric_disk_stays_in_disk_and_preserves_area() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let n = 200_000;
        let mut inside_half = 0usize;
        for _ in 0..n {
            let p = concentric_disk(Vec2::new(rng.random(), rng.random()));
            assert!(p.norm() <= 1.0 + 1e-12);
            if p.norm() < std::f64::consts::FRAC_1_SQRT_2 {
                inside_half += 1;
            }
        }
        // The disk of radius 1/sqrt(2) has half the area: binomial p = 0.5, sigma = 0.5/sqrt(n).
        let frac = inside_half as f64 / n as f64;
        assert!(
            (frac - 0.5).abs() < 5.0 * 0.5 / (n as f64).sqrt(),
            "fraction {frac}"
        );
    }

    /// The map as Shirley and Chiu (and pbrt-v4) write it, `theta = pi/2 - phi` in the wedges
    /// about the y axis and the platform's `sin_cos`, agrees with `concentric_disk` to within
    /// a few ulp of 1 (each side rounds the angle and the sine and cosine within an ulp or
    /// two): over random points, the wedges' borders `|ox| = |oy|`, the axes and the corners.
    #[test]
    fn concentric_disk_is_shirley_and_chius_map() {
        let textbook = |u: Vec2| {
            let (ox, oy) = (2.0 * u.x - 1.0, 2.0 * u.y - 1.0);
            if ox == 0.0 && oy == 0.0 {
                return Vec2::zeros();
            }
            let (r, theta) = if ox.abs() > oy.abs() {
                (ox, FRAC_PI_4 * (oy / ox))
            } else {
                (oy, std::f64::consts::FRAC_PI_2 - FRAC_PI_4 * (ox / oy))
            };
            let (s, c) = theta.sin_cos();
            Vec2::new(r * c, r * s)
        };
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let mut points: Vec<Vec2> = (0..200_000)
            .map(|_| Vec2::new(rng.random(), rng.random()))
            .collect();
        for i in 0..=64 {
            let t = i as f64 / 64.0;
            points.extend([
                Vec2::new(t, t),
                Vec2::new(t, 1.0 - t),
                Vec2::new(t, 0.5),
                Vec2::new(0.5, t),
                Vec2::new(t, 0.0),
                Vec2::new(0.0, t),
            ]);
        }
        let mut worst = 0.0f64;
        for u in points {
            let (a, b) = (concentric_disk(u), textbook(u));
            worst = worst.max((a - b).amax());
        }
        assert!(worst <= 4.0 * f64::EPSILON, "largest difference {worst:e}");
    }

    #[test]
    fn gnomonic_rectangle_matches_jacobian_quadrature() {
        let (x0, x1, y0, y1) = (-0.3, 0.5, 0.1, 0.9);
        let exact = GnomonicChart::rect_solid_angle(x0, x1, y0, y1);
        let m = 400;
        let mut sum = 0.0;
        for i in 0..m {
            for j in 0..m {
                let x = x0 + (x1 - x0) * (i as f64 + 0.5) / m as f64;
                let y = y0 + (y1 - y0) * (j as f64 + 0.5) / m as f64;
                sum += GnomonicChart::jacobian(Vec2::new(x, y));
            }
        }
        let quad = sum * (x1 - x0) * (y1 - y0) / (m * m) as f64;
        assert_relative_eq!(exact, quad, max_relative = 1e-5);
        // The whole front hemisphere is 2 pi.
        let big = 1e7;
        assert_relative_eq!(
            GnomonicChart::rect_solid_angle(-big, big, -big, big),
            2.0 * std::f64::consts::PI,
            max_relative = 1e-6
        );
    }

    #[test]
    fn chart_round_trip() {
        let chart = GnomonicChart::new(Vec3::new(0.2, -0.4, 1.0));
        let p = Vec2::new(0.3, -0.7);
        let d = chart.direction(p);
        let q = chart.chart_point(&d).unwrap();
        assert_relative_eq!(p, q, epsilon = 1e-12);
    }
}
