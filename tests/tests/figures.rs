//! The committed validation report and figures are not stale: `cargo xtask figures` recorded
//! the fingerprint of the scenes and code they were made from (tests/src/lib.rs), and it must
//! equal the fingerprint of the tree being tested.

use katoptra_tests::fingerprint::{FINGERPRINT_FILE, fingerprint, inputs};

use katoptra_tests::repo_root as root;
use serde_json::Value;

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
    let markdown = read("docs/compare.md");
    let doc = one_line(&markdown);
    let run = committed_run("compare.json");
    // The default run: no flags but the output directory (and the seed it records).
    let command = run["meta"]["command"].as_str().unwrap_or_default();
    let words: Vec<&str> = command.split_whitespace().collect();
    assert!(
        matches!(words[..], ["katoptra", "compare", "-o", _, "--seed", "1"]),
        "docs/figures/compare.json is not the default run: {command:?}"
    );
    let results = &run["results"];
    let rig = |slug: &str| element(&results["mirrors"]["mirrors"], slug, |r| r["slug"] == slug);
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
    .map(|s| number(rig(s), "/locus/rms_mm"))
    .into_iter()
    .fold(0.0, f64::max);
    expected.push(format!(
        "the hyperboloid and the paraboloid have a point locus (RMS ~1e{} mm)",
        point_locus.log10().floor()
    ));
    expected.push(format!(
        "the sphere a {:.1} mm one, the Figure 3 cone {:.2} mm",
        number(rig("compare-sphere"), "/locus/rms_mm"),
        number(rig("lin-bajcsy-2001-fig3"), "/locus/rms_mm")
    ));
    let fig2 = rig("lin-bajcsy-2001-fig2");
    // The focus scan ends at 10^6 mm (docs/compare.md, "Best focus").
    let focus = number(fig2, "/best_focus/focus_distance_mm");
    expected.push(if focus > 0.99e6 {
        "its best single focus is at infinity".into()
    } else {
        format!("its best single focus is at {focus:.0} mm")
    });
    let blur: Vec<f64> = fig2["blur"]
        .as_array()
        .expect("blur")
        .iter()
        .map(|b| number(b, "/rms_px"))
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
        .map(|s| number(s, "/union_area_mm2"))
        .fold(0.0, f64::max);
    let smallest = number(bn, "/best/union_area_mm2");
    expected.push(format!(
        "the area never reaches zero (minimum {smallest:.3} mm^2, {:.1e} of the scan's largest): {}",
        smallest / largest,
        verdict(0)
    ));
    expected.push(format!(
        "best focus at v = {:.1} mm, inside their 1.05-1.2 m: {}",
        number(bn, "/best/focus_distance_mm"),
        verdict(2)
    ));
    expected.push(format!(
        "much less than the {:.1} m path: {}",
        number(bn, "/path_length_mm") / 1000.0,
        verdict(3)
    ));
    expected.push(format!("two minima: {}", verdict(1)));
    expected.push(format!(
        "all three area measures have {} minimum",
        in_words(bn["minima"].as_array().expect("minima").len())
    ));
    expected.push(format!(
        "(hull {:.4} against {:.4} mm^2)",
        number(bn, "/monte_carlo_hull_area_mm2"),
        number(bn, "/best/hull_area_mm2")
    ));

    // Hicks and Perline.
    let hp = &results["hicks_perline"];
    expected.push(format!(
        "Traced and closed form agree to {:.0e} relative",
        number(hp, "/max_relative_difference")
    ));
    expected.push(format!(
        "from the horizon to the axis the density falls by {:.1}% (horizon over axis {:.2})",
        100.0 * number(hp, "/hemisphere/traced"),
        number(hp, "/horizon_to_axis_ratio")
    ));
    expected.push(format!(
        "Over the rig's whole view (rim at {:.1} deg) it falls by {:.0}%",
        number(hp, "/full_view/elevation_range_deg/0"),
        100.0 * number(hp, "/full_view/traced")
    ));

    let mut missing: Vec<String> = expected
        .into_iter()
        .filter(|e| !doc.contains(e.as_str()))
        .collect();

    // The builder's sentence, quoted with elisions: every piece between them is in the
    // sentence of the rig the quote starts with.
    let quote = blockquote(&markdown);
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
    one_line(&text.join(" "))
}

