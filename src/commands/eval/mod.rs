//! `narrated eval`: the benchmark's metrics over JSON-lines files, independent of any
//! model; and `eval tokens`, the two LM-free captioners on a token folder.

mod captions;
mod class_rows;
mod classes;
mod detection;
mod qa;
mod results;
mod retrieval;
mod summarize;
mod tokens;

use crate::output::Output;
use crate::settings::Settings;
use clap::{Args, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

/// Compute the benchmark's metrics (paper Section 4.1, Appendix A).
///
/// Every task reads JSON lines (`tokens`: a token folder and its export), prints a table
/// (or `--json`), and can write a results file (`--results FILE`) that `narrated eval
/// summarize` turns into fold-wise mean ± std.
#[derive(Debug, Args)]
pub struct EvalArgs {
    #[command(subcommand)]
    task: Task,
}

#[derive(Debug, Subcommand)]
enum Task {
    /// Temporal localization: Recall@τ, AP@τ, mAP and boundary error (ActivityNet semantics).
    Detection(detection::DetectionArgs),
    /// Closed-set diagnostics: Accuracy, Macro-F1 over all classes, held-out classes, confusion matrix.
    Classes(classes::ClassesArgs),
    /// Caption quality: BERTScore on events matched one-to-one at tIoU ≥ 0.5.
    Captions(captions::CaptionsArgs),
    /// Sensor → text retrieval over a fixed candidate pool: Hit@1, Hit@5, MRR, nDCG@5.
    Retrieval(retrieval::RetrievalArgs),
    /// Timeline QA accuracy per question family.
    Qa(qa::QaArgs),
    /// Fold-wise mean ± standard deviation over results files.
    Summarize(summarize::SummarizeArgs),
    /// What a fold's sensor tokens say of its classes before stage 3: the token probe and
    /// the nearest training caption.
    Tokens(tokens::TokensArgs),
}

/// Output options shared by the metric tasks.
#[derive(Debug, Args)]
struct ReportArgs {
    /// Print the full report as JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Also write a results file (JSON) for `narrated eval summarize`.
    #[arg(long, value_name = "FILE")]
    results: Option<PathBuf>,
    /// Bootstrap resamples for a confidence interval (0 = none; default from settings).
    #[arg(long, value_name = "N")]
    bootstrap: Option<usize>,
    /// Bootstrap RNG seed.
    #[arg(long)]
    seed: Option<u64>,
}

impl EvalArgs {
    pub fn run(&self, settings: &Settings, out: &Output) -> anyhow::Result<ExitCode> {
        match &self.task {
            Task::Detection(a) => a.run(settings, out),
            Task::Classes(a) => a.run(settings, out),
            Task::Captions(a) => a.run(settings, out),
            Task::Retrieval(a) => a.run(settings, out),
            Task::Qa(a) => a.run(settings, out),
            Task::Summarize(a) => a.run(out),
            Task::Tokens(a) => a.run(out),
        }?;
        Ok(ExitCode::SUCCESS)
    }
}
