//! The semantic pass and construction: range and consistency checks that span fields,
//! then the optics objects (camera, mirror, occluders, world). Every problem is collected;
//! nothing is built from a value that failed a check.

use crate::error::SceneError;
use crate::image_io::load_texture;
use crate::mesh_cache::MeshCache;
use crate::mesh_io::load_mesh;
use crate::spec::*;
use katoptra_optics::mirror::{
    Cone, MeshError, MeshMirror, MeshNormals, MirrorGeometry, MirrorShape, PlaneMirror, Quadric,
    QuadricKind, TriangleSoup,
};
use katoptra_optics::world::{Pattern, StripeAxis, Stripes, Texture, World, WorldObject};
use katoptra_optics::{
    ApertureStop, Camera, Mirror, Occluder, OccluderShape, Rig, Sensor, ThinLens, Vec2, Vec3,
};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A number for a message: integers as integers, others to 6 decimals without trailing
/// zeros (`6`, `2.5`, `0.272727`).
pub fn num(x: f64) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    if x == x.trunc() && x.abs() < 1e15 {
        return format!("{}", if x == 0.0 { 0.0 } else { x });
    }
    if x.abs() >= 1e15 || x.abs() < 1e-6 {
        return format!("{x:e}");
    }
    let s = format!("{x:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" || s.is_empty() {
        format!("{x:e}")
    } else {
        s.to_string()
    }
}

fn article(word: &str) -> &'static str {
    if word.starts_with(['a', 'e', 'i', 'o', 'u']) {
        "an"
    } else {
        "a"
    }
}

/// The least `k - 2` a hyperboloid may have (see the check in `mirror_shape`).
const HYPERBOLOID_MIN_K_MINUS_2: f64 = 1e-9;

/// `v` at unit length, divided by its largest component first so that the squares cannot
/// underflow or overflow (a plane's normal `[-1e-300, 0, 0]` was "zero", and `[1e300, 0,
/// 0]` too); `None` for a zero vector (the schema has made every component finite).
fn unit(v: Vec3) -> Option<Vec3> {
    let largest = v.amax();
    (largest > 0.0 && largest.is_finite()).then(|| (v / largest).normalize())
}

fn pos(x: f64) -> bool {
    x.is_finite() && x > 0.0
}

pub(crate) struct Built {
    pub rig: Rig,
    pub world: World,
    pub warnings: Vec<String>,
    pub inputs: Vec<(String, PathBuf)>,
}

struct Ctx<'a> {
    base_dir: &'a Path,
    /// Meshes shared with other loads (`crate::load_scene_str_with`).
    meshes: Option<&'a MeshCache>,
    errors: Vec<SceneError>,
    warnings: Vec<String>,
    textures: HashMap<PathBuf, Arc<Texture>>,
    /// The files the scene reads, each with the JSON path that names it.
    inputs: Vec<(String, PathBuf)>,
}

impl Ctx<'_> {
    fn err(&mut self, path: impl Into<String>, message: impl Into<String>) {
        self.errors.push(SceneError::new(path, message));
    }

    fn warn(&mut self, path: &str, message: impl AsRef<str>) {
        self.warnings.push(format!("{path}: {}", message.as_ref()));
    }

    /// `MeshMirror::new`, through the shared cache when the load has one.
    fn mesh(
        &self,
        soup: TriangleSoup,
        normals: MeshNormals,
        flip: bool,
    ) -> Result<Arc<MeshMirror>, MeshError> {
        match self.meshes {
            Some(cache) => cache.build(soup, normals, flip),
            None => MeshMirror::new(soup, normals, flip).map(Arc::new),
        }
    }
}

pub(crate) fn build(
    spec: &SceneSpec,
    base_dir: &Path,
    meshes: Option<&MeshCache>,
) -> Result<Built, Vec<SceneError>> {
    let mut cx = Ctx {
        base_dir,
        meshes,
        errors: Vec::new(),
        warnings: Vec::new(),
        textures: HashMap::new(),
        inputs: Vec::new(),
    };
    let camera = build_camera(&mut cx, &spec.camera);
    let mirror = build_mirror(&mut cx, &spec.mirror);
    if let (Some(camera), Some((_, nearest))) = (&camera, &mirror) {
        check_clearance(&mut cx, &spec.camera, camera, nearest);
    }
    let lens_from_viewpoint = spec.camera.lens_center_from_viewpoint_mm;
    let occluders: Vec<Option<Occluder>> = spec
        .occluders
        .iter()
        .enumerate()
        .map(|(i, o)| build_occluder(&mut cx, i, o, lens_from_viewpoint))
        .collect();
    let world = build_world(&mut cx, &spec.world);
    if !cx.errors.is_empty() {
        return Err(cx.errors);
    }
    match (
        camera,
        mirror,
        world,
        occluders.into_iter().collect::<Option<Vec<_>>>(),
    ) {
        (Some(camera), Some((mirror, _)), Some(world), Some(occluders)) => Ok(Built {
            rig: Rig {
                camera,
                mirror,
                occluders,
            },
            world,
            warnings: cx.warnings,
            inputs: cx.inputs,
        }),
        // A part was not built because of a value the structural pass reports.
        _ => Err(Vec::new()),
    }
}

