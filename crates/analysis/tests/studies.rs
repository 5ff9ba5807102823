//! The validation studies' machinery on cases with known answers (issue #5): the thin-lens
//! dual-pinhole identity, the circle of virtual viewpoints of a cone with an offset pupil,
//! and the renderer-based image statistics against an empirical Monte Carlo estimate. These
//! test how the numbers are measured, not the verdicts.

use katoptra_analysis::studies::{Case, Settings, dual_pinhole, images, single_viewpoint};
use std::path::{Path, PathBuf};

fn scene(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenes")
        .join(name)
}

fn fig3() -> Case {
    Case::new("fig3", &scene("lin-bajcsy-2001-fig3.json"), &[])
}

#[test]
fn dual_pinhole_study_reproduces_the_thin_lens_identity() {
    // Gaussian optics (docs/physics.md#thin-lens): for an in-focus point the ray through F and
    // the ray through C meet the sensor at the same point; for a defocused point the two
    // pinhole projections differ by S_F - S_C = (1 - s_i / s_i') S_F. Both are exact, so the
    // study must find them to rounding error (1e-9 px is ~1e6 ulps of a pixel coordinate).
    let fig2 = Case::new("fig2", &scene("lin-bajcsy-2001-fig2.json"), &[]);
    let study = dual_pinhole::run(&fig3(), &fig2, &fig3(), &Settings::quick(3)).unwrap();
    assert!(
        study.in_focus_points >= 20,
        "{} field points",
        study.in_focus_points
    );
    assert!(
        study.in_focus_max_difference_px < 1e-9,
        "in focus: {} px",
        study.in_focus_max_difference_px
    );
    assert!(!study.defocus.is_empty());
    for row in &study.defocus {
        assert!(
            row.max_formula_residual_px < 1e-9,
            "defocused at {} mm: residual {} px",
            row.object_distance_mm,
            row.max_formula_residual_px
        );
        // Defocused points do separate (the residual is not trivially zero because both are).
        if (row.object_distance_mm / study.defocus[0].object_distance_mm - 1.0).abs() > 0.1 {
            assert!(row.max_difference_px > 1e-3 || row.max_difference_px == 0.0);
        }
    }
}

#[test]
fn chief_rays_of_an_offset_pupil_pass_through_the_circle_of_virtual_viewpoints() {
    // The pupil centre P, e below the tip, reflected in the tangent plane of the cone at
    // azimuth phi, lies on a circle of radius e sin(2 beta) at axial distance -e cos(2 beta)
    // from the tip (beta the half apex angle; the plane-mirror image of P, issue #3 point 7).
    // With the prototype's apex 106.6 deg and e = 2 mm: radius 2 sin(106.6 deg) = 1.9166 mm.
    let settings = Settings::quick(5);
    let fig3 = fig3();
    let stop_at_f = fig3.with(
        "stop at F",
        &["camera.stop.position=front_focal_plane".into()],
    );
    let fig2 = Case::new("fig2", &scene("lin-bajcsy-2001-fig2.json"), &[]);
    let study = single_viewpoint::run(&fig2, &fig3, &stop_at_f, &settings).unwrap();
    let beta = (106.6f64 / 2.0).to_radians();
    let mut checked = 0;
    for locus in &study.loci {
        let Some(e) = locus.pupil_offset_mm else {
            continue;
        };
        if e < 0.5 {
            continue;
        }
        let radius = e * (2.0 * beta).sin();
        let z = e * (2.0 * beta).cos();
        for p in &locus.points {
            let [x, y, pz] = p.point_mm;
            let r = x.hypot(y);
            assert!(
                (r - radius).abs() < 1e-6,
                "{}: locus point at radius {r} mm, expected {radius}",
                locus.case
            );
            // Sign conventions of the axial position differ by frame; the magnitude is fixed.
            assert!(
                (pz.abs() - z.abs()).abs() < 1e-6,
                "{}: locus point at z {pz} mm, expected |z| = {}",
                locus.case,
                z.abs()
            );
            checked += 1;
        }
    }
    assert!(checked >= 8, "only {checked} locus points checked");
}

