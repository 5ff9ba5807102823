//! Rigs built directly from optics types (the trace crate does not know scene files).
#![allow(dead_code)]

use katoptra_optics::mirror::{Cone, MeshMirror, MeshNormals, PlaneMirror, Quadric, QuadricKind};
use katoptra_optics::{
    ApertureStop, Camera, Mirror, MirrorGeometry, MirrorShape, Rig, Sensor, ThinLens,
};
use nalgebra::Isometry3;

pub fn xc77(distance_mm: f64) -> Sensor {
    Sensor {
        width_px: 768,
        height_px: 493,
        pitch_x_mm: 0.011,
        pitch_y_mm: 0.013,
        distance_mm,
        principal_point_px: Sensor::default_principal_point(768, 493),
    }
}

/// The paper's prototype: f = 6 mm, stop at `stop_z` (camera frame) with f-number `n`, lens
/// centre `lens_from_tip` mm below the tip, cone 106.6 deg, 40 mm high.
pub fn prototype(lens_from_tip: f64, f_number: f64, stop_z: f64, sensor_distance: f64) -> Rig {
    let lens = ThinLens::new(6.0, 2.5);
    let stop = ApertureStop {
        radius_mm: 6.0 / (2.0 * f_number),
        z_mm: stop_z,
    };
    let camera = Camera::new(lens, stop, xc77(sensor_distance), lens_from_tip);
    let cone = MirrorShape::Cone(Cone::new(106.6_f64.to_radians(), 40.0, 0.0));
    Rig {
        camera,
        mirror: Mirror::new(MirrorGeometry::Analytic(cone), 1.0, Isometry3::identity()),
        occluders: vec![],
    }
}

/// Sensor distance that focuses an object at `s_o` mm from a 6 mm lens.
pub fn focus(s_o: f64) -> f64 {
    s_o * 6.0 / (s_o - 6.0)
}

pub fn mesh_cone(rig: &Rig, az: u32, mer: u32) -> Rig {
    let shape = rig.mirror.reference_shape().unwrap().clone();
    let soup = shape.tessellate(az, mer);
    let mesh = MeshMirror::new(soup, MeshNormals::Interpolated, false).unwrap();
    Rig {
        camera: rig.camera.clone(),
        mirror: Mirror::new(
            MirrorGeometry::Mesh {
                mesh: std::sync::Arc::new(mesh),
                reference: Some(shape),
            },
            1.0,
            Isometry3::identity(),
        ),
        occluders: rig.occluders.clone(),
    }
}

pub fn plane_rig(distance: f64, f_number: f64, sensor_distance: f64, lens_from_origin: f64) -> Rig {
    let lens = ThinLens::new(6.0, 2.5);
    let stop = ApertureStop {
        radius_mm: 6.0 / (2.0 * f_number),
        z_mm: 0.0,
    };
    let camera = Camera::new(lens, stop, xc77(sensor_distance), lens_from_origin);
    let plane = MirrorShape::Plane(PlaneMirror {
        distance,
        radius: 100.0,
    });
    Rig {
        camera,
        mirror: Mirror::new(MirrorGeometry::Analytic(plane), 1.0, Isometry3::identity()),
        occluders: vec![],
    }
}

pub fn paraboloid_orthographic(focal_length_mirror: f64, rim: f64) -> Rig {
    // Telecentric camera: stop at the back focal plane of a 50 mm lens.
    let lens = ThinLens::new(50.0, 30.0);
    let stop = ApertureStop {
        radius_mm: 2.0,
        z_mm: -50.0,
    };
    let camera = Camera::new(lens, stop, xc77(60.0), 200.0);
    let shape = MirrorShape::Quadric(Quadric::new(
        QuadricKind::Paraboloid {
            focal_length: focal_length_mirror,
        },
        rim,
    ));
    Rig {
        camera,
        mirror: Mirror::new(MirrorGeometry::Analytic(shape), 1.0, Isometry3::identity()),
        occluders: vec![],
    }
}

