//! Backward rendering, per sample: a pixel-area sample and a pupil sample become one
//! backward path (`Camera::pupil_ray` -> [`backward_path`] -> `World::trace`) and one
//! [`RenderSample`] (docs/physics.md#rendering). No I/O, no threads, no allocation: the
//! film that accumulates samples lives in `katoptra-estimate`, the thread pool there too.
//!
//! **Stratification (4-D).** A pixel's `N = spp` samples take their position in the pixel
//! and their point on the stop from two independent correlated multi-jittered patterns
//! (Kensler, "Correlated Multi-Jittered Sampling", Pixar Technical Memo 13-01, 2013), each
//! stratified on an `m x n` grid (`m = floor(sqrt N)`, `n = ceil(N / m)`) and in both 1-D
//! projections (N strata each). Each pattern shuffles its sample order with its own
//! random permutation, so pixel strata and pupil strata are paired at random: the
//! "padding" of 2-D stratified patterns that pbrt's stratified sampler uses (Pharr, Jakob
//! and Humphreys, *PBR* 3rd ed., sec. 7.3). The pupil pattern is carried to the unit disk
//! by the concentric map, which keeps strata (docs/physics.md#sampling). The permutations
//! and jitters are hashes of the sample index and two per-pixel pattern seeds drawn from the
//! tile's random stream, so they need no storage.

use crate::fate::{BlockReason, PathClass};
use crate::path::{PathEnd, backward_path, camera_reject_fate};
use crate::rng::{Stream, chunk_rng};
use katoptra_optics::packet::{BACKWARD_BATCH, BackwardStatus, ConeChain, PupilSamples, WorldRays};
use katoptra_optics::sampling::concentric_disk;
use katoptra_optics::world::{Rgb, World};
use katoptra_optics::{CameraReject, Ray, Rig, Sensor, Vec2, Vec3};
use rand::RngExt;

/// Side of the square tiles the sensor is split into (the last row and column of tiles may
/// be smaller). Each tile has its own random stream, so the image depends on the tile size
/// and on nothing else about the work split.
pub const TILE_SIZE: u32 = 16;

/// A rectangle of pixels on the sensor: columns `x0 .. x0 + width`, rows `y0 .. y0 + height`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct PixelWindow {
    pub x0: u32,
    pub y0: u32,
    pub width: u32,
    pub height: u32,
}

impl PixelWindow {
    /// The whole pixel grid of a sensor.
    pub fn full(sensor: &Sensor) -> Self {
        Self {
            x0: 0,
            y0: 0,
            width: sensor.width_px,
            height: sensor.height_px,
        }
    }

    pub fn pixel_count(&self) -> u64 {
        self.width as u64 * self.height as u64
    }

    /// True when the window lies on the sensor's pixel grid and is not empty.
    pub fn fits(&self, sensor: &Sensor) -> bool {
        self.width > 0
            && self.height > 0
            && self.x0 as u64 + self.width as u64 <= sensor.width_px as u64
            && self.y0 as u64 + self.height as u64 <= sensor.height_px as u64
    }

    /// True when pixel `(x, y)` (sensor coordinates) is inside the window.
    pub fn contains(&self, x: u32, y: u32) -> bool {
        x >= self.x0 && y >= self.y0 && x - self.x0 < self.width && y - self.y0 < self.height
    }

    /// Row-major index of pixel `(x, y)` in the window (which must contain it).
    #[inline]
    pub fn index(&self, x: u32, y: u32) -> usize {
        (y - self.y0) as usize * self.width as usize + (x - self.x0) as usize
    }
}

/// One tile of the sensor's tile grid ([`TILE_SIZE`] pixels square, anchored at pixel
/// `(0, 0)`, clipped at the sensor's edges): its index (row-major over the sensor's tiles, the
/// key of its random stream), its pixels on the sensor, and the part of them to render.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Tile {
    pub index: u64,
    /// The whole tile (clipped to the sensor).
    pub full: PixelWindow,
    /// The pixels of the tile inside the rendered window (not empty).
    pub pixels: PixelWindow,
}

/// The intersection of two windows, `None` when empty.
fn intersect(a: &PixelWindow, b: &PixelWindow) -> Option<PixelWindow> {
    let x0 = a.x0.max(b.x0);
    let y0 = a.y0.max(b.y0);
    let x1 = (a.x0 + a.width).min(b.x0 + b.width);
    let y1 = (a.y0 + a.height).min(b.y0 + b.height);
    (x1 > x0 && y1 > y0).then_some(PixelWindow {
        x0,
        y0,
        width: x1 - x0,
        height: y1 - y0,
    })
}

/// The tiles of the sensor that meet `window`, in index order. Tiles belong to the sensor,
/// not to the window, so a crop renders exactly the pixels of the full image.
pub fn tiles(sensor: &Sensor, window: &PixelWindow) -> Vec<Tile> {
    let full = PixelWindow::full(sensor);
    let nx = sensor.width_px.div_ceil(TILE_SIZE);
    let Some(window) = intersect(&full, window) else {
        return Vec::new();
    };
    let (tx0, tx1) = (
        window.x0 / TILE_SIZE,
        (window.x0 + window.width - 1) / TILE_SIZE,
    );
    let (ty0, ty1) = (
        window.y0 / TILE_SIZE,
        (window.y0 + window.height - 1) / TILE_SIZE,
    );
    let mut out = Vec::with_capacity(((tx1 - tx0 + 1) * (ty1 - ty0 + 1)) as usize);
    for ty in ty0..=ty1 {
        for tx in tx0..=tx1 {
            let square = PixelWindow {
                x0: tx * TILE_SIZE,
                y0: ty * TILE_SIZE,
                width: TILE_SIZE,
                height: TILE_SIZE,
            };
            if let (Some(tile), Some(pixels)) =
                (intersect(&square, &full), intersect(&square, &window))
            {
                out.push(Tile {
                    index: ty as u64 * nx as u64 + tx as u64,
                    full: tile,
                    pixels,
                });
            }
        }
    }
    out
}

