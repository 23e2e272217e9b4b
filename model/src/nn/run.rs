//! The resumable run folder every trainer writes (stage 1's tokenizer, stage 2's
//! segmenter), so that a run killed at any instant resumes from its last completed epoch:
//!
//! ```text
//! RUN/config.json                 what the run is: settings, data, split (checked on resume)
//! RUN/model.safetensors           the best weights so far (by the validation criterion)
//! RUN/last-NNNN.safetensors       the last epoch's weights ┐ resume
//! RUN/optimizer-NNNN.safetensors  Adam's moments           │ (`--resume`)
//! RUN/train_state.json            epoch, steps, best, ...  ┘
//! RUN/metrics.jsonl               one line per completed epoch
//! ```
//!
//! Each file is replaced atomically; an epoch's checkpoint is written under new names
//! before the state that points at it, and the previous epoch's files go only after, so
//! the state on disk always names a checkpoint that exists. Log lines past the state's
//! epoch (an epoch that was being written when the run died) are dropped on resume.

use crate::nn::adam::{Adam, AdamConfig};
use crate::nn::checkpoint::{load_json, load_tensors, save_json, save_tensors};
use crate::{Error, Result};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use tch::{Tensor, nn::VarStore};

/// A line of `metrics.jsonl`: it knows its (1-based) epoch.
pub trait EpochLine: Serialize + DeserializeOwned {
    /// The epoch this line reports.
    fn epoch(&self) -> usize;
}

/// `RUN/train_state.json` of a trainer that keeps the epoch of the highest validation
/// measure (the segmenter's mAP, a closed-set network's or the token baseline's window
/// Macro-F1, the narrator's BERTScore): where the run is, and early stopping's count. The
/// tokenizer, which keeps the lowest validation loss and carries a learning-rate schedule,
/// has its own.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Epochs completed.
    pub epochs: usize,
    /// Adam steps taken.
    pub steps: u64,
    /// The best validation measure so far (`best_map` in the segmenter's and the
    /// baselines' runs written before the state was shared, read as this).
    #[serde(alias = "best_map")]
    pub best: Option<f64>,
    /// Its epoch (1-based).
    pub best_epoch: usize,
    /// Epochs since then (training stops at the patience).
    pub bad_epochs: usize,
}

impl TrainState {
    /// Records `epoch`'s validation measure; `true` when it beats the best so far (by more
    /// than a rounding error), i.e. when the epoch's weights are the ones to keep.
    pub fn record(&mut self, epoch: usize, measure: f64) -> bool {
        if self.best.is_none_or(|b| measure > b + 1e-9) {
            self.best = Some(measure);
            self.best_epoch = epoch;
            self.bad_epochs = 0;
            true
        } else {
            self.bad_epochs += 1;
            false
        }
    }

    /// The optimizer the run trains with: Adam over `vs` at `lr` and `weight_decay` (its
    /// other settings at their defaults). When the run has completed epochs, `vs` and
    /// Adam's moments are restored from the last one's checkpoint in `out`, so the next
    /// step continues the run exactly where it stopped.
    pub fn optimizer(
        &self,
        out: &Path,
        vs: &mut VarStore,
        lr: f64,
        weight_decay: f64,
    ) -> Result<Adam> {
        let mut adam = Adam::new(
            vs,
            AdamConfig {
                lr,
                weight_decay,
                ..AdamConfig::default()
            },
        );
        if self.epochs > 0 {
            resume(out, self.epochs, vs, &mut adam, self.steps)?;
        }
        Ok(adam)
    }
}

/// Early stopping's patience in epochs: `patience` epochs without a better validation
/// measure, and never fewer than it takes to make `patience_steps` optimizer steps at
/// `steps_per_epoch`.
///
/// **Why a floor in steps.** A patience in epochs means as many updates as an epoch has
/// batches, which the data decide: 10 epochs of the 22-participant, 4-minute simulated set
/// are 300 segmenter steps, 10 of UCI HAPT 1 320. On the simulated set two of six runs
/// stopped under 10 epochs at ≈ 1 000 steps, in a climb that went on for ≈ 3 500
/// (validation mAP 41 → 71 when resumed; `docs/notes/experiments.md`); a floor keeps the
/// paper's 10 epochs where epochs are long and stops no sooner than the floor where they
/// are short. A patience only ever adds epochs to a run, and the kept epoch is the best
/// validation one, so a longer patience never lowers the validation figure; it costs time.
#[must_use]
pub fn patience_epochs(patience: usize, patience_steps: usize, steps_per_epoch: usize) -> usize {
    patience.max(patience_steps.div_ceil(steps_per_epoch.max(1)))
}

