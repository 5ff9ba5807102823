//! Sweeps (docs/sweeps.md): a grid of scene variants, metrics at every grid point, rows
//! written as CSV or JSON, shards of one sweep merged into exactly the unsharded output.
//!
//! - A grid is the Cartesian product of `--vary` axes, row-major: the first axis varies
//!   slowest, the last fastest; point `index` has coordinates `(i_1, ..., i_k)` with
//!   `index = ((i_1 n_2 + i_2) n_3 + i_3) ...`.
//! - Each point applies the `--set` overrides, then the varied scene values (in axis order),
//!   loads the scene through [`katoptra_scene::load_scene_str_with`] (a mesh mirror built
//!   once for all the points that have the same one: [`katoptra_scene::MeshCache`], the
//!   same mirror as a build of its own), and evaluates the metrics
//!   ([`crate::metrics::evaluate`]) with its own seed [`point_seed`]`(seed, index)`, so a
//!   point's row depends on the sweep and its index only: not on sharding or threads.
//! - A shard `i/n` (0-based) runs the points with `index mod n = i`.
//! - The output is rendered from a header that excludes everything shard-specific, so that
//!   [`merge`] can rebuild the unsharded file byte for byte from the shards' rows.

use crate::metrics::{
    Bundle, DEFAULT_PUPIL_SAMPLES, DEFAULT_VIEWPOINT_GRID, Family, MAX_VIEWPOINT_RAYS, Metric,
    MetricKind, Probe, evaluate, parse_metric, viewpoint_rays,
};
use katoptra_optics::math::direction_from_az_el;
use katoptra_optics::{Vec2, Vec3};
use katoptra_scene::MeshCache;
use katoptra_scene::spec::RunSpec;
use katoptra_trace::{MAX_PIXEL_COORDINATE_PX, MAX_POINT_DISTANCE_MM};
use rayon::prelude::*;
use serde::Deserialize;
use serde_json::value::RawValue;
use serde_json::{Map, Value, json};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The format tag of sweep files (both CSV and JSON).
pub const FORMAT: &str = "katoptra-sweep/1";

/// Most grid points a sweep may have.
pub const MAX_POINTS: usize = 100_000_000;

/// Most values one range axis may have.
pub const MAX_STEPS: u64 = 10_000_000;

/// Output format, chosen by the file extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputFormat {
    Csv,
    Json,
}

impl OutputFormat {
    /// `.csv` or `.json` (any case); `None` otherwise.
    pub fn from_path(path: &Path) -> Option<OutputFormat> {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref()
        {
            Some("csv") => Some(OutputFormat::Csv),
            Some("json") => Some(OutputFormat::Json),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            OutputFormat::Csv => "CSV",
            OutputFormat::Json => "JSON",
        }
    }
}

/// A float as text that parses back to the same value: Rust's shortest round-trip digits,
/// positional between 1e-5 and 1e16 in magnitude, scientific (`1.25e-7`) outside; `-0` is
/// written `0`. The caller guarantees finiteness.
pub fn format_number(x: f64) -> String {
    let x = x + 0.0;
    let a = x.abs();
    if a == 0.0 || (1e-5..1e16).contains(&a) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// SplitMix64 finaliser (Steele, Lea and Flood, OOPSLA 2014).
fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of grid point `index` of a sweep with seed `seed`:
/// `splitmix64(splitmix64(seed) ^ index)`, where `splitmix64(z)` is SplitMix64's output for
/// state `z` (add the golden gamma `0x9E3779B97F4A7C15`, then the finaliser). For one sweep
/// seed, distinct indices give distinct seeds (both steps are bijections). `katoptra spot
/// --seed` and `katoptra footprint --seed` with this value reproduce the point's spot and
/// footprint.
pub fn point_seed(seed: u64, index: u64) -> u64 {
    splitmix64(splitmix64(seed) ^ index)
}

/// FNV-1a (64 bit) of the scene file's bytes: a fingerprint that tells shards run on
/// different versions of a scene apart (not a cryptographic hash).
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xCBF2_9CE4_8422_2325;
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    h
}

/// Levenshtein distance, for "did you mean" hints.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            cur[j + 1] = (prev[j] + usize::from(ca != *cb))
                .min(prev[j + 1] + 1)
                .min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

/// The closest candidate within a third of the word's length (at least 2 edits).
pub fn suggest<'a>(word: &str, candidates: impl Iterator<Item = &'a str>) -> Option<&'a str> {
    let limit = (word.chars().count() / 3).max(2);
    candidates
        .map(|c| (edit_distance(word, c), c))
        .filter(|(d, _)| *d <= limit)
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c)
}

/// One value of an axis.
#[derive(Clone, Debug, PartialEq)]
pub enum AxisValue {
    Number(f64),
    Bool(bool),
    /// A JSON array or object (`[383.5,246]`).
    Json(Value),
    Text(String),
}

impl AxisValue {
    /// A list item: a finite number, `true`/`false`, a JSON array or object, else a string.
    pub fn parse_item(item: &str) -> AxisValue {
        if let Ok(x) = item.parse::<f64>()
            && x.is_finite()
        {
            return AxisValue::Number(x + 0.0);
        }
        match item {
            "true" => return AxisValue::Bool(true),
            "false" => return AxisValue::Bool(false),
            _ => {}
        }
        if (item.starts_with('[') || item.starts_with('{'))
            && let Ok(v) = serde_json::from_str::<Value>(item)
        {
            return AxisValue::Json(v);
        }
        AxisValue::Text(item.to_string())
    }

    /// The value as text: the `--set` value and the CSV cell (before quoting).
    pub fn text(&self) -> String {
        match self {
            AxisValue::Number(x) => format_number(*x),
            AxisValue::Bool(b) => b.to_string(),
            AxisValue::Json(v) => v.to_string(),
            AxisValue::Text(s) => s.clone(),
        }
    }

    pub fn to_json(&self) -> Value {
        match self {
            AxisValue::Number(x) => json!(x),
            AxisValue::Bool(b) => json!(b),
            AxisValue::Json(v) => v.clone(),
            AxisValue::Text(s) => json!(s),
        }
    }

    pub fn as_number(&self) -> Option<f64> {
        match self {
            AxisValue::Number(x) => Some(*x),
            _ => None,
        }
    }
}

/// A probe parameter that `--vary` can sweep besides the scene's paths.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProbePath {
    AzimuthDeg,
    ElevationDeg,
    DistanceMm,
    XMm,
    YMm,
    ZMm,
    PixelX,
    PixelY,
}

/// The probe paths and their names.
pub const PROBE_PATHS: [(&str, ProbePath); 8] = [
    ("point.azimuth_deg", ProbePath::AzimuthDeg),
    ("point.elevation_deg", ProbePath::ElevationDeg),
    ("point.distance_mm", ProbePath::DistanceMm),
    ("point.x_mm", ProbePath::XMm),
    ("point.y_mm", ProbePath::YMm),
    ("point.z_mm", ProbePath::ZMm),
    ("pixel.x_px", ProbePath::PixelX),
    ("pixel.y_px", ProbePath::PixelY),
];

/// What an axis varies.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AxisTarget {
    /// A scene path, applied like `--set path=value`.
    Scene,
    Probe(ProbePath),
}

/// One `--vary` axis.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    pub path: String,
    /// The values as given after `=`.
    pub spec: String,
    pub values: Vec<AxisValue>,
    pub target: AxisTarget,
}

