//! `narrated benchmark`: the paper's closed-set comparison as one resumable grid of
//! (protocol, fold, model, window, seed) cells over one export, written as the paper's
//! tables.
//!
//! Every cell is a closed-set run folder ([`crate::baselines::closed_set`]) under
//! `BENCH/cells/`; a cell whose `report.json` exists is read back, never recomputed, and a
//! cell killed mid-training resumes from its last epoch — with the per-epoch seeding of
//! the run, in the same bytes, so a killed benchmark's report equals an uninterrupted
//! one's. `report.md`, `results.csv` and `results.json` hold only what the cells
//! computed; wall-clock times (which differ between runs) go to `timings.csv` alone.
//!
//! ActNarrator's rows come from finished narrator runs, one per (protocol, fold), that
//! the benchmark reads but does not train ([`actnarrator`]); where one is missing, the
//! tables say so instead of printing a number, and the report gives the command. Stage
//! 2's ablation rows ([`stage2`]) and the tokenizer diagnostics ([`tokenizers`]) are read
//! the same way from finished ablation folders, each run checked to be on this export.

pub mod actnarrator;
pub mod compare;
pub mod figures;
pub mod jobs;
pub mod missing;
mod narrator_tables;
mod per_class;
mod report;
pub mod stage2;
pub mod tokenizers;

pub use report::{ActNarratorRows, markdown, results_csv};

use crate::baselines::closed_set::timing::Timing;
use crate::baselines::closed_set::train::{check_window, train_on};
use crate::baselines::closed_set::windows::Streams;
use crate::baselines::closed_set::{Arch, ClosedSetConfig, ClosedSetOptions, ClosedSetReport};
use crate::nn::DeviceChoice;
use crate::nn::checkpoint::{load_json, save_json};
use crate::split::SplitSpec;
use crate::{Error, Result};
use narrated_dataset::Progress;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::time::Instant;

/// A protocol of the grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Protocol {
    /// Leave one subject out.
    Xs,
    /// Leave one subject and one position group out.
    Xsp,
    /// XS with only a subset of positions: trained on all and tested on the subset, or
    /// trained on the subset (the paper's seven subsets).
    Missing,
    /// XS with classes held out of training and validation (the paper's walk, sit,
    /// jump). Only ActNarrator has rows: a closed-set classifier has no output for a
    /// class it never saw (N/A, as in the paper), so the grid trains no cell for it.
    HeldOut,
}

impl Protocol {
    /// Its name on the command line.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Xs => "xs",
            Self::Xsp => "xsp",
            Self::Missing => "missing",
            Self::HeldOut => "held_out",
        }
    }

    /// The split its cells train on.
    #[must_use]
    pub fn split(self, fold: &str) -> SplitSpec {
        let fold = fold.to_owned();
        match self {
            Self::Xs | Self::Missing | Self::HeldOut => SplitSpec::Xs { fold },
            Self::Xsp => SplitSpec::Xsp { fold },
        }
    }
}

impl FromStr for Protocol {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        match s {
            "xs" => Ok(Self::Xs),
            "xsp" => Ok(Self::Xsp),
            "missing" => Ok(Self::Missing),
            "held_out" | "held-out" => Ok(Self::HeldOut),
            _ => Err(Error::Invalid(format!(
                "protocol `{s}`: expected xs, xsp, missing or held_out"
            ))),
        }
    }
}

/// A model of the grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Model {
    /// A closed-set baseline.
    ClosedSet(Arch),
    /// ActNarrator (stage 3's caption → class mapping).
    ActNarrator,
}

impl FromStr for Model {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        if s == "actnarrator" {
            return Ok(Self::ActNarrator);
        }
        s.parse::<Arch>().map(Self::ClosedSet).map_err(|_| {
            Error::Invalid(format!(
                "model `{s}`: expected deepconvlstm, tinyhar or actnarrator"
            ))
        })
    }
}

