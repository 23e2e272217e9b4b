//! The grid an ablation walks: XS folds × seeds × rows on one export, every cell a run
//! folder `OUT/<row>-<fold>-s<seed>`, and per fold the tokens its cells read.
//!
//! Stage 2's and stage 3's ablations (`segmenter::ablation`, `narrator::ablation`) differ
//! in what a cell trains and how its table looks; what they share lives here, so the two
//! cannot drift apart on where a cell's folder is, which tokens a fold's cells read, or
//! which files a finished grid writes.
//!
//! Tokenizers do not vary with the seed (one per fold and variant, trained on the fold's
//! training part by [`crate::tokenizer::fold`]): the spread over seeds is the cell
//! model's, the spread over folds everything's. The Raw tokenizer, made only when a row
//! needs it, takes the settings of the run that made the fold's Spectral tokens, so the
//! two differ in the variant only (also when the Spectral tokens were made beforehand and
//! put in `OUT/`).

use crate::nn::DeviceChoice;
use crate::split::SplitSpec;
use crate::tokenizer::fold::{FoldTokens, settings_of};
use crate::tokenizer::{TokenizerConfig, Variant};
use crate::{Error, Result};
use narrated_dataset::Progress;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// The folds, seeds, data and output of an ablation.
#[derive(Clone, Debug)]
pub struct Grid {
    /// The export (shards with expert intervals).
    pub shards: PathBuf,
    /// XS folds: held-out participant ids.
    pub folds: Vec<String>,
    /// The cells' seeds.
    pub seeds: Vec<u64>,
    /// The fold tokenizers' settings (the variant is set per tokenizer).
    pub tokenizer: TokenizerConfig,
    /// Output folder: the cells, the fold tokens and the tables.
    pub out: PathBuf,
    /// Device.
    pub device: DeviceChoice,
}

/// A cell's place in the grid, and the tokens it reads.
#[derive(Clone, Copy, Debug)]
pub struct Slot<'a, R> {
    /// The held-out participant.
    pub fold: &'a str,
    /// The fold's split (`xs:fold=<fold>`).
    pub split: &'a SplitSpec,
    /// The cell's seed.
    pub seed: u64,
    /// The cell's row.
    pub row: R,
    /// The fold's tokens of the row's variant: Raw where the row reads Raw tokens,
    /// Spectral otherwise.
    pub tokens: &'a Path,
}

impl Grid {
    /// Every cell in order — per fold its tokens (Raw ones too when a row `reads_raw`),
    /// then per seed every row — each made by `cell`, whose cells (one trained row may
    /// give several table rows) are concatenated.
    ///
    /// # Errors
    /// No fold, seed or row; a tokenizer or a cell failing.
    pub fn walk<R: Copy, C>(
        &self,
        rows: &[R],
        reads_raw: impl Fn(R) -> bool,
        progress: &dyn Progress,
        mut cell: impl FnMut(Slot<'_, R>) -> Result<Vec<C>>,
    ) -> Result<Vec<C>> {
        if self.folds.is_empty() || self.seeds.is_empty() || rows.is_empty() {
            return Err(Error::Invalid(
                "the ablation needs at least one fold, one seed and one row".into(),
            ));
        }
        let at = FoldTokens {
            out: &self.out,
            shards: &self.shards,
            device: self.device,
        };
        let mut cells = Vec::new();
        for fold in &self.folds {
            let spectral = TokenizerConfig {
                variant: Variant::Spectral,
                ..self.tokenizer.clone()
            };
            let spectral = at.tokens(&spectral, fold, progress)?;
            let raw = if rows.iter().any(|&r| reads_raw(r)) {
                let config = TokenizerConfig {
                    variant: Variant::Raw,
                    ..settings_of(&spectral, &self.tokenizer)
                };
                at.tokens(&config, fold, progress)?
            } else {
                spectral.clone()
            };
            let split = SplitSpec::Xs { fold: fold.clone() };
            for &seed in &self.seeds {
                for &row in rows {
                    cells.extend(cell(Slot {
                        fold,
                        split: &split,
                        seed,
                        row,
                        tokens: if reads_raw(row) { &raw } else { &spectral },
                    })?);
                }
            }
        }
        Ok(cells)
    }

    /// The run folder of the cell of row `code` on `fold` with `seed`.
    #[must_use]
    pub fn cell_dir(&self, code: &str, fold: &str, seed: u64) -> PathBuf {
        self.out.join(format!("{code}-{fold}-s{seed}"))
    }

    /// Writes the finished grid: `table.md` and `table.csv` (mean ± std per row),
    /// `cells.csv` and `cells.json` (every cell), each atomically.
    ///
    /// # Errors
    /// Writing a file.
    pub fn write(&self, tables: &Tables, cells: &impl Serialize) -> Result<()> {
        for (name, text) in [
            ("table.md", &tables.markdown),
            ("table.csv", &tables.csv),
            ("cells.csv", &tables.cells_csv),
        ] {
            narrated_dataset::write_atomic(self.out.join(name), text.as_bytes())?;
        }
        crate::nn::checkpoint::save_json(&self.out.join("cells.json"), cells)
    }
}

/// A finished grid's text files.
#[derive(Clone, Debug)]
pub struct Tables {
    /// `table.md`.
    pub markdown: String,
    /// `table.csv`.
    pub csv: String,
    /// `cells.csv`.
    pub cells_csv: String,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(folds: &[&str], seeds: &[u64]) -> Grid {
        Grid {
            shards: PathBuf::from("/nonexistent/shards"),
            folds: folds.iter().map(|f| (*f).to_owned()).collect(),
            seeds: seeds.to_vec(),
            tokenizer: TokenizerConfig::default(),
            out: PathBuf::from("/nonexistent/out"),
            device: DeviceChoice::Cpu,
        }
    }

