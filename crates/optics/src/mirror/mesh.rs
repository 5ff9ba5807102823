//! Mesh mirrors: a triangle mesh in the mirror's local frame, ray-cast with parry3d-f64's
//! BVH (through `crate::parry_adapter`), with flat or barycentric-interpolated normals.

use super::{MirrorHit, SurfaceSide, T_EPSILON, TriangleSoup};
use crate::math::{Ray, Vec3};
use crate::parry_adapter::{BUILD_BYTES_PER_LEAF, CastRay, ParryMesh, fragment_count};
use std::sync::{Condvar, Mutex, MutexGuard, OnceLock, PoisonError};

/// Offset (mm) at which mesh ray casts start; see `MeshMirror::intersect`.
const MESH_T_OFFSET: f64 = 1e-7;

/// Which normal the reflection uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MeshNormals {
    /// The triangle's geometric normal.
    Flat,
    /// Barycentric interpolation of the vertex normals (Phong shading normals).
    Interpolated,
}

/// Heap bytes of a [`MeshMirror`] ([`MeshMirror::heap_bytes`]), by part.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MeshHeapBytes {
    /// The mirror's own vertices, vertex normals and triangle indices (for the normals).
    pub mesh_buffers: usize,
    /// parry's `TriMesh`: its copy of the vertices and indices and its per-triangle BVH
    /// (the `--stock-bvh` benchmark's tree); 0 until [`MeshMirror::set_stock_bvh`] or a
    /// cast through it builds it.
    pub parry_trimesh: usize,
    /// The fragment BVH's 4-wide nodes (128 bytes each), which every cast traverses.
    pub fragment_bvh: usize,
    /// One ray-test record (a vertex and two edges, 72 bytes) per triangle.
    pub triangle_records: usize,
}

impl MeshHeapBytes {
    pub fn total(&self) -> usize {
        self.mesh_buffers + self.parry_trimesh + self.fragment_bvh + self.triangle_records
    }
}

#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MeshError {
    #[error("the mesh has no triangles")]
    Empty,
    #[error("vertex {index} is not finite: ({x}, {y}, {z})")]
    NonFiniteVertex {
        index: usize,
        x: f64,
        y: f64,
        z: f64,
    },
    #[error(
        "triangle {triangle} refers to vertex {index}, but there are only {n_vertices} vertices"
    )]
    IndexOutOfRange {
        triangle: usize,
        index: u32,
        n_vertices: usize,
    },
    #[error("every one of the {0} triangles is degenerate (zero area)")]
    AllDegenerate(usize),
    #[error("the mesh has {normals} normals for {vertices} vertices")]
    NormalCount { normals: usize, vertices: usize },
    #[error("the BVH could not be built: {0}")]
    Bvh(String),
    #[error(
        "building its BVH needs about {:.1} GB of memory ({triangles} triangles cut into {leaves} BVH leaves, {BUILD_BYTES_PER_LEAF} bytes a leaf at the build's peak), more than {limit}",
        *bytes as f64 / 1e9
    )]
    TooLarge {
        triangles: usize,
        leaves: usize,
        bytes: u64,
        limit: String,
    },
}

/// The memory a mesh's BVH build may take ([`limit_mesh_builds`]): its bytes, and its name
/// for a message ("the 4.0 GB address-space limit (ulimit -v)").
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MeshBuildLimit {
    pub bytes: u64,
    pub name: String,
}

static BUILD_LIMIT: OnceLock<MeshBuildLimit> = OnceLock::new();

/// Sets, once for the process, the memory any [`MeshMirror::new`] may take to build its
/// BVH: a mesh whose build would need more (`leaves x BUILD_BYTES_PER_LEAF`, counted before
/// anything of its size is allocated) is [`MeshError::TooLarge`] instead of an allocation
/// failure that aborts the process. Builds running at once (on several threads) share it:
/// each waits until its estimate fits beside those of the builds already running. The
/// command line sets it from the machine's memory; a library user who does not is
/// unlimited. `false` (and no change) when it was set before.
pub fn limit_mesh_builds(limit: MeshBuildLimit) -> bool {
    BUILD_LIMIT.set(limit).is_ok()
}

/// The peak memory (bytes) building the BVH of a mesh of `leaves` fragments takes, about.
pub fn mesh_build_peak_bytes(leaves: usize) -> u64 {
    (leaves as u64).saturating_mul(BUILD_BYTES_PER_LEAF)
}

