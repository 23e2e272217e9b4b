//! One closed-set baseline run: a network trained on one split's windows into a
//! resumable run folder ([`crate::nn::run`]), early-stopped and selected on the split's
//! validation part only, then scored on validation and test.
//!
//! Scores, for each part: per window (accuracy, Macro-F1) and per expert interval, each
//! interval's class being the majority vote of the predictions of the windows whose
//! centre lies inside it (the nearest window when none does) — the paper's closed-set
//! comparison. Macro-F1 is the unweighted mean over the classes present in the part's
//! ground truth, as the narrator's caption → class score is, so the two compare.
//!
//! Determinism: the weights are seeded by the config's seed, the shuffling and the
//! dropout of epoch `k` by (seed, k), so a run resumed after any epoch ends in the same
//! bytes as one that never stopped.

use super::timing::Stopwatch;
use super::windows::{Interval, Normalization, Streams, WindowSet};
use super::{ClosedSetConfig, Net, localize, min_samples};
use crate::nn::adam::Adam;
use crate::nn::checkpoint::{save_json, save_tensors};
use crate::nn::run::{EpochLine, TrainState, log_bytes, named, open_log};
use crate::nn::{DeviceChoice, device};
use crate::segmenter::infer::choose_threshold;
use crate::split::{self, SplitParts, SplitSpec};
use crate::{Error, Result};
use narrated_dataset::Progress;
use narrated_dataset::rng::SplitMix64;
use narrated_eval::metrics::classification::{ClassificationReport, ConfusionMatrix};
use narrated_eval::metrics::detection::{GtEvent, PredEvent};
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use tch::nn::VarStore;
use tch::{Device, Reduction, Tensor};

/// Format tag of a closed-set run's `config.json`.
pub const RUN_FORMAT: &str = "narrated.closed-set-run/1";

/// What a closed-set run was asked.
#[derive(Clone, Debug)]
pub struct ClosedSetOptions {
    /// Settings.
    pub config: ClosedSetConfig,
    /// An export folder (`index.json` + shards) with expert intervals.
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
pub struct ClosedSetRun {
    /// Always [`RUN_FORMAT`].
    pub format: String,
    /// Settings.
    pub config: ClosedSetConfig,
    /// Export.
    pub shards: PathBuf,
    /// sha256 of the export's `index.json` (which lists every table's own digest).
    pub shards_sha256: String,
    /// Split.
    pub split: SplitSpec,
    /// Output classes.
    pub classes: Vec<String>,
    /// Input positions, in channel order (9 channels each).
    pub positions: Vec<String>,
}

/// One line of `metrics.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClosedSetEpoch {
    /// 1-based epoch.
    pub epoch: usize,
    /// Mean training cross-entropy.
    pub loss: f64,
    /// Validation window accuracy.
    pub val_accuracy: f64,
    /// Validation window Macro-F1 (the selection criterion).
    pub val_macro_f1: f64,
}

impl EpochLine for ClosedSetEpoch {
    fn epoch(&self) -> usize {
        self.epoch
    }
}

/// Accuracy and Macro-F1 of one granularity.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ClassScores {
    /// Items scored.
    pub n: usize,
    /// Fraction correct.
    pub accuracy: f64,
    /// Macro-F1 over every class of the taxonomy (23 by default; a class absent from
    /// truth and prediction counts as 0), as the narrator's closed-set view and
    /// `narrated eval classes` compute it.
    pub macro_f1: f64,
    /// Macro-F1 over the classes present in the ground truth only.
    pub macro_f1_present: f64,
    /// Those classes (keys).
    pub classes: Vec<String>,
}

/// A part's scores.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PartScores {
    /// Sessions scored.
    pub sessions: usize,
    /// Per window.
    pub windows: ClassScores,
    /// Per expert interval (majority vote of its windows).
    pub intervals: ClassScores,
    /// Temporal localization of the merged windows (class-agnostic, stage 2's measures,
    /// the threshold chosen on validation); none for a missing-sensor evaluation.
    #[serde(default)]
    pub localization: Option<crate::segmenter::eval::Scores>,
}

