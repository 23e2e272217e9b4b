//! `narrated eval retrieval`.

use super::ReportArgs;
use super::results::ResultsFile;
use crate::input::{read_json, read_jsonl};
use crate::output::{Output, num, pct};
use crate::settings::Settings;
use clap::Args;
use narrated_dataset::normalize_description;
use narrated_eval::metrics::retrieval::{RetrievalQuery, evaluate};
use serde::Deserialize;
use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;

/// Sensor → text retrieval over a fixed candidate pool.
///
/// POOL is a JSON array of candidate descriptions (unique after normalization: lower-case,
/// punctuation removed, whitespace collapsed). Each QUERIES line is
/// `{"id": "...", "scores": [one similarity per candidate], "references": ["valid text", ...]}`
/// or gives `"relevant": [candidate indices]` instead of references. Ranking is by
/// descending score, ties in pool order. Events whose references are not in the pool are
/// excluded and counted.
///
/// Example:
///   narrated eval retrieval --pool pool.json --queries queries.jsonl
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct RetrievalArgs {
    /// Candidate pool (JSON array of strings).
    #[arg(long)]
    pool: PathBuf,
    /// Queries (JSON lines).
    #[arg(long)]
    queries: PathBuf,
    #[command(flatten)]
    report: ReportArgs,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct QueryRow {
    #[serde(default)]
    #[allow(dead_code)] // identifies the line for people; not needed for the metric
    id: Option<String>,
    scores: Vec<f64>,
    #[serde(default)]
    references: Vec<String>,
    #[serde(default)]
    relevant: Vec<usize>,
}

impl RetrievalArgs {
    pub fn run(&self, _settings: &Settings, out: &Output) -> anyhow::Result<()> {
        let pool: Vec<String> = read_json(&self.pool)?;
        let mut index: HashMap<String, usize> = HashMap::new();
        for (j, text) in pool.iter().enumerate() {
            if let Some(prev) = index.insert(normalize_description(text), j) {
                anyhow::bail!(
                    "{}: candidates {prev} and {j} are the same description after normalization ({:?})",
                    self.pool.display(),
                    normalize_description(text)
                );
            }
        }
        let rows: Vec<QueryRow> = read_jsonl(&self.queries)?;
        let queries: Vec<RetrievalQuery> = rows
            .into_iter()
            .map(|r| {
                let mut relevant = r.relevant;
                relevant.extend(
                    r.references
                        .iter()
                        .filter_map(|t| index.get(&normalize_description(t)).copied()),
                );
                RetrievalQuery {
                    scores: r.scores,
                    relevant,
                }
            })
            .collect();
        let report = evaluate(&queries, pool.len())
            .map_err(|e| anyhow::anyhow!("{}: {e}", self.queries.display()))?;
        if self.report.json {
            out.json(&report)?;
        } else {
            out.heading(&format!(
                "retrieval: {} events ({} excluded, no valid description in pool), pool of {}",
                report.n_queries, report.n_excluded, report.pool_size
            ))?;
            out.line(&format!(
                "  Hit@1% {}  Hit@5% {}  MRR {}  nDCG@5 {}",
                pct(report.hit_at_1),
                pct(report.hit_at_5),
                num(report.mrr),
                num(report.ndcg_at_5)
            ))?;
        }
        if let Some(path) = &self.report.results {
            let inputs = BTreeMap::from([
                ("pool".to_owned(), self.pool.display().to_string()),
                ("queries".to_owned(), self.queries.display().to_string()),
            ]);
            let mut file = ResultsFile::new("retrieval", inputs, serde_json::to_value(&report)?);
            file.metrics
                .insert("hit@1".into(), report.hit_at_1.map(|v| 100.0 * v));
            file.metrics
                .insert("hit@5".into(), report.hit_at_5.map(|v| 100.0 * v));
            file.metrics.insert("mrr".into(), report.mrr);
            file.metrics.insert("ndcg@5".into(), report.ndcg_at_5);
            file.metrics
                .insert("pool_size".into(), Some(report.pool_size as f64));
            file.write(path)?;
        }
        Ok(())
    }
}
