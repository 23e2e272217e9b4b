//! The tokenizer ablation grid (paper Table 3 and Appendix C.1): views × codebook sizes ×
//! chunk lengths, each trained into its own run folder and evaluated on the split's test
//! part, written as `table.md` and `table.csv` in the paper's column order — over several
//! splits (folds) and seeds when asked, each table row then the mean ± sample standard
//! deviation of its cells (every cell in `cells.csv`).
//!
//! A grid cell whose run folder already holds a finished run is evaluated again, not
//! retrained, so an interrupted grid continues where it stopped. A cell is named
//! `<variant>-k<K>-c<chunk>`, with `-<split>-s<seed>` appended when the grid spans more
//! than one split or seed (so a single-split grid's folders stay where they were).

use super::config::{TokenizerConfig, Variant};
use super::train::{TrainOptions, TrainReport, train};
use crate::Result;
use crate::nn::DeviceChoice;
use crate::split::SplitSpec;
use crate::stats::mean_std;
use narrated_dataset::Progress;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The grid.
#[derive(Clone, Debug)]
pub struct Grid {
    /// Variants to train.
    pub variants: Vec<Variant>,
    /// Codebook sizes.
    pub codebooks: Vec<usize>,
    /// Chunk lengths, s.
    pub chunks_s: Vec<f64>,
    /// Seeds (each cell trained once per seed).
    pub seeds: Vec<u64>,
    /// Settings every cell shares (variant, K, chunk and seed overridden).
    pub base: TokenizerConfig,
}

/// One row of the table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// `XS`, `XSP`, ...
    pub setting: String,
    /// The split (`xs:fold=P03`).
    #[serde(default)]
    pub split: String,
    /// The seed.
    #[serde(default)]
    pub seed: u64,
    /// Variant.
    pub variant: Variant,
    /// Codebook size.
    pub codebook: usize,
    /// Chunk length, s.
    pub chunk_s: f64,
    /// Time ℓ1 on the test part.
    pub time_l1: f64,
    /// Spectral ℓ1 on the test part.
    pub spectral_l1: f64,
    /// JS divergence, train vs test token histograms.
    pub js: f64,
    /// Codes active on the test part.
    pub active_codes: usize,
    /// Epochs trained.
    pub epochs: usize,
    /// The run folder.
    pub run: PathBuf,
}

fn setting(split: &SplitSpec) -> &'static str {
    match split {
        SplitSpec::Xs { .. } => "XS",
        SplitSpec::Xsp { .. } => "XSP",
        SplitSpec::Test { .. } => "test",
        SplitSpec::None => "none",
    }
}

/// A split as a folder-name part: `xs-P03`, `xsp-P03`, `test`, `none`.
fn split_label(split: &SplitSpec) -> String {
    match split {
        SplitSpec::Xs { fold } => format!("xs-{fold}"),
        SplitSpec::Xsp { fold } => format!("xsp-{fold}"),
        SplitSpec::Test { .. } => "test".to_owned(),
        SplitSpec::None => "none".to_owned(),
    }
}

/// Trains every cell over `splits` × seeds and writes `out/table.md`, `out/table.csv`,
/// `out/cells.csv` and `out/rows.json` (every cell).
pub fn run(
    grid: &Grid,
    source: &super::Source,
    splits: &[SplitSpec],
    out: &Path,
    device: DeviceChoice,
    progress: &dyn Progress,
) -> Result<Vec<Row>> {
    if splits.is_empty() || grid.seeds.is_empty() {
        return Err(crate::Error::Invalid(
            "the grid needs at least one split and one seed".into(),
        ));
    }
    let spread = splits.len() > 1 || grid.seeds.len() > 1;
    let mut rows = Vec::new();
    for split in splits {
        for &seed in &grid.seeds {
            for &chunk_s in &grid.chunks_s {
                for &codebook in &grid.codebooks {
                    for &variant in &grid.variants {
                        let mut name = format!("{}-k{codebook}-c{chunk_s}", variant.code());
                        if spread {
                            let _ = write!(name, "-{}-s{seed}", split_label(split));
                        }
                        let config = TokenizerConfig {
                            variant,
                            chunk_s,
                            codebook,
                            seed,
                            ..grid.base.clone()
                        };
                        rows.push(cell(
                            config,
                            source,
                            split,
                            &out.join(name),
                            device,
                            progress,
                        )?);
                    }
                }
            }
        }
    }
    let groups = summarize(&rows);
    narrated_dataset::write_atomic(out.join("table.md"), markdown(&groups).as_bytes())?;
    narrated_dataset::write_atomic(out.join("table.csv"), csv(&groups).as_bytes())?;
    narrated_dataset::write_atomic(out.join("cells.csv"), cells_csv(&rows).as_bytes())?;
    crate::nn::checkpoint::save_json(&out.join("rows.json"), &rows)?;
    Ok(rows)
}

