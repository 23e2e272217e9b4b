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

use super::classes::ClassMapper;
use super::config::NarratorConfig;
use super::events::{CaptionEvent, caption_events, has_evidence, read_narrations, sensor_batch};
use super::model::Narrator;
use super::prompt;
use super::qformer::QFormer;
use super::retrieval::{candidate_pool, retrieval};
use super::score::{CaptionScores, Captioner, closed_set, prompts, score, spread};
use crate::lm::LanguageModel;
use crate::nn::adam::{Adam, AdamConfig};
use crate::nn::checkpoint::save_json;
use crate::nn::run::{EpochLine, log_bytes, named, open_log};
use crate::nn::{DeviceChoice, device};
use crate::segmenter::data::{Timeline, Timelines};
use crate::segmenter::train::split_parts;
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
    positions: BTreeSet<String>,
}

fn load_data(opts: &TrainOptions) -> Result<Data> {
    let mut timelines = Timelines::load(&opts.tokens, Some(&opts.shards), opts.positions.as_ref())?;
    let parts = split_parts(&mut timelines, &opts.split)?;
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
    let taxonomy_file = opts.shards.join("taxonomy.toml");
    let taxonomy = if taxonomy_file.exists() {
        Taxonomy::load(&taxonomy_file)?
    } else {
        Taxonomy::default_v1()
    };
    Ok(Data {
        timelines,
        taxonomy,
        parts: parts_events,
        positions,
    })
}

fn sha256_file(path: &Path) -> Result<String> {
    Ok(narrated_release::sha256_hex(&fs_err::read(path)?))
}

/// `RUN/config.json` of a run on `data` into `lm`.
fn run_config(opts: &TrainOptions, data: &Data, lm: &LanguageModel) -> Result<RunConfig> {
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
    let val_captions = captioner.caption(&val_all, progress)?;
    let (mut validation, bertscore) = score(encoder, &val_all, &val_captions)?;
    validation.closed_set = closed_set(&mapper, &data.taxonomy, &val_all, &val_captions)?;
    let pool = candidate_pool(&data.parts[1]);
    validation.retrieval = retrieval(encoder, &pool, &val_all, &val_captions)?;
    let test = if test_all.is_empty() {
        None
    } else {
        let captions = captioner.caption(&test_all, progress)?;
        write_captions(out, &data.timelines.sessions, &test_all, &captions)?;
        let mut scores = score(encoder, &test_all, &captions)?.0;
        scores.closed_set = closed_set(&mapper, &data.taxonomy, &test_all, &captions)?;
        let pool = candidate_pool(&data.parts[2]);
        scores.retrieval = retrieval(encoder, &pool, &test_all, &captions)?;
        Some(scores)
    };
    progress.finish();
    Ok((validation, test, bertscore))
}

/// The network of `run`, freshly initialised under `p` (a trained run loads its weights
/// into it).
#[must_use]
pub fn network(p: &tch::nn::Path<'_>, run: &RunConfig) -> Narrator {
    Narrator {
        qformer: QFormer::new(
            p,
            &run.narrator,
            run.codebook as i64,
            narrated_dataset::BodyPosition::ALL.len() as i64,
            run.lm_width,
        ),
    }
}

