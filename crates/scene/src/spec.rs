//! The scene file's types (serde + schemars). Their doc comments are the field descriptions
//! of the JSON Schema and of docs/scene-format.md. Single-field ranges live in the schema
//! (`minimum`, `exclusiveMinimum`, ...); cross-field rules are checked in `validate`.
//!
//! Lengths are millimetres and angles degrees everywhere; a length field's name ends in
//! `_mm` and an angle's in `_deg`, except the coordinates of world patterns, whose unit is
//! the surface's (mm on objects, degrees on the environment).

use schemars::{JsonSchema, Schema, SchemaGenerator, json_schema};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;

fn one() -> f64 {
    1.0
}

/// A catadioptric scene: the camera, the mirror, the occluders around them, the world they
/// look at, and the run settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[schemars(title = "katoptra scene")]
pub struct SceneSpec {
    /// Free text: what the scene is for and where its numbers come from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    pub camera: CameraSpec,
    pub mirror: MirrorSpec,
    /// Absorbing shapes: lens barrel, camera body, mirror supports.
    #[serde(default)]
    pub occluders: Vec<OccluderSpec>,
    /// The emitting world the rig looks at. Default: no environment (black) and no objects.
    #[serde(default)]
    pub world: WorldSpec,
    /// Sampling and output settings.
    #[serde(default)]
    pub run: RunSpec,
}

/// The camera: a thin lens, an aperture stop and a sensor on the mirror's nominal axis (the
/// system z axis), looking along +z toward the mirror.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    pub lens: LensSpec,
    pub stop: StopSpec,
    pub sensor: SensorSpec,
    /// Object distance from the lens that is in focus (mm); the sensor is placed at
    /// `s_i = s_o f / (s_o - f)`. Give exactly one of this and `sensor.distance_mm`.
    /// Must exceed the focal length.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub focus_distance_mm: Option<f64>,
    /// Distance from the mirror's nominal viewpoint (the cone tip, a conic's near focus) to
    /// the lens centre, measured toward the camera (mm): the lens centre sits at system
    /// `z = -lens_center_from_viewpoint_mm`. 0 puts the lens centre at the viewpoint; `f`
    /// puts the front focal point there. The lens plane must not lie beyond the mirror's
    /// nearest point. At most 1e12 mm either way, the farthest traced world point
    /// (`katoptra_trace::MAX_POINT_DISTANCE_MM`): at 1e155 mm a hyperboloid's viewpoint
    /// check squared it to infinity.
    #[schemars(range(min = -1e12, max = 1e12))]
    pub lens_center_from_viewpoint_mm: f64,
}

/// An ideal thin lens.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LensSpec {
    /// Focal length `f` (mm).
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub focal_length_mm: f64,
    /// Radius of the lens's clear aperture (mm); rays crossing the lens plane outside it
    /// are vignetted.
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub clear_radius_mm: f64,
}

/// Where the aperture stop sits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema, Default)]
#[serde(rename_all = "snake_case")]
pub enum StopPosition {
    /// At the lens (`z = 0`): a perspective camera with its viewpoint at the lens centre.
    #[default]
    Lens,
    /// At the front focal plane (`z = +f`, toward the mirror): image-space telecentric,
    /// viewpoint at the front focal point.
    FrontFocalPlane,
    /// At the back focal plane (`z = -f`): object-space telecentric (orthographic) camera.
    BackFocalPlane,
    /// At `offset_mm` (camera frame, + toward the mirror).
    Offset,
}

/// The smallest stop radius, 1e-9 mm (1 pm). It is far below any physical stop (at f = 6
/// mm it is f/3e9, whose Airy radius `1.22 lambda N` at 550 nm is 2 km), and keeps the
/// pupil's quantities finite: its area `pi a^2` and the squares of the lens's ray slopes
/// underflowed from radii near 1e-154 mm (f/1e200 printed `working f/inf`), while f64 still
/// resolves points of a 1e-9 mm stop at the lens to 1e-7 of its radius.
pub const MIN_STOP_RADIUS_MM: f64 = 1e-9;

