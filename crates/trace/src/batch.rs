//! Forward fates of many rays at once: the vectorised chain of `katoptra_optics::packet`
//! where the rig allows it (an analytic cone in the identity pose, no occluders), the
//! general one-ray path ([`forward_fate`]) for every other rig and for the rays the chain
//! hands back. Either way each ray gets bit for bit what [`forward_fate`] gives it.

use crate::fate::{BlockReason, Fate};
use crate::path::{PathWave, forward_fate, forward_fate_handed_back, forward_fate_of};
use katoptra_optics::packet::{ChainOutput, ChainStatus, ConeChain, RaySlices};
use katoptra_optics::{Ray, Rig, SensorHit, Vec2, Vec3};

/// Rays in structure-of-arrays form, reusable (clearing keeps the allocations).
#[derive(Clone, Debug, Default)]
pub struct RayBuffer {
    pub ox: Vec<f64>,
    pub oy: Vec<f64>,
    pub oz: Vec<f64>,
    pub dx: Vec<f64>,
    pub dy: Vec<f64>,
    pub dz: Vec<f64>,
}

impl RayBuffer {
    pub fn with_capacity(n: usize) -> Self {
        Self {
            ox: Vec::with_capacity(n),
            oy: Vec::with_capacity(n),
            oz: Vec::with_capacity(n),
            dx: Vec::with_capacity(n),
            dy: Vec::with_capacity(n),
            dz: Vec::with_capacity(n),
        }
    }

    pub fn clear(&mut self) {
        for v in [
            &mut self.ox,
            &mut self.oy,
            &mut self.oz,
            &mut self.dx,
            &mut self.dy,
            &mut self.dz,
        ] {
            v.clear();
        }
    }

    #[inline]
    pub fn push(&mut self, ray: &Ray) {
        self.ox.push(ray.origin.x);
        self.oy.push(ray.origin.y);
        self.oz.push(ray.origin.z);
        self.dx.push(ray.dir.x);
        self.dy.push(ray.dir.y);
        self.dz.push(ray.dir.z);
    }

    pub fn len(&self) -> usize {
        self.ox.len()
    }

    pub fn is_empty(&self) -> bool {
        self.ox.is_empty()
    }

    #[inline]
    pub fn ray(&self, i: usize) -> Ray {
        Ray::new(
            Vec3::new(self.ox[i], self.oy[i], self.oz[i]),
            Vec3::new(self.dx[i], self.dy[i], self.dz[i]),
        )
    }

    /// Appends all of `other`'s rays.
    pub fn extend(&mut self, other: RayBuffer) {
        self.ox.extend(other.ox);
        self.oy.extend(other.oy);
        self.oz.extend(other.oz);
        self.dx.extend(other.dx);
        self.dy.extend(other.dy);
        self.dz.extend(other.dz);
    }

    /// Rays `range` as slices (panics when the range is out of bounds).
    pub fn slices_in(&self, range: std::ops::Range<usize>) -> RaySlices<'_> {
        RaySlices {
            ox: &self.ox[range.clone()],
            oy: &self.oy[range.clone()],
            oz: &self.oz[range.clone()],
            dx: &self.dx[range.clone()],
            dy: &self.dy[range.clone()],
            dz: &self.dz[range.clone()],
        }
    }

    pub fn slices(&self) -> RaySlices<'_> {
        RaySlices {
            ox: &self.ox,
            oy: &self.oy,
            oz: &self.oz,
            dx: &self.dx,
            dy: &self.dy,
            dz: &self.dz,
        }
    }
}

/// The general forward path ([`forward_fate`]) for many rays at once: on a rig whose
/// mirror casts in batches (a mesh, `Mirror::casts_in_batches`), the paths go through a
/// [`PathWave`], their mesh casts interleaved; other rigs: one [`forward_fate`] a ray.
/// Either way each ray gets bit for bit what [`forward_fate`] gives it. The buffers are
/// kept between calls.
#[derive(Clone, Debug, Default)]
pub struct ForwardWave {
    paths: PathWave,
}

