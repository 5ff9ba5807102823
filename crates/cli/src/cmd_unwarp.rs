//! `katoptra unwarp`: an omni image (rendered or real) to a panorama or a perspective view,
//! through the paper's Eq. 2 or a model fitted to the simulator's mapping
//! (docs/unwarping.md).

use crate::Failure;
use crate::args::{
    PROCESS_BASE_BYTES, Problems, bundled_scenes_dir, memory_check, output_dir_problem,
    output_is_input, scene_inputs, scene_not_found,
};
use katoptra_analysis::unwarp::{
    FitOptions, ImageGeometry, OmniImage, PaperFocal, PaperModel, RgbImage, UnwarpModel, View,
    fit_model, unwarp_counted,
};
use katoptra_output::image_out::encode_png;
use katoptra_output::write_atomic;
use katoptra_scene::num;
use katoptra_trace::render::resampled_sensor;
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct UnwarpArgs {
    /// The omni image: a PNG (or another format the `image` crate reads; integer images are
    /// sRGB-decoded) covering the scene's sensor grid or a resampling of it with the same
    /// aspect ratio, or the renderer's `render.exr` (its `total` layer; a crop keeps its place
    /// on the sensor through the EXR data window).
    pub image: PathBuf,
    /// The scene file of the rig that took the image (JSON).
    #[arg(long, value_name = "SCENE")]
    pub scene: Option<PathBuf>,
    /// Unwarp to a panorama: azimuth left to right, elevation top to bottom.
    #[arg(long)]
    pub panorama: bool,
    /// Unwarp to a pinhole view looking at azimuth AZ, elevation EL (degrees) with a
    /// horizontal field of view FOV (degrees); world up (-z) is up.
    #[arg(long, value_name = "AZ,EL,FOV", allow_hyphen_values = true)]
    pub perspective: Option<String>,
    /// Output PNG (default: next to IMAGE, `<stem>-panorama.png` or `<stem>-perspective.png`).
    #[arg(short = 'o', long = "output", value_name = "FILE")]
    pub output: Option<PathBuf>,
    /// `paper`: Eq. 2 of Lin and Bajcsy (2001) with f_p = s_i, the sensor distance (the lens
    /// centre as the pinhole); `paper-f`: Eq. 2 with f_p = f, the focal length (the front
    /// focal point as the pinhole); `fitted`: elevation(image radius) fitted to the rig's
    /// traced chief rays (footprints when chief rays do not reflect). Default: paper.
    #[arg(long, value_name = "MODEL")]
    pub model: Option<String>,
    /// Output width in pixels (default: panorama 1440, perspective 640).
    #[arg(long, value_name = "PX")]
    pub width: Option<String>,
    /// Output height in pixels (default: panorama, the same degrees per pixel as across;
    /// perspective, 3/4 of the width).
    #[arg(long, value_name = "PX")]
    pub height: Option<String>,
    /// Panorama azimuths, degrees (default -180,180).
    #[arg(
        long = "azimuth-range",
        value_name = "LO,HI",
        allow_hyphen_values = true
    )]
    pub azimuth_range: Option<String>,
    /// Panorama elevations, degrees (default: the model's range).
    #[arg(
        long = "elevation-range",
        value_name = "LO,HI",
        allow_hyphen_values = true
    )]
    pub elevation_range: Option<String>,
    /// Override a scene value: `path=value` (repeatable), e.g.
    /// `--set camera.focus_distance_mm=1505` (what the image was rendered with).
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub set: Vec<String>,
}

/// An omni image read from a file, placed on a pixel grid of `grid_px`.
struct InputImage {
    omni: OmniImage,
    grid_px: [u32; 2],
    exr: bool,
}

/// sRGB electro-optical transfer function (IEC 61966-2-1).
fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

const MAX_PIXELS: u64 = 1 << 28;

/// `katoptra unwarp`'s peak memory, bytes: `BASE_BYTES` plus the larger of reading the image
/// ([`ImageHeader::read_bytes_per_px`] a pixel) and making the view (the image's
/// [`KEPT_BYTES_PER_PX`] and the view's [`VIEW_BYTES_PER_PX`]), each checked with
/// [`memory_check`] on what sets its size. Measured on the Figure 3 scene with
/// `/usr/bin/time -v` (maximum resident set) and `/proc/PID/status` (`VmPeak`, the address
/// space that `ulimit -v` limits), at two sizes each: a 64 x 64 px panorama of 8-bit RGB
/// noise PNGs of 3840 x 2465 and 7680 x 4930 px (228072 and 893464 kB resident), and 8192 x
/// 4096 and 8192 x 8192 px panoramas of the larger one (1168248 and 1804776 kB resident,
/// 1507912 and 2275268 kB of address space). The base is the other commands' (a 64 x 64 px
/// view of a 768 x 493 px PNG: 66796 kB resident); about 200 MB more of address space
/// (273272 kB in all) are the threads' stacks and the allocator's arenas, mapped but unused.
const BASE_BYTES: u64 = PROCESS_BASE_BYTES;

