//! The one place that speaks parry's (glam) vector types. parry3d-f64 0.31 uses glam's
//! `DVec3`; the rest of the crate uses nalgebra. Conversions happen here and nowhere else.
//!
//! The mesh is a parry `TriMesh`. Ray casts do not use the `TriMesh`'s own BVH (one leaf per
//! triangle) but a parry [`Bvh`] built over *fragments* of the triangles: every triangle
//! whose bounding box is much larger than the triangle is clipped into pieces with tight
//! boxes ("early split clipping", Ernst and Greiner, "Early Split Clipping for Bounding
//! Volume Hierarchies", IEEE Symposium on Interactive Ray Tracing 2007). A tessellated cone
//! is the case that needs it: 512 long, thin wedges meet at the apex, where the camera's
//! rays converge, and their boxes all contain the apex, so a ray near it tests hundreds of
//! triangles (docs/performance.md measures both). Leaves are tested with the
//! Moller-Trumbore ray-triangle test on precomputed edges, both sides.
//!
//! parry builds that tree (`Bvh::from_leaves`, binned SAH); the casts traverse it as a
//! [`WideBvh`], the same tree with two levels per node: four slab tests at a time (256-bit
//! instructions on CPUs with AVX2), a fixed stack, nearer children first. It finds parry's
//! traversal's hit bit for bit, and of two triangles hit at exactly the same distance the
//! one with the smaller index (`tests::wide_bvh_finds_what_parrys_traversal_finds`).

use crate::lanes::{Isa, Lanes, Portable};
use crate::math::Vec3;
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::math::Vector as PVector;
use parry3d_f64::partitioning::{Bvh, BvhBuildStrategy, BvhNodeIndex, TraversalAction};
use parry3d_f64::query::{Ray as PRay, RayCast};
use parry3d_f64::shape::TriMesh;
use std::sync::OnceLock;

#[inline]
fn to_parry(v: &Vec3) -> PVector {
    PVector::new(v.x, v.y, v.z)
}

/// A fragment is split further while its box's surface area exceeds this many times the
/// area of the triangle part inside it (a well-shaped triangle in its box scores 4 to 8).
const SPLIT_RATIO: f64 = 16.0;
/// Fragments stop splitting below this size, relative to the mesh's bounding radius.
const MIN_FRAGMENT: f64 = 1e-5;
/// At most this many levels of splitting per triangle.
const MAX_SPLIT_DEPTH: u32 = 40;
/// At most this many fragments per triangle. Only a sliver splits into many: one as long
/// as the mesh is wide keeps failing [`SPLIT_RATIO`] down to [`MIN_FRAGMENT`], up to
/// `1 / MIN_FRAGMENT` = 100,000 fragments, and a 2.6 KB OBJ of 167 such slivers (found by
/// the fuzz target `mesh`, docs/reliability.md#fixed-problems) built 6,946,930 of them
/// without the cap (counted with the cap lifted), 2.7 GB and 19 s. The bundled meshes'
/// triangles stay far below the cap, and the cap changes no hit: fragments only decide
/// which triangles a ray is tested against.
pub const MAX_TRIANGLE_FRAGMENTS: usize = 1024;
/// Relative inflation of fragment boxes (covers the round-off of the clipping).
const BOX_PAD: f64 = 1e-9;
/// Barycentric tolerance of the ray-triangle test, so that rays through a shared edge or
/// vertex are not lost between neighbours to round-off.
const BARY_EPS: f64 = 1e-12;

/// A triangle for the ray test: one vertex and the two edges from it.
#[derive(Clone, Copy, Debug)]
struct Tri {
    a: Vec3,
    e1: Vec3,
    e2: Vec3,
}

// Three f64 vectors, as `MeshHeapBytes::triangle_records` documents.
const _: () = assert!(size_of::<Tri>() == 72);

/// A parry triangle mesh with a fragment BVH for ray casts: parry builds the BVH over the
/// fragments' boxes, and it is kept as [`WideBvh`], its two top levels of every subtree
/// merged into one 4-box node.
#[derive(Clone)]
pub(crate) struct ParryMesh {
    /// parry's own `TriMesh` and its per-triangle BVH, built on the first [`Self::stock`]
    /// (a [`Self::cast_stock`], or `MeshMirror::set_stock_bvh(true)`): only the
    /// `--stock-bvh` benchmark and the tests that measure the
    /// fragment BVH against it cast through it, and it is 176 bytes a triangle, about a
    /// fifth of a mesh's heap (docs/performance.md, "Mesh size and memory"). `None` inside
    /// if parry refused the mesh, which [`Self::new`]'s checks rule out.
    stock: OnceLock<Option<TriMesh>>,
    wide: WideBvh,
    /// Number of BVH leaves (triangle fragments).
    fragments: usize,
    /// One ray-test record a triangle, in the mesh's order.
    tris: Vec<Tri>,
}

impl std::fmt::Debug for ParryMesh {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ParryMesh")
            .field("triangles", &self.tris.len())
            .field("fragments", &self.fragments)
            .finish()
    }
}

/// Area of a convex polygon.
fn polygon_area(p: &[Vec3]) -> f64 {
    let mut s = Vec3::zeros();
    for i in 1..p.len().saturating_sub(1) {
        s += (p[i] - p[0]).cross(&(p[i + 1] - p[0]));
    }
    0.5 * s.norm()
}

fn bounds(p: &[Vec3]) -> (Vec3, Vec3) {
    let mut lo = p[0];
    let mut hi = p[0];
    for q in &p[1..] {
        lo = lo.inf(q);
        hi = hi.sup(q);
    }
    (lo, hi)
}

/// The part of the convex polygon `p` on one side of the plane `x[axis] = at` (`keep_below`
/// keeps `x[axis] <= at`), Sutherland-Hodgman.
fn clip(p: &[Vec3], axis: usize, at: f64, keep_below: bool, out: &mut Vec<Vec3>) {
    out.clear();
    let inside = |v: &Vec3| {
        if keep_below {
            v[axis] <= at
        } else {
            v[axis] >= at
        }
    };
    for i in 0..p.len() {
        let (a, b) = (p[i], p[(i + 1) % p.len()]);
        let (ia, ib) = (inside(&a), inside(&b));
        if ia {
            out.push(a);
        }
        if ia != ib {
            let t = (at - a[axis]) / (b[axis] - a[axis]);
            let mut x = a + (b - a) * t;
            x[axis] = at;
            out.push(x);
        }
    }
}

/// Boxes of the fragments of triangle `tri`, appended to `out`.
fn fragments(tri: [Vec3; 3], min_size: f64, out: &mut Vec<(Vec3, Vec3)>) {
    let start = out.len();
    let mut stack: Vec<(Vec<Vec3>, u32)> = vec![(tri.to_vec(), 0)];
    let mut below = Vec::new();
    let mut above = Vec::new();
    while let Some((poly, depth)) = stack.pop() {
        let (lo, hi) = bounds(&poly);
        let ext = hi - lo;
        let sa = 2.0 * (ext.x * ext.y + ext.y * ext.z + ext.z * ext.x);
        let axis = ext.imax();
        // A split turns this polygon into at most two: the fragments made and pending stay
        // within the cap.
        let budget_left = out.len() - start + stack.len() + 2 <= MAX_TRIANGLE_FRAGMENTS;
        if depth >= MAX_SPLIT_DEPTH
            || !budget_left
            || ext[axis] <= min_size
            || sa <= SPLIT_RATIO * polygon_area(&poly)
        {
            out.push((lo, hi));
            continue;
        }
        let at = 0.5 * (lo[axis] + hi[axis]);
        clip(&poly, axis, at, true, &mut below);
        clip(&poly, axis, at, false, &mut above);
        for part in [&below, &above] {
            if part.len() >= 3 {
                stack.push((part.clone(), depth + 1));
            }
        }
    }
}

