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

/// The `overrides` fuzz target's schema seeds (fuzz/seeds/overrides-schema/,
/// docs/reliability.md#fuzzing) are generated from the schema, one file per `--set` path and
/// value; the folder must hold exactly the generator's files. Regenerate with
/// `KATOPTRA_BLESS=1 cargo test -p katoptra-scene`.
#[test]
fn fuzz_override_seeds_are_current() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/seeds/overrides-schema");
    let seeds = katoptra_scene::fuzz_override_seeds();
    // The walk reaches nested enum values, both sides of exclusive and inclusive bounds,
    // integer limits, array elements and tagged variants.
    for line in [
        "mirror.mesh.normals=flat\n",
        "mirror.k=2.0\n",
        "mirror.k=2.0000000000000004\n",
        "camera.stop.f_number=0.49999999999999994\n",
        "camera.sensor.width_px=65536\n",
        "world.objects[0].shape=plane\n",
        "world.environment={\"type\":\"checker\"}\n",
        "world.objects[0].pattern.colors[0]=[1,1,1]\n",
        "mirror.pose=null\n",
    ] {
        assert!(
            seeds.iter().any(|(_, text)| text == line),
            "no seed {line:?}"
        );
    }
    let names: std::collections::BTreeSet<&str> = seeds.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names.len(), seeds.len(), "two seeds share a file name");
    if std::env::var_os("KATOPTRA_BLESS").is_some_and(|v| v == "1") {
        if dir.exists() {
            std::fs::remove_dir_all(&dir).unwrap();
        }
        std::fs::create_dir_all(&dir).unwrap();
        for (name, contents) in &seeds {
            std::fs::write(dir.join(name), contents).unwrap();
        }
        return;
    }
    let mut on_disk: Vec<(String, String)> = std::fs::read_dir(&dir)
        .map(|entries| {
            entries
                .map(|e| {
                    let e = e.unwrap();
                    let text = std::fs::read_to_string(e.path()).unwrap_or_default();
                    (e.file_name().to_string_lossy().into_owned(), text)
                })
                .collect()
        })
        .unwrap_or_default();
    on_disk.sort();
    let mut expected = seeds.clone();
    expected.sort();
    assert!(
        on_disk == expected,
        "fuzz/seeds/overrides-schema/ is stale ({} files, {} expected); regenerate it with \
         `KATOPTRA_BLESS=1 cargo test -p katoptra-scene`",
        on_disk.len(),
        expected.len()
    );
}
