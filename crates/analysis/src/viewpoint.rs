//! The least-squares viewpoint of a set of rays: the point closest to all of their lines.
//!
//! A single-viewpoint camera's world-side rays all pass through one point; a non-single-
//! viewpoint camera's do not, and how far they miss is its *viewpoint spread*. For lines
//! `o_i + t d_i` (unit `d_i`) with weights `w_i`, the point `p` minimising
//!
//! ```text
//! E(p) = sum_i w_i |(I - d_i d_i^T)(p - o_i)|^2
//! ```
//!
//! (the weighted sum of squared perpendicular distances) solves the 3x3 normal equations
//!
//! ```text
//! (sum_i w_i P_i) p = sum_i w_i P_i o_i,     P_i = I - d_i d_i^T
//! ```
//!
//! because `P_i` is a symmetric projector (`P_i^2 = P_i`). See J. Traa, "Least-Squares
//! Intersection of Lines", University of Illinois at Urbana-Champaign, 2013. The matrix
//! `A = sum w_i P_i` is singular exactly when all directions are parallel: `A / sum w_i` has
//! trace 2 and eigenvalues in [0, 1], and its smallest eigenvalue is (to second order) the
//! weighted mean of `sin^2` of the directions' deviations from the common direction in the
//! direction of least spread. Below [`PARALLEL_EIGENVALUE`] there is no finite viewpoint (an
//! object-space telecentric, i.e. orthographic, system): [`fit_lines`] then reports the
//! spread of the directions instead.

use katoptra_optics::Vec3;
use nalgebra::{Matrix3, SymmetricEigen};
use serde::Serialize;

/// Smallest eigenvalue of `sum w P / sum w` below which the lines count as parallel: an RMS
/// angular spread of about 1e-5 rad (2 arcseconds) in the least-spread direction.
pub const PARALLEL_EIGENVALUE: f64 = 1e-10;

/// A line `origin + t dir` with a weight.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WeightedLine {
    pub origin: Vec3,
    /// Need not be normalised (it is normalised here); must be non-zero.
    pub dir: Vec3,
    /// Non-negative; lines of weight 0 are ignored.
    pub weight: f64,
}

impl WeightedLine {
    pub fn new(origin: Vec3, dir: Vec3, weight: f64) -> Self {
        Self {
            origin,
            dir,
            weight,
        }
    }

    /// Perpendicular distance of `p` from the line.
    pub fn distance(&self, p: &Vec3) -> f64 {
        let d = self.dir.normalize();
        let v = p - self.origin;
        (v - d * d.dot(&v)).norm()
    }
}

/// The least-squares point of a set of lines and how far they pass from it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ViewpointPoint {
    /// The point closest to all lines in the least-squares sense (mm, the lines' frame).
    pub point_mm: [f64; 3],
    /// Weighted RMS perpendicular distance of the lines from the point (mm).
    pub rms_mm: f64,
    /// Largest perpendicular distance of a line (of non-zero weight) from the point (mm).
    pub max_mm: f64,
    /// Smallest eigenvalue of `sum w P / sum w` (dimensionless, in [0, 1]): how far the
    /// problem is from the all-parallel degeneracy.
    pub min_eigenvalue: f64,
}

/// What [`fit_lines`] found.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ViewpointFit {
    /// A finite least-squares point.
    Point { lines: usize, fit: ViewpointPoint },
    /// The lines are parallel (within [`PARALLEL_EIGENVALUE`]): no finite viewpoint. The
    /// weighted RMS angle between the directions and their weighted mean direction (deg).
    Parallel {
        lines: usize,
        direction_spread_deg: f64,
    },
    /// Fewer than two lines of positive weight (or invalid input): nothing to fit.
    TooFew { lines: usize },
}

impl ViewpointFit {
    pub fn lines(&self) -> usize {
        match *self {
            ViewpointFit::Point { lines, .. }
            | ViewpointFit::Parallel { lines, .. }
            | ViewpointFit::TooFew { lines } => lines,
        }
    }
}

