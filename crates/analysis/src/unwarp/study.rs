//! The paper's unwarping experiments as studies (issue #5, study 5; docs/unwarping.md):
//!
//! - [`figure9`]: the Figure 9 experiment. The dot grid is rendered through the rig (focused
//!   on the board's meridional virtual image), unwarped to a perspective view covering the
//!   grid with each model (Eq. 2 with `f_p = s_i`, Eq. 2 with `f_p = f`, the fitted model),
//!   rendered again with an ideal pinhole camera at the viewpoint; the dots are detected in
//!   both views and matched, and the errors reported as the paper does (RMS in px and
//!   degrees, per-axis mean squared errors). Detection-free, the same model error is also
//!   measured on the forward-traced spot centroid of each dot centre.
//! - [`figure12`]: the Figure 12 comparison. Panoramas of the stripes scenes through the
//!   cone and the parabolic mirror (fitted models), an ideal panorama of the same world, and
//!   each stripe boundary's 10-90% width and relative modulation.
//!
//! Everything returned is plain data; the images travel with it (`images`, not serialised)
//! as linear RGB buffers for the caller to write (`katoptra_output::unwarp_figures`).

// `!(x > y)` is used on purpose: it also rejects NaN, which `x <= y` would let through.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::dots::{DetectOptions, Detection, Rejections, detect, match_mutual_nearest};
use super::{
    FitOptions, FitSource, OmniImage, PaperFocal, PaperModel, RgbImage, UnwarpModel, View,
    angle_between, chief_world_ray, fit_model, render_view, unwarp,
};
use crate::studies::{Case, Settings, StudyError, cone_virtual_image, focus_on};
use katoptra_estimate::film::{Layer, render};
use katoptra_estimate::spot_stats;
use katoptra_optics::math::{azimuth, direction_from_az_el, elevation};
use katoptra_optics::world::{Pattern, StripeAxis, World, WorldObject, WorldShape};
use katoptra_optics::{MirrorShape, Rig, Vec2, Vec3};
use katoptra_scene::{LoadedScene, num};
use katoptra_trace::render::{PixelWindow, RenderSettings};
use katoptra_trace::trace_spot;
use serde::Serialize;

/// Study number used in seeds (`Settings::seed_for(5, ...)`).
const STUDY: u64 = 5;

/// An image for the caller to write: linear RGB, named for its file.
#[derive(Clone, Debug, PartialEq)]
pub struct StudyImage {
    /// File stem, e.g. `omni`, `reference`, `unwarped-fitted`.
    pub name: String,
    pub description: String,
    pub image: RgbImage,
}

/// What the rig is focused on for the Figure 9 render.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FocusChoice {
    /// On the board's virtual image in the cone's tangent plane (the meridional, "vertical"
    /// focus of claims 1-2); on the board itself for other mirrors.
    Board,
    /// As the scene file says (the prototype scenes: 13.7 mm in front of the lens).
    Scene,
    /// `camera.focus_distance_mm` set to this value.
    DistanceMm { distance_mm: f64 },
}

/// The knobs of [`figure9_with`]; [`Figure9Options::from_settings`] gives the defaults.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Figure9Options {
    pub focus: FocusChoice,
    /// Width of the perspective views (px); the height follows the grid's aspect.
    pub view_width_px: u32,
    /// Samples per pixel of the omni render and of the ideal pinhole render.
    pub omni_spp: u32,
    pub reference_spp: u32,
    /// Rays per forward-traced dot-centre spot (the detection-free check).
    pub spot_rays: u64,
    pub fit: FitOptions,
}

impl Figure9Options {
    /// Full: 400 px wide views, 32 spp omni, 16 spp reference, `spot_rays / 20` rays per
    /// spot. Quick: 240 px, 8 and 4 spp, `spot_rays / 20`, a coarser fit.
    pub fn from_settings(settings: &Settings) -> Self {
        let mut fit = FitOptions::new(settings.seed_for(STUDY, 0));
        if settings.quick {
            fit.lines = 12;
            fit.step_px = 4.0;
            fit.footprint_rays = 48;
        }
        Self {
            focus: FocusChoice::Board,
            view_width_px: if settings.quick { 240 } else { 400 },
            omni_spp: if settings.quick { 8 } else { 32 },
            reference_spp: if settings.quick { 4 } else { 16 },
            spot_rays: (settings.spot_rays / 20).max(500),
            fit,
        }
    }
}

/// The paper's numbers for its Figure 9 experiment (sec. 4).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PaperFigure9 {
    pub dots: usize,
    pub rms_px: f64,
    pub rms_deg: f64,
    pub mse_horizontal_px2: f64,
    pub mse_vertical_px2: f64,
}

impl PaperFigure9 {
    pub const VALUES: PaperFigure9 = PaperFigure9 {
        dots: 45,
        rms_px: 1.2029,
        rms_deg: 0.5,
        mse_horizontal_px2: 1.0044,
        mse_vertical_px2: 0.4425,
    };
}

/// One dot of the grid through one model.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DotRecord {
    /// Row from the top (0) and column from the left (0) of the grid as seen from the rig.
    pub row: usize,
    pub column: usize,
    /// Dot centre (system frame, mm).
    pub world_mm: [f64; 3],
    /// Pinhole projection of the dot centre into the view (px).
    pub analytic_px: [f64; 2],
    /// Centroid detected in the ideal pinhole render, matched to this dot.
    pub reference_px: Option<[f64; 2]>,
    /// Centroid detected in the unwarped view, matched to the reference centroid.
    pub unwarped_px: Option<[f64; 2]>,
    /// `unwarped - reference` (px) and the angle between their view directions (deg).
    pub error_px: Option<[f64; 2]>,
    pub error_deg: Option<f64>,
    /// Forward-traced spot of the dot centre: its direct-class centroid on the sensor (px),
    /// mapped into the view through the model (px), and the angle to the true direction (deg).
    pub spot_centroid_omni_px: Option<[f64; 2]>,
    pub spot_via_model_px: Option<[f64; 2]>,
    pub spot_error_deg: Option<f64>,
}

/// Error statistics over matched pairs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct ErrorStats {
    pub pairs: usize,
    pub rms_px: Option<f64>,
    pub rms_deg: Option<f64>,
    pub mse_horizontal_px2: Option<f64>,
    pub mse_vertical_px2: Option<f64>,
    pub mean_error_px: Option<[f64; 2]>,
    pub max_error_px: Option<f64>,
}

impl ErrorStats {
    fn of(errors_px: &[[f64; 2]], errors_deg: &[f64]) -> Self {
        let n = errors_px.len();
        if n == 0 {
            return Self::default();
        }
        let nf = n as f64;
        let mx = errors_px.iter().map(|e| e[0] * e[0]).sum::<f64>() / nf;
        let my = errors_px.iter().map(|e| e[1] * e[1]).sum::<f64>() / nf;
        let rms_deg =
            (errors_deg.iter().map(|e| e * e).sum::<f64>() / errors_deg.len().max(1) as f64).sqrt();
        Self {
            pairs: n,
            rms_px: Some((mx + my).sqrt()),
            rms_deg: (!errors_deg.is_empty()).then_some(rms_deg),
            mse_horizontal_px2: Some(mx),
            mse_vertical_px2: Some(my),
            mean_error_px: Some([
                errors_px.iter().map(|e| e[0]).sum::<f64>() / nf,
                errors_px.iter().map(|e| e[1]).sum::<f64>() / nf,
            ]),
            max_error_px: Some(
                errors_px
                    .iter()
                    .map(|e| e[0].hypot(e[1]))
                    .fold(0.0, f64::max),
            ),
        }
    }
}

/// One row of the grid through one model.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RowStats {
    pub row: usize,
    /// Mean elevation of the row's dot centres (deg).
    pub elevation_deg: f64,
    pub dots: usize,
    pub matched: usize,
    /// Decoy matches next to this row's dots (see [`ModelResult::decoy_matches`]).
    pub decoy_matches: usize,
    pub rms_px: Option<f64>,
    pub rms_deg: Option<f64>,
}

