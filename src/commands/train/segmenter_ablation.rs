//! `narrated train segmenter-ablation`.

use super::grid::GridArgs;
use super::segmenter::SegmenterSettings;
use crate::commands::model_data::DeviceArgs;
use crate::output::Output;
use clap::Args;
use narrated_model::baselines::sliding_window::SlidingWindowConfig;
use narrated_model::segmenter::ablation::{Ablation, Trained, markdown, run};
use std::process::ExitCode;

/// Run the stage-2 ablation over XS folds and seeds and write its table (paper Table 4's
/// segmentation rows: Raw vs Spectral tokens, augmentations, identity-aware NMS, fragment
/// fusion, and the sliding-window baseline).
///
/// Per fold it trains a Spectral (and, for the raw-tokens row, a Raw) tokenizer on the
/// fold's training part and tokenizes the export; per seed, the segmenter rows and the
/// baseline. The NMS and fusion rows are the full run's weights under the other
/// post-processing, each with its threshold re-chosen on validation. Every cell is a run
/// folder in OUT that resumes where it stopped (a finished one is read back), and a
/// tokens folder put in OUT as tokens-spectral-<FOLD> beforehand is used as it is.
/// Writes OUT/table.md and OUT/table.csv (test mean ± std over folds × seeds) and
/// OUT/cells.csv and OUT/cells.json (every fold and seed). --jobs N trains every fold's
/// tokenizers, then N cells at once, each in its own process (the same command with
/// --cell NAME; its errors in OUT/jobs/NAME.log).
///
/// Examples:
///   narrated train segmenter-ablation --data shards/ --folds P01,P02,P03 --seeds 0,1,2 --out runs/abl
///   narrated train segmenter-ablation --data shards/ --folds P01,P02 --rows full,baseline --quick --out runs/q
///   narrated train segmenter-ablation --data shards/ --folds P03 --jobs 2 --threads 1 --out runs/abl
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct SegmenterAblationArgs {
    #[command(flatten)]
    grid: GridArgs,
    /// Rows that train: full, raw-tokens, no-augment, baseline (comma-separated).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "full,raw-tokens,no-augment,baseline"
    )]
    rows: Vec<String>,
    #[command(flatten)]
    settings: SegmenterSettings,
    #[command(flatten)]
    device: DeviceArgs,
}

impl SegmenterAblationArgs {
    pub fn run(&self, quiet: bool, out: &Output) -> anyhow::Result<ExitCode> {
        let quick = self.settings.quick();
        let segmenter = self.settings.config();
        // The baseline stops under the full row's rule, so neither is compared
        // under-trained.
        let mut baseline = SlidingWindowConfig {
            patience: segmenter.patience,
            patience_steps: segmenter.patience_steps,
            ..SlidingWindowConfig::default()
        };
        if quick {
            baseline.max_epochs = baseline.max_epochs.min(10);
        }
        let ablation = Ablation {
            grid: self.grid.grid(quick, self.device.choice()?),
            rows: self
                .rows
                .iter()
                .map(|r| r.parse::<Trained>())
                .collect::<Result<_, _>>()?,
            segmenter,
            baseline,
        };
        self.grid.run_ablation(
            &ablation.grid,
            &ablation.rows,
            quiet,
            out,
            |bars| run(&ablation, bars),
            markdown,
        )
    }
}
