//! The conventional segmentation baseline stage 2 must beat: a classifier on 2 s windows
//! of the same tokens. Each chunk slot of a session is classified from the tokens of every
//! present position at that slot (token + body-position embeddings, mean over positions,
//! a two-layer MLP) into background, one of the taxonomy classes of the intervals, or
//! "interval without a class"; consecutive slots of one class are merged into an interval
//! scored by the mean probability of that class over the run. A slot's label is the class
//! of the interval covering most of it, background when none covers half.
//!
//! It trains as the closed-set window classifiers of the benchmark do — Adam lr 1e-3,
//! weight decay 1e-4, early stopping on the validation slots' Macro-F1 — with the
//! segmenter's patience (10 epochs and at least 900 optimizer steps,
//! [`crate::nn::run::patience_epochs`]: 100 epochs of 9 steps on the 22-participant set)
//! and at most 1 000 epochs (an epoch is ≈ 0.05 s there); then the output threshold is
//! chosen on validation (max F1 at tIoU 0.5), into a run folder of [`crate::nn::run`],
//! and it is scored with the segmenter's class-agnostic detection measures. Both models
//! stop under one rule, so neither is compared under-trained: under 10 epochs and at most
//! 100, the baseline was still improving on every cell of the 22-participant set (best
//! epochs 97–99 when resumed with a patience of 30).
//!
//! **Why the classifier's own measure, not validation mAP.** The merged timeline's mAP
//! is not monotone in how well the classifier has learned: an untrained classifier says
//! one class over long runs, which merge into long intervals, and as it learns it first
//! fragments them (on the 22-participant set, fold P01, seed 0: validation mAP 28.4 after
//! epoch 1, 14.7 after epoch 5, 54.8 after epoch 46). Early stopping on that mAP with a
//! short patience kept the epoch-1 weights of a classifier that had not learned (test mAP
//! 24.1 against 54.2 after 50 epochs), which made the baseline a straw man. Window
//! Macro-F1 rises as the classifier learns, and is how a conventional pipeline trains its
//! window classifier before merging (`docs/notes/experiments.md`).

use crate::nn::adam::Adam;
use crate::nn::checkpoint::{save_json, save_tensors};
use crate::nn::run::{EpochLine, TrainState as BaselineState, log_bytes, named, open_log};
use crate::nn::{DeviceChoice, device};
use crate::segmenter::data::{Batcher, Grid, Timeline, Timelines, Window};
use crate::segmenter::eval::{Scores, gt_classes, gt_events, scores};
use crate::segmenter::infer::choose_threshold;
use crate::segmenter::train::{Parts, split_parts};
use crate::split::SplitSpec;
use crate::{Error, Result};
use narrated_dataset::Progress;
use narrated_dataset::rng::SplitMix64;
use narrated_eval::metrics::detection::{GtEvent, PredEvent};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use tch::nn::{self, Module, VarStore};
use tch::{Kind, Reduction, Tensor};

/// Format tag of the baseline's `config.json`.
/// Version 2 selects epochs by validation Macro-F1; version-1 runs (selected by
/// validation mAP) are not resumed as version 2.
pub const RUN_FORMAT: &str = "narrated.sliding-window-run/2";

/// The baseline's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SlidingWindowConfig {
    /// Embedding width.
    pub width: i64,
    /// Chunks per batch.
    pub batch: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// L2 weight decay.
    pub weight_decay: f64,
    /// Epoch limit.
    pub max_epochs: usize,
    /// Epochs without a better validation Macro-F1 before stopping, and at least
    /// [`Self::patience_steps`]' worth.
    pub patience: usize,
    /// The fewest optimizer steps without a better validation Macro-F1 before stopping
    /// (the segmenter's floor). Runs saved before it existed read 0.
    #[serde(default)]
    pub patience_steps: usize,
    /// Seed.
    pub seed: u64,
}

impl SlidingWindowConfig {
    /// The patience in epochs for `slots` training slots an epoch.
    #[must_use]
    pub fn patience_for(&self, slots: usize) -> usize {
        crate::nn::run::patience_epochs(
            self.patience,
            self.patience_steps,
            slots.div_ceil(self.batch.max(1)),
        )
    }
}

