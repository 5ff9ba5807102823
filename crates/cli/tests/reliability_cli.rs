//! Files, signals and determinism at the command line (issue #8 items 4 and 5;
//! docs/reliability.md): a missing input, an unreadable or corrupt image or mesh, an output
//! that cannot be written and a full disk are each a clear error naming the file, exit code
//! 2 and no output left behind; a signal during a render or a sweep leaves no half-written
//! or temporary file; the same command and seed give the same bytes for 1 and 2 threads.

mod common;
use common::*;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

/// Exit code 2, stderr naming `name`, nothing on stdout.
fn input_error(out: &Output, name: &str) {
    refused(out, name);
    assert!(
        out.stdout.is_empty(),
        "stdout: {}",
        String::from_utf8_lossy(&out.stdout)
    );
}

/// The arguments of a small sweep of the Figure 3 rig (two f-numbers, one spot metric,
/// 1,000 rays a point) into `out`.
fn small_sweep(out: &str) -> Vec<&str> {
    vec![
        "sweep",
        FIG3,
        "--vary",
        "camera.stop.f_number=8,11",
        "--metric",
        "spot_rms_px",
        "--point-dir",
        "20,8",
        "--distance-mm",
        "1000",
        "--rays",
        "1000",
        "-o",
        out,
    ]
}

/// The names in a directory (empty when it does not exist).
fn listing(dir: &Path) -> Vec<String> {
    match std::fs::read_dir(dir) {
        Ok(entries) => {
            let mut v: Vec<String> = entries
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect();
            v.sort();
            v
        }
        Err(_) => vec![],
    }
}

const FIG3: &str = "scenes/lin-bajcsy-2001-fig3.json";

