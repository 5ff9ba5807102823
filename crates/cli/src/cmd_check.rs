//! `katoptra check SCENE [--json]`.

use crate::Failure;
use crate::args::{Problems, load};
use katoptra_analysis::check_report;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// Scene file (JSON).
    pub scene: PathBuf,
    /// Override a scene value: `path=value`, e.g. `camera.stop.f_number=16` (repeatable).
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub set: Vec<String>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

fn opt(v: Option<f64>, unit: &str) -> String {
    v.map_or("-".to_string(), |v| format!("{v:.4} {unit}"))
}

pub fn run(args: CheckArgs) -> Result<(), Failure> {
    let scene = load(&args.scene, &args.set, Problems::default())?;
    let r = check_report(&scene);
    if args.json {
        crate::print_json(&r)?;
        return Ok(());
    }
    println!("scene            {}", r.scene.as_deref().unwrap_or("-"));
    if let Some(d) = &r.description {
        println!("                 {d}");
    }
    println!(
        "lens             f = {} mm, clear radius {} mm",
        r.focal_length_mm, r.lens_clear_radius_mm
    );
    println!(
        "stop             radius {:.4} mm at camera z = {} mm",
        r.stop_radius_mm, r.stop_z_camera_mm
    );
    println!(
        "sensor           {} x {} px, {:.3} x {:.3} mm, principal point ({}, {}) px",
        r.sensor_size_px[0],
        r.sensor_size_px[1],
        r.sensor_size_mm[0],
        r.sensor_size_mm[1],
        r.principal_point_px[0],
        r.principal_point_px[1]
    );
    println!("sensor distance  {:.4} mm", r.sensor_distance_mm);
    println!(
        "in focus         {} from the lens (system z = {})",
        r.focused_object_distance_mm
            .map_or("infinity".into(), |d| format!("{d:.4} mm")),
        opt(r.focused_plane_z_system_mm, "mm")
    );
    println!(
        "lens centre      system z = {:.4} mm; front focal point z = {:.4} mm",
        r.lens_center_z_system_mm, r.front_focal_point_z_system_mm
    );
    let v = |x: Option<f64>| x.map_or("- (vignetted)".to_string(), |x| format!("{x:.3}"));
    match (&r.fov_deg, &r.orthographic_field_mm) {
        (Some(f), _) => println!(
            "field of view    {} x {} deg, diagonal {} deg (from the entrance pupil)",
            v(f.horizontal),
            v(f.vertical),
            v(f.diagonal)
        ),
        (None, Some(f)) => println!(
            "field (ortho)    {} x {} mm, diagonal {} mm (object space, parallel chief rays)",
            v(f.horizontal),
            v(f.vertical),
            v(f.diagonal)
        ),
        _ => println!("field of view    -"),
    }
    let p = &r.entrance_pupil;
    if p.at_infinity {
        println!("entrance pupil   at infinity (object-space telecentric: orthographic camera)");
    } else {
        println!(
            "entrance pupil   diameter {} at system z = {} ({} from the viewpoint toward the camera)",
            opt(p.diameter_mm, "mm"),
            opt(p.z_system_mm, "mm"),
            opt(p.distance_from_viewpoint_mm, "mm")
        );
    }
    println!(
        "f-number         f/{}; working f/{}",
        f_number(r.f_number),
        f_number(r.working_f_number)
    );
    println!(
        "mirror           {} ({}), reflectance {}",
        r.mirror_kind, r.mirror_representation, r.reflectance
    );
    if let Some(m) = &r.mesh {
        println!(
            "mesh             {} triangles, {} vertices, {} degenerate dropped",
            m.triangles, m.vertices, m.degenerate_triangles_dropped
        );
    }
    if let Some(c) = &r.cone {
        println!(
            "cone             apex {} deg, height {} mm, base radius {:.3} mm, tip truncation {} mm",
            c.apex_angle_deg, c.height_mm, c.base_radius_mm, c.tip_truncation_mm
        );
        let fmt = |v: Option<[f64; 2]>| {
            v.map_or("-".to_string(), |[a, b]| format!("[{a:.3}, {b:.3}] deg"))
        };
        println!(
            "elevation range  paper (claim 7): {}",
            fmt(c.elevation_range_formula_deg)
        );
        println!(
            "                 traced chief rays, central column: {}",
            fmt(c.elevation_range_traced_deg)
        );
        println!(
            "                 traced chief rays, whole sensor:  {}",
            fmt(c.elevation_range_traced_full_sensor_deg)
        );
        if let Some(note) = &c.note {
            println!("                 {note}");
        }
    }
    if let Some(c) = &r.conic {
        println!("foci             system z = {:?} mm", c.foci_z_system_mm);
        println!("viewpoint        {}", c.note);
    }
    if !r.occluders.is_empty() {
        println!("occluders        {}", r.occluders.join(", "));
    }
    Ok(())
}

/// An f-number as it is read: three decimals (f/11.000), in exponent form from f/100000 on
/// (a scene may stop down to f/3e9, `camera.stop.f_number`), where the decimals name
/// nothing.
fn f_number(n: f64) -> String {
    if n.abs() < 1e5 {
        format!("{n:.3}")
    } else {
        format!("{n:.4e}")
    }
}