/// Bytes a pixel of the image while it is read, beyond its decoded samples: the RGB `f32`
/// copy and the linear pixels (12 each; the decoded samples are freed before the second).
/// Measured 24.6 bytes a pixel of an 8-bit RGB PNG, and 129.4 of the renderer's `render.exr`
/// (27 `f32` channels, all kept while the three are copied: 108 + 24 = 132), at `--scale 2`
/// and `--scale 3` of the Figure 3 sensor.
const READ_BYTES_PER_PX: u64 = 24;

/// Bytes a pixel of the image kept while the view is made (`f32` RGB).
const KEPT_BYTES_PER_PX: u64 = 12;

/// Bytes a pixel of the view: its `f32` RGB (12), the 8-bit samples (3) and the PNG's buffer
/// as it grows (capacity up to twice the file). Measured 19.4 bytes resident and 23.4 of
/// address space for the noise panoramas (their PNG is 2.2 bytes a pixel); 13.4 of address
/// space for a uniform one (4096 x 2048 and 8192 x 4096 px), 24.3 before the view was
/// written in place.
const VIEW_BYTES_PER_PX: u64 = 24;

/// What an image's header says, before any pixel is decoded.
struct ImageHeader {
    width: u32,
    height: u32,
    /// Peak bytes a pixel while it is read: [`READ_BYTES_PER_PX`] and the decoded samples
    /// still held then, the sum over an EXR layer's channels (the reader keeps all of them),
    /// for other images what their color type has beyond one `f32` RGB copy.
    read_bytes_per_px: u64,
}

impl ImageHeader {
    /// Peak bytes while the image is read.
    fn read_bytes(&self) -> u64 {
        let pixels = u64::from(self.width) * u64::from(self.height);
        BASE_BYTES.saturating_add(pixels.saturating_mul(self.read_bytes_per_px))
    }
}

fn size_problem(shown: &str, w: u64, h: u64) -> Option<String> {
    (w == 0
        || h == 0
        || w.saturating_mul(h) > MAX_PIXELS
        || w > u32::MAX.into()
        || h > u32::MAX.into())
    .then(|| format!("{shown}: unusable image size {w} x {h}"))
}

/// The EXR's first flat layer: its size and the bytes a pixel of all its channels.
fn exr_header(path: &Path, shown: &str) -> Result<ImageHeader, String> {
    let meta = exr::meta::MetaData::read_from_file(path, false)
        .map_err(|e| format!("{shown}: cannot read the EXR: {e}"))?;
    let header = meta
        .headers
        .iter()
        .find(|h| !h.deep)
        .ok_or_else(|| format!("{shown}: no flat (non-deep) layer in the EXR"))?;
    let (w, h) = (
        header.layer_size.width() as u64,
        header.layer_size.height() as u64,
    );
    if let Some(problem) = size_problem(shown, w, h) {
        return Err(problem);
    }
    let sample_bytes: u64 = header
        .channels
        .list
        .iter()
        .map(|c| c.sample_type.bytes_per_sample() as u64)
        .sum();
    Ok(ImageHeader {
        width: w as u32,
        height: h as u32,
        read_bytes_per_px: sample_bytes + READ_BYTES_PER_PX,
    })
}

/// An image's linear pixels as read, with what a message needs to name one of its samples:
/// the row length, the data window's offset in the file's pixel coordinates, and the names
/// of its three channels.
struct Samples<'a> {
    pixels: &'a [[f32; 3]],
    width: u32,
    offset: [u32; 2],
    names: [&'a str; 3],
}

impl Samples<'_> {
    /// Channel `k` of pixel `i` as a message names it: "pixel (10, 20) (R = NaN)".
    fn named(&self, i: usize, k: usize) -> String {
        let w = self.width.max(1) as usize;
        format!(
            "pixel ({}, {}) ({} = {})",
            (i % w) as u64 + u64::from(self.offset[0]),
            (i / w) as u64 + u64::from(self.offset[1]),
            self.names[k],
            self.pixels[i][k]
        )
    }
}

/// The number of pixels with a non-finite channel, and the first (its index, channel name and
/// value), as a problem naming the file: an omni image's values are radiances or display
/// levels, and a NaN or infinity in one is a damaged file (`render` writes none), not a
/// colour. Before, an EXR's NaN became black (`max(0.0)`) and an infinity white, each counted
/// as sampled from the image.
fn non_finite_problem(shown: &str, image: &Samples) -> Option<String> {
    let bad = |p: &[f32; 3]| p.iter().any(|c| !c.is_finite());
    let first = image.pixels.iter().position(bad)?;
    let count = image.pixels.iter().filter(|p| bad(p)).count();
    let k = image.pixels[first]
        .iter()
        .position(|c| !c.is_finite())
        .unwrap_or(0);
    Some(format!(
        "{shown}: {count} of {} pixels are not finite (NaN or infinite), the first at {}; an omni image must hold finite values",
        image.pixels.len(),
        image.named(first, k)
    ))
}

