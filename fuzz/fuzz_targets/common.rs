//! The fuzz targets' bodies (docs/reliability.md#fuzzing), one function per target, with
//! the checks every outcome must pass. Each target in this folder calls its function on
//! libFuzzer's input; the workspace's `tests/tests/fuzz_inputs.rs` includes this file too
//! and replays the committed seed inputs through the same functions, so `cargo test`
//! compiles them (the fuzz crate is outside the workspace) and keeps the seeds passing.

use katoptra_optics::mirror::{MeshMirror, MeshNormals};
use katoptra_optics::{Ray, Vec2, Vec3};
use katoptra_scene::{LoadedScene, MeshFormat, SceneErrors, parse_mesh};
use std::path::PathBuf;

/// Relative mesh and texture paths in fuzzed scenes resolve against the scene crate's test
/// fixtures (an empty OBJ, an OBJ with a NaN vertex, a truncated STL, ...).
pub fn fixtures() -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../crates/scene/tests/fixtures"
    ))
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
            let again =
                katoptra_scene::load_scene_str(&scene.spec_json().to_string(), &fixtures(), &[]);
            assert!(
                again.is_ok(),
                "the resolved scene does not reload: {:?}",
                again.err()
            );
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
    for p in [
        Vec3::new(1000.0, 0.0, 100.0),
        Vec3::new(-300.0, 200.0, -50.0),
    ] {
        let target = Vec3::new(0.0, 0.0, lens_z);
        let ray = Ray::new(p, target - p);
        let (_fate, hit, throughput) = katoptra_trace::path::forward_fate(rig, ray);
        if let Some(hit) = hit {
            assert!(hit.pixel.iter().all(|x| x.is_finite()), "{hit:?}");
        }
        assert!(throughput.is_finite());
    }
}

/// Target (a): scene parsing plus validation on arbitrary bytes. The input is the scene
/// text; after a NUL byte, `--set` overrides follow, one per line. Every input must give
/// either a scene that reloads and traces, or an error listing problems; nothing panics.
pub fn scene(data: &[u8]) {
    let (scene, overrides) = match data.iter().position(|&b| b == 0) {
        Some(i) => (&data[..i], &data[i + 1..]),
        None => (data, &[][..]),
    };
    let Ok(text) = std::str::from_utf8(scene) else {
        return;
    };
    let overrides: Vec<String> = String::from_utf8_lossy(overrides)
        .lines()
        .map(str::to_string)
        .collect();
    check_outcome(katoptra_scene::load_scene_str(
        text,
        &fixtures(),
        &overrides,
    ));
}

/// Target (b): OBJ and STL mesh loading. The first byte picks the format (even: OBJ, odd:
/// STL) and the mesh options (bit 1: flat normals, bit 2: flipped); the rest is the file's
/// bytes. They go through the scene crate's mesh parser (`parse_mesh`, what
/// `mirror.representation = "file"` reads), the mesh mirror's construction (validation,
/// degenerate triangles, normals, parry3d's BVH) and a few ray casts: every input must give
/// a mesh whose hits are finite, or an error with a message; nothing panics.
pub fn mesh(data: &[u8]) {
    let Some((&options, bytes)) = data.split_first() else {
        return;
    };
    let format = if options & 1 == 0 {
        MeshFormat::Obj
    } else {
        MeshFormat::Stl
    };
    let normals = if options & 2 == 0 {
        MeshNormals::Interpolated
    } else {
        MeshNormals::Flat
    };
    let flip = options & 4 != 0;
    let soup = match parse_mesh(bytes, format, "fuzz.mesh", 1.0) {
        Ok(soup) => soup,
        Err(message) => {
            assert!(!message.is_empty());
            return;
        }
    };
    let mesh = match MeshMirror::new(soup, normals, flip) {
        Ok(mesh) => mesh,
        Err(e) => {
            assert!(!e.to_string().is_empty());
            return;
        }
    };
    assert!(mesh.triangle_count() > 0);
    // Rays toward the mesh's vertices (and the axis) from below and from a side.
    let mut targets: Vec<Vec3> = mesh.vertices().iter().take(8).copied().collect();
    targets.push(Vec3::zeros());
    for target in targets {
        for origin in [Vec3::new(0.0, 0.0, -100.0), Vec3::new(150.0, -40.0, 10.0)] {
            let dir = target - origin;
            if !(dir.norm() > 0.0 && dir.norm().is_finite()) {
                continue;
            }
            let ray = Ray::new(origin, dir);
            if let Some(hit) = mesh.intersect(&ray, f64::INFINITY) {
                assert!(hit.t.is_finite() && hit.t > 0.0, "{hit:?}");
                assert!(hit.point.iter().all(|x| x.is_finite()), "{hit:?}");
                assert!(hit.normal.iter().all(|x| x.is_finite()), "{hit:?}");
            }
        }
    }
}

