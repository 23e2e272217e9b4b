//! `narrated benchmark compare A B`: two benchmark folders side by side, cell by cell,
//! with percentile-bootstrap confidence intervals of each difference (B − A).
//!
//! A cell is matched by (protocol, fold, model, window, seed). Its figure is the test
//! part's per-interval Macro-F1 over the classes present (or accuracy), recomputed from
//! each side's `confusion.csv`, which holds the test intervals' (truth, prediction)
//! counts; the recomputed figure must equal the cell's `report.json`, or the folder is
//! refused as edited. A cell's interval resamples each side's intervals on its own — the
//! matrices do not say which interval of A is which of B, so the paired bootstrap is not
//! available there, and the unpaired one is the wider, conservative interval. A row's
//! interval (one model and window over folds × seeds) resamples the matched cells,
//! paired, as the unit that varies between runs. Both folders must be on one export
//! (`provenance.json`), or the two test parts would not be the same intervals.

use super::{Cell, Protocol, Results};
use crate::baselines::closed_set::Arch;
use crate::nn::checkpoint::load_json;
use crate::{Error, Result};
use narrated_eval::metrics::classification::ConfusionMatrix;
use narrated_eval::metrics::uncertainty::{ConfidenceInterval, SplitMix64, bootstrap_ci};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The figure compared.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Metric {
    /// Per-interval Macro-F1 over the classes present in the test part's ground truth.
    MacroF1,
    /// Per-interval accuracy.
    Accuracy,
}

impl Metric {
    fn title(self) -> &'static str {
        match self {
            Self::MacroF1 => "interval Macro-F1 (classes present)",
            Self::Accuracy => "interval accuracy",
        }
    }

    /// The figure of `m` in percent.
    fn of(self, m: &ConfusionMatrix) -> f64 {
        let present: Vec<u16> = (0..m.n_classes)
            .filter(|&c| m.counts[c].iter().any(|&v| v > 0))
            .map(|c| c as u16)
            .collect();
        let r = m.report(&present);
        100.0
            * match self {
                Self::MacroF1 => r.macro_f1,
                Self::Accuracy => r.accuracy.unwrap_or(0.0),
            }
    }

    fn reported(self, c: &Cell) -> Option<f64> {
        let t = c.report.test.as_ref()?;
        Some(
            100.0
                * match self {
                    Self::MacroF1 => t.intervals.macro_f1_present,
                    Self::Accuracy => t.intervals.accuracy,
                },
        )
    }
}

impl std::str::FromStr for Metric {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        match s {
            "macro-f1" => Ok(Self::MacroF1),
            "accuracy" => Ok(Self::Accuracy),
            _ => Err(Error::Invalid(format!(
                "metric `{s}`: expected macro-f1 or accuracy"
            ))),
        }
    }
}

/// How to compare.
#[derive(Clone, Debug)]
pub struct CompareOptions {
    /// The figure.
    pub metric: Metric,
    /// Bootstrap resamples.
    pub resamples: usize,
    /// Confidence level.
    pub level: f64,
    /// Bootstrap seed (same seed, same intervals).
    pub seed: u64,
}

/// One matched cell.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CellDiff {
    /// Protocol.
    pub protocol: Protocol,
    /// Fold.
    pub fold: String,
    /// Network.
    pub arch: Arch,
    /// Window, s.
    pub window_s: f64,
    /// Seed.
    pub seed: u64,
    /// Test intervals.
    pub n: usize,
    /// A's figure, percent.
    pub a: f64,
    /// B's figure, percent.
    pub b: f64,
    /// B − A, points.
    pub delta: f64,
    /// Its interval (intervals resampled on each side).
    pub ci: Option<ConfidenceInterval>,
}

/// One (protocol, model, window) over its matched cells.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RowDiff {
    /// Protocol.
    pub protocol: Protocol,
    /// Network.
    pub arch: Arch,
    /// Window, s.
    pub window_s: f64,
    /// Matched cells.
    pub n: usize,
    /// Mean of the cells' B − A, points.
    pub mean_delta: f64,
    /// Its interval (cells resampled, paired); none from a single cell.
    pub ci: Option<ConfidenceInterval>,
}

/// The comparison.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// The folders.
    pub a: PathBuf,
    /// The second folder.
    pub b: PathBuf,
    /// The figure.
    pub metric: Metric,
    /// Matched cells, in A's order.
    pub cells: Vec<CellDiff>,
    /// Per (protocol, model, window).
    pub rows: Vec<RowDiff>,
    /// Cells of one folder only (their folders, relative).
    pub unmatched: Vec<PathBuf>,
}

#[derive(Deserialize)]
struct Provenance {
    shards_index_sha256: String,
}

