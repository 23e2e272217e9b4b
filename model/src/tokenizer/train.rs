//! Training the tokenizer: Adam (lr 1e-3, weight decay 1e-4), batch 64, up to 300 epochs,
//! early stopping with patience 10 on the validation loss (optionally a plateau schedule
//! that lowers the learning rate before stopping), k-means codebook
//! initialisation and dead-code restarts — into a run folder that can be resumed:
//!
//! ```text
//! RUN/config.json          tokenizer config, data source, split, normalization
//! RUN/model.safetensors    the best weights so far (by validation loss)
//! RUN/last-NNNN.safetensors      the last epoch's weights ┐ resume
//! RUN/optimizer-NNNN.safetensors Adam's moments           │ (`--resume`)
//! RUN/train_state.json           epoch, best, patience    ┘
//! RUN/metrics.jsonl        one line per epoch: losses, perplexity, active codes
//! RUN/loss_curve.svg       train and validation loss per epoch
//! RUN/report.json          diagnostics of the best weights on validation and test
//! ```
//! Every file is replaced atomically, and the state names the epoch whose checkpoint it
//! belongs to; a run killed at any point resumes from its last completed epoch. Shuffling and restarts draw from `seed` and the epoch number only, so a
//! resumed run takes the same path as an uninterrupted one.

use super::config::TokenizerConfig;
use super::data::{CHANNELS, Chunks, Normalization, Source};
use super::diagnostics::{self, Diagnostics};
use super::model::SpectralVqVae;
pub use super::run::{EpochMetrics, RUN_FORMAT, RunConfig, TrainState, load_into};
use super::run::{open_run, save_epoch};
use crate::nn::adam::{Adam, AdamConfig};
use crate::nn::checkpoint::{save_json, save_tensors};
use crate::nn::run::{named, open_log};
use crate::nn::tensor::{from_f32, scalar, to_i64};
use crate::nn::{DeviceChoice, device};
use crate::split::{self, SplitParts, SplitSpec};
use crate::{Error, Result};
use narrated_dataset::Progress;
use narrated_dataset::rng::SplitMix64;
use narrated_eval::metrics::representation::perplexity;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};
use std::path::PathBuf;
use std::time::Instant;
use tch::{Device, Tensor, nn::VarStore};

/// Mean loss terms over a pass.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LossValues {
    /// Weighted total.
    pub total: f64,
    /// Time ℓ1.
    pub time: f64,
    /// |STFT| ℓ1.
    pub stft: f64,
    /// |CWT| ℓ1.
    pub cwt: f64,
    /// Codebook term.
    pub codebook: f64,
    /// Commitment term.
    pub commit: f64,
}

impl LossValues {
    fn add(&mut self, l: &super::model::Losses, w: f64) {
        self.total += scalar(&l.total) * w;
        self.time += scalar(&l.time) * w;
        self.stft += scalar(&l.stft) * w;
        self.cwt += scalar(&l.cwt) * w;
        self.codebook += scalar(&l.codebook) * w;
        self.commit += scalar(&l.commit) * w;
    }

    fn scaled(mut self, s: f64) -> Self {
        for v in [
            &mut self.total,
            &mut self.time,
            &mut self.stft,
            &mut self.cwt,
            &mut self.codebook,
            &mut self.commit,
        ] {
            *v *= s;
        }
        self
    }
}

/// What `narrated train tokenizer` was asked.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    /// Model and training settings.
    pub config: TokenizerConfig,
    /// Data.
    pub source: Source,
    /// Split.
    pub split: SplitSpec,
    /// Run folder.
    pub out: PathBuf,
    /// Continue a run folder's training.
    pub resume: bool,
    /// Device.
    pub device: DeviceChoice,
}

/// `RUN/report.json`: how the best weights do.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainReport {
    /// Epochs run in total.
    pub epochs: usize,
    /// Epoch of the best validation loss.
    pub best_epoch: usize,
    /// That loss.
    pub best_val: f64,
    /// Diagnostics on the training chunks.
    pub train: Diagnostics,
    /// On validation.
    pub validation: Diagnostics,
    /// On the test part, when the split has one.
    pub test: Option<Diagnostics>,
    /// JS divergence between the token histograms of training and test (XS: held-out
    /// subject; XSP: held-out subject and positions).
    pub js_train_test: Option<f64>,
    /// Missing-sensor protocol: per position subset of the paper (present in the test
    /// data), JS divergence between the test token histogram over all positions and the
    /// one over the subset's positions only.
    #[serde(default)]
    pub js_missing_sensor: Vec<(String, f64)>,
    /// Seconds of this invocation, all of it.
    pub seconds: f64,
    /// Of which loading: reading the data, chunking, splitting, normalizing.
    #[serde(default)]
    pub load_seconds: f64,
    /// Of which the closing diagnostics (encoding every part, reference views).
    #[serde(default)]
    pub diagnostics_seconds: f64,
}

