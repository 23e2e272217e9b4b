//! Training stage 2 into a resumable run folder (the layout of [`crate::nn::run`]), plus:
//!
//! ```text
//! RUN/loss_curve.svg   training loss per epoch
//! RUN/map_curve.svg    validation mAP per epoch (the early-stopping criterion)
//! RUN/report.json      the threshold chosen on validation; validation and test detection
//! ```
//!
//! An epoch is every training window at the training stride, in blocks of `block`
//! consecutive windows of one session (so the identity loss sees an event in several
//! windows), blocks shuffled by seed and epoch. After each epoch the whole validation
//! split is segmented with the inference pipeline at threshold 0 and scored
//! (class-agnostic mAP over tIoU 0.3, 0.5, 0.7); the best epoch's weights are kept and
//! training stops after `patience` epochs without a better one. The confidence
//! threshold of the output is then chosen on validation (max F1 at tIoU 0.5) and the test
//! split is scored with it.

use super::augment::Augment;
use super::config::SegmenterTrainConfig;
use super::data::{Batcher, Grid, Timeline, Timelines, Window, windows};
use super::eval::{Proposed, Scores, score_sessions};
use super::loss::set_loss;
use super::model::{Segmenter, SegmenterConfig};
use crate::nn::adam::Adam;
use crate::nn::checkpoint::{save_json, save_tensors};
use crate::nn::run::{EpochLine, log_bytes, named, open_log};
use crate::nn::{DeviceChoice, device};
use crate::plot::epoch_curve;
use crate::split::{self, SplitParts, SplitSpec};
use crate::{Error, Result};
use narrated_dataset::Progress;
use narrated_dataset::rng::SplitMix64;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::time::Instant;
use tch::nn::VarStore;

/// Format tag of a segmenter run's `config.json`.
pub const RUN_FORMAT: &str = "narrated.segmenter-run/1";

/// What `narrated train segmenter` was asked.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    /// Settings.
    pub config: SegmenterTrainConfig,
    /// A `narrated tokenize` folder.
    pub tokens: PathBuf,
    /// The export whose `intervals` are the targets.
    pub shards: PathBuf,
    /// Split.
    pub split: SplitSpec,
    /// Positions to use (all when `None`).
    pub positions: Option<BTreeSet<String>>,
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
    pub segmenter: SegmenterTrainConfig,
    /// The network's sizes.
    pub network: SegmenterConfig,
    /// The tokens trained on.
    pub tokens: PathBuf,
    /// The tokenizer run they came from (inputs must come from the same one).
    pub tokenizer: PathBuf,
    /// Chunk duration of the tokens, s.
    pub chunk_s: f64,
    /// The export of the targets.
    pub shards: PathBuf,
    /// The tokens' and the export's content digests (empty in runs saved before them).
    #[serde(default)]
    pub inputs: crate::nn::inputs::Inputs,
    /// Split.
    pub split: SplitSpec,
    /// Positions trained on, by code.
    pub positions: BTreeSet<String>,
    /// Sessions per part (train, validation, test).
    pub sessions: [usize; 3],
}

pub use crate::nn::run::TrainState;

/// One line of `metrics.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochMetrics {
    /// 1-based epoch.
    pub epoch: usize,
    /// Mean training loss (all terms, all layers).
    pub loss: f64,
    /// Its confidence, ℓ1, `GIoU`, identity, class and dense parts.
    pub parts: Vec<f64>,
    /// Validation mAP (tIoU 0.3, 0.5, 0.7) at threshold 0.
    pub val_map: f64,
    /// Validation Recall@0.5 at threshold 0.
    pub val_recall: f64,
    /// Windows trained on.
    pub windows: usize,
    /// Wall time, s.
    pub seconds: f64,
}

impl EpochLine for EpochMetrics {
    fn epoch(&self) -> usize {
        self.epoch
    }
}

/// Targets per training window: what the number of queries must exceed.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TargetsPerWindow {
    /// Mean.
    pub mean: f64,
    /// 99th percentile.
    pub p99: usize,
    /// Most.
    pub max: usize,
    /// Windows with more targets than queries.
    pub over_queries: usize,
}