fn row_stats(dots: &[DotRecord], decoys_per_row: &[usize]) -> Vec<RowStats> {
    let rows = dots.iter().map(|d| d.row).max().map_or(0, |r| r + 1);
    (0..rows)
        .map(|row| {
            let in_row: Vec<&DotRecord> = dots.iter().filter(|d| d.row == row).collect();
            let errors: Vec<[f64; 2]> = in_row.iter().filter_map(|d| d.error_px).collect();
            let degrees: Vec<f64> = in_row.iter().filter_map(|d| d.error_deg).collect();
            let stats = ErrorStats::of(&errors, &degrees);
            let elevation_deg = in_row
                .iter()
                .map(|d| {
                    elevation(&Vec3::new(d.world_mm[0], d.world_mm[1], d.world_mm[2])).to_degrees()
                })
                .sum::<f64>()
                / in_row.len().max(1) as f64;
            RowStats {
                row,
                elevation_deg,
                dots: in_row.len(),
                matched: errors.len(),
                decoy_matches: decoys_per_row.get(row).copied().unwrap_or(0),
                rms_px: stats.rms_px,
                rms_deg: stats.rms_deg,
            }
        })
        .collect()
}

/// The unwarped view through one model.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ModelResult {
    /// `paper-si`, `paper-f` or `fitted`.
    pub key: String,
    pub description: String,
    pub model: UnwarpModel,
    /// Dots detected in the unwarped view (accepted components) and matched to reference dots.
    pub dots_found: usize,
    pub dots_matched: usize,
    /// Matches of the same components to a decoy grid: the reference centroids moved half a
    /// dot spacing along the rows. Components that are noise, or blur lobes between dots,
    /// match the decoys about as often as the dots; only `dots_matched` well above this
    /// count means the unwarped view shows the dots.
    pub decoy_matches: usize,
    /// The matched dots row by row (from the top, the highest elevation).
    pub rows: Vec<RowStats>,
    pub threshold: Option<f32>,
    pub components: u32,
    pub rejected: Rejections,
    /// Unwarped vs reference centroids over the matched dots (the paper's measure).
    pub image: ErrorStats,
    /// Spot centroids through the model vs the true dot directions (no images involved).
    pub spot_centroids: ErrorStats,
    pub dots: Vec<DotRecord>,
}

/// The ideal pinhole render and its detection, checked against the grid's projections.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReferenceResult {
    pub dots_found: usize,
    pub dots_matched_to_grid: usize,
    pub threshold: Option<f32>,
    pub components: u32,
    pub rejected: Rejections,
    /// Detected centroids vs the analytic projections of the dot centres.
    pub vs_grid: ErrorStats,
}

/// The Figure 9 experiment on one rig.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct UnwarpStudy {
    pub case: String,
    pub scene: String,
    /// Every `--set` override used, the focus one included.
    pub overrides: Vec<String>,
    pub focus: FocusChoice,
    pub focus_override: Option<String>,
    pub sensor_distance_mm: f64,
    pub focused_object_distance_mm: f64,
    /// Entrance pupil centre's distance from the viewpoint toward the camera (mm; 0: the
    /// pupil at the cone tip), `None` for a pupil at infinity.
    pub pupil_offset_mm: Option<f64>,
    pub board_distance_mm: f64,
    pub dot_radius_mm: f64,
    pub dot_spacing_mm: [f64; 2],
    pub dots_total: usize,
    pub view: View,
    pub view_focal_px: f64,
    /// Degrees per view pixel at the view's centre.
    pub view_deg_per_px: f64,
    /// Grid dot spacing and expected dot area in the view (px, px^2).
    pub view_dot_spacing_px: f64,
    pub view_dot_area_px: f64,
    /// Largest distance (px) between matched centroids: a quarter of the dot spacing.
    pub match_distance_px: f64,
    pub detect: DetectOptions,
    /// The omni render: the window `[x0, y0, width, height]` of the sensor that covers the
    /// view, its samples per pixel, the reference's samples per pixel and the seeds.
    pub omni_window_px: [u32; 4],
    pub omni_spp: u32,
    pub omni_seed: u64,
    pub reference_spp: u32,
    pub reference_seed: u64,
    pub spot_rays: u64,
    pub reference: ReferenceResult,
    pub models: Vec<ModelResult>,
    pub paper: PaperFigure9,
    /// `omni` (the sensor with the rendered window), `reference`, `unwarped-<model>` and
    /// `overlay-<model>` (unwarped view, green + at reference centroids, red x at unwarped
    /// centroids).
    #[serde(skip)]
    pub images: Vec<StudyImage>,
}

/// The grid of a plane with a dots pattern: dot centres whose whole disk lies on the plane.
struct Grid {
    centre: Vec3,
    radius_mm: f64,
    spacing_mm: [f64; 2],
    /// (row from the top, column from the left, centre).
    dots: Vec<(usize, usize, Vec3)>,
}

/// The closest dot spacing (view px) at which the detector can accept a dot at all: its
/// smallest accepted component is 3 px (`min_area_px`), whose bounding box spans at least
/// 2 px, and a component spanning more than `max_extent_px` = 3/4 of the spacing is rejected
/// (`DetectOptions::for_grid`; docs/unwarping.md, "Detection and matching"): 2 <= 0.75 s,
/// s >= 8/3 px. Closer dots cannot be detected, so the board cannot be measured.
pub const MIN_VIEW_DOT_SPACING_PX: f64 = 2.0 / 0.75;

/// The tallest Figure 9 view (px): the height follows the grid's aspect, so a tall grid
/// makes a tall view; `katoptra unwarp`'s limit on a view side (docs/unwarping.md,
/// "Views and resampling").
pub const MAX_VIEW_SIDE_PX: f64 = 16384.0;

/// The Figure 9 view puts the grid's outer dot centres at 80% of its half-width and 75% of
/// its half-height ([`figure9_with`]; docs/unwarping.md, "The Figure 9 experiment").
const VIEW_FILL_X: f64 = 0.8;
const VIEW_FILL_Y: f64 = 0.75;

