//! The `katoptra` binary: clap at the edge, everything else in the library crates.
//!
//! Exit codes: 0 success; 2 bad input (scene file, `--set`, flags) or an output that cannot
//! be written, with every problem listed on stderr and no output file written; 1 an
//! unexpected internal error; 128 + N after signal N (130 for Ctrl-C, 143 for SIGTERM), with
//! no output file half-written (`interrupt.rs`).
#![allow(clippy::print_stdout, clippy::print_stderr)]

mod args;
mod cmd_bench;
mod cmd_check;
mod cmd_compare;
mod cmd_footprint;
mod cmd_merge;
mod cmd_render;
mod cmd_spot;
mod cmd_sweep;
mod cmd_unwarp;
mod cmd_validate;
mod interrupt;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// A geometric-optics simulator for catadioptric (mirror + lens) omnidirectional cameras.
///
/// Lengths are millimetres and angles degrees everywhere. Scene paths for `--set` are
/// documented in docs/scene-format.md (`katoptra schema` prints the JSON Schema).
#[derive(Debug, Parser)]
#[command(
    name = "katoptra",
    version,
    propagate_version = true,
    max_term_width = 100
)]
struct Cli {
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long, global = true, value_name = "N", allow_hyphen_values = true)]
    threads: Option<String>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Validate a scene and print the rig's first-order properties.
    Check(cmd_check::CheckArgs),
    /// Print the JSON Schema of scene files.
    Schema,
    /// Trace the bundle of one world point to the sensor: its spot per path class.
    Spot(cmd_spot::SpotArgs),
    /// Trace one sensor point back through the pupil: the world directions it sees.
    Footprint(cmd_footprint::FootprintArgs),
    /// Test each claim of Lin and Bajcsy (2001) in 3-D: report.md, report.json, figures.
    Validate(cmd_validate::ValidateArgs),
    /// Time fixed, seeded workloads on one thread and on all threads (rays or samples/s).
    Bench(cmd_bench::BenchArgs),
    /// Render the omni image: PNG per path class and one multi-layer OpenEXR with AOVs.
    Render(cmd_render::RenderArgs),
    /// Evaluate metrics over a grid of scene variants (--vary), to CSV or JSON; shardable.
    Sweep(cmd_sweep::SweepArgs),
    /// Combine the shard files of one sweep into exactly the unsharded output.
    Merge(cmd_merge::MergeArgs),
    /// Unwarp an omni image to a panorama or a perspective view (Eq. 2 or a fitted model).
    Unwarp(cmd_unwarp::UnwarpArgs),
    /// The paper's unwarping experiments (Figures 9 and 12): data (JSON) and images.
    UnwarpStudy(cmd_unwarp::UnwarpStudyArgs),
    /// Compare mirrors and rigs; Baker and Nayar's defocus study, Hicks and Perline's
    /// resolution figure, tolerances: compare.md, compare.json, figures, images.
    Compare(cmd_compare::CompareArgs),
}

/// A failure with its exit code.
#[derive(Debug)]
pub enum Failure {
    /// Bad input: every problem, one per line (exit code 2).
    Input(Vec<String>),
    /// An output could not be written (exit code 2).
    Output(String),
    /// Anything else (exit code 1).
    Internal(anyhow::Error),
}

/// Prints `value` as pretty JSON on stdout (the `--json` output of the commands).
pub fn print_json(value: &impl serde::Serialize) -> Result<(), Failure> {
    let text = serde_json::to_string_pretty(value).map_err(|e| Failure::Internal(e.into()))?;
    println!("{text}");
    Ok(())
}

/// Adds one dot series a path class (direct, ghost, unreflected, in the figures' colours) to
/// `fig`, with the points `points_of` gives for the class (at most 40,000 shown, thinned
/// evenly); a class without points gets no series. For `spot --plot` and `footprint --plot`.
pub fn push_class_dots(
    fig: &mut katoptra_output::plot::Figure,
    points_of: impl Fn(katoptra_trace::PathClass) -> Vec<(f64, f64)>,
) {
    use katoptra_output::plot::{DIRECT_RGB, GHOST_RGB, Mark, Series, UNREFLECTED_RGB, thin};
    use katoptra_trace::PathClass;
    for (class, rgb) in [
        (PathClass::Direct, DIRECT_RGB),
        (PathClass::Ghost, GHOST_RGB),
        (PathClass::Unreflected, UNREFLECTED_RGB),
    ] {
        let pts = points_of(class);
        if !pts.is_empty() {
            fig.series.push(Series {
                name: class.name().into(),
                rgb,
                mark: Mark::Dots,
                points: thin(&pts, 40_000),
            });
        }
    }
}

