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
        assert_eq!(merge(&files, 0).unwrap(), whole, "{format:?}");
        // Without the last shard, the points 3, 7, 11 are missing.
        let e = merge(&files[..2], 0).unwrap_err();
        assert!(
            e.iter()
                .any(|m| m.contains("missing 3 of 14 grid points: 3, 7, 11")),
            "{e:?}"
        );
        // When the last shard was given but could not be read, its points are not called
        // missing (they may be in it), and there is still no output.
        assert_eq!(merge(&files[..2], 1), Err(vec![]), "{format:?}");
    }
}

/// With a shard that could not be read, the shards that were read are still checked
/// against one another: one from another sweep, and rows outside their shard, are reported.
#[test]
fn shards_that_were_read_are_checked_beside_an_unreadable_one() {
    let sweep = prepare(&input()).expect("valid sweep");
    let other = prepare(&SweepInput {
        metrics: vec!["viewpoint_chief_rms_mm".into()],
        ..input()
    })
    .expect("valid sweep");
    let shard = |index| Shard { index, count: 4 };
    let file = |sweep: &katoptra_analysis::sweep::Sweep, s: Shard, claimed: Shard| {
        let rows = sweep.run(Some(s), &|_, _| {});
        parse_sweep_file(&sweep.render(OutputFormat::Csv, Some(claimed), &rows)).unwrap()
    };
    let files = vec![
        ("a".to_string(), file(&sweep, shard(0), shard(0))),
        ("b".to_string(), file(&other, shard(1), shard(1))),
    ];
    let e = merge(&files, 1).unwrap_err();
    assert!(
        e.iter()
            .any(|m| m.starts_with("b: not from the same sweep as a")),
        "{e:?}"
    );
    let files = vec![
        ("a".to_string(), file(&sweep, shard(0), shard(0))),
        ("c".to_string(), file(&sweep, shard(1), shard(2))),
    ];
    let e = merge(&files, 1).unwrap_err();
    assert_eq!(
        e,
        vec!["c: rows 1, 5, 9, 13 do not belong to its shard 2/4".to_string()]
    );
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

/// A viewpoint metric keeps every direct ray's line for its fit, so the rays a grid point
/// traces (grid pixels times pupil samples) are capped like a spot's: exactly
/// `MAX_VIEWPOINT_RAYS` is accepted, one grid column more is an input error naming both
/// flags, and the chief rays of the same grid (one a pixel) are within the cap.
#[test]
fn viewpoint_ray_counts_beyond_the_memory_limit_are_refused() {
    use katoptra_analysis::metrics::MAX_VIEWPOINT_RAYS;
    // 3125 x 1000 pixels x 32 samples = 1e8 rays.
    assert_eq!(MAX_VIEWPOINT_RAYS, 3125 * 1000 * 32);
    let at = |nx: u32, metrics: &[&str]| SweepInput {
        viewpoint_grid: Some([nx, 1000]),
        pupil_samples: Some(32),
        metrics: metrics.iter().map(|m| m.to_string()).collect(),
        ..input()
    };
    assert!(prepare(&at(3125, &["viewpoint_bundle_rms_mm"])).is_ok());
    let Err(e) = prepare(&at(
        3126,
        &["viewpoint_bundle_rms_mm", "viewpoint_chief_rms_mm"],
    )) else {
        panic!("one column more is refused");
    };
    assert_eq!(e.len(), 1, "{e:?}");
    assert!(
        e[0].starts_with(
            "--viewpoint-grid/--pupil-samples: 3126x1000 pixels times 32 pupil samples is 100032000 rays a grid point, more than the 100000000"
        ),
        "{e:?}"
    );
    assert!(prepare(&at(3126, &["viewpoint_chief_rms_mm"])).is_ok());
}

/// The viewpoint lines are traced in parallel chunks of grid pixels; flattened, they are the
/// lines of the plain loop over the grid in row order and the pupil samples in turn, bit for
/// bit, on one thread and on two, and so is their fit. The grid spans several chunks.
#[test]
fn viewpoint_lines_are_the_grid_in_order_for_any_thread_count() {
    use katoptra_analysis::metrics::{
        Bundle, Probe, viewpoint_grid_pixels, viewpoint_lines, vogel_disk,
    };
    use katoptra_analysis::viewpoint::fit_lines;
    use katoptra_trace::Fate;
    use katoptra_trace::backward::trace_pupil_sample;
    let scene = katoptra_scene::load_scene(&input().scene, &[]).expect("bundled scene loads");
    let rig = &scene.rig;
    let probe = Probe {
        point_system_mm: None,
        pixel: None,
        viewpoint_grid: [40, 17],
        pupil_samples: 6,
        rays: 1,
    };
    let sensor = &rig.camera.sensor;
    let pixels = viewpoint_grid_pixels(sensor.width_px, sensor.height_px, probe.viewpoint_grid);
    assert!(pixels.len() > 2 * 256, "the grid should span three chunks");
    let key = |o: katoptra_optics::Vec3, d: katoptra_optics::Vec3, w: f64| {
        [o.x, o.y, o.z, d.x, d.y, d.z, w].map(f64::to_bits)
    };
    for bundle in [Bundle::Chief, Bundle::Pupil] {
        let samples: Vec<_> = match bundle {
            Bundle::Chief => vec![katoptra_optics::Vec2::zeros()],
            Bundle::Pupil => (0..6).map(|k| vogel_disk(k, 6)).collect(),
        };
        let mut expected = Vec::new();
        for &p in &pixels {
            for &q in &samples {
                let s = trace_pupil_sample(rig, p, q, sensor.image_offset_mm(p));
                if s.fate == Fate::Direct && s.throughput > 0.0 {
                    let w = if bundle == Bundle::Chief {
                        1.0
                    } else {
                        s.throughput
                    };
                    expected.push(key(s.world_ray.origin, s.world_ray.dir, w));
                }
            }
        }
        assert!(
            expected.len() > pixels.len() / 2,
            "{bundle:?}: too few direct rays"
        );
        let mut fits = Vec::new();
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let chunks = pool.install(|| viewpoint_lines(rig, &probe, bundle));
            assert!(chunks.len() >= 3, "{bundle:?}: {} chunks", chunks.len());
            let got: Vec<_> = chunks
                .iter()
                .flatten()
                .map(|l| key(l.origin, l.dir, l.weight))
                .collect();
            assert_eq!(got, expected, "{bundle:?}, {threads} threads");
            fits.push(format!("{:?}", fit_lines(chunks.iter().flatten())));
        }
        assert_eq!(fits[0], fits[1], "{bundle:?}");
    }
}
