//! Property tests over random rigs (issue #8 item 3; docs/reliability.md#properties). Each
//! property runs on a few dozen random rigs with a fixed proptest seed, so a run takes
//! seconds and its outcome is reproducible; the Monte Carlo comparisons allow 4.5 combined
//! standard errors (a false alarm about once in 1.5e5 comparisons for Gaussian errors).
//!
//! - No NaN or infinity in spots, footprints or rendered layers.
//! - The collected solid angle never exceeds what the pupil (and the mirror) can subtend.
//! - Flux is conserved between the forward (spot) and backward (footprint) estimates.
//! - Spots do not change when the whole rig is rotated about its axis.

mod common;

use katoptra_estimate::film::{Layer, render};
use katoptra_estimate::{footprint_stats, spot_stats};
use katoptra_optics::math::direction_from_az_el;
use katoptra_optics::mirror::{Cone, PlaneMirror, Quadric, QuadricKind};
use katoptra_optics::world::{Pattern, World};
use katoptra_optics::{
    ApertureStop, Camera, EntrancePupil, Mirror, MirrorGeometry, MirrorShape, Rig, ThinLens, Vec2,
    Vec3,
};
use katoptra_trace::render::{PixelWindow, RenderSettings};
use katoptra_trace::{Fate, PathClass, trace_footprint, trace_spot};
use nalgebra::Isometry3;
use proptest::prelude::*;
use proptest::test_runner::RngSeed;

const SIGMAS: f64 = 4.5;

fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        rng_seed: RngSeed::Fixed(0x8a70_0008),
        failure_persistence: None,
        max_shrink_iters: 64,
        ..ProptestConfig::default()
    }
}

/// A random rig: a cone, a paraboloid, a hyperboloid or a plane mirror above a thin-lens
/// camera with a random stop (position and size) and focus.
#[derive(Clone, Debug)]
struct RigSpec {
    mirror: u8,
    param: f64,
    lens_from_viewpoint: f64,
    f_number: f64,
    stop_z_frac: f64,
    focus_mm: f64,
}

impl RigSpec {
    fn build(&self) -> Rig {
        let f = 6.0;
        let lens = ThinLens::new(f, 3.0);
        let stop = ApertureStop {
            radius_mm: f / (2.0 * self.f_number),
            z_mm: self.stop_z_frac * f,
        };
        let shape = match self.mirror {
            0 => MirrorShape::Cone(Cone::new(self.param.to_radians(), 20.0, 0.0)),
            1 => MirrorShape::Quadric(Quadric::new(
                QuadricKind::Paraboloid {
                    focal_length: self.param / 10.0,
                },
                20.0,
            )),
            2 => MirrorShape::Quadric(Quadric::new(
                QuadricKind::Hyperboloid {
                    k: self.param / 10.0,
                    c: 40.0,
                },
                15.0,
            )),
            _ => MirrorShape::Plane(PlaneMirror {
                distance: self.param / 5.0,
                radius: 30.0,
            }),
        };
        let camera = Camera::new(
            lens,
            stop,
            common::xc77(common::focus(self.focus_mm)),
            self.lens_from_viewpoint,
        );
        Rig {
            camera,
            mirror: Mirror::new(MirrorGeometry::Analytic(shape), 0.9, Isometry3::identity()),
            occluders: vec![],
        }
    }
}

fn rig_spec() -> impl Strategy<Value = RigSpec> {
    (
        0u8..4,
        60.0f64..130.0,
        2.0f64..12.0,
        1.4f64..16.0,
        -1.0f64..1.0,
        20.0f64..2000.0,
    )
        .prop_map(
            |(mirror, param, lens_from_viewpoint, f_number, stop_z_frac, focus_mm)| RigSpec {
                mirror,
                param,
                lens_from_viewpoint,
                f_number,
                stop_z_frac,
                focus_mm,
            },
        )
}

/// A world point on the camera side of the mirror's viewpoint (elevation -30..30 deg), 50 to
/// 5000 mm away.
fn world_point() -> impl Strategy<Value = (f64, f64, f64)> {
    (-3.2f64..3.2, -30.0f64..30.0, 50.0f64..5000.0)
}

