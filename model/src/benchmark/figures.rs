//! The per-fold figures: `BENCH/folds-<protocol>.svg`, one group of bars per fold, one
//! bar per model row (closed-set network and window, and ActNarrator where its runs
//! were read), the test part's per-interval Macro-F1 over the classes present (mean over
//! seeds). Where the tables give mean ± std over folds, these show which fold moves it.

use super::actnarrator::NarratorCell;
use super::{Cell, Protocol};
use crate::plot::{Bars, PALETTE, bar_chart};
use crate::stats::mean_std;

/// The figure of protocol `p`, or `None` when it has no cell.
#[must_use]
pub fn folds_svg(cells: &[Cell], narrators: &[NarratorCell], p: Protocol) -> Option<String> {
    let mut folds: Vec<&str> = cells
        .iter()
        .filter(|c| c.protocol == p)
        .map(|c| c.fold.as_str())
        .chain(
            narrators
                .iter()
                .filter(|c| c.protocol == p)
                .map(|c| c.fold.as_str()),
        )
        .collect();
    folds.sort_unstable();
    folds.dedup();
    if folds.is_empty() {
        return None;
    }
    let mut rows: Vec<(crate::baselines::closed_set::Arch, f64)> = cells
        .iter()
        .filter(|c| c.protocol == p)
        .map(|c| (c.arch, c.window_s))
        .collect();
    rows.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
    rows.dedup();
    let mut series: Vec<Bars<'_>> = rows
        .iter()
        .enumerate()
        .map(|(i, &(arch, w))| Bars {
            label: format!("{} {w} s", arch.title()),
            colour: PALETTE[i % PALETTE.len()],
            values: folds
                .iter()
                .map(|f| {
                    let v: Vec<f64> = cells
                        .iter()
                        .filter(|c| c.protocol == p && c.arch == arch && c.window_s == w)
                        .filter(|c| c.fold == *f)
                        .filter_map(|c| c.report.test.as_ref())
                        .map(|t| 100.0 * t.intervals.macro_f1_present)
                        .collect();
                    (!v.is_empty()).then(|| mean_std(&v).0)
                })
                .collect(),
        })
        .collect();
    let narrated: Vec<Option<f64>> = folds
        .iter()
        .map(|f| {
            narrators
                .iter()
                .find(|c| c.protocol == p && c.fold == *f)
                .and_then(|c| c.test.closed_set.as_ref())
                .map(|c| 100.0 * c.macro_f1_present)
        })
        .collect();
    if narrated.iter().any(Option::is_some) {
        series.push(Bars {
            label: "ActNarrator".into(),
            colour: PALETTE[series.len() % PALETTE.len()],
            values: narrated,
        });
    }
    Some(bar_chart(
        &format!(
            "{}: test Macro-F1 (classes present) per interval, by fold",
            p.name()
        ),
        "Macro-F1 (%)",
        100.0,
        &folds,
        &series,
    ))
}