/// The first plane with a dots pattern whose lattice has a dot on the board, with its index
/// in `world.objects`; an error naming `world.objects[i].pattern.spacing` when the study's
/// view (`view_width_px` wide) cannot resolve the lattice, checked on the lattice's counts
/// before any dot is listed (a 0.01 mm lattice on the 914 x 508 mm board is 4.6e9 dots).
///
/// The view is sized by the dots: its outer dot columns span [`VIEW_FILL_X`] of the width,
/// so `n_u` columns are `0.8 W / (n_u - 1)` px apart (exact for a board facing the view, the
/// typical spacing otherwise), at least [`MIN_VIEW_DOT_SPACING_PX`] when
/// `n_u <= 0.8 W / s_min + 1`. At that scale, `0.8 W / ((n_u - 1) spacing_u)` px per mm, rows `spacing_v` apart are
/// `spacing_v / spacing_u` times as far apart as the columns, and `n_v` rows make a view
/// `(n_v - 1) row_px / 0.75` px tall, at most [`MAX_VIEW_SIDE_PX`]. [`figure9_with`] checks
/// the measured spacing and height of the view it builds against the same limits.
fn find_grid(world: &World, view_width_px: u32) -> Result<Option<(usize, Grid)>, String> {
    for (index, object) in world.objects.iter().enumerate() {
        let WorldObject { shape, pattern, .. } = object;
        let (
            WorldShape::Plane {
                center,
                u_axis,
                v_axis,
                half_width,
                half_height,
                ..
            },
            Pattern::Dots {
                spacing,
                radius,
                offset,
                ..
            },
        ) = (shape, pattern)
        else {
            continue;
        };
        // Counts in f64: they may be far beyond any integer type's range.
        let k0 = ((-half_width + radius - offset[0]) / spacing[0]).ceil();
        let k1 = ((half_width - radius - offset[0]) / spacing[0]).floor();
        let l0 = ((-half_height + radius - offset[1]) / spacing[1]).ceil();
        let l1 = ((half_height - radius - offset[1]) / spacing[1]).floor();
        let (n_u, n_v) = (k1 - k0 + 1.0, l1 - l0 + 1.0);
        if !(n_u >= 1.0 && n_v >= 1.0) {
            continue;
        }
        let path = format!("world.objects[{index}].pattern.spacing");
        let width = f64::from(view_width_px);
        let span_px = VIEW_FILL_X * width;
        let max_columns = (span_px / MIN_VIEW_DOT_SPACING_PX).floor() + 1.0;
        let mut problems = Vec::new();
        if n_u > max_columns {
            problems.push(format!(
                "{path}: {} dot columns {} mm apart across the {} mm wide board; the study's {view_width_px} px wide view spans the outer columns over 80% of its width, {:.3} px apart, and the dot detector needs {:.3} px (docs/unwarping.md, \"Detection and matching\"): at most {max_columns} columns",
                num(n_u),
                num(spacing[0]),
                num(2.0 * half_width),
                span_px / (n_u - 1.0),
                MIN_VIEW_DOT_SPACING_PX
            ));
        } else if n_v > 1.0 {
            let row_px = spacing[1] * span_px / ((n_u - 1.0).max(1.0) * spacing[0]);
            let height_px = (n_v - 1.0) * row_px / VIEW_FILL_Y;
            if row_px < MIN_VIEW_DOT_SPACING_PX {
                problems.push(format!(
                    "{path}: dot rows {} mm apart are {:.3} px apart in the study's {view_width_px} px wide view (its scale set by the {} columns {} mm apart), and the dot detector needs {:.3} px (docs/unwarping.md, \"Detection and matching\")",
                    num(spacing[1]),
                    row_px,
                    num(n_u),
                    num(spacing[0]),
                    MIN_VIEW_DOT_SPACING_PX
                ));
            } else if height_px > MAX_VIEW_SIDE_PX {
                problems.push(format!(
                    "{path}: {} dot rows {} mm apart make the study's view {} px tall (rows {:.3} px apart over 75% of its height), more than the {} px limit",
                    num(n_v),
                    num(spacing[1]),
                    num(height_px.round()),
                    row_px,
                    MAX_VIEW_SIDE_PX
                ));
            }
        }
        if !problems.is_empty() {
            return Err(problems.join("; "));
        }
        // Bounded now: at most `max_columns` x (0.75 * 16384 / (8/3) + 1) dots.
        let us: Vec<f64> = (k0 as i64..=k1 as i64)
            .map(|k| offset[0] + k as f64 * spacing[0])
            .collect();
        let vs: Vec<f64> = (l0 as i64..=l1 as i64)
            .rev()
            .map(|l| offset[1] + l as f64 * spacing[1])
            .collect();
        let mut dots = Vec::with_capacity(us.len() * vs.len());
        for (row, v) in vs.iter().enumerate() {
            for (column, u) in us.iter().enumerate() {
                dots.push((row, column, center + u_axis * *u + v_axis * *v));
            }
        }
        return Ok(Some((
            index,
            Grid {
                centre: *center,
                radius_mm: *radius,
                spacing_mm: *spacing,
                dots,
            },
        )));
    }
    Ok(None)
}

/// Problems with a dots scene's world that keep the Figure 9 study with `options` from
/// running, found without rendering (the lattice against the view's resolution, see
/// [`find_grid`]); empty when there is none. For a caller that reports every scene's
/// problems before running any study.
pub fn figure9_world_problems(world: &World, options: &Figure9Options) -> Vec<String> {
    match find_grid(world, view_width_of(options)) {
        Ok(Some(_)) => Vec::new(),
        Ok(None) => vec!["the world has no plane with a dots pattern".into()],
        Err(e) => vec![e],
    }
}

/// The Figure 9 view's width (px).
fn view_width_of(options: &Figure9Options) -> u32 {
    options.view_width_px.max(16)
}

/// Renders `window` of the rig's sensor and returns the total layer placed on the grid.
/// (The one place that knows the renderer's signature.)
fn render_omni(rig: &Rig, world: &World, window: PixelWindow, spp: u32, seed: u64) -> OmniImage {
    let settings = RenderSettings {
        spp: spp.max(1),
        seed,
        window,
    };
    let film = render(rig, world, &settings, &|_| {});
    let sensor = &rig.camera.sensor;
    let image = film.resolve([sensor.width_px, sensor.height_px], settings.spp, seed);
    OmniImage {
        image: RgbImage {
            width: image.width(),
            height: image.height(),
            pixels: image.layer(Layer::Total).to_vec(),
        },
        offset_px: [image.window.x0, image.window.y0],
    }
}

/// The sensor window covering everything `models` map `view` to (sampled every 4 view px,
/// edges included), grown by `margin_px` and clamped to the sensor; `None` when nothing maps.
fn covering_window(
    rig: &Rig,
    models: &[&UnwarpModel],
    view: &View,
    margin_px: f64,
) -> Option<PixelWindow> {
    let (w, h) = (view.width(), view.height());
    let mut xs: Vec<u32> = (0..w).step_by(4).collect();
    xs.push(w - 1);
    let mut ys: Vec<u32> = (0..h).step_by(4).collect();
    ys.push(h - 1);
    let (mut x0, mut y0, mut x1, mut y1) = (
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    );
    for &y in &ys {
        for &x in &xs {
            let d = view.direction(Vec2::new(x as f64, y as f64));
            for m in models {
                if let Some(p) = m.pixel_of_direction(&d) {
                    x0 = x0.min(p.x);
                    y0 = y0.min(p.y);
                    x1 = x1.max(p.x);
                    y1 = y1.max(p.y);
                }
            }
        }
    }
    if !x0.is_finite() {
        return None;
    }
    let s = &rig.camera.sensor;
    let cx0 = (x0 - margin_px).floor().clamp(0.0, s.width_px as f64 - 1.0) as u32;
    let cy0 = (y0 - margin_px)
        .floor()
        .clamp(0.0, s.height_px as f64 - 1.0) as u32;
    let cx1 = (x1 + margin_px).ceil().clamp(0.0, s.width_px as f64 - 1.0) as u32;
    let cy1 = (y1 + margin_px).ceil().clamp(0.0, s.height_px as f64 - 1.0) as u32;
    (cx1 >= cx0 && cy1 >= cy0).then_some(PixelWindow {
        x0: cx0,
        y0: cy0,
        width: cx1 - cx0 + 1,
        height: cy1 - cy0 + 1,
    })
}

/// The omni image as a full-sensor picture (black outside the rendered window).
fn full_frame(rig: &Rig, omni: &OmniImage) -> RgbImage {
    let s = &rig.camera.sensor;
    let mut out = RgbImage::black(s.width_px, s.height_px);
    for y in 0..omni.image.height {
        for x in 0..omni.image.width {
            let (gx, gy) = (x + omni.offset_px[0], y + omni.offset_px[1]);
            if gx < s.width_px && gy < s.height_px {
                out.set(gx, gy, omni.image.get(x, y));
            }
        }
    }
    out
}

/// Draws a small marker (`+` or `x`) of half-size `r` at `p`.
fn mark(image: &mut RgbImage, p: [f64; 2], r: i64, diagonal: bool, colour: [f32; 3]) {
    let (cx, cy) = (p[0].round() as i64, p[1].round() as i64);
    for k in -r..=r {
        let pts = if diagonal {
            [(k, k), (k, -k)]
        } else {
            [(k, 0), (0, k)]
        };
        for (dx, dy) in pts {
            let (x, y) = (cx + dx, cy + dy);
            if x >= 0 && y >= 0 && x < image.width as i64 && y < image.height as i64 {
                image.set(x as u32, y as u32, colour);
            }
        }
    }
}

