//! `narrated narrate`: the whole model on a token folder — stage 2's timeline (or the
//! intervals given in a file, [`super::given`]), then a caption and its class for every
//! event of it.
//!
//! `OUT/<session>.jsonl` holds one line per event, sorted by start: the segmenter's
//! fields (`session`, `start`, `end` on the session clock, `score`, `identity`,
//! `window`, `fragments`), then `caption` and `class_key` with `class_from` (how the
//! class was found, [`ClassFrom`]); `narrated eval captions --pred` reads it.
//! `OUT/summary.json` names both runs, the LM and the counts. The folder appears whole or
//! not at all; with a session store, each timeline also replaces its session's
//! `predictions.arrow`, captions and classes filled.

use super::classes::{ClassFrom, ClassMapper};
use super::config::Decoding;
use super::events::CaptionEvent;
use super::hand::arm_activity;
use super::memory::{MEMORY_FILE, Memory};
use super::model::Narrator;
use super::score::Captioner;
use super::train::{RUN_FORMAT, RunConfig, TrainReport};
use crate::lm::LanguageModel;
use crate::lm::precision::Precision;
use crate::nn::checkpoint::save_json;
use crate::segmenter::data::Timelines;
use crate::segmenter::segment::{self, PredictionLine};
use crate::{Error, Result};
use narrated_dataset::{
    Interval, Prediction, Predictions, Progress, SessionDir, StagedDir, Taxonomy,
};
use narrated_eval::text::TextEncoder;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use tch::Device;
use tch::nn::VarStore;

/// A trained narrator loaded from its run folder, with its frozen LM.
pub struct TrainedNarrator {
    /// What it was trained with.
    pub run: RunConfig,
    /// The Q-Former.
    pub narrator: Narrator,
    /// Its variables.
    pub vs: VarStore,
    /// The LM it was trained into.
    pub lm: LanguageModel,
    /// The training events its prompts recall from (`RUN/memory.json`), when it was
    /// trained with a retrieval-augmented prompt.
    pub memory: Option<Memory>,
}

/// The finished narrator run's configuration (`RUN/config.json`, checked).
pub fn run_config(run_dir: &Path) -> Result<RunConfig> {
    let (run, _): (RunConfig, TrainReport) = crate::nn::run::load_finished(
        run_dir,
        RUN_FORMAT,
        |r: &RunConfig| r.format.as_str(),
        "narrated train narrator",
    )?;
    Ok(run)
}

impl TrainedNarrator {
    /// Loads `RUN/config.json` and `RUN/model.safetensors`, and the LM from `lm` (the
    /// run's own path when `None`), which must be the file the run was trained with, its
    /// products in `precision`.
    pub fn load(
        run_dir: &Path,
        lm: Option<&Path>,
        device: Device,
        precision: Precision,
    ) -> Result<Self> {
        let run = run_config(run_dir)?;
        let lm_path = lm.unwrap_or(&run.lm);
        let digest = narrated_release::sha256_hex(&fs_err::read(lm_path)?);
        if digest != run.lm_sha256 {
            return Err(Error::Model {
                path: lm_path.to_owned(),
                message: format!(
                    "not the language model the narrator was trained into (sha256 {digest}, \
                     the run's {}); pass the run's LM with --lm",
                    run.lm_sha256
                ),
            });
        }
        let lm = LanguageModel::open_with(lm_path, device, precision)?;
        let mut vs = VarStore::new(device);
        let narrator = super::train::network(&vs.root(), &run);
        crate::nn::run::load_into(&mut vs, &run_dir.join("model.safetensors"))?;
        vs.freeze();
        let memory = (run.narrator.recall.k > 0)
            .then(|| load_memory(run_dir, &run))
            .transpose()?;
        Ok(Self {
            run,
            narrator,
            vs,
            lm,
            memory,
        })
    }

