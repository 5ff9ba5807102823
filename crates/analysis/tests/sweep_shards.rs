//! Library-level sweep checks: shards of different sizes that together cover the grid once
//! merge into exactly the unsharded output, and a point's row does not depend on the shard.

use katoptra_analysis::sweep::{OutputFormat, Shard, SweepInput, merge, parse_sweep_file, prepare};
use std::path::Path;

fn input() -> SweepInput {
    SweepInput {
        scene: Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/lin-bajcsy-2001-fig3.json"),
        vary: vec![
            "camera.lens_center_from_viewpoint_mm=2:8:7".into(),
            "camera.stop.position=lens,front_focal_plane".into(),
        ],
        metrics: vec![
            "viewpoint_chief_rms_mm".into(),
            "viewpoint_bundle_rms_mm".into(),
            "viewpoint_bundle_z_mm".into(),
        ],
        pupil_samples: Some(4),
        viewpoint_grid: Some([5, 3]),
        ..SweepInput::default()
    }
}

#[test]
fn shards_of_mixed_sizes_merge_exactly() {
    let sweep = prepare(&input()).expect("valid sweep");
    assert_eq!(sweep.points(), 14);
    let all = sweep.run(None, &|_, _| {});
    for format in [OutputFormat::Csv, OutputFormat::Json] {
        let whole = sweep.render(format, None, &all);
        let shards = [(0, 2), (1, 4), (3, 4)].map(|(index, count)| Shard { index, count });
        let files: Vec<(String, _)> = shards
            .iter()
            .map(|&s| {
                let rows = sweep.run(Some(s), &|_, _| {});
                // Each row is the same as in the unsharded run.
                for r in &rows {
                    assert_eq!(r, &all[r.index]);
                }
                let text = sweep.render(format, Some(s), &rows);
                (
                    format!("{}/{}", s.index, s.count),
                    parse_sweep_file(&text).unwrap(),
                )
            })
            .collect();
        assert_eq!(merge(&files).unwrap(), whole, "{format:?}");
        // Without the last shard, the points 3, 7, 11 are missing.
        let e = merge(&files[..2]).unwrap_err();
        assert!(
            e.iter()
                .any(|m| m.contains("missing 3 of 14 grid points: 3, 7, 11")),
            "{e:?}"
        );
    }
}

#[test]
fn every_problem_is_reported_before_running() {
    let mut bad = input();
    bad.vary.push("camera.lens.focal_lenght_mm=5,6".into());
    bad.vary.push("camera.stop.position=lens".into());
    bad.metrics.push("spot_rms_px".into());
    bad.metrics.push("viewpoint_chief_rms_mm".into());
    let e = prepare(&bad).unwrap_err();
    let has = |s: &str| e.iter().any(|m| m.contains(s));
    assert!(
        has(
            "--vary camera.lens.focal_lenght_mm: unknown scene path (did you mean camera.lens.focal_length_mm?)"
        ),
        "{e:?}"
    );
    assert!(has("--vary camera.stop.position: given twice"), "{e:?}");
    assert!(has("--metric viewpoint_chief_rms_mm: given twice"), "{e:?}");
    assert!(
        has("--point-dir: spot metrics need the world point"),
        "{e:?}"
    );
    assert_eq!(e.len(), 4, "{e:?}");
}

/// A sweep over a mesh mirror builds it once for all the points whose mesh is the same
/// (`katoptra_scene::MeshCache`; the pose is not part of the mesh), and every row is the one
/// a sweep of that point alone gives, which builds its own mesh. Deterministic metrics, so
/// that the point's index (its seed) does not matter.
#[test]
fn mesh_sweeps_share_the_mirror_and_match_points_swept_alone() {
    let mesh = [
        "mirror.representation=mesh",
        "mirror.mesh.azimuth_segments=64",
        "mirror.mesh.meridional_segments=8",
    ];
    let (lens, tilt) = (["2", "4", "6", "8"], ["0", "1.5"]);
    let sweep_of = |lens: &str, tilt: &str| SweepInput {
        vary: vec![
            format!("camera.lens_center_from_viewpoint_mm={lens}"),
            format!("mirror.pose.tilt_x_deg={tilt}"),
        ],
        set: mesh.iter().map(|s| s.to_string()).collect(),
        ..input()
    };
    let sweep = prepare(&sweep_of(&lens.join(","), &tilt.join(","))).expect("valid sweep");
    let all = sweep.run(None, &|_, _| {});
    assert_eq!(all.len(), 8);
    assert_eq!(
        sweep.cached_meshes(),
        1,
        "the eight points' mesh built more than once"
    );
    for (i, row) in all.iter().enumerate() {
        let (l, t) = (lens[i / 2], tilt[i % 2]);
        let alone = prepare(&sweep_of(l, t)).expect("valid sweep");
        let own = &alone.run(None, &|_, _| {})[0];
        assert!(row.error.is_none(), "{:?}", row.error);
        assert!(row.values.iter().all(Option::is_some), "point {i}: {row:?}");
        let bits = |r: &katoptra_analysis::sweep::Row| {
            r.values
                .iter()
                .map(|v| v.map(f64::to_bits))
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(row), bits(own), "point {i} (lens {l}, tilt {t})");
        assert_eq!(row.notes, own.notes, "point {i}");
    }
}
