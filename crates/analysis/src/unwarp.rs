//! Study 5, unwarping (docs/unwarping.md): maps between world directions (azimuth,
//! elevation) and omni-image positions, both ways, and the views built with them.
//!
//! Two models of the omni image ([`UnwarpModel`]):
//! - [`PaperModel`], the paper's Eq. 2 (Lin and Bajcsy 2001, sec. 4): image azimuth = world
//!   azimuth and `r = f_p tan(alpha - pi/2 - theta)`, with `r` the image radius from the
//!   principal point and `f_p` the viewpoint-to-image-plane distance. The model works in
//!   millimetres on the sensor (so non-square pixels need no special case) and converts with
//!   the pixel pitches; `f_p` is either the sensor distance `s_i` (the lens-centre pinhole C,
//!   the paper's "effective focal length ... in real camera pixels") or the focal length `f`
//!   (the front-focal-point pinhole F of the paper's Figure 4), see [`PaperFocal`].
//! - [`FittedModel`], fitted to the simulator's own pixel-to-direction mapping along radial
//!   lines of the image (chief rays where they reflect, else footprint means): elevation as
//!   a Chebyshev polynomial of the chief-ray angle `u = atan(r / s_i)`, monotone by check,
//!   and azimuth as image azimuth plus a fitted constant offset.
//!
//! Views ([`View`]): an azimuth x elevation panorama, or a pinhole perspective view centred
//! on a direction with world up (`-z`) up. [`unwarp`] resamples an omni image into a view
//! (bilinear; black outside the image or the model's range); [`render_view`] renders the
//! same view directly with an ideal pinhole camera at the viewpoint.
//!
//! Angles are radians inside this module's functions and degrees in every serialised field
//! (field names say so). Directions are system-frame vectors (BRIEF conventions: azimuth
//! `atan2(w_y, w_x)`, elevation `asin(-w_z)`, up is `-z`).

// `!(x > y)` is used on purpose: it also rejects NaN, which `x <= y` would let through.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod dots;
pub mod study;

pub use study::{
    DotRecord, Figure9Options, FocusChoice, MAX_VIEW_SIDE_PX, MIN_PANORAMA_STRIPE_ROWS,
    MIN_VIEW_DOT_SPACING_PX, ModelResult, PanoramaResult, PanoramaStudy, PaperFigure9,
    StripeTransition, StudyImage, UnwarpStudy, figure9, figure9_with, figure9_world_problems,
    figure12, figure12_world_problems,
};

use katoptra_optics::math::{azimuth, direction_from_az_el, elevation, wrap_angle};
use katoptra_optics::world::World;
use katoptra_optics::{MirrorShape, Ray, Rig, Sensor, Vec2, Vec3};
use katoptra_scene::num;
use katoptra_trace::path::{PathEnd, backward_path};
use katoptra_trace::render::Cmj;
use katoptra_trace::{PathClass, trace_footprint};
use rayon::prelude::*;
use serde::Serialize;
use std::f64::consts::{FRAC_PI_2, PI, TAU};
use std::sync::atomic::{AtomicU64, Ordering};

// ---------------------------------------------------------------------------------------
// Images
// ---------------------------------------------------------------------------------------

/// A linear RGB image, row-major from the top-left pixel; pixel `(x, y)` has its centre at
/// integer coordinates (BRIEF pixel convention).
#[derive(Clone, Debug, PartialEq)]
pub struct RgbImage {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<[f32; 3]>,
}

impl RgbImage {
    /// A black image.
    pub fn black(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            pixels: vec![[0.0; 3]; width as usize * height as usize],
        }
    }

    /// `None` unless `pixels.len() == width * height` and both sizes are positive.
    pub fn from_pixels(width: u32, height: u32, pixels: Vec<[f32; 3]>) -> Option<Self> {
        (width > 0 && height > 0 && pixels.len() == width as usize * height as usize).then_some(
            Self {
                width,
                height,
                pixels,
            },
        )
    }

    #[inline]
    pub fn get(&self, x: u32, y: u32) -> [f32; 3] {
        self.pixels[y as usize * self.width as usize + x as usize]
    }

    #[inline]
    pub fn set(&mut self, x: u32, y: u32, value: [f32; 3]) {
        let w = self.width as usize;
        self.pixels[y as usize * w + x as usize] = value;
    }

    /// Relative luminance per pixel (ITU-R BT.709 weights 0.2126, 0.7152, 0.0722).
    pub fn luminance(&self) -> Vec<f32> {
        self.pixels
            .iter()
            .map(|p| 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2])
            .collect()
    }

    /// Bilinear interpolation at `(x, y)` (pixel coordinates, centres at integers). Defined
    /// on the pixel grid's area, `-0.5 <= x < width - 0.5` (and the same for `y`), with the
    /// edge pixels extended over their outer half; `None` outside.
    #[inline]
    pub fn sample_bilinear(&self, x: f64, y: f64) -> Option<[f32; 3]> {
        let (w, h) = (self.width as f64, self.height as f64);
        if !(x >= -0.5 && y >= -0.5 && x < w - 0.5 && y < h - 0.5) {
            return None;
        }
        let xc = x.clamp(0.0, w - 1.0);
        let yc = y.clamp(0.0, h - 1.0);
        let x0 = xc.floor();
        let y0 = yc.floor();
        let fx = (xc - x0) as f32;
        let fy = (yc - y0) as f32;
        let (x0, y0) = (x0 as u32, y0 as u32);
        let x1 = (x0 + 1).min(self.width - 1);
        let y1 = (y0 + 1).min(self.height - 1);
        let (a, b, c, d) = (
            self.get(x0, y0),
            self.get(x1, y0),
            self.get(x0, y1),
            self.get(x1, y1),
        );
        let mut out = [0.0f32; 3];
        for k in 0..3 {
            let top = a[k] + (b[k] - a[k]) * fx;
            let bottom = c[k] + (d[k] - c[k]) * fx;
            out[k] = top + (bottom - top) * fy;
        }
        Some(out)
    }
}

