//! `narrated train tokenizer` and `narrated tokenize` end to end on simulated sessions
//! (simulate → ingest → export → train → tokenize), the token table checked against an
//! independent pyarrow reading of the shards; and the command line's error messages.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

mod common;

use common::{python, run, run_ok};
use std::path::Path;

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Three simulated 1-minute participants, ingested and exported: `<dir>/shards`.
fn simulated_shards(dir: &Path) -> std::path::PathBuf {
    let (raw, store, shards) = (dir.join("raw"), dir.join("store"), dir.join("shards"));
    let printed = common::simulate(
        &raw,
        &[
            "--participants",
            "3",
            "--minutes",
            "1",
            "--no-video",
            "--no-audio",
            "--seed",
            "11",
        ],
    );
    let mut args = vec!["ingest"];
    args.extend(printed.lines().map(str::trim));
    args.extend(["--out", s(&store)]);
    run_ok(&args);
    run_ok(&["export", s(&store), "--out", s(&shards)]);
    shards
}

/// `train tokenizer --quick` on the shards' XS fold P02.
fn train_args<'a>(shards: &'a Path, out: &'a Path) -> Vec<&'a str> {
    vec![
        "train",
        "tokenizer",
        "--data",
        s(shards),
        "--split",
        "xs:fold=P02",
        "--out",
        s(out),
        "--quick",
    ]
}

/// `tokenize` the shards with the run in `model`.
fn tokenize_args<'a>(model: &'a Path, shards: &'a Path, out: &'a Path) -> [&'a str; 7] {
    [
        "tokenize",
        "--model",
        s(model),
        "--data",
        s(shards),
        "--out",
        s(out),
    ]
}

#[test]
fn simulated_sessions_train_a_tokenizer_and_tokenize_with_gaps_kept() {
    let dir = tempfile::tempdir().unwrap();
    let shards = simulated_shards(dir.path());
    // The tokenizer reads two of the export's tables, and only those.
    let read = narrated_release::Shards::read_tables(&shards, &["imu"]).unwrap();
    assert_eq!(
        read.tables.keys().collect::<Vec<_>>(),
        ["imu", "sessions"],
        "tables read"
    );
    let runs = dir.path().join("run");
    let text = run_ok(&train_args(&shards, &runs));
    assert!(text.contains("test") && text.contains("JS("), "{text}");
    let report: serde_json::Value =
        serde_json::from_str(&fs_err::read_to_string(runs.join("report.json")).unwrap()).unwrap();
    assert!(report["test"]["chunks"].as_u64().unwrap() > 100, "{report}");
    // The six proper subsets of the paper's missing-sensor protocol, each a JS in [0, ln 2].
    let missing = report["js_missing_sensor"].as_array().unwrap();
    assert_eq!(missing.len(), 6, "{report}");
    assert!(
        missing
            .iter()
            .all(|m| (0.0..=std::f64::consts::LN_2).contains(&m[1].as_f64().unwrap()))
    );
    let metrics = fs_err::read_to_string(runs.join("metrics.jsonl")).unwrap();
    assert_eq!(
        metrics.lines().count() as u64,
        report["epochs"].as_u64().unwrap()
    );
    assert!(
        fs_err::read_to_string(runs.join("loss_curve.svg"))
            .unwrap()
            .contains("<polyline")
    );

    // Resuming a finished run changes nothing; a fresh start over it is refused.
    let again = run(&train_args(&shards, &runs));
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--resume"));

    let tokens = dir.path().join("tokens");
    run_ok(&tokenize_args(&runs, &shards, &tokens));
    let check: serde_json::Value = serde_json::from_str(&python(
        "check_tokens.py",
        &[s(&shards), s(&tokens), "60"],
        "",
    ))
    .unwrap();
    assert_eq!(check["mismatch"], serde_json::json!([]), "{check}");
    assert_eq!(check["rows"], check["expected"]);
    assert!(
        check["masked"].as_u64().unwrap() > 0,
        "simulated outages leave masked chunks: {check}"
    );
    assert!(check["tokens_max"].as_i64().unwrap() < 128);
    // Same model, same data: same bytes.
    let tokens2 = dir.path().join("tokens2");
    run_ok(&tokenize_args(&runs, &shards, &tokens2));
    assert_eq!(
        fs_err::read(tokens.join("tokens.arrow")).unwrap(),
        fs_err::read(tokens2.join("tokens.arrow")).unwrap()
    );
}

