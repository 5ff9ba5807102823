//! Parsing of flag values that clap sees as strings, so that every bad flag is reported at
//! once together with the scene's problems.

use crate::Failure;
use katoptra_scene::LoadedScene;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Collects problems with flags.
#[derive(Debug)]
pub struct Problems(pub Vec<String>);

/// Problems with the global flags (`--threads`), found by `main` before the command runs.
static GLOBAL_PROBLEMS: OnceLock<Vec<String>> = OnceLock::new();

/// Records the global flags' problems; every `Problems` made afterwards starts with them, so
/// that a command reports them together with its own and writes nothing (called once, by
/// `main`).
pub fn set_global_problems(problems: Vec<String>) {
    let _ = GLOBAL_PROBLEMS.set(problems);
}

impl Default for Problems {
    fn default() -> Self {
        Problems(GLOBAL_PROBLEMS.get().cloned().unwrap_or_default())
    }
}

impl Problems {
    /// `Err(Failure::Input)` with every problem when there is one.
    pub fn into_result(self) -> Result<(), Failure> {
        if self.0.is_empty() {
            Ok(())
        } else {
            Err(Failure::Input(self.0))
        }
    }

    pub fn push(&mut self, flag: &str, message: impl std::fmt::Display) {
        self.0.push(format!("{flag}: {message}"));
    }

    /// Whether the elevation of an `AZ_DEG,EL_DEG` direction lies in [-90, 90] (BRIEF's
    /// conventions: elevation = asin(-z/|p|); an azimuth may be any angle); pushes the
    /// problem when it does not. The sweep's `point.elevation_deg` axis holds its values to
    /// the same range.
    pub fn elevation_in_range(&mut self, flag: &str, direction_deg: &[f64]) -> bool {
        let el = direction_deg[1];
        let ok = (-90.0..=90.0).contains(&el);
        if !ok {
            self.push(
                flag,
                format!("the elevation must be in [-90, 90], got {el}"),
            );
        }
        ok
    }

    /// Whether a world point's distance from the origin (mm) is one a spot is traced from:
    /// positive and at most `katoptra_trace::MAX_POINT_DISTANCE_MM`; pushes the problem when
    /// it is not.
    pub fn distance_in_range(&mut self, flag: &str, distance_mm: f64) -> bool {
        let max = katoptra_trace::MAX_POINT_DISTANCE_MM;
        if distance_mm <= 0.0 {
            self.push(flag, format!("must be > 0, got {distance_mm}"));
            false
        } else if distance_mm > max {
            self.push(
                flag,
                format!(
                    "must be at most {max:.0e} (the farthest world point a spot is traced \
                     from, docs/physics.md#forward-sampling), got {distance_mm}"
                ),
            );
            false
        } else {
            true
        }
    }

    /// Whether a sensor point's coordinates are within the traced range
    /// ([`katoptra_trace::MAX_PIXEL_COORDINATE_PX`]); a problem on `flag` if not.
    pub fn pixel_in_range(&mut self, flag: &str, pixel: [f64; 2], text: &str) -> bool {
        let max = katoptra_trace::MAX_PIXEL_COORDINATE_PX;
        let ok = pixel.iter().all(|c| c.abs() <= max);
        if !ok {
            self.push(
                flag,
                format!(
                    "pixel coordinates must be within +-{max:.0e} px (the sensor point from \
                     which a footprint is traced), got {text:?}"
                ),
            );
        }
        ok
    }

    /// `n` comma-separated finite numbers.
    pub fn numbers(&mut self, flag: &str, value: &str, n: usize, what: &str) -> Option<Vec<f64>> {
        let parts: Vec<&str> = value.split(',').map(str::trim).collect();
        if parts.len() != n {
            self.push(flag, format!("expected {what}, got {value:?}"));
            return None;
        }
        let mut out = Vec::with_capacity(n);
        for p in parts {
            match p.parse::<f64>() {
                Ok(v) if v.is_finite() => out.push(v),
                _ => {
                    self.push(
                        flag,
                        format!("expected {what}, got {value:?} ({p:?} is not a finite number)"),
                    );
                    return None;
                }
            }
        }
        Some(out)
    }

    pub fn number(&mut self, flag: &str, value: &str) -> Option<f64> {
        self.numbers(flag, value, 1, "a number").map(|v| v[0])
    }

