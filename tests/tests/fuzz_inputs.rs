//! The fuzz targets' bodies (`fuzz/fuzz_targets/common.rs`, docs/reliability.md#fuzzing) on
//! the committed inputs: the seed inputs of each target, the inputs of the crashes the
//! fuzzers found, and every target's committed corpus (`fuzz/corpus.tar.xz`, unpacked in
//! memory: about 9,800 inputs in a few seconds). The fuzz crate is outside the workspace; including its bodies here makes
//! `cargo test` compile them against the current API and run the same checks the fuzzers
//! run (every outcome a scene that reloads and traces, or an error with messages; nothing
//! panics).

#[path = "../../fuzz/fuzz_targets/common.rs"]
mod common;

use katoptra_tests::repo_root as root;
use std::path::{Path, PathBuf};

/// The files of a folder, sorted (at least one).
fn files(dir: &Path, ext: Option<&str>) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file() && ext.is_none_or(|x| p.extension().is_some_and(|e| e == x)))
        .collect();
    out.sort();
    assert!(!out.is_empty(), "no inputs in {}", dir.display());
    out
}

#[test]
fn scene_target_passes_the_bundled_scenes() {
    for path in files(&root().join("scenes"), Some("json")) {
        let data = std::fs::read(&path).unwrap();
        common::scene(&data);
        // With overrides after the NUL byte, as the fuzzer splices them.
        let mut with_set = data.clone();
        with_set.extend_from_slice(b"\0camera.stop.f_number=4\nmirror.kind=hyperboloid");
        common::scene(&with_set);
    }
}

#[test]
fn mesh_target_passes_its_seeds_and_the_crashes_it_found() {
    for path in files(&root().join("fuzz/seeds/mesh"), None) {
        common::mesh(&std::fs::read(&path).unwrap());
    }
    // The inputs of the tobj overflow and of the sliver triangles' 2.4 GB fragment tree that
    // the mesh fuzzer found (docs/reliability.md#fixed-problems), as OBJs (option byte 0) and
    // with flat, flipped normals (6).
    for fixture in ["face-normal-index-out-of-range.obj", "sliver-triangles.obj"] {
        let obj = std::fs::read(root().join("crates/scene/tests/fixtures").join(fixture)).unwrap();
        for options in [0u8, 6] {
            let mut data = vec![options];
            data.extend_from_slice(&obj);
            common::mesh(&data);
        }
    }
}

#[test]
fn overrides_target_passes_its_seeds() {
    // The hand-written seeds and the schema's (`katoptra_scene::fuzz_override_seeds`).
    let seeds = files(&root().join("fuzz/seeds/overrides"), None);
    for path in seeds
        .into_iter()
        .chain(files(&root().join("fuzz/seeds/overrides-schema"), None))
    {
        common::overrides(&std::fs::read(&path).unwrap());
    }
}

/// Every file of `fuzz/corpus.tar.xz` (docs/reliability.md#fuzzing), unpacked once for all
/// the tests of this binary: the inputs the fuzzers kept, minimised, as of the last
/// committed round, named `corpus/<target>/<hash>`.
fn archive() -> &'static [(String, Vec<u8>)] {
    static FILES: std::sync::OnceLock<Vec<(String, Vec<u8>)>> = std::sync::OnceLock::new();
    FILES.get_or_init(|| {
        let packed = std::fs::read(root().join("fuzz/corpus.tar.xz")).unwrap();
        let mut tar_bytes = Vec::new();
        lzma_rs::xz_decompress(&mut packed.as_slice(), &mut tar_bytes).unwrap();
        let mut archive = tar::Archive::new(tar_bytes.as_slice());
        let mut out = Vec::new();
        for entry in archive.entries().unwrap() {
            let mut entry = entry.unwrap();
            let name = entry.path().unwrap().to_string_lossy().into_owned();
            if entry.header().entry_type().is_file() {
                let mut data = Vec::new();
                std::io::Read::read_to_end(&mut entry, &mut data).unwrap();
                out.push((name, data));
            }
        }
        out
    })
}

/// The committed corpus of `target`: the archive's files under `corpus/<target>/`.
fn corpus(target: &str) -> Vec<&'static (String, Vec<u8>)> {
    let prefix = format!("corpus/{target}/");
    archive()
        .iter()
        .filter(|(name, _)| name.starts_with(&prefix))
        .collect()
}

/// Runs `body` on every corpus input of `target` (in parallel) and fails naming each input
/// it panicked on (the panic messages are printed above). `min_inputs` guards against an
/// archive that lost a target's corpus.
fn replay(target: &str, min_inputs: usize, body: fn(&[u8])) {
    use rayon::prelude::*;
    let inputs = corpus(target);
    assert!(
        inputs.len() >= min_inputs,
        "fuzz/corpus.tar.xz holds {} inputs for {target}, expected at least {min_inputs}",
        inputs.len()
    );
    let failed: Vec<&str> = inputs
        .par_iter()
        .filter(|(_, data)| {
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| body(data))).is_err()
        })
        .map(|(name, _)| name.as_str())
        .collect();
    assert!(failed.is_empty(), "the {target} body failed on {failed:?}");
}

// The committed corpora replayed: what the fuzzers once passed stays passing without them.
// Each minimum is below half of its corpus when it was set (2026-12-17, after round 12:
// scene 3,659, overrides 2,905, mesh 1,019; every later round's corpus is in
// docs/reliability.md#results), so a minimisation that shrinks a corpus still passes.

#[test]
fn scene_target_passes_its_committed_corpus() {
    replay("scene", 1500, common::scene);
}

#[test]
fn overrides_target_passes_its_committed_corpus() {
    replay("overrides", 1200, common::overrides);
}

#[test]
fn mesh_target_passes_its_committed_corpus() {
    replay("mesh", 500, common::mesh);
}