/// The Figure 3 scene written into `dir` with `edit` applied, returning its path.
fn scene_in(dir: &Path, edit: impl FnOnce(&mut serde_json::Value)) -> PathBuf {
    let text = std::fs::read_to_string(root().join(FIG3)).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    edit(&mut v);
    let path = dir.join("scene.json");
    std::fs::write(&path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    path
}

fn image_environment(file: &str) -> impl FnOnce(&mut serde_json::Value) {
    let file = file.to_string();
    move |v| {
        v["world"]["environment"] = serde_json::json!({ "type": "image", "file": file });
    }
}

fn mesh_file(file: &str) -> impl FnOnce(&mut serde_json::Value) {
    let file = file.to_string();
    move |v| {
        v["mirror"]["representation"] = serde_json::json!("file");
        v["mirror"]["file"] = serde_json::json!(file);
    }
}

#[test]
fn a_missing_scene_file_is_named() {
    for cmd in ["check", "spot", "footprint", "render", "sweep"] {
        let mut args = vec![cmd, "scenes/no-such-scene.json"];
        let dir = tempfile::tempdir().unwrap();
        let out_dir = dir.path().join("out");
        let out_file = dir.path().join("out.csv");
        match cmd {
            "spot" => args.extend(["--direction", "10,5", "--distance-mm", "1000"]),
            "footprint" => args.extend(["--pixel", "600,200"]),
            "render" => args.extend(["-o", out_dir.to_str().unwrap()]),
            // The small sweep's flags after its command and scene.
            "sweep" => args.extend_from_slice(&small_sweep(out_file.to_str().unwrap())[2..]),
            _ => {}
        }
        let out = katoptra(&args);
        input_error(&out, "scenes/no-such-scene.json");
        assert!(
            listing(dir.path()).is_empty(),
            "{cmd}: {:?}",
            listing(dir.path())
        );
    }
}

/// A bad global `--threads` is one of the command's problems, not a separate early exit:
/// every command reports it (as the only problem of an otherwise valid invocation, so the
/// rest of it was checked too), exits with code 2 and writes nothing, and `bench` reports
/// every bad flag at once before timing anything.
#[test]
fn a_bad_thread_count_is_reported_by_every_command_and_nothing_runs() {
    let dir = tempfile::tempdir().unwrap();
    let d = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let png = d("omni.png");
    image::RgbImage::from_pixel(96, 62, image::Rgb([90, 90, 90]))
        .save(&png)
        .unwrap();
    let csv = d("sweep.csv");
    let sweep = |threads: &[&str], out: &str| {
        let mut args = small_sweep(out);
        args.extend(threads);
        katoptra(&args)
    };
    assert_eq!(sweep(&[], &csv).status.code(), Some(0));
    let before = listing(dir.path());
    let (out, o) = (d("out"), d("out.csv"));
    let (pano, view) = (d("pano.png"), d("view.png"));
    let invocations: Vec<Vec<&str>> = vec![
        vec!["check", FIG3],
        vec!["schema"],
        vec!["spot", FIG3, "--direction", "10,5", "--distance-mm", "1000"],
        vec!["footprint", FIG3, "--pixel", "600,200"],
        vec!["render", FIG3, "-o", &out, "--width", "16"],
        vec!["validate", "-o", &out, "--quick"],
        vec!["unwarp", &png, "--scene", FIG3, "--panorama", "-o", &pano],
        vec![
            "unwarp",
            &png,
            "--scene",
            FIG3,
            "--perspective",
            "0,8,60",
            "-o",
            &view,
        ],
        vec!["unwarp-study", "-o", &out, "--quick"],
        vec!["merge", &csv, "-o", &o],
        vec!["compare", "-o", &out, "--quick"],
        vec!["bench", "--case", "spot", "--reps", "1"],
    ];
    for args in invocations {
        for threads in ["0", "-2", "lots", "5000"] {
            let mut with = args.clone();
            with.extend(["--threads", threads]);
            let out = katoptra(&with);
            let e = stderr(&out);
            input_error(&out, "--threads: ");
            assert!(
                e.contains("error: 1 problem found; nothing was written:"),
                "{with:?}: {e}"
            );
        }
        assert_eq!(listing(dir.path()), before, "{args:?} wrote a file");
    }
    let o2 = d("out2.csv");
    let out = sweep(&["--threads", "0"], &o2);
    input_error(&out, "--threads: expected a positive integer, got \"0\"");
    assert_eq!(listing(dir.path()), before);
    // `bench`: every bad flag together, none of them found after a case has run.
    let out = katoptra(&[
        "bench",
        "--threads",
        "0",
        "--case",
        "nope",
        "--reps",
        "0",
        "--bundle-rays",
        "-3",
        "--render-px",
        "0",
        "--render-spp",
        "x",
        "--mesh-segments",
        "2x2",
    ]);
    let e = stderr(&out);
    input_error(&out, "error: 7 problems found; nothing was written:");
    for flag in [
        "--threads",
        "--case",
        "--reps",
        "--bundle-rays",
        "--render-px",
        "--render-spp",
        "--mesh-segments",
    ] {
        assert!(e.contains(&format!("  {flag}: ")), "{flag}: {e}");
    }
}

/// The commands whose default scenes are the bundled ones (`validate`, `compare`,
/// `unwarp-study`) find them from a working directory without `scenes/` (the repository this
/// binary was built from), say so, and measure the same numbers as from the repository's
/// root; a missing scene is named once, not twice.
#[test]
fn the_bundled_scenes_are_found_from_another_working_directory() {
    let dir = tempfile::tempdir().unwrap();
    let elsewhere = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_katoptra"))
            .args(args)
            .current_dir(dir.path())
            .output()
            .expect("run katoptra");
        ok(&out);
        assert!(
            stderr(&out)
                .contains("note: no scenes/ in the working directory; using the bundled scenes"),
            "{args:?}: {}",
            stderr(&out)
        );
    };
    elsewhere(&["validate", "--quick", "-o", "v"]);
    elsewhere(&["compare", "--quick", "--hicks-perline", "-o", "c"]);
    elsewhere(&["unwarp-study", "--quick", "-o", "u"]);
    assert!(dir.path().join("c/compare.json").is_file());
    assert!(dir.path().join("u").read_dir().unwrap().count() > 0);
    let here = dir.path().join("root-run");
    ok(&katoptra(&[
        "validate",
        "--quick",
        "-o",
        here.to_str().unwrap(),
    ]));
    let numbers = |path: &Path| -> Vec<String> {
        std::fs::read_to_string(path.join("report.json"))
            .unwrap()
            .lines()
            // The run time, the command and the scene paths (absolute from elsewhere).
            .filter(|l| {
                !l.contains("elapsed_seconds")
                    && !l.contains("\"command\"")
                    && !l.contains("\"scene\"")
            })
            .map(str::to_string)
            .collect()
    };
    let (a, b) = (numbers(&dir.path().join("v")), numbers(&here));
    assert!(a.len() > 100);
    assert_eq!(
        a.len(),
        b.len(),
        "report.json differs from the repository root's"
    );
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(
            x, y,
            "report.json line {i} differs from the repository root's"
        );
    }
    let missing = katoptra(&[
        "compare",
        "--quick",
        "--mirrors",
        "scenes/no-such-scene.json",
        "-o",
        dir.path().join("m").to_str().unwrap(),
    ]);
    input_error(&missing, "scenes/no-such-scene.json: scene file not found");
    assert!(
        !stderr(&missing).contains("no-such-scene.json: scenes/no-such-scene.json"),
        "{}",
        stderr(&missing)
    );
}

