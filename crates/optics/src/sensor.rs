//! The sensor: a pixel grid on the plane `z = -distance_mm` of the camera frame.
//!
//! Pixel `(x, y)` has its centre at integer coordinates, `(0, 0)` the top-left pixel; the
//! readout un-inverts the real image, so pixel `(x, y)` looks along
//! `((x - c_x) p_x, (y - c_y) p_y, s_i)` and sits at the sensor point
//! `(-(x - c_x) p_x, -(y - c_y) p_y, -s_i)` (BRIEF conventions).

use crate::math::Vec2;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sensor {
    pub width_px: u32,
    pub height_px: u32,
    pub pitch_x_mm: f64,
    pub pitch_y_mm: f64,
    /// Lens-to-sensor distance `s_i` (mm, > 0).
    pub distance_mm: f64,
    /// Principal point in pixels; defaults to `((W-1)/2, (H-1)/2)`.
    pub principal_point_px: Vec2,
}

impl Sensor {
    pub fn default_principal_point(width_px: u32, height_px: u32) -> Vec2 {
        Vec2::new(
            (width_px as f64 - 1.0) / 2.0,
            (height_px as f64 - 1.0) / 2.0,
        )
    }

    /// Sensor-plane point (camera-frame x, y in mm) of a (possibly fractional) pixel position.
    #[inline]
    pub fn pixel_to_sensor(&self, pixel: Vec2) -> Vec2 {
        let c = self.principal_point_px;
        Vec2::new(
            -(pixel.x - c.x) * self.pitch_x_mm,
            -(pixel.y - c.y) * self.pitch_y_mm,
        )
    }

    /// Pixel position of a sensor-plane point (inverse of [`Self::pixel_to_sensor`]). The
    /// quotients by the pitches are products with their reciprocals
    /// (docs/physics.md#camera, "Arithmetic").
    #[inline]
    pub fn sensor_to_pixel(&self, s_mm: Vec2) -> Vec2 {
        let c = self.principal_point_px;
        Vec2::new(
            c.x - s_mm.x * (1.0 / self.pitch_x_mm),
            c.y - s_mm.y * (1.0 / self.pitch_y_mm),
        )
    }

    /// The un-inverted image-plane offset of a pixel from the principal point in mm:
    /// `((x - c_x) p_x, (y - c_y) p_y)`. Image azimuth and radius are measured on it.
    #[inline]
    pub fn image_offset_mm(&self, pixel: Vec2) -> Vec2 {
        -self.pixel_to_sensor(pixel)
    }

    /// Image azimuth (radians) of a pixel position: the angle of its un-inverted offset from
    /// the principal point, in physical units (so non-square pixels do not skew it). It equals
    /// the azimuth of the pixel's chief-ray direction about the optical axis.
    #[inline]
    pub fn image_azimuth(&self, pixel: Vec2) -> f64 {
        let o = self.image_offset_mm(pixel);
        o.y.atan2(o.x)
    }

    /// Physical width and height of the pixel grid (mm).
    pub fn size_mm(&self) -> Vec2 {
        Vec2::new(
            self.width_px as f64 * self.pitch_x_mm,
            self.height_px as f64 * self.pitch_y_mm,
        )
    }

    /// True when the pixel position lies on the pixel grid (within half a pixel of a centre).
    pub fn contains_pixel(&self, pixel: Vec2) -> bool {
        pixel.x >= -0.5
            && pixel.y >= -0.5
            && pixel.x < self.width_px as f64 - 0.5
            && pixel.y < self.height_px as f64 - 0.5
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn pixel_sensor_round_trip_and_inversion() {
        let s = Sensor {
            width_px: 768,
            height_px: 493,
            pitch_x_mm: 0.011,
            pitch_y_mm: 0.013,
            distance_mm: 10.68,
            principal_point_px: Sensor::default_principal_point(768, 493),
        };
        let p = Vec2::new(700.25, 12.5);
        assert_relative_eq!(s.sensor_to_pixel(s.pixel_to_sensor(p)), p, epsilon = 1e-9);
        // A pixel right of the centre sits left of the axis on the (inverted) sensor.
        assert!(s.pixel_to_sensor(Vec2::new(700.0, 246.0)).x < 0.0);
        assert_relative_eq!(
            s.image_azimuth(Vec2::new(700.0, 246.0)),
            0.0,
            epsilon = 1e-12
        );
    }
}
