//! Trace stage: world point or sensor point -> ray bundle -> one [`Fate`] per ray.
//!
//! - [`path`]: one ray's journey through mirror, occluders and camera, forward (world to
//!   sensor) and backward (sensor to world), ending in a [`Fate`].
//! - [`forward`]: the bundle a world point sends toward the camera, importance-sampled over
//!   the directions that can reach the entrance pupil, with exact solid-angle weights.
//! - [`backward`]: the rays a sensor point receives, uniform over the entrance pupil.
//! - [`render`]: one backward render sample (pixel area x pupil, stratified) through rig
//!   and world, and the per-tile sample loop.
//! - [`rng`]: per-chunk random streams, so results do not depend on the thread count.

pub mod backward;
pub mod batch;
pub mod bench;
pub mod fate;
pub mod forward;
pub mod path;
pub mod render;
pub mod rng;

pub use backward::{
    FootprintSample, FootprintTrace, MAX_PIXEL_COORDINATE_PX, trace_footprint, trace_footprint_into,
};
pub use fate::{BlockReason, Fate, FateCounts, PathClass};
pub use forward::{
    ImportanceRegion, MAX_POINT_DISTANCE_MM, SpotHit, SpotTrace, point_distance_problem, trace_spot,
};

/// Rays per chunk of work: each chunk has its own random stream and the chunks are merged
/// in index order, so the same seed gives the same result for any number of threads.
pub const CHUNK_RAYS: u64 = 8192;
