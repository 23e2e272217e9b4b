//! The report's per-class section: which kinds of event each model gets right, where the
//! averages of the main tables hide it (HAPT's postural transitions, 2–10 s between two
//! postures, are the hard part and one class, `other`, of that export).
//!
//! Closed set: recall and F1 per expert interval from the cells' test confusion matrices
//! (`confusion.csv`), summed over folds × seeds, so every test interval counts once per
//! seed (scikit-learn's `classification_report` on the pooled predictions; a class's
//! mean over folds would weigh a fold with one transition like one with twenty).
//! Localization: Recall@0.5 of each class's expert intervals (the output is
//! class-agnostic; the intervals are grouped by their class), pooled the same way from
//! the scores' `by_class`, for the closed-set timelines and stage 2's full and
//! sliding-window rows.

use super::Cell;
use crate::segmenter::ablation;
use crate::segmenter::eval::Scores;
use crate::{Error, Result};
use narrated_eval::metrics::classification::ConfusionMatrix;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// A confusion matrix as `confusion.csv` writes it: its class names (header order, the
/// same for rows and columns) and its counts (row = truth).
pub(super) fn read_confusion(path: &Path) -> Result<(Vec<String>, ConfusionMatrix)> {
    let text = fs_err::read_to_string(path)?;
    let bad = |line: usize, message: String| Error::Model {
        path: path.to_owned(),
        message: format!("line {line}: {message}"),
    };
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap_or_default()
        .split(',')
        .skip(1)
        .map(str::to_owned)
        .collect();
    let n = header.len();
    let mut counts = vec![vec![0u64; n]; n];
    for (i, line) in lines.enumerate() {
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != n + 1 {
            return Err(bad(
                i + 2,
                format!("{} fields, the header has {}", fields.len(), n + 1),
            ));
        }
        let row = header
            .iter()
            .position(|h| h == fields[0])
            .ok_or_else(|| bad(i + 2, format!("class `{}` is not a column", fields[0])))?;
        for (j, v) in fields[1..].iter().enumerate() {
            counts[row][j] = v
                .parse()
                .map_err(|_| bad(i + 2, format!("count `{v}` is not a whole number")))?;
        }
    }
    Ok((
        header,
        ConfusionMatrix {
            n_classes: n,
            counts,
        },
    ))
}

/// One class's pooled counts: expert intervals, those classified (or found) correctly,
/// and (closed set) the intervals predicted as it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct Counts {
    n: u64,
    hit: u64,
    predicted: u64,
}

impl Counts {
    fn recall(self) -> f64 {
        100.0 * self.hit as f64 / self.n as f64
    }

    fn f1(self) -> f64 {
        if self.n + self.predicted == 0 {
            return 0.0;
        }
        200.0 * self.hit as f64 / (self.n + self.predicted) as f64
    }
}

/// A column of a table: its title and its pooled counts per class.
type Column = (String, BTreeMap<String, Counts>);

/// The counts of the column titled `title`, added (empty) at the end where it is new.
fn column(columns: &mut Vec<Column>, title: String) -> &mut BTreeMap<String, Counts> {
    let at = columns
        .iter()
        .position(|(t, _)| *t == title)
        .unwrap_or_else(|| {
            columns.push((title, BTreeMap::new()));
            columns.len() - 1
        });
    &mut columns[at].1
}

/// The closed-set rows' pooled per-class counts, one column per (model, window), from
/// the XS cells' `confusion.csv` under `out`, and the cells that have none. A cell folder
/// kept with its `report.json` alone (a benchmark resumed from collected results) still
/// counts in every other table; here its column pools the cells that have the matrix and
/// says how many of its cells those are.
fn closed_set(out: &Path, cells: &[Cell]) -> Result<(Vec<Column>, Vec<String>)> {
    let mut columns: Vec<Column> = Vec::new();
    let mut missing = Vec::new();
    let mut counted: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    for c in cells.iter().filter(|c| c.protocol == super::Protocol::Xs) {
        if c.report.test.is_none() {
            continue;
        }
        let title = format!("{} {} s", c.arch.title(), c.window_s);
        let file = out.join(&c.run).join("confusion.csv");
        let tally = counted.entry(title.clone()).or_default();
        tally.1 += 1;
        // The column first, so the columns keep the cells' order whichever lack a matrix.
        let pooled = column(&mut columns, title);
        if !file.exists() {
            missing.push(c.run.display().to_string());
            continue;
        }
        tally.0 += 1;
        let (classes, m) = read_confusion(&file)?;
        for (t, row) in m.counts.iter().enumerate() {
            for (p, &k) in row.iter().enumerate() {
                pooled.entry(classes[t].clone()).or_default().n += k;
                pooled.entry(classes[p].clone()).or_default().predicted += k;
                if t == p {
                    pooled.entry(classes[t].clone()).or_default().hit += k;
                }
            }
        }
    }
    columns.retain(|(_, pooled)| !pooled.is_empty());
    for (title, _) in &mut columns {
        if let Some(&(with, all)) = counted.get(title.as_str())
            && with < all
        {
            *title = format!("{title} ({with} of {all} cells)");
        }
    }
    Ok((columns, missing))
}