/// The aperture stop: a circular opening of its own, separate from the lens rim.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct StopSpec {
    /// f-number `N`: the stop radius is `f / (2 N)`, at least 1e-9 mm
    /// (`MIN_STOP_RADIUS_MM`). Give exactly one of `f_number` and `radius_mm`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(range(min = 0.5))]
    pub f_number: Option<f64>,
    /// Stop radius (mm), at least 1e-9 mm (`MIN_STOP_RADIUS_MM`). Give exactly one of `f_number`
    /// and `radius_mm`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(range(min = 1e-9))]
    pub radius_mm: Option<f64>,
    /// Stop position. A stop behind the lens must lie between the lens and the sensor; a
    /// stop must not be larger than the lens clear radius.
    #[serde(default)]
    pub position: StopPosition,
    /// Axial position of the stop plane in the camera frame (mm, + toward the mirror); only
    /// with `position` `"offset"`, where it is required.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset_mm: Option<f64>,
}

/// The sensor: a pixel grid behind the lens. Pixel `(x, y)` has its centre at integer
/// coordinates, `(0, 0)` the top-left pixel.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SensorSpec {
    /// Number of pixel columns.
    #[schemars(range(min = 1, max = 65535))]
    pub width_px: u32,
    /// Number of pixel rows.
    #[schemars(range(min = 1, max = 65535))]
    pub height_px: u32,
    /// Horizontal pixel pitch (mm).
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub pixel_pitch_x_mm: f64,
    /// Vertical pixel pitch (mm).
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub pixel_pitch_y_mm: f64,
    /// Lens-to-sensor distance `s_i` (mm); at least the focal length (a real image).
    /// Give exactly one of this and `camera.focus_distance_mm`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub distance_mm: Option<f64>,
    /// Principal point `[c_x, c_y]` in pixels, where the lens axis meets the sensor plane.
    /// Default `[(W-1)/2, (H-1)/2]`, the grid centre. At most the grid's own width (height)
    /// off the grid: `-W - 0.5 <= c_x <= 2 W - 0.5`, `-H - 0.5 <= c_y <= 2 H - 0.5`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub principal_point_px: Option<[f64; 2]>,
}

/// The mirror's shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum MirrorKind {
    /// Cone with its tip at the viewpoint: `apex_angle_deg`, `height_mm`,
    /// `tip_truncation_mm`.
    Cone,
    /// Paraboloid with its focus at the viewpoint: `focal_length_mm`, `rim_radius_mm`.
    Paraboloid,
    /// Hyperboloid (Baker and Nayar's `k`, `c`) with its near focus at the viewpoint and its
    /// far focus at `z = -c`: `k`, `focal_separation_mm`, `rim_radius_mm`.
    Hyperboloid,
    /// Ellipsoid with foci at the viewpoint and at `z = -c`: `focal_separation_mm`,
    /// `semi_major_axis_mm`, `rim_radius_mm`.
    Ellipsoid,
    /// Sphere centred at `z = center_distance_mm`: `sphere_radius_mm`,
    /// `center_distance_mm`, `rim_radius_mm`.
    Sphere,
    /// Plane `z = distance_mm`: `distance_mm`, `rim_radius_mm`.
    Plane,
}

