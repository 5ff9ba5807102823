//! Forward bundles: the rays a world point sends toward the camera, importance-sampled.
//!
//! A half-millimetre pupil seen via the mirror from a metre away subtends a few
//! microsteradians, so uniform sampling of the sphere wastes nearly every ray. Instead the
//! directions from the point are charted (gnomonic charts, `docs/physics.md#sampling`) and a
//! quadtree search keeps the chart cells whose rays can reach both the entrance pupil and
//! the lens clear aperture (`Camera::pupil_constraints`): for each cell the probe rays at its
//! corners and centre are traced through mirror and occluders to the camera, and the cell
//! survives when the (dilated) bounding box of their pupil-plane crossings meets the pupil
//! disk. The surviving leaves are sampled uniformly in chart coordinates, each sample
//! weighted by its exact solid angle, so weight sums are collected solid angles (sr) and the
//! estimator is unbiased over the region (docs/physics.md#forward-sampling). Tests compare it
//! against brute-force uniform sampling.

use crate::CHUNK_RAYS;
use crate::batch::{ForwardBatch, RayBuffer};
use crate::fate::{FateCounts, PathClass};
use crate::path::{PathEnd, forward_path};
use crate::rng::{Stream, chunk_rng};
use katoptra_optics::camera::PupilConstraint;
use katoptra_optics::sampling::GnomonicChart;
use katoptra_optics::{Ray, Rig, Vec2, Vec3};
use rand::RngExt;
use rayon::prelude::*;

/// Chart cells per side at the base level of the search.
const BASE_CELLS: usize = 128;
/// Levels of refinement below the base.
const MAX_DEPTH: u32 = 10;
/// Probe budget of one search; beyond it the remaining candidate cells become leaves.
const PROBE_BUDGET: u64 = 600_000;
/// A cell whose pupil-plane image is smaller than this fraction of the pupil radius is
/// small enough to be a leaf.
const LEAF_IMAGE_FRACTION: f64 = 0.125;
/// Half-width, in cell widths, of the zone around a singular direction where cells are
/// always refined.
const SINGULAR_ZONE: f64 = 4.0;
/// Floor of a leaf's relative sampling density.
const MIN_IMPORTANCE: f64 = 0.1;

/// What a probe ray tells about one direction: its coordinate for each constraint of the
/// search (`None` when it never reaches the camera), in compactified coordinates (see
/// [`compact`]). A search without the sensor constraint leaves the last slot unused.
type Probe = Option<[Vec2; 3]>;

/// Compactification length of a constraint, in units of its radius.
const COMPACT_SCALE: f64 = 16.0;

/// The radial compactification `X -> X L / (L + |X|)` with `L = COMPACT_SCALE * r`: nearly
/// the identity within the pupil, it maps the far crossings of near-grazing rays (which run
/// off to infinity as a ray turns parallel to the pupil plane) into a bounded ring, so that
/// the cells they come from have small images and are rejected instead of refined forever.
#[inline]
fn compact(x: Vec2, r: f64) -> Vec2 {
    let l = COMPACT_SCALE * r;
    x * (l / (l + x.norm()))
}

/// The pupil radius in compactified coordinates.
#[inline]
fn compact_radius(r: f64) -> f64 {
    let l = COMPACT_SCALE * r;
    r * l / (l + r)
}

#[derive(Clone, Copy, Debug)]
struct Cell {
    chart: usize,
    x0: f64,
    y0: f64,
    x1: f64,
    y1: f64,
    depth: u32,
    /// Corners (x0y0, x1y0, x0y1, x1y1) and centre.
    probes: [Probe; 5],
    /// The parent straddled a discontinuity of the path map.
    parent_mixed: bool,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Decision {
    Reject,
    Partial { mixed: bool, small: bool },
    Inside,
}

/// A leaf of the search: an axis-aligned chart rectangle with its exact solid angle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Leaf {
    pub chart: usize,
    pub x0: f64,
    pub y0: f64,
    pub x1: f64,
    pub y1: f64,
    pub solid_angle_sr: f64,
    /// Depth below the base level, and whether the leaf straddles a discontinuity of the
    /// path (some probes reach the camera, some do not).
    pub depth: u32,
    pub mixed: bool,
    /// Relative sampling density: the fraction of the leaf's probes that passed both
    /// constraints, floored at `MIN_IMPORTANCE` so that every leaf keeps a positive
    /// probability (the estimator stays unbiased; the floor bounds the weights).
    pub importance: f64,
}

/// The set of directions from a world point that can reach the camera.
#[derive(Clone, Debug)]
pub struct ImportanceRegion {
    pub origin: Vec3,
    pub charts: Vec<GnomonicChart>,
    pub leaves: Vec<Leaf>,
    cdf: Vec<f64>,
    importance_total: f64,
    pub solid_angle_sr: f64,
    pub probe_rays: u64,
}

