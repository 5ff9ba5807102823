//! The world the rig looks at: emitting surfaces with radiance patterns.
//!
//! Every world surface is an emitter (no lighting is simulated), so an image is the exact
//! integral of the radiance the optics collects. The world has an optional environment at
//! infinity, a pattern over (azimuth, elevation) in degrees (BRIEF conventions: azimuth
//! `atan2(w_y, w_x)`, elevation `asin(-w_z)`, positive toward the camera side), and objects
//! at finite distance: textured rectangles and cylinders about the system z axis, each with a
//! pattern over surface coordinates `(u, v)` in millimetres. Physical "up" is `-z`.
//!
//! Radiance is linear RGB, `[r, g, b]` as `f64`. Surfaces are one-sided emitters: the back of
//! a rectangle and the outside of a cylinder are opaque and black. No I/O happens here; image
//! textures arrive as pixels ([`Texture`]) from the scene loader.

use crate::math::{Ray, Vec3};
use std::f64::consts::{PI, TAU};
use std::sync::Arc;

/// Linear RGB radiance.
pub type Rgb = [f64; 3];

const BLACK: Rgb = [0.0, 0.0, 0.0];

/// Smallest ray parameter at which a world object counts as hit (as for mirrors).
pub const WORLD_T_EPSILON: f64 = 1e-9;

/// An RGB image in linear radiance units, row-major from the top-left pixel.
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    width: u32,
    height: u32,
    pixels: Vec<[f32; 3]>,
}

impl Texture {
    /// A texture of `width x height` pixels; `None` when either size is zero or the pixel
    /// count does not match.
    pub fn new(width: u32, height: u32, pixels: Vec<[f32; 3]>) -> Option<Self> {
        if width == 0 || height == 0 || pixels.len() != width as usize * height as usize {
            return None;
        }
        Some(Self {
            width,
            height,
            pixels,
        })
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    pub fn pixels(&self) -> &[[f32; 3]] {
        &self.pixels
    }

    #[inline]
    fn texel(&self, x: usize, y: usize) -> [f32; 3] {
        self.pixels[y * self.width as usize + x]
    }

    /// Bilinear lookup at `(s, t)`, `s` from the left edge (0) to the right edge (1), `t`
    /// from the top edge (0) to the bottom edge (1); pixel `(i, j)` has its centre at
    /// `((i + 0.5) / W, (j + 0.5) / H)`. With `wrap_s` the image repeats horizontally (an
    /// equirectangular panorama); otherwise, and always vertically, the edge pixels extend.
    pub fn sample(&self, s: f64, t: f64, wrap_s: bool) -> Rgb {
        let (w, h) = (self.width as usize, self.height as usize);
        let x = if s.is_finite() {
            s * w as f64 - 0.5
        } else {
            0.0
        };
        let y = if t.is_finite() {
            t * h as f64 - 0.5
        } else {
            0.0
        };
        let x0f = x.floor();
        let y0f = y.floor();
        let fx = x - x0f;
        let fy = y - y0f;
        let col = |i: f64| -> usize {
            if wrap_s {
                (i.rem_euclid(w as f64) as usize).min(w - 1)
            } else {
                i.clamp(0.0, (w - 1) as f64) as usize
            }
        };
        let row = |j: f64| -> usize { j.clamp(0.0, (h - 1) as f64) as usize };
        let (x0, x1) = (col(x0f), col(x0f + 1.0));
        let (y0, y1) = (row(y0f), row(y0f + 1.0));
        let (a, b, c, d) = (
            self.texel(x0, y0),
            self.texel(x1, y0),
            self.texel(x0, y1),
            self.texel(x1, y1),
        );
        let mut out = [0.0; 3];
        for k in 0..3 {
            let top = a[k] as f64 * (1.0 - fx) + b[k] as f64 * fx;
            let bottom = c[k] as f64 * (1.0 - fx) + d[k] as f64 * fx;
            out[k] = top * (1.0 - fy) + bottom * fy;
        }
        out
    }
}

/// Along which pattern coordinate a stripe sequence advances.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StripeAxis {
    /// The colour changes with `u`: stripes of constant `u` (vertical on an upright surface).
    U,
    /// The colour changes with `v`: stripes of constant `v` (horizontal bands).
    V,
}

/// A repeating sequence of coloured stripes.
#[derive(Clone, Debug, PartialEq)]
pub struct Stripes {
    axis: StripeAxis,
    widths: Vec<f64>,
    colors: Vec<Rgb>,
    offset: f64,
    /// Cumulative widths: stripe `k` covers `[ends[k-1], ends[k])` of one period.
    ends: Vec<f64>,
}

impl Stripes {
    /// Stripe `k` has width `widths[k]` and colour `colors[k]`; the sequence starts at
    /// coordinate `offset` and repeats with period `sum(widths)`. `None` unless both lists
    /// have the same non-zero length and every width is finite and positive.
    pub fn new(axis: StripeAxis, widths: Vec<f64>, colors: Vec<Rgb>, offset: f64) -> Option<Self> {
        if widths.is_empty()
            || widths.len() != colors.len()
            || widths.iter().any(|w| !(w.is_finite() && *w > 0.0))
            || !offset.is_finite()
        {
            return None;
        }
        let mut acc = 0.0;
        let ends: Vec<f64> = widths
            .iter()
            .map(|w| {
                acc += w;
                acc
            })
            .collect();
        if !acc.is_finite() {
            return None;
        }
        Some(Self {
            axis,
            widths,
            colors,
            offset,
            ends,
        })
    }