impl MirrorKind {
    pub fn name(self) -> &'static str {
        match self {
            MirrorKind::Cone => "cone",
            MirrorKind::Paraboloid => "paraboloid",
            MirrorKind::Hyperboloid => "hyperboloid",
            MirrorKind::Ellipsoid => "ellipsoid",
            MirrorKind::Sphere => "sphere",
            MirrorKind::Plane => "plane",
        }
    }

    /// The kind's parameters: `(field, required)`.
    pub fn parameters(self) -> &'static [(&'static str, bool)] {
        match self {
            MirrorKind::Cone => &[
                ("apex_angle_deg", true),
                ("height_mm", true),
                ("tip_truncation_mm", false),
            ],
            MirrorKind::Paraboloid => &[("focal_length_mm", true), ("rim_radius_mm", true)],
            MirrorKind::Hyperboloid => &[
                ("k", true),
                ("focal_separation_mm", true),
                ("rim_radius_mm", true),
            ],
            MirrorKind::Ellipsoid => &[
                ("focal_separation_mm", true),
                ("semi_major_axis_mm", true),
                ("rim_radius_mm", true),
            ],
            MirrorKind::Sphere => &[
                ("sphere_radius_mm", true),
                ("center_distance_mm", true),
                ("rim_radius_mm", true),
            ],
            MirrorKind::Plane => &[("distance_mm", true), ("rim_radius_mm", true)],
        }
    }

    pub const ALL: [MirrorKind; 6] = [
        MirrorKind::Cone,
        MirrorKind::Paraboloid,
        MirrorKind::Hyperboloid,
        MirrorKind::Ellipsoid,
        MirrorKind::Sphere,
        MirrorKind::Plane,
    ];

    pub fn from_name(name: &str) -> Option<MirrorKind> {
        MirrorKind::ALL.into_iter().find(|k| k.name() == name)
    }
}

/// Every kind parameter of `MirrorSpec` (the union over the kinds).
pub const MIRROR_KIND_PARAMETERS: [&str; 11] = [
    "apex_angle_deg",
    "height_mm",
    "tip_truncation_mm",
    "focal_length_mm",
    "k",
    "focal_separation_mm",
    "semi_major_axis_mm",
    "sphere_radius_mm",
    "center_distance_mm",
    "distance_mm",
    "rim_radius_mm",
];

/// How the mirror surface is represented for tracing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema, Default)]
#[serde(rename_all = "snake_case")]
pub enum Representation {
    /// Exact intersection with the analytic surface.
    #[default]
    Analytic,
    /// A triangle mesh tessellated from the analytic surface (see `mesh`).
    Mesh,
    /// A triangle mesh read from an OBJ or STL file (see `file`, `file_unit_mm`).
    File,
}

impl Representation {
    pub fn name(self) -> &'static str {
        match self {
            Representation::Analytic => "analytic",
            Representation::Mesh => "mesh",
            Representation::File => "file",
        }
    }
}

/// The mirror: a surface of revolution about its own axis with its viewpoint at the local
/// origin, placed by `pose`. The kind's parameters are flat fields of this object; a field
/// that does not belong to the chosen kind is an error (a `--set mirror.kind=...` override
/// removes the fields that do not belong to the new kind). With `representation` `"file"`
/// the kind and its parameters still describe the nominal design (reported by `check`),
/// while the file's mesh is what is traced.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MirrorSpec {
    /// The mirror's shape; it decides which parameters below apply.
    pub kind: MirrorKind,
    /// How the surface is represented for tracing.
    #[serde(default)]
    pub representation: Representation,
    /// Cone: full apex angle `alpha` (deg).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(extend("exclusiveMinimum" = 0, "exclusiveMaximum" = 180))]
    pub apex_angle_deg: Option<f64>,
    /// Cone: axial height from the tip to the base (mm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub height_mm: Option<f64>,
    /// Cone: axial length cut off the tip (mm), less than the height; the cut leaves an
    /// absorbing flat face. Default 0 (a sharp tip).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(range(min = 0))]
    pub tip_truncation_mm: Option<f64>,
    /// Paraboloid: vertex-to-focus distance `F` (mm); Baker and Nayar's `h` is `2 F`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub focal_length_mm: Option<f64>,
    /// Hyperboloid: Baker and Nayar's shape parameter `k` (dimensionless).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(extend("exclusiveMinimum" = 2))]
    pub k: Option<f64>,
    /// Hyperboloid, ellipsoid: distance `c` between the two foci (mm); the far focus is at
    /// `z = -c`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub focal_separation_mm: Option<f64>,
    /// Ellipsoid: semi-major axis `a` (mm), greater than half the focal separation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub semi_major_axis_mm: Option<f64>,
    /// Sphere: radius (mm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub sphere_radius_mm: Option<f64>,
    /// Sphere: axial position of the centre, `z = center_distance_mm` (mm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub center_distance_mm: Option<f64>,
    /// Plane: axial position of the plane, `z = distance_mm` (mm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distance_mm: Option<f64>,
    /// Paraboloid, hyperboloid, ellipsoid, sphere, plane: radius of the mirror's rim (mm).
    /// Ellipsoid: at most the semi-minor axis; sphere: less than the sphere radius.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub rim_radius_mm: Option<f64>,
    /// Mesh settings, with `representation` `"mesh"` or `"file"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mesh: Option<MeshSpec>,
    /// With `representation` `"file"`: an OBJ or STL file in the mirror's local frame (axis
    /// +z, viewpoint at the origin, reflective side facing -z), relative to the scene
    /// file's directory.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    /// With `representation` `"file"`: millimetres per file unit. Default 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub file_unit_mm: Option<f64>,
    /// Misalignment of the mirror relative to the camera axis.
    #[serde(default)]
    pub pose: PoseSpec,
    /// Fraction of the incident flux reflected.
    #[serde(default = "one")]
    #[schemars(range(min = 0, max = 1))]
    pub reflectance: f64,
}

