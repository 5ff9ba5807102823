//! Closed-form checks of the analytic mirrors: the focal properties of the conics, the
//! paraxial focus of a sphere, the virtual image of a plane mirror (alone and with the
//! camera), and the cone's tangent-plane images and circle of virtual viewpoints
//! (docs/physics.md#mirrors, #cone, #conic-mirrors).
//!
//! Tolerances: the scenes span at most ~300 mm, so a coordinate carries about
//! 300 * 2^-53 = 3e-14 mm of rounding; intersection, normal and reflection add a few dozen
//! operations. The distance from a focus to a reflected line is that rounding times the
//! lever arm over the ray's length (< 10), so ~1e-12 mm; the tests allow 1e-9 mm relative to
//! the scene scale, three orders above the budget and far below any optical effect.

mod common;

use common::*;
use katoptra_optics::math::{Ray, Vec2, Vec3, direction_from_az_el, elevation, reflect};
use katoptra_optics::mirror::{Cone, PlaneMirror, Quadric, QuadricKind};
use katoptra_optics::{Mirror, MirrorGeometry, MirrorHit, MirrorShape, SurfaceSide};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use std::f64::consts::TAU;

const TOL: f64 = 1e-9;

fn analytic(shape: MirrorShape) -> Mirror {
    Mirror::new(MirrorGeometry::Analytic(shape), 1.0, Isometry3::identity())
}

fn front_hit(m: &Mirror, ray: &Ray) -> MirrorHit {
    let hit = m.intersect(ray, f64::INFINITY).expect("the ray must hit");
    assert_eq!(hit.side, SurfaceSide::Front, "hit {hit:?}");
    assert!(hit.normal.dot(&ray.dir) < 0.0);
    hit
}

/// Paraboloid height `z = r^2 / (4F) - F` (focus at the origin), computed here.
fn paraboloid_z(f: f64, r: f64) -> f64 {
    r * r / (4.0 * f) - f
}

#[test]
fn paraboloid_sends_axis_parallel_rays_through_its_virtual_focus() {
    // z = r^2/(4F) - F, convex toward the camera: rays travelling up the axis reflect away
    // from the virtual focus at the origin, and rays aimed at the focus leave parallel to
    // the axis, toward the camera (the orthographic camera's rays).
    let f = 10.0;
    let m = analytic(MirrorShape::Quadric(Quadric::new(
        QuadricKind::Paraboloid { focal_length: f },
        40.0,
    )));
    let mut rng = Pcg64::seed_from_u64(10);
    for _ in 0..500 {
        let r = 40.0 * rng.random::<f64>().sqrt();
        let phi = rng.random::<f64>() * TAU;
        let (x, y) = (r * phi.cos(), r * phi.sin());
        let ray = Ray::new(Vec3::new(x, y, -100.0), Vec3::z());
        let hit = front_hit(&m, &ray);
        assert!((hit.point.z - paraboloid_z(f, r)).abs() < TOL * 100.0);
        let out = reflect(&ray.dir, &hit.normal);
        // Reflected z component 1 - 2 n_z^2 = 1 - 2 / (1 + (r / 2F)^2): back toward the
        // camera inside r = 2F, outward and up beyond it.
        let out_z = 1.0 - 2.0 / (1.0 + (r / (2.0 * f)).powi(2));
        assert!(
            (out.z - out_z).abs() < 1e-12,
            "r = {r}: out_z {} vs {out_z}",
            out.z
        );
        let miss = point_line_distance(&Vec3::zeros(), &hit.point, &out);
        assert!(
            miss < TOL * 100.0,
            "r = {r}: the line misses the focus by {miss:e}"
        );
        // Behind the mirror: the focus is on the backward extension.
        assert!((Vec3::zeros() - hit.point).dot(&out) < 0.0);

        // The converse: a world ray aimed at the focus reflects parallel to the axis.
        let p = Vec3::new(x, y, paraboloid_z(f, r));
        let start = p + (p - Vec3::zeros()).normalize() * 50.0;
        let ray = ray_to(start, Vec3::zeros());
        let hit = front_hit(&m, &ray);
        assert!((hit.point - p).norm() < TOL * 100.0);
        let out = reflect(&ray.dir.normalize(), &hit.normal);
        assert!(
            (out + Vec3::z()).norm() < TOL,
            "r = {r}: reflected {out:?} is not -z"
        );
    }
}

