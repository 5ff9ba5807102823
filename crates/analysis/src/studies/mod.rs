//! The validation studies of issue #5, one module each. Every study takes scenes and
//! settings and returns plain serialisable data; the verdicts are computed from that data in
//! `claims.rs`, and the report and figures are written by the caller.

pub mod dual_pinhole;
pub mod focus;
pub mod ghosts;
pub mod images;
pub mod resolution;
pub mod single_viewpoint;

use katoptra_estimate::{SpotClassStats, spot_class_stats};
use katoptra_optics::{MirrorShape, Rig, Vec3};
use katoptra_scene::{LoadedScene, load_scene};
use katoptra_trace::forward::trace_spot_in;
use katoptra_trace::{ImportanceRegion, PathClass};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Sampling settings shared by the studies.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Settings {
    /// Rays per spot (forward bundles).
    pub spot_rays: u64,
    /// Rays per footprint (backward bundles).
    pub footprint_rays: u64,
    pub seed: u64,
    /// Fewer rays and coarser sweeps (for tests).
    pub quick: bool,
}

impl Settings {
    pub fn full(seed: u64) -> Self {
        Self {
            spot_rays: 100_000,
            footprint_rays: 20_000,
            seed,
            quick: false,
        }
    }

    pub fn quick(seed: u64) -> Self {
        Self {
            spot_rays: 10_000,
            footprint_rays: 2_000,
            seed,
            quick: true,
        }
    }

    /// A seed for work item `index` of study `study` (distinct streams per item).
    pub fn seed_for(&self, study: u64, index: u64) -> u64 {
        self.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (study << 48) ^ index
    }
}

/// A rig to study: a scene file plus `--set` overrides, and the name the report uses.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Case {
    pub name: String,
    pub scene: PathBuf,
    pub overrides: Vec<String>,
}

impl Case {
    pub fn new(name: impl Into<String>, scene: &Path, overrides: &[&str]) -> Self {
        Self {
            name: name.into(),
            scene: scene.to_path_buf(),
            overrides: overrides.iter().map(|s| s.to_string()).collect(),
        }
    }

    pub fn with(&self, name: impl Into<String>, extra: &[String]) -> Self {
        let mut overrides = self.overrides.clone();
        overrides.extend(extra.iter().cloned());
        Self {
            name: name.into(),
            scene: self.scene.clone(),
            overrides,
        }
    }

    pub fn load(&self) -> Result<LoadedScene, StudyError> {
        load_scene(&self.scene, &self.overrides).map_err(|e| StudyError {
            case: self.name.clone(),
            message: format!("{} with {:?}: {e}", self.scene.display(), self.overrides),
        })
    }

    /// The command that reproduces a spot of this case.
    pub fn spot_command(&self, w: &Vec3, rays: u64, seed: u64) -> String {
        let mut s = format!(
            "katoptra spot {} --point-mm {},{},{} --rays {rays} --seed {seed}",
            self.scene.display(),
            w.x,
            w.y,
            w.z
        );
        for o in &self.overrides {
            s.push_str(&format!(" --set {o}"));
        }
        s
    }
}

/// A study could not run (a case's scene failed to load).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{case}: {message}")]
pub struct StudyError {
    pub case: String,
    pub message: String,
}

/// The virtual image of world point `w` in the tangent plane of a cone mirror at `w`'s own
/// azimuth (the meridional plane mirror of the paper's cross-section; docs/physics.md#cone).
/// `None` when the mirror is not a cone.
pub fn cone_virtual_image(rig: &Rig, w: &Vec3) -> Option<Vec3> {
    let Some(MirrorShape::Cone(cone)) = rig.mirror.reference_shape() else {
        return None;
    };
    let local = rig.mirror.to_local(w);
    let n = cone.normal_at_azimuth(local.y.atan2(local.x));
    let image = local - n * (2.0 * local.dot(&n));
    Some(
        rig.mirror
            .system_from_mirror
            .transform_point(&image.into())
            .coords,
    )
}

/// The `--set` override that focuses the camera on the plane through `p` (system frame).
pub fn focus_on(rig: &Rig, p: &Vec3) -> String {
    format!(
        "camera.focus_distance_mm={}",
        p.z - rig.camera.lens_z_system
    )
}

/// Spot statistics of the direct class of `w`, `None` when no direct ray lands.
pub fn direct_spot(rig: &Rig, w: &Vec3, rays: u64, seed: u64) -> Option<SpotClassStats> {
    direct_spot_in(rig, &ImportanceRegion::build(rig, w), rays, seed)
}

/// As [`direct_spot`], tracing the world point of a given region (e.g. one built for any
/// sensor distance and reused along a through-focus scan).
pub fn direct_spot_in(
    rig: &Rig,
    region: &ImportanceRegion,
    rays: u64,
    seed: u64,
) -> Option<SpotClassStats> {
    let trace = trace_spot_in(rig, region, rays, seed);
    spot_class_stats(
        &trace,
        PathClass::Direct,
        rig.camera.sensor.principal_point_px,
    )
}
