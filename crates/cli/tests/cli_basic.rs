//! The CLI as a user drives it: machine-readable names that later checks read, and bad input
//! reported all at once with exit code 2 and no output written.

mod common;
use common::*;

const FIG3: &str = "scenes/lin-bajcsy-2001-fig3.json";

#[test]
fn spot_json_has_the_documented_names() {
    let out = katoptra(&[
        "spot",
        FIG3,
        "--direction",
        "30,8",
        "--distance-mm",
        "1000",
        "--rays",
        "20000",
        "--seed",
        "3",
        "--set",
        "camera.focus_distance_mm=1006",
        "--json",
    ]);
    let v = json(&out);
    assert_eq!(v["world_point_mm"].as_array().unwrap().len(), 3);
    assert_eq!(v["rays_traced"], 20000);
    let direct = &v["classes"]["direct"];
    for key in [
        "rays",
        "solid_angle_sr",
        "centroid_px",
        "rms_px",
        "radial_rms_px",
        "tangential_rms_px",
    ] {
        assert!(!direct[key].is_null(), "classes.direct.{key} is null");
    }
    assert!(direct["rays"].as_u64().unwrap() > 10_000);
    // No opposite-side or unreflected paths here: the classes are present with null stats.
    for class in ["ghost", "unreflected"] {
        assert_eq!(v["classes"][class]["rays"], 0);
        assert!(v["classes"][class]["centroid_px"].is_null());
        assert!(v["classes"][class]["rms_px"].is_null());
    }
}

