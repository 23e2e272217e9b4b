//! `narrated eval classes`.

use super::ReportArgs;
use super::class_rows::{self, Paired};
use super::results::{Bootstrap, ResultsFile, describe_ci};
use crate::output::{Output, pct};
use crate::settings::Settings;
use anyhow::Context as _;
use clap::Args;
use narrated_dataset::Taxonomy;
use narrated_eval::metrics::classification::{
    ClassificationReport, ConfusionMatrix, evaluate, evaluate_held_out,
};
use narrated_eval::metrics::uncertainty::ConfidenceInterval;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Closed-set diagnostics over the taxonomy's classes (23 by default).
///
/// GT and PRED lines are `{"id": "...", "class": "walk"}` (a class key or id), joined by
/// `id`; or both are timelines, `{"session", "start", "end", "class"}` (or `"class_key"`:
/// a `narrated narrate` output against `narrated annotations export --format timeline`),
/// matched one to one at tIoU ≥ 0.5, the unmatched left out and counted. Macro-F1 averages over every class of the taxonomy, so a class absent
/// from both truth and prediction contributes F1 = 0, as the paper states.
///
/// Example:
///   narrated eval classes --gt gt.jsonl --pred pred.jsonl --held-out walk,sit,jump --confusion out/cm
///   narrated eval classes --gt timeline.jsonl --pred narrated/P03_s1.jsonl
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct ClassesArgs {
    /// Ground-truth classes (JSON lines).
    #[arg(long)]
    gt: PathBuf,
    /// Predicted classes (JSON lines).
    #[arg(long)]
    pred: PathBuf,
    /// Held-out classes (keys): also report held-out Accuracy and Macro-F1 over them.
    #[arg(long, value_delimiter = ',')]
    held_out: Vec<String>,
    /// Write the confusion matrix to PREFIX.csv and PREFIX.svg.
    #[arg(long, value_name = "PREFIX")]
    confusion: Option<PathBuf>,
    /// Taxonomy file (default: settings, else the bundled default).
    #[arg(long, value_name = "FILE")]
    taxonomy: Option<PathBuf>,
    #[command(flatten)]
    report: ReportArgs,
}

impl ClassesArgs {
    pub fn run(&self, settings: &Settings, out: &Output) -> anyhow::Result<()> {
        let taxonomy = settings.taxonomy(self.taxonomy.as_deref())?;
        let Paired {
            truth,
            guess,
            matching,
        } = class_rows::pair(&self.gt, &self.pred, &taxonomy)?;
        let n = taxonomy.len();
        let (report, cm) = evaluate(&truth, &guess, n)?;
        let held_out: Vec<u16> = self
            .held_out
            .iter()
            .map(|k| {
                taxonomy
                    .id_of(k)
                    .with_context(|| format!("--held-out: `{k}` is not a class"))
            })
            .collect::<anyhow::Result<_>>()?;
        let ho = (!held_out.is_empty())
            .then(|| evaluate_held_out(&truth, &guess, n, &held_out))
            .transpose()?;

        let boot = Bootstrap::resolve(self.report.bootstrap, self.report.seed, &settings.eval);
        let sub = |idx: &[usize]| -> (Vec<u16>, Vec<u16>) {
            idx.iter().map(|&i| (truth[i], guess[i])).unzip()
        };
        let ci_f1 = boot.interval("bootstrap", truth.len(), |idx| {
            let (t, p) = sub(idx);
            evaluate(&t, &p, n).map_or(f64::NAN, |(r, _)| r.macro_f1)
        });

        let names: Vec<String> = taxonomy.classes().iter().map(|c| c.key.clone()).collect();
        if self.report.json {
            out.json(&serde_json::json!({
                "all": report, "held_out": ho, "confusion": cm, "matching": matching
            }))?;
        } else {
            self.print(out, &taxonomy, &names, &report, ho.as_ref(), ci_f1.as_ref())?;
            if let Some(m) = &matching {
                out.line(&format!(
                    "  matched at tIoU ≥ {}: {} pairs; left out: {} ground-truth intervals \
                     unmatched, {} without a class, {} predictions unmatched",
                    m.tiou, m.matched, m.unmatched_gt, m.unclassified_gt, m.unmatched_pred
                ))?;
            }
        }
        if let Some(prefix) = &self.confusion {
            write_confusion(&cm, &names, prefix)?;
        }
        if let Some(path) = &self.report.results {
            let inputs = BTreeMap::from([
                ("gt".to_owned(), self.gt.display().to_string()),
                ("pred".to_owned(), self.pred.display().to_string()),
                ("taxonomy".to_owned(), taxonomy.version().to_owned()),
            ]);
            let details = serde_json::json!({
                "all": report, "held_out": ho, "confusion": cm, "matching": matching
            });
            let mut file = ResultsFile::new("classes", inputs, details);
            file.metrics
                .insert("accuracy".into(), report.accuracy.map(|v| 100.0 * v));
            file.metrics
                .insert("macro_f1".into(), Some(100.0 * report.macro_f1));
            if let Some(ho) = &ho {
                file.metrics
                    .insert("held_out_accuracy".into(), ho.accuracy.map(|v| 100.0 * v));
                file.metrics
                    .insert("held_out_macro_f1".into(), Some(100.0 * ho.macro_f1));
            }
            if let Some(ci) = ci_f1 {
                file.ci.insert("macro_f1".into(), ci);
            }
            file.write(path)?;
        }
        Ok(())
    }

    fn print(
        &self,
        out: &Output,
        taxonomy: &Taxonomy,
        names: &[String],
        report: &ClassificationReport,
        ho: Option<&ClassificationReport>,
        ci_f1: Option<&ConfidenceInterval>,
    ) -> anyhow::Result<()> {
        let n = taxonomy.len();
        out.heading(&format!(
            "classes: {} intervals, {} classes (taxonomy {})",
            report.n,
            n,
            taxonomy.version()
        ))?;
        out.line(&format!("  Accuracy%  {}", pct(report.accuracy)))?;
        out.line(&format!(
            "  Macro-F1%  {}{}",
            pct(Some(report.macro_f1)),
            describe_ci(ci_f1, 100.0)
        ))?;
        if let Some(ho) = ho {
            out.line(&format!(
                "  held-out ({}): {} intervals, Accuracy% {}, Macro-F1% {}",
                self.held_out.join(", "),
                ho.n,
                pct(ho.accuracy),
                pct(Some(ho.macro_f1))
            ))?;
        }
        out.line("  class      support  predicted  P%      R%      F1%")?;
        for s in report
            .per_class
            .iter()
            .filter(|s| s.support > 0 || s.predicted > 0)
        {
            out.line(&format!(
                "  {:<10} {:>7}  {:>9}  {:>6}  {:>6}  {:>6}",
                names[usize::from(s.class)],
                s.support,
                s.predicted,
                pct(Some(s.precision)),
                pct(Some(s.recall)),
                pct(Some(s.f1))
            ))?;
        }
        Ok(())
    }
}

fn write_confusion(cm: &ConfusionMatrix, names: &[String], prefix: &Path) -> anyhow::Result<()> {
    let with_ext = |ext: &str| {
        let mut p = prefix.as_os_str().to_owned();
        p.push(ext);
        PathBuf::from(p)
    };
    narrated_dataset::write_atomic(with_ext(".csv"), cm.to_csv(names).as_bytes())?;
    narrated_dataset::write_atomic(with_ext(".svg"), cm.to_svg(names).as_bytes())?;
    Ok(())
}