#[test]
fn bad_model_arguments_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let ts = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/basicmotions/BasicMotions_TRAIN.ts");
    let out = dir.path().join("r");
    // Each case: the arguments after `train tokenizer --data`, and what the error names.
    let ts_10hz = |extra: &[&str]| -> Vec<String> {
        [s(&ts), "--ts-rate", "10"]
            .iter()
            .chain(extra)
            .map(|a| (*a).to_owned())
            .collect()
    };
    let cases: [(Vec<String>, &str); 4] = [
        (vec![s(&ts).to_owned()], "--ts-rate"),
        (vec![s(dir.path()).to_owned()], "index.json"),
        (ts_10hz(&["--split", "xs:P01"]), "expected xs:fold=ID"),
        (ts_10hz(&["--variant", "fft"]), "variant `fft`"),
    ];
    for (data, needle) in cases {
        let mut args = vec!["train", "tokenizer", "--data"];
        args.extend(data.iter().map(String::as_str));
        args.extend(["--out", s(&out)]);
        let o = run(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && err.contains(needle),
            "{args:?}: {err}"
        );
    }
    let bad = dir.path().join("bad.ts");
    fs_err::write(
        &bad,
        "@problemName x\n@data\n1,2,3:4,5,6:1,2,3:walk\n1,2,x:1,2,3:1,2,3:run\n",
    )
    .unwrap();
    let o = run(&[
        "train",
        "tokenizer",
        "--data",
        s(&bad),
        "--ts-rate",
        "10",
        "--out",
        s(&out),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("bad.ts:4") && err.contains("`x`"), "{err}");
    assert!(
        !out.join("config.json").exists(),
        "nothing written on bad input"
    );
}

/// The tokenizer grid over two folds and two seeds: a cell per fold and seed, table rows
/// that are their mean ± std, and a second invocation that trains nothing.
#[test]
fn the_tokenizer_grid_spans_folds_and_seeds() {
    let dir = tempfile::tempdir().unwrap();
    let shards = simulated_shards(dir.path());
    let out = dir.path().join("grid");
    let args = [
        "train",
        "tokenizer-ablation",
        "--data",
        s(&shards),
        "--split",
        "xs:fold=P01,xs:fold=P02",
        "--seeds",
        "0,1",
        "--variants",
        "raw",
        "--quick",
        "--epochs",
        "2",
        "--out",
        s(&out),
    ];
    let text = run_ok(&args);
    assert!(text.contains('±'), "{text}");
    let cells = fs_err::read_to_string(out.join("cells.csv")).unwrap();
    assert_eq!(cells.lines().count(), 5, "{cells}");
    for cell in ["xs-P01-s0", "xs-P01-s1", "xs-P02-s0", "xs-P02-s1"] {
        assert!(
            out.join(format!("raw-k128-c2-{cell}/report.json"))
                .is_file(),
            "{cell}"
        );
    }
    // Seeds and folds differ, so the cells do: a spread that is not zero.
    let table = fs_err::read_to_string(out.join("table.csv")).unwrap();
    let row: Vec<&str> = table.lines().nth(1).unwrap().split(',').collect();
    assert_eq!(row[4], "4");
    assert!(row[6].parse::<f64>().unwrap() > 0.0, "{table}");
    let metrics = out.join("raw-k128-c2-xs-P02-s1/metrics.jsonl");
    let before = fs_err::read(&metrics).unwrap();
    run_ok(&args);
    assert_eq!(fs_err::read(&metrics).unwrap(), before, "nothing retrained");
    assert_eq!(
        fs_err::read_to_string(out.join("cells.csv")).unwrap(),
        cells
    );
}
