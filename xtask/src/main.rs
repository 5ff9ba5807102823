//! `cargo xtask <task>`: project chores that are code, not shell scripts (the xtask pattern;
//! `.cargo/config.toml` aliases `xtask` to `run --package xtask --`).
//!
//! Tasks:
//! - `bless`: regenerate the golden render references in `tests/golden/` (runs the golden
//!   tests with `KATOPTRA_BLESS=1`, which renders each reference with many samples, writes
//!   it, then checks the fresh render against it). Extra arguments go to `cargo test` after
//!   `--` (e.g. `cargo xtask bless golden_fig3` to bless one case).
//!
//! - `figures`: regenerate `docs/validation.md` and `docs/figures/` (the validation report
//!   with default settings, made by the release build of `katoptra validate`, and
//!   `docs/figures/compare.json`, the default `katoptra compare` run that `docs/compare.md`
//!   quotes) and record the fingerprint of their inputs in `docs/figures/FINGERPRINT`; the
//!   tests in `tests/tests/figures.rs` fail when the scenes or the code change without this,
//!   and when `docs/compare.md` quotes a number the committed run does not give.
//!
//! To add a task, add a [`Task`] variant, its line in [`USAGE`] and its arm in [`run`].
#![allow(clippy::print_stdout, clippy::print_stderr)]

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

const USAGE: &str = "\
usage: cargo xtask <task> [args]

tasks:
  bless [FILTER]   regenerate the golden render references in tests/golden/
                   (FILTER selects golden tests by name, e.g. golden_fig3)
  figures          regenerate docs/validation.md and docs/figures/ (katoptra validate,
                   release build, default settings), docs/figures/compare.json (katoptra
                   compare, default settings) and docs/figures/FINGERPRINT
  help             print this message";

/// A task and its arguments.
#[derive(Debug, PartialEq)]
enum Task {
    Bless { filter: Vec<String> },
    Figures,
    Help,
}

fn parse(args: &[String]) -> Result<Task, String> {
    match args.split_first() {
        None => Err("no task given".into()),
        Some((task, rest)) => match task.as_str() {
            "bless" => Ok(Task::Bless {
                filter: rest.to_vec(),
            }),
            "figures" if rest.is_empty() => Ok(Task::Figures),
            "figures" => Err(format!("figures takes no arguments, got {rest:?}")),
            "help" | "-h" | "--help" => Ok(Task::Help),
            other => Err(format!("unknown task {other:?}")),
        },
    }
}

/// The workspace root: the parent of this crate's directory.
fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

fn cargo() -> Command {
    let mut cmd = Command::new(std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into()));
    cmd.current_dir(workspace_root());
    cmd
}

/// Runs a command, reporting it; `Err` with a message when it fails.
fn run_command(mut cmd: Command) -> Result<(), String> {
    eprintln!("xtask: running {cmd:?}");
    let status = cmd
        .status()
        .map_err(|e| format!("cannot run {cmd:?}: {e}"))?;
    if status.success() {
        Ok(())
    } else {
        Err(format!("{cmd:?} failed ({status})"))
    }
}

fn bless(filter: &[String]) -> Result<(), String> {
    let mut cmd = cargo();
    cmd.args(["test", "-p", "katoptra-tests", "--test", "render", "--"]);
    if filter.is_empty() {
        cmd.arg("golden_");
    } else {
        cmd.args(filter);
    }
    cmd.arg("--nocapture");
    cmd.env("KATOPTRA_BLESS", "1");
    run_command(cmd)?;
    eprintln!("xtask: golden references regenerated in tests/golden/; review and commit them");
    Ok(())
}

fn copy_dir(from: &Path, to: &Path) -> Result<(), String> {
    std::fs::create_dir_all(to).map_err(|e| format!("{}: {e}", to.display()))?;
    let entries = std::fs::read_dir(from).map_err(|e| format!("{}: {e}", from.display()))?;
    for entry in entries {
        let path = entry
            .map_err(|e| format!("{}: {e}", from.display()))?
            .path();
        let Some(name) = path.file_name() else {
            continue;
        };
        std::fs::copy(&path, to.join(name)).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    Ok(())
}

fn figures() -> Result<(), String> {
    use katoptra_tests::fingerprint::{FINGERPRINT_FILE, fingerprint};
    let root = workspace_root();
    // The inputs do not change while the report runs: fingerprint them first.
    let print = fingerprint(&root).map_err(|e| format!("fingerprint: {e}"))?;
    let mut build = cargo();
    build.args(["build", "--release", "--locked", "--bin", "katoptra"]);
    run_command(build)?;
    // Runs `katoptra <command> -o target/<staging>` from the root into a fresh folder, and
    // returns the folder. The path stays relative: the reports record their command.
    let run_into = |command: &str, staging: &str| -> Result<PathBuf, String> {
        let staging = Path::new("target").join(staging);
        let _ = std::fs::remove_dir_all(root.join(&staging));
        let mut katoptra = Command::new(root.join("target/release/katoptra"));
        katoptra.current_dir(&root);
        katoptra.arg(command).arg("-o").arg(&staging);
        run_command(katoptra)?;
        Ok(root.join(staging))
    };
    let validated = run_into("validate", "xtask-figures")?;
    let compared = run_into("compare", "xtask-compare")?;
    let docs = root.join("docs");
    let fig_dir = docs.join("figures");
    let _ = std::fs::remove_dir_all(&fig_dir);
    copy_dir(&validated.join("figures"), &fig_dir)?;
    let copy = |from: PathBuf, to: PathBuf| {
        std::fs::copy(&from, to)
            .map(|_| ())
            .map_err(|e| format!("{}: {e}", from.display()))
    };
    copy(validated.join("report.md"), docs.join("validation.md"))?;
    copy(validated.join("report.json"), fig_dir.join("report.json"))?;
    copy(compared.join("compare.json"), fig_dir.join("compare.json"))?;
    std::fs::write(root.join(FINGERPRINT_FILE), format!("{print}\n"))
        .map_err(|e| format!("{FINGERPRINT_FILE}: {e}"))?;
    eprintln!(
        "xtask: docs/validation.md and docs/figures/ (with compare.json) regenerated (fingerprint {print}); review docs/compare.md's quotes, and commit them"
    );
    Ok(())
}

fn run(task: Task) -> Result<(), String> {
    match task {
        Task::Bless { filter } => bless(&filter),
        Task::Figures => figures(),
        Task::Help => {
            println!("{USAGE}");
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let task = match parse(&args) {
        Ok(task) => task,
        Err(e) => {
            eprintln!("error: {e}\n\n{USAGE}");
            return ExitCode::from(2);
        }
    };
    match run(task) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_tasks() {
        let args = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(parse(&args(&["bless"])), Ok(Task::Bless { filter: vec![] }));
        assert_eq!(
            parse(&args(&["bless", "golden_fig3"])),
            Ok(Task::Bless {
                filter: vec!["golden_fig3".into()]
            })
        );
        assert_eq!(parse(&args(&["--help"])), Ok(Task::Help));
        assert!(parse(&args(&["blss"])).is_err());
        assert!(parse(&[]).is_err());
    }
}