/// Adds a scores' per-class recall to `pooled` (hits recovered from the percentages,
/// which are of whole intervals).
fn pool(pooled: &mut BTreeMap<String, Counts>, scores: &Scores) {
    for (class, r) in &scores.by_class {
        let e = pooled.entry(class.clone()).or_default();
        e.n += r.n as u64;
        e.hit += (r.recall_05 * r.n as f64 / 100.0).round() as u64;
    }
}

/// The localization columns with per-class recall: the closed-set XS timelines, then
/// stage 2's full and sliding-window rows.
fn localization(cells: &[Cell], stage2: &[ablation::Cell]) -> Vec<Column> {
    let mut columns: Vec<Column> = Vec::new();
    let mut add = |title: String, scores: &Scores| {
        if scores.by_class.is_empty() {
            return;
        }
        pool(column(&mut columns, title), scores);
    };
    for c in cells.iter().filter(|c| c.protocol == super::Protocol::Xs) {
        if let Some(l) = c.report.test.as_ref().and_then(|t| t.localization.as_ref()) {
            add(format!("{} {} s", c.arch.title(), c.window_s), l);
        }
    }
    for c in stage2 {
        if c.row == ablation::FULL_ROW || c.row == ablation::BASELINE_ROW {
            add(super::stage2::title(&c.row), &c.test);
        }
    }
    columns
}

/// One table: a row per class of any column, a cell per column (`fmt` of its counts, or
/// — where the column has none of the class).
fn table(s: &mut String, columns: &[Column], fmt: fn(Counts) -> String) {
    let mut classes: Vec<&String> = columns.iter().flat_map(|(_, m)| m.keys()).collect();
    classes.sort_unstable();
    classes.dedup();
    s.push_str("| Class | n |");
    for (title, _) in columns {
        let _ = write!(s, " {title} |");
    }
    s.push_str("\n|---|---:|");
    s.push_str(&"---:|".repeat(columns.len()));
    s.push('\n');
    for class in classes {
        let ns: Vec<u64> = columns
            .iter()
            .filter_map(|(_, m)| m.get(class).map(|c| c.n))
            .collect();
        let n = if ns.windows(2).all(|w| w[0] == w[1]) {
            ns.first().map_or_else(|| "—".into(), u64::to_string)
        } else {
            "varies".into()
        };
        let _ = write!(s, "| {class} | {n} |");
        for (_, m) in columns {
            match m.get(class).filter(|c| c.n > 0) {
                Some(&c) => {
                    let _ = write!(s, " {} |", fmt(c));
                }
                None => s.push_str(" — |"),
            }
        }
        s.push('\n');
    }
}