impl Default for SlidingWindowConfig {
    fn default() -> Self {
        Self {
            width: 64,
            batch: 256,
            lr: 1e-3,
            weight_decay: 1e-4,
            max_epochs: 1000,
            patience: 10,
            patience_steps: 900,
            seed: 0,
        }
    }
}

/// What `narrated train segmenter-baseline` was asked.
#[derive(Clone, Debug)]
pub struct BaselineOptions {
    /// Settings.
    pub config: SlidingWindowConfig,
    /// A `narrated tokenize` folder.
    pub tokens: PathBuf,
    /// The export of the intervals.
    pub shards: PathBuf,
    /// Split.
    pub split: SplitSpec,
    /// Run folder.
    pub out: PathBuf,
    /// Continue the run in `out`.
    pub resume: bool,
    /// Device.
    pub device: DeviceChoice,
}

/// `RUN/config.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BaselineRun {
    /// Always [`RUN_FORMAT`].
    pub format: String,
    /// Settings.
    pub config: SlidingWindowConfig,
    /// Tokens.
    pub tokens: PathBuf,
    /// Export.
    pub shards: PathBuf,
    /// The tokens' and the export's content digests (empty in runs saved before them).
    #[serde(default)]
    pub inputs: crate::nn::inputs::Inputs,
    /// Split.
    pub split: SplitSpec,
    /// Output classes: background, the taxonomy classes, unclassified.
    pub classes: Vec<String>,
}

/// One line of `metrics.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BaselineEpoch {
    /// 1-based epoch.
    pub epoch: usize,
    /// Mean cross-entropy.
    pub loss: f64,
    /// Validation Macro-F1 of the slots' classes (the selection measure), over the
    /// classes present in the validation labels.
    pub val_macro_f1: f64,
    /// Validation mAP at threshold 0 (for the curve; not the selection measure).
    pub val_map: f64,
}

impl EpochLine for BaselineEpoch {
    fn epoch(&self) -> usize {
        self.epoch
    }
}

/// `RUN/report.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BaselineReport {
    /// Epochs run.
    pub epochs: usize,
    /// Epoch of the kept weights.
    pub best_epoch: usize,
    /// The early-stopping patience the run trained under, epochs
    /// ([`SlidingWindowConfig::patience_for`]; 0 in reports written before it existed).
    #[serde(default)]
    pub patience: usize,
    /// Output threshold, chosen on validation.
    pub threshold: f64,
    /// Validation scores with it.
    pub validation: Scores,
    /// Test scores with it.
    pub test: Option<Scores>,
}

/// The chunk classifier.
#[derive(Debug)]
struct Classifier {
    token: nn::Embedding,
    body: nn::Embedding,
    mlp: nn::Sequential,
}

impl Classifier {
    fn new(p: &nn::Path<'_>, codebook: i64, width: i64, classes: i64) -> Self {
        let emb =
            |name: &str, n: i64| nn::embedding(p / name, n, width, nn::EmbeddingConfig::default());
        let lin = nn::LinearConfig::default();
        Self {
            token: emb("token", codebook + 1),
            body: emb("body", narrated_dataset::BodyPosition::ALL.len() as i64),
            mlp: nn::seq()
                .add(nn::linear(p / "mlp" / 0, width, 2 * width, lin))
                .add_fn(Tensor::relu)
                .add(nn::linear(p / "mlp" / 1, 2 * width, classes, lin)),
        }
    }

    /// `[B, classes]` logits of a batch of one-chunk windows.
    fn forward(&self, b: &crate::segmenter::model::Batch) -> Tensor {
        let x = b.tokens.apply(&self.token) + b.body.apply(&self.body).unsqueeze(2);
        let keep = b.padding.logical_not().to_kind(Kind::Float).unsqueeze(-1);
        let summed = (x * &keep).sum_dim_intlist([1, 2].as_slice(), false, Kind::Float);
        let count = keep
            .sum_dim_intlist([1, 2].as_slice(), false, Kind::Float)
            .clamp_min(1.0);
        self.mlp.forward(&(summed / count))
    }
}