/// The slab test (Kay and Kajiya, "Ray Tracing Complex Scenes", SIGGRAPH 1986; in the form
/// of Williams et al., "An Efficient and Robust Ray-Box Intersection Algorithm", JGT 10(1),
/// 2005) of the ray `o + t d`, `inv` the componentwise `1 / d`, against the four boxes of
/// `n`: each box's entry distance (clamped to 0), and as bits the lanes whose box the ray
/// meets (entry no later than exit) no farther than `best`. Written operation by operation
/// over the lanes, the form the compiler's vectoriser turns into packed instructions.
///
/// For a direction with a zero component a product can be `0 * inf = NaN`; `f64::min` and
/// `f64::max` then take the other operand, which treats the ray as running inside that slab.
/// With `FINITE` (a finite `inv`: no zero direction component) no product is NaN (the boxes
/// and origin are finite, and an overflow gives an infinity, never `0 * inf`), so plain
/// comparisons give the same values, up to the sign of a zero, which no caller can see
/// (distances are only compared). `slab_finite_is_slab` checks it.
#[inline(always)]
fn slab4<const FINITE: bool, I: Isa>(
    isa: I,
    n: &Node4,
    o: &[f64; 3],
    inv: &[f64; 3],
    best: f64,
) -> ([f64; 4], u32) {
    let splat = |x: f64| Lanes::<4, I>::splat_in(isa, x);
    // `if a < b { a } else { b }` (`vminpd` on AVX2) or `f64::min`.
    let min = |a: Lanes<4, I>, b: Lanes<4, I>| {
        if FINITE {
            a.simd_min(b)
        } else {
            Lanes::new_in(isa, std::array::from_fn(|l| a.0[l].min(b.0[l])))
        }
    };
    let max = |a: Lanes<4, I>, b: Lanes<4, I>| {
        if FINITE {
            a.simd_max(b)
        } else {
            Lanes::new_in(isa, std::array::from_fn(|l| a.0[l].max(b.0[l])))
        }
    };
    let mut near = [splat(0.0); 3];
    let mut far = [splat(0.0); 3];
    for k in 0..3 {
        let (o_k, inv_k) = (splat(o[k]), splat(inv[k]));
        let t1 = (Lanes::new_in(isa, n.lo[k].map(f64::from)) - o_k) * inv_k;
        let t2 = (Lanes::new_in(isa, n.hi[k].map(f64::from)) - o_k) * inv_k;
        near[k] = min(t1, t2);
        far[k] = max(t1, t2);
    }
    let t_in = max(max(max(near[0], near[1]), near[2]), splat(0.0));
    let t_out = min(min(far[0], far[1]), far[2]);
    let hits = t_in.simd_le(t_out) & t_in.simd_le(splat(best));
    (t_in.to_array(), hits.to_bitmask() & n.used)
}

/// The distance `t` with `0 <= t <= best` at which the ray `o + t d` meets `tri`, either
/// side: Moller and Trumbore, "Fast, Minimum Storage Ray/Triangle Intersection", JGT 2(1),
/// 1997, with the barycentric tolerance [`BARY_EPS`].
#[inline(always)]
fn tri_hit(tri: &Tri, o: &Vec3, d: &Vec3, best: f64) -> Option<f64> {
    let p = d.cross(&tri.e2);
    let det = tri.e1.dot(&p);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let inv_det = 1.0 / det;
    let s = o - tri.a;
    let u = s.dot(&p) * inv_det;
    if !(-BARY_EPS..=1.0 + BARY_EPS).contains(&u) {
        return None;
    }
    let q = s.cross(&tri.e1);
    let v = d.dot(&q) * inv_det;
    if v < -BARY_EPS || u + v > 1.0 + BARY_EPS {
        return None;
    }
    let t = tri.e2.dot(&q) * inv_det;
    (t >= 0.0 && t <= best).then_some(t)
}

/// Marks a [`Node4`] child that is a leaf (the index of its fragment's triangle) rather than
/// a node index.
const LEAF: u32 = 1 << 31;
/// Entries of a traversal's stack before it spills to the heap. A node pushes at most three,
/// so this covers trees 21 [`Node4`] levels deep (parry's binned builder gives about 12 for
/// the 644,240 fragments of the benchmark's 65,024-triangle cone).
const STACK: usize = 64;

/// The bits of a non-negative `f64` that a stack entry keeps: the sign, the exponent and
/// the top 20 bits of the mantissa. Clearing the rest rounds toward zero, so an entry's
/// distance is never above the child's entry distance (it may be visited when the exact
/// one would not, never skipped when it would be visited), and for non-negative values the
/// kept bits order as the values do (a `-0.0`, which `f64::max` may give on the path for
/// directions with a zero component, only sorts last).
const KEY_T: u64 = 0xFFFF_FFFF_0000_0000;

/// A stack entry: `t`'s kept bits ([`KEY_T`]) above the child's node index, so that one
/// integer comparison orders entries by distance.
#[inline(always)]
fn stack_key(t: f64, node: u32) -> u64 {
    (t.to_bits() & KEY_T) | u64::from(node)
}

/// The (rounded-down) distance of a stack entry.
#[inline(always)]
fn key_t(key: u64) -> f64 {
    f64::from_bits(key & KEY_T)
}

/// A node of [`WideBvh`]: up to four children, their boxes as structure of arrays
/// (`lo[axis][lane]`) so that the four slab tests run side by side. The boxes are stored in
/// `f32`, rounded outward ([`f32_below`], [`f32_above`]), so each contains parry's `f64`
/// box: a node is two cache lines (128 bytes, aligned), where `f64` boxes took 216 bytes
/// across four lines. The slab test widens them to `f64` exactly; a box that is larger by
/// an `f32` rounding only lets a ray visit more, never fewer, leaves, and the triangle test
/// decides the hit (docs/performance.md, "Changes measured").
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
struct Node4 {
    lo: [[f32; 4]; 3],
    hi: [[f32; 4]; 3],
    /// Per lane: the index of a child node, or [`LEAF`] `|` the index of the triangle
    /// whose fragment the leaf is.
    child: [u32; 4],
    /// Bit `l` set where lane `l` holds a child.
    used: u32,
    /// Bit `l` set where lane `l` holds a leaf.
    leaves: u32,
}

// Two cache lines a node, as `MeshHeapBytes::fragment_bvh` documents.
const _: () = assert!(size_of::<Node4>() == 128);

/// The largest `f32` not above `x` (`x` finite or infinite): `x as f32` rounds to nearest.
fn f32_below(x: f64) -> f32 {
    let y = x as f32;
    if f64::from(y) > x { y.next_down() } else { y }
}

/// The smallest `f32` not below `x`.
fn f32_above(x: f64) -> f32 {
    let y = x as f32;
    if f64::from(y) < x { y.next_up() } else { y }
}

impl Node4 {
    const EMPTY: Node4 = Node4 {
        lo: [[0.0; 4]; 3],
        hi: [[0.0; 4]; 3],
        child: [0; 4],
        used: 0,
        leaves: 0,
    };

    fn put(&mut self, b: &BinNode, child: u32) {
        let l = self.used.count_ones() as usize;
        for k in 0..3 {
            self.lo[k][l] = f32_below(b.lo[k]);
            self.hi[k][l] = f32_above(b.hi[k]);
        }
        self.child[l] = child;
        self.used |= 1 << l;
        if child & LEAF != 0 {
            self.leaves |= 1 << l;
        }
    }
}

/// A node of parry's binary tree as read through its public traversal: its box, and either
/// the leaf (fragment) index or where its two children are in the list of sibling pairs.
#[derive(Clone, Copy, Debug)]
struct BinNode {
    lo: [f64; 3],
    hi: [f64; 3],
    leaf: Option<u32>,
    /// Index of the children's pair (internal nodes).
    pair: usize,
}

impl BinNode {
    fn contains(&self, other: &BinNode) -> bool {
        (0..3).all(|k| self.lo[k] <= other.lo[k] && other.hi[k] <= self.hi[k])
    }
}

