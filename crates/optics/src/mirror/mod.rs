//! Mirrors: analytic surfaces of revolution and triangle meshes, each intersected in its own
//! local frame (axis +z, viewpoint at the origin) and placed in the system frame by a pose.
//!
//! Every mirror is one-sided: its reflective side is the one that faces the camera (local
//! `n_z < 0`). A hit from behind, on an absorbing face (a cone's truncation or base disk) or
//! exactly at a cone's tip is reported with a [`SurfaceSide`] other than `Front`, and the
//! tracer counts the ray as blocked.

mod cone;
mod mesh;
mod plane;
mod quadric;
mod tessellate;

pub use crate::parry_adapter::MAX_TRIANGLE_FRAGMENTS;
pub use cone::Cone;
pub use mesh::{
    MeshBuildLimit, MeshCastScratch, MeshError, MeshHeapBytes, MeshMirror, MeshNormals,
    check_mesh_build, limit_mesh_builds, mesh_build_peak_bytes,
};
pub use plane::PlaneMirror;
pub use quadric::{Quadric, QuadricKind};
pub use tessellate::TriangleSoup;

use crate::math::{Ray, Vec3};
use nalgebra::Isometry3;

/// Smallest accepted ray parameter (mm for unit directions): one picometre. It keeps a
/// reflected ray from re-hitting the surface it leaves because of round-off, and is far
/// below any length in the model.
pub const T_EPSILON: f64 = 1e-9;

/// Ray travel (mm) beyond which a hit point is refined (see `Mirror::intersect_local`).
const REFINE_DISTANCE_MM: f64 = 1e4;
/// How far before the first estimate the refining solve starts (mm).
const REFINE_BACKOFF_MM: f64 = 1.0;

/// Which kind of surface a ray met.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SurfaceSide {
    /// The reflective side: the ray reflects.
    Front,
    /// The back of the reflective surface: absorbed.
    Back,
    /// An absorbing part of the mirror body (a cone's truncation face or base disk) or the
    /// cone's tip point, where the normal is undefined: absorbed.
    Absorber,
}

/// A ray-mirror intersection in the frame of the query.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MirrorHit {
    pub t: f64,
    pub point: Vec3,
    /// Unit normal on the reflective side (`Front` hits have `normal . dir < 0`).
    pub normal: Vec3,
    pub side: SurfaceSide,
}

/// An analytic mirror surface (local frame).
#[derive(Clone, Debug, PartialEq)]
pub enum MirrorShape {
    Cone(Cone),
    Quadric(Quadric),
    Plane(PlaneMirror),
}

impl MirrorShape {
    #[inline]
    pub fn intersect_local(&self, ray: &Ray, t_max: f64) -> Option<MirrorHit> {
        match self {
            MirrorShape::Cone(c) => c.intersect(ray, t_max),
            MirrorShape::Quadric(q) => q.intersect(ray, t_max),
            MirrorShape::Plane(p) => p.intersect(ray, t_max),
        }
    }

    /// Radial extent `[r_min, r_max]` of the reflective surface (mm).
    pub fn radial_range(&self) -> (f64, f64) {
        match self {
            MirrorShape::Cone(c) => c.radial_range(),
            MirrorShape::Quadric(q) => (0.0, q.rim_radius),
            MirrorShape::Plane(p) => (0.0, p.radius),
        }
    }

    /// The profile `z(r)` with its first two derivatives, for `r` in the radial range.
    pub fn profile(&self, r: f64) -> (f64, f64, f64) {
        match self {
            MirrorShape::Cone(c) => c.profile(r),
            MirrorShape::Quadric(q) => q.profile(r),
            MirrorShape::Plane(p) => (p.distance, 0.0, 0.0),
        }
    }

