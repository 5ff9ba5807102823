//! The vectorised forward chain gives every ray bit for bit what the general one-ray path
//! gives it (issue #7: the fast path changes speed, not results).

mod common;

use katoptra_optics::math::direction_from_az_el;
use katoptra_optics::packet::{ChainStatus, ConeChain, KernelIsa};
use katoptra_optics::{Ray, Rig, Vec3};
use katoptra_trace::Fate;
use katoptra_trace::batch::{ForwardBatch, RayBuffer};
use katoptra_trace::path::forward_fate;
use katoptra_trace::trace_spot;
use rand::{RngExt, SeedableRng};

/// Rays from world points all around (near, far, above, below) toward random points of a
/// box around the mirror's tip region and the camera, plus the spot bundle of one point.
fn rays(seed: u64, n: usize) -> RayBuffer {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let mut buf = RayBuffer::with_capacity(n);
    for _ in 0..n {
        let az = rng.random::<f64>() * std::f64::consts::TAU;
        let el = (rng.random::<f64>() * 60.0 - 30.0).to_radians();
        let dist = 10f64.powf(1.0 + 4.5 * rng.random::<f64>());
        let origin = direction_from_az_el(az, el) * dist;
        let target = Vec3::new(
            8.0 * rng.random::<f64>() - 4.0,
            8.0 * rng.random::<f64>() - 4.0,
            12.0 * rng.random::<f64>() - 8.0,
        );
        buf.push(&Ray::new(origin, target - origin));
    }
    buf
}

/// Checks every ray; returns the counts by chain status and the direct and ghost landings.
fn check(rig: &Rig, buf: &RayBuffer) -> ([usize; 9], [usize; 2]) {
    let mut batch = ForwardBatch::new(rig);
    assert!(batch.is_vectorised());
    let direct_ghost = same_as_one_ray_path(&mut batch, rig, buf);
    // The kernel `forward` dispatched to (the most demanding copy the CPU runs) and every
    // copy this CPU runs give the same bits.
    let chain = ConeChain::new(rig).expect("a chain rig");
    let n = buf.len();
    for isa in KernelIsa::ALL {
        let mut other = katoptra_optics::packet::ChainOutput::default();
        if !chain.forward_in(isa, buf.slices(), &mut other) {
            assert!(!isa.available(), "{isa:?} ran nothing");
            continue;
        }
        let (a, b) = (batch.output(), &other);
        assert_eq!(a.status[..n], b.status[..n], "{isa:?}");
        assert_eq!(a.reflected[..n], b.reflected[..n], "{isa:?}");
        assert_eq!(a.ghost[..n], b.ghost[..n], "{isa:?}");
        for (x, y) in [
            (&a.pixel_x, &b.pixel_x),
            (&a.pixel_y, &b.pixel_y),
            (&a.sensor_x, &b.sensor_x),
            (&a.sensor_y, &b.sensor_y),
            (&a.lens_x, &b.lens_x),
            (&a.lens_y, &b.lens_y),
        ] {
            for i in 0..n {
                assert_eq!(
                    x[i].to_bits(),
                    y[i].to_bits(),
                    "ray {i}: dispatched vs {isa:?}"
                );
            }
        }
    }
    let mut by_status = [0usize; 9];
    for &s in &batch.output().status[..buf.len()] {
        by_status[ChainStatus::from_code(s) as usize] += 1;
    }
    (by_status, direct_ghost)
}

