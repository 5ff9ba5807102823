//! Backward bundles: what one sensor point sees. Rays from the point through the entrance
//! pupil (uniform over its area: uniform over the stop, which the lens images onto the
//! pupil with one magnification), back through the lens toward the conjugate object point,
//! to the mirror and out into the world.

use crate::CHUNK_RAYS;
use crate::fate::{Fate, FateCounts};
use crate::path::{BackwardWave, PathEnd, backward_path, camera_reject_fate};
use crate::rng::{Stream, chunk_rng};
use katoptra_optics::sampling::concentric_disk;
use katoptra_optics::{CameraReject, Ray, Rig, Vec2};
use rand::RngExt;
use rayon::prelude::*;

/// One backward ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FootprintSample {
    pub fate: Fate,
    /// The ray as it leaves the rig (system frame; meaningful for direct, ghost and
    /// unreflected fates), its throughput (product of reflectances) otherwise 0.
    pub world_ray: Ray,
    pub throughput: f64,
}

impl FootprintSample {
    /// A sample without a ray (an axial unit ray at the origin, throughput 0): what a
    /// rejected sample carries besides its fate, and what a slot holds until its ray is
    /// traced.
    const NO_RAY: FootprintSample = FootprintSample {
        fate: Fate::Missed,
        world_ray: Ray {
            origin: katoptra_optics::Vec3::new(0.0, 0.0, 0.0),
            dir: katoptra_optics::Vec3::new(0.0, 0.0, 1.0),
        },
        throughput: 0.0,
    };
}

/// A footprint's result; `FootprintTrace::default()` is a trace of no rays, to be filled by
/// [`trace_footprint_into`].
#[derive(Clone, Debug, Default)]
pub struct FootprintTrace {
    pub pixel: Vec2,
    /// Image azimuth of the sensor point (radians).
    pub image_azimuth: f64,
    pub rays_traced: u64,
    pub counts: FateCounts,
    pub samples: Vec<FootprintSample>,
}

/// The largest pixel coordinate (either axis, px) a footprint is traced from: the sensor's
/// grid is at most 65535 px a side, and 1e9 px is thousands of sensor widths beyond it, where
/// a pupil ray runs within about 1e-6 rad of the lens plane for the prototype's pitch and
/// sensor distance. The limit keeps far from where `f64` fails: from about 1e154 mm off the
/// axis the squared length of a ray's direction overflows and the direction is NaN (with the
/// prototype's 0.011 mm pitch, `footprint --pixel 1e160,3` printed NaN elevations).
pub const MAX_PIXEL_COORDINATE_PX: f64 = 1e9;

/// Traces one backward ray for a stop sample `stop_unit` in the unit disk; the pixel's
/// image offset `image_offset_mm` (`Sensor::image_offset_mm`) decides direct or ghost.
#[inline]
pub fn trace_pupil_sample(
    rig: &Rig,
    pixel: Vec2,
    stop_unit: Vec2,
    image_offset_mm: Vec2,
) -> FootprintSample {
    match rig.camera.pupil_ray(pixel, stop_unit) {
        Ok(ray) => traced_sample(ray, backward_path(rig, ray), image_offset_mm),
        Err(reject) => rejected_sample(reject),
    }
}

/// The sample of the pupil ray `ray` whose backward path ended as `end`.
#[inline]
fn traced_sample(ray: Ray, end: PathEnd, image_offset_mm: Vec2) -> FootprintSample {
    let fate = end.fate(image_offset_mm);
    match end {
        PathEnd::Leaves {
            ray, throughput, ..
        } => FootprintSample {
            fate,
            world_ray: ray,
            throughput,
        },
        _ => FootprintSample {
            fate,
            world_ray: ray,
            throughput: 0.0,
        },
    }
}

/// The sample of a pupil ray the camera rejects.
#[inline]
fn rejected_sample(reject: CameraReject) -> FootprintSample {
    FootprintSample {
        fate: camera_reject_fate(reject),
        ..FootprintSample::NO_RAY
    }
}

/// Pupil samples a footprint chunk traces together on a rig whose mirror casts in batches
/// ([`BackwardWave`]): enough for the interleaved casts to fill their streams, few enough
/// for the paths' state to stay in the L1 cache.
const WAVE_SAMPLES: usize = 64;

