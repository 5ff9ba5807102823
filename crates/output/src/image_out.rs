//! Rendered images as files: sRGB PNG (8 or 16 bits, with an exposure) per layer and one
//! multi-layer OpenEXR with every linear layer and AOV (docs/rendering.md#files).
//!
//! Everything is encoded in memory first and then written with [`write_atomic_all`], so an
//! interrupted run leaves either the previous file or the complete new one.
//!
//! EXR channels (single part, `FLOAT` samples, ZIP compression, increasing line order;
//! OpenEXR's `layer.channel` naming, which tev, OpenImageIO, Nuke, Blender and the Python
//! `OpenEXR` module group into layers):
//!
//! | channels | content |
//! |---|---|
//! | `total.{R,G,B}`, `direct.*`, `ghost.*`, `unreflected.*` | linear radiance layers |
//! | `total_variance.{R,G,B}`, `direct_variance.*`, ... | variance of each pixel value |
//! | `world_direction.azimuth_deg`, `world_direction.elevation_deg` | mean world direction of the reflected samples |
//! | `mirror_fraction.Y` | fraction of the pixel's samples reflected by the mirror |
//!
//! The data window is the rendered window, the display window the whole sensor, so a crop
//! sits at its place on the sensor.

use crate::atomic::{OutputError, write_atomic_all};
use exr::prelude::*;
use katoptra_estimate::film::{Layer, RenderedImage};
use std::io::Cursor;
use std::path::{Path, PathBuf};

/// Name of the multi-layer EXR in the output directory.
pub const EXR_FILE_NAME: &str = "render.exr";

/// The EXR channel names of the azimuth, elevation and mirror-fraction AOVs.
pub const AZIMUTH_CHANNEL: &str = "world_direction.azimuth_deg";
pub const ELEVATION_CHANNEL: &str = "world_direction.elevation_deg";
pub const MIRROR_FRACTION_CHANNEL: &str = "mirror_fraction.Y";

/// The name of the variance layer of `layer` (`total_variance`, ...).
pub fn variance_layer_name(layer: Layer) -> String {
    format!("{}_variance", layer.name())
}

/// The sRGB opto-electronic transfer function (IEC 61966-2-1:1999, eq. for the encoding of
/// linear values): `12.92 v` for `v <= 0.0031308`, else `1.055 v^(1/2.4) - 0.055`. Input
/// clamped to `[0, 1]` (NaN to 0).
#[inline]
pub fn srgb_oetf(linear: f64) -> f64 {
    let v = if linear.is_nan() {
        0.0
    } else {
        linear.clamp(0.0, 1.0)
    };
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// PNG bytes of a linear RGB image (row-major, `width * height` pixels): each value times
/// `2^exposure_ev`, clamped to `[0, 1]`, sRGB-encoded and rounded to `bit_depth` (8 or 16)
/// bits.
pub fn encode_png(
    pixels: &[[f32; 3]],
    width: u32,
    height: u32,
    exposure_ev: f64,
    bit_depth: u8,
) -> std::result::Result<Vec<u8>, String> {
    use image::ImageEncoder;
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    if pixels.len() != width as usize * height as usize {
        return Err(format!(
            "{} pixels for a {width} x {height} image",
            pixels.len()
        ));
    }
    let gain = exposure_ev.exp2();
    let mut out = Vec::new();
    // zlib's default level with adaptive filtering, what libpng writes by default: for the
    // Figure 3 render (768 x 493) twice as fast as the best level for files 1.5 % larger
    // (docs/performance.md, "Changes measured").
    let encoder =
        PngEncoder::new_with_quality(&mut out, CompressionType::Default, FilterType::Adaptive);
    let result = match bit_depth {
        8 => {
            let bytes: Vec<u8> = pixels
                .iter()
                .flat_map(|p| p.map(|v| (srgb_oetf(v as f64 * gain) * 255.0).round() as u8))
                .collect();
            encoder.write_image(&bytes, width, height, image::ExtendedColorType::Rgb8)
        }
        16 => {
            // The encoder takes 16-bit samples in native byte order.
            let bytes: Vec<u8> = pixels
                .iter()
                .flat_map(|p| p.map(|v| (srgb_oetf(v as f64 * gain) * 65535.0).round() as u16))
                .flat_map(u16::to_ne_bytes)
                .collect();
            encoder.write_image(&bytes, width, height, image::ExtendedColorType::Rgb16)
        }
        other => return Err(format!("PNG bit depth must be 8 or 16, got {other}")),
    };
    result.map_err(|e| e.to_string())?;
    Ok(out)
}

/// The bytes of the multi-layer EXR of a rendered image. `comments` goes into the header's
/// `comments` attribute (scene, seed, samples per pixel); nothing time- or machine-dependent
/// is written, so the same image gives the same bytes.
pub fn encode_exr(image: &RenderedImage, comments: &str) -> std::result::Result<Vec<u8>, String> {
    let w = image.width() as usize;
    let h = image.height() as usize;
    let n = w * h;
    let mut channels: Vec<AnyChannel<FlatSamples>> = Vec::new();
    let mut push_rgb = |name: &str, data: &[[f32; 3]]| {
        for (c, suffix) in ["R", "G", "B"].iter().enumerate() {
            let values: Vec<f32> = data.iter().map(|p| p[c]).collect();
            channels.push(AnyChannel::new(
                format!("{name}.{suffix}").as_str(),
                FlatSamples::F32(values),
            ));
        }
    };
    for layer in Layer::ALL {
        push_rgb(layer.name(), image.layer(layer));
        push_rgb(&variance_layer_name(layer), image.layer_variance(layer));
    }
    for (name, data) in [
        (AZIMUTH_CHANNEL, &image.azimuth_deg),
        (ELEVATION_CHANNEL, &image.elevation_deg),
        (MIRROR_FRACTION_CHANNEL, &image.mirror_fraction),
    ] {
        channels.push(AnyChannel::new(name, FlatSamples::F32(data.clone())));
    }
    if channels.iter().any(|c| c.sample_data.len() != n) {
        return Err("layer sizes do not match the image size".into());
    }
    let mut attributes = LayerAttributes {
        layer_position: Vec2(image.window.x0 as i32, image.window.y0 as i32),
        software_name: Some(Text::from(
            format!("katoptra {}", env!("CARGO_PKG_VERSION")).as_str(),
        )),
        ..LayerAttributes::default()
    };
    if !comments.is_empty() {
        attributes.comments = Some(Text::from(comments));
    }
    let layer = exr::image::Layer::new(
        (w, h),
        attributes,
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(channels.into()),
    );
    let mut exr_image = Image::from_layer(layer);
    exr_image.attributes.display_window = IntegerBounds::new(
        (0, 0),
        (
            image.sensor_size_px[0] as usize,
            image.sensor_size_px[1] as usize,
        ),
    );
    let mut bytes = Cursor::new(Vec::new());
    // Increasing line order makes the parallel compressor write blocks in order, so the
    // bytes do not depend on its threads.
    // `exr` compresses on a pool of its own, a thread per core; on a one-thread rayon pool
    // (`--threads 1`) it compresses on this thread instead, so that the option holds.
    let writer = exr_image.write();
    let writer = if rayon::current_num_threads() == 1 {
        writer.non_parallel()
    } else {
        writer
    };
    writer.to_buffered(&mut bytes).map_err(|e| e.to_string())?;
    Ok(bytes.into_inner())
}

/// What [`write_rendered`] writes, by layer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PngSettings {
    pub exposure_ev: f64,
    pub bit_depth: u8,
}

