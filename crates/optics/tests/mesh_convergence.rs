//! Mesh mirrors against the analytic surfaces they were tessellated from
//! (docs/physics.md#mesh-mirrors). For a cone, a paraboloid and a sphere tessellated at
//! N = 16, 32, 64, 128 azimuth segments (and N/2 meridional segments), a fixed seeded bundle
//! of rays from the camera side is cast at both; the maximum distance between the two hit
//! points and the maximum angle between the mesh's interpolated normal and the analytic
//! normal must fall as the mesh is refined, at order 2.
//!
//! Why order 2: the vertices lie on the surface, so a facet deviates from it by its sagitta,
//! `h^2 k / 8` for a facet of width `h` on a surface of curvature `k` (for the cone's
//! azimuthal chords `r (1 - cos(pi/N)) ~ pi^2 r / (2 N^2)`); a ray meets the facet that far
//! (over the cosine of the incidence angle) from the surface. The vertex normals are exact,
//! and barycentric (linear) interpolation of a smooth field has error `O(h^2)`; with the
//! meridional count proportional to N, `h ~ 1/N` everywhere. Why the band [1.7, 2.3]: the
//! next terms of both expansions are relatively `O(h^2)`, about (pi/16)^2 = 4% at N = 16,
//! which shifts a slope fitted over a factor 8 in N by < 0.05; the maximum over a finite
//! bundle samples the worst position within a facet only approximately (a few percent, in
//! a different way for each N), worth another < 0.05. A first-order error (a wrong normal
//! or a vertex off the surface) gives slope ~1, a wrong rate constant is caught by the
//! absolute bound at N = 128, and 1.7..2.3 separates these cleanly.

mod common;

use common::*;
use katoptra_optics::math::{Ray, Vec3};
use katoptra_optics::mirror::{Cone, MeshMirror, MeshNormals, Quadric, QuadricKind};
use katoptra_optics::{Mirror, MirrorGeometry, MirrorShape, SurfaceSide};
use nalgebra::Isometry3;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use std::f64::consts::TAU;

const LEVELS: [u32; 4] = [16, 32, 64, 128];

fn mesh_mirror(shape: &MirrorShape, n_az: u32, n_m: u32) -> Mirror {
    mesh_mirror_with(shape, n_az, n_m, MeshNormals::Interpolated)
}

fn mesh_mirror_with(shape: &MirrorShape, n_az: u32, n_m: u32, normals: MeshNormals) -> Mirror {
    let soup = shape.tessellate(n_az, n_m);
    let mesh = MeshMirror::new(soup, normals, false).unwrap();
    assert_eq!(mesh.degenerate_triangles, 0);
    assert!(
        mesh.mean_normal_z < 0.0,
        "the reflective side faces the camera"
    );
    Mirror::new(
        MirrorGeometry::Mesh {
            mesh: std::sync::Arc::new(mesh),
            reference: Some(shape.clone()),
        },
        1.0,
        Isometry3::identity(),
    )
}

/// A fixed bundle: rays from points near the axis 60 mm below the origin toward points of
/// the analytic surface at radii in `[r_lo, r_hi]` (uniform in area) and random azimuths,
/// keeping those that meet the surface at less than 60 degrees incidence. Near-grazing rays
/// amplify the sagitta by `1 / cos(i)` and can run past the facet (or the rim) they should
/// meet, so their error is not a local property of the tessellation; the order argument
/// holds for the others.
fn bundle(shape: &MirrorShape, r_lo: f64, r_hi: f64, n: usize, seed: u64) -> Vec<Ray> {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut rays = Vec::with_capacity(n);
    while rays.len() < n {
        let r = (r_lo * r_lo + (r_hi * r_hi - r_lo * r_lo) * rng.random::<f64>()).sqrt();
        let phi = rng.random::<f64>() * TAU;
        let (z, _, _) = shape.profile(r);
        let target = Vec3::new(r * phi.cos(), r * phi.sin(), z);
        let start = Vec3::new(
            4.0 * rng.random::<f64>() - 2.0,
            4.0 * rng.random::<f64>() - 2.0,
            -60.0,
        );
        let ray = ray_to(start, target);
        let hit = shape.intersect_local(&ray, f64::INFINITY).unwrap();
        if -ray.dir.normalize().dot(&hit.normal) >= 0.5 {
            rays.push(ray);
        }
    }
    rays
}

