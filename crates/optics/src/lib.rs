//! Optics stage: the geometry and geometric optics of a catadioptric rig.
//!
//! Everything here is pure computation on `f64` in millimetres and radians (degrees are
//! converted at the scene boundary). No I/O, no threads, no JSON: the `scene` crate builds
//! these types from a validated scene file, and the `trace` crate drives them.
//!
//! Frames (see `ARCHITECTURE.md`):
//! - *system* frame: origin at the mirror's nominal viewpoint (the cone tip), axes as the
//!   OpenCV camera frame (x right, y down, z along the optical axis toward the mirror);
//! - *camera* frame: the same axes, origin at the lens centre, so
//!   `p_camera = p_system + (0, 0, lens_center_from_viewpoint_mm)`;
//! - *mirror* (local) frame: the mirror's own axis along +z, its viewpoint at the origin;
//!   `system_from_mirror` is the mirror pose (decentre, tilt).

pub mod camera;
pub mod lanes;
pub mod lens;
pub mod math;
pub mod mirror;
pub mod occluder;
pub mod packet;
mod parry_adapter;
pub mod rig;
pub mod sampling;
pub mod sensor;
pub mod stop;
pub mod world;

pub use camera::{Camera, CameraReject, PupilConstraint, SensorHit};
pub use lens::ThinLens;
pub use math::{Ray, Vec2, Vec3};
pub use mirror::{Mirror, MirrorGeometry, MirrorHit, MirrorShape, SurfaceSide};
pub use occluder::{Occluder, OccluderShape};
pub use rig::{Rig, SceneHit};
pub use sensor::Sensor;
pub use stop::{ApertureStop, EntrancePupil};