/// What to render.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RenderSettings {
    /// Samples per pixel (at least 1).
    pub spp: u32,
    pub seed: u64,
    /// The pixels to render (the whole sensor, or a crop).
    pub window: PixelWindow,
}

/// One backward sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderSample {
    /// Direct, ghost or unreflected when the path escaped into the world; blocked or missed
    /// otherwise (radiance zero).
    pub class: PathClass,
    /// Radiance seen along the escaped ray times the path throughput (the product of the
    /// mirror reflectances); zero for blocked and missed samples.
    pub radiance: Rgb,
    /// Unit direction of the escaped ray (system frame); zero for blocked and missed samples.
    pub world_dir: Vec3,
}

impl RenderSample {
    const NOTHING: RenderSample = RenderSample {
        class: PathClass::Missed,
        radiance: [0.0; 3],
        world_dir: Vec3::new(0.0, 0.0, 0.0),
    };

    /// True for direct and ghost samples (reflected by the mirror into the world).
    #[inline]
    pub fn reflected(&self) -> bool {
        matches!(self.class, PathClass::Direct | PathClass::Ghost)
    }
}

/// Traces one sample: the backward ray from the (fractional) sensor position `pixel`
/// through the stop point `stop_unit` (unit disk) to the world.
#[inline]
pub fn trace_render_sample(rig: &Rig, world: &World, pixel: Vec2, stop_unit: Vec2) -> RenderSample {
    match rig.camera.pupil_ray(pixel, stop_unit) {
        Ok(ray) => path_sample(rig, world, backward_path(rig, ray), pixel),
        Err(reject) => rejected_sample(reject),
    }
}

/// The sample of a pupil ray the camera rejects.
#[inline]
fn rejected_sample(reject: CameraReject) -> RenderSample {
    RenderSample {
        class: camera_reject_fate(reject).class(),
        ..RenderSample::NOTHING
    }
}

/// The sample of the backward path `end` from the sensor position `pixel`: what the world
/// shows along the ray that leaves, times the path's throughput, or nothing.
#[inline]
fn path_sample(rig: &Rig, world: &World, end: PathEnd, pixel: Vec2) -> RenderSample {
    match end {
        PathEnd::Leaves {
            ray, throughput, ..
        } => {
            let class = end.fate(rig.camera.sensor.image_offset_mm(pixel)).class();
            let seen = world.trace(&ray).radiance;
            let norm = ray.dir.norm();
            RenderSample {
                class,
                radiance: seen.map(|c| c * throughput),
                world_dir: if norm > 0.0 {
                    ray.dir / norm
                } else {
                    Vec3::zeros()
                },
            }
        }
        other => RenderSample {
            class: other.fate(Vec2::zeros()).class(),
            ..RenderSample::NOTHING
        },
    }
}

/// [`trace_render_sample`] for the samples `0..count` of `samples` (`count <=
/// BACKWARD_BATCH`), each handed to `sink(j, sample)` in order: through `chain`'s packets
/// where the rig has one (an analytic cone in the identity pose, no occluders), and the
/// samples the packets leave undecided and every sample of other rigs one by one. The
/// packets' outcomes become the `PathEnd` and camera rejections `backward_path` and
/// `Camera::pupil_ray` give, so the samples are the same bits either way
/// (`crates/trace/tests/batch_equivalence.rs`). Mesh rigs too go one by one: a batch's
/// samples come from one pixel or a few neighbouring ones, so their casts walk the same
/// cached nodes, and interleaving them (`path::BackwardWave`, as footprints do) rendered
/// 8 % slower (docs/performance.md, "Changes measured").
pub fn trace_render_batch(
    rig: &Rig,
    chain: Option<&ConeChain>,
    world: &World,
    samples: &PupilSamples,
    count: usize,
    mut sink: impl FnMut(usize, &RenderSample),
) {
    let count = count.min(BACKWARD_BATCH);
    let pixel = |j: usize| Vec2::new(samples.pixel_x[j], samples.pixel_y[j]);
    let stop = |j: usize| Vec2::new(samples.stop_x[j], samples.stop_y[j]);
    let Some(chain) = chain else {
        for j in 0..count {
            sink(j, &trace_render_sample(rig, world, pixel(j), stop(j)));
        }
        return;
    };
    let mut rays = WorldRays::default();
    chain.backward(samples, &mut rays);
    for j in 0..count {
        let ray = Ray::new(
            Vec3::new(rays.ox[j], rays.oy[j], rays.oz[j]),
            Vec3::new(rays.dx[j], rays.dy[j], rays.dz[j]),
        );
        let end = |reflected: bool| PathEnd::Leaves {
            ray,
            reflections: reflected as u32,
            // The reflected ray starts at the mirror point.
            last_mirror_xy: if reflected {
                ray.origin.xy()
            } else {
                Vec2::zeros()
            },
            // `backward_path`'s `1 * reflectance` per reflection.
            throughput: if reflected {
                rig.mirror.reflectance
            } else {
                1.0
            },
        };
        let sample = match rays.status[j] {
            BackwardStatus::Reflected => path_sample(rig, world, end(true), pixel(j)),
            BackwardStatus::Unreflected => path_sample(rig, world, end(false), pixel(j)),
            BackwardStatus::MirrorBack => path_sample(
                rig,
                world,
                PathEnd::Blocked(BlockReason::MirrorBack),
                pixel(j),
            ),
            BackwardStatus::MirrorAbsorber => path_sample(
                rig,
                world,
                PathEnd::Blocked(BlockReason::MirrorAbsorber),
                pixel(j),
            ),
            BackwardStatus::LensRim => rejected_sample(CameraReject::LensRim),
            BackwardStatus::Stop => rejected_sample(CameraReject::Stop),
            BackwardStatus::Fallback => trace_render_sample(rig, world, pixel(j), stop(j)),
        };
        sink(j, &sample);
    }
}

/// The smallest `2^k - 1` that covers `len - 1`: the mask of Kensler's permutation.
#[inline]
fn permutation_mask(len: u32) -> u32 {
    let mut w = len - 1;
    w |= w >> 1;
    w |= w >> 2;
    w |= w >> 4;
    w |= w >> 8;
    w |= w >> 16;
    w
}