/// [`MeshError::TooLarge`] when building the BVH of the triangles `indices` of `vertices`
/// (every index below `vertices.len()`) would take more than the process's
/// [`limit_mesh_builds`]; its leaves are counted only when a limit is set (a full counting
/// pass, a few per cent of the build's time). For a caller that wants to know before it
/// builds (`katoptra bench --mesh-segments`); [`MeshMirror::new`] checks it too.
pub fn check_mesh_build(vertices: &[Vec3], indices: &[[u32; 3]]) -> Result<(), MeshError> {
    build_bytes(vertices, indices).map(|_| ())
}

/// The limit and the build's estimated peak bytes, or `None` when no limit is set; the
/// error when the build would exceed the limit.
fn build_bytes(
    vertices: &[Vec3],
    indices: &[[u32; 3]],
) -> Result<Option<(&'static MeshBuildLimit, u64)>, MeshError> {
    let Some(limit) = BUILD_LIMIT.get() else {
        return Ok(None);
    };
    let leaves = fragment_count(vertices, indices);
    let bytes = mesh_build_peak_bytes(leaves);
    if bytes > limit.bytes {
        return Err(MeshError::TooLarge {
            triangles: indices.len(),
            leaves,
            bytes,
            limit: limit.name.clone(),
        });
    }
    Ok(Some((limit, bytes)))
}

/// The estimated peak bytes of the BVH builds running now, each of which fits the limit on
/// its own: a build waits until its estimate fits beside theirs, so that builds on several
/// threads (a sweep that varies the mesh) together stay within the limit too.
static BUILDS_RUNNING: (Mutex<u64>, Condvar) = (Mutex::new(0), Condvar::new());

/// A running build's share of [`BUILDS_RUNNING`], given back when it is dropped.
struct BuildReservation(u64);

impl BuildReservation {
    fn running() -> MutexGuard<'static, u64> {
        // The count is a plain number, consistent whatever panicked while it was held.
        BUILDS_RUNNING
            .0
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
    }

    /// Waits until `bytes` fit beside the builds running now within `limit` bytes (or none
    /// is running), then holds them.
    fn take(bytes: u64, limit: u64) -> Self {
        let mut running = Self::running();
        while *running > 0 && running.saturating_add(bytes) > limit {
            running = BUILDS_RUNNING
                .1
                .wait(running)
                .unwrap_or_else(PoisonError::into_inner);
        }
        *running += bytes;
        Self(bytes)
    }
}

impl Drop for BuildReservation {
    fn drop(&mut self) {
        *Self::running() -= self.0;
        BUILDS_RUNNING.1.notify_all();
    }
}

/// Buffers [`MeshMirror::intersect_many`] reuses between calls, so that a batch of casts
/// allocates nothing once they have grown to the batch's size.
#[derive(Clone, Debug, Default)]
pub struct MeshCastScratch {
    casts: Vec<CastRay>,
    found: Vec<Option<(f64, u32)>>,
    t0: Vec<f64>,
}

#[derive(Clone, Debug)]
pub struct MeshMirror {
    parry: ParryMesh,
    vertices: Vec<Vec3>,
    vertex_normals: Vec<Vec3>,
    indices: Vec<[u32; 3]>,
    normals: MeshNormals,
    /// Triangles dropped at construction because their area was zero.
    pub degenerate_triangles: usize,
    /// Mean z component of the triangles' geometric normals, area-weighted: negative when the
    /// reflective side faces the camera as it should.
    pub mean_normal_z: f64,
    bounding_radius: f64,
    /// Cast through the `TriMesh`'s own BVH instead of the fragment BVH (benchmarks).
    stock_bvh: bool,
}

