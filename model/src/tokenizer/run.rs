//! The tokenizer's run folder: its files, their formats, and the order they are written in
//! so that a run killed at any instant resumes from its last completed epoch (the layout
//! is drawn in [`super::train`]).

use super::config::TokenizerConfig;
use super::data::{Normalization, Source};
use super::train::{LossValues, TrainOptions};
use crate::nn::adam::Adam;
use crate::nn::checkpoint::{load_json, load_tensors, save_json, save_tensors};
use crate::split::SplitSpec;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use tch::{Tensor, nn::VarStore};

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

pub(super) fn open_log(path: &Path, epochs_done: usize) -> Result<Vec<EpochMetrics>> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let text = fs_err::read_to_string(path)?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let m: EpochMetrics = serde_json::from_str(line).map_err(|e| Error::Input {
            path: path.to_owned(),
            line: i + 1,
            message: e.to_string(),
        })?;
        // Lines past the last completed checkpoint belong to an epoch being redone.
        if m.epoch <= epochs_done {
            out.push(m);
        }
    }
    Ok(out)
}

pub(super) fn write_log(path: &Path, log: &[EpochMetrics]) -> Result<()> {
    let mut bytes = Vec::new();
    for m in log {
        serde_json::to_writer(&mut bytes, m).map_err(|e| Error::Invalid(e.to_string()))?;
        bytes.push(b'\n');
    }
    narrated_dataset::write_atomic(path, &bytes)?;
    Ok(())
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

/// Creates the run folder, or checks that the one there is this run, and returns its state.
pub(super) fn open_run(opts: &TrainOptions, run: &RunConfig) -> Result<TrainState> {
    fs_err::create_dir_all(&opts.out)?;
    let config_path = opts.out.join("config.json");
    let state_path = opts.out.join("train_state.json");
    let state = if state_path.exists() {
        if !opts.resume {
            return Err(Error::Invalid(format!(
                "{} holds a training run; pass --resume to continue it, or choose another --out",
                opts.out.display()
            )));
        }
        let mut saved: RunConfig = load_json(&config_path)?;
        // How long to train may change between invocations (a run can be extended).
        saved.tokenizer.max_epochs = run.tokenizer.max_epochs;
        saved.tokenizer.patience = run.tokenizer.patience;
        if &saved != run {
            return Err(Error::Invalid(format!(
                "{}: the run was started with other settings or data; resume needs the same \
                 (only --epochs and --patience may change)",
                config_path.display()
            )));
        }
        save_json(&config_path, run)?;
        load_json::<TrainState>(&state_path)?
    } else {
        save_json(&config_path, run)?;
        TrainState::default()
    };
    Ok(state)
}

/// Writes the epoch's checkpoint, log, curve and state (see the module docs for the order).
pub(super) fn save_epoch(
    out: &Path,
    vs: &VarStore,
    adam: &Adam,
    state: &TrainState,
    log: &[EpochMetrics],
) -> Result<()> {
    let epoch = state.epochs;
    // This epoch's weights and moments under new names, then the state that points
    // at them, then the previous epoch's files go: a kill at any instant leaves a
    // state whose checkpoint exists.
    let (weights, moments) = checkpoint_paths(out, epoch);
    save_tensors(&weights, &named(vs))?;
    save_tensors(&moments, &adam.state())?;
    write_log(&out.join("metrics.jsonl"), log)?;
    narrated_dataset::write_atomic(out.join("loss_curve.svg"), loss_curve(log).as_bytes())?;
    save_json(&out.join("train_state.json"), state)?;
    if epoch > 1 {
        let (w, m) = checkpoint_paths(out, epoch - 1);
        for old in [w, m] {
            if old.exists() {
                fs_err::remove_file(old)?;
            }
        }
    }
    Ok(())
}

/// The resume checkpoint of `epoch`: weights and Adam moments.
pub(super) fn checkpoint_paths(run: &Path, epoch: usize) -> (PathBuf, PathBuf) {
    (
        run.join(format!("last-{epoch:04}.safetensors")),
        run.join(format!("optimizer-{epoch:04}.safetensors")),
    )
}

pub(super) fn named(vs: &VarStore) -> Vec<(String, Tensor)> {
    let mut v: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

/// Copies saved weights into `vs`'s variables (same names and shapes).
pub fn load_into(vs: &mut VarStore, path: &Path) -> Result<()> {
    let saved: BTreeMap<String, Tensor> = load_tensors(path)?.into_iter().collect();
    for (name, mut var) in vs.variables() {
        let src = saved.get(&name).ok_or_else(|| Error::Model {
            path: path.to_owned(),
            message: format!("no tensor `{name}`"),
        })?;
        if src.size() != var.size() {
            return Err(Error::Model {
                path: path.to_owned(),
                message: format!(
                    "`{name}` has shape {:?}, the model {:?}",
                    src.size(),
                    var.size()
                ),
            });
        }
        tch::no_grad(|| var.copy_(src));
    }
    Ok(())
}
