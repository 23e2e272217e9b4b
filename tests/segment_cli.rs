//! `narrated train segmenter` and `narrated segment` end to end on simulated sessions
//! (simulate → ingest → import the script as expert intervals → export → tokenizer →
//! tokens → segmenter → timelines), the output scored by `narrated eval detection`
//! against an independent pyarrow reading of the intervals; and the errors on inputs
//! the segmenter cannot use.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

mod common;

use common::{python, run, run_ok};

#[path = "segment_cli/narrate.rs"]
mod narrate;
use std::path::{Path, PathBuf};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Three simulated 2-minute participants: `(shards without intervals, shards with)`.
fn simulated(dir: &Path) -> (PathBuf, PathBuf) {
    common::simulated_shards(dir, 3, 2, 5)
}

/// Every position but the head: the segmenter trains on 14.
const POSITIONS: &str = "pelvis,chest,upper_arm_l,upper_arm_r,forearm_l,forearm_r,wrist_l,\
wrist_r,thigh_l,thigh_r,shin_l,shin_r,foot_l,foot_r";

fn train_args<'a>(tokens: &'a Path, shards: &'a Path, out: &'a Path) -> Vec<&'a str> {
    stage_args("segmenter", tokens, shards, out)
}

/// `narrated train STAGE --quick` on the test's tokens, export, fold and positions.
fn stage_args<'a>(
    stage: &'a str,
    tokens: &'a Path,
    shards: &'a Path,
    out: &'a Path,
) -> Vec<&'a str> {
    [
        &["train", stage][..],
        &inputs(tokens, shards),
        &["--out", s(out), "--quick"],
    ]
    .concat()
}

/// The test's tokens, export, fold and positions, as every stage and `eval tokens` take them.
fn inputs<'a>(tokens: &'a Path, shards: &'a Path) -> [&'a str; 8] {
    [
        "--tokens",
        s(tokens),
        "--data",
        s(shards),
        "--split",
        "xs:fold=P03",
        "--positions",
        POSITIONS,
    ]
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&fs_err::read_to_string(path).unwrap()).unwrap()
}

/// The run folder's report, log and curves; returns the report and its threshold.
fn check_run(seg: &Path) -> (serde_json::Value, f64) {
    let report = json(&seg.join("report.json"));
    assert_eq!(report["threshold_from"], "validation");
    let threshold = report["threshold"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&threshold), "{report}");
    let epochs = report["epochs"].as_u64().unwrap();
    assert!((1..=6).contains(&epochs), "--quick: {report}");
    // `--quick` stops after 3 epochs without a better validation mAP, with no floor in
    // steps.
    assert_eq!(report["patience"], 3, "{report}");
    let metrics = fs_err::read_to_string(seg.join("metrics.jsonl")).unwrap();
    assert_eq!(metrics.lines().count() as u64, epochs);
    for svg in ["loss_curve.svg", "map_curve.svg"] {
        assert!(
            fs_err::read_to_string(seg.join(svg))
                .unwrap()
                .contains("<polyline")
        );
    }
    (report, threshold)
}

