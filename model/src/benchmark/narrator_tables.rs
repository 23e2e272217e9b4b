//! ActNarrator's rows of the benchmark's tables, from the finished narrator runs
//! ([`super::actnarrator`]): the closed-set row (each test interval's caption mapped to
//! a class) with the same runs' nearest-neighbour captioner beside it
//! ([`crate::narrator::memory`]: what copying the closest training event's caption gets),
//! the localization row of the jointly trained segmenter, the captioning and
//! retrieval table, and the held-out-classes table.

use super::Protocol;
use super::actnarrator::NarratorCell;
use crate::baselines::closed_set::Arch;
use crate::stats::mean_std;
use std::fmt::Write as _;

/// ` m ± sd |` of `values` in percent (`scale` 100) or as they are, ` — |` when empty.
pub(super) fn cell(s: &mut String, values: &[f64], scale: f64, digits: usize) {
    if values.is_empty() {
        s.push_str(" — |");
    } else {
        let v: Vec<f64> = values.iter().map(|x| x * scale).collect();
        let (m, sd) = mean_std(&v);
        let _ = write!(s, " {m:.digits$} ± {sd:.digits$} |");
    }
}

fn of(cells: &[NarratorCell], p: Protocol) -> Vec<&NarratorCell> {
    cells.iter().filter(|c| c.protocol == p).collect()
}

/// The closed-set table's ActNarrator row for protocol `p` (per interval: accuracy,
/// Macro-F1 over the taxonomy and over the classes present; no windows).
pub fn closed_set_row(s: &mut String, cells: &[NarratorCell], p: Protocol) {
    let mine = of(cells, p);
    let sets: Vec<_> = mine
        .iter()
        .filter_map(|c| c.test.closed_set.as_ref())
        .collect();
    if sets.is_empty() {
        s.push_str(
            "| ActNarrator (caption → class) | — | 0 | not yet | not yet | not yet | — | — | — |\n",
        );
        return;
    }
    closed_set_cells(s, "ActNarrator (caption → class)", &sets);
    // The same runs' nearest-neighbour captioner (reports since the memory existed).
    let nearest: Vec<_> = mine
        .iter()
        .filter_map(|c| c.test.nearest.as_ref()?.closed_set.as_ref())
        .collect();
    if !nearest.is_empty() {
        closed_set_cells(s, "Nearest training caption (tokens, no model)", &nearest);
    }
}

/// A closed-set row's cells: `(fold, test Macro-F1 over the classes present)`.
type FoldFigures<'a> = Vec<(&'a str, f64)>;

/// The sentence the closed-set acceptance asks for: ActNarrator's caption → class
/// Macro-F1 (over the classes present: on a dataset with few of the 23 classes the
/// all-class figure is mostly absent classes) against the best closed-set model of the
/// run, on the means and paired by fold (a narrator run is one per fold; the baseline's
/// cells of a fold are averaged over its seeds).
pub fn versus(s: &mut String, narrators: &[NarratorCell], closed: &[super::Cell], p: Protocol) {
    let ours: Vec<(&str, f64)> = of(narrators, p)
        .iter()
        .filter_map(|c| {
            Some((
                c.fold.as_str(),
                c.test.closed_set.as_ref()?.macro_f1_present,
            ))
        })
        .collect();
    if ours.is_empty() {
        return;
    }
    let mut rows: Vec<(Arch, f64, FoldFigures)> = Vec::new();
    for (arch, w) in super::report::models(closed, p) {
        let theirs: Vec<(&str, f64)> = closed
            .iter()
            .filter(|c| c.protocol == p && c.arch == arch && c.window_s == w)
            .filter_map(|c| {
                Some((
                    c.fold.as_str(),
                    c.report.test.as_ref()?.intervals.macro_f1_present,
                ))
            })
            .collect();
        if !theirs.is_empty() {
            rows.push((arch, w, theirs));
        }
    }
    let ranked: Vec<(String, usize, f64)> = rows
        .iter()
        .map(|(arch, w, theirs)| {
            (
                format!("{} {w} s", arch.title()),
                super::report::fold_count(theirs.iter().map(|x| x.0)),
                crate::stats::column(theirs, |x| Some(x.1)).0,
            )
        })
        .collect();
    let Some((i, left_out)) = super::report::best_row(&ranked) else {
        return;
    };
    let (arch, w, theirs) = rows.swap_remove(i);
    let model = format!("{}, {w} s windows", arch.title());
    let pct = |v: &[(&str, f64)]| -> (f64, f64) {
        mean_std(&v.iter().map(|x| 100.0 * x.1).collect::<Vec<_>>())
    };
    let ((m, sd), (tm, tsd)) = (pct(&ours), pct(&theirs));
    let leads: Vec<f64> = ours
        .iter()
        .filter_map(|&(fold, f1)| {
            let at: Vec<f64> = theirs.iter().filter(|t| t.0 == fold).map(|t| t.1).collect();
            (!at.is_empty()).then(|| 100.0 * (f1 - at.iter().sum::<f64>() / at.len() as f64))
        })
        .collect();
    let _ = write!(
        s,
        "\n\nActNarrator (caption → class) against the best closed-set model of this run \
         ({model}), Macro-F1 over the classes present: {m:.1} ± {sd:.1} (n = {}) vs {tm:.1} \
         ± {tsd:.1} (n = {}), {:+.1} points (the paper's XS gap: +3.8).{}",
        ours.len(),
        theirs.len(),
        m - tm,
        super::report::left_out_sentence(&left_out)
    );
    if let Some(d) = crate::stats::paired(&leads) {
        let _ = write!(
            s,
            " Paired by fold (the baseline's seeds averaged) over the {} folds both have: \
             ahead in {}, by {:+.1} ± {:.1} points.",
            d.n, d.ahead, d.mean, d.sd
        );
    }
    s.push('\n');
}

