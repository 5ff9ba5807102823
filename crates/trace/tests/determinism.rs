//! The same seed gives bit-identical bundles for any thread count (issue #3 item 6).

mod common;

use katoptra_optics::Vec2;
use katoptra_optics::math::direction_from_az_el;
use katoptra_trace::{FootprintTrace, trace_footprint, trace_footprint_into, trace_spot};

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
}

#[test]
fn spot_and_footprint_do_not_depend_on_threads() {
    let rig = common::prototype(0.0, 11.0, 0.0, common::focus(1000.0));
    let w = direction_from_az_el(1.0, 8f64.to_radians()) * 1000.0;
    let bits = |threads: usize| {
        pool(threads).install(|| {
            let spot = trace_spot(&rig, &w, 100_000, 3);
            let fp = trace_footprint(&rig, Vec2::new(600.25, 120.5), 50_000, 3);
            let mut v: Vec<u64> = spot
                .hits
                .iter()
                .flat_map(|h| [h.pixel.x.to_bits(), h.pixel.y.to_bits(), h.weight.to_bits()])
                .collect();
            v.extend(
                fp.samples
                    .iter()
                    .flat_map(|s| [s.world_ray.dir.x.to_bits(), s.world_ray.dir.z.to_bits()]),
            );
            v.extend(spot.counts.rays);
            v
        })
    };
    let one = bits(1);
    assert!(one.len() > 1000);
    assert_eq!(one, bits(2));
    assert_eq!(one, bits(3));
}

/// `trace_footprint_into` gives `trace_footprint`'s result bit for bit whatever its buffer
/// held: longer, shorter or of the same length (the case that skips the refill), another
/// pixel and seed, and on another thread count.
#[test]
fn footprint_into_a_used_buffer_equals_a_fresh_trace() {
    let rig = common::prototype(0.0, 11.0, 0.0, common::focus(1000.0));
    let pixel = Vec2::new(600.25, 120.5);
    let bits = |t: &FootprintTrace| {
        let mut v = vec![
            t.pixel.x.to_bits(),
            t.pixel.y.to_bits(),
            t.image_azimuth.to_bits(),
            t.rays_traced,
        ];
        v.extend(t.samples.iter().flat_map(|s| {
            let (o, d) = (s.world_ray.origin, s.world_ray.dir);
            [o.x, o.y, o.z, d.x, d.y, d.z, s.throughput].map(f64::to_bits)
        }));
        v
    };
    let fresh = pool(1).install(|| trace_footprint(&rig, pixel, 30_000, 3));
    let want = bits(&fresh);
    let mut buf = FootprintTrace::default();
    for (threads, other_rays) in [(1, 45_000), (2, 30_000), (2, 10_000), (1, 30_000)] {
        pool(threads).install(|| {
            trace_footprint_into(&rig, Vec2::new(100.5, 400.0), other_rays, 9, &mut buf);
            assert_eq!(buf.samples.len(), other_rays as usize);
            trace_footprint_into(&rig, pixel, 30_000, 3, &mut buf);
        });
        assert_eq!(
            bits(&buf),
            want,
            "after {other_rays} rays on {threads} threads"
        );
        assert_eq!(buf.counts, fresh.counts);
        assert_eq!(
            buf.samples.iter().map(|s| s.fate).collect::<Vec<_>>(),
            fresh.samples.iter().map(|s| s.fate).collect::<Vec<_>>()
        );
    }
}