impl MeshMirror {
    /// Builds a mesh mirror. Degenerate triangles are dropped and counted. Missing vertex
    /// normals are computed as area-weighted averages of the adjacent face normals.
    /// `flip` reverses the winding (and the given normals): the other side reflects.
    pub fn new(soup: TriangleSoup, normals: MeshNormals, flip: bool) -> Result<Self, MeshError> {
        let TriangleSoup {
            vertices,
            normals: mut vertex_normals,
            mut indices,
        } = soup;
        if indices.is_empty() {
            return Err(MeshError::Empty);
        }
        for (index, v) in vertices.iter().enumerate() {
            if !v.iter().all(|c| c.is_finite()) {
                return Err(MeshError::NonFiniteVertex {
                    index,
                    x: v.x,
                    y: v.y,
                    z: v.z,
                });
            }
        }
        for (triangle, tri) in indices.iter().enumerate() {
            for &index in tri {
                if index as usize >= vertices.len() {
                    return Err(MeshError::IndexOutOfRange {
                        triangle,
                        index,
                        n_vertices: vertices.len(),
                    });
                }
            }
        }
        if !vertex_normals.is_empty() && vertex_normals.len() != vertices.len() {
            return Err(MeshError::NormalCount {
                normals: vertex_normals.len(),
                vertices: vertices.len(),
            });
        }
        let scale = vertices
            .iter()
            .map(|v| v.norm())
            .fold(0.0, f64::max)
            .max(1e-300);
        let n_before = indices.len();
        indices.retain(|t| {
            let [a, b, c] = t.map(|k| vertices[k as usize]);
            (b - a).cross(&(c - a)).norm() > 1e-14 * scale * scale
        });
        let degenerate_triangles = n_before - indices.len();
        if indices.is_empty() {
            return Err(MeshError::AllDegenerate(n_before));
        }
        if flip {
            for t in &mut indices {
                t.swap(1, 2);
            }
            for n in &mut vertex_normals {
                *n = -*n;
            }
        }
        let mut area_nz = 0.0;
        let mut area = 0.0;
        let mut accumulated = vec![Vec3::zeros(); vertices.len()];
        for t in &indices {
            let [a, b, c] = t.map(|k| vertices[k as usize]);
            let ng2 = (b - a).cross(&(c - a));
            area_nz += ng2.z;
            area += ng2.norm();
            for &k in t {
                accumulated[k as usize] += ng2;
            }
        }
        if vertex_normals.is_empty() {
            vertex_normals = accumulated
                .into_iter()
                .map(|n| {
                    if n.norm() > 0.0 {
                        n.normalize()
                    } else {
                        -Vec3::z()
                    }
                })
                .collect();
        } else {
            for n in &mut vertex_normals {
                let len = n.norm();
                *n = if len > 0.0 && len.is_finite() {
                    *n / len
                } else {
                    -Vec3::z()
                };
            }
        }
        // Refused before anything of the build's size is allocated, or held within the
        // limit with the builds running beside it until this one is done.
        let reservation = build_bytes(&vertices, &indices)?
            .map(|(limit, bytes)| BuildReservation::take(bytes, limit.bytes));
        let parry = ParryMesh::new(&vertices, &indices).map_err(MeshError::Bvh)?;
        drop(reservation);
        Ok(Self {
            parry,
            bounding_radius: scale,
            vertices,
            vertex_normals,
            indices,
            normals,
            degenerate_triangles,
            mean_normal_z: area_nz / area,
            stock_bvh: false,
        })
    }

    /// Ray casts through parry's own per-triangle BVH (`true`) or the fragment BVH (the
    /// default, `false`; see `parry_adapter`). Both find the same hits; for benchmarks.
    /// parry's tree is built here if it was not yet, so that no cast waits for it.
    pub fn set_stock_bvh(&mut self, stock: bool) {
        self.stock_bvh = stock;
        if stock {
            self.parry.stock((&self.vertices, &self.indices));
        }
    }

    /// Leaves of the fragment BVH (triangle fragments; at least the triangle count).
    pub fn bvh_fragment_count(&self) -> usize {
        self.parry.fragment_count()
    }

    /// The heap memory this mirror holds, by part (the capacities of its buffers).
    pub fn heap_bytes(&self) -> MeshHeapBytes {
        let (parry_trimesh, fragment_bvh, triangle_records) = self.parry.heap_bytes();
        MeshHeapBytes {
            mesh_buffers: size_of::<Vec3>()
                * (self.vertices.capacity() + self.vertex_normals.capacity())
                + size_of::<[u32; 3]>() * self.indices.capacity(),
            parry_trimesh,
            fragment_bvh,
            triangle_records,
        }
    }

    pub fn triangle_count(&self) -> usize {
        self.indices.len()
    }

    pub fn vertex_count(&self) -> usize {
        self.vertices.len()
    }

    pub fn bounding_radius(&self) -> f64 {
        self.bounding_radius
    }

    pub fn vertices(&self) -> &[Vec3] {
        &self.vertices
    }