/// One round of Kensler's bijective hash on `0..=w` (`w = 2^k - 1`), the step that
/// [`permute`] repeats until the result falls below `len` (2013, listing 3).
#[inline]
fn permutation_hash(mut i: u32, w: u32, p: u32) -> u32 {
    i ^= p;
    i = i.wrapping_mul(0xe170_893d);
    i ^= p >> 16;
    i ^= (i & w) >> 4;
    i ^= p >> 8;
    i = i.wrapping_mul(0x0929_eb3f);
    i ^= p >> 23;
    i ^= (i & w) >> 1;
    i = i.wrapping_mul(1 | p >> 27);
    i = i.wrapping_mul(0x6935_fa69);
    i ^= (i & w) >> 11;
    i = i.wrapping_mul(0x74dc_b303);
    i ^= (i & w) >> 2;
    i = i.wrapping_mul(0x9e50_1cc3);
    i ^= (i & w) >> 2;
    i = i.wrapping_mul(0xc860_a3df);
    i &= w;
    i ^= i >> 5;
    i
}

/// Kensler's hashed permutation of `0..len` (2013, listing 3): the image of `i` under a
/// pseudo-random permutation chosen by `pattern`, by cycle-walking a bijective hash on the
/// next power of two. `len >= 1`, `i < len`.
#[inline]
pub fn permute(i: u32, len: u32, pattern: u32) -> u32 {
    Permutation::new(len).apply(i, pattern)
}

/// [`permute`] for one `len`, with its mask and reciprocal computed once: the final
/// `mod len` is [`Self::offset`], without an integer division (and, in
/// [`Self::apply_pow2`], the mask itself: `x mod 2^k = x & (2^k - 1)`).
#[derive(Clone, Copy, Debug)]
struct Permutation {
    len: u32,
    mask: u32,
    /// `1 / len`, rounded.
    reciprocal: f64,
}

impl Permutation {
    fn new(len: u32) -> Permutation {
        Permutation {
            len,
            mask: permutation_mask(len),
            reciprocal: 1.0 / f64::from(len),
        }
    }

    /// `p mod len`, without an integer division: `q = trunc(p / len)` from the rounded
    /// reciprocal is within 1 of the true quotient (relative error about `2^-52` on a
    /// quotient below `2^32`), and one correction of `p - q len` (exact in `i64`) lands in
    /// `0..len`.
    #[inline(always)]
    fn modulo(&self, p: u32) -> u32 {
        let len = i64::from(self.len);
        let q = (f64::from(p) * self.reciprocal) as i64;
        let r = i64::from(p) - q * len;
        let r = if r < 0 {
            r + len
        } else if r >= len {
            r - len
        } else {
            r
        };
        r as u32
    }

    /// [`Self::apply`] when `len` is a power of two (`mask == len - 1`), without the cycle
    /// walk: the hash ends with `& w` and `i ^ (i >> 5)`, which keep the value within `w`, so
    /// the walk always stops after its first step, and `(i + p) & w` is the low bits of the
    /// 64-bit sum. Branch-free, so that a loop over many `i` vectorises.
    #[inline(always)]
    fn apply_pow2(&self, i: u32, pattern: u32) -> u32 {
        permutation_hash(i, self.mask, pattern).wrapping_add(pattern) & self.mask
    }

    /// The walk's last step, `(i + p) mod len` for `i < len`: `(i + (p mod len)) mod len`
    /// (the same number), one subtraction of `len` at most since both terms are below `len`,
    /// in wrapping 32-bit arithmetic (a sum that wraps is above `len`, and `t - len` wraps
    /// back to it). Branch-free, so that a loop over lanes vectorises.
    #[inline(always)]
    fn offset(&self, i: u32, p: u32) -> u32 {
        let t = i.wrapping_add(self.modulo(p));
        if t < i || t >= self.len {
            t.wrapping_sub(self.len)
        } else {
            t
        }
    }

    /// [`Self::apply`] of every lane of `v` (each `< len`), lane `j` with pattern `p[j]`,
    /// without a branch per lane: the walk steps every lane still at or above `len` (a lane
    /// below `len` has stopped, as in `apply`) until none is; each step is one vectorised
    /// pass over the lanes.
    #[inline(always)]
    fn apply_batch(&self, v: &mut [u32; CMJ_BATCH], p: &[u32; CMJ_BATCH]) {
        let (len, w) = (self.len, self.mask);
        for (i, &p) in v.iter_mut().zip(p) {
            *i = permutation_hash(*i, w, p);
        }
        while v.iter().fold(false, |any, &i| any | (i >= len)) {
            for (i, &p) in v.iter_mut().zip(p) {
                let next = permutation_hash(*i, w, p);
                *i = if *i >= len { next } else { *i };
            }
        }
        for (i, &p) in v.iter_mut().zip(p) {
            *i = self.offset(*i, p);
        }
    }

    #[inline]
    fn apply(&self, mut i: u32, pattern: u32) -> u32 {
        let (len, w, p) = (self.len, self.mask, pattern);
        loop {
            i = permutation_hash(i, w, p);
            if i < len {
                break;
            }
        }
        self.offset(i, p)
    }
}

/// Division by a positive integer `d` as `f64`; by a power of two as the multiplication by
/// its reciprocal, which is exact, so the quotient is the same number (both are the
/// correctly rounded `x 2^-k`), without a division's latency.
#[derive(Clone, Copy, Debug)]
struct Divisor {
    d: f64,
    reciprocal: Option<f64>,
}

impl Divisor {
    fn new(d: u32) -> Divisor {
        Divisor {
            d: d as f64,
            reciprocal: d.is_power_of_two().then(|| 1.0 / d as f64),
        }
    }

    #[inline]
    fn divide(&self, x: f64) -> f64 {
        match self.reciprocal {
            Some(r) => x * r,
            None => x / self.d,
        }
    }
}

