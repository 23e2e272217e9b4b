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
//! ActNarrator's rows need stage 3's joint model (stages 2 and 3 in one run); until it
//! lands the tables say so instead of printing a number.

mod report;

pub use report::{markdown, results_csv};

use crate::baselines::closed_set::train::{check_window, train_on};
use crate::baselines::closed_set::windows::Streams;
use crate::baselines::closed_set::{Arch, ClosedSetConfig, ClosedSetOptions, ClosedSetReport};
use crate::nn::DeviceChoice;
use crate::nn::checkpoint::{load_json, save_json};
use crate::split::SplitSpec;
use crate::{Error, Result};
use narrated_dataset::Progress;
use serde::{Deserialize, Serialize};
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
}

impl Protocol {
    /// Its name on the command line.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Xs => "xs",
            Self::Xsp => "xsp",
        }
    }

    fn split(self, fold: &str) -> SplitSpec {
        let fold = fold.to_owned();
        match self {
            Self::Xs => SplitSpec::Xs { fold },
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
            _ => Err(Error::Invalid(format!(
                "protocol `{s}`: expected xs or xsp (missing-sensor and held-out classes are not in the grid yet)"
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
    /// Device.
    pub device: DeviceChoice,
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

/// The grid's closed-set cells, in table order.
fn grid(b: &Benchmark) -> Vec<(Protocol, String, Arch, f64, u64)> {
    let mut out = Vec::new();
    for &p in &b.protocols {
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

fn cell_dir(p: Protocol, fold: &str, arch: Arch, w: f64, seed: u64) -> PathBuf {
    PathBuf::from("cells").join(format!("{}-{fold}-{}-w{w}-s{seed}", p.name(), arch.name()))
}

/// Runs (or reads back) every cell and writes `report.md`, `results.csv`,
/// `results.json`, `timings.csv` and `provenance.json` into the benchmark folder;
/// `grid` counts the cells, `cell` follows each cell's training.
pub fn run(b: &Benchmark, grid_bar: &dyn Progress, cell: &dyn Progress) -> Result<Vec<Cell>> {
    if b.protocols.is_empty() || b.folds.is_empty() || b.models.is_empty() || b.seeds.is_empty() {
        return Err(Error::Invalid(
            "the benchmark needs at least one protocol, fold, model and seed".into(),
        ));
    }
    let cells_wanted = grid(b);
    if !cells_wanted.is_empty() && b.windows.is_empty() {
        return Err(Error::Invalid(
            "the closed-set models need at least one --windows length".into(),
        ));
    }
    // Each window length's streams are read once, and every cell's window checked
    // against its network before anything trains.
    let digest = narrated_release::sha256_hex(&fs_err::read(b.shards.join("index.json"))?);
    let mut streams = std::collections::BTreeMap::new();
    for (i, &w) in b.windows.iter().enumerate() {
        if cells_wanted.iter().any(|c| c.3 == w) {
            let st = Streams::load(&b.shards, w)?;
            for m in &b.models {
                if let Model::ClosedSet(arch) = *m {
                    check_window(&st, arch)?;
                }
            }
            streams.insert(i, st);
        }
    }
    fs_err::create_dir_all(b.out.join("cells"))?;
    grid_bar.start("benchmark cells", Some(cells_wanted.len() as u64));
    let mut cells = Vec::with_capacity(cells_wanted.len());
    let mut timings = String::from("protocol,fold,model,window_s,seed,seconds,computed\n");
    for (p, fold, arch, w, seed) in cells_wanted {
        let rel = cell_dir(p, &fold, arch, w, seed);
        let dir = b.out.join(&rel);
        let started = Instant::now();
        let finished = dir.join("report.json").exists();
        let report: ClosedSetReport = if finished {
            load_json(&dir.join("report.json"))?
        } else {
            let opts = ClosedSetOptions {
                config: ClosedSetConfig {
                    arch,
                    window_s: w,
                    seed,
                    ..b.closed_set.clone()
                },
                shards: b.shards.clone(),
                split: p.split(&fold),
                resume: dir.join("train_state.json").exists(),
                out: dir.clone(),
                device: b.device,
            };
            let st = b
                .windows
                .iter()
                .position(|&x| x == w)
                .and_then(|i| streams.get(&i))
                .ok_or_else(|| Error::Invalid(format!("no streams for {w} s windows")))?;
            train_on(st, &digest, &opts, cell)?
        };
        let _ = writeln!(
            timings,
            "{},{fold},{},{w},{seed},{:.1},{}",
            p.name(),
            arch.name(),
            started.elapsed().as_secs_f64(),
            !finished
        );
        cells.push(Cell {
            protocol: p,
            fold,
            arch,
            window_s: w,
            seed,
            report,
            run: rel,
        });
        grid_bar.advance(1);
    }
    grid_bar.finish();
    write(b, &cells, &timings, &digest)?;
    Ok(cells)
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

fn write(b: &Benchmark, cells: &[Cell], timings: &str, digest: &str) -> Result<()> {
    let provenance = Provenance {
        command: &b.command,
        version: env!("CARGO_PKG_VERSION"),
        shards: &b.shards,
        shards_index_sha256: digest.to_owned(),
        closed_set: &b.closed_set,
        seeds: &b.seeds,
    };
    let actnarrator = b.models.contains(&Model::ActNarrator);
    let md = markdown(
        cells,
        &b.protocols,
        actnarrator,
        &provenance.shards_index_sha256,
        &b.command,
    );
    narrated_dataset::write_atomic(b.out.join("report.md"), md.as_bytes())?;
    narrated_dataset::write_atomic(b.out.join("results.csv"), results_csv(cells).as_bytes())?;
    save_json(&b.out.join("results.json"), &cells)?;
    save_json(&b.out.join("provenance.json"), &provenance)?;
    narrated_dataset::write_atomic(b.out.join("timings.csv"), timings.as_bytes())?;
    Ok(())
}
