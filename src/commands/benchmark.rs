//! `narrated benchmark`.

use crate::commands::defaults::{help, set};
use crate::commands::model_data::DeviceArgs;
use crate::output::Output;
use crate::progress::Bars;
use clap::{Args, Subcommand};
use narrated_model::baselines::closed_set::ClosedSetConfig;
use narrated_model::benchmark::{Benchmark, Model, Protocol, compare, jobs, run};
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
/// the command for each one missing. --stage2 DIR adds a finished `narrated train
/// segmenter-ablation` folder's rows to the localization table (with how the full stage 2
/// compares with the best closed-set timeline), --tokenizers DIR (repeatable) finished
/// `narrated train tokenizer-ablation` folders as the tokenizer-diagnostics table; only
/// their cells on --folds count, each checked to be trained on this export.
///
/// Examples:
///   narrated benchmark --data shards/ --folds P01,P02,P03 --out bench/
///   narrated benchmark --data shards/ --folds P03 --models tinyhar,actnarrator --narrators runs/ --out bench/
///   narrated benchmark --data shards/ --folds P01,P02,P03 --seeds 0,1,2 --finished-only --out bench/
///   narrated benchmark compare bench-a/ bench-b/
#[derive(Debug, Args)]
#[command(
    verbatim_doc_comment,
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true
)]
pub struct BenchmarkArgs {
    #[command(subcommand)]
    compare: Option<Compare>,
    /// An export (or release shards) with expert intervals.
    #[arg(long, value_name = "SHARDS", required = true)]
    data: Option<PathBuf>,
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
    #[arg(long, required = true)]
    out: Option<PathBuf>,
    /// ActNarrator's finished runs: DIR/<protocol>-<fold> (e.g. runs/xs-P03) per cell.
    #[arg(long, value_name = "DIR")]
    narrators: Option<PathBuf>,
    /// A finished stage-2 ablation folder (`narrated train segmenter-ablation --out DIR`).
    #[arg(long, value_name = "DIR")]
    stage2: Option<PathBuf>,
    /// A finished tokenizer ablation folder (`narrated train tokenizer-ablation --out
    /// DIR`); repeat for several.
    #[arg(long, value_name = "DIR")]
    tokenizers: Vec<PathBuf>,
    /// Cells trained at once, each in its own process with its share of the cores
    /// (a cell's figures do not depend on it: each is trained as the sequential grid
    /// trains it, on `--threads` or cores / N threads).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
    jobs: u16,
    /// Train nothing: read the finished cells and write the report from them, naming the
    /// grid's unfinished cells (for a grid still training, or one whose models ran over
    /// different seeds, each by its own command into this folder).
    #[arg(long, conflicts_with_all = ["jobs", "cell"])]
    finished_only: bool,
    /// Train only this cell (`cells/<name>`) and write no report: what --jobs runs.
    #[arg(long, hide = true, value_name = "CELL")]
    cell: Option<String>,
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

#[derive(Debug, Subcommand)]
enum Compare {
    /// Print the difference of two benchmark folders (B − A), cell by cell and per model
    /// row, with percentile-bootstrap confidence intervals.
    ///
    /// Cells match by protocol, fold, model, window and seed; both folders must be on
    /// one export. A cell's interval resamples each side's test intervals (from its
    /// confusion.csv, checked against its report.json); a row's resamples its matched
    /// cells, paired.
    Compare(CompareArgs),
}

#[derive(Debug, Args)]
struct CompareArgs {
    /// The first benchmark folder (A).
    a: PathBuf,
    /// The second (B): differences are B − A.
    b: PathBuf,
    /// The figure: macro-f1 (per interval, classes present) or accuracy.
    #[arg(long, default_value = "macro-f1")]
    metric: String,
    /// Bootstrap resamples.
    #[arg(long, default_value_t = 1000)]
    resamples: usize,
    /// Confidence level.
    #[arg(long, default_value_t = 0.95)]
    level: f64,
    /// Bootstrap seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Also write the comparison as JSON.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
}

impl CompareArgs {
    fn run(&self, out: &Output) -> anyhow::Result<ExitCode> {
        let opts = compare::CompareOptions {
            metric: self.metric.parse()?,
            resamples: self.resamples,
            level: self.level,
            seed: self.seed,
        };
        let c = compare::compare(&self.a, &self.b, &opts)?;
        if c.cells.is_empty() {
            anyhow::bail!(
                "{} and {} have no cell in common",
                self.a.display(),
                self.b.display()
            );
        }
        if let Some(path) = &self.json {
            narrated_dataset::write_atomic(path, &serde_json::to_vec_pretty(&c)?)?;
        }
        for line in compare::markdown(&c, self.level).lines() {
            out.line(line)?;
        }
        Ok(ExitCode::SUCCESS)
    }
}

impl BenchmarkArgs {
    pub fn run(&self, quiet: bool, out: &Output) -> anyhow::Result<ExitCode> {
        if let Some(Compare::Compare(args)) = &self.compare {
            return args.run(out);
        }
        // Required by clap unless a subcommand is given.
        let (Some(data), Some(out_dir)) = (&self.data, &self.out) else {
            anyhow::bail!("--data and --out are required");
        };
        let mut closed_set = ClosedSetConfig::default();
        if self.quick {
            closed_set.max_epochs = 3;
            closed_set.patience = 3;
        }
        set(&mut closed_set.max_epochs, self.epochs);
        let protocols = parse::<Protocol>(&self.protocol)?;
        let models = parse::<Model>(&self.models)?;
        let b = Benchmark {
            shards: data.clone(),
            protocols,
            models,
            windows: self.windows.clone(),
            folds: self.folds.clone(),
            seeds: self.seeds.clone(),
            closed_set,
            out: out_dir.clone(),
            narrators: self.narrators.clone(),
            stage2: self.stage2.clone(),
            tokenizers: self.tokenizers.clone(),
            device: self.device.choice()?,
            finished_only: self.finished_only,
            command: std::env::args().collect::<Vec<_>>().join(" "),
        };
        if let Some(name) = &self.cell {
            jobs::train_one(&b, name, &narrated_dataset::NoProgress)?;
            return Ok(ExitCode::SUCCESS);
        }
        let (grid, cell) = Bars::pair(quiet);
        if self.jobs > 1 {
            crate::commands::jobs::in_processes(
                jobs::pending(&b),
                &out_dir.join("jobs"),
                usize::from(self.jobs),
                "benchmark cells",
                &grid,
            )?;
        }
        let results = run(&b, &grid, &cell)?;
        let unfinished = if results.unfinished.is_empty() {
            String::new()
        } else {
            format!(" ({} unfinished, left out)", results.unfinished.len())
        };
        out.heading(&format!(
            "{}: {} cells{unfinished}, {} missing-sensor rows, {} ActNarrator runs, {} stage-2 \
             cells, {} tokenizer rows; report.md, results.csv, timings.csv",
            out_dir.display(),
            results.cells.len(),
            results.missing.len(),
            results.actnarrator.len(),
            results.stage2.len(),
            results.tokenizers.len()
        ))?;
        let report = fs_err::read_to_string(out_dir.join("report.md"))?;
        for line in report
            .lines()
            .take_while(|l| !l.starts_with("## Provenance"))
        {
            out.line(line)?;
        }
        Ok(ExitCode::SUCCESS)
    }
}
