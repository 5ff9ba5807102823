//! `katoptra render`: the omni image the rig records, per path class (docs/rendering.md).

use crate::Failure;
use crate::args::{Problems, memory_check, output_dir_problem, output_is_input, scene_inputs};
use indicatif::{ProgressBar, ProgressStyle};
use katoptra_estimate::film::render;
use katoptra_output::image_out::{PngSettings, write_rendered};
use katoptra_trace::render::{PixelWindow, RenderSettings, resampled_sensor};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, clap::Args)]
pub struct RenderArgs {
    /// Scene file (JSON).
    pub scene: PathBuf,
    /// Output directory (created if missing). Written: total.png, direct.png, ghost.png,
    /// unreflected.png (sRGB, the scene's run.exposure_ev and run.png_bit_depth) and
    /// render.exr (every linear layer, variances and AOVs).
    #[arg(short = 'o', long = "output", value_name = "DIR")]
    pub output: PathBuf,
    /// Samples per pixel, stratified over pixel area and pupil (default: the scene's
    /// run.spp).
    #[arg(long, value_name = "N")]
    pub spp: Option<String>,
    /// Random seed (default: the scene's run.seed). Same seed, same image, any threads.
    #[arg(long, value_name = "S")]
    pub seed: Option<String>,
    /// Override a scene value: `path=value` (repeatable), e.g. `--set run.exposure_ev=2`.
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub set: Vec<String>,
    /// Preview at another resolution: the same sensor (physical size, field of view)
    /// resampled to this many columns; without --height the rows follow the aspect ratio.
    #[arg(long, value_name = "PX")]
    pub width: Option<String>,
    /// Preview rows (with or without --width; alone, the columns follow the aspect ratio).
    #[arg(long, value_name = "PX")]
    pub height: Option<String>,
    /// Preview at a fraction of the resolution (e.g. 0.25), same sensor and field of view.
    /// Not with --width or --height.
    #[arg(long, value_name = "FACTOR")]
    pub scale: Option<String>,
    /// Render only the pixels X..X+W, Y..Y+H of the (possibly resampled) sensor. The EXR
    /// keeps their place on the sensor (data window inside the display window).
    #[arg(long, value_name = "X,Y,W,H")]
    pub crop: Option<String>,
}

/// The largest side of a rendered image (what an EXR and a 16-bit PNG header hold comfortably).
const MAX_RENDER_PX: u64 = 65535;

/// A render's peak memory per pixel of its window, bytes: the film's sums (176), the resolved
/// layers (108) and the EXR's and PNGs' buffers. Measured with `/usr/bin/time` on the Figure
/// 3 scene at `--scale 4` and `--scale 8` (2.52 and 9.71 GB for 6.06 and 24.23 million
/// pixels: 396 bytes a pixel, docs/rendering.md).
const RENDER_BYTES_PER_PX: u64 = 400;

