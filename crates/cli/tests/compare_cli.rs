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