/// Trains (or resumes, or reads back) one cell and scores it on the test part.
fn cell(
    config: TokenizerConfig,
    source: &super::Source,
    split: &SplitSpec,
    dir: &Path,
    device: DeviceChoice,
    progress: &dyn Progress,
) -> Result<Row> {
    let (variant, codebook, chunk_s, seed) =
        (config.variant, config.codebook, config.chunk_s, config.seed);
    tracing::info!(run = %dir.display(), "ablation cell");
    let report: TrainReport = train(
        &TrainOptions {
            config,
            source: source.clone(),
            split: split.clone(),
            out: dir.to_owned(),
            resume: true,
            device,
        },
        progress,
    )?;
    let test = report.test.as_ref().ok_or_else(|| {
        crate::Error::Invalid(format!(
            "--split {split} has no test part; ablations evaluate on one"
        ))
    })?;
    Ok(Row {
        setting: setting(split).to_owned(),
        split: split.to_string(),
        seed,
        variant,
        codebook,
        chunk_s,
        time_l1: test.time_l1,
        spectral_l1: test.spectral_l1,
        js: report.js_train_test.unwrap_or(f64::NAN),
        active_codes: test.active_codes,
        epochs: report.epochs,
        run: dir.to_owned(),
    })
}

/// A table row: the cells of one (setting, variant, K, chunk) over splits and seeds.
#[derive(Clone, Debug, PartialEq)]
pub struct Group {
    /// The first cell (setting, variant, K, chunk).
    pub head: Row,
    /// Cells.
    pub n: usize,
    /// Mean and sample standard deviation of Time ℓ1, Spectral ℓ1, JS, active codes.
    pub time_l1: (f64, f64),
    /// Spectral ℓ1.
    pub spectral_l1: (f64, f64),
    /// JS.
    pub js: (f64, f64),
    /// Active codes.
    pub active_codes: (f64, f64),
}

/// The rows grouped by (setting, variant, K, chunk), in first-seen order.
#[must_use]
pub fn summarize(rows: &[Row]) -> Vec<Group> {
    let key = |r: &Row| {
        (
            r.setting.clone(),
            r.variant,
            r.codebook,
            r.chunk_s.to_bits(),
        )
    };
    let mut keys = Vec::new();
    for r in rows {
        if !keys.contains(&key(r)) {
            keys.push(key(r));
        }
    }
    keys.iter()
        .map(|k| {
            let cells: Vec<&Row> = rows.iter().filter(|r| key(r) == *k).collect();
            let of = |f: fn(&Row) -> f64| mean_std(&cells.iter().map(|r| f(r)).collect::<Vec<_>>());
            Group {
                head: cells[0].clone(),
                n: cells.len(),
                time_l1: of(|r| r.time_l1),
                spectral_l1: of(|r| r.spectral_l1),
                js: of(|r| r.js),
                active_codes: of(|r| r.active_codes as f64),
            }
        })
        .collect()
}

/// `mean` alone for one cell, `mean ± std` for several.
fn cell_text((mean, std): (f64, f64), n: usize, digits: usize) -> String {
    if n > 1 {
        format!("{mean:.digits$} ± {std:.digits$}")
    } else {
        format!("{mean:.digits$}")
    }
}