    pub fn axis(&self) -> StripeAxis {
        self.axis
    }

    pub fn widths(&self) -> &[f64] {
        &self.widths
    }

    pub fn colors(&self) -> &[Rgb] {
        &self.colors
    }

    pub fn offset(&self) -> f64 {
        self.offset
    }

    /// The period of the sequence (sum of the widths).
    pub fn period(&self) -> f64 {
        self.ends.last().copied().unwrap_or(1.0)
    }

    /// Index of the stripe at coordinate `x` along the axis.
    #[inline]
    pub fn index_at(&self, x: f64) -> usize {
        let s = crate::math::rem_euclid(x - self.offset, self.period());
        let k = self.ends.partition_point(|&e| e <= s);
        k.min(self.colors.len() - 1)
    }
}

/// A radiance pattern over 2-D coordinates `(u, v)`: millimetres on objects, degrees
/// (azimuth, elevation) on the environment.
#[derive(Clone, Debug, PartialEq)]
pub enum Pattern {
    Uniform {
        radiance: Rgb,
    },
    /// Cells `period[0] x period[1]`; the cell `(floor(u/pu), floor(v/pv))` has colour
    /// `colors[(i + j) mod 2]`.
    Checker {
        period: [f64; 2],
        colors: [Rgb; 2],
    },
    Stripes(Stripes),
    /// Disks of `radius` centred on the lattice `offset + (i su, j sv)` (integer `i`, `j`).
    Dots {
        spacing: [f64; 2],
        radius: f64,
        dot: Rgb,
        background: Rgb,
        offset: [f64; 2],
    },
    /// Lines of width `line_width` centred on `u = i su` and `v = j sv`.
    Graticule {
        spacing: [f64; 2],
        line_width: f64,
        line: Rgb,
        background: Rgb,
    },
    /// An image covering the whole domain of the surface (see [`PatternDomain`]), times
    /// `scale`.
    Image {
        texture: Arc<Texture>,
        scale: f64,
    },
}

/// The extent of a surface in pattern coordinates, which an image pattern covers: `u` from
/// `u_range[0]` (left image edge) to `u_range[1]` (right edge), `v` from `v_range[1]` (top
/// edge) down to `v_range[0]` (bottom edge). `wrap_u` makes the image repeat in `u` (a
/// closed cylinder, the environment's azimuth).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PatternDomain {
    pub u_range: [f64; 2],
    pub v_range: [f64; 2],
    pub wrap_u: bool,
}

impl PatternDomain {
    /// The environment: azimuth -180..180 degrees (wrapping), elevation -90..90 degrees.
    pub const ENVIRONMENT: PatternDomain = PatternDomain {
        u_range: [-180.0, 180.0],
        v_range: [-90.0, 90.0],
        wrap_u: true,
    };
}

impl Pattern {
    /// Radiance at pattern coordinates `(u, v)` on a surface whose extent is `domain`.
    #[inline]
    pub fn radiance(&self, u: f64, v: f64, domain: &PatternDomain) -> Rgb {
        self.radiance_with(|| u, v, domain)
    }

    /// As [`Pattern::radiance`], with `u` computed only if the pattern reads it (stripes
    /// along `v` and uniform patterns do not): a cylinder's `u` is an `atan2`.
    #[inline]
    pub fn radiance_with(&self, u: impl FnOnce() -> f64, v: f64, domain: &PatternDomain) -> Rgb {
        match self {
            Pattern::Uniform { radiance } => *radiance,
            Pattern::Checker { period, colors } => {
                let u = u();
                let i = (u / period[0]).floor();
                let j = (v / period[1]).floor();
                let parity = crate::math::rem_euclid(i + j, 2.0);
                if parity >= 1.0 { colors[1] } else { colors[0] }
            }
            Pattern::Stripes(s) => {
                let x = match s.axis {
                    StripeAxis::U => u(),
                    StripeAxis::V => v,
                };
                s.colors[s.index_at(x)]
            }
            Pattern::Dots {
                spacing,
                radius,
                dot,
                background,
                offset,
            } => {
                let du = u() - offset[0];
                let dv = v - offset[1];
                let ru = du - (du / spacing[0]).round() * spacing[0];
                let rv = dv - (dv / spacing[1]).round() * spacing[1];
                if ru * ru + rv * rv <= radius * radius {
                    *dot
                } else {
                    *background
                }
            }
            Pattern::Graticule {
                spacing,
                line_width,
                line,
                background,
            } => {
                let half = 0.5 * line_width;
                let u = u();
                let ru = u - (u / spacing[0]).round() * spacing[0];
                let rv = v - (v / spacing[1]).round() * spacing[1];
                if ru.abs() <= half || rv.abs() <= half {
                    *line
                } else {
                    *background
                }
            }
            Pattern::Image { texture, scale } => {
                let [u0, u1] = domain.u_range;
                let [v0, v1] = domain.v_range;
                let s = (u() - u0) / (u1 - u0);
                let t = (v1 - v) / (v1 - v0);
                let c = texture.sample(s, t, domain.wrap_u);
                [c[0] * scale, c[1] * scale, c[2] * scale]
            }
        }
    }
}

