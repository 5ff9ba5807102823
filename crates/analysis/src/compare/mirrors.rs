//! The mirror comparison (docs/compare.md#the-mirrors): each rig as built, on its own sensor
//! and lens, at one best focus for world points at `distance_mm`.
//!
//! Per rig:
//! - **best focus**: the camera focus (`camera.focus_distance_mm`) minimising the mean direct
//!   spot RMS over the sampled elevations (azimuth 0, `distance_mm` away), by a log-spaced scan
//!   of the focused distance from 1.05 f to 10^6 mm and a golden-section refinement between the
//!   best scan point's neighbours; spots on an unbounded sensor (`studies::focus::unbounded`)
//!   and, for one elevation, the same rays at every focus (one importance region and seed), so
//!   that the objective is smooth.
//! - **blur against elevation** at that focus: radial and tangential RMS (px), converted to
//!   degrees with the rig's own pixels per degree (from the fitted pixel-to-direction model),
//!   EE80; the **ghost ratio** (ghost over direct collected solid angle landing on the chip);
//!   the **collected solid angle** (brightness of a point source) and the effective aperture
//!   area `Omega D^2`.
//! - **viewpoint locus**: `studies::single_viewpoint::viewpoint` (9 x 7 pixel grid; chief
//!   rays, and pupil bundles); the locus size is the chief rays' RMS distance from their
//!   least-squares point, or the bundles' when chief rays cannot leave (pupil at the tip).
//! - **field of view**: from the fitted model (`unwarp::fit_model`, world at infinity): the
//!   elevations seen at every azimuth (inside the sensor's inscribed circle, or the whole
//!   mirror when its rim images inside it) and at some azimuth (to the corners).
//! - **vertical resolution**: `studies::resolution` (pixels per degree down the image's
//!   vertical axis); **pixels per steradian** against elevation from the model's Jacobian.
//! - **images**: the omni image (renderer, total layer) and a panorama unwarped with the
//!   fitted model, every rig on the same panorama grid.