/// The label of every chunk slot of `tl`: 0 background, `1 + class`, or the last class
/// for an interval without one.
fn labels(tl: &Timeline, chunk_s: f64, unclassified: usize) -> Vec<i64> {
    (0..tl.chunks)
        .map(|k| {
            let (a, b) = (k as f64 * chunk_s, (k + 1) as f64 * chunk_s);
            tl.events
                .iter()
                .map(|e| (e.end_s.min(b) - e.start_s.max(a), e.class))
                .filter(|(o, _)| *o >= 0.5 * chunk_s)
                .max_by(|x, y| x.0.total_cmp(&y.0))
                .map_or(0, |(_, c)| c.map_or(unclassified, |c| c + 1) as i64)
        })
        .collect()
}

/// Every chunk slot of the sessions `which`, as one-chunk windows.
fn slots(timelines: &[Timeline], which: &[usize]) -> Vec<Window> {
    which
        .iter()
        .flat_map(|&s| {
            (0..timelines[s].chunks).map(move |first| Window {
                session: s,
                first,
                targets: Vec::new(),
            })
        })
        .collect()
}

/// Class probabilities of every slot of session `s`, `[chunks × classes]`.
fn probabilities(model: &Classifier, batcher: &Batcher<'_>, s: usize) -> Result<Vec<Vec<f32>>> {
    let _guard = tch::no_grad_guard();
    let wins = slots(batcher.timelines, &[s]);
    let mut out = Vec::with_capacity(wins.len());
    for chunk in wins.chunks(512) {
        let refs: Vec<&Window> = chunk.iter().collect();
        let b = batcher.batch(&refs, None);
        let p = model.forward(&b).softmax(-1, Kind::Float);
        let c = usize::try_from(p.size()[1]).unwrap_or(0);
        let v = crate::nn::tensor::to_f32(&p)?;
        let seen = crate::nn::tensor::to_i64(&b.padding.logical_not().sum_dim_intlist(
            [1, 2].as_slice(),
            false,
            Kind::Int64,
        ))?;
        for (i, n) in seen.iter().enumerate() {
            let mut row = v[i * c..(i + 1) * c].to_vec();
            if *n == 0 {
                // No token at all: nothing to classify, background.
                row.fill(0.0);
                row[0] = 1.0;
            }
            out.push(row);
        }
    }
    Ok(out)
}

/// Runs of one non-background class as scored intervals (timeline seconds).
fn intervals(probs: &[Vec<f32>], chunk_s: f64, session: &str) -> Vec<PredEvent> {
    let classes: Vec<usize> = probs.iter().map(|r| argmax(r)).collect();
    let mut out = Vec::new();
    let mut k = 0;
    while k < classes.len() {
        let c = classes[k];
        let mut j = k;
        while j + 1 < classes.len() && classes[j + 1] == c {
            j += 1;
        }
        if c != 0 {
            let score = (k..=j).map(|i| f64::from(probs[i][c])).sum::<f64>() / (j + 1 - k) as f64;
            out.push(PredEvent {
                session: session.to_owned(),
                start: k as f64 * chunk_s,
                end: (j + 1) as f64 * chunk_s,
                score,
            });
        }
        k = j + 1;
    }
    out
}

/// The sessions `which` segmented: their expert events, the merged proposals, and every
/// slot's predicted class (argmax) in session order.
fn segment_all(
    model: &Classifier,
    batcher: &Batcher<'_>,
    which: &[usize],
) -> Result<(Vec<GtEvent>, Vec<PredEvent>, Vec<u16>)> {
    let (mut gt, mut pred, mut classes) = (Vec::new(), Vec::new(), Vec::new());
    for &s in which {
        let tl = &batcher.timelines[s];
        gt.extend(gt_events(tl));
        let probs = probabilities(model, batcher, s)?;
        classes.extend(probs.iter().map(|r| argmax(r) as u16));
        pred.extend(intervals(&probs, batcher.grid.chunk_s, &tl.session));
    }
    Ok((gt, pred, classes))
}

/// The most probable class of a slot.
fn argmax(r: &[f32]) -> usize {
    r.iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map_or(0, |(i, _)| i)
}

/// One validation pass: the slots' Macro-F1 and the timeline's mAP at threshold 0.
fn validate(
    model: &Classifier,
    batcher: &Batcher<'_>,
    which: &[usize],
    label_of: &[Vec<i64>],
    classes: usize,
) -> Result<(f64, f64)> {
    let (gt, pred, guess) = segment_all(model, batcher, which)?;
    let truth: Vec<u16> = which
        .iter()
        .flat_map(|&s| label_of[s].iter().map(|&c| c as u16))
        .collect();
    let map = scores(
        &gt,
        &gt_classes(batcher, which),
        &pred,
        crate::segmenter::windows::WindowSpec::default().context_s,
        0.0,
    )
    .map;
    // The closed-set scores stage 3's classes use; the third is over the present classes.
    let (_, _, macro_f1) = crate::narrator::score::classify(&truth, &guess, classes)?;
    Ok((macro_f1, map))
}

