//! A narrator run's records: `config.json`, `train_state.json`, `metrics.jsonl`,
//! `report.json` and `captions.jsonl`, and what a resumed run may change of its config.

use super::TrainOptions;
use super::data::Data;
use crate::Result;
use crate::lm::LanguageModel;
use crate::narrator::align::BankRetrieval;
use crate::narrator::config::NarratorConfig;
use crate::narrator::joint::JointRun;
use crate::narrator::score::CaptionScores;
use crate::nn::run::EpochLine;
use crate::segmenter::train::{self as seg_train};
use crate::split::SplitSpec;
use narrated_eval::metrics::bertscore::BertScoreConfig;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// Format tag of a narrator run's `config.json`.
pub const RUN_FORMAT: &str = "narrated.narrator-run/1";

/// `RUN/config.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunConfig {
    /// Always [`RUN_FORMAT`].
    pub format: String,
    /// Settings.
    pub narrator: NarratorConfig,
    /// The frozen LM's file.
    pub lm: PathBuf,
    /// Its sha256: the Q-Former is trained into this LM's embedding space and no other.
    pub lm_sha256: String,
    /// The LM's width.
    pub lm_width: i64,
    /// The tokens trained on.
    pub tokens: PathBuf,
    /// The tokenizer run they came from.
    pub tokenizer: PathBuf,
    /// Chunk duration of the tokens, s.
    pub chunk_s: f64,
    /// Codebook size of the tokens.
    pub codebook: usize,
    /// The export of the targets.
    pub shards: PathBuf,
    /// The tokens' and the export's content digests.
    pub inputs: crate::nn::inputs::Inputs,
    /// Split.
    pub split: SplitSpec,
    /// Positions trained on, by code.
    pub positions: BTreeSet<String>,
    /// Narrated events with evidence per part (train, validation, test).
    pub events: [usize; 3],
    /// Stage 2, where trained jointly.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint: Option<JointRun>,
    /// Classes held out of training and validation.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub held_out: Vec<String>,
    /// The closed-set view's taxonomy file and version, where not the export's
    /// ([`super::TrainOptions::taxonomy`]; `narrate` reads it by default).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub taxonomy: Option<TaxonomyUsed>,
}

/// The taxonomy file a run's closed-set view read, and its version.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TaxonomyUsed {
    /// The file as given.
    pub file: PathBuf,
    /// Its `version`.
    pub version: String,
}

pub use crate::nn::run::TrainState;

/// One line of `metrics.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochMetrics {
    /// 1-based epoch.
    pub epoch: usize,
    /// Mean caption loss (nats per caption token).
    pub loss: f64,
    /// Validation BERTScore-F1 of greedy captions.
    pub val_bertscore: f64,
    /// Validation captions equal to a reference.
    pub val_exact: f64,
    /// Distinct validation captions.
    pub val_distinct: usize,
    /// Mean semantic tokens per event (the LM prefix the Q-Former adds).
    pub semantic_tokens: f64,
    /// Events trained on.
    pub events: usize,
    /// Stage 2's mean loss (joint runs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detection_loss: Option<f64>,
    /// Stage 2's validation mAP (joint runs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub val_map: Option<f64>,
    /// Mean alignment loss beside the caption loss (runs with an alignment weight).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub align_loss: Option<f64>,
    /// Wall time, s.
    pub seconds: f64,
}

impl EpochLine for EpochMetrics {
    fn epoch(&self) -> usize {
        self.epoch
    }
}

/// `RUN/report.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainReport {
    /// Epochs run.
    pub epochs: usize,
    /// Epoch of the kept weights.
    pub best_epoch: usize,
    /// Their validation BERTScore-F1 (the subset of every epoch).
    pub best_val_bertscore: f64,
    /// The validation events (`report_events` of them, spread, when set) with the kept weights.
    pub validation: CaptionScores,
    /// The test events likewise, when the split has a test part.
    pub test: Option<CaptionScores>,
    /// What the BERTScore figures were computed with.
    pub bertscore: Option<BertScoreConfig>,
    /// The jointly trained stage 2's report (`RUN/segmenter/report.json`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub segmenter: Option<Box<seg_train::TrainReport>>,
    /// The kept weights' alignment head retrieving the validation and test events'
    /// captions from the training bank (runs with the alignment objective): what the
    /// Q-Former carries, read without the LM.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub align: Option<[Option<BankRetrieval>; 2]>,
    /// Mean seconds of a training step (forward and backward of a batch).
    pub step_seconds: f64,
    /// Seconds of this invocation.
    pub seconds: f64,
}

/// One line of `captions.jsonl` (the shape `narrated eval captions` reads as predictions,
/// with the references beside).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaptionLine {
    /// Session id.
    pub session: String,
    /// Start on the session clock, s.
    pub start: f64,
    /// End, s.
    pub end: f64,
    /// The greedy caption.
    pub caption: String,
    /// The expert narrations.
    pub references: Vec<String>,
}

pub(super) fn sha256_file(path: &Path) -> Result<String> {
    Ok(narrated_release::sha256_hex(&fs_err::read(path)?))
}

/// `RUN/config.json` of a run on `data` into `lm`.
pub(super) fn run_config(
    opts: &TrainOptions,
    data: &Data,
    lm: &LanguageModel,
    joint: Option<JointRun>,
) -> Result<RunConfig> {
    Ok(RunConfig {
        format: RUN_FORMAT.to_owned(),
        narrator: opts.config.clone(),
        lm: opts.lm.clone(),
        lm_sha256: sha256_file(&opts.lm)?,
        lm_width: lm.model.config.n_embd,
        tokens: opts.tokens.clone(),
        tokenizer: data.timelines.meta.run.clone(),
        chunk_s: data.timelines.meta.chunk_s,
        codebook: data.timelines.meta.codebook,
        shards: opts.shards.clone(),
        inputs: crate::nn::inputs::Inputs::of(&opts.tokens, &opts.shards)?,
        split: opts.split.clone(),
        positions: data.positions.clone(),
        events: data.parts.each_ref().map(Vec::len),
        joint,
        held_out: opts.held_out.clone(),
        taxonomy: opts.taxonomy.as_ref().map(|file| TaxonomyUsed {
            file: file.clone(),
            version: data.taxonomy.version().to_owned(),
        }),
    })
}

/// What a resumed run may change: how long it trains and reports, how it decodes and
/// which taxonomy its closed-set view reads (a finished run resumed with another is
/// closed again with it; in an unfinished one the epochs after the change are scored
/// with it), and where its inputs (the same content) now lie.
pub(super) fn relax(saved: &mut RunConfig, new: &RunConfig) {
    saved.taxonomy.clone_from(&new.taxonomy);
    saved.narrator.max_epochs = new.narrator.max_epochs;
    saved.narrator.patience = new.narrator.patience;
    saved.narrator.report_events = new.narrator.report_events;
    saved.narrator.decoding = new.narrator.decoding;
    if saved.lm_sha256 == new.lm_sha256 {
        saved.lm.clone_from(&new.lm);
    }
    let moved = [
        (&mut saved.tokens, &new.tokens),
        (&mut saved.shards, &new.shards),
    ];
    crate::nn::inputs::follow_moves(&mut saved.inputs, &new.inputs, moved);
}