/// The stop radius, its axial position (camera frame) and the sensor distance, or `None`
/// when an input is invalid (already reported by the schema or here).
fn build_camera(cx: &mut Ctx, c: &CameraSpec) -> Option<Camera> {
    let f = c.lens.focal_length_mm;
    let f_ok = pos(f);
    let clear = c.lens.clear_radius_mm;
    let clear_ok = pos(clear);
    if !c.lens_center_from_viewpoint_mm.is_finite() {
        cx.err("camera.lens_center_from_viewpoint_mm", "must be finite");
    }

    // The stop radius.
    let radius = match (c.stop.f_number, c.stop.radius_mm) {
        (Some(n), None) => match (n.is_finite() && n >= 0.5 && f_ok).then(|| f / (2.0 * n)) {
            // Below MIN_STOP_RADIUS_MM (2N overflows to infinity for N > f64::MAX / 2, and
            // f / 2N underflows to a zero-area pupil, issue #8).
            Some(r) if !(pos(r) && r >= MIN_STOP_RADIUS_MM) => {
                cx.err(
                    "camera.stop.f_number",
                    format!(
                        "so large that the stop radius f / (2 N) is {} mm, below the {} mm \
                         smallest stop (f = {} mm allows N up to {}), got {}",
                        num(r),
                        num(MIN_STOP_RADIUS_MM),
                        num(f),
                        num(f / (2.0 * MIN_STOP_RADIUS_MM)),
                        num(n)
                    ),
                );
                None
            }
            radius => radius,
        },
        (None, Some(r)) => pos(r).then_some(r),
        _ => {
            cx.err("camera.stop", "give exactly one of f_number and radius_mm");
            None
        }
    };

    // The stop's axial position.
    let position_name = match c.stop.position {
        StopPosition::Lens => "lens",
        StopPosition::FrontFocalPlane => "front_focal_plane",
        StopPosition::BackFocalPlane => "back_focal_plane",
        StopPosition::Offset => "offset",
    };
    let z_stop = match c.stop.position {
        StopPosition::Lens => Some(0.0),
        StopPosition::FrontFocalPlane => f_ok.then_some(f),
        StopPosition::BackFocalPlane => f_ok.then_some(-f),
        StopPosition::Offset => match c.stop.offset_mm {
            Some(z) if z.is_finite() => Some(z),
            Some(_) => {
                cx.err("camera.stop.offset_mm", "must be finite");
                None
            }
            None => {
                cx.err(
                    "camera.stop.offset_mm",
                    "required when camera.stop.position is \"offset\"",
                );
                None
            }
        },
    };
    if c.stop.position != StopPosition::Offset && c.stop.offset_mm.is_some() {
        cx.err(
            "camera.stop.offset_mm",
            format!("only used with position \"offset\" (the position is \"{position_name}\")"),
        );
    }

    // The sensor distance.
    let s_i = match (c.sensor.distance_mm, c.focus_distance_mm) {
        (Some(d), None) => {
            if !pos(d) || !f_ok {
                None
            } else if d < f {
                cx.err(
                    "camera.sensor.distance_mm",
                    format!(
                        "no real image forms: the sensor must be at least one focal length ({} mm) behind the lens, got {}",
                        num(f),
                        num(d)
                    ),
                );
                None
            } else {
                Some(d)
            }
        }
        (None, Some(s_o)) => {
            if !pos(s_o) || !f_ok {
                None
            } else if s_o <= f {
                cx.err(
                    "camera.focus_distance_mm",
                    format!(
                        "no real image forms: the focused object must be more than one focal length ({} mm) in front of the lens, got {}",
                        num(f),
                        num(s_o)
                    ),
                );
                None
            } else {
                let s_i = s_o * f / (s_o - f);
                if s_i.is_finite() {
                    Some(s_i)
                } else {
                    cx.err(
                        "camera.focus_distance_mm",
                        format!("too close to the focal length ({} mm): the sensor distance is not finite", num(f)),
                    );
                    None
                }
            }
        }
        _ => {
            cx.err(
                "camera",
                "give exactly one of sensor.distance_mm and focus_distance_mm",
            );
            None
        }
    };

    if let (Some(a), true) = (radius, clear_ok)
        && a > clear
    {
        cx.err(
            "camera.stop",
            format!(
                "the stop radius {} mm is larger than the lens clear radius {} mm",
                num(a),
                num(clear)
            ),
        );
    }
    let stop_path = if c.stop.position == StopPosition::Offset {
        "camera.stop.offset_mm"
    } else {
        "camera.stop.position"
    };
    if let (Some(z), Some(s_i)) = (z_stop, s_i) {
        if z < 0.0 && -z >= s_i {
            cx.err(
                stop_path,
                format!(
                    "a stop behind the lens must lie between the lens and the sensor: the stop is {} mm behind the lens, the sensor {} mm",
                    num(-z),
                    num(s_i)
                ),
            );
        }
        if z > 0.0 && f_ok {
            let den = z * (1.0 - s_i / f) + s_i;
            if den.abs() <= 1e-9 * s_i {
                cx.err(
                    "camera.stop",
                    format!(
                        "the stop ({} mm in front of the lens) lies on the focused object plane, which is conjugate to the sensor: every ray to a sensor point crosses the stop at one point; move the stop or refocus",
                        num(z)
                    ),
                );
            }
        }
    }

    let w = c.sensor.width_px;
    let h = c.sensor.height_px;
    let principal = match c.sensor.principal_point_px {
        Some([x, y]) => Vec2::new(x, y),
        None => Sensor::default_principal_point(w, h),
    };
    // The lens axis meets a real sensor on it; one grid size of slack keeps a decentred
    // axis possible. Farther off, the image has no centre to measure radius and azimuth
    // about (`unwarp`: at 1e6 px off the Figure 3 sensor its fit traced for over 60 s, at
    // 1e8 it aborted allocating 4.3 GB), and from about 1e154 px the sensor coordinates'
    // squares overflow (`footprint` printed NaN azimuths at 1e300).
    let (wf, hf) = (f64::from(w), f64::from(h));
    let within = |c: f64, n: f64| (-n - 0.5..=2.0 * n - 0.5).contains(&c);
    if w >= 1 && h >= 1 && !(within(principal.x, wf) && within(principal.y, hf)) {
        cx.err(
            "camera.sensor.principal_point_px",
            format!(
                "[{}, {}] px is more than the sensor grid's own size ({w} x {h} px) off the \
                 grid; the lens axis must meet the sensor plane within -{}..{} x -{}..{} px",
                num(principal.x),
                num(principal.y),
                num(wf + 0.5),
                num(2.0 * wf - 0.5),
                num(hf + 0.5),
                num(2.0 * hf - 0.5),
            ),
        );
    }
    let sensor_ok =
        w >= 1 && h >= 1 && pos(c.sensor.pixel_pitch_x_mm) && pos(c.sensor.pixel_pitch_y_mm);
    if !(cx.errors.is_empty() && f_ok && clear_ok && sensor_ok) {
        return None;
    }
    let (a, z, s_i) = (radius?, z_stop?, s_i?);
    let camera = Camera::new(
        ThinLens::new(f, clear),
        ApertureStop {
            radius_mm: a,
            z_mm: z,
        },
        Sensor {
            width_px: w,
            height_px: h,
            pitch_x_mm: c.sensor.pixel_pitch_x_mm,
            pitch_y_mm: c.sensor.pixel_pitch_y_mm,
            distance_mm: s_i,
            principal_point_px: principal,
        },
        c.lens_center_from_viewpoint_mm,
    );
    Some(camera)
}