fn scored(
    model: &Classifier,
    batcher: &Batcher<'_>,
    which: &[usize],
    threshold: f64,
) -> Result<Scores> {
    let (gt, pred, _) = segment_all(model, batcher, which)?;
    Ok(scores(
        &gt,
        &gt_classes(batcher, which),
        &pred,
        crate::segmenter::windows::WindowSpec::default().context_s,
        threshold,
    ))
}

/// One shuffled pass over the training slots; the mean cross-entropy.
fn run_epoch(
    model: &Classifier,
    adam: &mut Adam,
    batcher: &Batcher<'_>,
    train_slots: &[Window],
    label_of: &[Vec<i64>],
    cfg: &SlidingWindowConfig,
    epoch: usize,
) -> f64 {
    let mut rng = SplitMix64::new(cfg.seed).fork(epoch as u64);
    let mut order: Vec<&Window> = train_slots.iter().collect();
    for i in (1..order.len()).rev() {
        order.swap(i, rng.below(i + 1));
    }
    let (mut total, mut n) = (0.0, 0usize);
    for batch in order.chunks(cfg.batch.max(1)) {
        let b = batcher.batch(batch, None);
        let y: Vec<i64> = batch.iter().map(|w| label_of[w.session][w.first]).collect();
        let y = Tensor::from_slice(&y).to_device(batcher.device);
        let loss =
            model
                .forward(&b)
                .cross_entropy_loss::<Tensor>(&y, None, Reduction::Mean, -100, 0.0);
        adam.zero_grad();
        loss.backward();
        adam.step();
        total += f64::try_from(&loss).unwrap_or(f64::NAN) * batch.len() as f64;
        n += batch.len();
    }
    total / n.max(1) as f64
}

/// The kept weights' report: the threshold chosen on validation, the scores with it.
fn close(
    model: &Classifier,
    batcher: &Batcher<'_>,
    parts: &Parts,
    state: &BaselineState,
    patience: usize,
) -> Result<BaselineReport> {
    let (gt, pred, _) = segment_all(model, batcher, &parts.validation)?;
    let (threshold, _) = choose_threshold(&gt, &pred);
    Ok(BaselineReport {
        epochs: state.epochs,
        best_epoch: state.best_epoch,
        patience,
        threshold,
        validation: scored(model, batcher, &parts.validation, threshold)?,
        test: if parts.test.is_empty() {
            None
        } else {
            Some(scored(model, batcher, &parts.test, threshold)?)
        },
    })
}

/// What a resumed run may change: how long it trains, and where its data lie.
fn relax(s: &mut BaselineRun, n: &BaselineRun) {
    s.config.max_epochs = n.config.max_epochs;
    s.config.patience = n.config.patience;
    s.config.patience_steps = n.config.patience_steps;
    let moved = [(&mut s.tokens, &n.tokens), (&mut s.shards, &n.shards)];
    crate::nn::inputs::follow_moves(&mut s.inputs, &n.inputs, moved);
}

/// `RUN/config.json`: the outputs are background, the intervals' classes, unclassified.
fn run_config(opts: &BaselineOptions, data_classes: &[String]) -> Result<BaselineRun> {
    let mut classes = vec!["background".to_owned()];
    classes.extend(data_classes.iter().cloned());
    classes.push("unclassified".to_owned());
    Ok(BaselineRun {
        format: RUN_FORMAT.to_owned(),
        config: opts.config.clone(),
        tokens: opts.tokens.clone(),
        shards: opts.shards.clone(),
        inputs: crate::nn::inputs::Inputs::of(&opts.tokens, &opts.shards)?,
        split: opts.split.clone(),
        classes,
    })
}

/// Keeps the weights of `epoch` when `measure` beats the best so far, else counts a bad
/// epoch.
fn keep_if_best(
    state: &mut BaselineState,
    measure: f64,
    epoch: usize,
    vs: &VarStore,
    out: &std::path::Path,
) -> Result<()> {
    if state.record(epoch, measure) {
        save_tensors(&out.join("model.safetensors"), &named(vs))?;
    }
    Ok(())
}