/// An omni image placed on its sensor's pixel grid: image pixel `(i, j)` is grid pixel
/// `(offset_px[0] + i, offset_px[1] + j)` (a crop keeps its place, as the renderer's EXR
/// data window does).
#[derive(Clone, Debug, PartialEq)]
pub struct OmniImage {
    pub image: RgbImage,
    pub offset_px: [u32; 2],
}

impl OmniImage {
    /// An image covering the whole grid.
    pub fn full(image: RgbImage) -> Self {
        Self {
            image,
            offset_px: [0, 0],
        }
    }

    /// Bilinear sample at a grid position; `None` outside the image.
    #[inline]
    pub fn sample(&self, grid_px: Vec2) -> Option<[f32; 3]> {
        self.image.sample_bilinear(
            grid_px.x - self.offset_px[0] as f64,
            grid_px.y - self.offset_px[1] as f64,
        )
    }
}

// ---------------------------------------------------------------------------------------
// Image geometry
// ---------------------------------------------------------------------------------------

/// The pixel grid a model maps to: size, principal point and pitches. Image radius and image
/// azimuth are measured on the un-inverted offset from the principal point in millimetres,
/// `((x - c_x) p_x, (y - c_y) p_y)` (ARCHITECTURE.md, conventions).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ImageGeometry {
    pub width_px: u32,
    pub height_px: u32,
    pub principal_point_px: [f64; 2],
    /// Pixel pitch `[x, y]` (mm).
    pub pitch_mm: [f64; 2],
}

impl ImageGeometry {
    pub fn of_sensor(sensor: &Sensor) -> Self {
        Self {
            width_px: sensor.width_px,
            height_px: sensor.height_px,
            principal_point_px: [sensor.principal_point_px.x, sensor.principal_point_px.y],
            pitch_mm: [sensor.pitch_x_mm, sensor.pitch_y_mm],
        }
    }

    /// Un-inverted image-plane offset of a pixel position from the principal point (mm).
    #[inline]
    pub fn offset_mm(&self, pixel: Vec2) -> Vec2 {
        Vec2::new(
            (pixel.x - self.principal_point_px[0]) * self.pitch_mm[0],
            (pixel.y - self.principal_point_px[1]) * self.pitch_mm[1],
        )
    }

    /// Inverse of [`Self::offset_mm`].
    #[inline]
    pub fn pixel_of_offset(&self, offset_mm: Vec2) -> Vec2 {
        Vec2::new(
            self.principal_point_px[0] + offset_mm.x / self.pitch_mm[0],
            self.principal_point_px[1] + offset_mm.y / self.pitch_mm[1],
        )
    }

    /// Distance (mm) from the principal point to the edge of the pixel grid (the outer edges
    /// of the border pixels) along image azimuth `phi`.
    pub fn edge_radius_mm(&self, phi: f64) -> f64 {
        let (s, c) = phi.sin_cos();
        let [cx, cy] = self.principal_point_px;
        let [px, py] = self.pitch_mm;
        let mut r = f64::INFINITY;
        if c > 1e-12 {
            r = r.min((self.width_px as f64 - 0.5 - cx) * px / c);
        } else if c < -1e-12 {
            r = r.min((-0.5 - cx) * px / c);
        }
        if s > 1e-12 {
            r = r.min((self.height_px as f64 - 0.5 - cy) * py / s);
        } else if s < -1e-12 {
            r = r.min((-0.5 - cy) * py / s);
        }
        r.max(0.0)
    }

    /// Radius (mm) of the largest circle about the principal point inside the grid.
    pub fn inscribed_radius_mm(&self) -> f64 {
        [0.0, FRAC_PI_2, PI, -FRAC_PI_2]
            .iter()
            .map(|&a| self.edge_radius_mm(a))
            .fold(f64::INFINITY, f64::min)
    }

    /// Radius (mm) of the smallest circle about the principal point containing the grid.
    pub fn circumscribed_radius_mm(&self) -> f64 {
        let [cx, cy] = self.principal_point_px;
        let [px, py] = self.pitch_mm;
        let xs = [(-0.5 - cx) * px, (self.width_px as f64 - 0.5 - cx) * px];
        let ys = [(-0.5 - cy) * py, (self.height_px as f64 - 0.5 - cy) * py];
        xs.iter()
            .flat_map(|x| ys.iter().map(move |y| x.hypot(*y)))
            .fold(0.0, f64::max)
    }
}

// ---------------------------------------------------------------------------------------
// The paper's model (Eq. 2)
// ---------------------------------------------------------------------------------------

/// Which distance plays `f_p` in Eq. 2 for a thin lens.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PaperFocal {
    /// `f_p = s_i`: the lens-centre pinhole C with its image plane, the sensor, at `s_i`
    /// (the paper's "image plane to viewpoint distance ... in real camera pixels").
    ImageDistance,
    /// `f_p = f`: the front-focal-point pinhole F with its image plane, the lens plane, at `f`
    /// (the paper's Figure 4; the F projection of an in-focus point is its image).
    FocalLength,
}

impl PaperFocal {
    pub fn key(self) -> &'static str {
        match self {
            PaperFocal::ImageDistance => "paper-si",
            PaperFocal::FocalLength => "paper-f",
        }
    }
}

/// Eq. 2 of Lin and Bajcsy (2001): image azimuth = world azimuth,
/// `r = f_p tan(alpha - pi/2 - theta)` (`r` and `f_p` in mm on the sensor here).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PaperModel {
    pub apex_angle_deg: f64,
    pub focal: PaperFocal,
    /// `f_p` in millimetres (`s_i` or `f`).
    pub f_p_mm: f64,
    /// `f_p` in pixels of the omni image, `[f_p / p_x, f_p / p_y]`.
    pub f_p_px: [f64; 2],
    pub geometry: ImageGeometry,
}

impl PaperModel {
    pub fn new(
        apex_angle_deg: f64,
        f_p_mm: f64,
        focal: PaperFocal,
        geometry: ImageGeometry,
    ) -> Self {
        Self {
            apex_angle_deg,
            focal,
            f_p_mm,
            f_p_px: [f_p_mm / geometry.pitch_mm[0], f_p_mm / geometry.pitch_mm[1]],
            geometry,
        }
    }

