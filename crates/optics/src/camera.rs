//! The camera: thin lens, aperture stop, sensor and their axial placement
//! (docs/physics.md#camera). Forward, it decides whether an object-space ray reaches the
//! sensor and where; backward, it turns a sensor point and a stop sample into the
//! object-space ray that leaves the lens toward the world.

use crate::lens::ThinLens;
use crate::math::{Ray, Vec2, Vec3};
use crate::sensor::Sensor;
use crate::stop::{ApertureStop, EntrancePupil};

/// Why an object-space ray does not reach the sensor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CameraReject {
    /// The ray never enters the camera: it travels away from the lens plane, or crosses it
    /// outside the lens without having passed the stop either.
    Missed,
    /// Stopped by the aperture stop (or a degenerate stop geometry; see `pupil_ray`).
    Stop,
    /// Passed the stop but not the lens clear aperture (vignetting by the lens rim).
    LensRim,
    /// Refracted by the lens but landed on the sensor plane outside the pixel grid.
    OffSensor,
}

/// Where an accepted ray lands.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorHit {
    /// Pixel position (BRIEF pixel coordinates, fractional).
    pub pixel: Vec2,
    /// Sensor-plane point in the camera frame (mm).
    pub sensor_mm: Vec2,
    /// Lens-plane crossing point in the camera frame (mm).
    pub lens_point_mm: Vec2,
}

/// A constraint every object-space ray that reaches the sensor satisfies, for importance
/// sampling: the ray's line crosses the plane `z_system` within `radius` of the axis, or its
/// object-space slope is within `radius` (a pupil at infinity).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PupilConstraint {
    Plane {
        z_system: f64,
        radius_mm: f64,
    },
    Slope {
        radius: f64,
    },
    /// The landing point on the sensor plane (camera frame, mm, relative to `center_mm`)
    /// within `radius_mm`: the disk circumscribing the pixel grid.
    Sensor {
        lens_z_system: f64,
        focal_length_mm: f64,
        distance_mm: f64,
        center_mm: Vec2,
        radius_mm: f64,
    },
}

impl PupilConstraint {
    /// The 2-D coordinate this constraint bounds, for a ray travelling toward the camera
    /// (`d_z < 0`); `None` when the ray runs parallel to the plane.
    #[inline]
    pub fn coordinate(&self, ray: &Ray) -> Option<Vec2> {
        match *self {
            PupilConstraint::Plane { z_system, .. } => {
                if ray.dir.z == 0.0 {
                    return None;
                }
                let t = (z_system - ray.origin.z) / ray.dir.z;
                Some(Vec2::new(
                    ray.origin.x + t * ray.dir.x,
                    ray.origin.y + t * ray.dir.y,
                ))
            }
            PupilConstraint::Slope { .. } => {
                if ray.dir.z >= 0.0 {
                    return None;
                }
                Some(Vec2::new(ray.dir.x, ray.dir.y) / -ray.dir.z)
            }
            PupilConstraint::Sensor {
                lens_z_system,
                focal_length_mm,
                distance_mm,
                center_mm,
                ..
            } => {
                if ray.dir.z >= 0.0 {
                    return None;
                }
                let t = (lens_z_system - ray.origin.z) / ray.dir.z;
                let p = Vec2::new(ray.origin.x + t * ray.dir.x, ray.origin.y + t * ray.dir.y);
                let u = Vec2::new(ray.dir.x, ray.dir.y) / -ray.dir.z;
                // docs/physics.md#thin-lens: S = (1 - s_i/f) P + s_i u.
                Some(p * (1.0 - distance_mm / focal_length_mm) + u * distance_mm - center_mm)
            }
        }
    }

    pub fn radius(&self) -> f64 {
        match *self {
            PupilConstraint::Plane { radius_mm, .. } => radius_mm,
            PupilConstraint::Slope { radius } => radius,
            PupilConstraint::Sensor { radius_mm, .. } => radius_mm,
        }
    }
}

/// Lens, stop and sensor on one optical axis, the system-frame z axis.
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    pub lens: ThinLens,
    pub stop: ApertureStop,
    pub sensor: Sensor,
    /// z of the lens centre in the system frame: `-lens_center_from_viewpoint_mm`.
    pub lens_z_system: f64,
    pupil: EntrancePupil,
}

