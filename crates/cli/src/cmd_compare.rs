//! `katoptra compare [SCENE...] -o DIR`: mirrors and rigs side by side, Baker and Nayar's
//! defocus study, Hicks and Perline's resolution figure, tolerances (docs/compare.md).

use crate::Failure;
use crate::args::{
    Problems, bundled_scenes_dir, memory_check, output_dir_problem, scene_not_found,
};
use katoptra_analysis::compare::{
    CompareInputs, CompareSettings, Sections, baker_nayar_scene, default_cases, paraboloid_scene,
    run,
};
use katoptra_analysis::studies::Case;
use katoptra_output::compare_figures::{CompareMeta, write_compare};
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct CompareArgs {
    /// Rigs to compare (default: the bundled cone Figure 2 and Figure 3 rigs, the paraboloid
    /// with an orthographic camera, the hyperboloid with its pupil at the far focus and the
    /// sphere, from --scenes-dir).
    pub scenes: Vec<PathBuf>,
    /// Output directory: compare.md, compare.json, figures/, images/, tolerances/.
    #[arg(short = 'o', long = "output", value_name = "DIR")]
    pub output: PathBuf,
    /// Where the bundled scenes are (the default rigs, Baker and Nayar's hyperboloid, the
    /// paraboloid of the Hicks and Perline figure); default: `scenes`, or, where the working
    /// directory has none, the `scenes` of the repository this binary was built from.
    #[arg(long, value_name = "DIR")]
    pub scenes_dir: Option<PathBuf>,
    /// Only the mirror comparison (sections combine; none given: all four).
    #[arg(long)]
    pub mirrors: bool,
    /// Only Baker and Nayar's defocus study (IJCV 1999, Figure 10).
    #[arg(long)]
    pub baker_nayar: bool,
    /// Only Hicks and Perline's pixels-per-solid-angle figure.
    #[arg(long)]
    pub hicks_perline: bool,
    /// Only the tolerance study (sweeps and Monte Carlo).
    #[arg(long)]
    pub tolerances: bool,
    /// Fewer rays and samples (seconds; for tests and previews).
    #[arg(long)]
    pub quick: bool,
    /// Random seed of every study.
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    pub seed: Option<String>,
    /// Distance of the world points from the viewpoint (mm) for blur, ghosts, brightness and
    /// tolerances.
    #[arg(long, value_name = "MM", allow_hyphen_values = true)]
    pub distance_mm: Option<String>,
    /// Tolerances: the viewpoint-locus target (mm RMS, default 0.5).
    #[arg(long, value_name = "MM", allow_hyphen_values = true)]
    pub locus_target_mm: Option<String>,
    /// Tolerances: the blur target (px RMS; default 1.5 times each rig's nominal blur).
    #[arg(long, value_name = "PX", allow_hyphen_values = true)]
    pub blur_target_px: Option<String>,
    /// Tolerances: Monte Carlo builds per rig (default 48; quick 8).
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    pub builds: Option<String>,
}

fn positive(p: &mut Problems, flag: &str, v: &Option<String>) -> Option<f64> {
    let x = p.number(flag, v.as_deref()?)?;
    if x <= 0.0 {
        p.push(flag, format!("must be > 0, got {x}"));
        return None;
    }
    Some(x)
}

