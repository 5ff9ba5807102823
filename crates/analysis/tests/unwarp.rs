//! Study 5 (unwarping), machinery on cases with known answers: the models invert, Eq. 2 with
//! `f_p = f` is the F-pinhole projection of the cone's virtual images, the fitted model
//! reproduces the chief rays of an offset-pupil cone rig and the closed form of a plane
//! mirror, a synthetic omni image made by the exact model unwarps to the expected view, the
//! pinhole camera puts dots where they project, and the detector finds blob centres.

use katoptra_analysis::studies::{Case, Settings, cone_virtual_image};
use katoptra_analysis::unwarp::dots::{
    DetectOptions, Threshold, detect, match_mutual_nearest, otsu_threshold,
};
use katoptra_analysis::unwarp::{
    FitOptions, FitSource, ImageGeometry, OmniImage, PaperFocal, PaperModel, RgbImage, UnwarpModel,
    View, angle_between, chief_world_ray, figure9, fit_model, render_view, unwarp,
};
use katoptra_optics::math::{direction_from_az_el, elevation};
use katoptra_optics::world::{Pattern, World, WorldObject};
use katoptra_optics::{Vec2, Vec3};
use katoptra_scene::{LoadedScene, load_scene, load_scene_str};
use std::path::{Path, PathBuf};

fn scenes() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes")
}

fn fig3(overrides: &[&str]) -> LoadedScene {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    load_scene(&scenes().join("lin-bajcsy-2001-fig3-dots.json"), &o).expect("bundled scene loads")
}

/// A deterministic sequence in [0, 1) (golden-ratio additive recurrence).
fn seq(i: usize, k: f64) -> f64 {
    (0.5 + i as f64 * 0.618_033_988_749_895 * k).fract()
}

#[test]
fn paper_model_inverts_itself() {
    let scene = fig3(&[]);
    let g = ImageGeometry::of_sensor(&scene.rig.camera.sensor);
    for focal in [PaperFocal::ImageDistance, PaperFocal::FocalLength] {
        let m = PaperModel::for_rig(&scene.rig, focal, g).unwrap();
        for i in 0..200 {
            let p = Vec2::new(767.0 * seq(i, 1.0), 492.0 * seq(i, 1.7));
            let d = m.direction_of_pixel(p).unwrap();
            let q = m.pixel_of_direction(&d).unwrap();
            assert!((q - p).norm() < 1e-9, "{focal:?}: {p:?} -> {q:?}");
        }
        // The top of the range is alpha - 90 deg, the image centre.
        let [_, top] = m.elevation_range_deg();
        assert!((top - 16.6).abs() < 1e-9);
    }
}

#[test]
fn paper_model_with_f_is_the_f_pinhole_image_of_the_virtual_points() {
    // Figure 3 rig: F at the cone tip. For a world point B the cone's tangent plane forms the
    // virtual image b; the F-pinhole projection of b is Eq. 2 with f_p = f, exactly.
    let scene = fig3(&["camera.focus_distance_mm=1504.9"]);
    let rig = &scene.rig;
    let g = ImageGeometry::of_sensor(&rig.camera.sensor);
    let m = PaperModel::for_rig(rig, PaperFocal::FocalLength, g).unwrap();
    for (k, &(az, el)) in [
        (0.0, 0.4),
        (10.0, 8.2),
        (-15.0, 15.6),
        (123.0, 3.0),
        (-170.0, 12.0),
    ]
    .iter()
    .enumerate()
    {
        let b_world = direction_from_az_el(f64::to_radians(az), f64::to_radians(el))
            * (1000.0 + 250.0 * k as f64);
        let b = cone_virtual_image(rig, &b_world).unwrap();
        let via_f = rig.camera.project_f(&b).unwrap();
        let eq2 = m.pixel_of_direction(&b_world).unwrap();
        assert!(
            (via_f - eq2).norm() < 1e-9,
            "az {az} el {el}: F {via_f:?} Eq. 2 {eq2:?}"
        );
    }
}