impl From<katoptra_output::OutputError> for Failure {
    fn from(e: katoptra_output::OutputError) -> Self {
        Failure::Output(e.to_string())
    }
}

impl From<katoptra_scene::SceneErrors> for Failure {
    fn from(e: katoptra_scene::SceneErrors) -> Self {
        Failure::Input(e.0.iter().map(|e| e.to_string()).collect())
    }
}

/// A failed write to a standard stream ends the process with a message instead of
/// `println!`'s panic (exit 101 and a backtrace hint). A closed stdout (`katoptra spot ...
/// --json | head`) ends it quietly with the shell's status for SIGPIPE, 141, as Unix tools
/// end; any other stdout error (a full disk: `> /dev/full`, `ulimit -f`) is an output error,
/// exit code 2, named on stderr; a failed stderr ends it with exit code 2 and nothing more to
/// say. Output files are complete by then: every command prints after writing them.
fn quiet_stream_failures() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let payload = info.payload();
        let msg = payload
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| payload.downcast_ref::<&str>().copied())
            .unwrap_or("");
        if let Some(reason) = msg.strip_prefix("failed printing to stdout: ") {
            if reason.contains("Broken pipe") {
                std::process::exit(141);
            }
            use std::io::Write;
            let _ = writeln!(
                std::io::stderr(),
                "error: cannot write output: standard output: {reason}"
            );
            std::process::exit(2);
        }
        if msg.starts_with("failed printing to stderr") {
            std::process::exit(2);
        }
        default(info);
    }));
}

/// The largest `--threads`: rayon starts every thread of its pool at once, so a mistyped
/// count would otherwise spawn that many threads before any work.
const MAX_THREADS: u64 = 4096;

fn main() -> ExitCode {
    quiet_stream_failures();
    let cli = Cli::parse();
    interrupt::install();
    // A bad `--threads` is reported by the command with its own problems (nothing runs).
    let mut global = args::Problems(Vec::new());
    if let Some(n) = cli
        .threads
        .as_deref()
        .and_then(|t| global.positive_integer_at_most("--threads", t, MAX_THREADS))
        && let Err(e) = rayon::ThreadPoolBuilder::new()
            .num_threads(n as usize)
            .build_global()
    {
        global.push("--threads", e);
    }
    args::set_global_problems(global.0);
    args::limit_mesh_builds();
    let result = match cli.command {
        Command::Check(a) => cmd_check::run(a),
        Command::Schema => args::Problems::default().into_result().map(|()| {
            println!(
                "{}",
                serde_json::to_string_pretty(&katoptra_scene::json_schema()).unwrap_or_default()
            );
        }),
        Command::Spot(a) => cmd_spot::run(a),
        Command::Footprint(a) => cmd_footprint::run(a),
        Command::Validate(a) => cmd_validate::run_cmd(a),
        Command::Bench(a) => cmd_bench::run(a),
        Command::Render(a) => cmd_render::run(a),
        Command::Sweep(a) => cmd_sweep::run(a),
        Command::Merge(a) => cmd_merge::run(a),
        Command::Unwarp(a) => cmd_unwarp::run(a),
        Command::UnwarpStudy(a) => cmd_unwarp::run_study(a),
        Command::Compare(a) => cmd_compare::run_cmd(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Input(lines)) => {
            eprintln!(
                "error: {} problem{} found; nothing was written:",
                lines.len(),
                if lines.len() == 1 { "" } else { "s" }
            );
            for l in lines {
                eprintln!("  {l}");
            }
            ExitCode::from(2)
        }
        Err(Failure::Output(msg)) => {
            eprintln!("error: cannot write output: {msg}");
            ExitCode::from(2)
        }
        Err(Failure::Internal(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}