/// [`check`]'s first part, for any rig: `batch` gives every ray of `buf` bit for bit what
/// `forward_fate` gives it (fate, throughput, pixel, sensor and lens points), in order;
/// returns the direct and ghost landings.
fn same_as_one_ray_path(batch: &mut ForwardBatch, rig: &Rig, buf: &RayBuffer) -> [usize; 2] {
    let mut seen = 0;
    let mut direct_ghost = [0, 0];
    batch.trace(buf, |i, fate, hit, throughput| {
        let (f2, h2, t2) = forward_fate(rig, buf.ray(i));
        assert_eq!(fate, f2, "ray {i}");
        match fate {
            Fate::Direct => direct_ghost[0] += 1,
            Fate::Ghost => direct_ghost[1] += 1,
            _ => {}
        }
        assert_eq!(throughput.to_bits(), t2.to_bits(), "ray {i}");
        match (hit, h2) {
            (Some(a), Some(b)) => {
                for (x, y) in [
                    (a.pixel.x, b.pixel.x),
                    (a.pixel.y, b.pixel.y),
                    (a.sensor_mm.x, b.sensor_mm.x),
                    (a.sensor_mm.y, b.sensor_mm.y),
                    (a.lens_point_mm.x, b.lens_point_mm.x),
                    (a.lens_point_mm.y, b.lens_point_mm.y),
                ] {
                    assert_eq!(x.to_bits(), y.to_bits(), "ray {i}");
                }
            }
            (None, None) => {}
            _ => panic!("ray {i}: hit mismatch"),
        }
        seen += 1;
    });
    assert_eq!(seen, buf.len());
    direct_ghost
}

#[test]
fn vectorised_chain_matches_the_general_path_bit_for_bit() {
    let (mut landed, mut direct, mut ghost) = (0, 0, 0);
    for (k, (lens_from_tip, stop_z)) in
        [(0.0, 0.0), (6.0, 0.0), (6.0, 3.0), (3.0, -3.0), (6.0, -6.0)]
            .into_iter()
            .enumerate()
    {
        let rig = common::prototype(lens_from_tip, 11.0, stop_z, common::focus(1000.0));
        // Not a multiple of the packet width: the padded tail is checked too.
        let (by_status, [d, g]) = check(&rig, &rays(k as u64, 20_000 + 3 * k));
        landed += by_status[ChainStatus::Landed as usize];
        (direct, ghost) = (direct + d, ghost + g);
        // The spot bundle of one world point (importance-sampled toward the pupil).
        let w = direction_from_az_el(0.5, 8f64.to_radians()) * 1000.0;
        let spot = trace_spot(&rig, &w, 1, 1);
        assert!(spot.rays_traced == 1);
        let region = katoptra_trace::ImportanceRegion::build(&rig, &w);
        if !region.is_empty() {
            let mut buf = RayBuffer::with_capacity(4000);
            let mut rng = rand_pcg::Pcg64::seed_from_u64(9);
            for _ in 0..4000 {
                let (dir, _) = region.sample(
                    rng.random::<f64>(),
                    katoptra_optics::Vec2::new(rng.random::<f64>(), rng.random::<f64>()),
                );
                buf.push(&Ray::new(w, dir));
            }
            let (by_status, [d, g]) = check(&rig, &buf);
            landed += by_status[ChainStatus::Landed as usize];
            (direct, ghost) = (direct + d, ghost + g);
        }
    }
    // The benchmark's rig and bundle: the pupil at the tip, so about half the landings are
    // ghosts (the other rigs' pupils sit below the tip and see few).
    let (by_status, [d, g]) = check(
        &katoptra_trace::bench::peer_rig(),
        &katoptra_trace::bench::forward_bundle(20_007, 3),
    );
    landed += by_status[ChainStatus::Landed as usize];
    (direct, ghost) = (direct + d, ghost + g);
    assert!(
        landed > 1000 && direct > 5000 && ghost > 5000,
        "too few landed rays to test the chain: {landed} ({direct} direct, {ghost} ghost)"
    );
}

#[test]
fn rigs_the_chain_does_not_cover_use_the_general_path() {
    let rig = common::prototype(6.0, 11.0, 0.0, common::focus(1000.0));
    let mesh = common::mesh_cone(&rig, 64, 8);
    assert!(ConeChain::new(&mesh).is_none());
    assert!(!ForwardBatch::new(&mesh).is_vectorised());
}

