//! Nothing panics, whatever the scene or the overrides: random values at every path.

mod common;

use common::*;
use proptest::prelude::*;
use serde_json::{Value, json};

const POINTERS: &[&str] = &[
    "",
    "/camera",
    "/camera/lens",
    "/camera/lens/focal_length_mm",
    "/camera/lens/clear_radius_mm",
    "/camera/stop",
    "/camera/stop/f_number",
    "/camera/stop/radius_mm",
    "/camera/stop/position",
    "/camera/stop/offset_mm",
    "/camera/sensor/width_px",
    "/camera/sensor/height_px",
    "/camera/sensor/pixel_pitch_x_mm",
    "/camera/sensor/distance_mm",
    "/camera/sensor/principal_point_px",
    "/camera/focus_distance_mm",
    "/camera/lens_center_from_viewpoint_mm",
    "/mirror",
    "/mirror/kind",
    "/mirror/representation",
    "/mirror/apex_angle_deg",
    "/mirror/height_mm",
    "/mirror/tip_truncation_mm",
    "/mirror/focal_length_mm",
    "/mirror/k",
    "/mirror/focal_separation_mm",
    "/mirror/semi_major_axis_mm",
    "/mirror/sphere_radius_mm",
    "/mirror/center_distance_mm",
    "/mirror/distance_mm",
    "/mirror/rim_radius_mm",
    "/mirror/mesh",
    "/mirror/mesh/azimuth_segments",
    "/mirror/mesh/meridional_segments",
    "/mirror/file",
    "/mirror/pose",
    "/mirror/pose/tilt_x_deg",
    "/mirror/reflectance",
    "/occluders",
    "/world",
    "/world/environment",
    "/world/objects",
    "/run",
    "/run/png_bit_depth",
];

const KINDS: &[&str] = &[
    "cone",
    "paraboloid",
    "hyperboloid",
    "ellipsoid",
    "sphere",
    "plane",
    "analytic",
    "mesh",
    "file",
    "lens",
    "offset",
    "back_focal_plane",
    "front_focal_plane",
    "empty.obj",
    "nan-vertex.obj",
    "face-normal-index-out-of-range.obj",
    "truncated.stl",
];

fn leaf() -> impl Strategy<Value = Value> {
    prop_oneof![
        Just(Value::Null),
        any::<bool>().prop_map(Value::from),
        any::<i64>().prop_map(Value::from),
        prop_oneof![
            Just(0.0),
            Just(-1.0),
            Just(1e-300),
            Just(1e300),
            Just(-1e300),
            Just(6.0),
            Just(180.0),
            -1000.0..1000.0f64
        ]
        .prop_map(|x| json!(x)),
        proptest::sample::select(KINDS).prop_map(Value::from),
        "[a-z_]{0,8}".prop_map(Value::from),
    ]
}

fn value() -> impl Strategy<Value = Value> {
    leaf().prop_recursive(3, 24, 4, |inner| {
        prop_oneof![
            proptest::collection::vec(inner.clone(), 0..4).prop_map(Value::Array),
            proptest::collection::vec(
                (
                    prop_oneof![
                        proptest::sample::select(
                            &[
                                "type",
                                "shape",
                                "radius_mm",
                                "z_min_mm",
                                "z_max_mm",
                                "pattern",
                                "spacing",
                                "colors",
                                "widths",
                                "axis",
                                "file",
                                "radiance",
                                "center_mm",
                                "normal",
                                "up",
                                "width_mm",
                                "height_mm",
                                "line_width",
                                "line",
                                "dot",
                                "inner_radius_mm",
                                "z_mm",
                                "azimuth_range_deg"
                            ][..]
                        )
                        .prop_map(String::from),
                        "[a-z]{1,4}"
                    ],
                    inner
                ),
                0..6
            )
            .prop_map(|kv| Value::Object(kv.into_iter().collect())),
        ]
    })
}

fn set_at(v: &mut Value, pointer: &str, new: Value) {
    if pointer.is_empty() {
        *v = new;
        return;
    }
    let (parent, key) = pointer.rsplit_once('/').unwrap();
    if let Some(Value::Object(m)) = v.pointer_mut(parent) {
        m.insert(key.to_string(), new);
    }
}

const SET_PATHS: &[&str] = &[
    "camera.lens.focal_length_mm",
    "camera.stop.f_number",
    "camera.stop.position",
    "camera.lens_center_from_viewpoint_mm",
    "camera.sensor.distance_mm",
    "camera.focus_distance_mm",
    "mirror.kind",
    "mirror.apex_angle_deg",
    "mirror.height_mm",
    "mirror.tip_truncation_mm",
    "mirror.representation",
    "occluders[0]",
    "occluders[0].radius_mm",
    "world.environment",
    "world.objects[0].pattern.type",
    "camera..x",
    "camera.lens[1]",
    "",
];

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn random_values_never_panic(
        edits in proptest::collection::vec((proptest::sample::select(POINTERS), value()), 1..4),
        sets in proptest::collection::vec((proptest::sample::select(SET_PATHS), value()), 0..3),
    ) {
        let mut v = base();
        for (p, x) in edits {
            set_at(&mut v, p, x);
        }
        let overrides: Vec<String> = sets
            .iter()
            .map(|(p, x)| match x {
                Value::String(s) => format!("{p}={s}"),
                other => format!("{p}={other}"),
            })
            .collect();
        let refs: Vec<&str> = overrides.iter().map(String::as_str).collect();
        match load_value(&v, &refs) {
            Ok(scene) => {
                // A scene that loads, reloads from its resolved spec.
                let again = katoptra_scene::load_scene_str(
                    &scene.spec_json().to_string(), &fixtures(), &[]);
                prop_assert!(again.is_ok(), "{:?}", again.err());
            }
            Err(e) => {
                prop_assert!(!e.is_empty());
                for err in e.iter() {
                    prop_assert!(!err.message.is_empty());
                }
            }
        }
    }

    #[test]
    fn arbitrary_text_never_panics(text in "\\PC{0,200}") {
        let _ = katoptra_scene::load_scene_str(&text, &fixtures(), &[]);
    }
}