    /// The model of a rig with a cone mirror, on `geometry` (the rig's sensor or a resampling
    /// of it); `None` when the mirror is not a cone. The rig is taken as perfectly aligned
    /// (the paper's assumption): a mirror pose is ignored.
    pub fn for_rig(rig: &Rig, focal: PaperFocal, geometry: ImageGeometry) -> Option<Self> {
        let Some(MirrorShape::Cone(cone)) = rig.mirror.reference_shape() else {
            return None;
        };
        let f_p = match focal {
            PaperFocal::ImageDistance => rig.camera.sensor.distance_mm,
            PaperFocal::FocalLength => rig.camera.lens.focal_length_mm,
        };
        Some(Self::new(
            (2.0 * cone.half_angle).to_degrees(),
            f_p,
            focal,
            geometry,
        ))
    }

    /// `alpha - pi/2`, the highest elevation seen (radians).
    fn top_elevation(&self) -> f64 {
        self.apex_angle_deg.to_radians() - FRAC_PI_2
    }

    /// World direction of a pixel position: `theta = alpha - pi/2 - atan(r / f_p)`.
    pub fn direction_of_pixel(&self, pixel: Vec2) -> Option<Vec3> {
        let o = self.geometry.offset_mm(pixel);
        let beta = o.norm().atan2(self.f_p_mm);
        let el = self.top_elevation() - beta;
        Some(direction_from_az_el(o.y.atan2(o.x), el))
    }

    /// Pixel position of a world direction; `None` above `alpha - pi/2` or for a ray at 90
    /// degrees or more from the axis.
    pub fn pixel_of_direction(&self, dir: &Vec3) -> Option<Vec2> {
        let beta = self.top_elevation() - elevation(dir);
        if !(0.0..FRAC_PI_2).contains(&beta) {
            return None;
        }
        let r = self.f_p_mm * beta.tan();
        let phi = azimuth(dir);
        Some(
            self.geometry
                .pixel_of_offset(Vec2::new(r * phi.cos(), r * phi.sin())),
        )
    }

    /// The elevations whose full circle is on the grid (the paper's
    /// `[alpha - pi/2 - phi/2, alpha - pi/2]` with `tan(phi/2)` = inscribed radius / `f_p`),
    /// degrees.
    pub fn elevation_range_deg(&self) -> [f64; 2] {
        let top = self.top_elevation();
        let beta = self.geometry.inscribed_radius_mm().atan2(self.f_p_mm);
        [(top - beta).to_degrees(), top.to_degrees()]
    }
}

// ---------------------------------------------------------------------------------------
// The fitted model
// ---------------------------------------------------------------------------------------

/// What a pixel's world direction is taken from when fitting.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FitSource {
    /// The chief ray (through the centre of the stop) after the mirror: the centroid of a
    /// defocused spot follows it. Used where chief rays reflect.
    ChiefRay,
    /// The pixel's backward footprint (rays uniform over the entrance pupil) reflected into
    /// the world, direct and ghost alike: mean elevation and circular-mean azimuth. Used when
    /// chief rays do not reflect (an entrance pupil at the cone's tip).
    Footprint,
}

/// How to sample and fit the pixel-to-direction mapping.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitOptions {
    /// `None`: chief rays when at least half the sampled pixels' chief rays reflect, else
    /// footprints (as the resolution study decides).
    pub source: Option<FitSource>,
    /// Radial lines, at image azimuths `2 pi k / lines`.
    pub lines: u32,
    /// Spacing of the samples along a line, in pixels of the smaller pitch.
    pub step_px: f64,
    /// Backward rays per pixel for footprints.
    pub footprint_rays: u64,
    /// Distance from the origin at which a world ray's direction is taken: the direction from
    /// the origin to the ray's point at that distance (parallax of an off-origin viewpoint
    /// included); infinite: the ray's own direction.
    pub world_distance_mm: f64,
    /// Highest Chebyshev degree tried; lowered until the fit is monotone.
    pub max_degree: usize,
    pub seed: u64,
}

impl FitOptions {
    pub fn new(seed: u64) -> Self {
        Self {
            source: None,
            lines: 24,
            step_px: 2.0,
            footprint_rays: 128,
            world_distance_mm: f64::INFINITY,
            max_degree: 8,
            seed,
        }
    }
}

/// Elevation as a Chebyshev series in the chief-ray angle `u = atan(r / d)` (`r` the image
/// radius, `d` the sensor distance, both mm) over the sampled radii, and azimuth = image
/// azimuth + a constant offset. Fitted by least squares (SVD) to samples of the simulator's
/// mapping along radial lines; the degree is the highest up to `max_degree` whose curve is
/// strictly monotone on a 512-point grid (so the map inverts).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FittedModel {
    pub source: FitSource,
    /// Chebyshev coefficients `c_k` (degrees): `theta(u) = sum c_k T_k(t)`,
    /// `t = 2 (u - u_0) / (u_1 - u_0) - 1`.
    pub coefficients_deg: Vec<f64>,
    pub degree: usize,
    /// `d` of `u = atan(r / d)` (mm): the sensor distance.
    pub angle_scale_mm: f64,
    /// Image radii the fit covers (mm): from the centre when the samples start there (the
    /// first is half a step out), to the farthest sample; outside, the model is undefined.
    pub radius_range_mm: [f64; 2],
    /// Elevations the fit covers (deg), low to high.
    pub elevation_range_deg: [f64; 2],
    /// World azimuth - image azimuth (deg), circular mean over the samples.
    pub azimuth_offset_deg: f64,
    pub samples: usize,
    pub lines: u32,
    pub rays_per_pixel: u64,
    /// Fit residuals (deg).
    pub elevation_rms_residual_deg: f64,
    pub elevation_max_residual_deg: f64,
    pub azimuth_rms_residual_deg: f64,
    pub azimuth_max_residual_deg: f64,
    /// Mean resultant length of the world azimuths of a pixel's rays about their mean, averaged
    /// over the samples: 1 when each pixel sees one azimuth (chief rays), near 0 when a pixel
    /// sees all azimuths (no azimuthal structure in the image).
    pub mean_azimuth_concentration: f64,
    pub monotone: bool,
    /// `None`: directions of the rays themselves (world at infinity).
    pub world_distance_mm: Option<f64>,
    pub geometry: ImageGeometry,
    #[serde(skip)]
    u_range: [f64; 2],
    /// Sign of d(theta)/du (+1 or -1).
    #[serde(skip)]
    slope_sign: f64,
}

