//! `narrated export`: shards that pyarrow reads back (row counts, schemas, checksums),
//! deterministic bytes, and validation gating.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

mod common;

use common::{interval, python, run, run_ok};
use narrated_dataset::SessionDir;
use serde_json::Value;
use std::path::Path;

/// A one-sensor session with two intervals, one of them invalid (zero length) when `broken`.
fn small_session(store: &Path, id: &str, broken: bool) {
    let end = if broken { 1.0 } else { 1.5 };
    common::wrist_session(
        store,
        id,
        2.0,
        &[
            interval(1, 0.0, 1.0, &["walking"], "walk"),
            interval(2, 1.0, end, &["sipping tea"], "drink"),
        ],
    );
}

#[test]
fn shards_read_back_in_pyarrow_and_are_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let (raw, store) = (dir.path().join("raw"), dir.path().join("store"));
    let printed = common::simulate(
        &raw,
        &[
            "--participants",
            "1",
            "--minutes",
            "1",
            "--no-video",
            "--no-audio",
        ],
    );
    run_ok(&["ingest", printed.trim(), "--out", store.to_str().unwrap()]);
    small_session(&store, "S_small", false);
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let text = run_ok(&[
        "export",
        store.to_str().unwrap(),
        "--out",
        a.to_str().unwrap(),
        "--max-shard-mb",
        "1",
    ]);
    assert!(
        text.contains("shard-00001"),
        "two sessions above the shard limit make two shards:\n{text}"
    );
    run_ok(&[
        "export",
        store.to_str().unwrap(),
        "--out",
        b.to_str().unwrap(),
        "--max-shard-mb",
        "1",
    ]);
    for f in [
        "index.json",
        "shard-00000/imu.arrow",
        "shard-00001/intervals.arrow",
        "shard-00001/sessions.arrow",
    ] {
        assert_eq!(
            fs_err::read(a.join(f)).unwrap(),
            fs_err::read(b.join(f)).unwrap(),
            "{f} differs between two exports"
        );
    }
    let index: Value =
        serde_json::from_str(&fs_err::read_to_string(a.join("index.json")).unwrap()).unwrap();
    let read: Value =
        serde_json::from_str(&python("read_shards.py", &[a.to_str().unwrap()], "")).unwrap();
    assert_eq!(read["sha_ok"], true);
    polars_agrees(&read);
    let ingested = SessionDir::open(&store.join("P01_s1")).unwrap();
    let grid_rows = ingested.read_imu().unwrap().t_ns.len();
    assert_eq!(
        read["tables"]["imu"]["rows"].as_u64().unwrap() as usize,
        grid_rows + 60
    );
    assert_eq!(
        read["tables"]["imu"]["sessions"],
        serde_json::json!(["P01_s1", "S_small"])
    );
    assert_eq!(read["tables"]["imu"]["meta"]["narrated.table"], "imu");
    assert_eq!(
        read["tables"]["imu"]["columns"].as_array().unwrap().len(),
        2 + 15 * 13 + 15
    );
    // The small session has no head sensor: its head columns are nulls, not zeros.
    assert!(read["tables"]["imu"]["head_acc_x_nulls"].as_u64().unwrap() >= 60);
    assert_eq!(
        read["tables"]["intervals"]["class_key"],
        serde_json::json!(["walk", "drink"])
    );
    assert_eq!(
        read["tables"]["intervals"]["class_id"],
        serde_json::json!([21, 4])
    );
    assert_eq!(read["tables"]["sessions"]["rows"], 2);
    assert!(
        read["tables"]["sessions"]["columns"]
            .as_array()
            .unwrap()
            .iter()
            .any(|c| c == "consent_withdrawn")
    );
    let listed: usize = index["shards"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["sessions"].as_array().unwrap().len())
        .sum();
    assert_eq!(listed, 2);

    let out = run(&[
        "export",
        store.to_str().unwrap(),
        "--out",
        a.to_str().unwrap(),
    ]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("not empty"));
}

#[test]
fn invalid_annotations_are_refused_unless_allowed() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    small_session(&store, "S_bad", true);
    let out = run(&[
        "export",
        store.to_str().unwrap(),
        "--out",
        dir.path().join("x").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("S_bad") && err.contains("--allow-invalid"),
        "{err}"
    );
    assert!(!dir.path().join("x").exists(), "nothing written");
    run_ok(&[
        "export",
        store.to_str().unwrap(),
        "--out",
        dir.path().join("y").to_str().unwrap(),
        "--allow-invalid",
    ]);
    let index: Value =
        serde_json::from_str(&fs_err::read_to_string(dir.path().join("y/index.json")).unwrap())
            .unwrap();
    assert_eq!(
        index["invalid_sessions_allowed"],
        serde_json::json!([["S_bad", 1]])
    );
}

/// polars reads every shard table with its own IPC reader, to pyarrow's row counts.
fn polars_agrees(read: &Value) {
    for (name, t) in read["tables"].as_object().unwrap() {
        assert_eq!(read["polars_rows"][name], t["rows"], "{name}");
    }
}
