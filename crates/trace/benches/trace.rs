//! Microbenchmarks of the tracer and the estimators (issue #7): spot and footprint bundles
//! of the Figure 3-like prototype, the forward bundle of the peers' rig (vectorised and one
//! ray at a time), forward pupil sampling (the importance region) and render sampling (the
//! 4-D pixel-area x pupil pattern, one render tile), and the estimators (spot and footprint
//! statistics, film accumulation). `cargo bench -p katoptra-trace`.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use katoptra_estimate::film::render_tile_film;
use katoptra_estimate::{Film, footprint_stats, spot_stats};
use katoptra_optics::math::direction_from_az_el;
use katoptra_optics::mirror::Cone;
use katoptra_optics::world::{Pattern, World};
use katoptra_optics::{
    ApertureStop, Camera, Mirror, MirrorGeometry, MirrorShape, Rig, Sensor, ThinLens, Vec2,
};
use katoptra_trace::bench::{self as wl, Kernel};
use katoptra_trace::render::{
    CMJ_BATCH, Cmj, PixelWindow, RenderSample, RenderSettings, pixel_sample, tiles,
    trace_render_sample,
};
use katoptra_trace::{ImportanceRegion, trace_footprint, trace_spot};
use nalgebra::Isometry3;
use std::hint::black_box;

/// The Figure 3 rig: front focal point at the tip, f/11, focused at 1 m.
fn fig3() -> Rig {
    let lens = ThinLens::new(6.0, 2.5);
    let sensor = Sensor {
        width_px: 768,
        height_px: 493,
        pitch_x_mm: 0.011,
        pitch_y_mm: 0.013,
        distance_mm: lens.image_distance(1000.0),
        principal_point_px: Sensor::default_principal_point(768, 493),
    };
    let stop = ApertureStop {
        radius_mm: 6.0 / 22.0,
        z_mm: 0.0,
    };
    Rig {
        camera: Camera::new(lens, stop, sensor, 6.0),
        mirror: Mirror::new(
            MirrorGeometry::Analytic(MirrorShape::Cone(Cone::new(
                106.6_f64.to_radians(),
                40.0,
                0.0,
            ))),
            1.0,
            Isometry3::identity(),
        ),
        occluders: Vec::new(),
    }
}

fn one_thread() -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("a thread pool")
}

fn bundles(c: &mut Criterion) {
    let rig = fig3();
    let pool = one_thread();
    let point = direction_from_az_el(30f64.to_radians(), 8f64.to_radians()) * 1000.0;
    let mut group = c.benchmark_group("trace");
    group.sample_size(10);
    let n = 100_000u64;
    group.throughput(Throughput::Elements(n));
    group.bench_function("spot_fig3_100k_1thread", |b| {
        b.iter(|| pool.install(|| black_box(trace_spot(&rig, &point, n, 1)).hits.len()))
    });
    let pixel = Vec2::new(560.0, 200.0);
    group.bench_function("footprint_fig3_100k_1thread", |b| {
        b.iter(|| pool.install(|| black_box(trace_footprint(&rig, pixel, n, 1)).samples.len()))
    });
    let peer = wl::peer_rig();
    let bundle = wl::forward_bundle(65_536, 1);
    group.throughput(Throughput::Elements(bundle.len() as u64));
    for (name, kernel) in [
        ("forward_bundle_packet", Kernel::Packet),
        ("forward_bundle_scalar", Kernel::Scalar),
    ] {
        group.bench_function(name, |b| {
            b.iter(|| pool.install(|| black_box(wl::trace_bundle(&peer, &bundle, kernel)).landed))
        });
    }
    group.finish();

    // The estimators on fixed traces.
    let spot = pool.install(|| trace_spot(&rig, &point, 200_000, 1));
    let fp = pool.install(|| trace_footprint(&rig, pixel, 200_000, 1));
    let principal = rig.camera.sensor.principal_point_px;
    let mut group = c.benchmark_group("estimators");
    group.sample_size(20);
    group.throughput(Throughput::Elements(spot.hits.len() as u64));
    group.bench_function("spot_stats_200k", |b| {
        b.iter(|| black_box(spot_stats(&spot, principal)))
    });
    group.throughput(Throughput::Elements(fp.samples.len() as u64));
    group.bench_function("footprint_stats_200k", |b| {
        b.iter(|| black_box(footprint_stats(&fp)))
    });
    group.finish();
}

/// The Figure 3 scene's environment (a graticule at infinity), without its stripes.
fn graticule() -> World {
    World {
        environment: Some(Pattern::Graticule {
            spacing: [10.0, 5.0],
            line_width: 0.3,
            line: [0.8; 3],
            background: [0.05, 0.05, 0.08],
        }),
        objects: Vec::new(),
    }
}

