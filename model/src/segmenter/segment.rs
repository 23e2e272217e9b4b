//! `narrated segment`: a trained segmenter applied to every session of a token folder,
//! one timeline per session.
//!
//! `PRED/<session>.jsonl` holds the proposals above the run's threshold (chosen on
//! validation when the run was trained), sorted by start, one per line in the format
//! `narrated eval detection --pred` reads — `session`, `start`, `end` (session-clock
//! seconds), `score` — plus `identity` (the unit embedding) and `window` (the index of
//! the window whose query gave the score) and `fragments` (proposals fused into it).
//! `PRED/summary.json` names the run, the threshold and counts per session. The folder
//! appears whole or not at all. With a session store, each session's timeline also
//! becomes its folder's `predictions.arrow` (the same rows, nanoseconds on the session
//! clock), the table stage 3 and the annotation editor read.

use super::config::SegmenterTrainConfig;
use super::data::{Batcher, Grid, Timelines};
use super::infer::{Proposal, postprocess, propose};
use super::model::Segmenter;
use super::train::{RUN_FORMAT, RunConfig, TrainReport};
use crate::nn::checkpoint::save_json;
use crate::{Error, Result};
use narrated_dataset::{Interval, Prediction, Predictions, Progress, SessionDir, StagedDir};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use tch::{Device, nn::VarStore};

/// A trained segmenter loaded from its run folder (best weights, chosen threshold).
pub struct TrainedSegmenter {
    /// What it was trained with.
    pub run: RunConfig,
    /// Its closing report (threshold).
    pub report: TrainReport,
    /// The network.
    pub model: Segmenter,
    /// Its variables.
    pub vs: VarStore,
}

impl TrainedSegmenter {
    /// Loads `RUN/config.json`, `RUN/report.json` and `RUN/model.safetensors`.
    pub fn load(run_dir: &Path, device: Device) -> Result<Self> {
        let (run, report): (RunConfig, TrainReport) = crate::nn::run::load_finished(
            run_dir,
            RUN_FORMAT,
            |r: &RunConfig| r.format.as_str(),
            "narrated train segmenter",
        )?;
        let mut vs = VarStore::new(device);
        let model = Segmenter::new(&vs.root(), run.network);
        crate::nn::run::load_into(&mut vs, &run_dir.join("model.safetensors"))?;
        vs.freeze();
        Ok(Self {
            run,
            report,
            model,
            vs,
        })
    }

    /// Checks that `tokens` can be read by this model: same tokenizer, same codebook and
    /// chunk, no position it has never seen.
    pub fn check(&self, tokens_dir: &Path, data: &Timelines) -> Result<()> {
        let json = tokens_dir.join("tokens.json");
        let same_run = match (
            fs_err::canonicalize(&data.meta.run),
            fs_err::canonicalize(&self.run.tokenizer),
        ) {
            (Ok(a), Ok(b)) => a == b,
            _ => data.meta.run == self.run.tokenizer,
        };
        if !same_run {
            return Err(Error::Model {
                path: json,
                message: format!(
                    "tokens made by the tokenizer {}, but the segmenter was trained on tokens \
                     of {}; tokenize with that run",
                    data.meta.run.display(),
                    self.run.tokenizer.display()
                ),
            });
        }
        if data.meta.codebook as i64 != self.run.network.codebook
            || (data.meta.chunk_s - self.run.chunk_s).abs() > 1e-9
        {
            return Err(Error::Model {
                path: json,
                message: format!(
                    "codebook {} and {} s chunks, the segmenter expects {} and {} s",
                    data.meta.codebook,
                    data.meta.chunk_s,
                    self.run.network.codebook,
                    self.run.chunk_s
                ),
            });
        }
        let unseen: std::collections::BTreeSet<&str> = data
            .sessions
            .iter()
            .flat_map(|s| s.tracks.iter().map(|t| t.position.as_str()))
            .filter(|p| !self.run.positions.contains(*p))
            .collect();
        if !unseen.is_empty() {
            return Err(Error::Model {
                path: tokens_dir.join("tokens.arrow"),
                message: format!(
                    "positions the segmenter never saw in training: {} (it knows {}); \
                     pass --positions to leave them out",
                    unseen.into_iter().collect::<Vec<_>>().join(", "),
                    self.run
                        .positions
                        .iter()
                        .cloned()
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            });
        }
        Ok(())
    }

    /// Its settings.
    #[must_use]
    pub const fn config(&self) -> &SegmenterTrainConfig {
        &self.run.segmenter
    }
}

/// One line of `PRED/<session>.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PredictionLine {
    /// Session id.
    pub session: String,
    /// Start, session-clock seconds.
    pub start: f64,
    /// End, session-clock seconds.
    pub end: f64,
    /// Confidence.
    pub score: f64,
    /// Unit identity embedding.
    pub identity: Vec<f32>,
    /// Index of the window whose query gave the score.
    pub window: usize,
    /// Proposals fused into this one.
    pub fragments: usize,
}

