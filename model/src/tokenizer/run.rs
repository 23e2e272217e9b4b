//! The tokenizer's run folder: its files, their formats, and the order they are written in
//! so that a run killed at any instant resumes from its last completed epoch (the layout
//! is drawn in [`super::train`]).

use super::config::TokenizerConfig;
use super::data::{Normalization, Source};
use super::train::{LossValues, TrainOptions};
use crate::Result;
use crate::nn::adam::Adam;
use crate::nn::run::EpochLine;
pub use crate::nn::run::load_into;
use crate::split::SplitSpec;
use serde::{Deserialize, Serialize};
use std::path::Path;
use tch::nn::VarStore;

/// Format tag of a run's `config.json`.
pub const RUN_FORMAT: &str = "narrated.tokenizer-run/1";

/// `RUN/config.json`: everything needed to rebuild the model and its inputs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunConfig {
    /// Always [`RUN_FORMAT`].
    pub format: String,
    /// Architecture and training settings.
    pub tokenizer: TokenizerConfig,
    /// Samples per chunk.
    pub chunk_len: usize,
    /// Sampling rate, Hz.
    pub rate_hz: f64,
    /// z-score statistics of the training split.
    pub normalization: Normalization,
    /// Where the data came from.
    pub source: Source,
    /// sha256 of the export's `index.json` (which lists every shard with its own digest),
    /// so that a reader can tell which export a run was trained on after folders move:
    /// empty for UEA data and in runs saved before it was recorded.
    #[serde(default)]
    pub shards_sha256: String,
    /// The split.
    pub split: SplitSpec,
    /// Chunks per part (train, validation, test).
    pub chunks: [usize; 3],
}

/// `RUN/train_state.json`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Epochs completed.
    pub epochs: usize,
    /// Adam steps taken.
    pub steps: u64,
    /// Best validation loss so far.
    pub best_val: Option<f64>,
    /// Its epoch (1-based).
    pub best_epoch: usize,
    /// Epochs since then (training stops at the patience).
    pub bad_epochs: usize,
    /// The learning rate of the next epoch (the configured rate until a plateau lowers
    /// it; absent in runs from before the schedule existed).
    #[serde(default)]
    pub lr: Option<f64>,
}

/// One line of `metrics.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochMetrics {
    /// 1-based epoch.
    pub epoch: usize,
    /// Mean training losses: total, time, stft, cwt, codebook, commit.
    pub train: LossValues,
    /// Validation losses.
    pub validation: LossValues,
    /// exp(entropy) of the training code use.
    pub perplexity: f64,
    /// Codes used this epoch.
    pub active_codes: usize,
    /// Codes restarted after this epoch.
    pub restarted_codes: usize,
    /// Learning rate the epoch trained with.
    #[serde(default)]
    pub lr: f64,
    /// Wall time of the epoch, s.
    pub seconds: f64,
}

impl EpochLine for EpochMetrics {
    fn epoch(&self) -> usize {
        self.epoch
    }
}

fn loss_curve(log: &[EpochMetrics]) -> String {
    let pick = |f: fn(&EpochMetrics) -> f64| log.iter().map(|m| (m.epoch as f64, f(m))).collect();
    crate::plot::line_chart(
        "tokenizer loss",
        "epoch",
        "loss",
        &[
            crate::plot::Series {
                label: "train",
                colour: "#1f77b4",
                points: pick(|m| m.train.total),
            },
            crate::plot::Series {
                label: "validation",
                colour: "#d62728",
                points: pick(|m| m.validation.total),
            },
        ],
    )
}

/// Creates the run folder, or checks that the one there is this run, and returns its state
/// (a resumed run may change how long it trains: epochs and patience).
pub(super) fn open_run(opts: &TrainOptions, run: &RunConfig) -> Result<TrainState> {
    crate::nn::run::open(&opts.out, opts.resume, run, |saved, new| {
        saved.tokenizer.max_epochs = new.tokenizer.max_epochs;
        saved.tokenizer.patience = new.tokenizer.patience;
        // A run saved before the digest was recorded is judged by its source path, as
        // it was; resuming it records the digest.
        if saved.shards_sha256.is_empty() {
            saved.shards_sha256.clone_from(&new.shards_sha256);
        }
    })
}

/// Writes the epoch's checkpoint, log, curve and state (in the order of [`crate::nn::run`]).
pub(super) fn save_epoch(
    out: &Path,
    vs: &VarStore,
    adam: &Adam,
    state: &TrainState,
    log: &[EpochMetrics],
) -> Result<()> {
    crate::nn::run::save_epoch(
        out,
        state.epochs,
        vs,
        adam,
        state,
        &[
            ("metrics.jsonl", crate::nn::run::log_bytes(log)?),
            ("loss_curve.svg", loss_curve(log).into_bytes()),
        ],
    )
}