/// Trains (or resumes) a narrator run.
pub fn train(opts: &TrainOptions, progress: &dyn Progress) -> Result<TrainReport> {
    let started = Instant::now();
    let cfg = &opts.config;
    let device = opts.device.resolve()?;
    progress.start("loading tokens, narrations and the language model", None);
    let data = load_data(opts)?;
    let lm = LanguageModel::open(&opts.lm, device)?;
    let encoder = TextEncoder::load(&opts.text_model)
        .map_err(|e| Error::Invalid(format!("{}: {e}", opts.text_model.display())))?;
    progress.finish();
    let run = run_config(opts, &data, &lm)?;
    let mut state: TrainState = crate::nn::run::open(&opts.out, opts.resume, &run, relax)?;
    device::seed(cfg.seed);
    let mut vs = VarStore::new(device);
    let narrator = network(&vs.root(), &run);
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
    let mut log: Vec<EpochMetrics> = open_log(&opts.out.join("metrics.jsonl"), state.epochs)?;
    let captioner = Captioner {
        narrator: &narrator,
        lm: &lm,
        timelines: &data.timelines.sessions,
        chunk_s: run.chunk_s,
        max_chunks: cfg.max_chunks,
        codebook: run.codebook,
        max_tokens: cfg.max_caption_tokens,
        batch: cfg.batch,
        layout: cfg.prompt,
        device,
    };
    let val = spread(&data.parts[1], cfg.val_events);
    let epoch_data = EpochData {
        lm: &lm,
        timelines: &data.timelines.sessions,
        events: &data.parts[0],
        prompts: prompts(&lm, cfg.prompt, &data.timelines.sessions, &data.parts[0])?,
        run: &run,
        device,
    };
    let mut step_time = (0.0, 0usize);
    progress.start("training narrator", Some(cfg.max_epochs as u64));
    progress.advance(state.epochs as u64);
    while state.epochs < cfg.max_epochs && state.bad_epochs < cfg.patience {
        let epoch = state.epochs + 1;
        let t0 = Instant::now();
        let (loss, semantic, steps) = run_epoch(&narrator, &mut adam, &epoch_data, epoch)?;
        step_time.0 += t0.elapsed().as_secs_f64();
        step_time.1 += steps;
        let captions = captioner.caption(&val, &narrated_dataset::NoProgress)?;
        let (scores, _) = score(&encoder, &val, &captions)?;
        tracing::info!(epoch, loss, val = scores.bertscore_f1, "narrator epoch");
        if state.record(epoch, scores.bertscore_f1) {
            crate::nn::checkpoint::save_tensors(&opts.out.join("model.safetensors"), &named(&vs))?;
        }
        state.epochs = epoch;
        state.steps = adam.steps();
        log.push(EpochMetrics {
            epoch,
            loss,
            val_bertscore: scores.bertscore_f1,
            val_exact: scores.exact,
            val_distinct: scores.distinct,
            semantic_tokens: semantic,
            events: steps * cfg.batch,
            seconds: t0.elapsed().as_secs_f64(),
        });
        save_epoch(&opts.out, &vs, &adam, &state, &log)?;
        progress.advance(1);
    }
    progress.finish();

    crate::nn::run::load_into(&mut vs, &opts.out.join("model.safetensors"))?;
    let (validation, test, bertscore) = close(
        &captioner,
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
        step_seconds: step_time.0 / step_time.1.max(1) as f64,
        seconds: started.elapsed().as_secs_f64(),
    };
    save_json(&opts.out.join("report.json"), &report)?;
    Ok(report)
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
    prompts: Vec<prompt::Prompt>,
    run: &'a RunConfig,
    device: tch::Device,
}

/// One epoch; returns the mean caption loss, the mean semantic tokens per event and the
/// steps taken.
fn run_epoch(
    narrator: &Narrator,
    adam: &mut Adam,
    data: &EpochData<'_>,
    epoch: usize,
) -> Result<(f64, f64, usize)> {
    let cfg = &data.run.narrator;
    device::seed(cfg.seed.wrapping_add(epoch as u64));
    let mut rng = SplitMix64::new(cfg.seed).fork(epoch as u64);
    let mut order: Vec<usize> = (0..data.events.len()).collect();
    for i in (1..order.len()).rev() {
        order.swap(i, rng.below(i + 1));
    }
    if cfg.events_per_epoch > 0 {
        // Past one pass, the next passes continue in new orders.
        while order.len() < cfg.events_per_epoch {
            let mut more: Vec<usize> = (0..data.events.len()).collect();
            for i in (1..more.len()).rev() {
                more.swap(i, rng.below(i + 1));
            }
            order.extend(more);
        }
        order.truncate(cfg.events_per_epoch);
    }
    let (mut total, mut semantic, mut steps) = (0.0, 0.0, 0usize);
    for batch in order.chunks(cfg.batch.max(1)) {
        let events: Vec<&CaptionEvent> = batch.iter().map(|&i| &data.events[i]).collect();
        let sensors = sensor_batch(
            data.timelines,
            &events,
            data.run.chunk_s,
            cfg.max_chunks,
            data.run.codebook,
            data.device,
        );
        let prompts: Vec<prompt::Prompt> = batch.iter().map(|&i| data.prompts[i].clone()).collect();
        let captions = events
            .iter()
            .map(|e| {
                prompt::target(
                    &data.lm.tokenizer,
                    rng.pick(e.references.as_slice()).as_str(),
                )
            })
            .collect::<Result<Vec<_>>>()?;
        let (loss, m) = narrator.loss(&data.lm.model, &sensors, &prompts, &captions, true);
        adam.zero_grad();
        loss.backward();
        adam.step();
        total += f64::try_from(&loss).unwrap_or(f64::NAN);
        semantic += m;
        steps += 1;
    }
    let n = steps.max(1) as f64;
    Ok((total / n, semantic / n, steps))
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