#[test]
fn unreadable_and_corrupt_images_and_meshes_are_named() {
    let dir = tempfile::tempdir().unwrap();
    // Corrupt: bytes that are no image / no mesh; truncated: a PNG cut after its header;
    // unreadable: a directory where the file should be (even root cannot read it as a file);
    // missing: no file at all.
    std::fs::write(dir.path().join("sky.png"), b"not an image at all").unwrap();
    let png = {
        let mut bytes = Vec::new();
        image::RgbImage::from_pixel(64, 32, image::Rgb([200, 100, 50]))
            .write_to(
                &mut std::io::Cursor::new(&mut bytes),
                image::ImageFormat::Png,
            )
            .unwrap();
        bytes
    };
    std::fs::write(dir.path().join("truncated.png"), &png[..png.len() / 2]).unwrap();
    std::fs::create_dir(dir.path().join("dir.png")).unwrap();
    std::fs::write(
        dir.path().join("mirror.obj"),
        b"v 0 0 nan\nv 1 0 0\nf 1 2 9\n",
    )
    .unwrap();
    std::fs::write(
        dir.path().join("mirror.stl"),
        b"solid x\n facet normal 0 0 1\n",
    )
    .unwrap();
    std::fs::create_dir(dir.path().join("dir.obj")).unwrap();
    let out_dir = dir.path().join("out");
    for (edit, file) in [
        (
            Box::new(image_environment("sky.png")) as Box<dyn FnOnce(&mut _)>,
            "sky.png",
        ),
        (
            Box::new(image_environment("truncated.png")),
            "truncated.png",
        ),
        (Box::new(image_environment("dir.png")), "dir.png"),
        (Box::new(image_environment("none.png")), "none.png"),
        (Box::new(mesh_file("mirror.obj")), "mirror.obj"),
        (Box::new(mesh_file("mirror.stl")), "mirror.stl"),
        (Box::new(mesh_file("dir.obj")), "dir.obj"),
        (Box::new(mesh_file("none.stl")), "none.stl"),
    ] {
        let scene = scene_in(dir.path(), edit);
        let scene = scene.to_str().unwrap();
        let out = katoptra(&[
            "render",
            scene,
            "-o",
            out_dir.to_str().unwrap(),
            "--width",
            "16",
        ]);
        input_error(&out, file);
        assert!(
            !out_dir.exists(),
            "{file}: the output directory was created"
        );
        let out = katoptra(&["check", scene]);
        input_error(&out, file);
    }
}

#[test]
fn unwritable_outputs_are_named_and_nothing_is_left() {
    // /proc accepts no new files, even from root.
    let out = katoptra(&[
        "spot",
        FIG3,
        "--direction",
        "20,8",
        "--distance-mm",
        "1000",
        "--plot",
        "/proc/katoptra-test/spot.svg",
    ]);
    input_error(&out, "/proc/katoptra-test/spot.svg");
    let out = katoptra(&[
        "footprint",
        FIG3,
        "--pixel",
        "600,200",
        "--plot",
        "/proc/katoptra-test.png",
    ]);
    input_error(&out, "/proc/katoptra-test.png");
    let out = katoptra(&["render", FIG3, "-o", "/proc/katoptra-test", "--width", "16"]);
    input_error(&out, "/proc/katoptra-test");
    let out = katoptra(&small_sweep("/proc/katoptra-test.csv"));
    input_error(&out, "/proc/katoptra-test.csv");
}

