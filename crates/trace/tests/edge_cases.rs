//! Numerical edge cases of whole rigs (issue #8 item 2; docs/reliability.md#edge-cases): each
//! case must end in a clear outcome, every ray with a counted fate, and no NaN or infinity in
//! any output: the spot statistics, the footprint statistics and the rendered layers.
//! (Surface-level cases, one mirror and one ray at a time, are in
//! `crates/optics/tests/edge_cases.rs`; invalid scenes are scene errors, in
//! `crates/scene/tests/errors.rs`.)

mod common;

use katoptra_estimate::film::{Layer, render};
use katoptra_estimate::{FootprintClassStats, SpotClassStats, footprint_stats, spot_stats};
use katoptra_optics::math::direction_from_az_el;
use katoptra_optics::mirror::{MeshMirror, MeshNormals, Quadric, QuadricKind, TriangleSoup};
use katoptra_optics::world::{Pattern, World};
use katoptra_optics::{ApertureStop, Mirror, MirrorGeometry, MirrorShape, Rig, Vec2, Vec3};
use katoptra_trace::render::{PixelWindow, RenderSettings};
use katoptra_trace::{BlockReason, Fate, PathClass, trace_footprint, trace_spot};
use nalgebra::Isometry3;

const RAYS: u64 = 20_000;

fn finite(name: &str, values: &[f64]) {
    for v in values {
        assert!(v.is_finite(), "{name}: {values:?}");
    }
}

fn check_spot_class(name: &str, s: &SpotClassStats) {
    assert!(s.rays > 0, "{name}: a class with no rays must be None");
    finite(
        name,
        &[
            s.solid_angle_sr,
            s.solid_angle_se_sr.unwrap_or(0.0),
            s.centroid_px[0],
            s.centroid_px[1],
            s.centroid_se_px[0],
            s.centroid_se_px[1],
            s.rms_px,
            s.radial_rms_px,
            s.tangential_rms_px,
            s.ee50_px,
            s.ee80_px,
        ],
    );
    finite(name, &s.bbox_px);
    assert!(s.solid_angle_sr >= 0.0, "{name}: {s:?}");
}

/// Traces the spot of `w`: every ray has a fate, every statistic is finite. Returns the
/// collected solid angle per class (direct, ghost, unreflected) and the trace's counts.
fn spot(rig: &Rig, w: Vec3) -> ([f64; 3], katoptra_trace::FateCounts) {
    let trace = trace_spot(rig, &w, RAYS, 5);
    // Either the bundle was traced (every ray counted once), or no direction can reach the
    // camera at all and nothing was traced (an empty spot, not an error).
    if trace.rays_traced > 0 {
        assert_eq!(trace.counts.total_rays(), RAYS, "{:?}", trace.counts);
    } else {
        assert_eq!(trace.counts.total_rays(), 0);
        assert!(trace.hits.is_empty());
    }
    finite("region solid angle", &[trace.region_solid_angle_sr]);
    finite("fate weights", &trace.counts.weight);
    for h in &trace.hits {
        finite("hit", &[h.pixel.x, h.pixel.y, h.weight]);
        assert!(h.weight >= 0.0);
    }
    let stats = spot_stats(&trace, rig.camera.sensor.principal_point_px);
    let mut out = [0.0; 3];
    for (k, (name, class)) in [
        ("direct", &stats.direct),
        ("ghost", &stats.ghost),
        ("unreflected", &stats.unreflected),
    ]
    .into_iter()
    .enumerate()
    {
        if let Some(s) = class {
            check_spot_class(name, s);
            out[k] = s.solid_angle_sr;
        }
    }
    (out, trace.counts)
}

fn check_footprint_class(name: &str, s: &FootprintClassStats) {
    finite(name, &[s.fraction]);
    for a in [&s.azimuth_offset_deg, &s.elevation_deg]
        .into_iter()
        .flatten()
    {
        finite(
            name,
            &[a.mean, a.circular_mean, a.q05, a.q10, a.q50, a.q90, a.q95],
        );
    }
}