/// (max hit-point distance in mm, max normal angle in rad) of the mesh against the shape.
fn errors(shape: &MirrorShape, mesh: &Mirror, rays: &[Ray]) -> (f64, f64) {
    let analytic = Mirror::new(
        MirrorGeometry::Analytic(shape.clone()),
        1.0,
        Isometry3::identity(),
    );
    let (mut e_p, mut e_n) = (0.0_f64, 0.0_f64);
    for ray in rays {
        let a = analytic.intersect(ray, f64::INFINITY).unwrap();
        assert_eq!(a.side, SurfaceSide::Front);
        let m = mesh
            .intersect(ray, f64::INFINITY)
            .unwrap_or_else(|| panic!("the mesh misses {ray:?}"));
        assert_eq!(m.side, SurfaceSide::Front);
        e_p = e_p.max((m.point - a.point).norm());
        e_n = e_n.max(angle_between(&m.normal, &a.normal));
    }
    (e_p, e_n)
}

struct Study {
    name: &'static str,
    point_mm: Vec<f64>,
    normal_rad: Vec<f64>,
}

fn study(name: &'static str, shape: &MirrorShape, r_lo: f64, r_hi: f64) -> Study {
    let rays = bundle(shape, r_lo, r_hi, 3000, 42);
    let (mut point_mm, mut normal_rad) = (vec![], vec![]);
    for n in LEVELS {
        let (p, a) = errors(shape, &mesh_mirror(shape, n, n / 2), &rays);
        point_mm.push(p);
        normal_rad.push(a);
    }
    Study {
        name,
        point_mm,
        normal_rad,
    }
}

fn assert_second_order(s: &Study) {
    let ns: Vec<f64> = LEVELS.iter().map(|&n| n as f64).collect();
    for (what, e) in [("point", &s.point_mm), ("normal", &s.normal_rad)] {
        for w in e.windows(2) {
            assert!(w[1] < w[0], "{}: {what} error does not fall: {e:?}", s.name);
        }
        let p = convergence_order(&ns, e);
        assert!(
            (1.7..=2.3).contains(&p),
            "{}: {what} error order {p:.3} (errors {e:?})",
            s.name
        );
    }
}

fn cone() -> MirrorShape {
    MirrorShape::Cone(Cone::new(106.6_f64.to_radians(), 40.0, 0.0))
}

fn paraboloid() -> MirrorShape {
    MirrorShape::Quadric(Quadric::new(
        QuadricKind::Paraboloid { focal_length: 10.0 },
        40.0,
    ))
}

fn sphere() -> MirrorShape {
    MirrorShape::Quadric(Quadric::new(
        QuadricKind::Sphere {
            radius: 50.0,
            center: 60.0,
        },
        40.0,
    ))
}

