//! `--set path=value` round trips.

mod common;

use approx::assert_relative_eq;
use common::*;
use katoptra_optics::mirror::{MirrorGeometry, MirrorShape};
use katoptra_scene::apply_overrides;
use serde_json::json;

fn cone_of(s: &katoptra_scene::LoadedScene) -> katoptra_optics::mirror::Cone {
    match s.rig.mirror.reference_shape() {
        Some(MirrorShape::Cone(c)) => c.clone(),
        other => panic!("not a cone: {other:?}"),
    }
}

#[test]
fn every_required_path_round_trips() {
    let v = base();
    let s = load_value(&v, &["camera.lens.focal_length_mm=8"]).unwrap();
    assert_eq!(s.spec.camera.lens.focal_length_mm, 8.0);
    assert_eq!(s.rig.camera.lens.focal_length_mm, 8.0);

    let s = load_value(&v, &["camera.stop.f_number=16"]).unwrap();
    assert_eq!(s.spec.camera.stop.f_number, Some(16.0));
    assert_relative_eq!(s.rig.camera.stop.radius_mm, 6.0 / 32.0);

    let s = load_value(&v, &["camera.stop.position=front_focal_plane"]).unwrap();
    assert_eq!(s.rig.camera.stop.z_mm, 6.0);
    let s = load_value(&v, &["camera.stop.position=back_focal_plane"]).unwrap();
    assert_eq!(s.rig.camera.stop.z_mm, -6.0);
    let s = load_value(&v, &["camera.stop.position=\"lens\""]).unwrap();
    assert_eq!(s.rig.camera.stop.z_mm, 0.0);

    let s = load_value(&v, &["camera.lens_center_from_viewpoint_mm=0"]).unwrap();
    assert_eq!(s.rig.camera.lens_z_system, 0.0);

    let s = load_value(&v, &["camera.sensor.distance_mm=11"]).unwrap();
    assert_eq!(s.rig.camera.sensor.distance_mm, 11.0);

    let s = load_value(&v, &["camera.focus_distance_mm=1000"]).unwrap();
    assert_eq!(s.spec.camera.focus_distance_mm, Some(1000.0));
    assert_eq!(s.spec.camera.sensor.distance_mm, None);
    assert_relative_eq!(s.rig.camera.sensor.distance_mm, 1000.0 * 6.0 / 994.0);

    let s = load_value(&v, &["mirror.apex_angle_deg=120"]).unwrap();
    assert_relative_eq!(cone_of(&s).half_angle.to_degrees(), 60.0, epsilon = 1e-12);
    let s = load_value(&v, &["mirror.height_mm=30"]).unwrap();
    assert_eq!(cone_of(&s).z_base, 30.0);
    let s = load_value(&v, &["mirror.tip_truncation_mm=1"]).unwrap();
    assert_eq!(cone_of(&s).z_tip, 1.0);

    let s = load_value(&v, &["mirror.representation=mesh"]).unwrap();
    assert!(matches!(
        s.rig.mirror.geometry,
        MirrorGeometry::Mesh {
            reference: Some(_),
            ..
        }
    ));
    let s = load_value(
        &v,
        &[
            "mirror.representation=mesh",
            "mirror.mesh.azimuth_segments=64",
        ],
    )
    .unwrap();
    assert_eq!(s.spec.mirror.mesh.as_ref().unwrap().azimuth_segments, 64);
    assert_eq!(s.spec.mirror.mesh.as_ref().unwrap().meridional_segments, 64);
}

#[test]
fn mirror_kind_override_drops_the_other_kinds_parameters() {
    let s = load_value(
        &base(),
        &[
            "mirror.kind=paraboloid",
            "mirror.focal_length_mm=10",
            "mirror.rim_radius_mm=20",
            "camera.lens_center_from_viewpoint_mm=50",
        ],
    )
    .unwrap();
    assert_eq!(s.spec.mirror.apex_angle_deg, None);
    assert_eq!(s.spec.mirror.height_mm, None);
    assert!(matches!(
        s.rig.mirror.reference_shape(),
        Some(MirrorShape::Quadric(_))
    ));
    // Without the new kind's parameters the error names them.
    let e = errors_of(&base(), &["mirror.kind=hyperboloid"]);
    assert_eq!(
        e,
        "mirror.focal_separation_mm: required for a hyperboloid mirror\n\
         mirror.k: required for a hyperboloid mirror\n\
         mirror.rim_radius_mm: required for a hyperboloid mirror"
    );
}