/// Where a camera's stop is, with the constants of its backward closed forms
/// ([`Camera::stop_placement`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum StopPlacement {
    /// In the lens plane.
    AtLens,
    /// Between lens and sensor, `depth` behind the lens; `gap = s_i - depth`.
    Behind { depth: f64, gap: f64 },
    /// `z_s` in front of the lens: `m = 1 - s_i / f`, `den = z_s m + s_i`.
    Front { z_s: f64, m: f64, den: f64 },
    /// In the sensor plane or imaged onto it: every ray through a sensor point crosses one
    /// stop point, so no stop point can be chosen (`CameraReject::Stop`).
    Conjugate,
}

/// The lens-plane crossing and slopes of one ray through the camera (camera frame).
#[derive(Clone, Copy, Debug)]
struct LensCrossing {
    p: Vec2,
    u_object: Vec2,
    u_image: Vec2,
}

impl Camera {
    pub fn new(
        lens: ThinLens,
        stop: ApertureStop,
        sensor: Sensor,
        lens_center_from_viewpoint_mm: f64,
    ) -> Self {
        let pupil = stop.entrance_pupil(&lens);
        Self {
            lens,
            stop,
            sensor,
            lens_z_system: -lens_center_from_viewpoint_mm,
            pupil,
        }
    }

    #[inline]
    pub fn to_camera(&self, p_system: &Vec3) -> Vec3 {
        Vec3::new(p_system.x, p_system.y, p_system.z - self.lens_z_system)
    }

    #[inline]
    pub fn to_system(&self, p_camera: &Vec3) -> Vec3 {
        Vec3::new(p_camera.x, p_camera.y, p_camera.z + self.lens_z_system)
    }

    pub fn entrance_pupil(&self) -> EntrancePupil {
        self.pupil
    }

    /// Centre of the entrance pupil in the system frame (the effective viewpoint), `None` for
    /// a pupil at infinity (orthographic camera).
    pub fn viewpoint_system(&self) -> Option<Vec3> {
        match self.pupil {
            EntrancePupil::Finite { z_mm, .. } => {
                Some(Vec3::new(0.0, 0.0, self.lens_z_system + z_mm))
            }
            EntrancePupil::AtInfinity { .. } => None,
        }
    }

    /// Three constraints every accepted object-space ray satisfies: the entrance pupil, the
    /// lens clear aperture, and the disk circumscribing the pixel grid on the sensor plane.
    pub fn pupil_constraints(&self) -> [PupilConstraint; 3] {
        let pupil = match self.pupil {
            EntrancePupil::Finite { z_mm, radius_mm } => PupilConstraint::Plane {
                z_system: self.lens_z_system + z_mm,
                radius_mm,
            },
            EntrancePupil::AtInfinity { slope_radius } => PupilConstraint::Slope {
                radius: slope_radius,
            },
        };
        let lens = PupilConstraint::Plane {
            z_system: self.lens_z_system,
            radius_mm: self.lens.clear_radius_mm,
        };
        [pupil, lens, self.sensor_constraint()]
    }

    fn sensor_constraint(&self) -> PupilConstraint {
        let sensor = &self.sensor;
        let grid_centre = Vec2::new(
            (sensor.width_px as f64 - 1.0) / 2.0,
            (sensor.height_px as f64 - 1.0) / 2.0,
        );
        PupilConstraint::Sensor {
            lens_z_system: self.lens_z_system,
            focal_length_mm: self.lens.focal_length_mm,
            distance_mm: sensor.distance_mm,
            center_mm: sensor.pixel_to_sensor(grid_centre),
            radius_mm: 0.5 * sensor.size_mm().norm(),
        }
    }

    /// Object distance (from the lens plane, mm) that is in focus on the sensor; infinite
    /// when the sensor sits at the back focal plane.
    pub fn focused_object_distance_mm(&self) -> f64 {
        if self.sensor.distance_mm == self.lens.focal_length_mm {
            return f64::INFINITY;
        }
        self.lens.object_distance(self.sensor.distance_mm)
    }