/// One sample of the simulator's mapping.
#[derive(Clone, Copy, Debug, PartialEq)]
struct MappingSample {
    r_mm: f64,
    phi: f64,
    elevation: f64,
    azimuth: f64,
    concentration: f64,
}

/// The direction from the origin to the point at distance `distance_mm` from the origin on
/// `ray` (the ray's own direction when the distance is infinite or the ray never gets there).
fn seen_direction(ray: &Ray, distance_mm: f64) -> Vec3 {
    let u = ray.dir.normalize();
    if !distance_mm.is_finite() {
        return u;
    }
    // |o + t u| = d: t = -o.u + sqrt((o.u)^2 - |o|^2 + d^2).
    let ou = ray.origin.dot(&u);
    let disc = ou * ou - ray.origin.norm_squared() + distance_mm * distance_mm;
    if disc < 0.0 {
        return u;
    }
    let t = -ou + disc.sqrt();
    if t <= 0.0 {
        return u;
    }
    (ray.origin + u * t).normalize()
}

/// The world ray of a pixel's chief ray after at least one mirror reflection.
pub fn chief_world_ray(rig: &Rig, pixel: Vec2) -> Option<Ray> {
    let ray = rig.camera.chief_ray(pixel).ok()?;
    match backward_path(rig, ray) {
        PathEnd::Leaves {
            ray, reflections, ..
        } if reflections >= 1 => Some(ray),
        _ => None,
    }
}

/// Where the radial line from the principal point at image azimuth `phi` crosses the pixel
/// grid (the outer edges of its border pixels): `[enter, exit]` radii (mm), `None` when it
/// misses the grid. The slab method (Kay and Kajiya, "Ray tracing complex scenes", SIGGRAPH
/// 1986): the intersection of the line's intervals between the two vertical and the two
/// horizontal edges. `enter` is negative when the principal point is inside the grid.
fn line_on_grid_mm(geometry: &ImageGeometry, phi: f64) -> Option<[f64; 2]> {
    let (s, c) = phi.sin_cos();
    let [cx, cy] = geometry.principal_point_px;
    let [px, py] = geometry.pitch_mm;
    let slab = |centre: f64, size: u32, pitch: f64, dir: f64| -> Option<[f64; 2]> {
        let (lo, hi) = (-0.5 - centre, size as f64 - 0.5 - centre);
        if dir.abs() > 1e-12 {
            let (a, b) = (lo * pitch / dir, hi * pitch / dir);
            Some([a.min(b), a.max(b)])
        } else if lo <= 0.0 && hi >= 0.0 {
            Some([f64::NEG_INFINITY, f64::INFINITY])
        } else {
            None
        }
    };
    let [x0, x1] = slab(cx, geometry.width_px, px, c)?;
    let [y0, y1] = slab(cy, geometry.height_px, py, s)?;
    let (enter, exit) = (x0.max(y0), x1.min(y1));
    (exit > enter.max(0.0)).then_some([enter, exit])
}

/// The sample pixels: `lines` radial lines from the principal point to the grid edge, at
/// image azimuths `2 pi k / lines`, and four more through the grid's corners (so the fit
/// covers every pixel of the grid). A principal point off the grid is sampled only where
/// each line crosses the grid, from the edge it enters by (a line that misses the grid
/// gives no sample): the pixels between the principal point and the grid are not on the
/// image, and sampling them made the work grow with the principal point's distance (at
/// 1e6 px off the Figure 3 sensor, over 60 s; at 1e7 px an aborted 4.3 GB allocation).
fn line_pixels(geometry: &ImageGeometry, lines: u32, step_px: f64) -> Vec<(f64, f64, Vec2)> {
    let step_mm = step_px.max(0.05) * geometry.pitch_mm[0].min(geometry.pitch_mm[1]);
    let mut azimuths: Vec<f64> = (0..lines.max(1))
        .map(|k| wrap_angle(TAU * k as f64 / lines.max(1) as f64))
        .collect();
    let (w, h) = (geometry.width_px as f64, geometry.height_px as f64);
    for corner in [
        Vec2::new(-0.5, -0.5),
        Vec2::new(w - 0.5, -0.5),
        Vec2::new(-0.5, h - 0.5),
        Vec2::new(w - 0.5, h - 0.5),
    ] {
        let o = geometry.offset_mm(corner);
        // Just inside the corner, so the line ends on the grid.
        azimuths.push(o.y.atan2(o.x));
    }
    let [cx, cy] = geometry.principal_point_px;
    let on_grid = (-0.5..=w - 0.5).contains(&cx) && (-0.5..=h - 0.5).contains(&cy);
    let mut out = Vec::new();
    for phi in azimuths {
        let (s, c) = phi.sin_cos();
        let (mut r, r_edge) = if on_grid {
            // From half a step out to the edge.
            (0.5 * step_mm, geometry.edge_radius_mm(phi))
        } else if let Some([enter, exit]) = line_on_grid_mm(geometry, phi) {
            // From the entry edge itself (just inside), every step.
            let first = enter * (1.0 + 1e-9);
            out.push((
                first,
                phi,
                geometry.pixel_of_offset(Vec2::new(first * c, first * s)),
            ));
            (first + step_mm, exit)
        } else {
            continue;
        };
        while r < r_edge {
            out.push((r, phi, geometry.pixel_of_offset(Vec2::new(r * c, r * s))));
            r += step_mm;
        }
        // The last sample on the edge itself, so the fitted range reaches it.
        let r_last = r_edge * (1.0 - 1e-9);
        out.push((
            r_last,
            phi,
            geometry.pixel_of_offset(Vec2::new(r_last * c, r_last * s)),
        ));
    }
    out
}

