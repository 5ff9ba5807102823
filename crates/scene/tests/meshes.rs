//! Mirrors from OBJ and STL files.

mod common;

use common::*;
use katoptra_optics::mirror::{Cone, MirrorGeometry, MirrorShape, TriangleSoup};
use katoptra_optics::{Ray, Vec3};
use serde_json::json;
use std::io::Write;
use std::path::Path;

fn prototype_soup() -> TriangleSoup {
    MirrorShape::Cone(Cone::new(106.6f64.to_radians(), 40.0, 0.0)).tessellate(96, 8)
}

/// Writes an OBJ with vertex normals; `scale` divides the coordinates, `flip` reverses the
/// winding and the normals, `degenerate` appends a zero-area triangle.
fn write_obj(path: &Path, soup: &TriangleSoup, scale: f64, flip: bool, degenerate: bool) {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    for v in &soup.vertices {
        writeln!(f, "v {} {} {}", v.x / scale, v.y / scale, v.z / scale).unwrap();
    }
    for n in &soup.normals {
        let n = if flip { -n } else { *n };
        writeln!(f, "vn {} {} {}", n.x, n.y, n.z).unwrap();
    }
    for t in &soup.indices {
        let [a, b, c] = t.map(|i| i + 1);
        let (b, c) = if flip { (c, b) } else { (b, c) };
        writeln!(f, "f {a}//{a} {b}//{b} {c}//{c}").unwrap();
    }
    if degenerate {
        writeln!(f, "f 1//1 1//1 2//2").unwrap();
    }
}

fn file_scene(file: &Path, extra: &[(&str, serde_json::Value)]) -> serde_json::Value {
    let mut v = base();
    put(&mut v, "/mirror/representation", json!("file"));
    put(&mut v, "/mirror/file", json!(file.to_str().unwrap()));
    for (pointer, value) in extra {
        put(&mut v, pointer, value.clone());
    }
    v
}

fn hit_distance(scene: &katoptra_scene::LoadedScene, ray: &Ray) -> f64 {
    scene.rig.mirror.intersect(ray, f64::INFINITY).unwrap().t
}

#[test]
fn obj_mirror_matches_the_analytic_cone() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cone.obj");
    write_obj(&path, &prototype_soup(), 1.0, false, false);
    let mesh = load_value(&file_scene(&path, &[]), &[]).unwrap();
    assert!(mesh.warnings.is_empty(), "{:?}", mesh.warnings);
    assert!(matches!(
        mesh.rig.mirror.geometry,
        MirrorGeometry::Mesh {
            reference: None,
            ..
        }
    ));
    let analytic = load_value(&base(), &[]).unwrap();
    for (x, y) in [(5.0, 0.0), (12.0, 7.0), (-20.0, 15.0)] {
        let ray = Ray::new(Vec3::new(x, y, -50.0), Vec3::z());
        let d = (hit_distance(&mesh, &ray) - hit_distance(&analytic, &ray)).abs();
        assert!(d < 0.05, "({x}, {y}): mesh and analytic differ by {d} mm");
    }
}

#[test]
fn file_units_scale_the_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cone-cm.obj");
    write_obj(&path, &prototype_soup(), 10.0, false, false);
    let cm = load_value(
        &file_scene(&path, &[("/mirror/file_unit_mm", json!(10.0))]),
        &[],
    )
    .unwrap();
    let analytic = load_value(&base(), &[]).unwrap();
    let ray = Ray::new(Vec3::new(12.0, 0.0, -50.0), Vec3::z());
    assert!((hit_distance(&cm, &ray) - hit_distance(&analytic, &ray)).abs() < 0.05);
}

#[test]
fn flipped_and_degenerate_meshes_warn() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("flipped.obj");
    write_obj(&path, &prototype_soup(), 1.0, true, true);
    let scene = load_value(&file_scene(&path, &[]), &[]).unwrap();
    let shown = path.to_str().unwrap();
    assert_eq!(
        scene.warnings,
        vec![
            format!("mirror: {shown}: 1 degenerate (zero-area) triangles were dropped"),
            format!(
                "mirror: {shown}: the mesh's reflective side faces away from the camera; set mirror.mesh.flip_normals=true"
            ),
        ]
    );
    let fixed = load_value(&file_scene(&path, &[]), &["mirror.mesh.flip_normals=true"]).unwrap();
    assert_eq!(fixed.warnings.len(), 1, "{:?}", fixed.warnings);
}