fn all_finite(xs: &[f64]) -> bool {
    xs.iter().all(|x| x.is_finite())
}

/// Solid angle (sr) of the ball of radius `a` about `c` seen from `w`, an upper bound on
/// that of any disk of radius `a` centred at `c`: `2 pi (1 - sqrt(1 - a^2/d^2))`, the whole
/// sphere when `w` is inside the ball.
fn ball_solid_angle(w: &Vec3, c: &Vec3, a: f64) -> f64 {
    let d = (w - c).norm();
    if d <= a {
        return 4.0 * std::f64::consts::PI;
    }
    2.0 * std::f64::consts::PI * (1.0 - (1.0 - (a / d).powi(2)).sqrt())
}

fn pupil(rig: &Rig) -> (Vec3, f64) {
    match rig.camera.entrance_pupil() {
        EntrancePupil::Finite { z_mm, radius_mm } => (
            Vec3::new(0.0, 0.0, rig.camera.lens_z_system + z_mm),
            radius_mm,
        ),
        EntrancePupil::AtInfinity { .. } => {
            unreachable!("the stop is never at the front focal plane here")
        }
    }
}

proptest! {
    #![proptest_config(config(24))]

    /// No NaN or infinity anywhere in a spot, a footprint or a rendered window.
    #[test]
    fn no_nan_in_spots_footprints_or_images(
        spec in rig_spec(),
        (az, el, dist) in world_point(),
        (px, py) in (0.0f64..768.0, 0.0f64..493.0),
    ) {
        let rig = spec.build();
        let w = direction_from_az_el(az, el.to_radians()) * dist;
        if rig.mirror.contains(&w) {
            return Ok(());
        }
        let spot = trace_spot(&rig, &w, 4000, 3);
        let stats = spot_stats(&spot, rig.camera.sensor.principal_point_px);
        for s in [&stats.direct, &stats.ghost, &stats.unreflected].into_iter().flatten() {
            prop_assert!(all_finite(&[
                s.solid_angle_sr, s.solid_angle_se_sr.unwrap_or(0.0), s.centroid_px[0], s.centroid_px[1],
                s.centroid_se_px[0], s.centroid_se_px[1], s.rms_px, s.radial_rms_px,
                s.tangential_rms_px, s.ee50_px, s.ee80_px,
            ]) && all_finite(&s.bbox_px), "{s:?}");
        }
        let fp = trace_footprint(&rig, Vec2::new(px, py), 2000, 4);
        prop_assert_eq!(fp.counts.total_rays(), 2000);
        let fs = footprint_stats(&fp);
        for c in [&fs.direct, &fs.ghost, &fs.unreflected, &fs.blocked, &fs.missed] {
            prop_assert!(c.fraction.is_finite());
            for a in [&c.azimuth_offset_deg, &c.elevation_deg].into_iter().flatten() {
                prop_assert!(all_finite(&[a.mean, a.circular_mean, a.q05, a.q50, a.q95]), "{a:?}");
            }
        }
        let world = World {
            environment: Some(Pattern::Checker { period: [20.0, 10.0], colors: [[1.0; 3], [0.2; 3]] }),
            objects: vec![],
        };
        let sensor = rig.camera.sensor;
        let window = PixelWindow {
            x0: (px as u32).min(sensor.width_px - 8),
            y0: (py as u32).min(sensor.height_px - 8),
            width: 8,
            height: 8,
        };
        let film = render(&rig, &world, &RenderSettings { spp: 2, seed: 5, window }, &|_| {});
        let image = film.resolve([sensor.width_px, sensor.height_px], 2, 5);
        for layer in Layer::ALL {
            for v in image.layer(layer).iter().chain(image.layer_variance(layer)) {
                prop_assert!(v.iter().all(|c| c.is_finite()), "{layer:?} {v:?}");
            }
        }
        for v in image.azimuth_deg.iter().chain(&image.elevation_deg).chain(&image.mirror_fraction) {
            prop_assert!(v.is_finite());
        }
    }

    /// The solid angle a point's rays are collected from is bounded: the unreflected class by
    /// the entrance pupil's solid angle from the point; a plane mirror's reflected image by
    /// the pupil's solid angle from the point's mirror image; every class together by the
    /// pupil plus the mirror's bounding sphere (a ray reaching the camera meets one of them
    /// first). Each within the estimate's 4.5 standard errors.
    #[test]
    fn collected_solid_angle_never_exceeds_what_the_pupil_subtends(
        spec in rig_spec(),
        (az, el, dist) in world_point(),
    ) {
        let rig = spec.build();
        let w = direction_from_az_el(az, el.to_radians()) * dist;
        if rig.mirror.contains(&w) {
            return Ok(());
        }
        let spot = trace_spot(&rig, &w, 20_000, 7);
        let stats = spot_stats(&spot, rig.camera.sensor.principal_point_px);
        let (pc, pr) = pupil(&rig);
        let pupil_bound = ball_solid_angle(&w, &pc, pr);
        let (mc, mr) = rig.mirror.bounding_sphere();
        let mirror_bound = ball_solid_angle(&w, &mc, mr);
        let mut total = 0.0;
        let mut total_se2 = 0.0;
        for s in [&stats.direct, &stats.ghost, &stats.unreflected].into_iter().flatten() {
            total += s.solid_angle_sr;
            total_se2 += s.solid_angle_se_sr.unwrap().powi(2);
        }
        prop_assert!(total <= pupil_bound + mirror_bound + SIGMAS * total_se2.sqrt(),
            "total {total} vs {pupil_bound} + {mirror_bound}");
        if let Some(u) = &stats.unreflected {
            prop_assert!(u.solid_angle_sr <= pupil_bound + SIGMAS * u.solid_angle_se_sr.unwrap(),
                "unreflected {} vs pupil {pupil_bound}", u.solid_angle_sr);
        }
        if let MirrorShape::Plane(p) = rig.mirror.reference_shape().unwrap() {
            let image = Vec3::new(w.x, w.y, 2.0 * p.distance - w.z);
            let bound = 0.9 * ball_solid_angle(&image, &pc, pr);
            for s in [&stats.direct, &stats.ghost].into_iter().flatten() {
                prop_assert!(s.solid_angle_sr <= bound + SIGMAS * s.solid_angle_se_sr.unwrap(),
                    "reflected {} vs mirror-image bound {bound}", s.solid_angle_sr);
            }
        }
    }
}

