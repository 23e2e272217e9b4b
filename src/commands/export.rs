//! `narrated export`: session stores → Arrow IPC shards with an index.

use crate::output::Output;
use crate::settings::Settings;
use clap::Args;
use narrated_annotate::{Severity, validate};
use narrated_dataset::{Interval, Timestamp};
use narrated_release::export::{ExportOptions, collect_sessions, export};
use std::path::PathBuf;
use std::process::ExitCode;

/// Export session stores to size-bounded Arrow IPC shards with an index.json.
///
/// Each shard holds whole sessions (in id order) as five tables — sessions, imu (one wide
/// fixed schema over all 15 positions: a 20 s window is one row slice), intervals (with
/// class ids of the taxonomy in force), transcript, weak_labels — readable by pyarrow,
/// polars, DuckDB and Hugging Face datasets. index.json lists shards, sessions, row counts
/// and sha256. Same stores, same bytes. Sessions whose annotations fail validation are
/// refused unless --allow-invalid (which is recorded in the index).
///
/// Examples:
///   narrated export store/ --out shards/
///   narrated export store/P01_s1 store/P02_s1 --out shards/ --max-shard-mb 64
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct ExportArgs {
    /// Session directories or stores holding them.
    #[arg(required = true)]
    stores: Vec<PathBuf>,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Largest shard in MiB (a larger single session gets a shard of its own).
    #[arg(long, default_value_t = 128)]
    max_shard_mb: u64,
    /// Export sessions whose annotations have validation errors (recorded in index.json).
    #[arg(long)]
    allow_invalid: bool,
    /// Taxonomy file (default: settings, else the bundled default).
    #[arg(long, value_name = "FILE")]
    taxonomy: Option<PathBuf>,
}

impl ExportArgs {
    pub fn run(&self, settings: &Settings, out: &Output) -> anyhow::Result<ExitCode> {
        let taxonomy = settings.taxonomy(self.taxonomy.as_deref())?;
        let sessions = collect_sessions(&self.stores)?;
        let mut invalid = Vec::new();
        for s in &sessions {
            let recording = Interval::new(Timestamp::ZERO, Timestamp::ZERO + s.meta().duration_ns);
            let errors = validate(&s.read_intervals()?, &taxonomy, recording)
                .into_iter()
                .filter(|i| i.severity == Severity::Error)
                .collect::<Vec<_>>();
            if !errors.is_empty() {
                if !self.allow_invalid {
                    anyhow::bail!(
                        "{}: {} annotation errors (first: interval {}: {}); fix them or pass --allow-invalid",
                        s.path().display(),
                        errors.len(),
                        errors[0].interval_id,
                        errors[0].message
                    );
                }
                invalid.push((s.meta().session_id.to_string(), errors.len()));
            }
        }
        let index = export(
            &sessions,
            &taxonomy,
            &invalid,
            &self.out,
            &ExportOptions {
                max_shard_bytes: self.max_shard_mb << 20,
            },
        )?;
        for shard in &index.shards {
            let rows: Vec<String> = shard
                .tables
                .iter()
                .map(|(t, f)| format!("{t} {}", f.rows))
                .collect();
            out.line(&format!(
                "{}  {} sessions  {}",
                shard.name,
                shard.sessions.len(),
                rows.join(", ")
            ))?;
        }
        out.line(&format!("→ {}", self.out.join("index.json").display()))?;
        Ok(ExitCode::SUCCESS)
    }
}
