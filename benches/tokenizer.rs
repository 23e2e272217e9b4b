//! Tokenizer speed on 2 cores, side by side with the same architecture in PyTorch
//! (`benches/tokenizer_peer.py`, run with the reference venv's torch 2.13.0).
//!
//! `cargo bench --bench tokenizer --profile dev` (or `make bench-tokenizer`). Prints, per
//! variant, one training step (forward, backward, Adam) on a batch of 64 × 9 × 60 and
//! tokenization throughput (encode + nearest code, batches of 512), then an end-to-end
//! epoch on simulated shards when `NARRATED_BENCH_SHARDS` names an export.
#![allow(clippy::unwrap_used, clippy::expect_used)] // a benchmark: a panic is its failure report

use narrated_model::nn::Adam;
use narrated_model::nn::adam::AdamConfig;
use narrated_model::tokenizer::{SpectralVqVae, TokenizerConfig, Variant};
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
    let mut step = || {
        let pass = model.pass(&x, &g);
        adam.zero_grad();
        pass.losses.total.backward();
        adam.step();
    };
    for _ in 0..3 {
        step();
    }
    let t0 = Instant::now();
    for _ in 0..steps {
        step();
    }
    let step_ms = t0.elapsed().as_secs_f64() / steps as f64 * 1e3;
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

fn peer(variant: Variant, steps: usize) -> Option<(f64, f64)> {
    let venv = std::env::var("NARRATED_REF_VENV").unwrap_or_else(|_| {
        format!(
            "{}/.cache/narrated/ref-venv",
            std::env::var("HOME").unwrap_or_default()
        )
    });
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/tokenizer_peer.py");
    let out = Command::new(format!("{venv}/bin/python"))
        .args([
            script,
            variant.code(),
            &steps.to_string(),
            &THREADS.to_string(),
        ])
        .output()
        .ok()?;
    if !out.status.success() {
        eprintln!("peer failed: {}", String::from_utf8_lossy(&out.stderr));
        return None;
    }
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).ok()?;
    Some((v["step_ms"].as_f64()?, v["encode_chunks_per_s"].as_f64()?))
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
}