/// `RUN/report.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainReport {
    /// Epochs run.
    pub epochs: usize,
    /// Epoch of the kept weights.
    pub best_epoch: usize,
    /// The early-stopping patience the run trained under, epochs
    /// ([`SegmenterTrainConfig::patience_for`]); 0 where the segmenter's own rule did not
    /// stop the run: a joint narrator run (stopped by the narrator's patience), and reports
    /// written before the field existed.
    #[serde(default)]
    pub patience: usize,
    /// Their validation mAP (threshold 0).
    pub best_val_map: f64,
    /// Output threshold, chosen on validation (max F1 at tIoU 0.5).
    pub threshold: f64,
    /// Where the threshold was chosen: always `validation`.
    pub threshold_from: String,
    /// Validation F1 at that threshold.
    pub val_f1: f64,
    /// Validation scores with the threshold.
    pub validation: Scores,
    /// Test scores with the threshold, when the split has a test part.
    pub test: Option<Scores>,
    /// The training data's targets per window.
    pub targets_per_window: TargetsPerWindow,
    /// The same weights under each post-processing (fusion on/off × identity-aware or
    /// plain NMS), each with its own threshold chosen on validation: what fusion and
    /// identity-aware NMS are worth on this run.
    #[serde(default)]
    pub postprocessing: Vec<PostVariant>,
    /// Seconds of this invocation.
    pub seconds: f64,
}

/// One post-processing variant of the closing report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PostVariant {
    /// Fragment fusion on.
    pub fuse: bool,
    /// Identity-aware NMS (off: plain temporal NMS).
    pub identity_nms: bool,
    /// The fusion's shared-span agreement (`InferenceConfig::fuse_agree`; 0: not asked).
    #[serde(default)]
    pub fuse_agree: f64,
    /// Its threshold, chosen on validation.
    pub threshold: f64,
    /// Validation scores.
    pub validation: Scores,
    /// Test scores.
    pub test: Option<Scores>,
}

/// The parts of a split, as session indices into the timelines, each with its positions.
pub struct Parts {
    /// Training sessions.
    pub train: Vec<usize>,
    /// Validation sessions.
    pub validation: Vec<usize>,
    /// Test sessions.
    pub test: Vec<usize>,
}

/// Whether a part of the split holds a (session, position).
type PartTest = fn(&SplitParts, &str, &str) -> bool;

/// Resolves `spec` over `timelines`, keeping in each session only the positions its part
/// may use (XSP holds positions out of training).
pub fn split_parts(timelines: &mut Timelines, spec: &SplitSpec) -> Result<Parts> {
    if matches!(spec, SplitSpec::Test { .. }) {
        return Err(Error::Invalid(
            "--split test=PATH is for UEA archives; the segmenter takes xs:fold=, xsp:fold= or none"
                .into(),
        ));
    }
    let parts = split::resolve(spec, &timelines.participants())?;
    let mut out = Parts {
        train: Vec::new(),
        validation: Vec::new(),
        test: Vec::new(),
    };
    for (i, tl) in timelines.sessions.iter_mut().enumerate() {
        let s = tl.session.clone();
        let (list, part): (&mut Vec<usize>, PartTest) = if parts.train.contains(&s) {
            (&mut out.train, SplitParts::trains)
        } else if parts.validation.contains(&s) {
            (&mut out.validation, SplitParts::validates)
        } else if parts.test.contains(&s) {
            (&mut out.test, SplitParts::tests)
        } else {
            continue;
        };
        tl.tracks.retain(|t| part(&parts, &s, &t.position));
        list.push(i);
    }
    Ok(out)
}

pub(crate) fn targets_per_window(wins: &[Window], queries: usize) -> TargetsPerWindow {
    let mut n: Vec<usize> = wins.iter().map(|w| w.targets.len()).collect();
    n.sort_unstable();
    if n.is_empty() {
        return TargetsPerWindow::default();
    }
    TargetsPerWindow {
        mean: n.iter().sum::<usize>() as f64 / n.len() as f64,
        p99: n[(n.len() * 99 / 100).min(n.len() - 1)],
        max: n[n.len() - 1],
        over_queries: n.iter().filter(|&&k| k > queries).count(),
    }
}

pub(crate) fn check_training_data(
    timelines: &[Timeline],
    parts: &Parts,
    spec: &SplitSpec,
) -> Result<()> {
    for (name, list) in [
        ("training", &parts.train),
        ("validation", &parts.validation),
    ] {
        if list.is_empty() {
            return Err(Error::Invalid(format!("split {spec}: no {name} session")));
        }
    }
    let bare: Vec<&str> = parts
        .train
        .iter()
        .chain(&parts.validation)
        .filter(|&&i| timelines[i].events.is_empty())
        .map(|&i| timelines[i].session.as_str())
        .collect();
    if !bare.is_empty() {
        return Err(Error::Invalid(format!(
            "sessions without intervals cannot train or validate the segmenter (they would \
             teach that nothing happens): {}; annotate them (or `annotations import`) and \
             export again",
            bare.join(", ")
        )));
    }
    Ok(())
}

