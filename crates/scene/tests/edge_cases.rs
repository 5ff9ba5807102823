//! Scenes at the numerical edges (issue #8 item 2; docs/reliability.md#edge-cases): where a
//! value is valid in form but leaves nothing to trace (a zero-area pupil) or nothing
//! well-conditioned to intersect (a hyperboloid with k within round-off of 2), the scene is
//! an error naming the field; just inside the limits it loads.

mod common;

use common::*;
use serde_json::json;

fn hyperboloid(k: f64) -> serde_json::Value {
    let mut v = base();
    put(
        &mut v,
        "/mirror",
        json!({ "kind": "hyperboloid", "k": k, "focal_separation_mm": 60.0, "rim_radius_mm": 20.0 }),
    );
    put(&mut v, "/camera/lens_center_from_viewpoint_mm", json!(60.0));
    v
}

#[test]
fn hyperboloid_with_k_within_round_off_of_two_is_an_error() {
    for k in [2.0 + 4.0 * f64::EPSILON, 2.0 + 1e-12, 2.0 + 0.99e-9] {
        let e = errors_of(&hyperboloid(k), &[]);
        assert!(e.contains("mirror.k"), "{e}");
        assert!(e.contains("must exceed 2 by at least 1e-9"), "{e}");
        assert!(e.contains(&format!("got {k}")), "{e}");
    }
    // k = 2 and below are schema errors (exclusiveMinimum 2).
    for k in [2.0, 1.5] {
        let e = errors_of(&hyperboloid(k), &[]);
        assert!(e.contains("mirror.k"), "{e}");
    }
    // From 2 + 1e-9 on it loads (crates/optics/tests/edge_cases.rs traces k = 2 + 1e-12).
    for k in [2.0 + 1e-9, 2.0 + 1e-6, 2.001, 11.0] {
        load_value(&hyperboloid(k), &[]).unwrap_or_else(|e| panic!("k {k}: {e}"));
    }
    // The same check through --set.
    let e = errors_of(&hyperboloid(11.0), &["mirror.k=2.0000000000001"]);
    assert!(e.contains("mirror.k"), "{e}");
}

#[test]
fn zero_area_pupils_are_errors() {
    // A stop radius below MIN_STOP_RADIUS_MM (1e-9 mm) is a schema error; an f-number so
    // large that f / (2 N) is below it (or overflows to a zero radius) is an error on
    // camera.stop.f_number. f/1e300 loaded, and `check` printed its working f-number as
    // f/inf.
    for r in [0.0, -1.0, 1e-10, 1e-300] {
        let mut v = base();
        put(
            &mut v,
            "/camera/stop",
            json!({ "radius_mm": r, "position": "lens" }),
        );
        let e = errors_of(&v, &[]);
        assert!(e.contains("camera.stop.radius_mm"), "r {r}: {e}");
    }
    for n in [1e300, 1e308, f64::MAX, 6.0 / (2.0 * 1e-9) * 1.000001] {
        let mut v = base();
        put(&mut v, "/camera/stop/f_number", json!(n));
        let e = errors_of(&v, &[]);
        assert!(e.contains("camera.stop.f_number"), "N {n}: {e}");
        assert!(e.contains("stop radius"), "N {n}: {e}");
    }
    let e = errors_of(&base(), &["camera.stop.f_number=1e308"]);
    assert!(e.contains("camera.stop.f_number"), "{e}");
    // At the limit (f = 6 mm: f/3e9) the pupil is valid, and its working f-number is
    // finite: s_i / (2 a) for the stop at the lens (docs/physics.md, "Stop and pupils").
    let mut v = base();
    put(&mut v, "/camera/stop/f_number", json!(6.0 / (2.0 * 1e-9)));
    let scene = load_value(&v, &[]).unwrap();
    let stop = scene.rig.camera.stop.radius_mm;
    assert!((stop - 1e-9).abs() <= 1e-24, "{stop}");
    let s_i = scene.rig.camera.sensor.distance_mm;
    let working = scene.rig.camera.working_f_number();
    assert!(
        (working / (s_i / (2.0 * stop)) - 1.0).abs() < 1e-9,
        "{working}"
    );
    let mut v = base();
    put(
        &mut v,
        "/camera/stop",
        json!({ "radius_mm": 1e-9, "position": "lens" }),
    );
    assert!(load_value(&v, &[]).is_ok());
}

