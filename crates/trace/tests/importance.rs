//! The importance-sampled forward bundle against brute-force uniform sampling of the whole
//! cone of directions that contains the rig (issue #3 item 1). Brute force is unbiased by
//! construction (one chart leaf covering the cone, exact solid-angle weights) and shares
//! nothing with the quadtree search but the path tracer itself.
//!
//! Tolerance: both estimators are Monte Carlo; each comparison allows 4.5 combined standard
//! errors (delta-method errors for the ratio estimators), a false-alarm probability of about
//! 7e-6 per comparison for Gaussian errors. The seeds are fixed, so the outcome is stable.

mod common;

use katoptra_optics::math::direction_from_az_el;
use katoptra_optics::mirror::Cone;
use katoptra_optics::{Mirror, MirrorGeometry, MirrorShape, Rig, Vec3};
use katoptra_trace::PathClass;
use katoptra_trace::forward::{ImportanceRegion, trace_spot_in};
use nalgebra::Isometry3;

const BRUTE_RAYS: u64 = 24_000_000;
const IMPORTANCE_RAYS: u64 = 400_000;
const SIGMAS: f64 = 4.5;

/// A uniform cone from `w` that contains the mirror and the lens.
fn bounding_cone(rig: &Rig, w: &Vec3) -> ImportanceRegion {
    let (c, r) = rig.mirror.bounding_sphere();
    let lens = Vec3::new(0.0, 0.0, rig.camera.lens_z_system);
    let centre = (c + lens) / 2.0;
    let radius = ((c - centre).norm() + r)
        .max((lens - centre).norm() + rig.camera.lens.clear_radius_mm)
        * 1.05;
    let axis = centre - w;
    ImportanceRegion::uniform_cone(w, &axis, (radius / axis.norm()).asin())
}

fn close(name: &str, a: f64, sa: f64, b: f64, sb: f64) {
    let tol = SIGMAS * (sa * sa + sb * sb).sqrt();
    assert!(
        (a - b).abs() <= tol,
        "{name}: importance {a:.6e} vs brute force {b:.6e} (tolerance {tol:.2e})"
    );
}

fn compare(rig: &Rig, w: Vec3, classes: &[PathClass]) {
    compare_in(rig, &ImportanceRegion::build(rig, &w), classes);
}

/// [`compare`] for the importance estimate traced in a given region.
fn compare_in(rig: &Rig, region: &ImportanceRegion, classes: &[PathClass]) {
    let w = region.origin;
    let brute = trace_spot_in(rig, &bounding_cone(rig, &w), BRUTE_RAYS, 11);
    let imp = trace_spot_in(rig, region, IMPORTANCE_RAYS, 12);
    for &class in classes {
        let b = common::moments(&brute.hits, class, BRUTE_RAYS);
        let i = common::moments(&imp.hits, class, IMPORTANCE_RAYS);
        assert!(
            b.rays > 30,
            "{}: brute force found only {} rays; the case is too small",
            class.name(),
            b.rays
        );
        let n = class.name();
        close(
            &format!("{n} solid angle"),
            i.solid_angle,
            i.solid_angle_se,
            b.solid_angle,
            b.solid_angle_se,
        );
        for k in 0..2 {
            close(
                &format!("{n} centroid[{k}]"),
                i.centroid[k],
                i.centroid_se[k],
                b.centroid[k],
                b.centroid_se[k],
            );
        }
        close(
            &format!("{n} second moment"),
            i.var,
            i.var_se,
            b.var,
            b.var_se,
        );
        // Per ray traced, the importance estimate must be far more precise (its variance at
        // least 25 times smaller): that is its point.
        let per_ray = |se: f64, rays: u64| se * (rays as f64).sqrt();
        assert!(
            per_ray(i.solid_angle_se, IMPORTANCE_RAYS)
                < 0.2 * per_ray(b.solid_angle_se, BRUTE_RAYS),
            "{n}: importance sampling gained too little"
        );
    }
}

#[test]
fn offset_pupil_direct_image() {
    let rig = common::small_cone(10.0, 4.0, 40.0);
    compare(
        &rig,
        direction_from_az_el(0.3, 6f64.to_radians()) * 40.0,
        &[PathClass::Direct],
    );
}

#[test]
fn pupil_at_the_tip_direct_and_ghost() {
    // Near the upper elevation limit the defocused spot straddles the principal point, so
    // part of it lands on the side opposite to where it reflected: the ghost class.
    let rig = common::small_cone(10.0, 0.0, 20.0);
    compare(
        &rig,
        direction_from_az_el(0.3, 15.5f64.to_radians()) * 40.0,
        &[PathClass::Direct, PathClass::Ghost],
    );
}

