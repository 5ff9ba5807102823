//! Baker and Nayar's defocus study (IJCV 35(2), 1999, sec. 5.2, Figure 10;
//! docs/physics.md#baker-and-nayars-defocus-study): the hyperboloid with `k = 4`, `c = 1 m`, a
//! thin lens of radius 5 cm with its centre (the effective pinhole) at the far focus, the
//! mirror point `m = (0.125, 0, 0.125) m` and the world point `w = l m / |m|`, `l = 5 m`:
//! the area of the blur region against the distance `v` of the focused plane.
//!
//! Frames: theirs has the effective viewpoint at the origin and the pinhole at `z = c`; ours
//! has the pinhole at `z = -c`, so `p_ours = (x, -y, -z)_theirs` (a half turn about x, a
//! proper rotation). Their mirror `(z - c/2)^2 - r^2 (k/2 - 1) = (c^2/4)(k-2)/k` becomes our
//! hyperboloid `(z + c/2)^2 - r^2 (k/2 - 1) = (c^2/4)(k-2)/k` (docs/physics.md#conic-mirrors).
//!
//! The blur region is the set of points of the focused plane (at distance `v` from the lens)
//! where the object-space rays of the world point that pass the lens aperture cross it; the
//! ideal thin lens images that plane onto the sensor with one magnification `u / v`, so this is
//! the paper's region up to a scale that the paper's missing focal length would set. The rays
//! are traced once (`trace::path::forward_path`, the camera's own acceptance test) from a
//! regular grid of directions from the world point (a gnomonic chart about the principal ray,
//! sized to the bundle); every `v` then intersects the same rays with its plane. Three areas:
//! - the **union area** (primary): the grid's cells whose four corners pass, mapped to the
//!   plane as two triangles each and rasterised (1024 x 1024 over the region's bounding
//!   square; 384 quick): the area of the set the cells cover, a fold counted once;
//! - the **convex hull** of the mapped grid points (exact for a convex region);
//! - the **second-moment ellipse** `4 pi sqrt(det C)` (exact for a uniformly filled ellipse).
//!
//! The verdicts use the union area; the report says whether the other two agree. A forward
//! Monte Carlo spot (`trace_spot`) at the best `v` cross-checks the grid (its hull area).

use super::{COMPARE_STUDY, CompareSettings, golden_min};
use crate::studies::focus::{UNBOUNDED_PAD_PX, unbounded};
use crate::studies::{Case, StudyError};
use katoptra_optics::math::reflect;
use katoptra_optics::mirror::QuadricKind;
use katoptra_optics::sampling::GnomonicChart;
use katoptra_optics::{MirrorShape, Ray, Rig, Vec2, Vec3};
use katoptra_trace::path::{PathEnd, forward_fate, forward_path};
use katoptra_trace::{Fate, PathClass, trace_spot};
use rayon::prelude::*;
use serde::Serialize;
use std::path::Path;

/// The paper's numbers.
pub const PAPER_K: f64 = 4.0;
pub const PAPER_C_MM: f64 = 1000.0;
pub const PAPER_LENS_RADIUS_MM: f64 = 50.0;
/// Their mirror point, in units of `c` (their frame).
pub const PAPER_MIRROR_POINT_C: [f64; 3] = [0.125, 0.0, 0.125];
pub const PAPER_WORLD_DISTANCE_MM: f64 = 5000.0;
/// The best-focus interval they report (mm).
pub const PAPER_BEST_FOCUS_MM: [f64; 2] = [1050.0, 1200.0];

/// Their frame to ours: a half turn about x.
pub fn ours_from_theirs(p: [f64; 3]) -> Vec3 {
    Vec3::new(p[0], -p[1], -p[2])
}