pub(crate) fn histogram(timelines: &[Timeline], which: &[usize], codebook: usize) -> Vec<u64> {
    let mut h = vec![0u64; codebook];
    for &s in which {
        for t in &timelines[s].tracks {
            for tok in t.tokens.iter().flatten() {
                if let Some(c) = h.get_mut(usize::from(*tok)) {
                    *c += 1;
                }
            }
        }
    }
    h
}

/// The window grid and `RUN/config.json` of a run on `data`.
pub(crate) fn run_config(
    opts: &TrainOptions,
    data: &Timelines,
    parts: &Parts,
) -> Result<(Grid, RunConfig)> {
    let cfg = &opts.config;
    let grid = Grid::new(
        &cfg.windows,
        data.meta.chunk_s,
        &[cfg.train_stride_s, cfg.inference.stride_s],
    )?;
    let positions: BTreeSet<String> = parts
        .train
        .iter()
        .flat_map(|&i| data.sessions[i].tracks.iter().map(|t| t.position.clone()))
        .collect();
    let network = SegmenterConfig {
        codebook: data.meta.codebook as i64,
        positions: narrated_dataset::BodyPosition::ALL.len() as i64,
        chunks: grid.chunks as i64,
        width: cfg.width,
        encoder_layers: cfg.encoder_layers,
        decoder_layers: cfg.decoder_layers,
        queries: cfg.queries as i64,
        identity_dim: cfg.identity_dim as i64,
        dense: cfg.dense_head,
        refine: cfg.refine,
        classes: if cfg.class_head || cfg.dense_head {
            data.classes.len() as i64 + 1
        } else {
            0
        },
    };
    let run = RunConfig {
        format: RUN_FORMAT.to_owned(),
        segmenter: cfg.clone(),
        network,
        tokens: opts.tokens.clone(),
        tokenizer: data.meta.run.clone(),
        chunk_s: data.meta.chunk_s,
        shards: opts.shards.clone(),
        inputs: crate::nn::inputs::Inputs::of(&opts.tokens, &opts.shards)?,
        split: opts.split.clone(),
        positions,
        sessions: [parts.train.len(), parts.validation.len(), parts.test.len()],
    };
    Ok((grid, run))
}

/// What a resume may change: the epoch limit and patience (to train on), and the inputs'
/// paths where their content is the same (the data moved).
fn relax(saved: &mut RunConfig, new: &RunConfig) {
    saved.segmenter.max_epochs = new.segmenter.max_epochs;
    saved.segmenter.patience = new.segmenter.patience;
    saved.segmenter.patience_steps = new.segmenter.patience_steps;
    let moved = [
        (&mut saved.tokens, &new.tokens),
        (&mut saved.shards, &new.shards),
    ];
    crate::nn::inputs::follow_moves(&mut saved.inputs, &new.inputs, moved);
}