#[test]
fn camera_sees_past_a_narrow_cone() {
    let mut rig = common::small_cone(10.0, 4.0, 40.0);
    let cone = MirrorShape::Cone(Cone::new(60f64.to_radians(), 10.0, 0.0));
    rig.mirror = Mirror::new(MirrorGeometry::Analytic(cone), 0.9, Isometry3::identity());
    compare(
        &rig,
        direction_from_az_el(0.3, -60f64.to_radians()) * 40.0,
        &[PathClass::Unreflected],
    );
}

/// A region searched for any sensor distance, built with the sensor at one distance and
/// traced with it at another, is unbiased there. The rig's sensor starts 42 mm behind the
/// lens (focused at 7 mm), where the direct image of a point 16 deg up is so large that most
/// of it falls outside the disk around the pixel grid; at 15 mm (focused at 10 mm) all of it
/// lands on the grid. A region searched with the sensor constraint at 42 mm leaves those
/// directions out, and this test shows that it would fail (its estimate is several times
/// too small), so the comparison can tell the two apart.
#[test]
fn one_region_serves_every_sensor_distance() {
    let far = common::small_cone(10.0, 4.0, 7.0);
    let w = direction_from_az_el(0.3, 16f64.to_radians()) * 40.0;
    let any = ImportanceRegion::build_for_any_sensor_distance(&far, &w);
    let at_far = ImportanceRegion::build(&far, &w);
    let mut near = far.clone();
    near.camera.sensor.distance_mm = common::focus(10.0);
    compare_in(&near, &any, &[PathClass::Direct]);
    // The same comparison of the region searched at 42 mm: its direct solid angle at 15 mm.
    let brute = trace_spot_in(&near, &bounding_cone(&near, &w), BRUTE_RAYS, 11);
    let b = common::moments(&brute.hits, PathClass::Direct, BRUTE_RAYS);
    let stale = trace_spot_in(&near, &at_far, IMPORTANCE_RAYS, 12);
    let s = common::moments(&stale.hits, PathClass::Direct, IMPORTANCE_RAYS);
    let tol = SIGMAS * (b.solid_angle_se.powi(2) + s.solid_angle_se.powi(2)).sqrt();
    assert!(
        b.solid_angle - s.solid_angle > 10.0 * tol,
        "the region searched at the far sensor distance was expected to miss much of the \
         direct image at the near one: {:.4e} sr against brute force {:.4e} sr",
        s.solid_angle,
        b.solid_angle
    );
}

/// A class no ray reached is bounded by `unreached_solid_angle_bound_sr`, which rests on
/// every sample's weight being at most the region's `max_weight` (checked here on the
/// quadtree region of the Figure 3 rig, whose leaves have different densities). At f/110000
/// (a 27 nm stop radius) the sampled region is about 1e3 times the pupil's bundle, and none
/// of 2,000 rays lands; the direct solid angle, scaled from f/11 by the pupil's area (a
/// factor of `(11 / 110000)^2`: the solid angle is proportional to the pupil area for a
/// pupil this small against the bundle's aberrations), must lie below the bound.
#[test]
fn a_class_no_ray_reached_is_below_its_bound() {
    let w = direction_from_az_el(20f64.to_radians(), 8f64.to_radians()) * 1000.0;
    let open = common::prototype(6.0, 11.0, 0.0, 10.68);
    let region = ImportanceRegion::build(&open, &w);
    let rays = 400_000;
    let spot = trace_spot_in(&open, &region, rays, 5);
    let max_w = region.max_weight() / rays as f64;
    assert!(spot.hits.iter().all(|h| h.weight <= max_w * (1.0 + 1e-12)));
    let direct: f64 = spot
        .hits
        .iter()
        .filter(|h| h.class == PathClass::Direct)
        .map(|h| h.weight)
        .sum();
    assert!(direct > 0.0);
    let closed = common::prototype(6.0, 110_000.0, 0.0, 10.68);
    let tiny = katoptra_trace::trace_spot(&closed, &w, 2000, 1);
    assert!(tiny.hits.is_empty(), "{} rays landed", tiny.hits.len());
    let bound = katoptra_estimate::unreached_solid_angle_bound_sr(&tiny).unwrap();
    let scaled = direct * (11.0f64 / 110_000.0).powi(2);
    assert!(
        bound >= scaled,
        "bound {bound:.3e} sr below {scaled:.3e} sr"
    );
}
