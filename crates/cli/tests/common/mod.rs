//! What every CLI test file needs: running the built `katoptra` binary from the repository
//! root, reading its output, and sending it a signal mid-run. Each test file is its own crate
//! and uses only some of these, hence the `dead_code` allowance.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The repository root, where the bundled scenes' relative paths resolve.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Runs katoptra with `args` in the repository root and waits for it.
pub fn katoptra(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_katoptra"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("run katoptra")
}

pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Asserts a zero exit status, showing stderr otherwise.
pub fn ok(out: &Output) {
    assert!(
        out.status.success(),
        "exit {:?}, stderr: {}",
        out.status.code(),
        stderr(out)
    );
}

/// Asserts exit code 2 (bad input) and that stderr contains `needle`; returns stderr.
pub fn refused(out: &Output, needle: &str) -> String {
    let e = stderr(out);
    assert_eq!(out.status.code(), Some(2), "stderr: {e}");
    assert!(e.contains(needle), "stderr does not name {needle}: {e}");
    e
}

/// Asserts success and parses stdout as JSON.
pub fn json(out: &Output) -> serde_json::Value {
    ok(out);
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

/// Starts katoptra, waits `delay` after `started` says the work has begun, sends `signal`
/// with `kill` and returns its output; kills it if the test fails on the way.
#[cfg(unix)]
pub fn interrupt(
    args: &[&str],
    started: impl Fn() -> bool,
    delay: Duration,
    signal: &str,
) -> Output {
    struct Reap(Option<std::process::Child>);
    impl Drop for Reap {
        fn drop(&mut self) {
            if let Some(c) = self.0.as_mut() {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
    }
    let child = Command::new(env!("CARGO_BIN_EXE_katoptra"))
        .args(args)
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run katoptra");
    let id = child.id().to_string();
    let mut child = Reap(Some(child));
    let deadline = Instant::now() + Duration::from_secs(60);
    while !started() {
        assert!(Instant::now() < deadline, "the work did not start");
        assert!(
            child.0.as_mut().unwrap().try_wait().unwrap().is_none(),
            "katoptra ended before the signal"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(delay);
    assert!(
        child.0.as_mut().unwrap().try_wait().unwrap().is_none(),
        "katoptra ended before the signal: make the job longer"
    );
    let sent = Command::new("kill")
        .args([signal, &id])
        .status()
        .expect("run kill");
    assert!(sent.success());
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        if child.0.as_mut().unwrap().try_wait().unwrap().is_some() {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "katoptra did not stop after {signal}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child.0.take().unwrap().wait_with_output().unwrap()
}

/// This machine's memory (`MemTotal` of /proc/meminfo), kB.
#[cfg(target_os = "linux")]
pub fn mem_total_kb() -> u64 {
    let meminfo = std::fs::read_to_string("/proc/meminfo").unwrap();
    meminfo
        .lines()
        .find_map(|l| l.strip_prefix("MemTotal:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap()
}

/// Runs katoptra with `args` (words split by the shell) under an address-space limit of
/// `limit_kb` kB (`ulimit -v`), from the repository root.
#[cfg(target_os = "linux")]
pub fn katoptra_under_ulimit(limit_kb: u64, args: &str) -> Output {
    Command::new("sh")
        .arg("-c")
        .arg(format!("ulimit -v {limit_kb} && exec \"$0\" {args}"))
        .arg(env!("CARGO_BIN_EXE_katoptra"))
        .current_dir(root())
        .output()
        .expect("run katoptra under sh")
}