fn pose(p: &PoseSpec) -> Isometry3<f64> {
    let rotation = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), p.tilt_y_deg.to_radians())
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), p.tilt_x_deg.to_radians());
    Isometry3::from_parts(
        Translation3::new(p.decentre_x_mm, p.decentre_y_mm, p.axial_offset_mm),
        rotation,
    )
}

/// The analytic shape of the mirror, or `None` after reporting why not.
fn mirror_shape(cx: &mut Ctx, m: &MirrorSpec) -> Option<MirrorShape> {
    let kind = m.kind;
    let name = kind.name();
    let params = kind.parameters();
    let mut complete = true;
    for p in MIRROR_KIND_PARAMETERS {
        let belongs = params.iter().find(|(n, _)| *n == p);
        let present = m.parameter(p).is_some();
        match belongs {
            None if present => {
                cx.err(
                    format!("mirror.{p}"),
                    format!("not a parameter of {} {name} mirror", article(name)),
                );
            }
            Some((_, true)) if !present => {
                cx.err(
                    format!("mirror.{p}"),
                    format!("required for {} {name} mirror", article(name)),
                );
                complete = false;
            }
            _ => {}
        }
    }
    if !complete {
        return None;
    }
    let get = |p: &str| m.parameter(p).unwrap_or(0.0);
    match kind {
        MirrorKind::Cone => {
            let (alpha, height) = (get("apex_angle_deg"), get("height_mm"));
            let trunc = m.tip_truncation_mm.unwrap_or(0.0);
            let valid = alpha > 0.0 && alpha < 180.0 && pos(height) && trunc >= 0.0;
            if valid && trunc >= height {
                cx.err(
                    "mirror.tip_truncation_mm",
                    format!(
                        "must be less than height_mm ({}), got {}",
                        num(height),
                        num(trunc)
                    ),
                );
                return None;
            }
            valid.then(|| MirrorShape::Cone(Cone::new(alpha.to_radians(), height, trunc)))
        }
        MirrorKind::Paraboloid => {
            let (f, rim) = (get("focal_length_mm"), get("rim_radius_mm"));
            (pos(f) && pos(rim)).then(|| {
                MirrorShape::Quadric(Quadric::new(
                    QuadricKind::Paraboloid { focal_length: f },
                    rim,
                ))
            })
        }
        MirrorKind::Hyperboloid => {
            let (k, c, rim) = (get("k"), get("focal_separation_mm"), get("rim_radius_mm"));
            // As k -> 2+ the sheet flattens onto a plane and its quadric coefficients grow as
            // 1/(k - 2); within a few eps of 2 round-off flips the side of a hit (issue #8,
            // docs/reliability.md#edge-cases). 1e-9 keeps a margin of 1e6 over that.
            if k.is_finite() && k > 2.0 && k - 2.0 < HYPERBOLOID_MIN_K_MINUS_2 {
                cx.err(
                    "mirror.k",
                    format!(
                        "must exceed 2 by at least {HYPERBOLOID_MIN_K_MINUS_2:e} (closer to 2 the \
                         hyperboloid is numerically a plane: use kind \"plane\"), got {k}"
                    ),
                );
                return None;
            }
            (k.is_finite() && k > 2.0 && pos(c) && pos(rim))
                .then(|| MirrorShape::Quadric(Quadric::new(QuadricKind::Hyperboloid { k, c }, rim)))
        }
        MirrorKind::Ellipsoid => {
            let (c, a, rim) = (
                get("focal_separation_mm"),
                get("semi_major_axis_mm"),
                get("rim_radius_mm"),
            );
            if !(pos(c) && pos(a) && pos(rim)) {
                return None;
            }
            if a <= c / 2.0 {
                cx.err(
                    "mirror.semi_major_axis_mm",
                    format!(
                        "must be greater than half the focal separation ({} mm), got {}",
                        num(c / 2.0),
                        num(a)
                    ),
                );
                return None;
            }
            let b = (a * a - c * c / 4.0).sqrt();
            if rim > b {
                cx.err(
                    "mirror.rim_radius_mm",
                    format!(
                        "must be at most the ellipsoid's semi-minor axis ({} mm), got {}",
                        num(b),
                        num(rim)
                    ),
                );
                return None;
            }
            Some(MirrorShape::Quadric(Quadric::new(
                QuadricKind::Ellipsoid { c, semi_major: a },
                rim,
            )))
        }
        MirrorKind::Sphere => {
            let (r, center, rim) = (
                get("sphere_radius_mm"),
                get("center_distance_mm"),
                get("rim_radius_mm"),
            );
            if !(pos(r) && center.is_finite() && pos(rim)) {
                return None;
            }
            if rim >= r {
                cx.err(
                    "mirror.rim_radius_mm",
                    format!(
                        "must be less than the sphere radius ({} mm), got {}",
                        num(r),
                        num(rim)
                    ),
                );
                return None;
            }
            Some(MirrorShape::Quadric(Quadric::new(
                QuadricKind::Sphere { radius: r, center },
                rim,
            )))
        }
        MirrorKind::Plane => {
            let (d, rim) = (get("distance_mm"), get("rim_radius_mm"));
            (d.is_finite() && pos(rim)).then_some(MirrorShape::Plane(PlaneMirror {
                distance: d,
                radius: rim,
            }))
        }
    }
}

