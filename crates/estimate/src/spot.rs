//! Spot statistics (issue #3 item 4; docs/physics.md#spot-statistics).

use katoptra_optics::Vec2;
use katoptra_trace::{PathClass, SpotHit, SpotTrace};
use serde::Serialize;

/// Statistics of the rays of one class that landed on the sensor. All lengths in pixels.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SpotClassStats {
    pub rays: u64,
    /// Collected solid angle (sr) times the path throughput (mirror reflectance).
    pub solid_angle_sr: f64,
    /// Standard error of the solid angle estimate (sr); `None` from fewer than two rays
    /// traced, where the sample variance is undefined (docs/physics.md#spot-statistics).
    pub solid_angle_se_sr: Option<f64>,
    /// Weighted centroid `[x, y]`.
    pub centroid_px: [f64; 2],
    /// Standard error of the centroid (px), by the delta method for a ratio estimator
    /// (Cochran, *Sampling Techniques*, 3rd ed., sec. 6.4): `sqrt(sum w^2 (x - c)^2) / sum w`.
    pub centroid_se_px: [f64; 2],
    /// `sqrt(sum w |p - c|^2 / sum w)`.
    pub rms_px: f64,
    /// RMS along the line from the principal point through the centroid (the image radius:
    /// elevation, the paper's "vertical"), and across it (azimuth).
    pub radial_rms_px: f64,
    pub tangential_rms_px: f64,
    /// `[x_min, y_min, x_max, y_max]`.
    pub bbox_px: [f64; 4],
    /// Radii about the centroid that enclose 50% and 80% of the class's weight.
    pub ee50_px: f64,
    pub ee80_px: f64,
}

/// Per-class statistics of one spot; a class with no rays is `None`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SpotStats {
    pub direct: Option<SpotClassStats>,
    pub ghost: Option<SpotClassStats>,
    pub unreflected: Option<SpotClassStats>,
}

impl SpotStats {
    pub fn class(&self, class: PathClass) -> Option<&SpotClassStats> {
        match class {
            PathClass::Direct => self.direct.as_ref(),
            PathClass::Ghost => self.ghost.as_ref(),
            PathClass::Unreflected => self.unreflected.as_ref(),
            _ => None,
        }
    }
}

/// The smallest radius that encloses `target` of the weight of `radii` (`(radius, weight)`
/// pairs): the radius at which the running sum of the weights, in increasing radius, first
/// reaches `target`, or the largest radius when rounding keeps the sum below it
/// (docs/physics.md#spot-statistics). Found by selection instead of a sort (Hoare's FIND,
/// *Communications of the ACM* 4(7), 1961, with std's `select_nth_unstable_by`): each step
/// splits the window at its middle radius and keeps the side where the sum reaches the
/// target, expected linear time against the sort's `n log n`, which was a sixth of a
/// through-focus scan's time (docs/performance.md, "Changes measured"). `radii` is
/// reordered.
fn enclosed_radius(radii: &mut [(f64, f64)], target: f64) -> f64 {
    let by_radius = |a: &(f64, f64), b: &(f64, f64)| a.0.total_cmp(&b.0);
    let mut window = radii;
    // Weight of the pairs known to lie below the window.
    let mut below = 0.0;
    loop {
        if window.len() <= 16 {
            window.sort_unstable_by(by_radius);
            for &(r, w) in window.iter() {
                below += w;
                if below >= target {
                    return r;
                }
            }
            return window.last().map_or(0.0, |x| x.0);
        }
        let mid = window.len() / 2;
        let (left, pivot, right) =
            std::mem::take(&mut window).select_nth_unstable_by(mid, by_radius);
        let w_left: f64 = left.iter().map(|x| x.1).sum();
        if below + w_left >= target {
            window = left;
            continue;
        }
        below += w_left + pivot.1;
        if below >= target || right.is_empty() {
            return pivot.0;
        }
        window = right;
    }
}