/// Creates the run folder with `config`, or, with `resume`, checks that the folder's
/// config is this one — after `relax` has copied onto the saved config the settings a
/// resumed run may change (how long to train) — and returns the saved state.
pub fn open<C, S>(out: &Path, resume: bool, config: &C, relax: impl Fn(&mut C, &C)) -> Result<S>
where
    C: Serialize + DeserializeOwned + PartialEq,
    S: Default + DeserializeOwned,
{
    fs_err::create_dir_all(out)?;
    let config_path = out.join("config.json");
    let state_path = out.join("train_state.json");
    if !state_path.exists() {
        save_json(&config_path, config)?;
        return Ok(S::default());
    }
    if !resume {
        return Err(Error::Invalid(format!(
            "{} holds a training run; pass --resume to continue it, or choose another --out",
            out.display()
        )));
    }
    let mut saved: C = load_json(&config_path)?;
    relax(&mut saved, config);
    if &saved != config {
        return Err(Error::Invalid(format!(
            "{}: the run was started with other settings or data; resume needs the same \
             (only how long it trains may change)",
            config_path.display()
        )));
    }
    save_json(&config_path, config)?;
    load_json(&state_path)
}

/// A finished run's `config.json` (whose `format` must be `format`) and `report.json`
/// (written when training ends; `command` is how to finish it).
pub fn load_finished<C, R>(
    run_dir: &Path,
    format: &str,
    format_of: fn(&C) -> &str,
    command: &str,
) -> Result<(C, R)>
where
    C: DeserializeOwned,
    R: DeserializeOwned,
{
    let config = run_dir.join("config.json");
    let run: C = load_json(&config)?;
    if format_of(&run) != format {
        return Err(Error::Model {
            path: config,
            message: format!("format `{}` is not {format}", format_of(&run)),
        });
    }
    let report_path = run_dir.join("report.json");
    if !report_path.exists() {
        return Err(Error::Model {
            path: report_path,
            message: format!(
                "missing: the run has not finished training (resume it with `{command} --resume`)"
            ),
        });
    }
    Ok((run, load_json(&report_path)?))
}

/// The completed epochs' lines of `metrics.jsonl` (none when the file is absent).
pub fn open_log<T: EpochLine>(path: &Path, epochs_done: usize) -> Result<Vec<T>> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let text = fs_err::read_to_string(path)?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let m: T = serde_json::from_str(line).map_err(|e| Error::Input {
            path: path.to_owned(),
            line: i + 1,
            message: e.to_string(),
        })?;
        if m.epoch() <= epochs_done {
            out.push(m);
        }
    }
    Ok(out)
}

/// `log` as the bytes of `metrics.jsonl`.
pub fn log_bytes<T: Serialize>(log: &[T]) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    for m in log {
        serde_json::to_writer(&mut bytes, m).map_err(|e| Error::Invalid(e.to_string()))?;
        bytes.push(b'\n');
    }
    Ok(bytes)
}

/// The resume checkpoint of `epoch`: weights and Adam moments.
#[must_use]
pub fn checkpoint_paths(run: &Path, epoch: usize) -> (PathBuf, PathBuf) {
    (
        run.join(format!("last-{epoch:04}.safetensors")),
        run.join(format!("optimizer-{epoch:04}.safetensors")),
    )
}