/// The study scene refocused as `focus` asks; returns the scene and the override used.
fn focused_scene(
    case: &Case,
    focus: FocusChoice,
    target: &Vec3,
) -> Result<(LoadedScene, Option<String>, Vec<String>), StudyError> {
    let scene = case.load()?;
    let extra = match focus {
        FocusChoice::Scene => None,
        FocusChoice::Board => {
            let p = cone_virtual_image(&scene.rig, target).unwrap_or(*target);
            Some(focus_on(&scene.rig, &p))
        }
        FocusChoice::DistanceMm { distance_mm } => {
            Some(format!("camera.focus_distance_mm={distance_mm}"))
        }
    };
    match extra {
        None => Ok((scene, None, case.overrides.clone())),
        Some(o) => {
            let focused = case.with(case.name.clone(), std::slice::from_ref(&o));
            let overrides = focused.overrides.clone();
            Ok((focused.load()?, Some(o), overrides))
        }
    }
}

/// The paper's Figure 9 experiment on `case` with the default options (board focus).
pub fn figure9(case: &Case, settings: &Settings) -> Result<UnwarpStudy, StudyError> {
    figure9_with(case, settings, &Figure9Options::from_settings(settings))
}

/// [`figure9`] with explicit options.
pub fn figure9_with(
    case: &Case,
    settings: &Settings,
    options: &Figure9Options,
) -> Result<UnwarpStudy, StudyError> {
    let err = |message: String| StudyError {
        case: case.name.clone(),
        message,
    };
    let unfocused = case.load()?;
    let (grid_index, grid) = find_grid(&unfocused.world, view_width_of(options))
        .map_err(|e| err(format!("{}: {e}", case.scene.display())))?
        .ok_or_else(|| {
            err(format!(
                "{}: the world has no plane with a dots pattern",
                case.scene.display()
            ))
        })?;
    let (scene, focus_override, overrides) = focused_scene(case, options.focus, &grid.centre)?;
    let rig = &scene.rig;
    let world = &scene.world;
    let geometry = super::ImageGeometry::of_sensor(&rig.camera.sensor);
    let board_distance = grid.centre.norm();

    // Models.
    let mut models: Vec<UnwarpModel> = Vec::new();
    for focal in [PaperFocal::ImageDistance, PaperFocal::FocalLength] {
        if let Some(m) = PaperModel::for_rig(rig, focal, geometry) {
            models.push(UnwarpModel::Paper(m));
        }
    }
    let mut fit_options = options.fit;
    fit_options.world_distance_mm = board_distance;
    if fit_options.source.is_none() && !chief_rays_reflect(rig) {
        // Footprints cost `footprint_rays` rays per sample: half the lines, twice the step.
        fit_options.source = Some(FitSource::Footprint);
        fit_options.lines = (fit_options.lines / 2).max(4);
        fit_options.step_px *= 2.0;
    }
    let fitted = fit_model(rig, &geometry, &fit_options).ok_or_else(|| {
        err("no pixel of the sensor sees the world through the mirror: nothing to fit".into())
    })?;
    models.push(UnwarpModel::Fitted(fitted));

    // The perspective view: centred on the grid, its outer dot centres at 80% (horizontally)
    // and 75% (vertically) of the half-field.
    let centre_dir = grid
        .dots
        .iter()
        .fold(Vec3::zeros(), |a, d| a + d.2.normalize())
        .normalize();
    let (az0, el0) = (
        azimuth(&centre_dir).to_degrees(),
        elevation(&centre_dir).to_degrees(),
    );
    let probe = View::Perspective {
        azimuth_deg: az0,
        elevation_deg: el0,
        horizontal_fov_deg: 90.0,
        width_px: 2,
        height_px: 2,
    };
    let (mut tx, mut ty) = (0.0f64, 0.0f64);
    for (_, _, p) in &grid.dots {
        // With a 90-degree, 2 px view the focal length is 1 px and the centre at 0.5.
        let q = probe
            .project(p)
            .ok_or_else(|| err("a dot lies behind the view".into()))?;
        tx = tx.max((q.x - 0.5).abs());
        ty = ty.max((q.y - 0.5).abs());
    }
    let tan_half = tx / 0.8;
    let width = view_width_of(options);
    let focal = 0.5 * width as f64 / tan_half;
    let height_px = (2.0 * focal * ty / VIEW_FILL_Y).round();
    // `find_grid` bounded the height for a board facing the view; a tilted one may differ.
    if !(height_px <= MAX_VIEW_SIDE_PX) {
        return Err(err(format!(
            "{}: world.objects[{grid_index}].pattern.spacing: the dot rows make the study's view {} px tall, more than the {} px limit",
            case.scene.display(),
            num(height_px),
            MAX_VIEW_SIDE_PX
        )));
    }
    let height = (height_px as u32).max(8);
    let view = View::Perspective {
        azimuth_deg: az0,
        elevation_deg: el0,
        horizontal_fov_deg: 2.0 * tan_half.atan().to_degrees(),
        width_px: width,
        height_px: height,
    };
    let analytic: Vec<[f64; 2]> = grid
        .dots
        .iter()
        .map(|(_, _, p)| view.project(p).map(|q| [q.x, q.y]).unwrap_or([f64::NAN; 2]))
        .collect();
    let columns = grid.dots.iter().map(|d| d.1).max().unwrap_or(0) + 1;
    let mut spacings: Vec<f64> = Vec::new();
    for (i, d) in grid.dots.iter().enumerate() {
        if d.1 + 1 < columns && i + 1 < grid.dots.len() {
            let (a, b) = (analytic[i], analytic[i + 1]);
            spacings.push((a[0] - b[0]).hypot(a[1] - b[1]));
        }
    }
    spacings.sort_by(f64::total_cmp);
    let spacing_px = spacings
        .get(spacings.len() / 2)
        .copied()
        .unwrap_or(focal * grid.spacing_mm[0] / board_distance);
    // The same limit `find_grid` checked on the lattice, on the view's measured spacing.
    if !(spacing_px >= MIN_VIEW_DOT_SPACING_PX) {
        return Err(err(format!(
            "{}: world.objects[{grid_index}].pattern.spacing: neighbouring dots are {:.3} px apart in the study's {width} px wide view (the median over the rows), and the dot detector needs {:.3} px (docs/unwarping.md, \"Detection and matching\")",
            case.scene.display(),
            spacing_px,
            MIN_VIEW_DOT_SPACING_PX
        )));
    }
    let dot_radius_px = focal * grid.radius_mm / board_distance;
    let dot_area_px = std::f64::consts::PI * dot_radius_px * dot_radius_px;
    let detect_options = DetectOptions::for_grid(dot_area_px, spacing_px);
    // A quarter of the spacing (about 2.2 dot radii): far enough for a blurred dot's centroid,
    // near enough that chance coincidences with noise blobs stay few (see `decoy_matches`).
    let match_distance = 0.25 * spacing_px;

    // The ideal pinhole render at the viewpoint, its dots, matched to the grid.
    let reference_seed = settings.seed_for(STUDY, 2);
    let reference_image = render_view(
        world,
        &view,
        &Vec3::zeros(),
        options.reference_spp,
        reference_seed,
    );
    let reference_det = detect(
        &reference_image.luminance(),
        view.width(),
        view.height(),
        &detect_options,
    );
    let reference_pts: Vec<[f64; 2]> = reference_det.blobs.iter().map(|b| b.centroid_px).collect();
    let ref_to_grid = match_mutual_nearest(&reference_pts, &analytic, match_distance);
    let mut grid_of_ref = vec![None; reference_pts.len()];
    let mut ref_of_grid = vec![None; grid.dots.len()];
    let (mut e_px, mut e_deg) = (Vec::new(), Vec::new());
    for &(r, g) in &ref_to_grid {
        grid_of_ref[r] = Some(g);
        ref_of_grid[g] = Some(r);
        let (a, b) = (reference_pts[r], analytic[g]);
        e_px.push([a[0] - b[0], a[1] - b[1]]);
        e_deg.push(view_angle_deg(&view, a, b));
    }
    let reference = ReferenceResult {
        dots_found: reference_pts.len(),
        dots_matched_to_grid: ref_to_grid.len(),
        threshold: reference_det.threshold,
        components: reference_det.components,
        rejected: reference_det.rejected,
        vs_grid: ErrorStats::of(&e_px, &e_deg),
    };

    // The omni render covering the view (with a margin for blur).
    let model_refs: Vec<&UnwarpModel> = models.iter().collect();
    let window = covering_window(rig, &model_refs, &view, 24.0)
        .ok_or_else(|| err("the view maps to no pixel of the sensor".into()))?;
    let omni_seed = settings.seed_for(STUDY, 1);
    let omni = render_omni(rig, world, window, options.omni_spp, omni_seed);

    // Forward-traced spots of the dot centres (direct class), for the detection-free check.
    let principal = rig.camera.sensor.principal_point_px;
    let spots: Vec<Option<Vec2>> = grid
        .dots
        .iter()
        .enumerate()
        .map(|(i, (_, _, p))| {
            let trace = trace_spot(
                rig,
                p,
                options.spot_rays,
                settings.seed_for(STUDY, 100 + i as u64),
            );
            spot_stats(&trace, principal)
                .direct
                .map(|s| Vec2::new(s.centroid_px[0], s.centroid_px[1]))
        })
        .collect();

    let mut images = vec![
        StudyImage {
            name: "omni".into(),
            description: format!(
                "omni image (total layer), window {}x{} at ({}, {}), {} spp",
                window.width, window.height, window.x0, window.y0, options.omni_spp
            ),
            image: full_frame(rig, &omni),
        },
        StudyImage {
            name: "reference".into(),
            description: format!(
                "ideal pinhole camera at the viewpoint, {} spp",
                options.reference_spp
            ),
            image: reference_image,
        },
    ];
    let mut results = Vec::new();
    for model in &models {
        let unwarped = unwarp(&omni, model, &view);
        let det: Detection = detect(
            &unwarped.luminance(),
            view.width(),
            view.height(),
            &detect_options,
        );
        let pts: Vec<[f64; 2]> = det.blobs.iter().map(|b| b.centroid_px).collect();
        let pairs = match_mutual_nearest(&pts, &reference_pts, match_distance);
        // The decoy grid: the reference centroids moved half a spacing along the rows.
        let decoys: Vec<[f64; 2]> = reference_pts
            .iter()
            .map(|p| [p[0] + 0.5 * spacing_px, p[1]])
            .collect();
        let decoy_pairs = match_mutual_nearest(&pts, &decoys, match_distance);
        let decoy_matches = decoy_pairs.len();
        let mut decoys_per_row =
            vec![0usize; grid.dots.iter().map(|d| d.0).max().map_or(0, |r| r + 1)];
        for &(_, r) in &decoy_pairs {
            if let Some(g) = grid_of_ref[r] {
                decoys_per_row[grid.dots[g].0] += 1;
            }
        }
        let mut unwarped_of_ref = vec![None; reference_pts.len()];
        let (mut e_px, mut e_deg) = (Vec::new(), Vec::new());
        for &(u, r) in &pairs {
            unwarped_of_ref[r] = Some(u);
            let (a, b) = (pts[u], reference_pts[r]);
            e_px.push([a[0] - b[0], a[1] - b[1]]);
            e_deg.push(view_angle_deg(&view, a, b));
        }
        let (mut s_px, mut s_deg) = (Vec::new(), Vec::new());
        let mut dots = Vec::new();
        for (g, (row, column, p)) in grid.dots.iter().enumerate() {
            let reference_px = ref_of_grid[g].map(|r| reference_pts[r]);
            let unwarped_px = ref_of_grid[g]
                .and_then(|r| unwarped_of_ref[r])
                .map(|u| pts[u]);
            let (error_px, error_deg) = match (unwarped_px, reference_px) {
                (Some(a), Some(b)) => (
                    Some([a[0] - b[0], a[1] - b[1]]),
                    Some(view_angle_deg(&view, a, b)),
                ),
                _ => (None, None),
            };
            let spot = spots[g];
            let via = spot
                .and_then(|c| model.direction_of_pixel(c))
                .map(|d| (d, view.project(&d)));
            let spot_error_deg = via.map(|(d, _)| angle_between(&d, &p.normalize()).to_degrees());
            let spot_via_model_px = via.and_then(|(_, q)| q).map(|q| [q.x, q.y]);
            if let (Some(q), Some(e)) = (spot_via_model_px, spot_error_deg) {
                s_px.push([q[0] - analytic[g][0], q[1] - analytic[g][1]]);
                s_deg.push(e);
            }
            dots.push(DotRecord {
                row: *row,
                column: *column,
                world_mm: [p.x, p.y, p.z],
                analytic_px: analytic[g],
                reference_px,
                unwarped_px,
                error_px,
                error_deg,
                spot_centroid_omni_px: spot.map(|c| [c.x, c.y]),
                spot_via_model_px,
                spot_error_deg,
            });
        }
        let mut overlay = unwarped.clone();
        for p in &reference_pts {
            mark(&mut overlay, *p, 3, false, [0.0, 1.0, 0.0]);
        }
        for p in &pts {
            mark(&mut overlay, *p, 3, true, [1.0, 0.0, 0.0]);
        }
        images.push(StudyImage {
            name: format!("unwarped-{}", model.key()),
            description: format!("unwarped perspective view, {}", model.describe()),
            image: unwarped,
        });
        images.push(StudyImage {
            name: format!("overlay-{}", model.key()),
            description: format!(
                "unwarped view ({}) with reference (green +) and unwarped (red x) dot centroids",
                model.key()
            ),
            image: overlay,
        });
        results.push(ModelResult {
            key: model.key().into(),
            description: model.describe(),
            model: model.clone(),
            dots_found: pts.len(),
            dots_matched: pairs.len(),
            decoy_matches,
            rows: row_stats(&dots, &decoys_per_row),
            threshold: det.threshold,
            components: det.components,
            rejected: det.rejected,
            image: ErrorStats::of(&e_px, &e_deg),
            spot_centroids: ErrorStats::of(&s_px, &s_deg),
            dots,
        });
    }
    let cam = &rig.camera;
    Ok(UnwarpStudy {
        case: case.name.clone(),
        scene: case.scene.display().to_string(),
        overrides,
        focus: options.focus,
        focus_override,
        sensor_distance_mm: cam.sensor.distance_mm,
        focused_object_distance_mm: cam.focused_object_distance_mm(),
        pupil_offset_mm: cam.viewpoint_system().map(|v| -v.z),
        board_distance_mm: board_distance,
        dot_radius_mm: grid.radius_mm,
        dot_spacing_mm: grid.spacing_mm,
        dots_total: grid.dots.len(),
        view,
        view_focal_px: focal,
        view_deg_per_px: (1.0 / focal).atan().to_degrees(),
        view_dot_spacing_px: spacing_px,
        view_dot_area_px: dot_area_px,
        match_distance_px: match_distance,
        detect: detect_options,
        omni_window_px: [window.x0, window.y0, window.width, window.height],
        omni_spp: options.omni_spp,
        omni_seed,
        reference_spp: options.reference_spp,
        reference_seed,
        spot_rays: options.spot_rays,
        reference,
        models: results,
        paper: PaperFigure9::VALUES,
        images,
    })
}

