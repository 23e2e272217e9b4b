//! The missing-sensor protocol (paper Section 4.4): every XS cell's model, trained on all
//! positions, scored on its test part with only a subset of positions available; beside
//! it, the same network trained (and tested) on the subset alone — the paper's seven
//! subsets of the release's `missing_sensor.json`, from one position to all 15.

use super::{Key, Runner};
use crate::baselines::closed_set::Arch;
use crate::baselines::closed_set::ClosedSetReport;
use crate::baselines::closed_set::train::{PartScores, evaluate_subset};
use crate::stats::mean_std;
use crate::{Error, Result};
use narrated_dataset::Progress;
use narrated_release::splits::MISSING_SENSOR_SUBSETS;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::fmt::Write as _;

/// Subsets besides "all" (whose row is the XS cell itself).
pub const SUBSETS: usize = MISSING_SENSOR_SUBSETS.len() - 1;

/// One (XS cell, subset): the test scores of the model trained on all positions and of
/// the one trained on the subset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MissingRow {
    /// Fold.
    pub fold: String,
    /// Network.
    pub arch: Arch,
    /// Window, s.
    pub window_s: f64,
    /// Seed.
    pub seed: u64,
    /// Subset name (`wrist_r`, `head+thigh_l+wrist_r`, `all`).
    pub subset: String,
    /// Trained on all positions, tested on the subset.
    pub train_all: PartScores,
    /// Trained and tested on the subset.
    pub train_subset: PartScores,
}

/// The subset rows of one XS cell (`report`: its own, the "all" row).
pub(super) fn rows(
    runner: &mut Runner<'_>,
    key: &Key,
    report: &ClosedSetReport,
    grid_bar: &dyn Progress,
) -> Result<Vec<MissingRow>> {
    let (_, fold, arch, window_s, seed) = key.clone();
    let test = report
        .test
        .clone()
        .ok_or_else(|| Error::Invalid(format!("fold {fold}: no test part")))?;
    let row = |subset: &str, train_all, train_subset| MissingRow {
        fold: fold.clone(),
        arch,
        window_s,
        seed,
        subset: subset.to_owned(),
        train_all,
        train_subset,
    };
    let mut out = vec![row("all", test.clone(), test)];
    let xs_dir = runner.b.out.join(super::cell_dir(key, None));
    for (name, positions) in &MISSING_SENSOR_SUBSETS[1..] {
        let keep: BTreeSet<String> = positions.iter().map(|p| p.code().to_owned()).collect();
        let streams = runner.streams(window_s)?;
        let train_all = evaluate_subset(streams, &runner.options(key, &xs_dir), &keep)?;
        let sub = streams.restricted(&keep);
        let (sub_report, _) = runner.cell(key, Some((name, &sub)))?;
        out.push(row(name, train_all, sub_report.test.unwrap_or_default()));
        grid_bar.advance(1);
    }
    Ok(out)
}

/// One table per (network, window): rows the subsets, per-interval accuracy and
/// Macro-F1 of both training conditions, mean ± std over folds and seeds.
#[must_use]
pub fn markdown(rows: &[MissingRow]) -> String {
    let mut s = String::new();
    let mut models: Vec<(Arch, f64)> = rows.iter().map(|r| (r.arch, r.window_s)).collect();
    models.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
    models.dedup();
    for (arch, w) in models {
        let _ = write!(
            s,
            "\n## Missing sensors, XS — {} ({w} s)\n\n\
             | Inference sensors | n | Train on all: Acc ↑ | Macro-F1 ↑ | Train on subset: Acc ↑ | Macro-F1 ↑ |\n\
             |---|---:|---:|---:|---:|---:|\n",
            arch.title()
        );
        for (name, _) in &MISSING_SENSOR_SUBSETS {
            let of: Vec<&MissingRow> = rows
                .iter()
                .filter(|r| r.arch == arch && r.window_s == w && r.subset == *name)
                .collect();
            let _ = write!(s, "| {name} | {} |", of.len());
            let cols: [fn(&MissingRow) -> f64; 4] = [
                |r| r.train_all.intervals.accuracy,
                |r| r.train_all.intervals.macro_f1,
                |r| r.train_subset.intervals.accuracy,
                |r| r.train_subset.intervals.macro_f1,
            ];
            for f in cols {
                let v: Vec<f64> = of.iter().map(|r| 100.0 * f(r)).collect();
                let (m, sd) = mean_std(&v);
                let _ = write!(s, " {m:.1} ± {sd:.1} |");
            }
            s.push('\n');
        }
    }
    if !rows.is_empty() {
        s.push_str(
            "\nPer expert interval, in percent (Macro-F1 over the taxonomy's classes). \"Train on \
             all\" is the XS cell's model with only the subset's positions filled at test time; \
             \"train on subset\" a model of the subset's channels alone. The test sessions are \
             those that record every position of the subset.\n",
        );
    }
    s
}