#[test]
fn posed_paraboloid_keeps_its_focus_at_the_posed_point() {
    // A decentred and tilted mirror: rays parallel to its tilted axis reflect through the
    // posed focus (the pose is an isometry of the whole reflection geometry).
    let f = 10.0;
    let pose = Isometry3::from_parts(
        Translation3::new(0.4, -0.25, 1.5),
        UnitQuaternion::from_euler_angles(2f64.to_radians(), -1f64.to_radians(), 0.3),
    );
    let m = Mirror::new(
        MirrorGeometry::Analytic(MirrorShape::Quadric(Quadric::new(
            QuadricKind::Paraboloid { focal_length: f },
            40.0,
        ))),
        1.0,
        pose,
    );
    let axis = pose.rotation * Vec3::z();
    let focus = pose.translation.vector;
    for (x, y) in [(0.5, 0.0), (10.0, -3.0), (-25.0, 20.0)] {
        let start = pose * nalgebra::Point3::new(x, y, -100.0);
        let ray = Ray::new(start.coords, axis);
        let hit = front_hit(&m, &ray);
        let out = reflect(&ray.dir, &hit.normal);
        let miss = point_line_distance(&focus, &hit.point, &out);
        assert!(miss < TOL * 100.0, "miss {miss:e}");
    }
}

/// Hyperboloid sheet height (Baker and Nayar's form with z reversed), computed here:
/// `z = -c/2 + sqrt((c^2/4)(k-2)/k + r^2 (k/2 - 1))`.
fn hyperboloid_z(k: f64, c: f64, r: f64) -> f64 {
    -c / 2.0 + (c * c / 4.0 * (k - 2.0) / k + r * r * (k / 2.0 - 1.0)).sqrt()
}

#[test]
fn a_ray_aimed_at_one_hyperboloid_focus_reflects_through_the_other() {
    let mut rng = Pcg64::seed_from_u64(11);
    for (k, c, rim) in [(4.0, 1000.0, 500.0), (6.0, 80.0, 40.0), (11.0, 30.0, 25.0)] {
        let m = analytic(MirrorShape::Quadric(Quadric::new(
            QuadricKind::Hyperboloid { k, c },
            rim,
        )));
        let far = Vec3::new(0.0, 0.0, -c);
        for _ in 0..300 {
            let r = rim * rng.random::<f64>().sqrt();
            let phi = rng.random::<f64>() * TAU;
            let p = Vec3::new(r * phi.cos(), r * phi.sin(), hyperboloid_z(k, c, r));
            // From the world, toward the inner focus at the origin.
            let start = p * 3.0;
            let hit = front_hit(&m, &ray_to(start, Vec3::zeros()));
            let scale = start.norm();
            assert!(
                (hit.point - p).norm() < TOL * scale,
                "hit {:?} vs {p:?}",
                hit.point
            );
            let out = reflect(&(-start), &hit.normal);
            let miss = point_line_distance(&far, &hit.point, &out);
            assert!(miss < TOL * scale, "k {k}, c {c}: misses -c by {miss:e}");
            assert!((far - hit.point).dot(&out) > 0.0, "toward the camera focus");
            // Converse: from the camera at -c, the reflected ray's backward extension
            // passes through the viewpoint at the origin.
            let ray = ray_to(far, p);
            let hit = front_hit(&m, &ray);
            let out = reflect(&ray.dir, &hit.normal);
            let miss = point_line_distance(&Vec3::zeros(), &hit.point, &out);
            assert!(miss < TOL * scale, "k {k}, c {c}: misses 0 by {miss:e}");
        }
    }
}

#[test]
fn ellipsoid_rays_from_one_focus_pass_through_the_other() {
    let mut rng = Pcg64::seed_from_u64(12);
    for (c, a) in [(60.0, 50.0), (20.0, 11.0), (100.0, 300.0)] {
        let b = (a * a - c * c / 4.0_f64).sqrt();
        let rim = 0.95 * b;
        let m = analytic(MirrorShape::Quadric(Quadric::new(
            QuadricKind::Ellipsoid { c, semi_major: a },
            rim,
        )));
        let foci = [Vec3::zeros(), Vec3::new(0.0, 0.0, -c)];
        for _ in 0..300 {
            let r = rim * rng.random::<f64>().sqrt();
            let phi = rng.random::<f64>() * TAU;
            // The cap z >= -c/2 of (z + c/2)^2 / a^2 + r^2 / b^2 = 1, computed here.
            let z = -c / 2.0 + a * (1.0 - r * r / (b * b)).sqrt();
            let p = Vec3::new(r * phi.cos(), r * phi.sin(), z);
            for (from, to) in [(foci[1], foci[0]), (foci[0], foci[1])] {
                let ray = ray_to(from, p);
                let hit = front_hit(&m, &ray);
                assert!((hit.point - p).norm() < TOL * a);
                let out = reflect(&ray.dir, &hit.normal);
                let miss = point_line_distance(&to, &hit.point, &out);
                assert!(miss < TOL * a, "c {c}, a {a}: misses the focus by {miss:e}");
                assert!((to - hit.point).dot(&out) > 0.0, "a real focus, ahead");
            }
        }
    }
}

