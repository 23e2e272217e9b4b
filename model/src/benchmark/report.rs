//! The benchmark's tables in the paper's shape: the closed-set comparison (accuracy and
//! Macro-F1 per window and per expert interval, by model and window length) for each
//! protocol, as mean ± sample standard deviation over folds and seeds.

use super::actnarrator::NarratorCell;
use super::{Cell, Protocol, narrator_tables, stage2};
use crate::baselines::closed_set::Arch;
use crate::baselines::closed_set::train::PartScores;
use crate::stats::mean_std;
use std::fmt::Write as _;

/// The figures of a cell's part, in column order: per interval (the paper's
/// comparison) accuracy, Macro-F1 over the taxonomy, Macro-F1 over the classes present;
/// then the same per window.
fn figures(t: &PartScores) -> [f64; 6] {
    [
        t.intervals.accuracy,
        t.intervals.macro_f1,
        t.intervals.macro_f1_present,
        t.windows.accuracy,
        t.windows.macro_f1,
        t.windows.macro_f1_present,
    ]
}

/// The `(network, window)` pairs of protocol `p`'s cells, in table order.
pub(super) fn models(cells: &[Cell], p: Protocol) -> Vec<(Arch, f64)> {
    let mut keys: Vec<(Arch, f64)> = cells
        .iter()
        .filter(|c| c.protocol == p)
        .map(|c| (c.arch, c.window_s))
        .collect();
    keys.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
    keys.dedup();
    keys
}

/// A localization row's cells: `(fold, seed, test mAP)`.
type MapCells<'a> = Vec<(&'a str, u64, f64)>;

/// Which row of a table is "the best closed-set model of this run", each row given as
/// `(title, folds its cells cover, mean)`: the highest mean among the rows over the most
/// folds (the first of equals). A row over fewer folds is never chosen, since its mean is
/// over other subjects: a grid still training (`--finished-only`) would otherwise crown
/// a row of one easy fold. Returns the chosen index and the rows left out for their
/// folds, as `title (k of n folds)`.
pub(super) fn best_row(rows: &[(String, usize, f64)]) -> Option<(usize, Vec<String>)> {
    let most = rows.iter().map(|r| r.1).max()?;
    let mut best: Option<usize> = None;
    for (i, r) in rows.iter().enumerate() {
        if r.1 == most && best.is_none_or(|b| r.2 > rows[b].2) {
            best = Some(i);
        }
    }
    let left_out = rows
        .iter()
        .filter(|r| r.1 < most)
        .map(|r| format!("{} ({} of {most} folds)", r.0, r.1))
        .collect();
    Some((best?, left_out))
}

/// The distinct folds among `folds`.
pub(super) fn fold_count<'a>(folds: impl Iterator<Item = &'a str>) -> usize {
    folds.collect::<std::collections::BTreeSet<_>>().len()
}

/// The sentence naming the rows `best_row` left out, if any.
pub(super) fn left_out_sentence(left_out: &[String]) -> String {
    if left_out.is_empty() {
        String::new()
    } else {
        format!(
            " Rows over fewer folds are not compared: {}.",
            left_out.join(", ")
        )
    }
}

/// `(arch, window)` rows of one protocol, each with its cells' test figures.
fn rows(cells: &[Cell], p: Protocol) -> Vec<(Arch, f64, Vec<[f64; 6]>)> {
    models(cells, p)
        .into_iter()
        .map(|(arch, w)| {
            let of: Vec<&Cell> = cells
                .iter()
                .filter(|c| c.protocol == p && c.arch == arch && c.window_s == w)
                .collect();
            let figs = of
                .iter()
                .filter_map(|c| c.report.test.as_ref().map(figures))
                .collect();
            (arch, w, figs)
        })
        .collect()
}