/// The geometry of a world object (system frame, mm).
#[derive(Clone, Debug, PartialEq)]
pub enum WorldShape {
    /// A rectangle centred at `center`, emitting toward `normal` (unit), with unit in-plane
    /// axes `u_axis = v_axis x normal` (the viewer's right) and `v_axis` (up).
    Plane {
        center: Vec3,
        normal: Vec3,
        u_axis: Vec3,
        v_axis: Vec3,
        half_width: f64,
        half_height: f64,
    },
    /// The wall of a cylinder about the system z axis, `z_min <= z <= z_max`, over the
    /// azimuths of `azimuths`, emitting inward. Pattern coordinates: `u = radius * azimuth`
    /// (azimuth unwrapped from the wedge's start), `v = -z`.
    Cylinder {
        radius: f64,
        z_min: f64,
        z_max: f64,
        azimuths: AzimuthWedge,
    },
}

/// The azimuths `start .. start + span` (radians, `0 < span <= TAU`; `span == TAU` is the
/// full turn) of a point `(x, y)` about the z axis.
///
/// The definition is [`AzimuthWedge::offset`]: `rel = (atan2(y, x) - start) mod TAU`, and
/// the point is inside when `rel <= span`. [`AzimuthWedge::contains`] decides it without the
/// `atan2` when the point is clearly away from both edges, and with it otherwise, so its
/// answer is the definition's bit for bit (docs/performance.md, "render").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AzimuthWedge {
    start: f64,
    span: f64,
    /// `(cos, sin)` of `start` and of `start + span`.
    start_dir: [f64; 2],
    end_dir: [f64; 2],
}

impl AzimuthWedge {
    /// Relative margin of the `atan2`-free test: points whose sine of the angle to either
    /// edge is below this (times their distance from the axis) take the `atan2`. The
    /// definition's rounding is a few units of 1e-16 rad (`atan2` within 1 ulp, one
    /// subtraction, the exact `fmod`, one addition), and the cross products' a few units of
    /// 1e-16 relative, so 1e-9 leaves six orders of magnitude; the fraction of points that
    /// take the `atan2` is about 1e-9 of those near an edge.
    const MARGIN: f64 = 1e-9;

    /// The wedge from `start` over `span` (radians); a `span` above `TAU` is the full turn.
    pub fn new(start: f64, span: f64) -> Self {
        let span = span.min(TAU);
        let (s0, c0) = start.sin_cos();
        let (s1, c1) = (start + span).sin_cos();
        Self {
            start,
            span,
            start_dir: [c0, s0],
            end_dir: [c1, s1],
        }
    }

    pub fn start(&self) -> f64 {
        self.start
    }

    pub fn span(&self) -> f64 {
        self.span
    }

    /// The point's azimuth measured from `start`, in `[0, TAU]`.
    #[inline]
    pub fn offset(&self, x: f64, y: f64) -> f64 {
        crate::math::rem_euclid(y.atan2(x) - self.start, TAU)
    }

    /// Whether the point's azimuth is in the wedge: `offset(x, y) <= span`, or always for
    /// the full turn.
    ///
    /// Without the `atan2`: `c_s = start_dir x q` and `c_e = q x end_dir` are `|q|` times the
    /// sines of the angles from the start edge to `q` and from `q` to the end edge. When
    /// both exceed the margin in magnitude, the exact angle is away from both edges (and
    /// their opposites), where the rounded definition cannot differ from exact arithmetic.
    /// Then a wedge of at most half a turn contains `q` when both are positive (it is the
    /// intersection of two half-planes), and a larger wedge unless both are negative (`q` in
    /// the complement, itself under half a turn).
    #[inline]
    pub fn contains(&self, x: f64, y: f64) -> bool {
        if self.span >= TAU {
            return true;
        }
        let [sx, sy] = self.start_dir;
        let [ex, ey] = self.end_dir;
        let c_s = sx * y - sy * x;
        let c_e = x * ey - y * ex;
        let m2 = Self::MARGIN * Self::MARGIN * (x * x + y * y);
        if c_s * c_s > m2 && c_e * c_e > m2 {
            let (after_start, before_end) = (c_s > 0.0, c_e > 0.0);
            return if self.span <= PI {
                after_start && before_end
            } else {
                after_start || before_end
            };
        }
        self.offset(x, y) <= self.span
    }
}

/// One emitting object.
#[derive(Clone, Debug, PartialEq)]
pub struct WorldObject {
    pub name: String,
    pub shape: WorldShape,
    pub pattern: Pattern,
    domain: PatternDomain,
}