#[test]
fn sphere_paraxial_focus_is_half_the_radius_with_the_spherical_aberration_of_a_mirror() {
    // Convex sphere of radius R (centre at z0, vertex at z0 - R facing the camera). A ray
    // parallel to the axis at height h meets it at incidence angle theta, sin theta = h/R;
    // the reflected ray's backward extension crosses the axis R / (2 cos theta) from the
    // centre (isosceles triangle centre-hit-crossing). The paraxial focus is R/2 behind the
    // vertex, and the longitudinal spherical aberration is
    // LSA = R/(2 cos theta) - R/2 = h^2/(4R) + 3 h^4/(16 R^3) + ..., so for h/R <= 0.2
    // h^2/(4R) <= LSA <= h^2/(4R) (1 + (h/R)^2): the test can fail in both directions.
    let (radius, z0) = (50.0, 60.0);
    let m = analytic(MirrorShape::Quadric(Quadric::new(
        QuadricKind::Sphere { radius, center: z0 },
        0.8 * radius,
    )));
    let z_paraxial = z0 - radius / 2.0;
    for i in 1..=20 {
        let h = 0.01 * radius * i as f64; // h/R in [0.01, 0.2]
        let ray = Ray::new(Vec3::new(h, 0.0, -50.0), Vec3::z());
        let hit = front_hit(&m, &ray);
        let out = reflect(&ray.dir, &hit.normal);
        // Meridional ray: the axis crossing of the line hit + t out.
        let t = -hit.point.x / out.x;
        let z_cross = hit.point.z + t * out.z;
        let cos_theta = (1.0 - (h / radius).powi(2)).sqrt();
        let exact = z0 - radius / (2.0 * cos_theta);
        assert!(
            (z_cross - exact).abs() < TOL * 100.0,
            "h {h}: {z_cross} vs {exact}"
        );
        let lsa = z_paraxial - z_cross;
        let seidel = h * h / (4.0 * radius);
        assert!(
            lsa >= seidel * (1.0 - 1e-9) && lsa <= seidel * (1.0 + (h / radius).powi(2)),
            "h {h}: LSA {lsa} vs h^2/4R = {seidel}"
        );
    }
}

#[test]
fn plane_mirror_rays_diverge_from_the_mirror_image_of_the_point() {
    let plane = PlaneMirror {
        distance: 20.0,
        radius: 30.0,
    };
    let m = analytic(MirrorShape::Plane(plane));
    let mut rng = Pcg64::seed_from_u64(13);
    for w in [Vec3::new(3.0, -2.0, 8.0), Vec3::new(-15.0, 4.0, -30.0)] {
        let image = Vec3::new(w.x, w.y, 40.0 - w.z);
        for _ in 0..200 {
            let q = disk_point(29.0 * rng.random::<f64>().sqrt(), rng.random::<f64>() * TAU);
            let ray = ray_to(w, Vec3::new(q.x, q.y, 20.0));
            let hit = front_hit(&m, &ray);
            let out = reflect(&ray.dir, &hit.normal);
            let miss = point_line_distance(&image, &hit.point, &out);
            assert!(miss < TOL * 100.0, "miss {miss:e}");
            assert!((image - hit.point).dot(&out) < 0.0, "the image is virtual");
        }
    }
}

