//! `make bench-sync` — synchronization accuracy over a sweep of simulated sessions, judged
//! against the simulator's truth (`narrated ingest --truth-from`).
//!
//! Default sweep (issue #18's acceptance): seeds 100–109 at 4, 10 and 30 minutes, three
//! participants each run (90 sessions), failures and drop bursts as the simulator draws
//! them. Prints, per length and overall: the distribution of every stream's median and
//! max error, the share of sessions whose every stream is within median < 10 ms and
//! max < 33 ms, every stream outside that bound and whether its report flagged it, and
//! how often the stated uncertainty covers the true max error. Recorder and camera (clap
//! path) are judged the same way; `--silent` sweeps cameras without sound (synchronized
//! by motion) instead.
//!
//! ```sh
//! cargo bench --bench sync --profile dev -- [--seeds 100-109] [--minutes 4,10,30]
//!     [--participants 3] [--silent] [--no-body-graph] [--out FILE.jsonl]
//! ```
//! Raw sessions are simulated once into `target/bench-data/sync/` and reused;
//! `NARRATED_BIN=path` runs another build of the binary (a copy, while this one is rebuilt).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::too_many_lines)] // a bench: a panic is the report

use serde_json::Value;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

const MEDIAN_MS: f64 = 10.0;
const MAX_MS: f64 = 33.0;

struct Row {
    minutes: f64,
    seed: u64,
    session: String,
    stream: String,
    median_ms: f64,
    max_ms: f64,
    uncertainty_ms: f64,
    uncertainty_max_ms: f64,
    flagged: bool,
}

impl Row {
    fn within(&self) -> bool {
        self.median_ms < MEDIAN_MS && self.max_ms < MAX_MS
    }

    /// Whether both stated bounds hold: typical ≥ true median, worst ≥ true max.
    fn covered(&self) -> bool {
        self.uncertainty_ms >= self.median_ms && self.uncertainty_max_ms >= self.max_ms
    }
}