/// parry's fragment BVH as a 4-wide tree: every node of it holds a binary node's children
/// and, for those that are internal, their children instead (the "collapse" of a binary
/// BVH into a wider one: Wald, Benthin and Boulos, "Getting Rid of Packets", IEEE Symposium
/// on Interactive Ray Tracing 2008). The tree, its boxes and its leaves are parry's
/// (`Bvh::from_leaves`, binned SAH); only the node layout is ours. Half the levels, four
/// slab tests at a time on plain arrays the compiler vectorises, and a fixed stack, where
/// parry's `find_best` tests two boxes through closures per level and keeps a `SmallVec`
/// (docs/performance.md measures both).
#[derive(Clone, Debug)]
struct WideBvh {
    nodes: Vec<Node4>,
}

impl WideBvh {
    /// Reads parry's tree through `Bvh::traverse_indexed`, which reports every node with
    /// its index (sibling pair, side) in a fixed depth-first order: a pair's left and right
    /// node, then the pair of the left node's children if it has any, the right node's
    /// after the left subtree. Replaying that order recovers which pair holds each node's
    /// children. The result is checked (each of the `n_leaves` leaves exactly once, every
    /// child box inside its parent's), so a parry whose order differed gives an error, never
    /// a wrong tree. Leaf `i` of parry's tree is a fragment of triangle
    /// `fragment_triangle[i]`, which the wide tree's leaf holds.
    fn from_parry(bvh: Bvh, fragment_triangle: &[u32]) -> Result<Self, String> {
        let unreadable = |why: &str| format!("parry's BVH could not be read: {why}");
        let n_leaves = fragment_triangle.len();
        if n_leaves == 0
            || n_leaves >= LEAF as usize
            || fragment_triangle.iter().any(|&k| k >= LEAF)
        {
            return Err(unreadable(&format!("{n_leaves} leaves")));
        }
        let leaf = |id: u32| LEAF | fragment_triangle[id as usize];
        let mut seen = vec![false; n_leaves];
        let mut see = |b: &BinNode| -> Result<(), String> {
            match b.leaf {
                Some(id) if (id as usize) < n_leaves && !seen[id as usize] => {
                    seen[id as usize] = true;
                    Ok(())
                }
                Some(id) => Err(unreadable(&format!("leaf {id} twice or out of range"))),
                None => Ok(()),
            }
        };
        let mut pairs: Vec<[BinNode; 2]> = Vec::with_capacity(n_leaves);
        // A pair's left node until its right one comes; which node's children the next pair
        // is; the right nodes whose children are still to come; the first problem.
        let mut left: Option<(BvhNodeIndex, BinNode)> = None;
        let mut next: Option<(usize, usize)> = None;
        let mut pending: Vec<(usize, usize)> = Vec::new();
        let mut problem: Option<String> = None;
        let mut pair_up = |l: (BvhNodeIndex, BinNode), r: (BvhNodeIndex, BinNode)| {
            let ((w0, right0), (w1, right1)) = (l.0.decompose(), r.0.decompose());
            if w0 != w1 || right0 || !right1 {
                return Err(unreadable("a pair is not a left and a right node"));
            }
            let k = pairs.len();
            match next {
                Some((p, side)) => pairs[p][side].pair = k,
                None if k == 0 => {}
                None => return Err(unreadable("a pair after the last")),
            }
            let (l, r) = (l.1, r.1);
            see(&l)?;
            see(&r)?;
            pairs.push([l, r]);
            next = match (l.leaf.is_none(), r.leaf.is_none()) {
                (true, true) => {
                    pending.push((k, 1));
                    Some((k, 0))
                }
                (true, false) => Some((k, 0)),
                (false, true) => Some((k, 1)),
                (false, false) => pending.pop(),
            };
            Ok(())
        };
        bvh.traverse_indexed(None, |node, index| {
            let (mins, maxs) = (node.mins(), node.maxs());
            let b = BinNode {
                lo: [mins.x, mins.y, mins.z],
                hi: [maxs.x, maxs.y, maxs.z],
                leaf: if node.is_leaf() {
                    node.leaf_data()
                } else {
                    None
                },
                pair: usize::MAX,
            };
            match left.take() {
                None => {
                    left = Some((index, b));
                    TraversalAction::Continue
                }
                Some(l) => match pair_up(l, (index, b)) {
                    Ok(()) => TraversalAction::Continue,
                    Err(e) => {
                        problem = Some(e);
                        TraversalAction::EarlyExit
                    }
                },
            }
        });
        drop(bvh);
        if let Some(e) = problem {
            return Err(e);
        }
        if let Some((_, b)) = left {
            // parry's "partial root": a single leaf, reported alone.
            if n_leaves != 1 || !pairs.is_empty() {
                return Err(unreadable("a node without its sibling"));
            }
            see(&b)?;
            let mut root = Node4::EMPTY;
            root.put(&b, leaf(0));
            return Ok(Self { nodes: vec![root] });
        }
        if next.is_some() || seen.iter().any(|s| !s) {
            return Err(unreadable("nodes or leaves missing"));
        }
        for pair in &pairs {
            for b in pair.iter().filter(|b| b.leaf.is_none()) {
                if !pairs[b.pair].iter().all(|c| b.contains(c)) {
                    return Err(unreadable("a child's box outside its parent's"));
                }
            }
        }
        // Collapse: each wide node takes a pair, with its internal nodes opened.
        // Each wide node takes at least one pair, so `nodes` never grows past the pairs: no
        // reallocation copies the nodes made so far (it took 40 ms of a 512 x 64 cone's
        // 220 ms conversion; docs/performance.md, Changes measured).
        let mut nodes = Vec::with_capacity(pairs.len());
        nodes.push(Node4::EMPTY);
        let mut todo = vec![(0_usize, 0_usize)];
        while let Some((p, slot)) = todo.pop() {
            let mut n = Node4::EMPTY;
            for b in &pairs[p] {
                let opened = match b.leaf {
                    Some(id) => {
                        n.put(b, leaf(id));
                        continue;
                    }
                    None => &pairs[b.pair],
                };
                for g in opened {
                    match g.leaf {
                        Some(id) => n.put(g, leaf(id)),
                        None => {
                            let index = nodes.len();
                            if index >= LEAF as usize {
                                return Err(unreadable("too many nodes"));
                            }
                            nodes.push(Node4::EMPTY);
                            todo.push((g.pair, index));
                            n.put(g, index as u32);
                        }
                    }
                }
            }
            nodes[slot] = n;
        }
        nodes.shrink_to_fit();
        Ok(Self { nodes })
    }

