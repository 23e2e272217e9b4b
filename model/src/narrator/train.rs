//! Training stage 3 into a resumable run folder (the layout of [`crate::nn::run`]), plus:
//!
//! ```text
//! RUN/loss_curve.svg       caption loss per epoch
//! RUN/bertscore_curve.svg  validation BERTScore-F1 per epoch (the early-stopping criterion)
//! RUN/report.json          validation and test captioning scores of the kept weights
//! RUN/captions.jsonl       the test events' captions beside their references
//! ```
//!
//! The events are the narrated expert intervals of the split's parts (oracle segments:
//! the paper's captioning-given-the-interval setting; the joint objective with stage 2's
//! proposals builds on this loop). An epoch draws `events_per_epoch` training events by
//! seed and epoch; each step takes one of an event's expert paraphrases at random (the
//! paper's sampling), so every paraphrase is a target over the run. After each epoch a
//! fixed, evenly spread subset of the validation events is captioned greedily and scored;
//! the best epoch's weights are kept and training stops after `patience` epochs without
//! a better score.
//!
//! With [`TrainOptions::joint`], stage 2 trains in the same steps (see [`super::joint`]):
//! the loss adds the segmenter's terms on a batch of windows, the Q-Former reads the
//! segmenter's encoder, the log gains the detection loss and validation mAP, and the run
//! closes by writing `RUN/segmenter/`, the jointly trained segmenter's own run folder.

use super::align::{AlignHead, BankRetrieval, Batcher, CaptionBank, Pretraining, pretrain};
use super::classes::ClassMapper;
use super::config::{BridgeInit, NarratorConfig};
use super::departures;
use super::events::{CaptionEvent, caption_events, has_evidence, read_narrations, sensor_batch};
use super::joint::{JointOptions, JointRun, SEGMENTER, Stage2};
use super::memory::{MEMORY_FILE, Memory, Reading};
use super::model::Narrator;
use super::prompt;
use super::qformer::{Input, QFormer};
use super::retrieval::{candidate_pool, retrieval};
use super::score::{
    CaptionScores, Captioner, DRAFT_TOKENS, Recall, closed_set, prompts, score, spread,
};
use crate::lm::LanguageModel;
use crate::nn::adam::{Adam, AdamConfig};
use crate::nn::checkpoint::save_json;
use crate::nn::run::{EpochLine, log_bytes, named, open_log};
use crate::nn::{DeviceChoice, device};
use crate::segmenter::data::{Timeline, Timelines};
use crate::segmenter::model::{Batch, Segmenter};
use crate::segmenter::train::{self as seg_train, Parts, split_parts};
use crate::split::SplitSpec;
use crate::{Error, Result};
use narrated_dataset::rng::SplitMix64;
use narrated_dataset::{Progress, Taxonomy};
use narrated_eval::metrics::bertscore::BertScoreConfig;
use narrated_eval::text::TextEncoder;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Instant;
use tch::nn::VarStore;

/// Format tag of a narrator run's `config.json`.
pub const RUN_FORMAT: &str = "narrated.narrator-run/1";

/// What `narrated train narrator` was asked.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    /// Settings.
    pub config: NarratorConfig,
    /// A `narrated tokenize` folder.
    pub tokens: PathBuf,
    /// The export whose narrated intervals are the targets.
    pub shards: PathBuf,
    /// Split.
    pub split: SplitSpec,
    /// Positions to use (all when `None`).
    pub positions: Option<BTreeSet<String>>,
    /// The frozen LM (a llama-architecture GGUF file).
    pub lm: PathBuf,
    /// The sentence encoder of BERTScore (a MiniLM / BERT folder).
    pub text_model: PathBuf,
    /// Run folder.
    pub out: PathBuf,
    /// Continue the run in `out`.
    pub resume: bool,
    /// Device.
    pub device: DeviceChoice,
    /// Train stage 2 jointly (the paper's full objective).
    pub joint: Option<JointOptions>,
    /// Taxonomy classes held out (the held-out-classes protocol): their intervals are
    /// removed from the training and validation sessions — no caption, no stage-2
    /// target — and the test report adds held-out accuracy and Macro-F1.
    pub held_out: Vec<String>,
}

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
}

/// `RUN/train_state.json`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Epochs completed.
    pub epochs: usize,
    /// Adam steps taken.
    pub steps: u64,
    /// Best validation BERTScore-F1 so far.
    pub best: Option<f64>,
    /// Its epoch.
    pub best_epoch: usize,
    /// Epochs since.
    pub bad_epochs: usize,
}

