//! `narrated info`: validate a session directory and summarize it.

use crate::output::Output;
use clap::Args;
use narrated_dataset::{SessionDir, TableKind};
use std::path::PathBuf;
use std::process::ExitCode;

/// Validate a session directory (format version, every table's schema) and summarize it.
///
/// Exits 1, naming the file and what is wrong, when the session is damaged or was written
/// by a newer version.
///
/// Example:
///   narrated info store/P01_s1
///   narrated info store/P01_s1 --json
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct InfoArgs {
    /// The session directory (STORE/SESSION).
    session: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

impl InfoArgs {
    pub fn run(&self, out: &Output) -> anyhow::Result<ExitCode> {
        let dir = SessionDir::open(&self.session)?;
        let meta = dir.meta();
        let rows = |kind: TableKind| -> anyhow::Result<Option<usize>> {
            if !dir.has(kind) {
                return Ok(None);
            }
            Ok(Some(match kind {
                TableKind::Imu => dir.read_imu()?.t_ns.len(),
                TableKind::Intervals => dir.read_intervals()?.len(),
                TableKind::Transcript => dir.read_transcript()?.len(),
                TableKind::WeakLabels => dir.read_weak_labels()?.len(),
                TableKind::Predictions => dir.read_predictions()?.map_or(0, |p| p.rows.len()),
            }))
        };
        let mut tables = serde_json::Map::new();
        for kind in TableKind::ALL {
            tables.insert(kind.file_name().to_owned(), rows(kind)?.into());
        }
        if self.json {
            out.json(&serde_json::json!({ "path": dir.path(), "session": meta, "rows": tables }))?;
            return Ok(ExitCode::SUCCESS);
        }
        out.heading(&format!(
            "session {} — participant {}",
            meta.session_id, meta.participant
        ))?;
        out.line(&format!(
            "  format version {}, written by {}",
            meta.format_version, meta.provenance.tool
        ))?;
        out.line(&format!(
            "  {:.1} s at {} Hz, {} sensors",
            meta.duration_ns.as_secs_f64(),
            meta.sample_rate_hz,
            meta.sensors.len()
        ))?;
        for s in &meta.sensors {
            let channels: Vec<&str> = s.channels.iter().map(|c| c.code()).collect();
            out.line(&format!(
                "    {:<12} {:<20} {}",
                s.position.code(),
                s.device_tag,
                channels.join(" ")
            ))?;
        }
        for (file, n) in &tables {
            let n = n
                .as_u64()
                .map_or_else(|| "absent".to_owned(), |n| format!("{n} rows"));
            out.line(&format!("  {file:<28} {n}"))?;
        }
        Ok(ExitCode::SUCCESS)
    }
}