#[test]
fn exclusive_pairs_replace_each_other() {
    let s = load_value(&base(), &["camera.stop.radius_mm=0.2"]).unwrap();
    assert_eq!(s.spec.camera.stop.f_number, None);
    assert_eq!(s.rig.camera.stop.radius_mm, 0.2);
    let s = load_value(
        &base(),
        &["camera.stop.radius_mm=0.2", "camera.stop.f_number=8"],
    )
    .unwrap();
    assert_eq!(s.spec.camera.stop.radius_mm, None);
    assert_relative_eq!(s.rig.camera.stop.radius_mm, 6.0 / 16.0);
    let s = load_value(
        &base(),
        &[
            "camera.focus_distance_mm=500",
            "camera.sensor.distance_mm=12",
        ],
    )
    .unwrap();
    assert_eq!(s.spec.camera.focus_distance_mm, None);
    assert_eq!(s.rig.camera.sensor.distance_mm, 12.0);
}

#[test]
fn position_and_representation_overrides_clean_up() {
    let mut v = base();
    put(&mut v, "/camera/stop/position", json!("offset"));
    put(&mut v, "/camera/stop/offset_mm", json!(2.0));
    assert_eq!(load_value(&v, &[]).unwrap().rig.camera.stop.z_mm, 2.0);
    let s = load_value(&v, &["camera.stop.position=lens"]).unwrap();
    assert_eq!(s.spec.camera.stop.offset_mm, None);

    let mut v = base();
    put(&mut v, "/mirror/representation", json!("mesh"));
    put(
        &mut v,
        "/mirror/mesh",
        json!({"azimuth_segments": 32, "meridional_segments": 4}),
    );
    let s = load_value(&v, &["mirror.representation=analytic"]).unwrap();
    assert!(s.spec.mirror.mesh.is_none());
    assert!(matches!(s.rig.mirror.geometry, MirrorGeometry::Analytic(_)));
}

#[test]
fn null_removes_and_arrays_index() {
    let s = load_value(&base(), &["camera.sensor.principal_point_px=[380, 240]"]).unwrap();
    assert_eq!(s.rig.camera.sensor.principal_point_px.x, 380.0);
    let s = load_value(
        &base(),
        &[
            "camera.sensor.principal_point_px=[380, 240]",
            "camera.sensor.principal_point_px=null",
        ],
    )
    .unwrap();
    assert_eq!(s.rig.camera.sensor.principal_point_px.x, 383.5);

    let mut v = base();
    put(
        &mut v,
        "/occluders",
        json!([{"shape": "cylinder", "radius_mm": 8, "z_min_mm": -30, "z_max_mm": 0}]),
    );
    let s = load_value(
        &v,
        &[
            "occluders[0].radius_mm=9",
            "occluders[1]={\"shape\": \"disk\", \"radius_mm\": 30, \"z_mm\": -30}",
            "occluders[1].attached_to=system",
        ],
    )
    .unwrap();
    assert_eq!(s.rig.occluders.len(), 2);
    match s.rig.occluders[1].shape {
        katoptra_optics::OccluderShape::Disk { z, .. } => assert_eq!(z, -30.0),
        ref other => panic!("{other:?}"),
    }
    match s.rig.occluders[0].shape {
        katoptra_optics::OccluderShape::Cylinder { radius, z_max, .. } => {
            assert_eq!((radius, z_max), (9.0, -6.0));
        }
        ref other => panic!("{other:?}"),
    }
}

#[test]
fn paths_absent_from_the_file_and_inside_patterns() {
    let s = load_value(
        &base(),
        &[
            "mirror.pose.tilt_x_deg=0.5",
            "world.environment={\"type\": \"uniform\", \"radiance\": [1, 1, 1]}",
            "world.environment.radiance=[2, 2, 2]",
            "run.spp=4",
            "description=a bare word",
        ],
    )
    .unwrap();
    assert_eq!(s.spec.mirror.pose.tilt_x_deg, 0.5);
    assert_eq!(s.run.spp, 4);
    assert_eq!(s.spec.description.as_deref(), Some("a bare word"));
    assert_eq!(
        s.world.environment_radiance(&katoptra_optics::Vec3::x()),
        [2.0, 2.0, 2.0]
    );
    let e = errors_of(
        &base(),
        &["world.environment.colour=[1, 1, 1]", "run.spp=4.5"],
    );
    assert_eq!(
        e,
        "--set run.spp: expected an integer, got a number (4.5)\n\
         --set world.environment.colour: unknown scene path (did you mean world.environment.colors?)"
    );
}