/// True when at least half of a coarse set of pixels' chief rays reflect (the rule of
/// [`super::fit_model`]'s automatic choice).
fn chief_rays_reflect(rig: &Rig) -> bool {
    let s = &rig.camera.sensor;
    let mut n = 0;
    let mut reflecting = 0;
    for j in 0..9 {
        for i in 0..13 {
            let p = Vec2::new(
                (s.width_px as f64 - 1.0) * i as f64 / 12.0,
                (s.height_px as f64 - 1.0) * j as f64 / 8.0,
            );
            n += 1;
            if chief_world_ray(rig, p).is_some() {
                reflecting += 1;
            }
        }
    }
    reflecting * 2 >= n
}

/// Angle (deg) between the view directions of two view positions.
fn view_angle_deg(view: &View, a: [f64; 2], b: [f64; 2]) -> f64 {
    let da = view.direction(Vec2::new(a[0], a[1]));
    let db = view.direction(Vec2::new(b[0], b[1]));
    angle_between(&da, &db).to_degrees()
}

// ---------------------------------------------------------------------------------------
// Figure 12
// ---------------------------------------------------------------------------------------

/// One stripe boundary in a panorama.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StripeTransition {
    /// Elevation of the boundary seen from the viewpoint (deg).
    pub elevation_deg: f64,
    /// 10-90% width of the colour change along elevation (deg) in the rig's panorama and in
    /// the ideal one; `None` when the change is not resolved (modulation below 0.25, or the
    /// crossings not found between the two stripe centres).
    pub width_deg: Option<f64>,
    pub ideal_width_deg: Option<f64>,
    /// Colour difference between the two stripes' centres in the rig's panorama relative to
    /// the ideal one, after dividing each by its mean brightness over the pair (so vignetting
    /// does not count): 1 fully resolved, 0 merged.
    pub modulation: Option<f64>,
}

