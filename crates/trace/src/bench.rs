//! Fixed, seeded workloads for `katoptra bench` (issue #7) and the criterion benches.
//!
//! The ray bundle mirrors the peer baselines (`shared/peers/cone_mesh.py`, `cpu_peak.c`) so
//! that rays per second mean the same work:
//! - the rig: a cone of half-angle 53.3 deg (apex angle 106.6 deg), 40 mm high, apex at the
//!   origin opening toward +z; a thin-lens camera with its lens centre (and the stop, radius
//!   0.25 mm, at the lens) at the cone tip, f = 6 mm focused at 1 m (s_i = 6000/994 mm), a
//!   square 512 x 512 sensor covering a 33 deg field of view;
//! - the camera rays: `thin_lens_camera_rays` of the peers, a uniform point of the square
//!   image (which fixes a point on the plane in focus, 1 m away) and a uniform point of the
//!   aperture disk, the ray from the aperture point through the focus point;
//! - the forward bundle (what `trace_analytic` and `trace_mesh` trace): the time-reverse of
//!   each camera ray. The camera ray is reflected off the analytic cone once (untimed); the
//!   bundle ray starts 1 m out along the reflected ray and points back at the mirror. Every
//!   bundle ray then does the chain of the issue and of `cpu_peak.c`'s `kernel_chain`: cone
//!   intersection, reflection, the lens-plane crossing with the stop test, thin-lens
//!   refraction and the sensor hit. Almost every ray lands (it retraces a ray that came
//!   from the pupil), so no work is skipped.

use crate::CHUNK_RAYS;
use crate::batch::{ForwardWave, RayBuffer};
use crate::fate::{Fate, PathClass};
use crate::path::forward_fate_handed_back;
use crate::rng::{Stream, chunk_rng};
use katoptra_optics::math::reflect;
use katoptra_optics::mirror::{Cone, MeshMirror, MeshNormals};
use katoptra_optics::packet::{ChainOutput, ChainStatus, ConeChain};
use katoptra_optics::sampling::concentric_disk;
use katoptra_optics::{
    ApertureStop, Camera, Mirror, MirrorGeometry, MirrorShape, Ray, Rig, Sensor, ThinLens, Vec2,
    Vec3,
};
use nalgebra::Isometry3;
use rand::RngExt;
use rayon::prelude::*;

/// Half the cone's apex angle (deg), as the peers.
pub const HALF_ANGLE_DEG: f64 = 53.3;
/// Cone height (mm): 40 mm, base radius 53.6 mm.
pub const CONE_HEIGHT_MM: f64 = 40.0;
/// Full field of view across the square image (deg).
pub const FOV_DEG: f64 = 33.0;
/// Radius of the aperture (stop at the lens, mm): a 6 mm lens at about f/12.
pub const APERTURE_RADIUS_MM: f64 = 0.25;
/// Object distance in focus (mm).
pub const FOCUS_DISTANCE_MM: f64 = 1000.0;
/// Focal length of the thin lens (mm).
pub const FOCAL_LENGTH_MM: f64 = 6.0;
/// Sensor pixels per side.
pub const SENSOR_PX: u32 = 512;
/// How far out along the reflected ray a forward bundle ray starts (mm).
pub const WORLD_START_MM: f64 = 1000.0;
/// Rays in the `trace_analytic` and `trace_mesh` bundles.
pub const BUNDLE_RAYS: usize = 4_000_000;
/// Tessellation of the mesh cone: azimuth x height segments (65,536 triangles).
pub const MESH_SEGMENTS: (u32, u32) = (512, 64);