pub fn run_cmd(args: CompareArgs) -> Result<(), Failure> {
    let mut p = Problems::default();
    let seed = p.seed(args.seed.as_deref()).unwrap_or(1);
    let distance = args.distance_mm.as_deref().and_then(|v| {
        p.number("--distance-mm", v)
            .filter(|&d| p.distance_in_range("--distance-mm", d))
    });
    let locus_target = positive(&mut p, "--locus-target-mm", &args.locus_target_mm);
    let blur_target = positive(&mut p, "--blur-target-px", &args.blur_target_px);
    let builds = args.builds.as_deref().and_then(|b| {
        let n = p.positive_integer("--builds", b)?;
        if n > 100_000 {
            p.push("--builds", format!("must be at most 100000, got {n}"));
            return None;
        }
        Some(n as usize)
    });
    let chosen = Sections {
        mirrors: args.mirrors,
        baker_nayar: args.baker_nayar,
        hicks_perline: args.hicks_perline,
        tolerances: args.tolerances,
    };
    let sections = if chosen.any() { chosen } else { Sections::ALL };
    // The bundled scenes are read by the default rigs and by the Baker-Nayar and
    // Hicks-Perline sections.
    let scenes_dir = match &args.scenes_dir {
        Some(dir) => dir.clone(),
        None if args.scenes.is_empty() || sections.baker_nayar || sections.hicks_perline => {
            bundled_scenes_dir()
        }
        None => PathBuf::from("scenes"),
    };
    let cases: Vec<Case> = if args.scenes.is_empty() {
        default_cases(&scenes_dir)
    } else {
        args.scenes
            .iter()
            .map(|s| {
                let name = s
                    .file_stem()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_else(|| s.display().to_string());
                Case::new(name, s, &[])
            })
            .collect()
    };
    let inputs = CompareInputs {
        baker_nayar_scene: baker_nayar_scene(&scenes_dir),
        paraboloid_scene: paraboloid_scene(&scenes_dir),
        cases,
    };
    // Every scene the chosen sections read loads, before anything runs.
    let mut needed: Vec<PathBuf> = Vec::new();
    if sections.mirrors || sections.tolerances {
        needed.extend(inputs.cases.iter().map(|c| c.scene.clone()));
    }
    if sections.baker_nayar {
        needed.push(inputs.baker_nayar_scene.clone());
    }
    if sections.hicks_perline {
        needed.push(inputs.paraboloid_scene.clone());
    }
    // The mirrors section renders each rig's omni image at `render_scale` of its sensor, one
    // at a time (the film's sums, 176 bytes a pixel, and the resolved layers, 108), and keeps
    // the images (12 bytes a pixel) and their montage to the end. Measured: `compare --quick
    // --mirrors` of the Figure 3 rig with a 30000 x 20000 px sensor (37.5 million pixels at
    // scale 0.25) peaked at 10.9 GB (`/usr/bin/time`), 291 bytes a pixel.
    let render_scale = if args.quick {
        CompareSettings::quick(seed).render_scale
    } else {
        CompareSettings::full(seed).render_scale
    };
    // The largest image (pixels, width and height, scene) and all images' pixels.
    let mut largest: Option<(u64, [u64; 2], &Path)> = None;
    let mut all_px = 0u64;
    for s in &needed {
        let loaded = katoptra_scene::load_scene(s, &[]);
        if let Ok(scene) = &loaded
            && sections.mirrors
            && inputs.cases.iter().any(|c| &c.scene == s)
        {
            let sensor = &scene.rig.camera.sensor;
            let side = |n: u32| ((f64::from(n) * render_scale).round() as u64).max(1);
            let (w, h) = (side(sensor.width_px), side(sensor.height_px));
            if largest.is_none_or(|(px, ..)| w * h > px) {
                largest = Some((w * h, [w, h], s.as_path()));
            }
            all_px = all_px.saturating_add(w * h);
        }
        if let Err(errors) = loaded {
            let shown = s.display().to_string();
            let bundled = args.scenes_dir.is_none() && !args.scenes.contains(s);
            for e in errors.0 {
                // A problem with the file itself already names it.
                p.0.push(if e.path != shown {
                    format!("{shown}: {e}")
                } else if !s.exists() {
                    scene_not_found(s, bundled)
                } else {
                    e.to_string()
                });
            }
        }
    }
    if let Some((px, [w, h], scene)) = largest {
        p.0.extend(memory_check(
            &format!("{}: camera.sensor.width_px/height_px", scene.display()),
            &format!(
                "its omni image for the mirror comparison ({w} x {h} px, {render_scale} of the sensor)"
            ),
            px.saturating_mul(300)
                .saturating_add(all_px.saturating_mul(24)),
            "about 300 bytes a pixel of the largest image and 24 of every image",
        ));
    }
    if let Some(problem) = output_dir_problem(&args.output) {
        p.0.push(problem);
    }
    if !p.0.is_empty() {
        return Err(Failure::Input(p.0));
    }
    let mut settings = if args.quick {
        CompareSettings::quick(seed)
    } else {
        CompareSettings::full(seed)
    };
    if let Some(d) = distance {
        settings.distance_mm = d;
    }
    if let Some(x) = locus_target {
        settings.locus_target_mm = x;
    }
    settings.blur_target_px = blur_target;
    if let Some(n) = builds {
        settings.monte_carlo_builds = n;
    }
    let started = std::time::Instant::now();
    let results = run(&inputs, sections, &settings, &|what| {
        eprintln!("compare: {what} ({:.1} s)", started.elapsed().as_secs_f64())
    })
    .map_err(|e| Failure::Input(vec![e.to_string()]))?;
    let mut command = String::from("katoptra compare");
    for s in &args.scenes {
        command.push_str(&format!(" {}", s.display()));
    }
    command.push_str(&format!(" -o {}", args.output.display()));
    if let Some(dir) = &args.scenes_dir {
        command.push_str(&format!(" --scenes-dir {}", dir.display()));
    }
    for (on, flag) in [
        (args.mirrors, "--mirrors"),
        (args.baker_nayar, "--baker-nayar"),
        (args.hicks_perline, "--hicks-perline"),
        (args.tolerances, "--tolerances"),
        (args.quick, "--quick"),
    ] {
        if on {
            command.push_str(&format!(" {flag}"));
        }
    }
    command.push_str(&format!(" --seed {seed}"));
    for (v, flag) in [
        (&args.distance_mm, "--distance-mm"),
        (&args.locus_target_mm, "--locus-target-mm"),
        (&args.blur_target_px, "--blur-target-px"),
        (&args.builds, "--builds"),
    ] {
        if let Some(v) = v {
            command.push_str(&format!(" {flag} {v}"));
        }
    }
    let meta = CompareMeta {
        command,
        version: env!("CARGO_PKG_VERSION").into(),
        elapsed_seconds: started.elapsed().as_secs_f64(),
    };
    let written = write_compare(&args.output, &results, &meta)?;
    if let Some(b) = &results.baker_nayar {
        for s in &b.statements {
            eprintln!("Baker and Nayar: {} -> {}", s.paper, s.verdict.text());
        }
    }
    if let Some(h) = &results.hicks_perline {
        eprintln!(
            "Hicks and Perline: {} -> {}",
            h.measured,
            if h.holds { "holds" } else { "does not hold" }
        );
    }
    if let Some(t) = &results.tolerances {
        for r in &t.rigs {
            eprintln!("tolerances: {}", r.sentence);
        }
    }
    eprintln!(
        "compare: {:.1} s; wrote {} files into {}",
        meta.elapsed_seconds,
        written.len(),
        args.output.display()
    );
    Ok(())
}
