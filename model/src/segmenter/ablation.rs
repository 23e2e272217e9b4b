//! The stage-2 ablation (the rows of paper Table 4 that need no captioning), over XS folds
//! and seeds, written as `table.md` and `table.csv` with mean ± standard deviation.
//!
//! Per fold, a Spectral and (where a row needs it) a Raw tokenizer are trained on the
//! fold's training part and tokenize the export; then, per seed, the full segmenter, the
//! segmenter on Raw tokens, the segmenter without augmentations and the sliding-window
//! baseline train on the fold. The post-processing rows (identity-aware NMS off, fragment
//! fusion off, both off) are the full run's weights re-scored with each post-processing,
//! the threshold re-chosen on validation (`report.json`'s `postprocessing`), so they
//! cost no training and differ from the full row in nothing else.
//!
//! Every cell is a run folder under `OUT/` that resumes where it stopped; a finished cell
//! is resumed too, which checks its settings against the ablation's, trains no epoch and
//! scores its kept weights again (seconds), so an interrupted ablation continues where it
//! stopped and a changed setting is refused rather than mixed into the table.
//! The folds, seeds, cell folders and fold tokens are [`crate::grid`]'s, shared with
//! stage 3's ablation.

use super::config::SegmenterTrainConfig;
use super::eval::Scores;
use super::train::{TrainOptions, TrainReport, train};
use crate::baselines::sliding_window::{self, BaselineOptions, SlidingWindowConfig};
use crate::grid::{Grid, GridRow, Slot, Tables};
use crate::stats::column;
use crate::{Error, Result};
use narrated_dataset::Progress;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A row of the table that needs its own training.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Trained {
    /// The full stage 2 on Spectral tokens (its post-processing rows come with it).
    Full,
    /// The same segmenter on Raw-tokenizer tokens.
    RawTokens,
    /// The same segmenter without token augmentations.
    NoAugment,
    /// The sliding-window classifier on the Spectral tokens.
    Baseline,
}

impl Trained {
    /// Every trained row, in table order.
    pub const ALL: [Self; 4] = [Self::Full, Self::RawTokens, Self::NoAugment, Self::Baseline];

    /// Its name on the command line and in cell folders.
    #[must_use]
    pub const fn code(self) -> &'static str {
        match self {
            Self::Full => "full",
            Self::RawTokens => "raw-tokens",
            Self::NoAugment => "no-augment",
            Self::Baseline => "baseline",
        }
    }
}

impl GridRow for Trained {
    fn code(self) -> &'static str {
        Self::code(self)
    }
    fn reads_raw(self) -> bool {
        self == Self::RawTokens
    }
}

impl std::str::FromStr for Trained {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        crate::stats::by_code(s, &Self::ALL, Self::code)
    }
}

/// What to run.
#[derive(Clone, Debug)]
pub struct Ablation {
    /// Folds, seeds, export, output (the fold tokenizers' settings: the variant is the
    /// row's).
    pub grid: Grid,
    /// Rows that train.
    pub rows: Vec<Trained>,
    /// Segmenter settings of the full row.
    pub segmenter: SegmenterTrainConfig,
    /// Baseline settings (its seed is the cell's).
    pub baseline: SlidingWindowConfig,
}

/// One cell's test scores: a (row, fold, seed).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// Row label.
    pub row: String,
    /// Held-out participant.
    pub fold: String,
    /// Seed.
    pub seed: u64,
    /// Validation mAP with the row's validation-chosen threshold.
    pub val_map: f64,
    /// Test scores with that threshold.
    pub test: Scores,
    /// The run folder.
    pub run: PathBuf,
}

/// Row labels, in table order. The full row's is public: the benchmark compares that row
/// with the closed-set models.
pub const FULL_ROW: &str = "stage 2 (full)";
/// The post-processing rows: fusion, identity-aware NMS, whether the fusion's shared-span
/// agreement is the run's own (`false`: the other setting), label.
const POST: [(bool, bool, bool, &str); 3] = [
    (true, false, true, "  plain NMS (no identity)"),
    (false, true, true, "  no fragment fusion"),
    (false, false, true, "  no fusion, plain NMS"),
];
/// The fusion's other shared-span setting: asked, where the run's fusion does not ask it
/// (the default), or not, where it does.
const AGREE_ON: &str = "  fusion, fragments agree in the shared span";
const AGREE_OFF: &str = "  fusion without shared-span agreement";
const RAW: &str = "Raw-tokenizer tokens";
const NO_AUGMENT: &str = "no augmentations";
/// The token sliding-window baseline's label (the benchmark reports it per class too).
pub const BASELINE_ROW: &str = "sliding-window baseline (2 s)";