    /// Gives a handedness-gated memory ([`crate::narrator::hand`]) the arm activity of
    /// the sessions to be captioned, read from their export `shards`; nothing to do for
    /// a run without the gate. `run_dir` is the run, for the error; a session of
    /// `sessions` the export has no arm activity of (no arm position on both sides, or
    /// not in the export) is read as it is, with a warning.
    ///
    /// # Errors
    /// The gate is on and `shards` is `None`, or the shards are unreadable.
    pub fn read_hands(
        &mut self,
        run_dir: &Path,
        shards: Option<&Path>,
        sessions: &[&str],
    ) -> Result<()> {
        if let Some(memory) = self.memory.as_mut().filter(|m| m.hand()) {
            let shards = shards.ok_or_else(|| Error::Model {
                path: run_dir.join(MEMORY_FILE),
                message: "the memory gates by handedness (trained with --recall-hand) and reads \
                          each session's arm activity from its export: give the shards the \
                          tokens were made from (--data)"
                    .into(),
            })?;
            let activity = arm_activity(shards)?;
            for session in sessions.iter().filter(|s| !activity.contains_key(**s)) {
                tracing::warn!(
                    "{session}: no arm activity in {} (no arm position on both sides): the \
                     handedness gate reads its arms as they are",
                    shards.display()
                );
            }
            memory.set_query_hands(&activity);
        }
        Ok(())
    }

    /// What captions the events of `data` as `narrated narrate` does (the run's settings, as
    /// its closing pass captions: `train::captioner`), with `draft` tokens checked a decoding step and
    /// `decoding` (the run's when `None`).
    pub fn captioner<'a>(
        &'a self,
        data: &'a Timelines,
        device: Device,
        draft: usize,
        decoding: Option<Decoding>,
    ) -> Result<Captioner<'a>> {
        if self.memory.as_ref().is_some_and(Memory::awaits_hands) {
            return Err(Error::Invalid(
                "the narrator's memory gates by handedness: read the sessions' arm activity \
                 first (TrainedNarrator::read_hands)"
                    .into(),
            ));
        }
        let captioner = super::train::captioner(
            &self.narrator,
            &self.lm,
            &data.sessions,
            &self.run,
            self.memory.as_ref(),
            device,
        )?;
        Ok(Captioner {
            draft,
            decoding: decoding.unwrap_or(captioner.decoding),
            ..captioner
        })
    }
}

/// `RUN/memory.json`, which must read events as the run does.
fn load_memory(run_dir: &Path, run: &RunConfig) -> Result<Memory> {
    let path = run_dir.join(MEMORY_FILE);
    let memory = Memory::load(&path)?;
    let r = memory.reading();
    if r.codebook != run.codebook
        || (r.chunk_s - run.chunk_s).abs() > 1e-9
        || r.max_chunks != run.narrator.max_chunks
    {
        return Err(Error::Model {
            path,
            message: format!(
                "reads codebook {}, {} s chunks, {} chunks an event; the run {}, {} s, {}",
                r.codebook,
                r.chunk_s,
                r.max_chunks,
                run.codebook,
                run.chunk_s,
                run.narrator.max_chunks
            ),
        });
    }
    Ok(memory)
}

/// One line of `OUT/<session>.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NarratedLine {
    /// The segmenter's event, or a given interval (its score or 1, an empty identity,
    /// window 0, one fragment).
    #[serde(flatten)]
    pub event: PredictionLine,
    /// The caption (greedy, or reranked: [`NarrateSummary::decoding`]), normalized.
    pub caption: String,
    /// Its taxonomy class.
    pub class_key: String,
    /// How the class was found.
    pub class_from: ClassFrom,
}

/// `OUT/summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NarrateSummary {
    /// The segmenter run (none: the events were given).
    pub segmenter: Option<PathBuf>,
    /// The file of the given events, when stage 2 did not run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub intervals: Option<PathBuf>,
    /// The narrator run.
    pub narrator: PathBuf,
    /// The LM file.
    pub lm: PathBuf,
    /// The tokens narrated (none: made from `recordings` in a scratch folder).
    pub tokens: Option<PathBuf>,
    /// The store sessions and raw recordings named, when the tokens were made from them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub recordings: Vec<PathBuf>,
    /// The segmenter's threshold (none: the events were given).
    pub threshold: Option<f64>,
    /// How the captions were chosen.
    #[serde(default)]
    pub decoding: Decoding,
    /// The LM's matrix products (written when not f32).
    #[serde(default, skip_serializing_if = "Precision::is_f32")]
    pub lm_precision: Precision,
    /// Events per session.
    pub sessions: BTreeMap<String, usize>,
    /// Events per class.
    pub classes: BTreeMap<String, usize>,
    /// Seconds of segmentation and captioning.
    pub seconds: f64,
}

