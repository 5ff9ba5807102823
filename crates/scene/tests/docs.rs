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

/// The fuzz targets' dictionaries (fuzz/dicts/, docs/reliability.md#fuzzing) are generated
/// from the schema; a key or enum value added to the format must reach them, or the fuzzers
/// stop exercising it. Regenerate with `KATOPTRA_BLESS=1 cargo test -p katoptra-scene`.
#[test]
fn fuzz_dictionaries_are_current() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/dicts");
    let dicts = katoptra_scene::fuzz_dictionaries();
    let text = |name: &str| &dicts.iter().find(|(n, _)| *n == name).unwrap().1;
    // The generator reaches nested keys, enum values of nested objects and dotted paths
    // through `$ref`s (an empty walk must not bless empty files).
    for (name, token) in [
        ("scene.dict", r#""\"apex_angle_deg\":""#),
        ("scene.dict", r#""\"line_width\":""#),
        ("scene.dict", r#""\"hyperboloid\"""#),
        ("scene.dict", r#""mirror.mesh.flip_normals=""#),
        ("overrides.dict", r#""camera.stop.f_number=""#),
        ("overrides.dict", r#""world.environment.line_width=""#),
        ("overrides.dict", r#""hyperboloid""#),
        ("mesh.dict", r#""facet normal ""#),
    ] {
        assert!(text(name).contains(token), "{name} lacks {token}");
    }
    if std::env::var_os("KATOPTRA_BLESS").is_some_and(|v| v == "1") {
        for (name, contents) in &dicts {
            std::fs::write(dir.join(name), contents).unwrap();
        }
        return;
    }
    let stale: Vec<&str> = dicts
        .iter()
        .filter(|(name, contents)| {
            std::fs::read_to_string(dir.join(name)).ok().as_ref() != Some(contents)
        })
        .map(|(name, _)| *name)
        .collect();
    assert!(
        stale.is_empty(),
        "fuzz/dicts/{stale:?} are stale; regenerate them with `KATOPTRA_BLESS=1 cargo test -p katoptra-scene`"
    );
}