/// The peers' rig with the analytic cone.
pub fn peer_rig() -> Rig {
    let lens = ThinLens::new(FOCAL_LENGTH_MM, 2.5);
    let s_i = lens.image_distance(FOCUS_DISTANCE_MM);
    let half_width = s_i * (FOV_DEG / 2.0).to_radians().tan();
    let pitch = 2.0 * half_width / SENSOR_PX as f64;
    let sensor = Sensor {
        width_px: SENSOR_PX,
        height_px: SENSOR_PX,
        pitch_x_mm: pitch,
        pitch_y_mm: pitch,
        distance_mm: s_i,
        principal_point_px: Sensor::default_principal_point(SENSOR_PX, SENSOR_PX),
    };
    let stop = ApertureStop {
        radius_mm: APERTURE_RADIUS_MM,
        z_mm: 0.0,
    };
    let camera = Camera::new(lens, stop, sensor, 0.0);
    Rig {
        camera,
        mirror: Mirror::new(
            MirrorGeometry::Analytic(peer_cone()),
            1.0,
            Isometry3::identity(),
        ),
        occluders: Vec::new(),
    }
}

/// The peers' cone as an analytic shape.
pub fn peer_cone() -> MirrorShape {
    MirrorShape::Cone(Cone::new(
        (2.0 * HALF_ANGLE_DEG).to_radians(),
        CONE_HEIGHT_MM,
        0.0,
    ))
}

/// The peers' rig with the cone tessellated `az` x `h` (interpolated normals).
pub fn peer_mesh_rig(az: u32, h: u32) -> Rig {
    let mut rig = peer_rig();
    let shape = peer_cone();
    let mesh = MeshMirror::new(shape.tessellate(az, h), MeshNormals::Interpolated, false)
        .expect("the tessellated cone is a valid mesh");
    rig.mirror = Mirror::new(
        MirrorGeometry::Mesh {
            mesh: std::sync::Arc::new(mesh),
            reference: Some(shape),
        },
        1.0,
        Isometry3::identity(),
    );
    rig
}

/// Camera ray `i` of the peers' thin-lens camera (`cone_mesh.thin_lens_camera_rays`): origin
/// on the aperture disk at the cone tip, through a uniform point of the square image on the
/// plane in focus. Our own random numbers (the distribution, not the sequence, is the
/// peers'); the aperture point is the concentric map of a uniform square point.
fn camera_ray(rng: &mut impl RngExt) -> Ray {
    let t = (FOV_DEG / 2.0).to_radians().tan();
    let img = Vec2::new(
        2.0 * rng.random::<f64>() - 1.0,
        2.0 * rng.random::<f64>() - 1.0,
    );
    let q =
        concentric_disk(Vec2::new(rng.random::<f64>(), rng.random::<f64>())) * APERTURE_RADIUS_MM;
    let origin = Vec3::new(q.x, q.y, 0.0);
    let focus = Vec3::new(
        img.x * t * FOCUS_DISTANCE_MM,
        img.y * t * FOCUS_DISTANCE_MM,
        FOCUS_DISTANCE_MM,
    );
    Ray::new(origin, (focus - origin).normalize())
}

/// The forward bundle (see the module docs): `n` rays, deterministic for `seed` whatever
/// the thread count. Generated in parallel.
pub fn forward_bundle(n: usize, seed: u64) -> RayBuffer {
    let cone = peer_cone();
    let n_chunks = (n as u64).div_ceil(CHUNK_RAYS);
    let parts: Vec<RayBuffer> = (0..n_chunks)
        .into_par_iter()
        .map(|chunk| {
            let mut rng = chunk_rng(seed, Stream::Bench, chunk);
            let start = chunk * CHUNK_RAYS;
            let end = (start + CHUNK_RAYS).min(n as u64);
            let mut part = RayBuffer::with_capacity((end - start) as usize);
            while (part.len() as u64) < end - start {
                let cam = camera_ray(&mut rng);
                let Some(hit) = cone.intersect_local(&cam, f64::INFINITY) else {
                    continue;
                };
                let r = reflect(&cam.dir, &hit.normal);
                part.push(&Ray::new(hit.point + r * WORLD_START_MM, -r));
            }
            part
        })
        .collect();
    let mut all = RayBuffer::with_capacity(n);
    for p in parts {
        all.extend(p);
    }
    all
}