#[test]
fn plane_mirror_is_one_sided() {
    // Reflective toward the camera (-z): a ray arriving from above is a `Back` hit with
    // normal . dir > 0 (absorbed by the tracer); outside the disk there is no hit.
    let m = analytic(MirrorShape::Plane(PlaneMirror {
        distance: 20.0,
        radius: 30.0,
    }));
    let hit = m
        .intersect(
            &ray_to(Vec3::new(1.0, 2.0, 50.0), Vec3::new(5.0, -3.0, 20.0)),
            f64::INFINITY,
        )
        .unwrap();
    assert_eq!(hit.side, SurfaceSide::Back);
    assert!(hit.normal.dot(&Vec3::new(4.0, -5.0, -30.0)) > 0.0);
    assert!((hit.point - Vec3::new(5.0, -3.0, 20.0)).norm() < 1e-12);
    let front = front_hit(&m, &ray_to(Vec3::zeros(), Vec3::new(5.0, -3.0, 20.0)));
    assert_eq!(front.normal, -Vec3::z());
    assert!(
        m.intersect(
            &ray_to(Vec3::zeros(), Vec3::new(31.0, 0.0, 20.0)),
            f64::INFINITY
        )
        .is_none()
    );
}

#[test]
fn camera_and_plane_mirror_image_a_point_where_the_camera_sees_its_virtual_image() {
    // The camera (lens 6 mm below the origin, stop at the lens) looks up at a plane mirror at
    // z = 20. A world point W below the mirror has its virtual image W' above it; the sensor
    // must be focused on W' (object distance 40 - W_z + 6 from the lens). Every ray from W
    // that reflects into the pupil lands where the camera images W' directly; and ray by
    // ray, for any focus, the reflected ray lands where the straight ray from W' through the
    // same mirror point lands.
    let m = analytic(MirrorShape::Plane(PlaneMirror {
        distance: 20.0,
        radius: 50.0,
    }));
    let w = Vec3::new(3.0, -2.0, 8.0);
    let image = Vec3::new(w.x, w.y, 40.0 - w.z);
    let s_o = image.z + 6.0;
    let mut rng = Pcg64::seed_from_u64(14);
    for s_i in [gaussian_image_distance(s_o, F_MM), 7.8] {
        let cam = wide_camera(5.0, STOP_RADIUS_MM, 0.0, s_i, 6.0);
        let direct = cam.project_c(&image).unwrap();
        for _ in 0..200 {
            let x = disk_point(
                0.999 * STOP_RADIUS_MM * rng.random::<f64>().sqrt(),
                rng.random::<f64>() * TAU,
            );
            let pupil_point = Vec3::new(x.x, x.y, -6.0);
            // Where the line from W' to the pupil point crosses the mirror plane.
            let t = (20.0 - image.z) / (pupil_point.z - image.z);
            let mirror_point = image + (pupil_point - image) * t;
            let ray = ray_to(w, mirror_point);
            let hit = front_hit(&m, &ray);
            let out = Ray::new(hit.point, reflect(&ray.dir, &hit.normal));
            let via_mirror = cam.accept(&out).unwrap();
            let straight = cam.accept(&ray_to(image, mirror_point)).unwrap();
            assert!(
                (via_mirror.pixel - straight.pixel).norm() < 1e-9,
                "ray by ray: {:?} vs {:?}",
                via_mirror.pixel,
                straight.pixel
            );
            if s_i != 7.8 {
                assert!(
                    (via_mirror.pixel - direct).norm() < 1e-9,
                    "in focus: {:?} vs {direct:?}",
                    via_mirror.pixel
                );
            }
        }
    }
}

/// The prototype cone: apex angle 106.6 degrees, 40 mm high, sharp tip.
/// The prototype cone, a paraboloid, a hyperboloid, an ellipsoid and a sphere, in this order.
fn one_of_each_kind() -> Vec<MirrorShape> {
    vec![
        MirrorShape::Cone(prototype_cone().0),
        MirrorShape::Quadric(Quadric::new(
            QuadricKind::Paraboloid { focal_length: 10.0 },
            40.0,
        )),
        MirrorShape::Quadric(Quadric::new(
            QuadricKind::Hyperboloid { k: 6.0, c: 80.0 },
            40.0,
        )),
        MirrorShape::Quadric(Quadric::new(
            QuadricKind::Ellipsoid {
                c: 60.0,
                semi_major: 50.0,
            },
            35.0,
        )),
        MirrorShape::Quadric(Quadric::new(
            QuadricKind::Sphere {
                radius: 50.0,
                center: 60.0,
            },
            40.0,
        )),
    ]
}

fn prototype_cone() -> (Cone, f64) {
    let alpha = 106.6_f64.to_radians();
    (Cone::new(alpha, 40.0, 0.0), alpha / 2.0)
}

/// Outward cone normal at azimuth phi, computed here: (cos b cos phi, cos b sin phi, -sin b).
fn cone_normal(beta: f64, phi: f64) -> Vec3 {
    Vec3::new(beta.cos() * phi.cos(), beta.cos() * phi.sin(), -beta.sin())
}

