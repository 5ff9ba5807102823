//! The error messages a designer sees, as snapshots (crates/scene/tests/snapshots/).
//! Review changes with `cargo insta review` or accept them with `INSTA_UPDATE=always`.

mod common;

use common::*;
use insta::assert_snapshot;
use serde_json::json;

#[test]
fn base_scene_is_valid() {
    let scene = load_value(&base(), &[]).unwrap();
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
}

#[test]
fn unknown_key() {
    let mut v = base();
    put(&mut v, "/camera/foo", json!(1));
    put(&mut v, "/camera/lens/focal_mm", json!(6));
    assert_snapshot!(errors_of(&v, &[]));
}

#[test]
fn wrong_type() {
    let mut v = base();
    put(&mut v, "/camera/stop/f_number", json!("eleven"));
    assert_snapshot!(errors_of(&v, &[]));
}

#[test]
fn negative_focal_length() {
    let mut v = base();
    put(&mut v, "/camera/lens/focal_length_mm", json!(-6));
    assert_snapshot!(errors_of(&v, &[]));
}

#[test]
fn f_number_below_half() {
    let mut v = base();
    put(&mut v, "/camera/stop/f_number", json!(0.3));
    assert_snapshot!(errors_of(&v, &[]));
}

#[test]
fn apex_angle_out_of_range() {
    let mut v = base();
    put(&mut v, "/mirror/apex_angle_deg", json!(190));
    assert_snapshot!(errors_of(&v, &[]));
}

#[test]
fn sensor_closer_than_the_focal_length() {
    let mut v = base();
    put(&mut v, "/camera/sensor/distance_mm", json!(5));
    assert_snapshot!(errors_of(&v, &[]));
}

#[test]
fn stop_larger_than_the_lens() {
    let mut v = base();
    put(&mut v, "/camera/stop/f_number", json!(1.0));
    assert_snapshot!(errors_of(&v, &[]));
}

#[test]
fn both_sensor_distance_and_focus_distance() {
    let mut v = base();
    put(&mut v, "/camera/focus_distance_mm", json!(1000));
    assert_snapshot!(errors_of(&v, &[]));
}

#[test]
fn neither_sensor_distance_nor_focus_distance() {
    let mut v = base();
    remove(&mut v, "/camera/sensor/distance_mm");
    assert_snapshot!(errors_of(&v, &[]));
}

fn file_mirror(file: &str) -> serde_json::Value {
    let mut v = base();
    put(&mut v, "/mirror/representation", json!("file"));
    put(&mut v, "/mirror/file", json!(file));
    v
}

#[test]
fn missing_mesh_file() {
    assert_snapshot!(errors_of(&file_mirror("no-such-mirror.obj"), &[]));
}

#[test]
fn empty_mesh_file() {
    assert_snapshot!(errors_of(&file_mirror("empty.obj"), &[]));
}

#[test]
fn mesh_with_nan_vertex() {
    assert_snapshot!(errors_of(&file_mirror("nan-vertex.obj"), &[]));
}

#[test]
fn corrupt_stl_file() {
    assert_snapshot!(errors_of(&file_mirror("truncated.stl"), &[]));
}

#[test]
fn unsupported_mesh_format() {
    assert_snapshot!(errors_of(&file_mirror("not-a-mesh.ply"), &[]));
}

#[test]
fn unknown_set_path() {
    assert_snapshot!(errors_of(&base(), &["camera.lens.focal_mm=8"]));
}

#[test]
fn set_with_wrong_type() {
    assert_snapshot!(errors_of(
        &base(),
        &["camera.stop.f_number=eleven", "mirror.height_mm=[1, 2]"]
    ));
}

#[test]
fn set_out_of_range_and_malformed() {
    assert_snapshot!(errors_of(
        &base(),
        &[
            "camera.stop.f_number=0.3",
            "camera.stop.position=middle",
            "camera..lens=1",
            "mirror.kind",
            "occluders[3].radius_mm=2",
        ]
    ));
}