/// Mesh rigs: the benchmark's (lens at the tip) and the prototype's with an occluder that
/// blocks some rays, each also tilted and shifted (the casts in the mirror's frame), and
/// the prototype's with the lens far below the tip.
fn mesh_rigs() -> Vec<Rig> {
    use katoptra_optics::{Occluder, OccluderShape, Vec2};
    let tilted = |rig: &Rig| {
        let mut rig = rig.clone();
        let pose = nalgebra::Isometry3::new(
            nalgebra::Vector3::new(0.3, -0.2, 0.5),
            nalgebra::Vector3::new(0.02, -0.015, 0.3),
        );
        rig.mirror = katoptra_optics::Mirror::new(rig.mirror.geometry.clone(), 0.9, pose);
        rig
    };
    let mut proto = common::mesh_cone(
        &common::prototype(6.0, 11.0, 0.0, common::focus(1000.0)),
        96,
        12,
    );
    proto.occluders.push(Occluder {
        name: "post".into(),
        shape: OccluderShape::Cylinder {
            center: Vec2::new(20.0, 5.0),
            radius: 6.0,
            z_min: -30.0,
            z_max: 60.0,
        },
    });
    let peer = katoptra_trace::bench::peer_mesh_rig(64, 8);
    // The lens 100 mm below the tip: the outer pixels see past the cone's rim.
    let far = common::mesh_cone(
        &common::prototype(100.0, 11.0, 0.0, common::focus(1000.0)),
        96,
        12,
    );
    vec![
        peer.clone(),
        tilted(&peer),
        proto.clone(),
        tilted(&proto),
        far,
    ]
}

/// On mesh rigs the general path asks every segment's mirror query for a whole batch at
/// once (`ForwardWave`, the casts of different rays interleaved): every ray still gets
/// bit for bit what the one-ray path gives it. Mesh cones with the lens at the tip (the
/// benchmark's rig and bundle: about half the landings ghosts) and below it, in the
/// identity pose and tilted and shifted (the casts in the mirror's frame), with an
/// occluder that blocks some rays, and one batch reused for batches of other lengths.
#[test]
fn mesh_rigs_batch_their_casts_and_keep_the_one_ray_paths_bits() {
    let (mut landed, mut direct, mut ghost, mut blocked) = (0, 0, 0, 0);
    for (k, rig) in mesh_rigs().iter().enumerate() {
        assert!(rig.mirror.casts_in_batches());
        let mut batch = ForwardBatch::new(rig);
        assert!(!batch.is_vectorised());
        for (seed, n) in [(10 + k as u64, 6_001), (20 + k as u64, 37)] {
            let buf = if k < 2 {
                katoptra_trace::bench::forward_bundle(n, seed)
            } else {
                rays(seed, n)
            };
            let [d, g] = same_as_one_ray_path(&mut batch, rig, &buf);
            (direct, ghost) = (direct + d, ghost + g);
            for i in 0..buf.len() {
                match forward_fate(rig, buf.ray(i)).0 {
                    Fate::Blocked(_) => blocked += 1,
                    Fate::Missed | Fate::Unreflected => {}
                    _ => landed += 1,
                }
            }
        }
    }
    assert!(
        landed > 4_000 && direct > 2_000 && ghost > 2_000 && blocked > 500,
        "too few rays of each kind: {landed} landed ({direct} direct, {ghost} ghost), {blocked} blocked"
    );
}