/// The smallest system z of a surface of revolution `z(r)`, `r` in `[0, r_max]`, placed by
/// the pose `Ry(tilt_y) Rx(tilt_x)` (docs/scene-format.md, `mirror.pose`), by brute force
/// on a grid of 400 radii (and the rim) by 4000 azimuths. The grid's points are on the
/// surface, so it is at or above the true minimum; at the rim of the Figure 3 cone it is
/// above by at most `R (1 - cos(pi / 4000)) = 1.7e-5` mm.
fn brute_force_nearest_z(z_of_r: impl Fn(f64) -> f64, r_max: f64, tilt_deg: [f64; 2]) -> f64 {
    let (tx, ty) = (tilt_deg[0].to_radians(), tilt_deg[1].to_radians());
    let mut z_min = f64::INFINITY;
    for i in 0..=400 {
        let r = r_max * i as f64 / 400.0;
        let z = z_of_r(r);
        for j in 0..4000 {
            let phi = std::f64::consts::TAU * j as f64 / 4000.0;
            let (x, y) = (r * phi.cos(), r * phi.sin());
            // Rx(tx), then Ry(ty): only the system z is needed.
            let (y1, z1) = (y * tx.cos() - z * tx.sin(), y * tx.sin() + z * tx.cos());
            let _ = y1;
            z_min = z_min.min(-x * ty.sin() + z1 * ty.cos());
        }
    }
    z_min
}

/// The depth `-z` of the nearest point that the clearance message gives ("... of at least N").
fn required_depth(e: &str) -> f64 {
    let tail = e
        .split("of at least ")
        .nth(1)
        .unwrap_or_else(|| panic!("{e}"));
    tail.trim_end_matches(|c: char| !c.is_ascii_digit())
        .parse()
        .unwrap_or_else(|_| panic!("{e}"))
}

#[test]
fn a_pose_that_brings_the_mirror_onto_the_lens_is_named_and_measured_exactly() {
    // The base cone: apex 106.6 deg, 40 mm high, tip at the viewpoint, z(r) = r cot(53.3 deg).
    let beta = 53.3f64.to_radians();
    let cone = |r: f64| r / beta.tan();
    let cone_rim = 40.0 * beta.tan();
    // A paraboloid, F = 10 mm, rim 40 mm: z(r) = r^2 / 40 - 10, its vertex 10 mm toward the
    // camera. Tilted 45 deg its nearest point is inside the rim, at r = 2 F tan(45 deg) =
    // 20 mm, z = -20 sin(45 deg) = -14.14 mm.
    let parab = |r: f64| r * r / 40.0 - 10.0;
    let parab_set = [
        "mirror.kind=paraboloid",
        "mirror.focal_length_mm=10",
        "mirror.rim_radius_mm=40",
    ];
    // (name, profile, rim radius, tilts, overrides, a lens position that clears the unposed
    // mirror but not the posed one)
    type Case<'a> = (
        &'a str,
        &'a dyn Fn(f64) -> f64,
        f64,
        [f64; 2],
        &'a [&'a str],
        f64,
    );
    let cases: [Case; 3] = [
        ("cone, tilt_x 60", &cone, cone_rim, [60.0, 0.0], &[], 6.0),
        (
            "cone, tilt 30 / -40",
            &cone,
            cone_rim,
            [30.0, -40.0],
            &[],
            6.0,
        ),
        (
            "paraboloid, tilt_x 45",
            &parab,
            40.0,
            [45.0, 0.0],
            &parab_set,
            12.0,
        ),
    ];
    for (name, z_of_r, r_max, tilt, extra, clear_unposed_mm) in cases {
        let brute = -brute_force_nearest_z(z_of_r, r_max, tilt);
        let tilt_x = format!("mirror.pose.tilt_x_deg={}", tilt[0]);
        let tilt_y = format!("mirror.pose.tilt_y_deg={}", tilt[1]);
        let at = |lens_mm: f64| {
            let lens = format!("camera.lens_center_from_viewpoint_mm={lens_mm}");
            let mut set: Vec<&str> = extra.to_vec();
            set.extend([tilt_x.as_str(), tilt_y.as_str(), lens.as_str()]);
            load_value(&base(), &set)
        };
        // The lens is inside the posed mirror but clears the unposed one: the pose is named.
        assert!(
            load_value(
                &base(),
                &[
                    extra,
                    &[format!("camera.lens_center_from_viewpoint_mm={clear_unposed_mm}").as_str()]
                ]
                .concat()
            )
            .is_ok(),
            "{name}: the unposed mirror does not clear the lens"
        );
        let e = at(clear_unposed_mm)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("mirror.pose: the pose brings"), "{name}: {e}");
        assert!(
            !e.contains("camera.lens_center_from_viewpoint_mm:"),
            "{name}: {e}"
        );
        // The depth it asks for is the brute-force one, to its printed 6 decimals (the grid is
        // above the true minimum by < 2e-5 mm at the cone's rim, and less at a smooth interior
        // minimum).
        let asked = required_depth(&e);
        assert!(
            asked >= brute - 1e-6 && asked - brute < 3e-5,
            "{name}: asked {asked}, brute force {brute}"
        );
        // 0.1 um deeper it loads; 0.1 um shallower the lens is inside the mirror. The old
        // 90-azimuth sampling accepted the cone 28 um inside.
        at(brute + 1e-4).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(
            at(brute - 1e-4).is_err(),
            "{name}: 0.1 um inside the mirror loaded"
        );
    }
    // Unposed, the lens's own field is still the one named.
    let e = errors_of(&base(), &["camera.lens_center_from_viewpoint_mm=-2"]);
    assert!(
        e.contains("camera.lens_center_from_viewpoint_mm: the lens plane"),
        "{e}"
    );
}

