//! The forward chain of an analytic cone rig over many rays at once: cone intersection,
//! reflection, the stop and lens-plane tests, thin-lens refraction and the sensor hit,
//! written as one branch-free loop over structure-of-arrays slices, 8 rays per step as two
//! interleaved 4-lane halves (`lanes::Pair`; docs/performance.md shows the instructions it
//! emits and why two halves).
//!
//! [`ConeChain::forward`] computes, for every ray it does not hand back, bit for bit what
//! the general one-ray path computes (`katoptra_trace::path::forward_fate` over
//! `Mirror::intersect`, `Cone::intersect` and `Camera::accept`): the same operations in the
//! same order, selects in place of branches. The rare rays whose answer depends on a
//! round-off tolerance of the general path (within 1e-10 of the cone's tip, or a hit more
//! than 10 m away, which the general path refines) are marked [`ChainStatus::Fallback`] for
//! the caller to trace the general way. A reflected ray goes straight to the camera: the
//! cone is convex toward it, so the general path does not test the mirror again either
//! (`Mirror::reflects_at_most_once`, docs/physics.md#mirrors, "One reflection").

use crate::camera::{Camera, StopPlacement};
#[cfg(target_arch = "x86_64")]
use crate::lanes::{Avx2, Avx512};
use crate::lanes::{Isa, Pair, Portable};
use crate::mirror::{Cone, MirrorGeometry, MirrorShape, T_EPSILON};
use crate::rig::Rig;
use nalgebra::Isometry3;

/// Round-off tolerance of the cone's tip, relative to the ray's scale (as in `Cone::intersect`).
const TIP_TOLERANCE: f64 = 1e-10;
/// Travel beyond which the general path refines a mirror hit (`Mirror::intersect_local`).
const REFINE_DISTANCE_MM: f64 = 1e4;

/// What became of one ray of the chain.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum ChainStatus {
    /// Landed on the pixel grid (after one reflection, or none: see `reflected`).
    Landed = 0,
    /// Never reached the lens plane (travelled away from the camera).
    PathMissed = 1,
    /// Absorbed by the back of the mirror.
    MirrorBack = 2,
    /// Absorbed by an absorbing face of the cone or its tip.
    MirrorAbsorber = 3,
    /// `Camera::accept` rejected it as `CameraReject::Missed`.
    CameraMissed = 4,
    /// `CameraReject::Stop`.
    Stop = 5,
    /// `CameraReject::LensRim`.
    LensRim = 6,
    /// `CameraReject::OffSensor`.
    OffSensor = 7,
    /// Not decided here: trace it through the general path.
    Fallback = 8,
}

/// `from_code` for a `#[repr(u8)]` status enum, its variants listed in code order: the
/// status a kernel's code means, `Fallback` for any other byte.
macro_rules! status_codes {
    ($status:ident: $($variant:ident),+) => {
        impl $status {
            #[inline]
            pub fn from_code(code: u8) -> $status {
                const ALL: &[$status] = &[$($status::$variant),+];
                ALL.get(code as usize).copied().unwrap_or($status::Fallback)
            }
        }
    };
}

status_codes!(ChainStatus: Landed, PathMissed, MirrorBack, MirrorAbsorber, CameraMissed, Stop,
    LensRim, OffSensor, Fallback);

/// Rays in structure-of-arrays form (system frame); all slices have one length.
#[derive(Clone, Copy, Debug)]
pub struct RaySlices<'a> {
    pub ox: &'a [f64],
    pub oy: &'a [f64],
    pub oz: &'a [f64],
    pub dx: &'a [f64],
    pub dy: &'a [f64],
    pub dz: &'a [f64],
}

impl RaySlices<'_> {
    pub fn len(&self) -> usize {
        self.ox.len()
    }

    pub fn is_empty(&self) -> bool {
        self.ox.is_empty()
    }
}

/// Per-ray results of [`ConeChain::forward`], structure of arrays, reusable between calls
/// (`resize` allocates only when a larger batch than before comes).
#[derive(Clone, Debug, Default)]
pub struct ChainOutput {
    /// [`ChainStatus`] codes.
    pub status: Vec<u8>,
    /// 1 when the ray reflected off the mirror before reaching the camera, else 0.
    pub reflected: Vec<u8>,
    /// 1 when a reflected ray lands as a ghost, else 0: the sign of the dot product of the
    /// mirror point's offset from the axis and the landing's image offset, the rule and the
    /// arithmetic of `katoptra_trace::Fate::reflected` (docs/physics.md#path-fates).
    /// Meaningful for `Landed` rays with `reflected == 1`.
    pub ghost: Vec<u8>,
    /// Landing position (pixel coordinates), meaningful for `Landed`.
    pub pixel_x: Vec<f64>,
    pub pixel_y: Vec<f64>,
    /// Sensor-plane point (camera frame, mm).
    pub sensor_x: Vec<f64>,
    pub sensor_y: Vec<f64>,
    /// Lens-plane crossing (camera frame, mm).
    pub lens_x: Vec<f64>,
    pub lens_y: Vec<f64>,
}

impl ChainOutput {
    pub fn resize(&mut self, n: usize) {
        for v in [&mut self.status, &mut self.reflected, &mut self.ghost] {
            v.resize(n, 0);
        }
        for v in [
            &mut self.pixel_x,
            &mut self.pixel_y,
            &mut self.sensor_x,
            &mut self.sensor_y,
            &mut self.lens_x,
            &mut self.lens_y,
        ] {
            v.resize(n, 0.0);
        }
    }

    pub fn len(&self) -> usize {
        self.status.len()
    }

    pub fn is_empty(&self) -> bool {
        self.status.is_empty()
    }
}

/// Samples per call of [`ConeChain::backward`]: two packets.
pub const BACKWARD_BATCH: usize = 2 * LANES;