fn sample_mapping(
    rig: &Rig,
    pixel: Vec2,
    source: FitSource,
    options: &FitOptions,
    index: u64,
) -> Option<(f64, f64, f64)> {
    match source {
        FitSource::ChiefRay => {
            let ray = chief_world_ray(rig, pixel)?;
            let d = seen_direction(&ray, options.world_distance_mm);
            Some((elevation(&d), azimuth(&d), 1.0))
        }
        FitSource::Footprint => {
            let seed = options.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index;
            let fp = trace_footprint(rig, pixel, options.footprint_rays.max(1), seed);
            let (mut w_sum, mut el_sum, mut cx, mut cy) = (0.0, 0.0, 0.0, 0.0);
            for s in &fp.samples {
                let class = s.fate.class();
                if !(class == PathClass::Direct || class == PathClass::Ghost) || s.throughput <= 0.0
                {
                    continue;
                }
                let d = seen_direction(&s.world_ray, options.world_distance_mm);
                let w = s.throughput;
                let az = azimuth(&d);
                w_sum += w;
                el_sum += w * elevation(&d);
                cx += w * az.cos();
                cy += w * az.sin();
            }
            if w_sum <= 0.0 {
                return None;
            }
            let concentration = cx.hypot(cy) / w_sum;
            Some((el_sum / w_sum, cy.atan2(cx), concentration))
        }
    }
}

/// Chebyshev polynomials `T_0 .. T_degree` at `t` (written into `out`).
fn chebyshev_basis(t: f64, out: &mut [f64]) {
    if out.is_empty() {
        return;
    }
    out[0] = 1.0;
    if out.len() > 1 {
        out[1] = t;
    }
    for k in 2..out.len() {
        out[k] = 2.0 * t * out[k - 1] - out[k - 2];
    }
}

/// Clenshaw's recurrence for `sum c_k T_k(t)` (Press et al., *Numerical Recipes*, 3rd ed.,
/// sec. 5.8).
fn chebyshev_eval(c: &[f64], t: f64) -> f64 {
    let (mut b1, mut b2) = (0.0, 0.0);
    for &ck in c.iter().skip(1).rev() {
        let b0 = 2.0 * t * b1 - b2 + ck;
        b2 = b1;
        b1 = b0;
    }
    t * b1 - b2 + c.first().copied().unwrap_or(0.0)
}

fn least_squares(ts: &[f64], ys: &[f64], degree: usize) -> Option<Vec<f64>> {
    let n = ts.len();
    let m = degree + 1;
    if n < m {
        return None;
    }
    let mut a = nalgebra::DMatrix::<f64>::zeros(n, m);
    let mut row = vec![0.0; m];
    for (i, &t) in ts.iter().enumerate() {
        chebyshev_basis(t, &mut row);
        for (j, v) in row.iter().enumerate() {
            a[(i, j)] = *v;
        }
    }
    let b = nalgebra::DVector::from_column_slice(ys);
    let svd = a.svd(true, true);
    let x = svd.solve(&b, 1e-12).ok()?;
    Some(x.iter().copied().collect())
}

/// Fits a [`FittedModel`] to the rig's mapping on `geometry` (the rig's sensor or a
/// resampling of it: the mapping is traced on the rig's own sensor, whose physical grid is
/// the same). `None` when fewer than `max_degree + 2` pixels give a direction.
pub fn fit_model(rig: &Rig, geometry: &ImageGeometry, options: &FitOptions) -> Option<FittedModel> {
    let rig_geometry = ImageGeometry::of_sensor(&rig.camera.sensor);
    let pixels = line_pixels(&rig_geometry, options.lines, options.step_px);
    let source = options.source.unwrap_or_else(|| {
        let reflecting = pixels
            .par_iter()
            .filter(|(_, _, p)| chief_world_ray(rig, *p).is_some())
            .count();
        if reflecting * 2 >= pixels.len() {
            FitSource::ChiefRay
        } else {
            FitSource::Footprint
        }
    });
    let samples: Vec<MappingSample> = pixels
        .par_iter()
        .enumerate()
        .filter_map(|(i, &(r_mm, phi, pixel))| {
            let (el, az, concentration) = sample_mapping(rig, pixel, source, options, i as u64)?;
            Some(MappingSample {
                r_mm,
                phi,
                elevation: el,
                azimuth: az,
                concentration,
            })
        })
        .collect();
    let d = rig.camera.sensor.distance_mm;
    if samples.len() < options.max_degree + 2 {
        return None;
    }
    let us: Vec<f64> = samples.iter().map(|s| s.r_mm.atan2(d)).collect();
    let step_mm =
        options.step_px.max(0.05) * rig_geometry.pitch_mm[0].min(rig_geometry.pitch_mm[1]);
    let r_min = samples.iter().map(|s| s.r_mm).fold(f64::INFINITY, f64::min);
    // When the samples start at the centre (the first is half a step out), the domain does too.
    let r0 = if r_min <= 1.5 * step_mm { 0.0 } else { r_min };
    let u0 = r0.atan2(d);
    let u1 = us.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !(u1 > u0) {
        return None;
    }
    let ts: Vec<f64> = us
        .iter()
        .map(|u| 2.0 * (u - u0) / (u1 - u0) - 1.0)
        .collect();
    let ys: Vec<f64> = samples.iter().map(|s| s.elevation.to_degrees()).collect();
    let mut chosen = None;
    for degree in (1..=options.max_degree.max(1)).rev() {
        let Some(c) = least_squares(&ts, &ys, degree) else {
            continue;
        };
        let grid: Vec<f64> = (0..512)
            .map(|i| chebyshev_eval(&c, -1.0 + 2.0 * i as f64 / 511.0))
            .collect();
        let diffs: Vec<f64> = grid.windows(2).map(|w| w[1] - w[0]).collect();
        let monotone = diffs.iter().all(|d| *d > 0.0) || diffs.iter().all(|d| *d < 0.0);
        if monotone {
            chosen = Some((c, degree, true));
            break;
        }
        if degree == 1 {
            chosen = Some((c, degree, false));
        }
    }
    let (coefficients, degree, monotone) = chosen?;
    let mut el_sq = 0.0;
    let mut el_max = 0.0f64;
    for (t, y) in ts.iter().zip(&ys) {
        let r = chebyshev_eval(&coefficients, *t) - y;
        el_sq += r * r;
        el_max = el_max.max(r.abs());
    }
    // Azimuth offset: circular mean of (world azimuth - image azimuth).
    let (mut sx, mut sy) = (0.0, 0.0);
    for s in &samples {
        let delta = s.azimuth - s.phi;
        sx += delta.cos();
        sy += delta.sin();
    }
    let offset = sy.atan2(sx);
    let mut az_sq = 0.0;
    let mut az_max = 0.0f64;
    for s in &samples {
        let r = wrap_angle(s.azimuth - s.phi - offset).to_degrees();
        az_sq += r * r;
        az_max = az_max.max(r.abs());
    }
    let n = samples.len() as f64;
    let e0 = chebyshev_eval(&coefficients, -1.0);
    let e1 = chebyshev_eval(&coefficients, 1.0);
    let r1 = samples
        .iter()
        .map(|s| s.r_mm)
        .fold(f64::NEG_INFINITY, f64::max);
    Some(FittedModel {
        source,
        coefficients_deg: coefficients,
        degree,
        angle_scale_mm: d,
        radius_range_mm: [r0, r1],
        elevation_range_deg: [e0.min(e1), e0.max(e1)],
        azimuth_offset_deg: offset.to_degrees(),
        samples: samples.len(),
        lines: options.lines,
        rays_per_pixel: match source {
            FitSource::ChiefRay => 1,
            FitSource::Footprint => options.footprint_rays.max(1),
        },
        elevation_rms_residual_deg: (el_sq / n).sqrt(),
        elevation_max_residual_deg: el_max,
        azimuth_rms_residual_deg: (az_sq / n).sqrt(),
        azimuth_max_residual_deg: az_max,
        mean_azimuth_concentration: samples.iter().map(|s| s.concentration).sum::<f64>() / n,
        monotone,
        world_distance_mm: options
            .world_distance_mm
            .is_finite()
            .then_some(options.world_distance_mm),
        geometry: *geometry,
        u_range: [u0, u1],
        slope_sign: if e1 >= e0 { 1.0 } else { -1.0 },
    })
}

