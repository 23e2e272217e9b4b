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
//!
//! This file holds the options and [`train`], which wires the parts together; the parts
//! are `data` (what a run reads), `run` (its records: config, state, log, report),
//! `prompts` (the training prompts, recalled and bare), `epochs` (the training loop) and
//! `close` (the closing pass over the kept weights); `evidence` scores the two captioners
//! that need no LM alone, before any training (`narrated eval tokens`).

use super::align::{AlignHead, CaptionBank};
use super::config::{BridgeInit, NarratorConfig};
use super::events::{CaptionEvent, sensor_batch};
use super::joint::{JointOptions, SEGMENTER, Stage2};
use super::memory::Memory;
use super::model::Narrator;
use super::prompt;
use super::qformer::{Input, QFormer};
use super::score::{Captioner, DRAFT_TOKENS, Recall, spread};
use crate::lm::LanguageModel;
use crate::nn::adam::Adam;
use crate::nn::checkpoint::save_json;
use crate::nn::run::open_log;
use crate::nn::{DeviceChoice, device};
use crate::segmenter::data::Timeline;
use crate::segmenter::model::{Batch, Segmenter};
use crate::split::SplitSpec;
use crate::{Error, Result};
use narrated_dataset::Progress;
use narrated_eval::text::TextEncoder;
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::time::Instant;
use tch::nn::VarStore;

mod close;
mod data;
mod epochs;
mod evidence;
mod prompts;
mod run;

use close::{align_report, close, close_segmenter};
use data::{Data, load_data, memory};
pub(in crate::narrator) use epochs::epoch_order;
use epochs::{EpochData, Epochs, align_first, run_epochs};
pub use evidence::{ConsensusEvidence, EvidenceOptions, PartEvidence, TokenEvidence, evidence};
use prompts::TrainingPrompts;
pub use run::{
    CaptionLine, EpochMetrics, RUN_FORMAT, RunConfig, TaxonomyUsed, TrainReport, TrainState,
};
use run::{relax, run_config};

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
    /// The closed-set view's taxonomy: a mapping file with the export's classes (the
    /// same keys, ids and fallback) and synonyms of its own, for a dataset whose names
    /// the default rules map otherwise than its intervals are classed (UCI HAPT's
    /// "laying" and its postural transitions: `examples/hapt/taxonomy.toml`). `None`: the
    /// export's taxonomy.
    pub taxonomy: Option<PathBuf>,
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
    let adam = state.optimizer(&opts.out, &mut vs, cfg.lr, cfg.weight_decay)?;
    Ok((vs, narrator, adam))
}

/// Trains (or resumes) a narrator run.
pub fn train(opts: &TrainOptions, progress: &dyn Progress) -> Result<TrainReport> {
    let started = Instant::now();
    let cfg = &opts.config;
    cfg.check().map_err(Error::Invalid)?;
    let device = opts.device.resolve()?;
    progress.start("loading tokens, narrations and the language model", None);
    let data = load_data(&opts.source())?;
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
    let memory = memory(&data, &run, &opts.shards, &opts.out)?;
    let captioner = captioner(
        &narrator,
        &lm,
        &data.timelines.sessions,
        &run,
        Some(&memory),
        device,
    )?;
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

/// The greedy captioner of a run's network, as the run's closing pass and `narrated
/// narrate` both caption: the run's chunk, codebook, caption cap, batch, prompt layout,
/// caption end, decoding and (where it recalls) `memory`, with drafts of
/// [`DRAFT_TOKENS`].
pub(crate) fn captioner<'a>(
    narrator: &'a Narrator,
    lm: &'a LanguageModel,
    timelines: &'a [Timeline],
    run: &RunConfig,
    memory: Option<&'a Memory>,
    device: tch::Device,
) -> Result<Captioner<'a>> {
    let cfg = &run.narrator;
    Ok(Captioner {
        narrator,
        lm,
        timelines,
        chunk_s: run.chunk_s,
        max_chunks: cfg.max_chunks,
        codebook: run.codebook,
        max_tokens: cfg.max_caption_tokens,
        batch: cfg.batch,
        layout: cfg.prompt,
        end: prompt::end_id(&lm.tokenizer, cfg.caption_end)?,
        device,
        recall: memory.filter(|_| cfg.recall.k > 0).map(|memory| Recall {
            memory,
            k: cfg.recall.k,
            similarity: cfg.recall.similarity,
            narrations: cfg.recall.narrations,
        }),
        draft: DRAFT_TOKENS,
        decoding: cfg.decoding,
    })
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