/// Traces the footprint of `pixel`: every ray has a fate (the fractions add up to one) and
/// every statistic is finite. Returns the trace's counts.
fn footprint(rig: &Rig, pixel: Vec2) -> katoptra_trace::FateCounts {
    let trace = trace_footprint(rig, pixel, RAYS, 6);
    assert_eq!(trace.counts.total_rays(), RAYS);
    finite("image azimuth", &[trace.image_azimuth]);
    for s in &trace.samples {
        assert!(s.throughput.is_finite() && (0.0..=1.0).contains(&s.throughput));
        if s.throughput > 0.0 {
            finite("world ray", s.world_ray.dir.as_slice());
            finite("world ray", s.world_ray.origin.as_slice());
        }
    }
    let stats = footprint_stats(&trace);
    let mut fraction = 0.0;
    for (name, class) in [
        ("direct", &stats.direct),
        ("ghost", &stats.ghost),
        ("unreflected", &stats.unreflected),
        ("blocked", &stats.blocked),
        ("missed", &stats.missed),
    ] {
        check_footprint_class(name, class);
        fraction += class.fraction;
    }
    assert!(
        (fraction - 1.0).abs() < 1e-12,
        "fractions add up to {fraction}"
    );
    trace.counts
}

/// Renders a 24 x 24 window around `centre` at 4 spp against a checkered sky: every layer,
/// variance and AOV value is finite.
fn render_window(rig: &Rig, centre: (u32, u32)) {
    let world = World {
        environment: Some(Pattern::Checker {
            period: [15.0, 10.0],
            colors: [[1.0, 0.5, 0.25], [0.1, 0.2, 0.3]],
        }),
        objects: vec![],
    };
    let sensor = rig.camera.sensor;
    let window = PixelWindow {
        x0: centre.0.saturating_sub(12).min(sensor.width_px - 24),
        y0: centre.1.saturating_sub(12).min(sensor.height_px - 24),
        width: 24,
        height: 24,
    };
    let settings = RenderSettings {
        spp: 4,
        seed: 9,
        window,
    };
    let film = render(rig, &world, &settings, &|_| {});
    let image = film.resolve([sensor.width_px, sensor.height_px], 4, 9);
    for layer in Layer::ALL {
        for v in image.layer(layer).iter().chain(image.layer_variance(layer)) {
            assert!(v.iter().all(|c| c.is_finite()), "{layer:?}: {v:?}");
        }
    }
    for v in image
        .azimuth_deg
        .iter()
        .chain(&image.elevation_deg)
        .chain(&image.mirror_fraction)
    {
        assert!(v.is_finite());
    }
}

/// The pixel where the chief ray of world direction (az, el) lands, via the traced spot.
fn landing(rig: &Rig, w: Vec3) -> Vec2 {
    let trace = trace_spot(rig, &w, 4000, 1);
    let stats = spot_stats(&trace, rig.camera.sensor.principal_point_px);
    let c = stats.direct.expect("a direct image").centroid_px;
    Vec2::new(c[0], c[1])
}

#[test]
fn pupil_exactly_at_the_tip() {
    // Stop at the lens and the lens centre at the tip: the entrance pupil is centred on the
    // tip, so a share of every bundle passes exactly through the tip (absorbed there, counted
    // as blocked by the mirror) or straddles it into the ghost class.
    let rig = common::small_cone(10.0, 0.0, 40.0);
    assert_eq!(rig.camera.viewpoint_system(), Some(Vec3::zeros()));
    for el in [-10.0f64, 0.0, 8.0, 15.5] {
        let w = direction_from_az_el(0.3, el.to_radians()) * 40.0;
        let (collected, _) = spot(&rig, w);
        assert!(collected[0] > 0.0, "el {el}: no direct image");
    }
    let c = rig.camera.sensor.principal_point_px;
    for pixel in [c, c + Vec2::new(0.5, 0.0), c + Vec2::new(150.0, -40.0)] {
        footprint(&rig, pixel);
    }
    // The principal point looks straight up the axis at the tip: rays from the centre of
    // the pupil meet the tip or the surface right next to it.
    let counts = footprint(&rig, c);
    assert!(counts.rays_of(PathClass::Direct) + counts.rays_of(PathClass::Ghost) > 0);
    render_window(&rig, (c.x as u32, c.y as u32));
}

