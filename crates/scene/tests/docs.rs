//! docs/scene-format.md is generated from the schema; this test keeps it current.
//! Regenerate with `KATOPTRA_BLESS=1 cargo test -p katoptra-scene`.

use katoptra_scene::{scene_format_markdown, write_scene_format_doc};
use std::path::Path;

#[test]
fn scene_format_doc_is_current() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/scene-format.md");
    if std::env::var_os("KATOPTRA_BLESS").is_some_and(|v| v == "1") {
        write_scene_format_doc(&path).unwrap();
        return;
    }
    let actual = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        actual == scene_format_markdown(),
        "docs/scene-format.md is stale; regenerate it with `KATOPTRA_BLESS=1 cargo test -p katoptra-scene`"
    );
}

#[test]
fn doc_covers_every_field() {
    let doc = scene_format_markdown();
    for path in [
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
        "mirror.mesh.flip_normals",
        "mirror.pose.tilt_y_deg",
        "occluders[i].inner_radius_mm",
        "world.environment.line_width",
        "world.objects[i].azimuth_range_deg",
        "run.png_bit_depth",
    ] {
        assert!(
            doc.contains(&format!("`{path}`")),
            "{path} is not documented"
        );
    }
}

/// Every property name and string enum value anywhere in a JSON Schema.
fn schema_words(node: &serde_json::Value, keys: &mut Vec<String>, enums: &mut Vec<String>) {
    match node {
        serde_json::Value::Object(map) => {
            if let Some(serde_json::Value::Object(props)) = map.get("properties") {
                keys.extend(props.keys().cloned());
            }
            for tag in ["enum", "const"] {
                let values = match map.get(tag) {
                    Some(serde_json::Value::Array(values)) => values.clone(),
                    Some(value) => vec![value.clone()],
                    None => vec![],
                };
                enums.extend(values.iter().filter_map(|v| v.as_str().map(str::to_string)));
            }
            map.values().for_each(|v| schema_words(v, keys, enums));
        }
        serde_json::Value::Array(items) => items.iter().for_each(|v| schema_words(v, keys, enums)),
        _ => {}
    }
}

/// The fuzz targets' dictionaries (fuzz/dicts/, docs/reliability.md#fuzzing) are generated
/// from the schema; a key or enum value added to the format must reach them, or the fuzzers
/// stop exercising it.
#[test]
fn fuzz_dictionaries_cover_every_key_and_enum_value() {
    let dicts = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/dicts");
    let read = |name: &str| std::fs::read_to_string(dicts.join(name)).unwrap_or_default();
    let (scene, overrides) = (read("scene.dict"), read("overrides.dict"));
    let (mut keys, mut enums) = (Vec::new(), Vec::new());
    schema_words(&katoptra_scene::json_schema(), &mut keys, &mut enums);
    assert!(keys.len() > 50 && enums.len() > 20, "{keys:?} {enums:?}");
    let mut missing = Vec::new();
    for k in &keys {
        if !scene.contains(&format!("=\"\\\"{k}\\\":\"")) {
            missing.push(format!("scene.dict: key {k:?}"));
        }
    }
    for e in &enums {
        if !scene.contains(&format!("=\"\\\"{e}\\\"\"")) {
            missing.push(format!("scene.dict: value {e:?}"));
        }
        if !overrides.contains(&format!("=\"{e}\"")) {
            missing.push(format!("overrides.dict: value {e:?}"));
        }
    }
    assert!(
        missing.is_empty(),
        "the fuzz dictionaries are stale (regenerate: `katoptra schema | python3 \
         fuzz/dicts/generate.py fuzz/dicts`): {missing:?}"
    );
}