#[test]
fn apply_overrides_reports_every_bad_flag() {
    let mut v = base();
    let overrides: Vec<String> = ["camera.stop.f_number=8", "camera.lens.f=1", "mirror=3"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let errors = apply_overrides(&mut v, &overrides).unwrap_err();
    assert_eq!(errors.len(), 2, "{errors:?}");
    assert_eq!(errors[0].path, "--set camera.lens.f");
    assert_eq!(
        errors[1].to_string(),
        "--set mirror: expected an object, got a number (3)"
    );
    // The good one was applied.
    assert_eq!(v["camera"]["stop"]["f_number"], json!(8));
}

#[test]
fn non_finite_values_are_refused() {
    let e = errors_of(
        &base(),
        &[
            "camera.lens.focal_length_mm=NaN",
            "mirror.height_mm=1e400",
            "run.exposure_ev=-inf",
        ],
    );
    assert_eq!(
        e,
        "--set camera.lens.focal_length_mm: NaN is not a finite number\n\
         --set mirror.height_mm: 1e400 is not a finite number\n\
         --set run.exposure_ev: -inf is not a finite number"
    );
    // In the file itself such numbers are not JSON.
    let e = katoptra_scene::load_scene_str(&BASE.replace("10.68", "1e400"), &fixtures(), &[])
        .unwrap_err();
    assert!(
        e.to_string()
            .starts_with("invalid JSON: number out of range"),
        "{e}"
    );
}

#[test]
fn override_removes_names_what_each_override_removes() {
    use katoptra_scene::override_removes;
    let r = |s: &str| override_removes(s);
    assert_eq!(
        r("camera.focus_distance_mm=500"),
        ["camera.sensor.distance_mm"]
    );
    assert_eq!(
        r("camera.sensor.distance_mm=11"),
        ["camera.focus_distance_mm"]
    );
    assert_eq!(r("camera.stop.f_number=8"), ["camera.stop.radius_mm"]);
    assert_eq!(r("camera.stop.radius_mm=0.2"), ["camera.stop.f_number"]);
    assert_eq!(r("camera.stop.position=lens"), ["camera.stop.offset_mm"]);
    assert!(r("camera.stop.position=offset").is_empty());
    assert!(r("camera.stop.f_number=null").is_empty());
    assert!(r("camera.lens.focal_length_mm=8").is_empty());
    assert!(r("camera.stop.f_numbr=8").is_empty());
    assert_eq!(
        r("mirror.representation=analytic"),
        ["mirror.file", "mirror.file_unit_mm", "mirror.mesh"]
    );
    assert!(r("mirror.representation=file").is_empty());
    let paraboloid = r("mirror.kind=paraboloid");
    assert!(paraboloid.contains(&"mirror.apex_angle_deg".to_string()));
    assert!(!paraboloid.contains(&"mirror.focal_length_mm".to_string()));
    // What it names is what the override removes.
    let mut v = base();
    put(&mut v, "/camera/stop/radius_mm", json!(0.2));
    put(&mut v, "/camera/focus_distance_mm", json!(500));
    for spec in [
        "camera.stop.f_number=8",
        "camera.stop.radius_mm=0.2",
        "camera.focus_distance_mm=400",
        "camera.sensor.distance_mm=11",
        "mirror.kind=paraboloid",
    ] {
        let mut after = v.clone();
        apply_overrides(&mut after, &[spec.to_string()]).unwrap();
        for removed in override_removes(spec) {
            let pointer = format!("/{}", removed.replace('.', "/"));
            assert!(after.pointer(&pointer).is_none(), "{spec}: {removed}");
        }
    }
}

/// Documents with the same `override_scope` for a path get the same result from every
/// override at that path; the scope tells apart what does decide it.
#[test]
fn an_overrides_scope_decides_what_it_does() {
    use katoptra_scene::override_scope;
    let with = |pointer: &str, value: serde_json::Value| {
        let mut v = base();
        put(&mut v, pointer, value);
        v
    };
    let cylinder = json!({"shape": "cylinder", "radius_mm": 8, "z_min_mm": -30, "z_max_mm": 0});
    let disk = json!({"shape": "disk", "radius_mm": 8, "z_mm": -30});
    let mut wide = cylinder.clone();
    wide["radius_mm"] = json!(12);
    let docs = [
        base(),
        with("/camera/stop/f_number", json!(8)),
        with("/camera/stop", json!(3)),
        with("/occluders", json!([])),
        with("/occluders", json!([cylinder])),
        with("/occluders", json!([wide])),
        with("/occluders", json!([disk])),
        with("/occluders", json!([cylinder, disk])),
        with("/occluders", json!([wide, disk])),
    ];
    let paths = [
        "occluders[0].radius_mm",
        "occluders[0].z_mm",
        "occluders[1].z_mm",
        "occluders[0]",
        "occluders[1]",
        "camera.stop.f_number",
        "camera.stop.position",
        "mirror.height_mm",
    ];
    let values = [
        "5",
        "-1",
        "lens",
        "null",
        r#"{"shape": "disk", "radius_mm": 2, "z_mm": 1}"#,
    ];
    let mut shared = 0;
    for path in paths {
        for (i, a) in docs.iter().enumerate() {
            for b in &docs[i + 1..] {
                if override_scope(a, path) != override_scope(b, path) {
                    continue;
                }
                shared += 1;
                for value in values {
                    let spec = vec![format!("{path}={value}")];
                    let result = |d: &serde_json::Value| {
                        let mut d = d.clone();
                        apply_overrides(&mut d, &spec)
                            .map_err(|e| e.iter().map(|e| e.to_string()).collect::<Vec<_>>())
                    };
                    assert_eq!(result(a), result(b), "{path}={value}");
                }
            }
        }
    }
    assert!(shared > 20, "{shared}");
    // What decides it is kept: the array's length, the element's tag, the containers.
    let scope = |d: &serde_json::Value, p: &str| override_scope(d, p);
    assert_ne!(
        scope(&docs[3], "occluders[0].radius_mm"),
        scope(&docs[4], "occluders[0].radius_mm")
    );
    assert_ne!(
        scope(&docs[4], "occluders[0].z_mm"),
        scope(&docs[6], "occluders[0].z_mm")
    );
    assert_ne!(
        scope(&docs[4], "occluders[1]"),
        scope(&docs[7], "occluders[1]")
    );
    assert_ne!(
        scope(&docs[0], "camera.stop.f_number"),
        scope(&docs[2], "camera.stop.f_number")
    );
    // ... and the values beside it are not.
    assert_eq!(
        scope(&docs[4], "occluders[0].z_mm"),
        scope(&docs[5], "occluders[0].z_mm")
    );
    assert_eq!(
        scope(&docs[0], "camera.stop.position"),
        scope(&docs[1], "camera.stop.position")
    );
}

/// A tagged union's tag takes any variant's name: `--set world.environment.type=uniform` on
/// the graticule was "must be \"graticule\"", and `occluders[0].shape=disk` with no
/// occluders "must be \"cylinder\"". The scene then names what the new variant lacks and
/// what it does not have, and `null` removes the old variant's fields (their paths are
/// unknown to the new one); an unknown name is refused with the list.
#[test]
fn a_unions_tag_takes_any_variants_name() {
    let mut v = base();
    put(
        &mut v,
        "/world/environment",
        json!({ "type": "graticule", "spacing": [10.0, 5.0], "line_width": 0.3 }),
    );
    let e = errors_of(&v, &["world.environment.type=uniform"]);
    assert!(!e.contains("must be"), "{e}");
    assert!(
        e.contains("world.environment.radiance: required field is missing"),
        "{e}"
    );
    assert!(
        e.contains("world.environment.spacing: unknown field"),
        "{e}"
    );
    let s = load_value(
        &v,
        &[
            "world.environment.type=uniform",
            "world.environment.spacing=null",
            "world.environment.line_width=null",
            "world.environment.radiance=[1,1,1]",
        ],
    )
    .unwrap();
    assert_eq!(s.spec_json()["world"]["environment"]["type"], "uniform");
    let e = errors_of(&v, &["world.environment.type=unifrm"]);
    assert!(
        e.contains("unknown value \"unifrm\" (did you mean uniform?"),
        "{e}"
    );
    let e = errors_of(&base(), &["occluders[0].shape=disk"]);
    assert!(e.contains("occluders has 0 elements"), "{e}");
}
