//! `narrated narrate`.

mod recordings;

use crate::commands::model_data::DeviceArgs;
use crate::commands::segment::SelectionArgs;
use crate::output::Output;
use crate::progress::Bars;
use crate::settings::Settings;
use anyhow::Context;
use clap::Args;
use narrated_eval::text::TextEncoder;
use narrated_model::lm::precision::Precision;
use narrated_model::narrator::Decoding;
use narrated_model::narrator::joint::SEGMENTER as JOINT_SEGMENTER;
use narrated_model::narrator::narrate::{self, EventSource, NarrateOptions};
use narrated_model::narrator::score::DRAFT_TOKENS;
use narrated_weights::registry;
use std::path::PathBuf;
use std::process::ExitCode;

/// Narrate recordings: the activity events (stage 2) with a caption and its class for
/// each (stage 3).
///
/// RECORDING… are store sessions, stores (every session in them) or raw recording
/// folders; raw folders are ingested into --store first (as `narrated ingest` does,
/// without transcription; later runs name the stored session). The sessions are
/// exported and tokenized with the narrator's tokenizer run in a scratch folder, and
/// each session's `predictions.arrow` in its store folder is replaced with the narrated
/// timeline (the store's table of model proposals, which `narrated annotate` shows as
/// its model tier). With --tokens instead, a `narrated tokenize` folder is narrated as it
/// is, and the store is written only with --store.
///
/// Writes OUT/<session>.jsonl — one line per event, sorted by start: session, start, end
/// (session-clock seconds), score, identity, window, fragments, caption, class_key and
/// class_from (rules: the taxonomy's verb rules; embedding: the nearest class
/// description by MiniLM where the rules find no verb; fallback: neither) — and
/// OUT/summary.json. Captions are greedy, lowercased and stripped. The tokens must come
/// from the tokenizer run both models were trained on. The folder appears whole or not
/// at all.
///
/// --model RUN names a jointly trained model (`narrated train narrator --joint`): the
/// narrator in RUN and the segmenter trained with it in RUN/segmenter. --segmenter and
/// --narrator name two separately trained runs instead.
///
/// --intervals FILE captions the intervals of FILE instead of stage 2's: JSON lines
/// {"session","start","end"} on the session clock in seconds, "score" optional (the
/// format `narrated segment` writes and `narrated eval detection` reads) — hand-made
/// intervals, another detector's, or the ground truth (dense captioning's protocol with
/// ground-truth proposals). No segmenter runs; --model RUN then gives its narrator.
/// Lines of sessions not narrated are left out with a warning; a file with none of the
/// narrated sessions' is refused.
///
/// Examples:
///   narrated narrate store/P07_s1 --model runs/model --out narrated/
///   narrated narrate store/P07_s1 --segmenter runs/seg --narrator runs/cap --out narrated/
///   narrated narrate raw/P09_s1 --store store/ --segmenter runs/seg --narrator runs/cap
///   narrated narrate --segmenter runs/seg --narrator runs/cap --tokens tokens/ --out narrated/
///   narrated narrate --segmenter runs/seg --narrator runs/cap --tokens tokens/ --store store/
///   narrated narrate --segmenter runs/seg --narrator runs/cap --tokens tokens/ --sessions P03_s1 --out n/
///   narrated narrate store/P07_s1 --narrator runs/cap --intervals mine.jsonl --out narrated/
///   narrated narrate --segmenter runs/seg --narrator runs/cap --tokens tokens/ --out n/ \
///       --taxonomy shards/taxonomy.toml --positions wrist_r,pelvis
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct NarrateArgs {
    /// Store sessions, stores or raw recording folders to narrate.
    #[arg(
        value_name = "RECORDING",
        required_unless_present = "tokens",
        conflicts_with = "tokens"
    )]
    recordings: Vec<PathBuf>,
    /// A jointly trained run folder (`narrated train narrator --joint`): both stages.
    #[arg(long, value_name = "RUN", required_unless_present = "narrator", conflicts_with_all = ["segmenter", "narrator"])]
    model: Option<PathBuf>,
    /// A run folder of `narrated train segmenter`.
    #[arg(
        long,
        value_name = "RUN",
        requires = "narrator",
        conflicts_with = "intervals"
    )]
    segmenter: Option<PathBuf>,
    /// A run folder of `narrated train narrator`.
    #[arg(long, value_name = "RUN", required_unless_present_any = ["model", "segmenter"])]
    narrator: Option<PathBuf>,
    /// Caption these intervals (JSON lines, session clock) instead of stage 2's.
    #[arg(long, value_name = "FILE")]
    intervals: Option<PathBuf>,
    /// A `narrated tokenize` folder to narrate instead of recordings.
    #[arg(long, value_name = "TOKENS")]
    tokens: Option<PathBuf>,
    /// With --tokens: the export they were made from, which a narrator trained with
    /// `--recall-hand` reads each session's arm activity from.
    #[arg(long, value_name = "SHARDS", requires = "tokens")]
    data: Option<PathBuf>,
    /// The tokenizer run for RECORDING… (default: the one the narrator's tokens came
    /// from, as its config.json records it).
    #[arg(long, value_name = "RUN", conflicts_with = "tokens")]
    tokenizer: Option<PathBuf>,
    #[command(flatten)]
    select: SelectionArgs,
    /// The narrator's LM where it moved (must be the file it was trained with).
    #[arg(long, value_name = "FILE")]
    lm: Option<PathBuf>,
    /// The taxonomy of the classes (default: the one the narrator's run was trained with
    /// `--taxonomy`, else the settings' or the shipped 23-class one).
    #[arg(long, value_name = "FILE")]
    taxonomy: Option<PathBuf>,
    /// The sentence encoder of the class fallback (default: the installed MiniLM, when
    /// installed).
    #[arg(long, value_name = "DIR")]
    text_model: Option<PathBuf>,
    /// Most tokens of a recalled caption checked per decoding step (prompt-lookup
    /// decoding: the same captions, in fewer forwards; 0: one token a step).
    #[arg(long, value_name = "N", default_value_t = DRAFT_TOKENS)]
    draft: usize,
    /// How captions are chosen: greedy (open vocabulary) or rerank (the recalled
    /// training captions ranked by the model, the most likely said). Default: the
    /// narrator run's setting (`config.json`, greedy unless trained with another).
    #[arg(long, value_name = "HOW")]
    decoding: Option<Decoding>,
    /// The LM's matrix products: f32, or bf16 (weights and inputs rounded, outputs,
    /// attention and logits f32): several times faster products on CPUs with native bf16
    /// (AVX-512 BF16, AMX), slower on others; captions may differ where the model is
    /// near a tie.
    #[arg(long, value_name = "FORMAT", default_value_t = Precision::F32)]
    lm_precision: Precision,
    /// Output folder (must not exist or be empty).
    #[arg(long, required_unless_present_any = ["store", "recordings"])]
    out: Option<PathBuf>,
    /// A session store: with --tokens, write each timeline as its session's
    /// `predictions.arrow`; with RECORDING…, where raw recordings are ingested.
    #[arg(long, value_name = "STORE")]
    store: Option<PathBuf>,
    #[command(flatten)]
    device: DeviceArgs,
}