/// Runs every cell (resuming or reading back finished ones) and writes `OUT/table.md`,
/// `OUT/table.csv` (mean ± std per row) and `OUT/cells.csv` / `OUT/cells.json` (every
/// fold and seed); with [`Grid::only`], that cell alone and no table.
pub fn run(ab: &Ablation, progress: &dyn Progress) -> Result<Vec<Cell>> {
    let grid = &ab.grid;
    let mut cells = grid.walk(&ab.rows, progress, |at| {
        let dir = grid.cell_dir(at.row.code(), at.fold, at.seed);
        let cell = |label: &str, val_map: f64, test: &Option<Scores>| {
            test.clone()
                .map(|test| Cell {
                    row: label.to_owned(),
                    fold: at.fold.to_owned(),
                    seed: at.seed,
                    val_map,
                    test,
                    run: dir.clone(),
                })
                .ok_or_else(|| Error::Invalid(format!("{}: no test part", dir.display())))
        };
        if at.row == Trained::Baseline {
            let r = baseline(ab, &at, &dir, progress)?;
            return Ok(vec![cell(BASELINE_ROW, r.validation.map, &r.test)?]);
        }
        let mut config = SegmenterTrainConfig {
            seed: at.seed,
            ..ab.segmenter.clone()
        };
        if at.row == Trained::NoAugment {
            config.augment = super::augment::AugmentConfig::off();
        }
        let r = segmenter(ab, config, &at, &dir, progress)?;
        let label = match at.row {
            Trained::RawTokens => RAW,
            Trained::NoAugment => NO_AUGMENT,
            _ => FULL_ROW,
        };
        let mut cells = vec![cell(label, r.validation.map, &r.test)?];
        if at.row == Trained::Full {
            for (label, v) in post_rows(ab.segmenter.inference.fuse_agree, &r) {
                cells.push(cell(label, v.validation.map, &v.test)?);
            }
        }
        Ok(cells)
    })?;
    cells.sort_by_key(|c| order(&c.row));
    let tables = Tables {
        markdown: markdown(&cells),
        csv: table_csv(&cells),
        cells_csv: cells_csv(&cells),
    };
    grid.write(&tables, &cells)?;
    Ok(cells)
}

/// The full run's post-processing variants as rows of the table, with their labels (`own`:
/// the run's own shared-span agreement).
fn post_rows(own: f64, r: &TrainReport) -> Vec<(&'static str, &super::train::PostVariant)> {
    let agree_row = if own > 0.0 { AGREE_OFF } else { AGREE_ON };
    POST.iter()
        .copied()
        .chain([(true, true, false, agree_row)])
        .filter_map(|(fuse, identity_nms, own_agree, label)| {
            r.postprocessing
                .iter()
                .find(|v| {
                    v.fuse == fuse
                        && v.identity_nms == identity_nms
                        && ((v.fuse_agree - own).abs() < 1e-12) == own_agree
                })
                .map(|v| (label, v))
        })
        .collect()
}

fn order(row: &str) -> usize {
    [
        FULL_ROW,
        POST[0].3,
        POST[1].3,
        POST[2].3,
        AGREE_ON,
        AGREE_OFF,
        RAW,
        NO_AUGMENT,
        BASELINE_ROW,
    ]
    .iter()
    .position(|r| *r == row)
    .unwrap_or(usize::MAX)
}

fn segmenter(
    ab: &Ablation,
    config: SegmenterTrainConfig,
    at: &Slot<'_, Trained>,
    dir: &Path,
    progress: &dyn Progress,
) -> Result<TrainReport> {
    train(
        &TrainOptions {
            config,
            tokens: at.tokens.to_owned(),
            shards: ab.grid.shards.clone(),
            split: at.split.clone(),
            positions: None,
            out: dir.to_owned(),
            resume: dir.join("config.json").is_file(),
            device: ab.grid.device,
        },
        progress,
    )
}

fn baseline(
    ab: &Ablation,
    at: &Slot<'_, Trained>,
    dir: &Path,
    progress: &dyn Progress,
) -> Result<sliding_window::BaselineReport> {
    sliding_window::train(
        &BaselineOptions {
            config: SlidingWindowConfig {
                seed: at.seed,
                ..ab.baseline.clone()
            },
            tokens: at.tokens.to_owned(),
            shards: ab.grid.shards.clone(),
            split: at.split.clone(),
            out: dir.to_owned(),
            resume: dir.join("config.json").is_file(),
            device: ab.grid.device,
        },
        progress,
    )
}

/// One aggregated row: its label, cells, and mean ± std of each column.
struct Summary<'a> {
    row: &'a str,
    n: usize,
    columns: [(f64, f64); 7],
}

fn summaries(cells: &[Cell]) -> Vec<Summary<'_>> {
    let mut rows: Vec<&str> = cells.iter().map(|c| c.row.as_str()).collect();
    rows.dedup();
    rows.into_iter()
        .map(|row| {
            let of: Vec<&Cell> = cells.iter().filter(|c| c.row == row).collect();
            let col = |f: &dyn Fn(&Cell) -> Option<f64>| column(&of, |c| f(c));
            let ap = |i: usize| move |c: &Cell| c.test.ap.get(i).copied();
            Summary {
                row,
                n: of.len(),
                columns: [
                    col(&|c| Some(c.test.map)),
                    col(&|c| Some(c.test.map_ranked)),
                    col(&ap(0)),
                    col(&ap(1)),
                    col(&ap(2)),
                    col(&|c| Some(c.test.recall_05)),
                    col(&|c| c.test.boundary_error_s),
                ],
            }
        })
        .collect()
}