fn arg<'a>(args: &'a [String], name: &str) -> Option<&'a str> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map(String::as_str)
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// The binary under test: this build's, or `NARRATED_BIN` (a copy, so that a long sweep
/// is not disturbed by rebuilding).
fn narrated(args: &[&str]) -> String {
    let bin = std::env::var_os("NARRATED_BIN").map_or_else(
        || PathBuf::from(env!("CARGO_BIN_EXE_narrated")),
        PathBuf::from,
    );
    let out = Command::new(bin).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "narrated {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn main() {
    // `cargo nextest run --all-targets` lists every target's tests: a bench has none.
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let args: Vec<String> = std::env::args().skip(1).collect();
    let seeds: Vec<u64> = {
        let s = arg(&args, "--seeds").unwrap_or("100-109");
        match s.split_once('-') {
            Some((a, b)) => (a.parse().unwrap()..=b.parse().unwrap()).collect(),
            None => s.split(',').map(|x| x.parse().unwrap()).collect(),
        }
    };
    let minutes: Vec<f64> = arg(&args, "--minutes")
        .unwrap_or("4,10,30")
        .split(',')
        .map(|x| x.parse().unwrap())
        .collect();
    let participants = arg(&args, "--participants").unwrap_or("3");
    let silent = args.iter().any(|a| a == "--silent");
    let body_graph = !args.iter().any(|a| a == "--no-body-graph");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/bench-data/sync");
    let mut rows: Vec<Row> = Vec::new();
    let mut media_rows: Vec<(String, Row)> = Vec::new();
    let mut jsonl = String::new();
    for &m in &minutes {
        for &seed in &seeds {
            let raw = root.join(format!(
                "raw-{m}m-s{seed}-p{participants}{}",
                if silent { "-silent" } else { "" }
            ));
            if !raw.join(".complete").is_file() {
                let _ = fs_err::remove_dir_all(&raw);
                let (ms, ss) = (m.to_string(), seed.to_string());
                let mut a = vec![
                    "-q",
                    "simulate",
                    "--participants",
                    participants,
                    "--minutes",
                    &ms,
                    "--seed",
                    &ss,
                    "--out",
                ];
                let r = raw.display().to_string();
                a.push(&r);
                if silent {
                    a.push("--no-audio");
                }
                narrated(&a);
                fs_err::write(raw.join(".complete"), b"").unwrap();
            }
            let store = raw.with_file_name(format!(
                "store-{}{}",
                raw.file_name().unwrap().to_str().unwrap(),
                if body_graph { "" } else { "-nograph" }
            ));
            let _ = fs_err::remove_dir_all(&store);
            let sessions: Vec<PathBuf> = fs_err::read_dir(&raw)
                .unwrap()
                .map(|e| e.unwrap().path())
                .filter(|p| p.join("truth.json").is_file())
                // A session the simulator was stopped while writing is still `.partial`.
                .filter(|p| !p.file_name().unwrap().to_string_lossy().starts_with('.'))
                .collect();
            let mut a: Vec<String> = vec!["-q".into(), "ingest".into(), "--no-transcribe".into()];
            a.extend(sessions.iter().map(|s| s.display().to_string()));
            a.extend(["--out".into(), store.display().to_string()]);
            a.extend(["--truth-from".into(), raw.display().to_string()]);
            if !body_graph {
                a.push("--no-body-graph".into());
            }
            narrated(&a.iter().map(String::as_str).collect::<Vec<_>>());
            for s in &sessions {
                let id = s.file_name().unwrap().to_str().unwrap();
                let report: Value = serde_json::from_str(
                    &fs_err::read_to_string(store.join(id).join("report/quality.json")).unwrap(),
                )
                .unwrap();
                let row = |stream: String, v: &Value| -> Option<Row> {
                    let e = &v["true_error_ms"];
                    Some(Row {
                        minutes: m,
                        seed,
                        session: id.to_owned(),
                        stream,
                        median_ms: e["median_ms"].as_f64()?,
                        max_ms: e["max_ms"].as_f64()?,
                        uncertainty_ms: v["uncertainty_ms"].as_f64().unwrap_or(f64::INFINITY),
                        uncertainty_max_ms: v["uncertainty_max_ms"]
                            .as_f64()
                            .unwrap_or(f64::INFINITY),
                        flagged: v["sync_flagged"].as_bool().unwrap(),
                    })
                };
                for v in report["streams"].as_array().unwrap() {
                    let pos = v["position"].as_str().unwrap().to_owned();
                    if let Some(r) = row(pos.clone(), v) {
                        rows.push(r);
                    } else {
                        // Not synchronized: left out of imu.arrow, and said so.
                        assert!(
                            v["sync_flagged"].as_bool().unwrap(),
                            "{id} {pos} unsynchronized but not flagged"
                        );
                    }
                }
                for v in report["media"].as_array().unwrap() {
                    let method = v["sync_method"].as_str().unwrap_or("none");
                    let kind = format!("{}/{method}", v["kind"].as_str().unwrap());
                    if let Some(r) = row(kind.clone(), v) {
                        media_rows.push((kind, r));
                    }
                }
                let _ = writeln!(
                    jsonl,
                    "{}",
                    serde_json::json!({"minutes": m, "seed": seed, "session": id, "streams": report["streams"], "media": report["media"]})
                );
            }
            eprintln!("{m} min seed {seed}: {} IMU streams so far", rows.len());
        }
    }
    let out = arg(&args, "--out").map_or_else(|| root.join("results.jsonl"), PathBuf::from);
    fs_err::write(&out, jsonl).unwrap();

    println!(
        "sync sweep: seeds {:?}, minutes {minutes:?}, {participants} participants each, body graph {body_graph}{}",
        (seeds[0], seeds[seeds.len() - 1]),
        if silent { ", silent cameras" } else { "" }
    );
    println!(
        "target per stream: median < {MEDIAN_MS} ms and max < {MAX_MS} ms; every miss flagged"
    );
    println!(
        "covered: the stated typical bound ≥ the true median and the worst-instant bound ≥ the true max\n"
    );
    let groups: Vec<(String, Vec<&Row>)> = minutes
        .iter()
        .map(|&m| {
            (
                format!("{m} min"),
                rows.iter().filter(|r| r.minutes == m).collect(),
            )
        })
        .chain(std::iter::once(("all".to_owned(), rows.iter().collect())))
        .collect();
    println!(
        "IMU streams      n  median p50/p95/max (ms)   max p50/p95/max (ms)   sessions in target  covered  flagged  silent misses"
    );
    for (label, g) in &groups {
        if g.is_empty() {
            continue;
        }
        let mut med: Vec<f64> = g.iter().map(|r| r.median_ms).collect();
        let mut max: Vec<f64> = g.iter().map(|r| r.max_ms).collect();
        let key = |r: &Row| (r.minutes.to_bits(), r.seed, r.session.clone());
        let mut sessions: Vec<(u64, u64, String)> = g.iter().map(|r| key(r)).collect();
        sessions.sort_unstable();
        sessions.dedup();
        let ok = sessions
            .iter()
            .filter(|k| g.iter().filter(|r| key(r) == **k).all(|r| r.within()))
            .count();
        let covered = g.iter().filter(|r| r.covered()).count();
        let flagged = g.iter().filter(|r| r.flagged).count();
        let silent = g.iter().filter(|r| !r.within() && !r.flagged).count();
        println!(
            "{label:<12} {:>5}  {:>6.1} {:>6.1} {:>7.1}    {:>6.1} {:>6.1} {:>7.1}   {:>4}/{:<4} {:>5.1} %  {:>5.1} %  {:>6.1} %  {silent}",
            g.len(),
            quantile(&mut med, 0.5),
            quantile(&mut med, 0.95),
            quantile(&mut med, 1.0),
            quantile(&mut max, 0.5),
            quantile(&mut max, 0.95),
            quantile(&mut max, 1.0),
            ok,
            sessions.len(),
            100.0 * ok as f64 / sessions.len() as f64,
            100.0 * covered as f64 / g.len() as f64,
            100.0 * flagged as f64 / g.len() as f64,
        );
    }
    let misses: Vec<&Row> = rows.iter().filter(|r| !r.within()).collect();
    if !misses.is_empty() {
        println!("\nIMU streams outside the target:");
        for r in misses {
            println!(
                "  {} min seed {} {} {:<10} median {:>6.1} max {:>6.1} ms, stated ±{:.1} / ±{:.1} ms, {}",
                r.minutes,
                r.seed,
                r.session,
                r.stream,
                r.median_ms,
                r.max_ms,
                r.uncertainty_ms,
                r.uncertainty_max_ms,
                if r.flagged { "flagged" } else { "SILENT" }
            );
        }
    }
    let mut kinds: Vec<&String> = media_rows.iter().map(|(k, _)| k).collect();
    kinds.sort_unstable();
    kinds.dedup();
    println!(
        "\nmedia            n  median p50/max (ms)  max p50/p95/max (ms)  in target  covered  flagged  silent misses"
    );
    for k in kinds {
        let g: Vec<&Row> = media_rows
            .iter()
            .filter(|(x, _)| x == k)
            .map(|(_, r)| r)
            .collect();
        let mut med: Vec<f64> = g.iter().map(|r| r.median_ms).collect();
        let mut max: Vec<f64> = g.iter().map(|r| r.max_ms).collect();
        println!(
            "{k:<14} {:>4}  {:>6.1} {:>7.1}      {:>6.1} {:>6.1} {:>7.1}   {:>5.1} %  {:>5.1} %  {:>5.1} %  {}",
            g.len(),
            quantile(&mut med, 0.5),
            quantile(&mut med, 1.0),
            quantile(&mut max, 0.5),
            quantile(&mut max, 0.95),
            quantile(&mut max, 1.0),
            100.0 * g.iter().filter(|r| r.within()).count() as f64 / g.len() as f64,
            100.0 * g.iter().filter(|r| r.covered()).count() as f64 / g.len() as f64,
            100.0 * g.iter().filter(|r| r.flagged).count() as f64 / g.len() as f64,
            g.iter().filter(|r| !r.within() && !r.flagged).count(),
        );
    }
    println!("\nper-stream rows: {}", out.display());
}