#[test]
fn fitted_model_reproduces_the_chief_rays_of_the_offset_pupil_rig() {
    // Figure 3 rig (entrance pupil at the lens centre, 6 mm from the tip): chief rays reflect.
    let scene = fig3(&[]);
    let rig = &scene.rig;
    let g = ImageGeometry::of_sensor(&rig.camera.sensor);
    let mut options = FitOptions::new(7);
    options.lines = 12;
    options.step_px = 3.0;
    let f = fit_model(rig, &g, &options).unwrap();
    assert_eq!(f.source, FitSource::ChiefRay);
    assert!(f.monotone);
    assert!(
        f.azimuth_offset_deg.abs() < 1e-9,
        "{}",
        f.azimuth_offset_deg
    );
    assert!(
        f.elevation_max_residual_deg < 1e-6,
        "residual {}",
        f.elevation_max_residual_deg
    );
    let model = UnwarpModel::Fitted(f);
    let mut worst = 0.0f64;
    for i in 0..300 {
        // Pixels off the sampled lines.
        let p = Vec2::new(767.0 * seq(i, 1.0), 492.0 * seq(i, 2.3));
        let Some(ray) = chief_world_ray(rig, p) else {
            continue;
        };
        let Some(d) = model.direction_of_pixel(p) else {
            continue;
        };
        worst = worst.max(angle_between(&d, &ray.dir).to_degrees());
        let q = model.pixel_of_direction(&ray.dir).unwrap();
        assert!((q - p).norm() < 0.05, "{p:?} -> {q:?}");
    }
    eprintln!("fitted vs chief rays: largest direction error {worst} deg");
    // Exact up to rounding: a chief ray through C lies in a meridional plane, where the cone
    // is a plane mirror whose reflected direction depends on the incidence angle only, so
    // theta = alpha - 90 deg - atan(r / s_i) is linear in the fit variable.
    assert!(worst < 1e-6, "largest direction error {worst} deg");
}

/// With the principal point off the sensor grid the fit samples only where its lines cross
/// the grid: before, it sampled every pixel position from the principal point on, so its work
/// grew with the principal point's distance (at 1e6 px off, over 60 s in `katoptra unwarp`).
/// Here the principal point is 432.5 px right of the grid's right edge, level with its middle.
#[test]
fn fitted_model_with_the_principal_point_off_the_grid_samples_only_the_grid() {
    let scene = fig3(&["camera.sensor.principal_point_px=[1200,246]"]);
    let rig = &scene.rig;
    let g = ImageGeometry::of_sensor(&rig.camera.sensor);
    let f = fit_model(rig, &g, &FitOptions::new(7)).expect("a fit");
    // The nearest grid point is straight left, on the edge x = 767.5 px.
    let entry_mm = (1200.0 - 767.5) * g.pitch_mm[0];
    let [r0, r1] = f.radius_range_mm;
    assert!(
        r0 >= entry_mm * (1.0 - 1e-6),
        "r0 {r0} mm, entry {entry_mm} mm"
    );
    assert!(
        r1 <= g.circumscribed_radius_mm() * (1.0 + 1e-9),
        "r1 {r1} mm, farthest corner {} mm",
        g.circumscribed_radius_mm()
    );
    // Only the lines that cross the grid, each at most the grid's diagonal long, a sample
    // every 2 px of the smaller pitch.
    let diagonal_mm = (768.0 * g.pitch_mm[0]).hypot(493.0 * g.pitch_mm[1]);
    let step_mm = 2.0 * g.pitch_mm[0].min(g.pitch_mm[1]);
    let bound = 28 * ((diagonal_mm / step_mm) as usize + 2);
    assert!(f.samples <= bound, "{} samples, bound {bound}", f.samples);
}