impl NarrateArgs {
    /// The segmenter run (none with --intervals) and the narrator run.
    fn runs(&self) -> anyhow::Result<(Option<PathBuf>, PathBuf)> {
        if let Some(model) = &self.model {
            if self.intervals.is_some() {
                return Ok((None, model.clone()));
            }
            let run = narrate::run_config(model)?;
            anyhow::ensure!(
                run.joint.is_some(),
                "{}: a narrator trained without stage 2 (not --joint); name its segmenter \
                 with --segmenter RUN --narrator {}, or the events with --intervals FILE",
                model.display(),
                model.display()
            );
            return Ok((Some(model.join(JOINT_SEGMENTER)), model.clone()));
        }
        match (&self.segmenter, &self.intervals, &self.narrator) {
            (Some(s), None, Some(n)) => Ok((Some(s.clone()), n.clone())),
            (None, Some(_), Some(n)) => Ok((None, n.clone())),
            _ => anyhow::bail!(
                "name --model RUN, or --segmenter RUN and --narrator RUN, or --intervals FILE \
                 and --narrator RUN"
            ),
        }
    }

    pub fn run(&self, settings: &Settings, quiet: bool, out: &Output) -> anyhow::Result<ExitCode> {
        let (segmenter, narrator) = self.runs()?;
        let device = self.device.choice()?.resolve()?;
        // The flag, else the taxonomy the narrator's run was scored with, else the settings'.
        let recorded = match &self.taxonomy {
            Some(_) => None,
            None => narrate::run_config(&narrator)?.taxonomy.map(|t| t.file),
        };
        let taxonomy = settings.taxonomy(self.taxonomy.as_deref().or(recorded.as_deref()))?;
        let encoder = self.encoder()?;
        let prepared = if self.tokens.is_some() {
            None
        } else {
            let tokenizer = match &self.tokenizer {
                Some(t) => t.clone(),
                None => narrate::run_config(&narrator)?.tokenizer,
            };
            Some(recordings::prepare(
                &self.recordings,
                self.store.as_deref(),
                &tokenizer,
                &taxonomy,
                device,
                quiet,
                out,
            )?)
        };
        let tokens = match &prepared {
            Some(p) => p.tokens.as_path(),
            None => self
                .tokens
                .as_deref()
                .context("name RECORDING… or --tokens")?,
        };
        let data = self.select.load(tokens)?;
        let opts = NarrateOptions {
            events: match (&segmenter, &self.intervals) {
                (Some(run), _) => EventSource::Segmenter(run),
                (None, Some(file)) => EventSource::Given(file),
                (None, None) => anyhow::bail!("no segmenter and no --intervals"),
            },
            narrator: &narrator,
            lm: self.lm.as_deref(),
            tokens,
            shards: match &prepared {
                Some(p) => Some(p.shards.as_path()),
                None => self.data.as_deref(),
            },
            data: &data,
            taxonomy: &taxonomy,
            encoder: encoder.as_ref(),
            device,
            draft: self.draft,
            decoding: self.decoding,
            lm_precision: self.lm_precision,
        };
        let (sessions, mut summary) = narrate::narrate(&opts, &Bars::new(quiet))?;
        let dirs = match &prepared {
            Some(p) => {
                summary.tokens = None;
                summary.recordings.clone_from(&self.recordings);
                Some(sessions.iter().map(|(id, _)| p.dirs[id].clone()).collect())
            }
            None => self
                .store
                .as_deref()
                .map(|store| narrated_model::segmenter::segment::store_sessions(store, &sessions))
                .transpose()?,
        };
        if let Some(folder) = &self.out {
            narrate::write_folder(folder, &sessions, &summary)?;
        }
        if let Some(dirs) = &dirs {
            narrate::write_store(dirs, &sessions, &summary)?;
        }
        let total: usize = summary.sessions.values().sum();
        let mut wrote: Vec<String> = self.out.iter().map(|p| p.display().to_string()).collect();
        if let Some(dirs) = &dirs {
            wrote.push(match &prepared {
                Some(_) => format!("{} session folders", dirs.len()),
                None => self.store.iter().map(|p| p.display().to_string()).collect(),
            });
        }
        out.line(&format!(
            "{}: {total} narrated events in {} sessions, {} classes, {:.1} s",
            wrote.join(" and "),
            summary.sessions.len(),
            summary.classes.len(),
            summary.seconds
        ))?;
        Ok(ExitCode::SUCCESS)
    }

    /// The sentence encoder of the class fallback, when there is one.
    fn encoder(&self) -> anyhow::Result<Option<TextEncoder>> {
        let dir = match &self.text_model {
            Some(p) => Some(p.clone()),
            None => registry::installed(&registry::default_cache_dir(), "minilm")?.map(|m| m.dir),
        };
        if dir.is_none() {
            tracing::warn!(
                "no sentence encoder (`narrated models install minilm`): captions the taxonomy's \
                 rules cannot map get the fallback class"
            );
        }
        Ok(dir.as_deref().map(TextEncoder::load).transpose()?)
    }
}
