//! `katoptra sweep` and `katoptra merge` as a user drives them (docs/sweeps.md): input errors
//! before anything runs, shards merged byte for byte, the same bytes for any thread count,
//! and sweeps with closed-form answers.

mod common;
use common::*;

use std::path::Path;
use std::process::Output;

fn path_str(p: &Path) -> String {
    p.display().to_string()
}

const FIG3: &str = "scenes/lin-bajcsy-2001-fig3.json";

/// A small sweep with every metric family and an invalid grid point (sensor closer than f).
fn small_sweep(out: &Path) -> Vec<String> {
    [
        "sweep",
        FIG3,
        "--vary",
        "camera.sensor.distance_mm=5,10.68",
        "--vary",
        "camera.stop.f_number=8:16:3",
        "--metric",
        "spot_rms_px,spot_centroid_x_px,ghost_spot_rms_px,collected_solid_angle_sr,spot_ghost_ratio",
        "--metric",
        "footprint_elevation_spread_deg,footprint_azimuth_spread_deg,footprint_ghost_share",
        "--metric",
        "viewpoint_chief_rms_mm,viewpoint_bundle_rms_mm",
        "--point-dir",
        "20,8",
        "--distance-mm",
        "1000",
        "--pixel",
        "600,120",
        "--pupil-samples",
        "8",
        "--rays",
        "9000",
        "--seed",
        "5",
        "-o",
        &path_str(out),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

fn run_owned(args: &[String]) -> Output {
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    katoptra(&refs)
}

#[test]
fn bad_arguments_exit_2_naming_each_flag_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.csv");
    let o = katoptra(&[
        "sweep",
        FIG3,
        "--vary",
        "camera.stop.f_numbr=8:16:3",
        "--vary",
        "camera.lens_center_from_viewpoint_mm=3:6",
        "--vary",
        "camera.sensor.distance_mm=1:2:0",
        "--vary",
        "camera.stop.f_number=0.2,11",
        "--vary",
        "point.elevation=1,2",
        "--metric",
        "spot_rms_pz",
        "--metric",
        "ghost_spot_rms_px",
        "--shard",
        "3/3",
        "--rays",
        "0",
        "-o",
        &path_str(&out),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    for needle in [
        "--vary camera.stop.f_numbr: unknown scene path (did you mean camera.stop.f_number?)",
        "--vary camera.lens_center_from_viewpoint_mm: malformed range \"3:6\"",
        "--vary camera.sensor.distance_mm: malformed range \"1:2:0\"",
        "--vary camera.stop.f_number: value 0.2:",
        "--vary point.elevation: unknown probe path (did you mean point.elevation_deg?)",
        "--metric spot_rms_pz: unknown metric",
        "did you mean spot_rms_px?",
        "--shard: expected I/N",
        "--rays: expected a positive integer",
        "--point-dir: spot metrics need the world point",
        "nothing was written",
    ] {
        assert!(e.contains(needle), "missing {needle:?} in:\n{e}");
    }
    assert!(!out.exists());
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn output_and_probe_problems_are_input_errors() {
    let dir = tempfile::tempdir().unwrap();
    let o = katoptra(&[
        "sweep",
        FIG3,
        "--metric",
        "footprint_elevation_spread_deg",
        "-o",
        &path_str(&dir.path().join("out.txt")),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("--output: the file name must end in .csv or .json"),
        "{e}"
    );
    assert!(
        e.contains("--pixel: footprint metrics need the sensor point"),
        "{e}"
    );
    let o = katoptra(&[
        "sweep",
        FIG3,
        "--metric",
        "viewpoint_chief_rms_mm",
        "--vary",
        "point.distance_mm=-1,5",
        "-o",
        "/nonexistent-katoptra-dir/out.csv",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("--output: the directory"), "{e}");
    assert!(e.contains("--vary point.distance_mm: must be > 0"), "{e}");
    let o = katoptra(&[
        "sweep",
        "scenes/no-such-scene.json",
        "--metric",
        "viewpoint_chief_rms_mm",
        "-o",
        "x.csv",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("scene file not found"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn an_invalid_grid_point_is_an_error_row_not_a_failure() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.json");
    let o = katoptra(&[
        "sweep",
        FIG3,
        "--vary",
        "camera.sensor.distance_mm=5,10.68",
        "--vary",
        "camera.stop.position=lens,front_focal_plane",
        "--metric",
        "viewpoint_chief_rms_mm,viewpoint_bundle_rms_mm",
        "--pupil-samples",
        "4",
        "-o",
        &path_str(&out),
    ]);
    ok(&o);
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 4);
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r["index"], k);
    }
    // Row-major: the first --vary varies slowest.
    assert_eq!(rows[1]["camera.sensor.distance_mm"], 5.0);
    assert_eq!(rows[1]["camera.stop.position"], "front_focal_plane");
    for r in &rows[..2] {
        assert!(
            r["error"].as_str().unwrap().contains("no real image forms"),
            "{r}"
        );
        assert!(r["viewpoint_chief_rms_mm"].is_null());
    }
    // Stop at the lens: the pupil is 6 mm below the tip and the chief rays reflect.
    assert!(
        rows[2]["error"].is_null() && rows[2]["viewpoint_chief_rms_mm"].as_f64().unwrap() > 0.1
    );
    // Stop at the front focal plane of Fig. 3: the pupil is at the tip, every chief ray meets
    // it; the chief metric is empty with the reason, the bundle metric is defined.
    assert!(rows[3]["viewpoint_chief_rms_mm"].is_null());
    assert!(
        rows[3]["notes"]
            .as_str()
            .unwrap()
            .contains("0 of the chief rays"),
        "{}",
        rows[3]
    );
    assert!(rows[3]["viewpoint_bundle_rms_mm"].as_f64().unwrap() > 0.0);
    assert_eq!(v["sweep"]["grid"]["points"], 4);
    assert!(v["shard"].is_null());
}

#[test]
fn shards_merge_into_exactly_the_unsharded_output() {
    let dir = tempfile::tempdir().unwrap();
    for ext in ["csv", "json"] {
        let whole = dir.path().join(format!("whole.{ext}"));
        ok(&run_owned(&small_sweep(&whole)));
        let mut parts = Vec::new();
        for i in 0..3 {
            let part = dir.path().join(format!("part-{i}.{ext}"));
            let mut args = small_sweep(&part);
            args.extend(["--shard".to_string(), format!("{i}/3")]);
            ok(&run_owned(&args));
            parts.push(path_str(&part));
        }
        let merged = dir.path().join(format!("merged.{ext}"));
        // Shards given in any order.
        let o = katoptra(&[
            "merge",
            &parts[2],
            &parts[0],
            &parts[1],
            "-o",
            &path_str(&merged),
        ]);
        ok(&o);
        let (a, b) = (
            std::fs::read(&whole).unwrap(),
            std::fs::read(&merged).unwrap(),
        );
        assert!(
            a == b,
            "{ext}: merged output differs from the unsharded run"
        );
        let text = String::from_utf8(a).unwrap();
        assert!(
            text.contains("no real image forms"),
            "the error rows are part of the test"
        );

        // A missing shard or a duplicated one: exit 2, nothing written.
        let bad = dir.path().join(format!("bad.{ext}"));
        let o = katoptra(&["merge", &parts[0], &parts[2], "-o", &path_str(&bad)]);
        assert_eq!(o.status.code(), Some(2));
        assert!(
            stderr(&o).contains("missing 2 of 6 grid points: 1, 4 (no file for shard 1/3)"),
            "{}",
            stderr(&o)
        );
        let o = katoptra(&[
            "merge",
            &parts[0],
            &parts[1],
            &parts[2],
            &parts[1],
            "-o",
            &path_str(&bad),
        ]);
        assert_eq!(o.status.code(), Some(2));
        assert!(
            stderr(&o).contains("grid point 1 is in more than one file"),
            "{}",
            stderr(&o)
        );
        assert!(!bad.exists());
    }
    // Shards of another sweep (another seed) are refused, naming what differs.
    let other = dir.path().join("other.csv");
    let mut args = small_sweep(&other);
    let k = args.iter().position(|a| a == "--seed").unwrap();
    args[k + 1] = "6".into();
    args.extend(["--shard".to_string(), "1/3".to_string()]);
    ok(&run_owned(&args));
    let bad = dir.path().join("bad.csv");
    let p0 = path_str(&dir.path().join("part-0.csv"));
    let p2 = path_str(&dir.path().join("part-2.csv"));
    let o = katoptra(&["merge", &p0, &path_str(&other), &p2, "-o", &path_str(&bad)]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("not from the same sweep") && e.contains("command") && e.contains("seed"),
        "{e}"
    );
    // A shard that cannot be read does not hide the other sweep's shard, and the points it
    // may hold are not called missing.
    let absent = path_str(&dir.path().join("absent.csv"));
    let o = katoptra(&[
        "merge",
        &p0,
        &absent,
        &path_str(&other),
        "-o",
        &path_str(&bad),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains(&format!("{absent}: cannot read"))
            && e.contains("not from the same sweep")
            && !e.contains("missing"),
        "{e}"
    );
    // CSV shards into a JSON file: refused.
    let o = katoptra(&["merge", &p0, "-o", &path_str(&dir.path().join("x.json"))]);
    assert_eq!(o.status.code(), Some(2));
    assert!(!bad.exists() && !dir.path().join("x.json").exists());
}

#[test]
fn the_same_sweep_gives_the_same_bytes_for_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    for ext in ["csv", "json"] {
        let mut outputs = Vec::new();
        for threads in ["1", "2", "3"] {
            let out = dir.path().join(format!("t{threads}.{ext}"));
            let mut args = vec!["--threads".to_string(), threads.to_string()];
            // More rays than one chunk (8192), so the traces themselves run in parallel.
            args.extend(small_sweep(&out));
            ok(&run_owned(&args));
            outputs.push(std::fs::read(&out).unwrap());
        }
        assert!(
            outputs[0] == outputs[1] && outputs[1] == outputs[2],
            "{ext}"
        );
    }
}

#[test]
fn csv_rows_have_every_column_and_finite_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.csv");
    ok(&run_owned(&small_sweep(&out)));
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines().skip_while(|l| l.starts_with('#'));
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        &header[..4],
        [
            "index",
            "seed",
            "camera.sensor.distance_mm",
            "camera.stop.f_number"
        ]
    );
    assert_eq!(&header[header.len() - 2..], ["error", "notes"]);
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 6);
    let rms = header.iter().position(|h| *h == "spot_rms_px").unwrap();
    for (k, row) in rows.iter().enumerate() {
        assert!(row.starts_with(&format!("{k},")), "{row}");
        assert!(!row.contains("NaN") && !row.contains("inf"), "{row}");
        if k >= 3 {
            // Valid scenes: the leading cells parse as numbers.
            let cells: Vec<&str> = row.split(',').collect();
            let v: f64 = cells[rms].parse().unwrap();
            assert!(v > 0.0);
        }
    }
}

/// Spot RMS of a defocused point seen in a plane mirror is exactly proportional to 1/N: the
/// bundle from the point's mirror image through the stop (at the lens, radius f / 2N)
/// converges at its image at s' = s_o f / (s_o - f) and is cut by the sensor at s_i in a
/// uniform disk of radius R = (f / 2N)(s_i / s' - 1) (parallel planes: similar triangles).
/// In pixels (pitches p_x, p_y) that is an ellipse with RMS sqrt((R/p_x)^2 + (R/p_y)^2) / 2,
/// centred on the chief ray through the lens centre.
#[test]
fn spot_rms_scales_as_one_over_the_f_number_behind_a_plane_mirror() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("f.json");
    let o = katoptra(&[
        "sweep",
        FIG3,
        "--set",
        "mirror.kind=plane",
        "--set",
        "mirror.distance_mm=20",
        "--set",
        "mirror.rim_radius_mm=60",
        "--vary",
        "camera.stop.f_number=4,8,16",
        "--metric",
        "spot_rms_px,spot_centroid_x_px,spot_centroid_y_px,spot_centroid_se_x_px,spot_centroid_se_y_px,ghost_spot_rays",
        "--point-dir",
        "0,85",
        "--distance-mm",
        "1000",
        "--rays",
        "20000",
        "-o",
        &path_str(&out),
    ]);
    ok(&o);
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let (f, s_i, e, px, py) = (6.0_f64, 10.68_f64, 6.0_f64, 0.011_f64, 0.013_f64);
    let el = 85.0_f64.to_radians();
    let (x, z) = (1000.0 * el.cos(), -1000.0 * el.sin());
    // The point's image in the mirror plane z = 20, seen from the lens centre at z = -e.
    let z_image = 2.0 * 20.0 - z;
    let s_o = z_image + e;
    let s_prime = s_o * f / (s_o - f);
    let cx = (768.0 - 1.0) / 2.0;
    let cy = (493.0 - 1.0) / 2.0;
    let centroid_x = cx + s_i * x / s_o / px;
    let mut rms_times_n = Vec::new();
    for (row, n) in v["rows"].as_array().unwrap().iter().zip([4.0, 8.0, 16.0]) {
        let r_mm = f / (2.0 * n) * (s_i / s_prime - 1.0);
        let expected = ((r_mm / px).powi(2) + (r_mm / py).powi(2)).sqrt() / 2.0;
        let rms = row["spot_rms_px"].as_f64().unwrap();
        assert!(
            (rms / expected - 1.0).abs() < 0.01,
            "f/{n}: rms {rms} px, closed form {expected} px"
        );
        let se = row["spot_centroid_se_x_px"].as_f64().unwrap();
        let cxm = row["spot_centroid_x_px"].as_f64().unwrap();
        assert!(
            (cxm - centroid_x).abs() < 5.0 * se + 1e-3,
            "f/{n}: centroid x {cxm}, expected {centroid_x} (se {se})"
        );
        let se_y = row["spot_centroid_se_y_px"].as_f64().unwrap();
        let cym = row["spot_centroid_y_px"].as_f64().unwrap();
        assert!(
            (cym - cy).abs() < 5.0 * se_y + 1e-3,
            "f/{n}: centroid y {cym}, expected {cy} (se {se_y})"
        );
        assert_eq!(row["ghost_spot_rays"], 0.0);
        rms_times_n.push(rms * n);
    }
    for w in rms_times_n.windows(2) {
        assert!(
            (w[0] / w[1] - 1.0).abs() < 0.01,
            "RMS x N not constant: {rms_times_n:?}"
        );
    }
}

/// Fig. 3's rig with the stop at the lens and the lens centre (the entrance pupil) a distance
/// e below the cone's tip: every world-side chief ray passes through the circle of radius
/// e sin 2b at z = -e cos 2b, and the least-squares point and RMS distance of the 9x7 grid's
/// chief rays have the closed form of docs/sweeps.md#viewpoint-metrics (derived in
/// crates/analysis/src/viewpoint.rs), with each ray's elevation 2b - 90 deg - theta from the
/// pixel's field angle theta = atan(|offset| / s_i).
#[test]
fn chief_ray_viewpoint_spread_follows_the_circle_locus_while_the_pupil_moves() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("vp.json");
    let o = katoptra(&[
        "sweep",
        FIG3,
        "--vary",
        "camera.lens_center_from_viewpoint_mm=3:9:3",
        "--metric",
        "viewpoint_chief_rms_mm,viewpoint_chief_x_mm,viewpoint_chief_y_mm,viewpoint_chief_z_mm,viewpoint_chief_rays,viewpoint_chief_parallel_spread_deg",
        "-o",
        &path_str(&out),
    ]);
    ok(&o);
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let beta = (106.6_f64 / 2.0).to_radians();
    let (w, h, px, py, s_i): (f64, f64, f64, f64, f64) = (768.0, 493.0, 0.011, 0.013, 10.68);
    let (cx, cy) = ((w - 1.0) / 2.0, (h - 1.0) / 2.0);
    let mut eps = Vec::new();
    for j in 0..7 {
        for i in 0..9 {
            let x = -0.5 + (i as f64 + 0.5) * w / 9.0;
            let y = -0.5 + (j as f64 + 0.5) * h / 7.0;
            let r = ((x - cx) * px).hypot((y - cy) * py);
            if r > 0.0 {
                // The centre pixel's chief ray meets the tip and is absorbed.
                let theta = (r / s_i).atan();
                eps.push(2.0 * beta - std::f64::consts::FRAC_PI_2 - theta);
            }
        }
    }
    let (ssc, scc, sss) = eps.iter().fold((0.0, 0.0, 0.0), |(a, b, c), e: &f64| {
        (
            a + e.sin() * e.cos(),
            b + e.cos() * e.cos(),
            c + e.sin() * e.sin(),
        )
    });
    let k = eps.len() as f64;
    for (row, e) in v["rows"].as_array().unwrap().iter().zip([3.0, 6.0, 9.0]) {
        let rho = e * (2.0 * beta).sin();
        let z0 = -e * (2.0 * beta).cos();
        let rms = rho * ((sss - ssc * ssc / scc) / k).sqrt();
        let z_star = z0 - rho * ssc / scc;
        let got = row["viewpoint_chief_rms_mm"].as_f64().unwrap();
        assert!(
            (got / rms - 1.0).abs() < 1e-7,
            "e = {e}: rms {got}, closed form {rms}"
        );
        let gz = row["viewpoint_chief_z_mm"].as_f64().unwrap();
        assert!(
            (gz - z_star).abs() < 1e-7 * e,
            "e = {e}: z {gz}, closed form {z_star}"
        );
        assert!(row["viewpoint_chief_x_mm"].as_f64().unwrap().abs() < 1e-9);
        assert!(row["viewpoint_chief_y_mm"].as_f64().unwrap().abs() < 1e-9);
        assert_eq!(row["viewpoint_chief_rays"], 62.0);
        assert!(row["viewpoint_chief_parallel_spread_deg"].is_null());
    }
}

#[test]
fn parallel_world_rays_report_their_direction_spread() {
    // An orthographic camera (stop at the back focal plane) looking into a plane mirror:
    // the world-side chief rays are parallel, so there is no finite viewpoint. (The lens is
    // widened so that no grid pixel's chief ray is vignetted.)
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("p.csv");
    ok(&katoptra(&[
        "sweep",
        FIG3,
        "--set",
        "mirror.kind=plane",
        "--set",
        "mirror.distance_mm=20",
        "--set",
        "mirror.rim_radius_mm=60",
        "--set",
        "camera.stop.position=back_focal_plane",
        "--set",
        "camera.stop.radius_mm=0.2",
        "--set",
        "camera.lens.clear_radius_mm=10",
        "--metric",
        "viewpoint_chief_rms_mm,viewpoint_chief_parallel_spread_deg,viewpoint_chief_rays",
        "-o",
        &path_str(&out),
    ]));
    let text = std::fs::read_to_string(&out).unwrap();
    let row = text.lines().last().unwrap();
    let cells: Vec<&str> = row.split(',').collect();
    assert_eq!(cells[2], "", "{row}");
    let spread: f64 = cells[3].parse().unwrap();
    assert!(spread < 1e-6, "{row}");
    assert_eq!(cells[4], "63");
    assert!(row.contains("parallel"), "{row}");
}

#[test]
fn a_rows_seed_reproduces_its_spot_with_katoptra_spot() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.json");
    ok(&katoptra(&[
        "sweep",
        FIG3,
        "--vary",
        "camera.stop.f_number=8,16",
        "--metric",
        "spot_rms_px",
        "--point-dir",
        "0,8",
        "--distance-mm",
        "1000",
        "--rays",
        "3000",
        "-o",
        &path_str(&out),
    ]));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let row = &v["rows"][1];
    let seed = row["seed"].as_u64().unwrap().to_string();
    let spot = katoptra(&[
        "spot",
        FIG3,
        "--direction",
        "0,8",
        "--distance-mm",
        "1000",
        "--rays",
        "3000",
        "--seed",
        &seed,
        "--set",
        "camera.stop.f_number=16",
        "--json",
    ]);
    ok(&spot);
    let s: serde_json::Value = serde_json::from_slice(&spot.stdout).unwrap();
    assert_eq!(s["classes"]["direct"]["rms_px"], row["spot_rms_px"]);
}