#[test]
fn cone_reflections_come_from_the_mirror_images_of_the_point_in_the_tangent_planes() {
    // The tangent plane at azimuth phi contains the generator and so the tip (the origin):
    // a ray from W reflecting at azimuth phi continues as if from the image of W in that
    // plane, W - 2 (W . n(phi)) n(phi). Different azimuths give different images: the cone
    // has no single virtual image of W.
    let (cone, beta) = prototype_cone();
    let m = analytic(MirrorShape::Cone(cone));
    let r_base = 40.0 * beta.tan();
    let mut rng = Pcg64::seed_from_u64(15);
    let mut tested = 0;
    while tested < 1000 {
        let w = Vec3::new(
            rng.random::<f64>() * 400.0 - 200.0,
            rng.random::<f64>() * 400.0 - 200.0,
            rng.random::<f64>() * 60.0 - 30.0,
        );
        if w.x.hypot(w.y) <= w.z.max(0.0) * beta.tan() + 1.0 {
            continue; // inside (or at) the cone body
        }
        let r = r_base * (0.01 + 0.98 * rng.random::<f64>());
        let phi = rng.random::<f64>() * TAU;
        let p = Vec3::new(r * phi.cos(), r * phi.sin(), r / beta.tan());
        let n = cone_normal(beta, phi);
        if (p - w).dot(&n) >= -1e-3 * (p - w).norm() {
            continue; // p is not seen from w (or only at grazing incidence)
        }
        let ray = ray_to(w, p);
        let hit = front_hit(&m, &ray);
        assert!(
            (hit.point - p).norm() < TOL * 300.0,
            "hit {:?} vs {p:?}",
            hit.point
        );
        // The normal is the closed form at the hit's azimuth. (Against the target's azimuth
        // it differs by the hit point's rounding over r, up to 1e-11 at grazing incidence.)
        let n_hit = cone_normal(beta, hit.point.y.atan2(hit.point.x));
        assert!(
            (hit.normal - n_hit).norm() < 1e-14,
            "normal {:?}",
            hit.normal
        );
        let out = reflect(&ray.dir, &hit.normal);
        let image = mirror_point(&w, &Vec3::zeros(), &n);
        let miss = point_line_distance(&image, &hit.point, &out);
        assert!(
            miss < TOL * 300.0,
            "misses the tangent-plane image by {miss:e}"
        );
        tested += 1;
    }
}

#[test]
fn cone_circle_of_virtual_viewpoints_for_a_pupil_below_the_tip() {
    // Derivation (docs/physics.md#cone): the pupil centre E = (0, 0, -e) reflected in the
    // tangent plane at azimuth phi is E - 2 (E . n) n with E . n = e sin b, i.e.
    // (-e sin 2b cos phi, -e sin 2b sin phi, -e cos 2b): a circle of radius e sin 2b at
    // z = -e cos 2b, on the opposite side of the axis from the reflecting azimuth.
    let (cone, beta) = prototype_cone();
    let m = analytic(MirrorShape::Cone(cone));
    let mut rng = Pcg64::seed_from_u64(16);
    for e in [0.05, 0.5, 2.0, 6.0] {
        let pupil = Vec3::new(0.0, 0.0, -e);
        for _ in 0..300 {
            // Rays leaving the pupil centre up toward the mirror, up to 30 deg off axis.
            let theta = 30f64.to_radians() * rng.random::<f64>().sqrt() + 1e-3;
            let az = rng.random::<f64>() * TAU;
            let dir = Vec3::new(theta.sin() * az.cos(), theta.sin() * az.sin(), theta.cos());
            let hit = front_hit(&m, &Ray::new(pupil, dir));
            let phi = hit.point.y.atan2(hit.point.x);
            let v = Vec3::new(
                -e * (2.0 * beta).sin() * phi.cos(),
                -e * (2.0 * beta).sin() * phi.sin(),
                -e * (2.0 * beta).cos(),
            );
            let out = reflect(&dir, &hit.normal);
            let miss = point_line_distance(&v, &hit.point, &out);
            assert!(
                miss < TOL * 100.0,
                "e {e}: misses the viewpoint circle by {miss:e}"
            );
            assert!(
                (v - hit.point).dot(&out) < 0.0,
                "a virtual viewpoint, behind"
            );
        }
    }
}

