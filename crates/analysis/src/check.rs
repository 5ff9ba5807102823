//! `katoptra check`: what a designer wants to see of a rig before tracing anything.

use katoptra_optics::math::{elevation, reflect};
use katoptra_optics::mirror::QuadricKind;
use katoptra_optics::{EntrancePupil, MirrorGeometry, MirrorShape, Rig, SurfaceSide, Vec2, Vec3};
use katoptra_scene::LoadedScene;
use serde::Serialize;

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FieldOfView {
    /// Null where the chief ray of the grid's edge does not pass the lens (vignetted).
    pub horizontal: Option<f64>,
    pub vertical: Option<f64>,
    pub diagonal: Option<f64>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PupilReport {
    /// The entrance pupil is at infinity (object-space telecentric, orthographic camera).
    pub at_infinity: bool,
    /// Axial position in the system frame (mm); null at infinity.
    pub z_system_mm: Option<f64>,
    /// Distance from the mirror's nominal viewpoint toward the camera (mm): 0 means the
    /// pupil centre is at the viewpoint (the cone tip).
    pub distance_from_viewpoint_mm: Option<f64>,
    pub diameter_mm: Option<f64>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ConeReport {
    pub apex_angle_deg: f64,
    pub height_mm: f64,
    pub tip_truncation_mm: f64,
    pub base_radius_mm: f64,
    /// BRIEF claim 7 (the paper's Fig. 6): `[alpha - 90 - phi/2, alpha - 90]` degrees with
    /// `phi` the camera's vertical field of view.
    pub elevation_range_formula_deg: Option<[f64; 2]>,
    /// The same range from the chief rays of the sensor's central column, traced through
    /// the entrance pupil and reflected off the cone; null when none reflects.
    pub elevation_range_traced_deg: Option<[f64; 2]>,
    /// The range over the whole sensor (a grid of chief rays and the central column).
    pub elevation_range_traced_full_sensor_deg: Option<[f64; 2]>,
    /// Why no chief ray reflects, when none does.
    pub note: Option<String>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ConicReport {
    /// Foci on the mirror axis (system frame z, mm); a paraboloid has one at finite distance.
    pub foci_z_system_mm: Vec<f64>,
    /// The entrance pupil centre (the camera's viewpoint) minus the focus the camera should
    /// look through (the far focus of a hyperboloid or ellipsoid); null for a paraboloid,
    /// whose camera should be orthographic, and for a sphere.
    pub viewpoint_minus_camera_focus_mm: Option<[f64; 3]>,
    pub single_viewpoint_configuration: bool,
    pub note: String,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MeshReport {
    pub triangles: usize,
    pub vertices: usize,
    pub degenerate_triangles_dropped: usize,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CheckReport {
    pub scene: Option<String>,
    pub description: Option<String>,
    pub focal_length_mm: f64,
    pub lens_clear_radius_mm: f64,
    pub stop_radius_mm: f64,
    /// Stop plane in the camera frame (mm, + toward the mirror).
    pub stop_z_camera_mm: f64,
    pub sensor_size_px: [u32; 2],
    pub sensor_size_mm: [f64; 2],
    pub principal_point_px: [f64; 2],
    pub sensor_distance_mm: f64,
    /// Object distance in focus, from the lens (mm); null when at infinity.
    pub focused_object_distance_mm: Option<f64>,
    /// The focused plane's system z (mm); null when at infinity.
    pub focused_plane_z_system_mm: Option<f64>,
    pub lens_center_z_system_mm: f64,
    pub front_focal_point_z_system_mm: f64,
    /// Object-space field of view from the entrance pupil (degrees, edge to edge of the
    /// pixel grid); null for an orthographic camera.
    pub fov_deg: Option<FieldOfView>,
    /// For an orthographic camera: the object-space field diameter at the lens (mm).
    pub orthographic_field_mm: Option<FieldOfView>,
    pub entrance_pupil: PupilReport,
    /// `f / D_pupil` (for a pupil at infinity, `f / (2 a)`).
    pub f_number: f64,
    pub working_f_number: f64,
    pub mirror_kind: String,
    pub mirror_representation: String,
    pub reflectance: f64,
    pub cone: Option<ConeReport>,
    pub conic: Option<ConicReport>,
    pub mesh: Option<MeshReport>,
    pub occluders: Vec<String>,
    pub warnings: Vec<String>,
}

/// What a pixel's chief ray meets first, outside the camera.
#[derive(Clone, Copy, Debug, PartialEq)]
enum ChiefFate {
    /// Reflected by the mirror's front, into this world elevation (deg).
    Reflects(f64),
    /// Stopped by the camera (stop, lens rim), or leaving it away from the lens plane.
    Camera,
    /// Passes beside the mirror.
    Misses,
    /// Meets the cone's tip or an absorbing face of the mirror's body.
    Absorbed,
    /// Meets the back of the reflective surface.
    Back,
}

fn chief_fate(rig: &Rig, pixel: Vec2) -> ChiefFate {
    let Ok(ray) = rig.camera.chief_ray(pixel) else {
        return ChiefFate::Camera;
    };
    match rig.mirror.intersect(&ray, f64::INFINITY) {
        None => ChiefFate::Misses,
        Some(hit) => match hit.side {
            SurfaceSide::Front => {
                ChiefFate::Reflects(elevation(&reflect(&ray.dir, &hit.normal)).to_degrees())
            }
            SurfaceSide::Absorber => ChiefFate::Absorbed,
            SurfaceSide::Back => ChiefFate::Back,
        },
    }
}

impl ChiefFate {
    /// Elevation (deg) of the world ray the chief ray becomes after reflecting off the
    /// mirror, `None` when it does not reflect.
    fn elevation_deg(self) -> Option<f64> {
        match self {
            ChiefFate::Reflects(e) => Some(e),
            _ => None,
        }
    }
}

/// Why none of the chief rays whose `fates` are given reflects; `None` when one does. When
/// every one meets the tip (the pupil at the tip), the reason the paper's pinhole model has
/// no image at all.
fn no_reflection_note(fates: &[ChiefFate]) -> Option<String> {
    if fates.iter().any(|f| matches!(f, ChiefFate::Reflects(_))) {
        return None;
    }
    let count = |f: ChiefFate| fates.iter().filter(|&&x| x == f).count();
    let n = fates.len();
    if count(ChiefFate::Absorbed) == n {
        return Some(
            "no chief ray reflects: every ray through the entrance pupil centre meets the cone's tip \
             (or its truncation face), so a pinhole camera there sees nothing; only the finite pupil \
             collects light"
                .to_string(),
        );
    }
    let parts: Vec<String> = [
        (
            ChiefFate::Absorbed,
            "meet the cone's tip or an absorbing face",
        ),
        (ChiefFate::Misses, "pass beside the mirror"),
        (ChiefFate::Back, "meet the back of the mirror"),
        (ChiefFate::Camera, "are stopped in the camera"),
    ]
    .iter()
    .filter(|(f, _)| count(*f) > 0)
    .map(|&(f, what)| format!("{} {what}", count(f)))
    .collect();
    Some(format!(
        "no chief ray reflects: of the central column's {n} chief rays, {}",
        parts.join(", ")
    ))
}

fn range(values: impl Iterator<Item = f64>) -> Option<[f64; 2]> {
    values.fold(None, |acc: Option<[f64; 2]>, v| match acc {
        None => Some([v, v]),
        Some([lo, hi]) => Some([lo.min(v), hi.max(v)]),
    })
}

pub fn check_report(scene: &LoadedScene) -> CheckReport {
    let rig = &scene.rig;
    let cam = &rig.camera;
    let sensor = &cam.sensor;
    let (w, h) = (sensor.width_px as f64, sensor.height_px as f64);
    let centre = sensor.principal_point_px;
    let pupil = cam.entrance_pupil();
    // Field of view between the chief rays through the grid's edges.
    let edges = [
        (Vec2::new(-0.5, centre.y), Vec2::new(w - 0.5, centre.y)),
        (Vec2::new(centre.x, -0.5), Vec2::new(centre.x, h - 0.5)),
        (Vec2::new(-0.5, -0.5), Vec2::new(w - 0.5, h - 0.5)),
    ];
    let (fov_deg, orthographic_field_mm) = match pupil {
        EntrancePupil::Finite { .. } => {
            let angle = |(a, b): (Vec2, Vec2)| match (cam.chief_ray(a), cam.chief_ray(b)) {
                (Ok(ra), Ok(rb)) => Some(ra.dir.angle(&rb.dir).to_degrees()),
                _ => None,
            };
            let fov = FieldOfView {
                horizontal: angle(edges[0]),
                vertical: angle(edges[1]),
                diagonal: angle(edges[2]),
            };
            (Some(fov), None)
        }
        EntrancePupil::AtInfinity { .. } => {
            let span = |(a, b): (Vec2, Vec2)| match (cam.chief_ray(a), cam.chief_ray(b)) {
                (Ok(ra), Ok(rb)) => Some((ra.origin - rb.origin).norm()),
                _ => None,
            };
            (
                None,
                Some(FieldOfView {
                    horizontal: span(edges[0]),
                    vertical: span(edges[1]),
                    diagonal: span(edges[2]),
                }),
            )
        }
    };
    let entrance_pupil = match pupil {
        EntrancePupil::Finite { z_mm, radius_mm } => PupilReport {
            at_infinity: false,
            z_system_mm: Some(cam.lens_z_system + z_mm + 0.0),
            distance_from_viewpoint_mm: Some(-(cam.lens_z_system + z_mm) + 0.0),
            diameter_mm: Some(2.0 * radius_mm),
        },
        EntrancePupil::AtInfinity { .. } => PupilReport {
            at_infinity: true,
            z_system_mm: None,
            distance_from_viewpoint_mm: None,
            diameter_mm: None,
        },
    };
    let f = cam.lens.focal_length_mm;
    let f_number = match pupil {
        EntrancePupil::Finite { radius_mm, .. } => f / (2.0 * radius_mm),
        EntrancePupil::AtInfinity { .. } => f / (2.0 * cam.stop.radius_mm),
    };
    let focused = cam.focused_object_distance_mm();
    let shape = rig.mirror.reference_shape();
    let cone = match shape {
        Some(MirrorShape::Cone(c)) => {
            let alpha = (2.0 * c.half_angle).to_degrees();
            let formula = fov_deg
                .as_ref()
                .and_then(|fov| fov.vertical)
                .map(|v| [alpha - 90.0 - v / 2.0, alpha - 90.0]);
            // Every row of the central column, from edge to edge (the chief ray through the
            // principal point itself hits the tip and is absorbed).
            let rows = sensor.height_px as usize;
            let column: Vec<Vec2> = (0..=rows)
                .map(|i| Vec2::new(centre.x, -0.5 + h * i as f64 / rows as f64))
                .collect();
            // A grid over the whole sensor, plus that column.
            let (nx, ny) = (96, 64);
            let grid = (0..=ny).flat_map(|j| {
                (0..=nx).map(move |i| {
                    Vec2::new(
                        -0.5 + w * i as f64 / nx as f64,
                        -0.5 + h * j as f64 / ny as f64,
                    )
                })
            });
            let column_fates: Vec<ChiefFate> = column.iter().map(|&p| chief_fate(rig, p)).collect();
            let column_elevations = column_fates.iter().filter_map(|f| f.elevation_deg());
            Some(ConeReport {
                apex_angle_deg: alpha,
                height_mm: c.z_base,
                tip_truncation_mm: c.z_tip,
                base_radius_mm: c.radial_range().1,
                elevation_range_formula_deg: formula,
                elevation_range_traced_deg: range(column_elevations.clone()),
                elevation_range_traced_full_sensor_deg: range(
                    grid.filter_map(|p| chief_fate(rig, p).elevation_deg())
                        .chain(column_elevations),
                ),
                note: no_reflection_note(&column_fates),
            })
        }
        _ => None,
    };
    let conic = match shape {
        Some(MirrorShape::Quadric(q)) => {
            let to_system = |z: f64| {
                rig.mirror
                    .system_from_mirror
                    .transform_point(&Vec3::new(0.0, 0.0, z).into())
                    .coords
            };
            let foci: Vec<Vec3> = match q.foci() {
                Some((a, Some(b))) => vec![to_system(a), to_system(b)],
                Some((a, None)) => vec![to_system(a)],
                None => vec![],
            };
            let viewpoint = cam.viewpoint_system();
            let (offset, single, note) = match q.kind {
                QuadricKind::Paraboloid { .. } => {
                    let ortho = matches!(pupil, EntrancePupil::AtInfinity { .. });
                    (
                        None,
                        ortho,
                        if ortho {
                            "paraboloid with an orthographic camera: single viewpoint at the focus"
                                .to_string()
                        } else {
                            "a paraboloid needs an orthographic camera (stop at the back focal plane) for a single viewpoint".to_string()
                        },
                    )
                }
                QuadricKind::Hyperboloid { .. } | QuadricKind::Ellipsoid { .. } => {
                    let off = viewpoint.map(|v| v - foci[1]);
                    let single = off.is_some_and(|o| o.norm() < 1e-6);
                    let note = match off {
                        Some(o) if single => format!(
                            "the camera's viewpoint is at the far focus (within {:.1e} mm): single viewpoint",
                            o.norm()
                        ),
                        Some(o) => format!(
                            "the camera's viewpoint is {:.3} mm from the far focus: no single viewpoint",
                            o.norm()
                        ),
                        None => {
                            "an orthographic camera has no viewpoint at the far focus".to_string()
                        }
                    };
                    (off.map(|o| [o.x, o.y, o.z]), single, note)
                }
                QuadricKind::Sphere { .. } => {
                    (None, false, "a sphere has no single viewpoint".to_string())
                }
            };
            Some(ConicReport {
                foci_z_system_mm: foci.iter().map(|p| p.z).collect(),
                viewpoint_minus_camera_focus_mm: offset,
                single_viewpoint_configuration: single,
                note,
            })
        }
        _ => None,
    };
    let mesh = match &rig.mirror.geometry {
        MirrorGeometry::Mesh { mesh, .. } => Some(MeshReport {
            triangles: mesh.triangle_count(),
            vertices: mesh.vertex_count(),
            degenerate_triangles_dropped: mesh.degenerate_triangles,
        }),
        MirrorGeometry::Analytic(_) => None,
    };
    let spec = &scene.spec;
    // `x + 0.0` turns -0.0 into 0.0 for display.
    let z = |x: f64| x + 0.0;
    CheckReport {
        scene: scene.source.as_ref().map(|p| p.display().to_string()),
        description: spec.description.clone(),
        focal_length_mm: f,
        lens_clear_radius_mm: cam.lens.clear_radius_mm,
        stop_radius_mm: cam.stop.radius_mm,
        stop_z_camera_mm: cam.stop.z_mm,
        sensor_size_px: [sensor.width_px, sensor.height_px],
        sensor_size_mm: [sensor.size_mm().x, sensor.size_mm().y],
        principal_point_px: [centre.x, centre.y],
        sensor_distance_mm: sensor.distance_mm,
        focused_object_distance_mm: focused.is_finite().then_some(focused),
        focused_plane_z_system_mm: focused.is_finite().then_some(cam.lens_z_system + focused),
        lens_center_z_system_mm: z(cam.lens_z_system),
        front_focal_point_z_system_mm: z(cam.lens_z_system + f),
        fov_deg,
        orthographic_field_mm,
        entrance_pupil,
        f_number,
        working_f_number: cam.working_f_number(),
        mirror_kind: spec.mirror.kind.name().to_string(),
        mirror_representation: spec.mirror.representation.name().to_string(),
        reflectance: rig.mirror.reflectance,
        cone,
        conic,
        mesh,
        occluders: rig.occluders.iter().map(|o| o.name.clone()).collect(),
        warnings: scene.warnings.clone(),
    }
}
