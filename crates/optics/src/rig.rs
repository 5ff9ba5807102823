//! A rig: the camera, the mirror and the occluders, with the nearest-hit query the tracer
//! uses for every segment of a path.

use crate::camera::Camera;
use crate::math::Ray;
use crate::mirror::{Mirror, MirrorHit};
use crate::occluder::Occluder;

#[derive(Clone, Debug)]
pub struct Rig {
    pub camera: Camera,
    pub mirror: Mirror,
    pub occluders: Vec<Occluder>,
}

/// The first thing a ray segment meets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SceneHit {
    Mirror(MirrorHit),
    Occluder { index: usize, t: f64 },
}

impl SceneHit {
    pub fn t(&self) -> f64 {
        match self {
            SceneHit::Mirror(h) => h.t,
            SceneHit::Occluder { t, .. } => *t,
        }
    }
}

impl Rig {
    /// Nearest hit on the mirror or an occluder with `t` in `(T_EPSILON, t_max)`.
    #[inline]
    pub fn nearest_hit(&self, ray: &Ray, t_max: f64) -> Option<SceneHit> {
        self.nearest_hit_given(ray, t_max, self.mirror.intersect(ray, t_max))
    }

    /// [`Self::nearest_hit`] when the mirror's hit is already known: `mirror_hit` is
    /// `self.mirror.intersect(ray, t_max)` (as `Mirror::intersect_many` gives it).
    #[inline]
    pub fn nearest_hit_given(
        &self,
        ray: &Ray,
        t_max: f64,
        mirror_hit: Option<MirrorHit>,
    ) -> Option<SceneHit> {
        self.nearest_occluder_before(ray, t_max, mirror_hit.map(SceneHit::Mirror))
    }

    /// Nearest hit on an occluder with `t` in `(T_EPSILON, t_max)`: what a segment can meet
    /// after a reflection off a mirror that reflects at most once
    /// ([`Mirror::reflects_at_most_once`]).
    #[inline]
    pub fn nearest_occluder_hit(&self, ray: &Ray, t_max: f64) -> Option<SceneHit> {
        self.nearest_occluder_before(ray, t_max, None)
    }

    /// `best`, or the nearest occluder hit before it (before `t_max` when `best` is `None`).
    #[inline]
    fn nearest_occluder_before(
        &self,
        ray: &Ray,
        t_max: f64,
        mut best: Option<SceneHit>,
    ) -> Option<SceneHit> {
        let mut t_best = best.map_or(t_max, |h| h.t());
        for (index, occ) in self.occluders.iter().enumerate() {
            if let Some(t) = occ.intersect(ray, t_best) {
                t_best = t;
                best = Some(SceneHit::Occluder { index, t });
            }
        }
        best
    }
}
