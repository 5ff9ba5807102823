//! Microbenchmarks of the optics kernels (issue #7): each mirror's intersection, the thin
//! lens (`Camera::accept`, `Camera::pupil_ray`), pupil sampling and the vectorised chain.
//! `cargo bench -p katoptra-optics`; each iteration processes a fixed set of rays, so the
//! time per iteration divided by the set size is the cost of one call.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use katoptra_optics::mirror::{
    Cone, MeshCastScratch, MeshMirror, MeshNormals, PlaneMirror, Quadric, QuadricKind,
};
use katoptra_optics::packet::{ChainOutput, ConeChain, KernelIsa, RaySlices};
use katoptra_optics::sampling::concentric_disk;
use katoptra_optics::{
    ApertureStop, Camera, Mirror, MirrorGeometry, MirrorShape, Ray, Rig, Sensor, ThinLens, Vec2,
    Vec3,
};
use nalgebra::Isometry3;
use rand::{RngExt, SeedableRng};
use std::hint::black_box;

const N: usize = 4096;

fn rng() -> rand_pcg::Pcg64 {
    rand_pcg::Pcg64::seed_from_u64(7)
}

/// Rays from below (the camera side) toward the mirror region: origins on a disk at z = -6,
/// directions through random points of `[-r, r]^2` at height `z`.
fn rays_up(r: f64, z: f64) -> Vec<Ray> {
    let mut g = rng();
    (0..N)
        .map(|_| {
            let o = Vec3::new(
                0.5 * (g.random::<f64>() - 0.5),
                0.5 * (g.random::<f64>() - 0.5),
                -6.0,
            );
            let t = Vec3::new(
                r * (2.0 * g.random::<f64>() - 1.0),
                r * (2.0 * g.random::<f64>() - 1.0),
                z,
            );
            Ray::new(o, (t - o).normalize())
        })
        .collect()
}

fn prototype_camera(lens_from_tip: f64) -> Camera {
    let sensor = Sensor {
        width_px: 768,
        height_px: 493,
        pitch_x_mm: 0.011,
        pitch_y_mm: 0.013,
        distance_mm: 1000.0 * 6.0 / 994.0,
        principal_point_px: Sensor::default_principal_point(768, 493),
    };
    Camera::new(
        ThinLens::new(6.0, 2.5),
        ApertureStop {
            radius_mm: 6.0 / 22.0,
            z_mm: 0.0,
        },
        sensor,
        lens_from_tip,
    )
}

fn mirrors(c: &mut Criterion) {
    let cone = MirrorShape::Cone(Cone::new(106.6_f64.to_radians(), 40.0, 0.0));
    let shapes: Vec<(&str, MirrorShape, Vec<Ray>)> = vec![
        ("cone", cone.clone(), rays_up(20.0, 10.0)),
        (
            "paraboloid",
            MirrorShape::Quadric(Quadric::new(
                QuadricKind::Paraboloid { focal_length: 10.0 },
                30.0,
            )),
            rays_up(20.0, 10.0),
        ),
        (
            "hyperboloid",
            MirrorShape::Quadric(Quadric::new(
                QuadricKind::Hyperboloid { k: 6.0, c: 30.0 },
                30.0,
            )),
            rays_up(20.0, 10.0),
        ),
        (
            "ellipsoid",
            MirrorShape::Quadric(Quadric::new(
                QuadricKind::Ellipsoid {
                    c: 30.0,
                    semi_major: 40.0,
                },
                30.0,
            )),
            rays_up(20.0, 10.0),
        ),
        (
            "sphere",
            MirrorShape::Quadric(Quadric::new(
                QuadricKind::Sphere {
                    radius: 30.0,
                    center: 40.0,
                },
                30.0,
            )),
            rays_up(20.0, 10.0),
        ),
        (
            "plane",
            MirrorShape::Plane(PlaneMirror {
                distance: 10.0,
                radius: 30.0,
            }),
            rays_up(20.0, 10.0),
        ),
    ];
    let mut group = c.benchmark_group("mirror_intersect");
    group.throughput(Throughput::Elements(N as u64));
    for (name, shape, rays) in &shapes {
        group.bench_function(*name, |b| {
            b.iter(|| {
                let mut hits = 0usize;
                for r in rays {
                    hits += black_box(shape.intersect_local(r, f64::INFINITY)).is_some() as usize;
                }
                hits
            })
        });
    }
    // The mesh cone, 512 x 64 segments (65,536 triangles), from the camera side and near
    // the apex (where 512 triangles meet), with the fragment BVH and with parry's own.
    let mut mesh = MeshMirror::new(cone.tessellate(512, 64), MeshNormals::Interpolated, false)
        .expect("valid mesh");
    for (name, rays) in [
        ("mesh_cone_512x64", rays_up(20.0, 10.0)),
        ("mesh_cone_512x64_near_apex", rays_up(0.3, 0.2)),
    ] {
        mesh.set_stock_bvh(false);
        group.bench_function(name, |b| {
            b.iter(|| {
                rays.iter()
                    .filter(|r| black_box(mesh.intersect(r, f64::INFINITY)).is_some())
                    .count()
            })
        });
        // The same casts through `intersect_many` (eight walks interleaved).
        let t_max = vec![f64::INFINITY; rays.len()];
        let mut hits = vec![None; rays.len()];
        let mut scratch = MeshCastScratch::default();
        group.bench_function(format!("{name}_many"), |b| {
            b.iter(|| {
                mesh.intersect_many(&rays, &t_max, &mut hits, &mut scratch);
                black_box(&hits).iter().filter(|h| h.is_some()).count()
            })
        });
        let mut stock = mesh.clone();
        stock.set_stock_bvh(true);
        group.bench_function(format!("{name}_parry_bvh"), |b| {
            b.iter(|| {
                rays.iter()
                    .filter(|r| black_box(stock.intersect(r, f64::INFINITY)).is_some())
                    .count()
            })
        });
    }
    group.finish();
}

