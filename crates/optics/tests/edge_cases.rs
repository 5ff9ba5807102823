//! Surface-level numerical edge cases (issue #8 item 2; docs/reliability.md#edge-cases):
//! grazing incidence on every mirror, rays through the cone's tip and along its generators,
//! the axial ray on a paraboloid, a hyperboloid with k close to 2. The rule is a clear
//! outcome: a hit with finite numbers (a unit normal, a finite reflected direction) or a
//! miss, never NaN or infinity. Whole-rig cases (spots, footprints, renders) are in
//! `crates/trace/tests/edge_cases.rs`.

use katoptra_optics::math::reflect;
use katoptra_optics::mirror::{
    Cone, MeshMirror, MeshNormals, MirrorHit, PlaneMirror, Quadric, QuadricKind, SurfaceSide,
};
use katoptra_optics::{Mirror, MirrorGeometry, MirrorShape, Ray, Vec3};
use nalgebra::Isometry3;

fn analytic(shape: MirrorShape) -> Mirror {
    Mirror::new(MirrorGeometry::Analytic(shape), 1.0, Isometry3::identity())
}

fn mesh_of(shape: &MirrorShape) -> Mirror {
    let mesh = MeshMirror::new(shape.tessellate(128, 32), MeshNormals::Interpolated, false)
        .expect("a tessellated mirror is a valid mesh");
    Mirror::new(
        MirrorGeometry::Mesh {
            mesh: std::sync::Arc::new(mesh),
            reference: Some(shape.clone()),
        },
        1.0,
        Isometry3::identity(),
    )
}

/// One mirror of each kind of the catalogue (the parameters of the bundled scenes' order of
/// magnitude), and the prototype cone as a mesh.
fn catalogue() -> Vec<(&'static str, Mirror, MirrorShape)> {
    let shapes = [
        (
            "cone",
            MirrorShape::Cone(Cone::new(106.6f64.to_radians(), 40.0, 0.0)),
        ),
        (
            "truncated cone",
            MirrorShape::Cone(Cone::new(106.6f64.to_radians(), 40.0, 0.5)),
        ),
        (
            "paraboloid",
            MirrorShape::Quadric(Quadric::new(
                QuadricKind::Paraboloid { focal_length: 10.0 },
                40.0,
            )),
        ),
        (
            "hyperboloid",
            MirrorShape::Quadric(Quadric::new(
                QuadricKind::Hyperboloid { k: 6.0, c: 80.0 },
                40.0,
            )),
        ),
        (
            "ellipsoid",
            MirrorShape::Quadric(Quadric::new(
                QuadricKind::Ellipsoid {
                    c: 60.0,
                    semi_major: 50.0,
                },
                30.0,
            )),
        ),
        (
            "sphere",
            MirrorShape::Quadric(Quadric::new(
                QuadricKind::Sphere {
                    radius: 30.0,
                    center: 40.0,
                },
                24.0,
            )),
        ),
        (
            "plane",
            MirrorShape::Plane(PlaneMirror {
                distance: 20.0,
                radius: 30.0,
            }),
        ),
    ];
    let mut out: Vec<_> = shapes
        .iter()
        .map(|(name, s)| (*name, analytic(s.clone()), s.clone()))
        .collect();
    let cone = shapes[0].1.clone();
    out.push(("cone mesh", mesh_of(&cone), cone));
    let parab = shapes[2].1.clone();
    out.push(("paraboloid mesh", mesh_of(&parab), parab));
    out
}

/// A hit must have a positive finite `t`, a finite point, a unit normal, and a reflected
/// direction that is finite and as long as the incoming one.
fn check_hit(name: &str, ray: &Ray, hit: &MirrorHit) {
    assert!(hit.t.is_finite() && hit.t > 0.0, "{name}: {hit:?}");
    assert!(hit.point.iter().all(|c| c.is_finite()), "{name}: {hit:?}");
    assert!(
        (hit.normal.norm() - 1.0).abs() < 1e-9,
        "{name}: normal {:?}",
        hit.normal
    );
    let r = reflect(&ray.dir, &hit.normal);
    assert!(r.iter().all(|c| c.is_finite()), "{name}: reflected {r:?}");
    assert!(
        (r.norm() - ray.dir.norm()).abs() < 1e-9 * ray.dir.norm(),
        "{name}: |r| {} vs |d| {}",
        r.norm(),
        ray.dir.norm()
    );
}