/// The mirror and its nearest point to the camera.
fn build_mirror(cx: &mut Ctx, m: &MirrorSpec) -> Option<(Mirror, Nearest)> {
    let shape = mirror_shape(cx, m);
    let repr = m.representation;
    if repr != Representation::File {
        if m.file.is_some() {
            cx.err(
                "mirror.file",
                format!(
                    "only used with representation \"file\" (the representation is \"{}\")",
                    repr.name()
                ),
            );
        }
        if m.file_unit_mm.is_some() {
            cx.err(
                "mirror.file_unit_mm",
                format!(
                    "only used with representation \"file\" (the representation is \"{}\")",
                    repr.name()
                ),
            );
        }
    }
    if repr == Representation::Analytic && m.mesh.is_some() {
        cx.err(
            "mirror.mesh",
            "only used with representation \"mesh\" or \"file\" (the representation is \"analytic\")",
        );
    }
    let mesh_spec = m.mesh.clone().unwrap_or_default();
    let normals = match mesh_spec.normals {
        NormalsSpec::Interpolated => MeshNormals::Interpolated,
        NormalsSpec::Flat => MeshNormals::Flat,
    };
    let reflectance_ok = (0.0..=1.0).contains(&m.reflectance);
    let pose_ok = [
        m.pose.decentre_x_mm,
        m.pose.decentre_y_mm,
        m.pose.axial_offset_mm,
        m.pose.tilt_x_deg,
        m.pose.tilt_y_deg,
    ]
    .iter()
    .all(|x| x.is_finite());
    let system_from_mirror = pose(&m.pose);

    let geometry = match repr {
        Representation::Analytic => shape.clone().map(MirrorGeometry::Analytic),
        Representation::Mesh => {
            let az = mesh_spec.azimuth_segments;
            let mer = mesh_spec.meridional_segments;
            let triangles = 2 * az as u64 * mer as u64;
            if triangles > MAX_TESSELLATION_TRIANGLES {
                cx.err(
                    "mirror.mesh",
                    format!(
                        "azimuth_segments x meridional_segments gives {triangles} triangles; at most {MAX_TESSELLATION_TRIANGLES} are allowed"
                    ),
                );
                None
            } else if az < 3 || mer < 1 {
                None
            } else {
                shape.clone().and_then(|s| {
                    let soup = s.tessellate(az, mer);
                    match cx.mesh(soup, normals, mesh_spec.flip_normals) {
                        Ok(mesh) => {
                            mesh_warnings(cx, &mesh, mesh_spec.flip_normals, "the tessellation");
                            Some(MirrorGeometry::Mesh {
                                mesh,
                                reference: Some(s),
                            })
                        }
                        Err(e) => {
                            cx.err("mirror.mesh", format!("the tessellated mesh: {e}"));
                            None
                        }
                    }
                })
            }
        }
        Representation::File => match &m.file {
            None => {
                cx.err(
                    "mirror.file",
                    "required when mirror.representation is \"file\"",
                );
                None
            }
            Some(file) => {
                let unit = m.file_unit_mm.unwrap_or(1.0);
                if !pos(unit) {
                    None
                } else {
                    let path = cx.base_dir.join(file);
                    cx.inputs.push(("mirror.file".to_string(), path.clone()));
                    match load_mesh(&path, file, unit) {
                        Err(e) => {
                            cx.err("mirror.file", e);
                            None
                        }
                        Ok(soup) => match cx.mesh(soup, normals, mesh_spec.flip_normals) {
                            Ok(mesh) => {
                                mesh_warnings(cx, &mesh, mesh_spec.flip_normals, file);
                                Some(MirrorGeometry::Mesh {
                                    mesh,
                                    reference: None,
                                })
                            }
                            Err(e) => {
                                cx.err("mirror.file", format!("{file}: {e}"));
                                None
                            }
                        },
                    }
                }
            }
        },
    };
    let geometry = geometry?;
    if !(reflectance_ok && pose_ok) {
        return None;
    }
    // The surface's nearest point to the camera in the system frame, placed by the pose and,
    // for the clearance message, unposed.
    let nearest_z = |placement: &Isometry3<f64>| match &geometry {
        MirrorGeometry::Analytic(s)
        | MirrorGeometry::Mesh {
            reference: Some(s), ..
        } => nearest_z_of_shape(s, placement),
        MirrorGeometry::Mesh { mesh, .. } => mesh
            .vertices()
            .iter()
            .map(|v| placement.transform_point(&(*v).into()).z)
            .fold(f64::INFINITY, f64::min),
    };
    let nearest = Nearest {
        z_mm: nearest_z(&system_from_mirror),
        unposed_z_mm: (system_from_mirror != Isometry3::identity())
            .then(|| nearest_z(&Isometry3::identity())),
    };
    Some((
        Mirror::new(geometry, m.reflectance, system_from_mirror),
        nearest,
    ))
}