/// `text` with every run of whitespace made one space (Markdown wraps lines anywhere).
fn one_line(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// A file of the repository, as text.
fn read(path: &str) -> String {
    std::fs::read_to_string(root().join(path)).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// A committed run's JSON, `docs/figures/<name>` (written by `cargo xtask figures`).
fn committed_run(name: &str) -> Value {
    serde_json::from_str(&read(&format!("docs/figures/{name}")))
        .unwrap_or_else(|e| panic!("docs/figures/{name}: {e}; run `cargo xtask figures`"))
}

/// The number at `pointer` in a committed run's JSON.
fn number(v: &Value, pointer: &str) -> f64 {
    v.pointer(pointer)
        .and_then(Value::as_f64)
        .unwrap_or_else(|| panic!("no number at {pointer}"))
}

/// The element of the JSON array `list` that `is` picks (`what` names it in the failure).
fn element<'a>(list: &'a Value, what: &str, is: impl Fn(&Value) -> bool) -> &'a Value {
    list.as_array()
        .and_then(|l| l.iter().find(|v| is(v)))
        .unwrap_or_else(|| panic!("no {what} in the committed run"))
}

/// `token` is `value` as printed with the token's number of decimals.
fn printed_as(token: &str, value: f64) -> bool {
    let Ok(printed) = token.parse::<f64>() else {
        return false;
    };
    let decimals = token.split_once('.').map_or(0, |(_, f)| f.len());
    (printed - value).abs() <= 0.5 * 10f64.powi(-(decimals as i32)) * (1.0 + 1e-9)
}