/// Runs katoptra with the file-size limit at `blocks` 1 KiB blocks (bash's `ulimit -f`): a
/// write past it fails with EFBIG, as on a full disk (the CLI ignores SIGXFSZ).
fn with_file_size_limit(blocks: u32, args: &[&str]) -> Output {
    let mut script = format!("ulimit -f {blocks} && exec \"$0\"");
    for i in 0..args.len() {
        script.push_str(&format!(" \"${}\"", i + 1));
    }
    Command::new("bash")
        .arg("-c")
        .arg(script)
        .arg(env!("CARGO_BIN_EXE_katoptra"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("run bash")
}

#[cfg(unix)]
#[test]
fn a_full_disk_is_an_error_naming_the_file_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("render");
    // The render's files are ~100 KiB and more; 8 KiB fit nothing of the EXR.
    let out = with_file_size_limit(
        8,
        &[
            "render",
            FIG3,
            "-o",
            out_dir.to_str().unwrap(),
            "--width",
            "96",
            "--spp",
            "2",
        ],
    );
    let e = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "stderr: {e}");
    assert!(e.contains("cannot write output"), "{e}");
    assert!(e.contains(out_dir.to_str().unwrap()), "{e}");
    assert!(
        e.contains("File too large") || e.contains("os error 27"),
        "{e}"
    );
    // Every file of the set is staged before any is renamed into place: none is left, and
    // no temporary file either.
    assert!(
        listing(&out_dir).is_empty(),
        "left behind: {:?}",
        listing(&out_dir)
    );
    // A plot too big for the limit: the same, for a single file; an old file of that name is
    // left as it was.
    let plot = dir.path().join("footprint.png");
    std::fs::write(&plot, b"old").unwrap();
    let out = with_file_size_limit(
        2,
        &[
            "footprint",
            FIG3,
            "--pixel",
            "600,200",
            "--rays",
            "4000",
            "--plot",
            plot.to_str().unwrap(),
        ],
    );
    input_error(&out, plot.to_str().unwrap());
    assert_eq!(std::fs::read(&plot).unwrap(), b"old");
    assert_eq!(listing(dir.path()), vec!["footprint.png", "render"]);
}

/// Ctrl-C during a sweep: exit code 130, no output file and no temporary file. (SIGINT
/// during a render: `render_cli.rs::an_interrupted_render_leaves_no_image_behind`.)
#[cfg(unix)]
#[test]
fn an_interrupted_sweep_leaves_no_file_behind() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("sweep.csv");
    let csv_s = csv.to_str().unwrap().to_string();
    // Earlier results in the same directory are not touched.
    std::fs::write(dir.path().join("earlier.csv"), b"kept").unwrap();
    let args = [
        "sweep",
        FIG3,
        "--vary",
        "camera.stop.f_number=2:16:400",
        "--metric",
        "spot_rms_px,footprint_elevation_spread_deg",
        "--point-dir",
        "20,8",
        "--distance-mm",
        "1000",
        "--pixel",
        "600,120",
        "--rays",
        "400000",
        "--seed",
        "1",
        "-o",
        &csv_s,
    ];
    let start = Instant::now();
    let out = interrupt(
        &args,
        || start.elapsed() > Duration::from_millis(300),
        Duration::from_millis(700),
        "-INT",
    );
    let e = stderr(&out);
    assert_eq!(out.status.code(), Some(130), "stderr: {e}");
    assert!(e.contains("interrupted (SIGINT)"), "{e}");
    assert_eq!(listing(dir.path()), vec!["earlier.csv"]);
    assert_eq!(
        std::fs::read(dir.path().join("earlier.csv")).unwrap(),
        b"kept"
    );
}

/// SIGTERM (what `kill` and job schedulers send) during a render: exit code 143, the output
/// directory holds no image and no temporary file.
#[cfg(unix)]
#[test]
fn a_terminated_render_leaves_no_file_behind() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("out");
    let out_s = out_dir.to_str().unwrap().to_string();
    let out = interrupt(
        &["render", FIG3, "-o", &out_s, "--spp", "4096"],
        || out_dir.exists(),
        Duration::from_millis(300),
        "-TERM",
    );
    let e = stderr(&out);
    assert_eq!(out.status.code(), Some(143), "stderr: {e}");
    assert!(e.contains("interrupted (SIGTERM)"), "{e}");
    assert!(
        listing(&out_dir).is_empty(),
        "left behind: {:?}",
        listing(&out_dir)
    );
}

fn with_threads(threads: &str, args: &[&str]) -> Output {
    let mut all = vec!["--threads", threads];
    all.extend_from_slice(args);
    let out = katoptra(&all);
    ok(&out);
    out
}

#[test]
fn spot_and_footprint_json_are_the_same_bytes_for_any_thread_count() {
    let spot = [
        "spot",
        FIG3,
        "--direction",
        "30,8",
        "--distance-mm",
        "1000",
        "--rays",
        "40000",
        "--seed",
        "17",
        "--json",
    ];
    same_stdout_for_any_thread_count("spot", &spot);
    let fp = [
        "footprint",
        FIG3,
        "--pixel",
        "600,200",
        "--rays",
        "40000",
        "--seed",
        "17",
        "--json",
    ];
    same_stdout_for_any_thread_count("footprint", &fp);
}