impl MirrorSpec {
    /// The value of a kind parameter by name, and whether it is set.
    pub fn parameter(&self, name: &str) -> Option<f64> {
        match name {
            "apex_angle_deg" => self.apex_angle_deg,
            "height_mm" => self.height_mm,
            "tip_truncation_mm" => self.tip_truncation_mm,
            "focal_length_mm" => self.focal_length_mm,
            "k" => self.k,
            "focal_separation_mm" => self.focal_separation_mm,
            "semi_major_axis_mm" => self.semi_major_axis_mm,
            "sphere_radius_mm" => self.sphere_radius_mm,
            "center_distance_mm" => self.center_distance_mm,
            "distance_mm" => self.distance_mm,
            "rim_radius_mm" => self.rim_radius_mm,
            _ => None,
        }
    }
}

/// Which normals a mesh mirror reflects with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema, Default)]
#[serde(rename_all = "snake_case")]
pub enum NormalsSpec {
    /// Barycentric interpolation of the vertex normals (smooth shading normals).
    #[default]
    Interpolated,
    /// Each triangle's geometric normal.
    Flat,
}

fn default_azimuth_segments() -> u32 {
    512
}

fn default_meridional_segments() -> u32 {
    64
}

/// Most triangles a tessellated mirror may have (`2 x azimuth_segments x
/// meridional_segments`); a scene asking for more is an error naming both fields.
pub const MAX_TESSELLATION_TRIANGLES: u64 = 4_000_000;

/// Mesh settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MeshSpec {
    /// With `representation` `"mesh"`: segments around the axis.
    #[serde(default = "default_azimuth_segments")]
    #[schemars(range(min = 3, max = 100000))]
    pub azimuth_segments: u32,
    /// With `representation` `"mesh"`: segments from the inner to the outer radius.
    #[serde(default = "default_meridional_segments")]
    #[schemars(range(min = 1, max = 100000))]
    pub meridional_segments: u32,
    /// Which normals the reflection uses.
    #[serde(default)]
    pub normals: NormalsSpec,
    /// Reverse the triangles' orientation (and the file's normals): the other side reflects.
    #[serde(default)]
    pub flip_normals: bool,
}

impl Default for MeshSpec {
    fn default() -> Self {
        Self {
            azimuth_segments: default_azimuth_segments(),
            meridional_segments: default_meridional_segments(),
            normals: NormalsSpec::default(),
            flip_normals: false,
        }
    }
}