/// `RUN/report.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClosedSetReport {
    /// Epochs run.
    pub epochs: usize,
    /// Epoch of the kept weights.
    pub best_epoch: usize,
    /// Output classes.
    pub classes: Vec<String>,
    /// Training windows (and how many no position could fill).
    pub train_windows: [usize; 2],
    /// Validation scores.
    pub validation: PartScores,
    /// Test scores (none for a split without a test part).
    pub test: Option<PartScores>,
}

/// Refuses windows too short for `arch`'s convolutions.
pub fn check_window(streams: &Streams, arch: super::Arch) -> Result<()> {
    let samples = (streams.window_s * streams.rate_hz).round() as usize;
    if samples < min_samples(arch) {
        return Err(Error::Invalid(format!(
            "a {} s window at {} Hz has {samples} samples; {} needs at least {}",
            streams.window_s,
            streams.rate_hz,
            arch.title(),
            min_samples(arch)
        )));
    }
    Ok(())
}

/// A part of the split, cut (and, from [`prepare`], normalized).
#[derive(Clone, Debug)]
pub struct Part {
    /// Its sessions.
    pub sessions: BTreeSet<String>,
    /// Its windows.
    pub set: WindowSet,
    /// Its expert intervals with a class.
    pub intervals: Vec<Interval>,
}

fn part(
    streams: &Streams,
    sessions: &BTreeSet<String>,
    allowed: impl Fn(&str, &str) -> bool,
) -> Part {
    Part {
        sessions: sessions.clone(),
        set: streams.cut(sessions, allowed),
        intervals: streams.intervals_of(sessions),
    }
}

/// `[B, L, C]` of windows `idx`.
pub fn batch(set: &WindowSet, idx: &[usize], device: Device) -> Tensor {
    let mut v = Vec::with_capacity(idx.len() * set.len * set.channels);
    for &i in idx {
        v.extend_from_slice(set.window(i));
    }
    crate::nn::tensor::from_f32(
        &v,
        &[idx.len() as i64, set.len as i64, set.channels as i64],
        device,
    )
}

/// The predicted class of every window of `set`, with its probability.
fn predict(net: &Net, set: &WindowSet, device: Device) -> Result<Vec<(i64, f32)>> {
    let _guard = tch::no_grad_guard();
    let mut out = Vec::with_capacity(set.len());
    let all: Vec<usize> = (0..set.len()).collect();
    for idx in all.chunks(256) {
        let p = net
            .forward_t(&batch(set, idx, device), false)
            .softmax(-1, tch::Kind::Float);
        let (prob, class) = p.max_dim(-1, false);
        let class = crate::nn::tensor::to_i64(&class)?;
        let prob = crate::nn::tensor::to_f32(&prob)?;
        out.extend(class.into_iter().zip(prob));
    }
    Ok(out)
}

/// Each interval's class: the majority of the predictions of the windows whose centre
/// lies inside it (ties to the lower class), else the window nearest its middle.
fn vote(set: &WindowSet, pred: &[i64], intervals: &[Interval], classes: usize) -> Vec<i64> {
    let centre = |i: usize| i64::midpoint(set.meta[i].start_ns, set.meta[i].end_ns);
    intervals
        .iter()
        .map(|iv| {
            let of_session: Vec<usize> = (0..set.len())
                .filter(|&i| set.meta[i].session == iv.session)
                .collect();
            let mut counts = vec![0usize; classes];
            for &i in &of_session {
                if (iv.start_ns..iv.end_ns).contains(&centre(i)) {
                    counts[pred[i] as usize] += 1;
                }
            }
            if counts.iter().all(|&c| c == 0) {
                let mid = i64::midpoint(iv.start_ns, iv.end_ns);
                return of_session
                    .iter()
                    .min_by_key(|&&i| (centre(i) - mid).abs())
                    .map_or(-1, |&i| pred[i]);
            }
            let mut best = 0;
            for (c, &n) in counts.iter().enumerate() {
                if n > counts[best] {
                    best = c;
                }
            }
            best as i64
        })
        .collect()
}

/// The number of classes Macro-F1 averages over: the default taxonomy's, plus any class
/// of the data it lacks (a custom taxonomy).
fn taxonomy_classes(classes: &[String]) -> usize {
    let t = narrated_dataset::Taxonomy::default_v1();
    t.len() + classes.iter().filter(|c| t.id_of(c).is_none()).count()
}

