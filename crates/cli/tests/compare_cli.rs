//! `katoptra compare` as a user drives it: the report's files are written; bad flags and
//! scenes are reported all at once with exit code 2 and nothing written.

mod common;
use common::*;

#[test]
fn writes_the_report_figures_images_and_sweeps() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("cmp");
    let o = out_dir.to_str().unwrap();
    let out = katoptra(&[
        "compare",
        "scenes/lin-bajcsy-2001-fig11-hyperboloid.json",
        "scenes/compare-sphere.json",
        "-o",
        o,
        "--quick",
        "--mirrors",
        "--tolerances",
        "--hicks-perline",
        "--builds",
        "2",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    for f in [
        "compare.md",
        "compare.json",
        "figures/blur_px.svg",
        "figures/blur_px.png",
        "figures/resolution.svg",
        "figures/hicks_perline_density.png",
        "figures/tolerance_decentre.svg",
        "images/omni-lin-bajcsy-2001-fig11-hyperboloid.png",
        "images/panorama-compare-sphere.png",
        "images/omni-all.png",
        "tolerances/lin-bajcsy-2001-fig11-hyperboloid-focus.csv",
    ] {
        assert!(out_dir.join(f).is_file(), "missing {f}");
    }
    // The sphere has no single viewpoint: no tolerance sweep of it.
    assert!(!out_dir.join("tolerances/compare-sphere-focus.csv").exists());
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("compare.json")).unwrap())
            .unwrap();
    assert_eq!(json["format"], "katoptra-compare/1");
    assert_eq!(
        json["results"]["mirrors"]["mirrors"]
            .as_array()
            .unwrap()
            .len(),
        2
    );
    assert!(json["results"]["baker_nayar"].is_null());
    let md = std::fs::read_to_string(out_dir.join("compare.md")).unwrap();
    assert!(md.contains("## The mirrors") && md.contains("## Tolerances"));
    assert!(md.contains("Hicks and Perline"));
    // Every figure and image the report links exists.
    for link in md.split("](").skip(1) {
        let target = link.split(')').next().unwrap();
        if target.starts_with("figures/")
            || target.starts_with("images/")
            || target.starts_with("tolerances/")
        {
            assert!(out_dir.join(target).is_file(), "broken link {target}");
        }
    }
    // The tolerance CSV reproduces with the command it records.
    let csv = std::fs::read_to_string(
        out_dir.join("tolerances/lin-bajcsy-2001-fig11-hyperboloid-decentre.csv"),
    )
    .unwrap();
    assert!(
        csv.lines()
            .nth(1)
            .unwrap()
            .starts_with("# command: katoptra sweep")
    );
}

#[test]
fn baker_nayar_mode_writes_only_its_section() {
    let dir = tempfile::tempdir().unwrap();
    let o = dir.path().join("bn");
    let out = katoptra(&[
        "compare",
        "-o",
        o.to_str().unwrap(),
        "--baker-nayar",
        "--quick",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let md = std::fs::read_to_string(o.join("compare.md")).unwrap();
    assert!(md.contains("Baker and Nayar") && !md.contains("## The mirrors"));
    assert!(o.join("figures/baker_nayar_area.svg").is_file());
    assert!(stderr(&out).contains("Baker and Nayar:"));
}

#[test]
fn bad_flags_and_scenes_exit_2_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let o = dir.path().join("never");
    let os = o.to_str().unwrap();
    let out = katoptra(&[
        "compare",
        "scenes/no-such-scene.json",
        "-o",
        os,
        "--distance-mm",
        "-5",
        "--seed",
        "x",
        "--builds",
        "0",
        "--locus-target-mm",
        "nan",
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let e = stderr(&out);
    for needle in [
        "--distance-mm",
        "--seed",
        "--builds",
        "--locus-target-mm",
        "no-such-scene.json",
        "nothing was written",
    ] {
        assert!(e.contains(needle), "{needle} not in: {e}");
    }
    assert!(!o.exists());
    // An output path that is a file.
    let file = dir.path().join("a-file");
    std::fs::write(&file, "x").unwrap();
    let out = katoptra(&[
        "compare",
        "-o",
        file.to_str().unwrap(),
        "--hicks-perline",
        "--quick",
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("not a directory"), "{}", stderr(&out));
    // A scene that is not valid.
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, "{\"camera\": 1}").unwrap();
    let out = katoptra(&[
        "compare",
        bad.to_str().unwrap(),
        "-o",
        os,
        "--mirrors",
        "--quick",
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(!o.exists());
}

/// The mirror comparison renders each rig's omni image at a fraction of its sensor; a rig
/// whose image needs more than the machine's memory (a 65535 x 65535 px sensor at the quick
/// run's 0.25: 16384 x 16384 px, about 87 GB) is an input error naming the scene and its
/// sensor, before anything runs or is created; the sections that render nothing still run.
/// (On Linux, where the machine's memory is always known.)
#[cfg(target_os = "linux")]
#[test]
fn a_rig_whose_omni_image_exceeds_the_memory_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let mut scene: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../scenes/lin-bajcsy-2001-fig3.json"
        ))
        .unwrap(),
    )
    .unwrap();
    scene["camera"]["sensor"]["width_px"] = 65535.into();
    scene["camera"]["sensor"]["height_px"] = 65535.into();
    let path = dir.path().join("huge-sensor.json");
    std::fs::write(&path, scene.to_string()).unwrap();
    let o = dir.path().join("out");
    let (p, os) = (path.to_str().unwrap(), o.to_str().unwrap());
    let out = katoptra(&["compare", p, "-o", os, "--quick", "--mirrors"]);
    let e = refused(
        &out,
        &format!(
            "{p}: camera.sensor.width_px/height_px: its omni image for the mirror comparison (16384 x 16384 px, 0.25 of the sensor) needs about 87.0 GB of memory"
        ),
    );
    assert!(e.contains("1 problem found"), "{e}");
    assert!(!o.exists());
    let out = katoptra(&["compare", p, "-o", os, "--quick", "--hicks-perline"]);
    ok(&out);
}

/// World points too close for a direct image at any focus are blamed on `--distance-mm`,
/// with the distance and the elevations sampled; the message named only a rig ("cone,
/// Figure 2 (lens centre at the tip): no focus setting gives every sampled point a direct
/// image").
#[test]
fn a_distance_too_close_for_an_image_names_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("c");
    let e = refused(
        &katoptra(&[
            "compare",
            "--quick",
            "--distance-mm",
            "1",
            "-o",
            out.to_str().unwrap(),
        ]),
        "the points 1 mm from the viewpoint (--distance-mm) at elevations",
    );
    assert!(e.contains("cone, Figure 2"), "{e}");
    assert!(!out.exists());
}