/// The section (empty when no XS cell or stage-2 row is there), read from the cells'
/// files under `out`.
pub(super) fn markdown(out: &Path, cells: &[Cell], stage2: &[ablation::Cell]) -> Result<String> {
    let (closed, missing) = closed_set(out, cells)?;
    if !missing.is_empty() {
        tracing::warn!(
            cells = missing.len(),
            first = %missing[0],
            "closed-set cells without confusion.csv: left out of the per-class table"
        );
    }
    let loc = localization(cells, stage2);
    let mut s = String::new();
    if closed.is_empty() && loc.is_empty() {
        return Ok(s);
    }
    s.push_str("\n## Per class (XS)\n");
    if !closed.is_empty() {
        s.push_str("\nClosed set, per expert interval: recall / F1, %.\n\n");
        table(&mut s, &closed, |c| {
            format!("{:.1} / {:.1}", c.recall(), c.f1())
        });
    }
    if !loc.is_empty() {
        s.push_str("\nTemporal localization: Recall@0.5 of each class's intervals, %.\n\n");
        table(&mut s, &loc, |c| format!("{:.1}", c.recall()));
    }
    s.push_str(
        "\nEach model's test parts pooled over folds × seeds (every test interval counts once \
         per seed; n: the class's intervals in them, \"varies\" where the rows' windows keep \
         different intervals). Localization output is class-agnostic: an interval counts as \
         found when an output interval of any class overlaps it at tIoU ≥ 0.5. Closed-set \
         timelines never merge windows predicted `other` into an interval, so an `other` \
         interval is found only where another class's interval happens to cover it.",
    );
    if !missing.is_empty() {
        let _ = write!(
            s,
            " {} XS closed-set cell{} (first: `{}`) ha{} no `confusion.csv` (a folder kept with \
             its `report.json` alone): left out of the closed-set per-class table, whose \
             columns say how many cells they pool; every other table counts them.",
            missing.len(),
            if missing.len() == 1 { "" } else { "s" },
            missing[0],
            if missing.len() == 1 { "s" } else { "ve" },
        );
    }
    if loc.is_empty() {
        s.push_str(
            " No report read has per-class localization (reports written before it lack \
             it; a finished stage-2 ablation adds it when run again, and a closed-set cell \
             when its `report.json` is removed and the benchmark run again: its kept \
             weights are scored again, in seconds, training nothing).",
        );
    }
    s.push('\n');
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pooled_counts_give_recall_and_f1() {
        // 3 `other` intervals, 2 right; 1 `sit` interval predicted `other`.
        let c = Counts {
            n: 3,
            hit: 2,
            predicted: 3,
        };
        assert!((c.recall() - 66.666_666).abs() < 1e-3);
        assert!((c.f1() - 66.666_666).abs() < 1e-3);
        let never = Counts {
            n: 0,
            hit: 0,
            predicted: 0,
        };
        assert!(never.f1().abs() < 1e-12);
    }

    #[test]
    fn a_malformed_confusion_csv_names_its_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("confusion.csv");
        fs_err::write(&path, "truth\\prediction,a,b\na,1,0\nb,0,x\n").unwrap();
        let e = read_confusion(&path).unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("`x`"), "{e}");
        fs_err::write(&path, "truth\\prediction,a,b\na,1,0\nc,0,1\n").unwrap();
        let e = read_confusion(&path).unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("`c`"), "{e}");
        fs_err::write(&path, "truth\\prediction,a,b\na,1,0\nb,2,3\n").unwrap();
        let (classes, m) = read_confusion(&path).unwrap();
        assert_eq!(classes, ["a", "b"]);
        assert_eq!(m.counts, [[1, 0], [2, 3]]);
    }

    #[test]
    fn cells_without_a_confusion_matrix_are_counted_and_named() {
        use super::super::Arch;
        use super::super::report::tests::cell;
        let dir = tempfile::tempdir().unwrap();
        let mut kept = cell("P01", Arch::TinyHar, 2.0, 0.5);
        kept.run = "cells/a".into();
        let mut bare = cell("P02", Arch::TinyHar, 2.0, 0.5);
        bare.run = "cells/b".into();
        fs_err::create_dir_all(dir.path().join("cells/a")).unwrap();
        fs_err::write(
            dir.path().join("cells/a/confusion.csv"),
            "truth\\prediction,sit,walk\nsit,3,1\nwalk,0,4\n",
        )
        .unwrap();
        let md = markdown(dir.path(), &[kept.clone(), bare], &[]).unwrap();
        assert!(md.contains("| TinyHAR 2 s (1 of 2 cells) |"), "{md}");
        assert!(md.contains("| sit | 4 | 75.0 / 85.7 |"), "{md}");
        assert!(
            md.contains("1 XS closed-set cell (first: `cells/b`) has no `confusion.csv`"),
            "{md}"
        );
        let md = markdown(dir.path(), &[kept], &[]).unwrap();
        assert!(
            md.contains("| TinyHAR 2 s |") && !md.contains("confusion.csv`"),
            "{md}"
        );
    }
}