/// What became of one backward sample of [`ConeChain::backward`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum BackwardStatus {
    /// Reflected once by the front of the mirror, into the world.
    Reflected = 0,
    /// Left the lens and missed the mirror, into the world.
    Unreflected = 1,
    /// Absorbed by the back of the mirror.
    MirrorBack = 2,
    /// Absorbed by an absorbing face of the cone or its tip.
    MirrorAbsorber = 3,
    /// `Camera::pupil_ray` rejected it as `CameraReject::LensRim`.
    LensRim = 4,
    /// `CameraReject::Stop` (a stop conjugate to the sensor: every sample).
    Stop = 5,
    /// Not decided here: trace it through the general path.
    #[default]
    Fallback = 6,
}

status_codes!(BackwardStatus: Reflected, Unreflected, MirrorBack, MirrorAbsorber, LensRim, Stop,
    Fallback);

/// Backward samples for [`ConeChain::backward`]: sensor positions (pixel coordinates,
/// fractional) and stop points (unit disc), the arguments of `Camera::pupil_ray`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PupilSamples {
    pub pixel_x: [f64; BACKWARD_BATCH],
    pub pixel_y: [f64; BACKWARD_BATCH],
    pub stop_x: [f64; BACKWARD_BATCH],
    pub stop_y: [f64; BACKWARD_BATCH],
}

/// Per-sample results of [`ConeChain::backward`]: the status and, for `Reflected` and
/// `Unreflected`, the ray that leaves into the world (system frame): from the mirror point
/// with the reflected direction, or the camera's ray (origin on the lens plane, unit
/// direction).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WorldRays {
    pub status: [BackwardStatus; BACKWARD_BATCH],
    pub ox: [f64; BACKWARD_BATCH],
    pub oy: [f64; BACKWARD_BATCH],
    pub oz: [f64; BACKWARD_BATCH],
    pub dx: [f64; BACKWARD_BATCH],
    pub dy: [f64; BACKWARD_BATCH],
    pub dz: [f64; BACKWARD_BATCH],
}

/// One call's work, for the one dispatch of [`ConeChain::run`].
enum Job<'a, 'b> {
    Forward(RaySlices<'a>, &'b mut ChainOutput),
    Backward(&'a PupilSamples, &'b mut WorldRays),
}

/// The constants of one rig's chain: an analytic cone in the identity pose, no occluders.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConeChain {
    // cone
    k: f64,
    tan: f64,
    z_tip: f64,
    z_base: f64,
    sin_b: f64,
    cos_b: f64,
    // camera
    lens_z: f64,
    focal: f64,
    /// `1 / focal`, `1 / pitch_x`, `1 / pitch_y`: the forward chain's products
    /// (docs/physics.md#camera, "Arithmetic").
    inv_focal: f64,
    inv_pitch_x: f64,
    inv_pitch_y: f64,
    lens_r2: f64,
    stop_a: f64,
    stop_a2: f64,
    stop_z: f64,
    stop_placement: StopPlacement,
    s_i: f64,
    pitch_x: f64,
    pitch_y: f64,
    c_x: f64,
    c_y: f64,
    x_max: f64,
    y_max: f64,
}

type V<I> = Pair<I>;
/// Rays per SIMD packet.
pub const LANES: usize = 8;

/// Byte `l` of `MASK_BYTES[m]` (little-endian) is bit `l` of `m`: a packet's lane mask
/// (`to_bitmask`) as its `LANES` bytes of 0 or 1.
const MASK_BYTES: [u64; 1 << LANES] = {
    let mut table = [0u64; 1 << LANES];
    let mut m = 0;
    while m < table.len() {
        let mut l = 0;
        while l < LANES {
            table[m] |= (((m >> l) & 1) as u64) << (8 * l);
            l += 1;
        }
        m += 1;
    }
    table
};

/// One packet's mirror intersections (mirror frame = system frame).
#[derive(Clone, Copy)]
struct Hit<I> {
    /// Lane masks: a lateral hit on the front, on the back, an absorbing face, and lanes
    /// the general path must decide.
    front: V<I>,
    back: V<I>,
    absorber: V<I>,
    undecided: V<I>,
    px: V<I>,
    py: V<I>,
    pz: V<I>,
    nx: V<I>,
    ny: V<I>,
    nz: V<I>,
}

/// `x.copysign(s)` for a non-negative (or NaN) `x`, lane by lane.
#[inline(always)]
fn copysign<I: Isa>(x: V<I>, s: V<I>) -> V<I> {
    x.abs() | (s & s.splat_like(-0.0))
}

/// `math::reflect` of `d` about the hit's normal, lane by lane: `d - n (2 d.n)` (the same
/// operations in the same order).
#[inline(always)]
fn reflect<I: Isa>(d: [V<I>; 3], h: &Hit<I>) -> [V<I>; 3] {
    let [dx, dy, dz] = d;
    let s2 = dx.splat_like(2.0) * (dx * h.nx + dy * h.ny + dz * h.nz);
    [dx - h.nx * s2, dy - h.ny * s2, dz - h.nz * s2]
}

/// `|v|_1`, an upper bound of `|v|_2` (used to prove that a tolerance test of the general
/// path cannot succeed without computing the norms it uses).
#[inline(always)]
fn l1<I: Isa>(x: V<I>, y: V<I>, z: V<I>) -> V<I> {
    x.abs() + y.abs() + z.abs()
}

/// Lanes where `sqrt(m2) <= TIP_TOLERANCE * scale` might hold for some `scale <= scale_hi`
/// (with a margin for the rounding of the general path's norms).
#[inline(always)]
fn maybe_within_tip<I: Isa>(m2: V<I>, scale_hi: V<I>) -> V<I> {
    let lim = m2.splat_like(TIP_TOLERANCE) * scale_hi;
    m2.simd_le(m2.splat_like(1.01) * lim * lim)
}

