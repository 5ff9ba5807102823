//! Metrics: the numbers a sweep records at each grid point (docs/sweeps.md#metrics).
//!
//! Every metric's name ends in its unit (`_px`, `_mm`, `_deg`, `_sr`), or says what it counts
//! (`_rays`) or that it is a dimensionless ratio (`_fraction`, `_ratio`, `_share`). Spot and
//! footprint metrics are per path class, named by an optional prefix (`ghost_spot_rms_px`);
//! without one they mean the direct class (`spot_rms_px` = `direct_spot_rms_px`).
//!
//! Three families, each with its own probe:
//! - *spot*: the bundle of one world point ([`Probe::point_system_mm`]) traced forward with
//!   [`trace_spot`] and reduced by [`spot_stats`];
//! - *footprint*: one sensor point ([`Probe::pixel`]) traced backward with
//!   [`trace_footprint`];
//! - *viewpoint*: a grid of pixels over the sensor ([`Probe::viewpoint_grid`]) whose
//!   world-side rays are fitted by [`fit_lines`], from the chief rays alone or from
//!   pupil-weighted bundles ([`Probe::pupil_samples`] per pixel).
//!
//! A metric that is undefined at a grid point (an empty class, no ray to fit) has no value;
//! the evaluation says why in its notes. No value is ever NaN or infinite.

use crate::viewpoint::{ViewpointFit, WeightedLine, fit_lines};
use katoptra_estimate::footprint::{angle_stats, class_directions_deg, class_fraction, quantiles};
use katoptra_estimate::{SpotClassStats, UnmeasuredClass, spot_stats, unmeasured_class};
use katoptra_optics::math::wrap_angle;
use katoptra_optics::{Rig, Vec2, Vec3};
use katoptra_trace::backward::trace_pupil_sample;
use katoptra_trace::{
    Fate, FootprintTrace, PathClass, point_distance_problem, trace_footprint, trace_spot,
};
use rayon::prelude::*;
use serde::Serialize;

/// A quantity of one class's spot ([`SpotClassStats`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SpotQuantity {
    CentroidX,
    CentroidY,
    CentroidSeX,
    CentroidSeY,
    Rms,
    RadialRms,
    TangentialRms,
    Ee50,
    Ee80,
    Rays,
    SolidAngle,
    SolidAngleSe,
}

/// A quantity of one class's footprint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FootprintQuantity {
    AzimuthSpread,
    ElevationSpread,
    AzimuthOffset,
    Elevation,
    Fraction,
    Rays,
}

/// Which world rays a viewpoint fit uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Bundle {
    /// One chief ray (through the centre of the entrance pupil) per grid pixel.
    Chief,
    /// [`Probe::pupil_samples`] rays per grid pixel, area-uniform over the pupil.
    Pupil,
}

/// A quantity of a viewpoint fit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ViewpointQuantity {
    Rms,
    Max,
    X,
    Y,
    Z,
    Rays,
    ParallelSpread,
}

/// What a metric measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MetricKind {
    Spot(PathClass, SpotQuantity),
    /// Ghost over direct collected solid angle of the world point.
    GhostRatio,
    Footprint(PathClass, FootprintQuantity),
    /// Ghost ray fraction over direct plus ghost of the pixel's footprint.
    FootprintGhostShare,
    Viewpoint(Bundle, ViewpointQuantity),
}

/// The probe a metric needs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Family {
    Spot,
    Footprint,
    Viewpoint,
}

impl MetricKind {
    pub fn family(self) -> Family {
        match self {
            MetricKind::Spot(..) | MetricKind::GhostRatio => Family::Spot,
            MetricKind::Footprint(..) | MetricKind::FootprintGhostShare => Family::Footprint,
            MetricKind::Viewpoint(..) => Family::Viewpoint,
        }
    }
}

/// A metric as named on the command line.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Metric {
    /// The name as given (the column name).
    pub name: String,
    pub kind: MetricKind,
    pub unit: &'static str,
    /// What it measures, with its class when it has one.
    pub description: String,
}

/// One entry of the metric catalogue.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MetricInfo {
    /// The base name (without class prefix).
    pub name: &'static str,
    pub unit: &'static str,
    /// The class prefixes it takes (`direct_` is the default), empty if none.
    pub classes: &'static [&'static str],
    pub description: &'static str,
}

const SPOT_CLASSES: &[&str] = &["direct", "ghost", "unreflected"];
const FOOTPRINT_DIRECTION_CLASSES: &[&str] = &["direct", "ghost", "unreflected"];
const FOOTPRINT_ALL_CLASSES: &[&str] = &["direct", "ghost", "unreflected", "blocked", "missed"];

