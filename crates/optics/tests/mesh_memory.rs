//! `MeshMirror::heap_bytes` (issue #7, what the mesh BVH costs as triangles grow) against a
//! second method: a global allocator that counts the bytes live on the heap. Building a
//! mirror from a triangle soup must grow the live heap by what `heap_bytes` reports, less
//! the soup's buffers, which the mirror takes over; building parry's own `TriMesh` later
//! (for casts through it) by what `heap_bytes` then adds. One test function, so that no
//! other test allocates meanwhile.
// A global allocator is an `unsafe impl`; this one only counts and forwards to `System`.
#![allow(unsafe_code)]

use katoptra_optics::MirrorShape;
use katoptra_optics::mirror::{Cone, MeshMirror, MeshNormals};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicI64, Ordering};

struct LiveBytes;

static LIVE: AtomicI64 = AtomicI64::new(0);

// SAFETY: every method forwards to `System` with the caller's arguments unchanged; the
// counter is an atomic and never affects the memory handed out.
unsafe impl GlobalAlloc for LiveBytes {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LIVE.fetch_add(layout.size() as i64, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size() as i64, Ordering::Relaxed);
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LIVE.fetch_add(new_size as i64 - layout.size() as i64, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: LiveBytes = LiveBytes;

#[test]
fn heap_bytes_is_what_the_build_leaves_on_the_heap() {
    let cone = MirrorShape::Cone(Cone::new(106.6f64.to_radians(), 40.0, 0.0));
    let mut totals = Vec::new();
    for (az, h) in [(32, 4), (128, 16), (256, 32)] {
        for normals in [MeshNormals::Interpolated, MeshNormals::Flat] {
            let soup = cone.tessellate(az, h);
            // The mirror keeps the soup's vertices and indices and the normals it is given
            // (here the soup's, which `tessellate` fills), so building moves them in.
            assert!(!soup.normals.is_empty());
            let before = LIVE.load(Ordering::Relaxed);
            let soup_heap = (soup.vertices.capacity() + soup.normals.capacity()) * 24
                + soup.indices.capacity() * 12;
            let mut mirror = MeshMirror::new(soup, normals, false).expect("a valid mesh");
            let grown = LIVE.load(Ordering::Relaxed) - before;
            let bytes = mirror.heap_bytes();
            // Exact: every buffer the build allocates and keeps is one of those counted,
            // and the soup's own buffers are the mirror's `mesh_buffers`.
            assert_eq!(
                grown + soup_heap as i64,
                bytes.total() as i64,
                "{az} x {h} {normals:?}: the heap grew by {grown} bytes with a soup of \
                 {soup_heap}, heap_bytes says {bytes:?}"
            );
            assert_eq!(bytes.mesh_buffers, soup_heap);
            // Closed forms of the parts with a fixed layout: 128-byte nodes, at least one
            // node per four leaves; one 72-byte record a triangle.
            let leaves = mirror.bvh_fragment_count();
            assert_eq!(bytes.triangle_records, 72 * mirror.triangle_count());
            assert_eq!(bytes.fragment_bvh % 128, 0);
            assert!(bytes.fragment_bvh >= 128 * leaves.div_ceil(4), "{bytes:?}");
            // parry's own `TriMesh` is built only for casts through it, and then holds
            // its copy of the vertices (24 bytes each) and indices (12 a triangle) and its
            // BVH, exactly what the heap grows by.
            assert_eq!(bytes.parry_trimesh, 0, "{bytes:?}");
            let before_stock = LIVE.load(Ordering::Relaxed);
            mirror.set_stock_bvh(true);
            let stock_grown = LIVE.load(Ordering::Relaxed) - before_stock;
            let with_stock = mirror.heap_bytes();
            assert_eq!(
                stock_grown, with_stock.parry_trimesh as i64,
                "{with_stock:?}"
            );
            assert_eq!(with_stock.total(), bytes.total() + with_stock.parry_trimesh);
            let copy = 24 * mirror.vertex_count() + 12 * mirror.triangle_count();
            assert!(with_stock.parry_trimesh > copy, "{with_stock:?}");
            totals.push((mirror.triangle_count(), bytes.total()));
        }
    }
    // The shading mode holds no memory of its own, and finer meshes hold more.
    for pair in totals.chunks(2) {
        assert_eq!(pair[0], pair[1]);
    }
    assert!(
        totals
            .windows(2)
            .all(|w| w[0].0 <= w[1].0 && w[0].1 <= w[1].1)
    );
}
