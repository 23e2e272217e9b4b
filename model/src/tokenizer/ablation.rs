//! The tokenizer ablation grid (paper Table 3 and Appendix C.1): views × codebook sizes ×
//! chunk lengths, each trained into its own run folder and evaluated on the split's test
//! part, written as `table.md` and `table.csv` in the paper's column order.
//!
//! A grid cell whose run folder already holds a finished run is evaluated again, not
//! retrained, so an interrupted grid continues where it stopped.

use super::config::{TokenizerConfig, Variant};
use super::train::{TrainOptions, TrainReport, train};
use crate::Result;
use crate::nn::DeviceChoice;
use crate::split::SplitSpec;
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
    /// Settings every cell shares (variant, K and chunk overridden).
    pub base: TokenizerConfig,
}

/// One row of the table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// `XS`, `XSP`, ...
    pub setting: String,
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

/// Trains every cell and writes `out/table.md`, `out/table.csv`, `out/rows.json`.
pub fn run(
    grid: &Grid,
    source: &super::Source,
    split: &SplitSpec,
    out: &Path,
    device: DeviceChoice,
    progress: &dyn Progress,
) -> Result<Vec<Row>> {
    let mut rows = Vec::new();
    for &chunk_s in &grid.chunks_s {
        for &codebook in &grid.codebooks {
            for &variant in &grid.variants {
                let dir = out.join(format!("{}-k{codebook}-c{chunk_s}", variant.code()));
                let config = TokenizerConfig {
                    variant,
                    chunk_s,
                    codebook,
                    ..grid.base.clone()
                };
                tracing::info!(run = %dir.display(), "ablation cell");
                let report: TrainReport = train(
                    &TrainOptions {
                        config,
                        source: source.clone(),
                        split: split.clone(),
                        out: dir.clone(),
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
                rows.push(Row {
                    setting: setting(split).to_owned(),
                    variant,
                    codebook,
                    chunk_s,
                    time_l1: test.time_l1,
                    spectral_l1: test.spectral_l1,
                    js: report.js_train_test.unwrap_or(f64::NAN),
                    active_codes: test.active_codes,
                    epochs: report.epochs,
                    run: dir,
                });
            }
        }
    }
    narrated_dataset::write_atomic(out.join("table.md"), markdown(&rows).as_bytes())?;
    narrated_dataset::write_atomic(out.join("table.csv"), csv(&rows).as_bytes())?;
    crate::nn::checkpoint::save_json(&out.join("rows.json"), &rows)?;
    Ok(rows)
}

/// The table in the paper's shape (Setting | Tokenizer | Time ℓ1 | Spectral ℓ1 | JS),
/// with the grid's K and chunk columns and active codes.
#[must_use]
pub fn markdown(rows: &[Row]) -> String {
    let mut s = String::from(
        "| Setting | Tokenizer | K | Chunk (s) | Time ℓ1 ↓ | Spectral ℓ1 ↓ | JS ↓ | Active codes |\n\
         |---|---|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {:.3} | {:.3} | {:.3} | {} |",
            r.setting,
            r.variant.label(),
            r.codebook,
            r.chunk_s,
            r.time_l1,
            r.spectral_l1,
            r.js,
            r.active_codes
        );
    }
    s.push_str("\nJS: Jensen–Shannon divergence between training and test token histograms, natural log, ε = 1e-8 per count.\n");
    s
}

/// The same rows as CSV.
#[must_use]
pub fn csv(rows: &[Row]) -> String {
    let mut s = String::from(
        "setting,tokenizer,codebook,chunk_s,time_l1,spectral_l1,js,active_codes,epochs\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{:.6},{:.6},{:.6},{},{}",
            r.setting,
            r.variant.code(),
            r.codebook,
            r.chunk_s,
            r.time_l1,
            r.spectral_l1,
            r.js,
            r.active_codes,
            r.epochs
        );
    }
    s
}