/// Where the events to caption come from.
#[derive(Clone, Copy, Debug)]
pub enum EventSource<'a> {
    /// Stage 2: the proposals of this segmenter run above its threshold.
    Segmenter(&'a Path),
    /// The intervals of this JSON-lines file ([`super::given`]).
    Given(&'a Path),
}

/// What [`narrate`] reads.
pub struct NarrateOptions<'a> {
    /// The events.
    pub events: EventSource<'a>,
    /// The narrator run.
    pub narrator: &'a Path,
    /// The LM (the narrator run's when `None`).
    pub lm: Option<&'a Path>,
    /// The tokens folder `data` was read from.
    pub tokens: &'a Path,
    /// The export the tokens were made from, when known: a narrator whose memory gates
    /// by handedness reads the sessions' arm activity from it, and needs it.
    pub shards: Option<&'a Path>,
    /// Its sessions, of the positions and sessions to narrate.
    pub data: &'a Timelines,
    /// The taxonomy of the closed-set view.
    pub taxonomy: &'a Taxonomy,
    /// The sentence encoder of the class fallback (none: the fallback class).
    pub encoder: Option<&'a TextEncoder>,
    /// Where tensors go.
    pub device: Device,
    /// Most recalled-caption tokens checked per decoding step ([`Captioner::draft`]).
    pub draft: usize,
    /// The decoding (the narrator run's when `None`).
    pub decoding: Option<Decoding>,
    /// The LM's matrix products ([`Precision`]).
    pub lm_precision: Precision,
}

/// Per session, its narrated events.
pub type NarratedSessions = Vec<(String, Vec<NarratedLine>)>;

/// The tokens must be of the narrator's tokenizer, codebook and chunk.
fn check_tokens(tokens: &Path, data: &Timelines, run: &RunConfig) -> Result<()> {
    if data.meta.codebook != run.codebook || (data.meta.chunk_s - run.chunk_s).abs() > 1e-9 {
        return Err(Error::Model {
            path: tokens.join("tokens.json"),
            message: format!(
                "codebook {} and {} s chunks, the narrator expects {} and {} s",
                data.meta.codebook, data.meta.chunk_s, run.codebook, run.chunk_s
            ),
        });
    }
    let same_tokenizer = match (
        fs_err::canonicalize(&data.meta.run),
        fs_err::canonicalize(&run.tokenizer),
    ) {
        (Ok(a), Ok(b)) => a == b,
        _ => data.meta.run == run.tokenizer,
    };
    if !same_tokenizer {
        return Err(Error::Model {
            path: tokens.join("tokens.json"),
            message: format!(
                "tokens made by the tokenizer {}, but the narrator was trained on tokens of {}",
                data.meta.run.display(),
                run.tokenizer.display()
            ),
        });
    }
    Ok(())
}

/// The events to caption of session `s` of `data`: `lines` (on the session clock) on its
/// token clock, with no references.
#[must_use]
pub fn caption_events(data: &Timelines, s: usize, lines: &[PredictionLine]) -> Vec<CaptionEvent> {
    let origin = data.sessions[s].origin_ns as f64 * 1e-9;
    lines
        .iter()
        .map(|l| CaptionEvent {
            session: s,
            start_s: l.start - origin,
            end_s: l.end - origin,
            references: Vec::new(),
            class: None,
        })
        .collect()
}