/// What to run.
#[derive(Clone, Debug)]
pub struct Benchmark {
    /// The export (shards with expert intervals).
    pub shards: PathBuf,
    /// Protocols.
    pub protocols: Vec<Protocol>,
    /// Models.
    pub models: Vec<Model>,
    /// Window lengths of the closed-set models, s.
    pub windows: Vec<f64>,
    /// Folds: held-out participant ids (or fold names).
    pub folds: Vec<String>,
    /// Seeds.
    pub seeds: Vec<u64>,
    /// Settings of every closed-set cell (its network, window and seed are the cell's).
    pub closed_set: ClosedSetConfig,
    /// Output folder.
    pub out: PathBuf,
    /// Where ActNarrator's finished runs are (`<protocol>-<fold>/` under it).
    pub narrators: Option<PathBuf>,
    /// A finished stage-2 ablation (`narrated train segmenter-ablation --out DIR`).
    pub stage2: Option<PathBuf>,
    /// Finished tokenizer ablations (`narrated train tokenizer-ablation --out DIR`).
    pub tokenizers: Vec<PathBuf>,
    /// Device.
    pub device: DeviceChoice,
    /// Read the finished cells only: train none, and name the grid's unfinished ones in
    /// the report. For the report of a grid still training elsewhere, or of one whose
    /// models were run over different seeds (each its own command into one folder).
    pub finished_only: bool,
    /// The command line, for the report's provenance.
    pub command: String,
}

/// One finished closed-set cell.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// Protocol.
    pub protocol: Protocol,
    /// Fold (held-out participant as given).
    pub fold: String,
    /// Network.
    pub arch: Arch,
    /// Window, s.
    pub window_s: f64,
    /// Seed.
    pub seed: u64,
    /// The run's report.
    pub report: ClosedSetReport,
    /// The run folder, relative to the benchmark folder.
    pub run: PathBuf,
}

/// A cell's coordinates: protocol, fold, network, window, seed.
type Key = (Protocol, String, Arch, f64, u64);

/// The grid's closed-set cells, in table order. The missing-sensor protocol's models
/// trained on all positions are the XS cells, so it adds those when XS is not asked.
fn grid(b: &Benchmark) -> Vec<Key> {
    let mut protocols: Vec<Protocol> = b
        .protocols
        .iter()
        .copied()
        .filter(|p| !matches!(p, Protocol::Missing | Protocol::HeldOut))
        .collect();
    if b.protocols.contains(&Protocol::Missing) && !protocols.contains(&Protocol::Xs) {
        protocols.insert(0, Protocol::Xs);
    }
    let mut out = Vec::new();
    for p in protocols {
        for fold in &b.folds {
            for m in &b.models {
                let Model::ClosedSet(arch) = *m else { continue };
                for &w in &b.windows {
                    for &seed in &b.seeds {
                        out.push((p, fold.clone(), arch, w, seed));
                    }
                }
            }
        }
    }
    out
}

/// Whether the cell in folder `rel` of benchmark folder `out` has finished: its
/// `report.json` exists (read back, never recomputed).
fn is_finished(out: &Path, rel: &Path) -> bool {
    out.join(rel).join("report.json").exists()
}

fn cell_dir(key: &Key, subset: Option<&str>) -> PathBuf {
    let (p, fold, arch, w, seed) = key;
    let protocol = subset.map_or_else(|| p.name().to_owned(), |s| format!("missing-{s}"));
    PathBuf::from("cells").join(format!("{protocol}-{fold}-{}-w{w}-s{seed}", arch.name()))
}

/// What every cell needs: the settings, each window length's streams (read once), the
/// export's digest, the wall-time log.
struct Runner<'a> {
    b: &'a Benchmark,
    streams: BTreeMap<String, Streams>,
    digest: String,
    timings: String,
    cell: &'a dyn Progress,
}

