//! `narrated eval summarize`.

use super::results::{RESULTS_FORMAT, ResultsFile};
use crate::input::read_json;
use crate::output::Output;
use clap::Args;
use narrated_eval::metrics::uncertainty::summarize_folds;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Fold-wise mean ± standard deviation (population, ddof = 0) of every metric over
/// results files of one task — how the paper reports every number.
///
/// Example:
///   narrated eval summarize results/fold-*.json
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct SummarizeArgs {
    /// Results files written with `--results`, one per fold.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

impl SummarizeArgs {
    pub fn run(&self, out: &Output) -> anyhow::Result<()> {
        let mut task: Option<String> = None;
        let mut values: BTreeMap<String, Vec<f64>> = BTreeMap::new();
        for path in &self.files {
            let file: ResultsFile = read_json(path)?;
            if file.format != RESULTS_FORMAT {
                anyhow::bail!(
                    "{}: format {:?} is not {RESULTS_FORMAT:?}",
                    path.display(),
                    file.format
                );
            }
            match &task {
                Some(t) if *t != file.task => {
                    anyhow::bail!(
                        "{}: task `{}` differs from `{t}` of the other files",
                        path.display(),
                        file.task
                    )
                }
                _ => task = Some(file.task.clone()),
            }
            for (k, v) in file.metrics {
                if let Some(v) = v {
                    values.entry(k).or_default().push(v);
                }
            }
        }
        let summary: BTreeMap<&String, _> = values
            .iter()
            .filter_map(|(k, v)| summarize_folds(v).map(|s| (k, s)))
            .collect();
        if self.json {
            return out.json(
                &serde_json::json!({ "task": task, "folds": self.files.len(), "metrics": summary }),
            );
        }
        out.heading(&format!(
            "{} over {} folds (mean ± std)",
            task.unwrap_or_default(),
            self.files.len()
        ))?;
        for (k, s) in &summary {
            out.line(&format!(
                "  {k:<22} {:>9.3} ± {:.3}  (n={})",
                s.mean,
                s.std,
                s.folds.len()
            ))?;
        }
        Ok(())
    }
}
