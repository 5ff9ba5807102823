//! `katoptra bench`: fixed, seeded workloads, each timed on one thread and on all threads
//! (explicit rayon pools), reported as rays or samples per second (issue #7;
//! docs/performance.md says what each case does and how to reproduce the figures).

use crate::Failure;
use crate::args::{Problems, memory_check};
use katoptra_optics::Vec2;
use katoptra_optics::math::direction_from_az_el;
use katoptra_optics::packet::KernelIsa;
use katoptra_scene::LoadedScene;
use katoptra_trace::bench::{self as wl, ChainSummary};
use katoptra_trace::render::{PixelWindow, RenderSettings, resampled_sensor};
use katoptra_trace::{FootprintTrace, PathClass, trace_footprint_into, trace_spot};
use serde_json::{Value, json};
use std::path::Path;
use std::sync::Mutex;
use std::time::Instant;

/// The Figure 3 scene, compiled in so that the workload does not depend on the working
/// directory (it refers to no other file).
const FIG3_SCENE: &str = include_str!("../../../scenes/lin-bajcsy-2001-fig3.json");
/// Overrides of the Figure 3 scene for the spot and footprint cases: focused at 1 m.
const FIG3_SPOT_OVERRIDES: &[&str] = &["camera.focus_distance_mm=1000"];
/// The spot case's world point: azimuth 30 deg, elevation 8 deg, 1000 mm from the tip.
const SPOT_DIRECTION_DEG: (f64, f64) = (30.0, 8.0);
const SPOT_DISTANCE_MM: f64 = 1000.0;
const SPOT_RAYS: u64 = 1_000_000;
/// The footprint case's pixel: on the direct image of the spot case's world point.
const FOOTPRINT_RAYS: u64 = 4_000_000;
const SEED: u64 = 1;
/// The render case: 512 x 512 pixels, 64 samples per pixel.
const RENDER_PX: u32 = 512;
const RENDER_SPP: u32 = 64;

const CASES: &[&str] = &[
    "trace_analytic",
    "trace_mesh",
    "spot",
    "footprint",
    "render",
];

#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Print machine-readable JSON on stdout (one object per case and thread count).
    #[arg(long)]
    pub json: bool,
    /// Run only these cases (repeatable): trace_analytic, trace_mesh, spot, footprint, render.
    #[arg(long = "case", value_name = "NAME")]
    pub cases: Vec<String>,
    /// Timed repetitions of each case and thread count (default 3, at most 1000); the median
    /// is reported.
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    pub reps: Option<String>,
    /// Also time the general one-ray-at-a-time path of the analytic chain
    /// (`trace_analytic_scalar`), for comparison with the packet kernel.
    #[arg(long)]
    pub scalar: bool,
    /// `trace_mesh` through parry's own per-triangle BVH instead of the fragment BVH.
    #[arg(long = "stock-bvh")]
    pub stock_bvh: bool,
    /// `trace_mesh` with this tessellation (azimuth x height segments) instead of 512 x 64,
    /// for scaling studies (e.g. `--mesh-segments 2048x128`).
    #[arg(
        long = "mesh-segments",
        value_name = "AZxH",
        allow_hyphen_values = true
    )]
    pub mesh_segments: Option<String>,
    /// Rays in the `trace_analytic` and `trace_mesh` bundle (default 4,000,000), for
    /// scaling studies.
    #[arg(long = "bundle-rays", value_name = "N", allow_hyphen_values = true)]
    pub bundle_rays: Option<String>,
    /// `render` at N x N pixels instead of 512 x 512, for scaling studies.
    #[arg(long = "render-px", value_name = "N", allow_hyphen_values = true)]
    pub render_px: Option<String>,
    /// `render` with N samples per pixel instead of 64, for scaling studies.
    #[arg(long = "render-spp", value_name = "N", allow_hyphen_values = true)]
    pub render_spp: Option<String>,
    /// The most demanding copy of the packet kernels to run: portable, avx2 or avx512
    /// (default: the best this CPU has), to compare the copies' speed. The results are the
    /// same bits.
    #[arg(long, value_name = "ISA", allow_hyphen_values = true)]
    pub isa: Option<String>,
}

