//! Shared by the fuzz targets: where scene files resolve their relative paths, and the
//! checks every loaded scene must pass.

use katoptra_optics::{Vec2, Vec3};
use katoptra_scene::{LoadedScene, SceneErrors};
use std::path::PathBuf;

/// Relative mesh and texture paths in fuzzed scenes resolve against the scene crate's test
/// fixtures (an empty OBJ, an OBJ with a NaN vertex, a truncated STL, ...).
pub fn fixtures() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../crates/scene/tests/fixtures"))
}

/// What every outcome of a scene load must satisfy: an error names at least one problem,
/// each with a message; a loaded scene reloads from its resolved spec, and the rays of its
/// principal point end in a fate with finite numbers.
pub fn check_outcome(result: Result<LoadedScene, SceneErrors>) {
    match result {
        Err(errors) => {
            assert!(!errors.is_empty(), "an error without problems");
            for e in errors.iter() {
                assert!(!e.message.is_empty(), "a problem without a message: {e:?}");
            }
        }
        Ok(scene) => {
            let again = katoptra_scene::load_scene_str(
                &scene.spec_json().to_string(),
                &fixtures(),
                &[],
            );
            assert!(again.is_ok(), "the resolved scene does not reload: {:?}", again.err());
            check_rays(&scene);
        }
    }
}

/// A few backward rays through the pupil and forward rays toward the lens: every one ends in
/// a fate, and the escaped directions are finite.
fn check_rays(scene: &LoadedScene) {
    let rig = &scene.rig;
    let sensor = &rig.camera.sensor;
    let c = sensor.principal_point_px;
    let corner = Vec2::new(sensor.width_px as f64 - 1.0, 0.0);
    for pixel in [c, corner, Vec2::new(0.0, 0.0)] {
        let offset = sensor.image_offset_mm(pixel);
        for stop in [Vec2::zeros(), Vec2::new(0.7, -0.3), Vec2::new(0.0, 1.0)] {
            let s = katoptra_trace::backward::trace_pupil_sample(rig, pixel, stop, offset);
            if s.throughput > 0.0 {
                let d = s.world_ray.dir;
                assert!(
                    d.iter().all(|x| x.is_finite()),
                    "non-finite world direction {d:?} for pixel {pixel:?}, stop {stop:?}"
                );
                assert!(s.throughput.is_finite() && s.throughput <= 1.0);
            }
        }
    }
    let lens_z = rig.camera.lens_z_system;
    for p in [Vec3::new(1000.0, 0.0, 100.0), Vec3::new(-300.0, 200.0, -50.0)] {
        let target = Vec3::new(0.0, 0.0, lens_z);
        let ray = katoptra_optics::Ray::new(p, target - p);
        let (_fate, hit, throughput) = katoptra_trace::path::forward_fate(rig, ray);
        if let Some(hit) = hit {
            assert!(hit.pixel.iter().all(|x| x.is_finite()), "{hit:?}");
        }
        assert!(throughput.is_finite());
    }
}