/// On mesh rigs the backward paths of a footprint chunk go through the mirror a wave at a
/// time (`BackwardWave`, the casts interleaved): every sample is still bit for bit what the
/// one-sample path (`trace_pupil_sample`) gives it, and the counts are the samples'. The
/// footprints span two chunks, the second one partial, so the last waves are short; their
/// stop samples are the chunk streams' (`rng::chunk_rng`, `Stream::Footprint`), drawn here
/// as the footprint documents them.
#[test]
fn mesh_rigs_batch_their_backward_casts_and_keep_the_one_sample_bits() {
    use katoptra_optics::Vec2;
    use katoptra_optics::sampling::concentric_disk;
    use katoptra_trace::backward::trace_pupil_sample;
    use katoptra_trace::rng::{Stream, chunk_rng};
    use katoptra_trace::{CHUNK_RAYS, FateCounts, PathClass, trace_footprint};

    // Samples of each path class.
    let mut classes = std::collections::HashMap::<PathClass, usize>::new();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
    for (k, rig) in mesh_rigs().iter().enumerate() {
        assert!(rig.mirror.casts_in_batches());
        let sensor = &rig.camera.sensor;
        let random_pixel = |rng: &mut rand_pcg::Pcg64| {
            Vec2::new(
                -20.0 + (sensor.width_px as f64 + 40.0) * rng.random::<f64>(),
                -20.0 + (sensor.height_px as f64 + 40.0) * rng.random::<f64>(),
            )
        };
        // Footprints: the centre (the tip's ghost region), and random pixels.
        let mut pixels = vec![sensor.principal_point_px + Vec2::new(3.0, -2.0)];
        pixels.extend((0..5).map(|_| random_pixel(&mut rng)));
        for (p, &pixel) in pixels.iter().enumerate() {
            let rays = CHUNK_RAYS + 1_001;
            let seed = 40 + p as u64;
            let got = trace_footprint(rig, pixel, rays, seed);
            let offset = sensor.image_offset_mm(pixel);
            // The counts are summed per chunk and merged in chunk order.
            let (mut counts, mut chunk_counts) = (FateCounts::default(), FateCounts::default());
            let mut rng_chunk = chunk_rng(seed, Stream::Footprint, 0);
            for (i, got) in got.samples.iter().enumerate() {
                let (chunk, in_chunk) = (i as u64 / CHUNK_RAYS, i as u64 % CHUNK_RAYS);
                if in_chunk == 0 && chunk > 0 {
                    rng_chunk = chunk_rng(seed, Stream::Footprint, chunk);
                    counts.merge(&chunk_counts);
                    chunk_counts = FateCounts::default();
                }
                let q = concentric_disk(Vec2::new(
                    rng_chunk.random::<f64>(),
                    rng_chunk.random::<f64>(),
                ));
                let want = trace_pupil_sample(rig, pixel, q, offset);
                assert_eq!(got.fate, want.fate, "rig {k}, pixel {pixel:?}, ray {i}");
                assert_eq!(got.throughput.to_bits(), want.throughput.to_bits());
                let bits = |r: &Ray| {
                    [
                        r.origin.x, r.origin.y, r.origin.z, r.dir.x, r.dir.y, r.dir.z,
                    ]
                    .map(f64::to_bits)
                };
                assert_eq!(
                    bits(&got.world_ray),
                    bits(&want.world_ray),
                    "rig {k}, ray {i}"
                );
                chunk_counts.add(want.fate, want.throughput);
                *classes.entry(got.fate.class()).or_default() += 1;
            }
            counts.merge(&chunk_counts);
            assert_eq!(got.counts, counts, "rig {k}, pixel {pixel:?}");
        }
    }
    // Every kind of sample a backward path can end in occurred (`Missed` only after
    // `MAX_REFLECTIONS`, which a cone does not reach).
    for class in [
        PathClass::Direct,
        PathClass::Ghost,
        PathClass::Unreflected,
        PathClass::Blocked,
    ] {
        assert!(
            classes.get(&class).copied().unwrap_or(0) > 100,
            "{class:?}: {classes:?}"
        );
    }
}

