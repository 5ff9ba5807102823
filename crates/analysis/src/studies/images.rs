//! Rendered omni images for the report (issue #5: studies 2 and 4, figures 8 and 11): each
//! rig's scene world rendered backward through the pupil (crates/estimate/src/film.rs), its
//! ghost layer, and the comparison of the Figure 2 and Figure 3 images.
//!
//! Statistics are over the green channel `Y` (the channel that dominates luminance, ITU-R
//! BT.709 weight 0.7152; one channel, so the renderer's per-pixel variance of the mean is its
//! exact Monte Carlo variance, which a weighted sum of correlated channels would not have) of
//! the pixels whose samples mostly reached the mirror (`mirror_fraction >= 0.5`):
//! - ghost share: `sum Y_ghost / sum (Y_direct + Y_ghost)`, the share of the reflected light
//!   that came from the opposite side of the mirror (docs/physics.md#path-fates);
//! - azimuthal contrast: in rings of equal image radius about the principal point, the RMS
//!   over azimuth of `Y / mean_ring(Y) - 1`, then the median over rings. An image whose world
//!   has azimuthal structure (the graticule's meridians, the stripes) shows it here; an image
//!   that integrates every azimuth into each pixel does not. The Monte Carlo floor of the
//!   same statistic is `sqrt(mean_ring(var Y)) / mean_ring(Y)`, from the renderer's per-pixel
//!   variance of the mean;
//! - image difference: RMS over the common pixels of `Y_a - Y_b`, divided by the mean
//!   `(Y_a + Y_b) / 2`, against its noise floor measured the same way: each of the two rigs is
//!   rendered a second time with another seed, and the floor is `sqrt((D_aa'^2 + D_bb'^2) / 2)`
//!   with `D_aa'` the relative RMS difference of a rig's two renders (independent noise adds
//!   in quadrature, so two renders of one rig differ by `sqrt(2)` times one render's noise, and
//!   a and b together by `sqrt(noise_a^2 + noise_b^2)`). The floor from the renderer's
//!   per-pixel variance, `sqrt(mean(var Y_a + var Y_b))`, is reported beside it: the sample
//!   variance treats the pixel's samples as independent, so under the renderer's stratified
//!   (correlated multi-jittered) sampling it overestimates the noise (an upper bound; the test
//!   in crates/analysis/tests/studies.rs measures by how much).

use super::{Case, Settings, StudyError, cone_virtual_image, focus_on};
use crate::unwarp::{RgbImage, StudyImage};
use katoptra_estimate::film::{Layer, RenderedImage, render};
use katoptra_optics::math::direction_from_az_el;
use katoptra_trace::render::{PixelWindow, RenderSettings, resampled_sensor};
use serde::Serialize;

/// Study number used in seeds (`Settings::seed_for(8, ...)`).
const STUDY: u64 = 8;

/// Where cone rigs are focused for their images: the virtual image of a point this far from
/// the tip at [`FOCUS_ELEVATION_DEG`] (the default worlds' stripes hang 1 m away).
pub const FOCUS_DISTANCE_MM: f64 = 1000.0;
pub const FOCUS_ELEVATION_DEG: f64 = 8.0;

/// The render settings of the report's images.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ImageSettings {
    /// Pixel grid the sensor is resampled to (same physical size, docs/rendering.md).
    pub width_px: u32,
    pub height_px: u32,
    pub spp: u32,
}

impl ImageSettings {
    pub fn from_settings(settings: &Settings) -> Self {
        if settings.quick {
            Self {
                width_px: 192,
                height_px: 123,
                spp: 8,
            }
        } else {
            Self {
                width_px: 384,
                height_px: 247,
                spp: 48,
            }
        }
    }
}

