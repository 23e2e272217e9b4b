//! `narrated benchmark`.

use crate::commands::defaults::{help, set};
use crate::commands::model_data::DeviceArgs;
use crate::output::Output;
use crate::progress::Bars;
use clap::Args;
use narrated_model::baselines::closed_set::ClosedSetConfig;
use narrated_model::benchmark::{Benchmark, Model, Protocol, run};
use std::path::PathBuf;
use std::process::ExitCode;

/// Run the paper's closed-set comparison over folds and write its tables.
///
/// Every (protocol, fold, model, window, seed) is a cell: a closed-set network trained on
/// the fold's training windows (Adam 1e-3, weight decay 1e-4, batch 64, early stopping
/// on validation Macro-F1 with patience 10) and scored on its test part per window and
/// per expert interval (majority vote). Cells live in OUT/cells/; a finished cell is read
/// back, a killed one resumes, so rerunning the same command finishes the grid and
/// rewrites the same report. OUT/report.md holds the tables (mean ± std over folds and
/// seeds), results.csv/json every cell, timings.csv the time per cell.
///
/// ActNarrator's rows come from finished `narrated train narrator --joint` runs that the
/// benchmark reads, not trains: --narrators DIR holds one per cell as DIR/<protocol>-<fold>
/// (each checked: its split must be the cell's, its export this one). The report names
/// the command for each one missing.
///
/// Examples:
///   narrated benchmark --data shards/ --folds P01,P02,P03 --out bench/
///   narrated benchmark --data shards/ --folds P03 --models tinyhar,actnarrator --narrators runs/ --out bench/
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct BenchmarkArgs {
    /// An export (or release shards) with expert intervals.
    #[arg(long, value_name = "SHARDS")]
    data: PathBuf,
    /// Protocols: xs, xsp, missing (XS with the paper's seven sensor subsets), held_out
    /// (XS with walk, sit, jump held out of training: ActNarrator's rows only, the
    /// closed-set ones are N/A).
    #[arg(long, value_delimiter = ',', default_value = "xs")]
    protocol: Vec<String>,
    /// Models: deepconvlstm, tinyhar, actnarrator.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "deepconvlstm,tinyhar,actnarrator"
    )]
    models: Vec<String>,
    /// Window lengths of the closed-set models, s (50 % overlap).
    #[arg(long, value_delimiter = ',', default_value = "1,2,5")]
    windows: Vec<f64>,
    /// Folds: held-out participant ids or fold names.
    #[arg(long, value_delimiter = ',', required = true)]
    folds: Vec<String>,
    /// Seeds.
    #[arg(long, value_delimiter = ',', default_value = "0")]
    seeds: Vec<u64>,
    /// Benchmark folder.
    #[arg(long)]
    out: PathBuf,
    /// ActNarrator's finished runs: DIR/<protocol>-<fold> (e.g. runs/xs-P03) per cell.
    #[arg(long, value_name = "DIR")]
    narrators: Option<PathBuf>,
    /// Few epochs (3, patience 3): for tests and the demo, not for figures.
    #[arg(long)]
    quick: bool,
    #[arg(long, help = help("Epoch limit per cell.", ClosedSetConfig::default().max_epochs))]
    epochs: Option<usize>,
    #[command(flatten)]
    device: DeviceArgs,
}

fn parse<T: std::str::FromStr<Err = narrated_model::Error>>(
    v: &[String],
) -> anyhow::Result<Vec<T>> {
    Ok(v.iter().map(|s| s.parse()).collect::<Result<Vec<T>, _>>()?)
}

impl BenchmarkArgs {
    pub fn run(&self, quiet: bool, out: &Output) -> anyhow::Result<ExitCode> {
        let mut closed_set = ClosedSetConfig::default();
        if self.quick {
            closed_set.max_epochs = 3;
            closed_set.patience = 3;
        }
        set(&mut closed_set.max_epochs, self.epochs);
        let protocols = parse::<Protocol>(&self.protocol)?;
        let models = parse::<Model>(&self.models)?;
        let b = Benchmark {
            shards: self.data.clone(),
            protocols,
            models,
            windows: self.windows.clone(),
            folds: self.folds.clone(),
            seeds: self.seeds.clone(),
            closed_set,
            out: self.out.clone(),
            narrators: self.narrators.clone(),
            device: self.device.choice()?,
            command: std::env::args().collect::<Vec<_>>().join(" "),
        };
        let (grid, cell) = Bars::pair(quiet);
        let results = run(&b, &grid, &cell)?;
        out.heading(&format!(
            "{}: {} cells, {} missing-sensor rows, {} ActNarrator runs; report.md, results.csv, \
             timings.csv",
            self.out.display(),
            results.cells.len(),
            results.missing.len(),
            results.actnarrator.len()
        ))?;
        let report = fs_err::read_to_string(self.out.join("report.md"))?;
        for line in report
            .lines()
            .take_while(|l| !l.starts_with("## Provenance"))
        {
            out.line(line)?;
        }
        Ok(ExitCode::SUCCESS)
    }
}