#[test]
fn fitted_model_of_a_plane_mirror_is_the_closed_form() {
    // A plane mirror z = 20 mm facing the camera (lens 26 mm away, stop at the lens): the
    // chief ray at angle beta = atan(r / s_i) from the axis comes back at elevation 90 - beta.
    let text = std::fs::read_to_string(scenes().join("lin-bajcsy-2001-fig3-dots.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["mirror"] = serde_json::json!({
        "kind": "plane", "representation": "analytic", "distance_mm": 20.0, "rim_radius_mm": 40.0, "reflectance": 1.0
    });
    let scene = load_scene_str(&v.to_string(), &scenes(), &[]).expect("plane-mirror scene loads");
    let rig = &scene.rig;
    let g = ImageGeometry::of_sensor(&rig.camera.sensor);
    let mut options = FitOptions::new(3);
    options.lines = 8;
    options.step_px = 4.0;
    let f = fit_model(rig, &g, &options).unwrap();
    assert_eq!(f.source, FitSource::ChiefRay);
    let s_i = rig.camera.sensor.distance_mm;
    for i in 0..100 {
        let p = Vec2::new(767.0 * seq(i, 1.3), 492.0 * seq(i, 0.7));
        let r = g.offset_mm(p).norm();
        let expected = 90.0 - (r / s_i).atan().to_degrees();
        let got = elevation(&f.direction_of_pixel(p).unwrap()).to_degrees();
        assert!((got - expected).abs() < 1e-5, "{p:?}: {got} vs {expected}");
    }
}

/// A sum of Gaussian blobs in angular distance around `centres` (sigma in degrees), on a
/// background of 0.1.
fn blobs_at(d: &Vec3, centres: &[Vec3], sigma_deg: f64) -> f32 {
    let s = sigma_deg.to_radians();
    let mut v = 0.1;
    for c in centres {
        let a = angle_between(d, c);
        v += (-(a * a) / (2.0 * s * s)).exp();
    }
    v as f32
}

#[test]
fn synthetic_omni_image_from_the_exact_model_unwarps_to_the_expected_view() {
    // An omni image made pixel by pixel with Eq. 2 (each pixel's value is the world pattern in
    // its model direction): unwarping it with the same model puts each blob where the view
    // projects its direction. Sampling the omni image (point samples, bilinear) is the only
    // error: at elevations 1.5..5.5 deg the image radius is 120..190 px, where a blob of
    // sigma 1 deg is >= 2 omni pixels wide across the azimuth and ~10 px along the radius.
    let g = ImageGeometry {
        width_px: 640,
        height_px: 480,
        principal_point_px: [319.5, 239.5],
        pitch_mm: [0.011, 0.013],
    };
    let model = UnwarpModel::Paper(PaperModel::new(106.6, 6.0, PaperFocal::ImageDistance, g));
    let centres: Vec<Vec3> = [
        (-8.0, 1.5),
        (0.0, 1.5),
        (8.0, 1.5),
        (-8.0, 5.5),
        (0.0, 5.5),
        (8.0, 5.5),
    ]
    .iter()
    .map(|&(az, el): &(f64, f64)| direction_from_az_el((20.0 + az).to_radians(), el.to_radians()))
    .collect();
    let mut omni = RgbImage::black(g.width_px, g.height_px);
    for y in 0..g.height_px {
        for x in 0..g.width_px {
            let d = model
                .direction_of_pixel(Vec2::new(x as f64, y as f64))
                .unwrap();
            let v = blobs_at(&d, &centres, 1.0);
            omni.set(x, y, [v, v, v]);
        }
    }
    let view = View::Perspective {
        azimuth_deg: 20.0,
        elevation_deg: 3.5,
        horizontal_fov_deg: 30.0,
        width_px: 300,
        height_px: 200,
    };
    let out = unwarp(&OmniImage::full(omni), &model, &view);
    // The same pattern evaluated directly in the view, for the value check, where the omni
    // image is at least 120 px from its centre.
    let mut worst_value = 0.0f32;
    for y in (0..view.height()).step_by(5) {
        for x in (0..view.width()).step_by(5) {
            let d = view.direction(Vec2::new(x as f64, y as f64));
            let Some(p) = model.pixel_of_direction(&d) else {
                continue;
            };
            if g.offset_mm(p).x.hypot(g.offset_mm(p).y) / 0.011 > 120.0 && p.x < 639.0 {
                worst_value =
                    worst_value.max((out.get(x, y)[0] - blobs_at(&d, &centres, 1.0)).abs());
            }
        }
    }
    eprintln!("synthetic omni: largest value error {worst_value}");
    assert!(worst_value < 0.05, "largest value error {worst_value}");
    let f = view.focal_px().unwrap();
    let opts = DetectOptions::for_grid(
        std::f64::consts::PI * (f * 1.0f64.to_radians()).powi(2),
        60.0,
    );
    let det = detect(&out.luminance(), out.width, out.height, &opts);
    let expected: Vec<[f64; 2]> = centres
        .iter()
        .map(|c| view.project(c).map(|p| [p.x, p.y]).unwrap())
        .collect();
    let found: Vec<[f64; 2]> = det.blobs.iter().map(|b| b.centroid_px).collect();
    let pairs = match_mutual_nearest(&found, &expected, 10.0);
    assert_eq!(pairs.len(), centres.len(), "found {found:?}");
    for (a, b) in pairs {
        let e = (found[a][0] - expected[b][0]).hypot(found[a][1] - expected[b][1]);
        eprintln!("synthetic omni: blob {b} off by {e} px");
        assert!(
            e < 0.25,
            "blob {b}: {:?} vs {:?} ({e} px)",
            found[a],
            expected[b]
        );
    }
}