struct Entry {
    info: MetricInfo,
    make: fn(PathClass) -> MetricKind,
}

macro_rules! entry {
    ($name:expr, $unit:expr, $classes:expr, $desc:expr, $make:expr) => {
        Entry {
            info: MetricInfo {
                name: $name,
                unit: $unit,
                classes: $classes,
                description: $desc,
            },
            make: $make,
        }
    };
}

fn catalogue_entries() -> Vec<Entry> {
    use FootprintQuantity as F;
    use SpotQuantity as S;
    use ViewpointQuantity as V;
    vec![
        entry!(
            "spot_centroid_x_px",
            "px",
            SPOT_CLASSES,
            "x of the solid-angle-weighted centroid of the world point's spot",
            |c| MetricKind::Spot(c, S::CentroidX)
        ),
        entry!(
            "spot_centroid_y_px",
            "px",
            SPOT_CLASSES,
            "y of the spot centroid",
            |c| MetricKind::Spot(c, S::CentroidY)
        ),
        entry!(
            "spot_centroid_se_x_px",
            "px",
            SPOT_CLASSES,
            "standard error of the centroid's x (Monte Carlo noise)",
            |c| MetricKind::Spot(c, S::CentroidSeX)
        ),
        entry!(
            "spot_centroid_se_y_px",
            "px",
            SPOT_CLASSES,
            "standard error of the centroid's y",
            |c| MetricKind::Spot(c, S::CentroidSeY)
        ),
        entry!(
            "spot_rms_px",
            "px",
            SPOT_CLASSES,
            "RMS radius of the spot about its centroid",
            |c| MetricKind::Spot(c, S::Rms)
        ),
        entry!(
            "spot_radial_rms_px",
            "px",
            SPOT_CLASSES,
            "RMS along the image radius through the centroid (elevation; the paper's vertical)",
            |c| MetricKind::Spot(c, S::RadialRms)
        ),
        entry!(
            "spot_tangential_rms_px",
            "px",
            SPOT_CLASSES,
            "RMS across the image radius (azimuth)",
            |c| MetricKind::Spot(c, S::TangentialRms)
        ),
        entry!(
            "spot_ee50_px",
            "px",
            SPOT_CLASSES,
            "radius about the centroid enclosing 50% of the spot's flux",
            |c| MetricKind::Spot(c, S::Ee50)
        ),
        entry!(
            "spot_ee80_px",
            "px",
            SPOT_CLASSES,
            "radius about the centroid enclosing 80% of the spot's flux",
            |c| MetricKind::Spot(c, S::Ee80)
        ),
        entry!(
            "spot_rays",
            "rays",
            SPOT_CLASSES,
            "number of traced rays of the class that reached the sensor",
            |c| MetricKind::Spot(c, S::Rays)
        ),
        entry!(
            "collected_solid_angle_sr",
            "sr",
            SPOT_CLASSES,
            "solid angle of the world point's rays of the class that reach the sensor, times the mirror reflectance (brightness); 0 for an empty class",
            |c| MetricKind::Spot(c, S::SolidAngle)
        ),
        entry!(
            "collected_solid_angle_se_sr",
            "sr",
            SPOT_CLASSES,
            "standard error of the collected solid angle",
            |c| MetricKind::Spot(c, S::SolidAngleSe)
        ),
        entry!(
            "spot_ghost_ratio",
            "1",
            &[],
            "ghost over direct collected solid angle of the world point (the paper's BB against B)",
            |_| MetricKind::GhostRatio
        ),
        entry!(
            "footprint_azimuth_spread_deg",
            "deg",
            FOOTPRINT_DIRECTION_CLASSES,
            "q95 - q05 of the world azimuths the pixel sees, about their circular mean",
            |c| MetricKind::Footprint(c, F::AzimuthSpread)
        ),
        entry!(
            "footprint_elevation_spread_deg",
            "deg",
            FOOTPRINT_DIRECTION_CLASSES,
            "q95 - q05 of the world elevations the pixel sees",
            |c| MetricKind::Footprint(c, F::ElevationSpread)
        ),
        entry!(
            "footprint_azimuth_offset_deg",
            "deg",
            FOOTPRINT_DIRECTION_CLASSES,
            "circular mean of world azimuth minus the pixel's image azimuth, in (-180, 180]",
            |c| MetricKind::Footprint(c, F::AzimuthOffset)
        ),
        entry!(
            "footprint_elevation_deg",
            "deg",
            FOOTPRINT_DIRECTION_CLASSES,
            "median world elevation the pixel sees",
            |c| MetricKind::Footprint(c, F::Elevation)
        ),
        entry!(
            "footprint_fraction",
            "1",
            FOOTPRINT_ALL_CLASSES,
            "fraction of the pixel's pupil rays in the class",
            |c| MetricKind::Footprint(c, F::Fraction)
        ),
        entry!(
            "footprint_rays",
            "rays",
            FOOTPRINT_ALL_CLASSES,
            "number of the pixel's pupil rays in the class",
            |c| MetricKind::Footprint(c, F::Rays)
        ),
        entry!(
            "footprint_ghost_share",
            "1",
            &[],
            "ghost fraction over direct plus ghost fraction of the pixel's footprint",
            |_| MetricKind::FootprintGhostShare
        ),
        entry!(
            "viewpoint_chief_rms_mm",
            "mm",
            &[],
            "RMS distance of the grid's world-side chief rays from their least-squares point",
            |_| MetricKind::Viewpoint(Bundle::Chief, V::Rms)
        ),
        entry!(
            "viewpoint_chief_max_mm",
            "mm",
            &[],
            "largest distance of a world-side chief ray from the least-squares point",
            |_| MetricKind::Viewpoint(Bundle::Chief, V::Max)
        ),
        entry!(
            "viewpoint_chief_x_mm",
            "mm",
            &[],
            "x of the chief rays' least-squares point (system frame)",
            |_| MetricKind::Viewpoint(Bundle::Chief, V::X)
        ),
        entry!(
            "viewpoint_chief_y_mm",
            "mm",
            &[],
            "y of the chief rays' least-squares point",
            |_| MetricKind::Viewpoint(Bundle::Chief, V::Y)
        ),
        entry!(
            "viewpoint_chief_z_mm",
            "mm",
            &[],
            "z of the chief rays' least-squares point",
            |_| MetricKind::Viewpoint(Bundle::Chief, V::Z)
        ),
        entry!(
            "viewpoint_chief_rays",
            "rays",
            &[],
            "number of grid chief rays that leave the rig as direct paths (the rays fitted)",
            |_| MetricKind::Viewpoint(Bundle::Chief, V::Rays)
        ),
        entry!(
            "viewpoint_chief_parallel_spread_deg",
            "deg",
            &[],
            "only when the world-side chief rays are parallel (no finite viewpoint, an orthographic system): RMS angle of their directions from their mean",
            |_| MetricKind::Viewpoint(Bundle::Chief, V::ParallelSpread)
        ),
        entry!(
            "viewpoint_bundle_rms_mm",
            "mm",
            &[],
            "as viewpoint_chief_rms_mm for pupil-weighted bundles (--pupil-samples rays per grid pixel)",
            |_| MetricKind::Viewpoint(Bundle::Pupil, V::Rms)
        ),
        entry!(
            "viewpoint_bundle_max_mm",
            "mm",
            &[],
            "largest distance of a bundle ray from the bundles' least-squares point",
            |_| MetricKind::Viewpoint(Bundle::Pupil, V::Max)
        ),
        entry!(
            "viewpoint_bundle_x_mm",
            "mm",
            &[],
            "x of the bundles' least-squares point",
            |_| MetricKind::Viewpoint(Bundle::Pupil, V::X)
        ),
        entry!(
            "viewpoint_bundle_y_mm",
            "mm",
            &[],
            "y of the bundles' least-squares point",
            |_| MetricKind::Viewpoint(Bundle::Pupil, V::Y)
        ),
        entry!(
            "viewpoint_bundle_z_mm",
            "mm",
            &[],
            "z of the bundles' least-squares point",
            |_| MetricKind::Viewpoint(Bundle::Pupil, V::Z)
        ),
        entry!(
            "viewpoint_bundle_rays",
            "rays",
            &[],
            "number of bundle rays that leave the rig as direct paths",
            |_| MetricKind::Viewpoint(Bundle::Pupil, V::Rays)
        ),
        entry!(
            "viewpoint_bundle_parallel_spread_deg",
            "deg",
            &[],
            "only when the bundle rays are parallel: RMS angle of their directions from their mean",
            |_| MetricKind::Viewpoint(Bundle::Pupil, V::ParallelSpread)
        ),
    ]
}

