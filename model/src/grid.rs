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
//!
//! A grid can also be walked for one cell ([`Grid::only`]): what each child process of
//! `--jobs N` does, after the parent has made every fold's tokens ([`Grid::prepare`]) and
//! listed the cells without a report ([`Grid::pending`]).

use crate::nn::DeviceChoice;
use crate::split::SplitSpec;
use crate::tokenizer::fold::{FoldTokens, settings_of};
use crate::tokenizer::{TokenizerConfig, Variant};
use crate::{Error, Result};
use narrated_dataset::Progress;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// A row of an ablation: its name in cell folders and on the command line, and whether
/// it reads the fold's Raw tokens (Spectral ones otherwise).
pub trait GridRow: Copy {
    /// The row's code (`mean`, `raw-tokens`, ...).
    fn code(self) -> &'static str;
    /// Whether the row's cells read Raw tokens.
    fn reads_raw(self) -> bool;
}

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
    /// Only this cell (its folder name, `mean-P03-s0`): a pass that trains one cell, as
    /// each process of `--jobs` does. It makes only that fold's tokens and writes no
    /// tables, which would hold one cell.
    pub only: Option<String>,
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
    /// Every cell in order — per fold its tokens (Raw ones too when a row reads them),
    /// then per seed every row — each made by `cell`, whose cells (one trained row may
    /// give several table rows) are concatenated. With [`Grid::only`], that cell alone.
    ///
    /// # Errors
    /// No fold, seed or row; `only` naming no cell of the grid; a tokenizer or a cell
    /// failing.
    pub fn walk<R: GridRow, C>(
        &self,
        rows: &[R],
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
        let wanted = |fold: &str, seed: u64, row: R| {
            self.only
                .as_deref()
                .is_none_or(|only| only == cell_name(row.code(), fold, seed))
        };
        let mut cells = Vec::new();
        let mut walked = 0;
        for fold in &self.folds {
            let rows_here: Vec<R> = rows
                .iter()
                .copied()
                .filter(|&r| self.seeds.iter().any(|&s| wanted(fold, s, r)))
                .collect();
            if rows_here.is_empty() {
                continue;
            }
            let spectral = TokenizerConfig {
                variant: Variant::Spectral,
                ..self.tokenizer.clone()
            };
            let spectral = at.tokens(&spectral, fold, progress)?;
            let raw = if rows_here.iter().any(|r| r.reads_raw()) {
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
                for &row in rows_here.iter().filter(|&&r| wanted(fold, seed, r)) {
                    walked += 1;
                    cells.extend(cell(Slot {
                        fold,
                        split: &split,
                        seed,
                        row,
                        tokens: if row.reads_raw() { &raw } else { &spectral },
                    })?);
                }
            }
        }
        if walked == 0
            && let Some(only) = &self.only
        {
            return Err(Error::Invalid(format!(
                "cell `{only}` is not in this grid (its cells are named \
                 <row>-<fold>-s<seed>, e.g. `{}`)",
                cell_name(rows[0].code(), &self.folds[0], self.seeds[0])
            )));
        }
        Ok(cells)
    }

    /// Every fold's tokens the rows read, trained or read back, and no cell: what the
    /// parent of `--jobs` makes before its children start, so that no two of them train
    /// the same fold's tokenizer.
    ///
    /// # Errors
    /// As [`Grid::walk`].
    pub fn prepare<R: GridRow>(&self, rows: &[R], progress: &dyn Progress) -> Result<()> {
        self.walk(rows, progress, |_| Ok(Vec::<()>::new()))
            .map(drop)
    }

    /// The cells without a `report.json`, as their folder names in `out`, in the walk's
    /// order.
    #[must_use]
    pub fn pending<R: GridRow>(&self, rows: &[R]) -> Vec<String> {
        let mut names = Vec::new();
        for fold in &self.folds {
            for &seed in &self.seeds {
                for &row in rows {
                    let name = cell_name(row.code(), fold, seed);
                    if !self.out.join(&name).join("report.json").is_file() {
                        names.push(name);
                    }
                }
            }
        }
        names
    }

    /// The run folder of the cell of row `code` on `fold` with `seed`.
    #[must_use]
    pub fn cell_dir(&self, code: &str, fold: &str, seed: u64) -> PathBuf {
        self.out.join(cell_name(code, fold, seed))
    }

    /// Writes the finished grid: `table.md` and `table.csv` (mean ± std per row),
    /// `cells.csv` and `cells.json` (every cell), each atomically. A one-cell pass
    /// ([`Grid::only`]) writes nothing.
    ///
    /// # Errors
    /// Writing a file.
    pub fn write(&self, tables: &Tables, cells: &impl Serialize) -> Result<()> {
        if self.only.is_some() {
            return Ok(());
        }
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

/// The folder name of the cell of row `code` on `fold` with `seed`.
fn cell_name(code: &str, fold: &str, seed: u64) -> String {
    format!("{code}-{fold}-s{seed}")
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

    /// Rows of a test grid: `full` reads Spectral tokens, `raw` Raw ones.
    #[derive(Clone, Copy, Debug, PartialEq, Eq)]
    enum R {
        Full,
        Raw,
    }

    impl GridRow for R {
        fn code(self) -> &'static str {
            match self {
                Self::Full => "full",
                Self::Raw => "raw",
            }
        }
        fn reads_raw(self) -> bool {
            self == Self::Raw
        }
    }

    fn grid(folds: &[&str], seeds: &[u64]) -> Grid {
        Grid {
            shards: PathBuf::from("/nonexistent/shards"),
            folds: folds.iter().map(|f| (*f).to_owned()).collect(),
            seeds: seeds.to_vec(),
            tokenizer: TokenizerConfig::default(),
            out: PathBuf::from("/nonexistent/out"),
            device: DeviceChoice::Cpu,
            only: None,
        }
    }

    #[test]
    fn an_empty_grid_is_refused_before_any_training() {
        let none = narrated_dataset::NoProgress;
        for (g, rows) in [
            (grid(&[], &[0]), vec![R::Full]),
            (grid(&["P01"], &[]), vec![R::Full]),
            (grid(&["P01"], &[0]), vec![]),
        ] {
            let e = g
                .walk(&rows, &none, |s: Slot<'_, R>| Ok(vec![s.row]))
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
        let walk = |g: &Grid| {
            g.walk(&[R::Full, R::Raw], &none, |s| {
                Ok(vec![format!(
                    "{} s{} {} {}",
                    s.fold,
                    s.seed,
                    s.row.code(),
                    name(s.tokens)
                )])
            })
        };
        let cells = walk(&g).unwrap();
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
            .walk(&[R::Full], &none, |s| Ok(vec![name(s.tokens)]))
            .unwrap();
        assert_eq!(cells, ["tokens-spectral-P02"; 2]);

        // One cell alone (a --jobs child): only it is walked, and only its fold's tokens
        // are looked for (P02 has no Raw tokens, and is not asked for them).
        g.folds = vec!["P01".into(), "P02".into()];
        g.only = Some("raw-P01-s1".into());
        assert_eq!(walk(&g).unwrap(), ["P01 s1 raw tokens-raw-P01"]);
        g.only = Some("full-P02-s0".into());
        assert_eq!(walk(&g).unwrap(), ["P02 s0 full tokens-spectral-P02"]);
        g.only = Some("full-P04-s0".into());
        let e = walk(&g).unwrap_err().to_string();
        assert!(e.contains("`full-P04-s0` is not in this grid"), "{e}");
    }

    #[test]
    fn pending_cells_are_those_without_a_report_in_the_walks_order() {
        let dir = tempfile::tempdir().unwrap();
        let mut g = grid(&["P01", "P02"], &[0, 1]);
        g.out = dir.path().to_owned();
        for done in ["full-P01-s0", "raw-P02-s1"] {
            fs_err::create_dir_all(dir.path().join(done)).unwrap();
            fs_err::write(dir.path().join(done).join("report.json"), "{}").unwrap();
        }
        // A cell that started but has no report is pending (it resumes).
        fs_err::create_dir_all(dir.path().join("raw-P01-s0")).unwrap();
        assert_eq!(
            g.pending(&[R::Full, R::Raw]),
            [
                "raw-P01-s0",
                "full-P01-s1",
                "raw-P01-s1",
                "full-P02-s0",
                "raw-P02-s0",
                "full-P02-s1"
            ]
        );
    }
}