impl ForwardWave {
    /// Calls `f(i, fate, sensor hit, throughput)` for every ray `i` of `0..n` (`ray(i)`),
    /// in order: what [`forward_fate`] returns for it.
    pub fn trace(
        &mut self,
        rig: &Rig,
        n: usize,
        ray: impl Fn(usize) -> Ray,
        mut f: impl FnMut(usize, Fate, Option<SensorHit>, f64),
    ) {
        if !rig.mirror.casts_in_batches() {
            for i in 0..n {
                let (fate, hit, throughput) = forward_fate(rig, ray(i));
                f(i, fate, hit, throughput);
            }
            return;
        }
        let ends = self.paths.forward_paths(rig, (0..n).map(ray));
        for (i, end) in ends.iter().enumerate() {
            let (fate, hit, throughput) = forward_fate_of(rig, *end);
            f(i, fate, hit, throughput);
        }
    }
}

/// A rig's forward tracer: the vectorised chain when the rig allows it.
#[derive(Clone, Debug)]
pub struct ForwardBatch<'a> {
    rig: &'a Rig,
    chain: Option<ConeChain>,
    out: ChainOutput,
    wave: ForwardWave,
}

impl<'a> ForwardBatch<'a> {
    pub fn new(rig: &'a Rig) -> Self {
        Self {
            rig,
            chain: ConeChain::new(rig),
            out: ChainOutput::default(),
            wave: ForwardWave::default(),
        }
    }

    /// The general path only (for comparisons and benchmarks).
    pub fn scalar(rig: &'a Rig) -> Self {
        Self {
            rig,
            chain: None,
            out: ChainOutput::default(),
            wave: ForwardWave::default(),
        }
    }

    /// True when the vectorised chain is in use.
    pub fn is_vectorised(&self) -> bool {
        self.chain.is_some()
    }

    /// Calls `f(i, fate, sensor hit, throughput)` for every ray `i` of `rays`, in order:
    /// what [`forward_fate`] returns for it.
    pub fn trace(
        &mut self,
        rays: &RayBuffer,
        mut f: impl FnMut(usize, Fate, Option<SensorHit>, f64),
    ) {
        let Some(chain) = &self.chain else {
            self.wave.trace(self.rig, rays.len(), |i| rays.ray(i), f);
            return;
        };
        chain.forward(rays.slices(), &mut self.out);
        let out = &self.out;
        let rig = self.rig;
        for i in 0..rays.len() {
            let (fate, hit, throughput) = match ChainStatus::from_code(out.status[i]) {
                ChainStatus::Landed => {
                    let hit = SensorHit {
                        pixel: Vec2::new(out.pixel_x[i], out.pixel_y[i]),
                        sensor_mm: Vec2::new(out.sensor_x[i], out.sensor_y[i]),
                        lens_point_mm: Vec2::new(out.lens_x[i], out.lens_y[i]),
                    };
                    if out.reflected[i] == 1 {
                        let fate = if out.ghost[i] == 1 {
                            Fate::Ghost
                        } else {
                            Fate::Direct
                        };
                        (fate, Some(hit), 1.0 * rig.mirror.reflectance)
                    } else {
                        (Fate::Unreflected, Some(hit), 1.0)
                    }
                }
                ChainStatus::PathMissed | ChainStatus::CameraMissed | ChainStatus::OffSensor => {
                    (Fate::Missed, None, 0.0)
                }
                ChainStatus::MirrorBack => (Fate::Blocked(BlockReason::MirrorBack), None, 0.0),
                ChainStatus::MirrorAbsorber => {
                    (Fate::Blocked(BlockReason::MirrorAbsorber), None, 0.0)
                }
                ChainStatus::Stop => (Fate::Blocked(BlockReason::Stop), None, 0.0),
                ChainStatus::LensRim => (Fate::Blocked(BlockReason::LensRim), None, 0.0),
                ChainStatus::Fallback => forward_fate_handed_back(rig, rays.ray(i)),
            };
            f(i, fate, hit, throughput);
        }
    }

    /// The raw chain output of the last [`Self::trace`] (vectorised rigs only).
    pub fn output(&self) -> &ChainOutput {
        &self.out
    }
}