/// Compares benchmark folders `a` and `b`.
pub fn compare(a: &Path, b: &Path, opts: &CompareOptions) -> Result<Comparison> {
    let digest = |d: &Path| load_json::<Provenance>(&d.join("provenance.json"));
    let (da, db) = (digest(a)?, digest(b)?);
    if da.shards_index_sha256 != db.shards_index_sha256 {
        return Err(Error::Model {
            path: b.join("provenance.json"),
            message: format!(
                "another export than {}'s (index.json sha256 {} vs {}): the test parts differ",
                a.display(),
                db.shards_index_sha256,
                da.shards_index_sha256
            ),
        });
    }
    let (ra, rb): (Results, Results) = (
        load_json(&a.join("results.json"))?,
        load_json(&b.join("results.json"))?,
    );
    let key = |c: &Cell| {
        (
            c.protocol,
            c.fold.clone(),
            c.arch,
            c.window_s.to_bits(),
            c.seed,
        )
    };
    let mut cells = Vec::new();
    let mut unmatched: Vec<PathBuf> = rb
        .cells
        .iter()
        .filter(|c| !ra.cells.iter().any(|x| key(x) == key(c)))
        .map(|c| c.run.clone())
        .collect();
    for (i, ca) in ra.cells.iter().enumerate() {
        let Some(cb) = rb.cells.iter().find(|c| key(c) == key(ca)) else {
            unmatched.push(ca.run.clone());
            continue;
        };
        let ma = confusion(a, ca, opts.metric)?;
        let mb = confusion(b, cb, opts.metric)?;
        let (pa, pb) = (pairs(&ma), pairs(&mb));
        if pa.len() != pb.len() {
            return Err(Error::Model {
                path: b.join(&cb.run).join("confusion.csv"),
                message: format!(
                    "{} test intervals, {}'s cell has {}: not the same test part",
                    pb.len(),
                    a.display(),
                    pa.len()
                ),
            });
        }
        let (fa, fb) = (opts.metric.of(&ma), opts.metric.of(&mb));
        // Each side's own resamples, from generators of their own (seeded by the cell's
        // position, so every cell has its draws and a rerun the same ones).
        let mut rng_b =
            SplitMix64::new(opts.seed ^ (0x9E37_79B9_7F4A_7C15_u64.wrapping_mul(i as u64 + 1)));
        let n_classes = ma.n_classes;
        let ci = bootstrap_ci(
            pa.len(),
            opts.resamples,
            opts.level,
            opts.seed.wrapping_add(i as u64),
            |idx| {
                let ia: Vec<(usize, usize)> = idx.iter().map(|&k| pa[k]).collect();
                let ib: Vec<(usize, usize)> =
                    (0..pb.len()).map(|_| pb[rng_b.below(pb.len())]).collect();
                opts.metric.of(&matrix(&ib, n_classes)) - opts.metric.of(&matrix(&ia, n_classes))
            },
        );
        cells.push(CellDiff {
            protocol: ca.protocol,
            fold: ca.fold.clone(),
            arch: ca.arch,
            window_s: ca.window_s,
            seed: ca.seed,
            n: pa.len(),
            a: fa,
            b: fb,
            delta: fb - fa,
            ci,
        });
    }
    let rows = rows(&cells, opts);
    Ok(Comparison {
        a: a.to_owned(),
        b: b.to_owned(),
        metric: opts.metric,
        cells,
        rows,
        unmatched,
    })
}

fn rows(cells: &[CellDiff], opts: &CompareOptions) -> Vec<RowDiff> {
    let mut keys: Vec<(Protocol, Arch, u64)> = cells
        .iter()
        .map(|c| (c.protocol, c.arch, c.window_s.to_bits()))
        .collect();
    keys.sort_by(|x, y| {
        (x.0, x.1)
            .cmp(&(y.0, y.1))
            .then(f64::from_bits(x.2).total_cmp(&f64::from_bits(y.2)))
    });
    keys.dedup();
    keys.into_iter()
        .map(|(protocol, arch, w)| {
            let d: Vec<f64> = cells
                .iter()
                .filter(|c| c.protocol == protocol && c.arch == arch && c.window_s.to_bits() == w)
                .map(|c| c.delta)
                .collect();
            let mean = |idx: &[usize]| idx.iter().map(|&i| d[i]).sum::<f64>() / idx.len() as f64;
            let all: Vec<usize> = (0..d.len()).collect();
            RowDiff {
                protocol,
                arch,
                window_s: f64::from_bits(w),
                n: d.len(),
                mean_delta: mean(&all),
                // One cell cannot say how cells vary.
                ci: (d.len() > 1)
                    .then(|| bootstrap_ci(d.len(), opts.resamples, opts.level, opts.seed, mean))
                    .flatten(),
            }
        })
        .collect()
}

