//! `katoptra validate [SCENE...] -o DIR [--quick] [--seed S]`: the validation report.

use crate::Failure;
use crate::args::{Problems, bundled_scenes_dir, output_dir_problem, scene_not_found};
use katoptra_analysis::studies::Settings;
use katoptra_analysis::validate::{Rigs, run, scenes_dir_of};
use katoptra_output::report::{ReportMeta, write_report};
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct ValidateArgs {
    /// The Figure 2 and Figure 3 scenes to validate (default: the two bundled prototype
    /// scenes). The comparison mirrors and the housing are taken from the same directory.
    pub scenes: Vec<PathBuf>,
    /// Output directory for report.md, report.json and the figures.
    #[arg(short = 'o', long = "output", value_name = "DIR")]
    pub output: PathBuf,
    /// Fewer rays and coarser sweeps (seconds instead of a minute or two; for tests).
    #[arg(long)]
    pub quick: bool,
    /// Random seed of every study.
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    pub seed: Option<String>,
}

pub fn run_cmd(args: ValidateArgs) -> Result<(), Failure> {
    let mut p = Problems::default();
    let seed = p.seed(args.seed.as_deref()).unwrap_or(1);
    let bundled = args.scenes.is_empty();
    let (fig2, fig3) = match args.scenes.as_slice() {
        [] => {
            let dir = bundled_scenes_dir();
            (
                dir.join("lin-bajcsy-2001-fig2.json"),
                dir.join("lin-bajcsy-2001-fig3.json"),
            )
        }
        [a, b] => (a.clone(), b.clone()),
        other => {
            p.push(
                "SCENE",
                format!(
                    "give none or two scenes (the Figure 2 and Figure 3 rigs), got {}",
                    other.len()
                ),
            );
            (PathBuf::new(), PathBuf::new())
        }
    };
    let mut found = true;
    for s in [&fig2, &fig3] {
        if s.as_os_str().is_empty() {
            found = false;
        } else if !s.is_file() {
            p.push("SCENE", scene_not_found(s, bundled));
            found = false;
        }
    }
    // Every problem at once: the flags', the output directory's and the scenes' (a bad
    // --seed hid the others, and an unwritable -o was found only after the studies had
    // run).
    if let Some(problem) = output_dir_problem(&args.output) {
        p.0.push(problem);
    }
    if found {
        // The studies load the scenes as they run; loaded here too, their problems join
        // the others.
        for s in [&fig2, &fig3] {
            if let Err(errors) = katoptra_scene::load_scene(s, &[]) {
                p.0.extend(errors.0.iter().map(|e| format!("{}: {e}", s.display())));
            }
        }
    }
    let rigs = if found {
        match Rigs::new(&fig2, &fig3, &scenes_dir_of(&fig3)) {
            Ok(rigs) => Some(rigs),
            Err(e) => {
                p.0.push(e.to_string());
                None
            }
        }
    } else {
        None
    };
    let rigs = match rigs {
        Some(rigs) if p.0.is_empty() => rigs,
        _ => return Err(Failure::Input(p.0)),
    };
    let settings = if args.quick {
        Settings::quick(seed)
    } else {
        Settings::full(seed)
    };
    let started = std::time::Instant::now();
    let results = run(&rigs, &settings).map_err(|e| Failure::Input(vec![e.to_string()]))?;
    let claims = katoptra_analysis::claims::evaluate(&results);
    let mut command = String::from("katoptra validate");
    for s in &args.scenes {
        command.push_str(&format!(" {}", s.display()));
    }
    command.push_str(&format!(" -o {}", args.output.display()));
    if args.quick {
        command.push_str(" --quick");
    }
    command.push_str(&format!(" --seed {seed}"));
    let meta = ReportMeta {
        command,
        version: env!("CARGO_PKG_VERSION").into(),
        elapsed_seconds: started.elapsed().as_secs_f64(),
    };
    let written = write_report(&args.output, &results, &claims, &meta)?;
    for c in &claims {
        eprintln!("claim {}: {}", c.number, c.verdict.text());
    }
    eprintln!(
        "validate: {:.1} s; wrote {}",
        meta.elapsed_seconds,
        written
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}