/// Flipping a mesh that already faces the camera warns too, and proposes undoing the flip
/// (not flipping again, which the warning said before).
#[test]
fn flipping_a_correct_mesh_proposes_undoing_it() {
    let flipped = load_value(
        &base(),
        &[
            "mirror.representation=mesh",
            "mirror.mesh.azimuth_segments=32",
            "mirror.mesh.meridional_segments=8",
            "mirror.mesh.flip_normals=true",
        ],
    )
    .unwrap();
    assert_eq!(
        flipped.warnings,
        vec![
            "mirror: the tessellation: the mesh's reflective side faces away from the camera; set mirror.mesh.flip_normals=false"
                .to_string()
        ]
    );
}

#[test]
fn stl_mirror_loads_with_computed_normals() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cone.stl");
    let soup = prototype_soup();
    let triangles: Vec<stl_io::Triangle> = soup
        .indices
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| soup.vertices[i as usize]);
            let n = (b - a).cross(&(c - a)).normalize();
            let v = |p: Vec3| stl_io::Vertex::new([p.x as f32, p.y as f32, p.z as f32]);
            stl_io::Triangle {
                normal: stl_io::Normal::new([n.x as f32, n.y as f32, n.z as f32]),
                vertices: [v(a), v(b), v(c)],
            }
        })
        .collect();
    let mut file = std::fs::File::create(&path).unwrap();
    stl_io::write_stl(&mut file, triangles.iter()).unwrap();
    drop(file);
    let scene = load_value(&file_scene(&path, &[]), &[]).unwrap();
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
    let analytic = load_value(&base(), &[]).unwrap();
    let ray = Ray::new(Vec3::new(-9.0, 4.0, -50.0), Vec3::z());
    assert!((hit_distance(&scene, &ray) - hit_distance(&analytic, &ray)).abs() < 0.05);
}

#[test]
fn lens_inside_a_file_mesh_is_caught() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cone.obj");
    write_obj(&path, &prototype_soup(), 1.0, false, false);
    // The mesh shifted 5 mm toward the camera puts its tip in front of the lens plane at
    // z = -6 + ... : the tip is at z = -5 > -6, fine; at 7 mm it is at -7 < -6: inside.
    let v = file_scene(&path, &[("/mirror/pose/axial_offset_mm", json!(-7.0))]);
    let e = errors_of(&v, &[]);
    // Unposed the mesh clears the lens, so the pose is named (build.rs, check_clearance).
    assert!(e.starts_with("mirror.pose: the pose brings the mirror's nearest point to system z = -7 mm (unposed it is at z = 0 mm), beyond the lens plane (z = -6 mm)"), "{e}");
    assert!(
        load_value(
            &file_scene(&path, &[("/mirror/pose/axial_offset_mm", json!(-5.0))]),
            &[]
        )
        .is_ok()
    );
}

/// Face indices outside the file's vertices, texture coordinates or normals are an error
/// naming the line, never a panic. tobj 4.0.5 turns such an index into a wrapped `usize` and
/// multiplies it by 3 unchecked for texture coordinates and normals: an overflow panic in
/// builds with overflow checks (the fuzz target `mesh` found it with `f 1//-12`, kept as the
/// fixture `face-normal-index-out-of-range.obj`), a wrapped index in release builds.
#[test]
fn obj_face_indices_out_of_range_are_errors() {
    use katoptra_scene::{MeshFormat, parse_mesh};
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/face-normal-index-out-of-range.obj");
    let found_by_fuzzer = std::fs::read(&fixture).unwrap();
    let head = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n";
    let cases: Vec<(Vec<u8>, &str)> = vec![
        (found_by_fuzzer, "line 9"),
        (format!("{head}f 1//-12 2//1 3//1\n").into_bytes(), "line 6"),
        (format!("{head}f 1/-2 2/1 3/1\n").into_bytes(), "line 6"),
        (format!("{head}f -4 2 3\n").into_bytes(), "line 6"),
        (
            format!("{head}f 1//6148914691236517206 2//1 3//1\n").into_bytes(),
            "line 6",
        ),
        (
            format!("{head}f 1/9223372036854775807 2 3\n").into_bytes(),
            "line 6",
        ),
        (
            format!("{head}f 1//{} 2 3\n", i128::MIN).into_bytes(),
            "line 6",
        ),
        (format!("{head}f 1 2 4\n").into_bytes(), "line 6"),
        (format!("{head}f 0 2 3\n").into_bytes(), "line 6"),
        (format!("{head}\nl 1 -9\n").into_bytes(), "line 7"),
    ];
    for (bytes, line) in cases {
        let text = String::from_utf8_lossy(&bytes).into_owned();
        match parse_mesh(&bytes, MeshFormat::Obj, "m.obj", 1.0) {
            Ok(soup) => panic!("{text:?} loaded: {soup:?}"),
            Err(message) => assert!(
                message.starts_with("cannot read m.obj: ") && message.contains(line),
                "{text:?}: {message}"
            ),
        }
    }
    // Relative indices that stay inside, and forward references, still load.
    let ok = format!("{head}f -3/-1/-1 -2/1/1 -1/1/-1\nf 1 2 5\nv 1 1 0\nv 1 1 1\n");
    let soup = parse_mesh(ok.as_bytes(), MeshFormat::Obj, "m.obj", 1.0);
    assert!(soup.is_ok_and(|s| s.indices.len() == 2));
}