/// `args` print the same non-empty stdout on 1 thread, on 2 threads and on 2 threads again.
fn same_stdout_for_any_thread_count(what: &str, args: &[&str]) {
    let a = with_threads("1", args).stdout;
    let b = with_threads("2", args).stdout;
    let c = with_threads("2", args).stdout;
    assert!(!a.is_empty());
    assert_eq!(a, b, "{what} JSON differs between 1 and 2 threads");
    assert_eq!(b, c, "{what} JSON differs between two runs");
}

#[test]
fn render_exr_and_sweep_csv_are_the_same_bytes_for_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let mut exr = Vec::new();
    let mut csv = Vec::new();
    for (k, threads) in ["1", "2", "2"].into_iter().enumerate() {
        let out_dir = dir.path().join(format!("render-{k}"));
        with_threads(
            threads,
            &[
                "render",
                FIG3,
                "-o",
                out_dir.to_str().unwrap(),
                "--width",
                "64",
                "--spp",
                "4",
                "--seed",
                "3",
            ],
        );
        exr.push(std::fs::read(out_dir.join("render.exr")).unwrap());
        let total: Vec<u8> = std::fs::read(out_dir.join("total.png")).unwrap();
        exr.push(total);
        let file = dir.path().join(format!("sweep-{k}.csv"));
        with_threads(
            threads,
            &[
                "sweep",
                FIG3,
                "--vary",
                "camera.stop.f_number=8,16",
                "--metric",
                "spot_rms_px,collected_solid_angle_sr,footprint_ghost_share",
                "--point-dir",
                "20,8",
                "--distance-mm",
                "1000",
                "--pixel",
                "600,120",
                "--rays",
                "20000",
                "--seed",
                "3",
                "-o",
                file.to_str().unwrap(),
            ],
        );
        csv.push(std::fs::read(&file).unwrap());
    }
    // [exr, png] per run.
    assert_eq!(exr[0], exr[2], "render.exr differs between 1 and 2 threads");
    assert_eq!(exr[2], exr[4], "render.exr differs between two runs");
    assert_eq!(exr[1], exr[3], "total.png differs between 1 and 2 threads");
    assert_eq!(exr[3], exr[5], "total.png differs between two runs");
    assert_eq!(csv[0], csv[1], "sweep CSV differs between 1 and 2 threads");
    assert_eq!(csv[1], csv[2], "sweep CSV differs between two runs");
}

/// `validate --quick` (the README's first command, shortened) writes the same report and
/// the same figures on 1 and on 2 threads: its studies run their curves and rigs in
/// parallel, each with its own seed. The lines that name the output directory or the run
/// time are left out of the comparison.
#[test]
fn validate_reports_and_figures_are_the_same_for_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let run = |threads: &str| {
        let out = dir.path().join(format!("validate-{threads}"));
        with_threads(
            threads,
            &["validate", "--quick", "-o", out.to_str().unwrap()],
        );
        let text = |name: &str| -> Vec<String> {
            std::fs::read_to_string(out.join(name))
                .unwrap()
                .lines()
                .filter(|l| !l.contains("validate-") && !l.contains("elapsed_seconds"))
                .map(str::to_string)
                .collect()
        };
        let mut figures: Vec<(String, Vec<u8>)> = std::fs::read_dir(out.join("figures"))
            .unwrap()
            .map(|e| {
                let e = e.unwrap();
                let name = e.file_name().to_string_lossy().into_owned();
                (name, std::fs::read(e.path()).unwrap())
            })
            .collect();
        figures.sort();
        (text("report.json"), text("report.md"), figures)
    };
    let (json1, md1, figures1) = run("1");
    let (json2, md2, figures2) = run("2");
    assert!(json1.len() > 100 && md1.len() > 100 && figures1.len() > 10);
    assert_eq!(json1, json2, "report.json differs between 1 and 2 threads");
    assert_eq!(md1, md2, "report.md differs between 1 and 2 threads");
    let names = |f: &[(String, Vec<u8>)]| f.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    assert_eq!(names(&figures1), names(&figures2));
    for ((name, a), (_, b)) in figures1.iter().zip(&figures2) {
        assert!(a == b, "figures/{name} differs between 1 and 2 threads");
    }
}

/// A small spot printed as JSON: the standard-stream tests' command with output.
const SPOT_JSON: [&str; 9] = [
    "spot",
    FIG3,
    "--direction",
    "30,8",
    "--distance-mm",
    "1000",
    "--rays",
    "2000",
    "--json",
];

