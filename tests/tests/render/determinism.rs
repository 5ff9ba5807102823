//! The same seed gives byte-identical EXR (and PNG) for 1, 2 and 3 threads (issue #4 item 5),
//! and a crop renders exactly the pixels of the full image.

use crate::common::{preview_scene, render_scene};
use katoptra_estimate::film::Layer;
use katoptra_output::image_out::{encode_exr, encode_png};
use katoptra_trace::render::PixelWindow;

#[test]
fn same_seed_same_bytes_for_any_thread_count() {
    // 72 x 46 pixels: 5 x 3 tiles of 16, the last row and column partial.
    let scene = preview_scene("lin-bajcsy-2001-fig3.json", &[], 72, 46);
    let render_on = |threads: usize, seed: u64| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let image = pool.install(|| render_scene(&scene, 16, seed, None));
        (
            encode_exr(&image, "determinism").unwrap(),
            encode_png(image.layer(Layer::Total), 72, 46, 0.0, 16).unwrap(),
        )
    };
    let one = render_on(1, 42);
    let two = render_on(2, 42);
    let three = render_on(3, 42);
    assert!(one.0 == two.0, "EXR differs between 1 and 2 threads");
    assert!(one.0 == three.0, "EXR differs between 1 and 3 threads");
    assert!(
        one.1 == two.1 && one.1 == three.1,
        "PNG differs between thread counts"
    );
    let other_seed = render_on(2, 43);
    assert!(one.0 != other_seed.0, "the seed does not change the image");
}

#[test]
fn a_crop_is_the_same_pixels_as_the_full_render() {
    let scene = preview_scene("lin-bajcsy-2001-fig2.json", &[], 72, 46);
    let full = render_scene(&scene, 8, 3, None);
    // A window that starts and ends inside tiles.
    let window = PixelWindow {
        x0: 13,
        y0: 9,
        width: 30,
        height: 21,
    };
    let crop = render_scene(&scene, 8, 3, Some(window));
    for layer in Layer::ALL {
        for y in window.y0..window.y0 + window.height {
            for x in window.x0..window.x0 + window.width {
                assert_eq!(
                    crop.at(layer, x, y),
                    full.at(layer, x, y),
                    "{} at ({x}, {y})",
                    layer.name()
                );
            }
        }
    }
}

/// `film::render` writes each tile straight into its pixels of the film; the film must be
/// bit for bit the one of rendering every tile into a film of its own and merging those in
/// tile order (the earlier way, and the definition). Windows that start and end inside
/// tiles, and the whole sensor with its partial last tiles.
#[test]
fn the_film_is_its_tiles_rendered_apart_and_merged() {
    use katoptra_estimate::film::{Film, render, render_tile_film};
    use katoptra_trace::render::{RenderSettings, tiles};
    let scene = preview_scene("lin-bajcsy-2001-fig3.json", &[], 72, 46);
    let sensor = scene.rig.camera.sensor;
    let windows = [
        PixelWindow::full(&sensor),
        PixelWindow {
            x0: 13,
            y0: 9,
            width: 30,
            height: 21,
        },
        PixelWindow {
            x0: 17,
            y0: 31,
            width: 1,
            height: 15,
        },
    ];
    for window in windows {
        let settings = RenderSettings {
            spp: 5,
            seed: 7,
            window,
        };
        let film = render(&scene.rig, &scene.world, &settings, &|_| {});
        let mut merged = Film::new(window);
        for tile in tiles(&sensor, &window) {
            merged.merge(&render_tile_film(
                &scene.rig,
                &scene.world,
                &settings,
                &tile,
            ));
        }
        assert_eq!(film.samples(), window.pixel_count() * 5, "{window:?}");
        // `Debug` prints every f64 exactly (and `-0.0` apart from `0.0`).
        assert!(
            format!("{film:?}") == format!("{merged:?}"),
            "the film over {window:?} is not its tiles merged"
        );
    }
}