/// Residual of their mirror equation at `p` (their frame, mm^2): zero on the surface.
pub fn their_mirror_residual(p: [f64; 3], k: f64, c: f64) -> f64 {
    let r2 = p[0] * p[0] + p[1] * p[1];
    (p[2] - c / 2.0).powi(2) - r2 * (k / 2.0 - 1.0) - c * c / 4.0 * (k - 2.0) / k
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AreaSample {
    /// Distance of the focused plane from the lens (mm): the paper's `v`.
    pub focus_distance_mm: f64,
    /// Union (primary), convex hull and second-moment areas of the blur region in the focused
    /// plane (mm^2); on the sensor multiply by `(u / v)^2`, `u = v f / (v - f)`.
    pub union_area_mm2: f64,
    pub hull_area_mm2: f64,
    pub moment_area_mm2: f64,
    /// RMS widths of the region across and along the image radius (mm, focused plane).
    pub radial_rms_mm: f64,
    pub tangential_rms_mm: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Minimum {
    pub focus_distance_mm: f64,
    pub union_area_mm2: f64,
    pub hull_area_mm2: f64,
    pub moment_area_mm2: f64,
    /// Which of the RMS widths is the smaller there: `radial` or `tangential` (the folding).
    pub narrow_direction: String,
    /// The region's points at this focus (focused plane, mm, relative to the centroid),
    /// thinned, for the spot diagram.
    pub spot_mm: Vec<[f64; 2]>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Holds,
    DoesNotHold,
}

impl Verdict {
    pub fn text(&self) -> &'static str {
        match self {
            Verdict::Holds => "holds",
            Verdict::DoesNotHold => "does not hold",
        }
    }
    fn of(b: bool) -> Self {
        if b {
            Verdict::Holds
        } else {
            Verdict::DoesNotHold
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Statement {
    /// What the paper says (paraphrased).
    pub paper: String,
    /// What we measured.
    pub measured: String,
    /// The rule that turns the numbers into the verdict.
    pub rule: String,
    pub verdict: Verdict,
    /// Whether the convex hull and the second-moment area give the same verdict.
    pub hull_area_agrees: bool,
    pub moment_area_agrees: bool,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BakerNayarStudy {
    pub scene: String,
    pub k: f64,
    pub c_mm: f64,
    pub lens_radius_mm: f64,
    pub focal_length_mm: f64,
    pub mirror_point_theirs_mm: [f64; 3],
    pub mirror_point_mm: [f64; 3],
    /// Their equation at their point, and our surface's implicit function at ours (mm^2).
    pub their_equation_residual_mm2: f64,
    pub our_surface_residual_mm2: f64,
    pub world_point_mm: [f64; 3],
    pub world_distance_mm: f64,
    /// Angle between the ray reflected at `m` and the direction to the pinhole (deg): the
    /// fixed-viewpoint property the principal ray relies on.
    pub principal_ray_miss_deg: f64,
    /// Pinhole to mirror point plus mirror point to world point (mm).
    pub path_length_mm: f64,
    /// Where the region's radial and tangential RMS widths are smallest (mm): the meridional
    /// and sagittal foci; their separation is the astigmatism.
    pub radial_focus_mm: Option<f64>,
    pub tangential_focus_mm: Option<f64>,
    /// Directions traced per side of the grid, the rays that pass, the chart half-width.
    pub grid_side: usize,
    pub grid_rays_passing: usize,
    pub grid_half_width: f64,
    /// Raster side of the union area.
    pub raster_px: usize,
    pub samples: Vec<AreaSample>,
    pub minima: Vec<Minimum>,
    pub best: Option<AreaSample>,
    /// Cross-check at the best `v`: the convex hull of a forward Monte Carlo spot
    /// (`trace_spot`, `rays` rays), divided into the focused plane (mm^2).
    pub monte_carlo_hull_area_mm2: Option<f64>,
    pub statements: Vec<Statement>,
    /// The same curve's minima for the world point 10 m away, the distance of the point
    /// `(7.07, 0, 7.07) m` their caption gives.
    pub caption_point_minima_mm: Vec<f64>,
    pub rays: u64,
    pub seed: u64,
}

/// Area of the convex hull of `pts` (Andrew's monotone chain; de Berg et al., *Computational
/// Geometry*, 3rd ed., sec. 1.1) by the shoelace formula.
pub fn convex_hull_area(pts: &[Vec2]) -> f64 {
    let mut p: Vec<Vec2> = pts
        .iter()
        .copied()
        .filter(|q| q.x.is_finite() && q.y.is_finite())
        .collect();
    if p.len() < 3 {
        return 0.0;
    }
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    let cross = |o: Vec2, a: Vec2, b: Vec2| (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x);
    let mut hull: Vec<Vec2> = Vec::with_capacity(2 * p.len());
    for &q in &p {
        while hull.len() >= 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0 {
            hull.pop();
        }
        hull.push(q);
    }
    let lower = hull.len() + 1;
    for &q in p.iter().rev().skip(1) {
        while hull.len() >= lower && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0 {
            hull.pop();
        }
        hull.push(q);
    }
    hull.pop();
    let n = hull.len();
    let mut a = 0.0;
    for i in 0..n {
        let (u, v) = (hull[i], hull[(i + 1) % n]);
        a += u.x * v.y - v.x * u.y;
    }
    0.5 * a.abs()
}

/// `4 pi sqrt(det C)` of the weighted points (mm^2).
pub fn moment_area(pts: &[(Vec2, f64)]) -> f64 {
    let w: f64 = pts.iter().map(|p| p.1).sum();
    if w.is_nan() || w <= 0.0 {
        return 0.0;
    }
    let c = pts.iter().map(|(p, wi)| p * *wi).sum::<Vec2>() / w;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for (p, wi) in pts {
        let d = p - c;
        sxx += wi * d.x * d.x;
        sxy += wi * d.x * d.y;
        syy += wi * d.y * d.y;
    }
    let det = (sxx * syy - sxy * sxy) / (w * w);
    4.0 * std::f64::consts::PI * det.max(0.0).sqrt()
}

/// The world point's object-space rays on a regular grid of directions.
struct RayGrid {
    n: usize,
    /// Row-major; `None` where the direction does not reach the sensor as a direct ray.
    rays: Vec<Option<Ray>>,
    lens_z: f64,
}

impl RayGrid {
    fn trace(rig: &Rig, w: &Vec3, chart: &GnomonicChart, half: f64, n: usize) -> Self {
        let rays = (0..n * n)
            .into_par_iter()
            .map(|k| {
                let (i, j) = (k % n, k / n);
                let c = |t: usize| -half + 2.0 * half * t as f64 / (n - 1) as f64;
                let ray = Ray::new(*w, chart.direction(Vec2::new(c(i), c(j))));
                let (fate, hit, _) = forward_fate(rig, ray);
                if fate != Fate::Direct || hit.is_none() {
                    return None;
                }
                match forward_path(rig, ray) {
                    PathEnd::Leaves { ray, .. } => Some(ray),
                    _ => None,
                }
            })
            .collect();
        Self {
            n,
            rays,
            lens_z: rig.camera.lens_z_system,
        }
    }

    fn passing(&self) -> usize {
        self.rays.iter().filter(|r| r.is_some()).count()
    }

    /// Chart-grid extent of the passing rays: `(min index, max index)` per axis.
    fn index_box(&self) -> Option<[usize; 4]> {
        let mut b: Option<[usize; 4]> = None;
        for (k, r) in self.rays.iter().enumerate() {
            if r.is_some() {
                let (i, j) = (k % self.n, k / self.n);
                b = Some(match b {
                    None => [i, j, i, j],
                    Some([a, c, d, e]) => [a.min(i), c.min(j), d.max(i), e.max(j)],
                });
            }
        }
        b
    }

    /// The crossings with the focused plane at distance `v` from the lens.
    fn points(&self, v: f64) -> Vec<Option<Vec2>> {
        let z = self.lens_z + v;
        self.rays
            .iter()
            .map(|r| {
                r.and_then(|r| {
                    (r.dir.z != 0.0).then(|| {
                        let t = (z - r.origin.z) / r.dir.z;
                        Vec2::new(r.origin.x + t * r.dir.x, r.origin.y + t * r.dir.y)
                    })
                })
            })
            .collect()
    }
}

/// The grid, with its chart grown or shrunk until the passing rays fill most of it without
/// touching its edge.
fn adapted_grid(rig: &Rig, w: &Vec3, m: &Vec3, n: usize) -> Option<(RayGrid, f64)> {
    let chart = GnomonicChart::new(m - w);
    let mut half = 0.01;
    for _ in 0..40 {
        let g = RayGrid::trace(rig, w, &chart, half, 33);
        match g.index_box() {
            None => half *= 3.0,
            Some([i0, j0, i1, j1]) if i0 == 0 || j0 == 0 || i1 == 32 || j1 == 32 => half *= 1.6,
            Some([i0, j0, i1, j1]) => {
                let c = |t: usize| (-1.0 + 2.0 * t as f64 / 32.0).abs();
                let extent = [c(i0), c(j0), c(i1), c(j1)].into_iter().fold(0.0, f64::max);
                // One coarse cell of margin.
                half *= (extent + 2.0 / 32.0).min(1.0) * 1.02;
                let fine = RayGrid::trace(rig, w, &chart, half, n);
                return (fine.passing() > 16).then_some((fine, half));
            }
        }
    }
    None
}

/// Union area of the mapped cells (rasterised on a `raster` x `raster` grid over the bounding
/// square of the points).
fn union_area(n: usize, pts: &[Option<Vec2>], raster: usize) -> f64 {
    let mut lo = Vec2::repeat(f64::INFINITY);
    let mut hi = Vec2::repeat(f64::NEG_INFINITY);
    for p in pts.iter().flatten() {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let side = (hi - lo).max();
    if side.is_nan() || side <= 0.0 {
        return 0.0;
    }
    let px = side / raster as f64;
    let mut covered = vec![false; raster * raster];
    let mut fill = |a: Vec2, b: Vec2, c: Vec2| {
        let to = |p: Vec2| (p - lo) / px;
        let (a, b, c) = (to(a), to(b), to(c));
        let area = (b - a).perp(&(c - a));
        if area == 0.0 {
            return;
        }
        let x0 = a.x.min(b.x).min(c.x).floor().max(0.0) as usize;
        let y0 = a.y.min(b.y).min(c.y).floor().max(0.0) as usize;
        let x1 = (a.x.max(b.x).max(c.x).ceil() as usize).min(raster - 1);
        let y1 = (a.y.max(b.y).max(c.y).ceil() as usize).min(raster - 1);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let q = Vec2::new(x as f64 + 0.5, y as f64 + 0.5);
                let e0 = (b - a).perp(&(q - a));
                let e1 = (c - b).perp(&(q - b));
                let e2 = (a - c).perp(&(q - c));
                let inside = if area > 0.0 {
                    e0 >= 0.0 && e1 >= 0.0 && e2 >= 0.0
                } else {
                    e0 <= 0.0 && e1 <= 0.0 && e2 <= 0.0
                };
                if inside {
                    covered[y * raster + x] = true;
                }
            }
        }
    };
    for j in 0..n - 1 {
        for i in 0..n - 1 {
            let k = j * n + i;
            if let (Some(a), Some(b), Some(c), Some(d)) =
                (pts[k], pts[k + 1], pts[k + n], pts[k + n + 1])
            {
                fill(a, b, d);
                fill(a, d, c);
            }
        }
    }
    covered.iter().filter(|&&c| c).count() as f64 * px * px
}

fn sample_at(grid: &RayGrid, v: f64, raster: usize) -> AreaSample {
    let pts = grid.points(v);
    let flat: Vec<Vec2> = pts.iter().flatten().copied().collect();
    let weighted: Vec<(Vec2, f64)> = flat.iter().map(|p| (*p, 1.0)).collect();
    let c = flat.iter().sum::<Vec2>() / flat.len().max(1) as f64;
    let r_hat = if c.norm() > 0.0 {
        c / c.norm()
    } else {
        Vec2::x()
    };
    let t_hat = Vec2::new(-r_hat.y, r_hat.x);
    let var = |u: Vec2| {
        flat.iter().map(|p| (p - c).dot(&u).powi(2)).sum::<f64>() / flat.len().max(1) as f64
    };
    AreaSample {
        focus_distance_mm: v,
        union_area_mm2: union_area(grid.n, &pts, raster),
        hull_area_mm2: convex_hull_area(&flat),
        moment_area_mm2: moment_area(&weighted),
        radial_rms_mm: var(r_hat).sqrt(),
        tangential_rms_mm: var(t_hat).sqrt(),
    }
}

/// Local minima of `a` (indices), keeping those whose separation from the neighbouring
/// minimum (the highest point between them) exceeds `prominence` times the higher minimum:
/// noise between two close minima is merged into the lower.
pub fn prominent_minima(a: &[f64], prominence: f64) -> Vec<usize> {
    let n = a.len();
    let mut mins: Vec<usize> = (0..n)
        .filter(|&i| {
            (i == 0 || a[i] < a[i - 1]) && (i + 1 == n || a[i] <= a[i + 1]) && i > 0 && i + 1 < n
        })
        .collect();
    loop {
        let mut merged = false;
        for k in 0..mins.len().saturating_sub(1) {
            let (i, j) = (mins[k], mins[k + 1]);
            let peak = a[i..=j].iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let higher = a[i].max(a[j]);
            if peak - higher < prominence * higher.max(1e-300) {
                // Drop the higher of the two.
                if a[i] <= a[j] {
                    mins.remove(k + 1);
                } else {
                    mins.remove(k);
                }
                merged = true;
                break;
            }
        }
        if !merged {
            return mins;
        }
    }
}

fn minima_of(samples: &[AreaSample], key: fn(&AreaSample) -> f64) -> Vec<usize> {
    let a: Vec<f64> = samples.iter().map(key).collect();
    prominent_minima(&a, 0.05)
}

fn best_of(samples: &[AreaSample], key: fn(&AreaSample) -> f64) -> Option<&AreaSample> {
    samples.iter().min_by(|a, b| key(a).total_cmp(&key(b)))
}

/// The study on the bundled scene (or another hyperboloid scene with the same layout).
pub fn run(scene_path: &Path, settings: &CompareSettings) -> Result<BakerNayarStudy, StudyError> {
    let case = Case::new("Baker and Nayar (1999), Figure 10", scene_path, &[]);
    let scene = case.load()?;
    let err = |message: String| StudyError {
        case: case.name.clone(),
        message,
    };
    let Some(MirrorShape::Quadric(q)) = scene.rig.mirror.reference_shape() else {
        return Err(err("the scene's mirror is not a hyperboloid".into()));
    };
    let QuadricKind::Hyperboloid { k, c } = q.kind else {
        return Err(err("the scene's mirror is not a hyperboloid".into()));
    };
    let m_theirs = PAPER_MIRROR_POINT_C.map(|x| x * c);
    let m = ours_from_theirs(m_theirs);
    let their_residual = their_mirror_residual(m_theirs, k, c);
    let our_residual = q.implicit(&scene.rig.mirror.to_local(&m));
    let l = PAPER_WORLD_DISTANCE_MM * c / PAPER_C_MM;
    let w = m * (l / m.norm());
    let pinhole = Vec3::new(0.0, 0.0, scene.rig.camera.lens_z_system);
    // The principal ray: from w to m, reflected.
    let principal_miss_deg = {
        let d = (m - w).normalize();
        let hit = scene
            .rig
            .mirror
            .intersect(&Ray::new(w, d), f64::INFINITY)
            .ok_or_else(|| {
                err("the ray from the world point to the mirror point misses the mirror".into())
            })?;
        let r = reflect(&d, &hit.normal);
        let to_pinhole = (pinhole - hit.point).normalize();
        r.cross(&to_pinhole)
            .norm()
            .atan2(r.dot(&to_pinhole))
            .to_degrees()
    };
    let rig = unbounded(&scene.rig, UNBOUNDED_PAD_PX);
    let quick = settings.study.quick;
    let n = if quick { 101 } else { 301 };
    let raster = if quick { 256 } else { 768 };
    let (grid, half) = adapted_grid(&rig, &w, &m, n)
        .ok_or_else(|| err("no ray of the world point reaches the sensor".into()))?;
    // Coarse scan over 0.9 c .. 1.5 c, a fine scan around the lowest coarse point, and a
    // golden-section search at every fine minimum.
    let steps = settings.baker_nayar_steps.max(5);
    let (v0, v1) = (0.9 * c, 1.5 * c);
    let coarse_v: Vec<f64> = (0..steps)
        .map(|i| v0 + (v1 - v0) * i as f64 / (steps - 1) as f64)
        .collect();
    let scan = |vs: &[f64]| -> Vec<AreaSample> {
        vs.par_iter()
            .map(|&v| sample_at(&grid, v, raster))
            .collect()
    };
    let mut samples = scan(&coarse_v);
    let lowest = best_of(&samples, |s| s.union_area_mm2)
        .map(|s| s.focus_distance_mm)
        .unwrap_or(c);
    let step = (v1 - v0) / (steps - 1) as f64;
    let (f0, f1) = (lowest - 2.0 * step, lowest + 2.0 * step);
    let nf = 2 * steps;
    let fine_v: Vec<f64> = (1..nf)
        .map(|i| f0 + (f1 - f0) * i as f64 / nf as f64)
        .collect();
    samples.extend(scan(&fine_v));
    samples.sort_by(|a, b| a.focus_distance_mm.total_cmp(&b.focus_distance_mm));
    samples.dedup_by(|a, b| (a.focus_distance_mm - b.focus_distance_mm).abs() < 1e-9);
    let mut refined = Vec::new();
    for i in minima_of(&samples, |s| s.union_area_mm2) {
        let (a, b) = (
            samples[i.saturating_sub(1)].focus_distance_mm,
            samples[(i + 1).min(samples.len() - 1)].focus_distance_mm,
        );
        let mut fv = |v: f64| Some(sample_at(&grid, v, raster).union_area_mm2);
        if let Some((v, _)) = golden_min(a, b, 20, &mut fv) {
            refined.push(sample_at(&grid, v, raster));
        }
    }
    samples.extend(refined);
    samples.sort_by(|a, b| a.focus_distance_mm.total_cmp(&b.focus_distance_mm));
    let union_min = minima_of(&samples, |s| s.union_area_mm2);
    let hull_min = minima_of(&samples, |s| s.hull_area_mm2);
    let moment_min = minima_of(&samples, |s| s.moment_area_mm2);
    let minima: Vec<Minimum> = union_min
        .iter()
        .map(|&i| {
            let s = &samples[i];
            let pts: Vec<Vec2> = grid
                .points(s.focus_distance_mm)
                .into_iter()
                .flatten()
                .collect();
            let cen = pts.iter().sum::<Vec2>() / pts.len().max(1) as f64;
            let stride = pts.len().div_ceil(4000).max(1);
            Minimum {
                focus_distance_mm: s.focus_distance_mm,
                union_area_mm2: s.union_area_mm2,
                hull_area_mm2: s.hull_area_mm2,
                moment_area_mm2: s.moment_area_mm2,
                narrow_direction: if s.radial_rms_mm < s.tangential_rms_mm {
                    "radial".into()
                } else {
                    "tangential".into()
                },
                spot_mm: pts
                    .iter()
                    .step_by(stride)
                    .map(|p| [p.x - cen.x, p.y - cen.y])
                    .collect(),
            }
        })
        .collect();
    let best = best_of(&samples, |s| s.union_area_mm2).cloned();
    let radial_focus = best_of(&samples, |s| s.radial_rms_mm).map(|s| s.focus_distance_mm);
    let tangential_focus = best_of(&samples, |s| s.tangential_rms_mm).map(|s| s.focus_distance_mm);
    let path_length = (m - pinhole).norm() + (w - m).norm();
    // Monte Carlo cross-check at the best v.
    let monte_carlo_hull = best.as_ref().and_then(|b| {
        let mut r = rig.clone();
        let f = r.camera.lens.focal_length_mm;
        let u = b.focus_distance_mm * f / (b.focus_distance_mm - f);
        r.camera.sensor.distance_mm = u;
        let trace = trace_spot(
            &r,
            &w,
            settings.baker_nayar_rays,
            settings.study.seed_for(COMPARE_STUDY, 9000),
        );
        let s = &r.camera.sensor;
        let pts: Vec<Vec2> = trace
            .hits
            .iter()
            .filter(|h| h.class == PathClass::Direct)
            .map(|h| {
                let d = h.pixel - s.principal_point_px;
                Vec2::new(d.x * s.pitch_x_mm, d.y * s.pitch_y_mm)
            })
            .collect();
        (pts.len() >= 3).then(|| convex_hull_area(&pts) * (b.focus_distance_mm / u).powi(2))
    });
    type Measure<'a> = (&'a str, fn(&AreaSample) -> f64, &'a Vec<usize>);
    let keys: [Measure; 3] = [
        ("union", |s| s.union_area_mm2, &union_min),
        ("hull", |s| s.hull_area_mm2, &hull_min),
        ("moment", |s| s.moment_area_mm2, &moment_min),
    ];
    let floor = 1e-6;
    let [lo, hi] = PAPER_BEST_FOCUS_MM.map(|x| x * c / PAPER_C_MM);
    // The four rules, for each area measure.
    let verdicts: Vec<[bool; 4]> = keys
        .iter()
        .map(|(_, key, mins)| {
            let best = best_of(&samples, *key);
            let max = samples.iter().map(key).fold(0.0, f64::max);
            let b = best.map_or(f64::NAN, key);
            let v = best.map_or(f64::NAN, |b| b.focus_distance_mm);
            [
                b > floor * max,
                mins.len() == 2,
                (lo..=hi).contains(&v),
                v < 0.5 * path_length,
            ]
        })
        .collect();
    let mut statements = Vec::new();
    if let Some(b) = &best {
        let max = samples.iter().map(|s| s.union_area_mm2).fold(0.0, f64::max);
        let list = |mins: &[usize]| {
            mins.iter()
                .map(|&i| format!("{:.2}", samples[i].focus_distance_mm))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let texts = [
            (
                "The area never reaches exactly 0: the image can never be perfectly focused (though the minimum is very small).".to_string(),
                format!(
                    "smallest union area {} mm^2 at v = {:.2} mm, {:.2e} of the largest on the scan ({} mm^2); hull {} mm^2, second moment {} mm^2 there",
                    sci(b.union_area_mm2),
                    b.focus_distance_mm,
                    b.union_area_mm2 / max.max(1e-300),
                    sci(max),
                    sci(b.hull_area_mm2),
                    sci(b.moment_area_mm2)
                ),
                format!("holds when the smallest area found (after a golden-section refinement of each minimum) exceeds {floor:.0e} of the largest area on the scan"),
            ),
            (
                "There are two minima, for the two foldings of the blur region (their Figure 11).".to_string(),
                format!(
                    "union area: {} local minim{} (v = {} mm); convex hull: {} (v = {} mm); second moment: {} (v = {} mm); the region's radial and tangential RMS widths are smallest at v = {} and {} mm",
                    union_min.len(),
                    if union_min.len() == 1 { "um" } else { "a" },
                    list(&union_min),
                    hull_min.len(),
                    list(&hull_min),
                    moment_min.len(),
                    list(&moment_min),
                    radial_focus.map_or("n/a".into(), |v| format!("{v:.2}")),
                    tangential_focus.map_or("n/a".into(), |v| format!("{v:.2}"))
                ),
                "holds when the scanned and refined curve has exactly two local minima, each separated from the other by a maximum at least 5% above the higher of the two".into(),
            ),
            (
                format!("The best focus is at v = {:.2}-{:.2} m.", lo / 1000.0, hi / 1000.0),
                format!(
                    "smallest union area at v = {:.2} mm (hull: {:.2} mm, second moment: {:.2} mm)",
                    b.focus_distance_mm,
                    best_of(&samples, |s| s.hull_area_mm2).map_or(f64::NAN, |s| s.focus_distance_mm),
                    best_of(&samples, |s| s.moment_area_mm2).map_or(f64::NAN, |s| s.focus_distance_mm)
                ),
                format!("holds when the smallest area's v lies in [{lo}, {hi}] mm"),
            ),
            (
                "The best-focus distance is much less than the pinhole's distance to the world point via the mirror (about 1 m + 5 m), because the convex mirror makes the rays diverge.".into(),
                format!(
                    "best v = {:.1} mm against a path of {:.1} mm (ratio {:.3}); the mirror point is {:.1} mm from the lens along the axis",
                    b.focus_distance_mm,
                    path_length,
                    b.focus_distance_mm / path_length,
                    m.z - pinhole.z
                ),
                "holds when the best v is less than half the path length".into(),
            ),
        ];
        for (t, (paper, measured, rule)) in texts.into_iter().enumerate() {
            statements.push(Statement {
                paper,
                measured,
                rule,
                verdict: Verdict::of(verdicts[0][t]),
                hull_area_agrees: verdicts[1][t] == verdicts[0][t],
                moment_area_agrees: verdicts[2][t] == verdicts[0][t],
            });
        }
    }
    // The caption's point, 10 m away: its minima only.
    let w10 = m * (2.0 * l / m.norm());
    let caption_minima = match adapted_grid(&rig, &w10, &m, n) {
        Some((g10, _)) => {
            let s10: Vec<AreaSample> = fine_v
                .par_iter()
                .map(|&v| sample_at(&g10, v, raster))
                .collect();
            minima_of(&s10, |s| s.union_area_mm2)
                .into_iter()
                .map(|i| s10[i].focus_distance_mm)
                .collect()
        }
        None => Vec::new(),
    };
    Ok(BakerNayarStudy {
        scene: scene_path.display().to_string(),
        k,
        c_mm: c,
        lens_radius_mm: scene.rig.camera.stop.radius_mm,
        focal_length_mm: scene.rig.camera.lens.focal_length_mm,
        mirror_point_theirs_mm: m_theirs,
        mirror_point_mm: [m.x, m.y + 0.0, m.z],
        their_equation_residual_mm2: their_residual,
        our_surface_residual_mm2: our_residual,
        world_point_mm: [w.x, w.y + 0.0, w.z],
        world_distance_mm: l,
        principal_ray_miss_deg: principal_miss_deg,
        path_length_mm: path_length,
        radial_focus_mm: radial_focus,
        tangential_focus_mm: tangential_focus,
        grid_side: n,
        grid_rays_passing: grid.passing(),
        grid_half_width: half,
        raster_px: raster,
        samples,
        minima,
        best,
        monte_carlo_hull_area_mm2: monte_carlo_hull,
        statements,
        caption_point_minima_mm: caption_minima,
        rays: settings.baker_nayar_rays,
        seed: settings.study.seed_for(COMPARE_STUDY, 9000),
    })
}

fn sci(x: f64) -> String {
    format!("{x:.4e}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_of_a_square_with_inner_points() {
        let mut pts = vec![
            Vec2::new(0.0, 0.0),
            Vec2::new(2.0, 0.0),
            Vec2::new(2.0, 3.0),
            Vec2::new(0.0, 3.0),
        ];
        for i in 0..20 {
            pts.push(Vec2::new(0.1 * i as f64 % 2.0, 0.13 * i as f64 % 3.0));
        }
        assert!((convex_hull_area(&pts) - 6.0).abs() < 1e-12);
        assert_eq!(convex_hull_area(&pts[..2]), 0.0);
        let line: Vec<Vec2> = (0..10)
            .map(|i| Vec2::new(i as f64, 2.0 * i as f64))
            .collect();
        assert!(convex_hull_area(&line).abs() < 1e-12);
    }

    #[test]
    fn moment_area_of_a_uniform_disk_is_its_area() {
        // A uniform disk of radius R has C = R^2/4 I: 4 pi sqrt(det C) = pi R^2.
        let n = 200_000u32;
        let r = 1.5;
        let pts: Vec<(Vec2, f64)> = (0..n)
            .map(|k| (crate::metrics::vogel_disk(k, n) * r, 1.0))
            .collect();
        let a = moment_area(&pts);
        assert!(
            (a / (std::f64::consts::PI * r * r) - 1.0).abs() < 1e-3,
            "{a}"
        );
    }

    #[test]
    fn prominence_merges_noise_and_keeps_two_real_minima() {
        let a = [5.0, 3.0, 1.0, 1.01, 0.99, 3.0, 4.0, 2.0, 5.0];
        assert_eq!(prominent_minima(&a, 0.05), vec![4, 7]);
        let one = [3.0, 2.0, 1.0, 2.0, 3.0];
        assert_eq!(prominent_minima(&one, 0.05), vec![2]);
    }

    #[test]
    fn their_point_is_on_their_mirror_and_maps_onto_ours() {
        let c = PAPER_C_MM;
        let m = PAPER_MIRROR_POINT_C.map(|x| x * c);
        assert!(their_mirror_residual(m, PAPER_K, c).abs() < 1e-9);
        let ours = ours_from_theirs(m);
        assert_eq!(ours, Vec3::new(125.0, 0.0, -125.0));
    }
}