/// `report.md`: one closed-set table per protocol, then how the figures were made.
#[must_use]
pub fn markdown(
    cells: &[Cell],
    protocols: &[Protocol],
    actnarrator: Option<&ActNarratorRows<'_>>,
    stage2: &[crate::segmenter::ablation::Cell],
    shards_sha256: &str,
    command: &str,
) -> String {
    let mut s = String::from("# Benchmark\n");
    for &p in protocols {
        let title = match p {
            Protocol::Xs => "Closed-set classification, XS (leave one subject out)",
            Protocol::Xsp => "Closed-set classification, XSP (subject and positions held out)",
            Protocol::Missing | Protocol::HeldOut => continue,
        };
        let _ = write!(
            s,
            "\n## {title}\n\n\
             | Model | Window | n | Acc ↑ | Macro-F1 ↑ | Macro-F1 (present) ↑ | Window Acc | Window Macro-F1 | Window Macro-F1 (present) |\n\
             |---|---:|---:|---:|---:|---:|---:|---:|---:|\n"
        );
        for (arch, w, figs) in rows(cells, p) {
            let _ = write!(s, "| {} | {w} s | {} |", arch.title(), figs.len());
            for i in 0..6 {
                let v: Vec<f64> = figs.iter().map(|f| 100.0 * f[i]).collect();
                if v.is_empty() {
                    s.push_str(" — |");
                } else {
                    let (m, sd) = mean_std(&v);
                    let _ = write!(s, " {m:.1} ± {sd:.1} |");
                }
            }
            s.push('\n');
        }
        if let Some(a) = actnarrator {
            narrator_tables::closed_set_row(&mut s, a.cells, p);
        }
        let mut folds: Vec<&str> = cells
            .iter()
            .filter(|c| c.protocol == p)
            .map(|c| c.fold.as_str())
            .collect();
        folds.sort_unstable();
        folds.dedup();
        let _ = write!(
            s,
            "\nTest parts of folds {} (n = folds × seeds), in percent; mean ± sample standard \
             deviation. Acc and Macro-F1 are per expert interval (the majority vote of the \
             windows centred in it: the paper's comparison), then per window (50 % overlap). \
             Macro-F1 averages over every taxonomy class (absent ones count 0, as the \
             narrator's closed-set view does); \"present\" over the classes in each test \
             part's ground truth. Early stopping and model selection used each fold's \
             validation part only.",
            folds.join(", ")
        );
        if let Some(a) = actnarrator {
            narrator_tables::versus(&mut s, a.cells, cells, p);
        }
        s.push('\n');
    }
    localization(
        &mut s,
        cells,
        protocols,
        actnarrator.map_or(&[], |a| a.cells),
        stage2,
    );
    if let Some(a) = actnarrator {
        narrator_tables::captioning(&mut s, a.cells, protocols);
        if !a.missing.is_empty() {
            s.push_str(
                "\nActNarrator's missing rows are left empty, not estimated: the grid does not \
                 train them (a fold's tokenizer and joint model take hours on a CPU). Train \
                 each into `--narrators` with:\n\n",
            );
            for c in a.missing {
                let _ = writeln!(s, "    {c}");
            }
        }
    }
    let _ = write!(
        s,
        "\n## Provenance\n\n- command: `{command}`\n- export `index.json` sha256: `{shards_sha256}`\n\
         - every cell's settings: `cells/<cell>/config.json`; its epochs: `metrics.jsonl`; \
         its test confusion matrix (per interval): `confusion.csv`, `confusion.svg`\n\
         - per fold, each model's test Macro-F1 (classes present): `folds-<protocol>.svg`\n"
    );
    s
}

/// ActNarrator's part of the report: the finished runs' figures, and the commands that
/// train the missing ones.
pub struct ActNarratorRows<'a> {
    /// The runs found.
    pub cells: &'a [NarratorCell],
    /// One command per (protocol, fold) without a run.
    pub missing: &'a [String],
}