/// What a traced bundle produced: counts per class and the sums of the landing pixels (a
/// checksum that keeps the work from being optimised away and lets two kernels be compared).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ChainSummary {
    pub rays: u64,
    pub landed: u64,
    pub direct: u64,
    pub ghost: u64,
    pub sum_px: f64,
    pub sum_py: f64,
}

impl ChainSummary {
    pub fn merge(&mut self, o: &ChainSummary) {
        self.rays += o.rays;
        self.landed += o.landed;
        self.direct += o.direct;
        self.ghost += o.ghost;
        self.sum_px += o.sum_px;
        self.sum_py += o.sum_py;
    }

    #[inline]
    fn add(&mut self, fate: Fate, pixel: Option<Vec2>) {
        self.rays += 1;
        if let Some(p) = pixel {
            self.landed += 1;
            self.sum_px += p.x;
            self.sum_py += p.y;
            match fate.class() {
                PathClass::Direct => self.direct += 1,
                PathClass::Ghost => self.ghost += 1,
                _ => {}
            }
        }
    }
}

/// Traces rays `range` of the bundle forward through the general path (`forward_fate`:
/// any mirror, pose and occluders), through `wave` (`ForwardWave`: one ray at a time, or a
/// mesh's casts interleaved).
pub fn trace_range_scalar(
    rig: &Rig,
    bundle: &RayBuffer,
    range: std::ops::Range<usize>,
    wave: &mut ForwardWave,
) -> ChainSummary {
    let mut s = ChainSummary::default();
    let start = range.start;
    wave.trace(
        rig,
        range.len(),
        |i| bundle.ray(start + i),
        |_, fate, hit, _| s.add(fate, hit.map(|h| h.pixel)),
    );
    s
}

/// Traces rays `range` of the bundle through the vectorised chain
/// (`katoptra_optics::packet`), rays it hands back through the general path. The landed
/// rays are split into direct and ghost by the chain's `ghost` flags (`Fate::reflected`'s
/// rule, computed in the kernel).
pub fn trace_range_packet(
    rig: &Rig,
    chain: &ConeChain,
    bundle: &RayBuffer,
    range: std::ops::Range<usize>,
    out: &mut ChainOutput,
) -> ChainSummary {
    let rays = bundle.slices_in(range.clone());
    chain.forward(rays, out);
    let n = rays.len();
    let mut s = ChainSummary {
        rays: n as u64,
        ..ChainSummary::default()
    };
    // Zipped slices of one length: no bounds check per ray.
    let landed = out.status[..n]
        .iter()
        .zip(&out.reflected[..n])
        .zip(&out.ghost[..n])
        .zip(out.pixel_x[..n].iter().zip(&out.pixel_y[..n]));
    for (i, (((&status, &refl), &ghost), (&px, &py))) in landed.enumerate() {
        if status == ChainStatus::Landed as u8 {
            s.landed += 1;
            s.sum_px += px;
            s.sum_py += py;
            // Without branches: reflected and ghost are 0 or 1.
            let (refl, ghost) = (u64::from(refl), u64::from(ghost));
            s.ghost += refl & ghost;
            s.direct += refl & (1 - ghost);
        } else if status == ChainStatus::Fallback as u8 {
            let (fate, hit, _) = forward_fate_handed_back(rig, bundle.ray(range.start + i));
            let mut one = ChainSummary::default();
            one.add(fate, hit.map(|h| h.pixel));
            one.rays = 0;
            s.merge(&one);
        }
    }
    s
}

/// Which implementation traces a bundle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    /// The general path, `forward_fate` (any rig; a mesh's casts interleaved across rays by
    /// `ForwardWave`, the same bits).
    Scalar,
    /// The vectorised chain (analytic cone rigs; other rigs fall back to `Scalar`).
    Packet,
}

/// The index ranges of `n` rays in chunks of [`CHUNK_RAYS`], in order, on the current rayon
/// pool.
fn chunks(n: usize) -> impl IndexedParallelIterator<Item = std::ops::Range<usize>> {
    let chunk = CHUNK_RAYS as usize;
    (0..n.div_ceil(chunk))
        .into_par_iter()
        .map(move |c| c * chunk..(c * chunk + chunk).min(n))
}