/// The mirror pose: `system_from_mirror = Translation(decentre_x, decentre_y,
/// axial_offset) * RotY(tilt_y) * RotX(tilt_x)`, a rotation about the mirror's viewpoint
/// followed by a shift. The shifts are limited to 1e12 mm, the farthest world point that is
/// traced (`katoptra_trace::MAX_POINT_DISTANCE_MM`, docs/physics.md "Range"): a cone shifted
/// 1e155 mm blocked every ray, the squares in its intersection overflowing.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema, Default)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    /// Shift of the mirror along system x (mm).
    #[serde(default)]
    #[schemars(range(min = -1e12, max = 1e12))]
    pub decentre_x_mm: f64,
    /// Shift of the mirror along system y (mm).
    #[serde(default)]
    #[schemars(range(min = -1e12, max = 1e12))]
    pub decentre_y_mm: f64,
    /// Shift of the mirror along the axis (mm, + away from the camera).
    #[serde(default)]
    #[schemars(range(min = -1e12, max = 1e12))]
    pub axial_offset_mm: f64,
    /// Rotation about the x axis through the viewpoint (deg).
    #[serde(default)]
    #[schemars(range(min = -90, max = 90))]
    pub tilt_x_deg: f64,
    /// Rotation about the y axis through the viewpoint (deg), applied after `tilt_x_deg`.
    #[serde(default)]
    #[schemars(range(min = -90, max = 90))]
    pub tilt_y_deg: f64,
}

/// What an occluder's axial coordinates are measured from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema, Default)]
#[serde(rename_all = "snake_case")]
pub enum Attachment {
    /// z from the lens centre, + toward the mirror; moves with the camera.
    #[default]
    Camera,
    /// z in the system frame (origin at the mirror's viewpoint).
    System,
}

/// An absorbing shape.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "shape", rename_all = "snake_case", deny_unknown_fields)]
pub enum OccluderSpec {
    /// An open tube (the wall only) parallel to the axis.
    Cylinder {
        /// A label for reports. Default: `"occluder N"`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        name: Option<String>,
        /// What `z_min_mm` and `z_max_mm` are measured from.
        #[serde(default)]
        attached_to: Attachment,
        /// Tube radius (mm).
        #[schemars(extend("exclusiveMinimum" = 0))]
        radius_mm: f64,
        /// Lower axial end (mm), less than `z_max_mm`.
        z_min_mm: f64,
        /// Upper axial end (mm).
        z_max_mm: f64,
        /// x of the tube's axis (mm).
        #[serde(default)]
        center_x_mm: f64,
        /// y of the tube's axis (mm).
        #[serde(default)]
        center_y_mm: f64,
    },
    /// A flat annulus perpendicular to the axis.
    Disk {
        /// A label for reports. Default: `"occluder N"`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        name: Option<String>,
        /// What `z_mm` is measured from.
        #[serde(default)]
        attached_to: Attachment,
        /// Outer radius (mm).
        #[schemars(extend("exclusiveMinimum" = 0))]
        radius_mm: f64,
        /// Inner radius of the hole (mm), less than `radius_mm`. Default 0 (a full disk).
        #[serde(default)]
        #[schemars(range(min = 0))]
        inner_radius_mm: f64,
        /// Axial position of the disk (mm).
        z_mm: f64,
        /// x of the disk's centre (mm).
        #[serde(default)]
        center_x_mm: f64,
        /// y of the disk's centre (mm).
        #[serde(default)]
        center_y_mm: f64,
    },
}

/// The largest radiance a scene may give (any unit): a rendered layer's per-pixel variance is
/// of the order of the radiance squared and is stored as OpenEXR `f32` (at most 3.4e38), so
/// radiances up to 1e18 keep every layer finite (a uniform environment of 1e20 put `inf` in
/// `total_variance`, and 1e39 in `total` itself).
pub const MAX_RADIANCE: f64 = 1e18;

/// Linear RGB radiance `[r, g, b]`, each >= 0 and at most [`MAX_RADIANCE`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Rgb(pub [f64; 3]);

impl JsonSchema for Rgb {
    fn schema_name() -> Cow<'static, str> {
        "Rgb".into()
    }

    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        json_schema!({
            "description": "Linear RGB radiance [r, g, b], each >= 0 and at most 1e18 (a rendered layer's variance, about the radiance squared, must fit OpenEXR's float32).",
            "type": "array",
            "items": { "type": "number", "minimum": 0, "maximum": MAX_RADIANCE },
            "minItems": 3,
            "maxItems": 3
        })
    }
}