/// The table: test mAP of the output and of the ranked proposals, AP per tIoU, Recall@0.5
/// and boundary error of the output, mean ± std over every fold and seed of the row.
#[must_use]
pub fn markdown(cells: &[Cell]) -> String {
    let mut s = String::from(
        "| Row | n | mAP ↑ | ranked mAP ↑ | AP@0.3 | AP@0.5 | AP@0.7 | R@0.5 ↑ | Boundary (s) ↓ |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in summaries(cells) {
        let _ = write!(s, "| {} | {} |", r.row.trim(), r.n);
        for (i, (m, sd)) in r.columns.iter().enumerate() {
            let p = if i == 6 { 2 } else { 1 };
            let _ = write!(s, " {m:.p$} ± {sd:.p$} |");
        }
        s.push('\n');
    }
    let mut folds: Vec<&str> = cells.iter().map(|c| c.fold.as_str()).collect();
    folds.sort_unstable();
    folds.dedup();
    let _ = writeln!(
        s,
        "\nTest part of XS folds {} (n = folds × seeds); mean ± sample standard deviation. \
         mAP, AP, R@0.5 and boundary error are the output's (proposals at or above the \
         threshold chosen on validation); ranked mAP is every proposal's, no threshold. \
         Thresholds, early stopping and post-processing choices are each run's validation \
         part's. Rows indented under the full row are its weights with another post-processing.",
        folds.join(", ")
    );
    s
}

/// The table as CSV (mean and std columns).
#[must_use]
pub fn table_csv(cells: &[Cell]) -> String {
    let mut s = String::from(
        "row,n,map,map_std,map_ranked,map_ranked_std,ap_03,ap_03_std,ap_05,ap_05_std,ap_07,ap_07_std,recall_05,recall_05_std,boundary_s,boundary_s_std\n",
    );
    for r in summaries(cells) {
        let _ = write!(s, "{:?},{}", r.row.trim(), r.n);
        for (m, sd) in r.columns {
            let _ = write!(s, ",{m:.4},{sd:.4}");
        }
        s.push('\n');
    }
    s
}

/// Every cell as CSV.
#[must_use]
pub fn cells_csv(cells: &[Cell]) -> String {
    let mut s = String::from("row,fold,seed,val_map,map,map_ranked,recall_05,boundary_s,run\n");
    for c in cells {
        let _ = writeln!(
            s,
            "{:?},{},{},{:.4},{:.4},{:.4},{:.4},{},{:?}",
            c.row.trim(),
            c.fold,
            c.seed,
            c.val_map,
            c.test.map,
            c.test.map_ranked,
            c.test.recall_05,
            c.test
                .boundary_error_s
                .map_or_else(String::new, |b| format!("{b:.4}")),
            c.run.display().to_string()
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cell(row: &str, fold: &str, map: f64) -> Cell {
        Cell {
            row: row.to_owned(),
            fold: fold.to_owned(),
            seed: 0,
            val_map: map,
            test: Scores {
                map,
                map_ranked: map,
                ap: vec![map, map, map],
                recall_05: 50.0,
                boundary_error_s: Some(1.0),
                ..Scores::default()
            },
            run: PathBuf::from("r"),
        }
    }

    #[test]
    fn rows_aggregate_over_folds_with_the_sample_deviation() {
        let cells = vec![
            cell(FULL_ROW, "P01", 40.0),
            cell(FULL_ROW, "P02", 50.0),
            cell(BASELINE_ROW, "P01", 30.0),
        ];
        let md = markdown(&cells);
        // mean 45, sample std √50 = 7.07
        assert!(md.contains("| stage 2 (full) | 2 | 45.0 ± 7.1 |"), "{md}");
        assert!(
            md.contains("| sliding-window baseline (2 s) | 1 | 30.0 ± 0.0 |"),
            "{md}"
        );
        assert!(md.contains("XS folds P01, P02"), "{md}");
        let csv = table_csv(&cells);
        assert!(
            csv.lines()
                .nth(1)
                .unwrap()
                .starts_with("\"stage 2 (full)\",2,45.0000,7.0711,45.0000")
        );
    }

    #[test]
    fn rows_parse_by_code_and_unknown_ones_are_named() {
        assert_eq!("raw-tokens".parse::<Trained>().unwrap(), Trained::RawTokens);
        let e = "nms".parse::<Trained>().unwrap_err().to_string();
        assert!(e.contains("\"nms\"") && e.contains("no-augment"), "{e}");
    }
}
