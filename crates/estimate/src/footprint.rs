//! Footprint statistics: the world directions one sensor point sees (issue #3 item 5).

use katoptra_optics::math::{azimuth, elevation, wrap_angle};
use katoptra_trace::{FootprintTrace, PathClass};
use serde::Serialize;

/// Summary of one angle's distribution (degrees).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AngleStats {
    pub mean: f64,
    /// Circular mean (degrees in (-180, 180]): meaningful where the values wrap.
    pub circular_mean: f64,
    pub q05: f64,
    pub q10: f64,
    pub q50: f64,
    pub q90: f64,
    pub q95: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FootprintClassStats {
    pub rays: u64,
    /// Fraction of the rays traced.
    pub fraction: f64,
    /// World azimuth minus the pixel's image azimuth, wrapped to (-180, 180]; `None` for
    /// the blocked class (no world direction).
    pub azimuth_offset_deg: Option<AngleStats>,
    pub elevation_deg: Option<AngleStats>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FootprintStats {
    pub rays_traced: u64,
    pub direct: FootprintClassStats,
    pub ghost: FootprintClassStats,
    pub unreflected: FootprintClassStats,
    pub blocked: FootprintClassStats,
    pub missed: FootprintClassStats,
}

/// Quantile by linear interpolation between order statistics (Hyndman and Fan 1996,
/// definition 7, the default of R and numpy). `sorted` must be sorted and non-empty.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    let (lo, hi, frac) = quantile_ranks(sorted.len(), q);
    interpolate(sorted[lo], sorted[hi], frac)
}

/// The two order statistics (0-based ranks) definition 7 interpolates between for `n`
/// values, and the weight of the upper one.
fn quantile_ranks(n: usize, q: f64) -> (usize, usize, f64) {
    let h = (n - 1) as f64 * q;
    let lo = h.floor() as usize;
    (lo, (lo + 1).min(n - 1), h - lo as f64)
}

fn interpolate(lower: f64, upper: f64, frac: f64) -> f64 {
    lower + frac * (upper - lower)
}

/// [`quantile`] at each of `qs` (in [0, 1]; fastest ascending) of `values`, which need not
/// be sorted and are reordered, by selection instead of a sort (Hoare's FIND,
/// *Communications of the ACM* 4(7), 1961, with std's `select_nth_unstable_by`): each rank
/// is selected in the part of the slice above the previous one, and the next rank up is
/// the minimum of what lies above it. The same bits as `quantile` over the values sorted by
/// `f64::total_cmp`: an order statistic of a total order is one value, whichever
/// algorithm finds it. Expected linear time; the sort was 40 % of `footprint_stats`
/// (docs/performance.md, "Changes measured"). `values` must be non-empty.
pub fn quantiles<const N: usize>(values: &mut [f64], qs: [f64; N]) -> [f64; N] {
    let n = values.len();
    // When `fixed > 0`, rank `fixed - 1` holds its order statistic and `values[fixed..]`
    // exactly the values ranked above it.
    let mut fixed = 0;
    qs.map(|q| {
        let (lo, hi, frac) = quantile_ranks(n, q);
        if lo + 1 != fixed {
            if lo + 1 < fixed {
                // Below the last rank selected (`qs` not ascending): select afresh.
                fixed = 0;
            }
            values[fixed..].select_nth_unstable_by(lo - fixed, f64::total_cmp);
            fixed = lo + 1;
        }
        let upper = if hi > lo {
            // `values[lo + 1..]` holds exactly the values ranked above `lo`.
            values[lo + 1..]
                .iter()
                .copied()
                .min_by(f64::total_cmp)
                .unwrap_or(values[lo])
        } else {
            values[lo]
        };
        interpolate(values[lo], upper, frac)
    })
}

/// Statistics of angles in degrees; `None` when empty.
pub fn angle_stats(mut values_deg: Vec<f64>) -> Option<AngleStats> {
    if values_deg.is_empty() {
        return None;
    }
    let n = values_deg.len() as f64;
    let mean = values_deg.iter().sum::<f64>() / n;
    let (s, c) = values_deg.iter().fold((0.0, 0.0), |(s, c), v| {
        let r = v.to_radians();
        (s + r.sin(), c + r.cos())
    });
    let circular_mean = if s == 0.0 && c == 0.0 {
        0.0
    } else {
        s.atan2(c).to_degrees()
    };
    let [q05, q10, q50, q90, q95] = quantiles(&mut values_deg, [0.05, 0.10, 0.50, 0.90, 0.95]);
    Some(AngleStats {
        mean,
        circular_mean,
        q05,
        q10,
        q50,
        q90,
        q95,
    })
}

