//! The film: render samples -> per-pixel sums per path class -> the image layers
//! (docs/physics.md#rendering).
//!
//! A [`Film`] covers a [`PixelWindow`] of the sensor and keeps, per pixel, the radiance
//! sums and sums of squares of each landing class (direct, ghost, unreflected), the number
//! of samples (blocked and missed ones included: they carry zero radiance but count), the
//! number of reflected samples and the sum of their world directions. [`render`] renders
//! every tile straight into its own pixels of the film (rayon, one random stream per tile;
//! no two tiles share a pixel, and each pixel gets its samples in one fixed order), so the
//! result does not depend on the number of threads.
//! [`Film::resolve`] turns the sums into linear `f32` layers ([`RenderedImage`]).

use katoptra_optics::Rig;
use katoptra_optics::math::{azimuth, elevation};
use katoptra_optics::world::World;
use katoptra_trace::PathClass;
use katoptra_trace::render::{PixelWindow, RenderSample, RenderSettings, Tile, render_tile, tiles};
use rayon::prelude::*;

/// The image layers, in output order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Layer {
    /// Everything that reached the pixel: direct + ghost + unreflected.
    Total = 0,
    Direct = 1,
    Ghost = 2,
    Unreflected = 3,
}

impl Layer {
    pub const ALL: [Layer; 4] = [
        Layer::Total,
        Layer::Direct,
        Layer::Ghost,
        Layer::Unreflected,
    ];

    /// The layer name, the prefix of its EXR channels (`total.R`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Layer::Total => "total",
            Layer::Direct => "direct",
            Layer::Ghost => "ghost",
            Layer::Unreflected => "unreflected",
        }
    }
}

/// Azimuth and elevation written for a pixel none of whose samples was reflected by the
/// mirror (degrees). Such pixels have `mirror_fraction` 0, which is the mask to use.
pub const NO_DIRECTION_FILL_DEG: f32 = 0.0;

/// The accumulators of one pixel.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PixelSums {
    /// Radiance sums per landing class (direct, ghost, unreflected), RGB.
    pub sum: [[f64; 3]; 3],
    /// Sums of squared radiance per landing class, RGB.
    pub sum_sq: [[f64; 3]; 3],
    /// Every sample, blocked and missed ones included.
    pub samples: u32,
    /// Samples reflected by the mirror into the world (direct + ghost).
    pub reflected: u32,
    /// Sum of the unit world directions of the reflected samples (system frame).
    pub reflected_dir_sum: [f64; 3],
}

/// Index of a landing class in [`PixelSums::sum`]; `None` for blocked and missed.
#[inline]
fn landing_index(class: PathClass) -> Option<usize> {
    match class {
        PathClass::Direct => Some(0),
        PathClass::Ghost => Some(1),
        PathClass::Unreflected => Some(2),
        PathClass::Blocked | PathClass::Missed => None,
    }
}

impl PixelSums {
    #[inline]
    pub fn add(&mut self, sample: &RenderSample) {
        self.samples += 1;
        if let Some(k) = landing_index(sample.class) {
            for c in 0..3 {
                let v = sample.radiance[c];
                self.sum[k][c] += v;
                self.sum_sq[k][c] += v * v;
            }
        }
        if sample.reflected() {
            self.reflected += 1;
            for c in 0..3 {
                self.reflected_dir_sum[c] += sample.world_dir[c];
            }
        }
    }

    pub fn merge(&mut self, other: &PixelSums) {
        for k in 0..3 {
            for c in 0..3 {
                self.sum[k][c] += other.sum[k][c];
                self.sum_sq[k][c] += other.sum_sq[k][c];
            }
        }
        self.samples += other.samples;
        self.reflected += other.reflected;
        for c in 0..3 {
            self.reflected_dir_sum[c] += other.reflected_dir_sum[c];
        }
    }

    /// Sum and sum of squares of one layer, RGB. A sample lands in one class only, so the
    /// total's squares are the sum of the classes' squares.
    fn layer_sums(&self, layer: Layer) -> ([f64; 3], [f64; 3]) {
        match layer {
            Layer::Total => {
                let mut s = [0.0; 3];
                let mut q = [0.0; 3];
                for k in 0..3 {
                    for c in 0..3 {
                        s[c] += self.sum[k][c];
                        q[c] += self.sum_sq[k][c];
                    }
                }
                (s, q)
            }
            Layer::Direct => (self.sum[0], self.sum_sq[0]),
            Layer::Ghost => (self.sum[1], self.sum_sq[1]),
            Layer::Unreflected => (self.sum[2], self.sum_sq[2]),
        }
    }

    /// The pixel value of a layer: the mean over all samples (zero without samples).
    pub fn mean(&self, layer: Layer) -> [f64; 3] {
        let n = self.samples as f64;
        let (s, _) = self.layer_sums(layer);
        if self.samples == 0 {
            return [0.0; 3];
        }
        s.map(|v| v / n)
    }

