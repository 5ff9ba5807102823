//! The cone mirror: `x^2 + y^2 = z^2 tan^2(beta)` for `z` in `[z_tip, z_base]`, apex at the
//! local origin, opening toward +z, reflective on the outside (docs/physics.md#cone).
//! The body is solid: a truncated tip leaves an absorbing flat face at `z = z_tip`, and the
//! base disk at `z = z_base` absorbs.

use super::{MirrorHit, SurfaceSide, T_EPSILON};
use crate::math::{Ray, Vec3, solve_half_quadratic};

#[derive(Clone, Debug, PartialEq)]
pub struct Cone {
    /// Half the apex angle, radians (`beta`).
    pub half_angle: f64,
    /// Axial position of the truncation face (0 for a sharp tip), mm.
    pub z_tip: f64,
    /// Axial position of the base (the cone's height), mm.
    pub z_base: f64,
    tan2: f64,
    tan: f64,
    /// `sin(beta)`, `cos(beta)`: per hit they would cost a `sincos` call (about 120
    /// instructions of each rendered sample's 2,150; docs/performance.md).
    sin_b: f64,
    cos_b: f64,
}

impl Cone {
    /// `apex_angle` in radians; `tip_truncation_mm` is the axial length cut off the tip.
    pub fn new(apex_angle: f64, height_mm: f64, tip_truncation_mm: f64) -> Self {
        let half_angle = apex_angle / 2.0;
        let tan = half_angle.tan();
        let (sin_b, cos_b) = half_angle.sin_cos();
        Self {
            half_angle,
            z_tip: tip_truncation_mm,
            z_base: height_mm,
            tan2: tan * tan,
            tan,
            sin_b,
            cos_b,
        }
    }

    /// `tan beta` of the half angle `beta`.
    pub fn tan_half_angle(&self) -> f64 {
        self.tan
    }

    /// `(sin beta, cos beta)` of the half angle `beta`.
    pub fn sin_cos_half_angle(&self) -> (f64, f64) {
        (self.sin_b, self.cos_b)
    }

    pub fn radial_range(&self) -> (f64, f64) {
        (self.z_tip * self.tan, self.z_base * self.tan)
    }

    /// `z(r) = r cot(beta)` and its derivatives.
    pub fn profile(&self, r: f64) -> (f64, f64, f64) {
        (r / self.tan, 1.0 / self.tan, 0.0)
    }

    pub fn contains(&self, p: &Vec3) -> bool {
        p.z > self.z_tip && p.z < self.z_base && p.x * p.x + p.y * p.y < p.z * p.z * self.tan2
    }

    /// Unit outward (reflective-side) normal at azimuth `phi`: `(cos b cos phi, cos b sin phi, -sin b)`.
    pub fn normal_at_azimuth(&self, phi: f64) -> Vec3 {
        let (s, c) = (self.sin_b, self.cos_b);
        Vec3::new(c * phi.cos(), c * phi.sin(), -s)
    }

