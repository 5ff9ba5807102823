//! Estimate stage: fates and hits -> statistics per path class.
//!
//! - [`spot`]: the image of a world point per class: collected solid angle, weighted
//!   centroid, RMS radius, radial and tangential RMS, bounding box, encircled energy.
//! - [`footprint`]: the world directions one sensor point sees per class: ray fractions and
//!   quantiles of azimuth offset and elevation.
//! - [`film`]: render samples -> per-pixel sums per class (and AOVs) over tiles rendered in
//!   parallel, each straight into its own pixels of the film -> linear image layers.
//!
//! Estimators keep each class apart and never produce NaN: an empty class is `None`.

pub mod film;
pub mod footprint;
pub mod spot;

pub use film::{Film, Layer, PixelSums, RenderedImage, render};
pub use footprint::{AngleStats, FootprintClassStats, FootprintStats, footprint_stats};
pub use spot::{
    SpotClassStats, SpotStats, UnmeasuredClass, spot_class_stats, spot_stats, unmeasured_class,
    unreached_solid_angle_bound_sr,
};