/// Writes the checkpoint of `epoch` (weights, moments), then `extra` files (the log, its
/// curves), then the state, then removes the previous epoch's checkpoint.
pub fn save_epoch<S: Serialize>(
    out: &Path,
    epoch: usize,
    vs: &VarStore,
    adam: &Adam,
    state: &S,
    extra: &[(&str, Vec<u8>)],
) -> Result<()> {
    let (weights, moments) = checkpoint_paths(out, epoch);
    save_tensors(&weights, &named(vs))?;
    save_tensors(&moments, &adam.state())?;
    for (name, bytes) in extra {
        narrated_dataset::write_atomic(out.join(name), bytes)?;
    }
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

/// Restores the checkpoint of `epoch` into `vs` and `adam` (`steps`: Adam's step count).
pub fn resume(
    out: &Path,
    epoch: usize,
    vs: &mut VarStore,
    adam: &mut Adam,
    steps: u64,
) -> Result<()> {
    let (weights, moments) = checkpoint_paths(out, epoch);
    load_into(vs, &weights)?;
    adam.load_state(&load_tensors(&moments)?, steps)
}

/// `vs`'s variables by name, sorted (what a weights file holds).
#[must_use]
pub fn named(vs: &VarStore) -> Vec<(String, Tensor)> {
    let mut v: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

/// `vs`'s variables under `prefix` (a path such as `segmenter`), named as if `prefix`
/// were the root, sorted: one module's weights file cut out of a larger model's.
#[must_use]
pub fn named_under(vs: &VarStore, prefix: &str) -> Vec<(String, Tensor)> {
    let dotted = format!("{prefix}.");
    let mut v: Vec<(String, Tensor)> = vs
        .variables()
        .into_iter()
        .filter_map(|(n, t)| n.strip_prefix(&dotted).map(|n| (n.to_owned(), t)))
        .collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

/// Copies saved weights into `vs`'s variables (same names and shapes).
pub fn load_into(vs: &mut VarStore, path: &Path) -> Result<()> {
    load_under(vs, path, None)
}

/// Copies saved weights into `vs`'s variables; with `prefix`, only into those under it,
/// from a file whose names are relative to it (what [`named_under`] wrote).
pub fn load_under(vs: &mut VarStore, path: &Path, prefix: Option<&str>) -> Result<()> {
    let saved: BTreeMap<String, Tensor> = load_tensors(path)?.into_iter().collect();
    let dotted = prefix.map(|p| format!("{p}."));
    for (full, mut var) in vs.variables() {
        let name = match &dotted {
            None => full,
            Some(d) => match full.strip_prefix(d.as_str()) {
                Some(n) => n.to_owned(),
                None => continue,
            },
        };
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

#[cfg(test)]
mod tests {
    use super::{TrainState, patience_epochs};

    #[test]
    fn the_state_keeps_the_highest_measure_and_counts_the_epochs_since() {
        let mut state = TrainState::default();
        assert!(state.record(1, 0.5), "the first epoch is the best so far");
        assert!(!state.record(2, 0.5), "a tie is not an improvement");
        assert!(!state.record(3, 0.4));
        assert_eq!((state.best_epoch, state.bad_epochs), (1, 2));
        assert!(state.record(4, 0.6));
        assert_eq!(
            (state.best, state.best_epoch, state.bad_epochs),
            (Some(0.6), 4, 0)
        );
    }

    #[test]
    fn a_state_written_as_best_map_resumes() {
        // The segmenter's and the baselines' runs before the state was shared.
        let old = r#"{"epochs":7,"steps":210,"best_map":0.71,"best_epoch":5,"bad_epochs":2}"#;
        let state: TrainState = serde_json::from_str(old).unwrap();
        assert_eq!(
            state,
            TrainState {
                epochs: 7,
                steps: 210,
                best: Some(0.71),
                best_epoch: 5,
                bad_epochs: 2
            }
        );
    }

    #[test]
    fn patience_is_the_longer_of_its_epochs_and_its_steps() {
        // The simulated set's 30 steps an epoch: 900 steps are 30 epochs.
        assert_eq!(patience_epochs(10, 900, 30), 30);
        // UCI HAPT's 132: the 10 epochs (1 320 steps) are already past the floor.
        assert_eq!(patience_epochs(10, 900, 132), 10);
        // A part of an epoch counts as one; no floor, or no steps, leaves the epochs.
        assert_eq!(patience_epochs(10, 900, 29), 32);
        assert_eq!(patience_epochs(10, 0, 30), 10);
        assert_eq!(patience_epochs(3, 900, 0), 900);
    }
}