    /// [`Self::cast`] with a finite `inv`, compiled for AVX2: the slab tests of a node's four
    /// lanes are 256-bit instructions (`token`'s `Lanes` operations: the same IEEE
    /// operations, so the same bits).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn cast_avx2(
        &self,
        token: crate::lanes::Avx2,
        tris: &[Tri],
        ray: (&Vec3, &Vec3, &Vec3),
        t_max: f64,
    ) -> Option<(f64, u32)> {
        self.cast::<true, _>(token, tris, ray, t_max)
    }

    /// The nearest hit `(t, triangle)` of the ray `(o, d, inv)`, `o + t d` with `inv` =
    /// `1 / d`, with `t < t_max`, the leaves' triangles in `tris`; of equal `t`, the smaller
    /// triangle index wins. Depth first, nearer children first; `FINITE` as in [`slab4`].
    #[inline(always)]
    fn cast<const FINITE: bool, I: Isa>(
        &self,
        isa: I,
        tris: &[Tri],
        (o, d, inv): (&Vec3, &Vec3, &Vec3),
        t_max: f64,
    ) -> Option<(f64, u32)> {
        let mut walk = Traversal::default();
        walk.start(*o, *d, inv, t_max);
        while walk.step::<FINITE, I>(isa, self, tris) {}
        walk.found
    }

    /// [`Self::cast_stream`] compiled for AVX2, as [`Self::cast_avx2`].
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn cast_stream_avx2(
        &self,
        token: crate::lanes::Avx2,
        tris: &[Tri],
        rays: &[CastRay],
        hits: &mut [Option<(f64, u32)>],
    ) {
        self.cast_stream::<true, _>(token, tris, rays, hits);
    }

    /// [`Self::cast`] of every ray of `rays` into `hits`, the same hit for each, [`STREAM`]
    /// traversals interleaved: one node of each in turn, the next node of each asked for
    /// from memory as soon as it is known, so that one ray's wait (for its node, or on its
    /// own chain of tests) overlaps the work on the others. This is group prefetching of
    /// independent pointer-chasing lookups (Chen, Ailamaki, Gibbons and Mowry, "Improving
    /// Hash Join Performance through Prefetching", ICDE 2004) applied to BVH walks; the rays
    /// stay independent, each with its own stack and best hit. Rays with an infinite `inv`
    /// component are cast one at a time ([`Self::cast`] without `FINITE`) as they come.
    #[inline(always)]
    fn cast_stream<const FINITE: bool, I: Isa>(
        &self,
        isa: I,
        tris: &[Tri],
        rays: &[CastRay],
        hits: &mut [Option<(f64, u32)>],
    ) {
        assert_eq!(rays.len(), hits.len());
        let mut walks: [Traversal; STREAM] = Default::default();
        // Which ray each walk traces (`usize::MAX`: none).
        let mut ray_of = [usize::MAX; STREAM];
        let mut next = 0;
        // The next ray with a finite `inv`, those before it cast one at a time.
        let take = |next: &mut usize, hits: &mut [Option<(f64, u32)>]| -> Option<usize> {
            while let Some(r) = rays.get(*next) {
                let i = *next;
                *next += 1;
                if r.inv.iter().all(|c| c.is_finite()) {
                    return Some(i);
                }
                hits[i] =
                    self.cast::<false, _>(Portable, tris, (&r.origin, &r.dir, &r.inv), r.t_max);
            }
            None
        };
        let mut active = 0;
        for (w, walk) in walks.iter_mut().enumerate() {
            if let Some(i) = take(&mut next, hits) {
                let r = &rays[i];
                walk.start(r.origin, r.dir, &r.inv, r.t_max);
                ray_of[w] = i;
                active += 1;
            }
        }
        while active > 0 {
            for (w, walk) in walks.iter_mut().enumerate() {
                if ray_of[w] == usize::MAX || walk.step::<FINITE, I>(isa, self, tris) {
                    continue;
                }
                let found = walk.found;
                match take(&mut next, hits) {
                    Some(i) => {
                        let r = &rays[i];
                        walk.start(r.origin, r.dir, &r.inv, r.t_max);
                        hits[ray_of[w]] = found;
                        ray_of[w] = i;
                    }
                    None => {
                        hits[ray_of[w]] = found;
                        ray_of[w] = usize::MAX;
                        active -= 1;
                    }
                }
            }
        }
    }
}

/// Traversals [`WideBvh::cast_stream`] interleaves.
const STREAM: usize = 8;

/// A ray for [`ParryMesh::cast_many`]: `origin + t dir` with `t < t_max`, and `inv` = `1 /
/// dir` componentwise.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct CastRay {
    pub origin: Vec3,
    pub dir: Vec3,
    pub inv: Vec3,
    pub t_max: f64,
}

/// One ray's walk through [`WideBvh`]: its node, its stack of entries to visit (nearest on
/// top; entries beyond [`STACK`] spill to the heap) and the best hit so far.
#[derive(Clone, Debug)]
struct Traversal {
    o_vec: Vec3,
    d: Vec3,
    o: [f64; 3],
    inv: [f64; 3],
    best: f64,
    found: Option<(f64, u32)>,
    stack: [u64; STACK],
    spilled: Vec<u64>,
    depth: usize,
    node: u32,
}

impl Default for Traversal {
    fn default() -> Self {
        Self {
            o_vec: Vec3::zeros(),
            d: Vec3::zeros(),
            o: [0.0; 3],
            inv: [0.0; 3],
            best: 0.0,
            found: None,
            stack: [0; STACK],
            spilled: Vec::new(),
            depth: 0,
            node: 0,
        }
    }
}

impl Traversal {
    /// Starts the walk of the ray `(o, d, inv)` with `t < t_max` at the root (the stack's
    /// old entries are never read: `depth` is 0).
    #[inline(always)]
    fn start(&mut self, o: Vec3, d: Vec3, inv: &Vec3, t_max: f64) {
        self.o_vec = o;
        self.d = d;
        self.o = [o.x, o.y, o.z];
        self.inv = [inv.x, inv.y, inv.z];
        self.best = t_max;
        self.found = None;
        self.spilled.clear();
        self.depth = 0;
        self.node = 0;
    }

    /// Visits the current node: its leaves' triangles, then its internal children onto the
    /// stack or straight down. Returns `false` when no node is left to visit (the hit is
    /// `found`), otherwise `true` with the next node chosen and asked for from memory.
    #[inline(always)]
    fn step<const FINITE: bool, I: Isa>(&mut self, isa: I, bvh: &WideBvh, tris: &[Tri]) -> bool {
        let n = &bvh.nodes[self.node as usize];
        let (t_in, hits) = slab4::<FINITE, I>(isa, n, &self.o, &self.inv, self.best);
        // The leaves first, so that the internal children are judged against the best hit
        // this node gives.
        let mut leaves = hits & n.leaves;
        while leaves != 0 {
            let l = leaves.trailing_zeros() as usize;
            leaves &= leaves - 1;
            let key = n.child[l] & !LEAF;
            if let Some(t) = tri_hit(&tris[key as usize], &self.o_vec, &self.d, self.best)
                && (t < self.best || self.found.is_some_and(|(_, k)| t == self.best && key < k))
            {
                self.best = t;
                self.found = Some((t, key));
            }
        }
        let mut inner = hits & !n.leaves;
        // One internal child: straight down to it without the stack, if the pop below would
        // take it (its rounded-down distance not beyond the best hit). The pop would take it
        // next unless entries spilled past the stack come first; the order does not change
        // the hit (of equal `t`, the smaller triangle index wins).
        if inner.count_ones() == 1 {
            let l = inner.trailing_zeros() as usize;
            if key_t(stack_key(t_in[l], 0)) <= self.best {
                self.node = n.child[l];
                isa.prefetch(&bvh.nodes[self.node as usize]);
                return true;
            }
            inner = 0;
        }
        // Otherwise onto the stack, sorted among themselves so that the nearest is on top
        // (entries beyond a best hit found meanwhile are dropped when popped).
        let base = self.depth;
        while inner != 0 {
            let l = inner.trailing_zeros() as usize;
            inner &= inner - 1;
            let c = n.child[l];
            if self.depth < STACK {
                // Its node is read when the entry is popped: ask for it now (a hint, no
                // value changes; `c` indexes `nodes`, as the tree's checks ensure).
                isa.prefetch(&bvh.nodes[c as usize]);
                // Insertion among this node's entries, farthest deepest.
                let key = stack_key(t_in[l], c);
                let mut j = self.depth;
                while j > base && self.stack[j - 1] < key {
                    self.stack[j] = self.stack[j - 1];
                    j -= 1;
                }
                self.stack[j] = key;
                self.depth += 1;
            } else {
                self.spilled.push(stack_key(t_in[l], c));
            }
        }
        // The next node: the nearest entry not beyond the best hit so far.
        loop {
            let key = match self.spilled.pop() {
                Some(key) => key,
                None if self.depth > 0 => {
                    self.depth -= 1;
                    self.stack[self.depth]
                }
                None => return false,
            };
            if key_t(key) <= self.best {
                self.node = key as u32;
                return true;
            }
        }
    }
}

/// The mesh's bounding radius about the origin (at least `1e-300`), the scale of
/// [`MIN_FRAGMENT`] and [`BOX_PAD`].
fn mesh_scale(vertices: &[Vec3]) -> f64 {
    vertices
        .iter()
        .map(|v| v.norm())
        .fold(0.0, f64::max)
        .max(1e-300)
}

