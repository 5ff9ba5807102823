//! Path fates: what became of one ray (issue #3 item 3).

use katoptra_optics::Vec2;

/// The class a ray is counted in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum PathClass {
    /// Reflected by the mirror at an azimuth within 90 degrees of the image azimuth where
    /// the ray lands (the paper's B).
    Direct = 0,
    /// Reflected on the opposite side of the axis from its image (the paper's BB).
    Ghost = 1,
    /// Reached the lens without touching the mirror (the camera sees the world past it).
    Unreflected = 2,
    /// Absorbed: by an occluder, the stop, the lens rim, the back or an absorbing face of
    /// the mirror.
    Blocked = 3,
    /// Left the rig without reaching the camera (forward) or bounced too often.
    Missed = 4,
}

impl PathClass {
    pub const ALL: [PathClass; 5] = [
        PathClass::Direct,
        PathClass::Ghost,
        PathClass::Unreflected,
        PathClass::Blocked,
        PathClass::Missed,
    ];

    pub fn name(self) -> &'static str {
        match self {
            PathClass::Direct => "direct",
            PathClass::Ghost => "ghost",
            PathClass::Unreflected => "unreflected",
            PathClass::Blocked => "blocked",
            PathClass::Missed => "missed",
        }
    }
}

/// What absorbed a blocked ray.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BlockReason {
    Occluder(usize),
    Stop,
    LensRim,
    /// The back of the mirror's reflective surface.
    MirrorBack,
    /// An absorbing face of the mirror body (truncated tip, base) or the cone's tip point.
    MirrorAbsorber,
}

impl BlockReason {
    pub fn name(self) -> &'static str {
        match self {
            BlockReason::Occluder(_) => "occluder",
            BlockReason::Stop => "stop",
            BlockReason::LensRim => "lens_rim",
            BlockReason::MirrorBack => "mirror_back",
            BlockReason::MirrorAbsorber => "mirror_absorber",
        }
    }
}

/// The fate of one ray.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Fate {
    Direct,
    Ghost,
    Unreflected,
    Blocked(BlockReason),
    Missed,
}

impl Fate {
    pub fn class(self) -> PathClass {
        match self {
            Fate::Direct => PathClass::Direct,
            Fate::Ghost => PathClass::Ghost,
            Fate::Unreflected => PathClass::Unreflected,
            Fate::Blocked(_) => PathClass::Blocked,
            Fate::Missed => PathClass::Missed,
        }
    }

    /// Direct or ghost from where the (last) reflection happened and where the ray's image
    /// is (docs/physics.md, "Path fates"): `mirror_xy` is the mirror point's offset from the
    /// optical axis (its system-frame x and y), `image_offset_mm` the image offset of the
    /// pixel from the principal point (`Sensor::image_offset_mm`). Direct iff their
    /// azimuths `a` and `b` differ by at most 90 degrees, `cos(a - b) >= 0`. As
    /// `cos(a - b) = (m . o) / (|m| |o|)` (the angle-difference identity), that is the sign
    /// of the dot product, with no trigonometry. A zero offset (a reflection on the axis, a
    /// landing on the principal point) has no azimuth; its dot product is 0 and counts as
    /// direct.
    #[inline]
    pub fn reflected(mirror_xy: Vec2, image_offset_mm: Vec2) -> Fate {
        if mirror_xy.dot(&image_offset_mm) >= 0.0 {
            Fate::Direct
        } else {
            Fate::Ghost
        }
    }
}

/// Ray counts and weight sums per class, plus the blocked breakdown. Mergeable.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FateCounts {
    pub rays: [u64; 5],
    /// Sum of the rays' weights (solid angle in sr times throughput for forward bundles;
    /// throughput for backward rays).
    pub weight: [f64; 5],
    pub blocked_by_occluder: u64,
    pub blocked_by_stop: u64,
    pub blocked_by_lens_rim: u64,
    pub blocked_by_mirror: u64,
}