/// Every metric, in documentation order.
pub fn metric_catalogue() -> Vec<MetricInfo> {
    catalogue_entries().into_iter().map(|e| e.info).collect()
}

fn class_from_prefix(name: &str) -> Option<PathClass> {
    PathClass::ALL.into_iter().find(|c| c.name() == name)
}

/// The full (class-prefixed) names of every metric.
pub fn all_metric_names() -> Vec<String> {
    let mut names = Vec::new();
    for e in catalogue_entries() {
        names.push(e.info.name.to_string());
        for c in e.info.classes {
            names.push(format!("{c}_{}", e.info.name));
        }
    }
    names
}

/// Looks a metric name up (`spot_rms_px`, `ghost_spot_rms_px`, `viewpoint_chief_rms_mm`).
pub fn parse_metric(name: &str) -> Result<Metric, String> {
    let name = name.trim();
    let entries = catalogue_entries();
    for e in &entries {
        if name == e.info.name {
            return Ok(Metric {
                name: name.to_string(),
                kind: (e.make)(PathClass::Direct),
                unit: e.info.unit,
                description: if e.info.classes.is_empty() {
                    e.info.description.to_string()
                } else {
                    format!("{} (direct class)", e.info.description)
                },
            });
        }
        if let Some(prefix) = name
            .strip_suffix(e.info.name)
            .and_then(|p| p.strip_suffix('_'))
        {
            if let Some(class) = class_from_prefix(prefix)
                && e.info.classes.contains(&prefix)
            {
                return Ok(Metric {
                    name: name.to_string(),
                    kind: (e.make)(class),
                    unit: e.info.unit,
                    description: format!("{} ({prefix} class)", e.info.description),
                });
            }
            if class_from_prefix(prefix).is_some() {
                let allowed = if e.info.classes.is_empty() {
                    "no class prefix".to_string()
                } else {
                    format!("the class prefixes {}_", e.info.classes.join("_, "))
                };
                return Err(format!(
                    "unknown metric {name:?}: {} takes {allowed}",
                    e.info.name
                ));
            }
        }
    }
    let names = all_metric_names();
    let hint = crate::sweep::suggest(name, names.iter().map(String::as_str))
        .map(|s| format!(" (did you mean {s}?)"))
        .unwrap_or_default();
    Err(format!(
        "unknown metric {name:?}{hint}; metrics: {} (docs/sweeps.md#metrics)",
        entries
            .iter()
            .map(|e| e.info.name)
            .collect::<Vec<_>>()
            .join(", ")
    ))
}

