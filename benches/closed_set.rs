//! The closed-set baselines against the same networks in PyTorch
//! (`benches/closed_set_peer.py`), on the same windows, in one run:
//!
//! - a training step (64 windows: forward, cross-entropy, backward, Adam) — the issue's
//!   bound: within 1.2× of PyTorch;
//! - the test window Macro-F1 after the same budget (EPOCHS epochs, the epoch of best
//!   validation Macro-F1 kept) over SEEDS — the bound: within 2 points of the peer's.
//!
//! `cargo bench --bench closed_set --profile dev` (or `make bench-closed-set`). The data
//! is the simulated acceptance set (22 participants × 4 min, simulated once into
//! `target/bench-data/closed-set/`), fold XS P03, 2 s windows. `NARRATED_BENCH_EPOCHS`
//! and `NARRATED_BENCH_SEEDS` (comma list) change the budget (0 epochs: step times only),
//! `NARRATED_BENCH_MODELS` (deepconvlstm,tinyhar) the networks, `NARRATED_BENCH_THREADS`
//! (2) the threads of both sides, `NARRATED_BENCH_SHARDS`
//! (an export with expert intervals) and `NARRATED_BENCH_FOLD` the data: with 15
//! positions DeepConvLSTM's epoch takes minutes here, so its Macro-F1 agreement is
//! measured on a one-position export such as UCI HAPT's (`examples/hapt/`), where an
//! epoch takes seconds.
#![allow(clippy::unwrap_used, clippy::expect_used)] // a benchmark: a panic is its failure report

#[path = "../tests/common/mod.rs"]
mod common;
#[path = "common/peer.rs"]
mod peer;

use narrated_dataset::NoProgress;
use narrated_model::baselines::closed_set::train::{
    ClosedSetOptions, Part, batch, prepare, step, train_on,
};
use narrated_model::baselines::closed_set::windows::{Streams, WindowSet};
use narrated_model::baselines::closed_set::{Arch, ClosedSetConfig, Net};
use narrated_model::nn::adam::{Adam, AdamConfig};
use narrated_model::nn::checkpoint::save_tensors;
use narrated_model::nn::{DeviceChoice, device};
use narrated_model::split::SplitSpec;
use narrated_model::stats::mean_std as stats_mean_std;
use std::path::{Path, PathBuf};
use tch::{Device, Tensor, nn};

const STEPS: usize = 10;
const WINDOW_S: f64 = 2.0;

/// The acceptance set's export with the simulator's script as expert intervals
/// (simulated once; the tests' helper, so bench and tests build shards the same way).
fn shards(root: &Path) -> PathBuf {
    let shards = root.join("shards");
    if shards.join("index.json").exists() {
        return shards;
    }
    for stale in ["raw", "store", "shards-bare"] {
        let _ = fs_err::remove_dir_all(root.join(stale));
    }
    common::simulated_shards(root, 22, 4, 11).1
}

fn env_or(name: &str, default: &str) -> String {
    std::env::var(name).unwrap_or_else(|_| default.to_owned())
}

/// The fold's windows, as the peer reads them; returns the training tensors.
fn write_windows(path: &Path, classes: usize, parts: &[Part; 3]) -> (Tensor, Tensor) {
    let tensor = |set: &WindowSet| {
        let idx: Vec<usize> = (0..set.len()).collect();
        (
            batch(set, &idx, Device::Cpu),
            Tensor::from_slice(&set.label),
        )
    };
    let [(tx, ty), (vx, vy), (sx, sy)] = [0, 1, 2].map(|i| tensor(&parts[i].set));
    save_tensors(
        path,
        &[
            ("classes".into(), Tensor::from_slice(&[classes as i64])),
            ("train_x".into(), tx.shallow_clone()),
            ("train_y".into(), ty.shallow_clone()),
            ("val_x".into(), vx),
            ("val_y".into(), vy),
            ("test_x".into(), sx),
            ("test_y".into(), sy),
        ],
    )
    .unwrap();
    (tx, ty)
}

/// Our training step on the first 64 training windows, ms.
fn our_step_ms(cfg: &ClosedSetConfig, streams: &Streams, tx: &Tensor, ty: &Tensor) -> f64 {
    device::seed(0);
    let vs = nn::VarStore::new(Device::Cpu);
    let net = Net::new(
        &vs.root(),
        cfg,
        streams.channels() as i64,
        streams.classes.len() as i64,
    );
    let mut adam = Adam::new(
        &vs,
        AdamConfig {
            lr: cfg.lr,
            weight_decay: cfg.weight_decay,
            ..AdamConfig::default()
        },
    );
    let n = 64.min(tx.size()[0]);
    let (x, y) = (tx.narrow(0, 0, n), ty.narrow(0, 0, n));
    peer::mean_step_ms(STEPS, || {
        step(&net, &mut adam, &x, &y);
    })
}