impl<'a> Runner<'a> {
    /// A runner on `b`'s export (its `index.json` hashed once) with no streams loaded.
    fn new(b: &'a Benchmark, cell: &'a dyn Progress) -> Result<Self> {
        Ok(Runner {
            b,
            streams: BTreeMap::new(),
            digest: crate::nn::inputs::export_digest(&b.shards)?,
            timings: String::new(),
            cell,
        })
    }

    fn streams(&self, w: f64) -> Result<&Streams> {
        self.streams
            .get(&w.to_string())
            .ok_or_else(|| Error::Invalid(format!("no streams for {w} s windows")))
    }

    fn options(&self, key: &Key, dir: &Path) -> ClosedSetOptions {
        let (p, fold, arch, w, seed) = key;
        ClosedSetOptions {
            config: ClosedSetConfig {
                arch: *arch,
                window_s: *w,
                seed: *seed,
                ..self.b.closed_set.clone()
            },
            shards: self.b.shards.clone(),
            split: p.split(fold),
            resume: dir.join("train_state.json").exists(),
            out: dir.to_owned(),
            device: self.b.device,
        }
    }

    /// Reads back or trains one cell (on `streams`: the window's, or a subset's).
    fn cell(
        &mut self,
        key: &Key,
        subset: Option<(&str, &Streams)>,
    ) -> Result<(ClosedSetReport, PathBuf)> {
        let rel = cell_dir(key, subset.map(|s| s.0));
        let dir = self.b.out.join(&rel);
        let started = Instant::now();
        let finished = is_finished(&self.b.out, &rel);
        let report = if finished {
            load_json(&dir.join("report.json"))?
        } else {
            let opts = self.options(key, &dir);
            let streams = match subset {
                Some((_, st)) => st,
                None => self.streams(key.3)?,
            };
            train_on(streams, &self.digest, &opts, self.cell)?
        };
        // The cell's own wall time, summed over the processes that trained it (this run,
        // earlier ones, `--jobs` children), from its `timing.json`.
        let trained = Timing::read(&dir)
            .map_or_else(String::new, |t| format!("{:.1},{}", t.seconds, t.threads));
        let _ = writeln!(
            self.timings,
            "{},{},{},{},{},{:.1},{},{trained}",
            subset.map_or_else(|| key.0.name().to_owned(), |s| format!("missing-{}", s.0)),
            key.1,
            key.2.name(),
            key.3,
            key.4,
            started.elapsed().as_secs_f64(),
            !finished
        );
        Ok((report, rel))
    }
}

