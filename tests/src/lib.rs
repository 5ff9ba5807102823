//! Integration tests, and what they share with `cargo xtask`: the fingerprint of the inputs
//! of the committed figures and validation report.

use std::path::{Path, PathBuf};

/// The repository's root (this crate lives in `tests/`).
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from(".."))
}

pub mod fingerprint {
    //! The committed `docs/validation.md` and `docs/figures/` are made by `cargo xtask figures`
    //! from the scenes and the code. Their fingerprint is the SHA-256 (FIPS 180-4, through the
    //! `sha2` crate) of every input file, in sorted path order, each as its path, a NUL, its
    //! length, a NUL and its bytes with CRLF normalised to LF (so a Windows checkout hashes
    //! the same). Inputs: `Cargo.lock`, `scenes/**`, and the `src/**` of every crate under
    //! `crates/` (tests, benches and docs do not change the figures).

    use sha2::{Digest, Sha256};
    use std::path::{Path, PathBuf};

    /// Where `cargo xtask figures` records the fingerprint of what it generated from.
    pub const FINGERPRINT_FILE: &str = "docs/figures/FINGERPRINT";

    fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> std::io::Result<()> {
        for entry in std::fs::read_dir(dir)? {
            let path = entry?.path();
            if path.is_dir() {
                walk(&path, out)?;
            } else {
                out.push(path);
            }
        }
        Ok(())
    }

    /// The input files, relative to `root`, sorted.
    pub fn inputs(root: &Path) -> std::io::Result<Vec<PathBuf>> {
        let mut files = vec![root.join("Cargo.lock")];
        walk(&root.join("scenes"), &mut files)?;
        for entry in std::fs::read_dir(root.join("crates"))? {
            let src = entry?.path().join("src");
            if src.is_dir() {
                walk(&src, &mut files)?;
            }
        }
        let mut rel: Vec<PathBuf> = files
            .into_iter()
            .filter_map(|p| p.strip_prefix(root).ok().map(Path::to_path_buf))
            .collect();
        rel.sort();
        Ok(rel)
    }

    /// Hex SHA-256 of the inputs under `root`.
    pub fn fingerprint(root: &Path) -> std::io::Result<String> {
        let mut hasher = Sha256::new();
        for rel in inputs(root)? {
            let bytes = std::fs::read(root.join(&rel))?;
            let mut normalised = Vec::with_capacity(bytes.len());
            let mut i = 0;
            while i < bytes.len() {
                if bytes[i] == b'\r' && bytes.get(i + 1) == Some(&b'\n') {
                    i += 1;
                    continue;
                }
                normalised.push(bytes[i]);
                i += 1;
            }
            let name = rel.to_string_lossy().replace('\\', "/");
            hasher.update(name.as_bytes());
            hasher.update([0]);
            hasher.update(normalised.len().to_string().as_bytes());
            hasher.update([0]);
            hasher.update(&normalised);
        }
        Ok(hasher
            .finalize()
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect())
    }
}