impl TrainState {
    /// Records an epoch's validation score; `true` when it is the best so far (its
    /// weights are to be kept).
    fn record(&mut self, epoch: usize, score: f64) -> bool {
        if self.best.is_none_or(|b| score > b + 1e-9) {
            self.best = Some(score);
            self.best_epoch = epoch;
            self.bad_epochs = 0;
            true
        } else {
            self.bad_epochs += 1;
            false
        }
    }
}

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

/// The data of a run: timelines, the events of each part, the LM.
struct Data {
    timelines: Timelines,
    /// The export's taxonomy (`SHARDS/taxonomy.toml`; the shipped one where absent).
    taxonomy: Taxonomy,
    parts: [Vec<CaptionEvent>; 3],
    /// The split's sessions.
    split: Parts,
    positions: BTreeSet<String>,
    /// Classes held out of training and validation.
    held_out: Vec<String>,
}

fn load_data(opts: &TrainOptions) -> Result<Data> {
    let mut timelines = Timelines::load(&opts.tokens, Some(&opts.shards), opts.positions.as_ref())?;
    let parts = split_parts(&mut timelines, &opts.split)?;
    let taxonomy_file = opts.shards.join("taxonomy.toml");
    let taxonomy = if taxonomy_file.exists() {
        Taxonomy::load(&taxonomy_file)?
    } else {
        Taxonomy::default_v1()
    };
    hold_out(&mut timelines, &parts, &taxonomy, &opts.held_out)?;
    let narrations = read_narrations(&opts.shards)?;
    let cfg = &opts.config;
    let chunk_s = timelines.meta.chunk_s;
    let events = |which: &[usize]| -> Vec<CaptionEvent> {
        caption_events(&timelines.sessions, which, &narrations, &timelines.classes)
            .into_iter()
            .filter(|e| has_evidence(&timelines.sessions[e.session], e, chunk_s, cfg.max_chunks))
            .collect()
    };
    let parts_events = [
        events(&parts.train),
        events(&parts.validation),
        events(&parts.test),
    ];
    for (name, list) in [
        ("training", &parts_events[0]),
        ("validation", &parts_events[1]),
    ] {
        if list.is_empty() {
            return Err(Error::Invalid(format!(
                "split {}: no narrated {name} interval with sensor tokens; stage 3 learns \
                 from the narrations of the export's intervals",
                opts.split
            )));
        }
    }
    let positions = parts
        .train
        .iter()
        .flat_map(|&i| {
            timelines.sessions[i]
                .tracks
                .iter()
                .map(|t| t.position.clone())
        })
        .collect();
    Ok(Data {
        timelines,
        taxonomy,
        parts: parts_events,
        split: parts,
        positions,
        held_out: opts.held_out.clone(),
    })
}