    /// Principal curvatures (1/mm) at radius `r`: `(meridional, sagittal)` of the surface of
    /// revolution `z = g(r)`, `k_m = g'' / (1 + g'^2)^(3/2)` and `k_s = g' / (r sqrt(1 + g'^2))`
    /// (do Carmo, *Differential Geometry of Curves and Surfaces*, sec. 3-3, example 4).
    /// `None` where undefined (a cone's tip). On the axis of a smooth mirror `k_s = k_m`.
    pub fn principal_curvatures(&self, r: f64) -> Option<(f64, f64)> {
        let (_, g1, g2) = self.profile(r);
        let q = 1.0 + g1 * g1;
        let k_m = g2 / (q * q.sqrt());
        if r == 0.0 {
            return match self {
                MirrorShape::Cone(_) => None,
                _ => Some((k_m, k_m)),
            };
        }
        Some((k_m, g1 / (r * q.sqrt())))
    }

    /// Radius of a sphere about the local origin that contains the surface.
    pub fn bounding_radius(&self) -> f64 {
        let (r0, r1) = self.radial_range();
        let n = 16;
        (0..=n)
            .map(|i| {
                let r = r0 + (r1 - r0) * i as f64 / n as f64;
                let (z, _, _) = self.profile(r);
                (r * r + z * z).sqrt()
            })
            .fold(0.0, f64::max)
    }

    /// True when the reflective surface is convex toward the camera: it lies on the boundary
    /// of a convex solid, and its reflective-side normal points out of that solid. A ray that
    /// reflects off the front of such a surface then never meets the surface again
    /// (docs/physics.md#mirrors, "One reflection"). True for the cone, the paraboloid, the
    /// hyperboloid, the sphere and the plane with the parameters scene files allow (positive
    /// focal length, focal separation and radius); false for the ellipsoid, seen from inside,
    /// and for any other parameters (a false answer only costs a second test).
    pub fn is_convex_toward_camera(&self) -> bool {
        match self {
            MirrorShape::Cone(_) | MirrorShape::Plane(_) => true,
            MirrorShape::Quadric(q) => match q.kind {
                QuadricKind::Paraboloid { focal_length } => focal_length > 0.0,
                QuadricKind::Hyperboloid { k, c } => k > 2.0 && c > 0.0,
                QuadricKind::Sphere { radius, .. } => radius > 0.0,
                QuadricKind::Ellipsoid { .. } => false,
            },
        }
    }

    /// True when the local point lies inside the solid body of the mirror (only a cone is a
    /// solid; shells have no inside).
    pub fn contains_local(&self, p: &Vec3) -> bool {
        match self {
            MirrorShape::Cone(c) => c.contains(p),
            _ => false,
        }
    }
}

/// How a mirror's surface is represented.
#[derive(Clone, Debug)]
pub enum MirrorGeometry {
    Analytic(MirrorShape),
    /// A triangle mesh; `reference` is the analytic surface it was tessellated from, if any
    /// (used to measure mesh error and for diagrams). The mesh is shared: cloning a rig does
    /// not copy its BVH, and scene loads may share one build (`katoptra_scene::MeshCache`).
    Mesh {
        mesh: std::sync::Arc<MeshMirror>,
        reference: Option<MirrorShape>,
    },
}

/// Buffers [`Mirror::intersect_many`] reuses between calls.
#[derive(Clone, Debug, Default)]
pub struct MirrorCastScratch {
    local: Vec<Ray>,
    near: Vec<Ray>,
    near_t_max: Vec<f64>,
    /// The hit each refinement is for, and its `back`.
    near_of: Vec<(usize, f64)>,
    refined: Vec<Option<MirrorHit>>,
    mesh: MeshCastScratch,
}

/// A mirror placed in the system frame.
#[derive(Clone, Debug)]
pub struct Mirror {
    pub geometry: MirrorGeometry,
    /// Fraction of the incident flux reflected, in [0, 1].
    pub reflectance: f64,
    pub system_from_mirror: Isometry3<f64>,
    mirror_from_system: Isometry3<f64>,
    identity_pose: bool,
    bounding_radius: f64,
}

