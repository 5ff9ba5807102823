//! The ideal thin lens of Gaussian optics (docs/physics.md#thin-lens).
//!
//! The lens lies in the plane `z = 0` of the camera frame; the object side is `z > 0`, the
//! image (sensor) side `z < 0`. A ray is described on the lens plane by its crossing point
//! `P` (mm) and its slope: in object space `u = d_xy / (-d_z)` for a direction `d`
//! travelling toward the lens; in image space `u' = d_xy / (-d_z)` likewise, so that a ray
//! at depth `-z` behind the lens is at `P + z u'`.

use crate::math::Vec2;

/// An ideal thin lens: focal length `f` (mm, > 0) and clear radius (mm, > 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThinLens {
    pub focal_length_mm: f64,
    pub clear_radius_mm: f64,
}

impl ThinLens {
    pub fn new(focal_length_mm: f64, clear_radius_mm: f64) -> Self {
        Self {
            focal_length_mm,
            clear_radius_mm,
        }
    }

    /// The thin-lens refraction rule of BRIEF: a ray crossing the lens at `P` with
    /// object-space slope `u` leaves toward the point where the undeviated ray through the
    /// centre parallel to it meets the back focal plane, `f u`. The image-space slope is
    /// therefore `u' = (f u - P) / f = u - P / f` (the paraxial refraction equation of a
    /// thin lens, Hecht, *Optics*, 5th ed., sec. 6.2, ray-transfer matrix of a thin lens).
    ///
    /// `P / f` as the product with `1 / f` (docs/physics.md#camera, "Arithmetic").
    #[inline]
    pub fn refract_slope(&self, p_lens: Vec2, u_object: Vec2) -> Vec2 {
        u_object - p_lens * (1.0 / self.focal_length_mm)
    }

    /// Inverse of [`Self::refract_slope`]: the object-space slope of the ray that leaves the
    /// lens at `P` with image-space slope `u'`.
    #[inline]
    pub fn unrefract_slope(&self, p_lens: Vec2, u_image: Vec2) -> Vec2 {
        u_image + p_lens / self.focal_length_mm
    }

    /// Image distance `s_i` for an object at distance `s_o` in front of the lens, from the
    /// Gaussian lens formula `1/s_o + 1/s_i = 1/f` (Hecht eq. 5.17). Infinite when
    /// `s_o = f`; negative (a virtual image) for `0 < s_o < f`. `s_o = inf` gives `f`.
    pub fn image_distance(&self, object_distance_mm: f64) -> f64 {
        let f = self.focal_length_mm;
        if object_distance_mm.is_infinite() {
            return f;
        }
        object_distance_mm * f / (object_distance_mm - f)
    }

    /// Object distance `s_o` conjugate to an image distance `s_i` (same formula, symmetric).
    pub fn object_distance(&self, image_distance_mm: f64) -> f64 {
        self.image_distance(image_distance_mm)
    }

    /// Diameter (mm) of the blur circle on a sensor at `sensor_distance_mm` of an on-axis
    /// point at `object_distance_mm`, for a stop of diameter `stop_diameter_mm` at the lens:
    /// `B = D |s_i - s_i'| / s_i'`, where `s_i'` is the point's image distance (similar
    /// triangles on the marginal ray; e.g. Hecht sec. 5.7.1, depth of field).
    pub fn blur_diameter(
        &self,
        stop_diameter_mm: f64,
        sensor_distance_mm: f64,
        object_distance_mm: f64,
    ) -> f64 {
        let s_image = self.image_distance(object_distance_mm);
        stop_diameter_mm * (sensor_distance_mm - s_image).abs() / s_image
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn lens_formula_round_trip() {
        let lens = ThinLens::new(6.0, 2.5);
        let s_i = lens.image_distance(1000.0);
        assert_relative_eq!(1.0 / 1000.0 + 1.0 / s_i, 1.0 / 6.0, epsilon = 1e-15);
        assert_relative_eq!(lens.object_distance(s_i), 1000.0, max_relative = 1e-12);
        assert_eq!(lens.image_distance(f64::INFINITY), 6.0);
    }

    #[test]
    fn ray_through_front_focal_point_leaves_parallel() {
        // A ray through F = (0, 0, f) crosses the lens at P with object slope u = P / f
        // (it travels from F down to P); it must leave parallel to the axis.
        let lens = ThinLens::new(6.0, 2.5);
        let p = Vec2::new(0.7, -0.2);
        let u = p / 6.0;
        let u_img = lens.refract_slope(p, u);
        assert!(u_img.norm() < 1e-15);
    }
}
