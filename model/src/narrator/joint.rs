//! Stages 2 and 3 trained together: the paper's full objective (Appendix B.5)
//! `λevt·Levt + λloc·Lloc + λid·Lid + λcap·Lcap`.
//!
//! The two share stage 2's timeline encoder. The Q-Former reads that encoder's output for
//! an event's tokens `Z_k` (every observed position's tokens of the chunks in the event;
//! see [`super::qformer::Input::Memory`]), so the caption loss trains the encoder that the
//! segmenter's queries read. The events captioned in training are the expert intervals:
//! Hungarian matching assigns every target of a window to a query, so the matched events
//! are the targets, and the caption loss is applied to matched event–caption pairs only,
//! as the paper says.
//!
//! `Z_k` is encoded on its own, not cut out of a window's encoding: at inference a
//! proposal may be fused from fragments of several windows (identity-aware fusion), and
//! its caption then depends on the event's tokens alone, in training and inference alike.
//!
//! A step takes one batch of windows for stage 2's terms (`λevt`, `λloc`, `λid` are the
//! segmenter's loss weights: no-event, ℓ1 + `GIoU`, identity, and its class and dense
//! heads where on) and one batch of narrated events for `Lcap`, weighted by
//! `caption_weight`; one backward pass, one Adam step over both. The window batches of an
//! epoch come from that epoch's shuffle of the training windows (blocks of consecutive
//! windows of one session, as stage 2 alone trains), drawn by seed and epoch, so a resumed
//! run continues where it stopped.
//!
//! A joint run starts from a trained segmenter when given one (its settings and weights),
//! otherwise from a fresh one with stage 2's default settings. When it closes, it writes
//! `RUN/segmenter/`, a complete `narrated train segmenter` run folder of the jointly
//! trained stage 2 (its weights, the threshold chosen on validation, its report), which
//! `narrated segment` reads and `narrated narrate --model RUN` uses.

use crate::nn::checkpoint::save_json;
use crate::segmenter::augment::Augment;
use crate::segmenter::config::SegmenterTrainConfig;
use crate::segmenter::data::{Batcher, Grid, Timelines, Window, windows};
use crate::segmenter::model::{Segmenter, SegmenterConfig};
use crate::segmenter::train::{self as seg_train, Parts};
use crate::split::SplitSpec;
use crate::{Error, Result};
use narrated_dataset::rng::SplitMix64;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use tch::Tensor;
use tch::nn::VarStore;

/// The variable path of stage 2 inside a joint narrator.
pub const SEGMENTER: &str = "segmenter";

/// What `narrated train narrator --joint` was asked.
#[derive(Clone, Debug)]
pub struct JointOptions {
    /// Stage 2's settings where no trained segmenter is given.
    pub segmenter: SegmenterTrainConfig,
    /// A `narrated train segmenter` run to start from (its settings and weights).
    pub from: Option<PathBuf>,
    /// `λcap`, the caption loss's weight beside stage 2's terms.
    pub caption_weight: f64,
}

/// The joint part of a narrator run's `config.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointRun {
    /// Stage 2's settings.
    pub segmenter: SegmenterTrainConfig,
    /// Its network.
    pub network: SegmenterConfig,
    /// `λcap`.
    pub caption_weight: f64,
    /// The segmenter run it started from.
    pub from: Option<PathBuf>,
    /// The sha256 of that run's `model.safetensors`.
    pub from_sha256: Option<String>,
}

/// Stage 2's side of a joint run: its windows, batches and augmentations.
pub struct Stage2<'a> {
    /// The settings.
    pub cfg: SegmenterTrainConfig,
    /// The network's sizes.
    pub network: SegmenterConfig,
    /// Makes batches of windows.
    pub batcher: Batcher<'a>,
    /// The training windows.
    pub windows: Vec<Window>,
    /// The training-time token augmentations.
    pub augment: Augment,
    /// The segmenter run's `config.json` of the jointly trained stage 2.
    pub run: seg_train::RunConfig,
}

/// The segmenter options a joint run implies.
fn segmenter_options(
    cfg: SegmenterTrainConfig,
    tokens: &Path,
    shards: &Path,
    split: &SplitSpec,
    out: &Path,
) -> seg_train::TrainOptions {
    seg_train::TrainOptions {
        config: cfg,
        tokens: tokens.to_owned(),
        shards: shards.to_owned(),
        split: split.clone(),
        positions: None,
        out: out.join(SEGMENTER),
        resume: false,
        device: crate::nn::DeviceChoice::Cpu,
    }
}