/// Removes the intervals of the `held_out` classes from the training and validation
/// sessions (the release's held-out-classes split); the test sessions keep theirs.
fn hold_out(
    timelines: &mut Timelines,
    parts: &Parts,
    taxonomy: &Taxonomy,
    held_out: &[String],
) -> Result<()> {
    let mut ids = Vec::with_capacity(held_out.len());
    for key in held_out {
        if taxonomy.id_of(key).is_none() || key == &taxonomy.fallback().key {
            return Err(Error::Invalid(format!(
                "held-out class `{key}`: not a class of the taxonomy other than its fallback \
                 `{}` (classes: {})",
                taxonomy.fallback().key,
                taxonomy
                    .classes()
                    .iter()
                    .map(|c| c.key.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        ids.extend(timelines.classes.iter().position(|c| c == key));
    }
    for &s in parts.train.iter().chain(&parts.validation) {
        timelines.sessions[s]
            .events
            .retain(|e| e.class.is_none_or(|c| !ids.contains(&c)));
    }
    Ok(())
}

fn sha256_file(path: &Path) -> Result<String> {
    Ok(narrated_release::sha256_hex(&fs_err::read(path)?))
}

/// `RUN/config.json` of a run on `data` into `lm`.
fn run_config(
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
    })
}

/// What a resumed run may change: how long it trains and reports, and where its inputs
/// (the same content) now lie.
fn relax(saved: &mut RunConfig, new: &RunConfig) {
    saved.narrator.max_epochs = new.narrator.max_epochs;
    saved.narrator.patience = new.narrator.patience;
    saved.narrator.report_events = new.narrator.report_events;
    if saved.lm_sha256 == new.lm_sha256 {
        saved.lm.clone_from(&new.lm);
    }
    let moved = [
        (&mut saved.tokens, &new.tokens),
        (&mut saved.shards, &new.shards),
    ];
    crate::nn::inputs::follow_moves(&mut saved.inputs, &new.inputs, moved);
}

/// The closing captions: validation and test events (`report_events` of each when set),
/// scored; the test captions written to `captions.jsonl`.
fn close(
    captioner: &Captioner<'_>,
    memory: &Memory,
    encoder: &TextEncoder,
    data: &Data,
    out: &Path,
    n: usize,
    progress: &dyn Progress,
) -> Result<(CaptionScores, Option<CaptionScores>, BertScoreConfig)> {
    let (val_all, test_all) = (spread(&data.parts[1], n), spread(&data.parts[2], n));
    progress.start(
        "captioning validation and test events",
        Some((val_all.len() + test_all.len()) as u64),
    );
    let mapper = ClassMapper::new(&data.taxonomy, Some(encoder))?;
    let probe = super::probe::ProbeInput {
        timelines: &data.timelines.sessions,
        chunk_s: captioner.chunk_s,
        max_chunks: captioner.max_chunks,
        codebook: captioner.codebook,
    };
    let dependence = super::dependence::measure(captioner, &val_all)?;
    let val_captions = captioner.caption(&val_all, progress)?;
    let (mut validation, bertscore) = score(encoder, &val_all, &val_captions)?;
    validation.closed_set = closed_set(&mapper, &data.taxonomy, &val_all, &val_captions)?;
    let pool = candidate_pool(&data.parts[1]);
    validation.retrieval = retrieval(encoder, &pool, &val_all, &val_captions)?;
    validation.sensor_dependence = dependence;
    validation.token_probe = probe.score(&data.taxonomy, &data.parts[0], &val_all)?;
    nearest(
        memory,
        encoder,
        &mapper,
        data,
        (&val_all, &val_captions),
        &mut validation,
    )?;
    let test = if test_all.is_empty() {
        None
    } else {
        let captions = captioner.caption(&test_all, progress)?;
        write_captions(out, &data.timelines.sessions, &test_all, &captions)?;
        let mut scores = score(encoder, &test_all, &captions)?.0;
        scores.closed_set = closed_set(&mapper, &data.taxonomy, &test_all, &captions)?;
        let pool = candidate_pool(&data.parts[2]);
        scores.retrieval = retrieval(encoder, &pool, &test_all, &captions)?;
        scores.token_probe = probe.score(&data.taxonomy, &data.parts[0], &test_all)?;
        nearest(
            memory,
            encoder,
            &mapper,
            data,
            (&test_all, &captions),
            &mut scores,
        )?;
        if let Some(c) = scores
            .closed_set
            .as_mut()
            .filter(|_| !data.held_out.is_empty())
        {
            // Every test event of a held-out class, whatever `report_events` spread.
            let held: Vec<CaptionEvent> = data.parts[2]
                .iter()
                .filter(|e| e.class.as_ref().is_some_and(|k| data.held_out.contains(k)))
                .cloned()
                .collect();
            let captions = captioner.caption(&held, progress)?;
            c.held_out = Some(super::score::held_out(
                &mapper,
                &data.taxonomy,
                &held,
                &captions,
                &data.held_out,
            )?);
        }
        Some(scores)
    };
    progress.finish();
    Ok((validation, test, bertscore))
}

/// The nearest-neighbour captioner's scores on `events` into `scores`, with the model's
/// `captions`' departures from it.
fn nearest(
    memory: &Memory,
    encoder: &TextEncoder,
    mapper: &ClassMapper<'_>,
    data: &Data,
    (events, captions): (&[CaptionEvent], &[String]),
    scores: &mut CaptionScores,
) -> Result<()> {
    let near = memory.nearest(&data.timelines.sessions, events);
    let mut nearest = score(encoder, events, &near)?.0;
    nearest.closed_set = closed_set(mapper, &data.taxonomy, events, &near)?;
    scores.departures = Some(departures::measure(
        mapper,
        &data.taxonomy,
        events,
        captions,
        &near,
    )?);
    scores.nearest = Some(Box::new(nearest));
    Ok(())
}

/// The network of `run`, freshly initialised under `p` (a trained run loads its weights
/// into it).
#[must_use]
pub fn network(p: &tch::nn::Path<'_>, run: &RunConfig) -> Narrator {
    match &run.joint {
        None => Narrator {
            qformer: QFormer::new(
                p,
                &run.narrator,
                Input::Tokens {
                    codebook: run.codebook as i64,
                    positions: narrated_dataset::BodyPosition::ALL.len() as i64,
                },
                run.lm_width,
            ),
            segmenter: None,
            align: None,
        },
        Some(joint) => Narrator {
            qformer: QFormer::new(
                p,
                &run.narrator,
                Input::Memory {
                    width: joint.network.width.d_model,
                },
                run.lm_width,
            ),
            segmenter: Some(Segmenter::new(&(p / SEGMENTER), joint.network)),
            align: None,
        },
    }
}

/// Stage 2 of a joint run over `data`, when asked for.
fn stage2<'a>(
    opts: &TrainOptions,
    data: &'a Data,
    device: tch::Device,
) -> Result<Option<Stage2<'a>>> {
    let Some(joint) = &opts.joint else {
        return Ok(None);
    };
    let stage2 = Stage2::new(
        joint,
        &data.timelines,
        &data.split,
        &opts.tokens,
        &opts.shards,
        &opts.split,
        &opts.out,
        device,
    )?;
    if opts.config.max_chunks > stage2.batcher.grid.chunks {
        return Err(Error::Invalid(format!(
            "an event reads up to {} chunks, more than stage 2's window of {} chunks \
             (its time embedding): lower max_chunks or widen the segmenter's window",
            opts.config.max_chunks, stage2.batcher.grid.chunks
        )));
    }
    Ok(Some(stage2))
}

/// The run's network and optimizer: fresh (stage 2 from `--joint RUN`'s weights where
/// given) or, after an epoch, resumed.
fn build(
    opts: &TrainOptions,
    run: &RunConfig,
    state: &TrainState,
    lm: &LanguageModel,
    bank: Option<&CaptionBank>,
) -> Result<(VarStore, Narrator, Adam)> {
    let cfg = &opts.config;
    device::seed(cfg.seed);
    let mut vs = VarStore::new(lm.model.device());
    let mut narrator = network(&vs.root(), run);
    if cfg.bridge_init == BridgeInit::TokenRms {
        narrator.qformer.scale_bridge(lm.model.token_rms());
    }
    // After the network: its initial weights stay those of a run without the head.
    if let Some(bank) = bank {
        narrator.align = Some(AlignHead::new(
            &(vs.root() / "align"),
            cfg.width.d_model,
            bank.dim(),
        ));
    }
    if let (0, Some(from)) = (
        state.epochs,
        opts.joint.as_ref().and_then(|j| j.from.as_ref()),
    ) {
        crate::nn::run::load_under(&mut vs, &from.join("model.safetensors"), Some(SEGMENTER))?;
    }
    let mut adam = Adam::new(
        &vs,
        AdamConfig {
            lr: cfg.lr,
            weight_decay: cfg.weight_decay,
            ..AdamConfig::default()
        },
    );
    if state.epochs > 0 {
        crate::nn::run::resume(&opts.out, state.epochs, &mut vs, &mut adam, state.steps)?;
    }
    Ok((vs, narrator, adam))
}

/// Trains (or resumes) a narrator run.
pub fn train(opts: &TrainOptions, progress: &dyn Progress) -> Result<TrainReport> {
    let started = Instant::now();
    let cfg = &opts.config;
    cfg.recall.check().map_err(Error::Invalid)?;
    let device = opts.device.resolve()?;
    progress.start("loading tokens, narrations and the language model", None);
    let data = load_data(opts)?;
    let lm = LanguageModel::open(&opts.lm, device)?;
    let encoder = TextEncoder::load(&opts.text_model)
        .map_err(|e| Error::Invalid(format!("{}: {e}", opts.text_model.display())))?;
    progress.finish();
    let stage2 = stage2(opts, &data, device)?;
    let joint = match (&stage2, &opts.joint) {
        (Some(s), Some(j)) => Some(s.joint_run(j)?),
        _ => None,
    };
    let run = run_config(opts, &data, &lm, joint)?;
    let mut state: TrainState = crate::nn::run::open(&opts.out, opts.resume, &run, relax)?;
    let bank = (cfg.align.on())
        .then(|| CaptionBank::new(&encoder, &data.parts[0], device))
        .transpose()?;
    let (mut vs, narrator, mut adam) = build(opts, &run, &state, &lm, bank.as_ref())?;
    let mut log: Vec<EpochMetrics> = open_log(&opts.out.join("metrics.jsonl"), state.epochs)?;
    let memory = memory(&data, &run, &opts.out)?;
    let captioner = captioner(&narrator, &lm, &data, &run, &memory, device)?;
    let epoch_data = EpochData {
        lm: &lm,
        timelines: &data.timelines.sessions,
        events: &data.parts[0],
        prompts: TrainingPrompts::new(&lm, &data, cfg, &memory)?,
        end: captioner.end,
        run: &run,
        stage2: stage2.as_ref(),
        bank: bank.as_ref(),
        device,
    };
    let batch = event_batch(&data, &run, device);
    if let (Some(bank), 0) = (&bank, state.epochs) {
        align_first(&narrator, &vs, bank, &data, &batch, opts, progress)?;
    }
    let step_seconds = run_epochs(
        &Epochs {
            data: &epoch_data,
            captioner: &captioner,
            encoder: &encoder,
            val: spread(&data.parts[1], cfg.val_events),
            split: &data.split,
            out: &opts.out,
        },
        (&narrator, &vs, &mut adam),
        &mut state,
        &mut log,
        progress,
    )?;

    crate::nn::run::load_into(&mut vs, &opts.out.join("model.safetensors"))?;
    let segmenter = match (&stage2, &narrator.segmenter) {
        (Some(stage2), Some(model)) => Some(Box::new(close_segmenter(
            stage2,
            model,
            &vs,
            &data.split,
            (&state, &log),
            &opts.out,
            progress,
        )?)),
        _ => None,
    };
    let align = bank
        .as_ref()
        .map(|bank| align_report(&narrator, bank, &data, (&batch, cfg.batch), &encoder))
        .transpose()?;
    let (validation, test, bertscore) = close(
        &captioner,
        &memory,
        &encoder,
        &data,
        &opts.out,
        cfg.report_events,
        progress,
    )?;
    let report = TrainReport {
        epochs: state.epochs,
        best_epoch: state.best_epoch,
        best_val_bertscore: state.best.unwrap_or(0.0),
        validation,
        test,
        bertscore: Some(bertscore),
        segmenter,
        align,
        step_seconds,
        seconds: started.elapsed().as_secs_f64(),
    };
    save_json(&opts.out.join("report.json"), &report)?;
    Ok(report)
}

/// `RUN/segmenter/` of a joint run's kept weights, with stage 2's view of the run's
/// state (the kept epoch's validation mAP as its best).
fn close_segmenter(
    stage2: &Stage2<'_>,
    model: &Segmenter,
    vs: &VarStore,
    split: &Parts,
    (state, log): (&TrainState, &[EpochMetrics]),
    out: &Path,
    progress: &dyn Progress,
) -> Result<seg_train::TrainReport> {
    progress.start(
        "the jointly trained segmenter: threshold on validation, scores",
        None,
    );
    let seg_state = seg_train::TrainState {
        epochs: state.epochs,
        steps: state.steps,
        best_map: log
            .get(state.best_epoch.saturating_sub(1))
            .and_then(|m| m.val_map),
        best_epoch: state.best_epoch,
        bad_epochs: state.bad_epochs,
    };
    let report = stage2.write_run(model, vs, split, &seg_state, out);
    progress.finish();
    report
}

/// The training events' memory ([`super::memory`]), written to `RUN/memory.json`
/// (what `narrated narrate` recalls from).
fn memory(data: &Data, run: &RunConfig, out: &Path) -> Result<Memory> {
    let reading = Reading {
        codebook: run.codebook,
        chunk_s: run.chunk_s,
        max_chunks: run.narrator.max_chunks,
    };
    let memory = Memory::build(
        &data.timelines.sessions,
        &data.parts[0],
        reading,
        run.narrator.recall.length_weight,
    );
    memory.save(&out.join(MEMORY_FILE))?;
    Ok(memory)
}

/// The training events' prompts: with what each recalls from other participants and,
/// where recall dropout is on, without.
struct TrainingPrompts {
    recalled: Vec<prompt::Prompt>,
    /// The paper's prompt of each event; empty when no event's is ever drawn.
    bare: Vec<prompt::Prompt>,
    /// Share of the events given their bare prompt, drawn per event and epoch.
    dropout: f64,
}

impl TrainingPrompts {
    fn new(lm: &LanguageModel, data: &Data, cfg: &NarratorConfig, memory: &Memory) -> Result<Self> {
        let (sessions, events) = (&data.timelines.sessions, &data.parts[0]);
        let recalled = match cfg.recall.k {
            0 => Vec::new(),
            k => memory.recall(sessions, events, k, true),
        };
        let dropout = cfg.recall.dropout;
        Ok(Self {
            recalled: prompts(lm, cfg.prompt, sessions, events, &recalled)?,
            bare: if dropout > 0.0 {
                prompts(lm, cfg.prompt, sessions, events, &[])?
            } else {
                Vec::new()
            },
            dropout,
        })
    }

    /// The prompts of a batch's events, each bare with the dropout's probability.
    fn pick(&self, batch: &[usize], rng: &mut SplitMix64) -> Vec<prompt::Prompt> {
        batch
            .iter()
            .map(|&i| {
                if self.dropout > 0.0 && rng.chance(self.dropout) {
                    self.bare[i].clone()
                } else {
                    self.recalled[i].clone()
                }
            })
            .collect()
    }
}

/// The greedy captioner of a run's network.
fn captioner<'a>(
    narrator: &'a Narrator,
    lm: &'a LanguageModel,
    data: &'a Data,
    run: &RunConfig,
    memory: &'a Memory,
    device: tch::Device,
) -> Result<Captioner<'a>> {
    let cfg = &run.narrator;
    Ok(Captioner {
        narrator,
        lm,
        timelines: &data.timelines.sessions,
        chunk_s: run.chunk_s,
        max_chunks: cfg.max_chunks,
        codebook: run.codebook,
        max_tokens: cfg.max_caption_tokens,
        batch: cfg.batch,
        layout: cfg.prompt,
        end: prompt::end_id(&lm.tokenizer, cfg.caption_end)?,
        device,
        recall: (cfg.recall.k > 0).then_some(Recall {
            memory,
            k: cfg.recall.k,
        }),
        draft: DRAFT_TOKENS,
    })
}

