//! Stage 3's ablation (the rows of paper Tables 4–5 that differ in the tokens or the
//! bridge into the LM), over XS folds and seeds, written as `table.md` and `table.csv`
//! with mean ± standard deviation.
//!
//! The rows, each a `narrated train narrator` run in the ablation's settings:
//! - `Raw + Q-Former`: the Q-Former on the Raw VQ-VAE's tokens (the tokenizer trained on
//!   the fold with the Spectral run's settings but the variant, as stage 2's ablation
//!   does) — the row that isolates the spectral views;
//! - `Spectral + mean pooling` and `Spectral + attention`: the weaker bridges
//!   ([`QFormerForm::Mean`], [`QFormerForm::Attention`]) in place of the Q-Former, one
//!   semantic token per observed position;
//! - `Spectral + Q-Former`: the Q-Former in the run's form on the oracle intervals, no
//!   stage 2 (the captioning-given-the-interval setting);
//! - `ActNarrator`: the same trained jointly with a fresh stage 2 (the paper's full
//!   objective), whose segmenter also gives the row its localization figures.
//!
//! The bridge rows keep every other setting of the Q-Former row, so a row differs from
//! `Spectral + Q-Former` in one thing. Captioning figures are the test part's expert
//! intervals (every row is captioned on the same events), localization the jointly
//! trained segmenter's test timeline; rows without stage 2 have no localization of
//! their own (stage 2 alone is `train segmenter-ablation`'s table).
//!
//! Every cell is a run folder `OUT/<row>-<fold>-s<seed>` that resumes where it stopped. A
//! finished cell is read back from its `report.json` after checking that it was trained
//! with the cell's settings on the same data, so an interrupted ablation continues where
//! it stopped, a finished one costs no decoding, and a changed setting is refused rather
//! than mixed into the table.

use super::config::{NarratorConfig, QFormerForm};
use super::joint::JointOptions;
use super::score::CaptionScores;
use super::train::{RUN_FORMAT, RunConfig, TrainOptions, TrainReport, train};
use crate::grid::{Grid, GridRow, Slot, Tables};
use crate::nn::inputs::Inputs;
use crate::segmenter::config::SegmenterTrainConfig;
use crate::segmenter::eval::Scores;
use crate::stats::column;
use crate::{Error, Result};
use narrated_dataset::Progress;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::PathBuf;

/// A row of the table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Row {
    /// The Q-Former on Raw VQ-VAE tokens.
    Raw,
    /// Mean pooling per position on Spectral tokens.
    Mean,
    /// Attention pooling per position on Spectral tokens.
    Attention,
    /// The Q-Former on Spectral tokens, oracle intervals, no stage 2.
    QFormer,
    /// The Q-Former trained jointly with stage 2.
    Full,
}

impl Row {
    /// Every row, in table order.
    pub const ALL: [Self; 5] = [
        Self::Raw,
        Self::Mean,
        Self::Attention,
        Self::QFormer,
        Self::Full,
    ];

    /// Its name on the command line and in cell folders.
    #[must_use]
    pub const fn code(self) -> &'static str {
        match self {
            Self::Raw => "raw",
            Self::Mean => "mean",
            Self::Attention => "attention",
            Self::QFormer => "qformer",
            Self::Full => "full",
        }
    }

    /// Its label in the table (the paper's).
    #[must_use]
    pub const fn label(self) -> &'static str {
        match self {
            Self::Raw => "Raw + Q-Former",
            Self::Mean => "Spectral + mean pooling",
            Self::Attention => "Spectral + attention",
            Self::QFormer => "Spectral + Q-Former",
            Self::Full => "ActNarrator",
        }
    }

    /// The bridge of the row, given the Q-Former rows' form.
    const fn form(self, qformer: QFormerForm) -> QFormerForm {
        match self {
            Self::Mean => QFormerForm::Mean,
            Self::Attention => QFormerForm::Attention,
            Self::Raw | Self::QFormer | Self::Full => qformer,
        }
    }
}

impl GridRow for Row {
    fn code(self) -> &'static str {
        Self::code(self)
    }
    fn reads_raw(self) -> bool {
        self == Self::Raw
    }
}

impl std::str::FromStr for Row {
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
    /// Rows to run.
    pub rows: Vec<Row>,
    /// The Q-Former rows' settings (the bridge rows change the form only; the seed is
    /// the cell's).
    pub narrator: NarratorConfig,
    /// Stage 2's settings in the full row.
    pub segmenter: SegmenterTrainConfig,
    /// Positions to use (all when `None`).
    pub positions: Option<BTreeSet<String>>,
    /// The frozen LM.
    pub lm: PathBuf,
    /// BERTScore's sentence encoder.
    pub text_model: PathBuf,
}