/// Runs (or reads back) every cell and writes `report.md`, `results.csv`,
/// `results.json`, `timings.csv` and `provenance.json` into the benchmark folder;
/// `grid` counts the cells, `cell` follows each cell's training.
pub fn run(b: &Benchmark, grid_bar: &dyn Progress, cell: &dyn Progress) -> Result<Results> {
    if b.protocols.is_empty() || b.folds.is_empty() || b.models.is_empty() || b.seeds.is_empty() {
        return Err(Error::Invalid(
            "the benchmark needs at least one protocol, fold, model and seed".into(),
        ));
    }
    let keys = grid(b);
    if !keys.is_empty() && b.windows.is_empty() {
        return Err(Error::Invalid(
            "the closed-set models need at least one --windows length".into(),
        ));
    }
    if b.finished_only && b.protocols.contains(&Protocol::Missing) {
        // Its subset rows are evaluated on the streams, not read from a cell's report.
        return Err(Error::Invalid(
            "--finished-only reads cells and evaluates none: it cannot give the missing-sensor \
             protocol's rows"
                .into(),
        ));
    }
    // Each window length's streams are read once, and every cell's window checked
    // against its network before anything trains.
    let mut runner = Runner::new(b, cell)?;
    runner.timings.push_str(
        "protocol,fold,model,window_s,seed,seconds,computed,train_seconds,train_threads\n",
    );
    for &w in &b.windows {
        if !b.finished_only && keys.iter().any(|c| c.3 == w) {
            let st = Streams::load(&b.shards, w)?;
            for m in &b.models {
                if let Model::ClosedSet(arch) = *m {
                    check_window(&st, arch)?;
                }
            }
            runner.streams.insert(w.to_string(), st);
        }
    }
    // What the benchmark reads rather than trains is checked before any cell trains.
    let mut results = read_finished(b, &runner.digest)?;
    fs_err::create_dir_all(b.out.join("cells"))?;
    let missing = b.protocols.contains(&Protocol::Missing);
    let per_key = if missing { 1 + missing::SUBSETS } else { 1 };
    let xs_keys = keys.iter().filter(|k| k.0 == Protocol::Xs).count();
    grid_bar.start(
        "benchmark cells",
        Some((keys.len() + if missing { xs_keys * (per_key - 1) } else { 0 }) as u64),
    );
    for key in keys {
        let rel = cell_dir(&key, None);
        if b.finished_only && !is_finished(&b.out, &rel) {
            results.unfinished.push(rel.display().to_string());
            grid_bar.advance(1);
            continue;
        }
        let (report, run) = runner.cell(&key, None)?;
        grid_bar.advance(1);
        let (p, fold, arch, window_s, seed) = key.clone();
        if missing && p == Protocol::Xs {
            results
                .missing
                .extend(missing::rows(&mut runner, &key, &report, grid_bar)?);
        }
        results.cells.push(Cell {
            protocol: p,
            fold,
            arch,
            window_s,
            seed,
            report,
            run,
        });
    }
    grid_bar.finish();
    let timings = std::mem::take(&mut runner.timings);
    write(b, &results, &timings, &runner.digest)?;
    Ok(results)
}

/// The finished runs the benchmark reads: ActNarrator's, a stage-2 ablation's, tokenizer
/// ablations', each checked against the export (`digest`).
fn read_finished(b: &Benchmark, digest: &str) -> Result<Results> {
    let mut results = Results::default();
    if let (true, Some(dir)) = (b.models.contains(&Model::ActNarrator), &b.narrators) {
        let protocols: Vec<Protocol> = b
            .protocols
            .iter()
            .copied()
            .filter(|p| *p != Protocol::Missing)
            .collect();
        results.actnarrator = actnarrator::load(dir, &protocols, &b.folds, digest)?;
    }
    if let Some(dir) = &b.stage2 {
        let (cells, left_out) = stage2::load(dir, &b.folds, digest)?;
        tracing::info!(cells = cells.len(), left_out, "stage-2 ablation read");
        results.stage2 = cells;
    }
    if !b.tokenizers.is_empty() {
        let (rows, left_out) = tokenizers::load(&b.tokenizers, &b.folds, digest)?;
        tracing::info!(rows = rows.len(), left_out, "tokenizer ablations read");
        results.tokenizers = rows;
    }
    Ok(results)
}

/// Everything the grid computed.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Results {
    /// The XS and XSP cells.
    pub cells: Vec<Cell>,
    /// The missing-sensor rows: per XS cell, one per subset.
    pub missing: Vec<missing::MissingRow>,
    /// ActNarrator's finished runs.
    #[serde(default)]
    pub actnarrator: Vec<actnarrator::NarratorCell>,
    /// The stage-2 ablation's cells on the benchmark's folds.
    #[serde(default)]
    pub stage2: Vec<crate::segmenter::ablation::Cell>,
    /// The tokenizer ablations' rows on the benchmark's folds.
    #[serde(default)]
    pub tokenizers: Vec<crate::tokenizer::ablation::Row>,
    /// The grid's cells that `--finished-only` found unfinished (and left out), as their
    /// folders under the benchmark folder.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub unfinished: Vec<String>,
}