/// The alignment head's retrieval of the validation and test events' captions, the
/// retrieved captions' classes mapped as generated ones are.
fn align_report(
    narrator: &Narrator,
    bank: &CaptionBank,
    data: &Data,
    (batch, size): (&Batcher<'_>, usize),
    encoder: &TextEncoder,
) -> Result<[Option<BankRetrieval>; 2]> {
    let mapper = ClassMapper::new(&data.taxonomy, Some(encoder))?;
    let mut out = [None, None];
    for (slot, events) in out.iter_mut().zip([&data.parts[1], &data.parts[2]]) {
        if events.is_empty() {
            continue;
        }
        let refs: Vec<&CaptionEvent> = events.iter().collect();
        let best = narrator.align_best(&refs, bank, batch, size);
        let mut r = BankRetrieval::of(bank, &refs, &best);
        let captions: Vec<String> = best.iter().map(|&k| bank.text(k).to_owned()).collect();
        r.closed_set = closed_set(&mapper, &data.taxonomy, events, &captions)?;
        *slot = Some(r);
    }
    Ok(out)
}

/// The sensor tokens of a run's events as a batch.
fn event_batch<'a>(
    data: &'a Data,
    run: &'a RunConfig,
    device: tch::Device,
) -> impl Fn(&[&CaptionEvent]) -> Batch + 'a {
    move |events| {
        sensor_batch(
            &data.timelines.sessions,
            events,
            run.chunk_s,
            run.narrator.max_chunks,
            run.codebook,
            device,
        )
    }
}