/// What the metrics of one grid point are measured on.
#[derive(Clone, Debug, PartialEq)]
pub struct Probe {
    /// The world point of the spot metrics (system frame, mm).
    pub point_system_mm: Option<Vec3>,
    /// The sensor point of the footprint metrics (pixels).
    pub pixel: Option<Vec2>,
    /// Columns and rows of the viewpoint grid: pixel `(i, j)` is the centre of cell `(i, j)`
    /// of an even partition of the pixel grid, `x = -0.5 + (i + 0.5) W / nx`.
    pub viewpoint_grid: [u32; 2],
    /// Pupil samples per grid pixel for the `viewpoint_bundle_*` metrics.
    pub pupil_samples: u32,
    /// Rays per spot and per footprint.
    pub rays: u64,
}

/// Default viewpoint grid: 9 columns by 7 rows.
pub const DEFAULT_VIEWPOINT_GRID: [u32; 2] = [9, 7];
/// Default pupil samples per pixel for the bundle viewpoint.
pub const DEFAULT_PUPIL_SAMPLES: u32 = 32;

/// The metrics' values at one grid point (in the order asked) and why any is missing.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Evaluation {
    pub values: Vec<Option<f64>>,
    pub notes: Vec<String>,
}

/// The pixels of the viewpoint grid, row by row.
pub fn viewpoint_grid_pixels(width_px: u32, height_px: u32, grid: [u32; 2]) -> Vec<Vec2> {
    let (w, h) = (width_px as f64, height_px as f64);
    let (nx, ny) = (grid[0].max(1), grid[1].max(1));
    (0..ny)
        .flat_map(|j| {
            (0..nx).map(move |i| {
                Vec2::new(
                    -0.5 + (i as f64 + 0.5) * w / nx as f64,
                    -0.5 + (j as f64 + 0.5) * h / ny as f64,
                )
            })
        })
        .collect()
}

/// The `k`-th of `n` area-uniform points of the unit disk (Vogel's sunflower spiral:
/// radius `sqrt((k + 1/2) / n)`, angle `k` times the golden angle `pi (3 - sqrt 5)`).
pub fn vogel_disk(k: u32, n: u32) -> Vec2 {
    let golden = std::f64::consts::PI * (3.0 - 5.0_f64.sqrt());
    let r = ((k as f64 + 0.5) / n.max(1) as f64).sqrt();
    let a = k as f64 * golden;
    Vec2::new(r * a.cos(), r * a.sin())
}

