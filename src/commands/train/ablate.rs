//! `narrated train tokenizer-ablation`.

use crate::commands::defaults::{help, set};
use crate::commands::model_data::{DataArgs, DeviceArgs};
use crate::output::Output;
use crate::progress::Bars;
use clap::Args;
use narrated_model::split::SplitSpec;
use narrated_model::tokenizer::ablation::{Grid, markdown, run, summarize};
use narrated_model::tokenizer::{TokenizerConfig, Variant};
use std::path::PathBuf;
use std::process::ExitCode;

/// Run the tokenizer ablation grid and write the paper-shaped table (Table 3, App. C.1).
///
/// Trains one tokenizer per (variant, codebook size, chunk length) into OUT/<cell>/,
/// evaluates each on the split's test part (Time ℓ1, Spectral ℓ1, JS divergence between
/// training and test token histograms, active codes), and writes OUT/table.md,
/// OUT/table.csv, OUT/cells.csv and OUT/rows.json. Over several splits (folds) and seeds,
/// each cell is trained once per split and seed (OUT/<cell>-<split>-s<seed>/) and a table
/// row is the mean ± sample standard deviation of its cells. Finished cells are not
/// retrained when run again.
///
/// Examples:
///   narrated train tokenizer-ablation --data shards/ --split xs:fold=P03 --out runs/ablation
///   narrated train tokenizer-ablation --data shards/ --split xsp:fold=P03 \
///       --variants spectral --codebooks 32,64,128,256,512 --out runs/k
///   narrated train tokenizer-ablation --data shards/ --variants raw,spectral \
///       --split xs:fold=P01,xs:fold=P02,xs:fold=P03 --seeds 0,1,2 --out runs/folds
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct AblateArgs {
    #[command(flatten)]
    data: DataArgs,
    /// xs:fold=ID | xsp:fold=ID | test=PATH (the grid needs a test part); several,
    /// comma-separated, for a table over folds.
    #[arg(long, value_delimiter = ',', required = true)]
    split: Vec<String>,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Variants, comma-separated.
    #[arg(
        long,
        default_value = "raw,stft,wavelet,spectral",
        value_delimiter = ','
    )]
    variants: Vec<String>,
    /// Codebook sizes, comma-separated.
    #[arg(long, default_value = "128", value_delimiter = ',')]
    codebooks: Vec<usize>,
    /// Chunk lengths in seconds, comma-separated.
    #[arg(long, default_value = "2", value_delimiter = ',')]
    chunks: Vec<f64>,
    #[arg(long, help = help("Epoch limit per cell.", TokenizerConfig::default().max_epochs))]
    epochs: Option<usize>,
    /// Train every cell briefly (at most 8 epochs unless --epochs is given).
    #[arg(long)]
    quick: bool,
    /// Seeds, comma-separated (each cell is trained once per seed).
    #[arg(long, value_delimiter = ',', default_value = "0")]
    seeds: Vec<u64>,
    #[arg(long, help = help("Multiply the learning rate by this after every --lr-patience epochs without a better validation loss; 1 keeps it constant.", TokenizerConfig::default().lr_factor))]
    lr_factor: Option<f64>,
    #[arg(long, help = help("Epochs without improvement before each learning-rate reduction.", TokenizerConfig::default().lr_patience))]
    lr_patience: Option<usize>,
    #[command(flatten)]
    device: DeviceArgs,
}

impl AblateArgs {
    pub fn run(&self, quiet: bool, out: &Output) -> anyhow::Result<ExitCode> {
        let defaults = TokenizerConfig::default();
        let mut base = if self.quick {
            defaults.quick()
        } else {
            defaults
        };
        set(&mut base.max_epochs, self.epochs);
        set(&mut base.lr_factor, self.lr_factor);
        set(&mut base.lr_patience, self.lr_patience);
        let grid = Grid {
            variants: self
                .variants
                .iter()
                .map(|v| v.parse::<Variant>())
                .collect::<Result<_, _>>()?,
            codebooks: self.codebooks.clone(),
            chunks_s: self.chunks.clone(),
            seeds: self.seeds.clone(),
            base,
        };
        let splits = self
            .split
            .iter()
            .map(|s| s.parse::<SplitSpec>())
            .collect::<Result<Vec<_>, _>>()?;
        let rows = run(
            &grid,
            &self.data.source()?,
            &splits,
            &self.out,
            self.device.choice()?,
            &Bars::new(quiet),
        )?;
        for line in markdown(&summarize(&rows)).lines() {
            out.line(line)?;
        }
        Ok(ExitCode::SUCCESS)
    }
}
