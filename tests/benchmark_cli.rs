//! `narrated benchmark` end to end on simulated sessions (simulate → ingest → import the
//! script as expert intervals → export → the closed-set grid → report), its resume
//! (a rerun reads every finished cell back and rewrites the same report), its report of
//! the finished cells only (`--finished-only`), and the errors on inputs it cannot use.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

mod common;

use common::{run, run_ok};
use std::path::Path;

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// One epoch a cell: what this test checks is the grid's plumbing (cells, resume, jobs,
/// report), not what a model learns, and DeepConvLSTM's epoch is the suite's dearest.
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
        "--epochs",
        "1",
        "--device",
        "cpu",
        "--threads",
        "1",
        "--out",
        s(out),
    ]
}

#[test]
fn the_closed_set_grid_trains_scores_resumes_and_refuses_what_it_cannot_use() {
    let dir = tempfile::tempdir().unwrap();
    let (bare, shards) = common::simulated_shards(dir.path(), 3, 2, 8);
    let bench = dir.path().join("bench");
    let printed = run_ok(&bench_args(&shards, &bench));
    assert!(
        printed.contains("Closed-set classification, XS"),
        "{printed}"
    );

    check_grid(&bench);
    check_jobs(&shards, &bench, dir.path());
    check_resume(&shards, &bench);
    check_missing(&shards, &bench);
    check_tokenizers(&shards, &bench, dir.path());
    check_refusals(&bare, &shards, dir.path());
    check_finished_only(&shards, &bench);
}

/// `--finished-only` trains nothing: the grid's finished cells make the same tables as a
/// grid of only those cells, and the report names the others.
fn check_finished_only(shards: &Path, bench: &Path) {
    let tables = |md: &str, end: &str| md.split(end).next().unwrap().to_owned();
    run_ok(&bench_args(shards, bench));
    let full = fs_err::read_to_string(bench.join("report.md")).unwrap();
    let mut args = bench_args(shards, bench);
    args.extend(["--seeds", "0,1", "--finished-only"]);
    let printed = run_ok(&args);
    assert!(printed.contains("(2 unfinished, left out)"), "{printed}");
    for arch in ["deepconvlstm", "tinyhar"] {
        assert!(!bench.join(format!("cells/xs-P03-{arch}-w2-s1")).exists());
    }
    let md = fs_err::read_to_string(bench.join("report.md")).unwrap();
    assert_eq!(
        tables(&md, "\n## Unfinished cells"),
        tables(&full, "\n## Provenance")
    );
    assert!(
        md.contains("2 of the grid's 4 closed-set cells had not finished")
            && md.contains("- `cells/xs-P03-deepconvlstm-w2-s1`")
            && md.contains("- `cells/xs-P03-tinyhar-w2-s1`"),
        "{md}"
    );
    let results = fs_err::read_to_string(bench.join("results.json")).unwrap();
    assert!(results.contains("\"unfinished\""), "{results}");
    // The missing-sensor rows are evaluated, not read: refused, not left out in silence.
    args.extend(["--protocol", "xs,missing"]);
    let out = run(&args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("--finished-only") && err.contains("missing"),
        "{err}"
    );
}

/// The per-class tables: TinyHAR's closed-set recall and each class's n are its cell's
/// `confusion.csv`'s, and its localization table counts the same intervals.
fn check_per_class(bench: &Path, report: &str) {
    let section = report
        .split("## Per class (XS)")
        .nth(1)
        .unwrap_or_else(|| panic!("no per-class section in\n{report}"));
    let (closed, loc) = section
        .split_once("Temporal localization")
        .unwrap_or_else(|| panic!("no per-class localization table in\n{section}"));
    let column = |table: &str| {
        let header = table
            .lines()
            .find(|l| l.starts_with("| Class | n |"))
            .unwrap();
        header
            .split('|')
            .position(|c| c.trim() == "TinyHAR 2 s")
            .unwrap_or_else(|| panic!("no TinyHAR column in {header}"))
    };
    let (closed_at, loc_at) = (column(closed), column(loc));
    let csv =
        fs_err::read_to_string(bench.join("cells/xs-P03-tinyhar-w2-s0/confusion.csv")).unwrap();
    let (mut total, mut found) = (0u64, 0u64);
    for (i, line) in csv.lines().skip(1).enumerate() {
        let fields: Vec<&str> = line.split(',').collect();
        let counts: Vec<u64> = fields[1..].iter().map(|v| v.parse().unwrap()).collect();
        let n: u64 = counts.iter().sum();
        if n == 0 {
            continue;
        }
        total += n;
        let row = closed
            .lines()
            .find(|l| l.starts_with(&format!("| {} | {n} |", fields[0])))
            .unwrap_or_else(|| panic!("no {} row with n = {n} in\n{closed}", fields[0]));
        let recall: f64 = row
            .split('|')
            .nth(closed_at)
            .unwrap()
            .split('/')
            .next()
            .unwrap()
            .trim()
            .parse()
            .unwrap();
        let expected = 100.0 * counts[i] as f64 / n as f64;
        assert!(
            (recall - expected).abs() < 0.051,
            "{row}: recall {expected:.1} expected"
        );
        let loc_row = loc
            .lines()
            .find(|l| l.starts_with(&format!("| {} | {n} |", fields[0])))
            .unwrap_or_else(|| panic!("no {} row with n = {n} in\n{loc}", fields[0]));
        let r: f64 = loc_row
            .split('|')
            .nth(loc_at)
            .unwrap()
            .trim()
            .parse()
            .unwrap();
        assert!((0.0..=100.0).contains(&r), "{loc_row}");
        found += n;
    }
    assert!(total > 0 && found == total, "{section}");
}