#[test]
fn pinhole_render_puts_dots_at_their_projections() {
    // The bundled board (45 dots of radius 12 mm, 101.6 mm apart, 1.5 m away) seen by the
    // ideal pinhole camera at the origin: each detected centroid is the dot centre's projection.
    // Budget: 16 jittered samples per pixel give each rim pixel's coverage to +-1/(2*4) at
    // worst; over the ~30 rim pixels of a 5-px-radius dot the centroid moves by well under
    // 0.1 px; the projected disk's own centroid bias is (r/d)^2 * offset < 0.01 px.
    let scene = fig3(&[]);
    let world = &scene.world;
    let view = View::Perspective {
        azimuth_deg: 0.0,
        elevation_deg: 8.16,
        horizontal_fov_deg: 42.0,
        width_px: 400,
        height_px: 240,
    };
    let image = render_view(world, &view, &Vec3::zeros(), 16, 11);
    let f = view.focal_px().unwrap();
    let r_px = f * 12.0 / 1515.0;
    let det = detect(
        &image.luminance(),
        image.width,
        image.height,
        &DetectOptions::for_grid(std::f64::consts::PI * r_px * r_px, f * 101.6 / 1515.0),
    );
    assert_eq!(det.blobs.len(), 45, "{:?}", det.rejected);
    let mut centres = Vec::new();
    for i in -4..=4 {
        for j in -2..=2 {
            let p = Vec3::new(1500.0, i as f64 * 101.6, -215.0 - j as f64 * 101.6);
            centres.push(view.project(&p).map(|q| [q.x, q.y]).unwrap());
        }
    }
    let found: Vec<[f64; 2]> = det.blobs.iter().map(|b| b.centroid_px).collect();
    let pairs = match_mutual_nearest(&found, &centres, 10.0);
    assert_eq!(pairs.len(), 45);
    let worst = pairs
        .iter()
        .map(|&(a, b)| (found[a][0] - centres[b][0]).hypot(found[a][1] - centres[b][1]))
        .fold(0.0, f64::max);
    eprintln!("pinhole dots: largest centroid error {worst} px");
    assert!(worst < 0.1, "largest centroid error {worst} px");
}

fn gaussian_image(w: u32, h: u32, centres: &[(f64, f64, f64)]) -> Vec<f32> {
    let mut v = vec![0.1f32; (w * h) as usize];
    for y in 0..h {
        for x in 0..w {
            for &(cx, cy, s) in centres {
                let d2 = (x as f64 - cx).powi(2) + (y as f64 - cy).powi(2);
                v[(y * w + x) as usize] += (-d2 / (2.0 * s * s)).exp() as f32;
            }
        }
    }
    v
}

