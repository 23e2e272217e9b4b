//! `narrated ingest`: raw session folders → synchronized session stores.

use crate::output::Output;
use clap::Args;
use narrated_ingest::{IngestOptions, ingest};
use std::path::PathBuf;
use std::process::ExitCode;

/// Ingest raw recording sessions into synchronized session stores.
///
/// Reads each folder's sensor map (sensors.toml or .csv), session.toml and Movella DOT
/// exports (imu/*.csv); finds the sync jumps in every IMU; fits each clock's offset and
/// drift; resamples everything onto one 30 Hz grid (gaps longer than --max-gap stay
/// masked); writes STORE/<session>/ with imu.arrow, sync.json and report/ (quality.json,
/// summary.txt, availability.svg). Sessions are processed in parallel; a failing session
/// is reported and the others go on (exit code 1 if any failed).
///
/// Examples:
///   narrated ingest raw/P01_s1 --out store/
///   narrated ingest raw/* --out store/ --max-gap 0.2
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct IngestArgs {
    /// Raw session folders.
    #[arg(required = true)]
    raw: Vec<PathBuf>,
    /// The session store (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// Longest gap that is interpolated across, seconds.
    #[arg(long, default_value_t = 0.1)]
    max_gap: f64,
    /// Sessions ingested at once (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
}

/// One session's result.
type Outcome = Result<(PathBuf, narrated_ingest::IngestReport), narrated_ingest::Error>;

impl IngestArgs {
    pub fn run(&self, out: &Output) -> anyhow::Result<ExitCode> {
        let opts = IngestOptions {
            max_gap_s: self.max_gap,
        };
        let jobs = self
            .jobs
            .unwrap_or_else(|| {
                std::thread::available_parallelism().map_or(1, std::num::NonZero::get)
            })
            .max(1);
        let next = std::sync::atomic::AtomicUsize::new(0);
        let results: Vec<(usize, Outcome)> = std::thread::scope(|scope| {
            let workers: Vec<_> = (0..jobs.min(self.raw.len()))
                .map(|_| {
                    scope.spawn(|| {
                        let mut done = Vec::new();
                        loop {
                            let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                            let Some(raw) = self.raw.get(i) else { break };
                            done.push((i, ingest(raw, &self.out, &opts)));
                        }
                        done
                    })
                })
                .collect();
            workers
                .into_iter()
                .flat_map(|w| w.join().unwrap_or_default())
                .collect()
        });
        let mut results = results;
        results.sort_by_key(|(i, _)| *i);
        let mut failed = 0;
        for (i, r) in results {
            match r {
                Ok((dir, report)) => {
                    out.line(&report.summary())?;
                    for w in &report.warnings {
                        tracing::info!(
                            "{}{}: {}",
                            w.file,
                            w.line.map(|l| format!(":{l}")).unwrap_or_default(),
                            w.message
                        );
                    }
                    out.line(&format!("  → {}", dir.display()))?;
                }
                Err(e) => {
                    failed += 1;
                    eprintln!("error: {}: {e}", self.raw[i].display());
                }
            }
        }
        Ok(if failed == 0 {
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        })
    }
}