/// The copies of the packet kernels ([`ConeChain::forward`], [`ConeChain::backward`]), by
/// the instruction set each is compiled for. Every copy gives the same bits; they differ in
/// speed only. Ordered from the least to the most demanding.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum KernelIsa {
    /// The target the crate is compiled for (baseline x86-64: SSE2), any CPU.
    Portable,
    /// AVX2 and FMA, 8 lanes as two interleaved 256-bit halves (`lanes::Pair`).
    Avx2,
    /// AVX-512 F and DQ, 8 lanes as one 512-bit vector.
    Avx512,
}

/// `KernelIsa as u8 + 1` of [`KernelIsa::current`], once resolved; 0 before.
static KERNEL_ISA_CURRENT: std::sync::atomic::AtomicU8 = std::sync::atomic::AtomicU8::new(0);

impl KernelIsa {
    pub const ALL: [KernelIsa; 3] = [KernelIsa::Portable, KernelIsa::Avx2, KernelIsa::Avx512];

    /// Its name on the command line (`katoptra bench --isa`).
    pub fn name(self) -> &'static str {
        match self {
            KernelIsa::Portable => "portable",
            KernelIsa::Avx2 => "avx2",
            KernelIsa::Avx512 => "avx512",
        }
    }

    /// Whether this CPU runs the copy.
    pub fn available(self) -> bool {
        match self {
            KernelIsa::Portable => true,
            #[cfg(target_arch = "x86_64")]
            KernelIsa::Avx2 => Avx2::detect().is_some(),
            #[cfg(target_arch = "x86_64")]
            KernelIsa::Avx512 => Avx512::detect().is_some(),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The most demanding copy this CPU runs.
    pub fn best() -> Self {
        Self::ALL
            .into_iter()
            .rev()
            .find(|k| k.available())
            .unwrap_or(KernelIsa::Portable)
    }

    /// The copy [`ConeChain::forward`] and [`ConeChain::backward`] run: [`Self::best`], or
    /// the ceiling of [`limit_kernel_isa`] if that is lower. Resolved once a process (a
    /// render calls the backward chain every 16 samples).
    pub fn current() -> Self {
        match KERNEL_ISA_CURRENT.load(std::sync::atomic::Ordering::Relaxed) {
            0 => {
                let best = Self::best();
                best.store_current();
                best
            }
            c => Self::ALL[usize::from(c - 1)],
        }
    }

    fn store_current(self) {
        KERNEL_ISA_CURRENT.store(self as u8 + 1, std::sync::atomic::Ordering::Relaxed);
    }

    /// What the copy computes with, for reports.
    pub fn describe(self) -> &'static str {
        match self {
            KernelIsa::Portable => {
                "portable (the build's target features), 8 f64 lanes as two interleaved 4-lane halves"
            }
            KernelIsa::Avx2 => {
                "avx2+fma (detected at run time), 8 f64 lanes as two interleaved 4-lane halves"
            }
            KernelIsa::Avx512 => {
                "avx512f+dq (detected at run time), 8 f64 lanes as one 512-bit vector"
            }
        }
    }
}

/// Makes the packet kernels run no copy above `ceiling` in this process (for comparing the
/// copies' speed: `katoptra bench --isa`). The results do not change: every copy gives the
/// same bits.
pub fn limit_kernel_isa(ceiling: KernelIsa) {
    KernelIsa::best().min(ceiling).store_current();
}

/// Which copy of the kernel [`ConeChain::forward`] runs ([`KernelIsa::current`]).
pub fn kernel_isa() -> &'static str {
    KernelIsa::current().describe()
}

impl ConeChain {
    /// The chain of `rig`, when the rig is one the kernel covers: an analytic cone in the
    /// identity pose and no occluders.
    pub fn new(rig: &Rig) -> Option<Self> {
        if !rig.occluders.is_empty() || rig.mirror.system_from_mirror != Isometry3::identity() {
            return None;
        }
        let cone: &Cone = match &rig.mirror.geometry {
            MirrorGeometry::Analytic(MirrorShape::Cone(c)) => c,
            _ => return None,
        };
        let cam: &Camera = &rig.camera;
        let (sin_b, cos_b) = cone.sin_cos_half_angle();
        let tan = cone.tan_half_angle();
        Some(Self {
            k: tan * tan,
            tan,
            z_tip: cone.z_tip,
            z_base: cone.z_base,
            sin_b,
            cos_b,
            lens_z: cam.lens_z_system,
            focal: cam.lens.focal_length_mm,
            inv_focal: 1.0 / cam.lens.focal_length_mm,
            inv_pitch_x: 1.0 / cam.sensor.pitch_x_mm,
            inv_pitch_y: 1.0 / cam.sensor.pitch_y_mm,
            lens_r2: cam.lens.clear_radius_mm * cam.lens.clear_radius_mm,
            stop_a: cam.stop.radius_mm,
            stop_a2: cam.stop.radius_mm * cam.stop.radius_mm,
            stop_z: cam.stop.z_mm,
            stop_placement: cam.stop_placement(),
            s_i: cam.sensor.distance_mm,
            pitch_x: cam.sensor.pitch_x_mm,
            pitch_y: cam.sensor.pitch_y_mm,
            c_x: cam.sensor.principal_point_px.x,
            c_y: cam.sensor.principal_point_px.y,
            x_max: cam.sensor.width_px as f64 - 0.5,
            y_max: cam.sensor.height_px as f64 - 0.5,
        })
    }