#[test]
fn cone_chief_rays_of_a_real_camera_come_from_the_viewpoint_circle() {
    // The same circle through the camera API, for the two pinholes of the paper: lens centre
    // e below the tip with the stop at the lens, or the front focal point e below the tip
    // with the stop at the front focal plane (lens e + f below).
    let (cone, beta) = prototype_cone();
    let m = analytic(MirrorShape::Cone(cone));
    for e in [0.3, 3.0] {
        for (stop_z, lens_from_tip) in [(0.0, e), (F_MM, e + F_MM)] {
            // Clear radius 8 mm: with the stop at F the chief rays cross the lens at the
            // height of their sensor point, up to 5.3 mm in the corners.
            let cam = camera(
                8.0,
                STOP_RADIUS_MM,
                stop_z,
                SENSOR_DISTANCE_MM,
                lens_from_tip,
            );
            let vp = cam.viewpoint_system().unwrap();
            assert!((vp - Vec3::new(0.0, 0.0, -e)).norm() < 1e-12);
            for pixel in [
                Vec2::new(383.5, 0.0),
                Vec2::new(700.0, 100.0),
                Vec2::new(10.0, 480.0),
                Vec2::new(500.0, 246.0),
            ] {
                let chief = cam.chief_ray(pixel).unwrap();
                assert!(point_line_distance(&vp, &chief.origin, &chief.dir) < 1e-12);
                let hit = front_hit(&m, &chief);
                let phi = hit.point.y.atan2(hit.point.x);
                let v = Vec3::new(
                    -e * (2.0 * beta).sin() * phi.cos(),
                    -e * (2.0 * beta).sin() * phi.sin(),
                    -e * (2.0 * beta).cos(),
                );
                let out = reflect(&chief.dir, &hit.normal);
                assert!(point_line_distance(&v, &hit.point, &out) < TOL * 100.0);
            }
        }
    }
}

#[test]
fn cone_meridional_rays_reflect_to_alpha_minus_90_minus_theta() {
    // In the meridional plane the cone is a plane mirror at angle b to the axis: a ray at
    // angle theta from the axis leaves at 2b - theta from it, i.e. at elevation
    // asin(-cos(2b - theta)) = alpha - 90 deg - theta. Over the camera's vertical half-FOV
    // phi/2 that is BRIEF claim 7's range [alpha - 90 - phi/2, alpha - 90]; here through the
    // prototype camera's chief rays down the central pixel column (pupil 1 mm below the tip,
    // so that the chief rays meet the cone rather than its tip).
    let (cone, _) = prototype_cone();
    let m = analytic(MirrorShape::Cone(cone));
    let cam = camera(5.0, STOP_RADIUS_MM, 0.0, SENSOR_DISTANCE_MM, 1.0);
    let c = cam.sensor.principal_point_px;
    let mut lowest = f64::INFINITY;
    for y in (0..493).step_by(6).chain([0, 492]) {
        let pixel = Vec2::new(c.x, y as f64);
        if (pixel.y - c.y).abs() < 0.5 {
            continue; // the axial ray meets the tip (absorbed)
        }
        let chief = cam.chief_ray(pixel).unwrap();
        let theta = ((pixel.y - c.y).abs() * 0.013).atan2(SENSOR_DISTANCE_MM);
        let hit = front_hit(&m, &chief);
        let out = reflect(&chief.dir, &hit.normal);
        let el = elevation(&out).to_degrees();
        let want = 106.6 - 90.0 - theta.to_degrees();
        assert!((el - want).abs() < 1e-9, "y {y}: elevation {el} vs {want}");
        lowest = lowest.min(el);
    }
    // The prototype's lower limit, alpha - 90 - phi/2 with phi = 2 atan(246 * 13 um / s_i)
    // (pixel centres), is about -0.1 deg (BRIEF).
    let half_fov = (246.0 * 0.013_f64).atan2(SENSOR_DISTANCE_MM).to_degrees();
    assert!((lowest - (16.6 - half_fov)).abs() < 1e-9);
    assert!((-0.2..0.0).contains(&lowest), "lowest elevation {lowest}");
}