/// Grid pixels per chunk of [`viewpoint_lines`]: the chunks are traced in parallel and kept
/// in grid order, so the lines (and their fit) do not depend on the thread count.
const VIEWPOINT_CHUNK_PIXELS: usize = 256;

/// The largest number of rays a viewpoint metric traces (grid pixels times pupil samples).
/// Every direct ray's line is kept for the fit, 56 bytes each, so this is about 5.6 GB; the
/// same cap as a spot's rays ([`katoptra_scene::spec::MAX_RAYS`]).
pub const MAX_VIEWPOINT_RAYS: u64 = katoptra_scene::spec::MAX_RAYS;

/// The rays a viewpoint metric of `bundle` traces: one per grid pixel, or `pupil_samples`.
pub fn viewpoint_rays(grid: [u32; 2], pupil_samples: u32, bundle: Bundle) -> u64 {
    let pixels = u64::from(grid[0].max(1)) * u64::from(grid[1].max(1));
    match bundle {
        Bundle::Chief => pixels,
        Bundle::Pupil => pixels * u64::from(pupil_samples.max(1)),
    }
}

/// The world-side rays of the viewpoint grid that leave the rig as direct paths: one chief
/// ray per pixel, or `pupil_samples` rays per pixel weighted by their throughput. They come
/// in chunks of [`VIEWPOINT_CHUNK_PIXELS`] grid pixels, in grid order (`.iter().flatten()`
/// gives every line in turn); each chunk is allocated at its largest size once, so the lines
/// need 56 bytes a traced ray at most.
pub fn viewpoint_lines(rig: &Rig, probe: &Probe, bundle: Bundle) -> Vec<Vec<WeightedLine>> {
    let sensor = &rig.camera.sensor;
    let pixels = viewpoint_grid_pixels(sensor.width_px, sensor.height_px, probe.viewpoint_grid);
    let samples: Vec<Vec2> = match bundle {
        Bundle::Chief => vec![Vec2::zeros()],
        Bundle::Pupil => (0..probe.pupil_samples)
            .map(|k| vogel_disk(k, probe.pupil_samples))
            .collect(),
    };
    pixels
        .par_chunks(VIEWPOINT_CHUNK_PIXELS)
        .map(|chunk| {
            let mut lines = Vec::with_capacity(chunk.len() * samples.len());
            for &pixel in chunk {
                let image_offset_mm = sensor.image_offset_mm(pixel);
                for &q in &samples {
                    let s = trace_pupil_sample(rig, pixel, q, image_offset_mm);
                    if s.fate == Fate::Direct && s.throughput > 0.0 {
                        let weight = match bundle {
                            Bundle::Chief => 1.0,
                            Bundle::Pupil => s.throughput,
                        };
                        lines.push(WeightedLine::new(
                            s.world_ray.origin,
                            s.world_ray.dir,
                            weight,
                        ));
                    }
                }
            }
            lines
        })
        .collect()
}

/// Collects values and notes, turning non-finite numbers into missing values.
struct Collector<'a> {
    metrics: &'a [Metric],
    values: Vec<Option<f64>>,
    notes: Vec<String>,
}

impl Collector<'_> {
    fn set(&mut self, i: usize, v: Option<f64>) {
        self.values[i] = match v {
            Some(x) if x.is_finite() => Some(x + 0.0),
            Some(_) => {
                self.notes
                    .push(format!("{}: not a finite number", self.metrics[i].name));
                None
            }
            None => None,
        };
    }

    /// A note about the listed metrics (by index), when there are any.
    fn note(&mut self, idx: &[usize], why: impl std::fmt::Display) {
        if idx.is_empty() {
            return;
        }
        let names: Vec<&str> = idx.iter().map(|&i| self.metrics[i].name.as_str()).collect();
        self.notes.push(format!("{}: {why}", names.join(", ")));
    }
}

/// A spot quantity of a class with statistics; `None` for a standard error from fewer than
/// two rays.
fn spot_value(s: &SpotClassStats, q: SpotQuantity) -> Option<f64> {
    Some(match q {
        SpotQuantity::CentroidX => s.centroid_px[0],
        SpotQuantity::CentroidY => s.centroid_px[1],
        SpotQuantity::CentroidSeX => s.centroid_se_px[0],
        SpotQuantity::CentroidSeY => s.centroid_se_px[1],
        SpotQuantity::Rms => s.rms_px,
        SpotQuantity::RadialRms => s.radial_rms_px,
        SpotQuantity::TangentialRms => s.tangential_rms_px,
        SpotQuantity::Ee50 => s.ee50_px,
        SpotQuantity::Ee80 => s.ee80_px,
        SpotQuantity::Rays => s.rays as f64,
        SpotQuantity::SolidAngle => s.solid_angle_sr,
        SpotQuantity::SolidAngleSe => return s.solid_angle_se_sr,
    })
}

