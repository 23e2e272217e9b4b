//! Ingest throughput on a 60-minute, 15-sensor DOT-CSV session, side by side with the same
//! job in pandas (`benches/pandas_peer.py`). Prints MB/s of CSV parsing on one core, the
//! seconds of parse + sync + resample, and the ratio to pandas.
//!
//! `cargo bench -p narrated-ingest --bench ingest [-- RAW_SESSION_DIR]` — without a folder
//! the session is simulated (seed 7) under `target/bench-data/`.
#![allow(clippy::unwrap_used, clippy::expect_used)] // a benchmark: a panic is its failure report

use narrated_dataset::{BodyPosition, ChannelGroup, Sensor};
use narrated_ingest::formats::dot_csv;
use narrated_ingest::sync::imu::{SyncOptions, align_all, reference_model};
use narrated_ingest::sync::resample::resample;
use std::path::{Path, PathBuf};
use std::time::Instant;

fn session_dir(arg: Option<String>) -> PathBuf {
    if let Some(dir) = arg {
        return PathBuf::from(dir);
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/bench-data");
    let dir = root.join("P01_s1");
    if !dir.join("truth.json").is_file() {
        let _ = fs_err::remove_dir_all(&root);
        let opts = narrated_simulate::session::Options {
            participants: 1,
            minutes: 60.0,
            seed: 7,
            positions: BodyPosition::ALL.to_vec(),
            format: narrated_simulate::session::Format::DotCsv,
            imperfections: narrated_simulate::imu::Imperfections::realistic(),
            fail_probability: 0.0,
            audio: false,
            video: false,
        };
        narrated_simulate::session::simulate(&opts, &root, &narrated_dataset::NoProgress).unwrap();
    }
    dir
}

#[allow(clippy::too_many_lines)] // three measurements in sequence, then the table
fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    if std::env::args().any(|a| a == "--list") {
        return; // test harness discovery: this benchmark has no tests
    }
    let dir = session_dir(args.into_iter().next());
    let imu = dir.join("imu");
    let map = narrated_dataset::SensorMap::load(&dir.join("sensors.toml")).unwrap();
    let mut files: Vec<PathBuf> = fs_err::read_dir(&imu)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "csv"))
        .collect();
    files.sort();
    let bytes: Vec<Vec<u8>> = files.iter().map(|f| fs_err::read(f).unwrap()).collect();
    let total_mb = bytes.iter().map(Vec::len).sum::<usize>() as f64 / 1e6;

    // 1. Parsing alone, one core.
    let mut parse_s = f64::INFINITY;
    for _ in 0..3 {
        let t = Instant::now();
        for (b, f) in bytes.iter().zip(&files) {
            std::hint::black_box(dot_csv::parse(b, f).unwrap());
        }
        parse_s = parse_s.min(t.elapsed().as_secs_f64());
    }

    // 2. The IMU pipeline: parse (two cores) + sync + resample, from bytes in memory.
    let mut pipeline_s = f64::INFINITY;
    let mut split = (0.0, 0.0);
    for _ in 0..3 {
        let t = Instant::now();
        // The same shared file queue ingest uses.
        let next = std::sync::atomic::AtomicUsize::new(0);
        let mut raws: Vec<(usize, narrated_ingest::RawImu)> = std::thread::scope(|s| {
            let hs: Vec<_> = (0..2)
                .map(|_| {
                    s.spawn(|| {
                        let mut done = Vec::new();
                        while let Some(i) =
                            Some(next.fetch_add(1, std::sync::atomic::Ordering::Relaxed))
                                .filter(|i| *i < bytes.len())
                        {
                            done.push((i, dot_csv::parse(&bytes[i], &files[i]).unwrap()));
                        }
                        done
                    })
                })
                .collect();
            hs.into_iter().flat_map(|h| h.join().unwrap()).collect()
        });
        raws.sort_by_key(|(i, _)| *i);
        let raws: Vec<narrated_ingest::RawImu> = raws.into_iter().map(|(_, r)| r).collect();
        let parsed_at = t.elapsed().as_secs_f64();
        let reference = 2;
        let model = reference_model(&raws[reference]);
        let duration = model.to_session(*raws[reference].device_time_s.last().unwrap());
        let grid: Vec<f64> = (0..=(duration * 30.0) as usize)
            .map(|k| k as f64 / 30.0)
            .collect();
        // Synchronization uses every core itself; resampling is split over two.
        let views: Vec<(BodyPosition, &narrated_ingest::RawImu)> = raws
            .iter()
            .map(|r| (map.lookup(&r.device).unwrap().position, r))
            .collect();
        let syncs: Vec<_> = align_all(&views, reference, &SyncOptions::default())
            .into_iter()
            .map(Result::unwrap)
            .collect();
        let out: Vec<_> = std::thread::scope(|s| {
            let half = raws.len().div_ceil(2);
            let hs: Vec<_> = raws
                .chunks(half)
                .zip(syncs.chunks(half))
                .map(|(chunk, syncs)| {
                    let grid = &grid;
                    s.spawn(move || {
                        chunk
                            .iter()
                            .zip(syncs)
                            .map(|(r, sync)| {
                                let sensor = Sensor {
                                    device_tag: r.device.clone(),
                                    mac: None,
                                    position: BodyPosition::Head,
                                    channels: vec![ChannelGroup::Acc],
                                };
                                resample(r, &sync.fit.model, grid, 0.1, sensor)
                            })
                            .collect::<Vec<_>>()
                    })
                })
                .collect();
            hs.into_iter().flat_map(|h| h.join().unwrap()).collect()
        });
        std::hint::black_box(out);
        let total = t.elapsed().as_secs_f64();
        if total < pipeline_s {
            pipeline_s = total;
            split = (parsed_at, total - parsed_at);
        }
    }

    // 3. The pandas peer on the same files.
    let peer = std::process::Command::new("python3")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/pandas_peer.py"))
        .arg(&imu)
        .output();
    let pandas_s: Option<f64> = peer
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| String::from_utf8_lossy(&o.stdout).trim().parse().ok());

    println!(
        "session: {} ({} files, {total_mb:.1} MB of CSV)",
        dir.display(),
        files.len()
    );
    println!(
        "DOT CSV parse, one core:         {parse_s:.3} s = {:.0} MB/s",
        total_mb / parse_s
    );
    println!(
        "parse + sync + resample, 2 cores: {pipeline_s:.3} s (parse {:.3} s, sync + resample {:.3} s)",
        split.0, split.1
    );
    match pandas_s {
        Some(p) => println!(
            "pandas read_csv + unwrap + interp: {p:.3} s ({:.0} MB/s) -> narrated is {:.1}x faster",
            total_mb / p,
            p / pipeline_s
        ),
        None => println!("pandas peer unavailable (pip install pandas numpy)"),
    }
}