fn class_scores(
    truth: &[i64],
    pred: &[i64],
    classes: &[String],
) -> Result<(ClassScores, ConfusionMatrix)> {
    // An interval with no window at all (its session fully masked) counts as wrong: it
    // is scored as `other` unless that is its class, in which case as the next class.
    let to_u16 = |v: &[i64]| -> Vec<u16> { v.iter().map(|&c| c.max(0) as u16).collect() };
    let (t, mut p) = (to_u16(truth), to_u16(pred));
    for (i, &c) in pred.iter().enumerate() {
        if c < 0 {
            p[i] = ((t[i] as usize + 1) % classes.len()) as u16;
        }
    }
    let m = ConfusionMatrix::new(&t, &p, classes.len())
        .map_err(|e| Error::Invalid(format!("scoring: {e}")))?;
    let present: Vec<u16> = t
        .iter()
        .copied()
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    let r: ClassificationReport = m.report(&present);
    let seen: Vec<u16> = t
        .iter()
        .chain(&p)
        .copied()
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    let f1_sum: f64 = m.report(&seen).per_class.iter().map(|c| c.f1).sum();
    Ok((
        ClassScores {
            n: r.n,
            accuracy: r.accuracy.unwrap_or(0.0),
            macro_f1: f1_sum / taxonomy_classes(classes) as f64,
            macro_f1_present: r.macro_f1,
            classes: present
                .iter()
                .map(|&c| classes[usize::from(c)].clone())
                .collect(),
        },
        m,
    ))
}

/// A part scored: its class scores, the interval-level confusion matrix, and the
/// timeline's merged intervals beside the expert ones (for localization).
struct Scored {
    scores: PartScores,
    matrix: ConfusionMatrix,
    gt: Vec<GtEvent>,
    /// The class of each of `gt` (an index into the run's classes).
    gt_class: Vec<usize>,
    pred: Vec<PredEvent>,
}

impl Scored {
    /// The scores with localization at `threshold` (chosen on validation); `classes`: the
    /// run's, which `gt_class` indexes.
    fn localized(mut self, threshold: f64, classes: &[String]) -> (PartScores, ConfusionMatrix) {
        let context = crate::segmenter::windows::WindowSpec::default().context_s;
        let gt_class: Vec<Option<&str>> = self
            .gt_class
            .iter()
            .map(|&c| classes.get(c).map(String::as_str))
            .collect();
        self.scores.localization = Some(crate::segmenter::eval::scores(
            &self.gt, &gt_class, &self.pred, context, threshold,
        ));
        (self.scores, self.matrix)
    }
}

fn score(net: &Net, p: &Part, classes: &[String], device: Device) -> Result<Scored> {
    let predicted = predict(net, &p.set, device)?;
    let pred: Vec<i64> = predicted.iter().map(|p| p.0).collect();
    let (windows, _) = class_scores(&p.set.label, &pred, classes)?;
    let truth: Vec<i64> = p.intervals.iter().map(|iv| iv.class as i64).collect();
    let voted = vote(&p.set, &pred, &p.intervals, classes.len());
    let (intervals, matrix) = class_scores(&truth, &voted, classes)?;
    let other = classes
        .iter()
        .position(|c| c == super::windows::OTHER)
        .unwrap_or(classes.len());
    Ok(Scored {
        scores: PartScores {
            sessions: p.sessions.len(),
            windows,
            intervals,
            localization: None,
        },
        matrix,
        gt: localize::ground_truth(&p.intervals),
        gt_class: p.intervals.iter().map(|iv| iv.class).collect(),
        pred: localize::intervals(&p.set, &predicted, other),
    })
}

/// One training step on windows `x` `[B, L, C]` with classes `y`; the mean cross-entropy.
pub fn step(net: &Net, adam: &mut Adam, x: &Tensor, y: &Tensor) -> f64 {
    let loss =
        net.forward_t(x, true)
            .cross_entropy_loss::<Tensor>(y, None, Reduction::Mean, -100, 0.0);
    adam.zero_grad();
    loss.backward();
    adam.step();
    f64::try_from(&loss).unwrap_or(f64::NAN)
}