/// A small cone rig where brute-force uniform sampling is affordable: cone 106.6 deg and
/// `height` mm, a fast 6 mm lens (stop radius 2.4 mm at the lens, clear radius 3 mm)
/// `lens_from_tip` mm below the tip, focused at `focus_mm` from the lens.
pub fn small_cone(height: f64, lens_from_tip: f64, focus_mm: f64) -> Rig {
    let lens = ThinLens::new(6.0, 3.0);
    let stop = ApertureStop {
        radius_mm: 2.4,
        z_mm: 0.0,
    };
    let camera = Camera::new(lens, stop, xc77(focus(focus_mm)), lens_from_tip);
    let cone = MirrorShape::Cone(Cone::new(106.6_f64.to_radians(), height, 0.0));
    Rig {
        camera,
        mirror: Mirror::new(MirrorGeometry::Analytic(cone), 1.0, Isometry3::identity()),
        occluders: vec![],
    }
}

/// Weighted sample moments of one class of hits, with the standard errors of the
/// estimates (delta method for the ratio estimators; Cochran, *Sampling Techniques*, 3rd
/// ed., sec. 6.4): `(solid angle, se, centroid, se, second moment about centroid, se)`.
pub struct Moments {
    pub solid_angle: f64,
    pub solid_angle_se: f64,
    pub centroid: [f64; 2],
    pub centroid_se: [f64; 2],
    pub var: f64,
    pub var_se: f64,
    pub rays: usize,
}

pub fn moments(
    hits: &[katoptra_trace::SpotHit],
    class: katoptra_trace::PathClass,
    n_samples: u64,
) -> Moments {
    let h: Vec<_> = hits.iter().filter(|h| h.class == class).collect();
    let n = n_samples as f64;
    let sw: f64 = h.iter().map(|h| h.weight).sum();
    let sw2: f64 = h.iter().map(|h| h.weight * h.weight).sum();
    let solid_angle_se = (sw2 - sw * sw / n).max(0.0).sqrt();
    let cx = h.iter().map(|h| h.weight * h.pixel.x).sum::<f64>() / sw;
    let cy = h.iter().map(|h| h.weight * h.pixel.y).sum::<f64>() / sw;
    let vx = h
        .iter()
        .map(|h| (h.weight * (h.pixel.x - cx)).powi(2))
        .sum::<f64>()
        / (sw * sw);
    let vy = h
        .iter()
        .map(|h| (h.weight * (h.pixel.y - cy)).powi(2))
        .sum::<f64>()
        / (sw * sw);
    let d2 = |h: &katoptra_trace::SpotHit| (h.pixel.x - cx).powi(2) + (h.pixel.y - cy).powi(2);
    let var = h.iter().map(|h| h.weight * d2(h)).sum::<f64>() / sw;
    let var_v = h
        .iter()
        .map(|h| (h.weight * (d2(h) - var)).powi(2))
        .sum::<f64>()
        / (sw * sw);
    Moments {
        solid_angle: sw,
        solid_angle_se,
        centroid: [cx, cy],
        centroid_se: [vx.sqrt(), vy.sqrt()],
        var,
        var_se: var_v.sqrt(),
        rays: h.len(),
    }
}

/// The Figure 3 scene's kind of world: a graticule environment (10 x 5 deg, 0.3 deg lines)
/// and a half-cylinder of radius 1000 mm from z = -470 to 180 mm over azimuths -90..90 deg,
/// with `stripes` on it.
pub fn stripes_world(stripes: katoptra_optics::world::Stripes) -> katoptra_optics::world::World {
    use katoptra_optics::world::{Pattern, World, WorldObject};
    World {
        environment: Some(Pattern::Graticule {
            spacing: [10.0, 5.0],
            line_width: 0.3,
            line: [0.8; 3],
            background: [0.05; 3],
        }),
        objects: vec![
            WorldObject::cylinder_arc(
                "stripes",
                1000.0,
                -470.0,
                180.0,
                [-90.0, 90.0],
                Pattern::Stripes(stripes),
            )
            .expect("a valid half-cylinder"),
        ],
    }
}