impl Mirror {
    pub fn new(
        geometry: MirrorGeometry,
        reflectance: f64,
        system_from_mirror: Isometry3<f64>,
    ) -> Self {
        let identity_pose = system_from_mirror == Isometry3::identity();
        let bounding_radius = match &geometry {
            MirrorGeometry::Analytic(s) => s.bounding_radius(),
            MirrorGeometry::Mesh { mesh, .. } => mesh.bounding_radius(),
        };
        Self {
            geometry,
            reflectance,
            mirror_from_system: system_from_mirror.inverse(),
            system_from_mirror,
            identity_pose,
            bounding_radius,
        }
    }

    /// True when no ray can reflect off this mirror twice: an analytic surface convex toward
    /// the camera ([`MirrorShape::is_convex_toward_camera`]). A mesh can re-hit itself (its
    /// interpolated normals are not the facets' normals), so the tracer tests it again.
    #[inline]
    pub fn reflects_at_most_once(&self) -> bool {
        match &self.geometry {
            MirrorGeometry::Analytic(s) => s.is_convex_toward_camera(),
            MirrorGeometry::Mesh { .. } => false,
        }
    }

    /// True when [`Self::intersect_many`] is faster than one [`Self::intersect`] a ray: a
    /// mesh, whose casts it interleaves.
    #[inline]
    pub fn casts_in_batches(&self) -> bool {
        matches!(self.geometry, MirrorGeometry::Mesh { .. })
    }

    /// The analytic surface, or the one a mesh was tessellated from.
    pub fn reference_shape(&self) -> Option<&MirrorShape> {
        match &self.geometry {
            MirrorGeometry::Analytic(s) => Some(s),
            MirrorGeometry::Mesh { reference, .. } => reference.as_ref(),
        }
    }

    /// Nearest intersection with `t` in `(T_EPSILON, t_max)`, in the system frame.
    #[inline]
    pub fn intersect(&self, ray: &Ray, t_max: f64) -> Option<MirrorHit> {
        if self.identity_pose {
            return self.intersect_local(ray, t_max);
        }
        let hit = self.intersect_local(&self.local_ray(ray), t_max)?;
        Some(self.system_hit(hit))
    }

    /// [`Self::intersect`] of ray `i` of `rays` with its `t_max[i]` into `hits[i]`, for every
    /// `i`: the same hits, a mesh's casts interleaved ([`MeshMirror::intersect_many`]).
    /// `scratch` is reused between calls.
    pub fn intersect_many(
        &self,
        rays: &[Ray],
        t_max: &[f64],
        hits: &mut [Option<MirrorHit>],
        scratch: &mut MirrorCastScratch,
    ) {
        assert!(rays.len() == t_max.len() && rays.len() == hits.len());
        let MirrorGeometry::Mesh { mesh, .. } = &self.geometry else {
            for ((ray, &t_max), hit) in rays.iter().zip(t_max).zip(hits.iter_mut()) {
                *hit = self.intersect(ray, t_max);
            }
            return;
        };
        let local = if self.identity_pose {
            rays
        } else {
            scratch.local.clear();
            scratch.local.extend(rays.iter().map(|r| self.local_ray(r)));
            &scratch.local[..]
        };
        mesh.intersect_many(local, t_max, hits, &mut scratch.mesh);
        // The refinements (`Self::intersect_local`'s), batched too.
        let MirrorCastScratch {
            near,
            near_t_max,
            near_of,
            refined,
            mesh: mesh_scratch,
            ..
        } = scratch;
        near.clear();
        near_t_max.clear();
        near_of.clear();
        for (i, (ray, hit)) in local.iter().zip(hits.iter()).enumerate() {
            if let Some((ray, back)) = hit.as_ref().and_then(|h| Self::refinement(ray, h)) {
                near.push(ray);
                near_t_max.push(2.0 * back);
                near_of.push((i, back));
            }
        }
        refined.clear();
        refined.resize(near.len(), None);
        mesh.intersect_many(near, near_t_max, refined, mesh_scratch);
        for (&(i, back), refined) in near_of.iter().zip(refined.iter()) {
            if let (Some(hit), Some(refined)) = (&mut hits[i], refined) {
                *hit = Self::refined(hit, back, *refined);
            }
        }
        if !self.identity_pose {
            for hit in hits.iter_mut() {
                *hit = hit.map(|h| self.system_hit(h));
            }
        }
    }