/// A 2.6 KB OBJ of 167 sliver triangles, with coordinates up to 3e11 beside ones near 1
/// (the fuzz target `mesh` found it: the mesh mirror's fragment BVH split each sliver into
/// up to 100,000 boxes, 6,946,930 in all, 2.7 GB and 19 s), now loads with at most
/// `MAX_TRIANGLE_FRAGMENTS` (1,024) fragments a triangle, and a ray cast at it gives a
/// finite hit or none.
#[test]
fn sliver_triangles_build_a_bounded_fragment_tree() {
    use katoptra_optics::mirror::{MAX_TRIANGLE_FRAGMENTS, MeshMirror, MeshNormals};
    use katoptra_scene::{MeshFormat, parse_mesh};
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sliver-triangles.obj");
    let bytes = std::fs::read(&fixture).unwrap();
    let soup = parse_mesh(&bytes, MeshFormat::Obj, "sliver-triangles.obj", 1.0)
        .expect("the fixture is a valid OBJ");
    let mesh = MeshMirror::new(soup, MeshNormals::Interpolated, false).expect("a mesh");
    let triangles = mesh.triangle_count();
    assert!(triangles > 0);
    assert!(
        mesh.bvh_fragment_count() <= MAX_TRIANGLE_FRAGMENTS * triangles,
        "{} fragments for {triangles} triangles",
        mesh.bvh_fragment_count()
    );
    for target in mesh.vertices().iter().take(8) {
        let origin = Vec3::new(0.0, 0.0, -100.0);
        if let Some(hit) = mesh.intersect(&Ray::new(origin, target - origin), f64::INFINITY) {
            assert!(hit.t.is_finite() && hit.point.iter().all(|x| x.is_finite()));
        }
    }
}