#[test]
fn a_ray_tangent_to_the_cone_at_an_exact_double_root() {
    // The lateral quadratic's double root `b = 0`, `disc = 0`, `c = 0` with `a != 0` (a line
    // touching the cone along a parallel circle): `solve_half_quadratic` returns the root
    // `(0, 0)` and the general path finds a hit at the touching point (on its back, `d . n =
    // 0`); the kernel must too. Such exact zeros need a point where the rounded `c` is exactly
    // 0, searched for here with the kernel's own arithmetic (`k = tan^2`, `c = x^2 - k z^2`).
    let rig = common::prototype(6.0, 11.0, 0.0, common::focus(1000.0));
    let tan = (106.6_f64.to_radians() / 2.0).tan();
    let k = tan * tan;
    let mut buf = RayBuffer::with_capacity(64);
    for i in 1..20_000 {
        let z = 1.0 + i as f64 * 0.0019;
        let x = (k * z * z).sqrt();
        if (x * x + 0.0 * 0.0) - k * z * z == 0.0 {
            // Along +y through (x, 0, z): closest approach to the apex at t = 10, exactly.
            buf.push(&Ray::new(Vec3::new(x, -10.0, z), Vec3::y()));
        }
        if buf.len() == 64 {
            break;
        }
    }
    assert!(buf.len() >= 8, "only {} exact tangent points", buf.len());
    for i in 0..buf.len() {
        assert_eq!(
            forward_fate(&rig, buf.ray(i)).0,
            Fate::Blocked(katoptra_trace::BlockReason::MirrorBack),
            "ray {i}"
        );
    }
    check(&rig, &buf);
}