/// The commands that train ActNarrator's runs the report lacks.
fn missing_narrators(b: &Benchmark, results: &Results) -> Vec<String> {
    let dir = b
        .narrators
        .clone()
        .unwrap_or_else(|| PathBuf::from("NARRATORS"));
    let mut out = Vec::new();
    for &p in b.protocols.iter().filter(|p| **p != Protocol::Missing) {
        for fold in &b.folds {
            if !results
                .actnarrator
                .iter()
                .any(|c| c.protocol == p && &c.fold == fold)
            {
                out.push(actnarrator::command(&dir, p, fold, &b.shards));
            }
        }
    }
    out
}

/// What produced the figures: enough to rerun any cell.
#[derive(Serialize)]
struct Provenance<'a> {
    command: &'a str,
    version: &'a str,
    shards: &'a Path,
    shards_index_sha256: String,
    closed_set: &'a ClosedSetConfig,
    seeds: &'a [u64],
}

fn write(b: &Benchmark, results: &Results, timings: &str, digest: &str) -> Result<()> {
    let cells = &results.cells;
    let provenance = Provenance {
        command: &b.command,
        version: env!("CARGO_PKG_VERSION"),
        shards: &b.shards,
        shards_index_sha256: digest.to_owned(),
        closed_set: &b.closed_set,
        seeds: &b.seeds,
    };
    let mut tables: Vec<Protocol> = cells
        .iter()
        .map(|c| c.protocol)
        .chain(results.actnarrator.iter().map(|c| c.protocol))
        .collect();
    tables.sort_unstable();
    tables.dedup();
    let missing_runs = missing_narrators(b, results);
    let rows = report::ActNarratorRows {
        cells: &results.actnarrator,
        missing: &missing_runs,
    };
    let mut md = markdown(
        cells,
        &tables,
        b.models.contains(&Model::ActNarrator).then_some(&rows),
        &results.stage2,
        &provenance.shards_index_sha256,
        &b.command,
    );
    let at = md.find("\n## Provenance").unwrap_or(md.len());
    // Each section below goes in at `at`, so before the ones already there: this one last.
    if !results.unfinished.is_empty() {
        md.insert_str(at, &unfinished_markdown(&results.unfinished, cells.len()));
    }
    if !results.tokenizers.is_empty() {
        md.insert_str(
            at,
            &tokenizers::markdown(&results.tokenizers, &b.tokenizers),
        );
    }
    if b.protocols.contains(&Protocol::Missing) {
        md.insert_str(at, &missing::markdown(&results.missing));
    }
    md.insert_str(at, &per_class::markdown(&b.out, cells, &results.stage2)?);
    for &p in &tables {
        if let Some(svg) = figures::folds_svg(cells, &results.actnarrator, p) {
            narrated_dataset::write_atomic(
                b.out.join(format!("folds-{}.svg", p.name())),
                svg.as_bytes(),
            )?;
        }
    }
    narrated_dataset::write_atomic(b.out.join("report.md"), md.as_bytes())?;
    narrated_dataset::write_atomic(b.out.join("results.csv"), results_csv(cells).as_bytes())?;
    save_json(&b.out.join("results.json"), results)?;
    save_json(&b.out.join("provenance.json"), &provenance)?;
    narrated_dataset::write_atomic(b.out.join("timings.csv"), timings.as_bytes())?;
    Ok(())
}

/// The report's list of the cells `--finished-only` left out, so that no table's `n` is
/// read as the whole grid's.
fn unfinished_markdown(unfinished: &[String], finished: usize) -> String {
    let mut s = format!(
        "\n## Unfinished cells\n\n{} of the grid's {} closed-set cells had not finished when \
         this report was written with `--finished-only`, and are in no table above; the same \
         command without `--finished-only` trains them:\n\n",
        unfinished.len(),
        unfinished.len() + finished
    );
    for name in unfinished {
        let _ = writeln!(s, "- `{name}`");
    }
    s
}