/// A chunk set on the device.
struct OnDevice {
    x: Tensor,
    groups: Tensor,
    n: usize,
}

impl OnDevice {
    fn new(chunks: &Chunks, norm: &Normalization, device: Device) -> Self {
        let x = norm.apply(chunks);
        let groups: Vec<f32> = chunks
            .groups
            .iter()
            .flat_map(|g| g.map(f32::from))
            .collect();
        let n = chunks.len();
        Self {
            x: from_f32(&x, &[n as i64, CHANNELS as i64, chunks.len as i64], device),
            groups: from_f32(&groups, &[n as i64, 3], device),
            n,
        }
    }

    fn batch(&self, idx: &[i64]) -> (Tensor, Tensor) {
        let i = Tensor::from_slice(idx).to_device(self.x.device());
        (self.x.index_select(0, &i), self.groups.index_select(0, &i))
    }
}

/// The three parts of a split, as chunks.
pub struct SplitChunks {
    /// Training chunks.
    pub train: Chunks,
    /// Validation chunks.
    pub validation: Chunks,
    /// Test chunks (empty when the split has no test).
    pub test: Chunks,
    /// The resolved split.
    pub parts: SplitParts,
}

/// Loads `source` and splits it.
pub fn load_split(source: &Source, spec: &SplitSpec, chunk_s: f64) -> Result<SplitChunks> {
    let all = source.load(chunk_s)?;
    let participants: BTreeMap<String, String> = all
        .meta
        .iter()
        .map(|m| (m.session.clone(), m.participant.clone()))
        .collect();
    let parts = split::resolve(spec, &participants)?;
    let mut test = all.filter(|m| parts.tests(&m.session, &m.position));
    if let SplitSpec::Test { path } = spec {
        let other = match source {
            Source::Uea {
                rate_hz, position, ..
            } => Source::Uea {
                paths: vec![path.clone()],
                rate_hz: *rate_hz,
                position: position.clone(),
            },
            Source::Shards { .. } => Source::Shards { path: path.clone() },
        };
        test = other.load(chunk_s)?;
        if test.len != all.len {
            return Err(Error::Invalid(format!(
                "{}: chunks of {} samples, the training data's have {}",
                path.display(),
                test.len,
                all.len
            )));
        }
    }
    Ok(SplitChunks {
        train: all.filter(|m| parts.trains(&m.session, &m.position)),
        validation: all.filter(|m| parts.validates(&m.session, &m.position)),
        test,
        parts,
    })
}

/// Mean losses of `model` over `data`, without gradients.
fn evaluate_losses(model: &SpectralVqVae, data: &OnDevice) -> LossValues {
    let _guard = tch::no_grad_guard();
    let mut acc = LossValues::default();
    let idx: Vec<i64> = (0..data.n as i64).collect();
    for b in idx.chunks(256) {
        let (x, g) = data.batch(b);
        acc.add(&model.pass(&x, &g).losses, b.len() as f64);
    }
    acc.scaled(1.0 / data.n.max(1) as f64)
}

fn check_schedule(cfg: &TokenizerConfig) -> Result<()> {
    if cfg.lr_factor > 0.0 && cfg.lr_factor <= 1.0 {
        Ok(())
    } else {
        Err(Error::Invalid(format!(
            "learning-rate factor {}: must lie in (0, 1] (1 keeps the rate constant)",
            cfg.lr_factor
        )))
    }
}

