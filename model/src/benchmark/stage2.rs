//! Stage 2's rows of the localization table, from a finished stage-2 ablation
//! (`narrated train segmenter-ablation --out DIR`, read with `--stage2 DIR`).
//!
//! Like ActNarrator's runs, these are read, not trained: a fold's Spectral tokenizer,
//! its tokens and the segmenters cost hours on a CPU against minutes for a closed-set
//! cell. Every cell of `DIR/cells.json` whose fold is one of the benchmark's is checked
//! against its run folder (`DIR/<row>-<fold>-s<seed>/config.json`): the split must be
//! the fold's XS split and the export's digest the benchmark's, so a table never mixes
//! two exports. Cells of other folds are left out (the report counts them).

use super::narrator_tables::cell;
use crate::nn::checkpoint::load_json;
use crate::nn::inputs::{Inputs, check_export};
use crate::segmenter::ablation::{Cell, FULL_ROW};
use crate::segmenter::eval::Scores;
use crate::split::SplitSpec;
use crate::stats::mean_std;
use crate::{Error, Result};
use serde::Deserialize;
use std::fmt::Write as _;
use std::path::Path;

/// The part of a segmenter's or sliding-window baseline's `config.json` the check reads
/// (both record these two; the rest differs).
#[derive(Deserialize)]
struct Trained {
    split: SplitSpec,
    #[serde(default)]
    inputs: Inputs,
}

/// The cells of the ablation in `dir` on `folds`, each checked against the benchmark's
/// export, and how many cells of other folds were left out.
pub fn load(dir: &Path, folds: &[String], shards_sha256: &str) -> Result<(Vec<Cell>, usize)> {
    let file = dir.join("cells.json");
    if !file.is_file() {
        return Err(Error::Model {
            path: file,
            message: "missing: --stage2 names a finished `narrated train segmenter-ablation` \
                      folder (its cells.json is written when the ablation ends)"
                .into(),
        });
    }
    let all: Vec<Cell> = load_json(&file)?;
    let total = all.len();
    let mut out = Vec::new();
    for mut cell in all.into_iter().filter(|c| folds.contains(&c.fold)) {
        // The run folder as the ablation named it, found under `dir` wherever it moved.
        let run = dir.join(cell.run.file_name().ok_or_else(|| Error::Model {
            path: file.clone(),
            message: format!("cell {} of fold {}: no run folder", cell.row, cell.fold),
        })?);
        let config = run.join("config.json");
        let trained: Trained = load_json(&config)?;
        let expected = SplitSpec::Xs {
            fold: cell.fold.clone(),
        };
        if trained.split != expected {
            return Err(Error::Model {
                path: config,
                message: format!(
                    "trained on split {}, but cells.json lists it under fold {}",
                    trained.split, cell.fold
                ),
            });
        }
        check_export(&config, &trained.inputs.shards_sha256, shards_sha256)?;
        cell.run = run;
        out.push(cell);
    }
    if out.is_empty() {
        return Err(Error::Model {
            path: file,
            message: format!(
                "none of its {total} cells is on the benchmark's folds ({})",
                folds.join(", ")
            ),
        });
    }
    let left_out = total - out.len();
    Ok((out, left_out))
}

/// The table title of an ablation row.
pub(super) fn title(label: &str) -> String {
    let t = label.trim();
    match t.strip_prefix("stage 2") {
        Some(rest) => format!("Stage 2{rest}"),
        None => format!("Stage 2 ablation: {t}"),
    }
}

/// The localization table's stage-2 rows, in the ablation's row order (mAP, ranked mAP,
/// Recall@0.5 in percent as the segmenter scores them, boundary error in s).
pub(super) fn rows(s: &mut String, cells: &[Cell]) {
    let mut labels: Vec<&str> = Vec::new();
    for c in cells {
        if !labels.contains(&c.row.as_str()) {
            labels.push(&c.row);
        }
    }
    for label in labels {
        let of: Vec<&Scores> = cells
            .iter()
            .filter(|c| c.row == label)
            .map(|c| &c.test)
            .collect();
        let _ = write!(s, "| xs | {} | — | {} |", title(label), of.len());
        let pick = |f: fn(&Scores) -> f64| of.iter().map(|l| f(l)).collect::<Vec<_>>();
        cell(s, &pick(|l| l.map), 1.0, 1);
        cell(s, &pick(|l| l.map_ranked), 1.0, 1);
        cell(s, &pick(|l| l.recall_05), 1.0, 1);
        let b: Vec<f64> = of.iter().filter_map(|l| l.boundary_error_s).collect();
        cell(s, &b, 1.0, 2);
        s.push('\n');
    }
}