/// The alignment passes of a fresh run, before its first caption epoch, logged to
/// `RUN/align.jsonl`. A run stopped before that epoch's checkpoint runs them again from
/// the same seed.
fn align_first(
    narrator: &Narrator,
    vs: &VarStore,
    bank: &CaptionBank,
    data: &Data,
    batch: &Batcher<'_>,
    opts: &TrainOptions,
    progress: &dyn Progress,
) -> Result<()> {
    let cfg = &opts.config;
    if cfg.align.epochs == 0 {
        return Ok(());
    }
    let log = pretrain(
        narrator,
        vs,
        &Pretraining {
            train: &data.parts[0],
            validation: &data.parts[1],
            bank,
            batch,
            epochs: cfg.align.epochs,
            batch_size: cfg.align.batch,
            adam: AdamConfig {
                lr: cfg.lr,
                weight_decay: cfg.weight_decay,
                ..AdamConfig::default()
            },
            seed: cfg.seed,
        },
        progress,
    );
    narrated_dataset::write_atomic(opts.out.join("align.jsonl"), &log_bytes(&log)?)?;
    Ok(())
}

/// What the epochs read besides the network.
struct Epochs<'a> {
    data: &'a EpochData<'a>,
    captioner: &'a Captioner<'a>,
    encoder: &'a TextEncoder,
    /// The validation events captioned after every epoch.
    val: Vec<CaptionEvent>,
    split: &'a Parts,
    out: &'a Path,
}