/// Peak bytes building the fragment BVH takes a leaf, all told: the leaves' boxes and
/// triangle numbers, parry's binned builder (its node vector and refit buffers, grown by
/// doubling: most of the peak, docs/performance.md, "Mesh size and memory") and the wide
/// nodes made from its tree. Measured on the heap (a counting allocator's peak, the soup's
/// buffers included, `crates/optics/tests/mesh_build_limit.rs` for one size), 2026-12-25,
/// for the 106.6-degree cone of 40 mm at ten tessellations from 64 x 8 (7,708 leaves) to
/// 2048 x 128 (10,357,280): 418 to 457 bytes a leaf (443 at 512 x 64, 436 at 2048 x 128).
/// The heap, not the resident set, is what an address-space limit (`ulimit -v`) counts: a
/// doubled vector's capacity is reserved whether or not it is touched, and the resident set
/// was 390 to 408 bytes a leaf (`/usr/bin/time -f %M` of `katoptra bench --case trace_mesh
/// --threads 1 --reps 1 --bundle-rays 1000 --mesh-segments AZxH`, 512 x 64 to 4096 x 256).
/// Rounded up to 480, 5 % above the largest.
pub(crate) const BUILD_BYTES_PER_LEAF: u64 = 480;

/// The number of leaves (triangle fragments) [`ParryMesh::new`] would build for the
/// triangles `indices` of `vertices`: the same fragmenting, counted, not kept, so that a mesh
/// too large to build is known before its boxes are allocated.
pub(crate) fn fragment_count(vertices: &[Vec3], indices: &[[u32; 3]]) -> usize {
    let min_size = MIN_FRAGMENT * mesh_scale(vertices);
    let mut boxes = Vec::new();
    indices
        .iter()
        .map(|t| {
            boxes.clear();
            fragments(t.map(|i| vertices[i as usize]), min_size, &mut boxes);
            boxes.len()
        })
        .sum()
}

/// The fragment boxes of every triangle of the mesh (padded by [`BOX_PAD`]), the triangle
/// each fragment belongs to, and the triangles prepared for the ray test.
fn fragment_leaves(vertices: &[Vec3], indices: &[[u32; 3]]) -> (Vec<Aabb>, Vec<u32>, Vec<Tri>) {
    let scale = mesh_scale(vertices);
    let min_size = MIN_FRAGMENT * scale;
    let pad = Vec3::repeat(BOX_PAD * scale);
    let mut boxes = Vec::new();
    let mut leaves = Vec::new();
    let mut fragment_triangle = Vec::new();
    let mut tris = Vec::with_capacity(indices.len());
    for (k, t) in indices.iter().enumerate() {
        let [a, b, c] = t.map(|i| vertices[i as usize]);
        tris.push(Tri {
            a,
            e1: b - a,
            e2: c - a,
        });
        boxes.clear();
        fragments([a, b, c], min_size, &mut boxes);
        for (lo, hi) in &boxes {
            leaves.push(Aabb::new(to_parry(&(lo - pad)), to_parry(&(hi + pad))));
            fragment_triangle.push(k as u32);
        }
    }
    (leaves, fragment_triangle, tris)
}

impl ParryMesh {
    /// The fragment BVH of the triangles `indices` of `vertices` (every index below
    /// `vertices.len()`, as `MeshMirror::new` checks).
    pub(crate) fn new(vertices: &[Vec3], indices: &[[u32; 3]]) -> Result<Self, String> {
        // parry's `TriMesh::new` (without flags) refuses only an empty index buffer.
        if indices.is_empty() {
            return Err("no triangles".to_string());
        }
        let (leaves, fragment_triangle, tris) = fragment_leaves(vertices, indices);
        let bvh = Bvh::from_leaves(BvhBuildStrategy::Binned, &leaves);
        drop(leaves);
        let wide = WideBvh::from_parry(bvh, &fragment_triangle)?;
        Ok(Self {
            stock: OnceLock::new(),
            wide,
            fragments: fragment_triangle.len(),
            tris,
        })
    }

    /// Number of BVH leaves (triangle fragments).
    pub(crate) fn fragment_count(&self) -> usize {
        self.fragments
    }

    /// Heap bytes held, by part: parry's `TriMesh` if built (its vertices, indices and own
    /// BVH; built without flags, so no pseudo-normals, topology or components), the wide
    /// fragment BVH's nodes, and the triangles' ray-test records.
    pub(crate) fn heap_bytes(&self) -> (usize, usize, usize) {
        let nodes = self.wide.nodes.capacity() * size_of::<Node4>();
        let tris = self.tris.capacity() * size_of::<Tri>();
        let Some(Some(m)) = self.stock.get() else {
            return (0, nodes, tris);
        };
        // parry 0.31.1's `Bvh::heap_memory_size` counts its leaf map (a `VecMap`, that is a
        // `Vec<Option<BvhNodeIndex>>`) at `size_of::<BvhNodeIndex>()` a slot, 8 bytes short
        // of the `Option`'s 16; a bulk build's slots are its leaves.
        // `tests/mesh_memory.rs` checks the sum against a counting allocator.
        let leaf_map_undercount =
            (size_of::<Option<usize>>() - size_of::<usize>()) * m.bvh().leaf_count() as usize;
        let trimesh = m.bvh().heap_memory_size()
            + leaf_map_undercount
            + size_of_val(m.vertices())
            + size_of_val(m.indices());
        (trimesh, nodes, tris)
    }

    /// Nearest hit `(t, triangle index)` with `0 <= t < t_max`, either side of the
    /// triangles, through the fragment BVH. Of hits at exactly the same `t` (a ray through
    /// an edge or a vertex that two triangles compute the same distance to), the triangle
    /// with the smaller index, whatever the order the tree visits them in.
    #[inline]
    pub(crate) fn cast(&self, origin: &Vec3, dir: &Vec3, t_max: f64) -> Option<(f64, u32)> {
        self.cast_on(origin, dir, t_max, true)
    }

    /// [`Self::cast`], with the AVX2 copy of the traversal if `avx2` and the CPU has it
    /// (the same bits either way: `wide_bvh_finds_what_parrys_traversal_finds`).
    #[inline(always)]
    fn cast_on(&self, origin: &Vec3, dir: &Vec3, t_max: f64, avx2: bool) -> Option<(f64, u32)> {
        let d = dir;
        let inv = Vec3::new(1.0 / d.x, 1.0 / d.y, 1.0 / d.z);
        let (tris, ray) = (&self.tris[..], (origin, dir, &inv));
        if !inv.iter().all(|c| c.is_finite()) {
            return self.wide.cast::<false, _>(Portable, tris, ray, t_max);
        }
        #[cfg(target_arch = "x86_64")]
        if avx2 && let Some(token) = crate::lanes::Avx2::detect() {
            // The workspace's fourth place with `unsafe` (after `ConeChain::run_in`, the `avx`
            // module of `lanes.rs` and `Cmj::sample_lanes`; `Self::cast_many` is its
            // other call): calling a function compiled for CPU features the baseline
            // target lacks.
            #[allow(unsafe_code)]
            // SAFETY: the CPU has AVX2 and FMA: `Avx2::detect` found them just above.
            return unsafe { self.wide.cast_avx2(token, tris, ray, t_max) };
        }
        let _ = avx2;
        self.wide.cast::<true, _>(Portable, tris, ray, t_max)
    }

    /// [`Self::cast`] of every ray of `rays` into `hits` (the same hit for each ray), the
    /// traversals interleaved ([`WideBvh::cast_stream`]). `inv` is set here.
    pub(crate) fn cast_many(&self, rays: &mut [CastRay], hits: &mut [Option<(f64, u32)>]) {
        for r in rays.iter_mut() {
            r.inv = Vec3::new(1.0 / r.dir.x, 1.0 / r.dir.y, 1.0 / r.dir.z);
        }
        let tris = &self.tris[..];
        #[cfg(target_arch = "x86_64")]
        if let Some(token) = crate::lanes::Avx2::detect() {
            // The fourth place's other call (see `Self::cast_on`).
            #[allow(unsafe_code)]
            // SAFETY: the CPU has AVX2 and FMA: `Avx2::detect` found them just above.
            return unsafe { self.wide.cast_stream_avx2(token, tris, rays, hits) };
        }
        self.wide.cast_stream::<true, _>(Portable, tris, rays, hits);
    }