    /// Estimated variance of the pixel value as a Monte Carlo estimate: `s^2 / N` with `s^2`
    /// the unbiased sample variance of the pixel's `N` samples. Stratification makes the
    /// true variance smaller, so this is an upper bound. Zero when `N < 2`.
    pub fn variance_of_mean(&self, layer: Layer) -> [f64; 3] {
        if self.samples < 2 {
            return [0.0; 3];
        }
        let n = self.samples as f64;
        let (s, q) = self.layer_sums(layer);
        let mut out = [0.0; 3];
        for c in 0..3 {
            let var = (q[c] - s[c] * s[c] / n) / (n - 1.0);
            out[c] = var.max(0.0) / n;
        }
        out
    }

    /// Fraction of the samples reflected by the mirror into the world.
    pub fn mirror_fraction(&self) -> f64 {
        if self.samples == 0 {
            0.0
        } else {
            self.reflected as f64 / self.samples as f64
        }
    }

    /// Azimuth and elevation (degrees, BRIEF conventions) of the mean world direction of the
    /// reflected samples (the normalised sum of their unit directions); `None` when no sample
    /// was reflected or the directions cancel.
    pub fn mean_reflected_direction_deg(&self) -> Option<(f64, f64)> {
        let d = katoptra_optics::Vec3::from(self.reflected_dir_sum);
        let norm = d.norm();
        if self.reflected == 0 || !(norm > 0.0 && norm.is_finite()) {
            return None;
        }
        let w = d / norm;
        Some((azimuth(&w).to_degrees(), elevation(&w).to_degrees()))
    }
}

/// Per-pixel sums over a window of the sensor, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Film {
    window: PixelWindow,
    pixels: Vec<PixelSums>,
}

impl Film {
    /// An empty film over `window` (allocates its pixels once).
    pub fn new(window: PixelWindow) -> Self {
        Self {
            window,
            pixels: vec![PixelSums::default(); window.pixel_count() as usize],
        }
    }

    pub fn window(&self) -> PixelWindow {
        self.window
    }

    /// The sums of pixel `(x, y)` (sensor coordinates); `None` outside the window.
    pub fn pixel(&self, x: u32, y: u32) -> Option<&PixelSums> {
        if !self.window.contains(x, y) {
            return None;
        }
        self.pixels.get(self.window.index(x, y))
    }

    /// Adds one sample to pixel `(x, y)` (sensor coordinates, inside the window).
    #[inline]
    pub fn add(&mut self, x: u32, y: u32, sample: &RenderSample) {
        let i = self.window.index(x, y);
        self.pixels[i].add(sample);
    }

    /// Adds the sums of `other` (a film over a window inside this one, e.g. a tile).
    /// Panics when `other`'s window is not inside this film's window (a broken invariant).
    pub fn merge(&mut self, other: &Film) {
        let w = other.window;
        assert!(
            w.width == 0
                || w.height == 0
                || (self.window.contains(w.x0, w.y0)
                    && self
                        .window
                        .contains(w.x0 + w.width - 1, w.y0 + w.height - 1)),
            "merging a film over {w:?} into one over {:?}",
            self.window
        );
        for y in w.y0..w.y0 + w.height {
            for x in w.x0..w.x0 + w.width {
                let i = self.window.index(x, y);
                self.pixels[i].merge(&other.pixels[w.index(x, y)]);
            }
        }
    }

    /// Total number of samples.
    pub fn samples(&self) -> u64 {
        self.pixels.iter().map(|p| p.samples as u64).sum()
    }

    /// The image layers.
    pub fn resolve(&self, sensor_size_px: [u32; 2], spp: u32, seed: u64) -> RenderedImage {
        let n = self.pixels.len();
        let mut color: [Vec<[f32; 3]>; 4] = std::array::from_fn(|_| Vec::with_capacity(n));
        let mut variance: [Vec<[f32; 3]>; 4] = std::array::from_fn(|_| Vec::with_capacity(n));
        let mut azimuth_deg = Vec::with_capacity(n);
        let mut elevation_deg = Vec::with_capacity(n);
        let mut mirror_fraction = Vec::with_capacity(n);
        for p in &self.pixels {
            for layer in Layer::ALL {
                color[layer as usize].push(p.mean(layer).map(|v| v as f32));
                variance[layer as usize].push(p.variance_of_mean(layer).map(|v| v as f32));
            }
            let (az, el) = p
                .mean_reflected_direction_deg()
                .map_or((NO_DIRECTION_FILL_DEG, NO_DIRECTION_FILL_DEG), |(a, e)| {
                    (a as f32, e as f32)
                });
            azimuth_deg.push(az);
            elevation_deg.push(el);
            mirror_fraction.push(p.mirror_fraction() as f32);
        }
        RenderedImage {
            window: self.window,
            sensor_size_px,
            spp,
            seed,
            color,
            variance,
            azimuth_deg,
            elevation_deg,
            mirror_fraction,
        }
    }
}