/// The table in the paper's shape (Setting | Tokenizer | Time ℓ1 | Spectral ℓ1 | JS),
/// with the grid's K and chunk columns, active codes and the number of cells.
#[must_use]
pub fn markdown(groups: &[Group]) -> String {
    let mut s = String::from(
        "| Setting | Tokenizer | K | Chunk (s) | Time ℓ1 ↓ | Spectral ℓ1 ↓ | JS ↓ | Active codes | n |\n\
         |---|---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for g in groups {
        let r = &g.head;
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.setting,
            r.variant.label(),
            r.codebook,
            r.chunk_s,
            cell_text(g.time_l1, g.n, 3),
            cell_text(g.spectral_l1, g.n, 3),
            cell_text(g.js, g.n, 3),
            cell_text(g.active_codes, g.n, 0),
            g.n
        );
    }
    s.push_str("\nJS: Jensen–Shannon divergence between training and test token histograms, natural log, ε = 1e-8 per count. With n > 1: mean ± sample standard deviation over the splits and seeds (every cell in cells.csv).\n");
    s
}

/// The table rows as CSV (means and standard deviations).
#[must_use]
pub fn csv(groups: &[Group]) -> String {
    let mut s = String::from(
        "setting,tokenizer,codebook,chunk_s,n,time_l1,time_l1_std,spectral_l1,spectral_l1_std,js,js_std,active_codes,active_codes_std\n",
    );
    for g in groups {
        let r = &g.head;
        let _ = writeln!(
            s,
            "{},{},{},{},{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.2},{:.2}",
            r.setting,
            r.variant.code(),
            r.codebook,
            r.chunk_s,
            g.n,
            g.time_l1.0,
            g.time_l1.1,
            g.spectral_l1.0,
            g.spectral_l1.1,
            g.js.0,
            g.js.1,
            g.active_codes.0,
            g.active_codes.1
        );
    }
    s
}

/// Every cell as CSV.
#[must_use]
pub fn cells_csv(rows: &[Row]) -> String {
    let mut s = String::from(
        "setting,split,seed,tokenizer,codebook,chunk_s,time_l1,spectral_l1,js,active_codes,epochs,run\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{:.6},{:.6},{:.6},{},{},{}",
            r.setting,
            r.split,
            r.seed,
            r.variant.code(),
            r.codebook,
            r.chunk_s,
            r.time_l1,
            r.spectral_l1,
            r.js,
            r.active_codes,
            r.epochs,
            r.run.display()
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(split: &str, seed: u64, variant: Variant, time_l1: f64) -> Row {
        Row {
            setting: "XS".into(),
            split: split.into(),
            seed,
            variant,
            codebook: 128,
            chunk_s: 2.0,
            time_l1,
            spectral_l1: 0.2,
            js: 0.1,
            active_codes: 100,
            epochs: 10,
            run: PathBuf::from("r"),
        }
    }

    #[test]
    fn rows_group_over_splits_and_seeds_with_the_sample_deviation() {
        let rows = vec![
            row("xs:fold=P01", 0, Variant::Raw, 0.1),
            row("xs:fold=P01", 0, Variant::Spectral, 0.4),
            row("xs:fold=P02", 0, Variant::Raw, 0.3),
            row("xs:fold=P02", 0, Variant::Spectral, 0.4),
        ];
        let groups = summarize(&rows);
        assert_eq!(groups.len(), 2);
        assert_eq!((groups[0].head.variant, groups[0].n), (Variant::Raw, 2));
        assert!((groups[0].time_l1.0 - 0.2).abs() < 1e-12);
        assert!((groups[0].time_l1.1 - 0.02f64.sqrt()).abs() < 1e-12);
        assert_eq!(groups[1].time_l1, (0.4, 0.0));
        let md = markdown(&groups);
        assert!(md.contains("0.200 ± 0.141") && md.contains("| 2 |"), "{md}");
        // One cell per row: the plain numbers, as a single-split grid always printed.
        let single = markdown(&summarize(&rows[..1]));
        let line = single.lines().nth(2).unwrap();
        assert!(
            line.contains("| 0.100 |") && !line.contains('±'),
            "{single}"
        );
    }
}