    /// parry's `TriMesh` of the mesh, built on the first call (`vertices` and `indices`
    /// must be those [`Self::new`] was given).
    pub(crate) fn stock(&self, (vertices, indices): (&[Vec3], &[[u32; 3]])) -> Option<&TriMesh> {
        self.stock
            .get_or_init(|| {
                TriMesh::new(vertices.iter().map(to_parry).collect(), indices.to_vec()).ok()
            })
            .as_ref()
    }

    /// As [`Self::cast`], through the `TriMesh`'s own BVH and triangle test (parry's
    /// `cast_local_ray_and_get_normal`): the reference the fragment BVH is measured against.
    /// `soup` is [`Self::stock`]'s.
    pub(crate) fn cast_stock(
        &self,
        soup: (&[Vec3], &[[u32; 3]]),
        origin: &Vec3,
        dir: &Vec3,
        t_max: f64,
    ) -> Option<(f64, u32)> {
        let ray = PRay::new(to_parry(origin), to_parry(dir));
        let hit = self
            .stock(soup)?
            .cast_local_ray_and_get_normal(&ray, t_max, false)?;
        Some((hit.time_of_impact, hit.subshape))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mirror::{Cone, MirrorShape};
    use rand::{RngExt, SeedableRng};

    /// A uniform point of the box `lo`..`hi`.
    fn uniform_in(rng: &mut rand_pcg::Pcg64, lo: [f64; 3], hi: [f64; 3]) -> Vec3 {
        Vec3::from_fn(|k, _| lo[k] + (hi[k] - lo[k]) * rng.random::<f64>())
    }

    /// A node holding the boxes `(lo, hi)`, one a lane, through [`Node4::put`].
    fn node_of(boxes: &[(Vec3, Vec3)]) -> Node4 {
        let mut node = Node4::EMPTY;
        for (lo, hi) in boxes {
            let b = BinNode {
                lo: (*lo).into(),
                hi: (*hi).into(),
                leaf: None,
                pair: 0,
            };
            node.put(&b, 0);
        }
        node
    }

    /// The NaN-aware slab test (as [`slab4`] without `FINITE`) on one of parry's `f64`
    /// boxes, not rounded to `f32`: the entry distance, or `f64::MAX` for a miss.
    fn slab_f64(lo: [f64; 3], hi: [f64; 3], o: &[f64; 3], inv: &[f64; 3], best: f64) -> f64 {
        let (mut t_in, mut t_out) = (0.0_f64, f64::INFINITY);
        for k in 0..3 {
            let (t1, t2) = ((lo[k] - o[k]) * inv[k], (hi[k] - o[k]) * inv[k]);
            t_in = t_in.max(t1.min(t2));
            t_out = t_out.min(t1.max(t2));
        }
        if t_in <= t_out && t_in <= best {
            t_in
        } else {
            f64::MAX
        }
    }

    /// The `f32` box bounds round outward and no further: `f32_below(x) <= x` with no `f32`
    /// between them, and the same above, for magnitudes from subnormal to beyond `f32`'s
    /// range (where the bound is an infinity, or `f32::MAX`).
    #[test]
    fn f32_bounds_round_outward_by_one_step_at_most() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(12);
        let mut rounded = 0;
        for i in 0..200_000 {
            let x = (rng.random::<f64>() - 0.5) * 10f64.powi(rng.random_range(-50..50));
            let x = if i % 7 == 0 { f64::from(x as f32) } else { x };
            let (lo, hi) = (f32_below(x), f32_above(x));
            assert!(f64::from(lo) <= x && x <= f64::from(hi), "{x}: {lo} {hi}");
            if lo == hi {
                // Only an `x` that is an `f32` (an infinity included) is its own bound.
                assert_eq!(f64::from(lo), x, "{x}");
            } else {
                assert!(
                    f64::from(lo.next_up()) > x,
                    "{x}: {lo} not the largest below"
                );
                assert!(
                    f64::from(hi.next_down()) < x,
                    "{x}: {hi} not the smallest above"
                );
                rounded += 1;
            }
        }
        assert!(rounded > 150_000, "{rounded}");
        // A node's lanes contain the boxes put in them.
        for _ in 0..10_000 {
            let boxes: Vec<(Vec3, Vec3)> = (0..4)
                .map(|_| {
                    let lo = uniform_in(&mut rng, [-50.0, -50.0, 0.0], [50.0, 50.0, 40.0]);
                    (lo, lo + uniform_in(&mut rng, [0.0; 3], [1e-3; 3]))
                })
                .collect();
            let node = node_of(&boxes);
            for (l, (lo, hi)) in boxes.iter().enumerate() {
                for k in 0..3 {
                    assert!(f64::from(node.lo[k][l]) <= lo[k], "{lo:?} {hi:?}");
                    assert!(f64::from(node.hi[k][l]) >= hi[k], "{lo:?} {hi:?}");
                }
            }
        }
        assert_eq!(f32_above(1e300), f32::INFINITY);
        assert_eq!(f32_below(1e300), f32::MAX);
        assert_eq!(f32_below(-1e300), f32::NEG_INFINITY);
    }