impl FateCounts {
    #[inline]
    pub fn add(&mut self, fate: Fate, weight: f64) {
        let k = fate.class() as usize;
        self.rays[k] += 1;
        self.weight[k] += weight;
        if let Fate::Blocked(reason) = fate {
            match reason {
                BlockReason::Occluder(_) => self.blocked_by_occluder += 1,
                BlockReason::Stop => self.blocked_by_stop += 1,
                BlockReason::LensRim => self.blocked_by_lens_rim += 1,
                BlockReason::MirrorBack | BlockReason::MirrorAbsorber => {
                    self.blocked_by_mirror += 1
                }
            }
        }
    }

    pub fn merge(&mut self, other: &FateCounts) {
        for k in 0..5 {
            self.rays[k] += other.rays[k];
            self.weight[k] += other.weight[k];
        }
        self.blocked_by_occluder += other.blocked_by_occluder;
        self.blocked_by_stop += other.blocked_by_stop;
        self.blocked_by_lens_rim += other.blocked_by_lens_rim;
        self.blocked_by_mirror += other.blocked_by_mirror;
    }

    pub fn total_rays(&self) -> u64 {
        self.rays.iter().sum()
    }

    pub fn rays_of(&self, class: PathClass) -> u64 {
        self.rays[class as usize]
    }

    pub fn weight_of(&self, class: PathClass) -> f64 {
        self.weight[class as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The definition `Fate::reflected` replaces: the azimuths' difference, `cos(a - b) >= 0`.
    fn by_azimuths(m: Vec2, o: Vec2) -> Fate {
        if (m.y.atan2(m.x) - o.y.atan2(o.x)).cos() >= 0.0 {
            Fate::Direct
        } else {
            Fate::Ghost
        }
    }

    proptest! {
        /// The dot product's sign is the cosine's: they agree wherever the cosine is not
        /// within rounding of 0. `atan2` and `cos` are within a few ulps, so the computed
        /// cosine is within about 1e-15 of the true one; 1e-12 leaves room.
        #[test]
        fn dot_product_agrees_with_the_azimuth_difference(
            mx in -1e3..1e3f64, my in -1e3..1e3f64, ox in -20.0..20.0f64, oy in -20.0..20.0f64,
        ) {
            let (m, o) = (Vec2::new(mx, my), Vec2::new(ox, oy));
            prop_assume!(m.norm() > 1e-9 && o.norm() > 1e-9);
            let cos = m.dot(&o) / (m.norm() * o.norm());
            prop_assume!(cos.abs() > 1e-12);
            prop_assert_eq!(Fate::reflected(m, o), by_azimuths(m, o));
        }
    }

    #[test]
    fn exactly_perpendicular_and_zero_offsets_are_direct() {
        let axes = [
            Vec2::new(1.0, 0.0),
            Vec2::new(0.0, 1.0),
            Vec2::new(-1.0, 0.0),
            Vec2::new(0.0, -1.0),
        ];
        for (i, &m) in axes.iter().enumerate() {
            // Exactly perpendicular: always direct. The azimuth rule decided these by
            // rounding: `cos(pi/2) = 6e-17` made most of them direct, but for (-1, 0)
            // against (0, -1) the difference is 3 pi / 2 and `cos` gives -1.8e-16, ghost.
            for o in [axes[(i + 1) % 4], axes[(i + 3) % 4]] {
                assert_eq!(Fate::reflected(m, o), Fate::Direct, "{m:?} {o:?}");
            }
            assert_eq!(Fate::reflected(m, m), Fate::Direct);
            assert_eq!(Fate::reflected(m, -m), Fate::Ghost);
            // No azimuth: direct (the old test gave atan2's signed-zero angles instead).
            assert_eq!(Fate::reflected(m, Vec2::zeros()), Fate::Direct);
            assert_eq!(Fate::reflected(Vec2::zeros(), m), Fate::Direct);
        }
    }
}