/// Kensler's hashed uniform number in `[0, 1)` for index `i` and pattern `pattern`
/// (2013, listing 4), as `f64` (32 bits of resolution).
#[inline]
pub fn hash_float(mut i: u32, pattern: u32) -> f64 {
    let p = pattern;
    i ^= p;
    i ^= i >> 17;
    i ^= i >> 10;
    i = i.wrapping_mul(0xb365_34e5);
    i ^= i >> 12;
    i ^= i >> 21;
    i = i.wrapping_mul(0x93fc_4795);
    i ^= 0xdf6e_307f;
    i ^= i >> 17;
    i = i.wrapping_mul(1 | p >> 18);
    i as f64 * (1.0 / 4_294_967_296.0)
}

/// Sample `s` of `n_samples` of the correlated multi-jittered pattern `pattern` in
/// `[0, 1)^2` (Kensler 2013, listing 5, the version for any sample count): stratified on
/// the `m x n` grid, `m = floor(sqrt N)`, `n = ceil(N / m)` (exactly one sample per cell
/// when `N = m n`), and in `N` strata along each axis.
#[inline]
pub fn cmj_2d(s: u32, n_samples: u32, pattern: u32) -> Vec2 {
    Cmj::new(n_samples).sample(s, pattern)
}

/// The correlated multi-jittered patterns of one sample count: [`cmj_2d`] with what depends
/// on the count alone (the grid, the permutations' masks, the divisors) computed once, for
/// the loops that draw many samples of one count. Gives [`cmj_2d`]'s numbers bit for bit.
#[derive(Clone, Copy, Debug)]
pub struct Cmj {
    /// `s / m` as a shift (and `s % m` as `x.mask`) when `m = x.len` is a power of two.
    m_shift: Option<u32>,
    all: Permutation,
    x: Permutation,
    y: Permutation,
    by_m: Divisor,
    by_n: Divisor,
    by_count: Divisor,
}

/// The seeds of a pattern's five hashed streams (Kensler 2013, listing 5): the sample
/// permutation, the column and row permutations, and the two jitters.
#[inline(always)]
fn stream_seeds(pattern: u32) -> [u32; 5] {
    [
        0x5163_3e2d,
        0x68bc_21eb,
        0x02e5_be93,
        0x967a_889b,
        0x368c_c8b7,
    ]
    .map(|k| pattern.wrapping_mul(k))
}

/// `m`'s shift and the reciprocals of `m`, `n` and `N`, when all three are powers of two
/// ([`Cmj::pow2`]).
type Pow2 = (u32, f64, f64, f64);

/// One call's lanes of [`Cmj::sample_lanes`] (for its one AVX2 dispatch): lane `j` is
/// sample `s[j]` of pattern `patterns[j]`, into `x[j]` and `y[j]`.
struct Draw<'a> {
    s: &'a [u32; CMJ_BATCH],
    patterns: &'a [u32; CMJ_BATCH],
    x: &'a mut [f64; CMJ_BATCH],
    y: &'a mut [f64; CMJ_BATCH],
}

/// The lanes of [`Cmj::sample_batch`]'s samples `s0 .. s0 + count` (`1 <= count`), the
/// lanes past `count` repeating the last sample.
fn batch_lanes(s0: u32, count: usize) -> [u32; CMJ_BATCH] {
    let last = s0 + (count as u32 - 1);
    std::array::from_fn(|j| s0.saturating_add(j as u32).min(last))
}

/// Lanes per [`Cmj::sample_lanes`] call (and samples per [`Cmj::sample_batch`] call).
pub const CMJ_BATCH: usize = 16;
// `render_tile` hands each batch of patterns to `trace_render_batch` whole.
const _: () = assert!(CMJ_BATCH == BACKWARD_BATCH);

impl Cmj {
    /// The patterns of `n_samples >= 1` samples.
    pub fn new(n_samples: u32) -> Cmj {
        let n_samples = n_samples.max(1);
        let m = ((n_samples as f64).sqrt() as u32).max(1);
        let n = n_samples.div_ceil(m);
        let (by_m, by_n, by_count) = (Divisor::new(m), Divisor::new(n), Divisor::new(n_samples));
        Cmj {
            m_shift: m.is_power_of_two().then(|| m.trailing_zeros()),
            all: Permutation::new(n_samples),
            x: Permutation::new(m),
            y: Permutation::new(n),
            by_m,
            by_n,
            by_count,
        }
    }

    /// When `N`, `m` and `n` are powers of two: `m`'s shift and the reciprocals of `m`, `n`
    /// and `N`, for [`Cmj::sample_lanes`]' branch-free loop.
    #[inline]
    fn pow2(&self) -> Option<Pow2> {
        Some((
            self.m_shift?,
            self.by_m.reciprocal?,
            self.by_n.reciprocal?,
            self.by_count.reciprocal?,
        ))
    }

    /// Samples `s0 .. s0 + count` of pattern `pattern` (`count <= CMJ_BATCH`,
    /// `s0 + count <= n_samples`) into `x[..count]` and `y[..count]`: [`Self::sample`]'s
    /// numbers bit for bit ([`Self::sample_lanes`], the lanes past `count` repeating the
    /// last sample).
    #[inline]
    pub fn sample_batch(
        &self,
        s0: u32,
        count: usize,
        pattern: u32,
        x: &mut [f64; CMJ_BATCH],
        y: &mut [f64; CMJ_BATCH],
    ) {
        let count = count.min(CMJ_BATCH);
        if count == 0 {
            return;
        }
        self.sample_lanes(&batch_lanes(s0, count), &[pattern; CMJ_BATCH], x, y);
    }

