//! End-to-end behaviour of the `narrated` binary: help, errors, exit codes, results files.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

mod common;

use common::{run, run_ok};
use std::path::Path;

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    fs_err::write(&p, text).unwrap();
    p.to_str().unwrap().to_owned()
}

#[test]
fn help_lists_every_command_with_a_purpose() {
    let help = run_ok(&["--help"]);
    for cmd in [
        "simulate",
        "ingest",
        "transcribe",
        "weak-label",
        "annotations",
        "export",
        "release",
        "taxonomy",
        "info",
        "models",
        "eval",
    ] {
        let line = help
            .lines()
            .find(|l| l.trim_start().starts_with(cmd))
            .unwrap_or_else(|| panic!("{cmd} missing:\n{help}"));
        assert!(
            line.split_whitespace().count() > 2,
            "{cmd} has no purpose line"
        );
    }
    for cmd in [
        &["simulate"][..],
        &["ingest"],
        &["annotations"],
        &["export"],
        &["release"],
        &["taxonomy"],
        &["info"],
        &["models"],
        &["eval", "detection"],
        &["eval", "captions"],
        &["eval", "classes"],
        &["eval", "retrieval"],
        &["eval", "qa"],
        &["eval", "summarize"],
    ] {
        let mut args = cmd.to_vec();
        args.push("--help");
        let help = run_ok(&args);
        assert!(
            help.contains("narrated "),
            "{cmd:?} --help has no example:\n{help}"
        );
    }
}

#[test]
fn detection_end_to_end_with_results_and_summary() {
    let dir = tempfile::tempdir().unwrap();
    let gt = write(
        dir.path(),
        "gt.jsonl",
        "{\"session\":\"a\",\"start\":0,\"end\":10}\n{\"session\":\"a\",\"start\":20,\"end\":30}\n",
    );
    let pred = write(
        dir.path(),
        "pred.jsonl",
        "{\"session\":\"a\",\"start\":0,\"end\":10,\"score\":0.9}\n\n{\"session\":\"a\",\"start\":40,\"end\":50,\"score\":0.8}\n{\"session\":\"a\",\"start\":21,\"end\":30,\"score\":0.7}\n",
    );
    let r1 = dir.path().join("fold1.json");
    let text = run_ok(&[
        "eval",
        "detection",
        "--gt",
        &gt,
        "--pred",
        &pred,
        "--tiou",
        "0.5",
        "--results",
        r1.to_str().unwrap(),
    ]);
    assert!(text.contains("83.33"), "AP@0.5 = 5/6:\n{text}");
    let json: serde_json::Value = serde_json::from_str(&run_ok(&[
        "eval",
        "detection",
        "--gt",
        &gt,
        "--pred",
        &pred,
        "--json",
    ]))
    .unwrap();
    assert_eq!(json["n_gt"], 2);
    assert_eq!(json["thresholds"][0]["tiou"], 0.3);

    let r2 = dir.path().join("fold2.json");
    // A perfect fold: predictions = ground truth with scores.
    let perfect = write(
        dir.path(),
        "perfect.jsonl",
        "{\"session\":\"a\",\"start\":0,\"end\":10,\"score\":1}\n{\"session\":\"a\",\"start\":20,\"end\":30,\"score\":1}\n",
    );
    run_ok(&[
        "eval",
        "detection",
        "--gt",
        &gt,
        "--pred",
        &perfect,
        "--tiou",
        "0.5",
        "--results",
        r2.to_str().unwrap(),
    ]);
    let summary: serde_json::Value = serde_json::from_str(&run_ok(&[
        "eval",
        "summarize",
        "--json",
        r1.to_str().unwrap(),
        r2.to_str().unwrap(),
    ]))
    .unwrap();
    let map = &summary["metrics"]["map"];
    let want_mean = f64::midpoint(500.0 / 6.0, 100.0);
    assert!(
        (map["mean"].as_f64().unwrap() - want_mean).abs() < 1e-9,
        "{summary}"
    );
    assert!((map["std"].as_f64().unwrap() - (100.0 - 500.0 / 6.0) / 2.0).abs() < 1e-9);

    // Bootstrap intervals are reproducible by seed.
    let ci = |seed: &str| {
        let out = dir.path().join(format!("ci{seed}.json"));
        run_ok(&[
            "eval",
            "detection",
            "--gt",
            &gt,
            "--pred",
            &pred,
            "--bootstrap",
            "200",
            "--seed",
            seed,
            "--results",
            out.to_str().unwrap(),
        ]);
        let v: serde_json::Value =
            serde_json::from_str(&fs_err::read_to_string(out).unwrap()).unwrap();
        v["ci"]["map"].clone()
    };
    assert_eq!(ci("3"), ci("3"));
}