    /// Forward: an object-space ray (system frame) travelling toward the camera. Returns the
    /// sensor hit (on the pixel grid) or the reason it is rejected. The stop blocks only rays that cross its
    /// plane (a ray starting between a front stop and the lens is not tested against it).
    /// Image-space occlusion (inside the barrel, between lens and sensor) is not modelled.
    pub fn accept(&self, ray: &Ray) -> Result<SensorHit, CameraReject> {
        let o = self.to_camera(&ray.origin);
        let d = ray.dir;
        if d.z >= 0.0 || o.z <= 0.0 {
            return Err(CameraReject::Missed);
        }
        // One division for the crossing and both slopes, `t = o_z / (-d_z)` and
        // `u = d_xy / (-d_z)` as products with its reciprocal (as the vectorised chain
        // `crate::packet` does, bit for bit; docs/physics.md#camera, "Arithmetic").
        let inv_neg_dz = 1.0 / -d.z;
        let t = o.z * inv_neg_dz;
        let p = Vec2::new(o.x + t * d.x, o.y + t * d.y);
        let u = Vec2::new(d.x * inv_neg_dz, d.y * inv_neg_dz);
        let a = self.stop.radius_mm;
        let z_s = self.stop.z_mm;
        // Stops at or in front of the lens act before it.
        let passes_front_stop = if z_s > 0.0 {
            o.z <= z_s || (p - u * z_s).norm_squared() <= a * a
        } else if z_s == 0.0 {
            p.norm_squared() <= a * a
        } else {
            true
        };
        let r_lens = self.lens.clear_radius_mm;
        if p.norm_squared() > r_lens * r_lens {
            return Err(if z_s > 0.0 && passes_front_stop {
                CameraReject::LensRim
            } else {
                CameraReject::Missed
            });
        }
        if !passes_front_stop {
            return Err(CameraReject::Stop);
        }
        let u_img = self.lens.refract_slope(p, u);
        if z_s < 0.0 {
            let x = p + u_img * (-z_s);
            if x.norm_squared() > a * a {
                return Err(CameraReject::Stop);
            }
        }
        let s = p + u_img * self.sensor.distance_mm;
        let pixel = self.sensor.sensor_to_pixel(s);
        if !self.sensor.contains_pixel(pixel) {
            return Err(CameraReject::OffSensor);
        }
        Ok(SensorHit {
            pixel,
            sensor_mm: s,
            lens_point_mm: p,
        })
    }

    /// Where the stop is, with the constants of the backward closed forms
    /// (docs/physics.md#backward-rays): the case analysis of `crossing_through_stop`, shared
    /// with the packet kernel (`packet::ConeChain`), which keeps it per rig.
    pub(crate) fn stop_placement(&self) -> StopPlacement {
        let f = self.lens.focal_length_mm;
        let s_i = self.sensor.distance_mm;
        let z_s = self.stop.z_mm;
        if z_s == 0.0 {
            return StopPlacement::AtLens;
        }
        if z_s < 0.0 {
            let depth = -z_s;
            let gap = s_i - depth;
            if gap.abs() < 1e-12 * s_i {
                // The stop is in the sensor plane: every ray to S crosses it at S.
                return StopPlacement::Conjugate;
            }
            return StopPlacement::Behind { depth, gap };
        }
        let m = 1.0 - s_i / f;
        let den = z_s * m + s_i;
        if den.abs() < 1e-12 * s_i {
            // The stop is conjugate to the sensor: every ray through S crosses one stop point.
            return StopPlacement::Conjugate;
        }
        StopPlacement::Front { z_s, m, den }
    }

    /// Lens crossing of the ray from sensor point `s` through the stop point `q_stop` (mm,
    /// on the stop plane, camera frame). Closed forms of docs/physics.md#backward-rays.
    fn crossing_through_stop(&self, s: Vec2, q_stop: Vec2) -> Option<LensCrossing> {
        match self.stop_placement() {
            StopPlacement::AtLens => {
                let p = q_stop;
                let u_image = (s - p) / self.sensor.distance_mm;
                Some(LensCrossing {
                    p,
                    u_object: self.lens.unrefract_slope(p, u_image),
                    u_image,
                })
            }
            StopPlacement::Behind { depth, gap } => {
                // Stop between lens and sensor at depth d: the image-space line through S
                // and Q.
                let u_image = (s - q_stop) / gap;
                let p = q_stop - u_image * depth;
                Some(LensCrossing {
                    p,
                    u_object: self.lens.unrefract_slope(p, u_image),
                    u_image,
                })
            }
            StopPlacement::Front { z_s, m, den } => {
                // Stop in front: solve Q = P - z_s u and S = P (1 - s_i/f) + s_i u for P and u.
                let u_object = (s - q_stop * m) / den;
                let p = q_stop + u_object * z_s;
                Some(LensCrossing {
                    p,
                    u_object,
                    u_image: self.lens.refract_slope(p, u_object),
                })
            }
            StopPlacement::Conjugate => None,
        }
    }