    /// Lane `j`: sample `s[j] < n_samples` of pattern `patterns[j]`, into `x[j]` and `y[j]`:
    /// [`Self::sample`]'s numbers bit for bit, for `CMJ_BATCH` samples of any pixels at once.
    /// For power-of-two counts (with power-of-two `m` and `n`: 4, 16, 64, 256, ... samples)
    /// one branch-free loop over the lanes, which the compiler vectorises; for other counts
    /// [`Self::general_batch`], loops over the lanes with the cycle walks stepped for all
    /// lanes at once. Each in a copy compiled for AVX2 where the CPU has it (8 lanes of
    /// 32-bit multiplies per instruction, which the baseline target's SSE2 lacks).
    #[inline]
    pub fn sample_lanes(
        &self,
        s: &[u32; CMJ_BATCH],
        patterns: &[u32; CMJ_BATCH],
        x: &mut [f64; CMJ_BATCH],
        y: &mut [f64; CMJ_BATCH],
    ) {
        // Beyond `n_samples` a cycle walk of a count that is not a power of two might
        // never end (a cycle of the hash lying wholly at or above `len`).
        debug_assert!(
            s.iter().all(|&s| s < self.all.len),
            "samples {s:?} of a {}-sample pattern",
            self.all.len
        );
        let pow2 = self.pow2();
        let draw = Draw { s, patterns, x, y };
        #[cfg(target_arch = "x86_64")]
        if katoptra_optics::lanes::Avx2::detect().is_some() {
            // The workspace's third of four `unsafe`s (the others: `ConeChain::run_in`, the
            // `avx` module of katoptra-optics' `lanes.rs`, `ParryMesh::cast_on` and
            // `cast_many`): calling a function compiled for a CPU feature the baseline
            // target lacks.
            #[allow(unsafe_code)]
            // SAFETY: the CPU has AVX2: `Avx2::detect` found it just above.
            unsafe {
                self.batch_avx2(pow2, draw);
            }
            return;
        }
        self.batch(pow2, draw);
    }

    /// [`Self::batch`] for CPUs with AVX2 (integer operations and IEEE arithmetic: the same
    /// bits as the baseline copy).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn batch_avx2(&self, pow2: Option<Pow2>, draw: Draw<'_>) {
        self.batch(pow2, draw);
    }

    /// The loop of [`Self::sample_lanes`]: [`Self::pow2_batch`] with `pow2` (`Self::pow2`),
    /// else [`Self::general_batch`].
    #[inline(always)]
    fn batch(&self, pow2: Option<Pow2>, draw: Draw<'_>) {
        match pow2 {
            Some(pow2) => self.pow2_batch(pow2, draw),
            None => self.general_batch(draw),
        }
    }

    /// [`Self::sample_lanes`] for any sample count, each step a loop over all `CMJ_BATCH`
    /// lanes. The column and row of a sample `s < N` are `s - q m` and `q = trunc(s / m)`
    /// in `f64`: exact, since `s < 2^32` makes the quotient's rounding error at most
    /// `2^-21`, less than the `1/m >= 2^-16` that separates a non-integer `s / m` from the
    /// next integer (`m <= sqrt(N) < 2^16`).
    #[inline(always)]
    fn general_batch(&self, Draw { s, patterns, x, y }: Draw<'_>) {
        let seeds = patterns.map(stream_seeds);
        let stream = |k: usize| -> [u32; CMJ_BATCH] { std::array::from_fn(|j| seeds[j][k]) };
        let mut s = *s;
        self.all.apply_batch(&mut s, &stream(0));
        let m = self.x.len;
        let (mut column, mut row) = ([0u32; CMJ_BATCH], [0u32; CMJ_BATCH]);
        for j in 0..CMJ_BATCH {
            (column[j], row[j]) = match self.m_shift {
                Some(k) => (s[j] & self.x.mask, s[j] >> k),
                None => {
                    let q = (f64::from(s[j]) / f64::from(m)) as u32;
                    (s[j] - q * m, q)
                }
            };
        }
        self.x.apply_batch(&mut column, &stream(1));
        self.y.apply_batch(&mut row, &stream(2));
        let (p_jx, p_jy) = (stream(3), stream(4));
        for j in 0..CMJ_BATCH {
            let jx = hash_float(s[j], p_jx[j]);
            let jy = hash_float(s[j], p_jy[j]);
            x[j] = self
                .by_m
                .divide(column[j] as f64 + self.by_n.divide(row[j] as f64 + jx));
            y[j] = self.by_count.divide(s[j] as f64 + jy);
        }
    }

    /// The power-of-two loop of [`Self::sample_lanes`]: `pow2` is `m`'s shift and the
    /// reciprocals of `m`, `n` and `N`.
    #[inline(always)]
    fn pow2_batch(&self, (k, rm, rn, rc): Pow2, Draw { s, patterns, x, y }: Draw<'_>) {
        for j in 0..CMJ_BATCH {
            // `sample`'s steps, with the divisions by powers of two as the multiplications
            // by their reciprocals that `Divisor::divide` does.
            let [p_all, p_x, p_y, p_jx, p_jy] = stream_seeds(patterns[j]);
            let s = self.all.apply_pow2(s[j], p_all);
            let sx = self.x.apply_pow2(s & self.x.mask, p_x);
            let sy = self.y.apply_pow2(s >> k, p_y);
            let jx = hash_float(s, p_jx);
            let jy = hash_float(s, p_jy);
            x[j] = (sx as f64 + (sy as f64 + jx) * rn) * rm;
            y[j] = (s as f64 + jy) * rc;
        }
    }

    /// Sample `s < n_samples` of pattern `pattern`.
    #[inline]
    pub fn sample(&self, s: u32, pattern: u32) -> Vec2 {
        debug_assert!(
            s < self.all.len,
            "sample {s} of a {}-sample pattern",
            self.all.len
        );
        let [p_all, p_x, p_y, p_jx, p_jy] = stream_seeds(pattern);
        let s = self.all.apply(s, p_all);
        let (column, row) = match self.m_shift {
            Some(k) => (s & self.x.mask, s >> k),
            None => (s % self.x.len, s / self.x.len),
        };
        let sx = self.x.apply(column, p_x);
        let sy = self.y.apply(row, p_y);
        let jx = hash_float(s, p_jx);
        let jy = hash_float(s, p_jy);
        Vec2::new(
            self.by_m
                .divide(sx as f64 + self.by_n.divide(sy as f64 + jx)),
            self.by_count.divide(s as f64 + jy),
        )
    }
}

