//! `limit_mesh_builds`: a mesh whose BVH build would take more memory than the process may
//! use is `MeshError::TooLarge`, found while the leaves are made, before the build's peak.
//! Checked against a second method, a global allocator that records the heap's peak: the
//! estimate (`mesh_build_peak_bytes`, 480 bytes a leaf) bounds what an unlimited build
//! really takes, a refused build stays far below its limit, and builds on two threads
//! that each fit but together would not run one after the other. Its own test binary and one
//! test function, because the limit is set once for the process and the peak is the
//! process's.
// A global allocator is an `unsafe impl`; this one only counts and forwards to `System`.
#![allow(unsafe_code)]

use katoptra_optics::MirrorShape;
use katoptra_optics::mirror::{
    Cone, MeshBuildLimit, MeshError, MeshMirror, MeshNormals, check_mesh_build, limit_mesh_builds,
    mesh_build_peak_bytes,
};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::Barrier;
use std::sync::atomic::{AtomicI64, Ordering};

struct PeakBytes;

static LIVE: AtomicI64 = AtomicI64::new(0);
static PEAK: AtomicI64 = AtomicI64::new(0);

fn grew(by: i64) {
    let now = LIVE.fetch_add(by, Ordering::Relaxed) + by;
    PEAK.fetch_max(now, Ordering::Relaxed);
}

// SAFETY: every method forwards to `System` with the caller's arguments unchanged; the
// counters are atomics and never affect the memory handed out.
unsafe impl GlobalAlloc for PeakBytes {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        grew(layout.size() as i64);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size() as i64, Ordering::Relaxed);
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        grew(new_size as i64 - layout.size() as i64);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: PeakBytes = PeakBytes;

/// The result of `f` and the most the heap grew above its level before `f` while it ran.
fn peak_of<T>(f: impl FnOnce() -> T) -> (T, i64) {
    let before = LIVE.load(Ordering::Relaxed);
    PEAK.store(before, Ordering::Relaxed);
    let out = f();
    (out, PEAK.load(Ordering::Relaxed) - before)
}

#[test]
fn a_mesh_beyond_the_build_limit_is_refused_before_its_peak() {
    let cone = MirrorShape::Cone(Cone::new(106.6f64.to_radians(), 40.0, 0.0));
    let soup = || cone.tessellate(256, 32);
    // Unlimited: the build's real heap peak (447 bytes a leaf when the estimate was set) is
    // within the estimate of 480 a leaf, and no more than a third below it: an estimate far
    // above what builds take would refuse meshes that fit.
    assert!(check_mesh_build(&soup().vertices, &soup().indices).is_ok());
    let s = soup();
    let soup_bytes = (s.vertices.capacity() + s.normals.capacity()) as i64 * 24
        + s.indices.capacity() as i64 * 12;
    let (mirror, peak) = peak_of(|| MeshMirror::new(s, MeshNormals::Interpolated, false));
    let mirror = mirror.expect("a valid mesh");
    let leaves = mirror.bvh_fragment_count();
    let estimate = mesh_build_peak_bytes(leaves) as i64;
    let peak = peak + soup_bytes;
    assert!(
        peak <= estimate && 3 * peak >= 2 * estimate,
        "the build of {leaves} leaves peaked at {peak} bytes on the heap; estimated {estimate}"
    );
    let triangles = mirror.triangle_count();
    drop(mirror);

    // Limited to a byte less than the estimate: refused, with the leaves it counted.
    let limit = MeshBuildLimit {
        bytes: estimate as u64 - 1,
        name: "the test's limit".into(),
    };
    assert!(limit_mesh_builds(limit.clone()));
    assert!(
        !limit_mesh_builds(MeshBuildLimit {
            bytes: u64::MAX,
            name: "another".into()
        }),
        "the limit is set once"
    );
    let s = soup();
    let (refused, peak) = peak_of(|| MeshMirror::new(s, MeshNormals::Interpolated, false));
    let expected = MeshError::TooLarge {
        triangles,
        leaves,
        bytes: estimate as u64,
        limit: limit.name.clone(),
    };
    assert_eq!(refused.err(), Some(expected.clone()));
    assert!(
        peak + soup_bytes <= estimate / 3,
        "a refused build took {peak} bytes besides the soup's {soup_bytes}; its build {estimate}"
    );
    // The counting pass finds the same leaves; a mesh within the limit still builds.
    assert_eq!(
        check_mesh_build(&soup().vertices, &soup().indices),
        Err(expected)
    );
    let small = MeshMirror::new(cone.tessellate(64, 8), MeshNormals::Interpolated, false)
        .expect("within the limit");
    assert!(mesh_build_peak_bytes(small.bvh_fragment_count()) <= limit.bytes);
    drop(small);

    // Two builds at once, each within the limit, together beyond it (each at least 60 % of
    // it): the second waits for the first, so the heap holds one build's peak at a time.
    // Without the wait the two peaks overlap, about 2 x 0.93 of the estimate (the builds
    // peak at 447 of the 480 bytes a leaf above, and start together at the barrier).
    // (The leaves do not fall with the rings: fewer make larger triangles, cut finer.)
    let (h, leaves) = (1..32)
        .rev()
        .filter_map(|h| {
            let mirror = MeshMirror::new(cone.tessellate(256, h), MeshNormals::Interpolated, false);
            Some((h, mirror.ok()?.bvh_fragment_count()))
        })
        .find(|&(_, leaves)| 5 * mesh_build_peak_bytes(leaves) <= 4 * limit.bytes)
        .expect("a smaller tessellation fits");
    let estimate = mesh_build_peak_bytes(leaves);
    assert!(
        5 * estimate >= 3 * limit.bytes,
        "256 x {h}: {estimate} bytes against the limit's {}",
        limit.bytes
    );
    let barrier = &Barrier::new(2);
    let soups = [cone.tessellate(256, h), cone.tessellate(256, h)];
    let (built, peak) = peak_of(|| {
        std::thread::scope(|scope| {
            let runs: Vec<_> = soups
                .map(|s| {
                    scope.spawn(move || {
                        barrier.wait();
                        MeshMirror::new(s, MeshNormals::Interpolated, false)
                            .map(|m| m.bvh_fragment_count())
                    })
                })
                .into_iter()
                .collect();
            runs.into_iter()
                .map(|r| r.join().expect("no panic"))
                .collect::<Vec<_>>()
        })
    });
    assert_eq!(built, [Ok(leaves), Ok(leaves)]);
    assert!(
        peak <= estimate as i64,
        "two builds of {leaves} leaves (256 x {h}) at once peaked at {peak} bytes on the heap; \
         one is estimated at {estimate}, the limit is {}",
        limit.bytes
    );
}