/// The world: an environment at infinity and emitting objects at finite distance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema, Default)]
#[serde(deny_unknown_fields)]
pub struct WorldSpec {
    /// Radiance at infinity, a pattern over `(u, v)` = (azimuth, elevation) in degrees:
    /// azimuth `atan2(w_y, w_x)` in -180..180, elevation `asin(-w_z)` in -90..90, positive
    /// toward the camera side. Default: black.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub environment: Option<PatternSpec>,
    /// Emitting objects; the nearest one a ray meets wins over the environment.
    #[serde(default)]
    pub objects: Vec<ObjectSpec>,
}

/// An emitting world object (system frame).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "shape", rename_all = "snake_case", deny_unknown_fields)]
pub enum ObjectSpec {
    /// A rectangle emitting from its front side (the side `normal` points to); its back is
    /// opaque and black. Pattern coordinates: `(u, v)` in mm from the centre, `u` along
    /// `up x normal` (the viewer's right), `v` along `up`.
    Plane {
        /// A label for reports. Default: `"object N"`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        name: Option<String>,
        /// Centre of the rectangle (mm, system frame).
        center_mm: [f64; 3],
        /// Normal of the emitting side; it should face the rig. Need not be a unit vector.
        normal: [f64; 3],
        /// The direction of `v` (projected into the plane); physical up is `[0, 0, -1]`.
        up: [f64; 3],
        /// Extent along `u` (mm).
        #[schemars(extend("exclusiveMinimum" = 0))]
        width_mm: f64,
        /// Extent along `v` (mm).
        #[schemars(extend("exclusiveMinimum" = 0))]
        height_mm: f64,
        pattern: PatternSpec,
    },
    /// The wall of a cylinder about the system z axis, emitting inward (its outside is
    /// opaque and black; its ends are open). Pattern coordinates: `u = radius_mm *
    /// azimuth` (azimuth in radians) and `v = -z` (mm, so `v` grows upward).
    Cylinder {
        /// A label for reports. Default: `"object N"`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        name: Option<String>,
        /// Radius (mm).
        #[schemars(extend("exclusiveMinimum" = 0))]
        radius_mm: f64,
        /// Lower axial end (mm, system frame), less than `z_max_mm`.
        z_min_mm: f64,
        /// Upper axial end (mm, system frame).
        z_max_mm: f64,
        /// Azimuths covered `[from, to]` (deg), `from < to <= from + 360`. Default the full
        /// circle `[-180, 180]`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        azimuth_range_deg: Option<[f64; 2]>,
        pattern: PatternSpec,
    },
}

/// Along which coordinate the stripe colours advance.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum StripeAxisSpec {
    /// Colours change with `u`: stripes of constant `u` (vertical on an upright surface).
    U,
    /// Colours change with `v`: stripes of constant `v` (horizontal bands).
    V,
}

fn black() -> Rgb {
    Rgb([0.0, 0.0, 0.0])
}