/// The closed-set model stage 2 is compared with: the XS row of the highest mean mAP
/// among those over the most folds (`report::best_row`).
pub(super) struct Best<'a> {
    /// Its title.
    pub model: &'a str,
    /// Its window, s.
    pub window: f64,
    /// Its cells' `(fold, seed, test mAP)`.
    pub cells: Vec<(&'a str, u64, f64)>,
    /// The rows not compared for covering fewer folds, as `title (k of n folds)`.
    pub left_out: Vec<String>,
}

/// The sentences the external-dataset acceptance asks for: does the full stage 2 beat
/// the best closed-set model's merged-interval mAP in this run, and by how much — on the
/// means, then paired by (fold, seed) over the cells both have, since a lead on the mean
/// can hide cells where it is behind (the brief's "a distribution, not a seed").
pub(super) fn versus(s: &mut String, cells: &[Cell], best: Option<&Best>) {
    let full: Vec<&Cell> = cells.iter().filter(|c| c.row == FULL_ROW).collect();
    let Some(best) = best else {
        return;
    };
    if full.is_empty() || best.cells.is_empty() {
        return;
    }
    let maps: Vec<f64> = full.iter().map(|c| c.test.map).collect();
    let theirs: Vec<f64> = best.cells.iter().map(|c| c.2).collect();
    let (ours, sd) = mean_std(&maps);
    let (them, their_sd) = mean_std(&theirs);
    let _ = writeln!(
        s,
        "\nStage 2 (full) against the best closed-set timeline of this run ({}, {} s \
         windows), XS mAP: {ours:.1} ± {sd:.1} (n = {}) vs {them:.1} ± {their_sd:.1} (n = {}), \
         {:+.1} points.{}",
        best.model,
        best.window,
        maps.len(),
        theirs.len(),
        ours - them,
        super::report::left_out_sentence(&best.left_out)
    );
    let leads: Vec<f64> = full
        .iter()
        .filter_map(|c| {
            let (_, _, map) = best.cells.iter().find(|b| b.0 == c.fold && b.1 == c.seed)?;
            Some(c.test.map - map)
        })
        .collect();
    let Some(d) = crate::stats::paired(&leads) else {
        return;
    };
    let _ = writeln!(
        s,
        "Paired by fold and seed over the {} cells both have: stage 2 is ahead in {}, \
         by {:+.1} ± {:.1} points ({:+.1} to {:+.1}).",
        d.n, d.ahead, d.mean, d.sd, d.low, d.high
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::checkpoint::save_json;
    use serde_json::json;

    /// `DIR/full-<fold>-s0/config.json` of a run trained on `split_fold`'s XS split.
    fn config(dir: &Path, fold: &str, split_fold: &str) {
        let split = SplitSpec::Xs {
            fold: split_fold.into(),
        };
        let run = dir.join(format!("full-{fold}-s0"));
        fs_err::create_dir_all(&run).unwrap();
        save_json(
            &run.join("config.json"),
            &json!({
                "format": "narrated.segmenter-run/1",
                "split": split,
                "inputs": {"tokens_sha256": "t", "shards_sha256": "ab"},
            }),
        )
        .unwrap();
    }

    fn cell(dir: &Path, fold: &str) -> Cell {
        config(dir, fold, fold);
        Cell {
            row: "stage 2 (full)".into(),
            fold: fold.into(),
            seed: 0,
            val_map: 50.0,
            test: Scores::default(),
            // As the ablation wrote it, before the folder moved.
            run: Path::new("/elsewhere/ab").join(format!("full-{fold}-s0")),
        }
    }

    #[test]
    fn cells_of_the_folds_are_read_where_the_folder_moved_and_foreign_ones_refused() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let e = load(d, &["P01".into()], "ab").unwrap_err().to_string();
        assert!(e.contains("cells.json") && e.contains("missing"), "{e}");
        let cells = vec![cell(d, "P01"), cell(d, "P02")];
        save_json(&d.join("cells.json"), &cells).unwrap();
        let (read, left_out) = load(d, &["P01".into()], "ab").unwrap();
        assert_eq!((read.len(), left_out), (1, 1));
        assert_eq!(read[0].run, d.join("full-P01-s0"));
        let e = load(d, &["P03".into()], "ab").unwrap_err().to_string();
        assert!(e.contains("none of its 2 cells"), "{e}");
        let e = load(d, &["P01".into()], "cd").unwrap_err().to_string();
        assert!(
            e.contains("another export") && e.contains("full-P01-s0"),
            "{e}"
        );
        // A run folder trained on another fold than cells.json says.
        config(d, "P01", "P02");
        let e = load(d, &["P01".into()], "ab").unwrap_err().to_string();
        assert!(e.contains("P02") && e.contains("under fold P01"), "{e}");
    }

    #[test]
    fn rows_keep_the_ablation_order_and_the_comparison_gives_the_difference() {
        let scored = |row: &str, fold: &str, map: f64| Cell {
            row: row.into(),
            fold: fold.into(),
            seed: 0,
            val_map: 0.0,
            test: Scores {
                map,
                map_ranked: map + 1.0,
                recall_05: 80.0,
                boundary_error_s: Some(0.5),
                ..Scores::default()
            },
            run: "r".into(),
        };
        let cells = vec![
            scored(FULL_ROW, "P01", 60.0),
            scored(FULL_ROW, "P02", 70.0),
            scored("  no fragment fusion", "P01", 30.0),
        ];
        let mut s = String::new();
        rows(&mut s, &cells);
        assert_eq!(
            s,
            "| xs | Stage 2 (full) | — | 2 | 65.0 ± 7.1 | 66.0 ± 7.1 | 80.0 ± 0.0 | 0.50 ± 0.00 |\n\
             | xs | Stage 2 ablation: no fragment fusion | — | 1 | 30.0 ± 0.0 | 31.0 ± 0.0 | 80.0 ± 0.0 | 0.50 ± 0.00 |\n"
        );
        let mut s = String::new();
        let best = |cells: Vec<(&'static str, u64, f64)>| Best {
            model: "TinyHAR",
            window: 2.0,
            cells,
            left_out: Vec::new(),
        };
        versus(
            &mut s,
            &cells,
            Some(&best(vec![("P01", 0, 40.0), ("P02", 0, 50.0)])),
        );
        assert!(
            s.contains("(TinyHAR, 2 s windows), XS mAP: 65.0 ± 7.1 (n = 2) vs 45.0 ± 7.1 (n = 2), +20.0 points"),
            "{s}"
        );
        assert!(
            s.contains("over the 2 cells both have: stage 2 is ahead in 2, by +20.0 ± 0.0 points (+20.0 to +20.0)"),
            "{s}"
        );
        // Paired only where both have the cell: P02 at seed 1 is not stage 2's P02 at 0.
        let mut s = String::new();
        versus(
            &mut s,
            &cells,
            Some(&best(vec![("P01", 0, 70.0), ("P02", 1, 50.0)])),
        );
        assert!(
            s.contains("over the 1 cells both have: stage 2 is ahead in 0, by -10.0 ± 0.0 points (-10.0 to -10.0)"),
            "{s}"
        );
        let mut s = String::new();
        versus(&mut s, &cells, Some(&best(vec![("P03", 0, 40.0)])));
        assert!(s.contains("+25.0 points") && !s.contains("Paired"), "{s}");
        let mut s = String::new();
        versus(&mut s, &cells[2..], Some(&best(vec![("P01", 0, 40.0)])));
        assert!(s.is_empty(), "no full row, no comparison: {s}");
    }
}