/// Trains (or resumes) a segmenter run.
pub fn train(opts: &TrainOptions, progress: &dyn Progress) -> Result<TrainReport> {
    let started = Instant::now();
    let cfg = &opts.config;
    let device = opts.device.resolve()?;
    progress.start("loading tokens and intervals", None);
    let mut data = Timelines::load(&opts.tokens, Some(&opts.shards), opts.positions.as_ref())?;
    let parts = split_parts(&mut data, &opts.split)?;
    progress.finish();
    check_training_data(&data.sessions, &parts, &opts.split)?;
    let (grid, run) = run_config(opts, &data, &parts)?;
    let network = run.network;
    let mut state: TrainState = crate::nn::run::open(&opts.out, opts.resume, &run, relax)?;
    device::seed(cfg.seed);
    let mut vs = VarStore::new(device);
    let model = Segmenter::new(&vs.root(), network);
    let mut adam = state.optimizer(&opts.out, &mut vs, cfg.lr, cfg.weight_decay)?;
    let mut log: Vec<EpochMetrics> = open_log(&opts.out.join("metrics.jsonl"), state.epochs)?;
    let train_windows = windows(
        &data.sessions,
        &parts.train,
        &cfg.windows,
        &grid,
        cfg.train_stride_s,
    );
    let batcher = Batcher {
        timelines: &data.sessions,
        grid,
        codebook: data.meta.codebook,
        classes: &data.classes,
        device,
    };
    let augment = Augment::new(
        cfg.augment.clone(),
        &histogram(&data.sessions, &parts.train, data.meta.codebook),
    );

    let patience = cfg.patience_for(train_windows.len());
    tracing::info!(patience, "early-stopping patience, epochs");
    progress.start("training segmenter", Some(cfg.max_epochs as u64));
    progress.advance(state.epochs as u64);
    while state.epochs < cfg.max_epochs && state.bad_epochs < patience {
        let epoch = state.epochs + 1;
        let t0 = Instant::now();
        let (loss, parts_sum) = run_epoch(
            &model,
            &mut adam,
            &batcher,
            &train_windows,
            &augment,
            cfg,
            epoch,
        )?;
        let val = score_sessions(&model, &batcher, cfg, &parts.validation, 0.0)?;
        let val_map = val.map;
        tracing::info!(epoch, loss, val_map, "segmenter epoch");
        if state.record(epoch, val_map) {
            save_tensors(&opts.out.join("model.safetensors"), &named(&vs))?;
        }
        state.epochs = epoch;
        state.steps = adam.steps();
        log.push(EpochMetrics {
            epoch,
            loss,
            parts: parts_sum.to_vec(),
            val_map,
            val_recall: val.recall_05,
            windows: train_windows.len(),
            seconds: t0.elapsed().as_secs_f64(),
        });
        save_epoch(&opts.out, &vs, &adam, &state, &log)?;
        progress.advance(1);
    }
    progress.finish();

    progress.start("choosing the threshold on validation, scoring", None);
    crate::nn::run::load_into(&mut vs, &opts.out.join("model.safetensors"))?;
    let mut report = close(&model, &batcher, cfg, &parts, &state)?;
    report.targets_per_window = targets_per_window(&train_windows, cfg.queries);
    report.patience = patience;
    report.seconds = started.elapsed().as_secs_f64();
    save_json(&opts.out.join("report.json"), &report)?;
    progress.finish();
    Ok(report)
}

/// The epoch's checkpoint, log, curves and state (in the order of [`crate::nn::run`]).
fn save_epoch(
    out: &std::path::Path,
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
            ("metrics.jsonl", log_bytes(log)?),
            (
                "loss_curve.svg",
                epoch_curve(log, "training loss", |m| m.loss).into_bytes(),
            ),
            (
                "map_curve.svg",
                epoch_curve(log, "validation mAP", |m| m.val_map).into_bytes(),
            ),
        ],
    )
}

/// The report of the kept weights: the threshold chosen on validation, the scores of
/// validation and test with it.
pub(crate) fn close(
    model: &Segmenter,
    batcher: &Batcher<'_>,
    cfg: &SegmenterTrainConfig,
    parts: &Parts,
    state: &TrainState,
) -> Result<TrainReport> {
    let validation = Proposed::new(model, batcher, cfg, &parts.validation)?;
    let test = Proposed::new(model, batcher, cfg, &parts.test)?;
    let (threshold, val_f1) = validation.threshold(cfg);
    Ok(TrainReport {
        epochs: state.epochs,
        best_epoch: state.best_epoch,
        patience: 0, // the segmenter's own trainer sets it
        best_val_map: state.best.unwrap_or(0.0),
        threshold,
        threshold_from: "validation".to_owned(),
        val_f1,
        validation: validation.scores(cfg, threshold),
        test: (!test.is_empty()).then(|| test.scores(cfg, threshold)),
        targets_per_window: TargetsPerWindow::default(),
        postprocessing: post_variants(cfg, &validation, &test),
        seconds: 0.0,
    })
}

/// The shared-span agreement of the post-processing variant that asks for it, when the
/// run's own fusion does not (and the variant without it when the run's does).
pub const AGREE_VARIANT: f64 = 0.5;