/// One cell's scores: a (row, fold, seed).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// Row label.
    pub row: String,
    /// Held-out participant.
    pub fold: String,
    /// Seed.
    pub seed: u64,
    /// The kept weights' validation BERTScore-F1 (the early-stopping criterion).
    pub val_bertscore: f64,
    /// Test captioning scores.
    pub test: CaptionScores,
    /// Test localization of the jointly trained stage 2 (the full row).
    pub localization: Option<Scores>,
    /// The run folder.
    pub run: PathBuf,
}

/// Runs every cell (resuming or reading back finished ones) and writes `OUT/table.md`,
/// `OUT/table.csv` (mean ± std per row) and `OUT/cells.csv` / `OUT/cells.json` (every
/// fold and seed); with [`Grid::only`], that cell alone and no table.
pub fn run(ab: &Ablation, progress: &dyn Progress) -> Result<Vec<Cell>> {
    let mut cells = ab
        .grid
        .walk(&ab.rows, progress, |at| Ok(vec![cell(ab, &at, progress)?]))?;
    cells.sort_by_key(|c| Row::ALL.iter().position(|r| r.label() == c.row));
    let tables = Tables {
        markdown: markdown(&cells),
        csv: table_csv(&cells),
        cells_csv: cells_csv(&cells),
    };
    ab.grid.write(&tables, &cells)?;
    Ok(cells)
}

/// The options of the run of the cell `at`.
fn options(ab: &Ablation, at: &Slot<'_, Row>) -> TrainOptions {
    let out = ab.grid.cell_dir(at.row.code(), at.fold, at.seed);
    TrainOptions {
        config: NarratorConfig {
            form: at.row.form(ab.narrator.form),
            seed: at.seed,
            ..ab.narrator.clone()
        },
        tokens: at.tokens.to_owned(),
        shards: ab.grid.shards.clone(),
        split: at.split.clone(),
        positions: ab.positions.clone(),
        lm: ab.lm.clone(),
        text_model: ab.text_model.clone(),
        resume: out.join("config.json").is_file(),
        out,
        device: ab.grid.device,
        joint: (at.row == Row::Full).then(|| JointOptions {
            segmenter: SegmenterTrainConfig {
                seed: at.seed,
                ..ab.segmenter.clone()
            },
            from: None,
            caption_weight: 1.0,
        }),
        held_out: Vec::new(),
        taxonomy: None,
    }
}

/// One cell: trained (or resumed), or read back when finished with the same settings.
fn cell(ab: &Ablation, at: &Slot<'_, Row>, progress: &dyn Progress) -> Result<Cell> {
    let opts = options(ab, at);
    let report = if opts.out.join("report.json").is_file() {
        finished(&opts)?
    } else {
        train(&opts, progress)?
    };
    let test = report
        .test
        .ok_or_else(|| Error::Invalid(format!("{}: no test part", opts.out.display())))?;
    Ok(Cell {
        row: at.row.label().to_owned(),
        fold: at.fold.to_owned(),
        seed: at.seed,
        val_bertscore: report.best_val_bertscore,
        test,
        localization: report.segmenter.and_then(|s| s.test),
        run: opts.out,
    })
}

/// A finished cell's report, when its run was trained with `opts`' settings on the same
/// tokens and export (how long it trained and reported may differ, as on a resume).
fn finished(opts: &TrainOptions) -> Result<TrainReport> {
    let (saved, report): (RunConfig, TrainReport) = crate::nn::run::load_finished(
        &opts.out,
        RUN_FORMAT,
        |r: &RunConfig| r.format.as_str(),
        "narrated train narrator-ablation",
    )?;
    let mut narrator = saved.narrator.clone();
    narrator.max_epochs = opts.config.max_epochs;
    narrator.patience = opts.config.patience;
    narrator.report_events = opts.config.report_events;
    let same = narrator == opts.config
        && saved.inputs == Inputs::of(&opts.tokens, &opts.shards)?
        && saved.joint.is_some() == opts.joint.is_some()
        && saved.split == opts.split
        // The run records the positions it trained on (those of the option the tokens
        // have), so a changed option shows as a trained position outside it.
        && opts
            .positions
            .as_ref()
            .is_none_or(|p| saved.positions.is_subset(p));
    if !same {
        return Err(Error::Invalid(format!(
            "{}: this cell was trained with other settings or data than the ablation's; \
             remove the folder to train it again, or choose another --out",
            opts.out.join("config.json").display()
        )));
    }
    Ok(report)
}

/// One aggregated row: its label, cells, and mean ± std of each column.
struct Summary<'a> {
    row: &'a str,
    n: usize,
    /// BERTScore, Hit@1 %, Hit@5 %, MRR, nDCG@5, Macro-F1 over the classes present.
    caption: [(f64, f64); 6],
    /// Cells with localization, and R@0.5, AP@0.3, AP@0.5, AP@0.7, mAP, boundary error.
    localization: (usize, [(f64, f64); 6]),
}