    /// `Cone::intersect` with `t` in `(T_EPSILON, t_max)`, plus `Mirror::intersect`'s
    /// refinement test, for a packet. Undecided where a tolerance test of the general path
    /// could go either way. `inv_dz` is `1 / d_z` (the faces' crossings are products with
    /// it, as in `Cone::intersect`).
    #[inline(always)]
    fn cone_hit<I: Isa>(
        &self,
        isa: I,
        o: [V<I>; 3],
        d: [V<I>; 3],
        inv_dz: V<I>,
        t_max: V<I>,
    ) -> Hit<I> {
        let splat = |x: f64| V::splat_in(isa, x);
        let [ox, oy, oz] = o;
        let [dx, dy, dz] = d;
        let zero = splat(0.0);
        let inf = splat(f64::INFINITY);
        let t_eps = splat(T_EPSILON);
        let k = splat(self.k);
        let (z_tip, z_base) = (splat(self.z_tip), splat(self.z_base));
        // Lateral surface (`solve_half_quadratic`), about the closest approach to the apex
        // as in `Cone::intersect` (same operations in the same order: bit-identical).
        let t0 = -(ox * dx + oy * dy + oz * dz) / (dx * dx + dy * dy + dz * dz);
        let (px, py, pz) = (ox + t0 * dx, oy + t0 * dy, oz + t0 * dz);
        let a = dx * dx + dy * dy - k * dz * dz;
        let b = px * dx + py * dy - k * pz * dz;
        let c = px * px + py * py - k * pz * pz;
        let disc = b * b - a * c;
        let real = !(disc.simd_lt(zero) | !disc.is_finite());
        let q = -(b + copysign(disc.sqrt(), b));
        // `q == 0` with `a != 0` is the double root `(0, 0)` of `solve_half_quadratic`
        // (`q / a` is then 0 and `c / q` NaN, which no test below accepts).
        let solvable = real & (q.simd_ne(zero) | a.simd_ne(zero));
        let t1 = t0 + a.simd_ne(zero).select(q / a, inf);
        let t2 = t0 + c / q;
        let z1 = oz + t1 * dz;
        let ok1 = solvable
            & t1.simd_gt(t_eps)
            & t1.simd_lt(t_max)
            & z1.simd_ge(z_tip)
            & z1.simd_le(z_base);
        let mut best_t = ok1.select(t1, t_max);
        let z2 = oz + t2 * dz;
        let ok2 = solvable
            & t2.simd_gt(t_eps)
            & t2.simd_lt(best_t)
            & z2.simd_ge(z_tip)
            & z2.simd_le(z_base);
        best_t = ok2.select(t2, best_t);
        let mut lateral = ok1 | ok2;
        // The sharp tip's closest-approach test: undecided when it could succeed.
        let o_l1 = l1(ox, oy, oz);
        let d_l1 = l1(dx, dy, dz);
        let mut undecided = splat(0.0);
        if self.z_tip == 0.0 {
            // The general path tests `|o + t d| <= 1e-10 (1 + |o| + t |d|)` at the closest
            // approach `t = -o.d / |d|^2` when `T_EPSILON < t < best_t`. A superset of
            // those lanes without dividing: the distance is `|o x d| / |d|`, computed to
            // round-off far below the tolerance; `t <= |o|_1 |d|_1 / |d|^2` bounds the
            // scale, all multiplied through by `|d|^2`, with a factor 2 of margin.
            let od = ox * dx + oy * dy + oz * dz;
            let dd = dx * dx + dy * dy + dz * dz;
            let (cx, cy, cz) = (oy * dz - oz * dy, oz * dx - ox * dz, ox * dy - oy * dx);
            let cr2 = cx * cx + cy * cy + cz * cz;
            let sdd = dd * (splat(1.0) + o_l1) + o_l1 * d_l1 * d_l1;
            let lim = splat(2.0 * TIP_TOLERANCE) * sdd;
            undecided = (-od).simd_gt(splat(0.5 * T_EPSILON) * dd)
                & (-od).simd_lt(splat(2.0) * best_t * dd)
                & (cr2 * dd).simd_le(lim * lim);
        }
        // The absorbing faces: truncation (if any), then the base.
        let dz_nonzero = dz.simd_ne(zero);
        let mut absorber = splat(0.0);
        if self.z_tip > 0.0 {
            let r_tip = splat(self.z_tip * self.tan);
            let t_f = (z_tip - oz) * inv_dz;
            let (xf, yf) = (ox + t_f * dx, oy + t_f * dy);
            let ok = dz_nonzero
                & t_f.simd_gt(t_eps)
                & t_f.simd_lt(best_t)
                & (xf * xf + yf * yf).simd_le(r_tip * r_tip);
            best_t = ok.select(t_f, best_t);
            absorber |= ok;
            lateral &= !ok;
        }
        let r_base = splat(self.z_base * self.tan);
        let t_b = (z_base - oz) * inv_dz;
        let (xb, yb) = (ox + t_b * dx, oy + t_b * dy);
        let ok = dz_nonzero
            & t_b.simd_gt(t_eps)
            & t_b.simd_lt(best_t)
            & (xb * xb + yb * yb).simd_le(r_base * r_base);
        best_t = ok.select(t_b, best_t);
        absorber |= ok;
        lateral &= !ok;
        let (px, py, pz) = (ox + dx * best_t, oy + dy * best_t, oz + dz * best_t);
        // Lateral hit: the normal from the azimuth; undecided at the tip.
        let r = (px * px + py * py).sqrt();
        undecided |= lateral & maybe_within_tip(r * r, splat(1.0) + o_l1 + best_t * d_l1);
        let cos_b = splat(self.cos_b);
        let s_n = cos_b / r;
        let nx_l = px * s_n;
        let ny_l = py * s_n;
        let nz_l = splat(-self.sin_b);
        let facing = (dx * nx_l + dy * ny_l + dz * nz_l).simd_lt(zero);
        let face_nz = dz.simd_gt(zero).select(splat(-1.0), splat(1.0));
        let nx = lateral.select(nx_l, zero);
        let ny = lateral.select(ny_l, zero);
        let nz = lateral.select(nz_l, face_nz);
        // `Mirror::intersect` refines hits more than REFINE_DISTANCE_MM away.
        let any_hit = lateral | absorber;
        undecided |= any_hit & (best_t * d_l1).simd_gt(splat(0.99 * REFINE_DISTANCE_MM));
        Hit {
            front: lateral & facing & !undecided,
            back: lateral & !facing & !undecided,
            absorber: absorber & !undecided,
            undecided,
            px,
            py,
            pz,
            nx,
            ny,
            nz,
        }
    }