/// The files [`write_rendered`] writes into `dir`, in its order: a PNG a layer, then the EXR.
pub fn rendered_paths(dir: &Path) -> Vec<PathBuf> {
    Layer::ALL
        .iter()
        .map(|layer| dir.join(format!("{}.png", layer.name())))
        .chain(std::iter::once(dir.join(EXR_FILE_NAME)))
        .collect()
}

/// Encodes `total.png`, `direct.png`, `ghost.png`, `unreflected.png` (one exposure for all,
/// so they compare; the four at once on the current rayon pool, each file's bytes the same
/// whatever the threads) and [`EXR_FILE_NAME`] in memory, then writes each atomically into
/// `dir` (which must exist). Returns the paths written, in that order.
pub fn write_rendered(
    dir: &Path,
    image: &RenderedImage,
    png: PngSettings,
    exr_comments: &str,
) -> std::result::Result<Vec<PathBuf>, OutputError> {
    use rayon::prelude::*;
    let paths = rendered_paths(dir);
    let mut files: Vec<(PathBuf, Vec<u8>)> = Layer::ALL
        .par_iter()
        .zip(&paths)
        .map(|(&layer, path)| {
            let path = path.clone();
            let bytes = encode_png(
                image.layer(layer),
                image.width(),
                image.height(),
                png.exposure_ev,
                png.bit_depth,
            )
            .map_err(|e| OutputError::encode(&path, e))?;
            Ok((path, bytes))
        })
        .collect::<std::result::Result<_, OutputError>>()?;
    let exr_path = dir.join(EXR_FILE_NAME);
    let exr_bytes =
        encode_exr(image, exr_comments).map_err(|e| OutputError::encode(&exr_path, e))?;
    files.push((exr_path, exr_bytes));
    // As a set: a failure (a full disk) leaves none of the new files and no temporary ones.
    write_atomic_all(&files)?;
    Ok(files.into_iter().map(|(p, _)| p).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use katoptra_trace::render::PixelWindow;

    #[test]
    fn srgb_oetf_known_values() {
        assert_eq!(srgb_oetf(0.0), 0.0);
        assert!((srgb_oetf(1.0) - 1.0).abs() < 1e-12);
        // The linear segment meets the power segment at 0.0031308 -> 0.04045.
        assert!((srgb_oetf(0.003_130_8) - 0.040_45).abs() < 1e-5);
        assert!((srgb_oetf(0.5) - 0.735_356_9).abs() < 1e-6);
        assert_eq!(srgb_oetf(7.0), srgb_oetf(1.0));
        assert_eq!(srgb_oetf(-1.0), 0.0);
        assert_eq!(srgb_oetf(f64::NAN), 0.0);
    }

    fn tiny_image() -> RenderedImage {
        let window = PixelWindow {
            x0: 1,
            y0: 2,
            width: 3,
            height: 2,
        };
        let n = 6;
        let ramp: Vec<[f32; 3]> = (0..n)
            .map(|i| [i as f32 / 5.0, 0.5, 0.25 * i as f32])
            .collect();
        RenderedImage {
            window,
            sensor_size_px: [8, 6],
            spp: 4,
            seed: 1,
            color: [ramp.clone(), ramp.clone(), vec![[0.0; 3]; n], ramp.clone()],
            variance: std::array::from_fn(|_| vec![[0.01; 3]; n]),
            azimuth_deg: vec![12.5; n],
            elevation_deg: vec![-3.0; n],
            mirror_fraction: vec![0.75; n],
        }
    }

    #[test]
    fn png_exposure_and_bit_depths() {
        let img = tiny_image();
        let bytes8 = encode_png(img.layer(Layer::Total), 3, 2, 1.0, 8).unwrap();
        let decoded = image::load_from_memory(&bytes8).unwrap().to_rgb8();
        // Pixel 1: 0.2 * 2^1 = 0.4 -> sRGB 0.6651 -> 170.
        assert_eq!(decoded.get_pixel(1, 0).0[0], 170);
        // 0.5 * 2 = 1 -> 255; 0.25 * 5 * 2 = 2.5 clamps to 255.
        assert_eq!(decoded.get_pixel(1, 0).0[1], 255);
        assert_eq!(decoded.get_pixel(2, 1).0[2], 255);
        let bytes16 = encode_png(img.layer(Layer::Total), 3, 2, 0.0, 16).unwrap();
        let decoded = image::load_from_memory(&bytes16).unwrap().to_rgb16();
        let expected = (srgb_oetf(0.2) * 65535.0).round() as u16;
        assert_eq!(decoded.get_pixel(1, 0).0[0], expected);
        assert!(encode_png(img.layer(Layer::Total), 3, 2, 0.0, 12).is_err());
    }

    #[test]
    fn exr_has_the_named_layers_and_the_window() {
        let img = tiny_image();
        let bytes = encode_exr(&img, "test").unwrap();
        assert_eq!(bytes, encode_exr(&img, "test").unwrap());
        let read = read()
            .no_deep_data()
            .largest_resolution_level()
            .all_channels()
            .first_valid_layer()
            .all_attributes()
            .from_buffered(Cursor::new(bytes))
            .unwrap();
        let layer = &read.layer_data;
        assert_eq!(layer.size, Vec2(3, 2));
        assert_eq!(layer.attributes.layer_position, Vec2(1, 2));
        assert_eq!(read.attributes.display_window.size, Vec2(8, 6));
        let names: Vec<String> = layer
            .channel_data
            .list
            .iter()
            .map(|c| c.name.to_string())
            .collect();
        for expected in [
            "total.R",
            "total.G",
            "total.B",
            "direct.R",
            "ghost.B",
            "unreflected.G",
            "total_variance.R",
            "ghost_variance.B",
            AZIMUTH_CHANNEL,
            ELEVATION_CHANNEL,
            MIRROR_FRACTION_CHANNEL,
        ] {
            assert!(
                names.iter().any(|n| n == expected),
                "{expected} in {names:?}"
            );
        }
        assert_eq!(names.len(), 27);
        let channel = |name: &str| {
            layer
                .channel_data
                .list
                .iter()
                .find(|c| c.name.to_string() == name)
                .unwrap()
                .sample_data
                .values_as_f32()
                .collect::<Vec<f32>>()
        };
        assert_eq!(channel("total.R")[5], 1.0);
        assert_eq!(channel("unreflected.B")[2], 0.5);
        assert_eq!(channel(MIRROR_FRACTION_CHANNEL)[0], 0.75);
    }

    #[test]
    fn write_rendered_writes_five_files_and_no_temporaries() {
        let dir = tempfile::tempdir().unwrap();
        let files = write_rendered(
            dir.path(),
            &tiny_image(),
            PngSettings {
                exposure_ev: 0.0,
                bit_depth: 8,
            },
            "",
        )
        .unwrap();
        let names: Vec<String> = files
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            names,
            [
                "total.png",
                "direct.png",
                "ghost.png",
                "unreflected.png",
                "render.exr"
            ]
        );
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 5);
    }
}