/// Timings of repeated runs: wall-clock seconds, and CPU seconds of all of the process's
/// threads (the median run's), which other processes on the machine do not inflate.
struct Timing {
    median: f64,
    min: f64,
    max: f64,
    cpu: Option<f64>,
    /// CPU time the hypervisor gave to others while the median run ran (all CPUs).
    steal: Option<f64>,
}

/// One timed run: wall clock, the process's CPU time, the machine's steal time (s).
#[derive(Clone, Copy)]
struct Run {
    wall: f64,
    cpu: Option<f64>,
    steal: Option<f64>,
}

/// Steal time (s) of all CPUs so far: the 8th field of `/proc/stat`'s `cpu` line, the time a
/// virtual machine's CPUs were ready but the hypervisor ran something else (proc(5)), in
/// USER_HZ ticks, which the kernel fixes at 100 per second for `/proc/stat`. `None` where
/// there is no procfs or the field is missing.
fn steal_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    let cpu = stat.lines().next()?.strip_prefix("cpu ")?;
    let ticks: u64 = cpu.split_whitespace().nth(7)?.parse().ok()?;
    Some(ticks as f64 / 100.0)
}

/// CPU time (s) used so far by all threads of this process: the sum of the first field of
/// `/proc/self/task/*/schedstat` (nanoseconds on the CPU). `None` where there is no procfs.
fn process_cpu_seconds() -> Option<f64> {
    let mut ns = 0u64;
    for entry in std::fs::read_dir("/proc/self/task").ok()? {
        let path = entry.ok()?.path().join("schedstat");
        let text = std::fs::read_to_string(path).ok()?;
        ns += text.split_whitespace().next()?.parse::<u64>().ok()?;
    }
    Some(ns as f64 * 1e-9)
}

/// Runs `f` `reps` times in each pool and times every run. The pools take turns run by run
/// (1 thread, all threads, 1 thread, ...), so that the machine's drift over a case
/// (docs/performance.md, "The machine") falls on every thread count alike and the thread
/// scaling compares runs made seconds apart, not a whole case apart. Returns each pool's
/// thread count, timing and last result.
fn time_pools<T>(
    reps: u32,
    pools: &[(usize, rayon::ThreadPool)],
    f: impl Fn() -> T + Sync,
) -> Vec<(usize, Timing, T)>
where
    T: Send,
{
    let mut runs: Vec<Vec<Run>> = vec![Vec::new(); pools.len()];
    let mut last: Vec<Option<T>> = pools.iter().map(|_| None).collect();
    for _ in 0..reps.max(1) {
        for (i, (_, pool)) in pools.iter().enumerate() {
            let (c0, s0) = (process_cpu_seconds(), steal_seconds());
            let t0 = Instant::now();
            let out = pool.install(&f);
            let wall = t0.elapsed().as_secs_f64();
            let cpu = process_cpu_seconds().zip(c0).map(|(b, a)| b - a);
            let steal = steal_seconds().zip(s0).map(|(b, a)| b - a);
            runs[i].push(Run { wall, cpu, steal });
            last[i] = Some(out);
        }
    }
    pools
        .iter()
        .zip(runs)
        .zip(last)
        .filter_map(|(((n, _), run), out)| Some((*n, Timing::of(run), out?)))
        .collect()
}

impl Timing {
    /// The median, fastest and slowest wall clock of the repetitions, and the CPU and steal
    /// times of the median one.
    fn of(mut run: Vec<Run>) -> Timing {
        run.sort_by(|a, b| a.wall.total_cmp(&b.wall));
        let k = run.len() / 2;
        let median = if run.len() % 2 == 1 {
            run[k].wall
        } else {
            0.5 * (run[k - 1].wall + run[k].wall)
        };
        Timing {
            median,
            min: run[0].wall,
            max: run[run.len() - 1].wall,
            cpu: run[k].cpu,
            steal: run[k].steal,
        }
    }
}

