//! The training epochs: alignment passes first where asked, then caption epochs, each
//! checkpointed, scored on validation and logged.

use super::TrainOptions;
use super::data::Data;
use super::prompts::TrainingPrompts;
use super::run::{EpochMetrics, RunConfig, TrainState};
use crate::Result;
use crate::lm::LanguageModel;
use crate::narrator::align::{Batcher, CaptionBank, Pretraining, pretrain};
use crate::narrator::events::{CaptionEvent, sensor_batch};
use crate::narrator::joint::Stage2;
use crate::narrator::model::Narrator;
use crate::narrator::prompt;
use crate::narrator::score::{Captioner, score};
use crate::nn::adam::{Adam, AdamConfig};
use crate::nn::device;
use crate::nn::run::{log_bytes, named};
use crate::segmenter::data::Timeline;
use crate::segmenter::train::Parts;
use narrated_dataset::Progress;
use narrated_dataset::rng::SplitMix64;
use narrated_eval::text::TextEncoder;
use std::path::Path;
use std::time::Instant;
use tch::nn::VarStore;

/// The alignment passes of a fresh run, before its first caption epoch, logged to
/// `RUN/align.jsonl`. A run stopped before that epoch's checkpoint runs them again from
/// the same seed.
pub(super) fn align_first(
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
pub(super) struct Epochs<'a> {
    pub(super) data: &'a EpochData<'a>,
    pub(super) captioner: &'a Captioner<'a>,
    pub(super) encoder: &'a TextEncoder,
    /// The validation events captioned after every epoch.
    pub(super) val: Vec<CaptionEvent>,
    pub(super) split: &'a Parts,
    pub(super) out: &'a Path,
}

/// Trains epochs until the limit or the patience is reached, saving each; returns the
/// mean seconds of a step.
pub(super) fn run_epochs(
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

/// What an epoch reads.
pub(super) struct EpochData<'a> {
    pub(super) lm: &'a LanguageModel,
    pub(super) timelines: &'a [Timeline],
    pub(super) events: &'a [CaptionEvent],
    pub(super) prompts: TrainingPrompts,
    /// The id that ends every caption target.
    pub(super) end: u32,
    pub(super) run: &'a RunConfig,
    /// Stage 2's windows, where trained jointly.
    pub(super) stage2: Option<&'a Stage2<'a>>,
    /// The training captions, where the alignment objective is on.
    pub(super) bank: Option<&'a CaptionBank>,
    pub(super) device: tch::Device,
}

/// What an epoch did.
pub(super) struct EpochOut {
    /// Mean caption loss.
    pub(super) loss: f64,
    /// Mean semantic tokens per event.
    pub(super) semantic: f64,
    /// Stage 2's mean loss (joint runs).
    pub(super) detection: Option<f64>,
    /// Mean alignment loss (runs with an alignment weight).
    pub(super) align: Option<f64>,
    /// Steps taken.
    pub(super) steps: usize,
}

/// This epoch's training events in order: a seeded shuffle, continued by further
/// shuffles past one pass, cut at `events_per_epoch`.
pub(in crate::narrator) fn epoch_order(
    n: usize,
    per_epoch: usize,
    rng: &mut SplitMix64,
) -> Vec<usize> {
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
pub(super) fn run_epoch(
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
pub(super) fn save_epoch(
    out: &Path,
    vs: &VarStore,
    adam: &Adam,
    state: &TrainState,
    log: &[EpochMetrics],
) -> Result<()> {
    let curve = |title: &str, f: fn(&EpochMetrics) -> f64| {
        crate::plot::epoch_curve(log, title, f).into_bytes()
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
