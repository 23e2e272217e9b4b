//! `narrated eval qa`.

use super::ReportArgs;
use super::results::ResultsFile;
use crate::input::read_jsonl;
use crate::output::{Output, pct};
use crate::settings::Settings;
use clap::Args;
use narrated_eval::metrics::qa::{QaItem, evaluate};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Timeline QA accuracy per family (ordering, time, counting, semantic).
///
/// Each line is `{"family": "ordering", "answer": "walking", "prediction": "Walking."}`.
/// Answers are normalized deterministically (case, punctuation, articles, yes/no/unknown
/// synonyms, number words, times → seconds); time answers agree within the tolerance.
///
/// Example:
///   narrated eval qa --items qa.jsonl --time-tolerance 5
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct QaArgs {
    /// QA items with reference and predicted answers (JSON lines).
    #[arg(long)]
    items: PathBuf,
    /// Tolerance for time answers in seconds (default from settings: 5).
    #[arg(long, value_name = "SECONDS")]
    time_tolerance: Option<f64>,
    #[command(flatten)]
    report: ReportArgs,
}

impl QaArgs {
    pub fn run(&self, settings: &Settings, out: &Output) -> anyhow::Result<()> {
        let items: Vec<QaItem> = read_jsonl(&self.items)?;
        let tolerance = self
            .time_tolerance
            .unwrap_or(settings.eval.time_tolerance_s);
        let report = evaluate(&items, tolerance);
        if self.report.json {
            out.json(&report)?;
        } else {
            out.heading(&format!(
                "timeline QA: {} questions (time tolerance ±{tolerance} s)",
                items.len()
            ))?;
            for (family, (correct, total, acc)) in &report.families {
                out.line(&format!(
                    "  {:<9} {:>6}%  ({correct}/{total})",
                    format!("{family:?}").to_lowercase(),
                    pct(Some(*acc))
                ))?;
            }
            out.line(&format!("  overall   {:>6}%", pct(report.overall)))?;
        }
        if let Some(path) = &self.report.results {
            let inputs = BTreeMap::from([
                ("items".to_owned(), self.items.display().to_string()),
                ("time_tolerance_s".to_owned(), tolerance.to_string()),
            ]);
            let mut file = ResultsFile::new("qa", inputs, serde_json::to_value(&report)?);
            for (family, (_, _, acc)) in &report.families {
                file.metrics
                    .insert(format!("{family:?}").to_lowercase(), Some(100.0 * acc));
            }
            file.metrics
                .insert("overall".into(), report.overall.map(|v| 100.0 * v));
            file.write(path)?;
        }
        Ok(())
    }
}