/// Per-class statistics of a footprint, azimuths taken about their circular mean so that a
/// class straddling +-180 degrees (the ghost) is measured across, not around, the circle.
struct FootprintClass {
    rays: u64,
    fraction: f64,
    azimuth_spread_deg: Option<f64>,
    elevation_spread_deg: Option<f64>,
    azimuth_offset_deg: Option<f64>,
    elevation_deg: Option<f64>,
}

fn footprint_class(trace: &FootprintTrace, class: PathClass) -> FootprintClass {
    let rays = trace.counts.rays_of(class);
    let fraction = class_fraction(trace, class);
    let (offsets, elevations): (Vec<f64>, Vec<f64>) =
        class_directions_deg(trace, class).into_iter().unzip();
    let az = angle_stats(offsets.clone());
    let el = angle_stats(elevations);
    let spread = az.as_ref().map(|a| {
        let mut centred: Vec<f64> = offsets
            .iter()
            .map(|o| wrap_angle((o - a.circular_mean).to_radians()).to_degrees())
            .collect();
        let [q05, q95] = quantiles(&mut centred, [0.05, 0.95]);
        q95 - q05
    });
    FootprintClass {
        rays,
        fraction,
        azimuth_spread_deg: spread,
        elevation_spread_deg: el.as_ref().map(|e| e.q95 - e.q05),
        azimuth_offset_deg: az.as_ref().map(|a| a.circular_mean),
        elevation_deg: el.as_ref().map(|e| e.q50),
    }
}

fn grid_label(probe: &Probe) -> String {
    format!("{}x{}", probe.viewpoint_grid[0], probe.viewpoint_grid[1])
}

