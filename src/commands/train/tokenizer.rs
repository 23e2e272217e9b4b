//! `narrated train tokenizer`.

use crate::commands::model_data::{DataArgs, DeviceArgs};
use crate::output::Output;
use crate::progress::Bars;
use clap::Args;
use narrated_model::split::SplitSpec;
use narrated_model::tokenizer::{TokenizerConfig, TrainOptions, TrainReport, Variant, train};
use std::path::PathBuf;
use std::process::ExitCode;

/// Train the Spectral VQ-VAE tokenizer (paper Section 3.1, Appendix B.1).
///
/// Every position's stream is cut into non-overlapping chunks (2 s = 60 samples at 30 Hz)
/// of 9 channels (acc, free acc, gyro), z-scored with training-split statistics. Time,
/// STFT and CWT views are encoded, fused, quantized with one codebook (K = 128) and
/// decoded; Adam (lr 1e-3, weight decay 1e-4), batch 64, up to 300 epochs, early stopping
/// after 10 epochs without a better validation loss. The run folder holds the best
/// weights, a resumable checkpoint, metrics.jsonl, loss_curve.svg and report.json
/// (Time ℓ1, Spectral ℓ1, active codes, JS divergence on validation and test).
///
/// Examples:
///   narrated train tokenizer --data shards/ --split xs:fold=P03 --out runs/tok
///   narrated train tokenizer --data shards/ --split xs:fold=P03 --out runs/tok --resume
///   narrated train tokenizer --data BasicMotions_TRAIN.ts --ts-rate 10 \
///       --split test=BasicMotions_TEST.ts --out runs/bm --quick
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct TokenizerArgs {
    #[command(flatten)]
    data: DataArgs,
    /// xs:fold=ID | xsp:fold=ID (participant or fold-NN) | test=PATH | none.
    #[arg(long, default_value = "none")]
    split: String,
    /// Run folder.
    #[arg(long)]
    out: PathBuf,
    /// Continue the run in --out (settings must match; --epochs may grow).
    #[arg(long)]
    resume: bool,
    /// Train briefly (at most 8 epochs, patience 3): tests and smoke runs.
    #[arg(long)]
    quick: bool,
    /// Views and losses: raw, stft, wavelet or spectral.
    #[arg(long, default_value = "spectral")]
    variant: String,
    /// Codebook size K.
    #[arg(long, default_value_t = 128)]
    codebook: usize,
    /// Chunk (token) duration, s.
    #[arg(long, default_value_t = 2.0)]
    chunk_s: f64,
    /// Epoch limit.
    #[arg(long, default_value_t = 300)]
    epochs: usize,
    /// Early-stopping patience, epochs.
    #[arg(long, default_value_t = 10)]
    patience: usize,
    /// Chunks per batch.
    #[arg(long, default_value_t = 64)]
    batch: usize,
    /// Learning rate.
    #[arg(long, default_value_t = 1e-3)]
    lr: f64,
    /// Multiply the learning rate by this after every --lr-patience epochs without a
    /// better validation loss (PyTorch's ReduceLROnPlateau); 1 keeps it constant.
    #[arg(long, default_value_t = 1.0)]
    lr_factor: f64,
    /// Epochs without improvement before each learning-rate reduction.
    #[arg(long, default_value_t = 3)]
    lr_patience: usize,
    /// Seed of initialisation, shuffling and restarts.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Weight of the |STFT| reconstruction loss (variants that see the STFT).
    #[arg(long, default_value_t = 1.0)]
    lambda_stft: f64,
    /// Weight of the |CWT| reconstruction loss (variants that see the CWT).
    #[arg(long, default_value_t = 1.0)]
    lambda_cwt: f64,
    #[command(flatten)]
    device: DeviceArgs,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

impl TokenizerArgs {
    pub fn config(&self) -> anyhow::Result<TokenizerConfig> {
        let config = TokenizerConfig {
            variant: self.variant.parse::<Variant>()?,
            chunk_s: self.chunk_s,
            codebook: self.codebook,
            batch: self.batch,
            max_epochs: self.epochs,
            patience: self.patience,
            lr: self.lr,
            lr_factor: self.lr_factor,
            lr_patience: self.lr_patience,
            seed: self.seed,
            lambda_stft: self.lambda_stft,
            lambda_cwt: self.lambda_cwt,
            ..TokenizerConfig::default()
        };
        Ok(if self.quick { config.quick() } else { config })
    }

    pub fn run(&self, quiet: bool, out: &Output) -> anyhow::Result<ExitCode> {
        let opts = TrainOptions {
            config: self.config()?,
            source: self.data.source()?,
            split: self.split.parse::<SplitSpec>()?,
            out: self.out.clone(),
            resume: self.resume,
            device: self.device.choice()?,
        };
        let report = train(&opts, &Bars::new(quiet))?;
        if self.json {
            out.json(&report)?;
        } else {
            print_report(&report, &self.out, out)?;
        }
        Ok(ExitCode::SUCCESS)
    }
}

fn print_report(r: &TrainReport, run: &std::path::Path, out: &Output) -> anyhow::Result<()> {
    out.heading(&format!(
        "{}: {} epochs, best validation loss {:.4} at epoch {} ({:.0} s)",
        run.display(),
        r.epochs,
        r.best_val,
        r.best_epoch,
        r.seconds
    ))?;
    out.line("part        chunks  time ℓ1  spectral ℓ1  active codes  perplexity")?;
    let parts = [
        ("train", Some(&r.train)),
        ("validation", Some(&r.validation)),
        ("test", r.test.as_ref()),
    ];
    for (name, d) in parts {
        if let Some(d) = d {
            out.line(&format!(
                "{name:<10} {:>7}  {:>7.3}  {:>11.3}  {:>12}  {:>10.1}",
                d.chunks, d.time_l1, d.spectral_l1, d.active_codes, d.perplexity
            ))?;
        }
    }
    if let Some(js) = r.js_train_test {
        out.line(&format!("JS(train ‖ test token histograms) = {js:.4} nats"))?;
    }
    for (subset, js) in &r.js_missing_sensor {
        out.line(&format!("JS(all test positions ‖ {subset}) = {js:.4} nats"))?;
    }
    Ok(())
}