#[test]
fn detector_recovers_blob_centres_and_applies_its_filters() {
    let good = [
        (20.3, 20.7, 2.0),
        (60.55, 22.1, 2.0),
        (101.0, 18.25, 2.0),
        (140.8, 61.4, 2.0),
    ];
    let mut all = good.to_vec();
    all.push((0.5, 70.0, 2.0)); // touches the border
    all.push((60.0, 70.0, 7.0)); // too large
    all.push((170.0, 20.0, 2.0)); // two blobs 5 px apart: one component, too extended
    all.push((175.0, 20.0, 2.0));
    let img = gaussian_image(200, 100, &all);
    let t = otsu_threshold(&img).unwrap();
    assert!(t > 0.12 && t < 0.9, "Otsu threshold {t}");
    let mut opts = DetectOptions::for_grid(std::f64::consts::PI * 4.0 * 4.0, 12.0);
    opts.threshold = Threshold::Relative { fraction: 0.3 };
    let det = detect(&img, 200, 100, &opts);
    assert_eq!(det.rejected.touching_border, 1, "{:?}", det.rejected);
    assert_eq!(det.rejected.too_large, 1, "{:?}", det.rejected);
    assert_eq!(det.rejected.too_extended, 1, "{:?}", det.rejected);
    assert_eq!(det.blobs.len(), good.len());
    for (cx, cy, _) in good {
        let b = det
            .blobs
            .iter()
            .min_by(|a, b| {
                let da = (a.centroid_px[0] - cx).hypot(a.centroid_px[1] - cy);
                let db = (b.centroid_px[0] - cx).hypot(b.centroid_px[1] - cy);
                da.total_cmp(&db)
            })
            .unwrap();
        let e = (b.centroid_px[0] - cx).hypot(b.centroid_px[1] - cy);
        // A symmetric blob cut by a level set is recovered up to the pixel-grid sampling of
        // its rim: ~1e-3 px for sigma 2 px.
        eprintln!("detector: ({cx}, {cy}) off by {e} px");
        assert!(e < 0.02, "({cx}, {cy}): {:?}, {e} px", b.centroid_px);
    }
}

#[test]
fn matching_is_mutual_and_unique() {
    let a = [[0.0, 0.0], [1.0, 0.0], [10.0, 10.0], [50.0, 50.0]];
    let b = [[0.4, 0.0], [10.2, 9.9], [80.0, 80.0]];
    let m = match_mutual_nearest(&a, &b, 2.0);
    // b[0] is nearest to both a[0] and a[1]; only a[0] (its own nearest) gets it.
    assert_eq!(m, vec![(0, 0), (2, 1)]);
}

