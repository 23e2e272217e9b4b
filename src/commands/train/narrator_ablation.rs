//! `narrated train narrator-ablation`.

use super::grid::GridArgs;
use super::narrator::{NarratorModels, NarratorSettings};
use crate::commands::model_data::DeviceArgs;
use crate::output::Output;
use clap::Args;
use narrated_model::narrator::ablation::{Ablation, Row, markdown, run};
use narrated_model::segmenter::config::SegmenterTrainConfig;
use std::process::ExitCode;

/// Run stage 3's ablation over XS folds and seeds and write its tables (paper Tables
/// 4–5's rows: Raw + Q-Former, Spectral + mean pooling, Spectral + attention, Spectral +
/// Q-Former, ActNarrator).
///
/// Per fold it trains a Spectral (and, for the raw row, a Raw) tokenizer on the fold's
/// training part and tokenizes the export; per seed, one `train narrator` run per row,
/// in the settings given here: the bridge rows (mean, attention) change the Q-Former's
/// form only, the full row adds stage 2 trained jointly from fresh weights. Every cell is
/// a run folder in OUT that resumes where it stopped; a finished one is read back after
/// checking its settings and data, and a tokens folder put in OUT as
/// tokens-spectral-<FOLD> beforehand is used as it is. Writes OUT/table.md and
/// OUT/table.csv (test mean ± std over folds × seeds: captioning and retrieval of every
/// row, localization of the full row) and OUT/cells.csv and OUT/cells.json.
///
/// Each row is a whole narrator training (about 5 min an epoch of the default on 2
/// cores): the default grid is hours a fold; --quick runs the pipeline in minutes.
/// --jobs N trains every fold's tokenizer, then N cells at once, each in its own process
/// (the same command with --cell NAME; its errors in OUT/jobs/NAME.log).
///
/// Examples:
///   narrated train narrator-ablation --data shards/ --folds P01,P02,P03 --seeds 0,1,2 --out runs/nabl
///   narrated train narrator-ablation --data shards/ --folds P03 --jobs 2 --threads 1 --out runs/nabl
///   narrated train narrator-ablation --data shards/ --folds P03 --rows mean,qformer --quick --out runs/q
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct NarratorAblationArgs {
    #[command(flatten)]
    grid: GridArgs,
    /// Rows: raw, mean, attention, qformer, full (comma-separated).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "raw,mean,attention,qformer,full"
    )]
    rows: Vec<String>,
    /// Body positions to use, comma-separated (default: every position the tokens have).
    #[arg(long, value_delimiter = ',')]
    positions: Option<Vec<String>>,
    #[command(flatten)]
    models: NarratorModels,
    #[command(flatten)]
    settings: NarratorSettings,
    #[command(flatten)]
    device: DeviceArgs,
}

impl NarratorAblationArgs {
    pub fn run(&self, quiet: bool, out: &Output) -> anyhow::Result<ExitCode> {
        let quick = self.settings.quick;
        let segmenter = SegmenterTrainConfig::default();
        let ablation = Ablation {
            grid: self.grid.grid(quick, self.device.choice()?),
            rows: self
                .rows
                .iter()
                .map(|r| r.parse::<Row>())
                .collect::<Result<_, _>>()?,
            narrator: self.settings.config(),
            segmenter: if quick { segmenter.quick() } else { segmenter },
            positions: self
                .positions
                .as_ref()
                .map(|p| crate::commands::segment::positions(p))
                .transpose()?,
            lm: self.models.lm()?,
            text_model: self.models.text_model()?,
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