/// Trains (or resumes) a tokenizer run.
pub fn train(opts: &TrainOptions, progress: &dyn Progress) -> Result<TrainReport> {
    let started = Instant::now();
    let device = opts.device.resolve()?;
    let cfg = &opts.config;
    check_schedule(cfg)?;
    progress.start("loading chunks", None);
    let data = load_split(&opts.source, &opts.split, cfg.chunk_s)?;
    progress.finish();
    if data.train.is_empty() || data.validation.is_empty() {
        return Err(Error::Invalid(format!(
            "split {}: {} training and {} validation chunks; both must be non-empty",
            opts.split,
            data.train.len(),
            data.validation.len()
        )));
    }
    let norm = Normalization::fit(&data.train);
    let run = RunConfig {
        format: RUN_FORMAT.to_owned(),
        tokenizer: cfg.clone(),
        chunk_len: data.train.len,
        rate_hz: data.train.rate_hz,
        normalization: norm.clone(),
        source: opts.source.clone(),
        shards_sha256: opts.source.shards_sha256()?,
        split: opts.split.clone(),
        chunks: [data.train.len(), data.validation.len(), data.test.len()],
    };
    let mut state = open_run(opts, &run)?;
    device::seed(cfg.seed);
    let mut vs = VarStore::new(device);
    let mut model = SpectralVqVae::new(&vs.root(), cfg, data.train.len, device);
    let train_set = OnDevice::new(&data.train, &norm, device);
    let val_set = OnDevice::new(&data.validation, &norm, device);
    let load_seconds = started.elapsed().as_secs_f64();
    let mut adam = Adam::new(
        &vs,
        AdamConfig {
            lr: state.lr.unwrap_or(cfg.lr),
            weight_decay: cfg.weight_decay,
            ..AdamConfig::default()
        },
    );
    let metrics_path = opts.out.join("metrics.jsonl");
    let mut log = open_log(&metrics_path, state.epochs)?;
    if state.epochs > 0 {
        crate::nn::run::resume(&opts.out, state.epochs, &mut vs, &mut adam, state.steps)?;
    } else {
        init_codebook(&mut model, &train_set, cfg);
    }

    progress.start("training tokenizer", Some(cfg.max_epochs as u64));
    progress.advance(state.epochs as u64);
    while state.epochs < cfg.max_epochs && state.bad_epochs < cfg.patience {
        let epoch = state.epochs + 1;
        let m = run_epoch(&mut model, &mut adam, &train_set, &val_set, cfg, epoch)?;
        let validation = m.validation;
        let restarted = m.restarted_codes;
        tracing::info!(
            epoch,
            train = m.train.total,
            val = m.validation.total,
            perplexity = m.perplexity,
            active = m.active_codes,
            restarted,
            "tokenizer epoch"
        );
        if state.best_val.is_none_or(|b| validation.total < b - 1e-9) {
            state.best_val = Some(validation.total);
            state.best_epoch = epoch;
            state.bad_epochs = 0;
            save_tensors(&opts.out.join("model.safetensors"), &named(&vs))?;
        } else {
            state.bad_epochs += 1;
        }
        let lr = cfg.next_lr(adam.config.lr, state.bad_epochs);
        if lr < adam.config.lr {
            tracing::info!(epoch, lr, "validation plateau: learning rate lowered");
        }
        adam.config.lr = lr;
        state.lr = Some(lr);
        state.epochs = epoch;
        state.steps = adam.steps();
        log.push(m);
        save_epoch(&opts.out, &vs, &adam, &state, &log)?;
        progress.advance(1);
    }
    progress.finish();

    progress.start("diagnostics", None);
    let diagnostics_started = Instant::now();
    load_into(&mut vs, &opts.out.join("model.safetensors"))?;
    let mut report = report(&model, &norm, &data, &state, device, started)?;
    report.load_seconds = load_seconds;
    report.diagnostics_seconds = diagnostics_started.elapsed().as_secs_f64();
    save_json(&opts.out.join("report.json"), &report)?;
    progress.finish();
    Ok(report)
}

/// Batches between dead-code checks: within an epoch of a large dataset codes can die
/// long before it ends, and a code unused by 100 × 64 chunks is dead.
const RESTART_EVERY: usize = 100;

