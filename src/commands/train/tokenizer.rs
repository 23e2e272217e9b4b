//! `narrated train tokenizer`.

use crate::commands::defaults::{help, set};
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
    /// Train briefly (at most 8 epochs, patience 3; --epochs and --patience still win):
    /// tests and smoke runs.
    #[arg(long)]
    quick: bool,
    #[arg(long, help = help("Views and losses: raw, stft, wavelet or spectral.", TokenizerConfig::default().variant))]
    variant: Option<Variant>,
    #[arg(long, help = help("Codebook size K.", TokenizerConfig::default().codebook))]
    codebook: Option<usize>,
    #[arg(long, help = help("Chunk (token) duration, s.", TokenizerConfig::default().chunk_s))]
    chunk_s: Option<f64>,
    #[arg(long, help = help("Epoch limit.", TokenizerConfig::default().max_epochs))]
    epochs: Option<usize>,
    #[arg(long, help = help("Early-stopping patience, epochs.", TokenizerConfig::default().patience))]
    patience: Option<usize>,
    #[arg(long, help = help("Chunks per batch.", TokenizerConfig::default().batch))]
    batch: Option<usize>,
    #[arg(long, help = help("Learning rate.", TokenizerConfig::default().lr))]
    lr: Option<f64>,
    #[arg(long, help = help("Multiply the learning rate by this after every --lr-patience epochs without a better validation loss (PyTorch's ReduceLROnPlateau); 1 keeps it constant.", TokenizerConfig::default().lr_factor))]
    lr_factor: Option<f64>,
    #[arg(long, help = help("Epochs without improvement before each learning-rate reduction.", TokenizerConfig::default().lr_patience))]
    lr_patience: Option<usize>,
    #[arg(long, help = help("Seed of initialisation, shuffling and restarts.", TokenizerConfig::default().seed))]
    seed: Option<u64>,
    #[arg(long, help = help("Weight of the |STFT| reconstruction loss (variants that see the STFT).", TokenizerConfig::default().lambda_stft))]
    lambda_stft: Option<f64>,
    #[arg(long, help = help("Weight of the |CWT| reconstruction loss (variants that see the CWT).", TokenizerConfig::default().lambda_cwt))]
    lambda_cwt: Option<f64>,
    #[command(flatten)]
    device: DeviceArgs,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

impl TokenizerArgs {
    /// The library's defaults, then `--quick`, then every flag given.
    pub fn config(&self) -> TokenizerConfig {
        let defaults = TokenizerConfig::default();
        let mut c = if self.quick {
            defaults.quick()
        } else {
            defaults
        };
        set(&mut c.variant, self.variant);
        set(&mut c.chunk_s, self.chunk_s);
        set(&mut c.codebook, self.codebook);
        set(&mut c.batch, self.batch);
        set(&mut c.max_epochs, self.epochs);
        set(&mut c.patience, self.patience);
        set(&mut c.lr, self.lr);
        set(&mut c.lr_factor, self.lr_factor);
        set(&mut c.lr_patience, self.lr_patience);
        set(&mut c.seed, self.seed);
        set(&mut c.lambda_stft, self.lambda_stft);
        set(&mut c.lambda_cwt, self.lambda_cwt);
        c
    }

    pub fn run(&self, quiet: bool, out: &Output) -> anyhow::Result<ExitCode> {
        let opts = TrainOptions {
            config: self.config(),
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