#[test]
fn truncated_tip_larger_than_the_pupil() {
    // A truncation face of radius 5 mm x tan(53.3 deg) = 6.7 mm, far larger than the 2.4 mm
    // entrance pupil right below it: the central pixels see only the absorbing face.
    let mut rig = common::small_cone(10.0, 0.0, 40.0);
    let cone = katoptra_optics::mirror::Cone::new(106.6f64.to_radians(), 10.0, 5.0);
    let (r_face, _) = cone.radial_range();
    assert!(r_face > 2.0 * rig.camera.stop.radius_mm);
    rig.mirror = Mirror::new(
        MirrorGeometry::Analytic(MirrorShape::Cone(cone)),
        1.0,
        Isometry3::identity(),
    );
    let c = rig.camera.sensor.principal_point_px;
    let counts = footprint(&rig, c);
    assert_eq!(
        counts.blocked_by_mirror, RAYS,
        "the face must absorb every ray of the centre pixel: {counts:?}"
    );
    for el in [-10.0f64, 5.0, 15.0] {
        spot(&rig, direction_from_az_el(1.0, el.to_radians()) * 60.0);
    }
    render_window(&rig, (c.x as u32, c.y as u32));
}

#[test]
fn sensor_points_outside_the_image_circle_and_off_the_sensor() {
    // The prototype (Figure 3 rig): the corners of the sensor lie outside the image of the
    // cone's rim; positions beyond the sensor itself are accepted by the backward tracer and
    // must still end in fates.
    let rig = common::prototype(6.0, 8.0, 6.0, common::focus(1000.0));
    let (w, h) = (
        rig.camera.sensor.width_px as f64,
        rig.camera.sensor.height_px as f64,
    );
    for pixel in [
        Vec2::new(0.0, 0.0),
        Vec2::new(w - 1.0, h - 1.0),
        Vec2::new(-500.0, 30.0),
        Vec2::new(1e6, -1e6),
    ] {
        let counts = footprint(&rig, pixel);
        assert_eq!(
            counts.rays_of(PathClass::Direct),
            0,
            "{pixel:?} sees the mirror"
        );
    }
    render_window(&rig, (0, 0));
    render_window(
        &rig,
        (rig.camera.sensor.width_px, rig.camera.sensor.height_px),
    );
}

#[test]
fn world_points_inside_the_mirror_and_behind_the_camera() {
    let rig = common::prototype(6.0, 8.0, 6.0, common::focus(1000.0));
    // Inside the solid cone body: every ray leaves through the surface from the inside
    // (its back) or through the base; nothing reaches the sensor.
    let inside = Vec3::new(1.0, 0.5, 20.0);
    assert!(rig.mirror.contains(&inside));
    let (collected, counts) = spot(&rig, inside);
    assert_eq!(collected, [0.0; 3], "{counts:?}");
    // Behind the camera, on the axis and off it: the lens faces away; no image either.
    for behind in [Vec3::new(0.0, 0.0, -200.0), Vec3::new(30.0, -20.0, -50.0)] {
        let (collected, counts) = spot(&rig, behind);
        assert_eq!(collected, [0.0; 3], "{behind:?}: {counts:?}");
    }
    // In the plane of the lens, just beside its rim.
    let (collected, _) = spot(&rig, Vec3::new(5.0, 0.0, rig.camera.lens_z_system));
    assert_eq!(collected, [0.0; 3]);
}