    /// A system-frame ray in the mirror's local frame.
    #[inline]
    fn local_ray(&self, ray: &Ray) -> Ray {
        Ray::new(
            self.mirror_from_system
                .transform_point(&ray.origin.into())
                .coords,
            self.mirror_from_system.transform_vector(&ray.dir),
        )
    }

    /// A local-frame hit in the system frame.
    #[inline]
    fn system_hit(&self, hit: MirrorHit) -> MirrorHit {
        MirrorHit {
            t: hit.t,
            point: self
                .system_from_mirror
                .transform_point(&hit.point.into())
                .coords,
            normal: self.system_from_mirror.transform_vector(&hit.normal),
            side: hit.side,
        }
    }

    #[inline]
    fn intersect_local(&self, ray: &Ray, t_max: f64) -> Option<MirrorHit> {
        let hit = self.intersect_geometry(ray, t_max)?;
        if let Some((near, back)) = Self::refinement(ray, &hit)
            && let Some(refined) = self.intersect_geometry(&near, 2.0 * back)
        {
            return Some(Self::refined(&hit, back, refined));
        }
        Some(hit)
    }

    /// Where the hit of a ray from far away is re-solved: the ray from `back` before the
    /// hit, to be cast up to `2 back`, or `None` for a ray from nearby. A ray from far away
    /// (a world point metres off) computes its hit point with an absolute error of the
    /// order of ulp(t |d|), up to 1e-8 mm at 100 km, enough for the reflected ray to
    /// "re-hit" the surface it leaves. Re-solving from a point REFINE_BACKOFF_MM before the
    /// hit puts the point on the surface to round-off of the mirror's own scale.
    #[inline(always)]
    fn refinement(ray: &Ray, hit: &MirrorHit) -> Option<(Ray, f64)> {
        let travel = hit.t * ray.dir.norm();
        (travel > REFINE_DISTANCE_MM).then(|| {
            let back = REFINE_BACKOFF_MM / ray.dir.norm();
            (Ray::new(ray.at(hit.t - back), ray.dir), back)
        })
    }

    /// `hit` after its [`Self::refinement`] from `back` before it found `refined`.
    #[inline(always)]
    fn refined(hit: &MirrorHit, back: f64, refined: MirrorHit) -> MirrorHit {
        MirrorHit {
            t: hit.t - back + refined.t,
            ..refined
        }
    }

    #[inline]
    fn intersect_geometry(&self, ray: &Ray, t_max: f64) -> Option<MirrorHit> {
        match &self.geometry {
            MirrorGeometry::Analytic(s) => s.intersect_local(ray, t_max),
            MirrorGeometry::Mesh { mesh, .. } => mesh.intersect(ray, t_max),
        }
    }

    /// Centre and radius of a sphere (system frame) containing the mirror.
    pub fn bounding_sphere(&self) -> (Vec3, f64) {
        (
            self.system_from_mirror.translation.vector,
            self.bounding_radius,
        )
    }

    /// True when a system-frame point lies inside the mirror's solid body.
    pub fn contains(&self, p_system: &Vec3) -> bool {
        let p = self
            .mirror_from_system
            .transform_point(&(*p_system).into())
            .coords;
        match &self.geometry {
            MirrorGeometry::Analytic(s) => s.contains_local(&p),
            MirrorGeometry::Mesh { reference, .. } => {
                reference.as_ref().is_some_and(|s| s.contains_local(&p))
            }
        }
    }

    /// A system-frame point expressed in the mirror's local frame.
    pub fn to_local(&self, p_system: &Vec3) -> Vec3 {
        self.mirror_from_system
            .transform_point(&(*p_system).into())
            .coords
    }
}
