//! `katoptra footprint`: what one sensor point sees.

use crate::Failure;
use crate::args::{FOOTPRINT_BYTES, Problems, load, rays_memory_check};
use katoptra_estimate::footprint::class_directions_deg;
use katoptra_estimate::footprint_stats;
use katoptra_optics::Vec2;
use katoptra_output::plot::Figure;
use katoptra_trace::trace_footprint;
use serde_json::json;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct FootprintArgs {
    /// Scene file (JSON).
    pub scene: PathBuf,
    /// The sensor point in pixel coordinates (fractional allowed; (0, 0) is the centre of the
    /// top-left pixel).
    #[arg(long, value_name = "X,Y", allow_hyphen_values = true)]
    pub pixel: String,
    /// Rays traced backward from the sensor point, uniform over the entrance pupil (default:
    /// the scene's `run.rays`).
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    pub rays: Option<String>,
    /// Random seed (default: the scene's `run.seed`).
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    pub seed: Option<String>,
    /// Override a scene value: `path=value` (repeatable).
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub set: Vec<String>,
    /// Print machine-readable JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// Draw the world directions seen (azimuth offset vs elevation, one colour per class) to
    /// FILE.svg or FILE.png.
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
}

pub fn run(args: FootprintArgs) -> Result<(), Failure> {
    let mut p = Problems::default();
    let pixel = p
        .numbers("--pixel", &args.pixel, 2, "X,Y (two numbers)")
        .filter(|v| p.pixel_in_range("--pixel", [v[0], v[1]], &args.pixel))
        .map(|v| Vec2::new(v[0], v[1]));
    let rays = args
        .rays
        .as_deref()
        .and_then(|r| p.positive_integer_at_most("--rays", r, katoptra_scene::spec::MAX_RAYS));
    let seed = p.seed(args.seed.as_deref());
    if let Some(path) = &args.plot {
        p.plot_path("--plot", path);
    }
    let scene = load(&args.scene, &args.set, p)?;
    let pixel = pixel.ok_or_else(|| Failure::Internal(anyhow::anyhow!("no pixel")))?;
    let rays = rays.unwrap_or(scene.run.rays);
    if let Some(problem) =
        rays_memory_check(args.rays.is_some(), "a footprint", rays, FOOTPRINT_BYTES)
    {
        return Err(Failure::Input(vec![problem]));
    }
    let seed = seed.unwrap_or(scene.run.seed);
    let trace = trace_footprint(&scene.rig, pixel, rays, seed);
    let stats = footprint_stats(&trace);
    let on_sensor = scene.rig.camera.sensor.contains_pixel(pixel);
    let out = json!({
        "scene": args.scene.display().to_string(),
        "pixel": [pixel.x, pixel.y],
        "on_sensor": on_sensor,
        "image_azimuth_deg": trace.image_azimuth.to_degrees(),
        "rays_traced": trace.rays_traced,
        "seed": seed,
        "classes": {
            "direct": stats.direct,
            "ghost": stats.ghost,
            "unreflected": stats.unreflected,
            "blocked": stats.blocked,
            "missed": stats.missed,
        },
        "blocked_by": {
            "occluder": trace.counts.blocked_by_occluder,
            "stop": trace.counts.blocked_by_stop,
            "lens_rim": trace.counts.blocked_by_lens_rim,
            "mirror": trace.counts.blocked_by_mirror,
        },
    });
    if let Some(path) = &args.plot {
        let mut fig = Figure::new(
            format!("footprint of pixel ({:.2}, {:.2})", pixel.x, pixel.y),
            "azimuth offset (deg)",
            "elevation (deg)",
        );
        crate::push_class_dots(&mut fig, |class| class_directions_deg(&trace, class));
        fig.save(path)?;
    }
    if args.json {
        crate::print_json(&out)?;
        return Ok(());
    }
    println!(
        "pixel            ({}, {}){}; image azimuth {:.3} deg",
        pixel.x,
        pixel.y,
        if on_sensor {
            ""
        } else {
            " (outside the pixel grid)"
        },
        trace.image_azimuth.to_degrees()
    );
    println!("rays traced      {} (seed {})", trace.rays_traced, seed);
    println!(
        "{:<12} {:>9} {:>9} {:>30} {:>30}",
        "class", "rays", "fraction", "azimuth offset q05/q50/q95", "elevation q05/q50/q95 (deg)"
    );
    for (name, c) in [
        ("direct", &stats.direct),
        ("ghost", &stats.ghost),
        ("unreflected", &stats.unreflected),
        ("blocked", &stats.blocked),
        ("missed", &stats.missed),
    ] {
        let q = |a: &Option<katoptra_estimate::AngleStats>| {
            a.as_ref().map_or("-".to_string(), |a| {
                format!("{:.3} / {:.3} / {:.3}", a.q05, a.q50, a.q95)
            })
        };
        println!(
            "{:<12} {:>9} {:>9.5} {:>30} {:>30}",
            name,
            c.rays,
            c.fraction,
            q(&c.azimuth_offset_deg),
            q(&c.elevation_deg)
        );
    }
    Ok(())
}