/// Radiances are at most 1e18 (`MAX_RADIANCE`): a rendered layer's variance, about the
/// radiance squared, is stored as OpenEXR float32 (at most 3.4e38); a uniform environment of
/// 1e20 put `inf` in `total_variance`. An image's brightest channel times its `scale` obeys the
/// same limit.
#[test]
fn radiances_beyond_what_a_float32_layer_holds_are_errors() {
    let with_env = |env: serde_json::Value| {
        let mut v = base();
        put(&mut v, "/world/environment", env);
        v
    };
    let e = errors_of(
        &with_env(json!({"type": "uniform", "radiance": [1e20, 1, 1]})),
        &[],
    );
    assert!(
        e.contains("world.environment.radiance[0]: must be in [0, 1e18], got 1e20"),
        "{e}"
    );
    load_value(
        &with_env(json!({"type": "uniform", "radiance": [1e18, 1, 1]})),
        &[],
    )
    .unwrap();
    // A white 2 x 1 PNG (linear 1.0) and a half-grey one: the brightest channel is 1.
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("white.png");
    image::RgbImage::from_raw(2, 1, vec![255, 255, 255, 128, 128, 128])
        .unwrap()
        .save(&png)
        .unwrap();
    let file = png.to_str().unwrap();
    let image = |scale: f64| with_env(json!({"type": "image", "file": file, "scale": scale}));
    load_value(&image(1e18), &[]).unwrap_or_else(|e| panic!("{e}"));
    let e = errors_of(&image(1e19), &[]);
    assert!(
        e.contains("world.environment.scale: must be in [0, 1e18], got 1e19"),
        "{e}"
    );
    // The scale's own bound does not cover a texel above 1: an EXR texel of 2^127 (about
    // 1.7e38, exact in f32 and f64) with scale 1 is refused by the product check.
    let exr = dir.path().join("bright.exr");
    let bright = image::Rgb32FImage::from_raw(1, 1, vec![2f32.powi(127), 1.0, 1.0]).unwrap();
    image::DynamicImage::ImageRgb32F(bright).save(&exr).unwrap();
    let exr_file = exr.to_str().unwrap();
    let e = errors_of(
        &with_env(json!({"type": "image", "file": exr_file, "scale": 1})),
        &[],
    );
    assert!(
        e.contains("world.environment.scale:")
            && e.contains("brightest channel (1.7014118346046923e38) times the scale (1)"),
        "{e}"
    );
}