/// Evaluates `metrics` on `rig` with `probe`; `seed` seeds the spot and footprint traces
/// (the viewpoint metrics are deterministic). A family whose probe is missing leaves its
/// metrics empty with a note (the sweep command checks probes before it runs).
pub fn evaluate(rig: &Rig, metrics: &[Metric], probe: &Probe, seed: u64) -> Evaluation {
    let mut c = Collector {
        metrics,
        values: vec![None; metrics.len()],
        notes: Vec::new(),
    };
    let of = |f: Family| -> Vec<usize> {
        metrics
            .iter()
            .enumerate()
            .filter(|(_, m)| m.kind.family() == f)
            .map(|(i, _)| i)
            .collect()
    };
    // Spot metrics.
    let spot_idx = of(Family::Spot);
    if !spot_idx.is_empty() {
        match probe.point_system_mm {
            None => c.note(&spot_idx, "no world point given"),
            Some(p) if let Some(problem) = point_distance_problem(&p) => c.note(&spot_idx, problem),
            Some(p) if rig.mirror.contains(&p) => c.note(
                &spot_idx,
                format!(
                    "the world point ({:.3}, {:.3}, {:.3}) mm lies inside the mirror's body",
                    p.x, p.y, p.z
                ),
            ),
            Some(p) => {
                let trace = trace_spot(rig, &p, probe.rays, seed);
                let stats = spot_stats(&trace, rig.camera.sensor.principal_point_px);
                let mut empty: Vec<(PathClass, Vec<usize>)> = Vec::new();
                for &i in &spot_idx {
                    match metrics[i].kind {
                        MetricKind::Spot(class, q) => match stats.class(class) {
                            Some(s) => match spot_value(s, q) {
                                Some(v) => c.set(i, Some(v)),
                                None => c.note(
                                    &[i],
                                    "a standard error needs at least two rays traced (--rays)",
                                ),
                            },
                            // No statistics: no ray of the class landed, or the ones that
                            // did carry no light (throughput 0), collecting exactly 0 sr.
                            None => {
                                let known = unmeasured_class(&trace, class);
                                let dark = matches!(known, UnmeasuredClass::Dark { .. });
                                match q {
                                    SpotQuantity::Rays => {
                                        c.set(i, Some(trace.counts.rays_of(class) as f64))
                                    }
                                    SpotQuantity::SolidAngle => c.set(i, Some(0.0)),
                                    SpotQuantity::SolidAngleSe if dark => c.set(i, Some(0.0)),
                                    _ => match empty.iter_mut().find(|(k, _)| *k == class) {
                                        Some((_, v)) => v.push(i),
                                        None => empty.push((class, vec![i])),
                                    },
                                }
                            }
                        },
                        MetricKind::GhostRatio => {
                            let direct = trace.counts.weight_of(PathClass::Direct);
                            let ghost = trace.counts.weight_of(PathClass::Ghost);
                            if direct > 0.0 {
                                c.set(i, Some(ghost / direct));
                            } else {
                                c.note(&[i], "no direct ray of the world point reached the sensor");
                            }
                        }
                        _ => {}
                    }
                }
                for (class, idx) in empty {
                    let why = match unmeasured_class(&trace, class) {
                        UnmeasuredClass::Unreached {
                            rays_traced,
                            upper_95_sr: Some(bound),
                        } => format!(
                            "no {} ray of the world point reached the sensor (of {rays_traced} traced: its solid angle is below {bound:.3e} sr at 95 % confidence)",
                            class.name()
                        ),
                        UnmeasuredClass::Unreached {
                            upper_95_sr: None, ..
                        } => format!(
                            "no {} ray of the world point reached the sensor",
                            class.name()
                        ),
                        UnmeasuredClass::Dark { landed } => format!(
                            "the {landed} {} rays of the world point carry no light (throughput 0)",
                            class.name()
                        ),
                    };
                    c.note(&idx, why);
                }
            }
        }
    }
    // Footprint metrics.
    let fp_idx = of(Family::Footprint);
    if !fp_idx.is_empty() {
        match probe.pixel {
            None => c.note(&fp_idx, "no pixel given"),
            Some(pixel) => {
                let trace = trace_footprint(rig, pixel, probe.rays, seed);
                let mut classes: Vec<(PathClass, FootprintClass)> = Vec::new();
                for &i in &fp_idx {
                    if let MetricKind::Footprint(class, _) = metrics[i].kind
                        && !classes.iter().any(|(c, _)| *c == class)
                    {
                        classes.push((class, footprint_class(&trace, class)));
                    }
                }
                let mut empty: Vec<(PathClass, Vec<usize>)> = Vec::new();
                for &i in &fp_idx {
                    match metrics[i].kind {
                        MetricKind::Footprint(class, q) => {
                            let Some((_, fc)) = classes.iter().find(|(c, _)| *c == class) else {
                                continue;
                            };
                            let v = match q {
                                FootprintQuantity::Fraction => Some(fc.fraction),
                                FootprintQuantity::Rays => Some(fc.rays as f64),
                                FootprintQuantity::AzimuthSpread => fc.azimuth_spread_deg,
                                FootprintQuantity::ElevationSpread => fc.elevation_spread_deg,
                                FootprintQuantity::AzimuthOffset => fc.azimuth_offset_deg,
                                FootprintQuantity::Elevation => fc.elevation_deg,
                            };
                            if v.is_none() {
                                match empty.iter_mut().find(|(k, _)| *k == class) {
                                    Some((_, v)) => v.push(i),
                                    None => empty.push((class, vec![i])),
                                }
                            }
                            c.set(i, v);
                        }
                        MetricKind::FootprintGhostShare => {
                            let d = trace.counts.rays_of(PathClass::Direct);
                            let g = trace.counts.rays_of(PathClass::Ghost);
                            if d + g > 0 {
                                c.set(i, Some(g as f64 / (d + g) as f64));
                            } else {
                                c.note(&[i], "no pupil ray of the pixel leaves via the mirror");
                            }
                        }
                        _ => {}
                    }
                }
                for (class, idx) in empty {
                    c.note(
                        &idx,
                        format!("no pupil ray of the pixel is {}", class.name()),
                    );
                }
            }
        }
    }
    // Viewpoint metrics.
    for bundle in [Bundle::Chief, Bundle::Pupil] {
        let idx: Vec<usize> = metrics
            .iter()
            .enumerate()
            .filter(|(_, m)| matches!(m.kind, MetricKind::Viewpoint(b, _) if b == bundle))
            .map(|(i, _)| i)
            .collect();
        if idx.is_empty() {
            continue;
        }
        let chunks = viewpoint_lines(rig, probe, bundle);
        let fit = fit_lines(chunks.iter().flatten());
        let what = match bundle {
            Bundle::Chief => format!("chief rays of the {} grid", grid_label(probe)),
            Bundle::Pupil => format!(
                "bundle rays of the {} grid ({} per pixel)",
                grid_label(probe),
                probe.pupil_samples
            ),
        };
        let mut undefined = Vec::new();
        for &i in &idx {
            let MetricKind::Viewpoint(_, q) = metrics[i].kind else {
                continue;
            };
            let v = match (&fit, q) {
                (_, ViewpointQuantity::Rays) => {
                    Some(chunks.iter().map(Vec::len).sum::<usize>() as f64)
                }
                (ViewpointFit::Point { fit, .. }, q) => match q {
                    ViewpointQuantity::Rms => Some(fit.rms_mm),
                    ViewpointQuantity::Max => Some(fit.max_mm),
                    ViewpointQuantity::X => Some(fit.point_mm[0]),
                    ViewpointQuantity::Y => Some(fit.point_mm[1]),
                    ViewpointQuantity::Z => Some(fit.point_mm[2]),
                    ViewpointQuantity::ParallelSpread | ViewpointQuantity::Rays => None,
                },
                (
                    ViewpointFit::Parallel {
                        direction_spread_deg,
                        ..
                    },
                    ViewpointQuantity::ParallelSpread,
                ) => Some(*direction_spread_deg),
                _ => None,
            };
            let expected_empty = matches!(
                (&fit, q),
                (
                    ViewpointFit::Point { .. },
                    ViewpointQuantity::ParallelSpread
                )
            );
            if v.is_none() && !expected_empty {
                undefined.push(i);
            }
            c.set(i, v);
        }
        match &fit {
            ViewpointFit::Point { .. } => {}
            ViewpointFit::Parallel { .. } => c.note(
                &undefined,
                format!(
                    "the world-side {what} are parallel (an orthographic system): no finite viewpoint; \
                     their direction spread is the *_parallel_spread_deg metric"
                ),
            ),
            ViewpointFit::TooFew { lines } => c.note(
                &undefined,
                format!(
                    "{lines} of the {what} leave the rig as direct paths; at least 2 are needed \
                     (the others meet the tip, an occluder or the stop, or miss the mirror)"
                ),
            ),
        }
    }
    Evaluation {
        values: c.values,
        notes: c.notes,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_with_and_without_class_prefix() {
        let m = parse_metric("spot_rms_px").unwrap();
        assert_eq!(
            m.kind,
            MetricKind::Spot(PathClass::Direct, SpotQuantity::Rms)
        );
        let m = parse_metric("ghost_spot_rms_px").unwrap();
        assert_eq!(
            m.kind,
            MetricKind::Spot(PathClass::Ghost, SpotQuantity::Rms)
        );
        let m = parse_metric("blocked_footprint_fraction").unwrap();
        assert_eq!(
            m.kind,
            MetricKind::Footprint(PathClass::Blocked, FootprintQuantity::Fraction)
        );
        assert!(parse_metric("blocked_footprint_elevation_deg").is_err());
        assert!(parse_metric("ghost_spot_ghost_ratio").is_err());
        let e = parse_metric("spot_rms_mm").unwrap_err();
        assert!(e.contains("did you mean spot_rms_px?"), "{e}");
        for name in all_metric_names() {
            assert!(parse_metric(&name).is_ok(), "{name}");
        }
    }

    #[test]
    fn every_name_ends_in_a_unit_or_says_it_is_a_count_or_a_ratio() {
        for info in metric_catalogue() {
            let ok = [
                "_px",
                "_mm",
                "_deg",
                "_sr",
                "_rays",
                "_fraction",
                "_ratio",
                "_share",
            ]
            .iter()
            .any(|s| info.name.ends_with(s));
            assert!(ok, "{}", info.name);
        }
    }

    #[test]
    fn vogel_points_are_area_uniform_in_the_unit_disk() {
        let n = 4000;
        let pts: Vec<Vec2> = (0..n).map(|k| vogel_disk(k, n)).collect();
        assert!(pts.iter().all(|p| p.norm() <= 1.0));
        // Mean of r^2 over a uniform disk is 1/2; the centroid is the centre.
        let r2 = pts.iter().map(|p| p.norm_squared()).sum::<f64>() / n as f64;
        assert!((r2 - 0.5).abs() < 1e-6, "{r2}");
        let c = pts.iter().sum::<Vec2>() / n as f64;
        assert!(c.norm() < 1e-3, "{c}");
    }

    #[test]
    fn grid_pixels_are_cell_centres_symmetric_about_the_grid_centre() {
        let px = viewpoint_grid_pixels(768, 493, [9, 7]);
        assert_eq!(px.len(), 63);
        assert!((px[0].x - (-0.5 + 768.0 / 18.0)).abs() < 1e-12);
        assert!((px[31] - Vec2::new(383.5, 246.0)).norm() < 1e-12);
        for (a, b) in px.iter().zip(px.iter().rev()) {
            assert!((a + b - Vec2::new(767.0, 492.0)).norm() < 1e-9);
        }
    }
}