fn outcome(name: &str, m: &Mirror, ray: &Ray) -> Option<MirrorHit> {
    let hit = m.intersect(ray, f64::INFINITY);
    if let Some(h) = &hit {
        check_hit(name, ray, h);
    }
    hit
}

#[test]
fn grazing_incidence_on_every_mirror() {
    // At points across each surface, rays tangent to it (meridional and sagittal), and tilted
    // by +-1e-9 and +-1e-6 rad toward and away from the surface: a hit with finite numbers or
    // a miss. A ray tilted into the reflective side must not pass through the surface unseen
    // on an analytic mirror (it either hits near the tangent point or ends on an absorber).
    let mut hits = 0;
    let mut rays = 0;
    for (name, m, shape) in catalogue() {
        let (r0, r1) = shape.radial_range();
        for i in 1..=9 {
            let r = r0 + (r1 - r0) * i as f64 / 10.0;
            let (z, g1, _) = shape.profile(r);
            for j in 0..8 {
                let phi = 0.3 + j as f64 * std::f64::consts::FRAC_PI_4;
                let (s, c) = phi.sin_cos();
                let p = Vec3::new(r * c, r * s, z);
                // The reflective-side normal of z = g(r): normalize(g' cos, g' sin, -1).
                let n = Vec3::new(g1 * c, g1 * s, -1.0).normalize();
                let meridional = Vec3::new(c, s, g1).normalize();
                let sagittal = Vec3::new(-s, c, 0.0);
                for t in [meridional, sagittal, -meridional, -sagittal] {
                    for tilt in [0.0, 1e-9, -1e-9, 1e-6, -1e-6] {
                        // Tilted by `tilt` toward the reflective side (against n).
                        let d = (t - n * tilt).normalize();
                        let ray = Ray::new(p - d * 10.0, d);
                        rays += 1;
                        if let Some(hit) = outcome(name, &m, &ray) {
                            hits += 1;
                            if hit.side == SurfaceSide::Front {
                                // At grazing incidence the reflected ray leaves almost along
                                // the incoming one.
                                let r = reflect(&ray.dir, &hit.normal);
                                assert!(r.dot(&ray.dir) > -1.0 - 1e-12, "{name}: {r:?}");
                            }
                        }
                    }
                }
            }
        }
    }
    assert!(hits > 0 && hits < rays, "{hits} hits of {rays} rays");
}

#[test]
fn rays_through_the_cone_tip_end_on_the_tip() {
    // Rays aimed exactly at the sharp tip from every side below the cone, and from outside
    // along directions just above a generator: each is absorbed at the tip (the tip has no
    // normal) or reflected by the surface next to it, with finite numbers.
    let cone = Cone::new(106.6f64.to_radians(), 40.0, 0.0);
    let beta = cone.half_angle;
    let m = analytic(MirrorShape::Cone(cone));
    for k in 0..36 {
        let phi = k as f64 * 10f64.to_radians();
        for el in [0.0f64, 10.0, 30.0, 60.0, 89.0, 90.0] {
            let el = el.to_radians();
            // A start below the tip's level (z < 0), outside the body.
            let o = Vec3::new(phi.cos() * el.cos(), phi.sin() * el.cos(), -el.sin() - 1e-3) * 50.0;
            let ray = Ray::new(o, -o);
            let hit = outcome("cone tip", &m, &ray);
            let hit = hit.expect("a ray aimed at the tip meets the mirror");
            assert!(hit.point.norm() < 1e-6, "phi {phi} el {el}: {hit:?}");
            if hit.side == SurfaceSide::Front {
                assert!(hit.normal.dot(&ray.dir) < 0.0);
            } else {
                assert_eq!(hit.side, SurfaceSide::Absorber);
            }
        }
    }
    // Along a generator, on the surface itself and inward/outward by round-off amounts.
    for k in 0..12 {
        let phi = k as f64 * 30f64.to_radians();
        let g = Vec3::new(beta.sin() * phi.cos(), beta.sin() * phi.sin(), beta.cos());
        let out = Vec3::new(phi.cos(), phi.sin(), 0.0);
        for offset in [0.0, 1e-12, -1e-12, 1e-6, -1e-6] {
            for start in [-5.0, 0.0, 5.0] {
                let o = g * start + out * offset;
                outcome("cone generator", &m, &Ray::new(o, g));
                outcome("cone generator", &m, &Ray::new(o + g * 60.0, -g));
            }
        }
    }
}

