//! `narrated eval captions`.

use super::ReportArgs;
use super::results::{Bootstrap, ResultsFile, describe_ci};
use crate::input::read_jsonl;
use crate::output::{Output, num};
use crate::settings::Settings;
use anyhow::Context as _;
use clap::Args;
use narrated_eval::metrics::bertscore::{BertScorer, Prf};
use narrated_eval::metrics::detection::{GtEvent, PredEvent};
use narrated_eval::metrics::matching::match_one_to_one;
use narrated_eval::text::TextEncoder;
use narrated_weights::registry;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Caption quality: BERTScore-F1 of predicted captions on events matched one-to-one to
/// ground truth at tIoU ≥ 0.5 (each caption against all valid references, max taken).
///
/// GT lines: {"session", "start", "end", "references": ["...", ...]}
/// (`narrated annotations export --format timeline` writes them from a store session)
/// PRED lines: {"session", "start", "end", "caption": "...", "score"?}
/// (`narrated narrate` writes them; other fields of a line are ignored)
/// The encoder defaults to the installed all-MiniLM-L6-v2 (`narrated models install minilm`),
/// layer 6 (its last), no idf, no baseline rescaling; every score is reported with them.
///
/// Example:
///   narrated eval captions --gt gt.jsonl --pred pred.jsonl
///   narrated eval captions --gt gt.jsonl --pred pred.jsonl --model ~/models/bert-base --layer 9 --idf
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct CaptionsArgs {
    /// Ground-truth events with references (JSON lines).
    #[arg(long)]
    gt: PathBuf,
    /// Predicted events with captions (JSON lines).
    #[arg(long)]
    pred: PathBuf,
    /// Encoder directory (config.json, model.safetensors, tokenizer.json).
    #[arg(long, value_name = "DIR")]
    model: Option<PathBuf>,
    /// Encoder layer whose token vectors are matched (default: the last).
    #[arg(long)]
    layer: Option<usize>,
    /// Weight tokens by idf computed on the references.
    #[arg(long)]
    idf: bool,
    /// Baseline P,R,F for rescaling (s − b) / (1 − b), e.g. from bert_score's tables.
    #[arg(long, value_delimiter = ',', num_args = 3, value_name = "P,R,F")]
    baseline: Option<Vec<f64>>,
    /// tIoU threshold of the one-to-one matching.
    #[arg(long, default_value_t = 0.5)]
    tiou: f64,
    #[command(flatten)]
    report: ReportArgs,
}

#[derive(Debug, Deserialize)]
struct GtRow {
    session: String,
    start: f64,
    end: f64,
    references: Vec<String>,
}

#[derive(Debug, Deserialize)]
struct PredRow {
    session: String,
    start: f64,
    end: f64,
    caption: String,
    #[serde(default)]
    score: Option<f64>,
}

