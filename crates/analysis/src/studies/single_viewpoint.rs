//! Study 1: single viewpoint (claim 1).
//!
//! (a) World points along rays from the nominal viewpoint (0.2 m to 100 m) at several
//! elevations, each with the camera focused vertically on it (on the point's virtual image in
//! the cone's tangent plane): if the rig has a single viewpoint their images coincide. The
//! spread of the direct centroids is measured for the Figure 2 rig, the Figure 3 rig, Figure 3
//! with the stop at F, and a sweep of pupil offsets.
//! (b) The effective viewpoint: for a grid of pixels, the world-side rays (the chief rays, and
//! bundles over the pupil), their least-squares point and the RMS distance of the rays from it
//! (`crate::viewpoint::fit_lines`).
//! (c) The viewpoint locus: for each image azimuth, the least-squares point of the chief rays
//! of the pixels along that radial line; compared with the circle of virtual viewpoints of an
//! offset pupil (radius `e sin 2b` at `z = -e cos 2b`, docs/physics.md#cone).

use super::{Case, Settings, StudyError, cone_virtual_image, direct_spot, focus_on};
use crate::studies::focus::{UNBOUNDED_PAD_PX, unbounded};
use crate::studies::ghosts::pixel_at_radius;
use crate::viewpoint::{ViewpointFit, WeightedLine, fit_lines};
use katoptra_optics::math::direction_from_az_el;
use katoptra_optics::sampling::concentric_disk;
use katoptra_optics::{EntrancePupil, MirrorShape, Rig, Vec2, Vec3};
use katoptra_trace::path::{PathEnd, backward_path};
use rayon::prelude::*;
use serde::Serialize;

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AlongRayPoint {
    pub distance_mm: f64,
    pub centroid_px: Option<[f64; 2]>,
    /// Monte Carlo standard error of the centroid (px, the larger axis).
    pub centroid_se_px: Option<f64>,
    pub rms_px: Option<f64>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AlongRay {
    pub case: String,
    pub azimuth_deg: f64,
    pub elevation_deg: f64,
    pub points: Vec<AlongRayPoint>,
    /// Largest distance between two of the centroids (px); null when a point has no image.
    pub centroid_spread_px: Option<f64>,
    /// Median spot RMS over the distances (px).
    pub median_rms_px: Option<f64>,
    /// The spread pure Monte Carlo noise would give: `2 sqrt(2)` times the largest centroid
    /// standard error (a two-point distance at two standard errors per axis).
    pub noise_floor_px: Option<f64>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ViewpointRow {
    pub case: String,
    /// Pupil centre below the tip (mm); null at infinity.
    pub pupil_offset_mm: Option<f64>,
    /// Least-squares fit of the chief world rays of a 9 x 7 grid of pixels.
    pub chief: ViewpointFit,
    /// The same for pupil bundles (16 stratified stop samples per pixel).
    pub bundles: ViewpointFit,
    /// Predicted chief-ray locus for an offset pupil: the circle's radius and height (mm).
    pub circle_radius_mm: Option<f64>,
    pub circle_z_mm: Option<f64>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LocusPoint {
    pub image_azimuth_deg: f64,
    pub point_mm: [f64; 3],
    pub rms_mm: f64,
    /// The circle point predicted for this azimuth, and the distance to it (mm).
    pub predicted_mm: Option<[f64; 3]>,
    pub deviation_mm: Option<f64>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Locus {
    pub case: String,
    pub pupil_offset_mm: Option<f64>,
    pub points: Vec<LocusPoint>,
    pub max_deviation_mm: Option<f64>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SingleViewpointStudy {
    pub along_rays: Vec<AlongRay>,
    pub viewpoints: Vec<ViewpointRow>,
    pub loci: Vec<Locus>,
    pub spot_rays: u64,
}

fn pupil_offset(rig: &Rig) -> Option<f64> {
    rig.camera.viewpoint_system().map(|v| -v.z)
}

fn circle(rig: &Rig) -> Option<(f64, f64, f64)> {
    let Some(MirrorShape::Cone(cone)) = rig.mirror.reference_shape() else {
        return None;
    };
    let e = pupil_offset(rig)?;
    let b2 = 2.0 * cone.half_angle;
    Some((e * b2.sin(), -e * b2.cos(), e))
}

/// The world-side line of a backward ray that reflects off the mirror.
fn world_line(rig: &Rig, pixel: Vec2, stop: Vec2) -> Option<WeightedLine> {
    let ray = rig.camera.pupil_ray(pixel, stop).ok()?;
    match backward_path(rig, ray) {
        PathEnd::Leaves {
            ray,
            reflections,
            throughput,
            ..
        } if reflections > 0 => Some(WeightedLine::new(ray.origin, ray.dir, throughput)),
        _ => None,
    }
}

/// Spots are measured on an unbounded sensor (the grid extended far beyond the chip, as in
/// the focus study) so that the chip's edge does not clip blurred spots and shift their
/// centroids.
pub fn along_ray(
    case: &Case,
    az: f64,
    el: f64,
    distances: &[f64],
    settings: &Settings,
    seed: u64,
) -> Result<AlongRay, StudyError> {
    let base = case.load()?;
    let mut points = Vec::new();
    for (k, &d) in distances.iter().enumerate() {
        let w = direction_from_az_el(az.to_radians(), el.to_radians()) * d;
        let image = cone_virtual_image(&base.rig, &w).unwrap_or(w);
        let rig = unbounded(
            &case
                .with(case.name.clone(), &[focus_on(&base.rig, &image)])
                .load()?
                .rig,
            UNBOUNDED_PAD_PX,
        );
        let s = direct_spot(
            &rig,
            &w,
            settings.spot_rays,
            seed ^ (k as u64 * 0x1000_0001),
        )
        .map(|mut s| {
            let pad = f64::from(UNBOUNDED_PAD_PX);
            s.centroid_px = [s.centroid_px[0] - pad, s.centroid_px[1] - pad];
            s
        });
        points.push(AlongRayPoint {
            distance_mm: d,
            centroid_px: s.as_ref().map(|s| s.centroid_px),
            centroid_se_px: s
                .as_ref()
                .map(|s| s.centroid_se_px[0].max(s.centroid_se_px[1])),
            rms_px: s.as_ref().map(|s| s.rms_px),
        });
    }
    let centroids: Option<Vec<[f64; 2]>> = points.iter().map(|p| p.centroid_px).collect();
    let spread = centroids.map(|c| {
        let mut m = 0.0f64;
        for a in &c {
            for b in &c {
                m = m.max(((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt());
            }
        }
        m
    });
    let noise_floor_px = points
        .iter()
        .filter_map(|p| p.centroid_se_px)
        .fold(None, |m: Option<f64>, s| Some(m.map_or(s, |m| m.max(s))))
        .map(|s| 2.0 * 2f64.sqrt() * s);
    let mut rms: Vec<f64> = points.iter().filter_map(|p| p.rms_px).collect();
    rms.sort_by(f64::total_cmp);
    Ok(AlongRay {
        case: case.name.clone(),
        azimuth_deg: az,
        elevation_deg: el,
        points,
        centroid_spread_px: spread,
        median_rms_px: (!rms.is_empty()).then(|| rms[rms.len() / 2]),
        noise_floor_px,
    })
}

pub fn viewpoint(case: &Case) -> Result<ViewpointRow, StudyError> {
    let scene = case.load()?;
    let rig = &scene.rig;
    let s = &rig.camera.sensor;
    let (w, h) = (s.width_px as f64, s.height_px as f64);
    let grid: Vec<Vec2> = (0..9)
        .flat_map(|i| {
            (0..7).map(move |j| {
                Vec2::new(
                    w * (i as f64 + 0.5) / 9.0 - 0.5,
                    h * (j as f64 + 0.5) / 7.0 - 0.5,
                )
            })
        })
        .collect();
    let chief: Vec<WeightedLine> = grid
        .iter()
        .filter_map(|&p| world_line(rig, p, Vec2::zeros()))
        .collect();
    let m = 4;
    let stops: Vec<Vec2> = (0..m * m)
        .map(|k| {
            concentric_disk(Vec2::new(
                ((k % m) as f64 + 0.5) / m as f64,
                ((k / m) as f64 + 0.5) / m as f64,
            ))
        })
        .collect();
    let bundles: Vec<WeightedLine> = grid
        .iter()
        .flat_map(|&p| {
            stops
                .iter()
                .filter_map(move |&q| world_line(rig, p, q))
                .collect::<Vec<_>>()
        })
        .collect();
    let c = circle(rig);
    Ok(ViewpointRow {
        case: case.name.clone(),
        pupil_offset_mm: pupil_offset(rig),
        chief: fit_lines(&chief),
        bundles: fit_lines(&bundles),
        circle_radius_mm: c.map(|c| c.0),
        circle_z_mm: c.map(|c| c.1),
    })
}

pub fn locus(case: &Case, settings: &Settings) -> Result<Locus, StudyError> {
    let scene = case.load()?;
    let rig = &scene.rig;
    let n_az = if settings.quick { 12 } else { 36 };
    let radii: Vec<f64> = (1..=8).map(|k| 0.35 * k as f64).collect();
    let c = circle(rig);
    let finite_pupil = matches!(rig.camera.entrance_pupil(), EntrancePupil::Finite { .. });
    let mut points = Vec::new();
    for k in 0..n_az {
        let az = std::f64::consts::TAU * k as f64 / n_az as f64;
        // Chief rays if they reflect; else (a pupil at the tip) a 4 x 4 pupil bundle.
        let mut lines: Vec<WeightedLine> = radii
            .iter()
            .filter_map(|&r| world_line(rig, pixel_at_radius(rig, r, az), Vec2::zeros()))
            .collect();
        if lines.len() < 2 {
            lines = radii
                .iter()
                .flat_map(|&r| {
                    let p = pixel_at_radius(rig, r, az);
                    (0..16).filter_map(move |q| {
                        world_line(
                            rig,
                            p,
                            concentric_disk(Vec2::new(
                                ((q % 4) as f64 + 0.5) / 4.0,
                                ((q / 4) as f64 + 0.5) / 4.0,
                            )),
                        )
                    })
                })
                .collect();
        }
        if let ViewpointFit::Point { fit, .. } = fit_lines(&lines) {
            // The chief rays of image azimuth az reflect at mirror azimuth az (meridional
            // plane); the virtual viewpoint is on the opposite side: azimuth az + 180 deg.
            let predicted = c
                .filter(|_| finite_pupil)
                .map(|(radius, z, _)| [-radius * az.cos(), -radius * az.sin(), z]);
            let p = Vec3::from(fit.point_mm);
            points.push(LocusPoint {
                image_azimuth_deg: az.to_degrees(),
                point_mm: fit.point_mm,
                rms_mm: fit.rms_mm,
                deviation_mm: predicted.map(|q| (p - Vec3::from(q)).norm()),
                predicted_mm: predicted,
            });
        }
    }
    let max_dev = points
        .iter()
        .filter_map(|p| p.deviation_mm)
        .fold(None, |m: Option<f64>, d| Some(m.map_or(d, |m| m.max(d))));
    Ok(Locus {
        case: case.name.clone(),
        pupil_offset_mm: pupil_offset(rig),
        points,
        max_deviation_mm: max_dev,
    })
}

/// `offsets`: the pupil offsets (lens centre below the tip, stop at the lens) swept on the
/// Figure 3 rig.
pub fn run(
    fig2: &Case,
    fig3: &Case,
    fig3_stop_at_f: &Case,
    settings: &Settings,
) -> Result<SingleViewpointStudy, StudyError> {
    let distances: &[f64] = if settings.quick {
        &[200.0, 1000.0, 100_000.0]
    } else {
        &[200.0, 500.0, 1000.0, 3000.0, 10_000.0, 100_000.0]
    };
    let elevations: &[f64] = if settings.quick {
        &[8.0]
    } else {
        &[2.0, 8.0, 14.0]
    };
    let offsets: &[f64] = if settings.quick {
        &[0.0, 2.0]
    } else {
        &[0.0, 0.25, 0.5, 1.0, 2.0, 4.0]
    };
    let mut cases = vec![fig2.clone(), fig3.clone(), fig3_stop_at_f.clone()];
    for &e in offsets {
        cases.push(fig3.with(
            format!("pupil {e} mm below the tip"),
            &[format!("camera.lens_center_from_viewpoint_mm={e}")],
        ));
    }
    // Every (case, elevation) at once, as `focus::run` does: the spots' setups and
    // statistics overlap; each has its own seed (numbered 1, 2, ... in case order), and the
    // results are collected in that order.
    let jobs: Vec<(&Case, f64)> = cases
        .iter()
        .flat_map(|case| elevations.iter().map(move |&el| (case, el)))
        .collect();
    let along_rays = jobs
        .par_iter()
        .enumerate()
        .map(|(i, &(case, el))| {
            along_ray(
                case,
                30.0,
                el,
                distances,
                settings,
                settings.seed_for(1, i as u64 + 1),
            )
        })
        .collect::<Result<Vec<_>, _>>()?;
    let viewpoints = cases
        .par_iter()
        .map(viewpoint)
        .collect::<Result<Vec<_>, _>>()?;
    let loci = cases
        .par_iter()
        .map(|c| locus(c, settings))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(SingleViewpointStudy {
        along_rays,
        viewpoints,
        loci,
        spot_rays: settings.spot_rays,
    })
}
