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

/// `docs/compare.md` quotes numbers of the default `katoptra compare` run; `cargo xtask
/// figures` commits that run as `docs/figures/compare.json` (under the fingerprint above).
/// Each quote is rebuilt here from the JSON with the doc's wording and rounding, and every
/// one the doc lacks is reported (with what it should say).
#[test]
fn compare_md_quotes_the_committed_compare_run() {
    use serde_json::Value;
    let root = root();
    let doc = std::fs::read_to_string(root.join("docs/compare.md")).expect("docs/compare.md");
    let doc = doc.split_whitespace().collect::<Vec<_>>().join(" ");
    let run: Value = serde_json::from_str(
        &std::fs::read_to_string(root.join("docs/figures/compare.json"))
            .expect("docs/figures/compare.json: run `cargo xtask figures`"),
    )
    .expect("compare.json parses");
    // The default run: no flags but the output directory (and the seed it records).
    let command = run["meta"]["command"].as_str().unwrap_or_default();
    let words: Vec<&str> = command.split_whitespace().collect();
    assert!(
        matches!(words[..], ["katoptra", "compare", "-o", _, "--seed", "1"]),
        "docs/figures/compare.json is not the default run: {command:?}"
    );
    let results = &run["results"];
    let num = |v: &Value, pointer: &str| {
        v.pointer(pointer)
            .and_then(Value::as_f64)
            .unwrap_or_else(|| panic!("compare.json: no number at {pointer}"))
    };
    let rig = |slug: &str| {
        results["mirrors"]["mirrors"]
            .as_array()
            .and_then(|m| m.iter().find(|r| r["slug"] == slug))
            .unwrap_or_else(|| panic!("compare.json: no mirror {slug}"))
    };
    let in_words = |n: usize| match n {
        1 => "one".to_string(),
        2 => "two".to_string(),
        n => n.to_string(),
    };
    let mut expected: Vec<String> = Vec::new();

    // The mirrors: loci, and the Figure 2 cone's focus and blur.
    let point_locus = [
        "lin-bajcsy-2001-fig11-hyperboloid",
        "lin-bajcsy-2001-fig11-paraboloid",
    ]
    .map(|s| num(rig(s), "/locus/rms_mm"))
    .into_iter()
    .fold(0.0, f64::max);
    expected.push(format!(
        "the hyperboloid and the paraboloid have a point locus (RMS ~1e{} mm)",
        point_locus.log10().floor()
    ));
    expected.push(format!(
        "the sphere a {:.1} mm one, the Figure 3 cone {:.2} mm",
        num(rig("compare-sphere"), "/locus/rms_mm"),
        num(rig("lin-bajcsy-2001-fig3"), "/locus/rms_mm")
    ));
    let fig2 = rig("lin-bajcsy-2001-fig2");
    // The focus scan ends at 10^6 mm (docs/compare.md, "Best focus").
    let focus = num(fig2, "/best_focus/focus_distance_mm");
    expected.push(if focus > 0.99e6 {
        "its best single focus is at infinity".into()
    } else {
        format!("its best single focus is at {focus:.0} mm")
    });
    let blur: Vec<f64> = fig2["blur"]
        .as_array()
        .expect("blur")
        .iter()
        .map(|b| num(b, "/rms_px"))
        .collect();
    let to_ten = |x: f64| (x / 10.0).round() * 10.0;
    expected.push(format!(
        "its spots are ~{}-{} px RMS",
        to_ten(blur.iter().copied().fold(f64::INFINITY, f64::min)),
        to_ten(blur.iter().copied().fold(0.0, f64::max))
    ));

    // Baker and Nayar: the statements in the run's order, as the doc words them.
    let bn = &results["baker_nayar"];
    let verdict = |i: usize| {
        bn["statements"][i]["verdict"]
            .as_str()
            .expect("verdict")
            .replace('_', " ")
    };
    let largest = bn["samples"]
        .as_array()
        .expect("samples")
        .iter()
        .map(|s| num(s, "/union_area_mm2"))
        .fold(0.0, f64::max);
    let smallest = num(bn, "/best/union_area_mm2");
    expected.push(format!(
        "the area never reaches zero (minimum {smallest:.3} mm^2, {:.1e} of the scan's largest): {}",
        smallest / largest,
        verdict(0)
    ));
    expected.push(format!(
        "best focus at v = {:.1} mm, inside their 1.05-1.2 m: {}",
        num(bn, "/best/focus_distance_mm"),
        verdict(2)
    ));
    expected.push(format!(
        "much less than the {:.1} m path: {}",
        num(bn, "/path_length_mm") / 1000.0,
        verdict(3)
    ));
    expected.push(format!("two minima: {}", verdict(1)));
    expected.push(format!(
        "all three area measures have {} minimum",
        in_words(bn["minima"].as_array().expect("minima").len())
    ));
    expected.push(format!(
        "(hull {:.4} against {:.4} mm^2)",
        num(bn, "/monte_carlo_hull_area_mm2"),
        num(bn, "/best/hull_area_mm2")
    ));

    // Hicks and Perline.
    let hp = &results["hicks_perline"];
    expected.push(format!(
        "Traced and closed form agree to {:.0e} relative",
        num(hp, "/max_relative_difference")
    ));
    expected.push(format!(
        "from the horizon to the axis the density falls by {:.1}% (horizon over axis {:.2})",
        100.0 * num(hp, "/hemisphere/traced"),
        num(hp, "/horizon_to_axis_ratio")
    ));
    expected.push(format!(
        "Over the rig's whole view (rim at {:.1} deg) it falls by {:.0}%",
        num(hp, "/full_view/elevation_range_deg/0"),
        100.0 * num(hp, "/full_view/traced")
    ));

    let mut missing: Vec<String> = expected
        .into_iter()
        .filter(|e| !doc.contains(e.as_str()))
        .collect();

    // The builder's sentence, quoted with elisions: every piece between them is in the
    // sentence of the rig the quote starts with.
    let quote = blockquote(&std::fs::read_to_string(root.join("docs/compare.md")).unwrap());
    let sentences: Vec<&str> = results["tolerances"]["rigs"]
        .as_array()
        .expect("rigs")
        .iter()
        .filter_map(|r| r["sentence"].as_str())
        .collect();
    // Elisions are `...` (inside brackets the quote adds, `[...]`, or inside the sentence's
    // own parentheses); a closing full stop may end a quote mid-sentence.
    let fragments: Vec<&str> = quote
        .split("...")
        .map(|f| f.trim_matches(|c| matches!(c, '[' | ']' | ' ' | '.')))
        .collect();
    match sentences.iter().find(|s| s.starts_with(fragments[0])) {
        None => missing.push(format!("a rig whose sentence starts {:?}", fragments[0])),
        Some(sentence) => missing.extend(
            fragments
                .iter()
                .filter(|f| !sentence.contains(*f))
                .map(|f| format!("{f:?} (in the sentence: {sentence})")),
        ),
    }
    assert!(
        missing.is_empty(),
        "docs/compare.md does not quote the committed run (docs/figures/compare.json) as:\n{}",
        missing.join("\n")
    );
}

/// The text of a Markdown document's blockquote lines (`> `), whitespace-normalised.
fn blockquote(markdown: &str) -> String {
    let text: Vec<&str> = markdown
        .lines()
        .filter_map(|l| l.strip_prefix("> "))
        .collect();
    text.join(" ")
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}
