//! `narrated train narrator-ablation` end to end on three simulated participants: the
//! fold's Spectral and Raw tokenizers, one quick narrator per row, the tables in the
//! paper's shape; a second invocation reads every cell back, and a changed setting is
//! refused rather than mixed into the table.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

mod common;

use common::{run, run_ok};
use std::path::Path;

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&fs_err::read_to_string(path).unwrap()).unwrap()
}

/// The semantic tokens per event of a run's first epoch.
fn semantic_tokens(run: &Path) -> f64 {
    let log = fs_err::read_to_string(run.join("metrics.jsonl")).unwrap();
    let first: serde_json::Value = serde_json::from_str(log.lines().next().unwrap()).unwrap();
    first["semantic_tokens"].as_f64().unwrap()
}

/// Every row's cell in the table's order, each its own run that changed one thing.
fn check_rows(out: &Path) {
    let cells: Vec<serde_json::Value> =
        serde_json::from_value(json(&out.join("cells.json"))).unwrap();
    let rows: Vec<&str> = cells.iter().map(|c| c["row"].as_str().unwrap()).collect();
    assert_eq!(
        rows,
        ["Raw + Q-Former", "Spectral + mean pooling", "ActNarrator"]
    );
    for c in &cells {
        let f1 = c["test"]["bertscore_f1"].as_f64().unwrap();
        assert!(f1.is_finite() && f1.abs() <= 1.0, "{c}");
        assert!(
            c["test"]["retrieval"]["pool_size"].as_u64().unwrap() > 0,
            "{c}"
        );
        // Only the joint row trains stage 2, so only it has localization.
        let joint = c["row"] == "ActNarrator";
        assert_eq!(c["localization"]["map"].is_number(), joint, "{c}");
    }

    // Each row changed one thing: the raw row read the Raw tokenizer's tokens, the mean
    // row is a mean-pooling bridge (one token per observed position, not 16 queries).
    let raw = json(&out.join("raw-P03-s0").join("config.json"));
    assert!(
        raw["tokens"].as_str().unwrap().ends_with("tokens-raw-P03"),
        "{raw}"
    );
    assert_eq!(
        json(&out.join("tokenizer-raw-P03").join("config.json"))["tokenizer"]["variant"],
        "raw"
    );
    assert_eq!(raw["narrator"]["form"], "queries");
    let mean = json(&out.join("mean-P03-s0").join("config.json"));
    assert_eq!(mean["narrator"]["form"], "mean");
    assert!(
        mean["tokens"]
            .as_str()
            .unwrap()
            .ends_with("tokens-spectral-P03")
    );
    // The report says what the sensor tokens are worth to the captions (own tokens
    // against another event's, both losses finite).
    let report = json(&out.join("mean-P03-s0").join("report.json"));
    let d = &report["validation"]["sensor_dependence"];
    assert_eq!(d["events"], 8, "{report}");
    assert!(d["own"].as_f64().unwrap().is_finite() && d["swapped"].as_f64().unwrap().is_finite());
    let per_event = semantic_tokens(&out.join("mean-P03-s0"));
    assert!(per_event > 0.0 && per_event <= 15.0, "{per_event}");
    assert!((semantic_tokens(&out.join("raw-P03-s0")) - 16.0).abs() < 1e-9);
    assert!(json(&out.join("full-P03-s0").join("config.json"))["joint"].is_object());
}