#[test]
fn zero_area_pupil_gives_counted_fates_and_an_empty_spot() {
    // A scene cannot ask for a stop of radius 0 (a scene error, crates/scene/tests/errors.rs);
    // built directly, the rig must still give counted fates and empty, finite statistics.
    let mut rig = common::prototype(6.0, 8.0, 6.0, common::focus(1000.0));
    rig.camera = katoptra_optics::Camera::new(
        rig.camera.lens,
        ApertureStop {
            radius_mm: 0.0,
            z_mm: 6.0,
        },
        rig.camera.sensor,
        -rig.camera.lens_z_system,
    );
    let w = direction_from_az_el(0.5, 5f64.to_radians()) * 1000.0;
    let (collected, _) = spot(&rig, w);
    assert_eq!(collected, [0.0; 3]);
    let c = rig.camera.sensor.principal_point_px;
    // Every sample of a zero-radius stop is its centre: the chief ray. All of them share one
    // fate.
    let counts = footprint(&rig, c + Vec2::new(200.0, 0.0));
    assert_eq!(
        counts.rays.iter().filter(|&&n| n > 0).count(),
        1,
        "{counts:?}"
    );
    render_window(&rig, (c.x as u32 + 200, c.y as u32));
}

/// The prototype cone as a mesh, with `extra` degenerate triangles appended.
fn mesh_rig(flip: bool, degenerate: bool) -> (Rig, usize) {
    let rig = common::small_cone(10.0, 4.0, 40.0);
    let shape = rig.mirror.reference_shape().unwrap().clone();
    let mut soup: TriangleSoup = shape.tessellate(96, 24);
    let n = soup.vertices.len() as u32;
    let mut added = 0;
    if degenerate {
        // Zero area three ways: a repeated index, three equal points, three collinear points.
        let a = soup.vertices[5];
        let b = soup.vertices[40];
        soup.vertices.push(a);
        soup.vertices.push((a + b) / 2.0);
        soup.vertices.push(b);
        if !soup.normals.is_empty() {
            let nn = soup.normals[5];
            soup.normals.extend([nn, nn, nn]);
        }
        soup.indices
            .extend([[5, 5, 40], [n, n, n], [n, n + 1, n + 2], [5, n, n + 1]]);
        added = 4;
    }
    let mesh = MeshMirror::new(soup, MeshNormals::Interpolated, flip).unwrap();
    assert_eq!(mesh.degenerate_triangles, added);
    let rig = Rig {
        camera: rig.camera.clone(),
        mirror: Mirror::new(
            MirrorGeometry::Mesh {
                mesh: std::sync::Arc::new(mesh),
                reference: Some(shape),
            },
            1.0,
            Isometry3::identity(),
        ),
        occluders: vec![],
    };
    (rig, added)
}

#[test]
fn mesh_with_degenerate_triangles_images_like_the_clean_mesh() {
    let (clean, _) = mesh_rig(false, false);
    let (dirty, added) = mesh_rig(false, true);
    assert_eq!(added, 4);
    let w = direction_from_az_el(0.3, 6f64.to_radians()) * 40.0;
    let (a, _) = spot(&clean, w);
    let (b, _) = spot(&dirty, w);
    // The degenerate triangles are dropped at construction: the same rays, the same spot.
    assert_eq!(a, b);
    assert!(a[0] > 0.0);
    let p = landing(&dirty, w);
    footprint(&dirty, p);
    render_window(&dirty, (p.x as u32, p.y as u32));
}