/// A cell's test confusion matrix from its `confusion.csv`, checked against its report.
fn confusion(dir: &Path, cell: &Cell, metric: Metric) -> Result<ConfusionMatrix> {
    let path = dir.join(&cell.run).join("confusion.csv");
    let (_, m) = super::per_class::read_confusion(&path)?;
    let reported = metric.reported(cell).ok_or_else(|| Error::Model {
        path: dir.join(&cell.run).join("report.json"),
        message: "no test part scored".into(),
    })?;
    let rebuilt = metric.of(&m);
    if (rebuilt - reported).abs() > 1e-6 {
        return Err(Error::Model {
            path,
            message: format!(
                "gives {} {rebuilt:.4} %, the cell's report.json {reported:.4} %: the files disagree",
                metric.title(),
            ),
        });
    }
    Ok(m)
}

/// The (truth, prediction) pair of every counted interval.
fn pairs(m: &ConfusionMatrix) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for (t, row) in m.counts.iter().enumerate() {
        for (p, &v) in row.iter().enumerate() {
            out.extend(std::iter::repeat_n((t, p), v as usize));
        }
    }
    out
}

fn matrix(pairs: &[(usize, usize)], n: usize) -> ConfusionMatrix {
    let mut counts = vec![vec![0u64; n]; n];
    for &(t, p) in pairs {
        counts[t][p] += 1;
    }
    ConfusionMatrix {
        n_classes: n,
        counts,
    }
}

fn ci_text(ci: Option<&ConfidenceInterval>) -> String {
    ci.map_or_else(
        || "—".into(),
        |c| format!("[{:+.1}, {:+.1}]", c.low, c.high),
    )
}

/// The comparison as Markdown: rows, then cells, then what matched nothing.
#[must_use]
pub fn markdown(c: &Comparison, level: f64) -> String {
    let pct = level * 100.0;
    let mut s = format!(
        "# Benchmark comparison\n\nB − A in points of test {}: A = `{}`, B = `{}`.\n\n\
         | Protocol | Model | Window | n | mean B − A | {pct:.0} % CI (cells) |\n|---|---|---:|---:|---:|---|\n",
        c.metric.title(),
        c.a.display(),
        c.b.display()
    );
    for r in &c.rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} s | {} | {:+.1} | {} |",
            r.protocol.name(),
            r.arch.title(),
            r.window_s,
            r.n,
            r.mean_delta,
            ci_text(r.ci.as_ref())
        );
    }
    let _ = write!(
        s,
        "\n| Cell | intervals | A | B | B − A | {pct:.0} % CI (intervals) |\n|---|---:|---:|---:|---:|---|\n"
    );
    for d in &c.cells {
        let _ = writeln!(
            s,
            "| {}-{}-{}-w{}-s{} | {} | {:.1} | {:.1} | {:+.1} | {} |",
            d.protocol.name(),
            d.fold,
            d.arch.name(),
            d.window_s,
            d.seed,
            d.n,
            d.a,
            d.b,
            d.delta,
            ci_text(d.ci.as_ref())
        );
    }
    s.push_str(
        "\nA cell's interval resamples each side's test intervals on its own (the confusion \
         matrices do not pair them, so it is the wider, unpaired interval); a row's resamples \
         its matched cells, paired.\n",
    );
    if !c.unmatched.is_empty() {
        let list: Vec<String> = c
            .unmatched
            .iter()
            .map(|p| p.display().to_string())
            .collect();
        let _ = writeln!(s, "\nIn one folder only: {}.", list.join(", "));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_come_from_the_matrix_and_its_intervals_round_trip() {
        // sit: 3 right, 1 called walk; walk: 2 right; `other` never true, once predicted.
        let m = ConfusionMatrix {
            n_classes: 3,
            counts: vec![vec![3, 1, 0], vec![0, 2, 0], vec![0, 0, 0]],
        };
        let p = pairs(&m);
        assert_eq!(p.len(), 6);
        assert_eq!(matrix(&p, 3), m);
        // F1 sit = 2·3 / (2·3 + 0 + 1) = 6/7, walk = 2·2 / (2·2 + 1 + 0) = 4/5; the
        // absent class does not count.
        let f1 = Metric::MacroF1.of(&m);
        assert!((f1 - 100.0 * (6.0 / 7.0 + 0.8) / 2.0).abs() < 1e-9, "{f1}");
        assert!((Metric::Accuracy.of(&m) - 100.0 * 5.0 / 6.0).abs() < 1e-9);
        assert!("f1".parse::<Metric>().is_err());
    }
}