fn sampling(c: &mut Criterion) {
    let rig = fig3();
    let point = direction_from_az_el(30f64.to_radians(), 8f64.to_radians()) * 1000.0;
    const N: u32 = 4096;
    let mut group = c.benchmark_group("pupil_sampling");
    // Forward: directions from a world point toward the entrance pupil (one region search
    // per iteration, then N samples of it).
    group.throughput(Throughput::Elements(1));
    group.bench_function("importance_region_build", |b| {
        b.iter(|| black_box(ImportanceRegion::build(&rig, &point)).is_empty())
    });
    group.throughput(Throughput::Elements(N as u64));
    let region = ImportanceRegion::build(&rig, &point);
    group.bench_function("importance_region_sample", |b| {
        b.iter(|| {
            (0..N)
                .map(|i| {
                    let u = (i as f64 + 0.5) / N as f64;
                    black_box(region.sample(u, Vec2::new(u, 1.0 - u))).1
                })
                .sum::<f64>()
        })
    });
    // Backward: the render's 4-D sample (pixel area x pupil, correlated multi-jittered).
    let cmj64 = Cmj::new(64);
    group.bench_function("render_pixel_sample_64spp", |b| {
        b.iter(|| {
            (0..N)
                .map(|s| {
                    black_box(pixel_sample(
                        s % 64,
                        &cmj64,
                        [s / 64, 0x9e37_79b9 ^ (s / 64)],
                    ))
                    .1
                    .x
                })
                .sum::<f64>()
        })
    });
    // Batched draws of one pattern (`Cmj::sample_batch`, 16 samples a call, through the
    // `Cmj::sample_lanes` that `render_tile` calls): 64 spp takes the power-of-two loop, 32
    // spp (a 5 x 7 grid) the general one. Both draw N samples, 64 and 128 pixels' worth.
    for spp in [64u32, 32] {
        let cmj = Cmj::new(spp);
        group.bench_function(format!("cmj_sample_batch_{spp}spp"), |b| {
            b.iter(|| {
                let (mut x, mut y) = ([0.0; CMJ_BATCH], [0.0; CMJ_BATCH]);
                let mut sum = 0.0;
                for pixel in 0..N / spp {
                    let pattern = black_box(pixel.wrapping_mul(0x9e37_79b9));
                    for s0 in (0..spp).step_by(CMJ_BATCH) {
                        let count = ((spp - s0) as usize).min(CMJ_BATCH);
                        cmj.sample_batch(s0, count, pattern, &mut x, &mut y);
                        sum += x[..count].iter().chain(&y[..count]).sum::<f64>();
                    }
                }
                sum
            })
        });
    }
    group.finish();

    let world = graticule();
    let mut group = c.benchmark_group("render");
    group.throughput(Throughput::Elements(N as u64));
    let centre = rig.camera.sensor.principal_point_px + Vec2::new(150.0, -60.0);
    group.bench_function("trace_render_sample", |b| {
        b.iter(|| {
            (0..N)
                .map(|s| {
                    let (offset, stop) = pixel_sample(s % 64, &cmj64, [s / 64, 7]);
                    black_box(trace_render_sample(&rig, &world, centre + offset, stop)).radiance[0]
                })
                .sum::<f64>()
        })
    });
    let settings = RenderSettings {
        spp: 16,
        seed: 1,
        window: PixelWindow::full(&rig.camera.sensor),
    };
    // A tile on the mirror's image (16 x 16 pixels, 16 spp = 4096 samples).
    let tile = tiles(&rig.camera.sensor, &settings.window)
        .into_iter()
        .find(|t| t.full.contains(540, 200))
        .expect("a tile");
    group.bench_function("render_tile_film_16spp", |b| {
        b.iter(|| black_box(render_tile_film(&rig, &world, &settings, &tile)).samples())
    });
    group.finish();

    // The film estimator alone: accumulating fixed samples.
    let samples: Vec<RenderSample> = (0..N)
        .map(|s| {
            let (offset, stop) = pixel_sample(s % 64, &cmj64, [s / 64, 7]);
            trace_render_sample(&rig, &world, centre + offset, stop)
        })
        .collect();
    let window = PixelWindow {
        x0: 0,
        y0: 0,
        width: 16,
        height: 16,
    };
    let mut group = c.benchmark_group("estimators");
    group.throughput(Throughput::Elements(N as u64));
    group.bench_function("film_add", |b| {
        b.iter(|| {
            let mut film = Film::new(window);
            for (i, s) in samples.iter().enumerate() {
                let p = (i / 16) as u32 % 256;
                film.add(p % 16, p / 16, s);
            }
            black_box(film.samples())
        })
    });
    group.finish();
}

criterion_group!(benches, bundles, sampling);
criterion_main!(benches);