#[test]
fn mesh_errors_fall_at_second_order() {
    let cone = cone();
    let r_base = cone.radial_range().1;
    for s in [
        // The cone away from its tip (see the next test for the tip).
        study("cone", &cone, 0.25 * r_base, 0.9 * r_base),
        study("paraboloid", &paraboloid(), 0.0, 36.0),
        study("sphere", &sphere(), 0.0, 36.0),
    ] {
        eprintln!(
            "{}: point {:?} mm, normal {:?} rad, orders {:.3} {:.3}",
            s.name,
            s.point_mm,
            s.normal_rad,
            convergence_order(&LEVELS.map(|n| n as f64), &s.point_mm),
            convergence_order(&LEVELS.map(|n| n as f64), &s.normal_rad)
        );
        assert_second_order(&s);
    }
    // The absolute size for the cone: a facet's azimuthal chord at radius r lies
    // r (1 - cos(pi/N)) inside the surface horizontally, cos(b) times that along the normal,
    // and a ray at incidence i meets it 1/cos(i) <= 2 times further along. The bundle's
    // outer radius 0.9 r_base therefore bounds the error by 2 cos(b) 0.9 r_base (1 -
    // cos(pi/N)); 3000 rays come within a few percent of the worst facet position, so the
    // error is also at least 0.8 times the normal sagitta.
    let beta = 53.3_f64.to_radians();
    let s = study("cone", &cone, 0.25 * r_base, 0.9 * r_base);
    for (&n, &e) in LEVELS.iter().zip(&s.point_mm) {
        let sagitta = beta.cos() * 0.9 * r_base * (1.0 - (std::f64::consts::PI / n as f64).cos());
        assert!(
            e <= 2.0 * sagitta && e >= 0.8 * sagitta,
            "N {n}: cone point error {e} mm vs normal sagitta {sagitta} mm"
        );
    }
}

#[test]
fn cone_tip_ring_normals_converge_at_first_order_only() {
    // In the innermost ring the cone's normal field is singular (it depends on azimuth
    // only). Barycentric interpolation across a tip triangle mixes the apex vertex's
    // mid-wedge normal with the ring's, so the interpolated azimuth lags the point's by up to
    // half a wedge: an error ~cos(b) pi / N, first order, independent of the ring's size.
    let cone = cone();
    let r_base = cone.radial_range().1;
    let ns: Vec<f64> = LEVELS.iter().map(|&n| n as f64).collect();
    let mut e = vec![];
    for n in LEVELS {
        let r_ring = r_base / (n / 2) as f64;
        let rays = bundle(&cone, 0.05 * r_ring, 0.95 * r_ring, 3000, 43);
        e.push(errors(&cone, &mesh_mirror(&cone, n, n / 2), &rays).1);
    }
    let p = convergence_order(&ns, &e);
    eprintln!("cone tip ring: normal {e:?} rad, order {p:.3}");
    assert!(
        (0.8..=1.2).contains(&p),
        "tip-ring normal order {p} ({e:?})"
    );
    // Size: every normal of a wedge has its azimuth within it, so the azimuth error is at
    // most half a wedge, pi/N, and the angle cos(b) pi/N (plus a second-order tilt from
    // normalising the blend, < 5% here). It is not a small effect: the bundle reaches at
    // least half of that bound at every N (0.8 degrees at N = 128).
    let beta = 53.3_f64.to_radians();
    for (&n, &e) in LEVELS.iter().zip(&e) {
        let bound = beta.cos() * std::f64::consts::PI / n as f64;
        assert!(
            e <= 1.05 * bound && e >= 0.5 * bound,
            "N {n}: {e} vs {bound}"
        );
    }
}

#[test]
fn flat_facet_normals_converge_at_first_order() {
    // The contrast that shows the interpolation at work: a facet's own normal differs from
    // the surface normal across the facet by up to half its angular width, ~k h / 2, so
    // flat shading converges at first order only (for the paraboloid and the sphere; the
    // cone's facets are exact in the meridional direction but not in azimuth).
    let ns: Vec<f64> = LEVELS.iter().map(|&n| n as f64).collect();
    for (name, shape) in [
        ("paraboloid", paraboloid()),
        ("sphere", sphere()),
        ("cone", cone()),
    ] {
        let r1 = shape.radial_range().1;
        let rays = bundle(&shape, 0.25 * r1, 0.9 * r1, 3000, 44);
        let e: Vec<f64> = LEVELS
            .iter()
            .map(|&n| {
                errors(
                    &shape,
                    &mesh_mirror_with(&shape, n, n / 2, MeshNormals::Flat),
                    &rays,
                )
                .1
            })
            .collect();
        let p = convergence_order(&ns, &e);
        eprintln!("{name} flat normals: {e:?} rad, order {p:.3}");
        assert!(
            (0.8..=1.2).contains(&p),
            "{name}: flat-normal order {p} ({e:?})"
        );
    }
}