/// One rig's rendered image and its statistics.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RigImage {
    pub case: Case,
    /// The focus override applied (cone rigs), `None` when rendered as the scene says.
    pub focus_override: Option<String>,
    pub seed: u64,
    /// Pixels whose samples mostly reached the mirror.
    pub mirror_pixels: usize,
    /// Mean luminance of those pixels (total layer, linear).
    pub mean_luminance: Option<f64>,
    pub ghost_share: Option<f64>,
    pub azimuthal_contrast: Option<f64>,
    pub azimuthal_contrast_noise: Option<f64>,
    /// The command that renders the same image at full sensor resolution.
    pub command: String,
    #[serde(skip)]
    pub images: Vec<StudyImage>,
}

/// The Figure 2 image against the Figure 3 image of the same world.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ImageComparison {
    pub a: String,
    pub b: String,
    pub common_pixels: usize,
    pub relative_rms_difference: Option<f64>,
    /// Measured from repeated renders (module docs); `None` without repeats.
    pub relative_noise_floor: Option<f64>,
    /// From the per-pixel sample variance (an upper bound under stratified sampling).
    pub relative_variance_floor: Option<f64>,
    /// Per ring of image radius (px of the rendered grid): `[r_lo, r_hi, diff, variance floor]`.
    pub by_radius: Vec<[f64; 4]>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ImageStudy {
    pub settings: ImageSettings,
    pub rigs: Vec<RigImage>,
    /// `rigs[0]` against `rigs[1]` (the Figure 2 and Figure 3 rigs).
    pub comparison: Option<ImageComparison>,
}

fn luminance(c: [f32; 3]) -> f64 {
    c[1] as f64
}

fn luminance_variance(v: [f32; 3]) -> f64 {
    v[1].max(0.0) as f64
}

/// Per-ring sums of three quantities over pixels, rings of `ring_px` about the principal
/// point `c` (rendered grid), filled in the order the pixels are added.
struct Rings {
    c: [f64; 2],
    ring_px: f64,
    /// Per ring: (pixel count, sums).
    sums: Vec<(usize, [f64; 3])>,
}

impl Rings {
    fn new(c: [f64; 2], ring_px: f64) -> Self {
        Self {
            c,
            ring_px,
            sums: Vec::new(),
        }
    }

    fn add(&mut self, x: u32, y: u32, v: [f64; 3]) {
        let r = ((x as f64 - self.c[0]).powi(2) + (y as f64 - self.c[1]).powi(2)).sqrt();
        let k = (r / self.ring_px) as usize;
        if self.sums.len() <= k {
            self.sums.resize(k + 1, (0, [0.0; 3]));
        }
        let ring = &mut self.sums[k];
        ring.0 += 1;
        for (s, v) in ring.1.iter_mut().zip(v) {
            *s += v;
        }
    }

    /// `(ring index, count, sums)` of the rings with at least 16 pixels (fewer give no
    /// usable statistic).
    fn populated(&self) -> impl Iterator<Item = (usize, f64, [f64; 3])> + '_ {
        self.sums
            .iter()
            .enumerate()
            .filter(|(_, r)| r.0 >= 16)
            .map(|(k, r)| (k, r.0 as f64, r.1))
    }
}

/// Every pixel `(x, y, index)` of the rendered grid that is mostly mirror in all `images`
/// (which share a grid), in row order.
fn mirror_pixels<'a>(images: &'a [&RenderedImage]) -> impl Iterator<Item = (u32, u32, usize)> + 'a {
    let a = images[0];
    (0..a.height())
        .flat_map(move |y| (0..a.width()).map(move |x| (x, y)))
        .map(move |(x, y)| (x, y, a.window.index(x + a.window.x0, y + a.window.y0)))
        .filter(move |&(_, _, i)| images.iter().all(|im| im.mirror_fraction[i] >= 0.5))
}

const RING_PX: f64 = 4.0;

fn to_rgb(image: &RenderedImage, layer: Layer) -> RgbImage {
    RgbImage {
        width: image.width(),
        height: image.height(),
        pixels: image.layer(layer).to_vec(),
    }
}