/// The XS table's rows, and one cell's run folder.
fn check_grid(bench: &Path) {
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
    // Without a finished narrator run, the report says how to train the missing one.
    assert!(
        report.contains("narrated train narrator")
            && report.contains("--split xs:fold=P03 --joint"),
        "{report}"
    );

    let loc = report
        .split("## Temporal localization")
        .nth(1)
        .unwrap_or_else(|| panic!("no localization table in\n{report}"));
    for arch in ["DeepConvLSTM", "TinyHAR"] {
        let row = loc
            .lines()
            .find(|l| l.starts_with(&format!("| xs | {arch} | 2 s | 1 |")))
            .unwrap_or_else(|| panic!("no {arch} localization row in\n{loc}"));
        let map: f64 = row
            .split('|')
            .nth(5)
            .unwrap()
            .split('±')
            .next()
            .unwrap()
            .trim()
            .parse()
            .unwrap();
        assert!((0.0..=100.0).contains(&map), "{row}");
    }

    check_per_class(bench, &report);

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
    let folds = fs_err::read_to_string(bench.join("folds-xs.svg")).unwrap();
    for arch in ["DeepConvLSTM", "TinyHAR"] {
        assert!(
            folds.contains(&format!("<title>{arch} 2 s, P03: ")),
            "{folds}"
        );
    }
}

/// `--jobs 2` trains the cells in two processes, to the same bytes and the same report.
fn check_jobs(shards: &Path, bench: &Path, dir: &Path) {
    let parallel = dir.join("bench-jobs");
    let mut args = bench_args(shards, &parallel);
    args.extend(["--jobs", "2"]);
    run_ok(&args);
    for arch in ["deepconvlstm", "tinyhar"] {
        let cell = format!("cells/xs-P03-{arch}-w2-s0/report.json");
        assert_eq!(
            fs_err::read(parallel.join(&cell)).unwrap(),
            fs_err::read(bench.join(&cell)).unwrap(),
            "{cell}"
        );
        assert!(
            parallel
                .join(format!("jobs/xs-P03-{arch}-w2-s0.log"))
                .exists()
        );
    }
    let report = |d: &Path| {
        let md = fs_err::read_to_string(d.join("report.md")).unwrap();
        // The command line differs (--out, --jobs); everything above it may not.
        md.split("- command:").next().unwrap().to_owned()
    };
    assert_eq!(report(&parallel), report(bench));
    // The same cells compare to zero differences, each with an interval around 0.
    let printed = run_ok(&["benchmark", "compare", s(bench), s(&parallel)]);
    for (arch, name) in [("DeepConvLSTM", "deepconvlstm"), ("TinyHAR", "tinyhar")] {
        assert!(
            printed.contains(&format!("| xs | {arch} | 2 s | 1 | +0.0 | — |")),
            "{printed}"
        );
        let cell = printed
            .lines()
            .find(|l| l.starts_with(&format!("| xs-P03-{name}-w2-s0 |")))
            .unwrap_or_else(|| panic!("{printed}"));
        assert!(cell.contains("| +0.0 | [-"), "{cell}");
    }
    // An edited confusion matrix no longer matches its report: refused, named. The edit
    // puts every interval on the diagonal (or, were it there already, one class off).
    let edited = parallel.join("cells/xs-P03-tinyhar-w2-s0/confusion.csv");
    let text = fs_err::read_to_string(&edited).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().to_owned();
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect();
    let n = rows.len();
    let moved = |shift: usize| {
        let mut out = vec![header.clone()];
        for (i, r) in rows.iter().enumerate() {
            let total: u64 = r[1..].iter().map(|v| v.parse::<u64>().unwrap()).sum();
            let mut counts = vec!["0".to_owned(); n];
            counts[(i + shift) % n] = total.to_string();
            out.push(format!("{},{}", r[0], counts.join(",")));
        }
        out.join("\n") + "\n"
    };
    let diagonal = moved(0);
    fs_err::write(&edited, if diagonal == text { moved(1) } else { diagonal }).unwrap();
    let out = run(&["benchmark", "compare", s(bench), s(&parallel)]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("confusion.csv") && err.contains("disagree"),
        "{err}"
    );
}