/// Segments (or reads the given events of) and captions every session of `opts.data`.
pub fn narrate(
    opts: &NarrateOptions<'_>,
    progress: &dyn Progress,
) -> Result<(NarratedSessions, NarrateSummary)> {
    let started = std::time::Instant::now();
    let mut trained =
        TrainedNarrator::load(opts.narrator, opts.lm, opts.device, opts.lm_precision)?;
    let data = opts.data;
    let sessions: Vec<&str> = data.sessions.iter().map(|t| t.session.as_str()).collect();
    trained.read_hands(opts.narrator, opts.shards, &sessions)?;
    check_tokens(opts.tokens, data, &trained.run)?;
    let (timelines_lines, threshold) = match opts.events {
        EventSource::Segmenter(run) => {
            let (lines, summary) = segment::segment(run, opts.tokens, data, opts.device, progress)?;
            (lines, Some(summary.threshold))
        }
        EventSource::Given(file) => {
            let (lines, report) = super::given::read(file, data)?;
            super::given::warn(file, &report);
            (lines, None)
        }
    };
    let mapper = ClassMapper::new(opts.taxonomy, opts.encoder)?;
    let index = data.index();
    let captioner = trained.captioner(data, opts.device, opts.draft, opts.decoding)?;
    let total: usize = timelines_lines.iter().map(|(_, l)| l.len()).sum();
    progress.start("captioning events", Some(total as u64));
    let mut out = Vec::with_capacity(timelines_lines.len());
    let mut classes: BTreeMap<String, usize> = BTreeMap::new();
    for (session, lines) in timelines_lines {
        let events = caption_events(data, index[session.as_str()], &lines);
        let captions = captioner.caption(&events, progress)?;
        let mut narrated = Vec::with_capacity(lines.len());
        for (event, caption) in lines.into_iter().zip(captions) {
            let class = mapper.map(&caption)?;
            *classes.entry(class.key.clone()).or_default() += 1;
            narrated.push(NarratedLine {
                event,
                caption,
                class_key: class.key,
                class_from: class.from,
            });
        }
        out.push((session, narrated));
    }
    progress.finish();
    let (segmenter, intervals) = match opts.events {
        EventSource::Segmenter(run) => (Some(run.to_owned()), None),
        EventSource::Given(file) => (None, Some(file.to_owned())),
    };
    let summary = NarrateSummary {
        segmenter,
        intervals,
        narrator: opts.narrator.to_owned(),
        lm: opts
            .lm
            .map_or_else(|| trained.run.lm.clone(), Path::to_owned),
        tokens: Some(opts.tokens.to_owned()),
        recordings: Vec::new(),
        threshold,
        decoding: captioner.decoding,
        lm_precision: opts.lm_precision,
        sessions: out.iter().map(|(s, l)| (s.clone(), l.len())).collect(),
        classes,
        seconds: started.elapsed().as_secs_f64(),
    };
    Ok((out, summary))
}

/// `narrated narrate --out`: `out/<session>.jsonl` and `out/summary.json`, whole or not
/// at all.
pub fn write_folder(
    out: &Path,
    sessions: &NarratedSessions,
    summary: &NarrateSummary,
) -> Result<()> {
    let staged = StagedDir::new(out)?;
    for (session, lines) in sessions {
        narrated_dataset::write_atomic(
            staged.path().join(format!("{session}.jsonl")),
            &crate::nn::run::log_bytes(lines)?,
        )?;
    }
    save_json(&staged.path().join("summary.json"), summary)?;
    staged.commit()?;
    Ok(())
}

/// `narrated narrate --store`: each timeline as its session's `predictions` table, the
/// captions and classes filled; given events are named by their file (`given:FILE`) and
/// have no threshold (0).
pub fn write_store(
    dirs: &[SessionDir],
    sessions: &NarratedSessions,
    summary: &NarrateSummary,
) -> Result<()> {
    for (dir, (_, lines)) in dirs.iter().zip(sessions) {
        let rows = lines
            .iter()
            .map(|l| Prediction {
                interval: Interval::from_secs(l.event.start, l.event.end),
                score: l.event.score,
                identity: l.event.identity.clone(),
                window: u32::try_from(l.event.window).unwrap_or(u32::MAX),
                fragments: u32::try_from(l.event.fragments).unwrap_or(u32::MAX),
                caption: Some(l.caption.clone()),
                class_key: Some(l.class_key.clone()),
            })
            .collect();
        let events = match (&summary.segmenter, &summary.intervals) {
            (Some(run), _) => run.display().to_string(),
            (None, Some(file)) => format!("given:{}", file.display()),
            (None, None) => "given".to_owned(),
        };
        dir.write_predictions(&Predictions {
            model: format!("{events} + {}", summary.narrator.display()),
            threshold: summary.threshold.unwrap_or(0.0),
            rows,
        })?;
    }
    Ok(())
}
