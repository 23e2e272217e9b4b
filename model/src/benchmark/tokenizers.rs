//! The tokenizer-diagnostics table (paper Table 3: Raw vs Spectral, Time ℓ1, spectral ℓ1,
//! JS, active codes), from finished `narrated train tokenizer-ablation` folders read with
//! `--tokenizers DIR` (repeatable: a sweep is often run as one folder per seed and fold,
//! so that each finishes on its own).
//!
//! Every row of `DIR/rows.json` on one of the benchmark's XS folds is checked against its
//! run folder (`DIR/<cell>/config.json`): the split must be the row's and the export's
//! digest the benchmark's. Rows of other splits are left out (the report counts them);
//! the same cell in two folders is an error rather than counted twice.

use crate::nn::checkpoint::load_json;
use crate::nn::inputs::check_export;
use crate::split::SplitSpec;
use crate::tokenizer::RunConfig;
use crate::tokenizer::ablation::{self, Row};
use crate::{Error, Result};
use std::path::{Path, PathBuf};

/// The rows of `dirs` on the XS splits of `folds`, each checked against the benchmark's
/// export, and how many rows of other splits were left out.
pub fn load(dirs: &[PathBuf], folds: &[String], shards_sha256: &str) -> Result<(Vec<Row>, usize)> {
    let splits: Vec<String> = folds
        .iter()
        .map(|f| SplitSpec::Xs { fold: f.clone() }.to_string())
        .collect();
    let mut out: Vec<Row> = Vec::new();
    let mut left_out = 0;
    for dir in dirs {
        let file = dir.join("rows.json");
        if !file.is_file() {
            return Err(Error::Model {
                path: file,
                message: "missing: --tokenizers names a finished `narrated train \
                          tokenizer-ablation` folder (its rows.json is written when the grid ends)"
                    .into(),
            });
        }
        let rows: Vec<Row> = load_json(&file)?;
        for mut row in rows {
            if !splits.contains(&row.split) {
                left_out += 1;
                continue;
            }
            row.run = check(dir, &file, &row, shards_sha256)?;
            if let Some(twin) = out.iter().find(|r| same_cell(r, &row)) {
                return Err(Error::Model {
                    path: file,
                    message: format!(
                        "its cell {} is also in {} (the table would count it twice)",
                        row.run.display(),
                        twin.run.display()
                    ),
                });
            }
            out.push(row);
        }
    }
    if out.is_empty() {
        return Err(Error::Invalid(format!(
            "--tokenizers: no row on the benchmark's folds ({}) in {}",
            folds.join(", "),
            dirs.iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    Ok((out, left_out))
}

fn same_cell(a: &Row, b: &Row) -> bool {
    (&a.split, a.seed, a.variant, a.codebook) == (&b.split, b.seed, b.variant, b.codebook)
        && a.chunk_s.total_cmp(&b.chunk_s).is_eq()
}

/// The row's run folder under `dir`, once its config names the row's split and the
/// benchmark's export.
fn check(dir: &Path, file: &Path, row: &Row, shards_sha256: &str) -> Result<PathBuf> {
    let run = dir.join(row.run.file_name().ok_or_else(|| Error::Model {
        path: file.to_owned(),
        message: format!("row of {} seed {}: no run folder", row.split, row.seed),
    })?);
    let path = run.join("config.json");
    let config: RunConfig = load_json(&path)?;
    if config.split.to_string() != row.split {
        return Err(Error::Model {
            path,
            message: format!(
                "trained on split {}, but rows.json lists it under {}",
                config.split, row.split
            ),
        });
    }
    check_export(&path, &config.shards_sha256, shards_sha256)?;
    Ok(run)
}

/// The report's section: paper Table 3's shape, mean ± sample standard deviation over
/// the folds and seeds of the rows.
pub(super) fn markdown(rows: &[Row], dirs: &[PathBuf]) -> String {
    let folders: Vec<String> = dirs.iter().map(|d| format!("`{}`", d.display())).collect();
    format!(
        "\n## Tokenizer diagnostics (stage 1)\n\n{}\nRead from `narrated train tokenizer-ablation` \
         folders {}: their test parts of this benchmark's XS folds, each run checked to be on \
         this export. Time ℓ1 in units of the training part's per-channel standard deviation, \
         spectral ℓ1 = ½ (|STFT| ℓ1 + |CWT| ℓ1); active codes on the test part.\n",
        ablation::markdown(&ablation::summarize(rows)),
        folders.join(", ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::checkpoint::save_json;
    use crate::tokenizer::data::{Normalization, Source};
    use crate::tokenizer::{TokenizerConfig, Variant};

    /// A finished cell of fold `fold` in `dir`, its config trained on `split_fold`.
    fn cell(dir: &Path, fold: &str, split_fold: &str, digest: &str) -> Row {
        let name = format!("spectral-{fold}");
        fs_err::create_dir_all(dir.join(&name)).unwrap();
        save_json(
            &dir.join(&name).join("config.json"),
            &RunConfig {
                format: crate::tokenizer::train::RUN_FORMAT.into(),
                tokenizer: TokenizerConfig::default(),
                chunk_len: 60,
                rate_hz: 30.0,
                normalization: Normalization {
                    mean: [0.0; crate::tokenizer::data::CHANNELS],
                    std: [1.0; crate::tokenizer::data::CHANNELS],
                },
                source: Source::Shards {
                    path: "shards".into(),
                },
                shards_sha256: digest.into(),
                split: SplitSpec::Xs {
                    fold: split_fold.into(),
                },
                chunks: [10, 2, 2],
            },
        )
        .unwrap();
        Row {
            setting: "XS".into(),
            split: format!("xs:fold={fold}"),
            seed: 0,
            variant: Variant::Spectral,
            codebook: 512,
            chunk_s: 2.0,
            time_l1: 0.3,
            spectral_l1: 0.2,
            js: 0.01,
            active_codes: 400,
            epochs: 10,
            run: Path::new("/moved/away").join(name),
        }
    }

    #[test]
    fn rows_of_the_folds_are_checked_against_their_runs_and_never_counted_twice() {
        let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let dirs = [a.path().to_owned(), b.path().to_owned()];
        let folds = ["P01".to_owned()];
        let e = load(&dirs, &folds, "ab").unwrap_err().to_string();
        assert!(e.contains("rows.json") && e.contains("missing"), "{e}");
        let rows = vec![
            cell(&dirs[0], "P01", "P01", "ab"),
            cell(&dirs[0], "P02", "P02", "ab"),
        ];
        save_json(&dirs[0].join("rows.json"), &rows).unwrap();
        save_json(&dirs[1].join("rows.json"), &Vec::<Row>::new()).unwrap();
        let (read, left_out) = load(&dirs, &folds, "ab").unwrap();
        assert_eq!((read.len(), left_out), (1, 1));
        assert_eq!(read[0].run, dirs[0].join("spectral-P01"));
        let e = load(&dirs, &["P03".to_owned()], "ab")
            .unwrap_err()
            .to_string();
        assert!(e.contains("no row on the benchmark's folds (P03)"), "{e}");
        let e = load(&dirs, &folds, "cd").unwrap_err().to_string();
        assert!(e.contains("another export"), "{e}");
        // The same cell in a second folder.
        save_json(
            &dirs[1].join("rows.json"),
            &vec![cell(&dirs[1], "P01", "P01", "ab")],
        )
        .unwrap();
        let e = load(&dirs, &folds, "ab").unwrap_err().to_string();
        assert!(e.contains("count it twice"), "{e}");
        // A run saved before digests, and one whose config disagrees with rows.json.
        save_json(&dirs[1].join("rows.json"), &Vec::<Row>::new()).unwrap();
        cell(&dirs[0], "P01", "P01", "");
        let e = load(&dirs, &folds, "ab").unwrap_err().to_string();
        assert!(e.contains("cannot be checked"), "{e}");
        cell(&dirs[0], "P01", "P02", "ab");
        let e = load(&dirs, &folds, "ab").unwrap_err().to_string();
        assert!(
            e.contains("xs:fold=P02") && e.contains("spectral-P01"),
            "{e}"
        );
    }
}