pub fn run(args: RenderArgs) -> Result<(), Failure> {
    let mut p = Problems::default();
    let spp = args
        .spp
        .as_deref()
        .and_then(|v| p.positive_integer_at_most("--spp", v, u32::MAX.into()))
        .and_then(|n| u32::try_from(n).ok());
    let seed = p.seed(args.seed.as_deref());
    let width = args
        .width
        .as_deref()
        .and_then(|v| p.pixels("--width", v, MAX_RENDER_PX));
    let height = args
        .height
        .as_deref()
        .and_then(|v| p.pixels("--height", v, MAX_RENDER_PX));
    let scale = args.scale.as_deref().and_then(|v| {
        let s = p.number("--scale", v)?;
        // `number` has already rejected NaN and infinities.
        if s <= 0.0 {
            p.push("--scale", format!("must be > 0, got {s}"));
            return None;
        }
        Some(s)
    });
    if args.scale.is_some() && (args.width.is_some() || args.height.is_some()) {
        p.push(
            "--scale",
            "give either --scale or --width/--height, not both",
        );
    }
    let crop = args.crop.as_deref().and_then(|v| {
        let c = p.numbers("--crop", v, 4, "X,Y,W,H (four non-negative integers)")?;
        if c.iter()
            .any(|x| *x < 0.0 || x.fract() != 0.0 || *x > 65535.0)
        {
            p.push(
                "--crop",
                format!("expected X,Y,W,H (four non-negative integers), got {v:?}"),
            );
            return None;
        }
        Some(PixelWindow {
            x0: c[0] as u32,
            y0: c[1] as u32,
            width: c[2] as u32,
            height: c[3] as u32,
        })
    });
    if let Some(problem) = output_dir_problem(&args.output) {
        p.0.push(problem);
    }
    let mut lines = p.0;
    let loaded = katoptra_scene::load_scene(&args.scene, &args.set);
    let mut scene = match loaded {
        Ok(scene) => Some(scene),
        Err(errors) => {
            lines.extend(errors.0.iter().map(|e| e.to_string()));
            None
        }
    };
    if let Some(scene) = scene.as_ref() {
        let inputs = scene_inputs(scene);
        for output in katoptra_output::image_out::rendered_paths(&args.output) {
            lines.extend(output_is_input("-o", &output, &inputs));
        }
    }
    if let Some(scene) = scene.as_mut() {
        let sensor = scene.rig.camera.sensor;
        let aspect = sensor.height_px as f64 / sensor.width_px as f64;
        let size = match (width, height, scale) {
            (Some(w), Some(h), _) => Some((w, h)),
            (Some(w), None, _) => Some((w, ((w as f64 * aspect).round() as u32).max(1))),
            (None, Some(h), _) => Some((((h as f64 / aspect).round() as u32).max(1), h)),
            (None, None, Some(s)) => {
                let w = (sensor.width_px as f64 * s).round();
                let h = (sensor.height_px as f64 * s).round();
                if !(1.0..=65535.0).contains(&w) || !(1.0..=65535.0).contains(&h) {
                    lines.push(format!(
                        "--scale: gives {w} x {h} pixels; each side must be 1..65535"
                    ));
                    None
                } else {
                    Some((w as u32, h as u32))
                }
            }
            (None, None, None) => None,
        };
        if let Some((w, h)) = size {
            scene.rig.camera.sensor = resampled_sensor(&sensor, w, h);
        }
        let full = PixelWindow::full(&scene.rig.camera.sensor);
        if let Some(c) = crop
            && !c.fits(&scene.rig.camera.sensor)
        {
            lines.push(format!(
                "--crop: {},{},{},{} is not a non-empty window inside the {} x {} pixel grid",
                c.x0, c.y0, c.width, c.height, full.width, full.height
            ));
        }
    }
    if let Some(scene) = scene.as_ref()
        && crop.is_none_or(|c| c.fits(&scene.rig.camera.sensor))
    {
        let window = crop.unwrap_or(PixelWindow::full(&scene.rig.camera.sensor));
        let flag = if crop.is_some() {
            "--crop"
        } else if scale.is_some() {
            "--scale"
        } else if width.is_some() || height.is_some() {
            "--width/--height"
        } else {
            "camera.sensor.width_px/height_px"
        };
        lines.extend(memory_check(
            flag,
            &format!("a render of {} x {} px", window.width, window.height),
            window.pixel_count().saturating_mul(RENDER_BYTES_PER_PX),
            "about 400 bytes a pixel; render a --crop of it or a smaller --scale",
        ));
    }
    let scene = match scene {
        Some(scene) if lines.is_empty() => scene,
        _ => return Err(Failure::Input(lines)),
    };
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    std::fs::create_dir_all(&args.output).map_err(|e| {
        Failure::Output(format!(
            "{}: cannot create the directory: {e}",
            args.output.display()
        ))
    })?;

    let sensor = scene.rig.camera.sensor;
    let settings = RenderSettings {
        spp: spp.unwrap_or(scene.run.spp).max(1),
        seed: seed.unwrap_or(scene.run.seed),
        window: crop.unwrap_or(PixelWindow::full(&sensor)),
    };
    let total_samples = settings.window.pixel_count() * settings.spp as u64;
    let progress = if std::io::stderr().is_terminal() {
        let bar = ProgressBar::new(total_samples);
        if let Ok(style) = ProgressStyle::with_template(
            "{elapsed_precise} [{wide_bar}] {percent:>3}% {human_pos}/{human_len} samples, ETA {eta}",
        ) {
            bar.set_style(style.progress_chars("=> "));
        }
        bar
    } else {
        ProgressBar::hidden()
    };
    let start = Instant::now();
    let film = render(&scene.rig, &scene.world, &settings, &|samples| {
        progress.inc(samples)
    });
    let seconds = start.elapsed().as_secs_f64();
    progress.finish_and_clear();
    let image = film.resolve(
        [sensor.width_px, sensor.height_px],
        settings.spp,
        settings.seed,
    );
    let w = settings.window;
    let comments = format!(
        "katoptra render; scene {}; seed {}; spp {}; sensor {} x {} px; window x {} y {} w {} h {}",
        args.scene.display(),
        settings.seed,
        settings.spp,
        sensor.width_px,
        sensor.height_px,
        w.x0,
        w.y0,
        w.width,
        w.height
    );
    let files = write_rendered(
        &args.output,
        &image,
        PngSettings {
            exposure_ev: scene.run.exposure_ev,
            bit_depth: scene.run.png_bit_depth,
        },
        &comments,
    )?;
    let names: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
    println!(
        "rendered {} x {} px, {} spp: {} samples in {:.2} s ({:.3} M samples/s, {} threads); wrote {}",
        w.width,
        w.height,
        settings.spp,
        total_samples,
        seconds,
        total_samples as f64 / seconds.max(1e-9) / 1e6,
        rayon::current_num_threads(),
        names.join(", ")
    );
    Ok(())
}