/// A session's timeline: sorted by start, above the threshold, unit identities.
fn check_timeline(path: &Path, threshold: f64) {
    let lines: Vec<serde_json::Value> = fs_err::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(!lines.is_empty());
    for w in lines.windows(2) {
        assert!(
            w[0]["start"].as_f64() <= w[1]["start"].as_f64(),
            "sorted by start"
        );
    }
    for l in &lines {
        assert!(l["score"].as_f64().unwrap() >= threshold);
        assert!(l["end"].as_f64() > l["start"].as_f64());
        let id: Vec<f64> = l["identity"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert!(
            (id.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-3,
            "unit identity"
        );
    }
}

/// A tokenizer trained briefly on `shards`, and its tokens: `<dir>/tokens`.
fn stage_one(dir: &Path, shards: &Path) -> PathBuf {
    let tok = dir.join("tok");
    run_ok(&[
        "train",
        "tokenizer",
        "--data",
        s(shards),
        "--split",
        "none",
        "--out",
        s(&tok),
        "--epochs",
        "2",
    ]);
    let tokens = dir.join("tokens");
    run_ok(&[
        "tokenize",
        "--model",
        s(&tok),
        "--data",
        s(shards),
        "--out",
        s(&tokens),
    ]);

    tokens
}

/// `narrated ARGS` fails with a message holding every needle.
fn refused(args: &[&str], needles: &[&str]) {
    let o = run(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{args:?} succeeded");
    for n in needles {
        assert!(err.contains(n), "{args:?}: `{n}` not in {err}");
    }
}

/// `train segmenter-baseline` on the same data: scored on the same test intervals.
fn check_baseline(tokens: &Path, shards: &Path, sw: &Path, report: &serde_json::Value) {
    let text = run_ok(&[
        "train",
        "segmenter-baseline",
        "--tokens",
        s(tokens),
        "--data",
        s(shards),
        "--split",
        "xs:fold=P03",
        "--out",
        s(sw),
        "--epochs",
        "5",
    ]);
    assert!(text.contains("test"), "{text}");
    let sw_report = json(&sw.join("report.json"));
    assert_eq!(
        sw_report["test"]["n_gt"], report["test"]["n_gt"],
        "{sw_report}"
    );
    assert!(sw_report["test"]["map"].as_f64().is_some());
    // The default patience: the longer of 10 epochs and 900 optimizer steps.
    let state = json(&sw.join("train_state.json"));
    let steps_per_epoch = state["steps"].as_u64().unwrap() / state["epochs"].as_u64().unwrap();
    assert_eq!(
        sw_report["patience"].as_u64().unwrap(),
        10.max(900u64.div_ceil(steps_per_epoch)),
        "{sw_report} {state}"
    );
    // The kept epoch is the one of the best validation Macro-F1 of the slots (the
    // classifier's own measure), not of the timeline's mAP.
    let epochs: Vec<serde_json::Value> = fs_err::read_to_string(sw.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let f1 = |e: &serde_json::Value| e["val_macro_f1"].as_f64().unwrap();
    assert!(
        epochs.iter().all(|e| (0.0..=1.0).contains(&f1(e))),
        "{epochs:?}"
    );
    // The first epoch of the highest value (a later tie does not replace it).
    let top = epochs.iter().map(f1).fold(f64::MIN, f64::max);
    let best = epochs.iter().find(|e| f1(e) >= top - 1e-9).unwrap();
    assert_eq!(best["epoch"], sw_report["best_epoch"], "{epochs:?}");
}

/// Picks a post-processing variant out of a run's `report.json`.
type IsVariant = fn(&serde_json::Value) -> bool;

/// `train segmenter-ablation` on one fold with the tokens given: every row, the full row
/// the same run as `train segmenter` with the same settings, the post-processing rows that
/// run's re-scored variants, and a second invocation reads every cell back.
fn check_ablation(dir: &Path, tokens: &Path, shards: &Path) {
    let out = dir.join("ablation");
    fs_err::create_dir(&out).unwrap();
    let given = out.join("tokens-spectral-P03");
    fs_err::create_dir(&given).unwrap();
    for f in ["tokens.arrow", "tokens.json"] {
        fs_err::copy(tokens.join(f), given.join(f)).unwrap();
    }
    let args = [
        "train",
        "segmenter-ablation",
        "--data",
        s(shards),
        "--folds",
        "P03",
        "--out",
        s(&out),
        "--quick",
        "--tokenizer-epochs",
        "1",
    ];
    let text = run_ok(&args);
    assert!(text.contains("| stage 2 (full) | 1 |"), "{text}");
    let cells: Vec<serde_json::Value> =
        serde_json::from_value(json(&out.join("cells.json"))).unwrap();
    let rows: Vec<&str> = cells.iter().map(|c| c["row"].as_str().unwrap()).collect();
    assert_eq!(rows.len(), 8, "{rows:?}");
    for needle in [
        "plain NMS",
        "fragments agree in the shared span",
        "no fragment fusion",
        "Raw-tokenizer",
        "no augmentations",
        "baseline",
    ] {
        assert!(
            rows.iter().any(|r| r.contains(needle)),
            "{needle} in {rows:?}"
        );
    }
    // The full row is `train segmenter` with the same settings, to the last digit.
    let alone = dir.join("seg-all");
    let mut a = train_args(tokens, shards, &alone);
    a.retain(|&x| x != "--positions" && x != POSITIONS);
    run_ok(&a);
    let report = json(&alone.join("report.json"));
    let full = &cells[0];
    assert_eq!(full["test"]["map"], report["test"]["map"], "{full}");
    // Each post-processing row is its report variant's test figure.
    let post: &[(&str, IsVariant)] = &[
        ("plain NMS", |v| {
            v["fuse"] == true && v["identity_nms"] == false
        }),
        ("agree", |v| v["fuse_agree"] == 0.5),
    ];
    for (needle, is_variant) in post {
        let row = cells
            .iter()
            .find(|c| c["row"].as_str().unwrap().contains(needle))
            .unwrap();
        let variant = report["postprocessing"]
            .as_array()
            .unwrap()
            .iter()
            .find(|v| is_variant(v))
            .unwrap();
        assert_eq!(row["test"]["map"], variant["test"]["map"], "{needle}");
    }
    // The Raw row trained its own tokenizer; run again, every cell is read back.
    assert!(out.join("tokenizer-raw-P03").join("report.json").is_file());
    let table = fs_err::read(out.join("table.md")).unwrap();
    let log = out.join("full-P03-s0").join("metrics.jsonl");
    let before = fs_err::read(&log).unwrap();
    run_ok(&args);
    assert_eq!(fs_err::read(&log).unwrap(), before);
    assert_eq!(fs_err::read(out.join("table.md")).unwrap(), table);
}

/// The run knows its data by content: the same tokens at another path resume it (a
/// finished run trains no epoch and keeps its report's figures).
fn check_moved_tokens_resume(seg: &Path, tokens: &Path, shards: &Path, dir: &Path) {
    let moved = dir.join("tokens-moved");
    fs_err::create_dir(&moved).unwrap();
    for file in ["tokens.arrow", "tokens.json"] {
        fs_err::copy(tokens.join(file), moved.join(file)).unwrap();
    }
    let report = json(&seg.join("report.json"));
    let mut args = train_args(&moved, shards, seg);
    args.push("--resume");
    run_ok(&args);
    let config = json(&seg.join("config.json"));
    assert_eq!(config["tokens"].as_str().unwrap(), s(&moved));
    assert_eq!(
        config["inputs"]["tokens_sha256"].as_str().unwrap().len(),
        64
    );
    let again = json(&seg.join("report.json"));
    assert_eq!(again["test"]["map"], report["test"]["map"]);
    assert_eq!(again["epochs"], report["epochs"]);
}

/// `--store`: each session's timeline becomes its folder's `predictions.arrow`, the same
/// rows as its JSON lines (read back with pyarrow). A store that lacks one of the
/// sessions is refused by name before any table is written.
fn check_store(seg: &Path, tokens: &Path, store: &Path, pred: &Path, threshold: f64) {
    let segment = |store: &Path| {
        run(&[
            "segment",
            "--model",
            s(seg),
            "--tokens",
            s(tokens),
            "--positions",
            POSITIONS,
            "--store",
            s(store),
        ])
    };
    let partial = store.with_file_name("store-partial");
    fs_err::create_dir(&partial).unwrap();
    for session in ["P01_s1", "P02_s1"] {
        std::os::unix::fs::symlink(store.join(session), partial.join(session)).unwrap();
    }
    let o = segment(&partial);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("P03_s1"), "{err}");
    assert!(!store.join("P01_s1/predictions.arrow").exists());

    assert!(segment(store).status.success());
    let read: serde_json::Value =
        serde_json::from_str(&python("read_store.py", &[s(&store.join("P03_s1"))], "")).unwrap();
    let table = &read["predictions.arrow"];
    assert_eq!(
        table["metadata"]["narrated.threshold"].as_str().unwrap(),
        threshold.to_string()
    );
    let lines: Vec<serde_json::Value> = fs_err::read_to_string(pred.join("P03_s1.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let col = |name: &str| table["columns"][name].as_array().unwrap().clone();
    assert_eq!(col("score").len(), lines.len());
    for (i, l) in lines.iter().enumerate() {
        for (ns, secs) in [("start_ns", "start"), ("end_ns", "end")] {
            let got = col(ns)[i].as_i64().unwrap();
            assert!((got as f64 - l[secs].as_f64().unwrap() * 1e9).abs() <= 1.0);
        }
        assert_eq!(col("score")[i], l["score"]);
        assert_eq!(col("window")[i], l["window"]);
        let (a, b) = (col("identity")[i].clone(), l["identity"].clone());
        for (x, y) in a.as_array().unwrap().iter().zip(b.as_array().unwrap()) {
            assert!((x.as_f64().unwrap() - y.as_f64().unwrap()).abs() < 1e-6);
        }
        assert!(col("caption")[i].is_null());
    }
}

#[test]
fn simulated_sessions_train_a_segmenter_whose_timelines_the_benchmark_scores() {
    let dir = tempfile::tempdir().unwrap();
    let (bare, shards) = simulated(dir.path());
    let tokens = stage_one(dir.path(), &shards);

    // Sessions without intervals cannot train: an error that says so.
    let refused_run = dir.path().join("refused");
    refused(
        &train_args(&tokens, &bare, &refused_run),
        &["without intervals"],
    );

    let seg = dir.path().join("seg");
    let text = run_ok(&train_args(&tokens, &shards, &seg));
    assert!(
        text.contains("threshold") && text.contains("test"),
        "{text}"
    );
    let (report, threshold) = check_run(&seg);
    // A finished run is not restarted over.
    refused(&train_args(&tokens, &shards, &seg), &["--resume"]);
    check_moved_tokens_resume(&seg, &tokens, &shards, dir.path());

    // The head was never seen: segmenting it is refused, by name; without it, it runs.
    let pred = dir.path().join("pred");
    let segment = |tokens: &Path, out: &Path, positions: &[&str]| {
        let mut a = vec!["segment", "--model", s(&seg), "--tokens", s(tokens)];
        a.extend(positions);
        a.extend(["--out", s(out)]);
        run(&a)
    };
    let o = segment(&tokens, &pred, &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("never saw") && err.contains("head"),
        "{err}"
    );
    assert!(!pred.exists(), "nothing written on refusal");
    let fourteen = ["--positions", POSITIONS];
    assert!(segment(&tokens, &pred, &fourteen).status.success());
    let summary = json(&pred.join("summary.json"));
    assert_eq!(summary["threshold"].as_f64().unwrap(), threshold);
    let test = pred.join("P03_s1.jsonl");
    check_timeline(&test, threshold);
    check_store(&seg, &tokens, &dir.path().join("store"), &pred, threshold);
    narrate::check_narrate(dir.path(), &seg, &tokens, &shards, &pred);

    // The benchmark's own scorer, on an independent reading of the test subject's
    // intervals, gives the mAP the run reported for its test part: the output is on the
    // session clock, the same proposals, the same threshold.
    let gt = dir.path().join("gt.jsonl");
    fs_err::write(&gt, python("intervals_gt.py", &[s(&shards), "P03_s1"], "")).unwrap();
    let results = dir.path().join("detection.json");
    run_ok(&[
        "eval",
        "detection",
        "--gt",
        s(&gt),
        "--pred",
        s(&test),
        "--results",
        s(&results),
    ]);
    let map = json(&results)["metrics"]["map"].as_f64().unwrap();
    let reported = report["test"]["map"].as_f64().unwrap();
    assert!(
        (map - reported).abs() < 1e-6,
        "eval {map} vs report {reported}"
    );

    // The sliding-window baseline trains on the same tokens, split and intervals, and is
    // scored the same way.
    check_baseline(&tokens, &shards, &dir.path().join("sw"), &report);
    check_ablation(dir.path(), &tokens, &shards);

    // Same run, same tokens: same bytes.
    let pred2 = dir.path().join("pred2");
    assert!(segment(&tokens, &pred2, &fourteen).status.success());
    assert_eq!(
        fs_err::read(&test).unwrap(),
        fs_err::read(pred2.join("P03_s1.jsonl")).unwrap()
    );

    // Tokens of another tokenizer, or of another codebook, are refused by name.
    let other = dir.path().join("other-tokens");
    fs_err::create_dir(&other).unwrap();
    fs_err::copy(tokens.join("tokens.arrow"), other.join("tokens.arrow")).unwrap();
    let meta = json(&tokens.join("tokens.json"));
    for (field, value, needle) in [
        ("run", serde_json::json!("/elsewhere/tok"), "/elsewhere/tok"),
        ("codebook", serde_json::json!(256), "codebook 256"),
    ] {
        let mut m = meta.clone();
        m[field] = value;
        fs_err::write(other.join("tokens.json"), m.to_string()).unwrap();
        let o = segment(&other, &dir.path().join("p3"), &fourteen);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && err.contains(needle) && err.contains("tokens.json"),
            "{err}"
        );
    }
}
