//! Scene stage: the scene file (JSON) parsed, checked and turned into optics objects.
//!
//! Parsing is split from construction, in two validation passes like pbrt-v4 and Mitsuba:
//! 1. *structural*: the JSON (after `--set` overrides) is validated against the JSON Schema
//!    that schemars generates from the spec types ([`spec`]), collecting every unknown key,
//!    wrong type and out-of-range value; then it is deserialised into [`SceneSpec`];
//! 2. *semantic*: cross-field rules (a real image forms, the stop fits the lens, the lens is
//!    outside the mirror, ...) while the optics objects are built, loading mesh and image
//!    files on the way.
//!
//! Every problem is reported at once, sorted by path, as `path: message`. Nothing here panics
//! on any input.

mod build;
mod dicts;
mod docs;
pub mod error;
mod image_io;
mod mesh_cache;
mod mesh_io;
mod overrides;
mod parse;
mod schema;
pub mod spec;

pub use build::num;
pub use dicts::{fuzz_dictionaries, fuzz_override_seeds};
pub use docs::{scene_format_markdown, write_scene_format_doc};
pub use error::{SceneError, SceneErrors};
pub use mesh_cache::{MESH_CACHE_ENTRIES, MeshCache};
pub use mesh_io::{MeshFormat, parse_mesh};
pub use overrides::{apply_overrides, override_path, override_removes, override_scope};
pub use schema::json_schema;
pub use spec::SceneSpec;

use katoptra_optics::Rig;
use katoptra_optics::world::World;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Sampling and output settings (the scene's `run` object, defaults filled in).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunSettings {
    pub rays: u64,
    pub seed: u64,
    pub spp: u32,
    pub exposure_ev: f64,
    pub png_bit_depth: u8,
}

/// A validated scene with its optics objects built.
#[derive(Clone, Debug)]
pub struct LoadedScene {
    /// The resolved scene: the file with overrides applied and defaults filled in.
    pub spec: SceneSpec,
    pub rig: Rig,
    pub world: World,
    pub run: RunSettings,
    /// The scene file, when loaded from one.
    pub source: Option<PathBuf>,
    /// Problems that do not stop the scene from loading.
    pub warnings: Vec<String>,
    /// The files the scene reads (meshes, images), each with the JSON path that names it
    /// (`mirror.file`, `world.objects[0].pattern.file`), resolved against the scene's
    /// directory: a command refuses to write over them.
    pub inputs: Vec<(String, PathBuf)>,
}

impl LoadedScene {
    /// The resolved scene as JSON (loadable again from the same directory).
    pub fn spec_json(&self) -> Value {
        serde_json::to_value(&self.spec).unwrap_or(Value::Null)
    }
}

/// Loads, overrides, validates and builds the scene file at `path`. Mesh and image paths in
/// it are relative to its directory. A file that cannot be read is a [`SceneErrors`] too.
pub fn load_scene(path: &Path, overrides: &[String]) -> Result<LoadedScene, SceneErrors> {
    let shown = path.display().to_string();
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(SceneErrors::single(shown, "scene file not found"));
        }
        Err(e) => {
            return Err(SceneErrors::single(
                shown,
                format!("cannot read the scene file: {e}"),
            ));
        }
    };
    let base_dir = path.parent().unwrap_or(Path::new("."));
    // A UTF-8 byte-order mark, which some editors write, is not JSON but means nothing
    // (RFC 8259 sec. 8.1 lets a parser ignore it); it was "expected value at line 1 column 1".
    let text = text.strip_prefix('\u{feff}').unwrap_or(&text);
    let mut scene = load(text, base_dir, overrides, &shown, None)?;
    scene.source = Some(path.to_path_buf());
    Ok(scene)
}

/// As [`load_scene`], from JSON text; relative file paths resolve against `base_dir`.
pub fn load_scene_str(
    json: &str,
    base_dir: &Path,
    overrides: &[String],
) -> Result<LoadedScene, SceneErrors> {
    load(json, base_dir, overrides, "", None)
}

/// [`load_scene_str`], its mesh mirror taken from `meshes` when an earlier load built the
/// same one (the same scene either way: [`MeshCache`]).
pub fn load_scene_str_with(
    json: &str,
    base_dir: &Path,
    overrides: &[String],
    meshes: &MeshCache,
) -> Result<LoadedScene, SceneErrors> {
    load(json, base_dir, overrides, "", Some(meshes))
}