/// A closed stdout (`katoptra schema | head -0`) ends katoptra quietly with status 141 (the
/// shell's status for SIGPIPE), not with a panic message: the pipe's read end is closed
/// before katoptra starts, so its first write fails.
#[cfg(unix)]
#[test]
fn a_closed_stdout_ends_quietly() {
    for args in [&["schema"][..], &SPOT_JSON[..]] {
        let (reader, writer) = std::io::pipe().expect("a pipe");
        drop(reader);
        let out = Command::new(env!("CARGO_BIN_EXE_katoptra"))
            .args(args)
            .current_dir(root())
            .stdout(writer)
            .output()
            .expect("run katoptra");
        let e = stderr(&out);
        assert_eq!(out.status.code(), Some(141), "{args:?}: stderr: {e}");
        assert!(!e.contains("panicked"), "{args:?}: stderr: {e}");
    }
}

/// A stdout that cannot be written (`> /dev/full`: ENOSPC on the first write) is an output
/// error naming standard output, exit code 2, not `println!`'s panic (exit 101); a stderr that
/// cannot be written ends an error run with its exit code 2 as well.
#[cfg(target_os = "linux")]
#[test]
fn a_full_standard_stream_is_an_output_error_not_a_panic() {
    let full = || {
        std::fs::File::options()
            .write(true)
            .open("/dev/full")
            .expect("/dev/full")
    };
    for args in [&["schema"][..], &["check", FIG3][..], &SPOT_JSON[..]] {
        let out = Command::new(env!("CARGO_BIN_EXE_katoptra"))
            .args(args)
            .current_dir(root())
            .stdout(full())
            .output()
            .expect("run katoptra");
        let e = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: stderr: {e}");
        assert!(!e.contains("panicked"), "{args:?}: stderr: {e}");
        assert!(
            e.contains("error: cannot write output: standard output: No space left on device"),
            "{args:?}: stderr: {e}"
        );
    }
    // An input error whose message cannot be written still exits with 2 (101 before).
    let out = Command::new(env!("CARGO_BIN_EXE_katoptra"))
        .args(["check", FIG3, "--set", "camera.stop.f_number=0.1"])
        .current_dir(root())
        .stderr(full())
        .output()
        .expect("run katoptra");
    assert_eq!(out.status.code(), Some(2));
}

/// Under an address-space limit (`ulimit -v`, here 4 GB) a spot, a footprint or a sweep
/// that would exceed it is an input error on the flag or scene value that sized it, with the
/// estimate; before, `spot --rays 1e8` (the documented maximum) aborted with "memory
/// allocation of 3106383712 bytes failed" after 12 s and `footprint --rays 1e8` at once.
/// Runs that fit still run.
#[cfg(target_os = "linux")]
#[test]
fn runs_beyond_the_address_space_limit_are_input_errors() {
    if mem_total_kb() < 5_000_000 {
        eprintln!(
            "skipped: this machine's memory, not the 4 GB address-space limit, is the smaller"
        );
        return;
    }
    let limited = |args: &str| katoptra_under_ulimit(4_000_000, args);
    let limit = "more than the 4.1 GB address-space limit (ulimit -v)";
    for (args, needle) in [
        (
            format!("spot {FIG3} --direction 0,8 --distance-mm 1000 --rays 100000000"),
            "--rays: a spot of 100000000 rays needs about 6.5 GB",
        ),
        (
            format!("footprint {FIG3} --pixel 600,246 --set run.rays=40000000"),
            "run.rays: a footprint of 40000000 rays needs about 4.3 GB",
        ),
        (
            format!(
                "sweep {FIG3} --metric viewpoint_bundle_rms_mm --viewpoint-grid 4096x4096 --pupil-samples 5 -o never.csv"
            ),
            "--viewpoint-grid/--pupil-samples: a sweep point needs about 4.8 GB",
        ),
        (
            format!(
                "--threads 2 sweep {FIG3} --vary camera.stop.f_number=8,11 --metric spot_rms_px --point-dir 0,8 --distance-mm 1000 --rays 40000000 -o never.csv"
            ),
            "--rays: a sweep with 2 grid points at once needs about 5.2 GB",
        ),
    ] {
        let out = limited(&args);
        let e = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{args}: {e}");
        assert!(e.contains(needle) && e.contains(limit), "{args}: {e}");
        assert!(e.contains("1 problem found"), "{args}: {e}");
    }
    assert!(!root().join("never.csv").exists());
    // Within the limit it runs.
    let out = limited(&format!("footprint {FIG3} --pixel 600,246 --rays 1000"));
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
}