/// docs/sweeps.md's example, run as written (`-o` into a temporary folder): the CSV it writes
/// is the one the page shows, byte for byte (a sweep depends on its command and seed only).
/// Byte-identical holds on one platform (docs/reliability.md, "Where results stop being
/// bit-identical"); the page was made on x86-64 Linux.
#[test]
#[cfg_attr(
    not(all(target_arch = "x86_64", target_os = "linux")),
    ignore = "the page's CSV was made on x86-64 Linux; another libm may change last bits"
)]
fn the_docs_example_writes_the_csv_the_docs_show() {
    let doc = std::fs::read_to_string(root().join("docs/sweeps.md")).unwrap();
    let block = doc
        .split("```console\n$ katoptra sweep ")
        .nth(1)
        .and_then(|b| b.split("```").next())
        .expect("docs/sweeps.md has a console example of katoptra sweep");
    let (command, shown) = block
        .split_once("$ cat ")
        .expect("the example shows the CSV");
    let (file, shown) = shown.split_once('\n').unwrap();
    let mut args = vec!["sweep".to_string()];
    args.extend(
        command
            .replace("\\\n", " ")
            .split_whitespace()
            .map(String::from),
    );
    let dir = tempfile::tempdir().unwrap();
    let out_at = args
        .iter()
        .position(|a| a == "-o")
        .expect("the example has -o")
        + 1;
    assert_eq!(args[out_at], file, "the example cats the file it writes");
    args[out_at] = path_str(&dir.path().join(file));
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    ok(&katoptra(&refs));
    let written = std::fs::read_to_string(dir.path().join(file)).unwrap();
    assert_eq!(
        written, shown,
        "docs/sweeps.md shows a different CSV from what its command writes now"
    );
}

