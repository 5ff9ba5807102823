//! `katoptra sweep`: metrics over a grid of scene variants, to CSV or JSON (docs/sweeps.md).

use crate::Failure;
use crate::args::{
    FOOTPRINT_BYTES, PROCESS_BASE_BYTES, Problems, SPOT_BYTES, check_writable, memory_check,
    output_is_input,
};
use katoptra_analysis::metrics::{Family, MetricKind, viewpoint_rays};
use katoptra_analysis::sweep::{OutputFormat, Shard, Sweep, SweepInput, prepare};
use katoptra_analysis::viewpoint::WeightedLine;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

#[derive(Debug, clap::Args)]
pub struct SweepArgs {
    /// Scene file (JSON).
    pub scene: PathBuf,
    /// A swept parameter: `PATH=START:STOP:STEPS` (STEPS values evenly spaced from START to
    /// STOP inclusive) or `PATH=V1,V2,...` (numbers or words, e.g.
    /// `camera.stop.position=lens,front_focal_plane`). PATH is any `--set` path, or a probe:
    /// point.azimuth_deg, point.elevation_deg, point.distance_mm, point.x_mm, point.y_mm,
    /// point.z_mm, pixel.x_px, pixel.y_px. Repeatable: the grid is the Cartesian product,
    /// the first --vary varying slowest.
    #[arg(long, value_name = "PATH=SPEC", allow_hyphen_values = true)]
    pub vary: Vec<String>,
    /// Metrics to record (repeatable or comma-separated), e.g. spot_rms_px,
    /// ghost_spot_rms_px, spot_ghost_ratio, footprint_elevation_spread_deg,
    /// viewpoint_chief_rms_mm. The list is in docs/sweeps.md#metrics.
    #[arg(long, value_name = "NAME")]
    pub metric: Vec<String>,
    /// Output file: FILE.csv or FILE.json (the format follows the extension), written
    /// atomically when every point is done.
    #[arg(short = 'o', long = "output", value_name = "FILE")]
    pub output: Option<PathBuf>,
    /// Run only shard I of N (0-based, I in 0..N): the grid points whose index mod N is I.
    /// `katoptra merge` combines the shards' files into the unsharded output.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Rays per spot and per footprint (default: the scene's `run.rays` at each point).
    #[arg(long, value_name = "N")]
    pub rays: Option<String>,
    /// Sweep seed (default: the scene's `run.seed`); each grid point derives its own seed
    /// from it and its index (the `seed` column).
    #[arg(long, value_name = "S")]
    pub seed: Option<String>,
    /// Override a scene value for every grid point: `path=value` (repeatable), applied
    /// before the varied values.
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub set: Vec<String>,
    /// Spot metrics: the world point's direction from the system origin, azimuth and
    /// elevation in degrees (with --distance-mm).
    #[arg(
        long = "point-dir",
        alias = "direction",
        value_name = "AZ_DEG,EL_DEG",
        allow_hyphen_values = true
    )]
    pub point_dir: Option<String>,
    /// Spot metrics: the world point's distance from the system origin (mm).
    #[arg(long = "distance-mm", value_name = "D")]
    pub distance_mm: Option<String>,
    /// Spot metrics: the world point in the system frame (mm), instead of --point-dir and
    /// --distance-mm.
    #[arg(long = "point-mm", value_name = "X,Y,Z", allow_hyphen_values = true)]
    pub point_mm: Option<String>,
    /// Footprint metrics: the sensor point in pixels.
    #[arg(long, value_name = "X,Y", allow_hyphen_values = true)]
    pub pixel: Option<String>,
    /// Viewpoint metrics: the pixel grid, columns x rows of cell centres over the sensor
    /// (default 9x7).
    #[arg(long = "viewpoint-grid", value_name = "NXxNY")]
    pub viewpoint_grid: Option<String>,
    /// Viewpoint bundle metrics: pupil samples per grid pixel (default 32); grid pixels times
    /// samples at most 1e8.
    #[arg(long = "pupil-samples", value_name = "K")]
    pub pupil_samples: Option<String>,
}

