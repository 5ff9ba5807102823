//! `katoptra spot`: the image of one world point, per path class.

use crate::Failure;
use crate::args::{Problems, SPOT_BYTES, load, rays_memory_check};
use katoptra_estimate::{SpotClassStats, UnmeasuredClass, spot_stats, unmeasured_class};
use katoptra_optics::Vec3;
use katoptra_optics::math::direction_from_az_el;
use katoptra_output::plot::Figure;
use katoptra_trace::{PathClass, SpotTrace, point_distance_problem, trace_spot};
use serde_json::{Value, json};
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct SpotArgs {
    /// Scene file (JSON).
    pub scene: PathBuf,
    /// World direction from the system origin (the mirror's viewpoint): azimuth and
    /// elevation in degrees (BRIEF: azimuth = atan2(y, x), elevation = asin(-z/|p|), positive
    /// toward the camera side; the elevation in [-90, 90]). Use with --distance-mm.
    #[arg(long, value_name = "AZ_DEG,EL_DEG", allow_hyphen_values = true)]
    pub direction: Option<String>,
    /// Distance of the world point from the system origin (mm). Use with --direction.
    #[arg(long = "distance-mm", value_name = "D", allow_hyphen_values = true)]
    pub distance_mm: Option<String>,
    /// The world point in the system frame (mm), instead of --direction and --distance-mm.
    #[arg(long = "point-mm", value_name = "X,Y,Z", allow_hyphen_values = true)]
    pub point_mm: Option<String>,
    /// Rays traced from the world point, importance-sampled over the directions that can
    /// reach the entrance pupil, each weighted by the solid angle it represents (the search
    /// for those directions traces extra probe rays, reported as `probe_rays`). The default
    /// is the scene's `run.rays` (1e6: centroids to ~0.01 px for spots of ~10 px RMS; see
    /// `centroid_se_px`).
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    pub rays: Option<String>,
    /// Random seed (default: the scene's `run.seed`). Same seed, same result, any threads.
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    pub seed: Option<String>,
    /// Override a scene value: `path=value` (repeatable), e.g.
    /// `--set mirror.representation=mesh` or `--set camera.focus_distance_mm=1000`.
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub set: Vec<String>,
    /// Print machine-readable JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// Draw the spot diagram (one colour per class) to FILE.svg or FILE.png.
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
}

/// One class's JSON: its statistics, or, for a class without them ([`unmeasured_class`]),
/// its landed rays and a collected solid angle of 0 with what is known of it: exactly 0 when
/// rays landed but carry no light; when none landed, unresolved (`solid_angle_se_sr` null)
/// and below `solid_angle_upper_95_sr`.
fn class_json(stats: Option<&SpotClassStats>, class: PathClass, trace: &SpotTrace) -> Value {
    match stats {
        Some(s) => {
            let mut v = serde_json::to_value(s).unwrap_or(Value::Null);
            if let Some(o) = v.as_object_mut() {
                o.insert("solid_angle_upper_95_sr".into(), Value::Null);
            }
            v
        }
        None => {
            let (landed, se, bound) = match unmeasured_class(trace, class) {
                UnmeasuredClass::Dark { landed } => (landed, Some(0.0), None),
                UnmeasuredClass::Unreached { upper_95_sr, .. } => (0, None, upper_95_sr),
            };
            json!({
                "rays": landed, "solid_angle_sr": 0.0, "solid_angle_se_sr": se,
                "centroid_px": null, "centroid_se_px": null, "rms_px": null,
                "radial_rms_px": null, "tangential_rms_px": null, "bbox_px": null,
                "ee50_px": null, "ee80_px": null, "solid_angle_upper_95_sr": bound
            })
        }
    }
}