/// One mirror's panorama.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PanoramaResult {
    pub case: String,
    pub scene: String,
    pub overrides: Vec<String>,
    pub focus_override: Option<String>,
    pub mirror: String,
    pub model: UnwarpModel,
    /// Elevations the fitted model covers (deg).
    pub elevation_range_deg: [f64; 2],
    /// Omni-image pixels per degree of elevation along image azimuth 0 (the +x image axis),
    /// averaged over the panorama's elevations the model covers.
    pub pixels_per_degree: Option<f64>,
    pub omni_window_px: [u32; 4],
    pub omni_spp: u32,
    pub omni_seed: u64,
    /// Boundaries between two whole stripes inside the panorama and the model's elevations,
    /// both at least [`MIN_PANORAMA_STRIPE_ROWS`] panorama rows tall.
    pub transitions: Vec<StripeTransition>,
    pub resolved_transitions: usize,
    /// Boundaries in the same elevations left out of `transitions` because a stripe next to
    /// them spans fewer than [`MIN_PANORAMA_STRIPE_ROWS`] rows: the view cannot resolve them.
    pub unresolvable_transitions: usize,
    pub mean_width_deg: Option<f64>,
    pub mean_modulation: Option<f64>,
}

/// The Figure 12 comparison.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PanoramaStudy {
    pub view: View,
    pub ideal_spp: u32,
    pub mirrors: Vec<PanoramaResult>,
    /// Per mirror `omni-<i>`, `panorama-<i>`, and one `panorama-ideal`.
    #[serde(skip)]
    pub images: Vec<StudyImage>,
}

/// The fewest panorama rows a stripe must span for a boundary next to it to be measured: a
/// stripe's plateau colour is read at its centre row, interpolated between the two nearest
/// rows, each of which averages the scene over its own height (`render_view` and `unwarp`
/// sample the pixel's area), so the reading depends on the scene within 1.5 rows of the
/// centre; only a stripe at least 3 rows tall keeps both of its own boundaries out of it
/// (docs/unwarping.md, "The Figure 12 panoramas"). A narrower stripe is a blend of its
/// neighbours in the ideal panorama as in the rig's, and the modulation, the ratio of the
/// two, compares sampling noise with sampling noise (sub-pixel stripes gave 1.48).
pub const MIN_PANORAMA_STRIPE_ROWS: f64 = 3.0;

struct StripeGeometry {
    radius_mm: f64,
    /// Per boundary between two whole stripes: its `v` (= -z, mm), the `v` of the centres
    /// of the stripe above it (higher elevation) and of the stripe below it, and whether both
    /// stripes span [`MIN_PANORAMA_STRIPE_ROWS`] rows of the panorama.
    boundaries: Vec<(f64, f64, f64, bool)>,
    mid_z: f64,
}

/// The first cylinder with horizontal stripes, with its index in `world.objects`, listing the
/// boundaries the panorama (elevations `el_deg`, `deg_per_px`) sees. An error naming
/// `world.objects[i].pattern.widths` when no two neighbouring stripes can both span
/// [`MIN_PANORAMA_STRIPE_ROWS`] rows, checked before any boundary is listed (six 1e-6 mm
/// stripes over the 650 mm cylinder are 6.5e8 boundaries).
///
/// Elevation on the cylinder is `atan(v / R)` (the listing's `row_of`), so a stripe of width
/// `w` subtends at most `w / R` rad (at `v = 0`; `d/dv atan(v / R) = R / (R^2 + v^2)`), and
/// `w R / (R^2 + v^2)` at `v`. When some pair can be resolved, a period spans at least
/// `2 * 3` rows at `v = 0` and `6 cos^2(el)` at elevation `el`: fewer periods than the
/// panorama has rows while `cos^2(el) > 1/6` (`|el| < 66` deg; the panorama's reach 17), a
/// bound checked before listing too.
fn find_stripes(
    world: &World,
    el_deg: [f64; 2],
    deg_per_px: f64,
) -> Result<Option<(usize, StripeGeometry)>, String> {
    for (index, object) in world.objects.iter().enumerate() {
        let (
            WorldShape::Cylinder {
                radius,
                z_min,
                z_max,
                ..
            },
            Pattern::Stripes(s),
        ) = (&object.shape, &object.pattern)
        else {
            continue;
        };
        if s.axis() != StripeAxis::V {
            continue;
        }
        let path = format!("world.objects[{index}].pattern.widths");
        let widths = s.widths();
        let n = widths.len();
        let r = *radius;
        let rows_per_rad = 1.0 / deg_per_px.to_radians();
        // Largest rows a stripe of width `w` can span, and the rows it spans from `v0` up.
        let max_rows = |w: f64| w / r * rows_per_rad;
        let rows_at = |v0: f64, w: f64| ((v0 + w) / r).atan() - (v0 / r).atan();
        let pair_possible = (0..n).any(|k| {
            max_rows(widths[k]).min(max_rows(widths[(k + n - 1) % n])) >= MIN_PANORAMA_STRIPE_ROWS
        });
        if !pair_possible {
            let widest = widths.iter().copied().fold(0.0, f64::max);
            return Err(format!(
                "{path}: no two neighbouring stripes can be told apart in the study's {} deg/px panorama: the widest, {} mm on the {} mm radius cylinder, subtends at most {} deg ({} rows), and a boundary is measured only between two stripes of at least {} rows ({} mm at this radius; docs/unwarping.md, \"The Figure 12 panoramas\")",
                num(deg_per_px),
                num(widest),
                num(r),
                num((widest / r).to_degrees()),
                num(max_rows(widest)),
                MIN_PANORAMA_STRIPE_ROWS,
                num(MIN_PANORAMA_STRIPE_ROWS / rows_per_rad * r)
            ));
        }
        // Only the part of the cylinder the panorama sees.
        let (v_lo, v_hi) = (-z_max, -z_min);
        let seen_lo = v_lo.max(r * el_deg[0].to_radians().tan());
        let seen_hi = v_hi.min(r * el_deg[1].to_radians().tan());
        let period = s.period();
        let n0 = ((seen_lo - s.offset()) / period).floor() - 1.0;
        let n1 = ((seen_hi - s.offset()) / period).ceil() + 1.0;
        let rows = (el_deg[1] - el_deg[0]) / deg_per_px;
        if n1 - n0 > rows + 3.0 {
            return Err(format!(
                "{path}: the stripes' period of {} mm repeats {} times in the study's {} rows panorama: fewer than one row a period cannot be resolved",
                num(period),
                num(n1 - n0 + 1.0),
                num(rows)
            ));
        }
        let mut ends = vec![0.0];
        let mut acc = 0.0;
        for w in widths {
            acc += w;
            ends.push(acc);
        }
        let mut boundaries = Vec::new();
        if seen_hi > seen_lo {
            for m in n0 as i64..=n1 as i64 {
                for (k, e) in ends.iter().enumerate().take(n) {
                    let vb = s.offset() + m as f64 * period + e;
                    // The stripe below the boundary in v (lower v: lower elevation) ends here;
                    // the next starts. Stripe k starts at vb with width widths[k]; the previous
                    // one has width widths[k-1].
                    let above = widths[k];
                    let below = widths[(k + n - 1) % n];
                    if vb - below > v_lo && vb + above < v_hi {
                        let resolvable = rows_at(vb, above).min(rows_at(vb - below, below))
                            * rows_per_rad
                            >= MIN_PANORAMA_STRIPE_ROWS;
                        boundaries.push((vb, vb + 0.5 * above, vb - 0.5 * below, resolvable));
                    }
                }
            }
        }
        boundaries.sort_by(|a, b| a.0.total_cmp(&b.0));
        return Ok(Some((
            index,
            StripeGeometry {
                radius_mm: r,
                boundaries,
                mid_z: 0.5 * (z_min + z_max),
            },
        )));
    }
    Ok(None)
}