/// The lens is at most 1e12 mm from the viewpoint, the farthest traced world point: at
/// 1e155 mm `check` reported a hyperboloid's viewpoint as "inf mm from the far focus".
#[test]
fn a_lens_beyond_the_traced_range_is_an_error() {
    for d in [1e155, -1.0001e12] {
        let e = errors_of(
            &hyperboloid(11.0),
            &[&format!("camera.lens_center_from_viewpoint_mm={d}")],
        );
        assert!(e.contains("camera.lens_center_from_viewpoint_mm"), "{e}");
        assert!(e.contains("must be in [-1e12, 1e12]"), "{e}");
    }
}

/// Three spellings a user writes that mean what they say: a count written as `1e8` (JSON
/// Schema counts it an integer; serde refused it with "invalid type: floating point"), a
/// file that starts with a UTF-8 byte-order mark (RFC 8259 sec. 8.1; it was "expected value
/// at line 1 column 1"), and a plane's normal whose length squared underflows or overflows
/// (`[-1e-300, 0, 0]` was "must not be zero").
#[test]
fn integral_exponents_a_byte_order_mark_and_tiny_normals_are_read() {
    let mut v = base();
    put(&mut v, "/run/rays", json!(1e8));
    put(&mut v, "/run/spp", json!(4.0));
    let scene = load_value(&v, &["run.seed=2e3"]).unwrap();
    assert_eq!(
        (scene.run.rays, scene.run.spp, scene.run.seed),
        (100_000_000, 4, 2000)
    );
    // A fraction is still refused, and so is a count beyond what f64 holds exactly.
    let e = errors_of(&base(), &["run.rays=1.5"]);
    assert!(e.contains("run.rays"), "{e}");
    let e = errors_of(&base(), &["run.seed=1e300"]);
    assert!(e.contains("run.seed"), "{e}");

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bom.json");
    let text = format!("\u{feff}{}", serde_json::to_string_pretty(&base()).unwrap());
    std::fs::write(&path, text).unwrap();
    katoptra_scene::load_scene(&path, &[]).unwrap();

    for (normal, x) in [([-1e-300, 0.0, 0.0], -1.0), ([1e300, 0.0, 0.0], 1.0)] {
        let mut v = base();
        put(
            &mut v,
            "/world/objects",
            json!([{ "shape": "plane", "center_mm": [1000.0, 0.0, 0.0], "normal": normal,
                     "up": [0.0, 0.0, -1e-300], "width_mm": 100.0, "height_mm": 100.0,
                     "pattern": { "type": "uniform", "radiance": [1.0, 1.0, 1.0] } }]),
        );
        let scene = load_value(&v, &[]).unwrap_or_else(|e| panic!("{normal:?}: {e}"));
        let katoptra_optics::world::WorldShape::Plane { normal: n, .. } =
            &scene.world.objects[0].shape
        else {
            panic!("not a plane");
        };
        assert_eq!(*n, katoptra_optics::Vec3::new(x, 0.0, 0.0), "{normal:?}");
    }
}

/// The principal point lies at most the sensor grid's own size off the grid (the Figure 3
/// sensor, 768 x 493 px: `-768.5..1535.5 x -493.5..985.5`), for every command: at 1e300 px
/// `footprint` printed NaN azimuths. The corners of the range load.
#[test]
fn a_principal_point_far_off_the_sensor_is_a_scene_error() {
    let mut v = base();
    put(&mut v, "/camera/sensor/width_px", json!(768));
    put(&mut v, "/camera/sensor/height_px", json!(493));
    for pp in ["[1e300,1e300]", "[1535.6,0]", "[0,-493.6]", "[-1e6,100]"] {
        let e = errors_of(&v, &[&format!("camera.sensor.principal_point_px={pp}")]);
        assert!(
            e.contains("camera.sensor.principal_point_px: "),
            "{pp}: {e}"
        );
        assert!(
            e.contains("within -768.5..1535.5 x -493.5..985.5 px"),
            "{pp}: {e}"
        );
    }
    for pp in ["[1535.5,985.5]", "[-768.5,-493.5]", "[383.5,246]"] {
        load_value(&v, &[&format!("camera.sensor.principal_point_px={pp}")])
            .unwrap_or_else(|e| panic!("{pp}: {e}"));
    }
}