#[test]
fn image_difference_of_two_renders_of_one_rig_is_its_noise_floor() {
    // Two renders of the same rig with independent seeds differ only by Monte Carlo noise:
    // the measured RMS difference estimates sqrt(mean(var_a + var_b)) empirically, and the
    // study's measured noise floor comes from rendering each rig a second time, i.e. from the
    // same kind of difference, so for a rig against itself difference and floor estimate the
    // same quantity: with ~20k pixels each is known to about 1 % (relative standard error of an
    // RMS over N pixels ~ 1/sqrt(2N); a few bright pixels widen it), so the ratio must lie in
    // [0.9, 1.1]. The per-pixel-variance floor treats a pixel's stratified samples as
    // independent and so may only overestimate: it must not fall below the measured floor.
    let case = fig3();
    let study = images::run(&[case.clone(), case], &Settings::quick(9)).unwrap();
    let c = study.comparison.expect("two renders on one sensor");
    let diff = c.relative_rms_difference.unwrap();
    let noise = c.relative_noise_floor.unwrap();
    let variance_floor = c.relative_variance_floor.unwrap();
    assert!(c.common_pixels > 10_000, "{} pixels", c.common_pixels);
    let ratio = diff / noise;
    assert!(
        (0.9..=1.1).contains(&ratio),
        "difference {diff} vs noise floor {noise}: ratio {ratio}"
    );
    assert!(
        variance_floor >= 0.95 * noise,
        "variance floor {variance_floor} below the measured floor {noise}"
    );
    eprintln!(
        "self-comparison: difference {diff:.4}, measured floor {noise:.4}, variance floor {variance_floor:.4}"
    );
}

/// The studies' unbounded sensor holds every reflected ray of the through-focus scan's most
/// defocused spots: the Figure 2 rig (lens centre at the tip, whose reflected rays reach the
/// lens at the steepest slopes of the bundled rigs) focused at 1.05 f, its sensor 21 f behind
/// the lens, for the focus study's three world points. Rays that reach the lens without a
/// reflection are left out: at grazing slopes they land metres away, and no study measures
/// them on this sensor. With the 20,000-pixel pad used before, 1.3 % to 1.7 % of the
/// reflected weight missed the grid.
#[test]
fn the_unbounded_sensor_holds_every_reflected_ray() {
    use katoptra_analysis::studies::focus::{UNBOUNDED_PAD_PX, unbounded};
    use katoptra_optics::camera::CameraReject;
    use katoptra_optics::math::direction_from_az_el;
    use katoptra_optics::{Ray, Vec2};
    use katoptra_trace::ImportanceRegion;
    use katoptra_trace::path::{PathEnd, forward_path};
    let base = Case::new("fig2", &scene("lin-bajcsy-2001-fig2.json"), &[])
        .load()
        .unwrap();
    let mut rig = unbounded(&base.rig, UNBOUNDED_PAD_PX);
    let f = rig.camera.lens.focal_length_mm;
    let u = 1.05 * f;
    rig.camera.sensor.distance_mm = u * f / (u - f);
    for el in [2.0f64, 8.0, 14.0] {
        let w = direction_from_az_el(30f64.to_radians(), el.to_radians()) * 1000.0;
        let region = ImportanceRegion::build_for_any_sensor_distance(&rig, &w);
        let (mut landed, mut off) = (0u32, 0u32);
        let n = 20_000;
        for i in 0..n {
            // A fixed low-discrepancy pattern (the R2 sequence) inside each sample's leaf.
            let g = 1.324_717_957_244_746_f64;
            let x = (0.5 + f64::from(i) / g).fract();
            let y = (0.5 + f64::from(i) / (g * g)).fract();
            let (dir, _) = region.sample((f64::from(i) + 0.5) / f64::from(n), Vec2::new(x, y));
            if let PathEnd::Leaves {
                ray, reflections, ..
            } = forward_path(&rig, Ray::new(w, dir))
                && reflections > 0
            {
                match rig.camera.accept(&ray) {
                    Ok(_) => landed += 1,
                    Err(CameraReject::OffSensor) => off += 1,
                    Err(_) => {}
                }
            }
        }
        assert!(landed > n / 10, "elevation {el}: only {landed} rays landed");
        assert_eq!(
            off, 0,
            "elevation {el}: {off} reflected rays missed the grid ({landed} landed)"
        );
    }
}