#[test]
fn several_errors_at_once() {
    let mut v = base();
    put(&mut v, "/camera/lens/focal_length_mm", json!(-6));
    put(&mut v, "/camera/stop/f_number", json!(0.3));
    put(&mut v, "/mirror/apex_angle_deg", json!(190));
    put(&mut v, "/mirror/reflectance", json!(1.5));
    put(
        &mut v,
        "/run",
        json!({"rays": 0, "spp": 0, "png_bit_depth": 12}),
    );
    put(
        &mut v,
        "/occluders",
        json!([
            {"shape": "cylinder", "radius_mm": 8, "z_min_mm": -30, "z_max_mm": 2},
            {"shape": "disk", "radius_mm": -1, "z_mm": -30},
            {"shape": "box"}
        ]),
    );
    assert_snapshot!(errors_of(&v, &["camera.sensor.width_px=\"wide\""]));
}

#[test]
fn semantic_errors_all_at_once() {
    let mut v = base();
    put(&mut v, "/camera/sensor/distance_mm", json!(5));
    put(&mut v, "/camera/stop/f_number", json!(1.0));
    put(&mut v, "/mirror/tip_truncation_mm", json!(50));
    put(&mut v, "/mirror/focal_length_mm", json!(10));
    put(
        &mut v,
        "/occluders",
        json!([
            {"shape": "cylinder", "radius_mm": 8, "z_min_mm": 2, "z_max_mm": -30},
            {"shape": "disk", "radius_mm": 5, "inner_radius_mm": 6, "z_mm": -30}
        ]),
    );
    assert_snapshot!(errors_of(&v, &[]));
}

#[test]
fn mirror_kind_parameters() {
    let mut v = base();
    put(&mut v, "/mirror/kind", json!("paraboloid"));
    put(&mut v, "/mirror/focal_length_mm", json!(10));
    assert_snapshot!(errors_of(&v, &[]));
}

#[test]
fn lens_inside_the_mirror() {
    let mut v = base();
    put(&mut v, "/camera/lens_center_from_viewpoint_mm", json!(-2));
    assert_snapshot!(errors_of(&v, &[]));
}

#[test]
fn stop_placement() {
    // Behind the sensor; then at the focused object plane (conjugate to the sensor).
    let mut v = base();
    put(
        &mut v,
        "/camera/stop",
        json!({"radius_mm": 0.3, "position": "offset", "offset_mm": -12}),
    );
    let behind = errors_of(&v, &[]);
    let mut v = base();
    let s_o = 10.68 * 6.0 / (10.68 - 6.0);
    put(
        &mut v,
        "/camera/stop",
        json!({"radius_mm": 0.3, "position": "offset", "offset_mm": s_o}),
    );
    put(&mut v, "/camera/lens_center_from_viewpoint_mm", json!(20));
    let conjugate = errors_of(&v, &[]);
    let mut v = base();
    put(&mut v, "/camera/stop/offset_mm", json!(1));
    put(&mut v, "/camera/stop/position", json!("front_focal_plane"));
    put(&mut v, "/camera/lens_center_from_viewpoint_mm", json!(0));
    let misc = errors_of(&v, &[]);
    assert_snapshot!(format!("{behind}\n---\n{conjugate}\n---\n{misc}"));
}

#[test]
fn world_structural_errors() {
    let mut v = base();
    put(
        &mut v,
        "/world",
        json!({
            "environment": {"type": "graticule", "spacing": [10], "line_width": "thin", "line": [1, 1, 1]},
            "objects": [
                {"shape": "plane", "center_mm": [1000, 0, 0], "normal": [-1, 0, 0], "up": [0, 0, -1],
                 "width_mm": 100, "height_mm": 100, "pattern": {"type": "dotz"}},
                {"shape": "sphere", "radius_mm": 10},
                {"shape": "cylinder", "radius_mm": 1000, "z_min_mm": 0, "z_max_mm": 10,
                 "pattern": {"radiance": [1, 1, 1]}},
                {"shape": "plane", "center_mm": [1000, 0, 0], "normal": [-1, 0, 0], "up": [0, 0, -1],
                 "width_mm": 100, "height_mm": 100,
                 "pattern": {"type": "uniform", "radiance": [1, -1, 1], "extra": 1}}
            ]
        }),
    );
    assert_snapshot!(errors_of(&v, &[]));
}

