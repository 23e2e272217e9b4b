//! Export throughput on a simulated 22-participant dataset, side by side with pyarrow
//! writing the same tables (`benches/pyarrow_peer.py`). Prints MB/s and the ratio.
//!
//! `cargo bench --bench export` — the dataset (22 × 5 minutes, 15 sensors) is simulated and
//! ingested once under `target/bench-data/export/`.
#![allow(clippy::unwrap_used, clippy::expect_used)] // a benchmark: a panic is its failure report

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

fn narrated() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_narrated"))
}

fn run(args: &[&str]) {
    let out = Command::new(narrated()).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "narrated {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return; // test harness discovery: this benchmark has no tests
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/bench-data/export");
    let store = root.join("store");
    if !store.join("P22_s1/imu.arrow").is_file() {
        let _ = fs_err::remove_dir_all(&root);
        let raw = root.join("raw");
        run(&[
            "simulate",
            "--participants",
            "22",
            "--minutes",
            "5",
            "--no-video",
            "--no-audio",
            "--out",
            raw.to_str().unwrap(),
        ]);
        let sessions: Vec<String> = (1..=22)
            .map(|n| raw.join(format!("P{n:02}_s1")).display().to_string())
            .collect();
        let mut args = vec!["-q", "ingest"];
        args.extend(sessions.iter().map(String::as_str));
        args.extend(["--out", store.to_str().unwrap()]);
        run(&args);
    }
    let mut best = f64::INFINITY;
    let shards = root.join("shards");
    for _ in 0..3 {
        let _ = fs_err::remove_dir_all(&shards);
        let t = Instant::now();
        run(&[
            "-q",
            "export",
            store.to_str().unwrap(),
            "--out",
            shards.to_str().unwrap(),
        ]);
        best = best.min(t.elapsed().as_secs_f64());
    }
    let bytes: u64 = walk(&shards);
    let peer = Command::new("python3")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/pyarrow_peer.py"))
        .arg(&shards)
        .output()
        .unwrap();
    let pyarrow_s: Option<f64> = peer
        .status
        .success()
        .then(|| String::from_utf8_lossy(&peer.stdout).trim().parse().ok())
        .flatten();
    println!(
        "export of 22 sessions: {:.1} MB of shards in {best:.3} s = {:.0} MB/s (reading the store, assembling, writing, sha256)",
        bytes as f64 / 1e6,
        bytes as f64 / 1e6 / best
    );
    match pyarrow_s {
        Some(p) => println!(
            "pyarrow writing the same tables from memory: {p:.3} s = {:.0} MB/s -> ratio narrated/pyarrow time {:.2}",
            bytes as f64 / 1e6 / p,
            best / p
        ),
        None => println!(
            "pyarrow peer unavailable: {}",
            String::from_utf8_lossy(&peer.stderr)
        ),
    }
}

fn walk(dir: &Path) -> u64 {
    fs_err::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .map(|p| {
            if p.is_dir() {
                walk(&p)
            } else {
                fs_err::metadata(&p).unwrap().len()
            }
        })
        .sum()
}