/// The 4-D sample `s` of a pixel with pattern seeds `patterns = [pixel, pupil]` from the
/// patterns `cmj` of the render's sample count: the offset from the pixel centre in
/// `[-0.5, 0.5)^2` (pixels) and the stop point in the unit disk.
#[inline]
pub fn pixel_sample(s: u32, cmj: &Cmj, patterns: [u32; 2]) -> (Vec2, Vec2) {
    pixel_sample_from(cmj.sample(s, patterns[0]), cmj.sample(s, patterns[1]))
}

/// [`pixel_sample`] from the two patterns' points in `[0, 1)^2`.
#[inline]
fn pixel_sample_from(area: Vec2, pupil: Vec2) -> (Vec2, Vec2) {
    (area - Vec2::new(0.5, 0.5), concentric_disk(pupil))
}

/// The samples [`render_tile`] has queued for its next batch, lane by lane: the pixel, the
/// sample index and the pixel's two pattern seeds (pixel area, pupil). The first `n` lanes
/// are queued; the others hold earlier lanes' values (valid samples, computed and ignored).
#[derive(Default)]
struct SampleQueue {
    n: usize,
    x: [u32; CMJ_BATCH],
    y: [u32; CMJ_BATCH],
    s: [u32; CMJ_BATCH],
    area: [u32; CMJ_BATCH],
    pupil: [u32; CMJ_BATCH],
}

/// Traces the queued samples of `queue` as one batch, handing each to `sink` in queue order.
fn trace_queue(
    rig: &Rig,
    chain: Option<&ConeChain>,
    world: &World,
    cmj: &Cmj,
    queue: &SampleQueue,
    sink: &mut impl FnMut(u32, u32, &RenderSample),
) {
    // `pixel_sample`'s numbers, the patterns drawn for all lanes at once.
    let ([mut ax, mut ay], [mut px, mut py]) = ([[0.0; CMJ_BATCH]; 2], [[0.0; CMJ_BATCH]; 2]);
    cmj.sample_lanes(&queue.s, &queue.area, &mut ax, &mut ay);
    cmj.sample_lanes(&queue.s, &queue.pupil, &mut px, &mut py);
    let mut batch = PupilSamples::default();
    for j in 0..queue.n {
        let (offset, stop_unit) =
            pixel_sample_from(Vec2::new(ax[j], ay[j]), Vec2::new(px[j], py[j]));
        let p = Vec2::new(queue.x[j] as f64, queue.y[j] as f64) + offset;
        (batch.pixel_x[j], batch.pixel_y[j]) = (p.x, p.y);
        (batch.stop_x[j], batch.stop_y[j]) = (stop_unit.x, stop_unit.y);
    }
    trace_render_batch(rig, chain, world, &batch, queue.n, |j, sample| {
        sink(queue.x[j], queue.y[j], sample)
    });
}

/// Renders one tile: the pixels of `tile.pixels`, row by row, `settings.spp` samples each,
/// in sample order, each handed to `sink(x, y, sample)` with the pixel's sensor coordinates.
/// The tile's random stream is `chunk_rng(seed, Stream::Render, tile.index)`; it supplies two
/// pattern seeds to every pixel of the whole tile in row-major order (also to the pixels
/// outside the window, which are skipped), so a pixel's samples do not depend on the window.
/// The samples are traced `CMJ_BATCH` at a time in that order, a batch spanning pixels
/// where `spp` is not a multiple of it, so no lane is wasted at any sample count.
/// Deterministic; does not allocate.
pub fn render_tile(
    rig: &Rig,
    world: &World,
    settings: &RenderSettings,
    tile: &Tile,
    mut sink: impl FnMut(u32, u32, &RenderSample),
) {
    let spp = settings.spp.max(1);
    let cmj = Cmj::new(spp);
    let chain = ConeChain::new(rig);
    let mut rng = chunk_rng(settings.seed, Stream::Render, tile.index);
    let t = tile.full;
    let mut queue = SampleQueue::default();
    for y in t.y0..t.y0 + t.height {
        for x in t.x0..t.x0 + t.width {
            let [area, pupil] = [rng.random::<u32>(), rng.random::<u32>()];
            if !tile.pixels.contains(x, y) {
                continue;
            }
            // The pixel's samples, as many lanes at a time as the batch has left.
            let mut s0 = 0;
            while s0 < spp {
                let n = queue.n;
                let take = (CMJ_BATCH - n).min((spp - s0) as usize);
                for (k, j) in (n..n + take).enumerate() {
                    (queue.x[j], queue.y[j], queue.s[j]) = (x, y, s0 + k as u32);
                    (queue.area[j], queue.pupil[j]) = (area, pupil);
                }
                queue.n += take;
                s0 += take as u32;
                if queue.n == CMJ_BATCH {
                    trace_queue(rig, chain.as_ref(), world, &cmj, &queue, &mut sink);
                    queue.n = 0;
                }
            }
        }
    }
    if queue.n > 0 {
        trace_queue(rig, chain.as_ref(), world, &cmj, &queue, &mut sink);
    }
}

