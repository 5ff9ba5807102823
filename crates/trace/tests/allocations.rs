//! No allocation per ray (issue #7): a counting global allocator shows that tracing a batch
//! allocates nothing once its buffers exist, and that the allocations of whole spot,
//! footprint and benchmark traces grow with the number of chunks (8192 rays each), not
//! with the number of rays. The same for rendering (issue #4 item 5): a tile's samples
//! allocate nothing, and a whole render allocates per tile (its film), not per sample.
//! One test function, so that no other test allocates meanwhile.
// A global allocator is an `unsafe impl`; this one only counts and forwards to `System`.
#![allow(unsafe_code)]

mod common;

use katoptra_optics::math::direction_from_az_el;
use katoptra_optics::world::{Pattern, StripeAxis, Stripes, Texture, WorldObject};
use katoptra_optics::{Ray, Vec2};
use katoptra_trace::batch::{ForwardBatch, RayBuffer};
use katoptra_trace::bench as wl;
use katoptra_trace::render::{PixelWindow, RenderSettings, render_tile, tiles};
use katoptra_trace::{trace_footprint, trace_spot};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

// SAFETY: every method forwards to `System` with the caller's arguments unchanged; the
// counter is an atomic and never affects the memory handed out.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn count<T>(f: impl FnOnce() -> T) -> (u64, T) {
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    let out = f();
    (ALLOCATIONS.load(Ordering::Relaxed) - before, out)
}