/// Statistics of one class of hits about the principal point `principal_px`; `rays_traced`
/// is the number of rays the hits were drawn from (for the standard errors).
pub fn class_stats(
    hits: &[SpotHit],
    class: PathClass,
    principal_px: Vec2,
    rays_traced: u64,
) -> Option<SpotClassStats> {
    let mut rays = 0u64;
    let mut w_sum = 0.0;
    let mut w2_sum = 0.0;
    let mut sum = Vec2::zeros();
    let mut lo = Vec2::repeat(f64::INFINITY);
    let mut hi = Vec2::repeat(f64::NEG_INFINITY);
    for h in hits.iter().filter(|h| h.class == class) {
        rays += 1;
        w_sum += h.weight;
        w2_sum += h.weight * h.weight;
        sum += h.pixel * h.weight;
        lo = lo.inf(&h.pixel);
        hi = hi.sup(&h.pixel);
    }
    if rays == 0 || w_sum <= 0.0 {
        return None;
    }
    let c = sum / w_sum;
    // Covariance about the centroid (second pass).
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    let mut se2 = Vec2::zeros();
    let mut radii: Vec<(f64, f64)> = Vec::with_capacity(rays as usize);
    for h in hits.iter().filter(|h| h.class == class) {
        let d = h.pixel - c;
        sxx += h.weight * d.x * d.x;
        sxy += h.weight * d.x * d.y;
        syy += h.weight * d.y * d.y;
        se2 += Vec2::new(d.x * d.x, d.y * d.y) * (h.weight * h.weight);
        radii.push((d.norm(), h.weight));
    }
    let (sxx, sxy, syy) = (sxx / w_sum, sxy / w_sum, syy / w_sum);
    // Radial unit vector: from the principal point through the centroid (x axis if they
    // coincide).
    let radial = c - principal_px;
    let r_hat = if radial.norm() > 0.0 {
        radial / radial.norm()
    } else {
        Vec2::x()
    };
    let t_hat = Vec2::new(-r_hat.y, r_hat.x);
    let var_along = |u: Vec2| (u.x * u.x * sxx + 2.0 * u.x * u.y * sxy + u.y * u.y * syy).max(0.0);
    let mut ee = |fraction: f64| enclosed_radius(&mut radii, fraction * w_sum);
    Some(SpotClassStats {
        rays,
        solid_angle_sr: w_sum,
        solid_angle_se_sr: (rays_traced >= 2).then(|| {
            (w2_sum - w_sum * w_sum / rays_traced as f64)
                .max(0.0)
                .sqrt()
        }),
        centroid_px: [c.x, c.y],
        centroid_se_px: [se2.x.sqrt() / w_sum, se2.y.sqrt() / w_sum],
        rms_px: (sxx + syy).max(0.0).sqrt(),
        radial_rms_px: var_along(r_hat).sqrt(),
        tangential_rms_px: var_along(t_hat).sqrt(),
        bbox_px: [lo.x, lo.y, hi.x, hi.y],
        ee50_px: ee(0.5),
        ee80_px: ee(0.8),
    })
}

/// The solid angle (sr, times the throughput, at most 1) a class that none of the
/// `rays_traced` samples reached can still hold, at 95 % confidence: zero hits in `N`
/// samples put the class's sampling probability below `1 - 0.05^(1/N)` (the one-sided
/// Clopper-Pearson bound, about `3 / N`: the "rule of three", Hanley and Lippman-Hand,
/// *JAMA* 249(13), 1983), and its solid angle is at most that probability times the largest
/// weight `1 / p(omega)` a sample can carry (docs/physics.md#spot-statistics). `None`
/// without samples.
pub fn unreached_solid_angle_bound_sr(trace: &SpotTrace) -> Option<f64> {
    (trace.rays_traced > 0).then(|| {
        let p_upper = -(0.05f64.ln() / trace.rays_traced as f64).exp_m1();
        p_upper * trace.region_max_weight_sr
    })
}

/// What is known of a landing class that has no statistics (no ray of it carries light).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum UnmeasuredClass {
    /// `landed` rays of the class reached the sensor but carry no light (throughput 0): its
    /// collected solid angle is exactly 0.
    Dark { landed: u64 },
    /// None of the `rays_traced` rays reached the sensor in the class: its solid angle is
    /// unresolved, below `upper_95_sr` at 95 % confidence
    /// ([`unreached_solid_angle_bound_sr`]; `None` without samples).
    Unreached {
        rays_traced: u64,
        upper_95_sr: Option<f64>,
    },
}

/// What is known of `class` in `trace` when [`spot_class_stats`] gives no statistics for it:
/// the one place the spot table, the spot JSON and the sweep's metrics tell a dark class
/// from an unreached one.
pub fn unmeasured_class(trace: &SpotTrace, class: PathClass) -> UnmeasuredClass {
    match trace.counts.rays_of(class) {
        0 => UnmeasuredClass::Unreached {
            rays_traced: trace.rays_traced,
            upper_95_sr: unreached_solid_angle_bound_sr(trace),
        },
        landed => UnmeasuredClass::Dark { landed },
    }
}