/// A five-point sweep (f/8 to f/16) split into three shards: the unsharded file and the
/// shards' paths. Shard 1 holds the points 1 and 4.
fn five_point_shards(dir: &Path, ext: &str, extra: &[&str]) -> (String, Vec<String>) {
    let run = |out: &Path, shard: Option<usize>| {
        let mut args: Vec<String> = [
            "sweep",
            FIG3,
            "--vary",
            "camera.stop.f_number=8:16:5",
            "--metric",
            "spot_rms_px",
            "--point-dir",
            "0,8",
            "--distance-mm",
            "1000",
            "--rays",
            "200",
            "-o",
            &path_str(out),
        ]
        .iter()
        .chain(extra)
        .map(|s| s.to_string())
        .collect();
        if let Some(i) = shard {
            args.extend(["--shard".to_string(), format!("{i}/3")]);
        }
        ok(&run_owned(&args));
        path_str(out)
    };
    let whole = run(&dir.join(format!("whole.{ext}")), None);
    let parts = (0..3)
        .map(|i| run(&dir.join(format!("s{i}.{ext}")), Some(i)))
        .collect();
    (whole, parts)
}

/// Merges `parts` (damaged as `what` says) into `out`: exit code 2, each of `needles` on
/// stderr, nothing written.
fn merge_refused(what: &str, parts: &[&str], out: &Path, needles: &[&str]) {
    let mut args = vec!["merge"];
    args.extend(parts);
    let out_s = path_str(out);
    args.extend(["-o", &out_s]);
    let o = katoptra(&args);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{what}: {e}");
    for n in needles {
        assert!(e.contains(n), "{what}: stderr does not say {n:?}: {e}");
    }
    assert!(!out.exists(), "{what}: {out_s} was written");
}