impl FittedModel {
    /// Elevation (radians) at image radius `r_mm`; `None` outside the fitted radii.
    pub fn elevation_at_radius(&self, r_mm: f64) -> Option<f64> {
        let [r0, r1] = self.radius_range_mm;
        if !(r_mm >= r0 - 1e-9 && r_mm <= r1 + 1e-9) {
            return None;
        }
        let u = r_mm.atan2(self.angle_scale_mm);
        Some(self.elevation_at_u(u).to_radians())
    }

    fn elevation_at_u(&self, u: f64) -> f64 {
        let [u0, u1] = self.u_range;
        chebyshev_eval(&self.coefficients_deg, 2.0 * (u - u0) / (u1 - u0) - 1.0)
    }

    /// Image radius (mm) of elevation `el` (radians), by bisection on the monotone fit;
    /// `None` outside the fitted elevations.
    pub fn radius_at_elevation(&self, el: f64) -> Option<f64> {
        let target = el.to_degrees();
        let [lo, hi] = self.elevation_range_deg;
        if !(target >= lo - 1e-9 && target <= hi + 1e-9) {
            return None;
        }
        let [mut a, mut b] = self.u_range;
        // g(u) = sign * (theta(u) - target) increases with u.
        for _ in 0..60 {
            let m = 0.5 * (a + b);
            if self.slope_sign * (self.elevation_at_u(m) - target) < 0.0 {
                a = m;
            } else {
                b = m;
            }
        }
        Some(self.angle_scale_mm * (0.5 * (a + b)).tan())
    }

    pub fn direction_of_pixel(&self, pixel: Vec2) -> Option<Vec3> {
        let o = self.geometry.offset_mm(pixel);
        let el = self.elevation_at_radius(o.norm())?;
        let az = o.y.atan2(o.x) + self.azimuth_offset_deg.to_radians();
        Some(direction_from_az_el(az, el))
    }

    pub fn pixel_of_direction(&self, dir: &Vec3) -> Option<Vec2> {
        let r = self.radius_at_elevation(elevation(dir))?;
        let phi = azimuth(dir) - self.azimuth_offset_deg.to_radians();
        Some(
            self.geometry
                .pixel_of_offset(Vec2::new(r * phi.cos(), r * phi.sin())),
        )
    }

    /// The same fitted curve on another pixel grid of the same physical sensor.
    pub fn with_geometry(&self, geometry: ImageGeometry) -> Self {
        Self {
            geometry,
            ..self.clone()
        }
    }
}

// ---------------------------------------------------------------------------------------
// Either model
// ---------------------------------------------------------------------------------------

/// A map between world directions and omni-image pixel positions, both ways.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum UnwarpModel {
    Paper(PaperModel),
    Fitted(FittedModel),
}