/// Where a ray meets a world object.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObjectHit {
    /// Ray parameter.
    pub t: f64,
    /// Pattern coordinates (mm).
    pub u: f64,
    pub v: f64,
    /// True on the emitting side.
    pub front: bool,
}

/// [`ObjectHit`] before its `u`, which on a cylinder is an `atan2` that patterns along `v`
/// never read.
#[derive(Clone, Copy, Debug)]
struct SurfaceHit {
    t: f64,
    u: HitU,
    v: f64,
    front: bool,
}

/// A hit's `u`, or what it is computed from.
#[derive(Clone, Copy, Debug)]
enum HitU {
    Known(f64),
    /// On a cylinder: `radius` times the azimuth of `(x, y)` unwrapped from the wedge's start.
    Azimuth {
        x: f64,
        y: f64,
        radius: f64,
        azimuths: AzimuthWedge,
    },
}

impl HitU {
    #[inline]
    fn value(self) -> f64 {
        match self {
            HitU::Known(u) => u,
            HitU::Azimuth {
                x,
                y,
                radius,
                azimuths,
            } => radius * (azimuths.start() + azimuths.offset(x, y)),
        }
    }
}

impl WorldObject {
    /// A `width x height` rectangle centred at `center` whose emitting side faces `normal`,
    /// with `up` giving the direction of `v` (projected into the plane). `None` when the
    /// inputs are not finite, `normal` is zero, `up` is parallel to `normal` or a size is not
    /// positive.
    pub fn plane(
        name: impl Into<String>,
        center: Vec3,
        normal: Vec3,
        up: Vec3,
        width: f64,
        height: f64,
        pattern: Pattern,
    ) -> Option<Self> {
        let finite = |v: &Vec3| v.iter().all(|c| c.is_finite());
        if !(finite(&center) && finite(&normal) && finite(&up)) {
            return None;
        }
        if !(width.is_finite() && width > 0.0 && height.is_finite() && height > 0.0) {
            return None;
        }
        let n_len = normal.norm();
        if !(n_len > 0.0 && n_len.is_finite()) {
            return None;
        }
        let n = normal / n_len;
        let up_in_plane = up - n * up.dot(&n);
        let len = up_in_plane.norm();
        if len.is_nan() || len <= 1e-9 * up.norm() || !len.is_finite() {
            return None;
        }
        let v_axis = up_in_plane / len;
        let u_axis = v_axis.cross(&n);
        Some(Self {
            name: name.into(),
            shape: WorldShape::Plane {
                center,
                normal: n,
                u_axis,
                v_axis,
                half_width: 0.5 * width,
                half_height: 0.5 * height,
            },
            pattern,
            domain: PatternDomain {
                u_range: [-0.5 * width, 0.5 * width],
                v_range: [-0.5 * height, 0.5 * height],
                wrap_u: false,
            },
        })
    }

    /// The full cylinder wall of `radius` about the z axis between `z_min` and `z_max`.
    pub fn cylinder(
        name: impl Into<String>,
        radius: f64,
        z_min: f64,
        z_max: f64,
        pattern: Pattern,
    ) -> Option<Self> {
        Self::cylinder_arc(name, radius, z_min, z_max, [-180.0, 180.0], pattern)
    }

    /// A cylinder wall over the azimuths `azimuth_range_deg[0] .. azimuth_range_deg[1]`
    /// (degrees, increasing, at most 360 apart). `None` for invalid inputs.
    pub fn cylinder_arc(
        name: impl Into<String>,
        radius: f64,
        z_min: f64,
        z_max: f64,
        azimuth_range_deg: [f64; 2],
        pattern: Pattern,
    ) -> Option<Self> {
        let [a0, a1] = azimuth_range_deg;
        let ok = radius.is_finite()
            && radius > 0.0
            && z_min.is_finite()
            && z_max.is_finite()
            && z_min < z_max
            && a0.is_finite()
            && a1.is_finite()
            && a1 > a0
            && a1 - a0 <= 360.0;
        if !ok {
            return None;
        }
        let start = a0.to_radians();
        let span = (a1 - a0).to_radians();
        let full = a1 - a0 >= 360.0;
        Some(Self {
            name: name.into(),
            shape: WorldShape::Cylinder {
                radius,
                z_min,
                z_max,
                azimuths: AzimuthWedge::new(start, if full { TAU } else { span }),
            },
            pattern,
            domain: PatternDomain {
                u_range: [radius * start, radius * (start + span)],
                v_range: [-z_max, -z_min],
                wrap_u: full,
            },
        })
    }

    /// The extent of the object in pattern coordinates.
    pub fn domain(&self) -> &PatternDomain {
        &self.domain
    }

    /// Nearest intersection with `t > WORLD_T_EPSILON` (either side).
    #[inline]
    pub fn intersect(&self, ray: &Ray) -> Option<ObjectHit> {
        self.surface_hit(ray).map(|h| ObjectHit {
            t: h.t,
            u: h.u.value(),
            v: h.v,
            front: h.front,
        })
    }