/// A radiance pattern over `(u, v)`; lengths are in the surface's unit (mm on objects,
/// degrees on the environment).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum PatternSpec {
    /// The same radiance everywhere.
    Uniform {
        /// Radiance.
        radiance: Rgb,
    },
    /// A checkerboard: the cell `(floor(u / period_u), floor(v / period_v))` has colour
    /// `colors[(i + j) mod 2]`.
    Checker {
        /// Cell size `[period_u, period_v]`, each > 0.
        period: [f64; 2],
        /// The two colours.
        colors: [Rgb; 2],
    },
    /// Repeating stripes: stripe `k` has width `widths[k]` and colour `colors[k]`; the
    /// sequence starts at `offset` along `axis` and repeats with period `sum(widths)`.
    Stripes {
        /// The coordinate the colours advance along.
        axis: StripeAxisSpec,
        /// Stripe widths, each > 0; as many as `colors`.
        widths: Vec<f64>,
        /// Stripe colours, as many as `widths`.
        colors: Vec<Rgb>,
        /// Where the first stripe starts along `axis`.
        #[serde(default)]
        offset: f64,
    },
    /// Round dots of `radius` centred on the lattice `offset + (i spacing_u, j spacing_v)`.
    Dots {
        /// Lattice spacing `[spacing_u, spacing_v]`, each > 0.
        spacing: [f64; 2],
        /// Dot radius.
        #[schemars(extend("exclusiveMinimum" = 0))]
        radius: f64,
        /// Radiance inside a dot.
        dot: Rgb,
        /// Radiance between the dots. Default black.
        #[serde(default = "black")]
        background: Rgb,
        /// Lattice origin `[u, v]`. Default `[0, 0]`.
        #[serde(default)]
        offset: [f64; 2],
    },
    /// Lines of `line_width` centred on `u = i spacing_u` and `v = j spacing_v`; on the
    /// environment, meridians and parallels (an azimuth/elevation graticule).
    Graticule {
        /// Line spacing `[spacing_u, spacing_v]`, each > 0.
        spacing: [f64; 2],
        /// Line width, less than the smaller spacing.
        #[schemars(extend("exclusiveMinimum" = 0))]
        line_width: f64,
        /// Radiance of the lines.
        line: Rgb,
        /// Radiance between the lines. Default black.
        #[serde(default = "black")]
        background: Rgb,
    },
    /// An image covering the whole surface: on the environment an equirectangular image
    /// (azimuth -180..180 left to right, elevation 90..-90 top to bottom); on a plane its
    /// full rectangle; on a cylinder its azimuth range (left to right) and height (top = the
    /// largest `v`). Any format the `image` crate reads, and OpenEXR (RGB of the first
    /// layer, linear); 8- and 16-bit images are sRGB-decoded to linear, float images are
    /// taken as linear.
    Image {
        /// Image file, relative to the scene file's directory.
        file: String,
        /// Radiance multiplier; the image's brightest channel times it is at most 1e18 (as
        /// for `Rgb`).
        #[serde(default = "one")]
        #[schemars(range(min = 0, max = 1e18))]
        scale: f64,
    },
}

fn default_rays() -> u64 {
    1_000_000
}

/// The most rays a spot or footprint traces from one point or pixel: every ray's result is
/// kept, about 60 bytes a ray for a spot and 100 for a footprint (maximum resident set of
/// `katoptra spot` and `footprint`: 122 and 160 MB at 1 million rays, 368 and 567 MB at 5
/// million), so 6 and 10 GB at this limit; more would exhaust the memory and abort.
pub const MAX_RAYS: u64 = 100_000_000;

fn default_seed() -> u64 {
    1
}

fn default_spp() -> u32 {
    64
}

fn default_bit_depth() -> u8 {
    8
}

/// Sampling and output settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    /// Rays per traced world point (spot diagrams, flux estimates), at most 1e8 (each ray's
    /// result is kept).
    #[serde(default = "default_rays")]
    #[schemars(range(min = 1, max = MAX_RAYS))]
    pub rays: u64,
    /// Random seed; the same seed gives the same result.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Samples per pixel when rendering images.
    #[serde(default = "default_spp")]
    #[schemars(range(min = 1))]
    pub spp: u32,
    /// Exposure of PNG output in stops: radiance is multiplied by `2^exposure_ev`.
    #[serde(default)]
    pub exposure_ev: f64,
    /// Bits per channel of PNG output: 8 or 16.
    #[serde(default = "default_bit_depth")]
    #[schemars(extend("enum" = [8, 16]))]
    pub png_bit_depth: u8,
}

impl Default for RunSpec {
    fn default() -> Self {
        Self {
            rays: default_rays(),
            seed: default_seed(),
            spp: default_spp(),
            exposure_ev: 0.0,
            png_bit_depth: default_bit_depth(),
        }
    }
}