/// The sensor of the same physical size at another resolution (a preview): pitches scaled
/// so that `width_px * pitch` is unchanged, and the principal point moved with the pixel
/// grid (`c' = (c + 1/2) W'/W - 1/2`), so every pixel of the new grid covers the same
/// sensor area as the block of old pixels it replaces.
pub fn resampled_sensor(sensor: &Sensor, width_px: u32, height_px: u32) -> Sensor {
    let sx = width_px as f64 / sensor.width_px as f64;
    let sy = height_px as f64 / sensor.height_px as f64;
    let c = sensor.principal_point_px;
    Sensor {
        width_px,
        height_px,
        pitch_x_mm: sensor.pitch_x_mm / sx,
        pitch_y_mm: sensor.pitch_y_mm / sy,
        distance_mm: sensor.distance_mm,
        principal_point_px: Vec2::new((c.x + 0.5) * sx - 0.5, (c.y + 0.5) * sy - 0.5),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Kensler's listings 3 and 5 as written (the hash round shared), with every `mod`, `/`
    /// and mask computed per call: the reference that [`Cmj`]'s precomputed masks, shifts and reciprocals must
    /// reproduce bit for bit.
    fn kensler_cmj(s: u32, n_samples: u32, pattern: u32) -> Vec2 {
        fn permute_ref(mut i: u32, len: u32, p: u32) -> u32 {
            let w = permutation_mask(len);
            loop {
                i = permutation_hash(i, w, p);
                if i < len {
                    break;
                }
            }
            ((i as u64 + p as u64) % len as u64) as u32
        }
        let m = ((n_samples as f64).sqrt() as u32).max(1);
        let n = n_samples.div_ceil(m);
        let s = permute_ref(s, n_samples, pattern.wrapping_mul(0x5163_3e2d));
        let sx = permute_ref(s % m, m, pattern.wrapping_mul(0x68bc_21eb));
        let sy = permute_ref(s / m, n, pattern.wrapping_mul(0x02e5_be93));
        let jx = hash_float(s, pattern.wrapping_mul(0x967a_889b));
        let jy = hash_float(s, pattern.wrapping_mul(0x368c_c8b7));
        Vec2::new(
            (sx as f64 + (sy as f64 + jx) / n as f64) / m as f64,
            (s as f64 + jy) / n_samples as f64,
        )
    }

    #[test]
    fn precomputed_patterns_give_kenslers_numbers_bit_for_bit() {
        // Every count up to 300 (squares of powers of two, other squares, primes, m n != N)
        // and 4096; patterns with high bits set reach the hash's `p >> 27` and `p >> 23`.
        let counts = (1u32..=300).chain([1024, 4096]);
        for n_samples in counts {
            let cmj = Cmj::new(n_samples);
            for pattern in [0u32, 7, 0x9e37_79b9, 0xffff_ffff] {
                for s in 0..n_samples {
                    let (got, want) = (cmj.sample(s, pattern), kensler_cmj(s, n_samples, pattern));
                    assert!(
                        got.x.to_bits() == want.x.to_bits() && got.y.to_bits() == want.y.to_bits(),
                        "N {n_samples}, pattern {pattern:#x}, s {s}: {got:?} != {want:?}"
                    );
                }
                // The batches: the dispatched copy (AVX2 where the CPU has it) and the
                // baseline copy of the loop (power-of-two or general).
                let (mut x, mut y) = ([f64::NAN; CMJ_BATCH], [f64::NAN; CMJ_BATCH]);
                let (mut x2, mut y2) = ([f64::NAN; CMJ_BATCH], [f64::NAN; CMJ_BATCH]);
                for s0 in (0..n_samples).step_by(CMJ_BATCH) {
                    let count = ((n_samples - s0) as usize).min(CMJ_BATCH);
                    cmj.sample_batch(s0, count, pattern, &mut x, &mut y);
                    let lanes = batch_lanes(s0, count);
                    let draw = Draw {
                        s: &lanes,
                        patterns: &[pattern; CMJ_BATCH],
                        x: &mut x2,
                        y: &mut y2,
                    };
                    cmj.batch(cmj.pow2(), draw);
                    for j in 0..count {
                        assert_eq!(
                            (x[j].to_bits(), y[j].to_bits()),
                            (x2[j].to_bits(), y2[j].to_bits())
                        );
                        let want = kensler_cmj(s0 + j as u32, n_samples, pattern);
                        assert!(
                            x[j].to_bits() == want.x.to_bits()
                                && y[j].to_bits() == want.y.to_bits(),
                            "batch: N {n_samples}, pattern {pattern:#x}, s {}: ({}, {}) != {want:?}",
                            s0 + j as u32,
                            x[j],
                            y[j]
                        );
                    }
                }
            }
        }
    }

    /// Lanes of different pixels (sample indices and patterns that differ lane by lane, as
    /// `render_tile`'s batches across pixels give them) get Kensler's numbers lane by lane,
    /// in the dispatched copy and the baseline one.
    #[test]
    fn lanes_of_different_patterns_give_kenslers_numbers_bit_for_bit() {
        for n_samples in (1u32..=70).chain([256, 1000, 4096]) {
            let cmj = Cmj::new(n_samples);
            for round in 0..8u32 {
                let s: [u32; CMJ_BATCH] =
                    std::array::from_fn(|j| (j as u32 * 7 + round * 13) % n_samples);
                let patterns: [u32; CMJ_BATCH] = std::array::from_fn(|j| {
                    (j as u32 + 16 * round).wrapping_mul(0x9e37_79b9) ^ 0x0123_4567
                });
                let (mut x, mut y) = ([f64::NAN; CMJ_BATCH], [f64::NAN; CMJ_BATCH]);
                let (mut x2, mut y2) = ([f64::NAN; CMJ_BATCH], [f64::NAN; CMJ_BATCH]);
                cmj.sample_lanes(&s, &patterns, &mut x, &mut y);
                let draw = Draw {
                    s: &s,
                    patterns: &patterns,
                    x: &mut x2,
                    y: &mut y2,
                };
                cmj.batch(cmj.pow2(), draw);
                for j in 0..CMJ_BATCH {
                    let want = kensler_cmj(s[j], n_samples, patterns[j]);
                    for (got_x, got_y) in [(x[j], y[j]), (x2[j], y2[j])] {
                        assert!(
                            got_x.to_bits() == want.x.to_bits()
                                && got_y.to_bits() == want.y.to_bits(),
                            "N {n_samples}, lane {j}: s {}, pattern {:#x}: ({got_x}, {got_y}) != {want:?}",
                            s[j],
                            patterns[j]
                        );
                    }
                }
            }
        }
    }

    /// A sample index beyond the pattern's count is a caller's bug (its cycle walk might
    /// not end): debug builds, the tests' profile, stop it at once.
    #[cfg(debug_assertions)]
    #[test]
    #[should_panic(expected = "sample 36 of a 36-sample pattern")]
    fn a_sample_beyond_the_count_is_caught() {
        Cmj::new(36).sample(36, 7);
    }

    #[cfg(debug_assertions)]
    #[test]
    #[should_panic(expected = "of a 24-sample pattern")]
    fn a_lane_beyond_the_count_is_caught() {
        let (mut x, mut y) = ([0.0; CMJ_BATCH], [0.0; CMJ_BATCH]);
        let mut s = [0; CMJ_BATCH];
        s[5] = 24;
        Cmj::new(24).sample_lanes(&s, &[1; CMJ_BATCH], &mut x, &mut y);
    }

    /// `Permutation::modulo` is `p mod len` for lengths and patterns at the ends of `u32`.
    #[test]
    fn modulo_without_division_is_exact() {
        let lens = [
            1u32,
            2,
            3,
            5,
            7,
            36,
            1000,
            65_537,
            1 << 31,
            (1 << 31) + 1,
            u32::MAX - 1,
            u32::MAX,
        ];
        let ps = [
            0u32,
            1,
            2,
            35,
            36,
            37,
            0x7fff_ffff,
            0x8000_0000,
            0x9e37_79b9,
            u32::MAX - 1,
            u32::MAX,
        ];
        for len in lens {
            let perm = Permutation::new(len);
            for p in ps
                .into_iter()
                .chain((0..1000).map(|k: u32| k.wrapping_mul(0x6935_fa69)))
            {
                assert_eq!(perm.modulo(p), p % len, "{p} mod {len}");
            }
        }
    }

    #[test]
    fn permute_is_a_permutation() {
        for len in [1u32, 2, 3, 7, 16, 64, 100, 257] {
            for pattern in [0u32, 1, 0xdead_beef] {
                let mut seen = vec![false; len as usize];
                for i in 0..len {
                    let j = permute(i, len, pattern) as usize;
                    assert!(!seen[j], "len {len} pattern {pattern}: {j} twice");
                    seen[j] = true;
                }
            }
        }
    }

    #[test]
    fn cmj_is_stratified_on_the_grid_and_both_axes() {
        for (n_samples, m, n) in [(64u32, 8u32, 8u32), (12, 3, 4), (1, 1, 1), (256, 16, 16)] {
            for pattern in [3u32, 0x1234_5678] {
                let mut cells = vec![0u32; (m * n) as usize];
                let mut xs = vec![0u32; n_samples as usize];
                let mut ys = vec![0u32; n_samples as usize];
                for s in 0..n_samples {
                    let p = cmj_2d(s, n_samples, pattern);
                    assert!((0.0..1.0).contains(&p.x) && (0.0..1.0).contains(&p.y));
                    let cx = (p.x * m as f64) as u32;
                    let cy = (p.y * n as f64) as u32;
                    cells[(cy * m + cx) as usize] += 1;
                    xs[(p.x * n_samples as f64) as usize] += 1;
                    ys[(p.y * n_samples as f64) as usize] += 1;
                }
                assert!(cells.iter().all(|&c| c == 1), "N {n_samples}: {cells:?}");
                assert!(xs.iter().all(|&c| c == 1), "N {n_samples}: x strata {xs:?}");
                assert!(ys.iter().all(|&c| c == 1), "N {n_samples}: y strata {ys:?}");
            }
        }
    }

    #[test]
    fn pixel_and_pupil_strata_are_paired_at_random() {
        // With independent shuffles the pupil stratum of pixel-area stratum 0 varies with the
        // patterns; with a shared order it would always be the same cell.
        let mut cells = std::collections::HashSet::new();
        for seed in 0..32u32 {
            let patterns = [seed.wrapping_mul(0x9e37_79b9), seed ^ 0x5555_aaaa];
            for s in 0..16 {
                let area = cmj_2d(s, 16, patterns[0]);
                if area.x < 0.25 && area.y < 0.25 {
                    let pupil = cmj_2d(s, 16, patterns[1]);
                    cells.insert(((pupil.x * 4.0) as u32, (pupil.y * 4.0) as u32));
                }
            }
        }
        assert!(cells.len() > 8, "{cells:?}");
    }

    fn sensor(width_px: u32, height_px: u32) -> Sensor {
        Sensor {
            width_px,
            height_px,
            pitch_x_mm: 0.011,
            pitch_y_mm: 0.013,
            distance_mm: 10.68,
            principal_point_px: Sensor::default_principal_point(width_px, height_px),
        }
    }

    #[test]
    fn tiles_cover_the_window_once_and_belong_to_the_sensor() {
        let s = sensor(50, 30);
        let window = PixelWindow {
            x0: 3,
            y0: 5,
            width: 40,
            height: 17,
        };
        let mut hits = vec![0u8; window.pixel_count() as usize];
        let tiles = tiles(&s, &window);
        for pair in tiles.windows(2) {
            assert!(pair[0].index < pair[1].index);
        }
        for tile in &tiles {
            // Sensor tile grid: 4 tiles per row (50 / 16 rounded up).
            let (tx, ty) = (tile.full.x0 / TILE_SIZE, tile.full.y0 / TILE_SIZE);
            assert_eq!(tile.index, (ty * 4 + tx) as u64);
            assert!(tile.full.fits(&s));
            let t = tile.pixels;
            for y in t.y0..t.y0 + t.height {
                for x in t.x0..t.x0 + t.width {
                    assert!(tile.full.contains(x, y));
                    hits[window.index(x, y)] += 1;
                }
            }
        }
        assert!(hits.iter().all(|&h| h == 1));
        // The whole sensor: the last column and row of tiles are clipped.
        let all = super::tiles(&s, &PixelWindow::full(&s));
        assert_eq!(all.len(), 8);
        assert_eq!(all[7].full.width, 2);
        assert_eq!(all[7].full.height, 14);
    }

    #[test]
    fn resampled_sensor_keeps_the_physical_grid() {
        let s = sensor(768, 493);
        let r = resampled_sensor(&s, 64, 41);
        let size = |s: &Sensor| s.size_mm();
        assert!((size(&r) - size(&s)).norm() < 1e-12);
        // The grid corners map to the same sensor points.
        let corner = |s: &Sensor, x: f64, y: f64| s.pixel_to_sensor(Vec2::new(x, y));
        assert!((corner(&r, -0.5, -0.5) - corner(&s, -0.5, -0.5)).norm() < 1e-12);
        assert!((corner(&r, 63.5, 40.5) - corner(&s, 767.5, 492.5)).norm() < 1e-12);
    }
}