/// A note on the negative values of a linear (EXR) image, when it has any: the count, and
/// the most negative (its pixel, channel and value). They are kept and resampled as they are,
/// as a linear resampler must (a filter's negative lobes or a denoiser's undershoot cancel
/// part of their neighbours' light); the PNG the view is written to then clips what is below
/// 0 to black, as it clips what is above 1 to white (`image_out::srgb_oetf`). Before, every
/// negative value was raised to 0 before resampling, adding light, without a word.
fn negative_note(shown: &str, image: &Samples) -> Option<String> {
    let pixels = image.pixels;
    let count = pixels.iter().filter(|p| p.iter().any(|&c| c < 0.0)).count();
    let (i, k, _) = pixels
        .iter()
        .enumerate()
        .flat_map(|(i, p)| p.iter().enumerate().map(move |(k, &c)| (i, k, c)))
        .filter(|&(_, _, c)| c < 0.0)
        .min_by(|a, b| a.2.total_cmp(&b.2))?;
    Some(format!(
        "note: {shown}: {count} of {} pixels have a negative value, the most negative at {}; they are resampled as they are, and the PNG clips the view's values below 0 to black",
        pixels.len(),
        image.named(i, k)
    ))
}

fn read_exr(path: &Path, shown: &str) -> Result<InputImage, String> {
    use exr::prelude::*;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .map_err(|e| format!("{shown}: cannot read the EXR: {e}"))?;
    let layer = &image.layer_data;
    let (w, h) = (layer.size.width(), layer.size.height());
    if let Some(problem) = size_problem(shown, w as u64, h as u64) {
        return Err(problem);
    }
    let channel = |name: &str| -> Option<Vec<f32>> {
        layer
            .channel_data
            .list
            .iter()
            .find(|c| c.name.to_string() == name)
            .map(|c| c.sample_data.values_as_f32().collect())
    };
    let (rgb, names) = match (channel("total.R"), channel("total.G"), channel("total.B")) {
        (Some(r), Some(g), Some(b)) => ([r, g, b], ["total.R", "total.G", "total.B"]),
        _ => match (channel("R"), channel("G"), channel("B")) {
            (Some(r), Some(g), Some(b)) => ([r, g, b], ["R", "G", "B"]),
            _ => {
                return Err(format!(
                    "{shown}: no total.R/G/B (or R/G/B) channels in the EXR"
                ));
            }
        },
    };
    let pixels: Vec<[f32; 3]> = (0..w * h)
        .map(|i| std::array::from_fn(|k| rgb[k][i]))
        .collect();
    drop(rgb);
    let display = image.attributes.display_window;
    let pos = layer.attributes.layer_position;
    let dx = pos.x() as i64 - display.position.x() as i64;
    let dy = pos.y() as i64 - display.position.y() as i64;
    let (dw, dh) = (display.size.width() as i64, display.size.height() as i64);
    if dx < 0 || dy < 0 || dx + w as i64 > dw || dy + h as i64 > dh {
        return Err(format!(
            "{shown}: the data window ({} x {} at {dx}, {dy}) is not inside the display window ({dw} x {dh})",
            w, h
        ));
    }
    let offset = [dx as u32, dy as u32];
    let samples = Samples {
        pixels: &pixels,
        width: w as u32,
        offset,
        names,
    };
    if let Some(problem) = non_finite_problem(shown, &samples) {
        return Err(problem);
    }
    if let Some(note) = negative_note(shown, &samples) {
        eprintln!("{note}");
    }
    let image = RgbImage::from_pixels(w as u32, h as u32, pixels)
        .ok_or_else(|| format!("{shown}: the image has no pixels"))?;
    Ok(InputImage {
        omni: OmniImage {
            image,
            offset_px: offset,
        },
        grid_px: [dw as u32, dh as u32],
        exr: true,
    })
}

fn open_other(
    path: &Path,
    shown: &str,
) -> Result<image::ImageReader<std::io::BufReader<std::fs::File>>, String> {
    image::ImageReader::open(path)
        .and_then(|r| r.with_guessed_format())
        .map_err(|e| format!("{shown}: cannot read the image: {e}"))
}

/// Any other image's size and decoded color type, from its header.
fn other_header(path: &Path, shown: &str) -> Result<ImageHeader, String> {
    use image::ImageDecoder;
    let decoder = open_other(path, shown)?
        .into_decoder()
        .map_err(|e| format!("{shown}: cannot read the image: {e}"))?;
    let (w, h) = decoder.dimensions();
    if let Some(problem) = size_problem(shown, w.into(), h.into()) {
        return Err(problem);
    }
    // The decoded samples and the `f32` copy, then the two copies.
    let samples = u64::from(decoder.color_type().bytes_per_pixel());
    Ok(ImageHeader {
        width: w,
        height: h,
        read_bytes_per_px: samples.saturating_sub(KEPT_BYTES_PER_PX) + READ_BYTES_PER_PX,
    })
}

fn read_other(path: &Path, shown: &str) -> Result<InputImage, String> {
    let img = open_other(path, shown)?
        .decode()
        .map_err(|e| format!("{shown}: cannot read the image: {e}"))?;
    let (w, h) = (img.width(), img.height());
    if let Some(problem) = size_problem(shown, w.into(), h.into()) {
        return Err(problem);
    }
    use image::DynamicImage as D;
    let linear = matches!(img, D::ImageRgb32F(_) | D::ImageRgba32F(_));
    let rgb = img.to_rgb32f();
    drop(img);
    let pixels: Vec<[f32; 3]> = rgb
        .pixels()
        .map(|p| if linear { p.0 } else { p.0.map(srgb_to_linear) })
        .collect();
    drop(rgb);
    let samples = Samples {
        pixels: &pixels,
        width: w,
        offset: [0, 0],
        names: ["R", "G", "B"],
    };
    if let Some(problem) = non_finite_problem(shown, &samples) {
        return Err(problem);
    }
    let image = RgbImage::from_pixels(w, h, pixels)
        .ok_or_else(|| format!("{shown}: the image has no pixels"))?;
    Ok(InputImage {
        omni: OmniImage::full(image),
        grid_px: [w, h],
        exr: false,
    })
}