#[test]
fn damaged_shard_rows_are_refused_naming_the_file_the_row_and_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let out_csv = dir.path().join("merged.csv");
    let (whole, s) = five_point_shards(dir.path(), "csv", &["--seed", "3"]);
    // What the unsharded run wrote for point 4: the expectation for seed and axis value.
    let whole_text = std::fs::read_to_string(&whole).unwrap();
    let row4: Vec<&str> = whole_text
        .lines()
        .find(|l| l.starts_with("4,"))
        .unwrap()
        .split(',')
        .collect();
    let (seed4, f4) = (row4[1].to_string(), row4[2].to_string());
    assert_eq!(f4, "16");
    let shard1 = std::fs::read_to_string(&s[1]).unwrap();
    let bad = path_str(&dir.path().join("x1.csv"));
    // Shard 1's text with its last line (line 13, point 4) made of `cells`.
    let with_row4 = |cells: &[&str]| {
        let (head, _) = shard1.trim_end().rsplit_once('\n').unwrap();
        format!("{head}\n{}\n", cells.join(","))
    };
    let edit = |k: usize, v: &str| {
        let mut c = row4.clone();
        c[k] = v;
        with_row4(&c)
    };
    let mut extra = row4.clone();
    extra.push("");
    let cases: Vec<(&str, String, Vec<String>)> = vec![
        (
            "truncated",
            shard1[..shard1.len() - 30].to_string(),
            vec!["x1.csv: line 13: ".into(), "truncated".into()],
        ),
        (
            "an extra column",
            with_row4(&extra),
            vec!["x1.csv: line 13 (index 4): 7 cells, but the sweep writes 6".into()],
        ),
        (
            "a NaN metric",
            edit(3, "NaN"),
            vec!["x1.csv: line 13 (index 4): spot_rms_px is \"NaN\"".into()],
        ),
        (
            "an infinite metric",
            edit(3, "inf"),
            vec!["x1.csv: line 13 (index 4): spot_rms_px is \"inf\"".into()],
        ),
        (
            "a wrong seed",
            edit(1, "12345"),
            vec![format!(
                "x1.csv: line 13 (index 4): seed is 12345, but grid point 4's seed is {seed4}"
            )],
        ),
        (
            "a wrong axis value",
            edit(2, "17"),
            vec!["x1.csv: line 13 (index 4): camera.stop.f_number is \"17\", but grid point 4 has \"16\"".into()],
        ),
    ];
    for (what, text, needles) in &cases {
        std::fs::write(&bad, text).unwrap();
        let needles: Vec<&str> = needles.iter().map(String::as_str).collect();
        merge_refused(
            &format!("a CSV shard with {what}"),
            &[&s[0], &bad, &s[2]],
            &out_csv,
            &needles,
        );
    }
    // Every problem at once: two damaged rows of one file and a damaged row of another (a
    // number with a leading zero: the same value, not the text the sweep writes).
    let mut two = row4.clone();
    two[3] = "NaN";
    std::fs::write(&bad, with_row4(&two).replacen(",10,", ",11,", 1)).unwrap();
    let bad2 = path_str(&dir.path().join("x2.csv"));
    let shard2 = std::fs::read_to_string(&s[2]).unwrap();
    let rms2 = shard2.lines().last().unwrap().split(',').nth(3).unwrap();
    std::fs::write(
        &bad2,
        shard2.replace(&format!(",{rms2},"), &format!(",0{rms2},")),
    )
    .unwrap();
    merge_refused(
        "two CSV shards with three damaged rows",
        &[&s[0], &bad, &bad2],
        &out_csv,
        &[
            "x1.csv: line 12 (index 1): camera.stop.f_number is \"11\", but grid point 1 has \"10\"",
            "x1.csv: line 13 (index 4): spot_rms_px is \"NaN\"",
            &format!(
                "x2.csv: line 12 (index 2): spot_rms_px is \"0{rms2}\", but katoptra sweep writes it \"{rms2}\""
            ),
        ],
    );

    // JSON: row 4 is shard 1's rows[1].
    let jdir = dir.path().join("json");
    std::fs::create_dir(&jdir).unwrap();
    let out_json = jdir.join("merged.json");
    let (whole, s) = five_point_shards(&jdir, "json", &["--seed", "3"]);
    let whole_v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&whole).unwrap()).unwrap();
    let r4 = &whole_v["rows"][4];
    let rms = serde_json::to_string(&r4["spot_rms_px"]).unwrap();
    let seed4 = r4["seed"].to_string();
    let shard1 = std::fs::read_to_string(&s[1]).unwrap();
    let row4 = shard1
        .lines()
        .find(|l| l.contains("{\"index\":4,"))
        .unwrap()
        .trim();
    assert!(row4.contains(&format!(",\"spot_rms_px\":{rms},")));
    let bad = path_str(&jdir.join("x1.json"));
    let edit = |from: &str, to: &str| shard1.replace(row4, &row4.replacen(from, to, 1));
    let rms_cell = format!("\"spot_rms_px\":{rms}");
    let cases: Vec<(&str, String, Vec<String>)> = vec![
        (
            "truncated",
            shard1[..shard1.len() - 30].to_string(),
            vec!["x1.json: invalid sweep JSON".into()],
        ),
        (
            "a missing metric",
            edit(&format!(",{rms_cell}"), ""),
            vec!["x1.json: rows[1]: no \"spot_rms_px\" key".into()],
        ),
        (
            "a string metric",
            edit(&rms_cell, "\"spot_rms_px\":\"abc\""),
            vec!["x1.json: rows[1]: spot_rms_px is \"abc\"".into()],
        ),
        (
            "an out-of-range metric",
            edit(&rms_cell, "\"spot_rms_px\":1e999"),
            vec!["x1.json: rows[1]: spot_rms_px is 1e999".into()],
        ),
        (
            "a wrong seed",
            edit(&format!("\"seed\":{seed4}"), "\"seed\":1"),
            vec![format!(
                "x1.json: rows[1]: seed is 1, but grid point 4's seed is {seed4}"
            )],
        ),
        (
            "a wrong axis value",
            edit(
                "\"camera.stop.f_number\":16.0",
                "\"camera.stop.f_number\":17.0",
            ),
            vec![
                "x1.json: rows[1]: camera.stop.f_number is 17.0, but grid point 4 has 16.0".into(),
            ],
        ),
    ];
    for (what, text, needles) in &cases {
        assert_ne!(text, &shard1, "{what}: the edit applies");
        std::fs::write(&bad, text).unwrap();
        let needles: Vec<&str> = needles.iter().map(String::as_str).collect();
        merge_refused(
            &format!("a JSON shard with {what}"),
            &[&s[0], &bad, &s[2]],
            &out_json,
            &needles,
        );
    }

    // What the sweep writes is still taken: without --seed and with run.seed varied, a
    // row's seed comes from its own scene's run.seed, and the shards merge byte for byte.
    for ext in ["csv", "json"] {
        let sdir = dir.path().join(format!("run-seed-{ext}"));
        std::fs::create_dir(&sdir).unwrap();
        let (whole, s) = five_point_shards(&sdir, ext, &["--vary", "run.seed=1,2"]);
        let merged = sdir.join(format!("merged.{ext}"));
        ok(&katoptra(&[
            "merge",
            &s[0],
            &s[1],
            &s[2],
            "-o",
            &path_str(&merged),
        ]));
        assert!(
            std::fs::read(&whole).unwrap() == std::fs::read(&merged).unwrap(),
            "{ext}"
        );
    }
}