/// The Figure 12 panorama's elevations (deg) and degrees per pixel for `settings`.
fn figure12_sampling(settings: &Settings) -> ([f64; 2], [f64; 2], f64) {
    let deg_per_px = if settings.quick { 0.25 } else { 0.1 };
    ([-30.0, 30.0], [-10.0, 17.0], deg_per_px)
}

/// Problems with a stripes scene's world that keep the Figure 12 study from running, found
/// without rendering: no striped cylinder, stripes too narrow for the panorama (see
/// [`find_stripes`]), or no boundary the panorama can resolve between its elevations.
pub fn figure12_world_problems(world: &World, settings: &Settings) -> Vec<String> {
    let (_, el, deg_per_px) = figure12_sampling(settings);
    match find_stripes(world, el, deg_per_px) {
        Ok(None) => vec!["the world has no cylinder with horizontal stripes".into()],
        Err(e) => vec![e],
        Ok(Some((index, g))) => {
            let seen = |v: f64| {
                let e = (v / g.radius_mm).atan().to_degrees();
                e > el[0] && e < el[1]
            };
            let in_view: Vec<bool> = g
                .boundaries
                .iter()
                .filter(|b| seen(b.2) && seen(b.1))
                .map(|b| b.3)
                .collect();
            if in_view.iter().any(|r| *r) {
                Vec::new()
            } else {
                vec![format!(
                    "world.objects[{index}].pattern.widths: of the {} stripe boundaries between elevations {} and {} deg none has two stripes of at least {} rows of the {} deg/px panorama on both sides (docs/unwarping.md, \"The Figure 12 panoramas\")",
                    in_view.len(),
                    num(el[0]),
                    num(el[1]),
                    MIN_PANORAMA_STRIPE_ROWS,
                    num(deg_per_px)
                )]
            }
        }
    }
}

/// Mean colour of each panorama row (over the columns).
fn row_profile(image: &RgbImage) -> Vec<[f64; 3]> {
    (0..image.height)
        .map(|y| {
            let mut s = [0.0; 3];
            for x in 0..image.width {
                let p = image.get(x, y);
                for k in 0..3 {
                    s[k] += p[k] as f64;
                }
            }
            s.map(|v| v / image.width.max(1) as f64)
        })
        .collect()
}

fn profile_at(profile: &[[f64; 3]], y: f64) -> Option<[f64; 3]> {
    if !(y >= 0.0 && y <= profile.len() as f64 - 1.0) {
        return None;
    }
    let y0 = y.floor() as usize;
    let y1 = (y0 + 1).min(profile.len() - 1);
    let f = y - y0 as f64;
    Some(std::array::from_fn(|k| {
        profile[y0][k] * (1.0 - f) + profile[y1][k] * f
    }))
}

/// 10-90% width (rows) of the change from the colour at row `y_a` to the colour at `y_b`
/// (`y_a < y_b`), with the plateau colours taken at those rows; also the colour difference
/// and the mean brightness.
fn transition_rows(profile: &[[f64; 3]], y_a: f64, y_b: f64) -> Option<(Option<f64>, f64, f64)> {
    let ca = profile_at(profile, y_a)?;
    let cb = profile_at(profile, y_b)?;
    let diff: [f64; 3] = std::array::from_fn(|k| cb[k] - ca[k]);
    let d2: f64 = diff.iter().map(|d| d * d).sum();
    let brightness = (ca.iter().sum::<f64>() + cb.iter().sum::<f64>()) / 6.0;
    if !(d2 > 0.0) {
        return Some((None, 0.0, brightness));
    }
    let s = |y: f64| -> f64 {
        let c = profile_at(profile, y).unwrap_or(ca);
        (0..3).map(|k| (c[k] - ca[k]) * diff[k]).sum::<f64>() / d2
    };
    let crossing = |level: f64| -> Option<f64> {
        let steps = ((y_b - y_a) * 8.0).ceil().max(2.0) as usize;
        let mut prev = (y_a, s(y_a));
        for i in 1..=steps {
            let y = y_a + (y_b - y_a) * i as f64 / steps as f64;
            let v = s(y);
            if (prev.1 - level) * (v - level) <= 0.0 && v != prev.1 {
                return Some(prev.0 + (level - prev.1) / (v - prev.1) * (y - prev.0));
            }
            prev = (y, v);
        }
        None
    };
    let width = match (crossing(0.1), crossing(0.9)) {
        (Some(a), Some(b)) => Some((b - a).abs()),
        _ => None,
    };
    Some((width, d2.sqrt(), brightness))
}