/// Reads the image, after its header passes `check` (the memory it needs to read).
fn read_image(
    path: &Path,
    check: impl FnOnce(&str, &ImageHeader) -> Option<String>,
) -> Result<InputImage, String> {
    let shown = path.display().to_string();
    match std::fs::metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(format!("{shown}: image file not found"));
        }
        Err(e) => return Err(format!("{shown}: cannot read: {e}")),
        Ok(m) if !m.is_file() => return Err(format!("{shown}: not a file")),
        Ok(_) => {}
    }
    let is_exr = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("exr"));
    let header = if is_exr {
        exr_header(path, &shown)?
    } else {
        other_header(path, &shown)?
    };
    if let Some(problem) = check(&shown, &header) {
        return Err(problem);
    }
    if is_exr {
        read_exr(path, &shown)
    } else {
        read_other(path, &shown)
    }
}

/// Problems with the output file, found without creating anything.
fn output_problem(path: &Path) -> Option<String> {
    let shown = path.display();
    let ext_ok = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if !ext_ok {
        return Some(format!("-o {shown}: the file name must end in .png"));
    }
    if path.is_dir() {
        return Some(format!("-o {shown}: is a directory"));
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    match std::fs::metadata(&dir) {
        Ok(m) if m.is_dir() => None,
        Ok(_) => Some(format!("-o {shown}: {} is not a directory", dir.display())),
        Err(_) => Some(format!(
            "-o {shown}: the directory {} does not exist",
            dir.display()
        )),
    }
}

/// The largest side of an unwarped view.
const MAX_VIEW_PX: u64 = 16384;

fn range(p: &mut Problems, flag: &str, value: &str) -> Option<[f64; 2]> {
    let v = p.numbers(flag, value, 2, "LO,HI (two numbers, degrees)")?;
    if v[1] <= v[0] {
        p.push(flag, format!("LO must be below HI, got {value:?}"));
        return None;
    }
    Some([v[0], v[1]])
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum ModelChoice {
    Paper(PaperFocal),
    Fitted,
}

pub fn run(args: UnwarpArgs) -> Result<(), Failure> {
    let mut p = Problems::default();
    let model_choice = match args.model.as_deref().map(str::trim) {
        None | Some("paper") => Some(ModelChoice::Paper(PaperFocal::ImageDistance)),
        Some("paper-f") => Some(ModelChoice::Paper(PaperFocal::FocalLength)),
        Some("fitted") => Some(ModelChoice::Fitted),
        Some(other) => {
            p.push(
                "--model",
                format!("expected paper, paper-f or fitted, got {other:?}"),
            );
            None
        }
    };
    let perspective = args
        .perspective
        .as_deref()
        .and_then(|v| p.numbers("--perspective", v, 3, "AZ,EL,FOV (three numbers, degrees)"));
    match (args.panorama, &args.perspective) {
        (true, Some(_)) => p.push(
            "--panorama",
            "give either --panorama or --perspective, not both",
        ),
        (false, None) => p.push(
            "--panorama",
            "give the view: --panorama or --perspective AZ,EL,FOV",
        ),
        _ => {}
    }
    if !args.panorama {
        if args.azimuth_range.is_some() {
            p.push("--azimuth-range", "only with --panorama");
        }
        if args.elevation_range.is_some() {
            p.push("--elevation-range", "only with --panorama");
        }
    }
    let az_range = args
        .azimuth_range
        .as_deref()
        .and_then(|v| range(&mut p, "--azimuth-range", v));
    if let Some([a0, a1]) = az_range
        && a1 - a0 > 360.0
    {
        p.push(
            "--azimuth-range",
            format!("spans more than 360 deg ({a0}..{a1})"),
        );
    }
    let el_range = args
        .elevation_range
        .as_deref()
        .and_then(|v| range(&mut p, "--elevation-range", v));
    if let Some([e0, e1]) = el_range
        && (e0 < -90.0 || e1 > 90.0)
    {
        p.push(
            "--elevation-range",
            format!("must lie within -90..90 deg, got {e0}..{e1}"),
        );
    }
    let width = args
        .width
        .as_deref()
        .and_then(|v| p.pixels("--width", v, MAX_VIEW_PX));
    let height = args
        .height
        .as_deref()
        .and_then(|v| p.pixels("--height", v, MAX_VIEW_PX));
    let output = args.output.clone().unwrap_or_else(|| {
        let stem = args
            .image
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "omni".into());
        let kind = if args.panorama {
            "panorama"
        } else {
            "perspective"
        };
        args.image
            .parent()
            .unwrap_or(Path::new(""))
            .join(format!("{stem}-{kind}.png"))
    });
    if let Some(problem) = output_problem(&output) {
        p.0.push(problem);
    }
    let mut inputs = vec![(
        "the omni image being unwarped".to_string(),
        args.image.as_path(),
    )];
    if let Some(scene) = &args.scene {
        inputs.push(("the scene file".to_string(), scene.as_path()));
    }
    p.0.extend(output_is_input("-o", &output, &inputs));
    let input = match read_image(&args.image, |shown, header| {
        memory_check(
            shown,
            &format!("reading a {} x {} px image", header.width, header.height),
            header.read_bytes(),
            &format!("about {} bytes a pixel", header.read_bytes_per_px),
        )
    }) {
        Ok(i) => Some(i),
        Err(e) => {
            p.0.push(e);
            None
        }
    };
    let scene = match &args.scene {
        None => {
            p.push(
                "--scene",
                "required: the scene file of the rig that took the image",
            );
            None
        }
        Some(path) => match katoptra_scene::load_scene(path, &args.set) {
            Ok(s) => Some(s),
            Err(errors) => {
                p.0.extend(errors.0.iter().map(|e| e.to_string()));
                None
            }
        },
    };
    if let Some(scene) = &scene {
        p.0.extend(output_is_input("-o", &output, &scene_inputs(scene)));
    }
    // The image's pixel grid: the scene's sensor or a resampling of it.
    let mut geometry = None;
    if let (Some(scene), Some(input)) = (&scene, &input) {
        let sensor = scene.rig.camera.sensor;
        let [gw, gh] = input.grid_px;
        if [gw, gh] == [sensor.width_px, sensor.height_px] {
            geometry = Some(ImageGeometry::of_sensor(&sensor));
        } else {
            let a_image = gw as f64 / gh as f64;
            let a_sensor = sensor.width_px as f64 / sensor.height_px as f64;
            if (a_image / a_sensor - 1.0).abs() <= 0.01 {
                geometry = Some(ImageGeometry::of_sensor(&resampled_sensor(&sensor, gw, gh)));
            } else {
                p.0.push(format!(
                    "{}: the image grid is {gw} x {gh} px but the scene's sensor is {} x {} px; give the full sensor grid or a resampling of it with the same aspect ratio",
                    args.image.display(),
                    sensor.width_px,
                    sensor.height_px
                ));
            }
        }
    }
    // The model (Eq. 2 needs a cone).
    let mut model = None;
    if let (Some(scene), Some(geometry), Some(ModelChoice::Paper(focal))) =
        (&scene, geometry, model_choice)
    {
        match PaperModel::for_rig(&scene.rig, focal, geometry) {
            Some(m) => model = Some(UnwarpModel::Paper(m)),
            None => p.push(
                "--model",
                "paper: Eq. 2 is the cone's model and the scene's mirror is not a cone; use --model fitted",
            ),
        }
    }
    // The view, as far as it can be checked before the model is known.
    let make_view = |model_range: [f64; 2]| -> View {
        if let Some(v) = &perspective {
            let w = width.unwrap_or_else(|| height.map_or(640, |h| (h * 4).div_ceil(3)));
            let h = height.unwrap_or_else(|| (w * 3).div_ceil(4).max(1));
            View::Perspective {
                azimuth_deg: v[0],
                elevation_deg: v[1],
                horizontal_fov_deg: v[2],
                width_px: w,
                height_px: h,
            }
        } else {
            let az = az_range.unwrap_or([-180.0, 180.0]);
            let el = el_range.unwrap_or(model_range);
            let w = width.unwrap_or(1440);
            let deg_per_px = (az[1] - az[0]) / w as f64;
            let h =
                height.unwrap_or_else(|| (((el[1] - el[0]) / deg_per_px).round() as u32).max(1));
            View::Panorama {
                azimuth_range_deg: az,
                elevation_range_deg: el,
                width_px: w,
                height_px: h,
            }
        }
    };
    let mut view_too_wide = false;
    if perspective.is_some() {
        for problem in make_view([0.0, 1.0]).problems() {
            p.push("--perspective", problem);
        }
        // A width derived from --height at 4:3 within the limit too (--height 16384 made a
        // 21846 px wide view).
        if let (None, Some(h)) = (width, height) {
            let derived = (u64::from(h) * 4).div_ceil(3);
            if derived > MAX_VIEW_PX {
                p.push(
                    "--width",
                    format!(
                        "not given, and at --height's {h} px the 4:3 perspective view would be {derived} px wide; at most {MAX_VIEW_PX}: give --width"
                    ),
                );
                view_too_wide = true;
            }
        }
    }
    // The view's memory, now when its size does not depend on the model (a perspective
    // view, or a panorama of a given height), else once the model is known.
    let image_px = input.as_ref().map_or(0, |i| {
        u64::from(i.omni.image.width) * u64::from(i.omni.image.height)
    });
    let view_memory = |view: &View| {
        let flag = match (width.is_some(), height.is_some()) {
            (true, false) => "--width",
            (false, true) => "--height",
            _ => "--width/--height",
        };
        let (w, h) = (view.width(), view.height());
        let view_px = u64::from(w) * u64::from(h);
        memory_check(
            flag,
            &format!("a {w} x {h} px view"),
            BASE_BYTES
                .saturating_add(view_px.saturating_mul(VIEW_BYTES_PER_PX))
                .saturating_add(image_px.saturating_mul(KEPT_BYTES_PER_PX)),
            &format!(
                "about {VIEW_BYTES_PER_PX} bytes a pixel, and {KEPT_BYTES_PER_PX} a pixel of the image"
            ),
        )
    };
    let view_size_known = perspective.is_some() || (args.panorama && height.is_some());
    if view_size_known
        && !view_too_wide
        && let Some(problem) = view_memory(&make_view([0.0, 1.0]))
    {
        p.0.push(problem);
    }
    if !p.0.is_empty() {
        return Err(Failure::Input(p.0));
    }
    let (Some(scene), Some(input), Some(geometry), Some(choice)) =
        (scene, input, geometry, model_choice)
    else {
        return Err(Failure::Internal(anyhow::anyhow!(
            "inputs missing after validation"
        )));
    };
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    let model = match (model, choice) {
        (Some(m), _) => m,
        (None, _) => {
            let options = FitOptions::new(scene.run.seed);
            match fit_model(&scene.rig, &geometry, &options) {
                Some(f) => UnwarpModel::Fitted(f),
                None => {
                    return Err(Failure::Input(vec![
                        "--model fitted: no pixel of the sensor sees the world through the mirror; nothing to fit".into(),
                    ]));
                }
            }
        }
    };
    let view = make_view(model.elevation_range_deg());
    // A panorama's elevations are the model's, from the scene, unless --elevation-range gave
    // them: then the scene is named, not a flag that was not given.
    let from_scene = |m: String| {
        format!(
            "--scene: {m} (no --elevation-range was given, so this is the {} model's range for the scene's rig{})",
            model.key(),
            if matches!(model, UnwarpModel::Paper(_)) {
                ": the circle about camera.sensor.principal_point_px that fits on the sensor"
            } else {
                ""
            }
        )
    };
    let mut problems: Vec<String> = view
        .problems()
        .into_iter()
        .map(|m| match (args.panorama, el_range) {
            (false, _) => format!("--perspective: {m}"),
            (true, Some(_)) => format!("--elevation-range: {m}"),
            (true, None) => from_scene(m),
        })
        .collect();
    // A panorama's derived height (the same degrees per pixel as across) within the limit.
    if let View::Panorama {
        azimuth_range_deg: [a0, a1],
        elevation_range_deg: [e0, e1],
        width_px,
        ..
    } = view
        && height.is_none()
    {
        let derived = (e1 - e0) / ((a1 - a0) / f64::from(width_px));
        if derived.is_nan() || derived.round() > MAX_VIEW_PX as f64 {
            problems.push(format!(
                "--height: not given, and at --width's {width_px} px over azimuths {}..{} deg the panorama of elevations {}..{} deg would be {} px tall; at most {MAX_VIEW_PX}: give --height",
                num(a0),
                num(a1),
                num(e0),
                num(e1),
                num(derived.round())
            ));
        }
    }
    if !view_size_known
        && problems.is_empty()
        && let Some(problem) = view_memory(&view)
    {
        problems.push(problem);
    }
    if !problems.is_empty() {
        return Err(Failure::Input(problems));
    }
    let (image, covered_px) = unwarp_counted(&input.omni, &model, &view);
    let view_px = u64::from(view.width()) * u64::from(view.height());
    // A PNG input is already display-referred; an EXR is linear radiance, shown with the
    // scene's exposure as `render` does.
    let exposure = if input.exr {
        scene.run.exposure_ev
    } else {
        0.0
    };
    let bytes = encode_png(&image.pixels, image.width, image.height, exposure, 8)
        .map_err(|e| Failure::Output(format!("{}: {e}", output.display())))?;
    write_atomic(&output, &bytes)?;
    if covered_px == 0 {
        let [lo, hi] = model.elevation_range_deg();
        eprintln!(
            "warning: no pixel of the view sees the omni image, so {} is black: the model covers elevations {lo:.2}..{hi:.2} deg{}",
            output.display(),
            if input.omni.image.width < input.grid_px[0]
                || input.omni.image.height < input.grid_px[1]
            {
                ", and the image only its window of the sensor"
            } else {
                ""
            }
        );
    }
    println!(
        "unwarped {} ({} x {} px at ({}, {}) on a {} x {} grid) with {}: {} x {} px {} ({covered_px} of {view_px} px, {:.1} %, from the omni image); wrote {}",
        args.image.display(),
        input.omni.image.width,
        input.omni.image.height,
        input.omni.offset_px[0],
        input.omni.offset_px[1],
        input.grid_px[0],
        input.grid_px[1],
        model.describe(),
        view.width(),
        view.height(),
        match view {
            View::Panorama {
                azimuth_range_deg: a,
                elevation_range_deg: e,
                ..
            } => format!(
                "panorama, azimuth {:.2}..{:.2} deg, elevation {:.2}..{:.2} deg",
                a[0], a[1], e[0], e[1]
            ),
            View::Perspective {
                azimuth_deg,
                elevation_deg,
                horizontal_fov_deg,
                ..
            } => format!(
                "perspective at azimuth {azimuth_deg} deg, elevation {elevation_deg} deg, horizontal field {horizontal_fov_deg} deg"
            ),
        },
        100.0 * covered_px as f64 / view_px.max(1) as f64,
        output.display()
    );
    Ok(())
}

#[derive(Debug, clap::Args)]
pub struct UnwarpStudyArgs {
    /// Dot-grid scenes for the Figure 9 experiment (default: the bundled Figure 3 and
    /// Figure 2 dot scenes, scenes/lin-bajcsy-2001-fig{3,2}-dots.json).
    pub scenes: Vec<PathBuf>,
    /// Output directory (created if missing): figure9-<scene stem>.json with its PNGs
    /// (figure9-<stem>-omni.png, -reference.png, -unwarped-<model>.png, -overlay-<model>.png)
    /// and, with --figure12, figure12.json with its PNGs.
    #[arg(short = 'o', long = "output", value_name = "DIR")]
    pub output: PathBuf,
    /// Fewer samples and smaller views (seconds; for tests).
    #[arg(long)]
    pub quick: bool,
    /// Random seed of the study (default 1, as `validate`).
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    pub seed: Option<String>,
    /// What the rig is focused on for the render: `board` (the board's meridional virtual
    /// image, the default), `scene` (as the scene file says), or a focus distance in mm.
    #[arg(long, value_name = "WHAT")]
    pub focus: Option<String>,
    /// Also the Figure 12 panoramas, of the stripes scenes given by --stripes.
    #[arg(long)]
    pub figure12: bool,
    /// Stripes scenes for --figure12 (repeatable; default: the bundled cone
    /// lin-bajcsy-2001-fig3-stripes.json and paraboloid lin-bajcsy-2001-fig11-paraboloid.json).
    #[arg(long = "stripes", value_name = "SCENE")]
    pub stripes: Vec<PathBuf>,
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "-".into(), |x| format!("{x:.digits$}"))
}