/// The mirror surface's smallest system-frame z (its nearest point to the camera).
struct Nearest {
    z_mm: f64,
    /// The same without `mirror.pose`, when the pose is not the identity.
    unposed_z_mm: Option<f64>,
}

/// The smallest system-frame z of a surface of revolution placed by `pose`.
///
/// A point `(r cos phi, r sin phi, z(r))` lands at `t_z + a r cos phi + b r sin phi + c z(r)`,
/// with `(a, b, c)` the rotation's third row; its minimum over `phi` is
/// `t_z - r sqrt(a^2 + b^2) + c z(r)` (the amplitude of a sinusoid). That is a function of `r`
/// alone: sampled on 64 radii and, around the smallest sample, refined by golden-section search.
/// With `c = cos(tilt_x) cos(tilt_y) >= 0`, it is linear in `r` for a cone and a plane,
/// convex for the paraboloid, hyperboloid and sphere (convex profiles) and concave for the
/// ellipsoid: its minimum is at a rim sample, or inside the bracket the search refines. The
/// smallest sample is kept too, so the result is never above the sampled one. (An earlier
/// version sampled 90 azimuths and overestimated the tilted Figure 3 cone's by 0.028 mm.)
fn nearest_z_of_shape(s: &MirrorShape, pose: &Isometry3<f64>) -> f64 {
    let row = pose
        .rotation
        .to_rotation_matrix()
        .into_inner()
        .row(2)
        .into_owned();
    let (ab, c) = (row[0].hypot(row[1]), row[2]);
    let z_at = |r: f64| pose.translation.z - r * ab + c * s.profile(r).0;
    let (r0, r1) = s.radial_range();
    let n_r = 64;
    let radius = |i: usize| r0 + (r1 - r0) * i as f64 / n_r as f64;
    let best = (0..=n_r)
        .min_by(|&i, &j| z_at(radius(i)).total_cmp(&z_at(radius(j))))
        .unwrap_or(0);
    let (mut lo, mut hi) = (radius(best.saturating_sub(1)), radius((best + 1).min(n_r)));
    let golden = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..60 {
        let (m1, m2) = (hi - golden * (hi - lo), lo + golden * (hi - lo));
        if z_at(m1) < z_at(m2) {
            hi = m2;
        } else {
            lo = m1;
        }
    }
    [z_at(radius(best)), z_at(lo), z_at(hi)]
        .into_iter()
        .fold(f64::INFINITY, f64::min)
}

