//! `narrated train tokenizer-ablation`.

use crate::commands::defaults::{help, set};
use crate::commands::model_data::{DataArgs, DeviceArgs};
use crate::output::Output;
use crate::progress::Bars;
use clap::Args;
use narrated_model::split::SplitSpec;
use narrated_model::tokenizer::ablation::{Grid, markdown, run};
use narrated_model::tokenizer::{TokenizerConfig, Variant};
use std::path::PathBuf;
use std::process::ExitCode;

/// Run the tokenizer ablation grid and write the paper-shaped table (Table 3, App. C.1).
///
/// Trains one tokenizer per (variant, codebook size, chunk length) into OUT/<cell>/,
/// evaluates each on the split's test part (Time ℓ1, Spectral ℓ1, JS divergence between
/// training and test token histograms, active codes), and writes OUT/table.md,
/// OUT/table.csv and OUT/rows.json. Finished cells are not retrained when run again.
///
/// Examples:
///   narrated train tokenizer-ablation --data shards/ --split xs:fold=P03 --out runs/ablation
///   narrated train tokenizer-ablation --data shards/ --split xsp:fold=P03 \
///       --variants spectral --codebooks 32,64,128,256,512 --out runs/k
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct AblateArgs {
    #[command(flatten)]
    data: DataArgs,
    /// xs:fold=ID | xsp:fold=ID | test=PATH (the grid needs a test part).
    #[arg(long)]
    split: String,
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
    #[arg(long, help = help("Seed.", TokenizerConfig::default().seed))]
    seed: Option<u64>,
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
        set(&mut base.seed, self.seed);
        let grid = Grid {
            variants: self
                .variants
                .iter()
                .map(|v| v.parse::<Variant>())
                .collect::<Result<_, _>>()?,
            codebooks: self.codebooks.clone(),
            chunks_s: self.chunks.clone(),
            base,
        };
        let rows = run(
            &grid,
            &self.data.source()?,
            &self.split.parse::<SplitSpec>()?,
            &self.out,
            self.device.choice()?,
            &Bars::new(quiet),
        )?;
        for line in markdown(&rows).lines() {
            out.line(line)?;
        }
        Ok(ExitCode::SUCCESS)
    }
}