/// Trains epochs until the limit or the patience is reached, saving each; returns the
/// mean seconds of a step.
fn run_epochs(
    e: &Epochs<'_>,
    (narrator, vs, adam): (&Narrator, &VarStore, &mut Adam),
    state: &mut TrainState,
    log: &mut Vec<EpochMetrics>,
    progress: &dyn Progress,
) -> Result<f64> {
    let cfg = &e.data.run.narrator;
    let mut step_time = (0.0, 0usize);
    progress.start("training narrator", Some(cfg.max_epochs as u64));
    progress.advance(state.epochs as u64);
    while state.epochs < cfg.max_epochs && state.bad_epochs < cfg.patience {
        let epoch = state.epochs + 1;
        let t0 = Instant::now();
        let out = run_epoch(narrator, adam, e.data, epoch)?;
        step_time.0 += t0.elapsed().as_secs_f64();
        step_time.1 += out.steps;
        let captions = e.captioner.caption(&e.val, &narrated_dataset::NoProgress)?;
        let (scores, _) = score(e.encoder, &e.val, &captions)?;
        let val_map = match (e.data.stage2, &narrator.segmenter) {
            (Some(stage2), Some(model)) => Some(stage2.validation_map(model, e.split)?),
            _ => None,
        };
        tracing::info!(
            epoch,
            loss = out.loss,
            val = scores.bertscore_f1,
            ?val_map,
            "narrator epoch"
        );
        if state.record(epoch, scores.bertscore_f1) {
            crate::nn::checkpoint::save_tensors(&e.out.join("model.safetensors"), &named(vs))?;
        }
        state.epochs = epoch;
        state.steps = adam.steps();
        log.push(EpochMetrics {
            epoch,
            loss: out.loss,
            val_bertscore: scores.bertscore_f1,
            val_exact: scores.exact,
            val_distinct: scores.distinct,
            semantic_tokens: out.semantic,
            events: out.steps * cfg.batch,
            detection_loss: out.detection,
            val_map,
            align_loss: out.align,
            seconds: t0.elapsed().as_secs_f64(),
        });
        save_epoch(e.out, vs, adam, state, log)?;
        progress.advance(1);
    }
    progress.finish();
    Ok(step_time.0 / step_time.1.max(1) as f64)
}