/// `flipped`: the scene's `mirror.mesh.flip_normals`, so that the facing warning proposes the
/// other value (the mesh's normals are already flipped when it is `true`).
fn mesh_warnings(cx: &mut Ctx, mesh: &MeshMirror, flipped: bool, what: &str) {
    if mesh.degenerate_triangles > 0 {
        cx.warn(
            "mirror",
            format!(
                "{what}: {} degenerate (zero-area) triangles were dropped",
                mesh.degenerate_triangles
            ),
        );
    }
    if mesh.mean_normal_z > 0.0 {
        cx.warn(
            "mirror",
            format!(
                "{what}: the mesh's reflective side faces away from the camera; set mirror.mesh.flip_normals={}",
                !flipped
            ),
        );
    }
}

/// The lens plane (and a front stop) must not reach into the mirror. When the mirror would
/// clear the plane unposed, the problem is the pose's and is named on `mirror.pose`.
fn check_clearance(cx: &mut Ctx, c: &CameraSpec, camera: &Camera, nearest: &Nearest) {
    if !nearest.z_mm.is_finite() {
        return;
    }
    let inside = |z_plane: f64, z_mirror: f64| z_plane > z_mirror + 1e-9 * (1.0 + z_mirror.abs());
    // The plane's clash, on the pose when the unposed mirror clears it.
    // `own_reason` ends the message on `own_path`; `own_fix` is that path's remedy.
    let clash = |cx: &mut Ctx,
                 plane: &str,
                 z_plane: f64,
                 own_path: &str,
                 own_reason: &str,
                 own_fix: &str| {
        match nearest.unposed_z_mm {
            Some(z_unposed) if z_unposed.is_finite() && !inside(z_plane, z_unposed) => cx.err(
                "mirror.pose",
                format!(
                    "the pose brings the mirror's nearest point to system z = {} mm (unposed it is at z = {} mm), beyond the {plane} plane (z = {} mm): the {plane} would be inside the mirror (a smaller pose clears it, or {own_fix})",
                    num(nearest.z_mm),
                    num(z_unposed),
                    num(z_plane),
                ),
            ),
            _ => cx.err(
                own_path,
                format!(
                    "the {plane} plane (system z = {} mm) lies beyond the mirror's nearest point (z = {} mm): the {plane} would be inside the mirror{own_reason}",
                    num(z_plane),
                    num(nearest.z_mm),
                ),
            ),
        }
    };
    let z_lens = camera.lens_z_system;
    if inside(z_lens, nearest.z_mm) {
        clash(
            cx,
            "lens",
            z_lens,
            "camera.lens_center_from_viewpoint_mm",
            &format!(
                " (lens_center_from_viewpoint_mm must be at least {})",
                num(-nearest.z_mm)
            ),
            &format!(
                "camera.lens_center_from_viewpoint_mm of at least {}",
                num(-nearest.z_mm)
            ),
        );
        return;
    }
    let z_stop = z_lens + camera.stop.z_mm;
    if camera.stop.z_mm > 0.0 && inside(z_stop, nearest.z_mm) {
        let path = if c.stop.position == StopPosition::Offset {
            "camera.stop.offset_mm"
        } else {
            "camera.stop.position"
        };
        clash(
            cx,
            "stop",
            z_stop,
            path,
            "",
            &format!("a stop nearer the lens ({path})"),
        );
    }
}

fn build_occluder(
    cx: &mut Ctx,
    i: usize,
    o: &OccluderSpec,
    lens_from_viewpoint: f64,
) -> Option<Occluder> {
    let path = format!("occluders[{i}]");
    let shift = |attached: Attachment| match attached {
        Attachment::Camera => -lens_from_viewpoint,
        Attachment::System => 0.0,
    };
    match o {
        OccluderSpec::Cylinder {
            name,
            attached_to,
            radius_mm,
            z_min_mm,
            z_max_mm,
            center_x_mm,
            center_y_mm,
        } => {
            if z_min_mm >= z_max_mm {
                cx.err(
                    format!("{path}.z_min_mm"),
                    format!(
                        "must be less than z_max_mm ({}), got {}",
                        num(*z_max_mm),
                        num(*z_min_mm)
                    ),
                );
                return None;
            }
            if !pos(*radius_mm) {
                return None;
            }
            let dz = shift(*attached_to);
            Some(Occluder {
                name: name.clone().unwrap_or_else(|| format!("occluder {i}")),
                shape: OccluderShape::Cylinder {
                    center: Vec2::new(*center_x_mm, *center_y_mm),
                    radius: *radius_mm,
                    z_min: z_min_mm + dz,
                    z_max: z_max_mm + dz,
                },
            })
        }
        OccluderSpec::Disk {
            name,
            attached_to,
            radius_mm,
            inner_radius_mm,
            z_mm,
            center_x_mm,
            center_y_mm,
        } => {
            if !pos(*radius_mm) || *inner_radius_mm < 0.0 {
                return None;
            }
            if inner_radius_mm >= radius_mm {
                cx.err(
                    format!("{path}.inner_radius_mm"),
                    format!(
                        "must be less than radius_mm ({}), got {}",
                        num(*radius_mm),
                        num(*inner_radius_mm)
                    ),
                );
                return None;
            }
            Some(Occluder {
                name: name.clone().unwrap_or_else(|| format!("occluder {i}")),
                shape: OccluderShape::Disk {
                    center: Vec2::new(*center_x_mm, *center_y_mm),
                    radius: *radius_mm,
                    inner_radius: *inner_radius_mm,
                    z: z_mm + shift(*attached_to),
                },
            })
        }
    }
}