impl<'a> Stage2<'a> {
    /// Stage 2 of a joint run over `data`'s `parts`: the settings of `opts.from` where
    /// given (whose tokens must be these), otherwise `opts.segmenter`.
    #[allow(clippy::too_many_arguments)] // the run's inputs, each a different thing
    pub fn new(
        opts: &JointOptions,
        data: &'a Timelines,
        parts: &Parts,
        tokens: &Path,
        shards: &Path,
        split: &SplitSpec,
        out: &Path,
        device: tch::Device,
    ) -> Result<Self> {
        seg_train::check_training_data(&data.sessions, parts, split)?;
        let cfg = match &opts.from {
            Some(run) => {
                let trained = crate::segmenter::segment::TrainedSegmenter::load(run, device)?;
                trained.check(tokens, data)?;
                trained.run.segmenter
            }
            None => opts.segmenter.clone(),
        };
        let seg_opts = segmenter_options(cfg.clone(), tokens, shards, split, out);
        let (grid, run): (Grid, _) = seg_train::run_config(&seg_opts, data, parts)?;
        let windows = windows(
            &data.sessions,
            &parts.train,
            &cfg.windows,
            &grid,
            cfg.train_stride_s,
        );
        let augment = Augment::new(
            cfg.augment.clone(),
            &seg_train::histogram(&data.sessions, &parts.train, data.meta.codebook),
        );
        Ok(Self {
            network: run.network,
            cfg,
            batcher: Batcher {
                timelines: &data.sessions,
                grid,
                codebook: data.meta.codebook,
                classes: &data.classes,
                device,
            },
            windows,
            augment,
            run,
        })
    }

    /// The `config.json` part of this stage 2.
    pub fn joint_run(&self, opts: &JointOptions) -> Result<JointRun> {
        let from_sha256 = opts
            .from
            .as_ref()
            .map(|r| {
                fs_err::read(r.join("model.safetensors"))
                    .map(|b| narrated_release::sha256_hex(&b))
                    .map_err(Error::from)
            })
            .transpose()?;
        Ok(JointRun {
            segmenter: self.cfg.clone(),
            network: self.network,
            caption_weight: opts.caption_weight,
            from: opts.from.clone(),
            from_sha256,
        })
    }

    /// The window batches of `epoch`'s `steps` steps: that epoch's shuffle of the training
    /// windows, continued by further shuffles when one pass is not enough.
    #[must_use]
    pub fn epoch_batches(&self, seed: u64, epoch: usize, steps: usize) -> Vec<Vec<&Window>> {
        let mut rng = SplitMix64::new(seed).fork(0x5e9).fork(epoch as u64);
        let size = self.cfg.batch.max(1);
        let mut flat: Vec<&Window> = Vec::new();
        while flat.len() < steps * size && !self.windows.is_empty() {
            flat.extend(seg_train::shuffled(&self.windows, self.cfg.block, &mut rng));
        }
        flat.chunks(size).take(steps).map(<[_]>::to_vec).collect()
    }

    /// Stage 2's loss of one batch and its parts (confidence, ℓ1, `GIoU`, identity, class,
    /// dense).
    pub fn loss(
        &self,
        model: &Segmenter,
        batch: &[&Window],
        rng: &mut SplitMix64,
    ) -> Result<(Tensor, [f64; 6])> {
        seg_train::batch_loss(model, &self.batcher, batch, &self.augment, rng, &self.cfg)
    }

    /// Validation mAP (tIoU 0.3–0.7) of `model`, the segmenter's early-stopping metric,
    /// logged beside the captions'.
    pub fn validation_map(&self, model: &Segmenter, parts: &Parts) -> Result<f64> {
        Ok(crate::segmenter::eval::score_sessions(
            model,
            &self.batcher,
            &self.cfg,
            &parts.validation,
            0.0,
        )?
        .map)
    }

    /// Writes `out/segmenter/`: the segmenter run folder of the jointly trained stage 2
    /// (its weights cut out of `vs`, its `config.json`, and the report of the threshold
    /// chosen on validation with its scores), whole or not at all; returns the report.
    pub fn write_run(
        &self,
        model: &Segmenter,
        vs: &VarStore,
        parts: &Parts,
        state: &seg_train::TrainState,
        out: &Path,
    ) -> Result<seg_train::TrainReport> {
        let mut report = seg_train::close(model, &self.batcher, &self.cfg, parts, state)?;
        report.targets_per_window = seg_train::targets_per_window(&self.windows, self.cfg.queries);
        let staged = narrated_dataset::StagedDir::new(&out.join(SEGMENTER))?;
        crate::nn::checkpoint::save_tensors(
            &staged.path().join("model.safetensors"),
            &crate::nn::run::named_under(vs, SEGMENTER),
        )?;
        save_json(&staged.path().join("config.json"), &self.run)?;
        save_json(&staged.path().join("report.json"), &report)?;
        staged.commit()?;
        Ok(report)
    }
}