fn summaries(cells: &[Cell]) -> Vec<Summary<'_>> {
    let mut rows: Vec<&str> = cells.iter().map(|c| c.row.as_str()).collect();
    rows.dedup();
    rows.into_iter()
        .map(|row| {
            let of: Vec<&Cell> = cells.iter().filter(|c| c.row == row).collect();
            let r = |c: &&Cell| c.test.retrieval.clone();
            let loc: Vec<&Scores> = of.iter().filter_map(|c| c.localization.as_ref()).collect();
            let ap = |i: usize| move |s: &&Scores| s.ap.get(i).copied();
            Summary {
                row,
                n: of.len(),
                caption: [
                    column(&of, |c| Some(c.test.bertscore_f1)),
                    column(&of, |c| r(c)?.hit_at_1.map(|h| 100.0 * h)),
                    column(&of, |c| r(c)?.hit_at_5.map(|h| 100.0 * h)),
                    column(&of, |c| r(c)?.mrr),
                    column(&of, |c| r(c)?.ndcg_at_5),
                    column(&of, |c| {
                        c.test.closed_set.as_ref().map(|s| s.macro_f1_present)
                    }),
                ],
                localization: (
                    loc.len(),
                    [
                        column(&loc, |s| Some(s.recall_05)),
                        column(&loc, ap(0)),
                        column(&loc, ap(1)),
                        column(&loc, ap(2)),
                        column(&loc, |s| Some(s.map)),
                        column(&loc, |s| s.boundary_error_s),
                    ],
                ),
            }
        })
        .collect()
}

/// The tables: captioning and retrieval of every row (paper Table 5's columns, plus the
/// closed-set Macro-F1 of the captions' classes), then localization of the rows that
/// train stage 2 (Table 4's), mean ± std over every fold and seed of the row.
#[must_use]
pub fn markdown(cells: &[Cell]) -> String {
    let summaries = summaries(cells);
    let mut s = String::from(
        "| Row | n | BERTScore ↑ | Hit@1 ↑ | Hit@5 ↑ | MRR ↑ | nDCG@5 ↑ | Macro-F1 (present) ↑ |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in &summaries {
        let _ = write!(s, "| {} | {} |", r.row, r.n);
        for (i, (m, sd)) in r.caption.iter().enumerate() {
            let p = match i {
                1 | 2 => 1,
                0 => 3,
                _ => 2,
            };
            let _ = write!(s, " {m:.p$} ± {sd:.p$} |");
        }
        s.push('\n');
    }
    if summaries.iter().any(|r| r.localization.0 > 0) {
        s.push_str(
            "\n| Row | n | R@0.5 ↑ | AP@0.3 ↑ | AP@0.5 ↑ | AP@0.7 ↑ | mAP ↑ | Boundary (s) ↓ |\n\
             |---|---:|---:|---:|---:|---:|---:|---:|\n",
        );
        for r in summaries.iter().filter(|r| r.localization.0 > 0) {
            let _ = write!(s, "| {} | {} |", r.row, r.localization.0);
            for (i, (m, sd)) in r.localization.1.iter().enumerate() {
                let p = if i == 5 { 2 } else { 1 };
                let _ = write!(s, " {m:.p$} ± {sd:.p$} |");
            }
            s.push('\n');
        }
    }
    let mut folds: Vec<&str> = cells.iter().map(|c| c.fold.as_str()).collect();
    folds.sort_unstable();
    folds.dedup();
    let _ = writeln!(
        s,
        "\nTest part of XS folds {} (n = folds × seeds); mean ± sample standard deviation. \
         Captions are greedy on the test part's expert intervals; BERTScore-F1 with \
         all-MiniLM-L6-v2 against the best reference; Hit@K (percent), MRR and nDCG@5 \
         against the fold's candidate pool; Macro-F1 of the captions' taxonomy classes over \
         the classes present. Localization is the jointly trained stage 2's test timeline \
         (percent; the threshold chosen on validation). Early stopping is each run's \
         validation BERTScore.",
        folds.join(", ")
    );
    s
}

/// The captioning table as CSV (mean and std columns).
#[must_use]
pub fn table_csv(cells: &[Cell]) -> String {
    let mut s = String::from(
        "row,n,bertscore,bertscore_std,hit_at_1,hit_at_1_std,hit_at_5,hit_at_5_std,mrr,mrr_std,\
         ndcg_at_5,ndcg_at_5_std,macro_f1_present,macro_f1_present_std,n_localization,\
         recall_05,recall_05_std,ap_03,ap_03_std,ap_05,ap_05_std,ap_07,ap_07_std,map,map_std,\
         boundary_s,boundary_s_std\n",
    );
    for r in summaries(cells) {
        let _ = write!(s, "{:?},{}", r.row, r.n);
        for (m, sd) in r.caption {
            let _ = write!(s, ",{m:.4},{sd:.4}");
        }
        let _ = write!(s, ",{}", r.localization.0);
        for (m, sd) in r.localization.1 {
            let _ = write!(s, ",{m:.4},{sd:.4}");
        }
        s.push('\n');
    }
    s
}