    /// The cast's start along `ray`: a little along it, so that a ray leaving the mesh does
    /// not re-hit the triangle it left (round-off puts that hit near t = 0); the offset is
    /// far below any length in the model but above the mesh's round-off.
    #[inline]
    fn cast_start(ray: &Ray) -> (f64, Vec3) {
        let t0 = MESH_T_OFFSET / ray.dir.norm();
        (t0, ray.at(t0))
    }

    #[inline]
    pub fn intersect(&self, ray: &Ray, t_max: f64) -> Option<MirrorHit> {
        let (t0, start) = Self::cast_start(ray);
        let (t_rel, tri) = if self.stock_bvh {
            let soup = (&self.vertices[..], &self.indices[..]);
            self.parry.cast_stock(soup, &start, &ray.dir, t_max - t0)?
        } else {
            self.parry.cast(&start, &ray.dir, t_max - t0)?
        };
        self.hit(ray, t0 + t_rel, tri)
    }

    /// [`Self::intersect`] of ray `i` of `rays` with its `t_max[i]` into `hits[i]`, for every
    /// `i`: the same hits, the mesh casts interleaved (several rays' walks through the BVH
    /// in turn, so that one ray's wait for a node overlaps the others' work). `scratch` is
    /// reused between calls.
    pub fn intersect_many(
        &self,
        rays: &[Ray],
        t_max: &[f64],
        hits: &mut [Option<MirrorHit>],
        scratch: &mut MeshCastScratch,
    ) {
        assert!(rays.len() == t_max.len() && rays.len() == hits.len());
        if self.stock_bvh {
            for ((ray, &t_max), hit) in rays.iter().zip(t_max).zip(hits.iter_mut()) {
                *hit = self.intersect(ray, t_max);
            }
            return;
        }
        let MeshCastScratch { casts, found, t0 } = scratch;
        casts.clear();
        t0.clear();
        for (ray, &t_max) in rays.iter().zip(t_max) {
            let (t, start) = Self::cast_start(ray);
            casts.push(CastRay {
                origin: start,
                dir: ray.dir,
                inv: Vec3::zeros(),
                t_max: t_max - t,
            });
            t0.push(t);
        }
        found.clear();
        found.resize(rays.len(), None);
        self.parry.cast_many(casts, found);
        for (i, hit) in hits.iter_mut().enumerate() {
            *hit = found[i].and_then(|(t_rel, tri)| self.hit(&rays[i], t0[i] + t_rel, tri));
        }
    }

    /// The hit at `t` along `ray` on triangle `tri`: its point, side and normal.
    #[inline]
    fn hit(&self, ray: &Ray, t: f64, tri: u32) -> Option<MirrorHit> {
        if t <= T_EPSILON {
            return None;
        }
        let [ia, ib, ic] = self.indices[tri as usize];
        let (a, b, c) = (
            self.vertices[ia as usize],
            self.vertices[ib as usize],
            self.vertices[ic as usize],
        );
        let p = ray.at(t);
        let ng = (b - a).cross(&(c - a));
        let ng_unit = ng.normalize();
        let side = if ray.dir.dot(&ng) < 0.0 {
            SurfaceSide::Front
        } else {
            SurfaceSide::Back
        };
        let normal = match self.normals {
            MeshNormals::Flat => ng_unit,
            MeshNormals::Interpolated => {
                // Barycentric coordinates of p (Ericson, *Real-Time Collision Detection*, 3.4).
                let v0 = b - a;
                let v1 = c - a;
                let v2 = p - a;
                let d00 = v0.dot(&v0);
                let d01 = v0.dot(&v1);
                let d11 = v1.dot(&v1);
                let d20 = v2.dot(&v0);
                let d21 = v2.dot(&v1);
                let den = d00 * d11 - d01 * d01;
                let v = (d11 * d20 - d01 * d21) / den;
                let w = (d00 * d21 - d01 * d20) / den;
                let u = 1.0 - v - w;
                let n = self.vertex_normals[ia as usize] * u
                    + self.vertex_normals[ib as usize] * v
                    + self.vertex_normals[ic as usize] * w;
                let len = n.norm();
                if len > 0.0 && len.is_finite() {
                    n / len
                } else {
                    ng_unit
                }
            }
        };
        Some(MirrorHit {
            t,
            point: p,
            normal,
            side,
        })
    }
}
