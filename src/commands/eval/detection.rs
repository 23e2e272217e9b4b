//! `narrated eval detection`.

use super::ReportArgs;
use super::results::{Bootstrap, ResultsFile, describe_ci};
use crate::input::read_jsonl_checked;
use crate::output::{Output, num, pct};
use crate::settings::Settings;
use clap::Args;
use narrated_eval::metrics::detection::{GtEvent, PredEvent, evaluate};
use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;

/// Temporal localization metrics, class-agnostic, pooled over sessions.
///
/// Each line of GT is `{"session": "...", "start": s, "end": s}`; PRED lines add
/// `"score": p`. Times in seconds. Predictions are ranked by descending score (ties in
/// file order) and greedily matched as ActivityNet's eval_detection.py does.
///
/// Example:
///   narrated eval detection --gt gt.jsonl --pred pred.jsonl --tiou 0.3,0.5,0.7
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct DetectionArgs {
    /// Ground-truth events (JSON lines).
    #[arg(long)]
    gt: PathBuf,
    /// Predicted events with scores (JSON lines).
    #[arg(long)]
    pred: PathBuf,
    /// tIoU thresholds (default from settings: 0.3,0.5,0.7).
    #[arg(long, value_delimiter = ',')]
    tiou: Option<Vec<f64>>,
    #[command(flatten)]
    report: ReportArgs,
}

/// An event's span must be finite with its start not after its end.
fn span_ok(start: f64, end: f64) -> Result<(), String> {
    if !(start.is_finite() && end.is_finite()) {
        return Err(format!(
            "start {start} and end {end} must be finite seconds"
        ));
    }
    if start > end {
        return Err(format!("start {start} is after end {end}"));
    }
    Ok(())
}

impl DetectionArgs {
    pub fn run(&self, settings: &Settings, out: &Output) -> anyhow::Result<()> {
        let gt: Vec<GtEvent> = read_jsonl_checked(&self.gt, |g: &GtEvent| span_ok(g.start, g.end))?;
        let pred: Vec<PredEvent> =
            read_jsonl_checked(&self.pred, |p: &PredEvent| span_ok(p.start, p.end))?;
        let thresholds = self
            .tiou
            .clone()
            .unwrap_or_else(|| settings.eval.tiou.clone());
        if thresholds.is_empty() || thresholds.iter().any(|t| !(*t > 0.0 && *t <= 1.0)) {
            anyhow::bail!("--tiou thresholds must lie in (0, 1], got {thresholds:?}");
        }
        let report = evaluate(&gt, &pred, &thresholds);

        // Cluster bootstrap over sessions: resampled sessions are renamed by draw so a
        // session drawn twice counts twice.
        let sessions: Vec<&str> = {
            let mut s: Vec<&str> = gt.iter().map(|g| g.session.as_str()).collect();
            s.sort_unstable();
            s.dedup();
            s
        };
        let gt_by: HashMap<&str, Vec<&GtEvent>> = group(&gt, |g| &g.session);
        let pred_by: HashMap<&str, Vec<&PredEvent>> = group(&pred, |p| &p.session);
        let boot = Bootstrap::resolve(self.report.bootstrap, self.report.seed, &settings.eval);
        let ci = boot.interval("bootstrap", sessions.len(), |idx| {
            let (mut g2, mut p2) = (Vec::new(), Vec::new());
            for (draw, &s) in idx.iter().enumerate() {
                let name = draw.to_string();
                let s = sessions[s];
                g2.extend(gt_by.get(s).into_iter().flatten().map(|g| GtEvent {
                    session: name.clone(),
                    ..(*g).clone()
                }));
                p2.extend(pred_by.get(s).into_iter().flatten().map(|p| PredEvent {
                    session: name.clone(),
                    ..(*p).clone()
                }));
            }
            evaluate(&g2, &p2, &thresholds).map.unwrap_or(f64::NAN)
        });

        if self.report.json {
            out.json(&report)?;
        } else {
            out.heading(&format!(
                "detection: {} ground-truth events, {} predictions",
                report.n_gt, report.n_pred
            ))?;
            out.line("  tIoU   Recall%   AP%     TP   Bnd.Err(s)")?;
            for t in &report.thresholds {
                out.line(&format!(
                    "  {:<5}  {:>7}  {:>6}  {:>4}   {}",
                    t.tiou,
                    pct(t.recall),
                    pct(t.ap),
                    t.true_positives,
                    num(t.boundary_error_s)
                ))?;
            }
            out.line(&format!(
                "  mAP%   {}{}",
                pct(report.map),
                describe_ci(ci.as_ref(), 100.0)
            ))?;
        }
        if let Some(path) = &self.report.results {
            let inputs = BTreeMap::from([
                ("gt".to_owned(), self.gt.display().to_string()),
                ("pred".to_owned(), self.pred.display().to_string()),
                ("tiou".to_owned(), format!("{thresholds:?}")),
            ]);
            let mut file = ResultsFile::new("detection", inputs, serde_json::to_value(&report)?);
            file.metrics
                .insert("map".into(), report.map.map(|v| 100.0 * v));
            for t in &report.thresholds {
                file.metrics
                    .insert(format!("recall@{}", t.tiou), t.recall.map(|v| 100.0 * v));
                file.metrics
                    .insert(format!("ap@{}", t.tiou), t.ap.map(|v| 100.0 * v));
                file.metrics
                    .insert(format!("boundary_error_s@{}", t.tiou), t.boundary_error_s);
            }
            if let Some(ci) = ci {
                file.ci.insert("map".into(), ci);
            }
            file.write(path)?;
        }
        Ok(())
    }
}

fn group<'a, T>(items: &'a [T], key: impl Fn(&'a T) -> &'a String) -> HashMap<&'a str, Vec<&'a T>> {
    let mut map: HashMap<&str, Vec<&T>> = HashMap::new();
    for item in items {
        map.entry(key(item).as_str()).or_default().push(item);
    }
    map
}