#[test]
fn the_stage_3_ablation_trains_each_row_and_reads_finished_cells_back() {
    let dir = tempfile::tempdir().unwrap();
    let (_, shards) = common::simulated_shards(dir.path(), 3, 2, 5);
    let out = dir.path().join("abl");
    let args = |extra: &[&'static str]| -> Vec<String> {
        let mut a: Vec<String> = [
            "train",
            "narrator-ablation",
            "--data",
            s(&shards),
            "--folds",
            "P03",
            "--rows",
            "raw,mean,full",
            "--out",
            s(&out),
            "--quick",
            "--tokenizer-epochs",
            "1",
            "--epochs",
            "1",
            "--events-per-epoch",
            "8",
            "--val-events",
            "2",
        ]
        .iter()
        .map(ToString::to_string)
        .collect();
        a.extend(extra.iter().map(ToString::to_string));
        a
    };
    let first = args(&[]);
    let first: Vec<&str> = first.iter().map(String::as_str).collect();
    let text = run_ok(&first);
    for label in ["Raw + Q-Former", "Spectral + mean pooling", "ActNarrator"] {
        assert!(
            text.contains(&format!("| {label} | 1 |")),
            "{label}: {text}"
        );
    }

    check_rows(&out);
    let table = fs_err::read_to_string(out.join("table.md")).unwrap();
    assert_eq!(table.matches("| ActNarrator | 1 |").count(), 2, "{table}");
    assert_eq!(
        table.matches("Spectral + mean pooling").count(),
        1,
        "{table}"
    );

    // Again: every cell is read back (no epoch, no decoding), the same table.
    let log = out.join("mean-P03-s0").join("metrics.jsonl");
    let before = fs_err::read(&log).unwrap();
    let report = fs_err::read(out.join("mean-P03-s0").join("report.json")).unwrap();
    run_ok(&first);
    assert_eq!(fs_err::read(&log).unwrap(), before);
    assert_eq!(
        fs_err::read(out.join("mean-P03-s0").join("report.json")).unwrap(),
        report
    );
    assert_eq!(fs_err::read_to_string(out.join("table.md")).unwrap(), table);

    // Another setting is refused by the first cell it would change, naming it.
    let changed = args(&["--queries", "8"]);
    let changed: Vec<&str> = changed.iter().map(String::as_str).collect();
    let o = run(&changed);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("raw-P03-s0") && err.contains("other settings"),
        "{err}"
    );
    assert_eq!(fs_err::read_to_string(out.join("table.md")).unwrap(), table);

    check_jobs(&out, &args);
}

/// A run's report and per-epoch log without their wall times (`seconds`,
/// `step_seconds`, at any depth), which differ between any two runs.
fn untimed(run: &Path) -> (serde_json::Value, Vec<serde_json::Value>) {
    fn strip(mut v: serde_json::Value) -> serde_json::Value {
        if let Some(o) = v.as_object_mut() {
            o.retain(|k, _| !k.ends_with("seconds"));
            for x in o.values_mut() {
                *x = strip(x.take());
            }
        }
        v
    }
    let log = fs_err::read_to_string(run.join("metrics.jsonl")).unwrap();
    let epochs = log
        .lines()
        .map(|l| strip(serde_json::from_str(l).unwrap()))
        .collect();
    (strip(json(&run.join("report.json"))), epochs)
}

/// `--jobs 2` into a fresh folder (the fold's tokens put there beforehand): every cell
/// trained in its own process, to the same bytes as the sequential grid's, and the same
/// table.
fn check_jobs(sequential: &Path, args: &dyn Fn(&[&'static str]) -> Vec<String>) {
    let parallel = sequential.with_file_name("abl-jobs");
    for tokens in ["tokens-spectral-P03", "tokens-raw-P03"] {
        common::copy_dir(&sequential.join(tokens), &parallel.join(tokens));
    }
    let mut a = args(&["--jobs", "2"]);
    let at = a.iter().position(|x| x == "--out").unwrap();
    s(&parallel).clone_into(&mut a[at + 1]);
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    run_ok(&a);
    for cell in ["raw-P03-s0", "mean-P03-s0", "full-P03-s0"] {
        assert!(
            parallel.join("jobs").join(format!("{cell}.log")).is_file(),
            "{cell}: no job log"
        );
        for file in ["model.safetensors", "captions.jsonl"] {
            assert_eq!(
                fs_err::read(parallel.join(cell).join(file)).unwrap(),
                fs_err::read(sequential.join(cell).join(file)).unwrap(),
                "{cell}/{file}"
            );
        }
        assert_eq!(
            untimed(&parallel.join(cell)),
            untimed(&sequential.join(cell)),
            "{cell}"
        );
    }
    assert_eq!(
        fs_err::read_to_string(parallel.join("table.md")).unwrap(),
        fs_err::read_to_string(sequential.join("table.md")).unwrap()
    );
    // No tokenizer was trained: the tokens put there were used.
    assert!(!parallel.join("tokenizer-spectral-P03").exists());

    // One cell by name, and a name the grid does not have.
    let mut one = a.clone();
    let j = one.iter().position(|x| *x == "--jobs").unwrap();
    one.splice(j..j + 2, ["--cell", "qformer-P03-s0"]);
    let o = run(&one);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("`qformer-P03-s0` is not in this grid"),
        "{err}"
    );
}
