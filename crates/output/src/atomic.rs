//! Atomic file writes: temporary file in the target's directory, fsync, rename.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Encode { path: PathBuf, message: String },
}

impl OutputError {
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        OutputError::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub fn encode(path: &Path, message: impl std::fmt::Display) -> Self {
        OutputError::Encode {
            path: path.to_path_buf(),
            message: message.to_string(),
        }
    }
}

/// Serialises file writes with the interrupt handler (`katoptra` installs one): while it is
/// held, a temporary file of this process may exist; the handler takes it before it ends the
/// process, so an interrupt (Ctrl-C) never leaves a half-written or temporary file behind.
static WRITES: Mutex<()> = Mutex::new(());

/// Holds off the interrupt handler's exit until the guard is dropped: take it around any
/// code that creates a temporary file (the writes here take it themselves). A panic while
/// it was held does not poison it for the handler.
pub fn write_guard() -> MutexGuard<'static, ()> {
    WRITES
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// Writes `bytes` to `path` atomically: a temporary file next to it (same file system) is
/// written, flushed to disk and renamed over `path`. On any error the temporary file is
/// removed and `path` is left as it was.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let _guard = write_guard();
    let tmp = stage(path, bytes)?;
    tmp.persist(path)
        .map_err(|e| OutputError::io(path, e.error))?;
    Ok(())
}

/// Writes several files atomically as a set, as far as a file system allows: every file is
/// first written in full to a temporary file beside its target and flushed; only when all of
/// them are on disk are they renamed over their targets, in order. A target that is a
/// directory is refused before anything is written. A failure while writing (a full disk, an
/// unwritable directory) removes every temporary file and leaves every target as it was, and
/// so does a rename that fails after earlier ones succeeded (see [`persist_all`]): no partial
/// set of outputs is left behind.
pub fn write_atomic_all(files: &[(PathBuf, Vec<u8>)]) -> Result<(), OutputError> {
    let _guard = write_guard();
    // `rename` cannot replace a directory; found now, the set fails before any file is made
    // (render -o D with D/ghost.png a directory left D/total.png and D/direct.png behind).
    if let Some((path, _)) = files.iter().find(|(path, _)| path.is_dir()) {
        return Err(OutputError::io(
            path,
            std::io::Error::from(std::io::ErrorKind::IsADirectory),
        ));
    }
    let mut staged = Vec::with_capacity(files.len());
    for (path, bytes) in files {
        // On error the files staged so far are dropped, which removes them.
        staged.push(stage(path, bytes)?);
    }
    persist_all(staged, files)
}

/// Renames the staged files over their targets, in order. Each existing target is first
/// hard-linked to a backup beside it; if a rename fails, the targets already replaced are
/// put back from their backups (or removed, if they did not exist), so the set is all or
/// nothing. A target whose backup link could not be made (a file system without hard links)
/// stays replaced in that case. The backups are removed when the set is done.
fn persist_all(
    staged: Vec<tempfile::NamedTempFile>,
    files: &[(PathBuf, Vec<u8>)],
) -> Result<(), OutputError> {
    let backups: Vec<Backup> = files
        .iter()
        .map(|(path, _)| match std::fs::symlink_metadata(path) {
            Ok(m) if m.is_file() => tempfile::Builder::new()
                .prefix(".katoptra-")
                .suffix(".bak")
                .make_in(parent_dir(path), |backup| std::fs::hard_link(path, backup))
                .map_or(Backup::Unsaved, Backup::Saved),
            Ok(_) => Backup::Unsaved,
            Err(_) => Backup::Absent,
        })
        .collect();
    for (done, (tmp, (path, _))) in staged.into_iter().zip(files).enumerate() {
        if let Err(e) = tmp.persist(path) {
            for (backup, (replaced, _)) in backups.into_iter().zip(files).take(done) {
                // Best effort: the error reported is the rename's.
                match backup {
                    Backup::Saved(b) => drop(b.persist(replaced)),
                    Backup::Absent => drop(std::fs::remove_file(replaced)),
                    Backup::Unsaved => {}
                }
            }
            return Err(OutputError::io(path, e.error));
        }
    }
    Ok(())
}