    #[test]
    fn an_empty_grid_is_refused_before_any_training() {
        let none = narrated_dataset::NoProgress;
        for (g, rows) in [
            (grid(&[], &[0]), vec![1]),
            (grid(&["P01"], &[]), vec![1]),
            (grid(&["P01"], &[0]), vec![]),
        ] {
            let e = g
                .walk(&rows, |_| false, &none, |s: Slot<'_, i32>| Ok(vec![s.row]))
                .unwrap_err();
            assert!(e.to_string().contains("at least one fold"), "{e}");
        }
    }

    #[test]
    fn cells_are_named_by_row_fold_and_seed() {
        assert_eq!(
            grid(&["P03"], &[2]).cell_dir("full", "P03", 2),
            PathBuf::from("/nonexistent/out/full-P03-s2")
        );
    }

    #[test]
    fn cells_come_fold_by_fold_seed_by_seed_and_raw_rows_read_raw_tokens() {
        let dir = tempfile::tempdir().unwrap();
        // Tokens put in OUT beforehand are used as they are (no tokenizer trains). P02
        // has no Raw tokens: walked without a row that reads them, it needs none.
        for t in [
            "tokens-spectral-P01",
            "tokens-raw-P01",
            "tokens-spectral-P02",
        ] {
            fs_err::create_dir_all(dir.path().join(t)).unwrap();
            fs_err::write(dir.path().join(t).join("tokens.json"), "{}").unwrap();
        }
        let mut g = grid(&["P01"], &[0, 1]);
        g.out = dir.path().to_owned();
        let none = narrated_dataset::NoProgress;
        let name = |p: &Path| p.file_name().unwrap().to_string_lossy().into_owned();
        let cells = g
            .walk(
                &["full", "raw"],
                |r| r == "raw",
                &none,
                |s| {
                    Ok(vec![format!(
                        "{} s{} {} {}",
                        s.fold,
                        s.seed,
                        s.row,
                        name(s.tokens)
                    )])
                },
            )
            .unwrap();
        assert_eq!(
            cells,
            [
                "P01 s0 full tokens-spectral-P01",
                "P01 s0 raw tokens-raw-P01",
                "P01 s1 full tokens-spectral-P01",
                "P01 s1 raw tokens-raw-P01",
            ]
        );
        // Without a row that reads Raw tokens, none are looked for (P02 has none).
        g.folds = vec!["P02".into()];
        let cells = g
            .walk(
                &["full"],
                |r| r == "raw",
                &none,
                |s| Ok(vec![name(s.tokens)]),
            )
            .unwrap();
        assert_eq!(cells, ["tokens-spectral-P02"; 2]);
    }
}