    /// Backward: the object-space ray (system frame, unit direction, origin on the lens
    /// plane) from the sensor point of `pixel` through the stop point `stop_unit * a`, where
    /// `stop_unit` lies in the unit disk. Sampling `stop_unit` uniformly over the disk samples
    /// the entrance pupil uniformly over its area (the pupil is the stop's image under one
    /// magnification).
    pub fn pupil_ray(&self, pixel: Vec2, stop_unit: Vec2) -> Result<Ray, CameraReject> {
        let s = self.sensor.pixel_to_sensor(pixel);
        self.pupil_ray_from_sensor(s, stop_unit)
    }

    /// As [`Self::pupil_ray`], from a sensor-plane point (camera frame, mm).
    pub fn pupil_ray_from_sensor(&self, s_mm: Vec2, stop_unit: Vec2) -> Result<Ray, CameraReject> {
        let crossing = self
            .crossing_through_stop(s_mm, stop_unit * self.stop.radius_mm)
            .ok_or(CameraReject::Stop)?;
        let r_lens = self.lens.clear_radius_mm;
        if crossing.p.norm_squared() > r_lens * r_lens {
            return Err(CameraReject::LensRim);
        }
        let dir = Vec3::new(-crossing.u_object.x, -crossing.u_object.y, 1.0).normalize();
        Ok(Ray::new(
            Vec3::new(crossing.p.x, crossing.p.y, self.lens_z_system),
            dir,
        ))
    }

    /// The chief ray of a pixel: through the centre of the stop (and of the entrance pupil).
    pub fn chief_ray(&self, pixel: Vec2) -> Result<Ray, CameraReject> {
        self.pupil_ray(pixel, Vec2::zeros())
    }

    /// The pixel's ray through the lens centre C (pinhole #1 of the paper's Figure 4):
    /// origin C, direction `((x - c_x) p_x, (y - c_y) p_y, s_i)`, normalised.
    pub fn pinhole_ray_c(&self, pixel: Vec2) -> Ray {
        let o = self.sensor.image_offset_mm(pixel);
        Ray::new(
            Vec3::new(0.0, 0.0, self.lens_z_system),
            Vec3::new(o.x, o.y, self.sensor.distance_mm).normalize(),
        )
    }

    /// The pixel's ray through the front focal point F (pinhole #2 of the paper's Figure 4):
    /// the object-space ray through F that the lens turns parallel to the axis at the
    /// pixel's sensor height; origin F, direction `((x - c_x) p_x, (y - c_y) p_y, f)`.
    pub fn pinhole_ray_f(&self, pixel: Vec2) -> Ray {
        let o = self.sensor.image_offset_mm(pixel);
        let f = self.lens.focal_length_mm;
        Ray::new(
            Vec3::new(0.0, 0.0, self.lens_z_system + f),
            Vec3::new(o.x, o.y, f).normalize(),
        )
    }

    /// Pinhole projection through the lens centre C onto the sensor (pixel), for a point in
    /// front of the lens: `S = -s_i O_xy / O_z` (camera frame).
    pub fn project_c(&self, p_system: &Vec3) -> Option<Vec2> {
        let o = self.to_camera(p_system);
        if o.z <= 0.0 {
            return None;
        }
        let s = Vec2::new(o.x, o.y) * (-self.sensor.distance_mm / o.z);
        Some(self.sensor.sensor_to_pixel(s))
    }