    /// `t_lens` of `forward_path`: where a ray heading for the camera meets the lens plane
    /// (`inv_dz` = `1 / d_z`).
    #[inline(always)]
    fn t_lens<I: Isa>(&self, isa: I, oz: V<I>, dz: V<I>, inv_dz: V<I>) -> V<I> {
        let splat = |x: f64| V::splat_in(isa, x);
        let lens_z = splat(self.lens_z);
        (dz.simd_lt(splat(0.0)) & oz.simd_gt(lens_z))
            .select((lens_z - oz) * inv_dz, splat(f64::INFINITY))
    }

    /// One packet; see [`Self::forward`]. Returns the status codes (as f64), the reflected
    /// and ghost masks and the pixel, sensor and lens points.
    #[inline(always)]
    fn forward_packet<I: Isa>(
        &self,
        isa: I,
        o: [V<I>; 3],
        d: [V<I>; 3],
    ) -> (V<I>, V<I>, V<I>, [V<I>; 6]) {
        let splat = |x: f64| V::splat_in(isa, x);
        let [ox, oy, oz] = o;
        let [dx, dy, dz] = d;
        let zero = splat(0.0);
        let inf = splat(f64::INFINITY);
        // The codes as the bits of `f64` lanes (tiny subnormals): only selected, never
        // computed with, and turned into bytes by truncating their bits.
        let code = |s: ChainStatus| splat(f64::from_bits(u64::from(s as u8)));
        // First segment: world point to the mirror or the lens plane, one reciprocal of
        // `d_z` for the lens plane and the cone's faces (the same bits as the general path's
        // two `1 / d_z`).
        let inv_dz = splat(1.0) / dz;
        let t_lens1 = self.t_lens(isa, oz, dz, inv_dz);
        let h = self.cone_hit(isa, o, d, inv_dz, t_lens1);
        let [rx, ry, rz] = reflect(d, &h);
        // Second segment, after a front reflection: to the lens plane (the cone cannot be met
        // again).
        let front = h.front;
        let cox = front.select(h.px, ox);
        let coy = front.select(h.py, oy);
        let coz = front.select(h.pz, oz);
        let cdx = front.select(rx, dx);
        let cdy = front.select(ry, dy);
        let cdz = front.select(rz, dz);
        // `Camera::accept`.
        let o_z = coz - splat(self.lens_z);
        let cam_missed = cdz.simd_ge(zero) | o_z.simd_le(zero);
        let inv_neg_dz = splat(1.0) / -cdz;
        let t = o_z * inv_neg_dz;
        let (p_x, p_y) = (cox + t * cdx, coy + t * cdy);
        let (u_x, u_y) = (cdx * inv_neg_dz, cdy * inv_neg_dz);
        let z_s = self.stop_z;
        let a2 = splat(self.stop_a2);
        let p2 = p_x * p_x + p_y * p_y;
        let passes_front_stop = if z_s > 0.0 {
            let zs = splat(z_s);
            let (fx, fy) = (p_x - u_x * zs, p_y - u_y * zs);
            o_z.simd_le(zs) | (fx * fx + fy * fy).simd_le(a2)
        } else if z_s == 0.0 {
            p2.simd_le(a2)
        } else {
            splat(f64::from_bits(u64::MAX))
        };
        let inv_focal = splat(self.inv_focal);
        let (ui_x, ui_y) = (u_x - p_x * inv_focal, u_y - p_y * inv_focal);
        let blocked_behind = if z_s < 0.0 {
            let depth = splat(-z_s);
            let (bx, by) = (p_x + ui_x * depth, p_y + ui_y * depth);
            (bx * bx + by * by).simd_gt(a2)
        } else {
            zero
        };
        let s_i = splat(self.s_i);
        let (s_x, s_y) = (p_x + ui_x * s_i, p_y + ui_y * s_i);
        let pix_x = splat(self.c_x) - s_x * splat(self.inv_pitch_x);
        let pix_y = splat(self.c_y) - s_y * splat(self.inv_pitch_y);
        let half = splat(-0.5);
        let on_grid = pix_x.simd_ge(half)
            & pix_y.simd_ge(half)
            & pix_x.simd_lt(splat(self.x_max))
            & pix_y.simd_lt(splat(self.y_max));
        let rim = p2.simd_gt(splat(self.lens_r2));
        let rim_code = if z_s > 0.0 {
            passes_front_stop.select(code(ChainStatus::LensRim), code(ChainStatus::CameraMissed))
        } else {
            code(ChainStatus::CameraMissed)
        };
        // The camera's verdict, in `accept`'s order of tests.
        let mut cam = on_grid.select(code(ChainStatus::Landed), code(ChainStatus::OffSensor));
        cam = (!passes_front_stop | blocked_behind).select(code(ChainStatus::Stop), cam);
        cam = rim.select(rim_code, cam);
        cam = cam_missed.select(code(ChainStatus::CameraMissed), cam);
        // The path's verdict before the camera: missed where the segment's `t_lens` is
        // infinite. That is `(lens_z - coz) * (1 / cdz)` where `cdz < 0` and `coz > lens_z`,
        // the same bits as `t` above (`lens_z - coz == -o_z` and `1 / cdz == -inv_neg_dz`,
        // exact negations, and rounding is symmetric), so it is not computed twice.
        let heads_for_lens = cdz.simd_lt(zero) & coz.simd_gt(splat(self.lens_z));
        let mut status =
            (!heads_for_lens | t.simd_eq(inf)).select(code(ChainStatus::PathMissed), cam);
        status = h.absorber.select(code(ChainStatus::MirrorAbsorber), status);
        status = h.back.select(code(ChainStatus::MirrorBack), status);
        status = h.undecided.select(code(ChainStatus::Fallback), status);
        // `Fate::reflected`: ghost unless `m . o >= 0`, with the image offset
        // `o = (pixel - c) pitch` (`Sensor::image_offset_mm`, the same bits).
        let o_x = (pix_x - splat(self.c_x)) * splat(self.pitch_x);
        let o_y = (pix_y - splat(self.c_y)) * splat(self.pitch_y);
        let ghost = front & !(h.px * o_x + h.py * o_y).simd_ge(zero);
        (status, front, ghost, [pix_x, pix_y, s_x, s_y, p_x, p_y])
    }

