//! A scene's numbers are the doubles its text names: each decimal is read as the nearest
//! f64 (IEEE 754 round-to-nearest, what Rust's `str::parse::<f64>`, Python's `json` and
//! C's `strtod` give), in the file and in `--set`, and a resolved scene written out as JSON
//! reads back bit for bit. serde_json's default parser is within an ulp or so, not exact:
//! about 9 % of the shortest (17-digit) decimals of random doubles came back one ulp off
//! (2,000,000 tried, 2026-12-25); the workspace enables its `float_roundtrip` feature.

mod common;

use common::*;

/// Shortest decimals of doubles that serde_json's default parser reads one ulp off (found by
/// writing random doubles in 5..50 with serde_json and reading them back).
const DECIMALS: [&str; 5] = [
    "39.006433652953916",
    "10.273811657007647",
    "41.060043235584764",
    "21.681759792114114",
    "9.722395072971207",
];

fn nearest(text: &str) -> u64 {
    text.parse::<f64>().unwrap().to_bits()
}

/// The Figure 3 base scene with its lens centre at `text`, written in the file and given
/// by `--set`.
fn loaded_with_lens_center(text: &str) -> [(&'static str, katoptra_scene::LoadedScene); 2] {
    let json = BASE.replace(
        "\"lens_center_from_viewpoint_mm\": 6.0",
        &format!("\"lens_center_from_viewpoint_mm\": {text}"),
    );
    assert_ne!(json, BASE);
    let set = format!("camera.lens_center_from_viewpoint_mm={text}");
    [
        (
            "the file",
            katoptra_scene::load_scene_str(&json, &fixtures(), &[]),
        ),
        ("--set", load_value(&base(), &[&set])),
    ]
    .map(|(how, loaded)| {
        (
            how,
            loaded.unwrap_or_else(|e| panic!("{text} in {how}: {e}")),
        )
    })
}

#[test]
fn a_decimal_in_the_file_or_an_override_is_the_nearest_double() {
    for text in DECIMALS {
        for (how, scene) in loaded_with_lens_center(text) {
            let got = scene.spec.camera.lens_center_from_viewpoint_mm;
            assert_eq!(
                got.to_bits(),
                nearest(text),
                "{text} in {how} read as {got:?}"
            );
        }
    }
}

#[test]
fn a_resolved_scene_reads_back_bit_for_bit() {
    for text in DECIMALS {
        for (how, scene) in loaded_with_lens_center(text) {
            let written = scene.spec_json().to_string();
            let again = katoptra_scene::load_scene_str(&written, &fixtures(), &[])
                .unwrap_or_else(|e| panic!("{text} in {how}: {e}"));
            assert_eq!(again.spec, scene.spec, "{written}");
        }
    }
}