    pub fn positive_integer(&mut self, flag: &str, value: &str) -> Option<u64> {
        match value.trim().parse::<u64>() {
            Ok(v) if v > 0 => Some(v),
            _ => {
                self.push(flag, format!("expected a positive integer, got {value:?}"));
                None
            }
        }
    }

    /// A plot's file name: it must end in .svg or .png.
    pub fn plot_path(&mut self, flag: &str, path: &Path) {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        if ext != "svg" && ext != "png" {
            self.push(
                flag,
                format!(
                    "the file name must end in .svg or .png, got {:?}",
                    path.display().to_string()
                ),
            );
        }
        // Before the trace, not after it (a missing directory was found once the rays were
        // traced).
        check_writable(flag, path, self);
    }

    /// A positive integer of at most `max`.
    pub fn positive_integer_at_most(&mut self, flag: &str, value: &str, max: u64) -> Option<u64> {
        match self.positive_integer(flag, value) {
            Some(v) if v <= max => Some(v),
            Some(v) => {
                self.push(flag, format!("must be at most {max}, got {v}"));
                None
            }
            None => None,
        }
    }

    /// An image side in pixels: a positive integer of at most `max`.
    pub fn pixels(&mut self, flag: &str, value: &str, max: u64) -> Option<u32> {
        self.positive_integer_at_most(flag, value, max.min(u32::MAX.into()))
            .and_then(|v| u32::try_from(v).ok())
    }

    pub fn integer(&mut self, flag: &str, value: &str) -> Option<u64> {
        match value.trim().parse::<u64>() {
            Ok(v) => Some(v),
            _ => {
                self.push(
                    flag,
                    format!("expected a non-negative integer, got {value:?}"),
                );
                None
            }
        }
    }

    /// `--seed`: a non-negative integer, if given. Commands that read a scene fall back to
    /// the scene's `run.seed`; the studies (`validate`, `compare`, `unwarp-study`) to 1.
    pub fn seed(&mut self, value: Option<&str>) -> Option<u64> {
        value.and_then(|s| self.integer("--seed", s))
    }
}

/// The directory of the bundled scenes, for the commands whose default scenes they are
/// (`validate`, `compare`, `unwarp-study`): `scenes` under the working directory when there
/// is one (the repository's root, where README's commands run), else the `scenes` of the
/// repository this binary was built from while it is still there (a note says so on
/// stderr), else `scenes`, which the command then reports missing with [`scene_not_found`].
pub fn bundled_scenes_dir() -> PathBuf {
    let here = PathBuf::from("scenes");
    if here.is_dir() {
        return here;
    }
    // crates/cli -> the repository's root.
    match Path::new(env!("CARGO_MANIFEST_DIR")).ancestors().nth(2) {
        Some(root) if root.join("scenes").is_dir() => {
            let built = root.join("scenes");
            eprintln!(
                "note: no scenes/ in the working directory; using the bundled scenes of this \
                 build, {}",
                built.display()
            );
            built
        }
        _ => here,
    }
}

/// The problem of a scene file that is not there; for a default (bundled) scene it says
/// where the bundled scenes are looked for.
pub fn scene_not_found(scene: &Path, bundled: bool) -> String {
    if bundled {
        format!(
            "{}: scene file not found (the bundled scenes are looked for in scenes/ under the \
             working directory, then in the repository this binary was built from: run from \
             the repository's root, or give the scene files)",
            scene.display()
        )
    } else {
        format!("{}: scene file not found", scene.display())
    }
}

/// Loads the scene and reports its problems together with the flags' problems.
pub fn load(scene: &Path, set: &[String], problems: Problems) -> Result<LoadedScene, Failure> {
    let loaded = katoptra_scene::load_scene(scene, set);
    let mut lines = problems.0;
    match loaded {
        Ok(s) if lines.is_empty() => {
            for w in &s.warnings {
                eprintln!("warning: {w}");
            }
            Ok(s)
        }
        Ok(_) => Err(Failure::Input(lines)),
        Err(errors) => {
            lines.extend(errors.0.iter().map(|e| e.to_string()));
            Err(Failure::Input(lines))
        }
    }
}

/// The memory this process may use, bytes: the total and what is available now, each the
/// smallest of the system's, its cgroup's (a container's limit) and, on Unix, the process's
/// address-space limit (`ulimit -v`, less the address space already mapped); `limit` names
/// the one that sets the total. `None` where `sysinfo` cannot tell.
#[derive(Clone, Copy, Debug)]
pub struct Memory {
    pub total: u64,
    pub available: u64,
    pub limit: MemoryLimit,
}