/// Renders one case (cone rigs focused per [`FOCUS_DISTANCE_MM`]).
fn render_case(
    case: &Case,
    index: u64,
    image_settings: &ImageSettings,
    settings: &Settings,
) -> Result<(RigImage, RenderedImage, [f64; 2]), StudyError> {
    let base = case.load()?;
    let w = direction_from_az_el(0.0, FOCUS_ELEVATION_DEG.to_radians()) * FOCUS_DISTANCE_MM;
    let (case_used, focus_override) = match cone_virtual_image(&base.rig, &w) {
        Some(image) => {
            let o = focus_on(&base.rig, &image);
            (
                case.with(case.name.clone(), std::slice::from_ref(&o)),
                Some(o),
            )
        }
        None => (case.clone(), None),
    };
    let scene = case_used.load()?;
    let mut rig = scene.rig.clone();
    let full_sensor = rig.camera.sensor;
    rig.camera.sensor = resampled_sensor(
        &full_sensor,
        image_settings.width_px,
        image_settings.height_px,
    );
    let seed = settings.seed_for(STUDY, index);
    let render_settings = RenderSettings {
        spp: image_settings.spp,
        seed,
        window: PixelWindow::full(&rig.camera.sensor),
    };
    let film = render(&rig, &scene.world, &render_settings, &|_| {});
    let image = film.resolve(
        [rig.camera.sensor.width_px, rig.camera.sensor.height_px],
        image_settings.spp,
        seed,
    );
    let c = rig.camera.sensor.principal_point_px;
    let c = [c.x, c.y];
    let mut command = format!(
        "katoptra render {} -o out --spp {} --seed {seed}",
        case_used.scene.display(),
        image_settings.spp
    );
    for o in &case_used.overrides {
        command.push_str(&format!(" --set {o}"));
    }
    let stats = statistics(&image, c);
    let images = vec![
        StudyImage {
            name: format!("{index}-total"),
            description: format!("{}: total layer", case.name),
            image: to_rgb(&image, Layer::Total),
        },
        StudyImage {
            name: format!("{index}-ghost"),
            description: format!("{}: ghost layer", case.name),
            image: to_rgb(&image, Layer::Ghost),
        },
    ];
    Ok((
        RigImage {
            case: case.clone(),
            focus_override,
            seed,
            mirror_pixels: stats.mirror_pixels,
            mean_luminance: stats.mean,
            ghost_share: stats.ghost_share,
            azimuthal_contrast: stats.contrast,
            azimuthal_contrast_noise: stats.contrast_noise,
            command,
            images,
        },
        image,
        c,
    ))
}