fn probe(
    rig: &Rig,
    constraints: &[PupilConstraint],
    origin: &Vec3,
    chart: &GnomonicChart,
    x: f64,
    y: f64,
) -> Probe {
    let dir = chart.direction(Vec2::new(x, y));
    match forward_path(rig, Ray::new(*origin, dir)) {
        PathEnd::Leaves { ray, .. } => {
            let mut out = [Vec2::zeros(); 3];
            for (slot, constraint) in out.iter_mut().zip(constraints) {
                let c = compact(constraint.coordinate(&ray)?, constraint.radius());
                if !(c.x.is_finite() && c.y.is_finite()) {
                    return None;
                }
                *slot = c;
            }
            Some(out)
        }
        _ => None,
    }
}

/// Distance from the origin to the convex hull of `points` (1 to 5 points): 0 when the
/// origin is inside. The hull of a few points is the union of the triangles they span.
fn hull_distance(points: &[Vec2]) -> f64 {
    let seg = |a: Vec2, b: Vec2| {
        let ab = b - a;
        let len2 = ab.norm_squared();
        let t = if len2 > 0.0 {
            (-a.dot(&ab) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (a + ab * t).norm()
    };
    let cross = |a: Vec2, b: Vec2| a.x * b.y - a.y * b.x;
    let mut best = f64::INFINITY;
    for (i, &a) in points.iter().enumerate() {
        best = best.min(a.norm());
        for (j, &b) in points.iter().enumerate().skip(i + 1) {
            best = best.min(seg(a, b));
            for &c in points.iter().skip(j + 1) {
                // Origin inside triangle abc (either orientation)?
                let d1 = cross(b - a, -a);
                let d2 = cross(c - b, -b);
                let d3 = cross(a - c, -c);
                let has_neg = d1 < 0.0 || d2 < 0.0 || d3 < 0.0;
                let has_pos = d1 > 0.0 || d2 > 0.0 || d3 > 0.0;
                if !(has_neg && has_pos) {
                    return 0.0;
                }
            }
        }
    }
    best
}

/// How a cell's probes relate to the pupil constraints. `magnification` (mm per chart
/// unit) is a plane-mirror estimate of how far the pupil-plane crossing moves per unit of
/// chart coordinate, used to bound the unseen part of cells that straddle a discontinuity.
fn decide(
    probes: &[Probe; 5],
    constraints: &[PupilConstraint],
    cell_width: f64,
    magnification: f64,
) -> (Decision, f64) {
    let n_valid = probes.iter().flatten().count();
    if n_valid == 0 {
        return (Decision::Reject, 0.0);
    }
    let mixed = n_valid < probes.len();
    let mut inside = !mixed;
    let mut small = true;
    let mut accepted = [true; 5];
    for (k, constraint) in constraints.iter().enumerate() {
        let r = compact_radius(constraint.radius());
        let mut pts = [Vec2::zeros(); 5];
        let mut n = 0;
        for (i, p) in probes.iter().enumerate() {
            match p {
                Some(v) => {
                    pts[n] = v[k];
                    n += 1;
                    if v[k].norm() > r {
                        accepted[i] = false;
                    }
                }
                None => accepted[i] = false,
            }
        }
        let pts = &pts[..n];
        let mut size: f64 = 0.0;
        for a in pts {
            for b in pts {
                size = size.max((a - b).norm());
            }
        }
        let (hull, margin) = if mixed {
            // The valid part's image continues up to the discontinuity inside the cell.
            (
                hull_distance(pts),
                size + size.max(2.0 * magnification * cell_width),
            )
        } else {
            // Four corners span the image of an affine map exactly; the centre's departure
            // from the corners' mean measures the curvature, which dilates the hull.
            let mean = (pts[0] + pts[1] + pts[2] + pts[3]) / 4.0;
            let deviation = (pts[4] - mean).norm();
            (
                hull_distance(&pts[..4]),
                2.0 * deviation + 1e-12 * (1.0 + mean.norm()),
            )
        };
        if hull > r + margin {
            return (Decision::Reject, 0.0);
        }
        let farthest = pts.iter().map(|p| p.norm()).fold(0.0, f64::max);
        if farthest + margin > r {
            inside = false;
        }
        if size + margin > LEAF_IMAGE_FRACTION * r {
            small = false;
        }
    }
    let fraction = accepted.iter().filter(|&&a| a).count() as f64 / 5.0;
    if inside {
        (Decision::Inside, 1.0)
    } else {
        (Decision::Partial { mixed, small }, fraction)
    }
}

/// Points (system frame) where the path map is singular: a cone's tip.
fn singular_points(rig: &Rig) -> Vec<Vec3> {
    match rig.mirror.reference_shape() {
        Some(katoptra_optics::MirrorShape::Cone(cone)) => {
            let tip = Vec3::new(0.0, 0.0, cone.z_tip);
            vec![
                rig.mirror
                    .system_from_mirror
                    .transform_point(&tip.into())
                    .coords,
            ]
        }
        _ => Vec::new(),
    }
}

/// The charts that cover the directions from `origin` toward the rig: one chart on the
/// bounding sphere of mirror, lens and pupil when the point is well outside it, else the six
/// faces of a cube (each `[-1, 1]^2`).
fn charts_for(rig: &Rig, origin: &Vec3) -> (Vec<GnomonicChart>, f64) {
    let (c_mirror, r_mirror) = rig.mirror.bounding_sphere();
    let cam = &rig.camera;
    let mut points = vec![
        (c_mirror, r_mirror),
        (
            Vec3::new(0.0, 0.0, cam.lens_z_system),
            cam.lens.clear_radius_mm,
        ),
    ];
    // Every ray that reaches the camera crosses the lens's clear aperture, so the mirror and
    // the lens bound the directions to search. A stop at or in front of the lens is its own
    // entrance pupil, which the rays cross too; the pupil of a stop behind the lens is a
    // virtual image (metres away and wide when the stop is near the back focal plane), and
    // enclosing it would make the sphere so large that the base grid misses a small mirror.
    if let katoptra_optics::EntrancePupil::Finite { z_mm, radius_mm } = cam.entrance_pupil()
        && cam.stop.z_mm >= 0.0
    {
        points.push((Vec3::new(0.0, 0.0, cam.lens_z_system + z_mm), radius_mm));
    }
    // A sphere containing all of them, about the mean of their centres.
    let centre = points.iter().map(|p| p.0).sum::<Vec3>() / points.len() as f64;
    let radius = points
        .iter()
        .map(|(c, r)| (c - centre).norm() + r)
        .fold(0.0, f64::max)
        * 1.01;
    let to_centre = centre - origin;
    let distance = to_centre.norm();
    if distance > radius / (60.0_f64).to_radians().sin() {
        let half_angle = (radius / distance).asin();
        return (
            vec![GnomonicChart::new(to_centre)],
            half_angle.tan() * 1.001,
        );
    }
    let faces = [
        (Vec3::x(), Vec3::y(), Vec3::z()),
        (-Vec3::x(), Vec3::y(), -Vec3::z()),
        (Vec3::y(), Vec3::z(), Vec3::x()),
        (-Vec3::y(), Vec3::z(), -Vec3::x()),
        (Vec3::z(), Vec3::x(), Vec3::y()),
        (-Vec3::z(), Vec3::x(), -Vec3::y()),
    ];
    (
        faces
            .iter()
            .map(|&(w, u, v)| GnomonicChart { w, u, v })
            .collect(),
        1.0,
    )
}

impl ImportanceRegion {
    /// Searches the directions from `origin` (system frame) that can reach the camera: its
    /// entrance pupil, its lens's clear aperture and its pixel grid.
    pub fn build(rig: &Rig, origin: &Vec3) -> Self {
        Self::search(rig, origin, &rig.camera.pupil_constraints())
    }

    /// As [`ImportanceRegion::build`] without the pixel grid: the directions that reach the
    /// entrance pupil and the lens, wherever the sensor is. Neither depends on the sensor's
    /// distance, so one region serves a whole through-focus scan, while a region built for
    /// one distance may leave out directions that land on the grid at another (the grid's
    /// disk moves with the distance, docs/physics.md#thin-lens). It is larger by the
    /// directions that miss the grid, which are traced and rejected.
    pub fn build_for_any_sensor_distance(rig: &Rig, origin: &Vec3) -> Self {
        let [pupil, lens, _sensor] = rig.camera.pupil_constraints();
        Self::search(rig, origin, &[pupil, lens])
    }

    /// The quadtree search over `constraints` (two or three of
    /// [`Camera::pupil_constraints`](katoptra_optics::Camera::pupil_constraints)).
    fn search(rig: &Rig, origin: &Vec3, constraints: &[PupilConstraint]) -> Self {
        debug_assert!(constraints.len() <= 3);
        let (charts, half_width) = charts_for(rig, origin);
        let mut probe_rays = 0u64;
        let mut leaves = Vec::new();
        let mut stack = Vec::new();
        let n = BASE_CELLS;
        let step = 2.0 * half_width / n as f64;
        for (ci, chart) in charts.iter().enumerate() {
            // Base level: shared corner grid, then the cell centres.
            let coord = |i: usize| -half_width + step * i as f64;
            let corners: Vec<Probe> = (0..=n)
                .into_par_iter()
                .flat_map_iter(|j| (0..=n).map(move |i| (i, j)))
                .map(|(i, j)| probe(rig, constraints, origin, chart, coord(i), coord(j)))
                .collect();
            let centres: Vec<Probe> = (0..n)
                .into_par_iter()
                .flat_map_iter(|j| (0..n).map(move |i| (i, j)))
                .map(|(i, j)| {
                    probe(
                        rig,
                        constraints,
                        origin,
                        chart,
                        coord(i) + 0.5 * step,
                        coord(j) + 0.5 * step,
                    )
                })
                .collect();
            probe_rays += ((n + 1) * (n + 1) + n * n) as u64;
            for j in 0..n {
                for i in 0..n {
                    let at = |ii: usize, jj: usize| corners[jj * (n + 1) + ii];
                    let cell = Cell {
                        chart: ci,
                        x0: coord(i),
                        y0: coord(j),
                        x1: coord(i + 1),
                        y1: coord(j + 1),
                        depth: 0,
                        probes: [
                            at(i, j),
                            at(i + 1, j),
                            at(i, j + 1),
                            at(i + 1, j + 1),
                            centres[j * n + i],
                        ],
                        parent_mixed: false,
                    };
                    stack.push(cell);
                }
            }
        }
        // Refinement, depth first, in a fixed order (the result does not depend on threads).
        let magnification = (rig.mirror.bounding_sphere().0 - origin).norm();
        // The cone's tip is a singular point of the path map (the normal jumps across it), so
        // the hull test does not bound the image of a cell near it: cells within
        // `SINGULAR_ZONE` cell widths of the tip's direction are always refined, down to the
        // maximum depth, so that every tested cell is small compared with its distance from
        // the tip (the map is then smooth across it).
        let singular: Vec<(usize, Vec2)> = singular_points(rig)
            .iter()
            .flat_map(|p| {
                let d = p - origin;
                charts
                    .iter()
                    .enumerate()
                    .filter_map(move |(ci, chart)| chart.chart_point(&d).map(|q| (ci, q)))
            })
            .collect();
        while let Some(cell) = stack.pop() {
            let (mut decision, mut fraction) =
                decide(&cell.probes, constraints, cell.x1 - cell.x0, magnification);
            let w = cell.x1 - cell.x0;
            if singular.iter().any(|&(ci, q)| {
                let zone = SINGULAR_ZONE * w;
                ci == cell.chart
                    && q.x > cell.x0 - zone
                    && q.x < cell.x1 + zone
                    && q.y > cell.y0 - zone
                    && q.y < cell.y1 + zone
            }) {
                decision = Decision::Partial {
                    mixed: true,
                    small: false,
                };
                fraction = fraction.max(MIN_IMPORTANCE);
            }
            // A cell none of whose probes reaches the camera, inside a parent that straddled a
            // discontinuity and reached the camera in part, may still hold a sliver of accepted
            // directions (rays grazing the mirror's outline near the tip): it is split once more
            // (a leaf at the minimum importance at the maximum depth) instead of being dropped.
            // Its own children are tested normally, so the look-ahead does not cascade.
            let sliver = decision == Decision::Reject
                && cell.parent_mixed
                && cell.probes.iter().all(|p| p.is_none());
            if sliver {
                decision = Decision::Partial {
                    mixed: true,
                    small: false,
                };
                fraction = MIN_IMPORTANCE;
            }
            let (split, mixed) = match decision {
                Decision::Reject => continue,
                Decision::Inside => (false, false),
                Decision::Partial { mixed, small } => (
                    cell.depth < MAX_DEPTH && probe_rays < PROBE_BUDGET && (mixed || !small),
                    mixed,
                ),
            };
            if !split {
                leaves.push(Leaf {
                    chart: cell.chart,
                    x0: cell.x0,
                    y0: cell.y0,
                    x1: cell.x1,
                    y1: cell.y1,
                    solid_angle_sr: GnomonicChart::rect_solid_angle(
                        cell.x0, cell.x1, cell.y0, cell.y1,
                    ),
                    depth: cell.depth,
                    mixed,
                    importance: fraction.max(MIN_IMPORTANCE),
                });
                continue;
            }
            let chart = &charts[cell.chart];
            let (xm, ym) = (0.5 * (cell.x0 + cell.x1), 0.5 * (cell.y0 + cell.y1));
            let p = |x: f64, y: f64| probe(rig, constraints, origin, chart, x, y);
            let [c00, c10, c01, c11, centre] = cell.probes;
            let (bottom, top, left, right) = (
                p(xm, cell.y0),
                p(xm, cell.y1),
                p(cell.x0, ym),
                p(cell.x1, ym),
            );
            let quarter = |x0: f64, x1: f64, y0: f64, y1: f64| p(0.5 * (x0 + x1), 0.5 * (y0 + y1));
            probe_rays += 8;
            let parent_mixed = matches!(decision, Decision::Partial { mixed: true, .. }) && !sliver;
            let children = [
                (cell.x0, cell.y0, xm, ym, [c00, bottom, left, centre]),
                (xm, cell.y0, cell.x1, ym, [bottom, c10, centre, right]),
                (cell.x0, ym, xm, cell.y1, [left, centre, c01, top]),
                (xm, ym, cell.x1, cell.y1, [centre, right, top, c11]),
            ];
            for (x0, y0, x1, y1, c) in children {
                stack.push(Cell {
                    chart: cell.chart,
                    x0,
                    y0,
                    x1,
                    y1,
                    depth: cell.depth + 1,
                    probes: [c[0], c[1], c[2], c[3], quarter(x0, x1, y0, y1)],
                    parent_mixed,
                });
            }
        }
        let mut cdf = Vec::with_capacity(leaves.len());
        let mut total = 0.0;
        let mut solid_angle_sr = 0.0;
        for leaf in &leaves {
            total += leaf.solid_angle_sr * leaf.importance;
            solid_angle_sr += leaf.solid_angle_sr;
            cdf.push(total);
        }
        Self {
            origin: *origin,
            charts,
            leaves,
            cdf,
            importance_total: total,
            solid_angle_sr,
            probe_rays,
        }
    }

    /// Uniform directions over the cone of half-angle `half_angle` about `axis`, for
    /// brute-force comparisons: one chart leaf covering the cone's bounding square.
    pub fn uniform_cone(origin: &Vec3, axis: &Vec3, half_angle: f64) -> Self {
        let h = half_angle.tan();
        let leaf = Leaf {
            chart: 0,
            x0: -h,
            y0: -h,
            x1: h,
            y1: h,
            solid_angle_sr: GnomonicChart::rect_solid_angle(-h, h, -h, h),
            depth: 0,
            mixed: false,
            importance: 1.0,
        };
        Self {
            origin: *origin,
            charts: vec![GnomonicChart::new(*axis)],
            cdf: vec![leaf.solid_angle_sr],
            importance_total: leaf.solid_angle_sr,
            solid_angle_sr: leaf.solid_angle_sr,
            leaves: vec![leaf],
            probe_rays: 0,
        }
    }

    /// The direction for stratified leaf coordinate `u_leaf` in [0, 1) and uniform `u` in the
    /// leaf, with its weight `1 / p(omega)`: leaf `l` is chosen with probability
    /// `P_l = Omega_l a_l / S` (`a_l` its importance, `S = sum Omega a`) and the point uniform
    /// in its chart rectangle `A_l`, so `p(omega) = P_l / (A_l J(x, y))` and the weight is
    /// `A_l J S / (Omega_l a_l)` (divide by the number of samples N).
    #[inline]
    pub fn sample(&self, u_leaf: f64, u: Vec2) -> (Vec3, f64) {
        self.sample_from(&mut 0, u_leaf, u)
    }

    /// [`ImportanceRegion::sample`] for a sequence of non-decreasing `u_leaf` (stratified
    /// samples in order): `leaf` is the leaf the previous sample chose (0 to start), and the
    /// search starts there. The leaf is the same as `sample`'s, the first whose cumulative
    /// weight exceeds the target. The sample after it is usually in the same leaf or the
    /// next few (a spot draws tens of samples a leaf), so a few comparisons replace the
    /// binary search of the whole CDF, which was a quarter of a through-focus spot's time
    /// (docs/performance.md, "Changes measured"). A `u_leaf` below the previous one is
    /// still right: the search then starts from the first leaf.
    #[inline]
    pub fn sample_from(&self, leaf: &mut usize, u_leaf: f64, u: Vec2) -> (Vec3, f64) {
        let target = u_leaf * self.importance_total;
        let last = self.leaves.len() - 1;
        // Every leaf before the start must lie at or below the target.
        let mut k = if *leaf > 0 && *leaf <= last && self.cdf[*leaf - 1] <= target {
            *leaf
        } else {
            0
        };
        let near = (k + 4).min(self.cdf.len());
        while k < near && self.cdf[k] <= target {
            k += 1;
        }
        if k == near {
            k += self.cdf[k..].partition_point(|&c| c <= target);
        }
        let k = k.min(last);
        *leaf = k;
        let leaf = &self.leaves[k];
        let x = leaf.x0 + (leaf.x1 - leaf.x0) * u.x;
        let y = leaf.y0 + (leaf.y1 - leaf.y0) * u.y;
        let p = Vec2::new(x, y);
        let area = (leaf.x1 - leaf.x0) * (leaf.y1 - leaf.y0);
        let weight = self.importance_total * area * GnomonicChart::jacobian(p)
            / (leaf.solid_angle_sr * leaf.importance);
        (self.charts[leaf.chart].direction(p), weight)
    }

    /// True when the direction falls in one of the region's leaves (linear scan; for tests
    /// and diagnostics).
    pub fn contains(&self, dir: &Vec3) -> bool {
        self.leaves.iter().any(|leaf| {
            self.charts[leaf.chart].chart_point(dir).is_some_and(|p| {
                p.x >= leaf.x0 && p.x <= leaf.x1 && p.y >= leaf.y0 && p.y <= leaf.y1
            })
        })
    }

    pub fn is_empty(&self) -> bool {
        self.leaves.is_empty()
    }

    /// The largest weight `1 / p(omega)` a sample can carry (sr), before the division by
    /// the number of samples: each leaf's weight ([`Self::sample_from`]) at the point of its
    /// rectangle nearest the chart's centre, where the gnomonic Jacobian
    /// `(1 + x^2 + y^2)^(-3/2)` is largest. It bounds what a class no sample reached can
    /// hold (docs/physics.md#spot-statistics, "A class no ray reached").
    pub fn max_weight(&self) -> f64 {
        self.leaves
            .iter()
            .map(|leaf| {
                let nearest = Vec2::new(
                    0.0f64.clamp(leaf.x0, leaf.x1),
                    0.0f64.clamp(leaf.y0, leaf.y1),
                );
                let area = (leaf.x1 - leaf.x0) * (leaf.y1 - leaf.y0);
                self.importance_total * area * GnomonicChart::jacobian(nearest)
                    / (leaf.solid_angle_sr * leaf.importance)
            })
            .fold(0.0, f64::max)
    }
}

/// One ray that reached the sensor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpotHit {
    /// Landing position in pixel coordinates.
    pub pixel: Vec2,
    /// Solid angle (sr) this ray represents times its throughput (reflectance).
    pub weight: f64,
    pub class: PathClass,
}

/// The traced bundle of one world point.
#[derive(Clone, Debug)]
pub struct SpotTrace {
    pub point_system: Vec3,
    pub rays_traced: u64,
    pub probe_rays: u64,
    /// Solid angle of the sampled region (sr) and its number of leaves.
    pub region_solid_angle_sr: f64,
    pub region_leaves: usize,
    /// The region's [`ImportanceRegion::max_weight`] (sr; 0 for an empty region).
    pub region_max_weight_sr: f64,
    pub counts: FateCounts,
    /// Every ray that landed (direct, ghost, unreflected), in sample order.
    pub hits: Vec<SpotHit>,
}

/// The chunks' hits one after the other, in chunk order, copied by all threads: an indexed
/// parallel collect over the output's positions, so its pages are written in parallel too.
/// Copied in one thread, the million hits of the bench's spot (31 MB) took 6 to 22 ms, a
/// serial part of 6 % to 20 % of a two-thread trace (docs/performance.md, spot). Position
/// `i` is in the last chunk that starts at or before it (the empty chunks before it start at
/// the same place); rayon gives each job a contiguous range of positions, so the job keeps
/// its current chunk and searches only when it leaves it.
fn concat_in_order(chunks: &[(FateCounts, Vec<SpotHit>)]) -> Vec<SpotHit> {
    let starts: Vec<usize> = chunks
        .iter()
        .scan(0, |next, (_, h)| {
            let start = *next;
            *next += h.len();
            Some(start)
        })
        .collect();
    let total = chunks.iter().map(|(_, h)| h.len()).sum();
    (0..total)
        .into_par_iter()
        .with_min_len(CHUNK_RAYS as usize)
        .map_init(
            || 0usize,
            |k, i| {
                if i < starts[*k] || i >= starts[*k] + chunks[*k].1.len() {
                    *k = starts.partition_point(|&s| s <= i) - 1;
                }
                chunks[*k].1[i - starts[*k]]
            },
        )
        .collect()
}

/// The farthest world point a spot is traced from, 1e12 mm (1000 km; docs/physics.md,
/// "Forward sampling", "Range"). The components of a unit direction are `f64`, so a ray from
/// a point `D` away is placed at the rig to steps of about `D * 2^-53`: 1.1e-4 mm at this
/// limit, 0.04 % of the prototype's 0.27 mm entrance-pupil radius, while at 1e16 mm the steps
/// are 1.1 mm, wider than the pupil, and the search finds no ray that reaches the camera.
pub const MAX_POINT_DISTANCE_MM: f64 = 1e12;

/// Why a spot cannot be traced from `point` (system frame), if it cannot: farther than
/// [`MAX_POINT_DISTANCE_MM`] from the origin (by more than round-off, so that a direction
/// times the limit passes).
pub fn point_distance_problem(point: &Vec3) -> Option<String> {
    // The norm scaled by the largest component, so that its squares cannot overflow (a
    // point at 1e200 mm was "inf mm from the origin"); only components near f64::MAX make
    // the distance itself infinite.
    let largest = point.amax();
    let d = if largest > 0.0 {
        largest * (point / largest).norm()
    } else {
        point.norm()
    };
    (d.is_nan() || d > MAX_POINT_DISTANCE_MM * (1.0 + 1e-12)).then(|| {
        let how_far = if d.is_finite() {
            format!("{d:.3e} mm")
        } else {
            "more than 1e308 mm".to_string()
        };
        let step = if d.is_finite() {
            format!(" to steps of {:.1e} mm", d * f64::EPSILON / 2.0)
        } else {
            String::new()
        };
        format!(
            "the world point is {how_far} from the origin, beyond the \
             {MAX_POINT_DISTANCE_MM:.0e} mm from which a spot is traced: f64 directions place \
             its rays at the rig{step} (docs/physics.md#forward-sampling, \"Range\")"
        )
    })
}

/// Traces `rays` rays from `point` (system frame), importance-sampled over the directions
/// that can reach the camera. Deterministic for a seed, whatever the thread count.
pub fn trace_spot(rig: &Rig, point: &Vec3, rays: u64, seed: u64) -> SpotTrace {
    let region = ImportanceRegion::build(rig, point);
    trace_spot_in(rig, &region, rays, seed)
}

/// As [`trace_spot`], sampling a given region (e.g. a uniform cone for brute force).
pub fn trace_spot_in(rig: &Rig, region: &ImportanceRegion, rays: u64, seed: u64) -> SpotTrace {
    let point = region.origin;
    if region.is_empty() {
        return SpotTrace {
            point_system: point,
            rays_traced: 0,
            probe_rays: region.probe_rays,
            region_solid_angle_sr: 0.0,
            region_leaves: 0,
            region_max_weight_sr: 0.0,
            counts: FateCounts::default(),
            hits: Vec::new(),
        };
    }
    let n_chunks = rays.div_ceil(CHUNK_RAYS);
    let inv_n = 1.0 / rays as f64;
    let chunks: Vec<(FateCounts, Vec<SpotHit>)> = (0..n_chunks)
        .into_par_iter()
        .map_init(
            || {
                let n = CHUNK_RAYS as usize;
                (
                    ForwardBatch::new(rig),
                    RayBuffer::with_capacity(n),
                    Vec::with_capacity(n),
                )
            },
            |(batch, buf, weights), chunk| {
                let mut rng = chunk_rng(seed, Stream::Spot, chunk);
                let mut counts = FateCounts::default();
                let start = chunk * CHUNK_RAYS;
                let end = (start + CHUNK_RAYS).min(rays);
                let mut hits = Vec::with_capacity((end - start) as usize);
                // Sample the chunk's directions, then trace them as one batch (the
                // vectorised chain where the rig allows it; the same fates bit for bit).
                buf.clear();
                weights.clear();
                // `u_leaf` increases with `i` (stratified), so each search starts at the
                // previous sample's leaf.
                let mut leaf = 0;
                for i in start..end {
                    let u_leaf = (i as f64 + rng.random::<f64>()) * inv_n;
                    let u = Vec2::new(rng.random::<f64>(), rng.random::<f64>());
                    let (dir, w) = region.sample_from(&mut leaf, u_leaf, u);
                    buf.push(&Ray::new(point, dir));
                    weights.push(w * inv_n);
                }
                batch.trace(buf, |k, fate, hit, throughput| {
                    let weight = weights[k];
                    counts.add(fate, weight * throughput);
                    if let Some(hit) = hit {
                        hits.push(SpotHit {
                            pixel: hit.pixel,
                            weight: weight * throughput,
                            class: fate.class(),
                        });
                    }
                });
                (counts, hits)
            },
        )
        .collect();
    let mut counts = FateCounts::default();
    for (c, _) in &chunks {
        counts.merge(c);
    }
    let hits = concat_in_order(&chunks);
    SpotTrace {
        point_system: point,
        rays_traced: rays,
        probe_rays: region.probe_rays,
        region_solid_angle_sr: region.solid_angle_sr,
        region_leaves: region.leaves.len(),
        region_max_weight_sr: region.max_weight(),
        counts,
        hits,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `sample_from` picks the leaf the bisection of the whole CDF picks (the first whose
    /// cumulative weight exceeds the target), for non-decreasing targets that stay in a leaf
    /// for many samples or skip many leaves, for targets that go back, and for runs of
    /// zero-weight leaves (equal CDF entries) and the CDF's ends.
    /// A uniform cone of half-angle `t` about the chart's axis is one leaf, the square
    /// `[-tan t, tan t]^2`, so every weight is `(2 tan t)^2 J(p)`: the largest is at the
    /// centre, where `J = 1` (closed form), and no sample exceeds it.
    #[test]
    fn the_largest_weight_is_the_leafs_at_its_point_nearest_the_axis() {
        use rand::{RngExt, SeedableRng};
        let t: f64 = 0.1;
        let region = ImportanceRegion::uniform_cone(&Vec3::zeros(), &Vec3::z(), t);
        let closed = (2.0 * t.tan()).powi(2);
        assert!((region.max_weight() - closed).abs() <= 1e-12 * closed);
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let mut largest: f64 = 0.0;
        for _ in 0..100_000 {
            let u = Vec2::new(rng.random::<f64>(), rng.random::<f64>());
            let (_, w) = region.sample(rng.random::<f64>(), u);
            assert!(w <= region.max_weight() * (1.0 + 1e-12));
            largest = largest.max(w);
        }
        // 1e5 uniform points of the square: one lies within 0.01 tan t of the centre with
        // probability 1 - (1 - pi 1e-4 / 4)^1e5 > 0.9996, where J > 1 - 1.5e-6.
        assert!(largest >= closed * (1.0 - 1e-5), "{largest} vs {closed}");
    }

    #[test]
    fn the_hinted_leaf_search_is_the_bisection() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
        for case in 0..300 {
            let n_leaves = 1 + (case % 40) * (1 + case / 40);
            let leaves: Vec<Leaf> = (0..n_leaves)
                .map(|_| Leaf {
                    chart: 0,
                    x0: 0.0,
                    y0: 0.0,
                    x1: 1.0,
                    y1: 1.0,
                    solid_angle_sr: if rng.random::<f64>() < 0.2 {
                        0.0
                    } else {
                        rng.random::<f64>()
                    },
                    depth: 0,
                    mixed: false,
                    importance: 1.0,
                })
                .collect();
            let mut region = ImportanceRegion::uniform_cone(&Vec3::zeros(), &Vec3::z(), 0.1);
            region.cdf = leaves
                .iter()
                .scan(0.0, |total, l| {
                    *total += l.solid_angle_sr * l.importance;
                    Some(*total)
                })
                .collect();
            region.importance_total = *region.cdf.last().unwrap();
            region.leaves = leaves;
            let samples = 1 + case * 7 % 500;
            let mut u_leaf: Vec<f64> = (0..samples)
                .map(|i| (i as f64 + rng.random::<f64>()) / samples as f64)
                .collect();
            // Targets on CDF entries, the ends, and a few that go back.
            if region.importance_total > 0.0 {
                u_leaf.extend(region.cdf.iter().map(|c| c / region.importance_total));
            }
            u_leaf.extend([0.0, 1.0, 0.5, 0.0, 0.999_999]);
            let mut leaf = 0;
            for &u in &u_leaf {
                let target = u * region.importance_total;
                let want = region
                    .cdf
                    .partition_point(|&c| c <= target)
                    .min(region.leaves.len() - 1);
                region.sample_from(&mut leaf, u, Vec2::new(0.5, 0.5));
                assert_eq!(leaf, want, "case {case}, u_leaf {u}");
            }
        }
    }

    /// `concat_in_order` is the serial concatenation, whatever the chunk lengths (empty
    /// chunks first, between and last; chunks longer and shorter than a job) and threads.
    #[test]
    fn hits_are_concatenated_in_chunk_order() {
        let lengths = [
            0,
            3,
            0,
            0,
            2 * CHUNK_RAYS as usize + 5,
            1,
            0,
            CHUNK_RAYS as usize,
            7,
            0,
        ];
        let mut next = 0.0;
        let chunks: Vec<(FateCounts, Vec<SpotHit>)> = lengths
            .iter()
            .map(|&n| {
                let hits = (0..n)
                    .map(|j| {
                        next += 1.0;
                        SpotHit {
                            pixel: Vec2::new(next, j as f64),
                            weight: 1.0,
                            class: PathClass::Direct,
                        }
                    })
                    .collect();
                (FateCounts::default(), hits)
            })
            .collect();
        let serial: Vec<SpotHit> = chunks.iter().flat_map(|(_, h)| h.iter().copied()).collect();
        assert_eq!(serial.len(), lengths.iter().sum::<usize>());
        for threads in 1..=3 {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            assert!(
                pool.install(|| concat_in_order(&chunks)) == serial,
                "{threads} threads"
            );
        }
        assert!(concat_in_order(&[]).is_empty());
    }
}
