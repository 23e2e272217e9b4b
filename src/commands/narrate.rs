//! `narrated narrate`.

use crate::commands::model_data::DeviceArgs;
use crate::commands::segment::TokensArgs;
use crate::output::Output;
use crate::progress::Bars;
use clap::Args;
use narrated_dataset::Taxonomy;
use narrated_eval::text::TextEncoder;
use narrated_model::narrator::narrate::{self, NarrateOptions};
use narrated_weights::registry;
use std::path::PathBuf;
use std::process::ExitCode;

/// Narrate every session: the activity events (stage 2) with a caption and its class
/// for each (stage 3).
///
/// Writes OUT/<session>.jsonl — one line per event, sorted by start: session, start, end
/// (session-clock seconds), score, identity, window, fragments, caption, class_key and
/// class_from (rules: the taxonomy's verb rules; embedding: the nearest class
/// description by MiniLM where the rules find no verb; fallback: neither) — and
/// OUT/summary.json. Captions are greedy, lowercased and stripped. The tokens must come
/// from the tokenizer run both models were trained on. The folder appears whole or not
/// at all; with --store, each session's `predictions.arrow` is replaced with the
/// narrated timeline (what the annotation editor shows as proposals).
///
/// Examples:
///   narrated narrate --segmenter runs/seg --narrator runs/cap --tokens tokens/ --out narrated/
///   narrated narrate --segmenter runs/seg --narrator runs/cap --tokens tokens/ --store store/
///   narrated narrate --segmenter runs/seg --narrator runs/cap --tokens tokens/ --sessions P03_s1 --out n/
///   narrated narrate --segmenter runs/seg --narrator runs/cap --tokens tokens/ --out n/ \
///       --taxonomy shards/taxonomy.toml --positions wrist_r,pelvis
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct NarrateArgs {
    /// A run folder of `narrated train segmenter`.
    #[arg(long, value_name = "RUN")]
    segmenter: PathBuf,
    /// A run folder of `narrated train narrator`.
    #[arg(long, value_name = "RUN")]
    narrator: PathBuf,
    #[command(flatten)]
    input: TokensArgs,
    /// The narrator's LM where it moved (must be the file it was trained with).
    #[arg(long, value_name = "FILE")]
    lm: Option<PathBuf>,
    /// The taxonomy of the classes (default: the shipped 23-class taxonomy).
    #[arg(long, value_name = "FILE")]
    taxonomy: Option<PathBuf>,
    /// The sentence encoder of the class fallback (default: the installed MiniLM, when
    /// installed).
    #[arg(long, value_name = "DIR")]
    text_model: Option<PathBuf>,
    /// Output folder (must not exist or be empty).
    #[arg(long, required_unless_present = "store")]
    out: Option<PathBuf>,
    /// A session store: write each timeline as its session's `predictions.arrow`.
    #[arg(long, value_name = "STORE")]
    store: Option<PathBuf>,
    #[command(flatten)]
    device: DeviceArgs,
}

impl NarrateArgs {
    pub fn run(&self, quiet: bool, out: &Output) -> anyhow::Result<ExitCode> {
        let device = self.device.choice()?.resolve()?;
        let taxonomy = match &self.taxonomy {
            Some(p) => Taxonomy::load(p)?,
            None => Taxonomy::default_v1(),
        };
        let encoder_dir = match &self.text_model {
            Some(p) => Some(p.clone()),
            None => registry::installed(&registry::default_cache_dir(), "minilm")?.map(|m| m.dir),
        };
        if encoder_dir.is_none() {
            tracing::warn!(
                "no sentence encoder (`narrated models install minilm`): captions the taxonomy's \
                 rules cannot map get the fallback class"
            );
        }
        let encoder = encoder_dir.as_deref().map(TextEncoder::load).transpose()?;
        let opts = NarrateOptions {
            segmenter: &self.segmenter,
            narrator: &self.narrator,
            lm: self.lm.as_deref(),
            tokens: &self.input.tokens,
            data: &self.input.load()?,
            taxonomy: &taxonomy,
            encoder: encoder.as_ref(),
            device,
        };
        let (sessions, summary) = narrate::narrate(&opts, &Bars::new(quiet))?;
        let dirs = self
            .store
            .as_deref()
            .map(|store| narrated_model::segmenter::segment::store_sessions(store, &sessions))
            .transpose()?;
        if let Some(folder) = &self.out {
            narrate::write_folder(folder, &sessions, &summary)?;
        }
        if let Some(dirs) = &dirs {
            narrate::write_store(dirs, &sessions, &summary)?;
        }
        let total: usize = summary.sessions.values().sum();
        let wrote: Vec<String> = [&self.out, &self.store]
            .into_iter()
            .flatten()
            .map(|p| p.display().to_string())
            .collect();
        out.line(&format!(
            "{}: {total} narrated events in {} sessions, {} classes, {:.1} s",
            wrote.join(" and "),
            summary.sessions.len(),
            summary.classes.len(),
            summary.seconds
        ))?;
        Ok(ExitCode::SUCCESS)
    }
}
