//! `katoptra render` as a user drives it: the files it writes, the summary line, every bad
//! flag reported at once with exit code 2 and nothing written, an unusable output directory
//! named.

mod common;
use common::*;

const FIG3: &str = "scenes/lin-bajcsy-2001-fig3.json";

#[test]
fn render_writes_the_pngs_and_the_exr_and_one_summary_line() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("new/sub");
    let out = katoptra(&[
        "render",
        FIG3,
        "-o",
        out_dir.to_str().unwrap(),
        "--width",
        "48",
        "--spp",
        "4",
        "--seed",
        "5",
        "--set",
        "run.png_bit_depth=16",
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "stderr: {stderr}");
    // stderr is not a terminal here: no progress bar, nothing at all.
    assert!(stderr.is_empty(), "stderr: {stderr}");
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 1, "{stdout}");
    assert!(lines[0].starts_with("rendered 48 x 31 px, 4 spp: 5952 samples in "));
    assert!(lines[0].contains("M samples/s"));
    let mut names: Vec<String> = std::fs::read_dir(&out_dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "direct.png",
            "ghost.png",
            "render.exr",
            "total.png",
            "unreflected.png"
        ]
    );
    for name in &names {
        assert!(
            lines[0].contains(name.as_str()),
            "{name} not in the summary"
        );
    }
    let png = std::fs::read(out_dir.join("total.png")).unwrap();
    // 16-bit RGB: IHDR bit depth 16, colour type 2.
    assert_eq!(&png[24..26], &[16, 2]);
    // Same seed, same EXR bytes.
    let again = dir.path().join("again");
    let out = katoptra(&[
        "render",
        FIG3,
        "-o",
        again.to_str().unwrap(),
        "--width",
        "48",
        "--spp",
        "4",
        "--seed",
        "5",
        "--threads",
        "1",
    ]);
    assert!(out.status.success());
    assert_eq!(
        std::fs::read(out_dir.join("render.exr")).unwrap(),
        std::fs::read(again.join("render.exr")).unwrap()
    );
}