    /// [`WorldObject::intersect`] with `u` left to [`HitU::value`].
    #[inline]
    fn surface_hit(&self, ray: &Ray) -> Option<SurfaceHit> {
        let (o, d) = (ray.origin, ray.dir);
        match self.shape {
            WorldShape::Plane {
                center,
                normal,
                u_axis,
                v_axis,
                half_width,
                half_height,
            } => {
                let dn = d.dot(&normal);
                if dn == 0.0 || !dn.is_finite() {
                    return None;
                }
                let t = (center - o).dot(&normal) / dn;
                if !(t > WORLD_T_EPSILON && t.is_finite()) {
                    return None;
                }
                let rel = o + d * t - center;
                let u = rel.dot(&u_axis);
                let v = rel.dot(&v_axis);
                if u.abs() > half_width || v.abs() > half_height {
                    return None;
                }
                Some(SurfaceHit {
                    t,
                    u: HitU::Known(u),
                    v,
                    front: dn < 0.0,
                })
            }
            WorldShape::Cylinder {
                radius,
                z_min,
                z_max,
                azimuths,
            } => {
                let a = d.x * d.x + d.y * d.y;
                if a == 0.0 {
                    return None;
                }
                let b = o.x * d.x + o.y * d.y;
                let c = o.x * o.x + o.y * o.y - radius * radius;
                let (t1, t2) = crate::math::solve_half_quadratic(a, b, c)?;
                let (lo, hi) = if t1 < t2 { (t1, t2) } else { (t2, t1) };
                for t in [lo, hi] {
                    if !(t > WORLD_T_EPSILON && t.is_finite()) {
                        continue;
                    }
                    let p = o + d * t;
                    if p.z < z_min || p.z > z_max {
                        continue;
                    }
                    if !azimuths.contains(p.x, p.y) {
                        continue;
                    }
                    // Outward-travelling rays meet the inside (emitting) face.
                    let front = p.x * d.x + p.y * d.y > 0.0;
                    return Some(SurfaceHit {
                        t,
                        u: HitU::Azimuth {
                            x: p.x,
                            y: p.y,
                            radius,
                            azimuths,
                        },
                        v: -p.z,
                        front,
                    });
                }
                None
            }
        }
    }
}

/// What a ray sees in the world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorldSample {
    /// Linear RGB radiance along the ray (finite, never NaN).
    pub radiance: Rgb,
    /// Index of the object hit; `None` for the environment (or nothing).
    pub object: Option<usize>,
    /// Distance along the ray (mm); infinite for the environment.
    pub distance_mm: f64,
}

/// The environment and the objects.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct World {
    /// Radiance at infinity over (azimuth, elevation) in degrees; black when `None`.
    pub environment: Option<Pattern>,
    pub objects: Vec<WorldObject>,
}

impl World {
    /// The radiance a system-frame ray sees: the nearest object with `t > 1e-9` (black when
    /// it is hit from its back), else the environment, else black. Does not allocate.
    pub fn trace(&self, ray: &Ray) -> WorldSample {
        let nothing = WorldSample {
            radiance: BLACK,
            object: None,
            distance_mm: f64::INFINITY,
        };
        if !ray.is_valid() {
            return nothing;
        }
        let dir_len = ray.dir.norm();
        let mut best: Option<(usize, SurfaceHit)> = None;
        for (index, object) in self.objects.iter().enumerate() {
            if let Some(hit) = object.surface_hit(ray)
                && best.is_none_or(|(_, b)| hit.t < b.t)
            {
                best = Some((index, hit));
            }
        }
        if let Some((index, hit)) = best {
            let object = &self.objects[index];
            let radiance = if hit.front {
                let u = || hit.u.value();
                sanitize(object.pattern.radiance_with(u, hit.v, &object.domain))
            } else {
                BLACK
            };
            return WorldSample {
                radiance,
                object: Some(index),
                distance_mm: hit.t * dir_len,
            };
        }
        match &self.environment {
            None => nothing,
            Some(pattern) => {
                let (az, el) = az_el_deg(&ray.dir);
                WorldSample {
                    radiance: sanitize(pattern.radiance(az, el, &PatternDomain::ENVIRONMENT)),
                    object: None,
                    distance_mm: f64::INFINITY,
                }
            }
        }
    }

    /// The environment's radiance in a direction (black without an environment).
    pub fn environment_radiance(&self, dir: &Vec3) -> Rgb {
        match &self.environment {
            Some(pattern) if dir.iter().all(|c| c.is_finite()) && dir.norm_squared() > 0.0 => {
                let (az, el) = az_el_deg(dir);
                sanitize(pattern.radiance(az, el, &PatternDomain::ENVIRONMENT))
            }
            _ => BLACK,
        }
    }
}

/// Azimuth and elevation of a direction in degrees (BRIEF conventions).
#[inline]
pub fn az_el_deg(dir: &Vec3) -> (f64, f64) {
    let az = dir.y.atan2(dir.x) * (180.0 / PI);
    let el = crate::math::elevation(dir) * (180.0 / PI);
    (az, el)
}