fn load(
    json: &str,
    base_dir: &Path,
    overrides: &[String],
    shown: &str,
    meshes: Option<&MeshCache>,
) -> Result<LoadedScene, SceneErrors> {
    let mut value: Value = match parse::parse_json(json) {
        Ok(v) => v,
        Err(Err(e)) => {
            return Err(SceneErrors::single(shown, format!("invalid JSON: {e}")));
        }
        Err(Ok(mut duplicates)) => {
            error::sort_errors(&mut duplicates);
            return Err(SceneErrors(duplicates));
        }
    };
    let mut errors = Vec::new();
    if let Err(e) = apply_overrides(&mut value, overrides) {
        errors.extend(e);
    }
    integral_numbers_as_integers(&mut value);
    let structural = schema::structural_errors(&value);
    // Unknown fields and wrongly typed values are set aside (in a copy) so that the meaning
    // of the rest can still be checked in the same run; array elements are never removed,
    // so indices in messages stay right.
    let mut typed_value = None;
    let mut set_aside: Vec<String> = Vec::new();
    if !structural.is_empty() {
        let mut copy = value.clone();
        for s in &structural {
            if s.unknown_field || s.wrong_type {
                let removed = remove_key(&mut copy, &s.segs);
                if removed && s.wrong_type {
                    set_aside.push(s.error.path.clone());
                }
            }
        }
        typed_value = Some(copy);
    }
    let structural_paths: Vec<String> = structural.iter().map(|s| s.error.path.clone()).collect();
    let structure_ok = structural.is_empty();
    errors.extend(structural.into_iter().map(|s| s.error));
    let mut built = None;
    match serde_path_to_error::deserialize::<_, SceneSpec>(typed_value.as_ref().unwrap_or(&value)) {
        Ok(spec) => match build::build(&spec, base_dir, meshes) {
            Ok(b) => built = Some((spec, b)),
            Err(semantic) => {
                // Drop what the structural pass already explains: the same path, or a
                // cross-field rule over a value that was set aside.
                let explained = |path: &str| {
                    structural_paths.iter().any(|p| p == path)
                        || set_aside.iter().any(|p| is_ancestor_or_same(path, p))
                };
                errors.extend(semantic.into_iter().filter(|e| !explained(&e.path)));
            }
        },
        Err(e) => {
            if structure_ok {
                let path = e.path().to_string();
                let path = if path == "." { String::new() } else { path };
                errors.push(SceneError::new(path, e.inner().to_string()));
            }
        }
    }
    if errors.is_empty() && built.is_none() {
        errors.push(SceneError::new(
            shown,
            "internal error: the scene could not be built although no problem was found",
        ));
    }
    if !errors.is_empty() {
        error::sort_errors(&mut errors);
        return Err(SceneErrors(errors));
    }
    let Some((spec, b)) = built else {
        return Err(SceneErrors::single(
            shown,
            "internal error: no scene was built",
        ));
    };
    let run = RunSettings {
        rays: spec.run.rays,
        seed: spec.run.seed,
        spp: spec.run.spp,
        exposure_ev: spec.run.exposure_ev,
        png_bit_depth: spec.run.png_bit_depth,
    };
    Ok(LoadedScene {
        spec,
        rig: b.rig,
        world: b.world,
        run,
        source: None,
        warnings: b.warnings,
        inputs: b.inputs,
    })
}

/// Writes every number with an integral value that an `f64` holds exactly (`|x| <= 2^53`,
/// not `-0`) as an integer: JSON Schema counts `1e8` as an integer (2020-12 validation, sec.
/// 6.1.1), but serde would refuse it for a count (`run.rays=1e8` was "invalid type: floating
/// point `100000000.0`, expected u64"). Real-valued fields read the integer as the same
/// `f64`.
fn integral_numbers_as_integers(v: &mut Value) {
    const EXACT: f64 = 9_007_199_254_740_992.0; // 2^53
    match v {
        Value::Number(n) if n.is_f64() => {
            if let Some(x) = n.as_f64()
                && x.fract() == 0.0
                && x.abs() <= EXACT
                && !(x == 0.0 && x.is_sign_negative())
            {
                *v = if x < 0.0 {
                    Value::from(x as i64)
                } else {
                    Value::from(x as u64)
                };
            }
        }
        Value::Array(items) => items.iter_mut().for_each(integral_numbers_as_integers),
        Value::Object(fields) => fields.values_mut().for_each(integral_numbers_as_integers),
        _ => {}
    }
}

/// `a` is `b` or a path above it (`camera` for `camera.sensor.distance_mm`, not
/// `camera.sens`); the empty path is above every path.
pub fn is_ancestor_or_same(a: &str, b: &str) -> bool {
    a.is_empty() || a == b || b.starts_with(&format!("{a}.")) || b.starts_with(&format!("{a}["))
}

/// Removes the object field at `segs` (never an array element); true if something was removed.
fn remove_key(doc: &mut Value, segs: &[error::Seg]) -> bool {
    let Some((error::Seg::Key(last), parents)) = segs.split_last() else {
        return false;
    };
    let mut node = doc;
    for s in parents {
        node = match (s, node) {
            (error::Seg::Key(k), Value::Object(m)) => match m.get_mut(k) {
                Some(n) => n,
                None => return false,
            },
            (error::Seg::Index(i), Value::Array(a)) => match a.get_mut(*i) {
                Some(n) => n,
                None => return false,
            },
            _ => return false,
        };
    }
    match node {
        Value::Object(m) => m.remove(last).is_some(),
        _ => false,
    }
}