#[test]
fn a_points_count_that_disagrees_with_the_grid_is_refused_before_anything_is_built() {
    let dir = tempfile::tempdir().unwrap();
    for ext in ["csv", "json"] {
        let (_, s) = five_point_shards(dir.path(), ext, &[]);
        let out = dir.path().join(format!("merged.{ext}"));
        let rewrite = |name: &str, from: &str, to: &str| -> Vec<String> {
            s.iter()
                .enumerate()
                .map(|(i, p)| {
                    let text = std::fs::read_to_string(p).unwrap();
                    assert!(text.contains(from), "{p} has {from:?}");
                    let q = path_str(&dir.path().join(format!("{name}{i}.{ext}")));
                    std::fs::write(&q, text.replace(from, to)).unwrap();
                    q
                })
                .collect()
        };
        let (points, template) = match ext {
            "csv" => ("# points: 5\n", "# points: {}\n"),
            _ => ("\"points\": 5,", "\"points\": {},"),
        };
        // 2^64 - 1 points in every shard (merge used to abort sizing its work by them:
        // "memory allocation of 4294967296 bytes failed", exit 134), and fewer points than
        // the grid has.
        for n in ["18446744073709551615", "4"] {
            let p = rewrite(&format!("p{n}-"), points, &template.replace("{}", n));
            let refs: Vec<&str> = p.iter().map(String::as_str).collect();
            let says = match ext {
                "csv" => {
                    format!("the '# points:' line says {n}, but the '# grid:' line's axes make")
                }
                _ => format!("sweep.grid.points is {n}, but"),
            };
            let needles: Vec<String> = p.iter().map(|q| format!("{q}: {says}")).collect();
            let needles: Vec<&str> = needles.iter().map(String::as_str).collect();
            merge_refused(
                &format!("{ext} shards of {n} points"),
                &refs,
                &out,
                &needles,
            );
        }
    }
    // A header whose points and grid agree but exceed the sweep's own limit of 1e8 points.
    let text = std::fs::read_to_string(dir.path().join("s0.csv")).unwrap();
    let big = text
        .replace("# points: 5\n", "# points: 200000000\n")
        .replace(
            "camera.stop.f_number=8:16:5 (5 values)",
            "camera.stop.f_number=8:16:20000 (20000 values) x mirror.k=0:1:10000 (10000 values)",
        );
    let q = path_str(&dir.path().join("big.csv"));
    std::fs::write(&q, big).unwrap();
    merge_refused(
        "a CSV header of 2e8 points",
        &[&q],
        &dir.path().join("merged.csv"),
        &[&format!(
            "{q}: the '# grid:' line: --vary: the grid has more than 100000000 points"
        )],
    );
}