/// Traces `rays` backward rays from a (fractional) pixel position, uniform over the pupil.
pub fn trace_footprint(rig: &Rig, pixel: Vec2, rays: u64, seed: u64) -> FootprintTrace {
    let mut trace = FootprintTrace::default();
    trace_footprint_into(rig, pixel, rays, seed, &mut trace);
    trace
}

/// [`trace_footprint`] into an existing trace, reusing its sample buffer: the same result,
/// bit for bit, whatever `out` held before. A caller tracing many pixels (or a benchmark
/// repeating one) keeps one buffer, whose pages are then faulted in once: a fresh 4-million-
/// ray trace is 300 MB, and the operating system's page faults took a fifth of its CPU time
/// and did not scale with the threads (docs/performance.md, footprint).
pub fn trace_footprint_into(
    rig: &Rig,
    pixel: Vec2,
    rays: u64,
    seed: u64,
    out: &mut FootprintTrace,
) {
    let image_azimuth = rig.camera.sensor.image_azimuth(pixel);
    let image_offset_mm = rig.camera.sensor.image_offset_mm(pixel);
    // The chunks write their samples in place, into a vector filled in parallel: gathering
    // per-chunk vectors afterwards copied every sample (and faulted the result's pages in)
    // on one thread, which limited the thread scaling (docs/performance.md). Every slot is
    // overwritten below, so a buffer of the right length is used as it is; otherwise it is
    // refilled with placeholders in parallel (in its own allocation when that is large
    // enough).
    let samples = &mut out.samples;
    if samples.len() != rays as usize {
        rayon::iter::repeat_n(FootprintSample::NO_RAY, rays as usize).collect_into_vec(samples);
    }
    let chunk_counts: Vec<FateCounts> = samples
        .par_chunks_mut(CHUNK_RAYS as usize)
        .enumerate()
        // Each worker keeps one wave's buffers for all its chunks (the results do not
        // depend on which chunks share them).
        .map_init(BackwardWave::default, |wave, (chunk, out)| {
            let mut rng = chunk_rng(seed, Stream::Footprint, chunk as u64);
            let mut counts = FateCounts::default();
            if rig.mirror.casts_in_batches() {
                trace_in_waves(rig, pixel, image_offset_mm, &mut rng, wave, out);
                for slot in out.iter() {
                    counts.add(slot.fate, slot.throughput);
                }
            } else {
                // The stop sample drawn here, as `trace_in_waves` draws it: through a helper
                // shared by the two (or a closure) this loop ran 7 % slower (paired runs,
                // docs/performance.md, Changes measured).
                for slot in out {
                    let q = concentric_disk(Vec2::new(rng.random::<f64>(), rng.random::<f64>()));
                    *slot = trace_pupil_sample(rig, pixel, q, image_offset_mm);
                    counts.add(slot.fate, slot.throughput);
                }
            }
            counts
        })
        .collect();
    let mut counts = FateCounts::default();
    for c in &chunk_counts {
        counts.merge(c);
    }
    out.pixel = pixel;
    out.image_azimuth = image_azimuth;
    out.rays_traced = rays;
    out.counts = counts;
}

/// Fills `out` as the one-sample loop of [`trace_footprint_into`] does, the same stop samples
/// from `rng` in the same order, their paths traced [`WAVE_SAMPLES`] at a time through
/// `wave` (a rig whose mirror casts in batches).
fn trace_in_waves(
    rig: &Rig,
    pixel: Vec2,
    image_offset_mm: Vec2,
    rng: &mut impl RngExt,
    wave: &mut BackwardWave,
    out: &mut [FootprintSample],
) {
    let mut stops = [Vec2::zeros(); WAVE_SAMPLES];
    for block in out.chunks_mut(WAVE_SAMPLES) {
        let stops = &mut stops[..block.len()];
        stops.fill_with(|| concentric_disk(Vec2::new(rng.random::<f64>(), rng.random::<f64>())));
        let pupil_rays = stops.iter().map(|&q| rig.camera.pupil_ray(pixel, q));
        wave.trace(rig, pupil_rays, |j, traced| {
            block[j] = match traced {
                Ok((ray, end)) => traced_sample(ray, end, image_offset_mm),
                Err(reject) => rejected_sample(reject),
            };
        });
    }
}