/// One shuffled pass over the training windows; the mean cross-entropy.
fn run_epoch(
    net: &Net,
    adam: &mut Adam,
    train: &WindowSet,
    cfg: &ClosedSetConfig,
    epoch: usize,
    device: Device,
) -> f64 {
    let mut rng = SplitMix64::new(cfg.seed).fork(epoch as u64);
    let mut order: Vec<usize> = (0..train.len()).collect();
    for i in (1..order.len()).rev() {
        order.swap(i, rng.below(i + 1));
    }
    device::seed(rng.next_u64());
    let (mut total, mut n) = (0.0, 0usize);
    for idx in order.chunks(cfg.batch.max(1)) {
        let x = batch(train, idx, device);
        let y: Vec<i64> = idx.iter().map(|&i| train.label[i]).collect();
        let y = Tensor::from_slice(&y).to_device(device);
        total += step(net, adam, &x, &y) * idx.len() as f64;
        n += idx.len();
    }
    total / n.max(1) as f64
}

/// What a resumed run may change: how long it trains, and where its export lies.
fn relax(s: &mut ClosedSetRun, n: &ClosedSetRun) {
    s.config.max_epochs = n.config.max_epochs;
    s.config.patience = n.config.patience;
    if s.shards_sha256 == n.shards_sha256 {
        s.shards.clone_from(&n.shards);
    }
}

fn parts_of(streams: &Streams, spec: &SplitSpec) -> Result<(SplitParts, [Part; 3])> {
    if matches!(spec, SplitSpec::Test { .. }) {
        return Err(Error::Invalid(
            "--split test=PATH is for UEA archives; the closed-set baselines take xs:fold=, xsp:fold= or none".into(),
        ));
    }
    let sp = split::resolve(spec, &streams.participants)?;
    let train = part(streams, &sp.train, |s, p| sp.trains(s, p));
    let validation = part(streams, &sp.validation, |s, p| sp.validates(s, p));
    let test = part(streams, &sp.test, |s, p| sp.tests(s, p));
    if train.set.is_empty() || validation.set.is_empty() {
        return Err(Error::Invalid(format!(
            "split {spec}: the baseline needs training and validation windows ({} and {})",
            train.set.len(),
            validation.set.len()
        )));
    }
    Ok((sp, [train, validation, test]))
}

/// The split's training, validation and test parts, normalized by the training part's
/// statistics.
pub fn prepare(streams: &Streams, spec: &SplitSpec) -> Result<[Part; 3]> {
    let (_, mut parts) = parts_of(streams, spec)?;
    let norm = Normalization::fit(&parts[0].set);
    for p in &mut parts {
        norm.apply(&mut p.set);
    }
    Ok(parts)
}

/// Trains (or resumes) one closed-set baseline and scores it; writes `report.json` and the
/// interval-level confusion matrix of the test part (validation without one) as
/// `confusion.csv` and `confusion.svg`.
pub fn train(opts: &ClosedSetOptions, progress: &dyn Progress) -> Result<ClosedSetReport> {
    let streams = Streams::load(&opts.shards, opts.config.window_s)?;
    let digest = crate::nn::inputs::export_digest(&opts.shards)?;
    train_on(&streams, &digest, opts, progress)
}