/// The format of a sweep's or merge's `-o` file, checking that it is given, that its name
/// says CSV or JSON and that it can be written.
pub fn sweep_output(p: &mut Problems, output: Option<&Path>) -> Option<OutputFormat> {
    let Some(path) = output else {
        p.push("--output", "required: -o FILE.csv or -o FILE.json");
        return None;
    };
    let f = OutputFormat::from_path(path);
    if f.is_none() {
        p.push(
            "--output",
            format!(
                "the file name must end in .csv or .json, got {:?}",
                path.display().to_string()
            ),
        );
    }
    check_writable("--output", path, p);
    f
}

/// A progress line on stderr, only when stderr is a terminal, at most every 0.2 s.
struct Progress {
    enabled: bool,
    last: Mutex<Option<Instant>>,
}

impl Progress {
    fn new() -> Self {
        Self {
            enabled: std::io::stderr().is_terminal(),
            last: Mutex::new(None),
        }
    }

    fn update(&self, done: usize, total: usize) {
        if !self.enabled {
            return;
        }
        let Ok(mut last) = self.last.lock() else {
            return;
        };
        let now = Instant::now();
        if done < total && last.is_some_and(|t| now - t < Duration::from_millis(200)) {
            return;
        }
        *last = Some(now);
        let mut err = std::io::stderr().lock();
        let _ = write!(err, "\rsweep: {done}/{total} points");
        if done == total {
            let _ = writeln!(err);
        }
        let _ = err.flush();
    }
}

pub fn run(args: SweepArgs) -> Result<(), Failure> {
    let mut p = Problems::default();
    let mut unparsable = Vec::new();
    let mut parsed = |flag: &str, v: Option<&String>, n: usize, what: &str, p: &mut Problems| {
        let v = v?;
        let r = p.numbers(flag, v, n, what);
        if r.is_none() {
            unparsable.push(flag.to_string());
        }
        r
    };
    let direction = parsed(
        "--point-dir",
        args.point_dir.as_ref(),
        2,
        "AZ_DEG,EL_DEG (two numbers)",
        &mut p,
    );
    let distance = parsed(
        "--distance-mm",
        args.distance_mm.as_ref(),
        1,
        "a number",
        &mut p,
    );
    let point_mm = parsed(
        "--point-mm",
        args.point_mm.as_ref(),
        3,
        "X,Y,Z (three numbers)",
        &mut p,
    );
    let pixel = parsed(
        "--pixel",
        args.pixel.as_ref(),
        2,
        "X,Y (two numbers)",
        &mut p,
    );
    if let Some(d) = &distance {
        p.distance_in_range("--distance-mm", d[0]);
    }
    if let (Some(px), Some(text)) = (&pixel, &args.pixel) {
        p.pixel_in_range("--pixel", [px[0], px[1]], text);
    }
    if let Some(d) = &direction {
        p.elevation_in_range("--point-dir", d);
    }
    let rays = args
        .rays
        .as_deref()
        .and_then(|r| p.positive_integer_at_most("--rays", r, katoptra_scene::spec::MAX_RAYS));
    let seed = p.seed(args.seed.as_deref());
    let shard = match args.shard.as_deref().map(Shard::parse) {
        Some(Ok(s)) => Some(s),
        Some(Err(e)) => {
            p.0.push(e);
            None
        }
        None => None,
    };
    let viewpoint_grid = args.viewpoint_grid.as_deref().and_then(|g| {
        let parsed = g
            .split_once(['x', 'X'])
            .and_then(|(a, b)| Some([a.trim().parse::<u32>().ok()?, b.trim().parse::<u32>().ok()?]))
            .filter(|[a, b]| (1..=4096).contains(a) && (1..=4096).contains(b));
        if parsed.is_none() {
            p.push(
                "--viewpoint-grid",
                format!("expected NXxNY with 1 <= NX, NY <= 4096 (e.g. 9x7), got {g:?}"),
            );
        }
        parsed
    });
    let pupil_samples = args
        .pupil_samples
        .as_deref()
        .and_then(|k| match k.trim().parse::<u32>() {
            Ok(v) if (1..=65536).contains(&v) => Some(v),
            _ => {
                p.push(
                    "--pupil-samples",
                    format!("expected an integer from 1 to 65536, got {k:?}"),
                );
                None
            }
        });
    let format = sweep_output(&mut p, args.output.as_deref());
    if let Some(output) = &args.output {
        p.0.extend(output_is_input(
            "--output",
            output,
            &[("the scene file".to_string(), &args.scene)],
        ));
    }
    let metrics: Vec<String> = args
        .metric
        .iter()
        .flat_map(|m| m.split(','))
        .map(|m| m.trim().to_string())
        .filter(|m| !m.is_empty())
        .collect();
    let input = SweepInput {
        scene: args.scene.clone(),
        vary: args.vary.clone(),
        metrics,
        set: args.set.clone(),
        rays,
        seed,
        direction_deg: direction.map(|d| [d[0], d[1]]),
        distance_mm: distance.map(|d| d[0]),
        point_mm: point_mm.map(|v| [v[0], v[1], v[2]]),
        pixel: pixel.map(|v| [v[0], v[1]]),
        viewpoint_grid,
        pupil_samples,
        unparsable,
    };
    let sweep = match prepare(&input) {
        Ok(s) if p.0.is_empty() => s,
        Ok(_) => return Err(Failure::Input(p.0)),
        Err(more) => {
            p.0.extend(more);
            return Err(Failure::Input(p.0));
        }
    };
    if let Some(problem) = memory_problem(&sweep, shard) {
        return Err(Failure::Input(vec![problem]));
    }
    let (Some(output), Some(format)) = (&args.output, format) else {
        return Err(Failure::Internal(anyhow::anyhow!("no output file")));
    };
    for w in &sweep.warnings {
        eprintln!("warning: {w}");
    }
    let progress = Progress::new();
    let rows = sweep.run(shard, &|done, total| progress.update(done, total));
    let failed = rows.iter().filter(|r| r.error.is_some()).count();
    if !rows.is_empty() && failed == rows.len() {
        eprintln!(
            "warning: every grid point failed; the first: {}",
            rows[0].error.as_deref().unwrap_or_default()
        );
    } else if failed > 0 {
        eprintln!(
            "note: {failed} of {} grid points have an invalid scene (see the error column)",
            rows.len()
        );
    }
    let text = sweep.render(format, shard, &rows);
    katoptra_output::write_atomic(output, text.as_bytes())?;
    Ok(())
}