#[test]
fn world_semantic_errors() {
    let mut v = base();
    put(
        &mut v,
        "/world",
        json!({
            "environment": {"type": "graticule", "spacing": [10, 0], "line_width": 0.5, "line": [1, 1, 1]},
            "objects": [
                {"shape": "plane", "center_mm": [1000, 0, 0], "normal": [0, 0, 0], "up": [0, 0, -1],
                 "width_mm": 100, "height_mm": 100,
                 "pattern": {"type": "checker", "period": [-1, 5], "colors": [[0, 0, 0], [1, 1, 1]]}},
                {"shape": "cylinder", "radius_mm": 1000, "z_min_mm": 0, "z_max_mm": -10,
                 "pattern": {"type": "stripes", "axis": "v", "widths": [10, -1], "colors": [[1, 0, 0]]}},
                {"shape": "cylinder", "radius_mm": 1000, "z_min_mm": -10, "z_max_mm": 10,
                 "azimuth_range_deg": [90, -90],
                 "pattern": {"type": "image", "file": "no-such-image.png"}},
                {"shape": "plane", "center_mm": [1000, 0, 0], "normal": [-1, 0, 0], "up": [-2, 0, 0],
                 "width_mm": 100, "height_mm": 100,
                 "pattern": {"type": "graticule", "spacing": [10, 10], "line_width": 10, "line": [1, 1, 1]}},
                {"shape": "plane", "center_mm": [1000, 0, 0], "normal": [-1, 0, 0], "up": [0, 0, -1],
                 "width_mm": 100, "height_mm": 100,
                 "pattern": {"type": "image", "file": "empty.obj"}}
            ]
        }),
    );
    assert_snapshot!(errors_of(&v, &[]));
}

#[test]
fn structural_and_semantic_errors_together() {
    // An unknown key and a wrongly typed optional field do not hide the semantic problems.
    let mut v = base();
    put(&mut v, "/camera/lens/focal_mm", json!(6));
    put(&mut v, "/mirror/pose", json!({"tilt_x_deg": "a little"}));
    put(&mut v, "/camera/sensor/distance_mm", json!(5));
    put(&mut v, "/mirror/tip_truncation_mm", json!(50));
    assert_snapshot!(errors_of(&v, &[]));
}

#[test]
fn invalid_json() {
    match katoptra_scene::load_scene_str("{ \"camera\": ", &fixtures(), &[]) {
        Ok(_) => panic!("loaded"),
        Err(e) => assert_snapshot!(e.to_string()),
    }
}

#[test]
fn missing_scene_file() {
    let e =
        katoptra_scene::load_scene(std::path::Path::new("no/such/scene.json"), &[]).unwrap_err();
    assert_snapshot!(e.to_string());
}

#[test]
fn not_an_object() {
    match katoptra_scene::load_scene_str("[1, 2]", &fixtures(), &[]) {
        Ok(_) => panic!("loaded"),
        Err(e) => assert_snapshot!(e.to_string()),
    }
}

#[test]
fn duplicate_keys() {
    let text = BASE.replace(
        "\"focal_length_mm\": 6.0,",
        "\"focal_length_mm\": 6.0, \"focal_length_mm\": 8.0,",
    );
    match katoptra_scene::load_scene_str(&text, &fixtures(), &[]) {
        Ok(_) => panic!("loaded"),
        Err(e) => assert_snapshot!(e.to_string()),
    }
}

/// The `overrides` fuzz target's round 32 reached this message, which no test checked: a
/// documented enum given a number in the file. Through `--set` the same text is a string.
#[test]
fn enum_given_a_value_that_is_not_a_string() {
    let mut v = base();
    put(&mut v, "/camera/stop/position", json!(5));
    assert_snapshot!(errors_of(&v, &["camera.stop.position=5"]));
}