/// The localization table: each closed-set model's timeline of merged windows against
/// the expert intervals, with stage 2's measures (test, threshold chosen on validation),
/// the jointly trained segmenters' rows and a stage-2 ablation's.
fn localization(
    s: &mut String,
    cells: &[Cell],
    protocols: &[Protocol],
    narrators: &[NarratorCell],
    stage2: &[crate::segmenter::ablation::Cell],
) {
    let mut keys: Vec<(Protocol, Arch, f64)> = cells
        .iter()
        .filter(|c| protocols.contains(&c.protocol))
        .map(|c| (c.protocol, c.arch, c.window_s))
        .collect();
    keys.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.total_cmp(&b.2)));
    keys.dedup();
    if keys.is_empty() && narrators.is_empty() && stage2.is_empty() {
        return;
    }
    s.push_str(
        "\n## Temporal localization\n\n\
         | Protocol | Model | Window | n | mAP ↑ | ranked mAP ↑ | R@0.5 ↑ | Boundary (s) ↓ |\n\
         |---|---|---:|---:|---:|---:|---:|---:|\n",
    );
    // The closed-set XS rows, of which `best_row`'s is compared with stage 2.
    let mut xs_rows: Vec<(&str, f64, MapCells)> = Vec::new();
    for (p, arch, w) in keys {
        let scored: Vec<(&str, u64, &crate::segmenter::eval::Scores)> = cells
            .iter()
            .filter(|c| c.protocol == p && c.arch == arch && c.window_s == w)
            .filter_map(|c| {
                let l = c.report.test.as_ref()?.localization.as_ref()?;
                Some((c.fold.as_str(), c.seed, l))
            })
            .collect();
        let loc: Vec<_> = scored.iter().map(|c| c.2).collect();
        let _ = write!(
            s,
            "| {} | {} | {w} s | {} |",
            p.name(),
            arch.title(),
            loc.len()
        );
        let cols: [fn(&crate::segmenter::eval::Scores) -> Option<f64>; 4] = [
            |l| Some(l.map),
            |l| Some(l.map_ranked),
            |l| Some(l.recall_05),
            |l| l.boundary_error_s,
        ];
        for (i, f) in cols.iter().enumerate() {
            let v: Vec<f64> = loc.iter().filter_map(|l| f(l)).collect();
            if v.is_empty() {
                s.push_str(" — |");
            } else {
                let (m, sd) = mean_std(&v);
                let p = if i == 3 { 2 } else { 1 };
                let _ = write!(s, " {m:.p$} ± {sd:.p$} |");
            }
        }
        s.push('\n');
        let maps: Vec<(&str, u64, f64)> = scored.iter().map(|c| (c.0, c.1, c.2.map)).collect();
        if p == Protocol::Xs && !maps.is_empty() {
            xs_rows.push((arch.title(), w, maps));
        }
    }
    let ranked: Vec<(String, usize, f64)> = xs_rows
        .iter()
        .map(|(model, w, maps)| {
            (
                format!("{model} {w} s"),
                fold_count(maps.iter().map(|c| c.0)),
                crate::stats::column(maps, |c| Some(c.2)).0,
            )
        })
        .collect();
    let best = best_row(&ranked).map(|(i, left_out)| {
        let (model, window, cells) = xs_rows.swap_remove(i);
        stage2::Best {
            model,
            window,
            cells,
            left_out,
        }
    });
    narrator_tables::localization_rows(s, narrators, protocols);
    stage2::rows(s, stage2);
    s.push_str(
        "\nClosed-set rows: consecutive windows of one predicted class (not `other`) merge \
         into an interval scored by the class's mean probability. ActNarrator's: the jointly \
         trained segmenter's timeline (threshold chosen on validation). Both class-agnostic \
         ActivityNet matching at tIoU 0.3/0.5/0.7 against the expert intervals, as stage 2's \
         own runs (`narrated train segmenter`) are scored, so the rows compare. Stage 2's \
         rows (where `--stage2` names an ablation): `narrated train segmenter-ablation`'s \
         cells on this export and these folds, over folds × seeds.\n",
    );
    stage2::versus(s, stage2, best.as_ref());
}