#[test]
fn figure9_quick_machinery_on_the_offset_pupil_rig() {
    let case = Case::new(
        "fig3",
        &scenes().join("lin-bajcsy-2001-fig3-dots.json"),
        &[],
    );
    let study = figure9(&case, &Settings::quick(1)).unwrap();
    assert_eq!(study.dots_total, 45);
    assert!(
        study
            .focus_override
            .as_deref()
            .is_some_and(|o| o.starts_with("camera.focus_distance_mm="))
    );
    // The pinhole render's dots are all found where they project.
    assert_eq!(study.reference.dots_found, 45);
    assert_eq!(study.reference.dots_matched_to_grid, 45);
    assert!(
        study.reference.vs_grid.rms_px.unwrap() < 0.1,
        "{:?}",
        study.reference.vs_grid
    );
    let keys: Vec<&str> = study.models.iter().map(|m| m.key.as_str()).collect();
    assert_eq!(keys, ["paper-si", "paper-f", "fitted"]);
    for m in &study.models {
        assert_eq!(m.dots.len(), 45);
        assert!(m.dots_matched <= m.dots_found && m.dots_matched <= 45);
        // Spot centroids through every model land close to the true directions: the median
        // dot within half a degree. (Not the RMS: with the quick settings' 500-ray spots the
        // top-row dots, imaged within ~10 px of the principal point where the spot straddles
        // the cone's tip, scatter by tens of px; one such dot alone moves the RMS past 1 deg.)
        assert!(
            m.spot_centroids.pairs >= 40,
            "{}: {:?}",
            m.key,
            m.spot_centroids
        );
        let mut errors: Vec<f64> = m.dots.iter().filter_map(|d| d.spot_error_deg).collect();
        errors.sort_by(f64::total_cmp);
        let median = errors[errors.len() / 2];
        assert!(
            median < 0.5,
            "{}: median {median} deg, {:?}",
            m.key,
            m.spot_centroids
        );
    }
    let names: Vec<&str> = study.images.iter().map(|i| i.name.as_str()).collect();
    assert!(
        names.contains(&"omni")
            && names.contains(&"reference")
            && names.contains(&"unwarped-fitted")
    );
    // Serialisable, images left out.
    let json = serde_json::to_value(&study).unwrap();
    assert!(json.get("images").is_none());
    assert_eq!(json["paper"]["rms_px"], 1.2029);
}

#[test]
fn views_project_their_own_directions() {
    let views = [
        View::Perspective {
            azimuth_deg: 35.0,
            elevation_deg: -12.0,
            horizontal_fov_deg: 70.0,
            width_px: 321,
            height_px: 200,
        },
        View::Panorama {
            azimuth_range_deg: [-180.0, 180.0],
            elevation_range_deg: [-10.0, 17.0],
            width_px: 720,
            height_px: 54,
        },
    ];
    for view in views {
        for i in 0..50 {
            let p = Vec2::new(
                (view.width() - 1) as f64 * seq(i, 1.0),
                (view.height() - 1) as f64 * seq(i, 1.9),
            );
            let q = view.project(&view.direction(p)).unwrap();
            assert!((q - p).norm() < 1e-9, "{view:?}: {p:?} -> {q:?}");
        }
    }
    // World up is the perspective view's up: a direction higher in elevation is higher in the
    // image (smaller y); increasing azimuth is to the right.
    let v = views[0];
    let c = v
        .project(&direction_from_az_el(
            35f64.to_radians(),
            -12f64.to_radians(),
        ))
        .unwrap();
    let up = v
        .project(&direction_from_az_el(
            35f64.to_radians(),
            -10f64.to_radians(),
        ))
        .unwrap();
    let right = v
        .project(&direction_from_az_el(
            37f64.to_radians(),
            -12f64.to_radians(),
        ))
        .unwrap();
    assert!(up.y < c.y && (up.x - c.x).abs() < 1e-9);
    assert!(right.x > c.x);
}

#[test]
fn world_plane_dots_helper_is_consistent() {
    // The dot pattern on a plane puts a dot at the plane centre (offset 0): the pinhole sees
    // it at the view centre.
    let plane = WorldObject::plane(
        "board",
        Vec3::new(1000.0, 0.0, 0.0),
        Vec3::new(-1.0, 0.0, 0.0),
        Vec3::new(0.0, 0.0, -1.0),
        200.0,
        200.0,
        Pattern::Dots {
            spacing: [100.0, 100.0],
            radius: 10.0,
            dot: [1.0; 3],
            background: [0.1; 3],
            offset: [0.0, 0.0],
        },
    )
    .unwrap();
    let world = World {
        environment: None,
        objects: vec![plane],
    };
    let view = View::Perspective {
        azimuth_deg: 0.0,
        elevation_deg: 0.0,
        horizontal_fov_deg: 10.0,
        width_px: 101,
        height_px: 101,
    };
    let img = render_view(&world, &view, &Vec3::zeros(), 4, 1);
    assert_eq!(img.get(50, 50), [1.0; 3]);
    assert!(img.get(0, 50)[0] < 0.2);
}