/// The resolved image of a window of the sensor: linear `f32` layers, row-major from the
/// window's top-left pixel.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderedImage {
    pub window: PixelWindow,
    /// The full pixel grid the window belongs to (`[width, height]`).
    pub sensor_size_px: [u32; 2],
    pub spp: u32,
    pub seed: u64,
    /// Pixel values per [`Layer`] (index `layer as usize`), linear RGB radiance.
    pub color: [Vec<[f32; 3]>; 4],
    /// Variance of each pixel value ([`PixelSums::variance_of_mean`]) per [`Layer`].
    pub variance: [Vec<[f32; 3]>; 4],
    /// Mean world direction of the reflected samples (degrees); [`NO_DIRECTION_FILL_DEG`]
    /// where no sample was reflected.
    pub azimuth_deg: Vec<f32>,
    pub elevation_deg: Vec<f32>,
    /// Fraction of the pixel's samples reflected by the mirror into the world.
    pub mirror_fraction: Vec<f32>,
}

impl RenderedImage {
    pub fn width(&self) -> u32 {
        self.window.width
    }

    pub fn height(&self) -> u32 {
        self.window.height
    }

    pub fn layer(&self, layer: Layer) -> &[[f32; 3]] {
        &self.color[layer as usize]
    }

    pub fn layer_variance(&self, layer: Layer) -> &[[f32; 3]] {
        &self.variance[layer as usize]
    }

    /// Value of `layer` at pixel `(x, y)` (sensor coordinates, inside the window).
    pub fn at(&self, layer: Layer, x: u32, y: u32) -> [f32; 3] {
        self.color[layer as usize][self.window.index(x, y)]
    }
}

/// Renders `settings.window` of the rig's sensor (which must lie on it), the tiles in
/// parallel on the current rayon pool, each straight into its own pixels of the film (no
/// tile films to allocate and merge: at low sample counts those were most of the cost of a
/// pixel, docs/performance.md, "How the cost grows"). `on_tile(samples)` is called from the
/// worker threads after each tile with its sample count (for progress bars). The film is
/// identical for any number of threads, and to merging per-tile films in tile order (each
/// pixel's sums start at `+0.0` either way, and `0.0 + x == x` bit for bit for every sum
/// that starts at `+0.0`).
pub fn render(
    rig: &Rig,
    world: &World,
    settings: &RenderSettings,
    on_tile: &(dyn Fn(u64) + Sync),
) -> Film {
    let mut film = Film::new(settings.window);
    let all_tiles = tiles(&rig.camera.sensor, &settings.window);
    let views = tile_rows(&mut film.pixels, &settings.window, &all_tiles);
    views.into_par_iter().for_each(|(tile, mut rows)| {
        let (x0, y0) = (tile.pixels.x0, tile.pixels.y0);
        render_tile(rig, world, settings, tile, |x, y, sample| {
            rows[(y - y0) as usize][(x - x0) as usize].add(sample)
        });
        on_tile(tile.pixels.pixel_count() * settings.spp.max(1) as u64);
    });
    film
}

/// Each tile with its rows of `pixels` (a row-major film over `window`), as disjoint
/// mutable slices. `tiles` are [`tiles`]'s: row-major, the tiles of one band sharing their
/// rows and together covering the window's columns in order. Panics when they do not (a
/// broken invariant of `tiles`).
fn tile_rows<'a>(
    pixels: &'a mut [PixelSums],
    window: &PixelWindow,
    tiles: &'a [Tile],
) -> Vec<(&'a Tile, Vec<&'a mut [PixelSums]>)> {
    let mut views: Vec<(&Tile, Vec<&mut [PixelSums]>)> = tiles
        .iter()
        .map(|t| (t, Vec::with_capacity(t.pixels.height as usize)))
        .collect();
    let mut rows = pixels.chunks_mut(window.width.max(1) as usize);
    let mut next_y = window.y0;
    let mut first = 0;
    while first < views.len() {
        let band = views[first].0.pixels;
        assert_eq!(band.y0, next_y, "tiles out of row order at {band:?}");
        let end = first
            + views[first..]
                .iter()
                .take_while(|(t, _)| t.pixels.y0 == band.y0)
                .count();
        for _ in 0..band.height {
            let mut row = rows.next().expect("a tile row inside the window");
            let mut next_x = window.x0;
            for (tile, view) in &mut views[first..end] {
                let t = tile.pixels;
                assert!(
                    t.x0 == next_x && t.height == band.height,
                    "tiles out of column order at {t:?}"
                );
                let (piece, rest) = std::mem::take(&mut row).split_at_mut(t.width as usize);
                view.push(piece);
                row = rest;
                next_x += t.width;
            }
            assert!(
                row.is_empty(),
                "the tiles of {band:?} leave pixels uncovered"
            );
        }
        next_y += band.height;
        first = end;
    }
    views
}