/// Under an address-space limit (`ulimit -v`, here 2 GB) a mesh mirror whose BVH build
/// would exceed it is an input error on the scene field that sized it (or on `bench
/// --mesh-segments`), with the estimate, found before the build's peak; before, `check` of
/// the Figure 3 scene tessellated 4096 x 128 aborted under a 4 GB limit (and took 13.5 GB
/// and 104 s without one). A mesh that fits still builds.
#[cfg(target_os = "linux")]
#[test]
fn meshes_beyond_the_address_space_limit_are_input_errors() {
    if mem_total_kb() < 3_000_000 {
        eprintln!(
            "skipped: this machine's memory, not the 2 GB address-space limit, is the smaller"
        );
        return;
    }
    let limited = |args: &str| katoptra_under_ulimit(2_000_000, args);
    let mesh = |az: u32, h: u32| {
        format!(
            "--set mirror.representation=mesh --set mirror.mesh.azimuth_segments={az} --set mirror.mesh.meridional_segments={h}"
        )
    };
    let limit = "more than the 2.0 GB address-space limit (ulimit -v)";
    for (args, needle) in [
        (
            format!("check {FIG3} {}", mesh(2048, 128)),
            "mirror.mesh: the tessellated mesh: building its BVH needs about 5.0 GB of memory (522240 triangles cut into 10357280 BVH leaves",
        ),
        (
            "bench --case trace_mesh --mesh-segments 2048x128".to_string(),
            "--mesh-segments: the trace_mesh case's 2048 x 128 cone: building its BVH needs about 5.0 GB",
        ),
    ] {
        let out = limited(&args);
        let e = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{args}: {e}");
        assert!(e.contains(needle) && e.contains(limit), "{args}: {e}");
        assert!(e.contains("1 problem found"), "{args}: {e}");
        assert!(out.stdout.is_empty(), "{args}");
    }
    // Within the limit it builds.
    let out = limited(&format!("check {FIG3} {}", mesh(512, 64)));
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
}

/// `bench --mesh-segments` beyond what memory holds is an input error, not an allocation
/// failure.
#[test]
fn an_oversized_bench_mesh_is_an_input_error() {
    let out = katoptra(&[
        "bench",
        "--case",
        "trace_mesh",
        "--mesh-segments",
        "100000x100000",
    ]);
    input_error(&out, "--mesh-segments");
    assert!(
        stderr(&out).contains("AZ * H <= 1048576"),
        "{}",
        stderr(&out)
    );
}

/// `bench --render-px` whose films exceed the machine's memory (16384 x 16384 px, two films
/// of 176 bytes a pixel, is 94.5 GB) is an input error before any case runs; without the
/// render case the same flag is not a problem. (On Linux, where the memory is known.)
#[cfg(target_os = "linux")]
#[test]
fn a_bench_render_beyond_the_machines_memory_is_an_input_error() {
    let total_kb = mem_total_kb();
    if total_kb * 1024 > 94_500_000_000 {
        eprintln!("skipped: this machine has {total_kb} kB, enough for the bench's largest render");
        return;
    }
    let out = katoptra(&[
        "--threads",
        "2",
        "bench",
        "--case",
        "render",
        "--render-px",
        "16384",
        "--reps",
        "1",
    ]);
    input_error(
        &out,
        "--render-px: the render case at 16384 x 16384 px needs about 94.5 GB",
    );
    let out = katoptra(&[
        "bench",
        "--case",
        "spot",
        "--render-px",
        "16384",
        "--reps",
        "1",
        "--json",
    ]);
    ok(&out);
}