proptest! {
    #![proptest_config(config(12))]

    /// Forward and backward estimates of one flux. A plane mirror images a world point `w`
    /// to its mirror image `w'`; with the sensor focused on `w'`, every backward ray from the
    /// image pixel that leaves the rig as a direct ray passes through `w`. The solid angle
    /// collected from `w` (forward) is then, changing variables from directions at `w` to
    /// points `q` of the entrance pupil (dOmega = cos(theta) dA / r^2, r = |w' - q|),
    /// `Omega = rho * A * E_q[ 1(q's ray is direct) cos(theta)/r^2 ]`, which the backward
    /// footprint (uniform over the pupil of area A) estimates sample by sample.
    #[test]
    fn forward_and_backward_estimates_of_the_collected_flux_agree(
        distance in 15.0f64..60.0,
        lens_from_origin in 0.0f64..20.0,
        f_number in 1.4f64..8.0,
        stop_z_frac in -0.8f64..0.8,
        (az, el, dist) in (-3.2f64..3.2, 50.0f64..75.0, 30.0f64..400.0),
    ) {
        let f = 6.0;
        let w = direction_from_az_el(az, el.to_radians()) * dist;
        let image = Vec3::new(w.x, w.y, 2.0 * distance - w.z);
        let s_o = image.z + lens_from_origin;
        let mut rig = common::plane_rig(distance, f_number, f * s_o / (s_o - f), lens_from_origin);
        rig.camera = Camera::new(
            rig.camera.lens,
            ApertureStop { radius_mm: rig.camera.stop.radius_mm, z_mm: stop_z_frac * f },
            rig.camera.sensor,
            lens_from_origin,
        );
        let rho = 0.8;
        rig.mirror = Mirror::new(rig.mirror.geometry.clone(), rho, Isometry3::identity());
        let rays = 40_000u64;
        let spot = trace_spot(&rig, &w, rays, 21);
        let stats = spot_stats(&spot, rig.camera.sensor.principal_point_px);
        let Some(fwd) = stats.direct.as_ref() else {
            // The point's image is off the sensor: nothing to compare.
            return Ok(());
        };
        // In focus: the spot is a point (thin lens, plane mirror), well inside the sensor.
        prop_assert!(fwd.rms_px < 1e-6, "{fwd:?}");
        let c = Vec2::new(fwd.centroid_px[0], fwd.centroid_px[1]);
        let (pc, pr) = pupil(&rig);
        let area = std::f64::consts::PI * pr * pr;
        let fp = trace_footprint(&rig, c, rays, 22);
        let mut sum = 0.0;
        let mut sum2 = 0.0;
        for s in &fp.samples {
            if s.fate != Fate::Direct {
                continue;
            }
            // Unfold the escaped ray back through the mirror to the pupil plane.
            let o = s.world_ray.origin;
            let d = s.world_ray.dir;
            let d_unfolded = Vec3::new(d.x, d.y, -d.z);
            let t = (o.z - pc.z) / d_unfolded.z;
            let q = o - d_unfolded * t;
            prop_assert!((q.xy() - pc.xy()).norm() <= pr * (1.0 + 1e-9), "{q:?} outside the pupil");
            let r = image - q;
            let g = s.throughput * r.z.abs() / r.norm().powi(3);
            sum += g;
            sum2 += g * g;
        }
        let n = rays as f64;
        let mean = sum / n;
        let back = area * mean;
        let back_se = area * ((sum2 / n - mean * mean).max(0.0) / (n - 1.0)).sqrt();
        let tol = SIGMAS * (back_se.powi(2) + fwd.solid_angle_se_sr.unwrap().powi(2)).sqrt() + 1e-12 * back;
        prop_assert!((fwd.solid_angle_sr - back).abs() <= tol,
            "forward {} +- {} vs backward {back} +- {back_se}", fwd.solid_angle_sr, fwd.solid_angle_se_sr.unwrap());
        prop_assert!(fp.counts.rays_of(PathClass::Direct) > 0);
    }
}