const DISK: &str = r#"{"shape":"disk","z_mm":100,"radius_mm":5}"#;

/// The JSON rows of a sweep file.
fn json_rows(path: &Path) -> Vec<serde_json::Value> {
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
    v["rows"].as_array().unwrap().clone()
}

/// Each grid point applies the axes first to last, so an axis's values are checked against
/// the scene the earlier axes make: a field of an occluder that the first axis adds is
/// accepted (it was refused as "occluders has 0 elements"), and what is wrong is still all
/// reported, once each.
#[test]
fn an_axis_is_checked_against_the_scene_the_earlier_axes_make() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.json");
    let disk = format!("occluders[0]={DISK}");
    let probe = [
        "--point-dir",
        "0,0",
        "--distance-mm",
        "1000",
        "--rays",
        "500",
    ];
    let sweep = |vary: &[&str], out: &Path| {
        let mut args = vec!["sweep", FIG3, "--metric", "spot_rms_px"];
        args.extend(probe);
        for v in vary {
            args.extend(["--vary", v]);
        }
        let out = path_str(out);
        args.extend(["-o", &out]);
        katoptra(&args)
    };
    ok(&sweep(&[&disk, "occluders[0].radius_mm=1:5:2"], &out));
    let rows = json_rows(&out);
    assert_eq!(rows.len(), 2);
    for (r, radius) in rows.iter().zip([1.0, 5.0]) {
        assert_eq!(r["occluders[0].radius_mm"], radius);
        assert!(r["error"].is_null(), "{r}");
        assert!(r["spot_rms_px"].as_f64().unwrap() > 0.0, "{r}");
    }

    let bad = dir.path().join("bad.json");
    let o = sweep(
        &[
            &disk,
            "occluders[0].radius_mm=-1,-2,2",
            "occluders[1].radius_mm=3",
            "occluders[0].z_min_mm=1,2",
        ],
        &bad,
    );
    let e = refused(&o, "--vary occluders[0].radius_mm: value -1:");
    for needle in [
        "--vary occluders[0].radius_mm: value -2:",
        "--vary occluders[1].radius_mm: value 3: occluders has 1 element; there is no element 1",
        "--vary occluders[0].z_min_mm: unknown scene path",
    ] {
        assert!(e.contains(needle), "missing {needle:?} in:\n{e}");
    }
    assert_eq!(
        e.matches("occluders[0].z_min_mm: unknown").count(),
        1,
        "{e}"
    );
    assert!(!e.contains("value 2:"), "{e}");
    assert!(!bad.exists());

    // Where only some points reject a value, the message says which earlier values lead there.
    let both = format!("occluders=[],[{DISK}]");
    let o = sweep(&[&both, "occluders[0].radius_mm=1,2"], &bad);
    let e = refused(
        &o,
        "--vary occluders[0].radius_mm: value 1: occluders has 0 elements; there is no element 0 (where --vary occluders=[])",
    );
    assert!(e.contains("value 2:"), "{e}");
    assert!(!bad.exists());
}

