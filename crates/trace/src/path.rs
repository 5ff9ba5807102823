//! One ray's path through the rig. Forward paths start at a world point and end at the
//! camera (or not); backward paths start on the lens plane and end in the world (or not).
//! Both are one loop ([`walk`]) over the rig's nearest-hit query ([`next_hit`]), differing
//! only in where a segment ends, so every mirror representation and every occluder is
//! treated identically in both directions.

use crate::fate::{BlockReason, Fate};
use katoptra_optics::math::reflect;
use katoptra_optics::{Ray, Rig, SceneHit, SensorHit, SurfaceSide, Vec2};

/// Reflections after which a path is abandoned (counted as missed). Convex mirrors reflect
/// a ray at most once (and are not tested again after it: [`next_hit`]); the bound only
/// matters for concave or meshed surfaces.
pub const MAX_REFLECTIONS: u32 = 8;

/// The segment's nearest hit after `reflections` reflections: mirror and occluders, or only
/// the occluders once a mirror that cannot be met again has reflected the ray (a convex
/// surface, docs/physics.md#mirrors, "One reflection": a second test could only find a
/// round-off root).
#[inline]
fn next_hit(rig: &Rig, ray: &Ray, t_max: f64, reflections: u32) -> Option<SceneHit> {
    if reflections > 0 && rig.mirror.reflects_at_most_once() {
        rig.nearest_occluder_hit(ray, t_max)
    } else {
        rig.nearest_hit(ray, t_max)
    }
}

/// Where a path through mirror and occluders ends, in either direction ([`forward_path`],
/// [`backward_path`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PathEnd {
    /// The ray leaves the mirror and occluders behind: forward, it reaches the lens plane
    /// from the object side; backward, it escapes into the world. `ray` starts at its last
    /// interaction (the path's start or the last mirror point).
    Leaves {
        ray: Ray,
        reflections: u32,
        /// System-frame x and y of the last mirror point (its offset from the axis).
        last_mirror_xy: Vec2,
        throughput: f64,
    },
    Blocked(BlockReason),
    Missed,
}

/// The loop both directions share: follows `ray` (system frame) through mirror reflections
/// until a segment meets nothing before `segment_end` of it (infinity: the segment does not
/// end), is absorbed, or has reflected [`MAX_REFLECTIONS`] times. With `must_reach_end`, a
/// segment without an end that meets nothing is a miss (forward: it never reaches the
/// camera).
#[inline(always)]
fn walk(
    rig: &Rig,
    mut ray: Ray,
    segment_end: impl Fn(&Ray) -> f64,
    must_reach_end: bool,
) -> PathEnd {
    let mut throughput = 1.0;
    let mut reflections = 0;
    let mut last_mirror_xy = Vec2::zeros();
    loop {
        let t_end = segment_end(&ray);
        match next_hit(rig, &ray, t_end, reflections) {
            None if must_reach_end && !t_end.is_finite() => return PathEnd::Missed,
            None => {
                return PathEnd::Leaves {
                    ray,
                    reflections,
                    last_mirror_xy,
                    throughput,
                };
            }
            Some(SceneHit::Occluder { index, .. }) => {
                return PathEnd::Blocked(BlockReason::Occluder(index));
            }
            Some(SceneHit::Mirror(hit)) => match hit.side {
                SurfaceSide::Front => {
                    if reflections == MAX_REFLECTIONS {
                        return PathEnd::Missed;
                    }
                    reflections += 1;
                    throughput *= rig.mirror.reflectance;
                    last_mirror_xy = hit.point.xy();
                    ray = Ray::new(hit.point, reflect(&ray.dir, &hit.normal));
                }
                SurfaceSide::Back => return PathEnd::Blocked(BlockReason::MirrorBack),
                SurfaceSide::Absorber => return PathEnd::Blocked(BlockReason::MirrorAbsorber),
            },
        }
    }
}

/// Traces `ray` (system frame) from a world point until it reaches the lens plane, is
/// absorbed, or leaves the rig (missed).
#[inline]
pub fn forward_path(rig: &Rig, ray: Ray) -> PathEnd {
    let lens_z = rig.camera.lens_z_system;
    // Each segment ends where it crosses the lens plane heading for the camera, the
    // quotient as a product with `1 / d_z` (docs/physics.md#camera, "Arithmetic").
    let t_lens = |ray: &Ray| {
        if ray.dir.z < 0.0 && ray.origin.z > lens_z {
            (lens_z - ray.origin.z) * (1.0 / ray.dir.z)
        } else {
            f64::INFINITY
        }
    };
    walk(rig, ray, t_lens, true)
}

/// The fate of a forward ray, its sensor hit when it lands, and its throughput
/// (product of reflectances).
#[inline]
pub fn forward_fate(rig: &Rig, ray: Ray) -> (Fate, Option<SensorHit>, f64) {
    let end = forward_path(rig, ray);
    match end {
        PathEnd::Leaves {
            ray, throughput, ..
        } => match rig.camera.accept(&ray) {
            Ok(hit) => {
                let fate = end.fate(rig.camera.sensor.image_offset_mm(hit.pixel));
                (fate, Some(hit), throughput)
            }
            Err(reject) => (camera_reject_fate(reject), None, 0.0),
        },
        PathEnd::Blocked(reason) => (Fate::Blocked(reason), None, 0.0),
        PathEnd::Missed => (Fate::Missed, None, 0.0),
    }
}

pub(crate) fn camera_reject_fate(reject: katoptra_optics::CameraReject) -> Fate {
    match reject {
        katoptra_optics::CameraReject::Missed => Fate::Missed,
        katoptra_optics::CameraReject::Stop => Fate::Blocked(BlockReason::Stop),
        katoptra_optics::CameraReject::LensRim => Fate::Blocked(BlockReason::LensRim),
        // The sensor is finite: a ray that lands beside the pixel grid misses it.
        katoptra_optics::CameraReject::OffSensor => Fate::Missed,
    }
}

/// Traces a ray leaving the lens toward the object side (system frame) through mirror and
/// occluders until it escapes into the world or is absorbed.
#[inline]
pub fn backward_path(rig: &Rig, ray: Ray) -> PathEnd {
    walk(rig, ray, |_| f64::INFINITY, false)
}

impl PathEnd {
    /// The fate of the path for a sensor point with image offset `image_offset_mm`
    /// (`Sensor::image_offset_mm`; only its direction matters), for a forward path the
    /// camera accepted or any backward path.
    #[inline]
    pub fn fate(&self, image_offset_mm: Vec2) -> Fate {
        match *self {
            PathEnd::Leaves { reflections: 0, .. } => Fate::Unreflected,
            PathEnd::Leaves { last_mirror_xy, .. } => {
                Fate::reflected(last_mirror_xy, image_offset_mm)
            }
            PathEnd::Blocked(reason) => Fate::Blocked(reason),
            PathEnd::Missed => Fate::Missed,
        }
    }
}