#[test]
fn the_axial_ray_meets_the_paraboloid_vertex_head_on() {
    // The leading coefficient of the paraboloid's intersection quadratic is d_x^2 + d_y^2,
    // zero for the axial ray: the root is that of the linear equation, the vertex z = -F,
    // where the normal is -z and the ray reflects straight back. Also from above (the back
    // side) and with round-off tilts.
    for f in [1e-3, 10.0, 1e4] {
        let m = analytic(MirrorShape::Quadric(Quadric::new(
            QuadricKind::Paraboloid { focal_length: f },
            4.0 * f,
        )));
        let ray = Ray::new(Vec3::new(0.0, 0.0, -100.0 * f), Vec3::z());
        let hit = outcome("paraboloid", &m, &ray).expect("the axial ray hits the vertex");
        assert_eq!(hit.side, SurfaceSide::Front);
        assert!((hit.point.z + f).abs() < 1e-12 * f.max(1.0), "{hit:?}");
        assert!((hit.normal + Vec3::z()).norm() < 1e-12);
        assert!((reflect(&ray.dir, &hit.normal) + Vec3::z()).norm() < 1e-12);
        for tilt in [1e-300, 1e-16, 1e-9] {
            let ray = Ray::new(Vec3::new(0.0, 0.0, -100.0 * f), Vec3::new(tilt, 0.0, 1.0));
            let hit = outcome("paraboloid tilted", &m, &ray).expect("a hit near the vertex");
            assert_eq!(hit.side, SurfaceSide::Front);
        }
        let back = Ray::new(Vec3::new(0.0, 0.0, 100.0 * f), -Vec3::z());
        if let Some(hit) = outcome("paraboloid from above", &m, &back) {
            assert_ne!(hit.side, SurfaceSide::Front, "{hit:?}");
        }
    }
}

