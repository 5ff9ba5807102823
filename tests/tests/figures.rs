//! The committed validation report and figures are not stale: `cargo xtask figures` recorded
//! the fingerprint of the scenes and code they were made from (tests/src/lib.rs), and it must
//! equal the fingerprint of the tree being tested.

use katoptra_tests::fingerprint::{FINGERPRINT_FILE, fingerprint, inputs};

use katoptra_tests::repo_root as root;

#[test]
fn committed_figures_match_the_scenes_and_code() {
    let root = root();
    let recorded = std::fs::read_to_string(root.join(FINGERPRINT_FILE))
        .unwrap_or_else(|e| panic!("{FINGERPRINT_FILE}: {e}; run `cargo xtask figures`"));
    let now = fingerprint(&root).expect("fingerprint of the inputs");
    assert_eq!(
        recorded.trim(),
        now,
        "docs/validation.md and docs/figures/ are stale with respect to the {} input files \
         (scenes/, crates/*/src/, Cargo.lock): run `cargo xtask figures` and commit the result",
        inputs(&root).map(|v| v.len()).unwrap_or(0)
    );
}

#[test]
fn every_figure_the_report_links_exists() {
    let root = root();
    let report =
        std::fs::read_to_string(root.join("docs/validation.md")).expect("docs/validation.md");
    let mut links = 0;
    for part in report.split("](").skip(1) {
        let Some(end) = part.find(')') else { continue };
        let link = &part[..end];
        if link.starts_with("figures/") {
            links += 1;
            assert!(
                root.join("docs").join(link).is_file(),
                "docs/validation.md links {link}, which is missing"
            );
        }
    }
    assert!(links > 20, "docs/validation.md links only {links} figures");
}

#[test]
fn fingerprint_changes_with_an_input() {
    // The staleness check can fail: a copy of one scene with one byte changed hashes differently.
    let dir = std::env::temp_dir().join(format!("katoptra-fp-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("scenes")).unwrap();
    std::fs::create_dir_all(dir.join("crates/a/src")).unwrap();
    std::fs::write(dir.join("Cargo.lock"), "lock\n").unwrap();
    std::fs::write(dir.join("crates/a/src/lib.rs"), "fn f() {}\n").unwrap();
    std::fs::write(dir.join("scenes/s.json"), "{\"a\": 1}\n").unwrap();
    let before = fingerprint(&dir).unwrap();
    std::fs::write(dir.join("scenes/s.json"), "{\"a\": 2}\n").unwrap();
    let after = fingerprint(&dir).unwrap();
    std::fs::write(dir.join("scenes/s.json"), "{\"a\": 1}\r\n").unwrap();
    let crlf = fingerprint(&dir).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert_ne!(before, after);
    assert_eq!(before, crlf, "CRLF line ends must hash as LF");
}