/// The paper's Figure 12: panoramas of the stripes scenes through each case's mirror.
/// Cones are focused on the stripes' meridional virtual image; other mirrors keep the scene's
/// focus. Panorama: azimuth -30..30 deg, elevation -10..17 deg (what both the cone and the
/// paraboloid of the bundled scenes see), 0.1 deg per pixel (quick: 0.25).
pub fn figure12(cases: &[Case], settings: &Settings) -> Result<PanoramaStudy, StudyError> {
    let (az, el, deg_per_px) = figure12_sampling(settings);
    let view = View::Panorama {
        azimuth_range_deg: az,
        elevation_range_deg: el,
        width_px: ((az[1] - az[0]) / deg_per_px) as u32,
        height_px: ((el[1] - el[0]) / deg_per_px) as u32,
    };
    let spp = if settings.quick { 4 } else { 16 };
    let mut mirrors = Vec::new();
    let mut images = Vec::new();
    let mut ideal: Option<RgbImage> = None;
    for (i, case) in cases.iter().enumerate() {
        let err = |message: String| StudyError {
            case: case.name.clone(),
            message,
        };
        let plain = case.load()?;
        let (_, stripes) = find_stripes(&plain.world, el, deg_per_px)
            .map_err(|e| err(format!("{}: {e}", case.scene.display())))?
            .ok_or_else(|| {
                err(format!(
                    "{}: the world has no cylinder with horizontal stripes",
                    case.scene.display()
                ))
            })?;
        let target = Vec3::new(stripes.radius_mm, 0.0, stripes.mid_z);
        let is_cone = matches!(
            plain.rig.mirror.reference_shape(),
            Some(MirrorShape::Cone(_))
        );
        let focus = if is_cone {
            FocusChoice::Board
        } else {
            FocusChoice::Scene
        };
        let (scene, focus_override, overrides) = focused_scene(case, focus, &target)?;
        let rig = &scene.rig;
        let geometry = super::ImageGeometry::of_sensor(&rig.camera.sensor);
        let mut fit = FitOptions::new(settings.seed_for(STUDY, 1000 + i as u64));
        fit.world_distance_mm = target.norm();
        if settings.quick {
            fit.lines = 12;
            fit.step_px = 4.0;
            fit.footprint_rays = 48;
        }
        let model = UnwarpModel::Fitted(
            fit_model(rig, &geometry, &fit)
                .ok_or_else(|| err("no pixel sees the world through the mirror".into()))?,
        );
        let window = covering_window(rig, &[&model], &view, 8.0)
            .ok_or_else(|| err("the panorama maps to no pixel".into()))?;
        let seed = settings.seed_for(STUDY, 1100 + i as u64);
        let omni = render_omni(rig, &scene.world, window, spp, seed);
        let panorama = unwarp(&omni, &model, &view);
        // The ideal panorama of the first case's world (the bundled stripes are the same).
        let ideal_image = ideal.get_or_insert_with(|| {
            render_view(
                &scene.world,
                &view,
                &Vec3::zeros(),
                spp,
                settings.seed_for(STUDY, 1200),
            )
        });
        let rig_profile = row_profile(&panorama);
        let ideal_profile = row_profile(ideal_image);
        let el_range = model.elevation_range_deg();
        let row_of = |v: f64| -> f64 {
            let e = (v / stripes.radius_mm).atan();
            view.project(&direction_from_az_el(0.0, e))
                .map(|p| p.y)
                .unwrap_or(f64::NAN)
        };
        let mut transitions = Vec::new();
        let mut unresolvable = 0;
        for &(vb, v_above, v_below, resolvable) in &stripes.boundaries {
            let e_b = (vb / stripes.radius_mm).atan().to_degrees();
            let e_a = (v_above / stripes.radius_mm).atan().to_degrees();
            let e_c = (v_below / stripes.radius_mm).atan().to_degrees();
            if !(e_c > el[0] && e_a < el[1] && e_c > el_range[0] && e_a < el_range[1]) {
                continue;
            }
            // Stripes under `MIN_PANORAMA_STRIPE_ROWS` rows: neither panorama resolves them.
            if !resolvable {
                unresolvable += 1;
                continue;
            }
            let (ya, yb) = (row_of(v_above), row_of(v_below));
            let rig_t = transition_rows(&rig_profile, ya, yb);
            let ideal_t = transition_rows(&ideal_profile, ya, yb);
            let modulation = match (rig_t, ideal_t) {
                (Some((_, d, b)), Some((_, di, bi))) if b > 0.0 && di > 0.0 && bi > 0.0 => {
                    Some((d / b) / (di / bi))
                }
                _ => None,
            };
            let resolved = modulation.is_some_and(|m| m >= 0.25);
            transitions.push(StripeTransition {
                elevation_deg: e_b,
                width_deg: rig_t
                    .and_then(|t| t.0)
                    .filter(|_| resolved)
                    .map(|w| w * deg_per_px),
                ideal_width_deg: ideal_t.and_then(|t| t.0).map(|w| w * deg_per_px),
                modulation,
            });
        }
        let widths: Vec<f64> = transitions.iter().filter_map(|t| t.width_deg).collect();
        let mods: Vec<f64> = transitions.iter().filter_map(|t| t.modulation).collect();
        // Pixels per degree along image azimuth 0.
        let lo = el[0].max(el_range[0]);
        let hi = el[1].min(el_range[1]);
        let mut ppd = Vec::new();
        let steps = 40;
        for k in 0..steps {
            let e0 = lo + (hi - lo) * k as f64 / steps as f64;
            let e1 = lo + (hi - lo) * (k + 1) as f64 / steps as f64;
            let p0 = model.pixel_of_direction(&direction_from_az_el(0.0, e0.to_radians()));
            let p1 = model.pixel_of_direction(&direction_from_az_el(0.0, e1.to_radians()));
            if let (Some(a), Some(b)) = (p0, p1) {
                ppd.push((a - b).norm() / (e1 - e0));
            }
        }
        let mirror = match rig.mirror.reference_shape() {
            Some(MirrorShape::Cone(_)) => "cone",
            Some(MirrorShape::Quadric(_)) => "quadric",
            Some(MirrorShape::Plane(_)) => "plane",
            None => "mesh",
        };
        images.push(StudyImage {
            name: format!("omni-{i}"),
            description: format!("{}: omni image (total layer), {} spp", case.name, spp),
            image: full_frame(rig, &omni),
        });
        images.push(StudyImage {
            name: format!("panorama-{i}"),
            description: format!("{}: panorama through the fitted model", case.name),
            image: panorama,
        });
        mirrors.push(PanoramaResult {
            case: case.name.clone(),
            scene: case.scene.display().to_string(),
            overrides,
            focus_override,
            mirror: mirror.into(),
            elevation_range_deg: el_range,
            model,
            pixels_per_degree: (!ppd.is_empty())
                .then(|| ppd.iter().sum::<f64>() / ppd.len() as f64),
            omni_window_px: [window.x0, window.y0, window.width, window.height],
            omni_spp: spp,
            omni_seed: seed,
            resolved_transitions: widths.len(),
            unresolvable_transitions: unresolvable,
            mean_width_deg: (!widths.is_empty())
                .then(|| widths.iter().sum::<f64>() / widths.len() as f64),
            mean_modulation: (!mods.is_empty())
                .then(|| mods.iter().sum::<f64>() / mods.len() as f64),
            transitions,
        });
    }
    if let Some(image) = ideal {
        images.push(StudyImage {
            name: "panorama-ideal".into(),
            description: "ideal panorama camera at the viewpoint".into(),
            image,
        });
    }
    Ok(PanoramaStudy {
        view,
        ideal_spp: spp,
        mirrors,
        images,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn world(scene: &str, overrides: &[&str]) -> World {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../..")
            .join(scene);
        match Case::new("t", &path, overrides).load() {
            Ok(s) => s.world,
            Err(e) => panic!("{e}"),
        }
    }

    const STRIPES: &str = "scenes/lin-bajcsy-2001-fig3-stripes.json";
    const DOTS: &str = "scenes/lin-bajcsy-2001-fig3-dots.json";

    /// Stripes of 40 mm at 1000 mm span 2.29 deg, 9.2 rows at 0.25 deg/px; 1 mm ones 0.23
    /// rows. Only the boundaries between two 40 mm stripes are resolvable; sub-pixel stripes
    /// everywhere are refused before the 6.5e8 boundaries of 1e-6 mm ones are listed.
    #[test]
    fn only_boundaries_between_stripes_the_panorama_resolves_are_measured() {
        let (el, dpp) = ([-10.0, 17.0], 0.25);
        let Ok(Some((0, bundled))) = find_stripes(&world(STRIPES, &[]), el, dpp) else {
            panic!("the bundled stripes");
        };
        assert!(bundled.boundaries.iter().all(|b| b.3));
        let mixed = world(
            STRIPES,
            &["world.objects[0].pattern.widths=[40,40,40,1,1,1]"],
        );
        let Ok(Some((0, g))) = find_stripes(&mixed, el, dpp) else {
            panic!("mixed stripes");
        };
        // Resolvable exactly when both neighbours are 40 mm stripes (centres 20 mm away).
        let resolvable = g.boundaries.iter().filter(|b| b.3).count();
        assert!(resolvable >= 4, "{resolvable} of {}", g.boundaries.len());
        for &(vb, above, below, r) in &g.boundaries {
            let both_wide = (above - vb - 20.0).abs() < 1e-9 && (vb - below - 20.0).abs() < 1e-9;
            assert_eq!(r, both_wide, "boundary at v = {vb} mm");
        }
        assert!(figure12_world_problems(&mixed, &Settings::quick(1)).is_empty());
        for w in ["1", "1e-6"] {
            let thin = world(
                STRIPES,
                &[&format!(
                    "world.objects[0].pattern.widths=[{w},{w},{w},{w},{w},{w}]"
                )],
            );
            let e = find_stripes(&thin, el, dpp).err().unwrap_or_default();
            assert!(
                e.starts_with("world.objects[0].pattern.widths: no two neighbouring stripes"),
                "{e}"
            );
            assert_eq!(figure12_world_problems(&thin, &Settings::quick(1)), vec![e]);
        }
    }

    /// The bundled 9 x 5 lattice fits the quick 240 px view (at most 73 columns 8/3 px
    /// apart); a 0.01 mm lattice (4.6e9 dots) is refused on its counts.
    #[test]
    fn lattices_beyond_the_view_resolution_are_refused_before_listing() {
        let Ok(Some((0, grid))) = find_grid(&world(DOTS, &[]), 240) else {
            panic!("the bundled grid");
        };
        assert_eq!(grid.dots.len(), 45);
        let fine = world(
            DOTS,
            &[
                "world.objects[0].pattern.spacing=[0.01,0.01]",
                "world.objects[0].pattern.radius=0.004",
            ],
        );
        let e = find_grid(&fine, 240).err().unwrap_or_default();
        assert!(
            e.starts_with("world.objects[0].pattern.spacing: 91439 dot columns"),
            "{e}"
        );
        assert!(e.contains("at most 73 columns"), "{e}");
    }
}