/// Every cell's validation and test figures as CSV.
#[must_use]
pub fn results_csv(cells: &[Cell]) -> String {
    let mut s = String::from(
        "protocol,fold,model,window_s,seed,epochs,best_epoch,part,interval_acc,interval_macro_f1,interval_macro_f1_present,window_acc,window_macro_f1,window_macro_f1_present,run\n",
    );
    for c in cells {
        let parts = [
            ("validation", Some(&c.report.validation)),
            ("test", c.report.test.as_ref()),
        ];
        for (name, part) in parts {
            let Some(t) = part else { continue };
            let f = figures(t);
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{},{name},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{}",
                c.protocol.name(),
                c.fold,
                c.arch.name(),
                c.window_s,
                c.seed,
                c.report.epochs,
                c.report.best_epoch,
                f[0],
                f[1],
                f[2],
                f[3],
                f[4],
                f[5],
                c.run.display()
            );
        }
    }
    s
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::baselines::closed_set::ClosedSetReport;
    use crate::baselines::closed_set::train::ClassScores;

    /// A finished XS cell of `fold` whose figures are all `f1`, in `cells/x`.
    pub(in crate::benchmark) fn cell(fold: &str, arch: Arch, w: f64, f1: f64) -> Cell {
        let scores = |x: f64| ClassScores {
            n: 10,
            accuracy: x,
            macro_f1: x,
            macro_f1_present: x,
            classes: vec!["sit".into()],
        };
        let part = PartScores {
            sessions: 1,
            windows: scores(f1 / 2.0),
            intervals: scores(f1),
            localization: None,
        };
        Cell {
            protocol: Protocol::Xs,
            fold: fold.into(),
            arch,
            window_s: w,
            seed: 0,
            report: ClosedSetReport {
                epochs: 3,
                best_epoch: 2,
                classes: vec!["sit".into(), "other".into()],
                train_windows: [100, 0],
                validation: part.clone(),
                test: Some(part),
            },
            run: "cells/x".into(),
        }
    }

    #[test]
    fn the_best_row_is_the_highest_mean_over_the_most_folds() {
        let row = |t: &str, folds, mean| (t.to_owned(), folds, mean);
        let rows = [
            row("a", 5, 60.0),
            row("b", 1, 90.0),
            row("c", 5, 62.0),
            row("d", 5, 62.0),
            row("e", 3, 70.0),
        ];
        let (i, left_out) = best_row(&rows).unwrap();
        assert_eq!(i, 2, "the first of equal means");
        assert_eq!(left_out, ["b (1 of 5 folds)", "e (3 of 5 folds)"]);
        assert_eq!(
            left_out_sentence(&left_out),
            " Rows over fewer folds are not compared: b (1 of 5 folds), e (3 of 5 folds)."
        );
        assert_eq!(best_row(&rows[1..2]).unwrap(), (0, Vec::new()));
        assert!(best_row(&[]).is_none() && left_out_sentence(&[]).is_empty());
        assert_eq!(fold_count(["P01", "P02", "P01"].into_iter()), 2);
    }

    #[test]
    fn rows_aggregate_folds_per_model_and_window() {
        let cells = vec![
            cell("P01", Arch::TinyHar, 2.0, 0.5),
            cell("P02", Arch::TinyHar, 2.0, 0.7),
            cell("P01", Arch::DeepConvLstm, 1.0, 0.4),
        ];
        let rows = ActNarratorRows {
            cells: &[],
            missing: &["narrated train narrator ... --out n/xs-P01".to_owned()],
        };
        let md = markdown(
            &cells,
            &[Protocol::Xs],
            Some(&rows),
            &[],
            "ab",
            "narrated benchmark",
        );
        assert!(md.contains("| DeepConvLSTM | 1 s | 1 | 40.0 ± 0.0 | 40.0 ± 0.0 | 40.0 ± 0.0 | 20.0 ± 0.0 | 20.0 ± 0.0 | 20.0 ± 0.0 |"), "{md}");
        assert!(md.contains("| TinyHAR | 2 s | 2 | 60.0 ± 14.1 |"), "{md}");
        assert!(
            md.contains("ActNarrator (caption → class) | — | 0 | not yet"),
            "{md}"
        );
        assert!(
            md.contains("    narrated train narrator ... --out n/xs-P01"),
            "{md}"
        );
        assert!(md.find("DeepConvLSTM").unwrap() < md.find("TinyHAR").unwrap());
        let csv = results_csv(&cells);
        assert_eq!(
            csv.lines().count(),
            1 + 3 * 2,
            "validation and test per cell"
        );
    }
}