/// The least-squares point of `lines` (see the module docs). Lines with a non-finite or
/// non-positive weight, a zero or non-finite direction or a non-finite origin are skipped.
///
/// `lines` is walked several times (the mean origin, the normal equations, the residuals) and
/// never copied, so a fit of `n` lines needs no memory beyond the lines themselves; any
/// iterator that can be cloned serves, e.g. the lines of several chunks in turn
/// (`chunks.iter().flatten()`).
pub fn fit_lines<'a, I>(lines: I) -> ViewpointFit
where
    I: IntoIterator<Item = &'a WeightedLine>,
    I::IntoIter: Clone,
{
    let lines = lines.into_iter();
    let usable = lines
        .filter(|l| {
            l.weight.is_finite()
                && l.weight > 0.0
                && l.origin.iter().all(|x| x.is_finite())
                && l.dir.iter().all(|x| x.is_finite())
                && l.dir.norm() > 0.0
        })
        .map(|l| (l.origin, l.dir.normalize(), l.weight));
    let n = usable.clone().count();
    if n < 2 {
        return ViewpointFit::TooFew { lines: n };
    }
    let w_sum: f64 = usable.clone().map(|l| l.2).sum();
    // Work relative to the weighted mean origin: the normal equations are then well scaled
    // whatever the lines' distance from the frame's origin.
    let centre = usable.clone().map(|(o, _, w)| o * w).sum::<Vec3>() / w_sum;
    let mut a = Matrix3::zeros();
    let mut b = Vec3::zeros();
    for (o, d, w) in usable.clone() {
        let p = Matrix3::identity() - d * d.transpose();
        a += p * w;
        b += p * (o - centre) * w;
    }
    let a_norm = a / w_sum;
    let eigen = SymmetricEigen::new(a_norm);
    let min_eigenvalue = eigen.eigenvalues.min().max(0.0);
    if min_eigenvalue < PARALLEL_EIGENVALUE {
        // Mean direction: the eigenvector of sum w d d^T = W I - A with the largest
        // eigenvalue, i.e. of A with the smallest, oriented along the majority.
        let k = eigen.eigenvalues.imin();
        let mut mean = eigen.eigenvectors.column(k).into_owned();
        let along: f64 = usable.clone().map(|(_, d, w)| w * d.dot(&mean)).sum();
        if along < 0.0 {
            mean = -mean;
        }
        let spread2 = usable
            .clone()
            .map(|(_, d, w)| w * d.cross(&mean).norm().atan2(d.dot(&mean)).powi(2))
            .sum::<f64>()
            / w_sum;
        return ViewpointFit::Parallel {
            lines: n,
            direction_spread_deg: spread2.sqrt().to_degrees(),
        };
    }
    let Some(q) = a.cholesky().map(|c| c.solve(&b)) else {
        return ViewpointFit::TooFew { lines: n };
    };
    let point = q + centre;
    let mut sum2 = 0.0;
    let mut max: f64 = 0.0;
    for (o, d, w) in usable {
        let v = point - o;
        let r = v - d * d.dot(&v);
        let r2 = r.norm_squared();
        sum2 += w * r2;
        max = max.max(r2.sqrt());
    }
    let clean = |x: f64| x + 0.0;
    ViewpointFit::Point {
        lines: n,
        fit: ViewpointPoint {
            point_mm: [clean(point.x), clean(point.y), clean(point.z)],
            rms_mm: (sum2 / w_sum).max(0.0).sqrt(),
            max_mm: max,
            min_eigenvalue,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use std::f64::consts::{PI, TAU};

    fn point(fit: &ViewpointFit) -> &ViewpointPoint {
        match fit {
            ViewpointFit::Point { fit, .. } => fit,
            other => panic!("expected a point, got {other:?}"),
        }
    }

    #[test]
    fn lines_through_one_point_meet_there_with_zero_rms() {
        let c = Vec3::new(1.5, -2.0, 30.0);
        let lines: Vec<WeightedLine> = (0..40)
            .map(|i| {
                let a = 0.37 * i as f64;
                let d = Vec3::new(a.cos(), a.sin(), 0.3 + 0.05 * i as f64);
                // Origins anywhere along each line, far from the point.
                WeightedLine::new(c - d * (10.0 + i as f64), d, 1.0 + (i % 3) as f64)
            })
            .collect();
        let fit = fit_lines(&lines);
        let p = point(&fit);
        assert_eq!(fit.lines(), 40);
        for k in 0..3 {
            assert_relative_eq!(p.point_mm[k], c[k], epsilon = 1e-9);
        }
        assert!(p.rms_mm < 1e-9 && p.max_mm < 1e-9, "{p:?}");
    }

    #[test]
    fn lines_tangent_to_a_circle_are_at_its_radius_from_its_centre() {
        // Tangents to the circle of radius R in the plane z = 0: every one is R from the
        // centre, and any point off the centre is nearer some and farther from others, with
        // a larger sum of squares: the least-squares point is the centre, RMS = max = R.
        let r = 2.5;
        let n = 12;
        let lines: Vec<WeightedLine> = (0..n)
            .map(|i| {
                let a = TAU * i as f64 / n as f64;
                WeightedLine::new(
                    Vec3::new(r * a.cos(), r * a.sin(), 0.0),
                    Vec3::new(-a.sin(), a.cos(), 0.0),
                    1.0,
                )
            })
            .collect();
        let fit = fit_lines(&lines);
        let p = point(&fit);
        for k in 0..3 {
            assert!(p.point_mm[k].abs() < 1e-12, "{p:?}");
        }
        assert_relative_eq!(p.rms_mm, r, epsilon = 1e-12);
        assert_relative_eq!(p.max_mm, r, epsilon = 1e-12);
    }

    #[test]
    fn two_skew_lines_split_their_common_perpendicular_by_weight() {
        // x axis at z = 0 (weight w1) and a line along y at z = 1 (weight w2):
        // E = w1 (y^2 + z^2) + w2 (x^2 + (z - 1)^2), minimised at (0, 0, w2 / (w1 + w2)).
        let (w1, w2) = (1.0, 3.0);
        let lines = [
            WeightedLine::new(Vec3::new(5.0, 0.0, 0.0), Vec3::x(), w1),
            WeightedLine::new(Vec3::new(0.0, -7.0, 1.0), Vec3::y() * 2.0, w2),
        ];
        let p = point(&fit_lines(&lines)).clone();
        let z = w2 / (w1 + w2);
        assert_relative_eq!(p.point_mm[2], z, epsilon = 1e-12);
        assert!(p.point_mm[0].abs() < 1e-12 && p.point_mm[1].abs() < 1e-12);
        let rms = ((w1 * z * z + w2 * (1.0 - z) * (1.0 - z)) / (w1 + w2)).sqrt();
        assert_relative_eq!(p.rms_mm, rms, epsilon = 1e-12);
        assert_relative_eq!(p.max_mm, z, epsilon = 1e-12);
    }

    #[test]
    fn parallel_lines_report_their_direction_spread() {
        let d = Vec3::new(0.0, 0.0, -1.0);
        let lines: Vec<WeightedLine> = (0..9)
            .map(|i| WeightedLine::new(Vec3::new(i as f64, (i * i) as f64, 3.0), d, 1.0))
            .collect();
        match fit_lines(&lines) {
            ViewpointFit::Parallel {
                lines,
                direction_spread_deg,
            } => {
                assert_eq!(lines, 9);
                assert!(direction_spread_deg < 1e-9, "{direction_spread_deg}");
            }
            other => panic!("expected parallel, got {other:?}"),
        }
        // Two directions 1e-7 rad apart on either side of the mean: spread 0.5e-7 rad,
        // still "parallel" (eigenvalue ~ 2.5e-15).
        let e = 1e-7;
        let lines = [
            WeightedLine::new(Vec3::zeros(), Vec3::new(e / 2.0, 0.0, 1.0), 1.0),
            WeightedLine::new(Vec3::x(), Vec3::new(-e / 2.0, 0.0, 1.0), 1.0),
        ];
        match fit_lines(&lines) {
            ViewpointFit::Parallel {
                direction_spread_deg,
                ..
            } => assert_relative_eq!(
                direction_spread_deg,
                (e / 2.0).to_degrees(),
                max_relative = 1e-6
            ),
            other => panic!("expected parallel, got {other:?}"),
        }
    }

    #[test]
    fn too_few_and_invalid_lines_are_reported() {
        assert_eq!(fit_lines(&[]), ViewpointFit::TooFew { lines: 0 });
        let one = WeightedLine::new(Vec3::zeros(), Vec3::z(), 1.0);
        assert_eq!(fit_lines(&[one]), ViewpointFit::TooFew { lines: 1 });
        let bad = [
            one,
            WeightedLine::new(Vec3::zeros(), Vec3::zeros(), 1.0),
            WeightedLine::new(Vec3::zeros(), Vec3::x(), 0.0),
            WeightedLine::new(Vec3::new(f64::NAN, 0.0, 0.0), Vec3::x(), 1.0),
        ];
        assert_eq!(fit_lines(&bad), ViewpointFit::TooFew { lines: 1 });
    }

    /// The cone with the pupil centre P = (0, 0, -e) on its axis, a distance e from the tip
    /// toward the camera; the cone (half-angle beta, tip at the origin, opening toward +z)
    /// has the outward normal n(phi) = (cos b cos phi, cos b sin phi, -sin b) on the
    /// generator at azimuth phi. A chief ray leaving P at angle theta from the axis toward
    /// azimuth phi meets the generator at M = P + t d, t = e sin b / sin(b - theta), and
    /// reflects into the world ray (M, d - 2 (d.n) n).
    ///
    /// Every such world line passes through the reflection of P in the tangent plane,
    /// P' = P - 2 (P.n) n = (-e sin 2b cos phi, -e sin 2b sin phi, -e cos 2b): the viewpoint
    /// locus is the circle of radius rho = e sin 2b at z0 = -e cos 2b (Baker and Nayar), P'
    /// on the side opposite the mirror point. The world ray lies in the meridional plane of
    /// phi and has elevation eps = 2b - 90 deg - theta.
    ///
    /// For a point (0, 0, z) on the axis the distance from the line is, in that plane (u
    /// radial toward phi, z axial; P' at u = -rho, direction (cos eps, -sin eps)),
    /// |rho sin eps + (z - z0) cos eps|. With the azimuths a symmetric set the least-squares
    /// point is on the axis; for K lines with elevations eps_k, setting the derivative to zero:
    ///
    ///   z* = z0 - rho S_sc / S_cc,   RMS^2 = rho^2 (S_ss - S_sc^2 / S_cc) / K,
    ///
    /// where S_sc = sum sin eps cos eps, S_cc = sum cos^2 eps, S_ss = sum sin^2 eps. Lines of a
    /// single elevation all pass through (0, 0, z0 - rho tan eps): RMS 0.
    fn cone_chief_lines(e: f64, beta: f64, thetas: &[f64], n_az: usize) -> Vec<WeightedLine> {
        let p = Vec3::new(0.0, 0.0, -e);
        let mut lines = Vec::new();
        for &theta in thetas {
            for j in 0..n_az {
                let phi = TAU * j as f64 / n_az as f64 + 0.1;
                let d = Vec3::new(
                    theta.sin() * phi.cos(),
                    theta.sin() * phi.sin(),
                    theta.cos(),
                );
                let t = e * beta.sin() / (beta - theta).sin();
                let m = p + d * t;
                let n = Vec3::new(beta.cos() * phi.cos(), beta.cos() * phi.sin(), -beta.sin());
                let r = d - n * (2.0 * d.dot(&n));
                lines.push(WeightedLine::new(m, r, 1.0));
            }
        }
        lines
    }

    fn cone_closed_form(e: f64, beta: f64, thetas: &[f64]) -> (f64, f64) {
        let rho = e * (2.0 * beta).sin();
        let z0 = -e * (2.0 * beta).cos();
        let (mut ssc, mut scc, mut sss) = (0.0, 0.0, 0.0);
        for &theta in thetas {
            let eps = 2.0 * beta - PI / 2.0 - theta;
            ssc += eps.sin() * eps.cos();
            scc += eps.cos() * eps.cos();
            sss += eps.sin() * eps.sin();
        }
        let k = thetas.len() as f64;
        (
            z0 - rho * ssc / scc,
            rho * ((sss - ssc * ssc / scc) / k).max(0.0).sqrt(),
        )
    }

    #[test]
    fn cone_with_displaced_pupil_matches_the_circle_closed_form() {
        let beta = 53.3_f64.to_radians();
        let e = 6.0;
        let thetas: Vec<f64> = (1..=8).map(|k| (2.5 * k as f64).to_radians()).collect();
        let lines = cone_chief_lines(e, beta, &thetas, 12);
        // Every world line passes through its point of the circle.
        let rho = e * (2.0 * beta).sin();
        let z0 = -e * (2.0 * beta).cos();
        for (i, l) in lines.iter().enumerate() {
            let phi = TAU * (i % 12) as f64 / 12.0 + 0.1;
            let on_circle = Vec3::new(-rho * phi.cos(), -rho * phi.sin(), z0);
            assert!(l.distance(&on_circle) < 1e-12, "line {i}");
        }
        let p = point(&fit_lines(&lines)).clone();
        let (z_star, rms) = cone_closed_form(e, beta, &thetas);
        assert!(
            p.point_mm[0].abs() < 1e-10 && p.point_mm[1].abs() < 1e-10,
            "{p:?}"
        );
        assert_relative_eq!(p.point_mm[2], z_star, max_relative = 1e-10);
        assert_relative_eq!(p.rms_mm, rms, max_relative = 1e-10);
        // RMS scales with e (the whole figure does).
        let p2 = point(&fit_lines(&cone_chief_lines(2.0 * e, beta, &thetas, 12))).clone();
        assert_relative_eq!(p2.rms_mm, 2.0 * rms, max_relative = 1e-10);
    }

    #[test]
    fn cone_lines_of_one_elevation_meet_on_the_axis() {
        let beta = 53.3_f64.to_radians();
        let e = 4.0;
        let theta = 10.0_f64.to_radians();
        let p = point(&fit_lines(&cone_chief_lines(e, beta, &[theta], 7))).clone();
        let rho = e * (2.0 * beta).sin();
        let z0 = -e * (2.0 * beta).cos();
        let eps = 2.0 * beta - PI / 2.0 - theta;
        assert!(p.rms_mm < 1e-10, "{p:?}");
        assert_relative_eq!(p.point_mm[2], z0 - rho * eps.tan(), max_relative = 1e-10);
    }
}