fn pool(threads: usize) -> Result<rayon::ThreadPool, Failure> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Failure::Internal(e.into()))
}

/// The fields of the first processor's block of `/proc/cpuinfo` (proc(5)), by name.
type CpuInfo = Vec<(String, String)>;

/// Reads [`CpuInfo`] (empty where there is no `/proc/cpuinfo`).
fn cpuinfo_fields() -> CpuInfo {
    let text = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    text.lines()
        .take_while(|l| !l.trim().is_empty())
        .filter_map(|l| {
            let (k, v) = l.split_once(':')?;
            Some((k.trim().to_string(), v.trim().to_string()))
        })
        .collect()
}

/// What identifies the CPU a run measured, so that figures from different machines are not
/// compared as if from one (docs/performance.md, "The machine"): the model name, the vendor's
/// family, model and stepping numbers, the clock the kernel reports (a virtual machine
/// reports its nominal one), and the cache sizes of `/sys/devices/system/cpu/cpu0/cache`
/// (sysfs-devices-system-cpu), `None` where the system does not say.
fn cpu_identity(fields: &CpuInfo) -> Value {
    let field = |name: &str| cpuinfo_field(fields, name);
    let number = |name: &str| field(name).and_then(|v| v.parse::<u64>().ok());
    let mut caches_kib = serde_json::Map::new();
    for index in 0..8 {
        let dir = format!("/sys/devices/system/cpu/cpu0/cache/index{index}");
        let read = |f: &str| {
            std::fs::read_to_string(format!("{dir}/{f}"))
                .ok()
                .map(|s| s.trim().to_string())
        };
        let (Some(level), Some(kind), Some(size)) = (read("level"), read("type"), read("size"))
        else {
            continue;
        };
        let suffix = match kind.as_str() {
            "Data" => "d",
            "Instruction" => "i",
            _ => "",
        };
        if let Some(kib) = size.strip_suffix('K').and_then(|k| k.parse::<u64>().ok()) {
            caches_kib.insert(format!("L{level}{suffix}"), json!(kib));
        }
    }
    json!({
        "vendor": field("vendor_id"),
        "family": number("cpu family"),
        "model": number("model"),
        "stepping": number("stepping"),
        "reported_mhz": field("cpu MHz").and_then(|v| v.parse::<f64>().ok()),
        "caches_kib": caches_kib,
    })
}

/// The value of field `name` of `fields`.
fn cpuinfo_field(fields: &CpuInfo, name: &str) -> Option<String> {
    fields
        .iter()
        .find(|(k, _)| k == name)
        .map(|(_, v)| v.clone())
}

/// One result object.
fn result(
    case: &str,
    unit: &str,
    count: u64,
    threads: usize,
    t: &Timing,
    work: Value,
    extra: Value,
) -> Value {
    let rate = count as f64 / t.median;
    let mut v = json!({
        "case": case,
        "threads": threads,
        format!("{unit}_per_second"): rate,
        format!("{unit}_per_second_per_thread"): rate / threads as f64,
        "seconds": t.median,
        "seconds_min": t.min,
        "seconds_max": t.max,
        "cpu_seconds": t.cpu,
        "steal_seconds": t.steal,
        format!("{unit}_per_cpu_second"): t.cpu.map(|c| count as f64 / c),
        "work": work,
    });
    if let (Some(obj), Value::Object(extra)) = (v.as_object_mut(), extra) {
        obj.extend(extra);
    }
    v
}

fn summary_json(s: &ChainSummary) -> Value {
    json!({
        "rays": s.rays, "landed": s.landed, "direct": s.direct, "ghost": s.ghost,
        "mean_pixel": if s.landed > 0 {
            json!([s.sum_px / s.landed as f64, s.sum_py / s.landed as f64])
        } else { Value::Null },
    })
}