#[test]
fn bad_input_names_file_and_line_and_exits_nonzero() {
    let dir = tempfile::tempdir().unwrap();
    let gt = write(
        dir.path(),
        "gt.jsonl",
        "{\"session\":\"a\",\"start\":0,\"end\":10}\n{\"session\":\"a\",\"start\":\"x\",\"end\":30}\n",
    );
    let out = run(&["eval", "detection", "--gt", &gt, "--pred", &gt]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("gt.jsonl:2:"), "{err}");
    assert!(out.stdout.is_empty());

    // A prediction that ends before it starts is refused, not scored as a miss.
    let pred = write(
        dir.path(),
        "pred.jsonl",
        "{\"session\":\"a\",\"start\":0,\"end\":10,\"score\":0.9}\n{\"session\":\"a\",\"start\":12,\"end\":4,\"score\":0.5}\n",
    );
    let good_gt = write(
        dir.path(),
        "gt1.jsonl",
        "{\"session\":\"a\",\"start\":0,\"end\":10}\n",
    );
    let out = run(&["eval", "detection", "--gt", &good_gt, "--pred", &pred]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("pred.jsonl:2:") && err.contains("after end"),
        "{err}"
    );
    assert!(out.stdout.is_empty());

    let out = run(&[
        "eval",
        "detection",
        "--gt",
        "/nonexistent/gt.jsonl",
        "--pred",
        &gt,
    ]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/gt.jsonl"));
    assert!(!out.status.success());

    let out = run(&["info", dir.path().to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a session directory"));
    assert!(!out.status.success());

    let bad_settings = write(dir.path(), "narrated.toml", "[eval]\ntiuo = [0.5]\n");
    let out = run(&["--config", &bad_settings, "taxonomy", "show"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("narrated.toml") && err.contains("tiuo"),
        "{err}"
    );
}

#[test]
fn classes_with_held_out_and_confusion_files() {
    let dir = tempfile::tempdir().unwrap();
    let gt = write(
        dir.path(),
        "gt.jsonl",
        "{\"id\":\"1\",\"class\":\"walk\"}\n{\"id\":\"2\",\"class\":\"sit\"}\n{\"id\":\"3\",\"class\":16}\n{\"id\":\"4\",\"class\":\"pick\"}\n",
    );
    let pred = write(
        dir.path(),
        "pred.jsonl",
        "{\"id\":\"4\",\"class\":\"pick\"}\n{\"id\":\"1\",\"class\":\"walk\"}\n{\"id\":\"2\",\"class\":\"stand\"}\n{\"id\":\"3\",\"class\":\"sit\"}\n",
    );
    let prefix = dir.path().join("cm");
    let json: serde_json::Value = serde_json::from_str(&run_ok(&[
        "eval",
        "classes",
        "--gt",
        &gt,
        "--pred",
        &pred,
        "--held-out",
        "walk,sit,jump",
        "--confusion",
        prefix.to_str().unwrap(),
        "--json",
    ]))
    .unwrap();
    assert_eq!(json["all"]["accuracy"], 0.75);
    // walk F1 1, sit F1 2/3 (P 1, R 1/2), pick 1, stand 0; 23 classes in the mean.
    let want = (1.0 + 2.0 / 3.0 + 1.0) / 23.0;
    assert!((json["all"]["macro_f1"].as_f64().unwrap() - want).abs() < 1e-12);
    assert_eq!(json["held_out"]["n"], 3);
    let csv = fs_err::read_to_string(dir.path().join("cm.csv")).unwrap();
    assert_eq!(csv.lines().count(), 24);
    assert!(
        csv.lines()
            .find(|l| l.starts_with("sit,"))
            .unwrap()
            .split(',')
            .nth(17)
            == Some("1")
    );
    assert!(
        fs_err::read_to_string(dir.path().join("cm.svg"))
            .unwrap()
            .starts_with("<svg")
    );

    let unknown = write(
        dir.path(),
        "bad.jsonl",
        "{\"id\":\"1\",\"class\":\"dance\"}\n",
    );
    let out = run(&["eval", "classes", "--gt", &unknown, "--pred", &pred]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.jsonl") && err.contains("row 1") && err.contains("dance"),
        "{err}"
    );
}

/// Timelines on both sides: a narrated timeline (its extra fields ignored) against the
/// store's timeline export, matched one to one at tIoU ≥ 0.5; the unmatched and the
/// unclassified are counted, not scored; a file of the other form is refused.
#[test]
fn classes_of_timelines_are_matched_by_span() {
    let dir = tempfile::tempdir().unwrap();
    let gt = write(
        dir.path(),
        "timeline.jsonl",
        concat!(
            "{\"session\":\"a\",\"start\":0,\"end\":10,\"references\":[\"walking\"],\"class_key\":\"walk\"}\n",
            "{\"session\":\"a\",\"start\":10,\"end\":20,\"references\":[],\"class_key\":\"sit\"}\n",
            "{\"session\":\"a\",\"start\":20,\"end\":30,\"references\":[]}\n",
            "{\"session\":\"b\",\"start\":0,\"end\":10,\"references\":[],\"class_key\":\"stand\"}\n",
        ),
    );
    let pred = write(
        dir.path(),
        "narrated.jsonl",
        concat!(
            "{\"session\":\"a\",\"start\":1,\"end\":10,\"score\":0.9,\"identity\":[],\"caption\":\"walking\",\"class_key\":\"walk\",\"class_from\":\"rules\"}\n",
            "{\"session\":\"a\",\"start\":11,\"end\":19,\"score\":0.8,\"caption\":\"standing\",\"class_key\":\"stand\"}\n",
            "{\"session\":\"b\",\"start\":8,\"end\":20,\"score\":0.7,\"caption\":\"standing\",\"class_key\":\"stand\"}\n",
        ),
    );
    let json: serde_json::Value = serde_json::from_str(&run_ok(&[
        "eval", "classes", "--gt", &gt, "--pred", &pred, "--json",
    ]))
    .unwrap();
    assert_eq!(json["all"]["n"], 2, "{json}");
    assert_eq!(json["all"]["accuracy"], 0.5, "{json}");
    let m = &json["matching"];
    assert_eq!(
        (
            &m["matched"],
            &m["unmatched_gt"],
            &m["unmatched_pred"],
            &m["unclassified_gt"]
        ),
        (
            &serde_json::json!(2),
            &serde_json::json!(1),
            &serde_json::json!(1),
            &serde_json::json!(1)
        ),
        "{json}"
    );
    let by_id = write(
        dir.path(),
        "ids.jsonl",
        "{\"id\":\"1\",\"class\":\"walk\"}\n",
    );
    let out = run(&["eval", "classes", "--gt", &gt, "--pred", &by_id]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("by span") && err.contains("by id"),
        "{err}"
    );
    let far = write(
        dir.path(),
        "far.jsonl",
        "{\"session\":\"a\",\"start\":100,\"end\":110,\"class_key\":\"walk\"}\n",
    );
    let out = run(&["eval", "classes", "--gt", &gt, "--pred", &far]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("matches a classified interval"),
        "{err}"
    );
}

#[test]
fn retrieval_and_qa_from_files() {
    let dir = tempfile::tempdir().unwrap();
    let pool = write(
        dir.path(),
        "pool.json",
        "[\"walking to the kitchen\", \"picking up a cup\", \"sitting down\"]",
    );
    let queries = write(
        dir.path(),
        "q.jsonl",
        "{\"id\":\"e1\",\"scores\":[0.1,0.9,0.2],\"references\":[\"Picking up a cup.\"]}\n{\"id\":\"e2\",\"scores\":[0.3,0.9,0.2],\"references\":[\"walking to the kitchen\"]}\n{\"scores\":[0,0,0],\"references\":[\"dancing\"]}\n",
    );
    let json: serde_json::Value = serde_json::from_str(&run_ok(&[
        "eval",
        "retrieval",
        "--pool",
        &pool,
        "--queries",
        &queries,
        "--json",
    ]))
    .unwrap();
    assert_eq!(json["n_queries"], 2);
    assert_eq!(json["n_excluded"], 1);
    assert_eq!(json["hit_at_1"], 0.5);
    assert_eq!(json["mrr"], 0.75);

    let dup = write(
        dir.path(),
        "dup.json",
        "[\"Sitting down\", \"sitting down!\"]",
    );
    let out = run(&["eval", "retrieval", "--pool", &dup, "--queries", &queries]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("same description after normalization"));

    let qa = write(
        dir.path(),
        "qa.jsonl",
        "{\"family\":\"counting\",\"answer\":\"3\",\"prediction\":\"three times\"}\n{\"family\":\"time\",\"answer\":\"1:05\",\"prediction\":\"72 s\"}\n",
    );
    let json: serde_json::Value =
        serde_json::from_str(&run_ok(&["eval", "qa", "--items", &qa, "--json"])).unwrap();
    assert_eq!(json["overall"], 0.5);
    let json: serde_json::Value = serde_json::from_str(&run_ok(&[
        "eval",
        "qa",
        "--items",
        &qa,
        "--time-tolerance",
        "10",
        "--json",
    ]))
    .unwrap();
    assert_eq!(json["overall"], 1.0);
}

#[test]
fn taxonomy_commands() {
    let text = run_ok(&[
        "taxonomy",
        "map",
        "--json",
        "grabbing the mug",
        "humming a tune",
    ]);
    let rows: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(rows[0]["class"], "pick");
    assert_eq!(rows[0]["verb"], "grab");
    assert_eq!(rows[1]["class"], "other");
    assert_eq!(rows[1]["needs_review"], true);

    let dir = tempfile::tempdir().unwrap();
    let toml = run_ok(&["taxonomy", "show", "--toml"]);
    let edited = write(
        dir.path(),
        "t.toml",
        &toml
            .replace("version = \"1.0.0\"", "version = \"1.1.0\"")
            .replace("hop = \"jump\"", "hop = \"jump\"\nhum = \"gesture\""),
    );
    assert!(run_ok(&["taxonomy", "check", &edited]).contains("valid taxonomy 1.1.0"));
    let text = run_ok(&["taxonomy", "--taxonomy", &edited, "map", "humming a tune"]);
    assert!(text.starts_with("gesture"), "{text}");
    let settings = write(dir.path(), "narrated.toml", "taxonomy = \"t.toml\"\n");
    let text = run_ok(&["--config", &settings, "taxonomy", "map", "humming a tune"]);
    assert!(
        text.starts_with("gesture"),
        "settings file picks the taxonomy: {text}"
    );

    let broken = write(
        dir.path(),
        "b.toml",
        &toml.replace("hop = \"jump\"", "hop = \"skipping\""),
    );
    let out = run(&["taxonomy", "check", &broken]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("b.toml") && err.contains("synonyms.hop"),
        "{err}"
    );
}

#[test]
fn captions_are_scored_on_one_to_one_matches() {
    let dir = tempfile::tempdir().unwrap();
    let gt = write(
        dir.path(),
        "gt.jsonl",
        "{\"session\":\"a\",\"start\":0,\"end\":10,\"references\":[\"picking up a cup\",\"grabbing the mug\"]}\n{\"session\":\"a\",\"start\":10,\"end\":20,\"references\":[\"walking to the kitchen\"]}\n",
    );
    let pred = write(
        dir.path(),
        "pred.jsonl",
        "{\"session\":\"a\",\"start\":0,\"end\":9,\"caption\":\"picking up a cup\"}\n{\"session\":\"a\",\"start\":30,\"end\":40,\"caption\":\"jumping\"}\n",
    );
    let json: serde_json::Value = serde_json::from_str(&run_ok(&[
        "eval", "captions", "--gt", &gt, "--pred", &pred, "--json",
    ]))
    .unwrap();
    assert_eq!(json["n_matched"], 1, "{json}");
    // The caption equals one reference: P = R = F = 1 up to float rounding.
    assert!(
        (json["bertscore"]["f1"].as_f64().unwrap() - 1.0).abs() < 1e-5,
        "{json}"
    );
    assert_eq!(json["config"]["layer"], 6);
    assert_eq!(json["config"]["idf"], false);
    let out = run(&[
        "eval",
        "captions",
        "--gt",
        &gt,
        "--pred",
        &pred,
        "--model",
        dir.path().to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("tokenizer.json"));
}

#[test]
fn completions_and_man_pages_come_from_the_command_definitions() {
    let bash = run_ok(&["completions", "bash"]);
    assert!(
        bash.contains("narrated") && bash.contains("ingest") && bash.contains("--truth-from"),
        "{bash}"
    );
    let fish = run_ok(&["completions", "fish"]);
    assert!(fish.contains("complete -c narrated"), "{fish}");
    let page = run_ok(&["man"]);
    assert!(page.contains(".TH narrated"), "{page}");
    let dir = tempfile::tempdir().unwrap();
    let written = run_ok(&["man", "--out", dir.path().to_str().unwrap()]);
    assert!(written.lines().count() > 10, "{written}");
    let ingest = fs_err::read_to_string(dir.path().join("narrated-ingest.1")).unwrap();
    assert!(
        ingest.contains("drift\\-bound") || ingest.contains("drift-bound"),
        "{ingest}"
    );
    assert_eq!(
        run(&["completions", "tcsh"]).status.code(),
        Some(2),
        "usage errors exit 2"
    );
}