/// One epoch: shuffled batches, Adam steps, dead-code restarts (every
/// [`RESTART_EVERY`] batches and at the end of the epoch), validation losses.
fn run_epoch(
    model: &mut SpectralVqVae,
    adam: &mut Adam,
    train_set: &OnDevice,
    val_set: &OnDevice,
    cfg: &TokenizerConfig,
    epoch: usize,
) -> Result<EpochMetrics> {
    let t0 = Instant::now();
    device::seed(cfg.seed.wrapping_add(epoch as u64));
    let mut rng = SplitMix64::new(cfg.seed).fork(epoch as u64);
    let mut order: Vec<i64> = (0..train_set.n as i64).collect();
    for i in (1..order.len()).rev() {
        order.swap(i, rng.below(i + 1));
    }
    let mut acc = LossValues::default();
    let mut usage = vec![0u64; cfg.codebook];
    // Code use since the last restart check, and the recent latents restarts draw from.
    let mut window = vec![0u64; cfg.codebook];
    let mut pool: VecDeque<Tensor> = VecDeque::new();
    let mut restarted = 0;
    let batches = order.len().div_ceil(cfg.batch);
    for (i, b) in order.chunks(cfg.batch).enumerate() {
        let (x, g) = train_set.batch(b);
        let pass = model.pass(&x, &g);
        adam.zero_grad();
        pass.losses.total.backward();
        adam.step();
        acc.add(&pass.losses, b.len() as f64);
        for c in to_i64(&pass.codes)? {
            usage[c as usize] += 1;
            window[c as usize] += 1;
        }
        pool.push_back(pass.latents);
        if pool.len() > 16 {
            pool.pop_front();
        }
        // Small datasets check once per epoch; large ones every RESTART_EVERY batches,
        // and at the end when the window since the last check is long enough to judge.
        let tail = (i + 1) % RESTART_EVERY;
        let last = i + 1 == batches;
        if tail == 0 || (last && (batches < RESTART_EVERY || tail >= RESTART_EVERY / 5)) {
            let recent: Vec<Tensor> = pool.iter().map(Tensor::shallow_clone).collect();
            restarted += model.restart_dead(&window, &Tensor::cat(&recent, 0), &mut rng);
            window.fill(0);
        }
    }
    let h: Vec<f64> = usage.iter().map(|&u| u as f64).collect();
    Ok(EpochMetrics {
        epoch,
        train: acc.scaled(1.0 / train_set.n as f64),
        validation: evaluate_losses(model, val_set),
        perplexity: perplexity(&h),
        active_codes: usage.iter().filter(|u| **u > 0).count(),
        restarted_codes: restarted,
        lr: adam.config.lr,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

fn init_codebook(model: &mut SpectralVqVae, train: &OnDevice, cfg: &TokenizerConfig) {
    let mut rng = SplitMix64::new(cfg.seed).fork(0x0000_c0de_b00c);
    let n = cfg.kmeans_sample.min(train.n).max(1);
    let mut idx: Vec<i64> = (0..train.n as i64).collect();
    for i in 0..n.min(idx.len().saturating_sub(1)) {
        let j = i + rng.below(idx.len() - i);
        idx.swap(i, j);
    }
    idx.truncate(n);
    let latents = tch::no_grad(|| {
        let parts: Vec<Tensor> = idx
            .chunks(512)
            .map(|b| {
                let (x, g) = train.batch(b);
                model.encode(&x, &g)
            })
            .collect();
        Tensor::cat(&parts, 0)
    });
    model.init_codebook(&latents, cfg.kmeans_iters, cfg.seed);
}

fn report(
    model: &SpectralVqVae,
    norm: &Normalization,
    data: &SplitChunks,
    state: &TrainState,
    device: Device,
    started: Instant,
) -> Result<TrainReport> {
    let k = model.config().codebook;
    let tr = diagnostics::encode(model, norm, &data.train, device)?;
    let va = diagnostics::encode(model, norm, &data.validation, device)?;
    let (test, js, missing) = if data.test.is_empty() {
        (None, None, Vec::new())
    } else {
        let te = diagnostics::encode(model, norm, &data.test, device)?;
        (
            Some(diagnostics::diagnose(model, &data.test, &te)?),
            Some(diagnostics::js(&tr.codes, &te.codes, k)?),
            diagnostics::missing_sensor_js(&data.test, &te.codes, k)?,
        )
    };
    Ok(TrainReport {
        epochs: state.epochs,
        best_epoch: state.best_epoch,
        best_val: state.best_val.unwrap_or(f64::NAN),
        train: diagnostics::diagnose(model, &data.train, &tr)?,
        validation: diagnostics::diagnose(model, &data.validation, &va)?,
        test,
        js_train_test: js,
        js_missing_sensor: missing,
        seconds: started.elapsed().as_secs_f64(),
        load_seconds: 0.0,
        diagnostics_seconds: 0.0,
    })
}