/// [`train`] on streams already read (`shards_sha256`: the digest of the export's
/// `index.json`, which the run records); a benchmark reads each window length's streams
/// once for all its cells.
pub fn train_on(
    streams: &Streams,
    shards_sha256: &str,
    opts: &ClosedSetOptions,
    progress: &dyn Progress,
) -> Result<ClosedSetReport> {
    let cfg = &opts.config;
    let device = opts.device.resolve()?;
    check_window(streams, cfg.arch)?;
    let [train, validation, test] = prepare(streams, &opts.split)?;
    let run = ClosedSetRun {
        format: RUN_FORMAT.to_owned(),
        config: cfg.clone(),
        shards: opts.shards.clone(),
        shards_sha256: shards_sha256.to_owned(),
        split: opts.split.clone(),
        classes: streams.classes.clone(),
        positions: streams.positions.clone(),
    };
    let mut state: TrainState = crate::nn::run::open(&opts.out, opts.resume, &run, relax)?;
    device::seed(cfg.seed);
    let mut vs = VarStore::new(device);
    let net = Net::new(
        &vs.root(),
        cfg,
        streams.channels() as i64,
        streams.classes.len() as i64,
    );
    let mut adam = state.optimizer(&opts.out, &mut vs, cfg.lr, cfg.weight_decay)?;
    let mut log: Vec<ClosedSetEpoch> = open_log(&opts.out.join("metrics.jsonl"), state.epochs)?;
    let clock = Stopwatch::start(&opts.out, state.epochs > 0);
    progress.start(
        &format!(
            "training {} on {} s windows",
            cfg.arch.title(),
            cfg.window_s
        ),
        Some(cfg.max_epochs as u64),
    );
    progress.advance(state.epochs as u64);
    while state.epochs < cfg.max_epochs && state.bad_epochs < cfg.patience {
        let epoch = state.epochs + 1;
        let loss = run_epoch(&net, &mut adam, &train.set, cfg, epoch, device);
        let val = score(&net, &validation, &streams.classes, device)?.scores;
        let f1 = val.windows.macro_f1;
        if state.record(epoch, f1) {
            save_tensors(&opts.out.join("model.safetensors"), &named(&vs))?;
        }
        state.epochs = epoch;
        state.steps = adam.steps();
        log.push(ClosedSetEpoch {
            epoch,
            loss,
            val_accuracy: val.windows.accuracy,
            val_macro_f1: f1,
        });
        crate::nn::run::save_epoch(
            &opts.out,
            epoch,
            &vs,
            &adam,
            &state,
            &[("metrics.jsonl", log_bytes(&log)?)],
        )?;
        clock.save(&opts.out)?;
        progress.advance(1);
    }
    progress.finish();
    crate::nn::run::load_into(&mut vs, &opts.out.join("model.safetensors"))?;
    let val = score(&net, &validation, &streams.classes, device)?;
    let (threshold, _) = choose_threshold(&val.gt, &val.pred);
    let (validation_scores, val_matrix) = val.localized(threshold, &streams.classes);
    let (test_scores, matrix) = if test.set.is_empty() {
        (None, val_matrix)
    } else {
        let (s, m) =
            score(&net, &test, &streams.classes, device)?.localized(threshold, &streams.classes);
        (Some(s), m)
    };
    write_confusion(&opts.out, &matrix, &streams.classes)?;
    let report = ClosedSetReport {
        epochs: state.epochs,
        best_epoch: state.best_epoch,
        classes: streams.classes.clone(),
        train_windows: [train.set.len(), train.set.dropped],
        validation: validation_scores,
        test: test_scores,
    };
    save_json(&opts.out.join("report.json"), &report)?;
    clock.save(&opts.out)?;
    Ok(report)
}

/// A finished run's kept weights scored on the split's test part with only the positions
/// in `keep` available — the missing-sensor protocol's "train on all, test on a subset":
/// the test sessions that record every position of `keep`, the others' channels zero,
/// normalized with the run's own training statistics.
pub fn evaluate_subset(
    streams: &Streams,
    opts: &ClosedSetOptions,
    keep: &BTreeSet<String>,
) -> Result<PartScores> {
    let device = opts.device.resolve()?;
    let (sp, parts) = parts_of(streams, &opts.split)?;
    let norm = Normalization::fit(&parts[0].set);
    let sessions: BTreeSet<String> = sp
        .test
        .intersection(&streams.sessions_with(keep))
        .cloned()
        .collect();
    let mut test = part(streams, &sessions, |s, p| {
        sp.tests(s, p) && keep.contains(p)
    });
    norm.apply(&mut test.set);
    if test.set.is_empty() {
        return Ok(PartScores::default());
    }
    let mut vs = VarStore::new(device);
    let net = Net::new(
        &vs.root(),
        &opts.config,
        streams.channels() as i64,
        streams.classes.len() as i64,
    );
    crate::nn::run::load_into(&mut vs, &opts.out.join("model.safetensors"))?;
    Ok(score(&net, &test, &streams.classes, device)?.scores)
}