fn fig3_scene() -> Result<LoadedScene, Failure> {
    let overrides: Vec<String> = FIG3_SPOT_OVERRIDES.iter().map(|s| s.to_string()).collect();
    Ok(katoptra_scene::load_scene_str(
        FIG3_SCENE,
        Path::new("."),
        &overrides,
    )?)
}

/// The timed repetitions of each case and thread count when `--reps` is not given.
const DEFAULT_REPS: u32 = 3;
/// The largest `--reps`.
const MAX_REPS: u64 = 1000;
/// The largest `--bundle-rays`: the bundle and its results take about 80 bytes a ray
/// (maximum resident set 76 MB at 1 million rays, 634 MB at 8 million), so 8 GB.
const MAX_BUNDLE_RAYS: u64 = 100_000_000;
/// The largest `--render-px`.
const MAX_RENDER_PX: u64 = 16384;
/// The largest `--mesh-segments` product: 1024 x 1024 quads, 2 million triangles, some
/// 20 million BVH fragments (a few GB), beyond which the build would exhaust memory.
const MAX_MESH_QUADS: u64 = 1 << 20;

/// The flags' values, every one checked before any case runs.
struct Settings {
    /// The packet kernels' copy (`--isa`).
    isa: KernelIsa,
    reps: u32,
    mesh_segments: (u32, u32),
    bundle_rays: usize,
    render_px: u32,
    render_spp: u32,
}

/// Checks every flag of `args` (and the global `--threads`), reporting all problems at once.
fn settings(args: &BenchArgs) -> Result<Settings, Failure> {
    let mut p = Problems::default();
    for c in &args.cases {
        if !CASES.contains(&c.as_str()) {
            p.push(
                "--case",
                format!("unknown case {c:?} (cases: {})", CASES.join(", ")),
            );
        }
    }
    let mut count = |flag: &str, value: &Option<String>, default: u64, max: u64| match value {
        None => Some(default),
        Some(v) => p.positive_integer_at_most(flag, v, max),
    };
    let reps = count("--reps", &args.reps, DEFAULT_REPS.into(), MAX_REPS);
    let bundle_rays = count(
        "--bundle-rays",
        &args.bundle_rays,
        wl::BUNDLE_RAYS as u64,
        MAX_BUNDLE_RAYS,
    );
    let render_px = count(
        "--render-px",
        &args.render_px,
        RENDER_PX.into(),
        MAX_RENDER_PX,
    );
    let render_spp = count(
        "--render-spp",
        &args.render_spp,
        RENDER_SPP.into(),
        u32::MAX.into(),
    );
    let mesh_segments = match &args.mesh_segments {
        None => Some(wl::MESH_SEGMENTS),
        Some(text) => {
            let parsed = text
                .split_once(['x', 'X'])
                .and_then(|(a, b)| Some((a.trim().parse().ok()?, b.trim().parse().ok()?)))
                .filter(|&(a, b): &(u32, u32)| {
                    a >= 3 && b >= 1 && u64::from(a) * u64::from(b) <= MAX_MESH_QUADS
                });
            if parsed.is_none() {
                p.push(
                    "--mesh-segments",
                    format!(
                        "expected AZxH with AZ >= 3, H >= 1 and AZ * H <= {MAX_MESH_QUADS} \
                         (about 2 million triangles), got {text:?}"
                    ),
                );
            }
            parsed
        }
    };
    // The render case keeps the last film of each pool, and from the second repetition on
    // renders the next one beside it: `PixelSums` (176 bytes) a pixel each. (Measured at
    // `--reps 1` on two threads, two films: 1.51 GB at 2048 x 2048 px, 5.85 GB at 4096 x
    // 4096, 360 and 349 bytes a pixel.)
    if let Some(px) = render_px
        && (args.cases.is_empty() || args.cases.iter().any(|c| c == "render"))
    {
        let pools: u64 = if rayon::current_num_threads() > 1 {
            2
        } else {
            1
        };
        let films = pools + u64::from(reps.is_some_and(|r| r > 1));
        let per_px = size_of::<katoptra_estimate::PixelSums>() as u64 * films;
        p.0.extend(memory_check(
            "--render-px",
            &format!("the render case at {px} x {px} px"),
            (px * px).saturating_mul(per_px),
            &format!("{films} films of {} bytes a pixel", per_px / films),
        ));
    }
    // The mesh case's BVH within the memory the process may use (`MeshMirror::new` would
    // refuse it too, but only when the case runs, after the others have printed).
    if let Some((az, h)) = mesh_segments
        && (args.cases.is_empty() || args.cases.iter().any(|c| c == "trace_mesh"))
    {
        let soup = wl::peer_cone().tessellate(az, h);
        if let Err(e) = katoptra_optics::mirror::check_mesh_build(&soup.vertices, &soup.indices) {
            p.push(
                "--mesh-segments",
                format!("the trace_mesh case's {az} x {h} cone: {e}"),
            );
        }
    }
    let isa = match &args.isa {
        None => Some(KernelIsa::best()),
        Some(name) => match KernelIsa::ALL.into_iter().find(|k| k.name() == name) {
            Some(k) if k.available() => Some(k),
            Some(k) => {
                p.push(
                    "--isa",
                    format!(
                        "this CPU cannot run the {} copy (the best it runs is {})",
                        k.name(),
                        KernelIsa::best().name()
                    ),
                );
                None
            }
            None => {
                let names: Vec<&str> = KernelIsa::ALL.iter().map(|k| k.name()).collect();
                p.push(
                    "--isa",
                    format!("unknown {name:?} (one of: {})", names.join(", ")),
                );
                None
            }
        },
    };
    match (reps, mesh_segments, bundle_rays, render_px, render_spp, isa) {
        (
            Some(reps),
            Some(mesh_segments),
            Some(bundle_rays),
            Some(render_px),
            Some(render_spp),
            Some(isa),
        ) if p.0.is_empty() => {
            // Each is at most its limit above, which fits the narrower type.
            Ok(Settings {
                isa,
                reps: u32::try_from(reps).unwrap_or(u32::MAX),
                mesh_segments,
                bundle_rays: usize::try_from(bundle_rays).unwrap_or(usize::MAX),
                render_px: u32::try_from(render_px).unwrap_or(u32::MAX),
                render_spp: u32::try_from(render_spp).unwrap_or(u32::MAX),
            })
        }
        _ => Err(Failure::Input(p.0)),
    }
}