    #[inline]
    pub fn intersect(&self, ray: &Ray, t_max: f64) -> Option<MirrorHit> {
        let (o, d) = (ray.origin, ray.dir);
        let k = self.tan2;
        let mut best_t = t_max;
        let mut best_side = None;
        // Lateral surface: (o + t d)_xy^2 - k (o + t d)_z^2 = 0, solved about the ray's
        // closest approach to the apex, p = o + t0 d with t0 = -o.d / |d|^2 (t = t0 + t'):
        // the coefficients then scale with |p|^2, not |o|^2, so a ray from a far world point
        // that passes near the tip keeps its precision (with o itself, b^2 - a c cancels
        // catastrophically there: docs/reliability.md, known problems; the same arithmetic in
        // packet.rs keeps the two paths bit-identical).
        let t0 = -(o.x * d.x + o.y * d.y + o.z * d.z) / (d.x * d.x + d.y * d.y + d.z * d.z);
        let (px, py, pz) = (o.x + t0 * d.x, o.y + t0 * d.y, o.z + t0 * d.z);
        let a = d.x * d.x + d.y * d.y - k * d.z * d.z;
        let b = px * d.x + py * d.y - k * pz * d.z;
        let c = px * px + py * py - k * pz * pz;
        if let Some((s1, s2)) = solve_half_quadratic(a, b, c) {
            for t in [t0 + s1, t0 + s2] {
                if t > T_EPSILON && t < best_t {
                    let z = o.z + t * d.z;
                    if z >= self.z_tip && z <= self.z_base {
                        best_t = t;
                        best_side = Some(SurfaceSide::Front);
                    }
                }
            }
        }
        // A ray through a sharp tip is a double root of the lateral quadratic (the two nappes
        // touch there), so round-off can make the discriminant negative and lose the hit
        // (the ray then passed into the body and met the base from inside). Take the
        // closest approach to the tip instead when it lies within round-off of it; the
        // tip test below then absorbs the ray.
        if self.z_tip == 0.0 {
            let t_tip = -o.dot(&d) / d.norm_squared();
            if t_tip > T_EPSILON && t_tip < best_t {
                let scale = 1.0 + o.norm() + t_tip * d.norm();
                if (o + d * t_tip).norm() <= 1e-10 * scale {
                    best_t = t_tip;
                    best_side = Some(SurfaceSide::Front);
                }
            }
        }
        // The absorbing flat faces: truncation (if any) and base, both through one
        // reciprocal of `d_z` (the vectorised chain shares it with the lens-plane crossing of
        // `forward_path`; docs/physics.md#camera, "Arithmetic").
        if d.z != 0.0 {
            let inv_dz = 1.0 / d.z;
            for (z_face, present) in [(self.z_tip, self.z_tip > 0.0), (self.z_base, true)] {
                if !present {
                    continue;
                }
                let t = (z_face - o.z) * inv_dz;
                if t > T_EPSILON && t < best_t {
                    let x = o.x + t * d.x;
                    let y = o.y + t * d.y;
                    let r_face = z_face * self.tan;
                    if x * x + y * y <= r_face * r_face {
                        best_t = t;
                        best_side = Some(SurfaceSide::Absorber);
                    }
                }
            }
        }
        let side = best_side?;
        let p = o + d * best_t;
        if side == SurfaceSide::Absorber {
            let normal = if d.z > 0.0 { -Vec3::z() } else { Vec3::z() };
            return Some(MirrorHit {
                t: best_t,
                point: p,
                normal,
                side,
            });
        }
        // The outward normal depends only on the azimuth: (cos b x/r, cos b y/r, -sin b).
        // At the tip (r at round-off level for the ray's scale) it is undefined.
        // sqrt(x^2 + y^2), not hypot: the same operations as the vectorised chain
        // (`crate::packet`), which must agree bit for bit; no overflow at these scales.
        let r = (p.x * p.x + p.y * p.y).sqrt();
        let scale = 1.0 + o.norm() + best_t * d.norm();
        if r <= 1e-10 * scale {
            return Some(MirrorHit {
                t: best_t,
                point: p,
                normal: -Vec3::z(),
                side: SurfaceSide::Absorber,
            });
        }
        let (sb, cb) = (self.sin_b, self.cos_b);
        // One division for both components (as the vectorised chain does).
        let s = cb / r;
        let n = Vec3::new(p.x * s, p.y * s, -sb);
        let side = if d.dot(&n) < 0.0 {
            SurfaceSide::Front
        } else {
            SurfaceSide::Back
        };
        Some(MirrorHit {
            t: best_t,
            point: p,
            normal: n,
            side,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn prototype() -> Cone {
        Cone::new(106.6_f64.to_radians(), 40.0, 0.0)
    }

    #[test]
    fn axial_ray_reflects_to_the_upper_elevation_limit() {
        // A ray from just off the axis, going up, reflects to elevation alpha - 90 deg.
        let cone = prototype();
        let ray = Ray::new(Vec3::new(1.0, 0.0, -5.0), Vec3::z());
        let hit = cone.intersect(&ray, f64::INFINITY).unwrap();
        assert_eq!(hit.side, SurfaceSide::Front);
        let r = crate::math::reflect(&ray.dir, &hit.normal);
        assert_relative_eq!(
            crate::math::elevation(&r).to_degrees(),
            106.6 - 90.0,
            epsilon = 1e-9
        );
    }

    #[test]
    fn ray_through_tip_is_absorbed() {
        let cone = prototype();
        let hit = cone
            .intersect(
                &Ray::new(Vec3::new(0.0, 0.0, -5.0), Vec3::z()),
                f64::INFINITY,
            )
            .unwrap();
        assert_eq!(hit.side, SurfaceSide::Absorber);
        assert!(hit.normal.iter().all(|c| c.is_finite()));
    }

    #[test]
    fn truncated_tip_absorbs_inside_its_face() {
        let cone = Cone::new(106.6_f64.to_radians(), 40.0, 0.5);
        let hit = cone
            .intersect(
                &Ray::new(Vec3::new(0.1, 0.0, -5.0), Vec3::z()),
                f64::INFINITY,
            )
            .unwrap();
        assert_eq!(hit.side, SurfaceSide::Absorber);
        assert_relative_eq!(hit.point.z, 0.5, epsilon = 1e-12);
    }

    #[test]
    fn ray_along_a_generator_is_a_clean_miss_or_hit() {
        let cone = prototype();
        let b = cone.half_angle;
        let g = Vec3::new(b.sin(), 0.0, b.cos());
        // On the surface itself: no finite answer is meaningful; it must not produce NaN.
        if let Some(hit) = cone.intersect(&Ray::new(-g * 3.0, g), f64::INFINITY) {
            assert!(hit.t.is_finite() && hit.normal.iter().all(|c| c.is_finite()));
        }
        // Parallel to a generator, offset outward: the lateral quadratic degenerates to linear.
        let hit = cone.intersect(&Ray::new(Vec3::new(5.0, 0.0, -1.0), g), f64::INFINITY);
        if let Some(hit) = hit {
            assert!(hit.t.is_finite());
        }
    }
}