fn write_confusion(out: &Path, m: &ConfusionMatrix, classes: &[String]) -> Result<()> {
    narrated_dataset::write_atomic(out.join("confusion.csv"), m.to_csv(classes).as_bytes())?;
    narrated_dataset::write_atomic(out.join("confusion.svg"), m.to_svg(classes).as_bytes())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baselines::closed_set::windows::WindowMeta;

    fn meta(session: &str, start: i64) -> WindowMeta {
        WindowMeta {
            session: session.into(),
            participant: String::new(),
            start_ns: start,
            end_ns: start + 10,
        }
    }

    use crate::segmenter::data::IntervalRow;
    use crate::tokenizer::data::{CHANNELS, ChunkMeta, Chunks};
    use narrated_dataset::NoProgress;

    const HALF: usize = 15;
    const SLOTS: u32 = 40;
    const SEC: i64 = 1_000_000_000;

    /// Four participants, one 20 s session each at 30 Hz on one wrist: 4 s of sitting
    /// (noise) then 4 s of walking (a 2 Hz swing), over and over; `flip` relabels the
    /// sessions it names (walk ↔ sit) without touching their signals.
    fn synthetic(flip: &[&str]) -> Streams {
        let mut chunks = Chunks {
            len: HALF,
            rate_hz: 30.0,
            ..Chunks::default()
        };
        let mut rows = Vec::new();
        let mut rng = SplitMix64::new(7);
        for p in 1..=4 {
            let session = format!("P0{p}_s1");
            for k in 0..SLOTS {
                let walking = (k / 8) % 2 == 1;
                let mut v = vec![0f32; CHANNELS * HALF];
                for t in 0..HALF {
                    let time = f64::from(k) * 0.5 + t as f64 / 30.0;
                    let swing = if walking {
                        (std::f64::consts::TAU * 2.0 * time).sin()
                    } else {
                        0.0
                    };
                    for ch in 0..CHANNELS {
                        v[ch * HALF + t] =
                            (swing * (ch % 3 + 1) as f64 + 0.1 * rng.normal()) as f32;
                    }
                }
                chunks.x.extend(v);
                chunks.groups.push([true; 3]);
                chunks.meta.push(ChunkMeta {
                    session: session.clone(),
                    participant: format!("P0{p}"),
                    position: "wrist_r".into(),
                    index: k,
                    start_ns: i64::from(k) * SEC / 2,
                    label: None,
                });
            }
            for seg in 0..5 {
                let walk = seg % 2 == 1;
                let class = usize::from(walk != flip.contains(&session.as_str()));
                rows.push(IntervalRow {
                    session: session.clone(),
                    id: seg,
                    start_ns: seg as i64 * 4 * SEC,
                    end_ns: (seg as i64 + 1) * 4 * SEC,
                    class: Some(class),
                });
            }
        }
        Streams::from_chunks(1.0, chunks, vec!["sit".into(), "walk".into()], rows)
    }

    fn options(out: &Path, epochs: usize, resume: bool) -> ClosedSetOptions {
        ClosedSetOptions {
            config: ClosedSetConfig {
                arch: super::super::Arch::TinyHar,
                window_s: 1.0,
                max_epochs: epochs,
                patience: 100,
                batch: 16,
                ..ClosedSetConfig::default()
            },
            shards: "synthetic".into(),
            split: SplitSpec::Xs { fold: "P04".into() },
            out: out.to_owned(),
            resume,
            device: DeviceChoice::Cpu,
        }
    }

    #[test]
    fn parts_hold_disjoint_participants_and_each_window_stays_in_its_session() {
        let streams = synthetic(&[]);
        let (_, parts) = parts_of(&streams, &SplitSpec::Xs { fold: "P04".into() }).unwrap();
        let who = |p: &Part| -> BTreeSet<String> {
            p.set.meta.iter().map(|m| m.participant.clone()).collect()
        };
        let [train, validation, test] = &parts;
        assert_eq!(who(test), BTreeSet::from(["P04".to_owned()]));
        assert!(!validation.set.is_empty() && !train.set.is_empty());
        assert!(who(train).is_disjoint(&who(test)) && who(train).is_disjoint(&who(validation)));
        assert!(who(validation).is_disjoint(&who(test)));
        for p in &parts {
            assert!(p.set.meta.iter().all(|m| p.sessions.contains(&m.session)));
            // 40 half-window slots make 39 overlapping windows per session, none across two.
            assert_eq!(p.set.len(), 39 * p.sessions.len());
            assert!(
                p.intervals
                    .iter()
                    .all(|iv| p.sessions.contains(&iv.session))
            );
        }
        // Per session: windows start every 0.5 s; 4 s segments alternate sit, walk.
        let first: Vec<i64> = train.set.label[..16].to_vec();
        assert_eq!(
            first,
            [0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1, 1, 0],
            "ties to the lower class"
        );
    }

    #[test]
    fn a_resumed_run_ends_in_the_same_bytes_and_the_test_part_decides_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b, c) = (
            dir.path().join("a"),
            dir.path().join("b"),
            dir.path().join("c"),
        );
        let streams = synthetic(&[]);
        let whole = train_on(&streams, "x", &options(&a, 4, false), &NoProgress).unwrap();
        train_on(&streams, "x", &options(&b, 2, false), &NoProgress).unwrap();
        fs_err::remove_file(b.join("report.json")).unwrap();
        let resumed = train_on(&streams, "x", &options(&b, 4, true), &NoProgress).unwrap();
        assert_eq!(resumed, whole);
        for f in [
            "metrics.jsonl",
            "model.safetensors",
            "report.json",
            "confusion.csv",
        ] {
            assert_eq!(
                fs_err::read(a.join(f)).unwrap(),
                fs_err::read(b.join(f)).unwrap(),
                "{f}"
            );
        }
        // The held-out participant's labels flipped: the same epochs, the same weights
        // kept — only the test scores move.
        let flipped = train_on(
            &synthetic(&["P04_s1"]),
            "x",
            &options(&c, 4, false),
            &NoProgress,
        )
        .unwrap();
        for f in ["metrics.jsonl", "model.safetensors"] {
            assert_eq!(
                fs_err::read(a.join(f)).unwrap(),
                fs_err::read(c.join(f)).unwrap(),
                "{f}"
            );
        }
        assert_eq!(
            (flipped.validation.clone(), flipped.best_epoch),
            (whole.validation.clone(), whole.best_epoch)
        );
        let acc = |r: &ClosedSetReport| r.test.as_ref().unwrap().windows.accuracy;
        assert!(
            acc(&whole) > 0.8,
            "a separable signal is learnt: {:?}",
            whole.test
        );
        assert!(acc(&flipped) < 0.3, "{:?}", flipped.test);
    }

    #[test]
    fn an_interval_takes_the_majority_of_the_windows_centred_in_it() {
        let set = WindowSet {
            meta: vec![
                meta("a", 0),
                meta("a", 5),
                meta("a", 10),
                meta("a", 15),
                meta("b", 0),
            ],
            ..WindowSet::default()
        };
        // Centres 5, 10, 15, 20 in session a; 5 in b.
        let pred = vec![1, 2, 2, 0, 1];
        let iv = |s: &str, a, b| Interval {
            session: s.into(),
            start_ns: a,
            end_ns: b,
            class: 0,
        };
        let voted = vote(
            &set,
            &pred,
            &[
                iv("a", 0, 16),
                iv("a", 18, 19),
                iv("b", 0, 3),
                iv("c", 0, 3),
            ],
            3,
        );
        assert_eq!(
            voted,
            vec![2, 0, 1, -1],
            "majority; nearest centre; the only window; none"
        );
        let classes: Vec<String> = ["sit", "walk", "other"].map(String::from).to_vec();
        let (s, _) = class_scores(&[0, 0, 1, 2], &voted.clone(), &classes).unwrap();
        assert_eq!(s.n, 4);
        assert!((s.accuracy - 0.5).abs() < 1e-12, "{s:?}");
        // F1: sit 0.5, walk 1, other 0 — over the 3 present, and over the 23 of the taxonomy.
        assert!((s.macro_f1_present - 0.5).abs() < 1e-12, "{s:?}");
        assert!((s.macro_f1 - 1.5 / 23.0).abs() < 1e-12, "{s:?}");
    }
}