/// The fraction of `trace`'s rays that end in `class` (0 when none were traced).
pub fn class_fraction(trace: &FootprintTrace, class: PathClass) -> f64 {
    if trace.rays_traced > 0 {
        trace.counts.rays_of(class) as f64 / trace.rays_traced as f64
    } else {
        0.0
    }
}

/// The world directions of `trace`'s samples of `class`, in sample order, in degrees: the
/// azimuth minus the pixel's image azimuth, wrapped to (-180, 180], and the elevation
/// (BRIEF's conventions). Empty for the classes without a world direction (blocked,
/// missed).
pub fn class_directions_deg(trace: &FootprintTrace, class: PathClass) -> Vec<(f64, f64)> {
    if !matches!(
        class,
        PathClass::Direct | PathClass::Ghost | PathClass::Unreflected
    ) {
        return Vec::new();
    }
    // Sized by the class's count, so that it is not grown (and copied) as it fills.
    let mut directions = Vec::with_capacity(trace.counts.rays_of(class) as usize);
    directions.extend(
        trace
            .samples
            .iter()
            .filter(|s| s.fate.class() == class)
            .map(|s| {
                let w = s.world_ray.dir;
                (
                    wrap_angle(azimuth(&w) - trace.image_azimuth).to_degrees(),
                    elevation(&w).to_degrees(),
                )
            }),
    );
    directions
}

fn class_stats(trace: &FootprintTrace, class: PathClass) -> FootprintClassStats {
    let (az, el): (Vec<f64>, Vec<f64>) = class_directions_deg(trace, class).into_iter().unzip();
    FootprintClassStats {
        rays: trace.counts.rays_of(class),
        fraction: class_fraction(trace, class),
        azimuth_offset_deg: angle_stats(az),
        elevation_deg: angle_stats(el),
    }
}

pub fn footprint_stats(trace: &FootprintTrace) -> FootprintStats {
    FootprintStats {
        rays_traced: trace.rays_traced,
        direct: class_stats(trace, PathClass::Direct),
        ghost: class_stats(trace, PathClass::Ghost),
        unreflected: class_stats(trace, PathClass::Unreflected),
        blocked: class_stats(trace, PathClass::Blocked),
        missed: class_stats(trace, PathClass::Missed),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_match_numpy_default() {
        let v: Vec<f64> = (1..=10).map(|i| i as f64).collect();
        // numpy.quantile(range(1, 11), 0.05) = 1.45, 0.5 -> 5.5, 0.95 -> 9.55
        assert!((quantile(&v, 0.05) - 1.45).abs() < 1e-12);
        assert!((quantile(&v, 0.5) - 5.5).abs() < 1e-12);
        assert!((quantile(&v, 0.95) - 9.55).abs() < 1e-12);
    }

    /// Selection gives the bits of the sort: sets of 1 to 2,000 values with many ties,
    /// both zeros and infinities, at quantiles ascending, repeated, out of order and at the
    /// ends. Fails when the next rank up is taken from the wrong part of the slice or when
    /// an out-of-order quantile reuses the last selection.
    #[test]
    fn selected_quantiles_are_the_sorted_ones() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(5);
        let qs = [
            0.0, 0.05, 0.05, 0.1, 0.37, 0.5, 0.9, 0.95, 1.0, 0.2, 0.999, 0.0,
        ];
        for case in 0..300 {
            let n = 1 + case % 50 + (case / 50) * 400;
            let values: Vec<f64> = (0..n)
                .map(|_| match rng.random_range(0..20u32) {
                    0 => 0.0,
                    1 => -0.0,
                    2 => f64::INFINITY,
                    3 => f64::NEG_INFINITY,
                    k => f64::from(rng.random_range(0..(1 + n as u32 / 4))) * 0.5 - f64::from(k),
                })
                .collect();
            let mut sorted = values.clone();
            sorted.sort_by(f64::total_cmp);
            let mut scratch = values.clone();
            let got = quantiles(&mut scratch, qs);
            for (q, g) in qs.iter().zip(got) {
                let want = quantile(&sorted, *q);
                assert_eq!(
                    g.to_bits(),
                    want.to_bits(),
                    "n {n}, q {q}: selected {g}, sorted {want}"
                );
            }
        }
    }

    #[test]
    fn circular_mean_handles_wrap() {
        let s = angle_stats(vec![179.0, -179.0, 178.0, -178.0]).unwrap();
        assert!((s.circular_mean.abs() - 180.0).abs() < 1e-9);
        assert!(s.mean.abs() < 1e-9);
    }
}