#[test]
fn hyperboloid_with_k_close_to_two() {
    // Baker and Nayar's hyperboloid needs k > 2 (the scene format rejects k <= 2); as k -> 2+
    // the sheet flattens onto the plane z = -c/2 and the quadric's coefficients grow as
    // 1/(k - 2). Close to 2 the surface must stay finite and be hit like the plane it tends to.
    let c = 60.0;
    for k in [
        2.0 + 1e-3,
        2.0 + 1e-6,
        2.0 + 1e-9,
        2.0 + 1e-12,
        // Not 2 + 2 eps: there round-off flips the side of the hit, which is why the scene
        // format rejects k < 2 + 1e-9 (crates/scene/tests/edge_cases.rs).
    ] {
        let shape = MirrorShape::Quadric(Quadric::new(QuadricKind::Hyperboloid { k, c }, 30.0));
        let m = analytic(shape.clone());
        for r in [0.0, 5.0, 15.0, 29.0] {
            let (z, g1, g2) = shape.profile(r);
            assert!(
                z.is_finite() && g1.is_finite() && g2.is_finite(),
                "k {k} r {r}: {z} {g1} {g2}"
            );
            // The sheet lies between the vertex plane z = -c/2 and the origin.
            assert!((-c / 2.0 - 1e-9..0.0).contains(&z), "k {k} r {r}: z {z}");
        }
        for x in [0.0, 3.0, 12.0, 25.0] {
            let ray = Ray::new(Vec3::new(x, 1.0, -200.0), Vec3::new(0.01, 0.0, 1.0));
            let hit = outcome("hyperboloid", &m, &ray).expect("a hit from below");
            assert_eq!(hit.side, SurfaceSide::Front, "k {k} x {x}");
            // Within the sheet's range: the vertex plane is approached, never crossed.
            assert!(
                hit.point.z >= -c / 2.0 - 1e-6 && hit.point.z < 0.0,
                "{hit:?}"
            );
        }
        // Grazing along the nearly flat sheet, and the axial ray.
        outcome(
            "hyperboloid",
            &m,
            &Ray::new(Vec3::new(-40.0, 0.0, -c / 2.0), Vec3::x()),
        );
        let axial = outcome(
            "hyperboloid",
            &m,
            &Ray::new(Vec3::new(0.0, 0.0, -200.0), Vec3::z()),
        )
        .expect("the axial ray hits the vertex");
        // The vertex from the defining equation at r = 0: z = -c/2 + (c/2) sqrt((k - 2)/k).
        let vertex = -c / 2.0 + c / 2.0 * ((k - 2.0) / k).sqrt();
        // The root is ill-conditioned as k -> 2: near the vertex df/dz = 2q (z + c/2) while
        // the terms of f are of order |q| c^2, so round-off moves z by about
        // eps c / sqrt((k - 2)/k) (7e-8 mm at k - 2 = 1e-12): that, with a margin of 100.
        let tol = 1e-9 * c + 100.0 * f64::EPSILON * c / ((k - 2.0) / k).sqrt();
        assert!(
            (axial.point.z - vertex).abs() < tol,
            "k {k}: {axial:?} vs {vertex}"
        );
    }
}

#[test]
fn meshes_with_degenerate_triangles_and_flipped_normals() {
    let shape = MirrorShape::Cone(Cone::new(106.6f64.to_radians(), 40.0, 0.0));
    let mut soup = shape.tessellate(64, 16);
    let n = soup.vertices.len() as u32;
    let v = soup.vertices[10];
    soup.vertices
        .extend([v, v, v + Vec3::new(1.0, 0.0, 0.0) * 1e-300]);
    soup.normals.extend([-Vec3::z(); 3]);
    soup.indices
        .extend([[n, n + 1, n + 2], [10, 10, 11], [3, 3, 3]]);
    let good = MeshMirror::new(soup.clone(), MeshNormals::Interpolated, false).unwrap();
    assert_eq!(good.degenerate_triangles, 3);
    assert!(
        good.mean_normal_z < 0.0,
        "the reflective side faces the camera"
    );
    let flipped = MeshMirror::new(soup.clone(), MeshNormals::Flat, true).unwrap();
    assert!(
        flipped.mean_normal_z > 0.0,
        "flipped: the back faces the camera"
    );
    // Only degenerate triangles: an error, not a mesh.
    let only_degenerate = katoptra_optics::mirror::TriangleSoup {
        vertices: vec![v, v, v],
        normals: vec![],
        indices: vec![[0, 1, 2], [0, 0, 0]],
    };
    assert!(MeshMirror::new(only_degenerate, MeshNormals::Flat, false).is_err());
    // The same ray: a front hit on the good mesh, the back on the flipped one, at one point.
    for (x, y) in [(5.0, 0.0), (-3.0, 7.0), (0.0, 0.0), (20.0, 20.0)] {
        let ray = Ray::new(Vec3::new(x, y, -10.0), Vec3::z());
        let a = good.intersect(&ray, f64::INFINITY);
        let b = flipped.intersect(&ray, f64::INFINITY);
        match (a, b) {
            (Some(a), Some(b)) => {
                check_hit("mesh", &ray, &a);
                check_hit("flipped mesh", &ray, &b);
                assert_eq!(a.side, SurfaceSide::Front, "({x}, {y})");
                assert_eq!(b.side, SurfaceSide::Back, "({x}, {y})");
                assert!((a.point - b.point).norm() < 1e-9);
            }
            (a, b) => panic!("({x}, {y}): {a:?} vs {b:?}"),
        }
    }
}
