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
    let h = (sorted.len() - 1) as f64 * q;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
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
    values_deg.sort_by(f64::total_cmp);
    Some(AngleStats {
        mean,
        circular_mean,
        q05: quantile(&values_deg, 0.05),
        q10: quantile(&values_deg, 0.10),
        q50: quantile(&values_deg, 0.50),
        q90: quantile(&values_deg, 0.90),
        q95: quantile(&values_deg, 0.95),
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
        })
        .collect()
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

    #[test]
    fn circular_mean_handles_wrap() {
        let s = angle_stats(vec![179.0, -179.0, 178.0, -178.0]).unwrap();
        assert!((s.circular_mean.abs() - 180.0).abs() < 1e-9);
        assert!(s.mean.abs() < 1e-9);
    }
}
