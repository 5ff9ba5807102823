//! `katoptra merge`: the shards of one sweep into the file the unsharded run writes.

use crate::Failure;
use crate::args::{Problems, output_is_input};
use crate::cmd_sweep::sweep_output;
use katoptra_analysis::sweep::{merge, parse_sweep_file};
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct MergeArgs {
    /// The shard files written by `katoptra sweep --shard I/N` (all CSV or all JSON).
    #[arg(required = true, value_name = "FILE")]
    pub files: Vec<PathBuf>,
    /// The merged file, of the shards' format (.csv or .json). It is byte-identical to the
    /// output of the same sweep run without --shard, and is written only when every grid
    /// point is present exactly once.
    #[arg(short = 'o', long = "output", value_name = "FILE")]
    pub output: Option<PathBuf>,
}

pub fn run(args: MergeArgs) -> Result<(), Failure> {
    let mut p = Problems::default();
    let format = sweep_output(&mut p, args.output.as_deref());
    if let Some(output) = &args.output {
        let shards: Vec<(String, &Path)> = args
            .files
            .iter()
            .map(|f| ("a shard being merged".to_string(), f.as_path()))
            .collect();
        p.0.extend(output_is_input("--output", output, &shards));
    }
    let mut files = Vec::new();
    let mut unreadable = 0;
    for path in &args.files {
        let name = path.display().to_string();
        match std::fs::read_to_string(path) {
            Err(e) => {
                unreadable += 1;
                p.0.push(format!("{name}: cannot read: {e}"));
            }
            Ok(text) => match parse_sweep_file(&text) {
                Err(es) => {
                    unreadable += 1;
                    p.0.extend(es.into_iter().map(|e| format!("{name}: {e}")));
                }
                Ok(f) => {
                    if let Some(out) = format
                        && f.format != out
                    {
                        p.0.push(format!(
                            "{name}: a {} file, but the output is {}; the merged file has the shards' format",
                            f.format.name(),
                            out.name()
                        ));
                    }
                    files.push((name, f));
                }
            },
        }
    }
    // The files that were read are checked against one another even when others were not,
    // so that every problem shows at once.
    let merged = if files.is_empty() {
        None
    } else {
        match merge(&files, unreadable) {
            Ok(text) => Some(text),
            Err(es) => {
                p.0.extend(es);
                None
            }
        }
    };
    if !p.0.is_empty() {
        return Err(Failure::Input(p.0));
    }
    let Some(text) = merged else {
        return Err(Failure::Internal(anyhow::anyhow!("no shard was merged")));
    };
    let Some(output) = &args.output else {
        return Err(Failure::Internal(anyhow::anyhow!("no output file")));
    };
    katoptra_output::write_atomic(output, text.as_bytes())?;
    Ok(())
}
