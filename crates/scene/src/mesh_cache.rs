//! Mesh mirrors built once and shared by later scene loads: a sweep loads its scene at every
//! grid point, and a mesh mirror's build (its fragment BVH, docs/performance.md, "Mesh
//! size") costs far more than most points' metrics. A cached mirror is the one a fresh build
//! gives: it is kept under exactly what the build reads (`MeshMirror::new`'s triangles,
//! normals, normal mode and flip, compared bit for bit), and the build is deterministic.

use katoptra_optics::Vec3;
use katoptra_optics::mirror::{MeshError, MeshMirror, MeshNormals, TriangleSoup};
use std::collections::VecDeque;
use std::sync::{Arc, Mutex, OnceLock, PoisonError};

/// Most meshes a [`MeshCache`] keeps; the one used longest ago goes first. A sweep whose
/// varied values do not change the mesh needs one; one varying the mesh itself (its
/// segments, its file) builds every point's mesh once more than a cache of all of them
/// would, and keeps at most this many in memory (a 512 x 64 cone's is about 70 MB: a
/// one-thread sweep over four of them peaked at 534 MB, over one at 332 MB, most of it the
/// build's own while it runs).
pub const MESH_CACHE_ENTRIES: usize = 4;

/// A build's result, shared.
type Built = Result<Arc<MeshMirror>, MeshError>;

/// What a build reads, bit for bit.
#[derive(PartialEq, Eq)]
struct Key {
    vertices: Vec<[u64; 3]>,
    normals: Vec<[u64; 3]>,
    indices: Vec<[u32; 3]>,
    mode: MeshNormals,
    flip: bool,
}

impl Key {
    fn of(soup: &TriangleSoup, mode: MeshNormals, flip: bool) -> Key {
        let bits = |v: &[Vec3]| -> Vec<[u64; 3]> {
            v.iter()
                .map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
                .collect()
        };
        Key {
            vertices: bits(&soup.vertices),
            normals: bits(&soup.normals),
            indices: soup.indices.clone(),
            mode,
            flip,
        }
    }
}

/// Built mesh mirrors shared between the scene loads given it
/// ([`crate::load_scene_str_with`]); safe to share between threads. Loads that need the
/// same mesh at the same time wait for one build.
#[derive(Default)]
pub struct MeshCache {
    entries: Mutex<VecDeque<(Key, Arc<OnceLock<Built>>)>>,
}

impl std::fmt::Debug for MeshCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let n = self.lock().len();
        f.debug_struct("MeshCache").field("meshes", &n).finish()
    }
}

impl MeshCache {
    fn lock(&self) -> std::sync::MutexGuard<'_, VecDeque<(Key, Arc<OnceLock<Built>>)>> {
        // A panic elsewhere while the lock was held leaves the list itself consistent.
        self.entries.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Meshes kept now.
    pub fn len(&self) -> usize {
        self.lock().len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// `MeshMirror::new(soup, mode, flip)`, built once for all loads that ask for it while
    /// it is kept.
    pub(crate) fn build(&self, soup: TriangleSoup, mode: MeshNormals, flip: bool) -> Built {
        let key = Key::of(&soup, mode, flip);
        let cell = {
            let mut entries = self.lock();
            let found = entries.iter().position(|(k, _)| *k == key);
            match found.and_then(|i| entries.remove(i)) {
                Some(entry) => {
                    let cell = Arc::clone(&entry.1);
                    entries.push_back(entry);
                    cell
                }
                None => {
                    let cell = Arc::new(OnceLock::new());
                    entries.push_back((key, Arc::clone(&cell)));
                    if entries.len() > MESH_CACHE_ENTRIES {
                        entries.pop_front();
                    }
                    cell
                }
            }
        };
        // Built outside the lock; a second load of the same mesh waits here for it. The
        // build runs no parallel work of its own (katoptra-optics knows no threads,
        // ARCHITECTURE.md): a build that waited on rayon jobs could be handed, on its own
        // thread, another sweep point wanting this very mesh, which would then wait for
        // itself.
        cell.get_or_init(|| MeshMirror::new(soup, mode, flip).map(Arc::new))
            .clone()
    }
}