/// The base scene of the `overrides` target: the prototype of the paper's Figure 3 with a
/// world.
const OVERRIDES_BASE: &str = include_str!("../../scenes/lin-bajcsy-2001-fig3-stripes.json");

/// Tessellated meshes above this many triangles are not loaded by the `overrides` target.
/// `mirror.representation=mesh` alone asks for the default 512 x 64 segments (65,536
/// triangles, about 640,000 BVH fragments), and building that took nearly all of the target's
/// time (about 50 executions per second in round 18, against 4,000 for `scene`); a smaller
/// mesh runs the same tessellation, validation and BVH code.
const OVERRIDES_MAX_TRIANGLES: u64 = 4_096;
/// The scene crate's own limit: above it the load is an error without a mesh built, so those
/// inputs are still loaded.
const SCENE_MAX_TRIANGLES: u64 = katoptra_scene::spec::MAX_TESSELLATION_TRIANGLES;

/// Whether the scene `value` (overrides applied) asks for a tessellated mesh of more than
/// [`OVERRIDES_MAX_TRIANGLES`] and at most [`SCENE_MAX_TRIANGLES`], the segments absent
/// taking the scene format's defaults (`MeshSpec::default()`). Read from the JSON itself, so that an
/// error elsewhere in the scene (which the load reports together with building the mesh)
/// does not hide it.
fn asks_for_a_large_mesh(value: &serde_json::Value) -> bool {
    let mirror = |path: &str| value.pointer(&format!("/mirror{path}"));
    let segments = |name: &str, default: u64| match mirror(&format!("/mesh/{name}")) {
        None => Some(default),
        Some(v) => v.as_u64(),
    };
    let representation = mirror("/representation").and_then(|v| v.as_str());
    let defaults = katoptra_scene::spec::MeshSpec::default();
    match (
        segments("azimuth_segments", defaults.azimuth_segments.into()),
        segments("meridional_segments", defaults.meridional_segments.into()),
    ) {
        (Some(az), Some(mer)) if representation == Some("mesh") => {
            let triangles = 2_u128 * u128::from(az) * u128::from(mer);
            (u128::from(OVERRIDES_MAX_TRIANGLES) + 1..=u128::from(SCENE_MAX_TRIANGLES))
                .contains(&triangles)
        }
        _ => false,
    }
}

/// Target (c): `--set` parsing. Arbitrary override strings (one per line) applied to
/// [`OVERRIDES_BASE`]. Every input must give either a scene that reloads and traces, or an
/// error naming a problem; nothing panics. Inputs that ask for a tessellated mesh of more
/// than [`OVERRIDES_MAX_TRIANGLES`] (and at most the scene crate's limit) stop after the
/// override parser ([`asks_for_a_large_mesh`]).
pub fn overrides(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let overrides: Vec<String> = text.lines().map(str::to_string).collect();
    // The bare override parser on the JSON value, then the whole load.
    if let Ok(mut value) = serde_json::from_str::<serde_json::Value>(OVERRIDES_BASE) {
        if let Err(errors) = katoptra_scene::apply_overrides(&mut value, &overrides) {
            assert!(!errors.is_empty());
            for e in &errors {
                assert!(!e.message.is_empty(), "{e:?}");
            }
        }
        if asks_for_a_large_mesh(&value) {
            return;
        }
    }
    check_outcome(katoptra_scene::load_scene_str(
        OVERRIDES_BASE,
        &fixtures(),
        &overrides,
    ));
}
