//! One ray's path through the rig. Forward paths start at a world point and end at the
//! camera (or not); backward paths start on the lens plane and end in the world (or not).
//! Both are one loop ([`walk`]) over the rig's nearest-hit query ([`next_hit`]), differing
//! only in where a segment ends, so every mirror representation and every occluder is
//! treated identically in both directions. [`PathWave`] is the same loop for many paths at
//! once (a mesh's casts interleaved), [`BackwardWave`] puts pupil rays through it.

use crate::fate::{BlockReason, Fate};
use katoptra_optics::math::reflect;
use katoptra_optics::mirror::MirrorCastScratch;
use katoptra_optics::{CameraReject, MirrorHit, Ray, Rig, SceneHit, SensorHit, SurfaceSide, Vec2};

/// Reflections after which a path is abandoned (counted as missed). Convex mirrors reflect
/// a ray at most once (and are not tested again after it: [`next_hit`]); the bound only
/// matters for concave or meshed surfaces.
pub const MAX_REFLECTIONS: u32 = 8;

/// The segment's nearest hit for `walk`'s current segment: mirror and occluders, or only
/// the occluders once a mirror that cannot be met again has reflected the ray (a convex
/// surface, docs/physics.md#mirrors, "One reflection": a second test could only find a
/// round-off root).
#[inline]
fn next_hit(rig: &Rig, walk: &Walk, t_max: f64) -> Option<SceneHit> {
    if walk.tests_mirror(rig) {
        rig.nearest_hit(walk.ray(), t_max)
    } else {
        rig.nearest_occluder_hit(walk.ray(), t_max)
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

/// One path's state in [`walk`]'s loop: the current segment's ray (system frame) and what
/// the path has met so far.
#[derive(Clone, Copy, Debug)]
struct Walk {
    ray: Ray,
    throughput: f64,
    reflections: u32,
    last_mirror_xy: Vec2,
}

impl Walk {
    #[inline]
    fn new(ray: Ray) -> Self {
        Self {
            ray,
            throughput: 1.0,
            reflections: 0,
            last_mirror_xy: Vec2::zeros(),
        }
    }

    /// The current segment.
    #[inline]
    fn ray(&self) -> &Ray {
        &self.ray
    }

    /// Whether the current segment's nearest-hit query includes the mirror ([`next_hit`]):
    /// not after a reflection off a mirror that reflects at most once.
    #[inline]
    fn tests_mirror(&self, rig: &Rig) -> bool {
        self.reflections == 0 || !rig.mirror.reflects_at_most_once()
    }

    /// Takes `hit`, the current segment's nearest hit before `t_end` ([`next_hit`]): the
    /// path's end, or `None` with the next segment set up (a reflection). With
    /// `must_reach_end`, a segment without an end that meets nothing is a miss.
    #[inline(always)]
    fn advance(
        &mut self,
        rig: &Rig,
        hit: Option<SceneHit>,
        t_end: f64,
        must_reach_end: bool,
    ) -> Option<PathEnd> {
        match hit {
            None if must_reach_end && !t_end.is_finite() => Some(PathEnd::Missed),
            None => Some(PathEnd::Leaves {
                ray: self.ray,
                reflections: self.reflections,
                last_mirror_xy: self.last_mirror_xy,
                throughput: self.throughput,
            }),
            Some(SceneHit::Occluder { index, .. }) => {
                Some(PathEnd::Blocked(BlockReason::Occluder(index)))
            }
            Some(SceneHit::Mirror(hit)) => match hit.side {
                SurfaceSide::Front => {
                    if self.reflections == MAX_REFLECTIONS {
                        return Some(PathEnd::Missed);
                    }
                    self.reflections += 1;
                    self.throughput *= rig.mirror.reflectance;
                    self.last_mirror_xy = hit.point.xy();
                    self.ray = Ray::new(hit.point, reflect(&self.ray.dir, &hit.normal));
                    None
                }
                SurfaceSide::Back => Some(PathEnd::Blocked(BlockReason::MirrorBack)),
                SurfaceSide::Absorber => Some(PathEnd::Blocked(BlockReason::MirrorAbsorber)),
            },
        }
    }
}

/// The loop both directions share: follows `ray` (system frame) through mirror reflections
/// until a segment meets nothing before `segment_end` of it (infinity: the segment does not
/// end), is absorbed, or has reflected [`MAX_REFLECTIONS`] times. With `must_reach_end`, a
/// segment without an end that meets nothing is a miss (forward: it never reaches the
/// camera).
#[inline(always)]
fn walk(rig: &Rig, ray: Ray, segment_end: impl Fn(&Ray) -> f64, must_reach_end: bool) -> PathEnd {
    let mut walk = Walk::new(ray);
    loop {
        let t_end = segment_end(walk.ray());
        let hit = next_hit(rig, &walk, t_end);
        if let Some(end) = walk.advance(rig, hit, t_end, must_reach_end) {
            return end;
        }
    }
}

/// [`walk`] for many paths at once: every path still going asks its segment's mirror query
/// in one `Mirror::intersect_many` call, so that on a rig whose mirror casts in batches (a
/// mesh, `Mirror::casts_in_batches`) the casts of different paths interleave (one ray's
/// wait for a BVH node overlaps the others' work); each path then takes its hit by the
/// one-path loop's own rule (`Walk::advance`), so it ends bit for bit where [`walk`] ends
/// it. The buffers are kept between calls.
#[derive(Clone, Debug, Default)]
pub struct PathWave {
    walks: Vec<Walk>,
    ends: Vec<PathEnd>,
    going: Vec<usize>,
    /// The current segments of the paths going that test the mirror, and their ends.
    segments: Vec<Ray>,
    t_end: Vec<f64>,
    hits: Vec<Option<MirrorHit>>,
    scratch: MirrorCastScratch,
}

impl PathWave {
    /// [`forward_path`] of every ray of `rays`, in order.
    pub fn forward_paths(&mut self, rig: &Rig, rays: impl IntoIterator<Item = Ray>) -> &[PathEnd] {
        self.walk(rig, rays, |ray| forward_segment_end(rig, ray), true)
    }

    /// [`backward_path`] of every ray of `rays`, in order.
    pub fn backward_paths(&mut self, rig: &Rig, rays: impl IntoIterator<Item = Ray>) -> &[PathEnd] {
        self.walk(rig, rays, |_| f64::INFINITY, false)
    }

    fn walk(
        &mut self,
        rig: &Rig,
        rays: impl IntoIterator<Item = Ray>,
        segment_end: impl Fn(&Ray) -> f64,
        must_reach_end: bool,
    ) -> &[PathEnd] {
        let Self {
            walks,
            ends,
            going,
            segments,
            t_end,
            hits,
            scratch,
        } = self;
        walks.clear();
        walks.extend(rays.into_iter().map(Walk::new));
        let n = walks.len();
        // Every path ends (a reflection count bound), so every slot is overwritten.
        ends.clear();
        ends.resize(n, PathEnd::Missed);
        going.clear();
        going.extend(0..n);
        while !going.is_empty() {
            segments.clear();
            t_end.clear();
            for w in going
                .iter()
                .map(|&i| &walks[i])
                .filter(|w| w.tests_mirror(rig))
            {
                segments.push(*w.ray());
                t_end.push(segment_end(w.ray()));
            }
            hits.clear();
            hits.resize(segments.len(), None);
            rig.mirror.intersect_many(segments, t_end, hits, scratch);
            // The batch's hits and segment ends, in the order of the paths that asked.
            let mut batch = hits.iter().zip(t_end.iter());
            going.retain(|&i| {
                let w = &mut walks[i];
                // The query `next_hit` makes, the mirror's part from the batch.
                let (hit, t_end) = if w.tests_mirror(rig) {
                    let (mirror_hit, &t_end) = batch.next().expect("one batch entry a path");
                    (rig.nearest_hit_given(w.ray(), t_end, *mirror_hit), t_end)
                } else {
                    let t_end = segment_end(w.ray());
                    (rig.nearest_occluder_hit(w.ray(), t_end), t_end)
                };
                match w.advance(rig, hit, t_end, must_reach_end) {
                    Some(end) => {
                        ends[i] = end;
                        false
                    }
                    None => true,
                }
            });
        }
        ends
    }
}

/// Backward paths of many pupil rays at once (`Camera::pupil_ray`'s results) through a
/// [`PathWave`]: what one [`backward_path`] a ray gives, bit for bit, and faster where the
/// mirror casts in batches (a mesh). The buffers are kept between calls.
#[derive(Clone, Debug, Default)]
pub struct BackwardWave {
    pupil_rays: Vec<Result<Ray, CameraReject>>,
    paths: PathWave,
}

impl BackwardWave {
    /// Calls `f(j, result)` for every pupil ray `j` of `pupil_rays`, in order: the ray and
    /// its [`backward_path`], or the camera's rejection.
    pub fn trace(
        &mut self,
        rig: &Rig,
        pupil_rays: impl IntoIterator<Item = Result<Ray, CameraReject>>,
        mut f: impl FnMut(usize, Result<(Ray, PathEnd), CameraReject>),
    ) {
        let Self {
            pupil_rays: all,
            paths,
        } = self;
        all.clear();
        all.extend(pupil_rays);
        let mut ends = paths
            .backward_paths(rig, all.iter().filter_map(|r| r.ok()))
            .iter();
        for (j, pupil_ray) in all.iter().enumerate() {
            // One end per accepted ray, in order.
            f(
                j,
                pupil_ray.map(|ray| (ray, *ends.next().expect("one end a ray"))),
            );
        }
    }
}

/// Where a forward segment ends: where it crosses the lens plane heading for the camera
/// (infinity: it does not), the quotient as a product with `1 / d_z`
/// (docs/physics.md#camera, "Arithmetic").
#[inline]
fn forward_segment_end(rig: &Rig, ray: &Ray) -> f64 {
    let lens_z = rig.camera.lens_z_system;
    if ray.dir.z < 0.0 && ray.origin.z > lens_z {
        (lens_z - ray.origin.z) * (1.0 / ray.dir.z)
    } else {
        f64::INFINITY
    }
}

/// Traces `ray` (system frame) from a world point until it reaches the lens plane, is
/// absorbed, or leaves the rig (missed).
#[inline]
pub fn forward_path(rig: &Rig, ray: Ray) -> PathEnd {
    walk(rig, ray, |ray| forward_segment_end(rig, ray), true)
}

/// The fate of a forward ray, its sensor hit when it lands, and its throughput
/// (product of reflectances).
#[inline]
pub fn forward_fate(rig: &Rig, ray: Ray) -> (Fate, Option<SensorHit>, f64) {
    forward_fate_of(rig, forward_path(rig, ray))
}

/// [`forward_fate`], kept out of line, for the few rays a fast path hands back
/// (`ChainStatus::Fallback`): inlined into the fast path's loop, the general path's code
/// made that loop 15 % slower (docs/performance.md, "Changes measured").
#[cold]
#[inline(never)]
pub fn forward_fate_handed_back(rig: &Rig, ray: Ray) -> (Fate, Option<SensorHit>, f64) {
    forward_fate(rig, ray)
}

/// [`forward_fate`] of a forward path that ended as `end`: the camera's verdict on it.
#[inline]
pub(crate) fn forward_fate_of(rig: &Rig, end: PathEnd) -> (Fate, Option<SensorHit>, f64) {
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

pub(crate) fn camera_reject_fate(reject: CameraReject) -> Fate {
    match reject {
        CameraReject::Missed => Fate::Missed,
        CameraReject::Stop => Fate::Blocked(BlockReason::Stop),
        CameraReject::LensRim => Fate::Blocked(BlockReason::LensRim),
        // The sensor is finite: a ray that lands beside the pixel grid misses it.
        CameraReject::OffSensor => Fate::Missed,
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