/// A later axis that replaces or removes an earlier one's field would label rows with values
/// not in effect (focus 100 and 200 were the same rig, sensor distance 9 or 10): refused,
/// naming both axes and why, all at once; the other order of a field and the object holding
/// it is fine (above).
#[test]
fn an_axis_that_a_later_axis_undoes_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.csv");
    let disk = format!("occluders[0]={DISK}");
    let o = katoptra(&[
        "sweep",
        FIG3,
        "--vary",
        "camera.focus_distance_mm=100,200",
        "--vary",
        "camera.sensor.distance_mm=9,10",
        "--vary",
        "camera.stop.offset_mm=1,2",
        "--vary",
        "camera.stop.position=lens,offset",
        "--vary",
        "occluders[0].radius_mm=1,2",
        "--vary",
        &disk,
        "--metric",
        "spot_rms_px",
        "--point-dir",
        "0,0",
        "--distance-mm",
        "1000",
        "--rays",
        "500",
        "-o",
        &path_str(&out),
    ]);
    let e = refused(
        &o,
        "--vary camera.focus_distance_mm: removed by the later --vary camera.sensor.distance_mm at every grid point (setting camera.sensor.distance_mm removes camera.focus_distance_mm), so the camera.focus_distance_mm values would not be in effect; the two are exclusive: vary one of them",
    );
    for needle in [
        "--vary camera.stop.offset_mm: removed by the later --vary camera.stop.position where it is lens (setting camera.stop.position=lens removes camera.stop.offset_mm), so the camera.stop.offset_mm values would not be in effect; give --vary camera.stop.position first",
        "--vary occluders[0].radius_mm: replaced by the later --vary occluders[0], which sets all of occluders[0] at every grid point",
        "give --vary occluders[0] first",
    ] {
        assert!(e.contains(needle), "missing {needle:?} in:\n{e}");
    }
    assert!(!out.exists());
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