    /// Traces every ray of `rays` (system frame, heading from the world toward the rig)
    /// through the chain, writing `out[..rays.len()]` (resized to fit).
    ///
    /// On an x86-64 CPU with AVX2 and FMA this runs a copy of the kernel compiled for them
    /// (the binary itself targets baseline x86-64). The results are the same bits: the
    /// operations are the same IEEE-754 ones, and Rust never contracts `a * b + c` into a
    /// fused multiply-add on its own (`crates/trace/tests/batch_equivalence.rs` checks the
    /// copy the test machine runs against the general path, ray by ray).
    pub fn forward(&self, rays: RaySlices<'_>, out: &mut ChainOutput) {
        self.run(Job::Forward(rays, out));
    }

    /// [`Self::forward`] with the copy `isa` (`KernelIsa::Portable`: compiled for the crate's
    /// target, whatever the CPU), or `false` (and nothing written) if this CPU lacks its
    /// instructions (public so that tests and benchmarks can compare the copies).
    pub fn forward_in(&self, isa: KernelIsa, rays: RaySlices<'_>, out: &mut ChainOutput) -> bool {
        self.run_in(isa, Job::Forward(rays, out))
    }

    /// The backward chain of `Camera::pupil_ray` and `katoptra_trace::path::backward_path`
    /// for up to [`BACKWARD_BATCH`] samples (`count`; the other lanes are computed and left
    /// unread): the sensor point, the stop point, the lens crossing and its object-space
    /// ray, the lens rim, the cone, the reflection. For every sample not marked
    /// [`BackwardStatus::Fallback`], bit for bit what the one-sample path computes (same
    /// operations in the same order; `crates/trace/tests/batch_equivalence.rs` checks it
    /// sample by sample through `katoptra_trace::render`). Dispatched like [`Self::forward`].
    pub fn backward(&self, samples: &PupilSamples, out: &mut WorldRays) {
        self.run(Job::Backward(samples, out));
    }

    /// [`Self::backward`] with the copy `isa`, or `false` (and nothing written) if this CPU
    /// lacks its instructions (for tests).
    pub fn backward_in(&self, isa: KernelIsa, samples: &PupilSamples, out: &mut WorldRays) -> bool {
        self.run_in(isa, Job::Backward(samples, out))
    }

    /// Runs `job` with the copy [`KernelIsa::current`] names.
    fn run(&self, job: Job<'_, '_>) {
        let ran = self.run_in(KernelIsa::current(), job);
        debug_assert!(ran, "the current copy is one this CPU runs");
    }

    /// Runs `job` with the copy `isa`; `false` if this CPU lacks its instructions.
    fn run_in(&self, isa: KernelIsa, job: Job<'_, '_>) -> bool {
        match isa {
            KernelIsa::Portable => match job {
                Job::Forward(rays, out) => self.forward_with(Portable, rays, out),
                Job::Backward(samples, out) => self.backward_with(Portable, samples, out),
            },
            #[cfg(target_arch = "x86_64")]
            KernelIsa::Avx2 => {
                let Some(avx2) = Avx2::detect() else {
                    return false;
                };
                // One of the workspace's four `unsafe`s (the others: the `avx` module of
                // `lanes.rs`, `ParryMesh::cast_on` and `cast_many`, and `Cmj::sample_lanes`
                // in katoptra-trace), here and for AVX-512 below: calling a function
                // compiled for CPU features the baseline target lacks.
                #[allow(unsafe_code)]
                // SAFETY: the CPU has AVX2 and FMA: `Avx2::detect` found them just above.
                unsafe {
                    self.run_avx2(avx2, job)
                }
            }
            #[cfg(target_arch = "x86_64")]
            KernelIsa::Avx512 => {
                let Some(avx512) = Avx512::detect() else {
                    return false;
                };
                #[allow(unsafe_code)]
                // SAFETY: the CPU has AVX-512 F and DQ, AVX2 and FMA: `Avx512::detect` found
                // them just above.
                unsafe {
                    self.run_avx512(avx512, job)
                }
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => return false,
        }
        true
    }

    /// [`Self::run`] for CPUs with AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn run_avx2(&self, avx2: Avx2, job: Job<'_, '_>) {
        match job {
            Job::Forward(rays, out) => self.forward_with(avx2, rays, out),
            Job::Backward(samples, out) => self.backward_with(avx2, samples, out),
        }
    }

    /// [`Self::run`] for CPUs with AVX-512 F and DQ.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512dq,avx2,fma")]
    fn run_avx512(&self, avx512: Avx512, job: Job<'_, '_>) {
        match job {
            Job::Forward(rays, out) => self.forward_with(avx512, rays, out),
            Job::Backward(samples, out) => self.backward_with(avx512, samples, out),
        }
    }