#[test]
fn point_mm_equals_direction_and_distance() {
    let a = json(&katoptra(&[
        "spot",
        FIG3,
        "--direction",
        "0,8",
        "--distance-mm",
        "1000",
        "--rays",
        "5000",
        "--json",
    ]));
    let p: Vec<f64> = a["world_point_mm"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let arg = format!("{},{},{}", p[0], p[1], p[2]);
    let b = json(&katoptra(&[
        "spot",
        FIG3,
        "--point-mm",
        &arg,
        "--rays",
        "5000",
        "--json",
    ]));
    assert_eq!(a["classes"], b["classes"]);
}

#[test]
fn footprint_json_has_the_documented_names() {
    let v = json(&katoptra(&[
        "footprint",
        FIG3,
        "--pixel",
        "600.5,120.25",
        "--rays",
        "5000",
        "--json",
    ]));
    assert_eq!(v["rays_traced"], 5000);
    for class in ["direct", "ghost", "unreflected", "blocked"] {
        let c = &v["classes"][class];
        assert!(c["rays"].is_u64() && c["fraction"].is_f64(), "{class}: {c}");
    }
    let el = &v["classes"]["direct"]["elevation_deg"];
    for q in ["mean", "q05", "q10", "q50", "q90", "q95"] {
        assert!(el[q].is_f64(), "elevation_deg.{q}");
        assert!(v["classes"]["direct"]["azimuth_offset_deg"][q].is_f64());
    }
    assert!(v["classes"]["blocked"]["elevation_deg"].is_null());
}

#[test]
fn mesh_representation_switch_goes_through_the_same_tracer() {
    let a = json(&katoptra(&[
        "footprint",
        FIG3,
        "--pixel",
        "600,120",
        "--rays",
        "4000",
        "--json",
    ]));
    let b = json(&katoptra(&[
        "footprint",
        FIG3,
        "--pixel",
        "600,120",
        "--rays",
        "4000",
        "--set",
        "mirror.representation=mesh",
        "--json",
    ]));
    let el = |v: &serde_json::Value| {
        v["classes"]["direct"]["elevation_deg"]["q50"]
            .as_f64()
            .unwrap()
    };
    assert!(
        (el(&a) - el(&b)).abs() < 0.01,
        "analytic {} vs mesh {}",
        el(&a),
        el(&b)
    );
}

#[test]
fn help_says_what_rays_counts() {
    let out = katoptra(&["spot", "--help"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("Rays traced from the world point"), "{text}");
}

#[test]
fn bad_flags_and_scene_values_are_reported_together() {
    let dir = tempfile::tempdir().unwrap();
    let plot = dir.path().join("spot.svg");
    let out = katoptra(&[
        "spot",
        FIG3,
        "--direction",
        "30,abc",
        "--distance-mm",
        "-5",
        "--rays",
        "0",
        "--set",
        "camera.lens.focal_mm=6",
        "--set",
        "camera.stop.f_number=0.3",
        "--plot",
        plot.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty());
    assert!(!plot.exists(), "no output may be written on error");
    let stderr =
        String::from_utf8_lossy(&out.stderr).replace(dir.path().to_str().unwrap(), "<tmp>");
    insta::assert_snapshot!(stderr);
}

#[test]
fn missing_world_point_and_point_inside_the_mirror() {
    let out = katoptra(&["spot", FIG3]);
    assert_eq!(out.status.code(), Some(2));
    let inside = katoptra(&["spot", FIG3, "--point-mm", "0,0,30"]);
    assert_eq!(inside.status.code(), Some(2));
    insta::assert_snapshot!(format!(
        "{}\n{}",
        String::from_utf8_lossy(&out.stderr),
        String::from_utf8_lossy(&inside.stderr)
    ));
}

/// An elevation beyond a pole (|EL| > 90 deg) names a point at another azimuth; `spot`
/// refuses it as `sweep --point-dir` does, instead of echoing the elevation given beside the
/// point it traced. The poles themselves are directions.
#[test]
fn an_elevation_beyond_a_pole_is_refused() {
    for (command, flag) in [("spot", "--direction"), ("sweep", "--point-dir")] {
        let mut args = vec![command, FIG3, flag, "30,95", "--distance-mm", "1000"];
        if command == "sweep" {
            args.extend([
                "--vary",
                "camera.stop.f_number=8,11",
                "--metric",
                "spot_rms_px",
            ]);
            args.extend(["-o", "/tmp/katoptra-never-written.csv"]);
        }
        refused(
            &katoptra(&args),
            &format!("{flag}: the elevation must be in [-90, 90], got 95"),
        );
    }
    let out = katoptra(&[
        "sweep",
        FIG3,
        "--point-dir",
        "30,0",
        "--distance-mm",
        "1000",
        "--vary",
        "point.elevation_deg=80,-90.5",
        "--metric",
        "spot_rms_px",
        "-o",
        "/tmp/katoptra-never-written.csv",
    ]);
    refused(
        &out,
        "--vary point.elevation_deg: must be in [-90, 90], got -90.5",
    );
    let pole = katoptra(&[
        "spot",
        FIG3,
        "--direction",
        "30,-90",
        "--distance-mm",
        "1000",
        "--rays",
        "1000",
        "--json",
    ]);
    assert_eq!(pole.status.code(), Some(0));
}

/// A mirror shifted beyond the 1e12 mm traced range is a scene error on the shift: at 1e155
/// mm the squares in the cone's intersection overflowed and every ray was "blocked by the
/// mirror". At the limit the cone is far from every ray of the pixel: all are unreflected.
#[test]
fn a_mirror_shifted_beyond_the_traced_range_is_refused() {
    let out = katoptra(&[
        "footprint",
        FIG3,
        "--pixel",
        "600,246",
        "--rays",
        "300",
        "--set",
        "mirror.pose.decentre_x_mm=1e155",
        "--set",
        "mirror.pose.axial_offset_mm=-1.1e12",
    ]);
    let e = refused(
        &out,
        "mirror.pose.decentre_x_mm: must be in [-1e12, 1e12], got 1e155",
    );
    assert!(
        e.contains("mirror.pose.axial_offset_mm: must be in [-1e12, 1e12], got -1.1e12"),
        "{e}"
    );
    let out = katoptra(&[
        "footprint",
        FIG3,
        "--pixel",
        "600,246",
        "--rays",
        "300",
        "--json",
        "--set",
        "mirror.pose.decentre_x_mm=1e12",
        "--set",
        "mirror.pose.axial_offset_mm=1e12",
    ]);
    let v = json(&out);
    assert_eq!(v["classes"]["unreflected"]["rays"], 300, "{v}");
    assert_eq!(v["blocked_by"]["mirror"], 0, "{v}");
}

/// A world point farther than the 1e12 mm from which a spot is traced (docs/physics.md,
/// "Forward sampling", "Range") is refused by `spot` and `compare` and by a sweep's
/// distance flag and axis, and noted per point when a sweep's coordinates put it there; the
/// limit itself is traced.
#[test]
fn a_world_point_beyond_the_traced_range_is_refused() {
    let refused_far = |args: &[&str], flag: &str| {
        let e = refused(&katoptra(args), flag);
        assert!(e.contains("1e12"), "{args:?}: {e}");
    };
    refused_far(
        &["spot", FIG3, "--direction", "30,8", "--distance-mm", "1e16"],
        "--distance-mm: must be at most 1e12",
    );
    refused_far(
        &["spot", FIG3, "--point-mm", "0,1e13,0"],
        "--point-mm: the world point is 1.000e13 mm",
    );
    // Its distance is measured without overflow (1e200 mm was "inf mm from the origin").
    refused_far(
        &["spot", FIG3, "--point-mm", "1e200,0,0"],
        "--point-mm: the world point is 1.000e200 mm",
    );
    refused_far(
        &["spot", FIG3, "--point-mm", "1.7e308,1.7e308,0"],
        "--point-mm: the world point is more than 1e308 mm",
    );
    refused_far(
        &[
            "compare",
            "--quick",
            "-o",
            "/tmp/katoptra-never-written",
            "--distance-mm",
            "2e12",
        ],
        "--distance-mm: must be at most 1e12",
    );
    refused_far(
        &[
            "sweep",
            FIG3,
            "--point-dir",
            "30,8",
            "--vary",
            "point.distance_mm=1e3,1e14",
            "--metric",
            "spot_rms_px",
            "-o",
            "/tmp/katoptra-never-written.csv",
        ],
        "--vary point.distance_mm: must be at most 1e12",
    );
    let at_limit = ["spot", FIG3, "--direction", "30,8", "--distance-mm", "1e12"];
    ok(&katoptra(&at_limit));
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("far.csv");
    let out = katoptra(&[
        "sweep",
        FIG3,
        "--point-mm",
        "0,1000,-100",
        "--vary",
        "point.y_mm=1000,1e13",
        "--metric",
        "spot_rms_px",
        "--rays",
        "2000",
        "-o",
        csv.to_str().unwrap(),
    ]);
    ok(&out);
    let text = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<&str> = text
        .lines()
        .filter(|l| !l.starts_with('#'))
        .skip(1)
        .collect();
    assert_eq!(rows.len(), 2, "{text}");
    assert!(!rows[0].contains("1e12"), "{}", rows[0]);
    assert!(
        rows[1].contains("beyond the 1e12 mm from which a spot is traced"),
        "{}",
        rows[1]
    );
}

/// More rays than a spot or footprint can keep in memory (`run.rays` at most 1e8: about 60
/// and 100 bytes a ray) is a flag problem, not an aborted allocation: `footprint --rays 1e9`
/// used to abort with "memory allocation failed".
#[test]
fn ray_counts_beyond_the_memory_limit_are_refused() {
    let too_many = "100000001";
    for args in [
        vec![
            "spot",
            FIG3,
            "--direction",
            "30,8",
            "--distance-mm",
            "1000",
            "--rays",
            too_many,
        ],
        vec!["footprint", FIG3, "--pixel", "600,200", "--rays", too_many],
        vec![
            "sweep",
            FIG3,
            "--point-dir",
            "30,8",
            "--distance-mm",
            "1000",
            "--vary",
            "camera.stop.f_number=8,11",
            "--metric",
            "spot_rms_px",
            "--rays",
            too_many,
            "-o",
            "/tmp/katoptra-never-written.csv",
        ],
    ] {
        refused(
            &katoptra(&args),
            "--rays: must be at most 100000000, got 100000001",
        );
    }
}

#[test]
fn check_and_schema_print_json() {
    let v = json(&katoptra(&["check", FIG3, "--json"]));
    assert!((v["fov_deg"]["vertical"].as_f64().unwrap() - 33.4).abs() < 0.05);
    let range = v["cone"]["elevation_range_formula_deg"].as_array().unwrap();
    assert!((range[1].as_f64().unwrap() - 16.6).abs() < 1e-9);
    let schema = json(&katoptra(&["schema"]));
    assert!(schema["properties"]["camera"].is_object());
}

/// `check` prints an f-number with three decimals, and in exponent form where the scene
/// stops down to the limit (f/3e9 at f = 6 mm), which printed `f/2000000000.000`.
#[test]
fn check_prints_f_numbers_as_they_are_read() {
    let line = |args: &[&str]| {
        let out = katoptra(args);
        ok(&out);
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        text.lines()
            .find(|l| l.starts_with("f-number"))
            .map(str::to_string)
            .unwrap_or_else(|| panic!("no f-number line in {text}"))
    };
    let nominal = line(&["check", FIG3]);
    assert!(nominal.contains("f/11.000; working f/"), "{nominal}");
    let stopped_down = line(&["check", FIG3, "--set", "camera.stop.f_number=2e9"]);
    assert!(
        stopped_down.contains("f/2.0000e9; working f/") && stopped_down.ends_with("e9"),
        "{stopped_down}"
    );
}

/// `bench --json` (issue #7 item 1): one object per case and thread count, each with its
/// rate, thread count, seconds and work, all finite and positive. Small workloads; no
/// timing is checked (timings live in benchmarks, docs/performance.md).
#[test]
fn bench_json_has_one_object_per_case_and_thread_count() {
    let out = katoptra(&[
        "bench",
        "--json",
        "--threads",
        "2",
        "--reps",
        "1",
        "--case",
        "trace_analytic",
        "--case",
        "render",
        "--bundle-rays",
        "20000",
        "--render-px",
        "16",
        "--render-spp",
        "4",
    ]);
    let v = json(&out);
    let cases = v["cases"].as_array().unwrap();
    let got: Vec<(String, u64)> = cases
        .iter()
        .map(|c| {
            (
                c["case"].as_str().unwrap().to_string(),
                c["threads"].as_u64().unwrap(),
            )
        })
        .collect();
    let want: Vec<(String, u64)> = [
        ("trace_analytic", 1),
        ("trace_analytic", 2),
        ("render", 1),
        ("render", 2),
    ]
    .iter()
    .map(|(c, n)| (c.to_string(), *n))
    .collect();
    assert_eq!(got, want);
    for c in cases {
        let (rate, work) = match c["case"].as_str() {
            Some("render") => (&c["samples_per_second"], c["work"]["samples"].as_u64()),
            _ => (&c["rays_per_second"], c["work"]["rays"].as_u64()),
        };
        assert!(
            rate.as_f64().is_some_and(|r| r.is_finite() && r > 0.0),
            "{c}"
        );
        assert!(
            c["seconds"]
                .as_f64()
                .is_some_and(|s| s.is_finite() && s > 0.0),
            "{c}"
        );
        // The hypervisor's steal time during the median run (null without procfs).
        let steal = &c["steal_seconds"];
        assert!(
            steal.is_null() || steal.as_f64().is_some_and(|s| s >= 0.0),
            "{c}"
        );
        let expected = if c["case"] == "render" {
            16 * 16 * 4
        } else {
            20_000
        };
        assert_eq!(work, Some(expected), "{c}");
    }
    // The machine block names the CPU by the numbers `/proc/cpuinfo` gives (where it exists).
    if let Ok(info) = std::fs::read_to_string("/proc/cpuinfo") {
        let id = &v["machine"]["cpu_id"];
        for (key, field) in [
            ("family", "cpu family"),
            ("model", "model"),
            ("stepping", "stepping"),
        ] {
            let want = info
                .lines()
                .find(|l| l.split(':').next().map(str::trim) == Some(field))
                .and_then(|l| l.split(':').nth(1))
                .and_then(|n| n.trim().parse::<u64>().ok());
            assert_eq!(id[key].as_u64(), want, "{key}: {id}");
        }
    }
}

/// `bench --isa` runs the packet kernels' copy it names, and every copy gives the same
/// results: `trace_analytic`'s summary (ray counts, landings, direct and ghost counts, mean
/// pixel) is equal to the last digit for every copy this CPU runs (the backward kernel of
/// `render` is compared copy by copy in katoptra-trace's `batch_equivalence`). A copy the
/// CPU lacks, and an unknown name, are input errors.
#[test]
fn bench_isa_copies_give_the_same_summaries() {
    let run = |isa: &str| {
        json(&katoptra(&[
            "bench",
            "--json",
            "--threads",
            "1",
            "--reps",
            "1",
            "--case",
            "trace_analytic",
            "--bundle-rays",
            "20000",
            "--isa",
            isa,
        ]))
    };
    let summaries = |v: &serde_json::Value| -> Vec<String> {
        let cases = v["cases"].as_array().unwrap();
        assert_eq!(cases.len(), 1, "{v}");
        cases.iter().map(|c| c["summary"].to_string()).collect()
    };
    let portable = run("portable");
    assert!(
        portable["cases"][0]["kernel"]
            .as_str()
            .is_some_and(|k| k.starts_with("packet: portable")),
        "{portable}"
    );
    let mut ran = 1;
    for isa in ["avx2", "avx512"] {
        let out = katoptra(&["bench", "--isa", isa, "--reps", "1", "--case", "spot"]);
        if out.status.code() == Some(2) {
            assert!(
                stderr(&out).contains(&format!("--isa: this CPU cannot run the {isa} copy")),
                "{}",
                stderr(&out)
            );
            continue;
        }
        let v = run(isa);
        assert!(
            v["machine"]["simd"]
                .as_str()
                .is_some_and(|k| k.starts_with(isa)),
            "{v}"
        );
        assert_eq!(
            summaries(&v),
            summaries(&portable),
            "{isa} against portable"
        );
        ran += 1;
    }
    eprintln!("{ran} copies compared");
    refused(
        &katoptra(&["bench", "--isa", "sse9"]),
        "--isa: unknown \"sse9\" (one of: portable, avx2, avx512)",
    );
}

/// `bench --case trace_mesh` reports the mesh's size and what it holds on the heap
/// (`mesh_heap_bytes`): the parts add up to the total, the records are 72 bytes a triangle
/// and the nodes 128 bytes each, for a small mesh.
#[test]
fn bench_json_reports_the_mesh_memory() {
    let out = katoptra(&[
        "bench",
        "--json",
        "--threads",
        "1",
        "--reps",
        "1",
        "--case",
        "trace_mesh",
        "--mesh-segments",
        "32x4",
        "--bundle-rays",
        "2000",
    ]);
    let v = json(&out);
    let c = &v["cases"][0];
    assert_eq!(c["case"], "trace_mesh", "{c}");
    let triangles = c["work"]["triangles"].as_u64().unwrap();
    let leaves = c["bvh_leaves"].as_u64().unwrap();
    assert!(leaves >= triangles && triangles > 0, "{c}");
    let heap = &c["mesh_heap_bytes"];
    let part = |k: &str| heap[k].as_u64().unwrap_or_else(|| panic!("{k}: {heap}"));
    let total = part("total");
    assert_eq!(
        part("fragment_bvh_nodes")
            + part("triangle_records")
            + part("parry_trimesh")
            + part("mesh_buffers"),
        total,
        "{heap}"
    );
    assert_eq!(part("triangle_records"), 72 * triangles, "{heap}");
    assert_eq!(part("fragment_bvh_nodes") % 128, 0, "{heap}");
    assert!(
        part("fragment_bvh_nodes") >= 128 * leaves.div_ceil(4),
        "{heap}"
    );
    let per = heap["per_triangle"].as_f64().unwrap();
    assert!(
        (per - total as f64 / triangles as f64).abs() < 1e-9 * per,
        "{heap}"
    );
}

/// A sensor point farther than 1e9 px is refused by `footprint --pixel`, `sweep --pixel` and
/// a sweep's `pixel.x_px`/`pixel.y_px` axis: `footprint --pixel 1e160,3` printed NaN
/// elevations (the squared length of a ray's direction overflows from about 1e154 mm off the
/// axis). At the limit every ray has a fate and the footprint has no NaN: the table prints
/// none, and in the JSON only the empty classes have no statistics.
#[test]
fn a_sensor_point_beyond_the_traced_range_is_refused() {
    let needle = "pixel coordinates must be within +-1e9 px";
    refused(
        &katoptra(&["footprint", FIG3, "--pixel", "1e160,3"]),
        &format!("--pixel: {needle}"),
    );
    let sweep = |extra: &[&str]| {
        let mut args = vec![
            "sweep",
            FIG3,
            "--metric",
            "footprint_elevation_spread_deg",
            "--rays",
            "100",
            "-o",
            "/tmp/katoptra-never-written.csv",
        ];
        args.extend_from_slice(extra);
        katoptra(&args)
    };
    refused(
        &sweep(&["--pixel", "3,-2e9", "--vary", "camera.stop.f_number=8"]),
        &format!("--pixel: {needle}"),
    );
    refused(
        &sweep(&["--pixel", "3,3", "--vary", "pixel.x_px=0,1.5e9"]),
        "--vary pixel.x_px: must be within +-1e9 px",
    );
    let at_limit = ["footprint", FIG3, "--pixel", "1e9,-1e9", "--rays", "2000"];
    let table = katoptra(&at_limit);
    ok(&table);
    assert!(!String::from_utf8_lossy(&table.stdout).contains("NaN"));
    let mut with_json = at_limit.to_vec();
    with_json.push("--json");
    let v = json(&katoptra(&with_json));
    assert_eq!(v["rays_traced"], 2000);
    let mut counted = 0;
    for (name, class) in v["classes"].as_object().unwrap() {
        let rays = class["rays"].as_u64().unwrap();
        counted += rays;
        if rays > 0 {
            for q in ["mean", "q05", "q50", "q95"] {
                let e = &class["elevation_deg"][q];
                assert!(e.as_f64().is_some_and(f64::is_finite), "{name} {q}: {e}");
            }
        }
    }
    assert_eq!(counted, 2000);
}

/// `check`'s note on a cone whose chief rays do not reflect says what they meet instead. With
/// the pupil at the tip (the Figure 2 rig) every chief ray meets the tip. With the Figure 3
/// lens 1e5 mm below the tip every one passes beside the mirror: the central column's rays
/// nearest the axis are half a pixel (6.5 um) off it at the sensor, 10.68 mm behind the
/// pupil, so 1e5 mm up they are 60.9 mm from the axis, beyond the cone's 53.66 mm base
/// radius. (It said "every ray ... meets the cone's tip" for both.)
#[test]
fn check_says_what_the_chief_rays_meet_when_none_reflects() {
    let note = |args: &[&str]| {
        let mut all = vec!["check"];
        all.extend_from_slice(args);
        all.push("--json");
        json(&katoptra(&all))["cone"]["note"]
            .as_str()
            .unwrap_or_default()
            .to_string()
    };
    let tip = note(&["scenes/lin-bajcsy-2001-fig2.json"]);
    assert!(
        tip.starts_with("no chief ray reflects: every ray through the entrance pupil centre meets the cone's tip"),
        "{tip}"
    );
    // 0.5 px x 0.013 mm / 10.68 mm x (1e5 - 40) mm: the nearest ray at the base's height.
    let nearest_mm = 0.5 * 0.013 / 10.68 * (1e5 - 40.0);
    assert!(nearest_mm > 53.664, "{nearest_mm}");
    let far = note(&[FIG3, "--set", "camera.lens_center_from_viewpoint_mm=1e5"]);
    assert_eq!(
        far,
        "no chief ray reflects: of the central column's 494 chief rays, 494 pass beside the mirror"
    );
    assert_eq!(note(&[FIG3]), "", "the Figure 3 rig's chief rays reflect");
}

/// A spot class without statistics says what is known of it. Rays that landed but carry no
/// light (`mirror.reflectance` 0) are counted in the class table as in the fates line, with
/// exactly 0 sr; from one ray the standard error is unknown (null), not 0; and a class no ray
/// reached has an unknown error and a 95 % upper bound, which at f/110000 lies above the
/// f/11 direct solid angle scaled by the pupil's area (`(11 / 110000)^2`).
#[test]
fn spot_classes_without_statistics_say_what_is_known() {
    let run = |extra: &[&str]| {
        let mut args = vec!["spot", FIG3, "--direction", "20,8", "--distance-mm", "1000"];
        args.extend(extra);
        katoptra(&args)
    };
    let spot = |extra: &[&str]| json(&run(&[extra, &["--json"]].concat()));
    let dark = spot(&["--rays", "2000", "--set", "mirror.reflectance=0"]);
    let landed = dark["fates"]["direct"].as_u64().unwrap();
    assert!(landed > 1000, "{landed}");
    let d = &dark["classes"]["direct"];
    assert_eq!(d["rays"].as_u64(), Some(landed));
    assert_eq!(d["solid_angle_sr"].as_f64(), Some(0.0));
    assert_eq!(d["solid_angle_se_sr"].as_f64(), Some(0.0));
    let one = spot(&["--rays", "1"]);
    assert_eq!(one["classes"]["direct"]["rays"].as_u64(), Some(1));
    assert!(one["classes"]["direct"]["solid_angle_se_sr"].is_null());
    let open = spot(&["--rays", "100000"]);
    let direct = open["classes"]["direct"]["solid_angle_sr"]
        .as_f64()
        .unwrap();
    assert!(open["classes"]["direct"]["solid_angle_upper_95_sr"].is_null());
    let closed = spot(&["--rays", "2000", "--set", "camera.stop.f_number=110000"]);
    for class in ["direct", "ghost", "unreflected"] {
        let c = &closed["classes"][class];
        assert_eq!(c["rays"].as_u64(), Some(0), "{class}");
        assert!(c["solid_angle_se_sr"].is_null(), "{class}");
        let bound = c["solid_angle_upper_95_sr"].as_f64().unwrap();
        assert!(
            bound >= direct * (11.0f64 / 110_000.0).powi(2),
            "{class}: {bound}"
        );
    }
    let out = run(&["--rays", "2000", "--set", "mirror.reflectance=0"]);
    ok(&out);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains(&format!("direct{landed:>16}")), "{text}");
    assert!(text.contains("carry no light"), "{text}");
    // The sweep's metrics agree (with their own seeds): the dark rig's rays are counted, its
    // error is an exact 0, and the empty ghost class's error is empty with its bound in the
    // notes.
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("r.csv");
    ok(&katoptra(&[
        "sweep",
        FIG3,
        "--vary",
        "mirror.reflectance=0,1",
        "--metric",
        "spot_rays,collected_solid_angle_se_sr,ghost_collected_solid_angle_se_sr",
        "--rays",
        "2000",
        "--point-dir",
        "20,8",
        "--distance-mm",
        "1000",
        "-o",
        csv.to_str().unwrap(),
    ]));
    let text = std::fs::read_to_string(&csv).unwrap();
    let dark: Vec<&str> = text
        .lines()
        .find(|l| l.starts_with("0,"))
        .unwrap()
        .split(',')
        .collect();
    assert!(dark[3].parse::<u64>().unwrap() > 1000, "{text}");
    assert_eq!(dark[4], "0", "{text}");
    assert_eq!(dark[5], "", "{text}");
    assert!(dark[7].contains("at 95 % confidence"), "{text}");
}