#[test]
fn principal_curvatures_match_closed_forms_and_the_turning_of_the_normal() {
    // Closed forms: cone k_m = 0, k_s = cos b / r (sagittal radius r / cos b, zero at the
    // tip); sphere 1/R both; conic vertex curvature 1/R_0 with R_0 = 2F (paraboloid),
    // c / sqrt(k (k - 2)) (hyperboloid, b^2/a of the hyperbola), -a / b^2 (the concave
    // ellipsoid cap). Second way: by Rodrigues' formula the normal turns at rate k along a
    // principal direction; the normals returned by `intersect` at r +- h (meridional) and
    // at azimuths +- h/r (sagittal) give k by central differences, error O(h^2) ~ 1e-8 for
    // h = 1e-4 mm, so 1e-6 relative is the tolerance.
    let (_, beta) = prototype_cone();
    let shapes = one_of_each_kind();
    let vertex_k = [
        None,
        Some(1.0 / 20.0),
        Some((6.0_f64 * 4.0).sqrt() / 80.0),
        Some(-50.0 / (50.0_f64 * 50.0 - 30.0 * 30.0)),
        Some(1.0 / 50.0),
    ];
    for (shape, k0) in shapes.iter().zip(vertex_k) {
        match k0 {
            None => assert!(shape.principal_curvatures(0.0).is_none()),
            Some(k0) => {
                let (km, ks) = shape.principal_curvatures(0.0).unwrap();
                assert!(
                    (km - k0).abs() < 1e-12 && (ks - k0).abs() < 1e-12,
                    "{shape:?}"
                );
            }
        }
        // The normal seen by a ray from the camera side at (r, phi).
        let normal_at = |r: f64, phi: f64| {
            let (z, _, _) = shape.profile(r);
            let p = Vec3::new(r * phi.cos(), r * phi.sin(), z);
            let start = Vec3::new(0.0, 0.0, -100.0);
            shape
                .intersect_local(&ray_to(start, p), f64::INFINITY)
                .unwrap()
                .normal
        };
        let (_, r1) = shape.radial_range();
        for r in [0.2 * r1, 0.5 * r1, 0.9 * r1] {
            let (km, ks) = shape.principal_curvatures(r).unwrap();
            if let MirrorShape::Cone(_) = shape {
                assert!(km == 0.0 && (ks - beta.cos() / r).abs() < 1e-15);
            }
            if let MirrorShape::Quadric(q) = shape
                && let QuadricKind::Sphere { radius, .. } = q.kind
            {
                assert!((km - 1.0 / radius).abs() < 1e-12 && (ks - 1.0 / radius).abs() < 1e-12);
            }
            let h = 1e-4;
            let phi = 0.7;
            let (_, g1, _) = shape.profile(r);
            let ds = h * (1.0 + g1 * g1).sqrt(); // arc length along the profile
            let km_fd = angle_between(&normal_at(r - h, phi), &normal_at(r + h, phi)) / (2.0 * ds);
            let ks_fd =
                angle_between(&normal_at(r, phi - h / r), &normal_at(r, phi + h / r)) / (2.0 * h);
            assert!(
                (km_fd - km.abs()).abs() < 1e-6 * (km.abs() + ks.abs()),
                "{shape:?} r {r}: k_m {km} vs {km_fd}"
            );
            assert!(
                (ks_fd - ks.abs()).abs() < 1e-6 * ks.abs(),
                "{shape:?} r {r}: k_s {ks} vs {ks_fd}"
            );
        }
    }
}