impl CaptionsArgs {
    pub fn run(&self, settings: &Settings, out: &Output) -> anyhow::Result<()> {
        let gt: Vec<GtRow> = read_jsonl(&self.gt)?;
        let pred: Vec<PredRow> = read_jsonl(&self.pred)?;
        let model_dir = match &self.model {
            Some(dir) => dir.clone(),
            None => registry::installed(&registry::default_cache_dir(), "minilm")?
                .map(|m| m.dir)
                .context("no encoder: run `narrated models install minilm` or pass --model DIR")?,
        };
        let encoder = TextEncoder::load(&model_dir)?;
        let layer = self.layer.unwrap_or_else(|| encoder.num_layers());
        let gt_events: Vec<GtEvent> = gt
            .iter()
            .map(|g| GtEvent {
                session: g.session.clone(),
                start: g.start,
                end: g.end,
            })
            .collect();
        let pred_events: Vec<PredEvent> = pred
            .iter()
            .map(|p| PredEvent {
                session: p.session.clone(),
                start: p.start,
                end: p.end,
                score: p.score.unwrap_or(1.0),
            })
            .collect();
        let matches = match_one_to_one(&gt_events, &pred_events, self.tiou);
        // idf over the references that are scored, as bert_score computes it on its inputs.
        let idf_refs: Vec<String> = matches
            .iter()
            .flat_map(|m| gt[m.gt].references.clone())
            .collect();
        let baseline = self.baseline.as_ref().map(|b| [b[0], b[1], b[2]]);
        let mut scorer = BertScorer::new(
            &encoder,
            layer,
            self.idf.then_some(idf_refs.as_slice()),
            baseline,
        )?;
        let mut scores: Vec<Prf> = Vec::with_capacity(matches.len());
        for m in &matches {
            scores.push(scorer.score(&pred[m.pred].caption, &gt[m.gt].references)?);
        }
        let mean = |f: &dyn Fn(&Prf) -> f64| {
            (!scores.is_empty()).then(|| scores.iter().map(f).sum::<f64>() / scores.len() as f64)
        };
        let (p, r, f) = (mean(&|s| s.p), mean(&|s| s.r), mean(&|s| s.f));
        let boot = Bootstrap::resolve(self.report.bootstrap, self.report.seed, &settings.eval);
        let ci = boot.interval("bootstrap", scores.len(), |idx| {
            idx.iter().map(|&i| scores[i].f).sum::<f64>() / idx.len() as f64
        });
        let config = scorer.config().clone();
        let report = serde_json::json!({
            "n_gt": gt.len(), "n_pred": pred.len(), "n_matched": matches.len(), "tiou": self.tiou,
            "bertscore": { "precision": p, "recall": r, "f1": f }, "config": config,
            "per_event": matches.iter().zip(&scores).map(|(m, s)| serde_json::json!({
                "gt": m.gt, "pred": m.pred, "tiou": m.tiou, "p": s.p, "r": s.r, "f": s.f })).collect::<Vec<_>>(),
        });
        if self.report.json {
            out.json(&report)?;
        } else {
            out.heading(&format!(
                "captions: {} of {} ground-truth events matched at tIoU ≥ {} ({} predictions)",
                matches.len(),
                gt.len(),
                self.tiou,
                pred.len()
            ))?;
            out.line(&format!(
                "  BERTScore  P {}  R {}  F1 {}{}",
                num(p),
                num(r),
                num(f),
                describe_ci(ci.as_ref(), 1.0)
            ))?;
            out.line(&format!(
                "  encoder {} layer {}, idf {}, baseline {}",
                config.model,
                config.layer,
                if config.idf { "on" } else { "off" },
                config
                    .baseline
                    .map_or_else(|| "none".to_owned(), |b| format!("{b:?}"))
            ))?;
        }
        if let Some(path) = &self.report.results {
            self.write_results(path, &config, report, (p, r, f), ci)?;
        }
        Ok(())
    }

    fn write_results(
        &self,
        path: &std::path::Path,
        config: &narrated_eval::metrics::bertscore::BertScoreConfig,
        report: serde_json::Value,
        (p, r, f): (Option<f64>, Option<f64>, Option<f64>),
        ci: Option<narrated_eval::metrics::uncertainty::ConfidenceInterval>,
    ) -> anyhow::Result<()> {
        let inputs = BTreeMap::from([
            ("gt".to_owned(), self.gt.display().to_string()),
            ("pred".to_owned(), self.pred.display().to_string()),
            ("model".to_owned(), config.model.clone()),
            ("layer".to_owned(), config.layer.to_string()),
            ("idf".to_owned(), config.idf.to_string()),
        ]);
        let mut file = ResultsFile::new("captions", inputs, report);
        file.metrics.insert("bertscore_f1".into(), f);
        file.metrics.insert("bertscore_p".into(), p);
        file.metrics.insert("bertscore_r".into(), r);
        if let Some(ci) = ci {
            file.ci.insert("bertscore_f1".into(), ci);
        }
        file.write(path)?;
        Ok(())
    }
}
