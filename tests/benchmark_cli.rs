//! `narrated benchmark` end to end on simulated sessions (simulate → ingest → import the
//! script as expert intervals → export → the closed-set grid → report), its resume
//! (a rerun reads every finished cell back and rewrites the same report), and the errors
//! on inputs it cannot use.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

mod common;

use common::{run, run_ok};
use std::path::{Path, PathBuf};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Three simulated 2-minute participants: `(shards without intervals, shards with)`.
fn simulated(dir: &Path) -> (PathBuf, PathBuf) {
    let (raw, store) = (dir.join("raw"), dir.join("store"));
    let printed = common::simulate(
        &raw,
        &[
            "--participants",
            "3",
            "--minutes",
            "2",
            "--no-video",
            "--no-audio",
            "--seed",
            "8",
        ],
    );
    let sessions: Vec<&str> = printed.lines().map(str::trim).collect();
    let mut args = vec!["ingest"];
    args.extend(&sessions);
    args.extend(["--out", s(&store)]);
    run_ok(&args);
    let bare = dir.join("shards-bare");
    run_ok(&["export", s(&store), "--out", s(&bare)]);
    for raw_session in &sessions {
        let name = Path::new(raw_session).file_name().unwrap();
        let truth = Path::new(raw_session).join("truth.json");
        run_ok(&[
            "annotations",
            "import",
            "--format",
            "truth",
            "--annotator",
            "simulator",
            s(&store.join(name)),
            s(&truth),
        ]);
    }
    let shards = dir.join("shards");
    run_ok(&["export", s(&store), "--out", s(&shards)]);
    (bare, shards)
}

fn bench_args<'a>(shards: &'a Path, out: &'a Path) -> Vec<&'a str> {
    vec![
        "-q",
        "benchmark",
        "--data",
        s(shards),
        "--folds",
        "P03",
        "--windows",
        "2",
        "--models",
        "deepconvlstm,tinyhar,actnarrator",
        "--quick",
        "--device",
        "cpu",
        "--out",
        s(out),
    ]
}

#[test]
fn the_closed_set_grid_trains_scores_resumes_and_refuses_what_it_cannot_use() {
    let dir = tempfile::tempdir().unwrap();
    let (bare, shards) = simulated(dir.path());
    let bench = dir.path().join("bench");
    let printed = run_ok(&bench_args(&shards, &bench));
    assert!(
        printed.contains("Closed-set classification, XS"),
        "{printed}"
    );

    let report = fs_err::read_to_string(bench.join("report.md")).unwrap();
    for arch in ["DeepConvLSTM", "TinyHAR"] {
        let row = report
            .lines()
            .find(|l| l.starts_with(&format!("| {arch} | 2 s | 1 |")))
            .unwrap_or_else(|| panic!("no {arch} row in\n{report}"));
        // Six figures, each a percentage ± 0.0 (one fold, one seed).
        let figures: Vec<f64> = row
            .split('|')
            .skip(4)
            .filter(|c| !c.trim().is_empty())
            .map(|c| c.split('±').next().unwrap().trim().parse().unwrap())
            .collect();
        assert_eq!(figures.len(), 6, "{row}");
        assert!(
            figures[1] <= figures[2] + 1e-9,
            "23 classes average lower: {row}"
        );
        assert!(figures.iter().all(|f| (0.0..=100.0).contains(f)), "{row}");
    }
    assert!(
        report.contains("| ActNarrator (caption → class) | — | 0 | not yet"),
        "{report}"
    );

    let csv = fs_err::read_to_string(bench.join("results.csv")).unwrap();
    assert_eq!(
        csv.lines().count(),
        1 + 2 * 2,
        "validation and test of two cells:\n{csv}"
    );
    let cell = bench.join("cells/xs-P03-tinyhar-w2-s0");
    let config: serde_json::Value =
        serde_json::from_slice(&fs_err::read(cell.join("config.json")).unwrap()).unwrap();
    assert_eq!(config["format"], "narrated.closed-set-run/1");
    assert_eq!(
        config["positions"].as_array().unwrap().len(),
        15,
        "all 15 positions: {config}"
    );
    let r: serde_json::Value =
        serde_json::from_slice(&fs_err::read(cell.join("report.json")).unwrap()).unwrap();
    assert_eq!(r["test"]["sessions"], 1, "P03's one session: {r}");
    assert!(r["test"]["intervals"]["n"].as_u64().unwrap() > 5, "{r}");
    assert!(cell.join("confusion.svg").exists() && cell.join("confusion.csv").exists());

    // A rerun reads every cell back and writes the same report.
    let before = fs_err::read(bench.join("report.md")).unwrap();
    let results = fs_err::read(bench.join("results.json")).unwrap();
    run_ok(&bench_args(&shards, &bench));
    assert_eq!(fs_err::read(bench.join("report.md")).unwrap(), before);
    assert_eq!(fs_err::read(bench.join("results.json")).unwrap(), results);
    let timings = fs_err::read_to_string(bench.join("timings.csv")).unwrap();
    assert!(
        timings.lines().skip(1).all(|l| l.ends_with(",false")),
        "{timings}"
    );

    // Inputs it cannot use: named, non-zero, no report.
    let empty = dir.path().join("bench-bare");
    let out = run(&bench_args(&bare, &empty));
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("intervals.arrow") && err.contains("nothing to learn"),
        "{err}"
    );
    assert!(!empty.join("report.md").exists());
    let mut bad = bench_args(&shards, &empty);
    bad[9] = "tinyhar,resnet";
    let out = run(&bad);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("model `resnet`"));
    let mut short = bench_args(&shards, &empty);
    short[7] = "0.7";
    let out = run(&short);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("TinyHAR needs at least 25"),
        "checked before any cell trains: {err}"
    );
    assert!(!empty.join("cells").exists());
}