use super::{COMPARE_STUDY, CompareSettings, golden_min, slug};
use crate::studies::focus::{UNBOUNDED_PAD_PX, unbounded};
use crate::studies::resolution::{self, ResolutionStudy};
use crate::studies::single_viewpoint::{ViewpointRow, viewpoint};
use crate::studies::{Case, StudyError, direct_spot_in};
use crate::unwarp::{
    FitOptions, ImageGeometry, OmniImage, PaperFocal, PaperModel, RgbImage, StudyImage,
    UnwarpModel, View, fit_model, unwarp,
};
use crate::viewpoint::ViewpointFit;
use katoptra_estimate::film::{Layer, render};
use katoptra_estimate::spot_stats;
use katoptra_optics::math::direction_from_az_el;
use katoptra_optics::mirror::QuadricKind;
use katoptra_optics::{EntrancePupil, MirrorShape, Rig, Vec2, Vec3};
use katoptra_trace::forward::trace_spot_in;
use katoptra_trace::render::{PixelWindow, RenderSettings, resampled_sensor};
use katoptra_trace::{ImportanceRegion, PathClass};
use rayon::prelude::*;
use serde::Serialize;

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BestFocus {
    /// Object distance from the lens in focus (mm) and the sensor distance it gives.
    pub focus_distance_mm: f64,
    pub sensor_distance_mm: f64,
    /// The `--set` override that reproduces it.
    pub focus_override: String,
    /// Mean direct spot RMS over the sampled elevations at this focus (px; the objective).
    pub mean_rms_px: f64,
    pub evaluations: usize,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BlurSample {
    pub elevation_deg: f64,
    pub azimuth_deg: f64,
    pub point_mm: [f64; 3],
    pub rms_px: Option<f64>,
    pub radial_rms_px: Option<f64>,
    pub tangential_rms_px: Option<f64>,
    pub ee80_px: Option<f64>,
    /// The RMS as an angle in the world: radial RMS over the radial pixels per degree of
    /// elevation, tangential RMS over the pixels per degree of arc across (azimuth times the
    /// cosine of the elevation).
    pub radial_rms_deg: Option<f64>,
    pub tangential_rms_deg: Option<f64>,
    /// Ghost over direct collected solid angle of the rays landing on the chip; `None` when
    /// no direct ray lands on it.
    pub ghost_ratio: Option<f64>,
    /// Direct collected solid angle (sr) and the effective aperture area `Omega D^2` (mm^2).
    pub collected_solid_angle_sr: f64,
    pub effective_aperture_mm2: f64,
    pub rays: u64,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DensitySample {
    pub elevation_deg: f64,
    /// Pixels per steradian at azimuth 0: `|dp/daz x dp/del| / cos(el)` of the fitted model.
    pub pixels_per_sr: Option<f64>,
    /// Radial pixels per degree of elevation, and pixels per degree of arc across.
    pub radial_pixels_per_deg: Option<f64>,
    pub tangential_pixels_per_deg: Option<f64>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Fov {
    /// Elevations seen at every azimuth (deg), low to high; `None` when no full circle fits.
    pub full_circle_deg: Option<[f64; 2]>,
    /// Solid angle of that band, `2 pi (sin hi - sin lo)` (sr).
    pub full_circle_solid_angle_sr: Option<f64>,
    /// Elevations seen at some azimuth (to the sensor's corners).
    pub any_azimuth_deg: [f64; 2],
    /// Elevations along world azimuth 0 (the +x image axis), where the blur is sampled.
    pub azimuth_zero_deg: [f64; 2],
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LocusSize {
    /// `chief` (chief rays of the grid), `bundle` (pupil bundles, when chief rays cannot
    /// leave the rig) or `none`.
    pub rays: String,
    pub rms_mm: Option<f64>,
    pub max_mm: Option<f64>,
    pub point_mm: Option<[f64; 3]>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    pub median_radial_rms_px: Option<f64>,
    pub median_tangential_rms_px: Option<f64>,
    pub median_radial_rms_deg: Option<f64>,
    pub median_tangential_rms_deg: Option<f64>,
    pub max_ghost_ratio: Option<f64>,
    pub mean_collected_solid_angle_sr: Option<f64>,
    pub mean_effective_aperture_mm2: Option<f64>,
    /// `1 - min / max` of the pixels per steradian over the full-circle band (up to 89 deg).
    pub density_variation: Option<f64>,
    /// Radial pixels per degree of elevation from the model, averaged over the full-circle
    /// band (up to 89 deg).
    pub mean_radial_pixels_per_deg: Option<f64>,
    /// The same from `studies::resolution` (down the image's vertical axis; its method is in
    /// the comparison's `resolution` curves).
    pub mean_vertical_pixels_per_deg: Option<f64>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MirrorResult {
    pub name: String,
    pub slug: String,
    pub scene: String,
    pub overrides: Vec<String>,
    pub mirror: String,
    pub camera: String,
    /// Whether (and why) the rig has a single viewpoint as designed.
    pub single_viewpoint: String,
    pub best_focus: BestFocus,
    pub fov: Fov,
    /// The pixel-to-direction model (see [`rig_model`]).
    pub model: UnwarpModel,
    pub viewpoint: ViewpointRow,
    pub locus: LocusSize,
    pub blur: Vec<BlurSample>,
    pub density: Vec<DensitySample>,
    pub summary: Summary,
    /// Omni image and panorama file stems (`omni-<slug>`, `panorama-<slug>`), when rendered.
    pub images: Vec<String>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MirrorComparison {
    pub distance_mm: f64,
    pub mirrors: Vec<MirrorResult>,
    /// Vertical pixels per degree (`studies::resolution`), every rig at its best focus.
    pub resolution: ResolutionStudy,
    pub panorama_view: View,
    pub render_spp: u32,
    pub render_size_px: Vec<[u32; 2]>,
    #[serde(skip)]
    pub images: Vec<StudyImage>,
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// The mirror as words.
pub fn describe_mirror(rig: &Rig) -> String {
    match rig.mirror.reference_shape() {
        Some(MirrorShape::Cone(c)) => format!(
            "cone, apex angle {:.1} deg, height {:.1} mm{}",
            2.0 * c.half_angle.to_degrees(),
            c.z_base,
            if c.z_tip > 0.0 {
                format!(", tip truncated by {} mm", c.z_tip)
            } else {
                String::new()
            }
        ),
        Some(MirrorShape::Quadric(q)) => match q.kind {
            QuadricKind::Paraboloid { focal_length } => {
                format!(
                    "paraboloid, F = {focal_length} mm, rim radius {} mm",
                    q.rim_radius
                )
            }
            QuadricKind::Hyperboloid { k, c } => format!(
                "hyperboloid, k = {k}, c = {c} mm, rim radius {} mm",
                q.rim_radius
            ),
            QuadricKind::Ellipsoid { c, semi_major } => format!(
                "ellipsoid, c = {c} mm, a = {semi_major} mm, rim radius {} mm",
                q.rim_radius
            ),
            QuadricKind::Sphere { radius, center } => format!(
                "sphere, R = {radius} mm, centre at z = {center} mm, rim radius {} mm",
                q.rim_radius
            ),
        },
        Some(MirrorShape::Plane(_)) => "plane".into(),
        None => "mesh".into(),
    }
}

/// The camera as words.
pub fn describe_camera(rig: &Rig) -> String {
    let cam = &rig.camera;
    let f = cam.lens.focal_length_mm;
    let n = f / (2.0 * cam.stop.radius_mm);
    let pupil = match cam.entrance_pupil() {
        EntrancePupil::Finite { .. } => {
            let z = cam.viewpoint_system().map_or(f64::NAN, |v| v.z);
            format!("entrance pupil at z = {:.3} mm", z + 0.0)
        }
        EntrancePupil::AtInfinity { .. } => "orthographic (entrance pupil at infinity)".into(),
    };
    let n = (n * 1000.0).round() / 1000.0;
    format!(
        "f = {f} mm, f/{n}, lens centre at z = {:.3} mm, {pupil}",
        cam.lens_z_system + 0.0
    )
    .replace(".000 mm", " mm")
}

/// Whether the nominal rig is in a single-viewpoint configuration (Baker and Nayar 1999), and
/// why; judged from the pupil's place (the pose is ignored: it is the tolerance study's).
pub fn single_viewpoint_configuration(rig: &Rig) -> String {
    let pupil = rig.camera.viewpoint_system();
    let near = |z: f64| pupil.is_some_and(|p| (p.z - z).abs() < 1e-6);
    match rig.mirror.reference_shape() {
        Some(MirrorShape::Cone(_)) => match pupil {
            Some(_) if near(0.0) => "yes: entrance pupil at the tip".into(),
            Some(p) => format!("no: entrance pupil {:.3} mm from the tip", (-p.z).abs()),
            None => "no: orthographic camera".into(),
        },
        Some(MirrorShape::Quadric(q)) => match q.kind {
            QuadricKind::Paraboloid { .. } => match pupil {
                None => "yes: orthographic camera".into(),
                Some(_) => "no: perspective camera (needs orthographic)".into(),
            },
            QuadricKind::Hyperboloid { c, .. } | QuadricKind::Ellipsoid { c, .. } => {
                if near(-c) {
                    "yes: entrance pupil at the far focus".into()
                } else {
                    "no: entrance pupil away from the far focus".into()
                }
            }
            QuadricKind::Sphere { .. } => "no: a sphere has none for a camera outside it".into(),
        },
        Some(MirrorShape::Plane(_)) => "yes: any pupil (its mirror image)".into(),
        None => "unknown (mesh)".into(),
    }
}

/// The locus size: chief rays where they leave the rig, else the pupil bundles.
pub fn locus_size(row: &ViewpointRow) -> LocusSize {
    let from = |fit: &ViewpointFit, rays: &str| match fit {
        ViewpointFit::Point { fit, .. } => Some(LocusSize {
            rays: rays.into(),
            rms_mm: Some(fit.rms_mm),
            max_mm: Some(fit.max_mm),
            point_mm: Some(fit.point_mm),
        }),
        _ => None,
    };
    from(&row.chief, "chief")
        .or_else(|| from(&row.bundles, "bundle"))
        .unwrap_or(LocusSize {
            rays: "none".into(),
            rms_mm: None,
            max_mm: None,
            point_mm: None,
        })
}

/// The pixel-to-direction model of a rig (world at infinity): fitted to the chief rays
/// (`unwarp::fit_model`); for a cone whose chief rays meet the tip (entrance pupil at the tip),
/// the paper's Eq. 2 for that pupil (`f_p = s_i` with the stop at the lens, `f_p = f` with the
/// stop at the front focal plane), because a fit to footprint means is biased by such a rig's
/// blur; other rigs without reflecting chief rays keep the footprint fit.
pub fn rig_model(rig: &Rig, settings: &CompareSettings, seed: u64) -> Option<UnwarpModel> {
    let geometry = ImageGeometry::of_sensor(&rig.camera.sensor);
    let mut fit = FitOptions::new(seed);
    if settings.study.quick {
        fit.lines = 12;
        fit.step_px = 4.0;
        fit.footprint_rays = 48;
    }
    let c = rig.camera.sensor.principal_point_px;
    let reflects = [10.0, 40.0, 80.0, 160.0]
        .iter()
        .any(|&dx| crate::unwarp::chief_world_ray(rig, c + Vec2::new(dx, 0.0)).is_some());
    if !reflects && matches!(rig.mirror.reference_shape(), Some(MirrorShape::Cone(_))) {
        let f = rig.camera.lens.focal_length_mm;
        let focal = if rig.camera.stop.z_mm == 0.0 {
            Some(PaperFocal::ImageDistance)
        } else if (rig.camera.stop.z_mm - f).abs() < 1e-9 {
            Some(PaperFocal::FocalLength)
        } else {
            None
        };
        if let Some(m) = focal.and_then(|focal| PaperModel::for_rig(rig, focal, geometry)) {
            return Some(UnwarpModel::Paper(m));
        }
    }
    let fitted = fit_model(rig, &geometry, &fit)?;
    Some(UnwarpModel::Fitted(fitted))
}

/// The same model on another pixel grid of the same sensor.
fn with_geometry(model: &UnwarpModel, geometry: ImageGeometry) -> UnwarpModel {
    match model {
        UnwarpModel::Fitted(f) => UnwarpModel::Fitted(f.with_geometry(geometry)),
        UnwarpModel::Paper(p) => UnwarpModel::Paper(PaperModel::new(
            p.apex_angle_deg,
            p.f_p_mm,
            p.focal,
            geometry,
        )),
    }
}

/// Elevation (deg) at image radius `r_mm`, and the radii the model covers.
fn elevation_at(model: &UnwarpModel, r_mm: f64) -> Option<f64> {
    match model {
        UnwarpModel::Fitted(f) => f.elevation_at_radius(r_mm).map(f64::to_degrees),
        UnwarpModel::Paper(p) => Some(p.apex_angle_deg - 90.0 - r_mm.atan2(p.f_p_mm).to_degrees()),
    }
}

fn radius_range(model: &UnwarpModel) -> [f64; 2] {
    match model {
        UnwarpModel::Fitted(f) => f.radius_range_mm,
        UnwarpModel::Paper(p) => [0.0, p.geometry.circumscribed_radius_mm()],
    }
}

fn fov(model: &UnwarpModel) -> Fov {
    let g = model.geometry();
    let [r0, r1] = radius_range(model);
    let el = |r: f64| elevation_at(model, r);
    let sorted = |a: f64, b: f64| [a.min(b), a.max(b)];
    let inscribed = g.inscribed_radius_mm();
    let any = el(r0)
        .zip(el(r1))
        .map(|(a, b)| sorted(a, b))
        .unwrap_or_else(|| model.elevation_range_deg());
    let full = if inscribed >= r1 {
        Some(any)
    } else if inscribed > r0 {
        el(r0).zip(el(inscribed)).map(|(a, b)| sorted(a, b))
    } else {
        None
    };
    let offset = match model {
        UnwarpModel::Fitted(f) => f.azimuth_offset_deg,
        UnwarpModel::Paper(_) => 0.0,
    };
    let edge = g.edge_radius_mm(-offset.to_radians()).min(r1);
    let axis = el(r0)
        .zip(el(edge))
        .map(|(a, b)| sorted(a, b))
        .unwrap_or(any);
    Fov {
        full_circle_solid_angle_sr: full.map(|[lo, hi]| {
            std::f64::consts::TAU * (hi.to_radians().sin() - lo.to_radians().sin())
        }),
        full_circle_deg: full,
        any_azimuth_deg: any,
        azimuth_zero_deg: axis,
    }
}

/// Elevations where the blur is sampled: `n` evenly spaced inside the azimuth-0 range, 6% of
/// the span in from each end and at most 80 deg.
pub fn blur_elevations(fov: &Fov, n: usize) -> Vec<f64> {
    let [lo, hi] = fov.azimuth_zero_deg;
    let hi = hi.min(80.0);
    let m = 0.06 * (hi - lo);
    let (a, b) = (lo + m, hi - m);
    if n <= 1 {
        return vec![0.5 * (a + b)];
    }
    (0..n)
        .map(|k| a + (b - a) * k as f64 / (n - 1) as f64)
        .collect()
}

/// Pixels per degree along elevation and across, and pixels per steradian, of `model` at
/// (azimuth 0, `el_deg`) by central differences of `pixel_of_direction`.
fn model_density(model: &UnwarpModel, el_deg: f64) -> DensitySample {
    let h = 0.05f64;
    let p = |az: f64, el: f64| {
        model.pixel_of_direction(&direction_from_az_el(az.to_radians(), el.to_radians()))
    };
    let radial = p(0.0, el_deg + h)
        .zip(p(0.0, el_deg - h))
        .map(|(a, b)| (a - b).norm() / (2.0 * h));
    let (pa, pb) = (p(h, el_deg), p(-h, el_deg));
    let cos = el_deg.to_radians().cos();
    let tangential = pa.zip(pb).map(|(a, b)| (a - b).norm() / (2.0 * h * cos));
    let per_sr = match (
        p(h, el_deg),
        p(-h, el_deg),
        p(0.0, el_deg + h),
        p(0.0, el_deg - h),
    ) {
        (Some(a1), Some(a0), Some(e1), Some(e0)) => {
            let hr = h.to_radians();
            let da: Vec2 = (a1 - a0) / (2.0 * hr);
            let de: Vec2 = (e1 - e0) / (2.0 * hr);
            let j = (da.x * de.y - da.y * de.x).abs();
            (cos > 1e-9 && j > 0.0).then(|| j / cos)
        }
        _ => None,
    };
    DensitySample {
        elevation_deg: el_deg,
        pixels_per_sr: per_sr,
        radial_pixels_per_deg: radial.filter(|v| *v > 0.0),
        tangential_pixels_per_deg: tangential.filter(|v| *v > 0.0),
    }
}

/// One world point's bundle on the unbounded sensor: its importance region is built once,
/// for any sensor distance (the focus search and the blur at best focus move the sensor), so
/// every sensor distance sees the same rays.
struct PointProbe {
    w: Vec3,
    region: ImportanceRegion,
    seed: u64,
}

fn spot_on(rig: &Rig, probe: &PointProbe, sensor_distance: f64, rays: u64) -> Option<f64> {
    let mut r = rig.clone();
    r.camera.sensor.distance_mm = sensor_distance;
    direct_spot_in(&r, &probe.region, rays, probe.seed).map(|s| s.rms_px)
}

/// The focus minimising the mean direct RMS of `probes` (see the module docs).
fn best_focus(rig_unbounded: &Rig, probes: &[PointProbe], rays: u64) -> Option<BestFocus> {
    let f = rig_unbounded.camera.lens.focal_length_mm;
    let to_sensor = |u: f64| u * f / (u - f);
    let objective = |log_u: f64| -> Option<f64> {
        let s = to_sensor(log_u.exp());
        let v: Option<Vec<f64>> = probes
            .par_iter()
            .map(|p| spot_on(rig_unbounded, p, s, rays))
            .collect();
        v.and_then(|v| mean(&v))
    };
    let (lo, hi) = ((1.05 * f).ln(), 1e6f64.ln());
    let n = 20;
    let grid: Vec<f64> = (0..n)
        .map(|k| lo + (hi - lo) * k as f64 / (n - 1) as f64)
        .collect();
    let values: Vec<Option<f64>> = grid.iter().map(|&x| objective(x)).collect();
    let k = (0..n).filter(|&k| values[k].is_some()).min_by(|&a, &b| {
        values[a]
            .unwrap_or(f64::INFINITY)
            .total_cmp(&values[b].unwrap_or(f64::INFINITY))
    })?;
    let (a, b) = (grid[k.saturating_sub(1)], grid[(k + 1).min(n - 1)]);
    let iterations = 14;
    let mut eval = |x: f64| objective(x);
    let (x, v) = golden_min(a, b, iterations, &mut eval)?;
    let (x, v) = if values[k].is_some_and(|vk| vk < v) {
        (grid[k], values[k].unwrap_or(v))
    } else {
        (x, v)
    };
    let u = x.exp();
    Some(BestFocus {
        focus_distance_mm: u,
        sensor_distance_mm: to_sensor(u),
        focus_override: format!("camera.focus_distance_mm={u:.6}"),
        mean_rms_px: v,
        evaluations: n + iterations + 2,
    })
}

/// Renders the rig's omni image (total layer) at `scale` of its resolution.
fn render_omni(
    rig: &Rig,
    world: &katoptra_optics::world::World,
    scale: f64,
    spp: u32,
    seed: u64,
) -> (Rig, RgbImage) {
    let mut r = rig.clone();
    let s = r.camera.sensor;
    let w = ((s.width_px as f64 * scale).round() as u32).max(1);
    let h = ((s.height_px as f64 * scale).round() as u32).max(1);
    r.camera.sensor = resampled_sensor(&s, w, h);
    let settings = RenderSettings {
        spp: spp.max(1),
        seed,
        window: PixelWindow::full(&r.camera.sensor),
    };
    let film = render(&r, world, &settings, &|_| {});
    let image = film.resolve([w, h], settings.spp, seed);
    let pixels = image.layer(Layer::Total).to_vec();
    (
        r,
        RgbImage {
            width: w,
            height: h,
            pixels,
        },
    )
}

/// Omni images side by side (left to right, `gap` px apart, tops aligned) or panoramas stacked
/// (top to bottom), on a dark grey background.
pub fn montage(images: &[&RgbImage], horizontal: bool, gap: u32) -> Option<RgbImage> {
    if images.is_empty() {
        return None;
    }
    let n = images.len() as u32;
    let (w, h) = if horizontal {
        (
            images.iter().map(|i| i.width).sum::<u32>() + gap * (n - 1),
            images.iter().map(|i| i.height).max().unwrap_or(1),
        )
    } else {
        (
            images.iter().map(|i| i.width).max().unwrap_or(1),
            images.iter().map(|i| i.height).sum::<u32>() + gap * (n - 1),
        )
    };
    let mut out = RgbImage {
        width: w,
        height: h,
        pixels: vec![[0.02, 0.02, 0.02]; w as usize * h as usize],
    };
    let mut at = 0u32;
    for img in images {
        for y in 0..img.height {
            for x in 0..img.width {
                let (ox, oy) = if horizontal { (at + x, y) } else { (x, at + y) };
                out.set(ox, oy, img.get(x, y));
            }
        }
        at += if horizontal { img.width } else { img.height } + gap;
    }
    Some(out)
}

/// Runs the comparison; `images: false` skips the renders and panoramas (the tolerance study
/// needs only the focus, the field of view and the viewpoint).
pub fn run(
    cases: &[Case],
    settings: &CompareSettings,
    images: bool,
) -> Result<MirrorComparison, StudyError> {
    let d = settings.distance_mm;
    let view = View::Panorama {
        azimuth_range_deg: [-180.0, 180.0],
        elevation_range_deg: [-15.0, 30.0],
        width_px: (360.0 / settings.panorama_deg_per_px).round() as u32,
        height_px: (45.0 / settings.panorama_deg_per_px).round() as u32,
    };
    let mut mirrors = Vec::new();
    let mut all_images = Vec::new();
    let mut slugs: Vec<String> = Vec::new();
    let mut focused_cases = Vec::new();
    let mut sizes = Vec::new();
    for (ci, case) in cases.iter().enumerate() {
        let seed = |k: u64| {
            settings
                .study
                .seed_for(COMPARE_STUDY, (ci as u64) * 1000 + k)
        };
        let err = |message: String| StudyError {
            case: case.name.clone(),
            message,
        };
        let scene = case.load()?;
        // Pass 1, the rig as given: where to sample, and its best focus.
        let model0 = rig_model(&scene.rig, settings, seed(1))
            .ok_or_else(|| err("no pixel sees the world through the mirror".into()))?;
        let elevations = blur_elevations(&fov(&model0), settings.elevations);
        let rig_u = unbounded(&scene.rig, UNBOUNDED_PAD_PX);
        let probes: Vec<PointProbe> = elevations
            .iter()
            .enumerate()
            .map(|(k, &el)| {
                let w = direction_from_az_el(0.0, el.to_radians()) * d;
                PointProbe {
                    region: ImportanceRegion::build_for_any_sensor_distance(&rig_u, &w),
                    w,
                    seed: seed(10 + k as u64),
                }
            })
            .collect();
        let focus = best_focus(&rig_u, &probes, settings.focus_rays).ok_or_else(|| {
            // A sampled point inside the mirror has no image at any focus: the distance
            // (`--distance-mm`) is the cause, not the rig.
            let inside: Vec<String> = probes
                .iter()
                .zip(&elevations)
                .filter(|(probe, _)| scene.rig.mirror.contains(&probe.w))
                .map(|(_, el)| format!("{el:.1}"))
                .collect();
            if inside.is_empty() {
                let els: Vec<String> = elevations.iter().map(|el| format!("{el:.1}")).collect();
                err(format!(
                    "no focus setting gives every sampled world point a direct image: the \
                     points {} mm from the viewpoint (--distance-mm) at elevations {} deg; a \
                     point close to the mirror or the camera may have none",
                    katoptra_scene::num(d),
                    els.join(", ")
                ))
            } else {
                err(format!(
                    "--distance-mm {}: the sampled world points at elevations {} deg, {} mm \
                     from the viewpoint, lie inside the mirror, so no focus setting gives \
                     them a direct image; give a distance beyond the mirror",
                    katoptra_scene::num(d),
                    inside.join(", "),
                    katoptra_scene::num(d)
                ))
            }
        })?;
        let focused = case.with(
            case.name.clone(),
            std::slice::from_ref(&focus.focus_override),
        );
        let fscene = focused.load()?;
        // Pass 2, at best focus: the model, field of view and pixels per degree.
        let model = rig_model(&fscene.rig, settings, seed(3)).ok_or_else(|| {
            err("no pixel sees the world through the mirror at best focus".into())
        })?;
        let fov = fov(&model);
        let frig_u = unbounded(&fscene.rig, UNBOUNDED_PAD_PX);
        let chip = &fscene.rig.camera.sensor;
        let on_chip = |p: Vec2| {
            let q = p - Vec2::repeat(f64::from(UNBOUNDED_PAD_PX));
            chip.contains_pixel(q)
        };
        // Blur, ghosts and brightness at best focus (fresh seeds, more rays).
        let blur: Vec<BlurSample> = probes
            .par_iter()
            .zip(elevations.par_iter())
            .enumerate()
            .map(|(k, (p, &el))| {
                let trace = trace_spot_in(
                    &frig_u,
                    &p.region,
                    settings.study.spot_rays,
                    seed(100 + k as u64),
                );
                let stats = spot_stats(&trace, frig_u.camera.sensor.principal_point_px);
                let dens = model_density(&model, el);
                let (mut dw, mut gw) = (0.0, 0.0);
                for h in &trace.hits {
                    if on_chip(h.pixel) {
                        match h.class {
                            PathClass::Direct => dw += h.weight,
                            PathClass::Ghost => gw += h.weight,
                            _ => {}
                        }
                    }
                }
                let s = stats.direct.as_ref();
                let omega = s.map_or(0.0, |s| s.solid_angle_sr);
                BlurSample {
                    elevation_deg: el,
                    azimuth_deg: 0.0,
                    point_mm: [p.w.x, p.w.y, p.w.z],
                    rms_px: s.map(|s| s.rms_px),
                    radial_rms_px: s.map(|s| s.radial_rms_px),
                    tangential_rms_px: s.map(|s| s.tangential_rms_px),
                    ee80_px: s.map(|s| s.ee80_px),
                    radial_rms_deg: s
                        .zip(dens.radial_pixels_per_deg)
                        .map(|(s, ppd)| s.radial_rms_px / ppd),
                    tangential_rms_deg: s
                        .zip(dens.tangential_pixels_per_deg)
                        .map(|(s, ppd)| s.tangential_rms_px / ppd),
                    ghost_ratio: (dw > 0.0).then(|| gw / dw),
                    collected_solid_angle_sr: omega,
                    effective_aperture_mm2: omega * p.w.norm_squared(),
                    rays: trace.rays_traced,
                }
            })
            .collect();
        // Pixels per steradian over the azimuth-0 range.
        let [lo, hi] = fov.azimuth_zero_deg;
        let hi_d = hi.min(89.0);
        let nd = if settings.study.quick { 24 } else { 60 };
        let density: Vec<DensitySample> = (0..nd)
            .map(|k| {
                model_density(
                    &model,
                    lo + 0.01 + (hi_d - lo - 0.02) * k as f64 / (nd - 1) as f64,
                )
            })
            .collect();
        let in_band = |el: f64| {
            fov.full_circle_deg
                .is_some_and(|[a, b]| el >= a && el <= b.min(89.0))
        };
        let band: Vec<f64> = density
            .iter()
            .filter(|s| in_band(s.elevation_deg))
            .filter_map(|s| s.pixels_per_sr)
            .collect();
        let radial_band: Vec<f64> = density
            .iter()
            .filter(|s| in_band(s.elevation_deg))
            .filter_map(|s| s.radial_pixels_per_deg)
            .collect();
        let density_variation = (band.len() >= 2).then(|| {
            let (mn, mx) = band
                .iter()
                .fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
            1.0 - mn / mx
        });
        let viewpoint_row = viewpoint(&focused)?;
        let locus = locus_size(&viewpoint_row);
        let mut names = Vec::new();
        let this_slug = slug(case, &slugs);
        slugs.push(this_slug.clone());
        if images {
            let (small, omni) = render_omni(
                &fscene.rig,
                &fscene.world,
                settings.render_scale,
                settings.render_spp,
                seed(2),
            );
            let small_model = with_geometry(&model, ImageGeometry::of_sensor(&small.camera.sensor));
            let panorama = unwarp(&OmniImage::full(omni.clone()), &small_model, &view);
            sizes.push([omni.width, omni.height]);
            for (prefix, image, what) in [
                ("omni", omni, "omni image (total layer)"),
                ("panorama", panorama, "panorama through the fitted model"),
            ] {
                let name = format!("{prefix}-{this_slug}");
                all_images.push(StudyImage {
                    name: name.clone(),
                    description: format!("{}: {what}", case.name),
                    image,
                });
                names.push(name);
            }
        }
        let ok =
            |f: fn(&BlurSample) -> Option<f64>| -> Vec<f64> { blur.iter().filter_map(f).collect() };
        let summary = Summary {
            median_radial_rms_px: median(ok(|b| b.radial_rms_px)),
            median_tangential_rms_px: median(ok(|b| b.tangential_rms_px)),
            median_radial_rms_deg: median(ok(|b| b.radial_rms_deg)),
            median_tangential_rms_deg: median(ok(|b| b.tangential_rms_deg)),
            max_ghost_ratio: ok(|b| b.ghost_ratio).into_iter().reduce(f64::max),
            mean_collected_solid_angle_sr: mean(&ok(|b| Some(b.collected_solid_angle_sr))),
            mean_effective_aperture_mm2: mean(&ok(|b| Some(b.effective_aperture_mm2))),
            density_variation,
            mean_radial_pixels_per_deg: mean(&radial_band),
            mean_vertical_pixels_per_deg: None,
        };
        mirrors.push(MirrorResult {
            name: case.name.clone(),
            slug: this_slug,
            scene: case.scene.display().to_string(),
            overrides: focused.overrides.clone(),
            mirror: describe_mirror(&fscene.rig),
            camera: describe_camera(&fscene.rig),
            single_viewpoint: single_viewpoint_configuration(&fscene.rig),
            best_focus: focus,
            fov,
            model,
            viewpoint: viewpoint_row,
            locus,
            blur,
            density,
            summary,
            images: names,
        });
        focused_cases.push(focused);
    }
    let resolution = resolution::run(&focused_cases, &settings.study)?;
    for (m, c) in mirrors.iter_mut().zip(&resolution.curves) {
        let v: Vec<f64> = c
            .samples
            .iter()
            .filter_map(|s| s.pixels_per_degree)
            .collect();
        m.summary.mean_vertical_pixels_per_deg = mean(&v);
    }
    if images {
        let omnis: Vec<&RgbImage> = all_images
            .iter()
            .filter(|i| i.name.starts_with("omni-"))
            .map(|i| &i.image)
            .collect();
        let panos: Vec<&RgbImage> = all_images
            .iter()
            .filter(|i| i.name.starts_with("panorama-"))
            .map(|i| &i.image)
            .collect();
        let side = montage(&omnis, true, 8);
        let stack = montage(&panos, false, 4);
        if let Some(image) = side {
            all_images.push(StudyImage {
                name: "omni-all".into(),
                description: "every rig's omni image, left to right in table order".into(),
                image,
            });
        }
        if let Some(image) = stack {
            all_images.push(StudyImage {
                name: "panorama-all".into(),
                description: "every rig's panorama, top to bottom in table order".into(),
                image,
            });
        }
    }
    Ok(MirrorComparison {
        distance_mm: d,
        mirrors,
        resolution,
        panorama_view: view,
        render_spp: settings.render_spp,
        render_size_px: sizes,
        images: all_images,
    })
}