fn camera(c: &mut Criterion) {
    let cam = prototype_camera(6.0);
    let mut g = rng();
    // Object-space rays from 20 mm in front of the lens toward random lens points.
    let forward: Vec<Ray> = (0..N)
        .map(|_| {
            let o = Vec3::new(
                4.0 * g.random::<f64>() - 2.0,
                4.0 * g.random::<f64>() - 2.0,
                cam.lens_z_system + 20.0,
            );
            let q = concentric_disk(Vec2::new(g.random(), g.random())) * 0.3;
            let t = Vec3::new(q.x, q.y, cam.lens_z_system);
            Ray::new(o, (t - o).normalize())
        })
        .collect();
    let backward: Vec<(Vec2, Vec2)> = (0..N)
        .map(|_| {
            (
                Vec2::new(767.0 * g.random::<f64>(), 492.0 * g.random::<f64>()),
                concentric_disk(Vec2::new(g.random(), g.random())),
            )
        })
        .collect();
    let mut group = c.benchmark_group("thin_lens");
    group.throughput(Throughput::Elements(N as u64));
    group.bench_function("accept", |b| {
        b.iter(|| {
            forward
                .iter()
                .filter(|r| black_box(cam.accept(r)).is_ok())
                .count()
        })
    });
    group.bench_function("pupil_ray", |b| {
        b.iter(|| {
            backward
                .iter()
                .filter(|(p, q)| black_box(cam.pupil_ray(*p, *q)).is_ok())
                .count()
        })
    });
    group.finish();
    let squares: Vec<Vec2> = (0..N).map(|_| Vec2::new(g.random(), g.random())).collect();
    let mut group = c.benchmark_group("pupil_sampling");
    group.throughput(Throughput::Elements(N as u64));
    group.bench_function("concentric_disk", |b| {
        b.iter(|| {
            squares
                .iter()
                .map(|&u| black_box(concentric_disk(u)).x)
                .sum::<f64>()
        })
    });
    group.finish();
}

fn chain(c: &mut Criterion) {
    // The forward chain on the cone of the Figure 2 rig (lens centre at the tip): world
    // rays from 1 m toward the tip region, vectorised and one at a time.
    let rig = Rig {
        camera: prototype_camera(0.0),
        mirror: Mirror::new(
            MirrorGeometry::Analytic(MirrorShape::Cone(Cone::new(
                106.6_f64.to_radians(),
                40.0,
                0.0,
            ))),
            1.0,
            Isometry3::identity(),
        ),
        occluders: Vec::new(),
    };
    let mut g = rng();
    let rays: Vec<Ray> = (0..N)
        .map(|_| {
            let az = g.random::<f64>() * std::f64::consts::TAU;
            let o = Vec3::new(
                1000.0 * az.cos(),
                1000.0 * az.sin(),
                -100.0 * g.random::<f64>(),
            );
            let t = Vec3::new(
                0.6 * g.random::<f64>() - 0.3,
                0.6 * g.random::<f64>() - 0.3,
                0.3 * g.random::<f64>(),
            );
            Ray::new(o, (t - o).normalize())
        })
        .collect();
    let soa: [Vec<f64>; 6] = [
        rays.iter().map(|r| r.origin.x).collect(),
        rays.iter().map(|r| r.origin.y).collect(),
        rays.iter().map(|r| r.origin.z).collect(),
        rays.iter().map(|r| r.dir.x).collect(),
        rays.iter().map(|r| r.dir.y).collect(),
        rays.iter().map(|r| r.dir.z).collect(),
    ];
    let chain = ConeChain::new(&rig).expect("an analytic cone rig");
    let mut out = ChainOutput::default();
    let mut group = c.benchmark_group("forward_chain");
    group.throughput(Throughput::Elements(N as u64));
    let soa_rays = RaySlices {
        ox: &soa[0],
        oy: &soa[1],
        oz: &soa[2],
        dx: &soa[3],
        dy: &soa[4],
        dz: &soa[5],
    };
    // The copy `forward` dispatches to on this CPU (the most demanding it runs), and each
    // copy by name that the CPU runs (`cone_packet_portable`: the baseline target's SSE2).
    group.bench_function("cone_packet", |b| {
        b.iter(|| {
            chain.forward(soa_rays, &mut out);
            black_box(out.status[N - 1])
        })
    });
    for isa in KernelIsa::ALL.into_iter().filter(|k| k.available()) {
        group.bench_function(format!("cone_packet_{}", isa.name()), |b| {
            b.iter(|| {
                chain.forward_in(isa, soa_rays, &mut out);
                black_box(out.status[N - 1])
            })
        });
    }
    group.bench_function("cone_one_ray_intersect_and_accept", |b| {
        b.iter(|| {
            let mut landed = 0usize;
            for r in &rays {
                if let Some(h) = rig.mirror.intersect(r, f64::INFINITY) {
                    let refl = Ray::new(h.point, katoptra_optics::math::reflect(&r.dir, &h.normal));
                    landed += black_box(rig.camera.accept(&refl)).is_ok() as usize;
                }
            }
            landed
        })
    });
    group.finish();
}

criterion_group!(benches, mirrors, camera, chain);
criterion_main!(benches);