pub fn run(args: SpotArgs) -> Result<(), Failure> {
    let mut p = Problems::default();
    let mut direction = None;
    let point = match (&args.direction, &args.distance_mm, &args.point_mm) {
        (Some(d), Some(r), None) => {
            let dir = p
                .numbers("--direction", d, 2, "AZ_DEG,EL_DEG (two numbers)")
                .filter(|dir| p.elevation_in_range("--direction", dir));
            let dist = p
                .number("--distance-mm", r)
                .filter(|&d| p.distance_in_range("--distance-mm", d));
            match (dir, dist) {
                (Some(dir), Some(dist)) => {
                    direction = Some((dir[0], dir[1], dist));
                    Some(direction_from_az_el(dir[0].to_radians(), dir[1].to_radians()) * dist)
                }
                _ => None,
            }
        }
        (None, None, Some(pt)) => p
            .numbers("--point-mm", pt, 3, "X,Y,Z (three numbers)")
            .map(|v| Vec3::new(v[0], v[1], v[2])),
        (_, _, Some(_)) => {
            p.push(
                "--point-mm",
                "give either --point-mm or --direction with --distance-mm, not both",
            );
            None
        }
        (Some(_), None, None) => {
            p.push("--distance-mm", "required with --direction");
            None
        }
        (None, Some(_), None) => {
            p.push("--direction", "required with --distance-mm");
            None
        }
        (None, None, None) => {
            p.push("--direction", "give the world point: --direction AZ_DEG,EL_DEG with --distance-mm D, or --point-mm X,Y,Z");
            None
        }
    };
    if let Some(problem) = point.as_ref().and_then(point_distance_problem) {
        let flag = if args.point_mm.is_some() {
            "--point-mm"
        } else {
            "--distance-mm"
        };
        p.push(flag, problem);
    }
    let rays = args
        .rays
        .as_deref()
        .and_then(|r| p.positive_integer_at_most("--rays", r, katoptra_scene::spec::MAX_RAYS));
    let seed = p.seed(args.seed.as_deref());
    if let Some(path) = &args.plot {
        p.plot_path("--plot", path);
    }
    let scene = load(&args.scene, &args.set, p)?;
    let point = point.ok_or_else(|| Failure::Internal(anyhow::anyhow!("no world point")))?;
    if scene.rig.mirror.contains(&point) {
        return Err(Failure::Input(vec![format!(
            "{}: the world point ({:.3}, {:.3}, {:.3}) mm lies inside the mirror's body",
            if args.point_mm.is_some() {
                "--point-mm"
            } else {
                "--direction"
            },
            point.x,
            point.y,
            point.z
        )]));
    }
    let rays = rays.unwrap_or(scene.run.rays);
    if let Some(problem) = rays_memory_check(args.rays.is_some(), "a spot", rays, SPOT_BYTES) {
        return Err(Failure::Input(vec![problem]));
    }
    let seed = seed.unwrap_or(scene.run.seed);
    let trace = trace_spot(&scene.rig, &point, rays, seed);
    let principal = scene.rig.camera.sensor.principal_point_px;
    let stats = spot_stats(&trace, principal);
    let counts = &trace.counts;
    let out = json!({
        "scene": args.scene.display().to_string(),
        "world_point_mm": [point.x, point.y, point.z],
        "direction": direction.map(|(az, el, d)| json!({"azimuth_deg": az, "elevation_deg": el, "distance_mm": d})),
        "rays_traced": trace.rays_traced,
        "seed": seed,
        "probe_rays": trace.probe_rays,
        "sampled_solid_angle_sr": trace.region_solid_angle_sr,
        "classes": {
            "direct": class_json(stats.direct.as_ref(), PathClass::Direct, &trace),
            "ghost": class_json(stats.ghost.as_ref(), PathClass::Ghost, &trace),
            "unreflected": class_json(stats.unreflected.as_ref(), PathClass::Unreflected, &trace),
        },
        "fates": {
            "direct": counts.rays_of(PathClass::Direct),
            "ghost": counts.rays_of(PathClass::Ghost),
            "unreflected": counts.rays_of(PathClass::Unreflected),
            "blocked": counts.rays_of(PathClass::Blocked),
            "missed": counts.rays_of(PathClass::Missed),
            "blocked_by": {
                "occluder": counts.blocked_by_occluder,
                "stop": counts.blocked_by_stop,
                "lens_rim": counts.blocked_by_lens_rim,
                "mirror": counts.blocked_by_mirror,
            },
        },
    });
    if let Some(path) = &args.plot {
        let mut fig = Figure::new(
            format!(
                "spot of ({:.1}, {:.1}, {:.1}) mm",
                point.x, point.y, point.z
            ),
            "x (px)",
            "y (px)",
        );
        fig.equal_aspect = true;
        fig.y_down = true;
        crate::push_class_dots(&mut fig, |class| {
            trace
                .hits
                .iter()
                .filter(|h| h.class == class)
                .map(|h| (h.pixel.x, h.pixel.y))
                .collect()
        });
        fig.save(path)?;
    }
    if args.json {
        crate::print_json(&out)?;
        return Ok(());
    }
    println!(
        "world point      ({:.4}, {:.4}, {:.4}) mm",
        point.x, point.y, point.z
    );
    println!(
        "rays traced      {} (seed {}), plus {} probe rays; sampled {:.4e} sr",
        trace.rays_traced, seed, trace.probe_rays, trace.region_solid_angle_sr
    );
    println!(
        "fates            direct {}, ghost {}, unreflected {}, blocked {} (occluder {}, stop {}, lens rim {}, mirror {}), missed {}",
        counts.rays_of(PathClass::Direct),
        counts.rays_of(PathClass::Ghost),
        counts.rays_of(PathClass::Unreflected),
        counts.rays_of(PathClass::Blocked),
        counts.blocked_by_occluder,
        counts.blocked_by_stop,
        counts.blocked_by_lens_rim,
        counts.blocked_by_mirror,
        counts.rays_of(PathClass::Missed)
    );
    println!(
        "{:<12} {:>9} {:>12} {:>22} {:>8} {:>8} {:>8} {:>8} {:>8}",
        "class", "rays", "solid angle", "centroid (px)", "rms", "radial", "tang.", "EE50", "EE80"
    );
    for (name, class, s) in [
        ("direct", PathClass::Direct, &stats.direct),
        ("ghost", PathClass::Ghost, &stats.ghost),
        ("unreflected", PathClass::Unreflected, &stats.unreflected),
    ] {
        match s {
            Some(s) => println!(
                "{:<12} {:>9} {:>9.4e} sr ({:>9.3}, {:>9.3}) {:>8.3} {:>8.3} {:>8.3} {:>8.3} {:>8.3}",
                name,
                s.rays,
                s.solid_angle_sr,
                s.centroid_px[0],
                s.centroid_px[1],
                s.rms_px,
                s.radial_rms_px,
                s.tangential_rms_px,
                s.ee50_px,
                s.ee80_px
            ),
            None => match unmeasured_class(&trace, class) {
                UnmeasuredClass::Unreached {
                    rays_traced,
                    upper_95_sr: Some(bound),
                } => println!(
                    "{name:<12} {:>9} {:>9.4e} sr at most (95 %): no ray of {rays_traced} reached the sensor",
                    0, bound
                ),
                UnmeasuredClass::Unreached {
                    upper_95_sr: None, ..
                } => {
                    println!("{name:<12} {:>9}", 0)
                }
                UnmeasuredClass::Dark { landed } => println!(
                    "{name:<12} {landed:>9}         0 sr: they carry no light (throughput 0)"
                ),
            },
        }
    }
    Ok(())
}
