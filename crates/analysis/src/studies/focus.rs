//! Study 3: through-focus curves, astigmatism and the radial ("vertical") blur at best
//! vertical focus (claim 3).
//!
//! For a world point, the sensor is moved through a range of distances and the direct spot's
//! radial and tangential RMS are measured at each (docs/physics.md#spot-statistics). The
//! sensor distance that minimises the radial RMS is the *radial focus* (the paper's vertical
//! focus: the meridional image); the one that minimises the tangential RMS is the *azimuthal
//! focus* (the sagittal image). Their separation is the astigmatism. Spots are measured on an
//! unbounded sensor (same pitch and pixel coordinates, the grid extended far beyond the chip)
//! so that defocused spots are not clipped by the chip's edge.

use super::{Case, Settings, StudyError, cone_virtual_image, direct_spot_in};
use katoptra_optics::math::direction_from_az_el;
use katoptra_optics::{Rig, Vec2};
use katoptra_trace::ImportanceRegion;
use rayon::prelude::*;
use serde::Serialize;

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FocusSample {
    pub sensor_distance_mm: f64,
    /// Object distance from the lens in focus at this sensor distance (mm).
    pub focused_object_distance_mm: f64,
    pub radial_rms_px: f64,
    pub tangential_rms_px: f64,
    pub rms_px: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ThroughFocus {
    pub case: String,
    pub azimuth_deg: f64,
    pub elevation_deg: f64,
    pub distance_mm: f64,
    /// Sorted by sensor distance.
    pub samples: Vec<FocusSample>,
    pub radial_focus: Option<FocusSample>,
    pub azimuthal_focus: Option<FocusSample>,
    /// Axial distance (mm) from the lens to the world point's virtual image in the cone's
    /// tangent plane (the paper's 2-D prediction of the vertical focus); cones only.
    pub predicted_vertical_focus_object_distance_mm: Option<f64>,
    pub rays: u64,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FocusStudy {
    pub curves: Vec<ThroughFocus>,
}

/// Pixels added on every side of the sensor for the studies' unbounded sensor: 200,000
/// (2.2 m at an 11 um pitch). The 20,000 used before left 1.3 % to 1.7 % of the reflected
/// weight of the Figure 2 rig's most defocused through-focus spots (focused at 1.05 f, the
/// sensor 21 f behind the lens) off the grid, so their RMS was a clipped spot's;
/// `tests/studies.rs::the_unbounded_sensor_holds_every_reflected_ray` checks that none
/// misses this one. Only rays that reach the lens unreflected, at grazing slopes, still land
/// beyond it.
pub const UNBOUNDED_PAD_PX: u32 = 200_000;

/// The rig with its pixel grid extended by `pad` pixels on every side (pixel coordinates of
/// the original grid shift by `pad`).
pub fn unbounded(rig: &Rig, pad: u32) -> Rig {
    let mut r = rig.clone();
    let s = &mut r.camera.sensor;
    s.width_px += 2 * pad;
    s.height_px += 2 * pad;
    s.principal_point_px += Vec2::new(pad as f64, pad as f64);
    r
}

/// The direct spot at `sensor_distance`, traced in `region` (built for any sensor distance,
/// so every sample of a curve traces the same directions with the same seed).
fn sample(
    rig: &Rig,
    region: &ImportanceRegion,
    sensor_distance: f64,
    rays: u64,
    seed: u64,
) -> Option<FocusSample> {
    let mut r = rig.clone();
    r.camera.sensor.distance_mm = sensor_distance;
    let s = direct_spot_in(&r, region, rays, seed)?;
    Some(FocusSample {
        sensor_distance_mm: sensor_distance,
        focused_object_distance_mm: r.camera.focused_object_distance_mm(),
        radial_rms_px: s.radial_rms_px,
        tangential_rms_px: s.tangential_rms_px,
        rms_px: s.rms_px,
    })
}

fn argmin<F: Fn(&FocusSample) -> f64>(samples: &[FocusSample], key: F) -> Option<usize> {
    (0..samples.len()).min_by(|&a, &b| key(&samples[a]).total_cmp(&key(&samples[b])))
}

/// Through-focus curve of the direct spot of the world point at (azimuth, elevation,
/// distance): a coarse log-spaced scan of the focused object distance from 1.05 f to 10^7 mm,
/// then a fine scan around each of the two minima.
pub fn through_focus(
    case: &Case,
    az_deg: f64,
    el_deg: f64,
    distance: f64,
    settings: &Settings,
    seed: u64,
) -> Result<ThroughFocus, StudyError> {
    let scene = case.load()?;
    let rig = unbounded(&scene.rig, UNBOUNDED_PAD_PX);
    let f = rig.camera.lens.focal_length_mm;
    let w = direction_from_az_el(az_deg.to_radians(), el_deg.to_radians()) * distance;
    let to_sensor = |object_distance: f64| object_distance * f / (object_distance - f);
    let coarse_n = if settings.quick { 16 } else { 36 };
    let fine_n = if settings.quick { 6 } else { 14 };
    let rays = settings.spot_rays;
    // Only the sensor moves along the curve: one search of the directions that reach the
    // pupil and the lens serves every sample.
    let region = ImportanceRegion::build_for_any_sensor_distance(&rig, &w);
    let mut samples: Vec<FocusSample> = (0..coarse_n)
        .filter_map(|k| {
            let u = 1.05 * f * (1e7 / (1.05 * f)).powf(k as f64 / (coarse_n - 1) as f64);
            sample(&rig, &region, to_sensor(u), rays, seed)
        })
        .collect();
    samples.sort_by(|a, b| a.sensor_distance_mm.total_cmp(&b.sensor_distance_mm));
    // Refine between the neighbours of each minimum.
    let keys: [fn(&FocusSample) -> f64; 2] = [|s| s.radial_rms_px, |s| s.tangential_rms_px];
    for key in keys {
        if let Some(i) = argmin(&samples, key) {
            let lo = samples[i.saturating_sub(1)].sensor_distance_mm;
            let hi = samples[(i + 1).min(samples.len() - 1)].sensor_distance_mm;
            for k in 1..fine_n {
                let s = lo + (hi - lo) * k as f64 / fine_n as f64;
                if let Some(x) = sample(&rig, &region, s, rays, seed) {
                    samples.push(x);
                }
            }
            samples.sort_by(|a, b| a.sensor_distance_mm.total_cmp(&b.sensor_distance_mm));
        }
    }
    let radial_focus = argmin(&samples, |s| s.radial_rms_px).map(|i| samples[i].clone());
    let azimuthal_focus = argmin(&samples, |s| s.tangential_rms_px).map(|i| samples[i].clone());
    let predicted = cone_virtual_image(&rig, &w).map(|p| p.z - rig.camera.lens_z_system);
    Ok(ThroughFocus {
        case: case.name.clone(),
        azimuth_deg: az_deg,
        elevation_deg: el_deg,
        distance_mm: distance,
        samples,
        radial_focus,
        azimuthal_focus,
        predicted_vertical_focus_object_distance_mm: predicted,
        rays,
    })
}

/// Through-focus curves for every case at a few elevations, world points 1 m away.
pub fn run(cases: &[Case], settings: &Settings) -> Result<FocusStudy, StudyError> {
    let elevations: &[f64] = if settings.quick {
        &[8.0]
    } else {
        &[2.0, 8.0, 14.0]
    };
    // The curves at once: each spot's trace is parallel, but its setup and statistics are
    // not, and they overlap with the other curves' work (each curve's numbers are its own
    // seed's, whatever runs beside it; collected in this order).
    let jobs: Vec<(usize, usize, f64)> = (0..cases.len())
        .flat_map(|ci| {
            elevations
                .iter()
                .enumerate()
                .map(move |(ei, &el)| (ci, ei, el))
        })
        .collect();
    let curves = jobs
        .par_iter()
        .map(|&(ci, ei, el)| {
            through_focus(
                &cases[ci],
                30.0,
                el,
                1000.0,
                settings,
                settings.seed_for(3, (ci * 16 + ei) as u64),
            )
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(FocusStudy { curves })
}