    /// Both packets of [`Self::backward`], computing with `isa`.
    #[inline(always)]
    fn backward_with<I: Isa>(&self, isa: I, samples: &PupilSamples, out: &mut WorldRays) {
        for i in (0..BACKWARD_BATCH).step_by(LANES) {
            let lanes = |v: &[f64; BACKWARD_BATCH]| {
                let a: &[f64; LANES] = v[i..i + LANES].try_into().expect("a full packet");
                V::new_in(isa, *a)
            };
            let (status, ray) = self.backward_packet(
                isa,
                [lanes(&samples.pixel_x), lanes(&samples.pixel_y)],
                [lanes(&samples.stop_x), lanes(&samples.stop_y)],
            );
            for (dst, code) in out.status[i..i + LANES].iter_mut().zip(status.to_array()) {
                *dst = BackwardStatus::from_code(code.to_bits() as u8);
            }
            for (dst, v) in [
                &mut out.ox,
                &mut out.oy,
                &mut out.oz,
                &mut out.dx,
                &mut out.dy,
                &mut out.dz,
            ]
            .into_iter()
            .zip(ray)
            {
                dst[i..i + LANES].copy_from_slice(&v.to_array());
            }
        }
    }

    /// One packet of [`Self::backward`]: the status codes (as f64 bits) and the world ray.
    #[inline(always)]
    fn backward_packet<I: Isa>(
        &self,
        isa: I,
        pixel: [V<I>; 2],
        stop_unit: [V<I>; 2],
    ) -> (V<I>, [V<I>; 6]) {
        let splat = |x: f64| V::splat_in(isa, x);
        let code = |s: BackwardStatus| splat(f64::from_bits(u64::from(s as u8)));
        let [pixel_x, pixel_y] = pixel;
        // `Sensor::pixel_to_sensor`.
        let s_x = -(pixel_x - splat(self.c_x)) * splat(self.pitch_x);
        let s_y = -(pixel_y - splat(self.c_y)) * splat(self.pitch_y);
        // `Camera::pupil_ray_from_sensor`: the stop point, then `crossing_through_stop`'s
        // lens crossing `p` and object-space slope `u` (its three stop positions).
        let a = splat(self.stop_a);
        let (q_x, q_y) = (stop_unit[0] * a, stop_unit[1] * a);
        let focal = splat(self.focal);
        let (p_x, p_y, u_x, u_y) = match self.stop_placement {
            StopPlacement::AtLens => {
                let s_i = splat(self.s_i);
                let (ui_x, ui_y) = ((s_x - q_x) / s_i, (s_y - q_y) / s_i);
                (q_x, q_y, ui_x + q_x / focal, ui_y + q_y / focal)
            }
            StopPlacement::Behind { depth, gap } => {
                let (gap, depth) = (splat(gap), splat(depth));
                let (ui_x, ui_y) = ((s_x - q_x) / gap, (s_y - q_y) / gap);
                let (p_x, p_y) = (q_x - ui_x * depth, q_y - ui_y * depth);
                (p_x, p_y, ui_x + p_x / focal, ui_y + p_y / focal)
            }
            StopPlacement::Front { z_s, m, den } => {
                let (m, den, z_s) = (splat(m), splat(den), splat(z_s));
                let (u_x, u_y) = ((s_x - q_x * m) / den, (s_y - q_y * m) / den);
                (q_x + u_x * z_s, q_y + u_y * z_s, u_x, u_y)
            }
            StopPlacement::Conjugate => {
                let stop = code(BackwardStatus::Stop);
                return (stop, [stop; 6]);
            }
        };
        let rim = (p_x * p_x + p_y * p_y).simd_gt(splat(self.lens_r2));
        // `Vec3::new(-u_x, -u_y, 1).normalize()` (nalgebra: the squares summed in order,
        // each component divided by the norm).
        let (mx, my) = (-u_x, -u_y);
        let one = splat(1.0);
        let norm = (mx * mx + my * my + one * one).sqrt();
        let d = [mx / norm, my / norm, one / norm];
        let o = [p_x, p_y, splat(self.lens_z)];
        // `backward_path`: the first segment to the mirror (`t_max` infinite), a front hit
        // reflects, and the reflected ray leaves (the cone cannot be met again).
        let h = self.cone_hit(isa, o, d, one / d[2], splat(f64::INFINITY));
        let [dx, dy, dz] = d;
        let [rx, ry, rz] = reflect(d, &h);
        let front = h.front;
        let ray = [
            front.select(h.px, o[0]),
            front.select(h.py, o[1]),
            front.select(h.pz, o[2]),
            front.select(rx, dx),
            front.select(ry, dy),
            front.select(rz, dz),
        ];
        let mut status = front.select(
            code(BackwardStatus::Reflected),
            code(BackwardStatus::Unreflected),
        );
        status = h
            .absorber
            .select(code(BackwardStatus::MirrorAbsorber), status);
        status = h.back.select(code(BackwardStatus::MirrorBack), status);
        status = h.undecided.select(code(BackwardStatus::Fallback), status);
        status = rim.select(code(BackwardStatus::LensRim), status);
        (status, ray)
    }