fn closed_set_cells(s: &mut String, name: &str, sets: &[&crate::narrator::score::ClosedSet]) {
    let _ = write!(s, "| {name} | — | {} |", sets.len());
    let cols: [fn(&crate::narrator::score::ClosedSet) -> f64; 3] =
        [|c| c.accuracy, |c| c.macro_f1, |c| c.macro_f1_present];
    for f in cols {
        cell(s, &sets.iter().map(|c| f(c)).collect::<Vec<_>>(), 100.0, 1);
    }
    s.push_str(" — | — | — |\n");
}

/// The localization table's rows of the jointly trained segmenters, one per protocol.
pub fn localization_rows(s: &mut String, cells: &[NarratorCell], protocols: &[Protocol]) {
    for &p in protocols {
        let loc: Vec<_> = of(cells, p)
            .into_iter()
            .filter_map(|c| c.localization.as_ref())
            .collect();
        if loc.is_empty() {
            continue;
        }
        let _ = write!(
            s,
            "| {} | ActNarrator (stage 2, joint) | — | {} |",
            p.name(),
            loc.len()
        );
        cell(s, &loc.iter().map(|l| l.map).collect::<Vec<_>>(), 1.0, 1);
        cell(
            s,
            &loc.iter().map(|l| l.map_ranked).collect::<Vec<_>>(),
            1.0,
            1,
        );
        cell(
            s,
            &loc.iter().map(|l| l.recall_05).collect::<Vec<_>>(),
            1.0,
            1,
        );
        let b: Vec<f64> = loc.iter().filter_map(|l| l.boundary_error_s).collect();
        cell(s, &b, 1.0, 2);
        s.push('\n');
    }
}

