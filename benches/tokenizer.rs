//! Tokenizer speed on 2 cores, side by side with the same architecture in PyTorch
//! (`benches/tokenizer_peer.py`, run with the reference venv's torch 2.13.0).
//!
//! `cargo bench --bench tokenizer --profile dev` (or `make bench-tokenizer`). Prints, per
//! variant, one training step (forward, backward, Adam) on a batch of 64 × 9 × 60 and
//! tokenization throughput (encode + nearest code, batches of 512); then end to end, data
//! loading included: `train tokenizer --split none --epochs 1` (read the export, chunk,
//! split, normalize, k-means, one epoch, validation losses; not the closing diagnostics)
//! against the same job in PyTorch + pyarrow + numpy (`tokenizer_peer.py e2e`), on the
//! export `NARRATED_BENCH_SHARDS` names, else on 8 simulated participants × 4 min made
//! once under `target/bench-data/tokenizer/`.
#![allow(clippy::unwrap_used, clippy::expect_used)] // a benchmark: a panic is its failure report

#[path = "common/peer.rs"]
mod peer;

use narrated_dataset::NoProgress;
use narrated_model::nn::adam::AdamConfig;
use narrated_model::nn::{Adam, DeviceChoice};
use narrated_model::split::SplitSpec;
use narrated_model::tokenizer::{
    self, Source, SpectralVqVae, TokenizerConfig, TrainOptions, Variant,
};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;
use tch::{Device, Kind, Tensor, nn};

const THREADS: i32 = 2;

fn rust_side(variant: Variant, steps: usize) -> (f64, f64) {
    let vs = nn::VarStore::new(Device::Cpu);
    let config = TokenizerConfig {
        variant,
        ..TokenizerConfig::default()
    };
    let model = SpectralVqVae::new(&vs.root(), &config, 60, Device::Cpu);
    let mut adam = Adam::new(
        &vs,
        AdamConfig {
            lr: 1e-3,
            weight_decay: 1e-4,
            ..AdamConfig::default()
        },
    );
    tch::manual_seed(0);
    let x = Tensor::randn([64, 9, 60], (Kind::Float, Device::Cpu)).cumsum(2, Kind::Float) / 3.0;
    let g = Tensor::ones([64, 3], (Kind::Float, Device::Cpu));
    let step_ms = peer::mean_step_ms(steps, || {
        let pass = model.pass(&x, &g);
        adam.zero_grad();
        pass.losses.total.backward();
        adam.step();
    });
    let xb = Tensor::randn([512, 9, 60], (Kind::Float, Device::Cpu));
    let gb = Tensor::ones([512, 3], (Kind::Float, Device::Cpu));
    let _guard = tch::no_grad_guard();
    let _ = model.nearest(&model.encode(&xb, &gb));
    let reps = 10;
    let t0 = Instant::now();
    for _ in 0..reps {
        let _ = model.nearest(&model.encode(&xb, &gb));
    }
    (
        step_ms,
        512.0 * f64::from(reps) / t0.elapsed().as_secs_f64(),
    )
}

/// Runs `tokenizer_peer.py ARGS…` with the reference venv's PyTorch; its JSON output.
fn run_peer(args: &[&str]) -> Option<serde_json::Value> {
    peer::run("tokenizer_peer.py", args)
}

fn peer(variant: Variant, steps: usize) -> Option<(f64, f64)> {
    let v = run_peer(&[variant.code(), &steps.to_string(), &THREADS.to_string()])?;
    Some((v["step_ms"].as_f64()?, v["encode_chunks_per_s"].as_f64()?))
}