    /// Projection through the front focal point F: the ray from the point through F leaves
    /// the lens parallel to the axis, at `S = -f O_xy / (O_z - f)` (paper's Figure 4, ray 1).
    pub fn project_f(&self, p_system: &Vec3) -> Option<Vec2> {
        let o = self.to_camera(p_system);
        let f = self.lens.focal_length_mm;
        if o.z <= 0.0 || (o.z - f).abs() < 1e-12 * f {
            return None;
        }
        let s = Vec2::new(o.x, o.y) * (-f / (o.z - f));
        Some(self.sensor.sensor_to_pixel(s))
    }

    /// Paraxial working f-number `1 / (2 |u'|)` of the marginal ray to the on-axis sensor
    /// point, traced through the stop rim (so it covers every stop position).
    pub fn working_f_number(&self) -> f64 {
        match self.crossing_through_stop(Vec2::zeros(), Vec2::new(self.stop.radius_mm, 0.0)) {
            Some(c) if c.u_image.norm() > 0.0 => 1.0 / (2.0 * c.u_image.norm()),
            _ => f64::INFINITY,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn camera(stop_z: f64, s_i: f64) -> Camera {
        let lens = ThinLens::new(6.0, 2.5);
        let sensor = Sensor {
            width_px: 768,
            height_px: 493,
            pitch_x_mm: 0.011,
            pitch_y_mm: 0.013,
            distance_mm: s_i,
            principal_point_px: Sensor::default_principal_point(768, 493),
        };
        Camera::new(
            lens,
            ApertureStop {
                radius_mm: 6.0 / 22.0,
                z_mm: stop_z,
            },
            sensor,
            6.0,
        )
    }

    #[test]
    fn backward_then_forward_returns_to_the_pixel() {
        for stop_z in [0.0, 6.0, 3.0, -6.0, -3.0] {
            let cam = camera(stop_z, 10.68);
            let pixel = Vec2::new(480.3, 200.7);
            for q in [Vec2::zeros(), Vec2::new(0.7, -0.3), Vec2::new(-0.1, 0.9)] {
                let ray = cam.pupil_ray(pixel, q).unwrap();
                // Reverse the ray: start it in front of the lens and send it back.
                let start = ray.at(20.0);
                let back = Ray::new(start, -ray.dir);
                let hit = cam.accept(&back).unwrap();
                assert_relative_eq!(hit.pixel, pixel, epsilon = 1e-9);
            }
        }
    }

    #[test]
    fn in_focus_point_images_to_one_sensor_point() {
        let cam = camera(0.0, 10.68);
        let s_o = cam.focused_object_distance_mm();
        let o_camera = Vec3::new(1.3, -0.8, s_o);
        let o_system = cam.to_system(&o_camera);
        let mut first = None;
        for i in 0..50 {
            let ang = i as f64 * 0.37;
            let r = 0.25 * (i as f64 / 50.0).sqrt();
            let target = Vec3::new(r * ang.cos(), r * ang.sin(), cam.lens_z_system);
            let ray = Ray::new(o_system, target - o_system);
            let hit = cam.accept(&ray).unwrap();
            let first_pixel = *first.get_or_insert(hit.pixel);
            assert_relative_eq!(hit.pixel, first_pixel, epsilon = 1e-9);
        }
        // And the image point is the C and F pinhole projection of the object point.
        assert_relative_eq!(
            cam.project_c(&o_system).unwrap(),
            first.unwrap(),
            epsilon = 1e-9
        );
        assert_relative_eq!(
            cam.project_f(&o_system).unwrap(),
            first.unwrap(),
            epsilon = 1e-9
        );
    }

    #[test]
    fn working_f_number_of_stop_at_lens() {
        let cam = camera(0.0, 10.68);
        assert_relative_eq!(
            cam.working_f_number(),
            10.68 / (2.0 * 6.0 / 22.0),
            epsilon = 1e-12
        );
    }

    #[test]
    fn stop_at_front_focal_plane_is_image_telecentric() {
        let cam = camera(6.0, 10.68);
        let ray = cam.chief_ray(Vec2::new(300.0, 200.0)).unwrap();
        // The chief ray passes through F, the pupil centre.
        let f_point = Vec3::new(0.0, 0.0, cam.lens_z_system + 6.0);
        let to_f = f_point - ray.origin;
        assert!(to_f.cross(&ray.dir).norm() < 1e-12);
    }
}