/// Every cell as CSV.
#[must_use]
pub fn cells_csv(cells: &[Cell]) -> String {
    let mut s = String::from(
        "row,fold,seed,val_bertscore,bertscore,hit_at_1,hit_at_5,mrr,ndcg_at_5,macro_f1_present,map,run\n",
    );
    let f = |v: Option<f64>| v.map_or_else(String::new, |v| format!("{v:.4}"));
    for c in cells {
        let r = c.test.retrieval.as_ref();
        let _ = writeln!(
            s,
            "{:?},{},{},{:.4},{:.4},{},{},{},{},{},{},{:?}",
            c.row,
            c.fold,
            c.seed,
            c.val_bertscore,
            c.test.bertscore_f1,
            f(r.and_then(|r| r.hit_at_1)),
            f(r.and_then(|r| r.hit_at_5)),
            f(r.and_then(|r| r.mrr)),
            f(r.and_then(|r| r.ndcg_at_5)),
            f(c.test.closed_set.as_ref().map(|s| s.macro_f1_present)),
            f(c.localization.as_ref().map(|s| s.map)),
            c.run.display().to_string()
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::narrator::score::ClosedSet;
    use narrated_eval::metrics::retrieval::RetrievalReport;

    fn cell(row: Row, fold: &str, bertscore: f64, map: Option<f64>) -> Cell {
        Cell {
            row: row.label().to_owned(),
            fold: fold.to_owned(),
            seed: 0,
            val_bertscore: bertscore,
            test: CaptionScores {
                events: 10,
                bertscore_f1: bertscore,
                closed_set: Some(ClosedSet {
                    macro_f1_present: 0.5,
                    ..ClosedSet::default()
                }),
                retrieval: Some(RetrievalReport {
                    pool_size: 20,
                    n_queries: 10,
                    hit_at_1: Some(0.2),
                    hit_at_5: Some(0.6),
                    mrr: Some(0.35),
                    ndcg_at_5: Some(0.4),
                    ..RetrievalReport::default()
                }),
                ..CaptionScores::default()
            },
            localization: map.map(|map| Scores {
                map,
                ap: vec![map, map, map],
                recall_05: 60.0,
                boundary_error_s: Some(1.5),
                ..Scores::default()
            }),
            run: PathBuf::from("r"),
        }
    }

    #[test]
    fn rows_aggregate_over_folds_and_only_stage_2s_have_localization() {
        let cells = vec![
            cell(Row::Full, "P01", 0.4, Some(40.0)),
            cell(Row::Full, "P02", 0.5, Some(50.0)),
            cell(Row::Mean, "P01", 0.3, None),
        ];
        let md = markdown(&cells);
        // mean 0.45, sample std √0.005 = 0.0707; Hit@1 in percent.
        assert!(
            md.contains("| ActNarrator | 2 | 0.450 ± 0.071 | 20.0 ± 0.0 | 60.0 ± 0.0 | 0.35 ± 0.00 | 0.40 ± 0.00 | 0.50 ± 0.00 |"),
            "{md}"
        );
        assert!(
            md.contains("| Spectral + mean pooling | 1 | 0.300 ± 0.000 |"),
            "{md}"
        );
        assert!(
            md.contains("| ActNarrator | 2 | 60.0 ± 0.0 | 45.0 ± 7.1 |"),
            "{md}"
        );
        assert_eq!(md.matches("Spectral + mean pooling").count(), 1, "{md}");
        assert!(md.contains("XS folds P01, P02"), "{md}");
        let csv = table_csv(&cells);
        let line = csv.lines().nth(1).unwrap();
        assert!(
            line.starts_with("\"ActNarrator\",2,0.4500,0.0707,20.0000"),
            "{line}"
        );
        assert!(csv.lines().nth(2).unwrap().contains(",0,NaN,NaN"), "{csv}");
    }

    #[test]
    fn rows_parse_by_code_and_keep_the_tables_order() {
        assert_eq!("attention".parse::<Row>().unwrap(), Row::Attention);
        let e = "pool".parse::<Row>().unwrap_err().to_string();
        assert!(e.contains("\"pool\"") && e.contains("qformer"), "{e}");
        assert_eq!(Row::Mean.form(QFormerForm::Preserve), QFormerForm::Mean);
        assert_eq!(Row::Full.form(QFormerForm::Preserve), QFormerForm::Preserve);
    }
}