/// `PRED/summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SegmentSummary {
    /// The segmenter run.
    pub model: PathBuf,
    /// The tokens segmented.
    pub tokens: PathBuf,
    /// The threshold applied (from the run, chosen on validation).
    pub threshold: f64,
    /// Proposals per session.
    pub sessions: BTreeMap<String, usize>,
    /// Seconds of segmentation (model and post-processing, not reading).
    pub seconds: f64,
}

/// Per session, its output lines.
pub type SessionLines = Vec<(String, Vec<PredictionLine>)>;

/// Segments every session of `data` (read from `tokens_dir`, checked against the run's
/// tokenizer here) with the run in `run_dir`; returns per session its proposals on the
/// session clock.
pub fn segment(
    run_dir: &Path,
    tokens_dir: &Path,
    data: &Timelines,
    device: Device,
    progress: &dyn Progress,
) -> Result<(SessionLines, SegmentSummary)> {
    let trained = TrainedSegmenter::load(run_dir, device)?;
    trained.check(tokens_dir, data)?;
    let cfg = trained.config();
    let grid = Grid::new(&cfg.windows, data.meta.chunk_s, &[cfg.inference.stride_s])?;
    let batcher = Batcher {
        timelines: &data.sessions,
        grid,
        codebook: data.meta.codebook,
        classes: &data.classes,
        device,
    };
    let threshold = trained.report.threshold;
    let started = std::time::Instant::now();
    progress.start("segmenting", Some(data.sessions.len() as u64));
    let mut out = Vec::new();
    let mut counts = BTreeMap::new();
    for (s, tl) in data.sessions.iter().enumerate() {
        let props: Vec<Proposal> = postprocess(
            propose(&trained.model, &batcher, &cfg.windows, &cfg.inference, s)?,
            &cfg.inference,
        );
        let origin = tl.origin_ns as f64 * 1e-9;
        let lines: Vec<PredictionLine> = props
            .into_iter()
            .filter(|p| p.score >= threshold)
            .map(|p| PredictionLine {
                session: tl.session.clone(),
                start: origin + p.start_s,
                end: origin + p.end_s,
                score: p.score,
                identity: p.identity,
                window: p.window,
                fragments: p.fragments,
            })
            .collect();
        counts.insert(tl.session.clone(), lines.len());
        out.push((tl.session.clone(), lines));
        progress.advance(1);
    }
    progress.finish();
    let summary = SegmentSummary {
        model: run_dir.to_owned(),
        tokens: tokens_dir.to_owned(),
        threshold,
        sessions: counts,
        seconds: started.elapsed().as_secs_f64(),
    };
    Ok((out, summary))
}

/// `narrated segment --out`: writes `out/<session>.jsonl` and `out/summary.json` whole or
/// not at all.
pub fn write_folder(out: &Path, sessions: &SessionLines, summary: &SegmentSummary) -> Result<()> {
    let staged = StagedDir::new(out)?;
    for (session, lines) in sessions {
        let mut bytes = Vec::new();
        for l in lines {
            serde_json::to_writer(&mut bytes, l).map_err(|e| Error::Invalid(e.to_string()))?;
            bytes.push(b'\n');
        }
        narrated_dataset::write_atomic(staged.path().join(format!("{session}.jsonl")), &bytes)?;
    }
    save_json(&staged.path().join("summary.json"), summary)?;
    staged.commit()?;
    Ok(())
}

/// The session folders of `store` the timelines go to, opened (validated) before anything
/// is written, so a session missing from the store fails with the store untouched.
pub fn store_sessions<T>(store: &Path, sessions: &[(String, T)]) -> Result<Vec<SessionDir>> {
    sessions
        .iter()
        .map(|(session, _)| Ok(SessionDir::open(&store.join(session))?))
        .collect()
}

/// `narrated segment --store`: each session's timeline as the `predictions` table of its
/// folder (`dirs`, from [`store_sessions`]), replacing what an earlier run wrote there.
pub fn write_store(
    dirs: &[SessionDir],
    sessions: &SessionLines,
    summary: &SegmentSummary,
) -> Result<()> {
    for (dir, (_, lines)) in dirs.iter().zip(sessions) {
        let rows = lines
            .iter()
            .map(|l| Prediction {
                interval: Interval::from_secs(l.start, l.end),
                score: l.score,
                identity: l.identity.clone(),
                window: u32::try_from(l.window).unwrap_or(u32::MAX),
                fragments: u32::try_from(l.fragments).unwrap_or(u32::MAX),
                caption: None,
                class_key: None,
            })
            .collect();
        dir.write_predictions(&Predictions {
            model: summary.model.display().to_string(),
            threshold: summary.threshold,
            rows,
        })?;
    }
    Ok(())
}