/// Every post-processing variant of the report on the same weights and proposals, each
/// with its own threshold chosen on validation.
fn post_variants(
    cfg: &SegmenterTrainConfig,
    validation: &Proposed<'_, '_>,
    test: &Proposed<'_, '_>,
) -> Vec<PostVariant> {
    let agree = cfg.inference.fuse_agree;
    // The last: the fusion with the other shared-span setting, on the same weights.
    let other = if agree > 0.0 { 0.0 } else { AGREE_VARIANT };
    let variants = [
        (true, true, agree),
        (true, false, agree),
        (false, true, agree),
        (false, false, agree),
        (true, true, other),
    ];
    variants
        .into_iter()
        .map(|(fuse, identity_nms, fuse_agree)| {
            let mut c = cfg.clone();
            c.inference.fuse = fuse;
            c.inference.identity_nms = identity_nms;
            c.inference.fuse_agree = fuse_agree;
            let (threshold, _) = validation.threshold(&c);
            PostVariant {
                fuse,
                identity_nms,
                fuse_agree,
                threshold,
                validation: validation.scores(&c, threshold),
                test: (!test.is_empty()).then(|| test.scores(&c, threshold)),
            }
        })
        .collect()
}

/// One epoch; returns the mean loss and its confidence, ℓ1, `GIoU`, identity, class and
/// dense parts.
fn run_epoch(
    model: &Segmenter,
    adam: &mut Adam,
    batcher: &Batcher<'_>,
    train: &[Window],
    augment: &Augment,
    cfg: &SegmenterTrainConfig,
    epoch: usize,
) -> Result<(f64, [f64; 6])> {
    device::seed(cfg.seed.wrapping_add(epoch as u64));
    let mut rng = SplitMix64::new(cfg.seed).fork(epoch as u64);
    let flat = shuffled(train, cfg.block, &mut rng);
    let (mut total, mut parts, mut n) = (0.0, [0.0; 6], 0usize);
    let mut aug_rng = rng.fork(1);
    for batch in flat.chunks(cfg.batch.max(1)) {
        let (loss, values) = batch_loss(model, batcher, batch, augment, &mut aug_rng, cfg)?;
        adam.zero_grad();
        loss.backward();
        adam.step();
        let k = batch.len() as f64;
        total += f64::try_from(&loss).unwrap_or(f64::NAN) * k;
        for (acc, v) in parts.iter_mut().zip(values) {
            *acc += v * k;
        }
        n += batch.len();
    }
    let n = n.max(1) as f64;
    Ok((total / n, parts.map(|p| p / n)))
}

/// `windows` in blocks of up to `block` consecutive windows of one session, the blocks
/// shuffled by `rng` (an epoch's order).
pub(crate) fn shuffled<'w>(
    windows: &'w [Window],
    block: usize,
    rng: &mut SplitMix64,
) -> Vec<&'w Window> {
    let mut blocks: Vec<Vec<&Window>> = Vec::new();
    for w in windows {
        match blocks.last_mut() {
            Some(b) if b.len() < block.max(1) && b[0].session == w.session => b.push(w),
            _ => blocks.push(vec![w]),
        }
    }
    for i in (1..blocks.len()).rev() {
        blocks.swap(i, rng.below(i + 1));
    }
    blocks.into_iter().flatten().collect()
}

/// Stage 2's training loss of one batch of windows (augmented when the configuration
/// says so, from `rng`), and its confidence, ℓ1, `GIoU`, identity, class and dense parts.
pub(crate) fn batch_loss(
    model: &Segmenter,
    batcher: &Batcher<'_>,
    batch: &[&Window],
    augment: &Augment,
    rng: &mut SplitMix64,
    cfg: &SegmenterTrainConfig,
) -> Result<(tch::Tensor, [f64; 6])> {
    let aug = (!augment.config.is_off()).then_some((augment, rng));
    let b = batcher.batch(batch, aug);
    let targets: Vec<_> = batch.iter().map(|w| w.targets.clone()).collect();
    let sessions: Vec<usize> = batch.iter().map(|w| w.session).collect();
    let (heads, dense) = model.forward_dense(&b, true);
    let mut loss = set_loss(&heads, &targets, Some(&sessions), &cfg.matching, &cfg.loss)?;
    let mut dense_value = 0.0;
    if let Some(logits) = dense {
        let term = super::loss::dense_loss(&logits, &targets, &b.padding)?;
        dense_value = f64::try_from(&term).unwrap_or(f64::NAN);
        loss.total += term * cfg.loss.dense;
    }
    Ok((
        loss.total,
        [
            loss.confidence,
            loss.l1,
            loss.giou,
            loss.identity,
            loss.class,
            dense_value,
        ],
    ))
}
