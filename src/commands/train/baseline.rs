//! `narrated train segmenter-baseline`.

use super::segmenter::score_line;
use crate::commands::defaults::{help, set};
use crate::commands::model_data::DeviceArgs;
use crate::output::Output;
use crate::progress::Bars;
use clap::Args;
use narrated_model::baselines::sliding_window::{BaselineOptions, SlidingWindowConfig, train};
use narrated_model::split::SplitSpec;
use std::path::PathBuf;
use std::process::ExitCode;

/// Train the sliding-window segmentation baseline stage 2 is compared with.
///
/// Every 2 s chunk slot is classified from the tokens of all present positions at that
/// slot (background, a taxonomy class, or unclassified interval); consecutive slots of one
/// class become an interval scored by the class's mean probability. Same data, split,
/// early stopping on validation mAP and validation-chosen threshold as
/// `narrated train segmenter`; report.json holds the same detection scores.
///
/// Example:
///   narrated train segmenter-baseline --tokens tokens/ --data shards/ --split xs:fold=P03 --out runs/sw
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct BaselineArgs {
    /// A `narrated tokenize` folder.
    #[arg(long, value_name = "TOKENS")]
    tokens: PathBuf,
    /// The export whose `intervals` table holds the expert intervals.
    #[arg(long, value_name = "SHARDS")]
    data: PathBuf,
    /// xs:fold=ID | xsp:fold=ID | none.
    #[arg(long, default_value = "none")]
    split: String,
    /// Run folder.
    #[arg(long)]
    out: PathBuf,
    /// Continue the run in --out.
    #[arg(long)]
    resume: bool,
    #[arg(long, help = help("Epoch limit.", SlidingWindowConfig::default().max_epochs))]
    epochs: Option<usize>,
    #[arg(long, help = help("Epochs without a better validation Macro-F1 (of the slots) before stopping.", SlidingWindowConfig::default().patience))]
    patience: Option<usize>,
    #[arg(long, help = help("The fewest optimizer steps without a better validation Macro-F1 before stopping: the patience is the longer of --patience epochs and this (0: epochs only).", SlidingWindowConfig::default().patience_steps))]
    patience_steps: Option<usize>,
    #[arg(long, help = help("Seed.", SlidingWindowConfig::default().seed))]
    seed: Option<u64>,
    #[command(flatten)]
    device: DeviceArgs,
}

impl BaselineArgs {
    pub fn run(&self, quiet: bool, out: &Output) -> anyhow::Result<ExitCode> {
        let mut config = SlidingWindowConfig::default();
        set(&mut config.max_epochs, self.epochs);
        set(&mut config.patience, self.patience);
        set(&mut config.patience_steps, self.patience_steps);
        set(&mut config.seed, self.seed);
        let opts = BaselineOptions {
            config,
            tokens: self.tokens.clone(),
            shards: self.data.clone(),
            split: self.split.parse::<SplitSpec>()?,
            out: self.out.clone(),
            resume: self.resume,
            device: self.device.choice()?,
        };
        let r = train(&opts, &Bars::new(quiet))?;
        out.heading(&format!(
            "{}: {} epochs (patience {}), best at epoch {}; threshold {:.3} (chosen on validation)",
            self.out.display(),
            r.epochs,
            r.patience,
            r.best_epoch,
            r.threshold
        ))?;
        out.line(
            "part        sessions  events  proposals   mAP  ranked  R@0.5  boundary (s)  R@0.5 > T_ctx",
        )?;
        out.line(&score_line("validation", &r.validation))?;
        if let Some(t) = &r.test {
            out.line(&score_line("test", t))?;
        }
        Ok(ExitCode::SUCCESS)
    }
}
