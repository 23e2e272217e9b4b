//! What every ablation over XS folds and seeds is asked (`train segmenter-ablation`,
//! `train narrator-ablation`).

use crate::commands::defaults::{help, set};
use crate::output::Output;
use crate::progress::Bars;
use clap::Args;
use narrated_dataset::Progress;
use narrated_model::grid::{Grid, GridRow};
use narrated_model::nn::DeviceChoice;
use narrated_model::tokenizer::TokenizerConfig;
use std::path::PathBuf;
use std::process::ExitCode;

/// The export, the folds, the seeds, the output folder, the fold tokenizers' length, and
/// how many cells train at once.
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
    /// Cells trained at once, each in its own process (on --threads, or cores / N
    /// threads); every fold's tokenizer trains first, in this one. Its cells are those of
    /// the sequential grid, byte for byte.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
    pub jobs: u16,
    /// Train only this cell (its folder in OUT, e.g. mean-P03-s0) and write no table:
    /// what --jobs runs in each process.
    #[arg(long, conflicts_with = "jobs")]
    pub cell: Option<String>,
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
            only: self.cell.clone(),
        }
    }

    /// Runs an ablation whose grid is `grid` and rows `rows`: with `--jobs N` (N > 1)
    /// every fold's tokens, then the pending cells N at a time in child processes
    /// (`OUT/jobs/<cell>.log`); then `run`, the grid's own pass, which trains what is left
    /// and reads every finished cell back. Prints the table (`markdown` of the cells),
    /// or with `--cell` only that the cell is trained.
    pub fn run_ablation<R: GridRow, C>(
        &self,
        grid: &Grid,
        rows: &[R],
        quiet: bool,
        out: &Output,
        run: impl FnOnce(&dyn Progress) -> narrated_model::Result<Vec<C>>,
        markdown: impl FnOnce(&[C]) -> String,
    ) -> anyhow::Result<ExitCode> {
        let bars = Bars::new(quiet);
        if self.jobs > 1 {
            grid.prepare(rows, &bars)?;
            crate::commands::jobs::in_processes(
                grid.pending(rows),
                &self.out.join("jobs"),
                usize::from(self.jobs),
                "ablation cells",
                &bars,
            )?;
        }
        let cells = run(&bars)?;
        if let Some(cell) = &self.cell {
            out.heading(&format!("{}: trained", self.out.join(cell).display()))?;
            return Ok(ExitCode::SUCCESS);
        }
        out.heading(&format!(
            "{}: {} cells (table.md, table.csv, cells.csv)",
            self.out.display(),
            cells.len()
        ))?;
        for line in markdown(&cells).lines() {
            out.line(line)?;
        }
        Ok(ExitCode::SUCCESS)
    }
}
