//! The fuzz targets' bodies (`fuzz/fuzz_targets/common.rs`, docs/reliability.md#fuzzing) on
//! the committed inputs: the seed inputs of each target and the inputs of the crashes the
//! fuzzers found. The fuzz crate is outside the workspace; including its bodies here makes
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
fn mesh_target_passes_its_seeds_and_the_crash_it_found() {
    for path in files(&root().join("fuzz/seeds/mesh"), None) {
        common::mesh(&std::fs::read(&path).unwrap());
    }
    // The input of the tobj overflow the mesh fuzzer found (docs/reliability.md), as an OBJ
    // (option byte 0) and with flat, flipped normals (6).
    let crash = root().join("crates/scene/tests/fixtures/face-normal-index-out-of-range.obj");
    let obj = std::fs::read(crash).unwrap();
    for options in [0u8, 6] {
        let mut data = vec![options];
        data.extend_from_slice(&obj);
        common::mesh(&data);
    }
}

#[test]
fn overrides_target_passes_its_seeds() {
    for path in files(&root().join("fuzz/seeds/overrides"), None) {
        common::overrides(&std::fs::read(&path).unwrap());
    }
}