impl UnwarpModel {
    /// A short key: `paper-si`, `paper-f` or `fitted`.
    pub fn key(&self) -> &'static str {
        match self {
            UnwarpModel::Paper(p) => p.focal.key(),
            UnwarpModel::Fitted(_) => "fitted",
        }
    }

    /// A one-line description with the numbers that define it.
    pub fn describe(&self) -> String {
        match self {
            UnwarpModel::Paper(p) => format!(
                "Eq. 2, r = f_p tan(alpha - 90 deg - theta), alpha {:.3} deg, f_p = {} = {:.4} mm ({:.2} x {:.2} px)",
                p.apex_angle_deg,
                match p.focal {
                    PaperFocal::ImageDistance => "s_i",
                    PaperFocal::FocalLength => "f",
                },
                p.f_p_mm,
                p.f_p_px[0],
                p.f_p_px[1]
            ),
            UnwarpModel::Fitted(f) => format!(
                "fitted to {} ({} samples on {} lines), Chebyshev degree {} in atan(r / {:.4} mm), residual RMS {:.4} deg (max {:.4}), azimuth offset {:.4} deg",
                match f.source {
                    FitSource::ChiefRay => "chief rays",
                    FitSource::Footprint => "footprint means",
                },
                f.samples,
                f.lines,
                f.degree,
                f.angle_scale_mm,
                f.elevation_rms_residual_deg,
                f.elevation_max_residual_deg,
                f.azimuth_offset_deg
            ),
        }
    }

    /// Unit world direction of an omni-image pixel position; `None` outside the model.
    pub fn direction_of_pixel(&self, pixel: Vec2) -> Option<Vec3> {
        match self {
            UnwarpModel::Paper(p) => p.direction_of_pixel(pixel),
            UnwarpModel::Fitted(f) => f.direction_of_pixel(pixel),
        }
    }

    /// Omni-image pixel position of a world direction (need not be normalised); `None`
    /// outside the model's elevations. The position may lie off the pixel grid.
    pub fn pixel_of_direction(&self, dir: &Vec3) -> Option<Vec2> {
        match self {
            UnwarpModel::Paper(p) => p.pixel_of_direction(dir),
            UnwarpModel::Fitted(f) => f.pixel_of_direction(dir),
        }
    }

    /// The elevations the model covers (deg): for Eq. 2 the full circles on the grid, for a
    /// fit the fitted range.
    pub fn elevation_range_deg(&self) -> [f64; 2] {
        match self {
            UnwarpModel::Paper(p) => p.elevation_range_deg(),
            UnwarpModel::Fitted(f) => f.elevation_range_deg,
        }
    }

    pub fn geometry(&self) -> &ImageGeometry {
        match self {
            UnwarpModel::Paper(p) => &p.geometry,
            UnwarpModel::Fitted(f) => &f.geometry,
        }
    }
}

// ---------------------------------------------------------------------------------------
// Views
// ---------------------------------------------------------------------------------------

/// An output view: what each of its pixels looks at from the viewpoint.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum View {
    /// Azimuth increasing left to right over `azimuth_range_deg`, elevation decreasing top to
    /// bottom over `elevation_range_deg` (the scene format's panorama orientation); each
    /// pixel covers an equal cell of (azimuth, elevation), its centre at the cell centre.
    Panorama {
        azimuth_range_deg: [f64; 2],
        elevation_range_deg: [f64; 2],
        width_px: u32,
        height_px: u32,
    },
    /// A pinhole view looking along `(azimuth_deg, elevation_deg)`, world up (`-z`) up, the
    /// horizontal field of view spanning the full width (outer pixel edges); square pixels,
    /// principal point at the centre `((W-1)/2, (H-1)/2)`.
    Perspective {
        azimuth_deg: f64,
        elevation_deg: f64,
        horizontal_fov_deg: f64,
        width_px: u32,
        height_px: u32,
    },
}

impl View {
    pub fn width(&self) -> u32 {
        match *self {
            View::Panorama { width_px, .. } | View::Perspective { width_px, .. } => width_px,
        }
    }

    pub fn height(&self) -> u32 {
        match *self {
            View::Panorama { height_px, .. } | View::Perspective { height_px, .. } => height_px,
        }
    }

    /// Focal length of a perspective view (pixels): `(W / 2) / tan(fov / 2)`.
    pub fn focal_px(&self) -> Option<f64> {
        match *self {
            View::Perspective {
                horizontal_fov_deg,
                width_px,
                ..
            } => Some(0.5 * width_px as f64 / (0.5 * horizontal_fov_deg.to_radians()).tan()),
            View::Panorama { .. } => None,
        }
    }

    /// Forward, right and up unit vectors of a perspective view (system frame):
    /// `right = forward x up_world`, `up = right x forward`, with `up_world = -z`.
    fn basis(azimuth_deg: f64, elevation_deg: f64) -> (Vec3, Vec3, Vec3) {
        let f = direction_from_az_el(azimuth_deg.to_radians(), elevation_deg.to_radians());
        let up_world = Vec3::new(0.0, 0.0, -1.0);
        let right = f.cross(&up_world).normalize();
        let up = right.cross(&f);
        (f, right, up)
    }

    /// Unit direction of view position `p` (pixel coordinates, centres at integers).
    pub fn direction(&self, p: Vec2) -> Vec3 {
        match *self {
            View::Panorama {
                azimuth_range_deg: [a0, a1],
                elevation_range_deg: [e0, e1],
                width_px,
                height_px,
            } => {
                let az = a0 + (p.x + 0.5) / width_px as f64 * (a1 - a0);
                let el = e1 - (p.y + 0.5) / height_px as f64 * (e1 - e0);
                direction_from_az_el(az.to_radians(), el.to_radians())
            }
            View::Perspective {
                azimuth_deg,
                elevation_deg,
                width_px,
                height_px,
                ..
            } => {
                let (f, right, up) = Self::basis(azimuth_deg, elevation_deg);
                let focal = self.focal_px().unwrap_or(1.0);
                let cx = (width_px as f64 - 1.0) / 2.0;
                let cy = (height_px as f64 - 1.0) / 2.0;
                (f * focal + right * (p.x - cx) - up * (p.y - cy)).normalize()
            }
        }
    }

    /// View position of a direction (need not be normalised); `None` behind a perspective
    /// view. Panorama azimuths wrap into `[a0, a0 + 360)`.
    pub fn project(&self, dir: &Vec3) -> Option<Vec2> {
        match *self {
            View::Panorama {
                azimuth_range_deg: [a0, a1],
                elevation_range_deg: [e0, e1],
                width_px,
                height_px,
            } => {
                let az = a0 + (azimuth(dir).to_degrees() - a0).rem_euclid(360.0);
                let el = elevation(dir).to_degrees();
                Some(Vec2::new(
                    (az - a0) / (a1 - a0) * width_px as f64 - 0.5,
                    (e1 - el) / (e1 - e0) * height_px as f64 - 0.5,
                ))
            }
            View::Perspective {
                azimuth_deg,
                elevation_deg,
                width_px,
                height_px,
                ..
            } => {
                let (f, right, up) = Self::basis(azimuth_deg, elevation_deg);
                let z = dir.dot(&f);
                if z <= 0.0 {
                    return None;
                }
                let focal = self.focal_px().unwrap_or(1.0);
                let cx = (width_px as f64 - 1.0) / 2.0;
                let cy = (height_px as f64 - 1.0) / 2.0;
                Some(Vec2::new(
                    cx + focal * dir.dot(&right) / z,
                    cy - focal * dir.dot(&up) / z,
                ))
            }
        }
    }