proptest! {
    #![proptest_config(config(48))]

    /// Rotating the world point about the axis (the rig is symmetric about it) rotates its
    /// spot about the principal point by the same angle and leaves its solid angle alone,
    /// within the estimates' standard errors. World points from 50 mm to 3 m (far points once
    /// lost precision near the cone's tip: `far_points_keep_flux_near_the_cone_tip` below).
    /// About a quarter of the cases have a direct image well inside the sensor and are
    /// compared.
    #[test]
    fn spots_are_invariant_under_rotation_about_the_axis(
        spec in rig_spec(),
        (az, el, dist) in (-3.2f64..3.2, -30.0f64..30.0, 50.0f64..3000.0),
        gamma in -3.2f64..3.2,
    ) {
        let rig = spec.build();
        let w = direction_from_az_el(az, el.to_radians()) * dist;
        if rig.mirror.contains(&w) {
            return Ok(());
        }
        let (s, c) = gamma.sin_cos();
        let rot = |v: Vec2| Vec2::new(c * v.x - s * v.y, s * v.x + c * v.y);
        let w2 = Vec3::new(c * w.x - s * w.y, s * w.x + c * w.y, w.z);
        let sensor = rig.camera.sensor;
        let a = spot_stats(&trace_spot(&rig, &w, 20_000, 31), sensor.principal_point_px);
        let b = spot_stats(&trace_spot(&rig, &w2, 20_000, 32), sensor.principal_point_px);
        // Only spots well inside the sensor in both placements: the rectangular sensor is
        // the one part of the rig that is not symmetric.
        let inside = |st: &katoptra_estimate::SpotClassStats| {
            st.bbox_px[0] > 2.0 && st.bbox_px[1] > 2.0
                && st.bbox_px[2] < sensor.width_px as f64 - 3.0
                && st.bbox_px[3] < sensor.height_px as f64 - 3.0
        };
        // Direct images only: a ghost image is formed next to the tip (see below).
        let merged = |st: &katoptra_estimate::SpotStats| match (&st.direct, &st.ghost) {
            (Some(d), None) => Some(d.clone()),
            _ => None,
        };
        let (Some(da), Some(db)) = (merged(&a), merged(&b)) else {
            return Ok(());
        };
        if !inside(&da) || !inside(&db) || da.rays < 50 || db.rays < 50 {
            return Ok(());
        }
        let tol = SIGMAS * (da.solid_angle_se_sr.unwrap().powi(2) + db.solid_angle_se_sr.unwrap().powi(2)).sqrt()
            + 1e-9 * da.solid_angle_sr;
        prop_assert!((da.solid_angle_sr - db.solid_angle_sr).abs() <= tol,
            "solid angle {} vs {}", da.solid_angle_sr, db.solid_angle_sr);
        // Centroids compared in sensor millimetres (the pixels are not square).
        let ca = sensor.pixel_to_sensor(Vec2::new(da.centroid_px[0], da.centroid_px[1]));
        let cb = sensor.pixel_to_sensor(Vec2::new(db.centroid_px[0], db.centroid_px[1]));
        let expected = rot(ca);
        for k in 0..2 {
            let pitch = [sensor.pitch_x_mm, sensor.pitch_y_mm];
            // Standard errors in mm, from both centroids' errors (either axis can map onto
            // either after the rotation).
            let se = pitch[0].max(pitch[1])
                * (da.centroid_se_px[0].max(da.centroid_se_px[1]).powi(2)
                    + db.centroid_se_px[0].max(db.centroid_se_px[1]).powi(2))
                .sqrt();
            prop_assert!((cb[k] - expected[k]).abs() <= SIGMAS * se + 1e-9,
                "axis {k}: {} vs rotated {} (se {se})", cb[k], expected[k]);
        }
    }
}