#[inline]
fn sanitize(c: Rgb) -> Rgb {
    c.map(|x| if x.is_finite() { x } else { 0.0 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::direction_from_az_el;
    use approx::assert_relative_eq;

    const WHITE: Rgb = [1.0, 1.0, 1.0];
    const RED: Rgb = [1.0, 0.0, 0.0];
    const GREEN: Rgb = [0.0, 1.0, 0.0];
    const BLUE: Rgb = [0.0, 0.0, 1.0];

    fn uniform(c: Rgb) -> Pattern {
        Pattern::Uniform { radiance: c }
    }

    #[test]
    fn plane_hit_maps_to_pattern_coordinates() {
        // A wall at x = 1000 facing the rig (-x), up = -z (physical up).
        let plane = WorldObject::plane(
            "wall",
            Vec3::new(1000.0, 0.0, -100.0),
            Vec3::new(-1.0, 0.0, 0.0),
            Vec3::new(0.0, 0.0, -1.0),
            800.0,
            400.0,
            uniform(WHITE),
        )
        .unwrap();
        // u along up x normal = (0, 0, -1) x (-1, 0, 0) = (0, 1, 0); v along -z.
        let ray = Ray::new(Vec3::zeros(), Vec3::new(1000.0, 150.0, -250.0).normalize());
        let hit = plane.intersect(&ray).unwrap();
        assert!(hit.front);
        assert_relative_eq!(hit.u, 150.0, epsilon = 1e-9);
        assert_relative_eq!(hit.v, 150.0, epsilon = 1e-9);
        assert_relative_eq!(
            hit.t,
            Vec3::new(1000.0, 150.0, -250.0).norm(),
            epsilon = 1e-9
        );
        // Outside the rectangle: a miss.
        let ray = Ray::new(Vec3::zeros(), Vec3::new(1000.0, 450.0, -100.0));
        assert!(plane.intersect(&ray).is_none());
        // From behind: a back hit, black and opaque.
        let world = World {
            environment: Some(uniform(RED)),
            objects: vec![plane],
        };
        let behind = Ray::new(Vec3::new(2000.0, 0.0, -100.0), -Vec3::x());
        let s = world.trace(&behind);
        assert_eq!(s.object, Some(0));
        assert_eq!(s.radiance, BLACK);
        assert_relative_eq!(s.distance_mm, 1000.0, epsilon = 1e-9);
    }

    #[test]
    fn cylinder_seen_from_inside() {
        let cyl = WorldObject::cylinder("room", 1000.0, -800.0, 300.0, uniform(GREEN)).unwrap();
        // Azimuth 30 deg, elevation 10 deg from the origin: hits at radius 1000.
        let az = 30f64.to_radians();
        let el = 10f64.to_radians();
        let dir = direction_from_az_el(az, el);
        let hit = cyl.intersect(&Ray::new(Vec3::zeros(), dir)).unwrap();
        assert!(hit.front);
        assert_relative_eq!(hit.t, 1000.0 / el.cos(), epsilon = 1e-9);
        assert_relative_eq!(hit.u, 1000.0 * az, epsilon = 1e-9);
        assert_relative_eq!(hit.v, 1000.0 * el.tan(), epsilon = 1e-9);
        // Straight up the axis: through the open end, to the environment.
        let world = World {
            environment: Some(uniform(BLUE)),
            objects: vec![cyl],
        };
        let s = world.trace(&Ray::new(Vec3::zeros(), -Vec3::z()));
        assert_eq!(s.object, None);
        assert_eq!(s.radiance, BLUE);
        assert!(s.distance_mm.is_infinite());
        // Above the top edge (elevation 60 deg: z = -1732 < -800): environment too.
        let s = world.trace(&Ray::new(Vec3::zeros(), direction_from_az_el(0.0, 1.047)));
        assert_eq!(s.object, None);
        let s = world.trace(&Ray::new(Vec3::zeros(), dir));
        assert_eq!(s.object, Some(0));
        assert_eq!(s.radiance, GREEN);
    }

    /// `AzimuthWedge::contains` gives the definition's answer (`offset <= span`, with the
    /// `atan2`) for every point: wedges under, at and over half a turn, tiny and nearly full
    /// ones, with random points, points at 1e-16 to 1e-6 rad from each edge (both sides,
    /// where the margin hands over to the `atan2`) and points on and near the axis.
    #[test]
    fn azimuth_wedge_agrees_with_its_atan2_definition() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(11);
        let definition =
            |w: &AzimuthWedge, x: f64, y: f64| w.span() >= TAU || w.offset(x, y) <= w.span();
        let mut wedges: Vec<AzimuthWedge> = [
            (-90.0, 180.0),
            (90.0, 180.0),
            (-180.0, 360.0),
            (0.0, 1e-7),
            (10.0, 179.999),
            (10.0, 180.001),
            (-30.0, 359.9999),
            (170.0, 45.0),
            (-200.0, 300.0),
        ]
        .iter()
        .map(|&(a, s): &(f64, f64)| AzimuthWedge::new(a.to_radians(), s.to_radians()))
        .collect();
        wedges.push(AzimuthWedge::new(0.0, PI));
        wedges.push(AzimuthWedge::new(0.3, f64::from_bits(PI.to_bits() + 1)));
        for _ in 0..50 {
            wedges.push(AzimuthWedge::new(
                rng.random_range(-7.0..7.0),
                rng.random_range(1e-6..TAU),
            ));
        }
        let (mut checked, mut inside, mut outside) = (0u64, 0u64, 0u64);
        for w in &wedges {
            let mut check = |x: f64, y: f64| {
                let want = definition(w, x, y);
                assert_eq!(
                    w.contains(x, y),
                    want,
                    "wedge {w:?}, point ({x:e}, {y:e}), offset {}",
                    w.offset(x, y)
                );
                checked += 1;
                if want {
                    inside += 1;
                } else {
                    outside += 1;
                }
            };
            for _ in 0..20_000 {
                let a = rng.random_range(-PI..PI);
                let r = 10f64.powf(rng.random_range(-3.0..4.0));
                check(r * a.cos(), r * a.sin());
            }
            for edge in [w.start(), w.start() + w.span()] {
                for k in -16..=-6 {
                    for side in [-1.0, 1.0] {
                        let a = edge + side * 10f64.powi(k) * rng.random_range(1.0..10.0);
                        let r = rng.random_range(1.0..2000.0);
                        check(r * a.cos(), r * a.sin());
                    }
                }
                check(1000.0 * edge.cos(), 1000.0 * edge.sin());
            }
            for (x, y) in [
                (0.0, 0.0),
                (-0.0, 0.0),
                (0.0, -0.0),
                (1e-300, -1e-300),
                (-1e-310, 0.0),
            ] {
                check(x, y);
            }
        }
        assert!(checked > 1_000_000 && inside > 100_000 && outside > 100_000);
    }

    /// `World::trace`, which leaves out the cylinder's `u` for stripes along `v`, gives the
    /// radiance of the pattern at `intersect`'s full `(u, v)`, for rays over every azimuth
    /// (inside the half-cylinder, outside it, and at its edges).
    #[test]
    fn cylinder_hits_without_u_match_hits_with_it() {
        let colors = vec![RED, GREEN, BLUE];
        let along_v = Pattern::Stripes(
            Stripes::new(StripeAxis::V, vec![40.0, 30.0, 50.0], colors.clone(), 7.0).unwrap(),
        );
        let arc = |pattern| {
            WorldObject::cylinder_arc("wall", 1000.0, -470.0, 180.0, [-90.0, 90.0], pattern)
                .unwrap()
        };
        let lazy = World {
            environment: Some(uniform(WHITE)),
            objects: vec![arc(along_v.clone())],
        };
        for i in 0..2_000 {
            let az = -3.2 + 6.4 * (i as f64 + 0.5) / 2_000.0;
            for el in [-0.5, -0.1, 0.0, 0.2] {
                let o = Vec3::new(3.0, -2.0, 1.0);
                let ray = Ray::new(o, direction_from_az_el(az, el));
                let got = lazy.trace(&ray);
                let want = match lazy.objects[0].intersect(&ray) {
                    None => WHITE,
                    Some(h) if h.front => along_v.radiance(h.u, h.v, lazy.objects[0].domain()),
                    Some(_) => BLACK,
                };
                assert_eq!(got.radiance, want, "az {az}, el {el}");
            }
        }
    }

    #[test]
    fn cylinder_arc_limits_azimuth_and_u_is_unwrapped() {
        let arc =
            WorldObject::cylinder_arc("half", 500.0, -100.0, 100.0, [90.0, 270.0], uniform(WHITE))
                .unwrap();
        let ray = |az_deg: f64| {
            Ray::new(
                Vec3::zeros(),
                direction_from_az_el(az_deg.to_radians(), 0.0),
            )
        };
        assert!(arc.intersect(&ray(0.0)).is_none());
        let hit = arc.intersect(&ray(180.0)).unwrap();
        assert_relative_eq!(hit.u, 500.0 * PI, epsilon = 1e-9);
        // Azimuth -120 deg is 240 deg unwrapped from the start at 90 deg.
        let hit = arc.intersect(&ray(-120.0)).unwrap();
        assert_relative_eq!(hit.u, 500.0 * 240f64.to_radians(), epsilon = 1e-9);
    }

    #[test]
    fn environment_azimuth_and_elevation() {
        // A checker of 90 x 45 degree cells: the cell index encodes az/el quadrants.
        let world = World {
            environment: Some(Pattern::Checker {
                period: [90.0, 45.0],
                colors: [RED, GREEN],
            }),
            objects: vec![],
        };
        // az 45, el 20: cell (0, 0) -> RED. az 135, el 20: (1, 0) -> GREEN.
        // az -45 (cell -1), el 20 -> GREEN; az 45, el -20 (cell -1) -> GREEN.
        for (az, el, c) in [
            (45.0, 20.0, RED),
            (135.0, 20.0, GREEN),
            (-45.0, 20.0, GREEN),
            (45.0, -20.0, GREEN),
            (-45.0, -20.0, RED),
        ] {
            let d = direction_from_az_el(f64::to_radians(az), f64::to_radians(el));
            assert_eq!(
                world.trace(&Ray::new(Vec3::zeros(), d)).radiance,
                c,
                "az {az} el {el}"
            );
        }
        // Elevation is positive toward the camera side (-z).
        let (az, el) = az_el_deg(&Vec3::new(0.0, 1.0, -1.0));
        assert_relative_eq!(az, 90.0, epsilon = 1e-12);
        assert_relative_eq!(el, 45.0, epsilon = 1e-12);
    }

    #[test]
    fn checker_dots_stripes_and_graticule_membership() {
        let d = PatternDomain::ENVIRONMENT;
        let checker = Pattern::Checker {
            period: [10.0, 20.0],
            colors: [RED, GREEN],
        };
        assert_eq!(checker.radiance(5.0, 5.0, &d), RED);
        assert_eq!(checker.radiance(15.0, 5.0, &d), GREEN);
        assert_eq!(checker.radiance(15.0, 25.0, &d), RED);
        assert_eq!(checker.radiance(-5.0, 5.0, &d), GREEN);

        let dots = Pattern::Dots {
            spacing: [101.6, 101.6],
            radius: 12.0,
            dot: WHITE,
            background: BLACK,
            offset: [10.0, 0.0],
        };
        assert_eq!(dots.radiance(10.0, 0.0, &d), WHITE);
        assert_eq!(dots.radiance(10.0 + 2.0 * 101.6 + 11.9, -101.6, &d), WHITE);
        assert_eq!(dots.radiance(10.0 + 8.5, 8.5, &d), BLACK); // 12.02 from the centre
        assert_eq!(dots.radiance(60.0, 50.0, &d), BLACK);

        let stripes = Pattern::Stripes(
            Stripes::new(
                StripeAxis::V,
                vec![10.0, 20.0, 30.0],
                vec![RED, GREEN, BLUE],
                -5.0,
            )
            .unwrap(),
        );
        assert_eq!(stripes.radiance(1e6, -5.0, &d), RED);
        assert_eq!(stripes.radiance(0.0, 4.9, &d), RED);
        assert_eq!(stripes.radiance(0.0, 5.0, &d), GREEN);
        assert_eq!(stripes.radiance(0.0, 25.1, &d), BLUE);
        assert_eq!(stripes.radiance(0.0, 55.1, &d), RED); // next period
        assert_eq!(stripes.radiance(0.0, -5.1, &d), BLUE); // previous period
        assert!(Stripes::new(StripeAxis::U, vec![1.0], vec![], 0.0).is_none());
        assert!(Stripes::new(StripeAxis::U, vec![0.0], vec![RED], 0.0).is_none());

        let grat = Pattern::Graticule {
            spacing: [10.0, 10.0],
            line_width: 1.0,
            line: WHITE,
            background: BLACK,
        };
        assert_eq!(grat.radiance(20.4, 5.0, &d), WHITE);
        assert_eq!(grat.radiance(5.0, -29.6, &d), WHITE);
        assert_eq!(grat.radiance(5.0, 5.0, &d), BLACK);
        assert_eq!(grat.radiance(20.6, 5.0, &d), BLACK);
    }

    #[test]
    fn image_pattern_covers_the_domain() {
        // 2 x 1 image: left red, right blue.
        let tex = Arc::new(Texture::new(2, 1, vec![[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]).unwrap());
        let img = Pattern::Image {
            texture: tex,
            scale: 2.0,
        };
        let d = PatternDomain::ENVIRONMENT;
        // Pixel centres at azimuth -90 and +90; halfway between blends.
        assert_eq!(img.radiance(-90.0, 0.0, &d), [2.0, 0.0, 0.0]);
        assert_eq!(img.radiance(90.0, 0.0, &d), [0.0, 0.0, 2.0]);
        let mid = img.radiance(0.0, 0.0, &d);
        assert_relative_eq!(mid[0], 1.0, epsilon = 1e-12);
        assert_relative_eq!(mid[2], 1.0, epsilon = 1e-12);
        // Wrapping across azimuth 180.
        let wrap = img.radiance(180.0, 0.0, &d);
        assert_relative_eq!(wrap[0], 1.0, epsilon = 1e-12);
        assert!(Texture::new(2, 2, vec![[0.0; 3]; 3]).is_none());
    }

    #[test]
    fn invalid_rays_give_black_not_nan() {
        let world = World {
            environment: Some(uniform(WHITE)),
            objects: vec![WorldObject::cylinder("c", 10.0, -1.0, 1.0, uniform(RED)).unwrap()],
        };
        for ray in [
            Ray::new(Vec3::zeros(), Vec3::zeros()),
            Ray::new(Vec3::new(f64::NAN, 0.0, 0.0), Vec3::x()),
            Ray::new(Vec3::zeros(), Vec3::new(f64::INFINITY, 0.0, 0.0)),
        ] {
            let s = world.trace(&ray);
            assert!(s.radiance.iter().all(|c| c.is_finite()));
        }
        assert!(
            WorldObject::plane(
                "bad",
                Vec3::zeros(),
                Vec3::z(),
                Vec3::z(),
                1.0,
                1.0,
                uniform(RED)
            )
            .is_none()
        );
    }
}