/// `--set` is applied before the axes, so an axis that removes a `--set` value's exclusive
/// partner (or replaces it) is in effect at every point and labels the rows truly: allowed,
/// with a warning that the `--set` value is not.
#[test]
fn a_set_value_that_an_axis_removes_is_a_warning_and_the_axis_is_in_effect() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.json");
    let o = katoptra(&[
        "sweep",
        FIG3,
        "--set",
        "camera.stop.radius_mm=0.2",
        "--vary",
        "camera.stop.f_number=8,16",
        "--metric",
        "spot_rms_px",
        "--point-dir",
        "0,0",
        "--distance-mm",
        "1000",
        "--rays",
        "2000",
        "-o",
        &path_str(&out),
    ]);
    ok(&o);
    assert!(
        stderr(&o).contains(
            "warning: --set camera.stop.radius_mm: removed by --vary camera.stop.f_number at every grid point (setting camera.stop.f_number removes camera.stop.radius_mm); the --vary values are in effect there"
        ),
        "{}",
        stderr(&o)
    );
    let rows = json_rows(&out);
    let rms: Vec<f64> = rows
        .iter()
        .map(|r| r["spot_rms_px"].as_f64().unwrap())
        .collect();
    // The blur of a defocused point is about proportional to 1/N: the f-number is in effect.
    assert!((rms[0] / rms[1] - 2.0).abs() < 0.2, "{rms:?}");
}