/// Our test window Macro-F1 (over the classes present, as the peer computes it) per seed.
fn our_f1(
    cfg: &ClosedSetConfig,
    streams: &Streams,
    (shards, fold): (&Path, &str),
    root: &Path,
    seeds: &[u64],
) -> Vec<f64> {
    seeds
        .iter()
        .map(|&seed| {
            let out = root.join(format!(
                "run-{}-s{seed}-e{}",
                cfg.arch.name(),
                cfg.max_epochs
            ));
            let _ = fs_err::remove_dir_all(&out);
            let opts = ClosedSetOptions {
                config: ClosedSetConfig {
                    seed,
                    ..cfg.clone()
                },
                shards: shards.to_owned(),
                split: SplitSpec::Xs { fold: fold.into() },
                out,
                resume: false,
                device: DeviceChoice::Cpu,
            };
            let r = train_on(streams, "bench", &opts, &NoProgress).unwrap();
            100.0 * r.test.unwrap().windows.macro_f1_present
        })
        .collect()
}

fn main() {
    // `cargo nextest run --all-targets` lists every target's tests: a bench has none.
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let threads: i32 = env_or("NARRATED_BENCH_THREADS", "2").parse().unwrap();
    tch::set_num_threads(threads);
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/bench-data/closed-set");
    fs_err::create_dir_all(&root).unwrap();
    let shards =
        std::env::var_os("NARRATED_BENCH_SHARDS").map_or_else(|| shards(&root), PathBuf::from);
    let fold = env_or("NARRATED_BENCH_FOLD", "P03");
    let epochs: usize = env_or("NARRATED_BENCH_EPOCHS", "15").parse().unwrap();
    let seeds: Vec<u64> = env_or("NARRATED_BENCH_SEEDS", "0,1,2")
        .split(',')
        .map(|s| s.parse().unwrap())
        .collect();
    let archs: Vec<Arch> = env_or("NARRATED_BENCH_MODELS", "deepconvlstm,tinyhar")
        .split(',')
        .map(|s| s.parse().unwrap())
        .collect();
    let streams = Streams::load(&shards, WINDOW_S).unwrap();
    let parts = prepare(&streams, &SplitSpec::Xs { fold: fold.clone() }).unwrap();
    let windows = root.join(format!("windows-{fold}-w{WINDOW_S}.safetensors"));
    let (tx, ty) = write_windows(&windows, streams.classes.len(), &parts);
    println!(
        "{}: XS fold {fold}, {WINDOW_S} s windows, {} channels: {} train / {} validation / {} \
         test windows; {epochs} epochs, seeds {seeds:?}, {threads} threads",
        shards.display(),
        streams.channels(),
        parts[0].set.len(),
        parts[1].set.len(),
        parts[2].set.len()
    );
    println!(
        "| model | step ms (ours) | step ms (PyTorch) | ratio | test Macro-F1 (ours) | test Macro-F1 (PyTorch) | Δ points |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|");
    let seed_list = seeds
        .iter()
        .map(u64::to_string)
        .collect::<Vec<_>>()
        .join(",");
    for arch in archs {
        let cfg = ClosedSetConfig {
            arch,
            window_s: WINDOW_S,
            max_epochs: epochs,
            patience: epochs,
            ..ClosedSetConfig::default()
        };
        let ours_ms = our_step_ms(&cfg, &streams, &tx, &ty);
        let ours = if epochs > 0 {
            our_f1(&cfg, &streams, (&shards, &fold), &root, &seeds)
        } else {
            Vec::new()
        };
        let args = [
            windows.to_str().unwrap(),
            arch.name(),
            &epochs.to_string(),
            &seed_list,
            &threads.to_string(),
            &STEPS.to_string(),
        ];
        let Some(p) = peer::run("closed_set_peer.py", &args) else {
            println!(
                "| {} | {ours_ms:.1} | — | — | {ours:.1?} | — | — |",
                arch.title()
            );
            continue;
        };
        let peer_ms = p["step_ms"].as_f64().unwrap();
        let theirs: Vec<f64> = p["runs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| 100.0 * r["test_macro_f1"].as_f64().unwrap())
            .collect();
        let f1 = |v: &[f64]| {
            if v.is_empty() {
                return ("—".to_owned(), f64::NAN);
            }
            let (m, sd) = stats_mean_std(v);
            (format!("{m:.1} ± {sd:.1}"), m)
        };
        let ((o, om), (t, tm)) = (f1(&ours), f1(&theirs));
        println!(
            "| {} | {ours_ms:.1} | {peer_ms:.1} | {:.2}× | {o} | {t} | {:+.1} |",
            arch.title(),
            ours_ms / peer_ms,
            om - tm
        );
        println!(
            "<!-- {} per seed: ours {ours:.1?}, PyTorch {theirs:.1?} -->",
            arch.name()
        );
    }
}