/// The captioning and retrieval table (the paper's Table of dense captioning), and the
/// held-out-classes table where a run held classes out.
pub fn captioning(s: &mut String, cells: &[NarratorCell], protocols: &[Protocol]) {
    if cells.is_empty() {
        return;
    }
    s.push_str(
        "\n## Captioning and retrieval (ActNarrator)\n\n\
         | Protocol | n | BERTScore-F1 ↑ | Hit@1 ↑ | Hit@5 ↑ | MRR ↑ | nDCG@5 ↑ |\n\
         |---|---:|---:|---:|---:|---:|---:|\n",
    );
    for &p in protocols {
        let mine = of(cells, p);
        if mine.is_empty() {
            continue;
        }
        let _ = write!(s, "| {} | {} |", p.name(), mine.len());
        cell(
            s,
            &mine.iter().map(|c| c.test.bertscore_f1).collect::<Vec<_>>(),
            1.0,
            3,
        );
        let r: Vec<_> = mine
            .iter()
            .filter_map(|c| c.test.retrieval.as_ref())
            .collect();
        let cols: [fn(&narrated_eval::metrics::retrieval::RetrievalReport) -> Option<f64>; 4] =
            [|q| q.hit_at_1, |q| q.hit_at_5, |q| q.mrr, |q| q.ndcg_at_5];
        for (i, f) in cols.iter().enumerate() {
            let v: Vec<f64> = r.iter().filter_map(|q| f(q)).collect();
            if i < 2 {
                cell(s, &v, 100.0, 1);
            } else {
                cell(s, &v, 1.0, 3);
            }
        }
        s.push('\n');
    }
    s.push_str(
        "\nTest events of each fold (the expert intervals, captioned greedily), BERTScore \
         with each run's encoder (`report.json` names it); retrieval ranks the fold's \
         candidate pool by the caption's sentence embedding. The paper's XS row: BERTScore \
         0.734, Hit@1 36.2, nDCG@5 0.65 (roberta-large BERTScore, not comparable in \
         absolute terms).\n",
    );
    let held: Vec<_> = cells
        .iter()
        .filter_map(|c| {
            c.test
                .closed_set
                .as_ref()
                .and_then(|k| k.held_out.as_ref())
                .map(|h| (c.protocol, h))
        })
        .collect();
    if held.is_empty() {
        return;
    }
    let _ = write!(
        s,
        "\n## Held-out classes ({})\n\n\
         | Model | n | Held-out Acc ↑ | Held-out Macro-F1 ↑ |\n|---|---:|---:|---:|\n\
         | Closed-set DeepConvLSTM | — | N/A | N/A |\n| Closed-set TinyHAR | — | N/A | N/A |\n",
        held[0].1.classes.join(", ")
    );
    let _ = write!(s, "| ActNarrator (caption → class) | {} |", held.len());
    cell(
        s,
        &held.iter().map(|(_, h)| h.accuracy).collect::<Vec<_>>(),
        100.0,
        1,
    );
    cell(
        s,
        &held.iter().map(|(_, h)| h.macro_f1).collect::<Vec<_>>(),
        100.0,
        1,
    );
    s.push_str(
        "\n\nThe classes' intervals were removed from the runs' training and validation \
         sessions; the figures are over the test events of those classes, F1 averaged over \
         them. A closed-set classifier has no output for a class it never saw (N/A, as in \
         the paper).\n",
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baselines::closed_set::Arch;
    use crate::narrator::score::{CaptionScores, ClosedSet};

    fn narrator(fold: &str, f1: f64) -> NarratorCell {
        NarratorCell {
            protocol: Protocol::Xs,
            fold: fold.into(),
            run: "n".into(),
            test: CaptionScores {
                closed_set: Some(ClosedSet {
                    macro_f1_present: f1,
                    ..ClosedSet::default()
                }),
                ..CaptionScores::default()
            },
            localization: None,
        }
    }

    #[test]
    fn the_comparison_takes_the_best_baseline_and_pairs_by_fold() {
        use super::super::report::tests::cell;
        let mut seed1 = cell("P01", Arch::TinyHar, 2.0, 0.8);
        seed1.seed = 1;
        let closed = vec![
            cell("P01", Arch::TinyHar, 2.0, 0.6),
            seed1,
            cell("P02", Arch::TinyHar, 2.0, 0.7),
            cell("P01", Arch::DeepConvLstm, 1.0, 0.5),
        ];
        let mut s = String::new();
        versus(
            &mut s,
            &[narrator("P01", 0.75), narrator("P03", 0.9)],
            &closed,
            Protocol::Xs,
        );
        assert!(
            s.contains("(TinyHAR, 2 s windows), Macro-F1 over the classes present: 82.5 ± 10.6 (n = 2) vs 70.0 ± 10.0 (n = 3), +12.5 points"),
            "{s}"
        );
        // P01 against TinyHAR's two P01 seeds (0.6, 0.8): +5; P03 has no baseline cell.
        assert!(
            s.contains("over the 1 folds both have: ahead in 1, by +5.0 ± 0.0 points"),
            "{s}"
        );
        // A row over fewer folds is not the best, however high its mean, and is named.
        let mut partial = closed.clone();
        partial.push(cell("P01", Arch::DeepConvLstm, 5.0, 0.99));
        let mut s = String::new();
        versus(
            &mut s,
            &[narrator("P01", 0.75), narrator("P03", 0.9)],
            &partial,
            Protocol::Xs,
        );
        assert!(
            s.contains("(TinyHAR, 2 s windows)")
                && s.contains(
                    "Rows over fewer folds are not compared: DeepConvLSTM 1 s (1 of 2 folds), \
                     DeepConvLSTM 5 s (1 of 2 folds)."
                ),
            "{s}"
        );
        let mut s = String::new();
        versus(&mut s, &[], &closed, Protocol::Xs);
        assert!(s.is_empty(), "no narrator run, no sentence: {s}");
    }
}