pub fn run(args: BenchArgs) -> Result<(), Failure> {
    let flags = settings(&args)?;
    katoptra_optics::packet::limit_kernel_isa(flags.isa);
    let wanted = |c: &str| args.cases.is_empty() || args.cases.iter().any(|x| x == c);
    let all = rayon::current_num_threads();
    let mut thread_counts = vec![1];
    if all > 1 {
        thread_counts.push(all);
    }
    let pools: Vec<(usize, rayon::ThreadPool)> = thread_counts
        .iter()
        .map(|&n| pool(n).map(|p| (n, p)))
        .collect::<Result<_, _>>()?;
    let mut results: Vec<Value> = Vec::new();
    let mut emit = |v: Value, json_mode: bool| {
        if !json_mode {
            let rate = v
                .get("rays_per_second")
                .or_else(|| v.get("samples_per_second"))
                .and_then(Value::as_f64)
                .unwrap_or(0.0);
            let unit = if v.get("rays_per_second").is_some() {
                "rays/s"
            } else {
                "samples/s"
            };
            let per_cpu = v
                .get("rays_per_cpu_second")
                .or_else(|| v.get("samples_per_cpu_second"))
                .and_then(Value::as_f64)
                .unwrap_or(0.0);
            eprintln!(
                "{:<16} {:>2} thr {:>9.3} M{unit:<10} {:>8.3} M per thread {:>8.3} M per CPU-s {:>7.3} s {:>6.3} s stolen",
                v["case"].as_str().unwrap_or(""),
                v["threads"],
                rate / 1e6,
                rate / 1e6 / v["threads"].as_f64().unwrap_or(1.0),
                per_cpu / 1e6,
                v["seconds"].as_f64().unwrap_or(0.0),
                v["steal_seconds"].as_f64().unwrap_or(0.0)
            );
        }
        results.push(v);
    };

    // trace_analytic and trace_mesh share the forward bundle.
    let need_bundle = wanted("trace_analytic") || wanted("trace_mesh") || args.scalar;
    let bundle = if need_bundle {
        pools[pools.len() - 1]
            .1
            .install(|| wl::forward_bundle(flags.bundle_rays, SEED))
    } else {
        katoptra_trace::batch::RayBuffer::default()
    };
    let bundle_work = |what: &str| {
        json!({
            "rays": bundle.len(),
            "description": format!(
                "{what}: the time-reversed thin-lens camera rays of the peers (shared/peers/cone_mesh.py): \
                 each starts 1 m out along a ray that left the {HALF}-deg cone after reflecting a camera ray \
                 from the 0.25 mm aperture at the tip through a point of the 33-deg image focused at 1 m; \
                 cone hit, reflection, stop and lens-plane test, thin-lens refraction, sensor hit \
                 (512 x 512 px)",
                HALF = wl::HALF_ANGLE_DEG
            ),
            "seed": SEED,
        })
    };
    if wanted("trace_analytic") {
        let rig = wl::peer_rig();
        for (n, t, s) in time_pools(flags.reps, &pools, || {
            wl::trace_bundle(&rig, &bundle, wl::Kernel::Packet)
        }) {
            emit(
                result(
                    "trace_analytic",
                    "rays",
                    s.rays,
                    n,
                    &t,
                    bundle_work("analytic cone"),
                    json!({ "kernel": format!("packet: {}", katoptra_optics::packet::kernel_isa()), "summary": summary_json(&s) }),
                ),
                args.json,
            );
        }
    }
    if args.scalar {
        let rig = wl::peer_rig();
        for (n, t, s) in time_pools(flags.reps, &pools, || {
            wl::trace_bundle(&rig, &bundle, wl::Kernel::Scalar)
        }) {
            emit(
                result(
                    "trace_analytic_scalar",
                    "rays",
                    s.rays,
                    n,
                    &t,
                    bundle_work("analytic cone, general one-ray path (forward_fate)"),
                    json!({ "kernel": "scalar: forward_fate per ray", "summary": summary_json(&s) }),
                ),
                args.json,
            );
        }
    }
    if wanted("trace_mesh") {
        let (az, h) = flags.mesh_segments;
        // The build of the tree the casts go through: the fragment BVH, and with
        // `--stock-bvh` parry's own as well (`set_stock_bvh` builds it).
        let t_build = Instant::now();
        let mut rig = wl::peer_mesh_rig(az, h);
        let (triangles, fragments, heap) = match &mut rig.mirror.geometry {
            katoptra_optics::MirrorGeometry::Mesh { mesh, .. } => {
                std::sync::Arc::make_mut(mesh).set_stock_bvh(args.stock_bvh);
                (
                    mesh.triangle_count(),
                    mesh.bvh_fragment_count(),
                    mesh.heap_bytes(),
                )
            }
            _ => (0, 0, Default::default()),
        };
        let build_s = t_build.elapsed().as_secs_f64();
        let mib = |b: usize| b as f64 / (1024.0 * 1024.0);
        // The leaves of the tree the casts go through.
        let leaves = if args.stock_bvh { triangles } else { fragments };
        if !args.json {
            eprintln!(
                "trace_mesh: {triangles} triangles, {leaves} BVH leaves, built in {build_s:.2} s; \
                 {:.1} MiB on the heap ({:.1} MiB the fragment BVH's nodes)",
                mib(heap.total()),
                mib(heap.fragment_bvh)
            );
        }
        let heap_json = json!({
            "total": heap.total(),
            "per_triangle": heap.total() as f64 / triangles.max(1) as f64,
            "fragment_bvh_nodes": heap.fragment_bvh,
            "triangle_records": heap.triangle_records,
            "parry_trimesh": heap.parry_trimesh,
            "mesh_buffers": heap.mesh_buffers,
        });
        // The camera ray's cast alone, timed the same way, so that the two casts' shares are
        // known (docs/performance.md compares each with Embree's).
        let first = time_pools(flags.reps, &pools, || wl::first_casts(&rig, &bundle));
        for ((n, t, s), (_, t1, hits)) in time_pools(flags.reps, &pools, || {
            wl::trace_bundle(&rig, &bundle, wl::Kernel::Packet)
        })
        .into_iter()
        .zip(first)
        {
            let mut work = bundle_work(&format!(
                "mesh cone {az} x {h} segments ({triangles} triangles, interpolated normals)"
            ));
            work["triangles"] = json!(triangles);
            emit(
                result(
                    "trace_mesh",
                    "rays",
                    s.rays,
                    n,
                    &t,
                    work,
                    json!({
                        "mesh_build_seconds": build_s,
                        "bvh": if args.stock_bvh { "parry TriMesh BVH (one leaf per triangle)" } else { "fragment BVH (early split clipping), parry's tree traversed 4 boxes at a time" },
                        "bvh_leaves": leaves,
                        "mesh_heap_bytes": heap_json,
                        "summary": summary_json(&s),
                        "first_cast": {
                            "description": "the camera ray's mirror cast alone (the first of the two casts per ray), timed apart",
                            "rays_per_second": bundle.len() as f64 / t1.median,
                            "seconds": t1.median,
                            "hits": hits,
                        },
                    }),
                ),
                args.json,
            );
        }
    }
    if wanted("spot") || wanted("footprint") {
        let scene = fig3_scene()?;
        let (az, el) = SPOT_DIRECTION_DEG;
        let point = direction_from_az_el(az.to_radians(), el.to_radians()) * SPOT_DISTANCE_MM;
        // The footprint pixel: the direct image of the spot's world point (chief-ray
        // landing point, traced once untimed).
        let probe = trace_spot(&scene.rig, &point, 20_000, SEED);
        let direct: Vec<Vec2> = probe
            .hits
            .iter()
            .filter(|h| h.class == PathClass::Direct)
            .map(|h| h.pixel)
            .collect();
        let pixel = if direct.is_empty() {
            scene.rig.camera.sensor.principal_point_px
        } else {
            let m = direct.iter().sum::<Vec2>() / direct.len() as f64;
            Vec2::new(m.x.round(), m.y.round())
        };
        let scene_desc = format!(
            "scenes/lin-bajcsy-2001-fig3.json with {}",
            FIG3_SPOT_OVERRIDES.join(", ")
        );
        if wanted("spot") {
            for (n, t, trace) in time_pools(flags.reps, &pools, || {
                trace_spot(&scene.rig, &point, SPOT_RAYS, SEED)
            }) {
                let accepted = trace.hits.len() as u64;
                emit(
                    result(
                        "spot",
                        "rays",
                        accepted,
                        n,
                        &t,
                        json!({
                            "scene": scene_desc,
                            "world_point": {"azimuth_deg": az, "elevation_deg": el, "distance_mm": SPOT_DISTANCE_MM},
                            "rays_traced": trace.rays_traced,
                            "probe_rays": trace.probe_rays,
                            "seed": SEED,
                            "description": "trace_spot: importance-region search (probe rays) plus the bundle; \
                                            rays_per_second counts accepted rays (landed on the sensor: direct, ghost, unreflected)",
                        }),
                        json!({
                            "accepted_rays": accepted,
                            "traced_rays_per_second": (trace.rays_traced + trace.probe_rays) as f64 / t.median,
                            "direct": trace.counts.rays_of(PathClass::Direct),
                            "ghost": trace.counts.rays_of(PathClass::Ghost),
                        }),
                    ),
                    args.json,
                );
            }
        }
        if wanted("footprint") {
            // One sample buffer for every run, as a caller tracing many pixels keeps it: it
            // is allocated and its pages faulted in by an untimed first trace, on all
            // threads (docs/performance.md, footprint).
            let buffer = Mutex::new(FootprintTrace::default());
            let traced = |out: &mut FootprintTrace| {
                trace_footprint_into(&scene.rig, pixel, FOOTPRINT_RAYS, SEED, out);
                (out.rays_traced, out.counts.clone())
            };
            let locked = || {
                buffer
                    .lock()
                    .unwrap_or_else(|poisoned| poisoned.into_inner())
            };
            if let Some((_, all)) = pools.last() {
                all.install(|| traced(&mut locked()));
            }
            for (n, t, (rays_traced, counts)) in
                time_pools(flags.reps, &pools, || traced(&mut locked()))
            {
                emit(
                    result(
                        "footprint",
                        "rays",
                        rays_traced,
                        n,
                        &t,
                        json!({
                            "scene": scene_desc,
                            "pixel": [pixel.x, pixel.y],
                            "rays": rays_traced,
                            "seed": SEED,
                            "description": "trace_footprint_into: backward rays uniform over the pupil, through the mirror into the world, into one sample buffer reused by every run (allocated by an untimed first trace)",
                        }),
                        json!({
                            "direct": counts.rays_of(PathClass::Direct),
                            "ghost": counts.rays_of(PathClass::Ghost),
                            "blocked": counts.rays_of(PathClass::Blocked),
                        }),
                    ),
                    args.json,
                );
            }
        }
    }
    if wanted("render") {
        let (render_px, render_spp) = (flags.render_px, flags.render_spp);
        // The Figure 3 scene as it is (its default world, focus and stop), the sensor
        // resampled to 512 x 512 pixels of the same physical size (`resampled_sensor`: the
        // pitches become 768 x 11 um / 512 by 493 x 13 um / 512), 64 samples per pixel.
        let scene = katoptra_scene::load_scene_str(FIG3_SCENE, Path::new("."), &[])?;
        let mut rig = scene.rig.clone();
        rig.camera.sensor = resampled_sensor(&rig.camera.sensor, render_px, render_px);
        let settings = RenderSettings {
            spp: render_spp,
            seed: SEED,
            window: PixelWindow::full(&rig.camera.sensor),
        };
        let samples = render_px as u64 * render_px as u64 * render_spp as u64;
        for (n, t, film) in time_pools(flags.reps, &pools, || {
            katoptra_estimate::render(&rig, &scene.world, &settings, &|_| {})
        }) {
            emit(
                result(
                    "render",
                    "samples",
                    film.samples(),
                    n,
                    &t,
                    json!({
                        "scene": "scenes/lin-bajcsy-2001-fig3.json (default world: graticule and colour stripes)",
                        "width_px": render_px, "height_px": render_px, "spp": render_spp,
                        "samples": samples, "seed": SEED,
                        "sensor": format!("768 x 493 px resampled to {render_px} x {render_px} px of the same physical size (trace::render::resampled_sensor)"),
                        "description": "katoptra_estimate::render: per sample a pixel-area and pupil sample, Camera::pupil_ray, the mirror, World::trace, film accumulation",
                    }),
                    json!({}),
                ),
                args.json,
            );
        }
    }
    if args.json {
        let cpuinfo = cpuinfo_fields();
        let out = json!({
            "katoptra": env!("CARGO_PKG_VERSION"),
            "machine": {
                "cpu": cpuinfo_field(&cpuinfo, "model name").unwrap_or_else(|| "unknown".into()),
                "cpu_id": cpu_identity(&cpuinfo),
                "logical_cpus": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
                "threads_all": all,
                "os": std::env::consts::OS,
                "arch": std::env::consts::ARCH,
                "load_average_at_end": std::fs::read_to_string("/proc/loadavg").ok()
                    .map(|l| l.split_whitespace().take(3).collect::<Vec<_>>().join(" ")),
                "simd": katoptra_optics::packet::kernel_isa(),
            },
            "cases": results,
        });
        crate::print_json(&out)?;
    }
    Ok(())
}