    /// The loop of every copy, over packets, computing with `isa`.
    #[inline(always)]
    fn forward_with<I: Isa>(&self, isa: I, rays: RaySlices<'_>, out: &mut ChainOutput) {
        let n = rays.len();
        if out.len() < n {
            out.resize(n);
        }
        let (ox, oy, oz) = (&rays.ox[..n], &rays.oy[..n], &rays.oz[..n]);
        let (dx, dy, dz) = (&rays.dx[..n], &rays.dy[..n], &rays.dz[..n]);
        let status = &mut out.status[..n];
        let reflected = &mut out.reflected[..n];
        let ghost = &mut out.ghost[..n];
        let pixel_x = &mut out.pixel_x[..n];
        let pixel_y = &mut out.pixel_y[..n];
        let sensor_x = &mut out.sensor_x[..n];
        let sensor_y = &mut out.sensor_y[..n];
        let lens_x = &mut out.lens_x[..n];
        let lens_y = &mut out.lens_y[..n];
        // Full packets: whole-vector loads and stores (no per-lane index clamping).
        #[inline(always)]
        fn load<I: Isa>(isa: I, v: &[f64], i: usize) -> V<I> {
            let a: &[f64; LANES] = v[i..i + LANES].try_into().expect("a full packet");
            V::new_in(isa, *a)
        }
        #[inline(always)]
        fn store<I: Isa>(v: &mut [f64], i: usize, x: V<I>) {
            v[i..i + LANES].copy_from_slice(&x.to_array());
        }
        let full = n - n % LANES;
        let mut i = 0;
        while i < full {
            let (st, refl, gh, vals) = self.forward_packet(
                isa,
                [load(isa, ox, i), load(isa, oy, i), load(isa, oz, i)],
                [load(isa, dx, i), load(isa, dy, i), load(isa, dz, i)],
            );
            // Whole-packet byte stores: the codes' low bytes, and each mask's bits spread
            // into bytes by a table (the tail below writes the same bytes lane by lane).
            let st = st.to_array().map(|code| code.to_bits() as u8);
            status[i..i + LANES].copy_from_slice(&st);
            let spread = |mask: V<I>| MASK_BYTES[mask.to_bitmask() as usize].to_le_bytes();
            reflected[i..i + LANES].copy_from_slice(&spread(refl));
            ghost[i..i + LANES].copy_from_slice(&spread(gh));
            let [px, py, sx, sy, lx, ly] = vals;
            store(pixel_x, i, px);
            store(pixel_y, i, py);
            store(sensor_x, i, sx);
            store(sensor_y, i, sy);
            store(lens_x, i, lx);
            store(lens_y, i, ly);
            i += LANES;
        }
        // The tail, padded with copies of the last ray.
        if i < n {
            let idx = |l: usize| (i + l).min(n - 1);
            let load = |v: &[f64]| V::new_in(isa, std::array::from_fn(|l| v[idx(l)]));
            let (st, refl, gh, vals) = self.forward_packet(
                isa,
                [load(ox), load(oy), load(oz)],
                [load(dx), load(dy), load(dz)],
            );
            let st = st.to_array();
            let (refl, gh) = (refl.to_bitmask(), gh.to_bitmask());
            let vals = vals.map(|v| v.to_array());
            for l in 0..n - i {
                let j = i + l;
                status[j] = st[l].to_bits() as u8;
                reflected[j] = ((refl >> l) & 1) as u8;
                ghost[j] = ((gh >> l) & 1) as u8;
                pixel_x[j] = vals[0][l];
                pixel_y[j] = vals[1][l];
                sensor_x[j] = vals[2][l];
                sensor_y[j] = vals[3][l];
                lens_x[j] = vals[4][l];
                lens_y[j] = vals[5][l];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every mask's bytes in `MASK_BYTES` are its bits, lane by lane, as a mask of that
    /// packet's lanes gives them (`to_bitmask`), in every copy the CPU runs.
    #[test]
    fn mask_bytes_spread_each_lane_bit_to_its_byte() {
        for (m, spread) in MASK_BYTES.iter().enumerate() {
            let bytes = spread.to_le_bytes();
            let lanes: [f64; LANES] = std::array::from_fn(|l| {
                if (m >> l) & 1 == 1 {
                    f64::from_bits(u64::MAX)
                } else {
                    0.0
                }
            });
            assert_eq!(Pair::new_in(Portable, lanes).to_bitmask() as usize, m);
            #[cfg(target_arch = "x86_64")]
            if let Some(avx2) = Avx2::detect() {
                assert_eq!(Pair::new_in(avx2, lanes).to_bitmask() as usize, m);
            }
            #[cfg(target_arch = "x86_64")]
            if let Some(avx512) = Avx512::detect() {
                assert_eq!(Pair::new_in(avx512, lanes).to_bitmask() as usize, m);
            }
            for (l, &b) in bytes.iter().enumerate() {
                assert_eq!(
                    u64::from(b),
                    ((m >> l) & 1) as u64,
                    "mask {m:#010b}, lane {l}"
                );
            }
        }
    }

    /// `from_code` lists the variants in the order of their codes, and maps every other byte
    /// to `Fallback`.
    #[test]
    fn status_codes_round_trip() {
        let chain = [
            ChainStatus::Landed,
            ChainStatus::PathMissed,
            ChainStatus::MirrorBack,
            ChainStatus::MirrorAbsorber,
            ChainStatus::CameraMissed,
            ChainStatus::Stop,
            ChainStatus::LensRim,
            ChainStatus::OffSensor,
            ChainStatus::Fallback,
        ];
        for s in chain {
            assert_eq!(ChainStatus::from_code(s as u8), s);
        }
        let backward = [
            BackwardStatus::Reflected,
            BackwardStatus::Unreflected,
            BackwardStatus::MirrorBack,
            BackwardStatus::MirrorAbsorber,
            BackwardStatus::LensRim,
            BackwardStatus::Stop,
            BackwardStatus::Fallback,
        ];
        for s in backward {
            assert_eq!(BackwardStatus::from_code(s as u8), s);
        }
        for code in [9u8, 200, 255] {
            assert_eq!(ChainStatus::from_code(code), ChainStatus::Fallback);
            assert_eq!(BackwardStatus::from_code(code), BackwardStatus::Fallback);
        }
    }
}