#[test]
fn a_crop_keeps_its_place_on_the_sensor() {
    let dir = tempfile::tempdir().unwrap();
    let out = katoptra(&[
        "render",
        FIG3,
        "-o",
        dir.path().to_str().unwrap(),
        "--scale",
        "0.125",
        "--crop",
        "10,4,20,12",
        "--spp",
        "2",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("rendered 20 x 12 px"));
    let png = image::open(dir.path().join("ghost.png")).unwrap();
    assert_eq!((png.width(), png.height()), (20, 12));
}

#[test]
fn bad_flags_are_all_reported_and_nothing_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("out");
    let out = katoptra(&[
        "render",
        FIG3,
        "-o",
        out_dir.to_str().unwrap(),
        "--spp",
        "0",
        "--seed",
        "x1",
        "--width",
        "wide",
        "--scale",
        "0.5",
        "--crop",
        "1,2,3",
        "--set",
        "mirror.apex_angle_deg=190",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    for expected in [
        "--spp: expected a positive integer",
        "--seed: expected a non-negative integer",
        "--width: expected a positive integer",
        "--scale: give either --scale or --width/--height",
        "--crop: expected X,Y,W,H",
        "mirror.apex_angle_deg",
    ] {
        assert!(
            stderr.contains(expected),
            "{expected:?} missing from:\n{stderr}"
        );
    }
    assert!(!out_dir.exists(), "the output directory was created");
    // A crop outside the sensor is reported after the scene is known.
    let out = katoptra(&[
        "render",
        FIG3,
        "-o",
        out_dir.to_str().unwrap(),
        "--width",
        "32",
        "--crop",
        "30,0,8,8",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("--crop: 30,0,8,8 is not a non-empty window inside the 32 x 21"));
    assert!(!out_dir.exists());
}

/// A render whose window needs more memory than the machine has (about 400 bytes a pixel:
/// 65535 x 65535 px is 1.7 TB) is an input error on the flag or scene value that set its size,
/// with the estimate, before anything is allocated or created; a crop of the same grid
/// renders. (On Linux, where the machine's memory is always known.)
#[cfg(target_os = "linux")]
#[test]
fn a_render_larger_than_the_machines_memory_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("out");
    let o = out_dir.to_str().unwrap();
    for (args, flag) in [
        (
            &["--width", "65535", "--height", "65535"][..],
            "--width/--height",
        ),
        (&["--scale", "85"][..], "--scale"),
        (
            &[
                "--set",
                "camera.sensor.width_px=65535",
                "--set",
                "camera.sensor.height_px=65535",
            ][..],
            "camera.sensor.width_px/height_px",
        ),
        (
            &["--scale", "85", "--crop", "0,0,65280,41905"][..],
            "--crop",
        ),
    ] {
        let mut all = vec!["render", FIG3, "-o", o];
        all.extend_from_slice(args);
        let out = katoptra(&all);
        let e = refused(&out, &format!("{flag}: a render of "));
        assert!(
            e.contains("GB of memory (about 400 bytes a pixel")
                && (e.contains("more than this machine's")
                    || e.contains("more than this cgroup's")),
            "{e}"
        );
        assert!(e.contains("1 problem found"), "{e}");
        assert!(
            !out_dir.exists(),
            "{args:?}: the output directory was created"
        );
    }
    let out = katoptra(&[
        "render",
        FIG3,
        "-o",
        o,
        "--scale",
        "85",
        "--crop",
        "30000,20000,16,8",
        "--spp",
        "1",
    ]);
    ok(&out);
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("rendered 16 x 8 px"));
}

#[test]
fn an_unusable_output_directory_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("plain-file");
    std::fs::write(&file, b"x").unwrap();
    let shown = file.display().to_string();
    let out = katoptra(&["render", FIG3, "-o", &shown, "--width", "16"]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&format!("-o {shown}: exists and is not a directory")),
        "{stderr}"
    );
    let below = file.join("sub");
    let out = katoptra(&[
        "render",
        FIG3,
        "-o",
        below.to_str().unwrap(),
        "--width",
        "16",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("cannot be created"), "{stderr}");
    assert!(stderr.contains(&shown), "{stderr}");
    assert_eq!(std::fs::read(&file).unwrap(), b"x");
}

/// An output file's name taken by a directory fails the whole set: before the set was
/// checked, `total.png` and `direct.png` were renamed into place before `ghost.png` failed.
#[test]
fn an_output_name_taken_by_a_directory_leaves_no_file_of_the_set() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("ghost.png")).unwrap();
    let o = dir.path().to_str().unwrap();
    let out = katoptra(&["render", FIG3, "-o", o, "--width", "16", "--spp", "1"]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("cannot write output:") && stderr.contains("ghost.png: is a directory"),
        "{stderr}"
    );
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left, ["ghost.png"], "files left: {left:?}");
}

/// Ctrl-C during a render (issue #4 item 3): exit code 130, and the output directory holds no
/// image and no temporary file (results are encoded and written only at the end).
#[cfg(unix)]
#[test]
fn an_interrupted_render_leaves_no_image_behind() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("out");
    // The full sensor at 4096 spp: tens of minutes, so the signal arrives mid-render. The
    // directory is created after the scene is validated, just before rendering starts (the
    // signal handler is installed before either).
    let o = out_dir.to_str().unwrap();
    let out = interrupt(
        &["render", FIG3, "-o", o, "--spp", "4096"],
        || out_dir.exists(),
        std::time::Duration::from_millis(300),
        "-INT",
    );
    let stderr = stderr(&out);
    assert_eq!(out.status.code(), Some(130), "stderr: {stderr}");
    assert!(stderr.contains("interrupted (SIGINT)"), "stderr: {stderr}");
    assert!(out.stdout.is_empty(), "a summary line after an interrupt");
    let left: Vec<_> = std::fs::read_dir(&out_dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}