struct Stats {
    mirror_pixels: usize,
    mean: Option<f64>,
    ghost_share: Option<f64>,
    contrast: Option<f64>,
    contrast_noise: Option<f64>,
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

fn statistics(image: &RenderedImage, c: [f64; 2]) -> Stats {
    let mut n = 0usize;
    let mut sum = 0.0;
    let mut direct = 0.0;
    let mut ghost = 0.0;
    // Per ring: sum Y, sum Y^2, sum var.
    let mut rings = Rings::new(c, RING_PX);
    for (x, y, i) in mirror_pixels(&[image]) {
        let yt = luminance(image.layer(Layer::Total)[i]);
        n += 1;
        sum += yt;
        direct += luminance(image.layer(Layer::Direct)[i]);
        ghost += luminance(image.layer(Layer::Ghost)[i]);
        let var = luminance_variance(image.layer_variance(Layer::Total)[i]);
        rings.add(x, y, [yt, yt * yt, var]);
    }
    let mut contrast = Vec::new();
    let mut noise = Vec::new();
    for (_, count, [s, s2, var]) in rings.populated() {
        let m = s / count;
        if m <= 0.0 {
            continue;
        }
        let var_y = (s2 / count - m * m).max(0.0);
        contrast.push(var_y.sqrt() / m);
        noise.push((var / count).sqrt() / m);
    }
    Stats {
        mirror_pixels: n,
        mean: (n > 0).then(|| sum / n as f64),
        ghost_share: (direct + ghost > 0.0).then(|| ghost / (direct + ghost)),
        contrast: median(contrast),
        contrast_noise: median(noise),
    }
}

fn compare(
    a: &RenderedImage,
    b: &RenderedImage,
    c: [f64; 2],
) -> (usize, Option<f64>, Option<f64>, Vec<[f64; 4]>) {
    // Per ring: sum diff^2, sum var, sum mean.
    let mut rings = Rings::new(c, 4.0 * RING_PX);
    let (mut n, mut d2, mut var, mut mean) = (0usize, 0.0, 0.0, 0.0);
    for (x, y, i) in mirror_pixels(&[a, b]) {
        let ya = luminance(a.layer(Layer::Total)[i]);
        let yb = luminance(b.layer(Layer::Total)[i]);
        let v = luminance_variance(a.layer_variance(Layer::Total)[i])
            + luminance_variance(b.layer_variance(Layer::Total)[i]);
        n += 1;
        d2 += (ya - yb).powi(2);
        var += v;
        mean += 0.5 * (ya + yb);
        rings.add(x, y, [(ya - yb).powi(2), v, 0.5 * (ya + yb)]);
    }
    let by_radius = rings
        .populated()
        .filter(|(_, _, s)| s[2] > 0.0)
        .map(|(k, count, [d2, v, mean])| {
            let m = mean / count;
            [
                k as f64 * 4.0 * RING_PX,
                (k + 1) as f64 * 4.0 * RING_PX,
                (d2 / count).sqrt() / m,
                (v / count).sqrt() / m,
            ]
        })
        .collect();
    if n == 0 || mean <= 0.0 {
        return (n, None, None, by_radius);
    }
    let m = mean / n as f64;
    (
        n,
        Some((d2 / n as f64).sqrt() / m),
        Some((var / n as f64).sqrt() / m),
        by_radius,
    )
}

/// Work-item index of the repeated renders (seeds distinct from the cases' own).
const REPEAT_INDEX: u64 = 1000;

/// Renders every case; compares the first two (which must share a sensor) when given, with
/// the noise floor measured from a second render of each.
pub fn run(cases: &[Case], settings: &Settings) -> Result<ImageStudy, StudyError> {
    let image_settings = ImageSettings::from_settings(settings);
    let mut rigs = Vec::new();
    let mut rendered = Vec::new();
    for (i, case) in cases.iter().enumerate() {
        let (rig, image, c) = render_case(case, i as u64, &image_settings, settings)?;
        rigs.push(rig);
        rendered.push((image, c));
    }
    let comparison = match (rendered.first(), rendered.get(1)) {
        (Some((a, c)), Some((b, _))) if a.window == b.window => {
            let (common_pixels, diff, variance_floor, by_radius) = compare(a, b, *c);
            let repeat = |k: usize, image: &RenderedImage| -> Result<Option<f64>, StudyError> {
                let (_, again, _) = render_case(
                    &cases[k],
                    REPEAT_INDEX + k as u64,
                    &image_settings,
                    settings,
                )?;
                Ok(compare(image, &again, *c).1)
            };
            let d_aa = repeat(0, a)?;
            let d_bb = repeat(1, b)?;
            let noise = match (d_aa, d_bb) {
                (Some(x), Some(y)) => Some(((x * x + y * y) / 2.0).sqrt()),
                _ => None,
            };
            Some(ImageComparison {
                a: rigs[0].case.name.clone(),
                b: rigs[1].case.name.clone(),
                common_pixels,
                relative_rms_difference: diff,
                relative_noise_floor: noise,
                relative_variance_floor: variance_floor,
                by_radius,
            })
        }
        _ => None,
    };
    Ok(ImageStudy {
        settings: image_settings,
        rigs,
        comparison,
    })
}