fn write_captions(
    out: &Path,
    timelines: &[Timeline],
    events: &[CaptionEvent],
    captions: &[String],
) -> Result<()> {
    let lines: Vec<CaptionLine> = events
        .iter()
        .zip(captions)
        .map(|(e, c)| {
            let tl = &timelines[e.session];
            let origin = tl.origin_ns as f64 * 1e-9;
            CaptionLine {
                session: tl.session.clone(),
                start: origin + e.start_s,
                end: origin + e.end_s,
                caption: c.clone(),
                references: e.references.clone(),
            }
        })
        .collect();
    narrated_dataset::write_atomic(out.join("captions.jsonl"), &log_bytes(&lines)?)?;
    Ok(())
}

/// What an epoch reads.
struct EpochData<'a> {
    lm: &'a LanguageModel,
    timelines: &'a [Timeline],
    events: &'a [CaptionEvent],
    prompts: TrainingPrompts,
    /// The id that ends every caption target.
    end: u32,
    run: &'a RunConfig,
    /// Stage 2's windows, where trained jointly.
    stage2: Option<&'a Stage2<'a>>,
    /// The training captions, where the alignment objective is on.
    bank: Option<&'a CaptionBank>,
    device: tch::Device,
}

/// What an epoch did.
struct EpochOut {
    /// Mean caption loss.
    loss: f64,
    /// Mean semantic tokens per event.
    semantic: f64,
    /// Stage 2's mean loss (joint runs).
    detection: Option<f64>,
    /// Mean alignment loss (runs with an alignment weight).
    align: Option<f64>,
    /// Steps taken.
    steps: usize,
}

/// This epoch's training events in order: a seeded shuffle, continued by further
/// shuffles past one pass, cut at `events_per_epoch`.
pub(super) fn epoch_order(n: usize, per_epoch: usize, rng: &mut SplitMix64) -> Vec<usize> {
    let shuffled = |rng: &mut SplitMix64| {
        let mut v: Vec<usize> = (0..n).collect();
        for i in (1..v.len()).rev() {
            v.swap(i, rng.below(i + 1));
        }
        v
    };
    let mut order = shuffled(rng);
    if per_epoch > 0 {
        while order.len() < per_epoch {
            order.extend(shuffled(rng));
        }
        order.truncate(per_epoch);
    }
    order
}