/// Loads through a shared `MeshCache` share one mesh build where the build's inputs are the
/// same (other values, the pose among them, may differ), and give what a load of its own
/// gives: the same hits bit for bit, the same warnings, the same errors. The cache keeps at
/// most `MESH_CACHE_ENTRIES` meshes, the one used longest ago going first.
#[test]
fn a_mesh_cache_shares_builds_and_changes_nothing() {
    use katoptra_scene::{MESH_CACHE_ENTRIES, MeshCache, load_scene_str, load_scene_str_with};
    use std::sync::Arc;
    let mesh_of = |scene: &katoptra_scene::LoadedScene| match &scene.rig.mirror.geometry {
        MirrorGeometry::Mesh { mesh, .. } => Arc::clone(mesh),
        MirrorGeometry::Analytic(_) => panic!("an analytic mirror"),
    };
    let text = base().to_string();
    let strings = |o: &[&str]| o.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let mesh = [
        "mirror.representation=mesh",
        "mirror.mesh.azimuth_segments=64",
    ];
    let cache = MeshCache::default();
    let load = |extra: &[&str]| {
        let overrides = strings(&[&mesh[..], extra].concat());
        load_scene_str_with(&text, &fixtures(), &overrides, &cache).unwrap()
    };
    let a = load(&[]);
    let moved = [
        "camera.stop.f_number=8",
        "mirror.pose.tilt_x_deg=1.5",
        "mirror.pose.decentre_y_mm=0.4",
        "mirror.reflectance=0.9",
    ];
    let b = load(&moved);
    assert!(Arc::ptr_eq(&mesh_of(&a), &mesh_of(&b)), "not shared");
    assert_eq!(cache.len(), 1);
    let own = load_scene_str(&text, &fixtures(), &strings(&[&mesh[..], &moved].concat())).unwrap();
    assert!(!Arc::ptr_eq(&mesh_of(&b), &mesh_of(&own)));
    assert_eq!(b.warnings, own.warnings);
    let mut hits = 0;
    for i in 0..2_000 {
        let (u, v) = (i as f64 / 2_000.0, (i as f64 * 0.618_034).fract());
        let ray = Ray::new(
            Vec3::new(-30.0 + 60.0 * u, -30.0 + 60.0 * v, -20.0),
            Vec3::new(0.3 * (v - 0.5), 0.2 * (u - 0.5), 1.0),
        );
        let (x, y) = (
            b.rig.mirror.intersect(&ray, f64::INFINITY),
            own.rig.mirror.intersect(&ray, f64::INFINITY),
        );
        assert_eq!(x.is_some(), y.is_some(), "ray {i}");
        if let (Some(x), Some(y)) = (x, y) {
            hits += 1;
            assert_eq!(x.t.to_bits(), y.t.to_bits(), "ray {i}");
            for (p, q) in [(x.point, y.point), (x.normal, y.normal)] {
                assert_eq!(p.map(f64::to_bits), q.map(f64::to_bits), "ray {i}");
            }
            assert_eq!(x.side, y.side, "ray {i}");
        }
    }
    assert!(hits > 1_000, "{hits} hits");

    // Another mesh is built anew; beyond the bound the oldest goes.
    let segments = |n: u32| format!("mirror.mesh.meridional_segments={n}");
    let first = load(&[&segments(2)]);
    assert!(!Arc::ptr_eq(&mesh_of(&a), &mesh_of(&first)));
    for n in 3..3 + MESH_CACHE_ENTRIES as u32 {
        load(&[&segments(n)]);
    }
    assert_eq!(cache.len(), MESH_CACHE_ENTRIES);
    let again = load(&[&segments(2)]);
    assert!(
        !Arc::ptr_eq(&mesh_of(&first), &mesh_of(&again)),
        "kept past the bound"
    );
    let latest = load(&[&segments(2 + MESH_CACHE_ENTRIES as u32)]);
    assert_eq!(cache.len(), MESH_CACHE_ENTRIES);
    let latest_again = load(&[&segments(2 + MESH_CACHE_ENTRIES as u32)]);
    assert!(Arc::ptr_eq(&mesh_of(&latest), &mesh_of(&latest_again)));

    // Warnings and errors of file meshes, built or cached: the same messages.
    let dir = tempfile::tempdir().unwrap();
    let flipped = dir.path().join("flipped.obj");
    write_obj(&flipped, &prototype_soup(), 1.0, true, true);
    let only_degenerate = dir.path().join("degenerate.obj");
    std::fs::write(&only_degenerate, "v 0 0 1\nv 1 0 1\nv 2 0 1\nf 1 2 3\n").unwrap();
    for path in [&flipped, &only_degenerate] {
        let v = file_scene(path, &[]).to_string();
        let own = load_scene_str(&v, &fixtures(), &[]).map(|s| s.warnings);
        for _ in 0..2 {
            let shared = load_scene_str_with(&v, &fixtures(), &[], &cache).map(|s| s.warnings);
            match (&own, &shared) {
                (Ok(x), Ok(y)) => assert_eq!(x, y),
                (Err(x), Err(y)) => assert_eq!(x.to_string(), y.to_string()),
                _ => panic!("{}: {own:?} against {shared:?}", path.display()),
            }
        }
    }
    assert!(load_scene_str(&file_scene(&flipped, &[]).to_string(), &fixtures(), &[]).is_ok());
    let degenerate_errors = load_scene_str(
        &file_scene(&only_degenerate, &[]).to_string(),
        &fixtures(),
        &[],
    );
    assert!(degenerate_errors.is_err(), "a mesh of no triangles loaded");
}
