//! Stage-2 training speed on 2 cores, side by side with the same architecture in PyTorch
//! (`benches/segmenter_peer.py`, run with the reference venv's torch 2.13.0).
//!
//! `cargo bench --bench segmenter --profile dev` (or `make bench-segmenter`). One
//! training step — forward through every decoder layer, Hungarian matching per window,
//! the set loss with class and identity terms, backward, Adam — of the default
//! configuration (sizes and anchored queries from `SegmenterTrainConfig::default()`; the
//! peer's sizes are its constants, its refinement a flag) on one deterministic batch of 64 windows × 15 positions × 10 tokens with
//! 4 targets each, both sides building the same batch by the same formula. The issue's
//! bound: within 1.2× of PyTorch.
#![allow(clippy::unwrap_used, clippy::expect_used)] // a benchmark: a panic is its failure report

#[path = "common/peer.rs"]
mod peer;

use narrated_model::nn::Adam;
use narrated_model::nn::adam::AdamConfig;
use narrated_model::segmenter::SegmenterTrainConfig;
use narrated_model::segmenter::loss::{LossWeights, set_loss};
use narrated_model::segmenter::matcher::MatchWeights;
use narrated_model::segmenter::model::{Batch, Segmenter, SegmenterConfig};
use narrated_model::segmenter::windows::Target;
use tch::{Device, Kind, Tensor, nn};

const THREADS: i32 = 2;
/// Windows, positions, tokens per position, codebook, class outputs, targets per window.
const B: i64 = 64;
const P: i64 = 15;
const N: i64 = 10;
const K: i64 = 128;
const CLASSES: i64 = 24;
const TARGETS: usize = 4;

/// The batch `segmenter_peer.py` builds: tokens `(b·31 + p·7 + n·3) mod K`, every position
/// present, target `k` of window `b` starting at `((7b + 13k) mod 17) / 20`.
fn batch() -> (Batch, Vec<Vec<Target>>, Vec<usize>) {
    let mut tokens = Vec::new();
    for b in 0..B {
        for p in 0..P {
            for n in 0..N {
                tokens.push((b * 31 + p * 7 + n * 3) % K);
            }
        }
    }
    let body: Vec<i64> = (0..B).flat_map(|_| 0..P).collect();
    let targets = (0..B as usize)
        .map(|w| {
            (0..TARGETS)
                .map(|k| {
                    let start = ((w * 7 + k * 13) % 17) as f64 / 20.0;
                    Target {
                        event: k,
                        start,
                        end: (start + 0.1 + ((w + k) % 5) as f64 * 0.05).min(1.0),
                        cut_start: false,
                        cut_end: false,
                        class: Some((w + k) % (CLASSES as usize - 1)),
                    }
                })
                .collect()
        })
        .collect();
    let sessions = (0..B as usize).map(|w| w / 4).collect();
    (
        Batch {
            tokens: Tensor::from_slice(&tokens).view([B, P, N]),
            body: Tensor::from_slice(&body).view([B, P]),
            padding: Tensor::zeros([B, P, N], (Kind::Bool, Device::Cpu)),
        },
        targets,
        sessions,
    )
}

fn rust_step_ms(steps: usize) -> f64 {
    let vs = nn::VarStore::new(Device::Cpu);
    tch::manual_seed(0);
    let cfg = SegmenterTrainConfig::default();
    let model = Segmenter::new(
        &vs.root(),
        SegmenterConfig {
            codebook: K,
            positions: 15,
            chunks: N,
            width: cfg.width,
            encoder_layers: cfg.encoder_layers,
            decoder_layers: cfg.decoder_layers,
            queries: cfg.queries as i64,
            identity_dim: cfg.identity_dim as i64,
            classes: CLASSES,
            dense: cfg.dense_head,
            refine: cfg.refine,
        },
    );
    let mut adam = Adam::new(
        &vs,
        AdamConfig {
            lr: 1e-3,
            weight_decay: 1e-4,
            ..AdamConfig::default()
        },
    );
    let (b, targets, sessions) = batch();
    let (m, w) = (MatchWeights::default(), LossWeights::default());
    peer::mean_step_ms(steps, || {
        let loss = set_loss(&model.forward(&b, true), &targets, Some(&sessions), &m, &w).unwrap();
        adam.zero_grad();
        loss.total.backward();
        adam.step();
    })
}

fn peer_step_ms(steps: usize) -> Option<f64> {
    peer::run(
        "segmenter_peer.py",
        &[
            &steps.to_string(),
            &THREADS.to_string(),
            if SegmenterTrainConfig::default().refine {
                "1"
            } else {
                "0"
            },
        ],
    )?["step_ms"]
        .as_f64()
}

fn main() {
    // `cargo nextest run --all-targets` lists every target's tests: a bench has none.
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    tch::set_num_threads(THREADS);
    let steps: usize = std::env::var("NARRATED_BENCH_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let ours = rust_step_ms(steps);
    let theirs = peer_step_ms(steps);
    println!(
        "segmenter training step, 64 windows × 15 positions × 10 tokens, {THREADS} threads, {steps} steps"
    );
    println!("  narrated (tch)  {ours:8.1} ms");
    match theirs {
        Some(t) => println!("  PyTorch         {t:8.1} ms   ratio {:.2}", ours / t),
        None => println!("  PyTorch         (peer unavailable: run `make test-deps`)"),
    }
}