/// One epoch.
fn run_epoch(
    narrator: &Narrator,
    adam: &mut Adam,
    data: &EpochData<'_>,
    epoch: usize,
) -> Result<EpochOut> {
    let cfg = &data.run.narrator;
    device::seed(cfg.seed.wrapping_add(epoch as u64));
    let mut rng = SplitMix64::new(cfg.seed).fork(epoch as u64);
    let order = epoch_order(data.events.len(), cfg.events_per_epoch, &mut rng);
    let batches: Vec<&[usize]> = order.chunks(cfg.batch.max(1)).collect();
    let windows = data
        .stage2
        .map(|s| s.epoch_batches(cfg.seed, epoch, batches.len()));
    // Stage 2's augmentations draw from their own stream: the caption draws stay those
    // of a run without it.
    let mut aug_rng = SplitMix64::new(cfg.seed).fork(0xa06).fork(epoch as u64);
    // So do the recall dropout's.
    let mut drop_rng = SplitMix64::new(cfg.seed).fork(0xd20).fork(epoch as u64);
    let (mut total, mut semantic, mut detection, mut steps) = (0.0, 0.0, 0.0, 0usize);
    let mut aligned = 0.0;
    let align = data.bank.filter(|_| cfg.align.weight > 0.0);
    for (k, batch) in batches.iter().enumerate() {
        let events: Vec<&CaptionEvent> = batch.iter().map(|&i| &data.events[i]).collect();
        let sensors = sensor_batch(
            data.timelines,
            &events,
            data.run.chunk_s,
            cfg.max_chunks,
            data.run.codebook,
            data.device,
        );
        let prompts = data.prompts.pick(batch, &mut drop_rng);
        let captions = events
            .iter()
            .map(|e| {
                prompt::target(
                    &data.lm.tokenizer,
                    rng.pick(e.references.as_slice()).as_str(),
                    data.end,
                )
            })
            .collect::<Result<Vec<_>>>()?;
        let (caption_loss, m) = narrator.loss(&data.lm.model, &sensors, &prompts, &captions, true);
        total += f64::try_from(&caption_loss).unwrap_or(f64::NAN);
        let loss = match (data.stage2, &narrator.segmenter, &windows) {
            (Some(stage2), Some(model), Some(windows)) if k < windows.len() => {
                let (seg_loss, _) = stage2.loss(model, &windows[k], &mut aug_rng)?;
                detection += f64::try_from(&seg_loss).unwrap_or(f64::NAN);
                let weight = data.run.joint.as_ref().map_or(1.0, |j| j.caption_weight);
                seg_loss + caption_loss * weight
            }
            _ => caption_loss,
        };
        let loss = match align {
            Some(bank) => {
                let term = narrator.align_loss(&sensors, bank, &bank.positives(&events), true);
                aligned += f64::try_from(&term).unwrap_or(f64::NAN);
                loss + term * cfg.align.weight
            }
            None => loss,
        };
        adam.zero_grad();
        loss.backward();
        adam.step();
        semantic += m;
        steps += 1;
    }
    let n = steps.max(1) as f64;
    Ok(EpochOut {
        loss: total / n,
        semantic: semantic / n,
        detection: data.stage2.map(|_| detection / n),
        align: align.map(|_| aligned / n),
        steps,
    })
}

/// The epoch's checkpoint, log, curves and state (in the order of [`crate::nn::run`]).
fn save_epoch(
    out: &Path,
    vs: &VarStore,
    adam: &Adam,
    state: &TrainState,
    log: &[EpochMetrics],
) -> Result<()> {
    let curve = |title: &str, f: fn(&EpochMetrics) -> f64| {
        crate::plot::line_chart(
            title,
            "epoch",
            title,
            &[crate::plot::Series {
                label: title,
                colour: "#1f77b4",
                points: log.iter().map(|m| (m.epoch as f64, f(m))).collect(),
            }],
        )
        .into_bytes()
    };
    crate::nn::run::save_epoch(
        out,
        state.epochs,
        vs,
        adam,
        state,
        &[
            ("metrics.jsonl", log_bytes(log)?),
            ("loss_curve.svg", curve("caption loss", |m| m.loss)),
            (
                "bertscore_curve.svg",
                curve("validation BERTScore-F1", |m| m.val_bertscore),
            ),
        ],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn prompts(tag: u32, n: usize) -> Vec<prompt::Prompt> {
        (0..n)
            .map(|i| prompt::Prompt {
                before: vec![tag],
                after: vec![u32::try_from(i).unwrap()],
            })
            .collect()
    }

    fn picked(dropout: f64, seed: u64) -> Vec<prompt::Prompt> {
        let p = TrainingPrompts {
            recalled: prompts(1, 400),
            bare: prompts(0, 400),
            dropout,
        };
        let batch: Vec<usize> = (0..400).collect();
        p.pick(&batch, &mut SplitMix64::new(seed))
    }

    #[test]
    fn recall_dropout_gives_the_bare_prompt_to_its_share_of_the_events() {
        let bare = |v: &[prompt::Prompt]| v.iter().filter(|p| p.before == [0]).count();
        assert_eq!(bare(&picked(0.0, 3)), 0);
        assert_eq!(bare(&picked(1.0, 3)), 400);
        let half = picked(0.5, 3);
        assert!((160..240).contains(&bare(&half)), "{}", bare(&half));
        // Each event keeps its own prompt, and the draws are the seed's.
        assert!(
            half.iter()
                .enumerate()
                .all(|(i, p)| p.after == [u32::try_from(i).unwrap()])
        );
        assert_eq!(half, picked(0.5, 3));
        assert_ne!(half, picked(0.5, 4));
    }
}