/// A rerun reads every cell back and writes the same report.
fn check_resume(shards: &Path, bench: &Path) {
    let before = fs_err::read(bench.join("report.md")).unwrap();
    let results = fs_err::read(bench.join("results.json")).unwrap();
    run_ok(&bench_args(shards, bench));
    assert_eq!(fs_err::read(bench.join("report.md")).unwrap(), before);
    assert_eq!(fs_err::read(bench.join("results.json")).unwrap(), results);
    let timings = fs_err::read_to_string(bench.join("timings.csv")).unwrap();
    assert!(
        timings.lines().skip(1).all(|l| l.contains(",false,")),
        "{timings}"
    );
    // Each cell's training time, from the run that trained it.
    for line in timings.lines().skip(1) {
        let trained: f64 = line.split(',').nth(7).unwrap().parse().unwrap();
        assert!(trained > 0.0, "{timings}");
    }
}

fn check_missing(shards: &Path, bench: &Path) {
    // The missing-sensor protocol reuses the XS cells (read back) and trains one model per
    // subset: seven rows, "all" being the XS cell's own test.
    let mut missing = bench_args(shards, bench);
    missing[9] = "tinyhar";
    missing.extend(["--protocol", "missing"]);
    run_ok(&missing);
    let report = fs_err::read_to_string(bench.join("report.md")).unwrap();
    let table = report
        .split("## Missing sensors, XS — TinyHAR (2 s)")
        .nth(1)
        .unwrap_or_else(|| panic!("no missing-sensor table in\n{report}"));
    let rows: Vec<&str> = table
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| Inference"))
        .collect();
    assert_eq!(rows.len(), 7, "{table}");
    assert!(
        rows[0].starts_with("| all | 1 |") && rows[1].starts_with("| wrist_r | 1 |"),
        "{table}"
    );
    let cells = |l: &str| {
        l.split('|')
            .map(str::trim)
            .skip(3)
            .take(4)
            .map(str::to_owned)
            .collect::<Vec<_>>()
    };
    let all = cells(rows[0]);
    assert_eq!(
        all[..2],
        all[2..],
        "both conditions of `all` are the XS cell: {}",
        rows[0]
    );
    assert!(
        bench
            .join("cells/missing-wrist_r-P03-tinyhar-w2-s0/report.json")
            .exists()
    );
    let sub: serde_json::Value = serde_json::from_slice(
        &fs_err::read(bench.join("cells/missing-wrist_r-P03-tinyhar-w2-s0/config.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(
        sub["positions"],
        serde_json::json!(["wrist_r"]),
        "a model of the subset's channels"
    );
}

/// A finished tokenizer ablation read in as the diagnostics table; one on no fold of the
/// benchmark refused before any cell trains.
fn check_tokenizers(shards: &Path, bench: &Path, dir: &Path) {
    let t = dir.join("tokenizers");
    run_ok(&[
        "-q",
        "train",
        "tokenizer-ablation",
        "--data",
        s(shards),
        "--split",
        "xs:fold=P03",
        "--variants",
        "raw,spectral",
        "--quick",
        "--epochs",
        "2",
        "--device",
        "cpu",
        "--out",
        s(&t),
    ]);
    let mut args = bench_args(shards, bench);
    args[9] = "tinyhar";
    args.extend(["--tokenizers", s(&t)]);
    run_ok(&args);
    let report = fs_err::read_to_string(bench.join("report.md")).unwrap();
    let table = report
        .split("## Tokenizer diagnostics (stage 1)")
        .nth(1)
        .unwrap_or_else(|| panic!("no tokenizer table in\n{report}"));
    for variant in ["Raw VQ-VAE", "Spectral VQ-VAE"] {
        assert!(
            table.contains(&format!("| XS | {variant} | 128 | 2 |")),
            "{table}"
        );
    }
    args[5] = "P02";
    let out = run(&args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("no row on the benchmark's folds (P02)"),
        "{err}"
    );
    assert!(
        !bench.join("cells/xs-P02-tinyhar-w2-s0").exists(),
        "refused before any cell trains"
    );
}

/// Inputs it cannot use: named, non-zero, no report, no cell.
fn check_refusals(bare: &Path, shards: &Path, dir: &Path) {
    let empty = dir.join("bench-bare");
    let out = run(&bench_args(bare, &empty));
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("intervals.arrow") && err.contains("nothing to learn"),
        "{err}"
    );
    assert!(!empty.join("report.md").exists());
    let mut bad = bench_args(shards, &empty);
    bad[9] = "tinyhar,resnet";
    let out = run(&bad);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("model `resnet`"));
    let mut short = bench_args(shards, &empty);
    short[7] = "0.7";
    let out = run(&short);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("TinyHAR needs at least 25"),
        "checked before any cell trains: {err}"
    );
    short[7] = "0.5";
    let out = run(&short);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("0.5 s windows (read as two 0.25 s halves)"),
        "{err}"
    );
    assert!(!empty.join("cells").exists());
}
