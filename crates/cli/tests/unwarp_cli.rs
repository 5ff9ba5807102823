//! `katoptra unwarp` as a user drives it: a rendered PNG or EXR in, a PNG view out; bad input
//! reported all at once with exit code 2 and nothing written.

mod common;
use common::*;

use std::path::Path;

const DOTS: &str = "scenes/lin-bajcsy-2001-fig3-dots.json";
const FIG3: &str = "scenes/lin-bajcsy-2001-fig3.json";

/// A small render of the dot grid (96 x 62 px, 2 spp) into `dir`.
fn render_small(dir: &Path) {
    let out = katoptra(&[
        "render",
        DOTS,
        "-o",
        dir.to_str().unwrap(),
        "--scale",
        "0.125",
        "--spp",
        "2",
        "--set",
        "camera.focus_distance_mm=1504.9",
    ]);
    assert!(out.status.success(), "render: {}", stderr(&out));
}

fn png_size(path: &Path) -> (u32, u32) {
    let img = image::open(path).expect("a PNG");
    (img.width(), img.height())
}

#[test]
fn unwarps_a_rendered_png_and_exr() {
    let dir = tempfile::tempdir().unwrap();
    render_small(dir.path());
    let png = dir.path().join("total.png");
    let pano = dir.path().join("pano.png");
    let out = katoptra(&[
        "unwarp",
        png.to_str().unwrap(),
        "--scene",
        DOTS,
        "--panorama",
        "--width",
        "360",
        "-o",
        pano.to_str().unwrap(),
        "--set",
        "camera.focus_distance_mm=1504.9",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    // 360 deg over 360 px: 1 deg per px over Eq. 2's range (about 28 deg at this focus).
    let (w, h) = png_size(&pano);
    assert_eq!(w, 360);
    assert!((20..40).contains(&h), "height {h}");
    let exr = dir.path().join("render.exr");
    let persp = dir.path().join("persp.png");
    let out = katoptra(&[
        "unwarp",
        exr.to_str().unwrap(),
        "--scene",
        DOTS,
        "--perspective",
        "0,8,40",
        "--model",
        "fitted",
        "--width",
        "80",
        "--height",
        "48",
        "-o",
        persp.to_str().unwrap(),
        "--set",
        "camera.focus_distance_mm=1504.9",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(png_size(&persp), (80, 48));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("chief rays"), "{stdout}");
}

#[test]
fn every_problem_at_once_and_nothing_written() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.png");
    let out = katoptra(&["unwarp", missing.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let e = stderr(&out);
    for needle in [
        "3 problems found; nothing was written",
        "--panorama: give the view",
        "image file not found",
        "--scene: required",
    ] {
        assert!(e.contains(needle), "{needle:?} in {e}");
    }
    render_small(dir.path());
    let before: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    let png = dir.path().join("total.png");
    let bad_out = dir.path().join("view.jpg");
    let out = katoptra(&[
        "unwarp",
        png.to_str().unwrap(),
        "--scene",
        DOTS,
        "--perspective",
        "0,95",
        "--panorama",
        "--model",
        "best",
        "--width",
        "0",
        "--elevation-range",
        "10,5",
        "-o",
        bad_out.to_str().unwrap(),
        "--set",
        "camera.lens.focal_length_mm=-1",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let e = stderr(&out);
    for needle in [
        "--model: expected paper, paper-f or fitted, got \"best\"",
        "--perspective: expected AZ,EL,FOV (three numbers, degrees), got \"0,95\"",
        "--panorama: give either --panorama or --perspective, not both",
        "--width: expected a positive integer, got \"0\"",
        "--elevation-range: LO must be below HI",
        "the file name must end in .png",
        "camera.lens.focal_length_mm",
    ] {
        assert!(e.contains(needle), "{needle:?} in {e}");
    }
    // A perspective view looking straight up, and a non-cone model request.
    let out = katoptra(&[
        "unwarp",
        png.to_str().unwrap(),
        "--scene",
        "scenes/lin-bajcsy-2001-fig11-paraboloid.json",
        "--perspective",
        "0,90,200",
        "-o",
        dir.path().join("x.png").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let e = stderr(&out);
    for needle in [
        "--model: paper: Eq. 2 is the cone's model",
        "elevation 90 deg must be within (-90, 90)",
        "horizontal field of view 200 deg must be within [0.000001, 180)",
    ] {
        assert!(e.contains(needle), "{needle:?} in {e}");
    }
    // A grid that is not the sensor's.
    let other = dir.path().join("odd.png");
    image::RgbImage::new(50, 50).save(&other).unwrap();
    let out = katoptra(&[
        "unwarp",
        other.to_str().unwrap(),
        "--scene",
        DOTS,
        "--panorama",
        "-o",
        dir.path().join("y.png").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out)
            .contains("the image grid is 50 x 50 px but the scene's sensor is 768 x 493 px"),
        "{}",
        stderr(&out)
    );
    let mut after: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    after.retain(|n| n != "odd.png");
    let mut before = before;
    before.sort();
    after.sort();
    assert_eq!(before, after, "no file was written");
}

/// The summary line says how many of the view's pixels come from the omni image. Eq. 2's
/// elevation range is by definition the full circles on the grid, so a panorama over it is
/// covered entirely; over twice its span (from its bottom up) the rows above the range are
/// black, about half; beyond it nothing is covered, the PNG is black and a warning says why.
#[test]
fn the_share_of_the_view_from_the_omni_image_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    render_small(dir.path());
    let png = dir.path().join("total.png");
    let pano = dir.path().join("pano.png");
    let run = |range: Option<String>| {
        let mut args = vec![
            "unwarp".to_string(),
            png.to_str().unwrap().into(),
            "--scene".into(),
            DOTS.into(),
            "--panorama".into(),
            "--width".into(),
            "360".into(),
            "-o".into(),
            pano.to_str().unwrap().into(),
            "--set".into(),
            "camera.focus_distance_mm=1504.9".into(),
        ];
        if let Some(r) = range {
            args.extend(["--elevation-range".into(), r]);
        }
        let out = katoptra(&args.iter().map(String::as_str).collect::<Vec<_>>());
        ok(&out);
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        // "... elevation LO..HI deg (C of T px, P %, from the omni image); wrote ..."
        let field = |before: &str, after: &str| -> String {
            let start = text
                .find(before)
                .unwrap_or_else(|| panic!("{before:?} in {text}"))
                + before.len();
            let len = text[start..]
                .find(after)
                .unwrap_or_else(|| panic!("{after:?} in {text}"));
            text[start..start + len].to_string()
        };
        let range: Vec<f64> = field("elevation ", " deg (")
            .split("..")
            .map(|v| v.parse().unwrap())
            .collect();
        let covered: u64 = field(" deg (", " of ").parse().unwrap();
        let total: u64 = field(" of ", " px, ").parse().unwrap();
        (range, covered, total, stderr(&out))
    };
    let (model, covered, total, err) = run(None);
    let (lo, hi) = (model[0], model[1]);
    assert_eq!(covered, total, "the model's own range is covered");
    assert!(!err.contains("warning: no pixel"), "{err}");
    let (_, covered, total, _) = run(Some(format!("{lo},{}", 2.0 * hi - lo)));
    let (w, h) = png_size(&pano);
    assert_eq!(total, u64::from(w) * u64::from(h));
    // Whole rows are covered or not: half of them, to a row either way.
    assert_eq!(covered % u64::from(w), 0, "{covered} of {total}");
    let rows = (covered / u64::from(w)) as f64;
    assert!(
        (rows - f64::from(h) / 2.0).abs() <= 1.0,
        "{rows} of {h} rows"
    );
    let (_, covered, _, err) = run(Some(format!("{},{}", hi + 10.0, hi + 20.0)));
    assert_eq!(covered, 0);
    assert!(
        err.contains("warning: no pixel of the view sees the omni image")
            && err.contains(&format!("the model covers elevations {lo:.2}..{hi:.2} deg")),
        "{err}"
    );
    let black = image::open(&pano).unwrap().to_rgb8();
    assert!(black.pixels().all(|p| p.0 == [0, 0, 0]));
}

/// Views that the model cannot fill for a reason other than the flags given: a derived
/// panorama height beyond the 16384 px limit (`--width 1` over 0.001 deg made a 1 x 16702 px
/// image; over 1e-300 deg it asked for 3 GB and aborted), a model range emptied by the scene
/// (blamed on an `--elevation-range` never given), and a field of view so narrow that the
/// view's focal length squared overflows (every pixel black, blamed on the elevations).
#[test]
fn views_the_model_cannot_fill_are_refused_on_the_right_flag() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("omni.png");
    image::RgbImage::new(768, 493).save(&png).unwrap();
    let out_png = dir.path().join("view.png");
    let run = |extra: &[&str]| {
        let mut args = vec![
            "unwarp",
            png.to_str().unwrap(),
            "--scene",
            FIG3,
            "-o",
            out_png.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        katoptra(&args)
    };
    // Eq. 2's range for Figure 3 is -0.101705..16.6 deg (16.701705 deg): at 0.001 deg per px
    // that is 16701.7 px.
    for (az, tall) in [("0,0.001", "16702 px tall"), ("0,1e-300", "e301 px tall")] {
        let out = run(&[
            "--panorama",
            "--width",
            "1",
            &format!("--azimuth-range={az}"),
        ]);
        let e = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{e}");
        assert!(e.contains("--height: not given") && e.contains(tall), "{e}");
        assert!(!out_png.exists());
    }
    // At 0.00102 deg per px it is 16374 px, within the limit; and --height overrides it.
    let out = run(&["--panorama", "--width", "1", "--azimuth-range=0,0.00102"]);
    ok(&out);
    assert_eq!(
        png_size(&out_png),
        (1, (16.701705f64 / 0.00102).round() as u32)
    );
    let out = run(&[
        "--panorama",
        "--width",
        "1",
        "--azimuth-range=0,0.001",
        "--height",
        "100",
    ]);
    ok(&out);
    assert_eq!(png_size(&out_png), (1, 100));
    std::fs::remove_file(&out_png).unwrap();
    // A principal point off the sensor leaves Eq. 2 no circle: the scene is named.
    let out = run(&[
        "--panorama",
        "--set",
        "camera.sensor.principal_point_px=[-1,-1]",
    ]);
    let e = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{e}");
    assert!(
        e.contains("--scene: elevation range 16.6..16.6 deg must increase"),
        "{e}"
    );
    assert!(
        e.contains("no --elevation-range was given") && !e.contains("  --elevation-range:"),
        "{e}"
    );
    // The narrowest view is 1e-6 deg; below it the view is refused.
    let out = run(&["--perspective=0,8,1e-152", "--width", "32"]);
    let e = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{e}");
    assert!(
        e.contains(
            "--perspective: horizontal field of view 1e-152 deg must be within [0.000001, 180)"
        ),
        "{e}"
    );
    assert!(!out_png.exists());
}

/// `DOTS` with its dot lattice, or `STRIPES` with its stripe widths, replaced, in `dir`.
fn edited_scene(
    dir: &Path,
    scene: &str,
    name: &str,
    edit: impl Fn(&mut serde_json::Value),
) -> String {
    let text = std::fs::read_to_string(root().join(scene)).unwrap();
    let mut value: serde_json::Value = serde_json::from_str(&text).unwrap();
    edit(&mut value["world"]["objects"][0]["pattern"]);
    let path = dir.join(name);
    std::fs::write(&path, serde_json::to_string_pretty(&value).unwrap()).unwrap();
    path.to_str().unwrap().to_string()
}

const STRIPES: &str = "scenes/lin-bajcsy-2001-fig3-stripes.json";

/// Dot lattices and stripes the study's views cannot resolve are input errors, reported
/// together, before anything is listed or rendered: a 0.01 mm lattice on the Figure 3 board
/// (4.6e9 dots) aborted allocating 5.4 GB, six 1e-6 mm stripes (6.5e8 boundaries) aborted
/// allocating 6.4 GB, and six 1 mm stripes (0.057 deg against 0.25 deg/px) were reported as
/// "464 of 473 stripe boundaries resolved ... mean modulation 1.480".
#[test]
fn lattices_and_stripes_the_views_cannot_resolve_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let fine_dots = edited_scene(dir.path(), DOTS, "dt_small.json", |p| {
        p["spacing"] = serde_json::json!([0.01, 0.01]);
        p["radius"] = serde_json::json!(0.004);
    });
    let stripes = |name: &str, w: f64| {
        edited_scene(dir.path(), STRIPES, name, |p| {
            p["widths"] = serde_json::json!(vec![w; 6]);
        })
    };
    let (thin, one_mm) = (stripes("st_thin.json", 1e-6), stripes("st_1mm.json", 1.0));
    let out_dir = dir.path().join("out");
    let out = katoptra(&[
        "unwarp-study",
        &fine_dots,
        "-o",
        out_dir.to_str().unwrap(),
        "--quick",
        "--figure12",
        "--stripes",
        &thin,
        "--stripes",
        &one_mm,
    ]);
    let e = refused(&out, "3 problems found; nothing was written");
    for needle in [
        format!(
            "SCENE: {fine_dots}: world.objects[0].pattern.spacing: 91439 dot columns 0.01 mm apart"
        ),
        "at most 73 columns".into(),
        format!("--stripes: {thin}: world.objects[0].pattern.widths: no two neighbouring stripes"),
        format!(
            "--stripes: {one_mm}: world.objects[0].pattern.widths: no two neighbouring stripes"
        ),
        "the widest, 1 mm on the 1000 mm radius cylinder, subtends at most 0.057296 deg (0.229183 rows)".into(),
    ] {
        assert!(e.contains(&needle), "{needle:?} in {e}");
    }
    assert!(!out_dir.exists(), "nothing written");
    // Rows too close for the detector, with columns it could detect.
    let rows = edited_scene(dir.path(), DOTS, "rows.json", |p| {
        p["spacing"] = serde_json::json!([101.6, 1.0]);
        p["radius"] = serde_json::json!(0.4);
    });
    let out = katoptra(&[
        "unwarp-study",
        &rows,
        "-o",
        out_dir.to_str().unwrap(),
        "--quick",
    ]);
    refused(
        &out,
        "world.objects[0].pattern.spacing: dot rows 1 mm apart are",
    );
    assert!(!out_dir.exists(), "nothing written");
}

/// With three 40 mm stripes (9.2 rows at 0.25 deg/px) and three 1 mm ones (0.23 rows) a
/// period, only the boundaries between two 40 mm stripes are measured; the others are
/// counted as left out, not reported as resolved.
#[test]
fn only_stripe_boundaries_the_panorama_resolves_are_measured() {
    let dir = tempfile::tempdir().unwrap();
    let mixed = edited_scene(dir.path(), STRIPES, "mixed.json", |p| {
        p["widths"] = serde_json::json!([40.0, 40.0, 40.0, 1.0, 1.0, 1.0]);
    });
    let out_dir = dir.path().join("out");
    let out = katoptra(&[
        "unwarp-study",
        DOTS,
        "-o",
        out_dir.to_str().unwrap(),
        "--quick",
        "--figure12",
        "--stripes",
        &mixed,
    ]);
    ok(&out);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains(
            "7 of 7 stripe boundaries resolved (12 narrower than the panorama resolves left out)"
        ),
        "{text}"
    );
    let study: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("figure12.json")).unwrap())
            .unwrap();
    let mirror = &study["mirrors"][0];
    assert_eq!(mirror["unresolvable_transitions"], 12);
    for t in mirror["transitions"].as_array().unwrap() {
        let m = t["modulation"].as_f64().unwrap();
        assert!((0.5..1.1).contains(&m), "{t}");
    }
}

/// The principal point is finite and at most the sensor grid's own size off the grid, named
/// on `--set` or the scene's JSON path, exit code 2, nothing written: at 1e8 px off the
/// Figure 3 sensor the fitted model aborted allocating 4.3 GB (and at 1e6 px traced for over
/// 60 s). At the limit the fit samples only the grid and runs at once.
#[test]
fn a_principal_point_far_off_the_sensor_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("omni.png");
    image::RgbImage::new(96, 62).save(&png).unwrap();
    let out_png = dir.path().join("view.png");
    let run = |scene: &str, pp: Option<&str>| {
        let mut args = vec![
            "unwarp".to_string(),
            png.to_str().unwrap().into(),
            "--scene".into(),
            scene.into(),
            "--perspective=0,8,40".into(),
            "--width".into(),
            "80".into(),
            "--model".into(),
            "fitted".into(),
            "-o".into(),
            out_png.to_str().unwrap().into(),
        ];
        if let Some(pp) = pp {
            args.extend([
                "--set".into(),
                format!("camera.sensor.principal_point_px={pp}"),
            ]);
        }
        katoptra(&args.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let e = refused(
        &run(DOTS, Some("[1e8,1e8]")),
        "camera.sensor.principal_point_px: [100000000, 100000000] px is more than the sensor grid's own size (768 x 493 px) off the grid",
    );
    assert!(
        e.contains("within -768.5..1535.5 x -493.5..985.5 px"),
        "{e}"
    );
    assert!(!out_png.exists());
    // In the scene file too (a scene rule, crates/scene/src/build.rs).
    let text = std::fs::read_to_string(root().join(DOTS)).unwrap();
    let mut value: serde_json::Value = serde_json::from_str(&text).unwrap();
    value["camera"]["sensor"]["principal_point_px"] = serde_json::json!([383.5, -1e6]);
    let far = dir.path().join("far.json");
    std::fs::write(&far, serde_json::to_string_pretty(&value).unwrap()).unwrap();
    let e = refused(
        &run(far.to_str().unwrap(), None),
        "\n  camera.sensor.principal_point_px: [383.5, -1000000] px is more than",
    );
    assert!(e.contains("1 problem found"), "{e}");
    assert!(!out_png.exists());
    // The farthest corner allowed runs.
    ok(&run(DOTS, Some("[1535.5,985.5]")));
    assert!(out_png.exists());
}

/// `katoptra unwarp IMAGE --scene FIG3 --panorama --width 360 -o PNG`.
fn unwarp_panorama(image: &Path, png: &Path) -> std::process::Output {
    katoptra(&[
        "unwarp",
        image.to_str().unwrap(),
        "--scene",
        FIG3,
        "--panorama",
        "--width",
        "360",
        "-o",
        png.to_str().unwrap(),
    ])
}

/// An image with NaN or infinite pixels is an input error naming the file, the count and the
/// first pixel, exit code 2, nothing written: before, an EXR's NaN was read as black and an
/// infinity as white, and the view reported "100.0 %" of its pixels from the omni image.
#[test]
fn an_image_with_non_finite_pixels_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let exr = dir.path().join("omni.exr");
    let mut img = image::Rgb32FImage::from_pixel(96, 62, image::Rgb([0.5, 0.5, 0.5]));
    img.put_pixel(10, 20, image::Rgb([f32::NAN, 0.5, 0.5]));
    img.put_pixel(11, 20, image::Rgb([0.5, f32::NAN, 0.5]));
    img.put_pixel(5, 40, image::Rgb([0.5, 0.5, f32::INFINITY]));
    img.save(&exr).unwrap();
    let out_png = dir.path().join("pano.png");
    let unwarp = || unwarp_panorama(&exr, &out_png);
    let out = unwarp();
    refused(
        &out,
        &format!(
            "{}: 3 of 5952 pixels are not finite (NaN or infinite), the first at pixel (10, 20) (R = NaN)",
            exr.display()
        ),
    );
    assert!(!out_png.exists());
    // The same image with finite values unwarps.
    img.put_pixel(10, 20, image::Rgb([0.5, 0.5, 0.5]));
    img.put_pixel(11, 20, image::Rgb([0.5, 0.5, 0.5]));
    img.put_pixel(5, 40, image::Rgb([0.5, 0.5, 0.5]));
    img.save(&exr).unwrap();
    ok(&unwarp());
}

/// An EXR's negative values are resampled as they are (linear resampling), and a note names
/// them: a grey image whose odd columns are -0.5 unwarps darker than the same image with
/// those columns at 0. Before, negatives were raised to 0 before resampling, silently, and
/// the two views were identical.
#[test]
fn an_exrs_negative_values_are_resampled_as_they_are() {
    let dir = tempfile::tempdir().unwrap();
    let view = |value: f32, name: &str| {
        let exr = dir.path().join(format!("{name}.exr"));
        let img = image::Rgb32FImage::from_fn(96, 62, |x, _| {
            image::Rgb(if x % 2 == 1 { [value; 3] } else { [0.5; 3] })
        });
        img.save(&exr).unwrap();
        let png = dir.path().join(format!("{name}.png"));
        let out = unwarp_panorama(&exr, &png);
        ok(&out);
        let sum: u64 = image::open(&png)
            .unwrap()
            .to_rgb8()
            .pixels()
            .map(|p| u64::from(p[0]))
            .sum();
        (sum, stderr(&out))
    };
    let (zero, quiet) = view(0.0, "zero");
    let (negative, note) = view(-0.5, "negative");
    assert!(!quiet.contains("negative"), "{quiet}");
    assert!(
        note.contains("2976 of 5952 pixels have a negative value, the most negative at pixel (1, 0) (R = -0.5)"),
        "{note}"
    );
    assert!(zero > 0, "the view sees the image");
    assert!(negative < zero, "{negative} is not darker than {zero}");
}

/// Under an address-space limit (`ulimit -v`, here 4 GB) an image or a view too large for it
/// is an input error on the image or on `--width/--height`, with the estimate, nothing
/// written: before, a 20000 x 12838 px grey PNG aborted with "memory allocation of
/// 3081117696 bytes failed", and a 16384 x 16384 px view with "memory allocation of
/// 3221225472 bytes failed" after 76 s.
#[cfg(target_os = "linux")]
#[test]
fn images_and_views_beyond_the_address_space_limit_are_input_errors() {
    if mem_total_kb() < 5_000_000 {
        eprintln!(
            "skipped: this machine's memory, not the 4 GB address-space limit, is the smaller"
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    // The Figure 3 sensor's aspect ratio (768 x 493) within 1 %; 8-bit grey, so the decoded
    // samples (257 MB) are within the image crate's 512 MiB limit.
    let big = dir.path().join("big.png");
    {
        use image::ImageEncoder;
        use image::codecs::png::{CompressionType, FilterType, PngEncoder};
        let file = std::io::BufWriter::new(std::fs::File::create(&big).unwrap());
        let (w, h) = (20000u32, 12838u32);
        PngEncoder::new_with_quality(file, CompressionType::Fast, FilterType::NoFilter)
            .write_image(
                &vec![0u8; (w * h) as usize],
                w,
                h,
                image::ExtendedColorType::L8,
            )
            .unwrap();
    }
    let small = dir.path().join("small.png");
    image::RgbImage::new(96, 62).save(&small).unwrap();
    let out_png = dir.path().join("view.png");
    let limited = |image: &Path, view: &str| {
        katoptra_under_ulimit(
            4_000_000,
            &format!(
                "unwarp {} --scene {FIG3} {view} -o {}",
                image.display(),
                out_png.display()
            ),
        )
    };
    let limit = "more than the 4.1 GB address-space limit (ulimit -v)";
    for (image, view, needle) in [
        (
            &big,
            "--panorama --width 64 --height 64",
            format!(
                "{}: reading a 20000 x 12838 px image needs about 6.2 GB of memory (about 24 bytes a pixel)",
                big.display()
            ),
        ),
        (
            &small,
            "--panorama --width 16384 --height 16384",
            "--width/--height: a 16384 x 16384 px view needs about 6.5 GB of memory".to_string(),
        ),
        (
            &small,
            "--perspective 0,8,40 --width 16384 --height 16384",
            "--width/--height: a 16384 x 16384 px view needs about 6.5 GB of memory".to_string(),
        ),
        // Checked once the model gives the panorama's height: 16.701705 deg at 20/16384 deg
        // a pixel is 13682 px.
        (
            &small,
            "--panorama --width 16384 --azimuth-range=0,20",
            "--width: a 16384 x 13682 px view needs about 5.4 GB of memory".to_string(),
        ),
    ] {
        let out = limited(image, view);
        let e = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{view}: {e}");
        assert!(e.contains(&needle) && e.contains(limit), "{view}: {e}");
        assert!(e.contains("1 problem found"), "{view}: {e}");
        assert!(!out_png.exists());
    }
    // Within the limit it runs.
    let out = limited(&small, "--panorama --width 1024 --height 64");
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    assert!(out_png.exists());
}

/// A perspective view's width follows `--height` at 4:3 and is held to the 16384 px limit
/// like a panorama's derived height: `--height 16384` made a 21846 x 16384 px view.
#[test]
fn a_perspective_width_derived_beyond_the_limit_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("omni.png");
    image::RgbImage::new(96, 62).save(&png).unwrap();
    let out_png = dir.path().join("view.png");
    let run = |height: &str| {
        katoptra(&[
            "unwarp",
            png.to_str().unwrap(),
            "--scene",
            FIG3,
            "--perspective=0,8,40",
            "--height",
            height,
            "-o",
            out_png.to_str().unwrap(),
        ])
    };
    let e = refused(
        &run("16384"),
        "--width: not given, and at --height's 16384 px the 4:3 perspective view would be 21846 px wide; at most 16384: give --width",
    );
    assert!(e.contains("1 problem found"), "{e}");
    assert!(!out_png.exists());
    // Within the limit the width still follows at 4:3.
    ok(&run("24"));
    assert_eq!(png_size(&out_png), (32, 24));
}

/// A `--focus` distance the lens cannot focus is an error on `--focus` for each Figure 9
/// scene, before any study runs; it was reported from inside the first study as "with
/// [\"camera.focus_distance_mm=1\"]: camera.focus_distance_mm: no real image forms", an
/// override the user never gave.
#[test]
fn a_focus_the_lens_cannot_reach_is_an_error_on_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("out");
    let out = katoptra(&[
        "unwarp-study",
        "--quick",
        "--focus",
        "1",
        "-o",
        out_dir.to_str().unwrap(),
    ]);
    let e = refused(&out, "error: 2 problems found; nothing was written:");
    for scene in ["fig3-dots.json", "fig2-dots.json"] {
        assert!(
            e.contains("--focus: 1 mm: ") && e.contains(scene),
            "{scene}: {e}"
        );
    }
    assert!(e.contains("more than one focal length (6 mm)"), "{e}");
    assert!(!e.contains("with [\""), "{e}");
    assert!(!out_dir.exists());
}