/// The export to train on end to end: `NARRATED_BENCH_SHARDS`, else simulated once.
fn bench_shards() -> PathBuf {
    if let Ok(p) = std::env::var("NARRATED_BENCH_SHARDS") {
        return PathBuf::from(p);
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/bench-data/tokenizer");
    let shards = root.join("shards");
    if shards.join("index.json").is_file() {
        return shards;
    }
    let _ = fs_err::remove_dir_all(&root);
    let narrated = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_narrated"))
            .arg("-q")
            .args(args)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    };
    let s = |p: &Path| p.to_str().unwrap().to_owned();
    let (raw, store) = (root.join("raw"), root.join("store"));
    let printed = narrated(&[
        "simulate",
        "--participants",
        "8",
        "--minutes",
        "4",
        "--no-video",
        "--no-audio",
        "--out",
        &s(&raw),
    ]);
    let mut args = vec!["ingest".to_owned()];
    args.extend(
        printed
            .lines()
            .map(|l| l.trim().to_owned())
            .filter(|l| !l.is_empty()),
    );
    args.extend(["--out".to_owned(), s(&store)]);
    narrated(&args.iter().map(String::as_str).collect::<Vec<_>>());
    narrated(&["export", &s(&store), "--out", &s(&shards)]);
    shards
}

/// Seconds of `train tokenizer --split none --epochs 1` on `shards` without the closing
/// diagnostics, and of its loading alone; training and validation chunks.
fn rust_end_to_end(shards: &Path, variant: Variant) -> (f64, f64, String) {
    let out = tempfile::tempdir().unwrap();
    let opts = TrainOptions {
        config: TokenizerConfig {
            variant,
            max_epochs: 1,
            ..TokenizerConfig::default()
        },
        source: Source::Shards {
            path: shards.to_owned(),
        },
        split: "none".parse::<SplitSpec>().unwrap(),
        out: out.path().join("run"),
        resume: false,
        device: DeviceChoice::Cpu,
    };
    let report = tokenizer::train(&opts, &NoProgress).unwrap();
    (
        report.seconds - report.diagnostics_seconds,
        report.load_seconds,
        format!("{}/{}", report.train.chunks, report.validation.chunks),
    )
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    tch::set_num_threads(THREADS);
    let steps = 30;
    println!("tokenizer, batch 64 × 9 ch × 60 samples, {THREADS} threads, {steps} steps");
    println!(
        "{:<10} {:>12} {:>12} {:>7} {:>14} {:>14} {:>7}",
        "variant", "tch ms/step", "torch ms", "ratio", "tch chunks/s", "torch chunks/s", "ratio"
    );
    for variant in Variant::ALL {
        let (ms, enc) = rust_side(variant, steps);
        match peer(variant, steps) {
            Some((pms, penc)) => println!(
                "{:<10} {ms:>12.1} {pms:>12.1} {:>7.2} {enc:>14.0} {penc:>14.0} {:>7.2}",
                variant.code(),
                ms / pms,
                enc / penc
            ),
            None => println!(
                "{:<10} {ms:>12.1} {:>12} {:>7} {enc:>14.0}",
                variant.code(),
                "-",
                "-"
            ),
        }
    }

    let shards = bench_shards();
    println!(
        "\nend to end on {} (read, chunk, split, normalize, k-means, 1 epoch, validation)",
        shards.display()
    );
    println!(
        "{:<10} {:>11} {:>7} {:>8} {:>11} {:>10} {:>8} {:>6}",
        "variant", "tch chunks", "tch s", "(load)", "py chunks", "PyTorch s", "(load)", "ratio"
    );
    for variant in [Variant::Raw, Variant::Spectral] {
        let (total, load, chunks) = rust_end_to_end(&shards, variant);
        let peer = run_peer(&[
            "e2e",
            shards.to_str().unwrap(),
            variant.code(),
            &THREADS.to_string(),
        ]);
        match peer.and_then(|v| Some((v["load_s"].as_f64()?, v["train_s"].as_f64()?))) {
            Some((pl, pt)) => println!(
                "{:<10} {chunks:>8} {total:>10.2} {load:>10.2} {:>12.2} {:>7.2}   (PyTorch load {pl:.2} s)",
                variant.code(),
                pl + pt,
                total / (pl + pt)
            ),
            None => println!(
                "{:<10} {chunks:>8} {total:>10.2} {load:>10.2}",
                variant.code()
            ),
        }
    }
}