/// An output that is one of the run's inputs is refused before anything runs, and the input
/// is left as it was: `sweep scene.json -o scene.json` replaced the scene with the sweep's
/// rows, `merge a.csv b.csv -o b.csv` a shard with the merged file, a render into the
/// directory of its environment image `total.png` that image, and `unwarp omni.png -o
/// omni.png` the omni image with its panorama.
#[cfg(unix)]
#[test]
fn an_output_that_is_an_input_is_refused_and_the_input_kept() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let unchanged = |path: &Path, before: &[u8]| {
        assert_eq!(std::fs::read(path).unwrap(), before, "{}", path.display());
    };
    // The scene as the sweep's output, by its own name and through a symbolic link.
    let scene = scene_in(d, |_| {});
    let scene_bytes = std::fs::read(&scene).unwrap();
    let link = d.join("link.json");
    std::os::unix::fs::symlink(&scene, &link).unwrap();
    for out in [&scene, &link] {
        let mut args = small_sweep(out.to_str().unwrap());
        args[1] = scene.to_str().unwrap();
        let e = refused(&katoptra(&args), "--output: ");
        assert!(e.contains("is the scene file"), "{e}");
        unchanged(&scene, &scene_bytes);
    }
    // A shard as the merged file.
    let shard = |i: usize| {
        let path = d.join(format!("shard{i}.csv"));
        let mut args = small_sweep(path.to_str().unwrap());
        let spec = format!("{i}/2");
        args.extend(["--shard", &spec]);
        ok(&katoptra(&args));
        path
    };
    let (a, b) = (shard(0), shard(1));
    let b_bytes = std::fs::read(&b).unwrap();
    let (a, b) = (a.to_str().unwrap(), b.to_str().unwrap());
    let e = refused(&katoptra(&["merge", a, b, "-o", b]), "--output: ");
    assert!(e.contains("is a shard being merged"), "{e}");
    unchanged(Path::new(b), &b_bytes);
    // The scene's environment image among a render's files.
    let mut png = Vec::new();
    image::RgbImage::from_pixel(8, 4, image::Rgb([200, 100, 50]))
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .unwrap();
    std::fs::write(d.join("total.png"), &png).unwrap();
    let scene = scene_in(d, image_environment("total.png"));
    let out = katoptra(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        d.to_str().unwrap(),
        "--width",
        "16",
        "--spp",
        "1",
    ]);
    let e = refused(&out, "total.png");
    assert!(e.contains("is the scene's world.environment.file"), "{e}");
    unchanged(&d.join("total.png"), &png);
    assert!(!d.join(katoptra_output::image_out::EXR_FILE_NAME).exists());
    // The omni image as its own unwarped view.
    let r = d.join("r");
    let r_str = r.to_str().unwrap();
    ok(&katoptra(&[
        "render", FIG3, "-o", r_str, "--width", "64", "--spp", "1",
    ]));
    let omni = r.join("total.png");
    let omni_bytes = std::fs::read(&omni).unwrap();
    let omni = omni.to_str().unwrap();
    let out = katoptra(&["unwarp", omni, "--scene", FIG3, "--panorama", "-o", omni]);
    let e = refused(&out, "is the omni image being unwarped");
    assert!(e.contains("-o: "), "{e}");
    unchanged(Path::new(omni), &omni_bytes);
}

/// `validate` reports a bad flag, an unwritable output directory and a broken scene
/// together, before any study runs: a bad `--seed` hid the others, the scene's problems came
/// from the first study, and `-o /proc/...` failed only after the studies had run.
#[test]
fn validate_reports_every_problem_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, r#"{"camera": 1}"#).unwrap();
    let out = katoptra(&[
        "validate",
        "--quick",
        "--seed",
        "x",
        "-o",
        "/proc/katoptra-test",
        bad.to_str().unwrap(),
        FIG3,
    ]);
    let e = refused(&out, "error: 4 problems found; nothing was written:");
    for needle in [
        "--seed: expected a non-negative integer",
        "-o /proc/katoptra-test: cannot be created",
        "bad.json: camera: expected an object",
        "bad.json: mirror: required field is missing",
    ] {
        assert!(e.contains(needle), "{needle}: {e}");
    }
}

/// A `--plot` file whose directory is missing is refused with the other flags' problems
/// before anything is traced; it was found when the plot was written, after the trace, as
/// "cannot write output".
#[test]
fn a_plot_in_a_missing_directory_is_refused_before_tracing() {
    let dir = tempfile::tempdir().unwrap();
    let plot = dir.path().join("missing").join("spot.svg");
    let plot = plot.to_str().unwrap();
    for args in [
        vec!["spot", FIG3, "--direction", "20,8", "--distance-mm", "1000"],
        vec!["footprint", FIG3, "--pixel", "600,200"],
    ] {
        let mut args = args.clone();
        args.extend(["--seed", "x", "--plot", plot]);
        let e = refused(
            &katoptra(&args),
            "error: 2 problems found; nothing was written:",
        );
        assert!(e.contains("--plot: the directory"), "{args:?}: {e}");
        assert!(e.contains("--seed: expected"), "{args:?}: {e}");
    }
    assert_eq!(listing(dir.path()), Vec::<String>::new());
}