fn rgb(c: &Rgb) -> [f64; 3] {
    c.0
}

fn check_positive_pair(cx: &mut Ctx, path: &str, field: &str, v: [f64; 2]) -> bool {
    let mut ok = true;
    for (k, x) in v.iter().enumerate() {
        if !pos(*x) {
            cx.err(
                format!("{path}.{field}[{k}]"),
                format!("must be > 0, got {}", num(*x)),
            );
            ok = false;
        }
    }
    ok
}

fn build_pattern(cx: &mut Ctx, path: &str, p: &PatternSpec) -> Option<Pattern> {
    let colors_ok = |cs: &[&Rgb]| {
        cs.iter()
            .all(|c| c.0.iter().all(|x| x.is_finite() && *x >= 0.0))
    };
    match p {
        PatternSpec::Uniform { radiance } => colors_ok(&[radiance]).then(|| Pattern::Uniform {
            radiance: rgb(radiance),
        }),
        PatternSpec::Checker { period, colors } => {
            let ok = check_positive_pair(cx, path, "period", *period);
            (ok && colors_ok(&[&colors[0], &colors[1]])).then(|| Pattern::Checker {
                period: *period,
                colors: [rgb(&colors[0]), rgb(&colors[1])],
            })
        }
        PatternSpec::Stripes {
            axis,
            widths,
            colors,
            offset,
        } => {
            let mut ok = true;
            if widths.is_empty() {
                cx.err(format!("{path}.widths"), "must have at least one stripe");
                ok = false;
            }
            if widths.len() != colors.len() {
                cx.err(
                    format!("{path}.colors"),
                    format!(
                        "must have as many entries as widths ({}), got {}",
                        widths.len(),
                        colors.len()
                    ),
                );
                ok = false;
            }
            for (k, w) in widths.iter().enumerate() {
                if !pos(*w) {
                    cx.err(
                        format!("{path}.widths[{k}]"),
                        format!("must be > 0, got {}", num(*w)),
                    );
                    ok = false;
                }
            }
            let refs: Vec<&Rgb> = colors.iter().collect();
            if !ok || !colors_ok(&refs) {
                return None;
            }
            let axis = match axis {
                StripeAxisSpec::U => StripeAxis::U,
                StripeAxisSpec::V => StripeAxis::V,
            };
            match Stripes::new(
                axis,
                widths.clone(),
                colors.iter().map(rgb).collect(),
                *offset,
            ) {
                Some(s) => Some(Pattern::Stripes(s)),
                None => {
                    cx.err(path, "the stripe widths do not add up to a finite period");
                    None
                }
            }
        }
        PatternSpec::Dots {
            spacing,
            radius,
            dot,
            background,
            offset,
        } => {
            let ok = check_positive_pair(cx, path, "spacing", *spacing);
            if ok && pos(*radius) && 2.0 * radius > spacing[0].min(spacing[1]) {
                cx.warn(
                    &format!("{path}.radius"),
                    format!(
                        "dots of radius {} overlap at spacing [{}, {}]",
                        num(*radius),
                        num(spacing[0]),
                        num(spacing[1])
                    ),
                );
            }
            (ok && pos(*radius) && colors_ok(&[dot, background])).then(|| Pattern::Dots {
                spacing: *spacing,
                radius: *radius,
                dot: rgb(dot),
                background: rgb(background),
                offset: *offset,
            })
        }
        PatternSpec::Graticule {
            spacing,
            line_width,
            line,
            background,
        } => {
            let ok = check_positive_pair(cx, path, "spacing", *spacing);
            if ok && pos(*line_width) && *line_width >= spacing[0].min(spacing[1]) {
                cx.err(
                    format!("{path}.line_width"),
                    format!(
                        "must be less than the smaller spacing ({}), got {}",
                        num(spacing[0].min(spacing[1])),
                        num(*line_width)
                    ),
                );
                return None;
            }
            (ok && pos(*line_width) && colors_ok(&[line, background])).then(|| Pattern::Graticule {
                spacing: *spacing,
                line_width: *line_width,
                line: rgb(line),
                background: rgb(background),
            })
        }
        PatternSpec::Image { file, scale } => {
            let full = cx.base_dir.join(file);
            cx.inputs.push((format!("{path}.file"), full.clone()));
            let texture = match cx.textures.get(&full) {
                Some(t) => Some(t.clone()),
                None => match load_texture(&full, file) {
                    Ok((t, warnings)) => {
                        for w in warnings {
                            cx.warn(&format!("{path}.file"), w);
                        }
                        let t = Arc::new(t);
                        cx.textures.insert(full, t.clone());
                        Some(t)
                    }
                    Err(e) => {
                        cx.err(format!("{path}.file"), e);
                        None
                    }
                },
            };
            let texture = texture?;
            let brightest = texture
                .pixels()
                .iter()
                .flatten()
                .fold(0.0f64, |m, &c| m.max(f64::from(c)));
            if brightest * scale > MAX_RADIANCE {
                cx.err(
                    format!("{path}.scale"),
                    format!(
                        "{file}'s brightest channel ({}) times the scale ({}) is {}, above the largest radiance, {} (a rendered layer's variance must fit OpenEXR's float32)",
                        num(brightest),
                        num(*scale),
                        num(brightest * scale),
                        num(MAX_RADIANCE)
                    ),
                );
                return None;
            }
            (scale.is_finite() && *scale >= 0.0).then_some(Pattern::Image {
                texture,
                scale: *scale,
            })
        }
    }
}