/// Statistics of one landing class of a traced spot (for a study that needs one class, it
/// skips the others' passes and sorts).
pub fn spot_class_stats(
    trace: &SpotTrace,
    class: PathClass,
    principal_px: Vec2,
) -> Option<SpotClassStats> {
    class_stats(&trace.hits, class, principal_px, trace.rays_traced)
}

/// Statistics of every landing class of a traced spot.
pub fn spot_stats(trace: &SpotTrace, principal_px: Vec2) -> SpotStats {
    SpotStats {
        direct: spot_class_stats(trace, PathClass::Direct, principal_px),
        ghost: spot_class_stats(trace, PathClass::Ghost, principal_px),
        unreflected: spot_class_stats(trace, PathClass::Unreflected, principal_px),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// The selection gives the radius of the sort-and-scan definition. Weights are small
    /// integers, so that every partial sum is exact and the two orders of summation give the
    /// same sums; radii repeat (ties); the targets include 0, each partial sum and beyond the
    /// total (the largest radius).
    #[test]
    fn enclosed_radius_is_the_sorted_scan() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        for case in 0..400 {
            let n = 1 + case % 97 + (case / 97) * 300;
            let pairs: Vec<(f64, f64)> = (0..n)
                .map(|_| {
                    (
                        f64::from(rng.random_range(0..(1 + n as u32 / 3))) * 0.25,
                        f64::from(rng.random_range(0..5u32)),
                    )
                })
                .collect();
            let mut sorted = pairs.clone();
            sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
            let scan = |target: f64| {
                let mut acc = 0.0;
                for &(r, w) in &sorted {
                    acc += w;
                    if acc >= target {
                        return r;
                    }
                }
                sorted.last().map_or(0.0, |x| x.0)
            };
            let total: f64 = pairs.iter().map(|p| p.1).sum();
            let mut targets = vec![0.0, 0.5 * total, 0.8 * total, total, total + 1.0];
            targets.extend((0..20).map(|k| f64::from(k) * total / 19.0));
            for target in targets {
                let mut work = pairs.clone();
                assert_eq!(
                    enclosed_radius(&mut work, target),
                    scan(target),
                    "case {case}, {n} pairs, target {target}"
                );
            }
        }
    }

    #[test]
    fn uniform_ring_statistics_have_closed_forms() {
        // Hits on a circle of radius 2 about (110, 100), principal point at the origin:
        // centroid at the centre, RMS radius 2, radial and tangential RMS sqrt(2) each.
        let n = 3600u64;
        let hits: Vec<SpotHit> = (0..n)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / n as f64;
                SpotHit {
                    pixel: Vec2::new(110.0 + 2.0 * a.cos(), 100.0 + 2.0 * a.sin()),
                    weight: 1e-9,
                    class: PathClass::Direct,
                }
            })
            .collect();
        let s = class_stats(&hits, PathClass::Direct, Vec2::zeros(), n).unwrap();
        assert_relative_eq!(s.centroid_px[0], 110.0, epsilon = 1e-9);
        assert_relative_eq!(s.rms_px, 2.0, epsilon = 1e-9);
        assert_relative_eq!(s.radial_rms_px, 2.0_f64.sqrt(), epsilon = 1e-9);
        assert_relative_eq!(s.tangential_rms_px, 2.0_f64.sqrt(), epsilon = 1e-9);
        assert_relative_eq!(s.ee50_px, 2.0, epsilon = 1e-9);
        assert_relative_eq!(s.solid_angle_sr, 3600e-9, epsilon = 1e-15);
        assert!(class_stats(&hits, PathClass::Ghost, Vec2::zeros(), n).is_none());
    }

    #[test]
    fn radial_and_tangential_split_a_line_spot() {
        // A spot elongated along the radius from the principal point (a line along x at
        // y = 0, right of the centre): all RMS is radial.
        let hits: Vec<SpotHit> = (0..101)
            .map(|i| SpotHit {
                pixel: Vec2::new(200.0 + (i as f64 - 50.0) * 0.1, 0.0),
                weight: 1.0,
                class: PathClass::Ghost,
            })
            .collect();
        let s = class_stats(&hits, PathClass::Ghost, Vec2::zeros(), 101).unwrap();
        assert!(s.tangential_rms_px < 1e-12);
        assert_relative_eq!(s.radial_rms_px, s.rms_px, epsilon = 1e-12);
    }
}