/// Renders one tile into its own film.
pub fn render_tile_film(rig: &Rig, world: &World, settings: &RenderSettings, tile: &Tile) -> Film {
    let mut film = Film::new(tile.pixels);
    render_tile(rig, world, settings, tile, |x, y, sample| {
        film.add(x, y, sample)
    });
    film
}

#[cfg(test)]
mod tests {
    use super::*;
    use katoptra_optics::Vec3;

    fn sample(class: PathClass, radiance: [f64; 3], dir: Vec3) -> RenderSample {
        RenderSample {
            class,
            radiance,
            world_dir: dir,
        }
    }

    #[test]
    fn blocked_samples_count_in_the_denominator() {
        let mut p = PixelSums::default();
        p.add(&sample(PathClass::Direct, [1.0, 2.0, 3.0], Vec3::x()));
        p.add(&sample(PathClass::Ghost, [0.5, 0.0, 0.0], -Vec3::x()));
        p.add(&sample(PathClass::Unreflected, [0.25, 0.0, 0.0], Vec3::z()));
        p.add(&sample(PathClass::Blocked, [0.0; 3], Vec3::zeros()));
        assert_eq!(p.mean(Layer::Direct), [0.25, 0.5, 0.75]);
        assert_eq!(p.mean(Layer::Ghost), [0.125, 0.0, 0.0]);
        assert_eq!(p.mean(Layer::Total)[0], (1.0 + 0.5 + 0.25) / 4.0);
        assert_eq!(p.mirror_fraction(), 0.5);
        // Sample variance of {1, 0.5, 0.25, 0} over 4, divided by 4.
        let xs: [f64; 4] = [1.0, 0.5, 0.25, 0.0];
        let m = xs.iter().sum::<f64>() / 4.0;
        let var = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / 3.0 / 4.0;
        assert!((p.variance_of_mean(Layer::Total)[0] - var).abs() < 1e-15);
    }

    #[test]
    fn mean_direction_and_the_fill_value() {
        let mut p = PixelSums::default();
        assert!(p.mean_reflected_direction_deg().is_none());
        // Two directions at azimuth +-10 deg, elevation 5 deg: the mean is at azimuth 0.
        for az in [10f64, -10.0] {
            let d = katoptra_optics::math::direction_from_az_el(az.to_radians(), 5f64.to_radians());
            p.add(&sample(PathClass::Direct, [1.0; 3], d));
        }
        let (az, el) = p.mean_reflected_direction_deg().unwrap();
        assert!(az.abs() < 1e-12);
        // The chord midpoint is at elevation atan(tan 5 / cos 10) (a little above 5 deg).
        let expected = (5f64.to_radians().tan() / 10f64.to_radians().cos())
            .atan()
            .to_degrees();
        assert!((el - expected).abs() < 1e-9, "{el} vs {expected}");
        let mut film = Film::new(PixelWindow {
            x0: 0,
            y0: 0,
            width: 2,
            height: 1,
        });
        film.add(1, 0, &sample(PathClass::Missed, [0.0; 3], Vec3::zeros()));
        let img = film.resolve([2, 1], 1, 0);
        assert_eq!(img.azimuth_deg, vec![NO_DIRECTION_FILL_DEG; 2]);
        assert_eq!(img.mirror_fraction, vec![0.0; 2]);
        assert!(
            img.variance
                .iter()
                .flatten()
                .all(|v| v.iter().all(|x| *x == 0.0))
        );
    }

    #[test]
    fn tiles_merge_into_their_place() {
        let full = PixelWindow {
            x0: 10,
            y0: 20,
            width: 4,
            height: 3,
        };
        let mut film = Film::new(full);
        let mut tile = Film::new(PixelWindow {
            x0: 12,
            y0: 21,
            width: 2,
            height: 2,
        });
        tile.add(13, 22, &sample(PathClass::Direct, [2.0; 3], Vec3::x()));
        film.merge(&tile);
        assert_eq!(film.pixel(13, 22).unwrap().samples, 1);
        assert_eq!(film.samples(), 1);
        assert!(film.pixel(9, 22).is_none());
        let img = film.resolve([100, 100], 1, 0);
        assert_eq!(img.at(Layer::Direct, 13, 22), [2.0; 3]);
        assert_eq!(img.at(Layer::Direct, 12, 22), [0.0; 3]);
    }
}