/// What sets a process's total memory.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MemoryLimit {
    Machine,
    Cgroup,
    AddressSpace,
}

impl Memory {
    /// The total for a message: "this machine's 25.2 GB".
    fn total_text(&self) -> String {
        let gb = self.total as f64 / 1e9;
        match self.limit {
            MemoryLimit::Machine => format!("this machine's {gb:.1} GB"),
            MemoryLimit::Cgroup => format!("this cgroup's {gb:.1} GB"),
            MemoryLimit::AddressSpace => {
                format!("the {gb:.1} GB address-space limit (ulimit -v)")
            }
        }
    }
}

pub fn machine_memory_bytes() -> Option<Memory> {
    let mut system = sysinfo::System::new().ok()?;
    system.refresh_memory();
    let mut m = Memory {
        total: system.total_memory(),
        available: system.available_memory(),
        limit: MemoryLimit::Machine,
    };
    if let Some(cgroup) = system.cgroup_limits() {
        if cgroup.total_memory < m.total {
            m.total = cgroup.total_memory;
            m.limit = MemoryLimit::Cgroup;
        }
        m.available = m.available.min(cgroup.free_memory);
    }
    #[cfg(unix)]
    if let Ok((soft, _)) = rlimit::getrlimit(rlimit::Resource::AS)
        && soft != rlimit::INFINITY
    {
        if soft < m.total {
            m.total = soft;
            m.limit = MemoryLimit::AddressSpace;
        }
        let mapped = sysinfo::get_current_pid().ok().and_then(|pid| {
            system.refresh_processes(sysinfo::ProcessesToUpdate::Some(&[pid]), false);
            system.process(pid).map(sysinfo::Process::virtual_memory)
        });
        m.available = m.available.min(soft.saturating_sub(mapped.unwrap_or(0)));
    }
    (m.total > 0).then_some(m)
}

/// Limits every mesh BVH build of this process to its total memory
/// ([`machine_memory_bytes`]), so that a mesh too large for it is an input error naming its
/// scene field, not an allocation failure that aborts the process
/// (`katoptra_optics::mirror::limit_mesh_builds`). Nothing when the memory is unknown.
pub fn limit_mesh_builds() {
    if let Some(m) = machine_memory_bytes() {
        katoptra_optics::mirror::limit_mesh_builds(katoptra_optics::mirror::MeshBuildLimit {
            bytes: m.total,
            name: m.total_text(),
        });
    }
}

/// Whether a run that needs about `needed` bytes at its peak fits this machine: an input
/// problem (on `flag`) when it exceeds the total memory; when it exceeds only what is
/// available now, a warning on stderr. `what` names the run ("a render of 768 x 493 px").
pub fn memory_check(flag: &str, what: &str, needed: u64, why: &str) -> Option<String> {
    let gb = |b: u64| b as f64 / 1e9;
    match machine_memory_bytes() {
        Some(m) if needed > m.total => Some(format!(
            "{flag}: {what} needs about {:.1} GB of memory ({why}), more than {}",
            gb(needed),
            m.total_text()
        )),
        Some(m) if needed > m.available => {
            eprintln!(
                "warning: {what} needs about {:.1} GB of memory ({why}) and {:.1} GB is available now; it may run out",
                gb(needed),
                gb(m.available)
            );
            None
        }
        _ => None,
    }
}

/// What every command uses before its own data, bytes: the binary, the scene and the
/// thread pool (a 64 x 64 px unwarp of a 768 x 493 px PNG: 66796 kB resident; a spot's and a
/// footprint's intercept, about 60 MB).
pub const PROCESS_BASE_BYTES: u64 = 64_000_000;

/// A run's memory as a function of its ray count: `base + per_ray * rays` bytes.
#[derive(Clone, Copy, Debug)]
pub struct RayBytes {
    pub per_ray: u64,
    pub base: u64,
}

/// A spot's peak memory, measured with `/usr/bin/time` on the Figure 3 scene: 182 MB at 2e6
/// rays and 551 MB at 8e6, 63 bytes a ray (every ray's landing and weight are kept) over about
/// 60 MB.
pub const SPOT_BYTES: RayBytes = RayBytes {
    per_ray: 64,
    base: PROCESS_BASE_BYTES,
};