/// The backward chain (`ConeChain::backward`, through `render::trace_render_batch`) gives
/// every render sample bit for bit what `render::trace_render_sample` gives it: class,
/// radiance and world direction, for rigs with the stop at, in front of and behind the lens,
/// a sharp and a truncated tip, a small and a wide pupil, a reflectance below 1, a stop
/// conjugate to the sensor, the lens centre at the tip (where the kernel hands samples
/// back), the lens far enough below for rays to miss the mirror, and sensor points inside
/// and outside the image circle.
#[test]
fn backward_chain_matches_the_one_sample_path_bit_for_bit() {
    use katoptra_optics::mirror::{Cone, MirrorGeometry, MirrorShape};
    use katoptra_optics::packet::{BACKWARD_BATCH, BackwardStatus, PupilSamples, WorldRays};
    use katoptra_optics::sampling::concentric_disk;
    use katoptra_optics::world::{StripeAxis, Stripes};
    use katoptra_trace::render::{RenderSample, trace_render_batch, trace_render_sample};

    let stripes = Stripes::new(
        StripeAxis::V,
        vec![40.0, 30.0, 50.0],
        vec![[0.9, 0.1, 0.1], [0.1, 0.9, 0.1], [0.1, 0.1, 0.9]],
        3.0,
    )
    .unwrap();
    let world = common::stripes_world(stripes);
    let s_i = common::focus(1000.0);
    // The stop in front at the sensor's conjugate: `z_s (1 - s_i / f) + s_i = 0`.
    let conjugate_z = -s_i / (1.0 - s_i / 6.0);
    let mut rigs = vec![];
    for (lens_from_tip, f_number, stop_z) in [
        (6.0, 11.0, 0.0),
        (0.0, 11.0, 0.0),
        (3.0, 11.0, 3.0),
        (6.0, 1.2, 3.0),
        (6.0, 2.0, -3.0),
        (6.0, 11.0, -6.0),
        (6.0, 11.0, conjugate_z),
        // The lens 100 mm below the tip: the outer pixels' rays pass the cone's rim.
        (100.0, 11.0, 0.0),
    ] {
        rigs.push(common::prototype(lens_from_tip, f_number, stop_z, s_i));
    }
    let mut truncated = common::prototype(6.0, 1.2, 0.0, s_i);
    truncated.mirror.geometry = MirrorGeometry::Analytic(MirrorShape::Cone(Cone::new(
        106.6_f64.to_radians(),
        40.0,
        0.4,
    )));
    truncated.mirror.reflectance = 0.85;
    rigs.push(truncated);

    let mut rng = rand_pcg::Pcg64::seed_from_u64(21);
    let mut by_status = [0usize; 7];
    for (k, rig) in rigs.iter().enumerate() {
        let chain = ConeChain::new(rig).expect("a chain rig");
        for batch_index in 0..1_500 {
            let mut samples = PupilSamples::default();
            for j in 0..BACKWARD_BATCH {
                samples.pixel_x[j] = -50.0 + 868.0 * rng.random::<f64>();
                samples.pixel_y[j] = -50.0 + 593.0 * rng.random::<f64>();
                // Inside the disc, and on its rim and at its centre now and then.
                let u = katoptra_optics::Vec2::new(rng.random::<f64>(), rng.random::<f64>());
                let mut q = concentric_disk(u);
                match rng.random_range(0..16) {
                    0 => q = q.normalize(),
                    1 => q = katoptra_optics::Vec2::zeros(),
                    _ => {}
                }
                (samples.stop_x[j], samples.stop_y[j]) = (q.x, q.y);
            }
            // The dispatched kernel and every copy this CPU runs: the same bits.
            let mut a = WorldRays::default();
            chain.backward(&samples, &mut a);
            for isa in KernelIsa::ALL {
                let mut b = WorldRays::default();
                if !chain.backward_in(isa, &samples, &mut b) {
                    assert!(!isa.available(), "{isa:?} ran nothing");
                    continue;
                }
                assert_eq!(a.status, b.status, "rig {k}, {isa:?}");
                for (x, y) in [
                    (a.ox, b.ox),
                    (a.oy, b.oy),
                    (a.oz, b.oz),
                    (a.dx, b.dx),
                    (a.dy, b.dy),
                    (a.dz, b.dz),
                ] {
                    assert_eq!(x.map(f64::to_bits), y.map(f64::to_bits), "rig {k}, {isa:?}");
                }
            }
            for &s in &a.status {
                by_status[s as usize] += 1;
            }
            // Every count, so the lanes beyond it are computed and left unread.
            let count = 1 + batch_index % BACKWARD_BATCH;
            let mut out = vec![];
            trace_render_batch(rig, Some(&chain), &world, &samples, count, |j, s| {
                out.push((j, *s))
            });
            assert_eq!(out.len(), count);
            for (i, &(j, got)) in out.iter().enumerate() {
                assert_eq!(i, j);
                let pixel = katoptra_optics::Vec2::new(samples.pixel_x[j], samples.pixel_y[j]);
                let stop = katoptra_optics::Vec2::new(samples.stop_x[j], samples.stop_y[j]);
                let want: RenderSample = trace_render_sample(rig, &world, pixel, stop);
                assert_eq!(
                    got.class, want.class,
                    "rig {k}, pixel {pixel:?}, stop {stop:?}"
                );
                assert_eq!(
                    got.radiance.map(f64::to_bits),
                    want.radiance.map(f64::to_bits),
                    "rig {k}, pixel {pixel:?}, stop {stop:?}"
                );
                assert_eq!(
                    [got.world_dir.x, got.world_dir.y, got.world_dir.z].map(f64::to_bits),
                    [want.world_dir.x, want.world_dir.y, want.world_dir.z].map(f64::to_bits),
                    "rig {k}, pixel {pixel:?}, stop {stop:?}"
                );
            }
        }
    }
    let n = |s: BackwardStatus| by_status[s as usize];
    assert!(
        n(BackwardStatus::Reflected) > 50_000
            && n(BackwardStatus::Unreflected) > 1_000
            && n(BackwardStatus::LensRim) > 1_000
            && n(BackwardStatus::MirrorAbsorber) > 100
            && n(BackwardStatus::Fallback) > 100
            && n(BackwardStatus::Stop) == 1_500 * BACKWARD_BATCH,
        "statuses not all reached: {by_status:?}"
    );
}
