//! `narrated segment`.

use crate::commands::model_data::DeviceArgs;
use crate::output::Output;
use crate::progress::Bars;
use clap::Args;
use narrated_model::segmenter::data::Timelines;
use narrated_model::segmenter::segment;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Find the activity events of every session with a trained segmenter (stage 2).
///
/// Writes OUT/<session>.jsonl — the proposals above the run's threshold (chosen on the
/// validation split at training), sorted by start: session, start, end (session-clock
/// seconds), score, identity, window, fragments; `narrated eval detection --pred` reads
/// it — and OUT/summary.json. The tokens must come from the tokenizer run the segmenter
/// was trained on. The folder appears whole or not at all.
///
/// With --store, each session's timeline also replaces the `predictions.arrow` table of
/// its folder in the session store (start_ns, end_ns, score, identity, window, fragments;
/// caption and class_key stay empty until a captioner fills them), which the annotation
/// editor and stage 3 read. Every session must be in the store; the store is checked
/// before anything is written.
///
/// Examples:
///   narrated segment --model runs/seg --tokens tokens/ --out pred/
///   narrated segment --model runs/seg --tokens tokens/ --positions wrist_r,pelvis --out pred/
///   narrated segment --model runs/seg --tokens tokens/ --sessions P03_s1,P04_s1 --out pred/
///   narrated segment --model runs/seg --tokens tokens/ --store store/
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct SegmentArgs {
    /// A run folder of `narrated train segmenter`.
    #[arg(long, value_name = "RUN")]
    model: PathBuf,
    /// A `narrated tokenize` folder.
    #[arg(long, value_name = "TOKENS")]
    tokens: PathBuf,
    #[command(flatten)]
    select: SelectionArgs,
    /// Output folder (must not exist or be empty).
    #[arg(long, required_unless_present = "store")]
    out: Option<PathBuf>,
    /// A session store: write each timeline as its session's `predictions.arrow`.
    #[arg(long, value_name = "STORE")]
    store: Option<PathBuf>,
    #[command(flatten)]
    device: DeviceArgs,
}

/// Which positions and sessions of a tokens folder a trained model reads (`narrated
/// segment`, `narrated narrate`).
#[derive(Debug, Args)]
pub struct SelectionArgs {
    /// Use only these body positions, comma-separated (the missing-sensor protocol).
    #[arg(long, value_delimiter = ',')]
    pub positions: Option<Vec<String>>,
    /// Only these sessions of the tokens, comma-separated (default: every one).
    #[arg(long, value_delimiter = ',', value_name = "SESSION")]
    pub sessions: Option<Vec<String>>,
}

impl SelectionArgs {
    /// The timelines of `tokens`, of the chosen positions and sessions.
    pub fn load(&self, tokens: &Path) -> anyhow::Result<Timelines> {
        let keep = self.positions.as_deref().map(positions).transpose()?;
        let mut data = Timelines::load(tokens, None, keep.as_ref())?;
        if let Some(names) = &self.sessions {
            data.retain_sessions(&names.iter().cloned().collect(), tokens)?;
        }
        Ok(data)
    }
}

/// `--positions` codes, checked.
pub fn positions(codes: &[String]) -> anyhow::Result<BTreeSet<String>> {
    codes
        .iter()
        .map(|c| {
            c.parse::<narrated_dataset::BodyPosition>()
                .map(|p| p.code().to_owned())
                .map_err(|e| anyhow::anyhow!("--positions: {e}"))
        })
        .collect()
}

impl SegmentArgs {
    pub fn run(&self, quiet: bool, out: &Output) -> anyhow::Result<ExitCode> {
        let device = self.device.choice()?.resolve()?;
        let data = self.select.load(&self.tokens)?;
        let (sessions, summary) =
            segment::segment(&self.model, &self.tokens, &data, device, &Bars::new(quiet))?;
        let dirs = self
            .store
            .as_deref()
            .map(|store| segment::store_sessions(store, &sessions))
            .transpose()?;
        if let Some(folder) = &self.out {
            segment::write_folder(folder, &sessions, &summary)?;
        }
        if let Some(dirs) = &dirs {
            segment::write_store(dirs, &sessions, &summary)?;
        }
        let total: usize = summary.sessions.values().sum();
        let wrote: Vec<String> = [&self.out, &self.store]
            .into_iter()
            .flatten()
            .map(|p| p.display().to_string())
            .collect();
        out.line(&format!(
            "{}: {total} events in {} sessions (threshold {:.3}, from the run's validation split), {:.2} s",
            wrote.join(" and "),
            summary.sessions.len(),
            summary.threshold,
            summary.seconds
        ))?;
        Ok(ExitCode::SUCCESS)
    }
}
