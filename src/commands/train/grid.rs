//! What every ablation over XS folds and seeds is asked (`train segmenter-ablation`,
//! `train narrator-ablation`).

use crate::commands::defaults::{help, set};
use crate::output::Output;
use clap::Args;
use narrated_model::grid::Grid;
use narrated_model::nn::DeviceChoice;
use narrated_model::tokenizer::TokenizerConfig;
use std::path::{Path, PathBuf};

/// The export, the folds, the seeds, the output folder, and the fold tokenizers' length.
#[derive(Debug, Args)]
pub struct GridArgs {
    /// The export (shards) with expert intervals.
    #[arg(long, value_name = "SHARDS")]
    pub data: PathBuf,
    /// XS folds (held-out participants), comma-separated.
    #[arg(long, value_delimiter = ',', required = true)]
    pub folds: Vec<String>,
    /// Seeds of the cells, comma-separated (they replace --seed).
    #[arg(long, value_delimiter = ',', default_value = "0")]
    pub seeds: Vec<u64>,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, help = help("Tokenizer epoch limit.", TokenizerConfig::default().max_epochs))]
    pub tokenizer_epochs: Option<usize>,
}

impl GridArgs {
    /// The grid: the export, folds, seeds and output given, the fold tokenizers' settings
    /// (the defaults, the quick ones with `quick`, and the epoch limit given), `device`.
    pub fn grid(&self, quick: bool, device: DeviceChoice) -> Grid {
        let mut tokenizer = TokenizerConfig::default();
        if quick {
            tokenizer = tokenizer.quick();
        }
        set(&mut tokenizer.max_epochs, self.tokenizer_epochs);
        Grid {
            shards: self.data.clone(),
            folds: self.folds.clone(),
            seeds: self.seeds.clone(),
            tokenizer,
            out: self.out.clone(),
            device,
        }
    }
}

/// Prints a finished ablation: where its files are, its cell count, its table.
pub fn print_table(out: &Output, dir: &Path, cells: usize, table: &str) -> anyhow::Result<()> {
    out.heading(&format!(
        "{}: {cells} cells (table.md, table.csv, cells.csv)",
        dir.display()
    ))?;
    for line in table.lines() {
        out.line(line)?;
    }
    Ok(())
}