#[test]
fn tracing_does_not_allocate_per_ray() {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let analytic = common::prototype(0.0, 11.0, 0.0, common::focus(1000.0));
    let mesh = common::mesh_cone(&analytic, 128, 16);
    let w = direction_from_az_el(0.5, 8f64.to_radians()) * 1000.0;

    // 1. A batch with its buffers in place allocates nothing, vectorised or not (the mesh
    //    rig's casts go through the BVH a batch at a time, `ForwardWave`, in buffers the
    //    batch keeps).
    for rig in [&analytic, &mesh] {
        let region = katoptra_trace::ImportanceRegion::build(rig, &w);
        let mut buf = RayBuffer::with_capacity(8192);
        for i in 0..8192 {
            let u = (i as f64 + 0.5) / 8192.0;
            let (dir, _) = region.sample(u, Vec2::new(u, 1.0 - u));
            buf.push(&Ray::new(w, dir));
        }
        let mut batch = ForwardBatch::new(rig);
        let mut landed = 0;
        batch.trace(&buf, |_, _, hit, _| landed += hit.is_some() as usize);
        let (n, ()) = count(|| {
            for _ in 0..4 {
                batch.trace(&buf, |_, _, hit, _| landed += hit.is_some() as usize);
            }
        });
        assert!(landed > 0);
        assert_eq!(n, 0, "a batch of 8192 rays allocated {n} times");
    }

    // 2. Whole traces: allocations grow by a few per chunk of 8192 rays, not per ray.
    let per_ray_bound = |small: u64, large: u64, rays: u64| {
        assert!(
            large.saturating_sub(small) * 1000 < rays,
            "{small} -> {large} allocations for {rays} more rays"
        );
    };
    let (a1, _) = count(|| pool.install(|| trace_spot(&analytic, &w, 16_384, 1)));
    let (a2, _) = count(|| pool.install(|| trace_spot(&analytic, &w, 16_384 * 16, 1)));
    per_ray_bound(a1, a2, 16_384 * 15);
    let pixel = Vec2::new(560.0, 200.0);
    let (b1, _) = count(|| pool.install(|| trace_footprint(&analytic, pixel, 16_384, 1)));
    let (b2, _) = count(|| pool.install(|| trace_footprint(&analytic, pixel, 16_384 * 16, 1)));
    per_ray_bound(b1, b2, 16_384 * 15);
    // On the mesh rig each chunk's paths go through the mirror a wave at a time, in buffers
    // the chunk keeps.
    let (m1, _) = count(|| pool.install(|| trace_footprint(&mesh, pixel, 16_384, 1)));
    let (m2, _) = count(|| pool.install(|| trace_footprint(&mesh, pixel, 16_384 * 16, 1)));
    per_ray_bound(m1, m2, 16_384 * 15);
    // Into a buffer of the right length, a footprint trace allocates only per chunk (the
    // chunk counts, rayon's bookkeeping), never the samples: 64 chunks, far fewer than one
    // allocation per 1,000 rays.
    let mut fp = katoptra_trace::FootprintTrace::default();
    let rays = 16_384 * 32;
    pool.install(|| katoptra_trace::trace_footprint_into(&analytic, pixel, rays, 1, &mut fp));
    let samples_at = fp.samples.as_ptr();
    let (b3, ()) = count(|| {
        pool.install(|| katoptra_trace::trace_footprint_into(&analytic, pixel, rays, 2, &mut fp))
    });
    assert!(
        b3 * 1000 < rays,
        "{b3} allocations into a used buffer of {rays} rays"
    );
    assert_eq!(
        fp.samples.as_ptr(),
        samples_at,
        "the sample buffer was reallocated"
    );
    let peer = wl::peer_rig();
    let small = wl::forward_bundle(16_384, 1);
    let large = wl::forward_bundle(16_384 * 16, 1);
    for kernel in [wl::Kernel::Packet, wl::Kernel::Scalar] {
        let (c1, _) = count(|| pool.install(|| wl::trace_bundle(&peer, &small, kernel)));
        let (c2, _) = count(|| pool.install(|| wl::trace_bundle(&peer, &large, kernel)));
        per_ray_bound(c1, c2, 16_384 * 15);
    }

    // 3. Rendering, with a world that uses every kind of pattern lookup (procedural
    //    environment, image texture on a plane, stripes on a cylinder): the samples of a
    //    tile allocate nothing, and a whole render's allocations (one film per tile, the
    //    tile list, rayon's job bookkeeping) do not grow with the samples per pixel.
    let texture = Texture::new(
        2,
        2,
        vec![[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0; 3]],
    )
    .unwrap();
    let stripes = Stripes::new(
        StripeAxis::V,
        vec![40.0, 40.0],
        vec![[1.0, 0.2, 0.2], [0.2, 0.2, 1.0]],
        0.0,
    )
    .unwrap();
    let mut world = common::stripes_world(stripes);
    world.objects.push(
        WorldObject::plane(
            "board",
            w,
            -w,
            katoptra_optics::Vec3::new(0.0, 0.0, -1.0),
            400.0,
            300.0,
            Pattern::Image {
                texture: Arc::new(texture),
                scale: 1.0,
            },
        )
        .unwrap(),
    );
    let sensor = analytic.camera.sensor;
    let settings = |spp: u32| RenderSettings {
        spp,
        seed: 3,
        window: PixelWindow {
            x0: 320,
            y0: 160,
            width: 64,
            height: 48,
        },
    };
    let all = tiles(&sensor, &settings(1).window);
    let mut landed = [0u64; 2];
    let (n, ()) = count(|| {
        for tile in &all {
            render_tile(&analytic, &world, &settings(16), tile, |_, _, s| {
                landed[s.reflected() as usize] += (s.radiance.iter().sum::<f64>() > 0.0) as u64;
            });
        }
    });
    assert!(
        landed[1] > 0,
        "no reflected sample saw the world: {landed:?}"
    );
    assert_eq!(
        n,
        0,
        "rendering {} tiles at 16 spp allocated {n} times",
        all.len()
    );
    let render = |spp: u32| {
        count(|| {
            pool.install(|| {
                katoptra_estimate::film::render(&analytic, &world, &settings(spp), &|_| {})
            })
        })
    };
    let (d1, small) = render(2);
    let (d2, large) = render(32);
    assert_eq!(small.samples(), 64 * 48 * 2);
    assert_eq!(large.samples(), 64 * 48 * 32);
    per_ray_bound(d1, d2, 64 * 48 * 30);
}