/// Regression test (docs/reliability.md#fixed-problems): the ghost image of a point 1.6 m
/// away through a 60 deg cone is formed by rays that meet the cone within ~0.01 mm of its
/// tip. With the lateral quadratic solved about the ray's origin (coefficients of order
/// |origin|^2) it lost precision near its double root at the tip, and the collected solid
/// angle changed by up to 50% with the point's azimuth; traced from 50 mm before the mirror
/// it was the same for every azimuth (found by the rotation property). Solved about the
/// ray's closest approach to the apex (`Cone::intersect` and the vectorised chain) the two
/// agree for every azimuth.
#[test]
fn far_points_keep_flux_near_the_cone_tip() {
    let spec = RigSpec {
        mirror: 0,
        param: 60.0,
        lens_from_viewpoint: 4.097957114184172,
        f_number: 5.063538733911457,
        stop_z_frac: 0.24785085319938985,
        focus_mm: 20.0,
    };
    let rig = spec.build();
    let w = direction_from_az_el(0.0, -20.955950502442807f64.to_radians()) * 1570.1967997778604;
    let ghost = |gamma: f64| {
        let (s, c) = gamma.sin_cos();
        let w2 = Vec3::new(c * w.x - s * w.y, s * w.x + c * w.y, w.z);
        let st = spot_stats(
            &trace_spot(&rig, &w2, 20_000, 31),
            rig.camera.sensor.principal_point_px,
        );
        let g = st.ghost.expect("a ghost image");
        (g.solid_angle_sr, g.solid_angle_se_sr.unwrap())
    };
    let (a, sa) = ghost(0.0);
    for gamma in [0.7, 1.4, 2.0] {
        let (b, sb) = ghost(gamma);
        assert!(
            (a - b).abs() <= SIGMAS * (sa * sa + sb * sb).sqrt(),
            "gamma {gamma}: {a:e} +- {sa:e} vs {b:e} +- {sb:e}"
        );
    }
}