/// `docs/unwarping.md` quotes `katoptra unwarp-study --figure12` (its stdout, and numbers
/// from its JSON). The validation run (`docs/figures/report.json`, under the fingerprint)
/// runs the same studies with the same settings and seeds, so every quoted number is checked
/// against it: each number of the quoted stdout against its field, and the prose's numbers
/// rebuilt with the doc's wording and rounding. Not checked: run times, and the two `katoptra
/// spot` results the text quotes (a separate command).
#[test]
fn unwarping_md_quotes_the_committed_report() {
    let markdown = read("docs/unwarping.md");
    let report = committed_run("report.json");
    let results = &report["results"];
    let by_scene = |list: &Value, stem: &str| -> Value {
        let file = format!("/{stem}.json");
        element(list, stem, |c| {
            c["scene"].as_str().is_some_and(|s| s.ends_with(&file))
        })
        .clone()
    };
    let mut wrong: Vec<String> = Vec::new();

    // The quoted stdout, line by line.
    let block = markdown
        .split("```text\n")
        .find(|b| b.starts_with("figure9 "))
        .and_then(|b| b.split("```").next())
        .expect("docs/unwarping.md quotes the unwarp-study stdout");
    let mut case = Value::Null;
    let mut lines = 0;
    for line in block.lines() {
        let t: Vec<&str> = line.split_whitespace().collect();
        let check = |token: &str, value: f64, what: &str| {
            (!printed_as(token, value))
                .then(|| format!("{what}: the doc prints {token}, the run gives {value} ({line})"))
        };
        if t.first() == Some(&"figure9") {
            case = by_scene(&results["unwarp"], t[1].trim_end_matches(':'));
            let focus = case["focus_override"].as_str().unwrap_or_default();
            if !line.contains(&format!("focus {focus} ")) {
                wrong.push(format!("focus: the run has {focus} ({line})"));
            }
            let rms = line.split("(RMS ").nth(1).and_then(|r| r.split(' ').next());
            wrong.extend(check(
                rms.unwrap_or("?"),
                number(&case, "/reference/vs_grid/rms_px"),
                "reference RMS",
            ));
            lines += 1;
        } else if let Some(model) = case["models"]
            .as_array()
            .and_then(|m| m.iter().find(|m| t.first() == m["key"].as_str().as_ref()))
        {
            let columns = [
                (1, "/dots_found"),
                (2, "/dots_matched"),
                (3, "/decoy_matches"),
                (4, "/image/rms_px"),
                (5, "/image/rms_deg"),
                (6, "/image/mse_horizontal_px2"),
                (7, "/image/mse_vertical_px2"),
                (9, "/spot_centroids/pairs"),
                (10, "/spot_centroids/rms_px"),
                (11, "/spot_centroids/rms_deg"),
            ];
            for (i, pointer) in columns {
                wrong.extend(check(
                    t.get(i).copied().unwrap_or("?"),
                    number(model, pointer),
                    pointer,
                ));
            }
            let rows: Vec<String> = model["rows"]
                .as_array()
                .expect("rows")
                .iter()
                .map(|r| format!("{}/{} ({})", r["matched"], r["dots"], r["decoy_matches"]))
                .collect();
            if !line.ends_with(&rows.join(" ")) {
                wrong.push(format!("rows: the run has {} ({line})", rows.join(" ")));
            }
            lines += 1;
        } else if t.get(2) == Some(&"elevations") {
            let m = by_scene(&results["panoramas"]["mirrors"], t[0]);
            let (lo, hi) = t[3].split_once("..").unwrap_or(("?", "?"));
            wrong.extend(check(
                lo,
                number(&m, "/elevation_range_deg/0"),
                "elevation from",
            ));
            wrong.extend(check(
                hi,
                number(&m, "/elevation_range_deg/1"),
                "elevation to",
            ));
            wrong.extend(check(t[5], number(&m, "/pixels_per_degree"), "px/deg"));
            wrong.extend(check(t[7], number(&m, "/resolved_transitions"), "resolved"));
            let count = m["transitions"].as_array().map_or(0, Vec::len);
            wrong.extend(check(t[9], count as f64, "boundaries"));
            wrong.extend(check(
                t[13].trim_start_matches('('),
                number(&m, "/unresolvable_transitions"),
                "left out",
            ));
            wrong.extend(check(t[24], number(&m, "/mean_width_deg"), "mean width"));
            wrong.extend(check(
                t[28],
                number(&m, "/mean_modulation"),
                "mean modulation",
            ));
            lines += 1;
        }
    }
    assert_eq!(
        lines, 10,
        "the quoted stdout has 2 x (1 + 3) figure9 lines and 2 figure12 rows"
    );

    // The prose.
    let fig3 = by_scene(&results["unwarp"], "lin-bajcsy-2001-fig3-dots");
    let fig2 = by_scene(&results["unwarp"], "lin-bajcsy-2001-fig2-dots");
    let model = |case: &Value, key: &str| -> Value {
        element(&case["models"], key, |m| m["key"] == key).clone()
    };
    let all = |case: &Value, pointer: &str| -> (f64, f64) {
        ["paper-si", "paper-f", "fitted"]
            .iter()
            .map(|k| number(&model(case, k), pointer))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                (lo.min(x), hi.max(x))
            })
    };
    let range = |(lo, hi): (f64, f64), decimals: usize| {
        let (a, b) = (format!("{lo:.decimals$}"), format!("{hi:.decimals$}"));
        if a == b { a } else { format!("{a}..{b}") }
    };
    let either = |(lo, hi): (f64, f64)| {
        if lo == hi {
            format!("{lo}")
        } else {
            format!("{lo} or {hi}")
        }
    };
    let si = model(&fig3, "paper-si");
    // Per-row RMS of the paper-si model's spot errors (rows top first).
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut largest: f64 = 0.0;
    for dot in si["dots"].as_array().expect("dots") {
        let row = number(dot, "/row") as usize;
        let e = number(dot, "/spot_error_deg");
        rows.resize(rows.len().max(row + 1), Vec::new());
        rows[row].push(e * e);
        largest = largest.max(e);
    }
    let row_rms: Vec<f64> = rows
        .iter()
        .map(|r| (r.iter().sum::<f64>() / r.len() as f64).sqrt())
        .collect();
    let lower = row_rms[2..]
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| {
            (lo.min(x), hi.max(x))
        });
    let pf = model(&fig3, "paper-f");
    let fit2 = model(&fig2, "fitted");
    let description = |m: &Value| m["description"].as_str().unwrap_or_default().to_string();
    let expected = [
        // The fitted models as `katoptra unwarp` describes them (docs/unwarping.md, "Models").
        description(&model(&fig3, "fitted")),
        description(&fit2),
        format!(
            "within {:.3} px of its analytic projection (RMS {:.3} px, {:.4} deg)",
            number(&fig3, "/reference/vs_grid/max_error_px"),
            number(&fig3, "/reference/vs_grid/rms_px"),
            number(&fig3, "/reference/vs_grid/rms_deg")
        ),
        format!(
            "Only {} of the 45 dots are detected in any model's unwarped view and {} match a \
             reference dot, against {} decoy match",
            either(all(&fig3, "/dots_found")),
            either(all(&fig3, "/dots_matched")),
            either(all(&fig3, "/decoy_matches"))
        ),
        format!(
            "The detector finds {} components per view, of which {} are larger than a grid cell \
             allows (pieces of the bands) and {} smaller than a quarter dot",
            either(all(&fig3, "/components")),
            either(all(&fig3, "/rejected/too_large")),
            either(all(&fig3, "/rejected/too_small"))
        ),
        format!(
            "The {} px ({} deg) RMS over {} pairs",
            range(all(&fig3, "/image/rms_px"), 1),
            range(all(&fig3, "/image/rms_deg"), 2),
            either(all(&fig3, "/image/pairs"))
        ),
        format!(
            "land {:.2} px RMS ({:.3} deg) from the true directions with `paper-si` and {:.2} px \
             ({:.3} deg) with `paper-f` and `fitted`",
            number(&si, "/spot_centroids/rms_px"),
            number(&si, "/spot_centroids/rms_deg"),
            number(&pf, "/spot_centroids/rms_px"),
            number(&pf, "/spot_centroids/rms_deg")
        ),
        format!(
            "(MSE h {} px^2, MSE v {} px^2",
            range(all(&fig3, "/spot_centroids/mse_horizontal_px2"), 2),
            range(all(&fig3, "/spot_centroids/mse_vertical_px2"), 2)
        ),
        format!(
            "per-row RMS {:.2} deg there, {:.2} deg in the second row and {} deg in the three \
             lower rows",
            row_rms[0],
            row_rms[1],
            range(lower, 2)
        ),
        format!("(largest error {largest:.2} deg)"),
        format!("The three models agree to {:.4} deg", {
            let (lo, hi) = all(&fig3, "/spot_centroids/rms_deg");
            hi - lo
        }),
        format!(
            "(mean azimuth concentration {:.3})",
            number(&fit2, "/model/mean_azimuth_concentration")
        ),
        format!(
            "(fit residual RMS {:.2} deg, azimuth residual RMS {:.1} deg)",
            number(&fit2, "/model/elevation_rms_residual_deg"),
            number(&fit2, "/model/azimuth_rms_residual_deg")
        ),
        format!(
            "the spot centroids are {:.1} deg (Eq. 2) and {:.1} deg (fit) RMS from the true directions",
            number(&model(&fig2, "paper-si"), "/spot_centroids/rms_deg"),
            number(&fit2, "/spot_centroids/rms_deg")
        ),
        format!(
            "Eq. 2's two views give {} and {} matches against {} and {} decoy matches",
            number(&model(&fig2, "paper-si"), "/dots_matched"),
            number(&model(&fig2, "paper-f"), "/dots_matched"),
            number(&model(&fig2, "paper-si"), "/decoy_matches"),
            number(&model(&fig2, "paper-f"), "/decoy_matches")
        ),
        format!(
            "the fitted model's {} matches ({} decoy)",
            number(&fit2, "/dots_matched"),
            number(&fit2, "/decoy_matches")
        ),
        format!(
            "which gives {:.2} deg RMS over 45 dots for the Figure 3 rig (the paper: 0.5 deg), {} \
             deg outside the two innermost rows",
            number(&si, "/spot_centroids/rms_deg"),
            range(lower, 2)
        ),
    ];
    let prose = one_line(&markdown);
    wrong.extend(
        expected
            .into_iter()
            .filter(|e| !prose.contains(e.as_str()))
            .map(|e| format!("the prose lacks: {e}")),
    );
    assert!(
        wrong.is_empty(),
        "docs/unwarping.md does not quote the committed report (docs/figures/report.json):\n{}",
        wrong.join("\n")
    );
}