#[test]
fn cone_tip_and_faces_absorb() {
    // The tip itself has no normal; a truncated tip is an absorbing flat face and so is the
    // base disk (docs/physics.md#cone).
    let (cone, beta) = prototype_cone();
    let m = analytic(MirrorShape::Cone(cone));
    // Rays through the tip from many starting points, axial and oblique: each is absorbed at
    // the tip (not at the base disk, 40 mm further, after crossing the solid body). The tip
    // is a double root of the lateral quadratic, so its t is known only to
    // ~sqrt(eps) |o| = 1.5e-8 * 10 mm; 1e-6 mm is the tolerance.
    for i in 1..=400 {
        let z = -0.025 * i as f64;
        let a = 0.37 * i as f64;
        for (o, d) in [
            (Vec3::new(0.0, 0.0, z), Vec3::z()),
            (Vec3::new(0.0, 0.0, z), Vec3::new(0.0, 0.0, -z)),
            (
                Vec3::new(0.3 * a.cos(), 0.3 * a.sin(), z),
                Vec3::new(-0.3 * a.cos(), -0.3 * a.sin(), -z),
            ),
            (
                Vec3::new(3.0 * a.cos(), 3.0 * a.sin(), z),
                Vec3::new(-3.0 * a.cos(), -3.0 * a.sin(), -z),
            ),
        ] {
            let hit = m.intersect(&Ray::new(o, d), f64::INFINITY).unwrap();
            assert_eq!(hit.side, SurfaceSide::Absorber, "from {o:?}");
            assert!(
                hit.point.norm() < 1e-6,
                "from {o:?}: absorbed at {:?}",
                hit.point
            );
            assert!(hit.normal.iter().all(|c| c.is_finite()));
        }
    }
    let truncated = analytic(MirrorShape::Cone(Cone::new(2.0 * beta, 40.0, 0.5)));
    let r_face = 0.5 * beta.tan();
    for x in [0.0, 0.3 * r_face, 0.99 * r_face] {
        let hit = truncated
            .intersect(&Ray::new(Vec3::new(x, 0.0, -5.0), Vec3::z()), f64::INFINITY)
            .unwrap();
        assert_eq!(hit.side, SurfaceSide::Absorber);
        assert!((hit.point.z - 0.5).abs() < 1e-12);
    }
    // Just outside the face: the lateral surface, which reflects.
    let hit = truncated
        .intersect(
            &Ray::new(Vec3::new(1.01 * r_face, 0.0, -5.0), Vec3::z()),
            f64::INFINITY,
        )
        .unwrap();
    assert_eq!(hit.side, SurfaceSide::Front);
    // From above, through the base disk: absorbed at z = 40.
    let hit = m
        .intersect(
            &Ray::new(Vec3::new(3.0, 1.0, 100.0), -Vec3::z()),
            f64::INFINITY,
        )
        .unwrap();
    assert_eq!(hit.side, SurfaceSide::Absorber);
    assert!((hit.point.z - 40.0).abs() < 1e-12);
}

#[test]
fn only_concave_mirrors_send_a_reflected_ray_back_onto_themselves() {
    // docs/physics.md#mirrors, "One reflection": a surface convex toward the camera bounds a
    // convex solid, and a front reflection leaves along its outward side, so no later point
    // of the reflected ray lies on the surface. The tracer relies on it
    // (`Mirror::reflects_at_most_once`); here random rays from all around each mirror are
    // reflected and the reflected ray, started 1e-6 mm along (beyond the round-off of the
    // hit point, ~1e-13 mm at these scales), is intersected again with the whole mirror. The
    // concave ones (the ellipsoid seen from inside, a paraboloid with a negative focal
    // length) must show re-hits, or the test could not fail.
    let mut rng = Pcg64::seed_from_u64(31);
    let (_, beta) = prototype_cone();
    let mut shapes = one_of_each_kind();
    shapes.extend([
        MirrorShape::Cone(Cone::new(2.0 * beta, 40.0, 2.0)),
        MirrorShape::Plane(PlaneMirror {
            distance: 20.0,
            radius: 30.0,
        }),
        // Not a scene file's paraboloid (their focal length is positive): a dome seen from
        // below, concave toward the camera.
        MirrorShape::Quadric(Quadric::new(
            QuadricKind::Paraboloid {
                focal_length: -10.0,
            },
            40.0,
        )),
    ]);
    for shape in shapes {
        let convex = shape.is_convex_toward_camera();
        let m = analytic(shape.clone());
        assert_eq!(m.reflects_at_most_once(), convex);
        let reach = 2.0 * shape.bounding_radius();
        let (mut fronts, mut again) = (0, 0);
        for _ in 0..120_000 {
            let o = Vec3::new(
                reach * (2.0 * rng.random::<f64>() - 1.0),
                reach * (2.0 * rng.random::<f64>() - 1.0),
                reach * (2.0 * rng.random::<f64>() - 1.0),
            );
            // A uniform direction (Archimedes: the sine of the elevation uniform in [-1, 1]).
            let el = (2.0 * rng.random::<f64>() - 1.0).asin();
            let ray = Ray::new(o, direction_from_az_el(rng.random::<f64>() * TAU, el));
            let Some(hit) = m.intersect(&ray, f64::INFINITY) else {
                continue;
            };
            if hit.side != SurfaceSide::Front {
                continue;
            }
            fronts += 1;
            let out = reflect(&ray.dir, &hit.normal);
            let next = Ray::new(hit.point + out * 1e-6, out);
            if m.intersect(&next, f64::INFINITY).is_some() {
                again += 1;
            }
        }
        assert!(fronts > 1000, "{shape:?}: only {fronts} front hits");
        if convex {
            assert_eq!(
                again, 0,
                "{shape:?}: {again} of {fronts} reflections met it again"
            );
        } else {
            assert!(
                again > 100,
                "{shape:?}: {again} of {fronts} reflections met it again"
            );
        }
    }
}