/// Traces the whole bundle forward in chunks of [`CHUNK_RAYS`] on the current rayon pool,
/// merging in chunk order (the sums do not depend on the thread count). Each worker keeps
/// one output buffer for all its chunks.
pub fn trace_bundle(rig: &Rig, bundle: &RayBuffer, kernel: Kernel) -> ChainSummary {
    let n = bundle.len();
    let chain = match kernel {
        Kernel::Packet => ConeChain::new(rig),
        Kernel::Scalar => None,
    };
    let parts: Vec<ChainSummary> = chunks(n)
        .map_init(
            || (ChainOutput::default(), ForwardWave::default()),
            |(out, wave), range| match &chain {
                Some(chain) => trace_range_packet(rig, chain, bundle, range, out),
                None => trace_range_scalar(rig, bundle, range, wave),
            },
        )
        .collect();
    let mut s = ChainSummary::default();
    for p in &parts {
        s.merge(p);
    }
    s
}

/// The first of the two mirror casts a `trace_mesh` ray needs, alone: each bundle ray's
/// nearest mirror hit (`Mirror::intersect`, no upper bound), in chunks of [`CHUNK_RAYS`] on
/// the current rayon pool, for timing the casts apart. Returns how many rays hit.
pub fn first_casts(rig: &Rig, bundle: &RayBuffer) -> u64 {
    chunks(bundle.len())
        .map(|range| {
            let rays: Vec<Ray> = range.map(|i| bundle.ray(i)).collect();
            let t_max = vec![f64::INFINITY; rays.len()];
            let mut hits = vec![None; rays.len()];
            let mut scratch = katoptra_optics::mirror::MirrorCastScratch::default();
            rig.mirror
                .intersect_many(&rays, &t_max, &mut hits, &mut scratch);
            hits.iter().filter(|h| h.is_some()).count() as u64
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forward_bundle_retraces_the_camera_rays() {
        let rig = peer_rig();
        let bundle = forward_bundle(20_000, 1);
        assert_eq!(bundle.len(), 20_000);
        let s = trace_range_scalar(&rig, &bundle, 0..bundle.len(), &mut ForwardWave::default());
        let chain = ConeChain::new(&rig).unwrap();
        let mut out = ChainOutput::default();
        let p = trace_range_packet(&rig, &chain, &bundle, 0..bundle.len(), &mut out);
        assert_eq!(p, s);
        // Every ray came from the pupil, so nearly all land (a ray from the aperture's rim
        // can fail the stop test by round-off); with the pupil at the tip they are direct
        // or ghost about equally (the rig's physics).
        assert!(s.landed as f64 > 0.95 * s.rays as f64, "{s:?}");
        assert_eq!(s.direct + s.ghost, s.landed);
        assert!(s.direct > s.landed / 4 && s.ghost > s.landed / 4, "{s:?}");
        // The image of a uniform square of focus points covers the sensor about uniformly.
        let mean = Vec2::new(s.sum_px, s.sum_py) / s.landed as f64;
        assert!((mean.x - 255.5).abs() < 5.0 && (mean.y - 255.5).abs() < 5.0);
    }

    /// Every bundle ray is a camera ray that left the cone reversed, so its first cast hits
    /// the mirror, on the analytic cone and on a coarse mesh of it; a ray aimed away from
    /// the rig does not.
    #[test]
    fn first_casts_hit_the_mirror_for_every_bundle_ray() {
        let bundle = forward_bundle(5_000, 2);
        assert_eq!(first_casts(&peer_rig(), &bundle), 5_000);
        assert_eq!(first_casts(&peer_mesh_rig(64, 8), &bundle), 5_000);
        let mut away = RayBuffer::with_capacity(1);
        away.push(&Ray::new(Vec3::new(0.0, 0.0, 100.0), Vec3::z()));
        assert_eq!(first_casts(&peer_rig(), &away), 0);
    }
}