    /// A stack entry keeps its node and a distance rounded down by less than 2^-20 of it,
    /// and entries order as their distances do (of equal kept distances, by node): for
    /// distances from 0 to beyond any mesh, an infinity included.
    #[test]
    fn stack_keys_round_distances_down_and_keep_their_order() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(13);
        let draw = |rng: &mut rand_pcg::Pcg64| match rng.random_range(0..8) {
            0 => 0.0,
            1 => f64::INFINITY,
            _ => rng.random::<f64>() * 10f64.powi(rng.random_range(-30..30)),
        };
        let mut rounded = 0;
        for _ in 0..200_000 {
            let (t, s) = (draw(&mut rng), draw(&mut rng));
            let (n, m) = (rng.random_range(0..LEAF), rng.random_range(0..LEAF));
            let (a, b) = (stack_key(t, n), stack_key(s, m));
            assert_eq!(a as u32, n);
            let kept = key_t(a);
            assert!(
                kept == t || (kept < t && t - kept <= t * 2f64.powi(-20)),
                "{t}: {kept}"
            );
            rounded += u32::from(kept < t);
            if t < s {
                assert!(a <= b, "{t} {s}");
            }
            if key_t(a) == key_t(b) {
                assert_eq!(a < b, n < m);
            }
        }
        assert!(rounded > 100_000, "{rounded}");
    }

    /// The comparison-based slab test gives the NaN-aware one's values for every ray with a
    /// finite `1 / d`: random boxes and rays, with origins on the box faces, directions with
    /// tiny components (so `inv` overflows the products to infinities), four boxes a node,
    /// and `best` at the entry distance itself.
    #[test]
    fn slab_finite_is_slab() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        let mut entered = 0;
        let pick = |rng: &mut rand_pcg::Pcg64| -> f64 {
            match rng.random_range(0..6) {
                0 => 0.0,
                1 => 1e-300 * (rng.random::<f64>() - 0.5),
                2 => 1e-12 * (rng.random::<f64>() - 0.5),
                3 => 1e300 * (rng.random::<f64>() - 0.5),
                _ => 20.0 * rng.random::<f64>() - 10.0,
            }
        };
        for i in 0..200_000 {
            let boxes: Vec<(Vec3, Vec3)> = (0..4)
                .map(|_| {
                    let lo = Vec3::new(pick(&mut rng), pick(&mut rng), pick(&mut rng));
                    (lo, lo + uniform_in(&mut rng, [0.0; 3], [5.0; 3]))
                })
                .collect();
            let node = node_of(&boxes);
            let (lo, hi) = boxes[rng.random_range(0..4)];
            let mut o = Vec3::new(pick(&mut rng), pick(&mut rng), pick(&mut rng));
            // Origins on a face or an edge of the box.
            for k in 0..3 {
                match rng.random_range(0..4) {
                    0 => o[k] = lo[k],
                    1 => o[k] = hi[k],
                    _ => {}
                }
            }
            let d = Vec3::new(pick(&mut rng), pick(&mut rng), pick(&mut rng));
            let inv = Vec3::new(1.0 / d.x, 1.0 / d.y, 1.0 / d.z);
            if !inv.iter().all(|c| c.is_finite()) {
                continue;
            }
            let (o, inv) = ([o.x, o.y, o.z], [inv.x, inv.y, inv.z]);
            let all = slab4::<false, _>(Portable, &node, &o, &inv, f64::MAX);
            for best in [f64::MAX, 1.0, all.0[0], all.0[3], 0.0] {
                let a = slab4::<false, _>(Portable, &node, &o, &inv, best);
                let b = slab4::<true, _>(Portable, &node, &o, &inv, best);
                #[cfg(target_arch = "x86_64")]
                if let Some(avx2) = crate::lanes::Avx2::detect() {
                    let c = slab4::<true, _>(avx2, &node, &o, &inv, best);
                    assert_eq!(b.1, c.1, "ray {i}");
                    assert!(
                        (0..4).all(|l| b.0[l].to_bits() == c.0[l].to_bits()),
                        "ray {i}"
                    );
                }
                let same = |x: f64, y: f64| x.to_bits() == y.to_bits() || (x == 0.0 && y == 0.0);
                assert!(
                    a.1 == b.1 && (0..4).all(|l| same(a.0[l], b.0[l])),
                    "ray {i}: o {o:?}, d {d:?}, boxes {boxes:?}, best {best}: {a:?} vs {b:?}"
                );
            }
            entered += all.1.count_ones();
        }
        // Both outcomes occur often.
        assert!(entered > 20_000, "{entered}");
    }

    /// The nearest-hit query through parry's own traversal (`Bvh::find_best`) of the same
    /// fragment tree, its `f64` boxes, with the NaN-aware slab test: what `ParryMesh::cast`
    /// was before the tree was read into `WideBvh`.
    fn find_best_reference(
        bvh: &Bvh,
        fragment_triangle: &[u32],
        tris: &[Tri],
        o: &Vec3,
        d: &Vec3,
        t_max: f64,
    ) -> Option<(f64, u32)> {
        let (ov, inv) = ([o.x, o.y, o.z], [1.0 / d.x, 1.0 / d.y, 1.0 / d.z]);
        let box_cost = |node: &parry3d_f64::partitioning::BvhNode, best: f64| {
            let (lo, hi) = (node.mins(), node.maxs());
            slab_f64(lo.into(), hi.into(), &ov, &inv, best)
        };
        let leaf_cost = |leaf: u32, best: f64| {
            tri_hit(&tris[fragment_triangle[leaf as usize] as usize], o, d, best)
        };
        let (leaf, t) = bvh.find_best(t_max, box_cost, leaf_cost)?;
        Some((t, fragment_triangle[leaf as usize]))
    }

    /// `WideBvh` is parry's tree: every ray gets parry's traversal's distance bit for bit,
    /// and its triangle, or, where two triangles give exactly that distance, the one with the
    /// smaller index. Rays at the apex of the benchmark's 512-segment cone (where the
    /// fragments crowd), through it and along the axis, axis-aligned rays (the NaN-aware
    /// slab test), random rays, and `t_max` at the hit itself (no hit: `t < t_max`).
    #[test]
    fn wide_bvh_finds_what_parrys_traversal_finds() {
        let soup =
            MirrorShape::Cone(Cone::new(106.6_f64.to_radians(), 40.0, 0.0)).tessellate(512, 64);
        let mesh = ParryMesh::new(&soup.vertices, &soup.indices).unwrap();
        let (leaves, frag, tris) = fragment_leaves(&soup.vertices, &soup.indices);
        // The counting pass counts what is made.
        assert_eq!(fragment_count(&soup.vertices, &soup.indices), leaves.len());
        let bvh = Bvh::from_leaves(BvhBuildStrategy::Binned, &leaves);
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        let (mut hits, mut ties, mut aligned) = (0, 0, 0);
        // Every cast below with its hit, for the interleaved casts.
        let mut streamed = Vec::new();
        for i in 0..60_000 {
            let (origin, dir) = match i % 4 {
                // From the world toward the apex region (the benchmark's rays).
                0 | 1 => {
                    let target = uniform_in(&mut rng, [-0.3, -0.3, 0.0], [0.3, 0.3, 0.3]);
                    let origin =
                        uniform_in(&mut rng, [-100.0, -100.0, -60.0], [100.0, 100.0, 40.0]);
                    (origin, (target - origin).normalize())
                }
                // Axis-aligned rays, and rays through the apex itself.
                2 => {
                    let k = rng.random_range(0..3);
                    let mut dir = Vec3::zeros();
                    dir[k] = if rng.random::<bool>() { 1.0 } else { -1.0 };
                    let mut origin = uniform_in(&mut rng, [-1.0, -1.0, 0.0], [1.0, 1.0, 2.0]);
                    origin[k] = -100.0 * dir[k];
                    if rng.random_range(0..4) == 0 {
                        origin = -100.0 * dir;
                    }
                    aligned += 1;
                    (origin, dir)
                }
                _ => {
                    let origin =
                        uniform_in(&mut rng, [-100.0, -100.0, -60.0], [100.0, 100.0, 40.0]);
                    let target = uniform_in(&mut rng, [-40.0, -40.0, 0.0], [40.0, 40.0, 40.0]);
                    (origin, (target - origin).normalize())
                }
            };
            let a = mesh.cast(&origin, &dir, f64::INFINITY);
            streamed.push((origin, dir, f64::INFINITY, a));
            let portable = mesh.cast_on(&origin, &dir, f64::INFINITY, false);
            assert_eq!(
                a.map(|(t, k)| (t.to_bits(), k)),
                portable.map(|(t, k)| (t.to_bits(), k)),
                "ray {i}: the two copies differ"
            );
            let b = find_best_reference(&bvh, &frag, &tris, &origin, &dir, f64::INFINITY);
            match (a, b) {
                (Some((ta, ka)), Some((tb, kb))) => {
                    hits += 1;
                    assert_eq!(ta.to_bits(), tb.to_bits(), "ray {i}: {ta} vs {tb}");
                    if ka != kb {
                        // A tie: both triangles are hit at exactly this distance.
                        ties += 1;
                        let tk = |k: u32| tri_hit(&tris[k as usize], &origin, &dir, f64::MAX);
                        assert_eq!(tk(ka), Some(ta), "ray {i}");
                        assert_eq!(tk(kb), Some(ta), "ray {i}");
                        assert!(ka < kb, "ray {i}: {ka} vs {kb}");
                    }
                    // The bound excludes a hit at exactly t_max, as parry's does.
                    let bound = mesh.cast(&origin, &dir, ta);
                    streamed.push((origin, dir, ta, bound));
                    let bound_ref = find_best_reference(&bvh, &frag, &tris, &origin, &dir, ta);
                    assert_eq!(
                        bound.map(|h| h.0.to_bits()),
                        bound_ref.map(|h| h.0.to_bits())
                    );
                }
                (None, None) => {}
                _ => panic!("ray {i}: {a:?} vs {b:?}"),
            }
        }
        assert!(
            hits > 30_000 && aligned > 10_000,
            "{hits} hits, {aligned} aligned"
        );
        // The interleaved casts find each ray's own hit, bit for bit: in one call, and in
        // calls of a few rays (fewer than the walks interleaved); the dispatched (AVX2)
        // and the portable copy. Axis-aligned rays (an infinite `inv`) are cast one at a
        // time inside the call.
        let mut rays: Vec<CastRay> = streamed
            .iter()
            .map(|&(origin, dir, t_max, _)| CastRay {
                origin,
                dir,
                inv: Vec3::zeros(),
                t_max,
            })
            .collect();
        let expected: Vec<_> = streamed
            .iter()
            .map(|s| s.3.map(|(t, k)| (t.to_bits(), k)))
            .collect();
        let bits = |h: &[Option<(f64, u32)>]| -> Vec<_> {
            h.iter().map(|h| h.map(|(t, k)| (t.to_bits(), k))).collect()
        };
        let mut found = vec![None; rays.len()];
        mesh.cast_many(&mut rays, &mut found);
        assert_eq!(bits(&found), expected);
        for (r, e) in rays.chunks_mut(3).zip(expected.chunks(3)) {
            let mut f = vec![None; r.len()];
            mesh.cast_many(r, &mut f);
            assert_eq!(bits(&f), e);
        }
        let mut portable = vec![None; rays.len()];
        mesh.wide
            .cast_stream::<true, _>(Portable, &mesh.tris, &rays, &mut portable);
        assert_eq!(bits(&portable), expected);
        assert!(rays.len() > 90_000, "{}", rays.len());
        eprintln!(
            "{hits} hits, {ties} ties; {} wide nodes of {} bytes",
            mesh.wide.nodes.len(),
            size_of::<Node4>()
        );
    }

    /// Whether the ray from `origin` toward `target` hits `mesh`, after checking that the
    /// fragment BVH and parry's own `TriMesh` query agree on it, the distance within `rel`.
    fn casts_like_stock(
        mesh: &ParryMesh,
        soup: (&[Vec3], &[[u32; 3]]),
        origin: Vec3,
        target: Vec3,
        rel: f64,
        what: &str,
    ) -> bool {
        let dir = (target - origin).normalize();
        let a = mesh.cast(&origin, &dir, f64::INFINITY);
        let b = mesh.cast_stock(soup, &origin, &dir, f64::INFINITY);
        match (a, b) {
            (Some((ta, _)), Some((tb, _))) => {
                assert!((ta - tb).abs() <= rel * (1.0 + tb), "{what}: {ta} vs {tb}");
                true
            }
            (None, None) => false,
            _ => panic!("{what}: {a:?} vs {b:?}"),
        }
    }

    /// The smallest trees: one fragment (parry's "partial root", a root with one leaf), two,
    /// and a few, each cast like parry's own `TriMesh` query.
    #[test]
    fn tiny_meshes_cast_like_parry() {
        let v = |x: f64, y: f64, z: f64| Vec3::new(x, y, z);
        let square = vec![
            v(0.0, 0.0, 0.0),
            v(1.0, 0.0, 0.0),
            v(1.0, 1.0, 0.0),
            v(0.0, 1.0, 0.0),
        ];
        let cases: [(Vec<Vec3>, Vec<[u32; 3]>); 3] = [
            (square.clone(), vec![[0, 1, 2]]),
            (square.clone(), vec![[0, 1, 2], [0, 2, 3]]),
            (
                vec![
                    v(0.0, 0.0, 0.0),
                    v(1.0, 0.0, 0.0),
                    v(0.0, 1.0, 0.0),
                    v(0.0, 0.0, 1.0),
                ],
                vec![[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]],
            ),
        ];
        let mut rng = rand_pcg::Pcg64::seed_from_u64(8);
        for (case, (vertices, indices)) in cases.iter().enumerate() {
            let mesh = ParryMesh::new(vertices, indices).unwrap();
            let mut hits = 0;
            for i in 0..2_000 {
                let origin = uniform_in(&mut rng, [-1.0, -1.0, 2.0], [2.0, 2.0, 3.0]);
                let target = uniform_in(&mut rng, [-0.2, -0.2, 0.0], [1.2, 1.2, 0.5]);
                let what = format!("case {case}, ray {i}");
                let soup = (&vertices[..], &indices[..]);
                hits += u32::from(casts_like_stock(&mesh, soup, origin, target, 1e-12, &what));
            }
            assert!(hits > 200, "case {case}: {hits} hits");
        }
        assert_eq!(
            ParryMesh::new(&square, &[[0, 1, 2]])
                .unwrap()
                .wide
                .nodes
                .len(),
            1
        );
    }

    /// A sliver as long as the mesh is wide splits into at most [`MAX_TRIANGLE_FRAGMENTS`]
    /// fragments (without the cap, about `1 / MIN_FRAGMENT` = 100,000: the fuzz target
    /// `mesh`'s 2.4 GB input), and the boxes still cover the whole triangle; the benchmark's
    /// 512 x 64 cone (the apex's slivers included) and the 2048 x 128 one stay below the cap,
    /// so it changes no tree of theirs.
    #[test]
    fn fragments_per_triangle_are_capped_and_cover_the_triangle() {
        let tri = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1e6, 1.0, 0.5),
            Vec3::new(1e6, 1.0 + 1e-3, 0.5),
        ];
        let min_size = MIN_FRAGMENT * 1e6;
        let mut boxes = Vec::new();
        fragments(tri, min_size, &mut boxes);
        assert!(boxes.len() <= MAX_TRIANGLE_FRAGMENTS, "{}", boxes.len());
        assert!(boxes.len() > MAX_TRIANGLE_FRAGMENTS / 2, "{}", boxes.len());
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        for _ in 0..20_000 {
            let (mut u, mut v) = (rng.random::<f64>(), rng.random::<f64>());
            if u + v > 1.0 {
                (u, v) = (1.0 - u, 1.0 - v);
            }
            let p = tri[0] + (tri[1] - tri[0]) * u + (tri[2] - tri[0]) * v;
            let pad = BOX_PAD * 1e6;
            assert!(
                boxes
                    .iter()
                    .any(|(lo, hi)| (0..3).all(|k| lo[k] - pad <= p[k] && p[k] <= hi[k] + pad)),
                "{p:?} is in no fragment box"
            );
        }
        for (az, h) in [(512, 64), (2048, 128)] {
            let soup =
                MirrorShape::Cone(Cone::new(106.6_f64.to_radians(), 40.0, 0.0)).tessellate(az, h);
            let scale = soup.vertices.iter().map(|v| v.norm()).fold(0.0, f64::max);
            let most = soup
                .indices
                .iter()
                .map(|t| {
                    let mut out = Vec::new();
                    fragments(
                        t.map(|i| soup.vertices[i as usize]),
                        MIN_FRAGMENT * scale,
                        &mut out,
                    );
                    out.len()
                })
                .max()
                .unwrap();
            assert!(
                most < MAX_TRIANGLE_FRAGMENTS,
                "{az} x {h}: {most} fragments"
            );
        }
    }

    #[test]
    fn fragment_bvh_finds_what_parry_finds() {
        let soup =
            MirrorShape::Cone(Cone::new(106.6_f64.to_radians(), 40.0, 0.0)).tessellate(128, 16);
        let mesh = ParryMesh::new(&soup.vertices, &soup.indices).unwrap();
        assert!(mesh.fragment_count() > soup.indices.len());
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let mut hits = 0;
        for i in 0..20_000 {
            // Rays toward the tip region and the whole mirror, from all around.
            let target = if i % 2 == 0 {
                uniform_in(&mut rng, [-0.5, -0.5, 0.0], [0.5, 0.5, 1.0])
            } else {
                uniform_in(&mut rng, [-40.0, -40.0, 0.0], [40.0, 40.0, 40.0])
            };
            let origin = uniform_in(&mut rng, [-100.0, -100.0, -60.0], [100.0, 100.0, 40.0]);
            hits += u32::from(casts_like_stock(
                &mesh,
                (&soup.vertices, &soup.indices),
                origin,
                target,
                1e-9,
                &format!("ray {i}"),
            ));
        }
        assert!(hits > 5000, "{hits}");
    }
}