/// Splits at commas outside brackets and braces.
fn split_items(s: &str) -> Vec<&str> {
    let mut out = Vec::new();
    let mut depth = 0i32;
    let mut start = 0;
    for (i, ch) in s.char_indices() {
        match ch {
            '[' | '{' => depth += 1,
            ']' | '}' => depth -= 1,
            ',' if depth == 0 => {
                out.push(&s[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    out.push(&s[start..]);
    out
}

/// The `i`-th of `n` evenly spaced values from `a` to `b` inclusive:
/// `(a (n - 1 - i) + b i) / (n - 1)`, exact at both ends, and exact wherever that is a
/// representable number (`0:1:11` gives 0.1, 0.2, ... as the nearest doubles).
pub fn range_value(a: f64, b: f64, n: u64, i: u64) -> f64 {
    if n <= 1 {
        return a;
    }
    if i == 0 {
        return a;
    }
    if i == n - 1 {
        return b;
    }
    let m = (n - 1) as f64;
    let v = (a * (m - i as f64) + b * i as f64) / m;
    if v.is_finite() {
        return v + 0.0;
    }
    // Near f64::MAX the weighted sum overflows (`1e308:1.7e308:3` gave "value inf: inf is
    // not a finite number"); divided first, each term is at most its end's size, and the
    // value lies between the ends.
    a / m * (m - i as f64) + b / m * i as f64 + 0.0
}

/// Parses one `--vary PATH=SPEC`: `SPEC` is `START:STOP:STEPS` (STEPS >= 1 evenly spaced
/// values including both ends; with STEPS = 1, START must equal STOP) or a comma-separated
/// list `V1,V2,...` (numbers, `true`/`false`, JSON arrays, or bare strings). Checks the
/// syntax only; whether the path exists is checked against the scene by [`prepare`].
pub fn parse_vary(arg: &str) -> Result<Axis, String> {
    let flag = |p: &str, m: String| format!("--vary {p}: {m}");
    let Some((path, spec)) = arg.split_once('=') else {
        return Err(format!(
            "--vary {arg}: expected PATH=START:STOP:STEPS or PATH=V1,V2,... (for example camera.stop.f_number=4:16:7)"
        ));
    };
    let path = path.trim();
    let spec = spec.trim();
    if path.is_empty() || path.contains(char::is_whitespace) {
        return Err(format!(
            "--vary {arg}: expected a scene path before '=' (for example camera.stop.f_number=4:16:7)"
        ));
    }
    let target = if path.starts_with("point.") || path.starts_with("pixel.") {
        match PROBE_PATHS.iter().find(|(n, _)| *n == path) {
            Some((_, p)) => AxisTarget::Probe(*p),
            None => {
                let names = PROBE_PATHS.iter().map(|(n, _)| *n);
                let hint = suggest(path, names.clone())
                    .map(|s| format!(" (did you mean {s}?)"))
                    .unwrap_or_default();
                return Err(flag(
                    path,
                    format!(
                        "unknown probe path{hint}; the probe paths are {}",
                        names.collect::<Vec<_>>().join(", ")
                    ),
                ));
            }
        }
    } else {
        AxisTarget::Scene
    };
    if spec.is_empty() {
        return Err(flag(path, "no values after '='".into()));
    }
    let values = if spec.contains(':') && !spec.starts_with('[') && !spec.starts_with('{') {
        let parts: Vec<&str> = spec.split(':').map(str::trim).collect();
        if parts.len() != 3 {
            return Err(flag(
                path,
                format!("malformed range {spec:?}: expected START:STOP:STEPS, e.g. 4:16:7"),
            ));
        }
        let num = |s: &str, what: &str| -> Result<f64, String> {
            match s.parse::<f64>() {
                Ok(x) if x.is_finite() => Ok(x + 0.0),
                _ => Err(flag(
                    path,
                    format!("malformed range {spec:?}: {what} {s:?} is not a finite number"),
                )),
            }
        };
        let a = num(parts[0], "START")?;
        let b = num(parts[1], "STOP")?;
        let n = match parts[2].parse::<u64>() {
            Ok(n) if (1..=MAX_STEPS).contains(&n) => n,
            _ => {
                return Err(flag(
                    path,
                    format!(
                        "malformed range {spec:?}: STEPS {:?} must be an integer from 1 to {MAX_STEPS}",
                        parts[2]
                    ),
                ));
            }
        };
        if n == 1 && a != b {
            return Err(flag(
                path,
                format!(
                    "malformed range {spec:?}: one step gives one value, so START and STOP must be equal (or give the value alone: {path}={})",
                    parts[0]
                ),
            ));
        }
        (0..n)
            .map(|i| AxisValue::Number(range_value(a, b, n, i)))
            .collect()
    } else {
        let items = split_items(spec);
        let mut values = Vec::with_capacity(items.len());
        for item in items {
            let item = item.trim();
            if item.is_empty() {
                return Err(flag(path, format!("empty item in the list {spec:?}")));
            }
            values.push(AxisValue::parse_item(item));
        }
        values
    };
    if let AxisTarget::Probe(_) = target
        && let Some(v) = values.iter().find(|v| v.as_number().is_none())
    {
        return Err(flag(
            path,
            format!("a probe value must be a number, got {:?}", v.text()),
        ));
    }
    Ok(Axis {
        path: path.to_string(),
        spec: spec.to_string(),
        values,
        target,
    })
}

/// The grid: the Cartesian product of the axes, row-major (the last axis varies fastest).
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    pub axes: Vec<Axis>,
    points: usize,
}

impl Grid {
    /// No axes is one point (the scene as it is).
    pub fn new(axes: Vec<Axis>) -> Result<Grid, String> {
        let mut points: usize = 1;
        for a in &axes {
            points = points
                .checked_mul(a.values.len())
                .filter(|&p| p <= MAX_POINTS)
                .ok_or_else(|| {
                    format!(
                        "--vary: the grid has more than {MAX_POINTS} points; split the study into several sweeps"
                    )
                })?;
        }
        Ok(Grid { axes, points })
    }

    pub fn points(&self) -> usize {
        self.points
    }

    /// The value index on each axis of point `index`.
    pub fn coordinates(&self, index: usize) -> Vec<usize> {
        let mut rest = index;
        let mut out = vec![0; self.axes.len()];
        for (k, a) in self.axes.iter().enumerate().rev() {
            let n = a.values.len();
            out[k] = rest % n;
            rest /= n;
        }
        out
    }

    /// The values of point `index`, one per axis.
    pub fn values(&self, index: usize) -> Vec<&AxisValue> {
        self.coordinates(index)
            .into_iter()
            .zip(&self.axes)
            .map(|(i, a)| &a.values[i])
            .collect()
    }
}

/// A shard `index/count` (0-based): the grid points with `point index mod count = index`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

impl Shard {
    /// Parses `I/N` with `0 <= I < N`.
    pub fn parse(s: &str) -> Result<Shard, String> {
        let err = || {
            format!(
                "--shard: expected I/N with N >= 1 and 0 <= I < N (0-based, like SLURM_ARRAY_TASK_ID and JOB_COMPLETION_INDEX), got {s:?}"
            )
        };
        let (i, n) = s.trim().split_once('/').ok_or_else(err)?;
        let i: u64 = i.trim().parse().map_err(|_| err())?;
        let n: u64 = n.trim().parse().map_err(|_| err())?;
        if n == 0 || i >= n {
            return Err(err());
        }
        Ok(Shard { index: i, count: n })
    }

    pub fn contains(&self, point: usize) -> bool {
        point as u64 % self.count == self.index
    }

    /// The shard's points of a grid of `points` points, in order.
    pub fn points(&self, points: usize) -> Vec<usize> {
        (0..points).filter(|&p| self.contains(p)).collect()
    }
}

/// Where one coordinate of a probe comes from.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Source {
    Fixed(f64),
    Axis(usize),
}

impl Source {
    fn get(&self, values: &[&AxisValue]) -> f64 {
        match *self {
            Source::Fixed(x) => x,
            Source::Axis(k) => values[k].as_number().unwrap_or(f64::NAN),
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
enum PointForm {
    None,
    Direction {
        azimuth_deg: Source,
        elevation_deg: Source,
        distance_mm: Source,
    },
    Cartesian([Source; 3]),
}

/// What the command line gave (flags parsed to numbers; `unparsable` names the probe flags
/// that were given but could not be parsed, so that they are not reported as missing too).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SweepInput {
    pub scene: PathBuf,
    pub vary: Vec<String>,
    /// Metric names, one per entry.
    pub metrics: Vec<String>,
    pub set: Vec<String>,
    pub rays: Option<u64>,
    pub seed: Option<u64>,
    /// `--point-dir AZ,EL` (degrees).
    pub direction_deg: Option<[f64; 2]>,
    pub distance_mm: Option<f64>,
    pub point_mm: Option<[f64; 3]>,
    pub pixel: Option<[f64; 2]>,
    pub viewpoint_grid: Option<[u32; 2]>,
    pub pupil_samples: Option<u32>,
    pub unparsable: Vec<String>,
}

/// A checked sweep, ready to run.
#[derive(Clone, Debug)]
pub struct Sweep {
    pub scene_path: PathBuf,
    scene_text: String,
    base_dir: PathBuf,
    pub set: Vec<String>,
    pub grid: Grid,
    pub metrics: Vec<Metric>,
    point: PointForm,
    pixel: Option<[Source; 2]>,
    pub viewpoint_grid: [u32; 2],
    pub pupil_samples: u32,
    /// `--rays` and `--seed` as given.
    pub rays: Option<u64>,
    pub seed: Option<u64>,
    /// The scene's (with `--set`) `run.rays` and `run.seed`.
    base_run: RunSpec,
    pub command: String,
    /// Problems that do not stop the sweep (unused flags, a path both set and varied).
    pub warnings: Vec<String>,
    /// Mesh mirrors built for earlier points, shared by the points (and clones of the sweep).
    meshes: Arc<MeshCache>,
}

/// One grid point's result.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    pub index: usize,
    pub seed: u64,
    pub values: Vec<Option<f64>>,
    /// The grid point could not be evaluated (its scene is invalid): every metric is empty.
    pub error: Option<String>,
    /// Why individual metrics are empty, and the scene's warnings.
    pub notes: Vec<String>,
}

fn shell_quote(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "_-./:=,+@%^".contains(c));
    if plain {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

fn join_numbers(v: &[f64]) -> String {
    v.iter()
        .map(|x| format_number(*x))
        .collect::<Vec<_>>()
        .join(",")
}

/// The sweep's identity as a command line: the scene, the `--vary` axes, metrics, probes,
/// `--rays`, `--seed` and `--set` overrides in a fixed order (output, shard and threads are
/// left out: they do not change any row).
pub fn canonical_command(input: &SweepInput) -> String {
    let mut args: Vec<String> = vec![
        "katoptra".into(),
        "sweep".into(),
        input.scene.display().to_string(),
    ];
    for v in &input.vary {
        args.push("--vary".into());
        args.push(v.trim().to_string());
    }
    if !input.metrics.is_empty() {
        args.push("--metric".into());
        args.push(
            input
                .metrics
                .iter()
                .map(|m| m.trim())
                .collect::<Vec<_>>()
                .join(","),
        );
    }
    if let Some(d) = input.direction_deg {
        args.push("--point-dir".into());
        args.push(join_numbers(&d));
    }
    if let Some(d) = input.distance_mm {
        args.push("--distance-mm".into());
        args.push(format_number(d));
    }
    if let Some(p) = input.point_mm {
        args.push("--point-mm".into());
        args.push(join_numbers(&p));
    }
    if let Some(p) = input.pixel {
        args.push("--pixel".into());
        args.push(join_numbers(&p));
    }
    if let Some([nx, ny]) = input.viewpoint_grid {
        args.push("--viewpoint-grid".into());
        args.push(format!("{nx}x{ny}"));
    }
    if let Some(k) = input.pupil_samples {
        args.push("--pupil-samples".into());
        args.push(k.to_string());
    }
    if let Some(r) = input.rays {
        args.push("--rays".into());
        args.push(r.to_string());
    }
    if let Some(s) = input.seed {
        args.push("--seed".into());
        args.push(s.to_string());
    }
    for s in &input.set {
        args.push("--set".into());
        args.push(s.clone());
    }
    args.iter()
        .map(|a| shell_quote(a))
        .collect::<Vec<_>>()
        .join(" ")
}

/// An axis's path in canonical spelling (as given when it is not a scene path).
fn canonical(axis: &Axis) -> String {
    match axis.target {
        AxisTarget::Scene => {
            katoptra_scene::override_path(&axis.path).unwrap_or_else(|| axis.path.clone())
        }
        AxisTarget::Probe(_) => axis.path.clone(),
    }
}

/// True when two axes vary the same path (`occluders[00]` is `occluders[0]`).
fn same_path(a: &Axis, b: &Axis) -> bool {
    a.path == b.path || (a.target == b.target && canonical(a) == canonical(b))
}

/// True when the canonical path `inner` is `outer` or inside it (`occluders[0].radius_mm`
/// is inside `occluders[0]` and `occluders`, not inside `occluders[0].r`); everything is
/// inside the empty path (the scene).
fn within(inner: &str, outer: &str) -> bool {
    katoptra_scene::is_ancestor_or_same(outer, inner)
}

/// The canonical path of the object or array that holds `path` (empty at the top level).
fn parent_path(path: &str) -> &str {
    path.rfind(['.', '[']).map_or("", |i| &path[..i])
}

/// For each value of a scene axis, the fields its override removes besides its own
/// ([`katoptra_scene::override_removes`]); nothing for a probe axis.
fn removed_by_values(axis: &Axis) -> Vec<Vec<String>> {
    match axis.target {
        AxisTarget::Scene => axis
            .values
            .iter()
            .map(|v| katoptra_scene::override_removes(&format!("{}={}", axis.path, v.text())))
            .collect(),
        AxisTarget::Probe(_) => Vec::new(),
    }
}

/// Where the values of `axis` remove the field at the canonical `path` (or one that holds
/// it), given `removed` ([`removed_by_values`]): "at every grid point (setting X removes Y)"
/// or "where it is V1, V2 (setting X=V1 removes Y)"; `None` when none of them does.
fn removal(axis: &Axis, removed: &[Vec<String>], path: &str) -> Option<String> {
    let mut hits: Vec<String> = Vec::new();
    let mut what: Option<&str> = None;
    for (v, fields) in axis.values.iter().zip(removed) {
        if let Some(r) = fields.iter().find(|r| within(path, r)) {
            what.get_or_insert(r);
            hits.push(v.text());
        }
    }
    let what = what?;
    Some(if hits.len() == axis.values.len() {
        format!("at every grid point (setting {} removes {what})", axis.path)
    } else {
        let more = if hits.len() > 3 {
            format!(" and {} more", hits.len() - 3)
        } else {
            String::new()
        };
        format!(
            "where it is {}{more} (setting {}={} removes {what})",
            hits[..hits.len().min(3)].join(", "),
            axis.path,
            hits[0]
        )
    })
}

/// Scene axes that a later axis undoes: each grid point applies the axes first to last, so
/// a later axis whose path is an earlier one's or holds it (`occluders[0]` after
/// `occluders[0].radius_mm`) replaces the earlier one's value, and a later axis that
/// removes an earlier one's field (an exclusive partner: `camera.sensor.distance_mm` after
/// `camera.focus_distance_mm`; see [`katoptra_scene::override_removes`]) leaves it out. Rows
/// would be labelled with the earlier axis's values while its field is not in effect, so
/// each such pair is a problem. An earlier axis that holds a later one (`occluders[0]`,
/// then `occluders[0].radius_mm`) is fine: the later one sets a field of the new value.
/// The same path twice is reported where the axes are parsed.
fn axis_conflicts(axes: &[Axis], removed: &[Vec<Vec<String>>]) -> Vec<String> {
    let mut out = Vec::new();
    let scene = |k: &usize| axes[*k].target == AxisTarget::Scene;
    for j in (0..axes.len()).filter(scene) {
        let later = &axes[j];
        let later_path = canonical(later);
        for i in (0..j).filter(scene) {
            let earlier = &axes[i];
            let earlier_path = canonical(earlier);
            if earlier_path == later_path {
                continue;
            }
            if within(&earlier_path, &later_path) {
                out.push(format!(
                    "--vary {}: replaced by the later --vary {}, which sets all of {} at every grid point, so the {} values would not be in effect; give --vary {} first (an axis inside an earlier one sets a field of its value)",
                    earlier.path, later.path, later.path, earlier.path, later.path
                ));
            } else if let Some(how) = removal(later, &removed[j], &earlier_path) {
                let fix = if removal(earlier, &removed[i], &later_path).is_some() {
                    "the two are exclusive: vary one of them".to_string()
                } else {
                    format!("give --vary {} first", later.path)
                };
                out.push(format!(
                    "--vary {}: removed by the later --vary {} {how}, so the {} values would not be in effect; {fix}",
                    earlier.path, later.path, earlier.path
                ));
            }
        }
    }
    out
}

/// `--set` values that an axis replaces or removes at grid points. The `--set` overrides
/// are applied before the axes, so the axis's value is the one in effect and the rows are
/// labelled by it: a warning, not a problem.
fn set_warnings(set: &[String], axes: &[Axis], removed: &[Vec<Vec<String>>]) -> Vec<String> {
    let mut out = Vec::new();
    for s in set {
        let Some(path) = s.split_once('=').map(|(p, _)| p.trim()) else {
            continue;
        };
        let Some(set_path) = katoptra_scene::override_path(path) else {
            continue;
        };
        for (axis, removed) in axes.iter().zip(removed) {
            if axis.target != AxisTarget::Scene {
                continue;
            }
            let axis_path = canonical(axis);
            if set_path == axis_path {
                out.push(format!(
                    "--set {path}: also varied; the --vary values replace it"
                ));
            } else if within(&set_path, &axis_path) {
                out.push(format!(
                    "--set {path}: inside the varied {}; the --vary values replace it",
                    axis.path
                ));
            } else if let Some(how) = removal(axis, removed, &set_path) {
                out.push(format!(
                    "--set {path}: removed by --vary {} {how}; the --vary values are in effect there",
                    axis.path
                ));
            }
        }
    }
    out
}

/// Most documents one axis's values are checked against ([`axis_value_problems`]).
const MAX_CONTEXTS: usize = 64;

/// A document that an axis's values are applied to at some grid points, and the earlier
/// axes' values (`path=value`) that made it differ for this axis.
struct Context {
    doc: Value,
    label: Vec<String>,
}

/// The scenes that `axis`'s values meet at the grid points: `base` (the file with the
/// `--set` overrides) with a value of every earlier axis applied, first to last, as the
/// points are built. Only what decides an override at `axis`'s path matters
/// ([`katoptra_scene::override_scope`]), so one document is kept for each distinct scope,
/// and only earlier axes that can change it are applied: those whose path's parent holds
/// `axis`'s path (an axis elsewhere changes nothing along it; the fields an override
/// removes are beside it). A value that an earlier axis rejects is left out (it is that
/// axis's problem); when it rejects all of them, the document stays as it was, so that this
/// axis is still checked. At most [`MAX_CONTEXTS`]: beyond that, points whose override
/// fails become error rows.
fn contexts(base: &Value, earlier: &[Axis], axis: &Axis) -> Vec<Context> {
    let path = canonical(axis);
    let key = |d: &Value| katoptra_scene::override_scope(d, &path).to_string();
    let mut out = vec![Context {
        doc: base.clone(),
        label: Vec::new(),
    }];
    for a in earlier {
        if a.target != AxisTarget::Scene || !within(&path, parent_path(&canonical(a))) {
            continue;
        }
        let mut next: Vec<Context> = Vec::new();
        let mut keys = std::collections::HashSet::new();
        for c in out {
            let before = key(&c.doc);
            let mut applied = false;
            for v in &a.values {
                let spec = format!("{}={}", a.path, v.text());
                let mut doc = c.doc.clone();
                if katoptra_scene::apply_overrides(&mut doc, std::slice::from_ref(&spec)).is_err() {
                    continue;
                }
                applied = true;
                let k = key(&doc);
                if next.len() < MAX_CONTEXTS && !keys.contains(&k) {
                    let mut label = c.label.clone();
                    if k != before {
                        label.push(spec);
                    }
                    keys.insert(k);
                    next.push(Context { doc, label });
                }
            }
            if !applied && next.len() < MAX_CONTEXTS && keys.insert(before) {
                next.push(c);
            }
        }
        out = next;
    }
    out
}

/// The problems of a scene axis's values: each value must apply (as `--set` would apply it)
/// to the scene it meets at every grid point ([`contexts`]). An unknown path is reported
/// once; a rejected value once, with the first scene that rejects it (naming the earlier
/// axes' values that lead there when other points accept it); three values at most, then
/// how many more.
fn axis_value_problems(base: &Value, earlier: &[Axis], axis: &Axis) -> Vec<String> {
    let contexts = contexts(base, earlier, axis);
    let mut seen: Vec<String> = Vec::new();
    let mut bad_values = 0usize;
    for value in &axis.values {
        let text = value.text();
        let spec = [format!("{}={text}", axis.path)];
        let mut first: Option<(Vec<katoptra_scene::SceneError>, &Context)> = None;
        let mut failed = 0usize;
        for c in &contexts {
            let mut copy = c.doc.clone();
            if let Err(errors) = katoptra_scene::apply_overrides(&mut copy, &spec) {
                failed += 1;
                first.get_or_insert((errors, c));
            }
        }
        let Some((errors, context)) = first else {
            continue;
        };
        let place = if failed < contexts.len() && !context.label.is_empty() {
            format!(" (where --vary {})", context.label.join(", --vary "))
        } else {
            String::new()
        };
        let mut rejected = false;
        for e in errors {
            let unknown = e.message.starts_with("unknown scene path")
                || e.message.starts_with("malformed path");
            let msg = if unknown {
                format!("--vary {}: {}{place}", axis.path, e.message)
            } else {
                rejected = true;
                format!("--vary {}: value {text}: {}{place}", axis.path, e.message)
            };
            if unknown && seen.iter().any(|s| s == &msg) {
                continue;
            }
            if !unknown && bad_values >= 3 {
                continue;
            }
            seen.push(msg);
        }
        bad_values += usize::from(rejected);
    }
    if bad_values > 3 {
        seen.push(format!(
            "--vary {}: {} more value(s) rejected",
            axis.path,
            bad_values - 3
        ));
    }
    seen
}

/// Checks a sweep before anything runs: the scene file is readable JSON, every `--set`
/// applies, every `--vary` is well formed, names a scene path (or a probe path) and every one
/// of its values is accepted for that path (as `--set` would accept it) in the scene it meets
/// at the grid points, after the `--set` overrides and the earlier axes ([`contexts`]), no
/// later axis undoes an earlier one ([`axis_conflicts`]), the metrics exist, and the probes
/// the metrics need are given. Every problem is returned at once, each naming
/// its flag. A grid point whose *scene* turns out invalid (a sensor closer than f) is not a
/// problem here: it becomes an error row.
pub fn prepare(input: &SweepInput) -> Result<Sweep, Vec<String>> {
    let mut problems: Vec<String> = Vec::new();
    let mut warnings: Vec<String> = Vec::new();
    // Scene file.
    let scene_text = match std::fs::read_to_string(&input.scene) {
        Ok(t) => Some(t),
        Err(_) => {
            match katoptra_scene::load_scene(&input.scene, &input.set) {
                Err(e) => problems.extend(e.iter().map(|e| e.to_string())),
                Ok(_) => problems.push(format!(
                    "{}: cannot read the scene file",
                    input.scene.display()
                )),
            }
            None
        }
    };
    let mut base: Option<Value> = None;
    if let Some(text) = &scene_text {
        match serde_json::from_str::<Value>(text) {
            Ok(v) => base = Some(v),
            Err(_) => match katoptra_scene::load_scene(&input.scene, &input.set) {
                Err(e) => problems.extend(e.iter().map(|e| e.to_string())),
                Ok(_) => problems.push(format!("{}: invalid JSON", input.scene.display())),
            },
        }
    }
    if let Some(doc) = &mut base
        && let Err(errors) = katoptra_scene::apply_overrides(doc, &input.set)
    {
        problems.extend(errors.iter().map(|e| e.to_string()));
    }
    // Axes.
    let mut axes: Vec<Axis> = Vec::new();
    for v in &input.vary {
        match parse_vary(v) {
            Ok(axis) => {
                if let Some(first) = axes.iter().find(|a| same_path(a, &axis)) {
                    problems.push(if first.path == axis.path {
                        format!(
                            "--vary {}: given twice; give each path once (a list takes several values: {}=V1,V2)",
                            axis.path, axis.path
                        )
                    } else {
                        format!(
                            "--vary {}: the same path as --vary {}; give each path once (a list takes several values: {}=V1,V2)",
                            axis.path, first.path, first.path
                        )
                    });
                    continue;
                }
                axes.push(axis);
            }
            Err(e) => problems.push(e),
        }
    }
    let removed = if axes.len() > 1 || !input.set.is_empty() {
        axes.iter().map(removed_by_values).collect()
    } else {
        vec![Vec::new(); axes.len()]
    };
    problems.extend(axis_conflicts(&axes, &removed));
    if let Some(doc) = &base {
        for (k, axis) in axes.iter().enumerate() {
            if axis.target == AxisTarget::Scene {
                problems.extend(axis_value_problems(doc, &axes[..k], axis));
            }
        }
        warnings.extend(set_warnings(&input.set, &axes, &removed));
    }
    for axis in &axes {
        if let AxisTarget::Probe(p) = axis.target {
            for v in &axis.values {
                let x = v.as_number().unwrap_or(f64::NAN);
                match p {
                    ProbePath::DistanceMm if x <= 0.0 => problems.push(format!(
                        "--vary {}: must be > 0, got {}",
                        axis.path,
                        v.text()
                    )),
                    ProbePath::DistanceMm if x > MAX_POINT_DISTANCE_MM => problems.push(format!(
                        "--vary {}: must be at most {MAX_POINT_DISTANCE_MM:.0e} (the farthest \
                             world point a spot is traced from), got {}",
                        axis.path,
                        v.text()
                    )),
                    ProbePath::PixelX | ProbePath::PixelY if x.abs() > MAX_PIXEL_COORDINATE_PX => {
                        problems.push(format!(
                            "--vary {}: must be within +-{MAX_PIXEL_COORDINATE_PX:.0e} px (the \
                             sensor point from which a footprint is traced), got {}",
                            axis.path,
                            v.text()
                        ))
                    }
                    ProbePath::ElevationDeg if !(-90.0..=90.0).contains(&x) => {
                        problems.push(format!(
                            "--vary {}: must be in [-90, 90], got {}",
                            axis.path,
                            v.text()
                        ))
                    }
                    _ => continue,
                }
                break;
            }
        }
    }
    let grid = match Grid::new(axes) {
        Ok(g) => Some(g),
        Err(e) => {
            problems.push(e);
            None
        }
    };
    // Metrics.
    let mut metrics: Vec<Metric> = Vec::new();
    if input.metrics.is_empty() {
        problems.push(
            "--metric: give at least one metric, e.g. --metric spot_rms_px (docs/sweeps.md#metrics)"
                .into(),
        );
    }
    for name in &input.metrics {
        match parse_metric(name) {
            Ok(m) => {
                if metrics.iter().any(|x| x.kind == m.kind) {
                    problems.push(format!("--metric {}: given twice", m.name));
                } else {
                    metrics.push(m);
                }
            }
            Err(e) => problems.push(format!("--metric {}: {e}", name.trim())),
        }
    }
    let uses = |f: Family| metrics.iter().any(|m| m.kind.family() == f);
    // Probes.
    let axis_of = |p: ProbePath| -> Option<usize> {
        grid.as_ref()?
            .axes
            .iter()
            .position(|a| a.target == AxisTarget::Probe(p))
    };
    let dir_axes = [
        ProbePath::AzimuthDeg,
        ProbePath::ElevationDeg,
        ProbePath::DistanceMm,
    ];
    let xyz_axes = [ProbePath::XMm, ProbePath::YMm, ProbePath::ZMm];
    let any_dir = input.direction_deg.is_some()
        || input.distance_mm.is_some()
        || dir_axes.iter().any(|p| axis_of(*p).is_some());
    let any_xyz = input.point_mm.is_some() || xyz_axes.iter().any(|p| axis_of(*p).is_some());
    let point_flags_bad = input
        .unparsable
        .iter()
        .any(|f| ["--point-dir", "--distance-mm", "--point-mm"].contains(&f.as_str()));
    let mut point = PointForm::None;
    if any_dir && any_xyz {
        problems.push(
            "--point-mm: give the world point either by direction (--point-dir, --distance-mm, point.azimuth_deg, point.elevation_deg, point.distance_mm) or by position (--point-mm, point.x_mm, point.y_mm, point.z_mm), not both"
                .into(),
        );
    } else if any_dir {
        let az = axis_of(ProbePath::AzimuthDeg)
            .map(Source::Axis)
            .or(input.direction_deg.map(|d| Source::Fixed(d[0])));
        let el = axis_of(ProbePath::ElevationDeg)
            .map(Source::Axis)
            .or(input.direction_deg.map(|d| Source::Fixed(d[1])));
        let dist = axis_of(ProbePath::DistanceMm)
            .map(Source::Axis)
            .or(input.distance_mm.map(Source::Fixed));
        match (az, el, dist) {
            (Some(a), Some(e), Some(d)) => {
                point = PointForm::Direction {
                    azimuth_deg: a,
                    elevation_deg: e,
                    distance_mm: d,
                }
            }
            _ if point_flags_bad => {}
            (a, e, _) => {
                if a.is_none() || e.is_none() {
                    problems.push(
                        "--point-dir: the world point's direction is incomplete: give --point-dir AZ_DEG,EL_DEG (or vary point.azimuth_deg and point.elevation_deg)"
                            .into(),
                    );
                } else {
                    problems.push(
                        "--distance-mm: the world point's distance is missing: give --distance-mm D (or vary point.distance_mm)"
                            .into(),
                    );
                }
            }
        }
    } else if any_xyz {
        let get = |k: usize| {
            axis_of(xyz_axes[k])
                .map(Source::Axis)
                .or(input.point_mm.map(|p| Source::Fixed(p[k])))
        };
        match (get(0), get(1), get(2)) {
            (Some(x), Some(y), Some(z)) => point = PointForm::Cartesian([x, y, z]),
            _ if point_flags_bad => {}
            _ => problems.push(
                "--point-mm: the world point is incomplete: give --point-mm X,Y,Z (or vary all of point.x_mm, point.y_mm, point.z_mm)"
                    .into(),
            ),
        }
    }
    if uses(Family::Spot) && point == PointForm::None && !any_dir && !any_xyz && !point_flags_bad {
        problems.push(
            "--point-dir: spot metrics need the world point: --point-dir AZ_DEG,EL_DEG with --distance-mm D, or --point-mm X,Y,Z"
                .into(),
        );
    }
    if !uses(Family::Spot) && (any_dir || any_xyz) {
        warnings.push(
            "--point-dir/--point-mm: the world point is used by spot metrics only, and none is asked for"
                .into(),
        );
    }
    let px_axis = axis_of(ProbePath::PixelX);
    let py_axis = axis_of(ProbePath::PixelY);
    let pixel_bad = input.unparsable.iter().any(|f| f == "--pixel");
    let px = px_axis
        .map(Source::Axis)
        .or(input.pixel.map(|p| Source::Fixed(p[0])));
    let py = py_axis
        .map(Source::Axis)
        .or(input.pixel.map(|p| Source::Fixed(p[1])));
    let pixel = match (px, py) {
        (Some(x), Some(y)) => Some([x, y]),
        _ => None,
    };
    if uses(Family::Footprint) && pixel.is_none() && !pixel_bad {
        problems.push(
            "--pixel: footprint metrics need the sensor point: --pixel X,Y (or vary pixel.x_px and pixel.y_px)"
                .into(),
        );
    }
    if !uses(Family::Footprint) && (input.pixel.is_some() || px_axis.is_some() || py_axis.is_some())
    {
        warnings.push("--pixel: used by footprint metrics only, and none is asked for".into());
    }
    if !uses(Family::Viewpoint) && (input.viewpoint_grid.is_some() || input.pupil_samples.is_some())
    {
        warnings.push(
            "--viewpoint-grid/--pupil-samples: used by viewpoint metrics only, and none is asked for"
                .into(),
        );
    }
    let viewpoint_grid = input.viewpoint_grid.unwrap_or(DEFAULT_VIEWPOINT_GRID);
    let pupil_samples = input.pupil_samples.unwrap_or(DEFAULT_PUPIL_SAMPLES);
    for bundle in [Bundle::Chief, Bundle::Pupil] {
        let rays = viewpoint_rays(viewpoint_grid, pupil_samples, bundle);
        let used = metrics
            .iter()
            .any(|m| matches!(m.kind, MetricKind::Viewpoint(b, _) if b == bundle));
        if used && rays > MAX_VIEWPOINT_RAYS {
            let [nx, ny] = viewpoint_grid;
            let (flags, per_pixel) = match bundle {
                Bundle::Chief => ("--viewpoint-grid", String::new()),
                Bundle::Pupil => (
                    "--viewpoint-grid/--pupil-samples",
                    format!(" times {pupil_samples} pupil samples"),
                ),
            };
            problems.push(format!(
                "{flags}: {nx}x{ny} pixels{per_pixel} is {rays} rays a grid point, more than the {MAX_VIEWPOINT_RAYS} whose lines can be kept for the fit (56 bytes each); use a coarser grid or fewer samples"
            ));
        }
    }
    if !problems.is_empty() {
        return Err(problems);
    }
    let (Some(scene_text), Some(base), Some(grid)) = (scene_text, base, grid) else {
        return Err(vec![
            "internal error: the sweep could not be prepared".into(),
        ]);
    };
    let base_run = base
        .get("run")
        .cloned()
        .and_then(|v| serde_json::from_value::<RunSpec>(v).ok())
        .unwrap_or_default();
    Ok(Sweep {
        base_dir: input
            .scene
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."))
            .to_path_buf(),
        scene_path: input.scene.clone(),
        scene_text,
        set: input.set.clone(),
        grid,
        metrics,
        point,
        pixel,
        viewpoint_grid,
        pupil_samples,
        rays: input.rays,
        seed: input.seed,
        base_run,
        command: canonical_command(input),
        warnings,
        meshes: Arc::default(),
    })
}

/// One line: newlines and carriage returns become spaces.
fn one_line(s: &str) -> String {
    s.replace(['\r', '\n'], " ")
}

/// A CSV field (RFC 4180): quoted when it holds a comma, a quote or surrounding spaces.
fn csv_field(s: &str) -> String {
    let s = one_line(s);
    if s.contains([',', '"']) || s.starts_with(' ') || s.ends_with(' ') {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s
    }
}

impl Sweep {
    pub fn points(&self) -> usize {
        self.grid.points()
    }

    /// `--rays`, else the scene's `run.rays` (with `--set`).
    pub fn base_rays(&self) -> u64 {
        self.rays.unwrap_or(self.base_run.rays)
    }

    /// `--seed`, else the scene's `run.seed` (with `--set`).
    pub fn base_seed(&self) -> u64 {
        self.seed.unwrap_or(self.base_run.seed)
    }

    /// The metrics' names, in column order.
    pub fn metric_names(&self) -> Vec<String> {
        self.metrics.iter().map(|m| m.name.clone()).collect()
    }

    /// The columns: `index`, `seed`, the varied paths, the metrics, `error`, `notes`.
    pub fn columns(&self) -> Vec<String> {
        columns(&self.grid, &self.metric_names())
    }

    fn probe_at(&self, values: &[&AxisValue], rays: u64) -> Probe {
        let point_system_mm = match &self.point {
            PointForm::None => None,
            PointForm::Direction {
                azimuth_deg,
                elevation_deg,
                distance_mm,
            } => {
                let (az, el, d) = (
                    azimuth_deg.get(values),
                    elevation_deg.get(values),
                    distance_mm.get(values),
                );
                Some(direction_from_az_el(az.to_radians(), el.to_radians()) * d)
            }
            PointForm::Cartesian(s) => Some(Vec3::new(
                s[0].get(values),
                s[1].get(values),
                s[2].get(values),
            )),
        };
        Probe {
            point_system_mm,
            pixel: self
                .pixel
                .map(|[x, y]| Vec2::new(x.get(values), y.get(values))),
            viewpoint_grid: self.viewpoint_grid,
            pupil_samples: self.pupil_samples,
            rays,
        }
    }

    /// Mesh mirrors built for the points so far and kept for the next ones (at most
    /// `katoptra_scene::MESH_CACHE_ENTRIES`).
    pub fn cached_meshes(&self) -> usize {
        self.meshes.len()
    }

    /// Evaluates grid point `index`.
    pub fn run_point(&self, index: usize) -> Row {
        let values = self.grid.values(index);
        let mut overrides = self.set.clone();
        for (axis, v) in self.grid.axes.iter().zip(&values) {
            if axis.target == AxisTarget::Scene {
                overrides.push(format!("{}={}", axis.path, v.text()));
            }
        }
        let loaded = katoptra_scene::load_scene_str_with(
            &self.scene_text,
            &self.base_dir,
            &overrides,
            &self.meshes,
        );
        match loaded {
            Err(errors) => Row {
                index,
                seed: point_seed(self.base_seed(), index as u64),
                values: vec![None; self.metrics.len()],
                error: Some(
                    errors
                        .iter()
                        .map(|e| one_line(&e.to_string()))
                        .collect::<Vec<_>>()
                        .join("; "),
                ),
                notes: Vec::new(),
            },
            Ok(scene) => {
                let rays = self.rays.unwrap_or(scene.run.rays);
                let seed = point_seed(self.seed.unwrap_or(scene.run.seed), index as u64);
                let probe = self.probe_at(&values, rays);
                let eval = evaluate(&scene.rig, &self.metrics, &probe, seed);
                let mut notes: Vec<String> = scene
                    .warnings
                    .iter()
                    .map(|w| format!("scene warning: {w}"))
                    .collect();
                notes.extend(eval.notes);
                Row {
                    index,
                    seed,
                    values: eval.values,
                    error: None,
                    notes,
                }
            }
        }
    }

    /// Evaluates the grid points of `shard` (all with `None`) in parallel; the rows come
    /// back in index order. `progress(done, total)` is called after each point.
    pub fn run(&self, shard: Option<Shard>, progress: &(dyn Fn(usize, usize) + Sync)) -> Vec<Row> {
        let indices: Vec<usize> = match shard {
            Some(s) => s.points(self.points()),
            None => (0..self.points()).collect(),
        };
        let total = indices.len();
        let done = AtomicUsize::new(0);
        indices
            .par_iter()
            .map(|&i| {
                let row = self.run_point(i);
                progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
                row
            })
            .collect()
    }

    /// Everything that identifies the sweep (no shard, output or thread count): the JSON
    /// file's `sweep` object; the CSV's comment lines say the same in short.
    pub fn header(&self) -> Value {
        let metrics: Vec<Value> = self
            .metrics
            .iter()
            .map(|m| json!({"name": m.name, "unit": m.unit, "description": m.description}))
            .collect();
        let src = |s: &Source| match s {
            Source::Fixed(x) => json!(x),
            Source::Axis(k) => json!(format!("varied: {}", self.grid.axes[*k].path)),
        };
        let point = match &self.point {
            PointForm::None => Value::Null,
            PointForm::Direction {
                azimuth_deg,
                elevation_deg,
                distance_mm,
            } => json!({
                "azimuth_deg": src(azimuth_deg),
                "elevation_deg": src(elevation_deg),
                "distance_mm": src(distance_mm),
            }),
            PointForm::Cartesian(s) => json!({
                "x_mm": src(&s[0]), "y_mm": src(&s[1]), "z_mm": src(&s[2]),
            }),
        };
        let pixel = match &self.pixel {
            None => Value::Null,
            Some([x, y]) => json!({"x_px": src(x), "y_px": src(y)}),
        };
        let uses = |f: Family| self.metrics.iter().any(|m| m.kind.family() == f);
        json!({
            "katoptra_version": env!("CARGO_PKG_VERSION"),
            "command": self.command,
            "scene": self.scene_path.display().to_string(),
            "scene_fnv1a64": format!("{:016x}", fnv1a64(self.scene_text.as_bytes())),
            "set": self.set,
            "seed": self.base_seed(),
            "seed_source": if self.seed.is_some() { "--seed" } else { "the scene's run.seed" },
            "point_seeds": "seed column = splitmix64(splitmix64(seed) ^ index) (docs/sweeps.md#seeds)",
            "rays": self.base_rays(),
            "rays_source": if self.rays.is_some() { "--rays" } else { "the scene's run.rays" },
            "grid": grid_json(&self.grid),
            "metrics": metrics,
            "probe": {
                "point": if uses(Family::Spot) { point } else { Value::Null },
                "pixel": if uses(Family::Footprint) { pixel } else { Value::Null },
                "viewpoint_grid": if uses(Family::Viewpoint) { json!(self.viewpoint_grid) } else { Value::Null },
                "pupil_samples": if uses(Family::Viewpoint) { json!(self.pupil_samples) } else { Value::Null },
            },
            "columns": self.columns(),
        })
    }

    /// The CSV comment lines (without `# ` and without the shard line).
    pub fn csv_header_lines(&self) -> Vec<String> {
        let h = self.header();
        let s = |k: &str| h[k].as_str().unwrap_or_default().to_string();
        vec![
            format!("{FORMAT} (docs/sweeps.md)"),
            format!("command: {}", s("command")),
            format!("katoptra_version: {}", s("katoptra_version")),
            format!("scene: {}", s("scene")),
            format!("scene_fnv1a64: {}", s("scene_fnv1a64")),
            format!(
                "seed: {} (from {}; each row's seed column is its own)",
                self.base_seed(),
                s("seed_source")
            ),
            format!("rays: {} (from {})", self.base_rays(), s("rays_source")),
            format!("points: {}", self.points()),
            format!("grid: {}", grid_line(&self.grid)),
        ]
    }

    /// One row as a CSV line (without the newline).
    pub fn csv_row(&self, row: &Row) -> String {
        csv_row(&self.grid, row)
    }

    /// One row as compact JSON.
    pub fn json_row(&self, row: &Row) -> String {
        json_row(&self.grid, &self.metric_names(), row)
    }

    /// The whole output file for `rows` (all of them, or one shard's).
    pub fn render(&self, format: OutputFormat, shard: Option<Shard>, rows: &[Row]) -> String {
        match format {
            OutputFormat::Csv => {
                let lines: Vec<String> = rows.iter().map(|r| self.csv_row(r)).collect();
                render_csv(
                    &self.csv_header_lines(),
                    shard,
                    &csv_column_line(&self.columns()),
                    &lines,
                )
            }
            OutputFormat::Json => {
                let rows: Vec<String> = rows.iter().map(|r| self.json_row(r)).collect();
                render_json(&json_header_text(&self.header()), shard, &rows)
            }
        }
    }
}

/// The columns of a sweep with this grid and these metrics: `index`, `seed`, the varied
/// paths, the metrics, `error`, `notes`.
fn columns(grid: &Grid, metrics: &[String]) -> Vec<String> {
    let mut c = vec!["index".to_string(), "seed".to_string()];
    c.extend(grid.axes.iter().map(|a| a.path.clone()));
    c.extend(metrics.iter().cloned());
    c.push("error".into());
    c.push("notes".into());
    c
}

/// The CSV column line.
fn csv_column_line(columns: &[String]) -> String {
    columns
        .iter()
        .map(|c| csv_field(c))
        .collect::<Vec<_>>()
        .join(",")
}

/// The JSON header's `grid` object.
fn grid_json(grid: &Grid) -> Value {
    let axes: Vec<Value> = grid
        .axes
        .iter()
        .map(|a| {
            json!({
                "path": a.path,
                "spec": a.spec,
                "kind": match a.target { AxisTarget::Scene => "scene", AxisTarget::Probe(_) => "probe" },
                "values": a.values.iter().map(AxisValue::to_json).collect::<Vec<_>>(),
            })
        })
        .collect();
    json!({
        "points": grid.points(),
        "order": "row-major: the first --vary varies slowest, the last fastest",
        "axes": axes,
    })
}

const GRID_LINE_NO_AXES: &str = "no --vary: one point, the scene as given";
const GRID_LINE_END: &str = "; the first --vary varies slowest";

/// The CSV header's `grid:` line (after `grid: `).
fn grid_line(grid: &Grid) -> String {
    if grid.axes.is_empty() {
        GRID_LINE_NO_AXES.to_string()
    } else {
        let axes: Vec<String> = grid
            .axes
            .iter()
            .map(|a| format!("{}={} ({} values)", a.path, a.spec, a.values.len()))
            .collect();
        one_line(&format!("{}{GRID_LINE_END}", axes.join(" x ")))
    }
}

/// One row as a CSV line (without the newline); the axis cells are the grid's values at the
/// row's index.
fn csv_row(grid: &Grid, row: &Row) -> String {
    let mut cells = vec![row.index.to_string(), row.seed.to_string()];
    for v in grid.values(row.index) {
        cells.push(csv_field(&v.text()));
    }
    for v in &row.values {
        cells.push(v.map(format_number).unwrap_or_default());
    }
    cells.push(row.error.as_deref().map(csv_field).unwrap_or_default());
    cells.push(csv_field(&row.notes.join("; ")));
    cells.join(",")
}

/// One row as compact JSON; the axis values are the grid's at the row's index.
fn json_row(grid: &Grid, metrics: &[String], row: &Row) -> String {
    let mut m = Map::new();
    m.insert("index".into(), json!(row.index));
    m.insert("seed".into(), json!(row.seed));
    for (a, v) in grid.axes.iter().zip(grid.values(row.index)) {
        m.insert(a.path.clone(), v.to_json());
    }
    for (name, v) in metrics.iter().zip(&row.values) {
        m.insert(
            name.clone(),
            match v {
                Some(x) if x.is_finite() => json!(x),
                _ => Value::Null,
            },
        );
    }
    m.insert(
        "error".into(),
        row.error.as_ref().map_or(Value::Null, |e| json!(e)),
    );
    m.insert(
        "notes".into(),
        if row.notes.is_empty() {
            Value::Null
        } else {
            json!(row.notes.join("; "))
        },
    );
    Value::Object(m).to_string()
}

/// The `sweep` object as embedded in the JSON file: pretty-printed, indented by two spaces.
fn json_header_text(header: &Value) -> String {
    let pretty = serde_json::to_string_pretty(header).unwrap_or_else(|_| "{}".into());
    pretty.replace('\n', "\n  ")
}

fn shard_line(shard: Option<Shard>) -> String {
    match shard {
        None => "shard: all".into(),
        Some(s) => format!(
            "shard: {}/{} (the points with index mod {} = {})",
            s.index, s.count, s.count, s.index
        ),
    }
}

fn render_csv(
    header_lines: &[String],
    shard: Option<Shard>,
    columns: &str,
    rows: &[String],
) -> String {
    let mut out = String::new();
    for l in header_lines {
        let _ = writeln!(out, "# {l}");
    }
    let _ = writeln!(out, "# {}", shard_line(shard));
    let _ = writeln!(out, "{columns}");
    for r in rows {
        let _ = writeln!(out, "{r}");
    }
    out
}

fn render_json(header_text: &str, shard: Option<Shard>, rows: &[String]) -> String {
    let mut out = String::new();
    out.push_str("{\n");
    let _ = writeln!(out, "  \"format\": \"{FORMAT}\",");
    let _ = writeln!(out, "  \"sweep\": {header_text},");
    match shard {
        None => out.push_str("  \"shard\": null,\n"),
        Some(s) => {
            let _ = writeln!(
                out,
                "  \"shard\": {{\"index\": {}, \"count\": {}}},",
                s.index, s.count
            );
        }
    }
    if rows.is_empty() {
        out.push_str("  \"rows\": []\n");
    } else {
        out.push_str("  \"rows\": [\n");
        for (k, r) in rows.iter().enumerate() {
            out.push_str("    ");
            out.push_str(r);
            out.push_str(if k + 1 < rows.len() { ",\n" } else { "\n" });
        }
        out.push_str("  ]\n");
    }
    out.push_str("}\n");
    out
}

/// A sweep output file read back for [`merge`].
#[derive(Clone, Debug, PartialEq)]
pub struct SweepFile {
    pub format: OutputFormat,
    /// What must be identical across the shards of one sweep: CSV comment lines (without
    /// the shard line) and the column line; the JSON `sweep` object's text.
    header: Vec<String>,
    columns: String,
    pub points: usize,
    pub shard: Option<Shard>,
    /// `(index, text)` of each row as written.
    pub rows: Vec<(usize, String)>,
}

/// The format of a sweep file from its first character (`#` CSV, `{` JSON).
pub fn detect_format(text: &str) -> Option<OutputFormat> {
    match text.trim_start().chars().next() {
        Some('#') => Some(OutputFormat::Csv),
        Some('{') => Some(OutputFormat::Json),
        _ => None,
    }
}

fn parse_shard_line(rest: &str) -> Result<Option<Shard>, String> {
    let rest = rest.trim();
    if rest == "all" {
        return Ok(None);
    }
    let spec = rest.split_whitespace().next().unwrap_or_default();
    Shard::parse(spec)
        .map(Some)
        .map_err(|_| format!("malformed shard line {rest:?}"))
}

#[derive(Deserialize)]
struct RawFile<'a> {
    format: String,
    #[serde(borrow)]
    sweep: &'a RawValue,
    shard: Option<Shard>,
    #[serde(borrow)]
    rows: Vec<&'a RawValue>,
}

/// Most problems listed for one file; the others are counted.
const MAX_FILE_PROBLEMS: usize = 20;

/// The grid of `PATH=SPEC` axes, each parsed again as `--vary` parses it. `points` is what
/// the header says: parsing stops at the first axis that takes the grid beyond it, so that a
/// header cannot make this build more axis values than its own point count allows.
fn grid_of_specs(specs: &[String], points: u64) -> Result<Grid, String> {
    let mut axes = Vec::with_capacity(specs.len());
    let mut product: u64 = 1;
    for spec in specs {
        let axis = parse_vary(spec)?;
        product = product.saturating_mul(axis.values.len() as u64);
        if product > points {
            return Err(format!(
                "{}: the axes up to it make {product} points, more than the header's {points}",
                axis.path
            ));
        }
        axes.push(axis);
    }
    Grid::new(axes)
}

/// The grid that a CSV header's `grid:` line (after `grid: `) describes, of the header's
/// `points` points. It must be the line that [`grid_line`] writes for that grid.
fn parse_grid_line(text: &str, points: u64) -> Result<Grid, String> {
    let mut specs = Vec::new();
    let mut product: u64 = 1;
    if text != GRID_LINE_NO_AXES {
        let body = text
            .strip_suffix(GRID_LINE_END)
            .ok_or_else(|| format!("the '# grid:' line does not end in {GRID_LINE_END:?}"))?;
        for part in body.split(" values) x ") {
            let part = part.strip_suffix(" values)").unwrap_or(part);
            let Some((vary, Ok(n))) = part
                .rsplit_once(" (")
                .map(|(vary, n)| (vary, n.parse::<u64>()))
            else {
                return Err(format!(
                    "the '# grid:' line: {part:?} is not PATH=SPEC (N values)"
                ));
            };
            product = product.saturating_mul(n);
            specs.push(vary.to_string());
        }
    }
    // Checked before any axis is parsed (a range's values are made).
    if product != points {
        return Err(format!(
            "the '# points:' line says {points}, but the '# grid:' line's axes make {} points",
            if product == u64::MAX {
                "too many".to_string()
            } else {
                product.to_string()
            }
        ));
    }
    let grid = grid_of_specs(&specs, points).map_err(|e| format!("the '# grid:' line: {e}"))?;
    let again = grid_line(&grid);
    if again != text {
        return Err(format!(
            "the '# grid:' line is not what katoptra sweep writes for its axes ({again:?})"
        ));
    }
    Ok(grid)
}

/// Splits CSV lines into their cells (RFC 4180) with one `csv_core` parser for all of them
/// (building the parser costs more than parsing a row).
struct CsvCells {
    parser: csv_core::Reader,
    out: Vec<u8>,
    ends: Vec<usize>,
}

impl CsvCells {
    fn new() -> CsvCells {
        CsvCells {
            parser: csv_core::Reader::new(),
            out: Vec::new(),
            ends: Vec::new(),
        }
    }

    /// The cells of the (first) record in `line`.
    fn of(&mut self, line: &str) -> Vec<String> {
        self.parser.reset();
        let mut input = line.as_bytes();
        // Unquoting only shortens a cell, and n bytes hold at most n + 1 cells.
        self.out.resize(input.len() + 1, 0);
        self.ends.resize(input.len() + 2, 0);
        let (mut nout, mut nend) = (0, 0);
        // The whole line, then the end of the input, which ends the record.
        for _ in 0..3 {
            let (result, nin, o, e) =
                self.parser
                    .read_record(input, &mut self.out[nout..], &mut self.ends[nend..]);
            input = &input[nin..];
            nout += o;
            nend += e;
            if !matches!(result, csv_core::ReadRecordResult::InputEmpty) {
                break;
            }
        }
        let mut start = 0;
        self.ends[..nend]
            .iter()
            .map(|&end| {
                let cell = String::from_utf8_lossy(&self.out[start..end]).into_owned();
                start = end;
                cell
            })
            .collect()
    }
}

/// A line without its `\n` (or `\r\n`), as [`str::lines`] gives it.
fn strip_newline(line: &str) -> &str {
    match line.strip_suffix('\n') {
        Some(l) => l.strip_suffix('\r').unwrap_or(l),
        None => line,
    }
}

/// What a sweep file's header says its rows are: enough to write each row again as
/// `katoptra sweep` writes it ([`csv_row`], [`json_row`]), and so to refuse a row that the
/// sweep could not have written.
struct Layout {
    grid: Grid,
    metrics: Vec<String>,
    columns: Vec<String>,
    /// The sweep's seed: `--seed`, else the scene's `run.seed`.
    seed: u64,
    /// No `--seed`, and an axis varies `run` or `run.seed`: the seed of a point whose scene
    /// loads is derived from that scene's `run.seed`, which the header does not give.
    seed_varies: bool,
}

impl Layout {
    fn new(grid: Grid, metrics: Vec<String>, seed: u64, seed_from_flag: bool) -> Layout {
        let seed_varies = !seed_from_flag
            && grid
                .axes
                .iter()
                .any(|a| a.path == "run" || a.path == "run.seed");
        Layout {
            columns: columns(&grid, &metrics),
            grid,
            metrics,
            seed,
            seed_varies,
        }
    }

    /// The axes' columns: `2..2 + axes`.
    fn is_axis_column(&self, k: usize) -> bool {
        (2..2 + self.grid.axes.len()).contains(&k)
    }

    /// Problems with a row's seed and error, as read back: the seed is
    /// [`point_seed`]`(seed, index)` (as [`Sweep::run_point`] derives it), and an error row has
    /// neither metric values nor notes.
    fn check_row(&self, row: &Row) -> Vec<String> {
        let mut problems = Vec::new();
        if row.error.is_none() && self.seed_varies {
            // The seed comes from the point's own scene.
        } else {
            let want = point_seed(self.seed, row.index as u64);
            if row.seed != want {
                problems.push(format!(
                    "seed is {}, but grid point {}'s seed is {want} (derived from the sweep's seed {} and the index: docs/sweeps.md#seeds)",
                    row.seed, row.index, self.seed
                ));
            }
        }
        if row.error.is_some() {
            for (name, v) in self.metrics.iter().zip(&row.values) {
                if v.is_some() {
                    problems.push(format!(
                        "{name} has a value in an error row (whose metrics are all empty)"
                    ));
                }
            }
            if !row.notes.is_empty() {
                problems.push("notes in an error row (which has none)".to_string());
            }
        }
        problems
    }

    /// Checks one CSV row line (without its newline); the row, or what is wrong with it.
    fn csv_row(
        &self,
        csv: &mut CsvCells,
        line: &str,
        points: usize,
    ) -> Result<(usize, String), Vec<String>> {
        let cells = csv.of(line);
        if cells.len() != self.columns.len() {
            return Err(vec![format!(
                "{} cells, but the sweep writes {} ({})",
                cells.len(),
                self.columns.len(),
                self.columns.join(",")
            )]);
        }
        let mut problems = Vec::new();
        let index = cells[0]
            .parse::<usize>()
            .map_err(|_| vec![format!("index is {:?}, not a grid point's index", cells[0])])?;
        if index >= points {
            return Err(vec![format!(
                "index {index}, but the sweep has {points} points"
            )]);
        }
        let seed = cells[1].parse::<u64>().unwrap_or_else(|_| {
            problems.push(format!("seed is {:?}, not a 64-bit seed", cells[1]));
            0
        });
        let first = 2 + self.grid.axes.len();
        let mut values = Vec::with_capacity(self.metrics.len());
        for (name, cell) in self.metrics.iter().zip(&cells[first..]) {
            values.push(if cell.is_empty() {
                None
            } else {
                match cell.parse::<f64>() {
                    Ok(x) if x.is_finite() => Some(x),
                    _ => {
                        problems.push(format!(
                            "{name} is {cell:?}: a metric is a finite number, or empty where it is undefined"
                        ));
                        None
                    }
                }
            });
        }
        if !problems.is_empty() {
            return Err(problems);
        }
        let (error, notes) = (&cells[cells.len() - 2], &cells[cells.len() - 1]);
        let row = Row {
            index,
            seed,
            values,
            error: (!error.is_empty()).then(|| error.clone()),
            notes: if notes.is_empty() {
                Vec::new()
            } else {
                vec![notes.clone()]
            },
        };
        problems.extend(self.check_row(&row));
        let again = csv_row(&self.grid, &row);
        if again != line {
            let want = csv.of(&again);
            let before = problems.len();
            for (k, (got, want)) in cells.iter().zip(&want).enumerate() {
                if got != want && k != 1 {
                    problems.push(if self.is_axis_column(k) {
                        format!(
                            "{} is {got:?}, but grid point {index} has {want:?}",
                            self.columns[k]
                        )
                    } else {
                        format!(
                            "{} is {got:?}, but katoptra sweep writes it {want:?}",
                            self.columns[k]
                        )
                    });
                }
            }
            if problems.len() == before {
                problems.push(format!(
                    "not quoted as katoptra sweep writes the row ({again:?})"
                ));
            }
        }
        if problems.is_empty() {
            Ok((index, line.to_string()))
        } else {
            Err(problems)
        }
    }

    /// Checks one JSON row (its text in the file); the row, or what is wrong with it. The
    /// cells are read from their text: serde_json's default float parsing can miss the
    /// nearest double by an ulp, and a metric must read back as exactly the number written.
    fn json_row(&self, text: &str, points: usize) -> Result<(usize, String), Vec<String>> {
        let m: BTreeMap<String, &RawValue> =
            serde_json::from_str(text).map_err(|e| vec![format!("not a row: {e}")])?;
        let mut problems = Vec::new();
        for c in &self.columns {
            if !m.contains_key(c) {
                problems.push(format!("no {c:?} key"));
            }
        }
        for k in m.keys() {
            if !self.columns.contains(k) {
                problems.push(format!("{k:?}: not a column of the sweep"));
            }
        }
        if !problems.is_empty() {
            return Err(problems);
        }
        let cell = |key: &str| m.get(key).map_or("", |r| r.get());
        let index = cell("index").parse::<usize>().map_err(|_| {
            vec![format!(
                "index is {}, not a grid point's index",
                cell("index")
            )]
        })?;
        if index >= points {
            return Err(vec![format!(
                "index {index}, but the sweep has {points} points"
            )]);
        }
        let seed = cell("seed").parse::<u64>().unwrap_or_else(|_| {
            problems.push(format!("seed is {}, not a 64-bit seed", cell("seed")));
            0
        });
        let mut values = Vec::with_capacity(self.metrics.len());
        for name in &self.metrics {
            values.push(match cell(name) {
                "null" => None,
                v => match v.parse::<f64>() {
                    Ok(x) if x.is_finite() => Some(x),
                    _ => {
                        problems.push(format!(
                            "{name} is {v}: a metric is a finite number, or null where it is undefined"
                        ));
                        None
                    }
                },
            });
        }
        let mut message = |key: &str| match serde_json::from_str::<Value>(cell(key)) {
            Ok(Value::Null) => None,
            Ok(Value::String(s)) if !s.is_empty() => Some(s),
            _ => {
                problems.push(format!("{key} is {}, not null or a message", cell(key)));
                None
            }
        };
        let error = message("error");
        let notes = message("notes").into_iter().collect();
        if !problems.is_empty() {
            return Err(problems);
        }
        let row = Row {
            index,
            seed,
            values,
            error,
            notes,
        };
        problems.extend(self.check_row(&row));
        let again = json_row(&self.grid, &self.metrics, &row);
        if again != text {
            let want: BTreeMap<String, &RawValue> =
                serde_json::from_str(&again).unwrap_or_default();
            let before = problems.len();
            for (k, c) in self.columns.iter().enumerate() {
                let want = want.get(c).map_or("", |r| r.get());
                let got = cell(c);
                if k != 1 && got != want {
                    problems.push(if self.is_axis_column(k) {
                        format!("{c} is {got}, but grid point {index} has {want}")
                    } else {
                        format!("{c} is {got}, but katoptra sweep writes {want}")
                    });
                }
            }
            if problems.len() == before {
                problems.push(format!(
                    "not written as katoptra sweep writes the row ({again})"
                ));
            }
        }
        if problems.is_empty() {
            Ok((index, text.to_string()))
        } else {
            Err(problems)
        }
    }
}

/// Caps the problems of one file at [`MAX_FILE_PROBLEMS`], counting the others.
fn capped(mut problems: Vec<String>) -> Vec<String> {
    if problems.len() > MAX_FILE_PROBLEMS {
        let more = problems.len() - MAX_FILE_PROBLEMS;
        problems.truncate(MAX_FILE_PROBLEMS);
        problems.push(format!("... and {more} more problems"));
    }
    problems
}

/// Reads a sweep file written by `katoptra sweep` (CSV or JSON), and checks it against its
/// own header: the header's point count is its grid's, and every row is one that the sweep
/// writes for that header: the columns, the seed and axis values of its index, finite
/// metrics, each cell as the sweep writes it, and a newline at the end. Every problem is
/// returned (at most [`MAX_FILE_PROBLEMS`] listed), each naming its line or JSON path.
pub fn parse_sweep_file(text: &str) -> Result<SweepFile, Vec<String>> {
    match detect_format(text) {
        Some(OutputFormat::Csv) => parse_csv_file(text).map_err(capped),
        Some(OutputFormat::Json) => parse_json_file(text).map_err(capped),
        None => Err(vec![format!("not a {FORMAT} file (neither CSV nor JSON)")]),
    }
}

fn parse_csv_file(text: &str) -> Result<SweepFile, Vec<String>> {
    let mut header = Vec::new();
    let mut shard = None;
    let mut shard_seen = false;
    let mut lines = text
        .split_inclusive('\n')
        .enumerate()
        .map(|(k, l)| (k + 1, l));
    let mut column_line = None;
    for (n, raw) in lines.by_ref() {
        let line = strip_newline(raw);
        let Some(rest) = line.strip_prefix("# ") else {
            column_line = Some((n, raw));
            break;
        };
        if let Some(s) = rest.strip_prefix("shard: ") {
            shard = parse_shard_line(s).map_err(|e| vec![e])?;
            shard_seen = true;
            continue;
        }
        header.push(rest.to_string());
    }
    if header.first().is_none_or(|h| !h.starts_with(FORMAT)) {
        return Err(vec![format!(
            "not a {FORMAT} CSV file (no '# {FORMAT}' first line)"
        )]);
    }
    let entry = |key: &str| header.iter().find_map(|h| h.strip_prefix(key));
    let mut problems = Vec::new();
    let points = match entry("points: ") {
        None => {
            problems.push("no '# points:' line".to_string());
            None
        }
        Some(p) => match p.parse::<u64>() {
            Ok(p) => Some(p),
            Err(_) => {
                problems.push(format!(
                    "the '# points:' line: {p:?} is not a number of points"
                ));
                None
            }
        },
    };
    let seed = entry("seed: ").and_then(|s| {
        let (seed, rest) = s.split_once(" (from ")?;
        let (source, _) = rest.split_once(';')?;
        Some((seed.parse::<u64>().ok()?, source == "--seed"))
    });
    if seed.is_none() {
        problems
            .push("no '# seed: S (from ...; ...)' line as katoptra sweep writes it".to_string());
    }
    let grid = match (entry("grid: "), points) {
        (None, _) => {
            problems.push("no '# grid:' line".to_string());
            None
        }
        (Some(_), None) => None,
        (Some(g), Some(p)) => parse_grid_line(g, p).map_err(|e| problems.push(e)).ok(),
    };
    if !shard_seen {
        problems.push("no '# shard:' line".into());
    }
    let Some((column_n, column_raw)) = column_line else {
        problems.push("no column line".into());
        return Err(problems);
    };
    let column_text = strip_newline(column_raw);
    // parse_grid_line has checked the grid against the '# points:' line.
    let (Some(grid), Some((seed, seed_from_flag)), true) = (grid, seed, problems.is_empty()) else {
        return Err(problems);
    };
    // The metrics are the columns between the axes and `error, notes`.
    let mut csv = CsvCells::new();
    let names = csv.of(column_text);
    let first = 2 + grid.axes.len();
    let metrics = names
        .get(first..names.len().saturating_sub(2))
        .unwrap_or_default()
        .to_vec();
    let layout = Layout::new(grid, metrics, seed, seed_from_flag);
    if csv_column_line(&layout.columns) != column_text || layout.metrics.is_empty() {
        return Err(vec![format!(
            "line {column_n}: the column line is not index, seed, the '# grid:' line's axes, the metrics, error, notes"
        )]);
    }
    let points = layout.grid.points();
    let mut rows = Vec::new();
    if !column_raw.ends_with('\n') {
        problems.push(format!(
            "line {column_n}: the file ends in the column line, without its newline: truncated"
        ));
    }
    for (n, raw) in lines {
        let line = strip_newline(raw);
        if line.is_empty() {
            continue;
        }
        if !raw.ends_with('\n') {
            problems.push(format!(
                "line {n}: the file ends in this row, without its newline: truncated (katoptra sweep ends every row with one)"
            ));
            continue;
        }
        match layout.csv_row(&mut csv, line, points) {
            Ok(row) => rows.push(row),
            Err(e) => {
                let at = match line.split(',').next() {
                    Some(i) if i.parse::<usize>().is_ok() => format!("line {n} (index {i})"),
                    _ => format!("line {n}"),
                };
                problems.extend(e.into_iter().map(|e| format!("{at}: {e}")));
            }
        }
    }
    if !problems.is_empty() {
        return Err(problems);
    }
    Ok(SweepFile {
        format: OutputFormat::Csv,
        header,
        columns: column_text.to_string(),
        points,
        shard,
        rows,
    })
}

fn parse_json_file(text: &str) -> Result<SweepFile, Vec<String>> {
    let raw: RawFile =
        serde_json::from_str(text).map_err(|e| vec![format!("invalid sweep JSON: {e}")])?;
    if raw.format != FORMAT {
        return Err(vec![format!(
            "format {:?}, expected {FORMAT:?}",
            raw.format
        )]);
    }
    let sweep: Value = serde_json::from_str(raw.sweep.get()).map_err(|e| vec![e.to_string()])?;
    if let Some(s) = raw.shard
        && (s.count == 0 || s.index >= s.count)
    {
        return Err(vec![format!("malformed shard {}/{}", s.index, s.count)]);
    }
    let mut problems = Vec::new();
    let points = sweep.pointer("/grid/points").and_then(Value::as_u64);
    if points.is_none() {
        problems.push("sweep.grid.points: missing, or not a number of points".to_string());
    }
    let axes = sweep.pointer("/grid/axes").and_then(Value::as_array);
    let mut specs = Vec::new();
    let mut product: u64 = 1;
    match axes {
        None => problems.push("sweep.grid.axes: missing, or not an array".to_string()),
        Some(axes) => {
            for (k, a) in axes.iter().enumerate() {
                let n = a
                    .get("values")
                    .and_then(Value::as_array)
                    .map_or(0, Vec::len);
                product = product.saturating_mul(n as u64);
                match (
                    a.get("path").and_then(Value::as_str),
                    a.get("spec").and_then(Value::as_str),
                ) {
                    (Some(p), Some(s)) => specs.push(format!("{p}={s}")),
                    _ => problems.push(format!("sweep.grid.axes[{k}]: no path and spec strings")),
                }
            }
        }
    }
    let mut metrics = Vec::new();
    match sweep.get("metrics").and_then(Value::as_array) {
        None => problems.push("sweep.metrics: missing, or not an array".to_string()),
        Some(ms) => {
            for (k, m) in ms.iter().enumerate() {
                match m.get("name").and_then(Value::as_str) {
                    Some(name) => metrics.push(name.to_string()),
                    None => problems.push(format!("sweep.metrics[{k}]: no name string")),
                }
            }
        }
    }
    let seed = sweep.get("seed").and_then(Value::as_u64);
    if seed.is_none() {
        problems.push("sweep.seed: missing, or not a 64-bit seed".to_string());
    }
    let seed_from_flag = sweep.get("seed_source").and_then(Value::as_str) == Some("--seed");
    let (Some(points), Some(seed), true) = (points, seed, problems.is_empty()) else {
        return Err(problems);
    };
    // Checked before any axis is parsed (a range's values are made).
    if product != points {
        return Err(vec![format!(
            "sweep.grid.points is {points}, but the values of sweep.grid.axes make {} points",
            if product == u64::MAX {
                "too many".to_string()
            } else {
                product.to_string()
            }
        )]);
    }
    let grid = grid_of_specs(&specs, points).map_err(|e| vec![format!("sweep.grid.axes: {e}")])?;
    if points != grid.points() as u64 {
        return Err(vec![format!(
            "sweep.grid.points is {points}, but sweep.grid.axes make {} points",
            grid.points()
        )]);
    }
    // Compared as parsed by the same parser from the text that the sweep writes, so that
    // a float the default parser misses by an ulp is missed the same way on both sides.
    let grid_again = serde_json::from_str::<Value>(&grid_json(&grid).to_string()).ok();
    if sweep.get("grid") != grid_again.as_ref() {
        problems.push(
            "sweep.grid: not what katoptra sweep writes for its axes' paths and specs (their kinds or values differ)"
                .to_string(),
        );
    }
    if !problems.is_empty() {
        return Err(problems);
    }
    let layout = Layout::new(grid, metrics, seed, seed_from_flag);
    if sweep.get("columns") != Some(&json!(layout.columns)) || layout.metrics.is_empty() {
        return Err(vec![
            "sweep.columns: not index, seed, the axes' paths, the metrics' names, error, notes"
                .to_string(),
        ]);
    }
    let points = layout.grid.points();
    let mut rows = Vec::with_capacity(raw.rows.len());
    for (k, r) in raw.rows.iter().enumerate() {
        match layout.json_row(r.get(), points) {
            Ok(row) => rows.push(row),
            Err(e) => problems.extend(e.into_iter().map(|e| format!("rows[{k}]: {e}"))),
        }
    }
    if !problems.is_empty() {
        return Err(problems);
    }
    Ok(SweepFile {
        format: OutputFormat::Json,
        header: vec![raw.sweep.get().to_string()],
        columns: String::new(),
        points,
        shard: raw.shard,
        rows,
    })
}

/// `0, 3-5, 9` for sorted indices.
fn ranges(v: &[usize]) -> String {
    let mut parts = Vec::new();
    let mut k = 0;
    while k < v.len() {
        let start = v[k];
        let mut end = start;
        while k + 1 < v.len() && v[k + 1] == end + 1 {
            k += 1;
            end = v[k];
        }
        parts.push(if start == end {
            start.to_string()
        } else {
            format!("{start}-{end}")
        });
        k += 1;
        if parts.len() == 20 && k < v.len() {
            parts.push(format!("... ({} more)", v.len() - k));
            break;
        }
    }
    parts.join(", ")
}

/// Names of the header entries in which two headers differ.
fn header_difference(format: OutputFormat, a: &[String], b: &[String]) -> String {
    match format {
        OutputFormat::Csv => {
            let key = |l: &String| l.split(':').next().unwrap_or_default().to_string();
            let mut keys: Vec<String> = Vec::new();
            for l in a.iter().chain(b) {
                let k = key(l);
                let la = a.iter().find(|x| key(x) == k);
                let lb = b.iter().find(|x| key(x) == k);
                if la != lb && !keys.contains(&k) {
                    keys.push(k);
                }
            }
            keys.join(", ")
        }
        OutputFormat::Json => {
            let va: Value = serde_json::from_str(&a[0]).unwrap_or(Value::Null);
            let vb: Value = serde_json::from_str(&b[0]).unwrap_or(Value::Null);
            let (Some(ma), Some(mb)) = (va.as_object(), vb.as_object()) else {
                return "everything".into();
            };
            let mut keys: Vec<&str> = ma
                .iter()
                .filter(|(k, v)| mb.get(*k) != Some(v))
                .map(|(k, _)| k.as_str())
                .collect();
            for k in mb.keys() {
                if !ma.contains_key(k) {
                    keys.push(k);
                }
            }
            if keys.is_empty() {
                "layout".into()
            } else {
                keys.join(", ")
            }
        }
    }
}

/// Merges the shard files of one sweep (`(name, file)` pairs) into the text of the
/// unsharded output. Every problem is returned at once: files from different sweeps or
/// formats, rows outside their shard, duplicate and missing grid points. `unreadable`
/// counts the files given to merge that could not be read or parsed (the caller reports
/// them): with any, the files that were read are still checked against one another, but
/// grid points are not called missing (they may be in those files) and there is no output
/// (`Err`, perhaps with no problem of its own).
pub fn merge(files: &[(String, SweepFile)], unreadable: usize) -> Result<String, Vec<String>> {
    let mut problems = Vec::new();
    let Some((first_name, first)) = files.first() else {
        return Err(vec!["merge: no input files".into()]);
    };
    for (name, f) in &files[1..] {
        if f.format != first.format {
            problems.push(format!(
                "{name}: a {} file, but {first_name} is {}; merge files of one format",
                f.format.name(),
                first.format.name()
            ));
            continue;
        }
        if f.header != first.header || f.columns != first.columns {
            let what = if f.columns != first.columns {
                "columns".to_string()
            } else {
                header_difference(f.format, &first.header, &f.header)
            };
            problems.push(format!(
                "{name}: not from the same sweep as {first_name} (they differ in: {what})"
            ));
        }
    }
    if !problems.is_empty() {
        return Err(problems);
    }
    let points = first.points;
    let mut by_index: BTreeMap<usize, (usize, &str)> = BTreeMap::new();
    let mut duplicates: BTreeMap<usize, Vec<&str>> = BTreeMap::new();
    for (k, (name, f)) in files.iter().enumerate() {
        let mut outside = Vec::new();
        for (index, text) in &f.rows {
            if *index >= points {
                problems.push(format!(
                    "{name}: row with index {index}, but the sweep has {points} points"
                ));
                continue;
            }
            if let Some(s) = f.shard
                && !s.contains(*index)
            {
                outside.push(*index);
            }
            match by_index.get(index) {
                Some((j, _)) => {
                    let e = duplicates
                        .entry(*index)
                        .or_insert_with(|| vec![files[*j].0.as_str()]);
                    e.push(name.as_str());
                }
                None => {
                    by_index.insert(*index, (k, text.as_str()));
                }
            }
        }
        if let Some(s) = f.shard
            && !outside.is_empty()
        {
            problems.push(format!(
                "{name}: rows {} do not belong to its shard {}/{}",
                ranges(&outside),
                s.index,
                s.count
            ));
        }
    }
    for (index, names) in &duplicates {
        problems.push(format!(
            "grid point {index} is in more than one file: {}",
            names.join(", ")
        ));
    }
    if unreadable > 0 {
        return Err(problems);
    }
    let missing: Vec<usize> = (0..points).filter(|i| !by_index.contains_key(i)).collect();
    if !missing.is_empty() {
        let counts: Vec<u64> = files
            .iter()
            .filter_map(|(_, f)| f.shard.map(|s| s.count))
            .collect();
        let hint = match counts.first() {
            Some(&n) if counts.iter().all(|&c| c == n) => {
                let mut shards: Vec<u64> = missing.iter().map(|&i| i as u64 % n).collect();
                shards.sort_unstable();
                shards.dedup();
                let given: Vec<u64> = files
                    .iter()
                    .filter_map(|(_, f)| f.shard.map(|s| s.index))
                    .collect();
                let absent: Vec<String> = shards
                    .iter()
                    .filter(|s| !given.contains(s))
                    .map(|s| format!("{s}/{n}"))
                    .collect();
                if absent.is_empty() {
                    String::new()
                } else {
                    format!(" (no file for shard {})", absent.join(", "))
                }
            }
            _ => String::new(),
        };
        problems.push(format!(
            "missing {} of {points} grid points: {}{hint}",
            missing.len(),
            ranges(&missing)
        ));
    }
    if !problems.is_empty() {
        return Err(problems);
    }
    let rows: Vec<String> = by_index.values().map(|(_, t)| t.to_string()).collect();
    Ok(match first.format {
        OutputFormat::Csv => render_csv(&first.header, None, &first.columns, &rows),
        OutputFormat::Json => render_json(&first.header[0], None, &rows),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_near_the_largest_f64_stay_finite() {
        let v: Vec<f64> = (0..3).map(|i| range_value(1e308, 1.7e308, 3, i)).collect();
        assert_eq!(v[0], 1e308);
        assert_eq!(v[2], 1.7e308);
        assert!((v[1] / 1.35e308 - 1.0).abs() < 1e-15, "{v:?}");
        let w = range_value(-f64::MAX, f64::MAX, 3, 1);
        assert_eq!(w, 0.0);
        assert!(parse_vary("camera.stop.f_number=1e308:1.7e308:3").is_ok());
    }

    #[test]
    fn ranges_include_both_ends_and_hit_decimal_steps() {
        let a = parse_vary("camera.stop.f_number=0:1:11").unwrap();
        let v: Vec<f64> = a.values.iter().map(|v| v.as_number().unwrap()).collect();
        assert_eq!(v.len(), 11);
        assert_eq!(v[0], 0.0);
        assert_eq!(v[3], 0.3);
        assert_eq!(v[7], 0.7);
        assert_eq!(v[10], 1.0);
        let a = parse_vary("x.y=5:5:1").unwrap();
        assert_eq!(a.values, vec![AxisValue::Number(5.0)]);
        let a = parse_vary("x.y=16:4:4").unwrap();
        assert_eq!(
            a.values,
            [16.0, 12.0, 8.0, 4.0].map(AxisValue::Number).to_vec()
        );
    }

    #[test]
    fn lists_take_numbers_strings_booleans_and_json() {
        let a = parse_vary("camera.stop.position=lens,front_focal_plane").unwrap();
        assert_eq!(a.values[1], AxisValue::Text("front_focal_plane".into()));
        let a =
            parse_vary("camera.sensor.principal_point_px=[383.5,246],[400,246], 7 ,true").unwrap();
        assert_eq!(a.values.len(), 4);
        assert_eq!(a.values[0].text(), "[383.5,246]");
        assert_eq!(a.values[2], AxisValue::Number(7.0));
        assert_eq!(a.values[3], AxisValue::Bool(true));
    }

    #[test]
    fn malformed_specs_name_the_flag() {
        for bad in [
            "camera.stop.f_number",
            "camera.stop.f_number=",
            "camera.stop.f_number=1:2",
            "camera.stop.f_number=1:2:0",
            "camera.stop.f_number=1:2:1",
            "camera.stop.f_number=a:2:3",
            "camera.stop.f_number=1:2:3.5",
            "camera.stop.f_number=1,,2",
            "point.elevation=1,2",
            "point.elevation_deg=low,high",
        ] {
            let e = parse_vary(bad).unwrap_err();
            assert!(e.starts_with("--vary"), "{bad}: {e}");
        }
        assert!(
            parse_vary("point.elevation=1,2")
                .unwrap_err()
                .contains("point.elevation_deg")
        );
    }

    #[test]
    fn grid_is_row_major_with_the_last_axis_fastest() {
        let g = Grid::new(vec![
            parse_vary("a.b=1,2").unwrap(),
            parse_vary("c.d=x,y,z").unwrap(),
        ])
        .unwrap();
        assert_eq!(g.points(), 6);
        let texts: Vec<String> = (0..6)
            .map(|i| {
                g.values(i)
                    .iter()
                    .map(|v| v.text())
                    .collect::<Vec<_>>()
                    .join(" ")
            })
            .collect();
        assert_eq!(texts, ["1 x", "1 y", "1 z", "2 x", "2 y", "2 z"]);
        assert_eq!(Grid::new(vec![]).unwrap().points(), 1);
    }

    #[test]
    fn shards_partition_the_grid() {
        assert!(Shard::parse("3/3").is_err());
        assert!(Shard::parse("0/0").is_err());
        assert!(Shard::parse("-1/3").is_err());
        assert!(Shard::parse("1").is_err());
        let shards: Vec<Shard> = (0..3)
            .map(|i| Shard::parse(&format!("{i}/3")).unwrap())
            .collect();
        for p in 0..10 {
            assert_eq!(shards.iter().filter(|s| s.contains(p)).count(), 1);
        }
        assert_eq!(shards[1].points(8), vec![1, 4, 7]);
    }

    #[test]
    fn numbers_round_trip() {
        for x in [
            0.1,
            1.0 / 3.0,
            1e-7,
            1.2345678901234567e-300,
            6.02e23,
            -2.5,
            1e16,
            99999.99,
        ] {
            let s = format_number(x);
            assert_eq!(s.parse::<f64>().unwrap(), x, "{s}");
        }
        assert_eq!(format_number(-0.0), "0");
        assert_eq!(format_number(11.0), "11");
        assert_eq!(format_number(1.5e-7), "1.5e-7");
    }

    #[test]
    fn point_seeds_differ_between_points_and_seeds() {
        let a: Vec<u64> = (0..100).map(|i| point_seed(1, i)).collect();
        let mut b = a.clone();
        b.sort_unstable();
        b.dedup();
        assert_eq!(b.len(), 100);
        assert_ne!(point_seed(1, 0), point_seed(2, 0));
        // Not symmetric in seed and index.
        assert_ne!(point_seed(3, 3), point_seed(1, 1));
        // Pinned: the seeds in existing sweep files must not change.
        assert_eq!(point_seed(1, 0), 6791897765849424158);
        assert_eq!(point_seed(1, 2), 13608149317741381227);
    }

    #[test]
    fn csv_lines_split_into_the_cells_that_were_quoted() {
        let mut csv = CsvCells::new();
        let line = ["plain", "a, b", "say \"hi\"", "", " x"]
            .map(csv_field)
            .join(",");
        assert_eq!(line, "plain,\"a, b\",\"say \"\"hi\"\"\",,\" x\"");
        assert_eq!(csv.of(&line), ["plain", "a, b", "say \"hi\"", "", " x"]);
        // The parser is reused: a second line does not see the first.
        assert_eq!(csv.of("1,,"), ["1", "", ""]);
        assert_eq!(csv.of("7"), ["7"]);
    }

    #[test]
    fn csv_fields_are_quoted_when_needed() {
        assert_eq!(csv_field("plain"), "plain");
        assert_eq!(csv_field("a, b"), "\"a, b\"");
        assert_eq!(csv_field("say \"hi\"\nthere"), "\"say \"\"hi\"\" there\"");
    }
}