/// `katoptra unwarp-study`: the Figure 9 (and Figure 12) experiments, data and images.
pub fn run_study(args: UnwarpStudyArgs) -> Result<(), Failure> {
    use katoptra_analysis::studies::{Case, Settings};
    use katoptra_analysis::unwarp::{
        Figure9Options, FocusChoice, figure9_with, figure9_world_problems, figure12,
        figure12_world_problems,
    };
    let mut p = Problems::default();
    let seed = p.seed(args.seed.as_deref()).unwrap_or(1);
    let focus = match args.focus.as_deref().map(str::trim) {
        None | Some("board") => Some(FocusChoice::Board),
        Some("scene") => Some(FocusChoice::Scene),
        Some(v) => match v.parse::<f64>() {
            Ok(d) if d.is_finite() && d > 0.0 => Some(FocusChoice::DistanceMm { distance_mm: d }),
            _ => {
                p.push(
                    "--focus",
                    format!("expected board, scene or a distance in mm > 0, got {v:?}"),
                );
                None
            }
        },
    };
    let wants_bundled = args.scenes.is_empty() || (args.figure12 && args.stripes.is_empty());
    let bundled = if wants_bundled {
        bundled_scenes_dir()
    } else {
        PathBuf::new()
    };
    let scenes = if args.scenes.is_empty() {
        vec![
            bundled.join("lin-bajcsy-2001-fig3-dots.json"),
            bundled.join("lin-bajcsy-2001-fig2-dots.json"),
        ]
    } else {
        args.scenes.clone()
    };
    let stripes = if args.stripes.is_empty() {
        vec![
            bundled.join("lin-bajcsy-2001-fig3-stripes.json"),
            bundled.join("lin-bajcsy-2001-fig11-paraboloid.json"),
        ]
    } else {
        args.stripes.clone()
    };
    if !args.figure12 && !args.stripes.is_empty() {
        p.push("--stripes", "only with --figure12");
    }
    let checked = [
        (&scenes, args.scenes.is_empty()),
        (&stripes, args.stripes.is_empty()),
    ];
    for (list, is_bundled) in &checked[..if args.figure12 { 2 } else { 1 }] {
        for s in list.iter().filter(|s| !s.is_file()) {
            p.push("SCENE", scene_not_found(s, *is_bundled));
        }
    }
    if let Some(problem) = output_dir_problem(&args.output) {
        p.0.push(problem);
    }
    let settings = if args.quick {
        Settings::quick(seed)
    } else {
        Settings::full(seed)
    };
    let stem = |s: &Path| {
        s.file_stem()
            .map(|x| x.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    // Every scene's world against the study's views (dot lattices and stripes the views
    // cannot resolve, docs/unwarping.md), all reported before any study runs.
    let figure9_options = Figure9Options::from_settings(&settings);
    let stripes_flag = if args.stripes.is_empty() {
        "bundled stripes scene"
    } else {
        "--stripes"
    };
    let mut worlds: Vec<(&Path, &str, bool)> = scenes
        .iter()
        .map(|s| (s.as_path(), "SCENE", true))
        .collect();
    if args.figure12 {
        worlds.extend(stripes.iter().map(|s| (s.as_path(), stripes_flag, false)));
    }
    for (scene, flag, dots) in worlds.into_iter().filter(|w| w.0.is_file()) {
        let shown = scene.display();
        match Case::new(stem(scene), scene, &[]).load() {
            Err(e) => p.push(flag, e.message),
            Ok(loaded) => {
                let problems = if dots {
                    figure9_world_problems(&loaded.world, &figure9_options)
                } else {
                    figure12_world_problems(&loaded.world, &settings)
                };
                for problem in problems {
                    p.push(flag, format!("{shown}: {problem}"));
                }
                // The Figure 9 rigs refocused as --focus asks, checked here so that a
                // distance the lens cannot focus is blamed on the flag (it was on "--set
                // camera.focus_distance_mm", a flag never given, from inside the study).
                if let (true, Some(FocusChoice::DistanceMm { distance_mm })) = (dots, focus) {
                    let set = [format!("camera.focus_distance_mm={distance_mm}")];
                    if let Err(errors) = katoptra_scene::load_scene(scene, &set) {
                        for e in &errors.0 {
                            p.push(
                                "--focus",
                                format!(
                                    "{} mm: {shown} cannot be focused there: {}",
                                    num(distance_mm),
                                    e.message
                                ),
                            );
                        }
                    }
                }
            }
        }
    }
    if !p.0.is_empty() {
        return Err(Failure::Input(p.0));
    }
    let Some(focus) = focus else {
        return Err(Failure::Internal(anyhow::anyhow!(
            "focus missing after validation"
        )));
    };
    let mut results = Vec::new();
    for scene in &scenes {
        let case = Case::new(stem(scene), scene, &[]);
        let mut options = figure9_options;
        options.focus = focus;
        let start = std::time::Instant::now();
        let study = figure9_with(&case, &settings, &options)
            .map_err(|e| Failure::Input(vec![e.to_string()]))?;
        results.push((stem(scene), study, start.elapsed().as_secs_f64()));
    }
    let panoramas = if args.figure12 {
        let cases: Vec<Case> = stripes.iter().map(|s| Case::new(stem(s), s, &[])).collect();
        let start = std::time::Instant::now();
        let study = figure12(&cases, &settings).map_err(|e| Failure::Input(vec![e.to_string()]))?;
        Some((study, start.elapsed().as_secs_f64()))
    } else {
        None
    };
    std::fs::create_dir_all(&args.output).map_err(|e| {
        Failure::Output(format!(
            "{}: cannot create the directory: {e}",
            args.output.display()
        ))
    })?;
    for (name, study, seconds) in &results {
        let json = serde_json::to_string_pretty(study)
            .map_err(|e| Failure::Internal(anyhow::anyhow!("{e}")))?;
        write_atomic(
            &args.output.join(format!("figure9-{name}.json")),
            json.as_bytes(),
        )?;
        katoptra_output::unwarp_figures::write_figure9(
            &args.output,
            &format!("figure9-{name}-"),
            study,
        )?;
        println!(
            "figure9 {name}: {:.2} s; focus {} (s_i {:.4} mm); view {} x {} px, {:.4} deg/px; reference {}/{} dots (RMS {} px vs the grid)",
            seconds,
            study.focus_override.as_deref().unwrap_or("as in the scene"),
            study.sensor_distance_mm,
            study.view.width(),
            study.view.height(),
            study.view_deg_per_px,
            study.reference.dots_found,
            study.dots_total,
            fmt_opt(study.reference.vs_grid.rms_px, 3)
        );
        println!(
            "  model      found matched decoy  RMS px  RMS deg  MSE h px2  MSE v px2 | spots: n  RMS px  RMS deg | matched/dots (decoys) per row, top first"
        );
        for m in &study.models {
            let rows: Vec<String> = m
                .rows
                .iter()
                .map(|r| format!("{}/{} ({})", r.matched, r.dots, r.decoy_matches))
                .collect();
            println!(
                "  {:<9} {:>6} {:>7} {:>5} {:>7} {:>8} {:>10} {:>10} | {:>8} {:>7} {:>8} | {}",
                m.key,
                m.dots_found,
                m.dots_matched,
                m.decoy_matches,
                fmt_opt(m.image.rms_px, 3),
                fmt_opt(m.image.rms_deg, 3),
                fmt_opt(m.image.mse_horizontal_px2, 3),
                fmt_opt(m.image.mse_vertical_px2, 3),
                m.spot_centroids.pairs,
                fmt_opt(m.spot_centroids.rms_px, 3),
                fmt_opt(m.spot_centroids.rms_deg, 4),
                rows.join(" ")
            );
        }
    }
    if let Some((study, seconds)) = &panoramas {
        let json = serde_json::to_string_pretty(study)
            .map_err(|e| Failure::Internal(anyhow::anyhow!("{e}")))?;
        write_atomic(&args.output.join("figure12.json"), json.as_bytes())?;
        katoptra_output::unwarp_figures::write_figure12(&args.output, "figure12-", study)?;
        println!(
            "figure12: {seconds:.2} s; panorama {} x {} px",
            study.view.width(),
            study.view.height()
        );
        for m in &study.mirrors {
            println!(
                "  {:<36} {:<8} elevations {:.2}..{:.2} deg, {} px/deg; {} of {} stripe boundaries resolved ({} narrower than the panorama resolves left out), mean 10-90% width {} deg, mean modulation {}",
                m.case,
                m.mirror,
                m.elevation_range_deg[0],
                m.elevation_range_deg[1],
                fmt_opt(m.pixels_per_degree, 2),
                m.resolved_transitions,
                m.transitions.len(),
                m.unresolvable_transitions,
                fmt_opt(m.mean_width_deg, 3),
                fmt_opt(m.mean_modulation, 3)
            );
        }
    }
    Ok(())
}