/// Trains (or resumes) the baseline and scores it.
pub fn train(opts: &BaselineOptions, progress: &dyn Progress) -> Result<BaselineReport> {
    let cfg = &opts.config;
    let device = opts.device.resolve()?;
    let mut data = Timelines::load(&opts.tokens, Some(&opts.shards), None)?;
    let parts: Parts = split_parts(&mut data, &opts.split)?;
    if parts.train.is_empty() || parts.validation.is_empty() {
        return Err(Error::Invalid(format!(
            "split {}: the baseline needs training and validation sessions",
            opts.split
        )));
    }
    let run = run_config(opts, &data.classes)?;
    let classes = run.classes.clone();
    let mut state: BaselineState = crate::nn::run::open(&opts.out, opts.resume, &run, relax)?;
    let grid = Grid {
        chunk_s: data.meta.chunk_s,
        chunks: 1,
    };
    let batcher = Batcher {
        timelines: &data.sessions,
        grid,
        codebook: data.meta.codebook,
        classes: &data.classes,
        device,
    };
    device::seed(cfg.seed);
    let mut vs = VarStore::new(device);
    let model = Classifier::new(
        &vs.root(),
        data.meta.codebook as i64,
        cfg.width,
        classes.len() as i64,
    );
    let mut adam = state.optimizer(&opts.out, &mut vs, cfg.lr, cfg.weight_decay)?;
    let mut log: Vec<BaselineEpoch> = open_log(&opts.out.join("metrics.jsonl"), state.epochs)?;
    let train_slots = slots(&data.sessions, &parts.train);
    let unclassified = classes.len() - 1;
    let label_of: Vec<Vec<i64>> = data
        .sessions
        .iter()
        .map(|tl| labels(tl, grid.chunk_s, unclassified))
        .collect();
    progress.start(
        "training the sliding-window baseline",
        Some(cfg.max_epochs as u64),
    );
    progress.advance(state.epochs as u64);
    let patience = cfg.patience_for(train_slots.len());
    while state.epochs < cfg.max_epochs && state.bad_epochs < patience {
        let epoch = state.epochs + 1;
        let loss = run_epoch(
            &model,
            &mut adam,
            &batcher,
            &train_slots,
            &label_of,
            cfg,
            epoch,
        );
        let (val_macro_f1, val_map) = validate(
            &model,
            &batcher,
            &parts.validation,
            &label_of,
            classes.len(),
        )?;
        keep_if_best(&mut state, val_macro_f1, epoch, &vs, &opts.out)?;
        state.epochs = epoch;
        state.steps = adam.steps();
        log.push(BaselineEpoch {
            epoch,
            loss,
            val_macro_f1,
            val_map,
        });
        crate::nn::run::save_epoch(
            &opts.out,
            epoch,
            &vs,
            &adam,
            &state,
            &[("metrics.jsonl", log_bytes(&log)?)],
        )?;
        progress.advance(1);
    }
    progress.finish();
    crate::nn::run::load_into(&mut vs, &opts.out.join("model.safetensors"))?;
    let report = close(&model, &batcher, &parts, &state, patience)?;
    save_json(&opts.out.join("report.json"), &report)?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_of_one_class_become_intervals_scored_by_their_mean_probability() {
        let row = |c: usize, p: f32| {
            let mut r = vec![(1.0 - p) / 2.0; 3];
            r[c] = p;
            r
        };
        let probs = vec![
            row(0, 0.9),
            row(1, 0.6),
            row(1, 0.8),
            row(2, 0.7),
            row(0, 0.9),
            row(2, 0.5),
        ];
        let out = intervals(&probs, 2.0, "s");
        let got: Vec<(f64, f64, f64)> = out.iter().map(|p| (p.start, p.end, p.score)).collect();
        assert_eq!(got.len(), 3);
        assert_eq!((got[0].0, got[0].1), (2.0, 6.0));
        assert!((got[0].2 - 0.7).abs() < 1e-6);
        assert_eq!((got[1].0, got[1].1), (6.0, 8.0));
        assert_eq!((got[2].0, got[2].1), (10.0, 12.0));
    }
}