#[test]
fn mesh_with_flipped_normals_absorbs_on_its_back() {
    // Flipped winding: the camera sees the mesh's back everywhere, which absorbs. Every
    // backward ray that meets the mirror is blocked by the mirror; no image is formed.
    let (good, _) = mesh_rig(false, false);
    let (flipped, _) = mesh_rig(true, false);
    let w = direction_from_az_el(0.3, 6f64.to_radians()) * 40.0;
    let p = landing(&good, w);
    let (collected, counts) = spot(&flipped, w);
    assert_eq!(collected[0] + collected[1], 0.0, "{counts:?}");
    assert!(counts.blocked_by_mirror > 0, "{counts:?}");
    let counts = footprint(&flipped, p);
    assert_eq!(
        counts.rays_of(PathClass::Direct) + counts.rays_of(PathClass::Ghost),
        0
    );
    assert!(counts.blocked_by_mirror > 0);
    render_window(&flipped, (p.x as u32, p.y as u32));
    // The same fate from the single-ray tracer.
    let ray = flipped.camera.chief_ray(p).unwrap();
    let end = katoptra_trace::path::backward_path(&flipped, ray);
    assert_eq!(
        end.fate(flipped.camera.sensor.image_offset_mm(p)),
        Fate::Blocked(BlockReason::MirrorBack)
    );
}

#[test]
fn axial_world_point_on_a_paraboloid_rig() {
    // The telecentric camera looks up the axis at the paraboloid's convex vertex; a point on
    // the axis far beyond the camera sends its axial ray straight into the vertex, head-on
    // (the intersection's leading coefficient vanishes there) and back down the axis. The
    // spot sits on the principal point, where the image azimuth is undefined, so the rays
    // split between direct and ghost by round-off: count them together. (The point at
    // 1e8 mm is `known_answers.rs::paraboloid_with_orthographic_camera_focuses_an_axial_point_at_infinity`.)
    let rig = common::paraboloid_orthographic(10.0, 40.0);
    let c = rig.camera.sensor.principal_point_px;
    for z in [-5000.0, -1e12] {
        let w = Vec3::new(0.0, 0.0, z);
        let (collected, _) = spot(&rig, w);
        assert!(collected[0] + collected[1] > 0.0, "z {z}");
    }
    // The single axial ray: reflected at the vertex, it returns along the axis to the
    // principal point.
    let ray = katoptra_optics::Ray::new(Vec3::new(0.0, 0.0, -5000.0), Vec3::z());
    let (fate, hit, throughput) = katoptra_trace::path::forward_fate(&rig, ray);
    assert!(matches!(fate, Fate::Direct | Fate::Ghost), "{fate:?}");
    let hit = hit.expect("the axial ray lands");
    assert!((hit.pixel - c).norm() < 1e-6, "{:?} vs {c:?}", hit.pixel);
    assert_eq!(throughput, 1.0);
    footprint(&rig, c);
    render_window(&rig, (c.x as u32, c.y as u32));
}

#[test]
fn hyperboloid_with_k_close_to_two() {
    // k -> 2+ flattens the sheet toward the plane z = -c/2 (q = -2/(k-2) -> -inf). The
    // quadric's coefficients grow as 1/(k-2); k = 2 + 1e-9 must still trace cleanly.
    for k in [2.0 + 1e-3, 2.0 + 1e-6, 2.0 + 1e-9] {
        let mut rig = common::paraboloid_orthographic(10.0, 40.0);
        let shape =
            MirrorShape::Quadric(Quadric::new(QuadricKind::Hyperboloid { k, c: 60.0 }, 30.0));
        rig.mirror = Mirror::new(MirrorGeometry::Analytic(shape), 1.0, Isometry3::identity());
        let (lens_from, f) = (100.0, 6.0);
        rig.camera = katoptra_optics::Camera::new(
            katoptra_optics::ThinLens::new(f, 3.0),
            ApertureStop {
                radius_mm: 1.0,
                z_mm: 0.0,
            },
            common::xc77(common::focus(200.0)),
            lens_from,
        );
        for el in [-30.0f64, 0.0, 20.0] {
            spot(&rig, direction_from_az_el(0.7, el.to_radians()) * 500.0);
        }
        let c = rig.camera.sensor.principal_point_px;
        for pixel in [c, c + Vec2::new(100.0, 50.0), c + Vec2::new(300.0, 0.0)] {
            footprint(&rig, pixel);
        }
        render_window(&rig, (c.x as u32 + 100, c.y as u32));
    }
}