/// A target's state before its set is renamed into place.
enum Backup {
    /// It did not exist.
    Absent,
    /// A hard link to the old file, removed when dropped.
    Saved(tempfile::NamedTempFile<()>),
    /// It existed but could not be linked (or is not a regular file).
    Unsaved,
}

/// The directory a file of `path` is created in.
fn parent_dir(path: &Path) -> &Path {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

/// The temporary file for `path`, written and flushed to disk; removed when dropped.
fn stage(path: &Path, bytes: &[u8]) -> Result<tempfile::NamedTempFile, OutputError> {
    let dir = parent_dir(path);
    let mut builder = tempfile::Builder::new();
    builder.prefix(".katoptra-").suffix(".tmp");
    // Temporary files are created owner-only (0600); the output is an ordinary file
    // (0644 before the umask, as `File::create` would make it).
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o644));
    }
    let mut tmp = builder
        .tempfile_in(dir)
        .map_err(|e| OutputError::io(path, e))?;
    tmp.write_all(bytes).map_err(|e| OutputError::io(path, e))?;
    tmp.as_file()
        .sync_all()
        .map_err(|e| OutputError::io(path, e))?;
    Ok(tmp)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_and_replaces() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.txt");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        // Only the file itself remains: no temporary files.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    /// The names in `dir`, sorted.
    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn a_set_with_a_directory_for_a_target_writes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b, c) = (
            dir.path().join("a"),
            dir.path().join("b"),
            dir.path().join("c"),
        );
        std::fs::write(&a, b"old a").unwrap();
        std::fs::create_dir(&b).unwrap();
        let set = [
            (a.clone(), b"new a".to_vec()),
            (c, b"c".to_vec()),
            (b.clone(), b"b".to_vec()),
        ];
        let e = write_atomic_all(&set).unwrap_err().to_string();
        assert!(
            e.contains(&b.display().to_string()) && e.contains("directory"),
            "{e}"
        );
        assert_eq!(std::fs::read(&a).unwrap(), b"old a");
        assert_eq!(names(dir.path()), ["a", "b"]);
    }

    #[test]
    fn a_rename_that_fails_midway_puts_the_earlier_targets_back() {
        // persist_all without the directory check: the third rename fails (a directory),
        // after the first replaced an old file and the second made a new one.
        let dir = tempfile::tempdir().unwrap();
        let (a, c, d) = (
            dir.path().join("a"),
            dir.path().join("c"),
            dir.path().join("d"),
        );
        std::fs::write(&a, b"old a").unwrap();
        std::fs::create_dir(&d).unwrap();
        std::fs::write(d.join("inside"), b"x").unwrap();
        let set = [
            (a.clone(), b"new a".to_vec()),
            (c, b"c".to_vec()),
            (d.clone(), b"d".to_vec()),
        ];
        let staged = set.iter().map(|(p, b)| stage(p, b).unwrap()).collect();
        let e = persist_all(staged, &set).unwrap_err().to_string();
        assert!(e.contains(&d.display().to_string()), "{e}");
        assert_eq!(std::fs::read(&a).unwrap(), b"old a");
        // No new file, no temporary, no backup left.
        assert_eq!(names(dir.path()), ["a", "d"]);
        // And a set that succeeds leaves no backup either.
        let set = [(a.clone(), b"new a".to_vec())];
        write_atomic_all(&set).unwrap();
        assert_eq!(std::fs::read(&a).unwrap(), b"new a");
        assert_eq!(names(dir.path()), ["a", "d"]);
    }

    #[test]
    fn unwritable_directory_is_an_error_naming_the_file() {
        let p = Path::new("/nonexistent-katoptra-dir/out.png");
        let e = write_atomic(p, b"x").unwrap_err().to_string();
        assert!(e.contains("/nonexistent-katoptra-dir/out.png"), "{e}");
    }
}