    /// Problems with the view's parameters (empty when it is usable).
    pub fn problems(&self) -> Vec<String> {
        let mut out = Vec::new();
        if self.width() == 0 || self.height() == 0 {
            out.push(format!(
                "the view must have at least one pixel, got {} x {}",
                self.width(),
                self.height()
            ));
        }
        match *self {
            View::Panorama {
                azimuth_range_deg: [a0, a1],
                elevation_range_deg: [e0, e1],
                ..
            } => {
                if !(a1 > a0 && a1 - a0 <= 360.0) {
                    out.push(format!(
                        "azimuth range {}..{} deg must increase by at most 360 deg",
                        num(a0),
                        num(a1)
                    ));
                }
                if !(e1 > e0 && e0 >= -90.0 && e1 <= 90.0) {
                    out.push(format!(
                        "elevation range {}..{} deg must increase within -90..90 deg",
                        num(e0),
                        num(e1)
                    ));
                }
            }
            View::Perspective {
                elevation_deg,
                horizontal_fov_deg,
                ..
            } => {
                if !(elevation_deg > -90.0 && elevation_deg < 90.0) {
                    out.push(format!(
                        "elevation {} deg must be within (-90, 90) (world up is the view's up)",
                        num(elevation_deg)
                    ));
                }
                if !(MIN_FOV_DEG..180.0).contains(&horizontal_fov_deg) {
                    out.push(format!(
                        "horizontal field of view {} deg must be within [{}, 180)",
                        num(horizontal_fov_deg),
                        num(MIN_FOV_DEG)
                    ));
                }
            }
        }
        out
    }
}

/// The narrowest perspective view (deg). Its focal length `(W/2) / tan(FOV/2)` is then at most
/// 9.4e11 px at the widest 16384 px view, and the squares of the ray directions stay finite;
/// at 1e-152 deg they overflowed and every pixel came out black, blamed on the elevations.
pub const MIN_FOV_DEG: f64 = 1e-6;

/// Resamples an omni image into `view` through `model`: each output pixel centre's direction
/// is mapped to an omni-image position and sampled bilinearly; black where the model is
/// undefined or the position falls outside the omni image.
pub fn unwarp(omni: &OmniImage, model: &UnwarpModel, view: &View) -> RgbImage {
    unwarp_counted(omni, model, view).0
}

/// [`unwarp`], and how many of the view's pixels were sampled from the omni image (the rest
/// are black: the model is undefined there or the position falls outside the image).
///
/// The view is written row by row into one buffer of its final size, 12 bytes a pixel: a
/// `collect` of the rows' pixels kept every thread's pieces and the joined vector at once,
/// twice that address space (a 16384 x 16384 view aborted under a 4 GB `ulimit -v` with
/// "memory allocation of 3221225472 bytes failed" after its 3.2 GB of pieces).
pub fn unwarp_counted(omni: &OmniImage, model: &UnwarpModel, view: &View) -> (RgbImage, u64) {
    let (w, h) = (view.width(), view.height());
    let mut image = RgbImage::black(w, h);
    // A count of whole numbers: the same for any order of the additions.
    let covered = AtomicU64::new(0);
    image
        .pixels
        .par_chunks_mut(w.max(1) as usize)
        .enumerate()
        .for_each(|(y, row)| {
            let mut n = 0;
            for (x, out) in row.iter_mut().enumerate() {
                let d = view.direction(Vec2::new(x as f64, y as f64));
                if let Some(c) = model.pixel_of_direction(&d).and_then(|p| omni.sample(p)) {
                    *out = c;
                    n += 1;
                }
            }
            covered.fetch_add(n, Ordering::Relaxed);
        });
    (image, covered.into_inner())
}

/// SplitMix64 (Steele, Lea and Flood, "Fast splittable pseudorandom number generators",
/// OOPSLA 2014): a hash of the seed and a pixel index into a pattern seed.
#[inline]
fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Renders `view` with an ideal pinhole camera at `origin` (system frame, mm): no lens, no
/// mirror, `World::trace` along each sample's direction. `spp` samples per pixel jittered over
/// the pixel's area by a correlated multi-jittered pattern (Kensler 2013) seeded per pixel
/// from `seed`, averaged (a box filter). Deterministic for any number of threads.
pub fn render_view(world: &World, view: &View, origin: &Vec3, spp: u32, seed: u64) -> RgbImage {
    let (w, h) = (view.width(), view.height());
    let spp = spp.max(1);
    let cmj = Cmj::new(spp);
    // Written in place, a row a task: collecting an unindexed parallel iterator would hold
    // its pieces and the joined image at once.
    let mut pixels = vec![[0.0f32; 3]; w as usize * h as usize];
    pixels
        .par_chunks_mut((w as usize).max(1))
        .enumerate()
        .for_each(|(y, row)| {
            for (x, pixel) in row.iter_mut().enumerate() {
                let index = y as u64 * w as u64 + x as u64;
                let pattern = splitmix64(seed ^ splitmix64(index)) as u32;
                let mut sum = [0.0f64; 3];
                for s in 0..spp {
                    let j = cmj.sample(s, pattern) - Vec2::new(0.5, 0.5);
                    let d = view.direction(Vec2::new(x as f64 + j.x, y as f64 + j.y));
                    let c = world.trace(&Ray::new(*origin, d)).radiance;
                    for k in 0..3 {
                        sum[k] += c[k];
                    }
                }
                *pixel = sum.map(|v| (v / spp as f64) as f32);
            }
        });
    RgbImage {
        width: w,
        height: h,
        pixels,
    }
}

/// Angle between two directions (radians), stable for small angles (atan2 of the cross and
/// dot products).
pub fn angle_between(a: &Vec3, b: &Vec3) -> f64 {
    a.cross(b).norm().atan2(a.dot(b))
}