fn build_world(cx: &mut Ctx, w: &WorldSpec) -> Option<World> {
    let mut ok = true;
    let environment = match &w.environment {
        Some(p) => {
            let built = build_pattern(cx, "world.environment", p);
            ok &= built.is_some();
            built
        }
        None => None,
    };
    let mut objects = Vec::new();
    for (i, o) in w.objects.iter().enumerate() {
        let path = format!("world.objects[{i}]");
        match build_object(cx, &path, i, o) {
            Some(obj) => objects.push(obj),
            None => ok = false,
        }
    }
    ok.then_some(World {
        environment,
        objects,
    })
}

fn build_object(cx: &mut Ctx, path: &str, i: usize, o: &ObjectSpec) -> Option<WorldObject> {
    match o {
        ObjectSpec::Plane {
            name,
            center_mm,
            normal,
            up,
            width_mm,
            height_mm,
            pattern,
        } => {
            let pattern = build_pattern(cx, &format!("{path}.pattern"), pattern);
            let (n, u) = (unit(Vec3::from(*normal)), unit(Vec3::from(*up)));
            let c = Vec3::from(*center_mm);
            let mut ok = true;
            let (n, u) = (n.unwrap_or_default(), u.unwrap_or_default());
            if n == Vec3::zeros() {
                cx.err(format!("{path}.normal"), "must not be zero");
                ok = false;
            } else if u == Vec3::zeros() {
                cx.err(format!("{path}.up"), "must not be zero");
                ok = false;
            } else if n.cross(&u).norm() < 1e-6 {
                cx.err(format!("{path}.up"), "must not be parallel to the normal");
                ok = false;
            } else if n.dot(&c) > 0.0 {
                cx.warn(
                    path,
                    "the emitting side faces away from the rig (the system origin); its back is black",
                );
            }
            if !(ok && pos(*width_mm) && pos(*height_mm)) {
                return None;
            }
            let name = name.clone().unwrap_or_else(|| format!("object {i}"));
            let object = WorldObject::plane(name, c, n, u, *width_mm, *height_mm, pattern?);
            if object.is_none() {
                cx.err(path, "the rectangle is degenerate");
            }
            object
        }
        ObjectSpec::Cylinder {
            name,
            radius_mm,
            z_min_mm,
            z_max_mm,
            azimuth_range_deg,
            pattern,
        } => {
            let pattern = build_pattern(cx, &format!("{path}.pattern"), pattern);
            let mut ok = pos(*radius_mm);
            if z_min_mm >= z_max_mm {
                cx.err(
                    format!("{path}.z_min_mm"),
                    format!(
                        "must be less than z_max_mm ({}), got {}",
                        num(*z_max_mm),
                        num(*z_min_mm)
                    ),
                );
                ok = false;
            }
            let range = azimuth_range_deg.unwrap_or([-180.0, 180.0]);
            if !(range[1] > range[0] && range[1] - range[0] <= 360.0) {
                cx.err(
                    format!("{path}.azimuth_range_deg"),
                    format!(
                        "must be [from, to] with from < to <= from + 360, got [{}, {}]",
                        num(range[0]),
                        num(range[1])
                    ),
                );
                ok = false;
            }
            if !ok {
                return None;
            }
            let name = name.clone().unwrap_or_else(|| format!("object {i}"));
            let object =
                WorldObject::cylinder_arc(name, *radius_mm, *z_min_mm, *z_max_mm, range, pattern?);
            if object.is_none() {
                cx.err(path, "the cylinder is degenerate");
            }
            object
        }
    }
}

#[cfg(test)]
mod tests {
    use super::num;

    #[test]
    fn numbers_read_like_a_person_wrote_them() {
        assert_eq!(num(6.0), "6");
        assert_eq!(num(-6.0), "-6");
        assert_eq!(num(2.5), "2.5");
        assert_eq!(num(6.0 / 22.0), "0.272727");
        assert_eq!(num(10.68), "10.68");
        assert_eq!(num(1e300), "1e300");
    }
}
