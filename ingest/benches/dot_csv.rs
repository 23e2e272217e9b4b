//! Throughput of the DOT CSV reader on a folder of exports (default: a simulated 60-minute
//! session), printed as MB/s. `cargo bench -p narrated-ingest --bench dot_csv -- DIR`.
#![allow(clippy::unwrap_used, clippy::expect_used)] // a benchmark: a panic is its failure report

use std::time::Instant;

fn main() {
    let dir = std::env::args()
        .nth(1)
        .filter(|a| a != "--bench")
        .expect("usage: dot_csv DIR_WITH_CSVS");
    let mut files: Vec<_> = fs_err::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "csv"))
        .collect();
    files.sort();
    let bytes: Vec<Vec<u8>> = files.iter().map(|f| fs_err::read(f).unwrap()).collect();
    let total: usize = bytes.iter().map(Vec::len).sum();
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let t = Instant::now();
        let mut rows = 0;
        for (b, f) in bytes.iter().zip(&files) {
            rows += narrated_ingest::formats::dot_csv::parse(b, f)
                .unwrap()
                .len();
        }
        best = best.min(t.elapsed().as_secs_f64());
        std::hint::black_box(rows);
    }
    println!(
        "dot_csv parse: {} files, {:.1} MB in {:.3} s = {:.0} MB/s (one core, best of 3)",
        files.len(),
        total as f64 / 1e6,
        best,
        total as f64 / 1e6 / best
    );
}