/// A sweep's peak memory against the machine's ([`memory_check`]). A grid point keeps every
/// ray of its spot or footprint, as `spot` and `footprint` do ([`SPOT_BYTES`],
/// [`FOOTPRINT_BYTES`]: measured), and every line of a viewpoint fit (a [`WeightedLine`],
/// 56 bytes, docs/sweeps.md); its metrics run one after another, so the largest counts. Points run in
/// parallel, up to one a thread. (A `run.rays` axis is not looked into: the base ray count is
/// used.)
fn memory_problem(sweep: &Sweep, shard: Option<Shard>) -> Option<String> {
    let rays = sweep.base_rays();
    let (flag, per_point) = sweep
        .metrics
        .iter()
        .map(|m| match m.kind {
            MetricKind::Viewpoint(bundle, _) => (
                "--viewpoint-grid/--pupil-samples",
                size_of::<WeightedLine>() as u64
                    * viewpoint_rays(sweep.viewpoint_grid, sweep.pupil_samples, bundle),
            ),
            kind => {
                let flag = if sweep.rays.is_some() {
                    "--rays"
                } else {
                    "run.rays"
                };
                let bytes = if kind.family() == Family::Spot {
                    SPOT_BYTES
                } else {
                    FOOTPRINT_BYTES
                };
                (flag, bytes.per_ray * rays)
            }
        })
        .max_by_key(|&(_, bytes)| bytes)?;
    let points = shard.map_or(sweep.points() as u64, |s| {
        (sweep.points() as u64).div_ceil(s.count)
    });
    let in_flight = (rayon::current_num_threads() as u64).min(points).max(1);
    let gb = per_point as f64 / 1e9;
    let (what, why) = if in_flight == 1 {
        ("a sweep point".to_string(), "its rays or lines".to_string())
    } else {
        (
            format!("a sweep with {in_flight} grid points at once"),
            format!("{gb:.1} GB a point, one point a thread: fewer --threads lower it"),
        )
    };
    memory_check(
        flag,
        &what,
        per_point
            .saturating_mul(in_flight)
            .saturating_add(PROCESS_BASE_BYTES),
        &why,
    )
}