/// A footprint's peak memory, measured with `/usr/bin/time` on the Figure 3 scene: 262 MB
/// at 2e6 rays and 871 MB at 8e6, 104 bytes a ray (every ray's direction, class and weight
/// are kept, and sorted for the quantiles) over about 60 MB.
pub const FOOTPRINT_BYTES: RayBytes = RayBytes {
    per_ray: 105,
    base: PROCESS_BASE_BYTES,
};

/// [`memory_check`] for a spot or footprint of `rays` rays, on `--rays` when it was given,
/// else on the scene's `run.rays`.
pub fn rays_memory_check(
    flag_given: bool,
    what: &str,
    rays: u64,
    bytes: RayBytes,
) -> Option<String> {
    memory_check(
        if flag_given { "--rays" } else { "run.rays" },
        &format!("{what} of {rays} rays"),
        bytes
            .base
            .saturating_add(bytes.per_ray.saturating_mul(rays)),
        &format!("about {} bytes a ray", bytes.per_ray),
    )
}

/// Problems with the output directory, found without creating anything: the directory (or,
/// when missing, its nearest existing ancestor) must be a writable directory.
pub(crate) fn output_dir_problem(dir: &Path) -> Option<String> {
    let shown = dir.display();
    let mut probe = dir.to_path_buf();
    loop {
        match std::fs::metadata(&probe) {
            Ok(m) if m.is_dir() => break,
            Ok(_) => {
                return Some(if probe == dir {
                    format!("-o {shown}: exists and is not a directory")
                } else {
                    format!(
                        "-o {shown}: cannot be created: {} is not a directory",
                        probe.display()
                    )
                });
            }
            Err(_) => {
                let parent = match probe.parent() {
                    Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
                    _ => PathBuf::from("."),
                };
                if parent == probe {
                    return Some(format!("-o {shown}: cannot be created"));
                }
                probe = parent;
            }
        }
    }
    // Writable? A temporary file, removed at once (under the write guard, so that an
    // interrupt does not leave it behind).
    let _guard = katoptra_output::atomic::write_guard();
    match tempfile::Builder::new()
        .prefix(".katoptra-probe-")
        .tempfile_in(&probe)
    {
        Ok(_) => None,
        Err(e) if probe == dir => Some(format!("-o {shown}: not writable: {e}")),
        Err(e) => Some(format!(
            "-o {shown}: cannot be created in {}: {e}",
            probe.display()
        )),
    }
}

/// The problems of an output file that is one of the run's inputs (the same file, by device
/// and inode: also through a symbolic or hard link), which writing it would replace: `sweep
/// scene.json -o scene.json` overwrote the scene with the sweep's results. `inputs` pairs
/// each input with what names it (`the scene file`, [`scene_inputs`]). A file that does not
/// exist yet is no input.
pub fn output_is_input(flag: &str, output: &Path, inputs: &[(String, &Path)]) -> Vec<String> {
    let shown = output.display().to_string();
    inputs
        .iter()
        .filter(|(_, input)| same_file::is_same_file(output, input).unwrap_or(false))
        .map(|(what, input)| {
            let named = input.display().to_string();
            let via = if named == shown {
                String::new()
            } else {
                format!(" {named:?}")
            };
            format!(
                "{flag}: {shown:?} is {what}{via}: writing it would replace that input; choose another file"
            )
        })
        .collect()
}

/// The files `scene` reads, named for [`output_is_input`] ("the scene's mirror.file").
pub fn scene_inputs(scene: &LoadedScene) -> Vec<(String, &Path)> {
    scene
        .inputs
        .iter()
        .map(|(what, path)| (format!("the scene's {what}"), path.as_path()))
        .collect()
}

/// Checks that `path` can be created: its directory exists and accepts a new file, and it
/// is not a directory.
pub fn check_writable(flag: &str, path: &Path, p: &mut Problems) {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        p.push(
            flag,
            format!(
                "the directory {:?} of {:?} does not exist",
                dir.display().to_string(),
                path.display().to_string()
            ),
        );
        return;
    }
    if path.is_dir() {
        p.push(
            flag,
            format!("{:?} is a directory", path.display().to_string()),
        );
        return;
    }
    let probe = dir.join(format!(".katoptra-probe-{}", std::process::id()));
    // Under the write guard, so that an interrupt does not leave the probe behind.
    let _guard = katoptra_output::atomic::write_guard();
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
    {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
        }
        Err(e) => p.push(
            flag,
            format!(
                "cannot create {:?} in {:?}: {e}",
                path.display().to_string(),
                dir.display().to_string()
            ),
        ),
    }
}
