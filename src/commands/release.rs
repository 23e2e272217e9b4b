//! `narrated release`: shards → a versioned, checksummed, privacy-filtered release.

use crate::output::Output;
use anyhow::Context as _;
use clap::{Args, Subcommand};
use narrated_release::{ReleaseOptions, build, verify};
use std::io::Read as _;
use std::path::PathBuf;
use std::process::ExitCode;

/// Build a public release from shards, or verify one.
///
/// The release is zstd Parquet in the Hugging Face datasets layout
/// (data/<table>/train-00000-of-00001.parquet, tables sessions imu intervals transcript
/// weak_labels taxonomy synonyms), the paper's protocols in splits/ (xs, xsp,
/// missing_sensor, held_out_classes, each fold with its candidate pool), a dataset card
/// (README.md), croissant.json (Croissant 1.0 with Responsible-AI fields), a release report
/// of what was excluded and why, and manifest-sha256.txt. Participants who withdrew consent
/// appear nowhere; transcripts only with consent; ids are replaced by keyed pseudonyms (the
/// key file stays with the lab, never in the release); provenance is dropped. Raw media
/// only in a --private build, which says so everywhere.
///
/// Examples:
///   narrated release shards/ --version 1.0.0 --out release-1.0.0 --pseudonym-key lab/release.key
///   narrated release shards/ --version 1.0.0 --out private-1.0.0 --pseudonym-key lab/release.key \
///       --private --media-from raw/
///   narrated release verify release-1.0.0
#[derive(Debug, Args)]
#[command(
    verbatim_doc_comment,
    args_conflicts_with_subcommands = true,
    disable_version_flag = true
)]
pub struct ReleaseArgs {
    #[command(subcommand)]
    verify: Option<Verify>,
    /// The export to release (a folder with index.json).
    shards: Option<PathBuf>,
    /// Release version, X.Y.Z.
    #[arg(long)]
    version: Option<String>,
    /// Output folder.
    #[arg(long)]
    out: Option<PathBuf>,
    /// The lab's secret pseudonym key (created with 32 random bytes if missing). Keep it out
    /// of the release: with it, pseudonyms map back to participants.
    #[arg(long, value_name = "FILE")]
    pseudonym_key: Option<PathBuf>,
    /// Publication date, YYYY-MM-DD (default: today, UTC). Give it to rebuild a release
    /// byte for byte.
    #[arg(long)]
    date: Option<String>,
    /// Classes the held-out-classes protocol removes from training.
    #[arg(long, value_delimiter = ',', default_value = "walk,sit,jump")]
    held_out: Vec<String>,
    /// A private build: include the participants' raw media. Needs --media-from.
    #[arg(long, requires = "media_from")]
    private: bool,
    /// Folder holding `<session id>/` folders with media (raw session folders or a
    /// store); repeatable. Only with --private.
    #[arg(long, value_name = "DIR", requires = "private")]
    media_from: Vec<PathBuf>,
}

#[derive(Debug, Subcommand)]
enum Verify {
    /// Recompute every checksum, check the manifest is complete, every Parquet file opens
    /// with its table's schema, and the splits are sound and match the released tables.
    Verify {
        /// The release folder.
        release: PathBuf,
    },
}

impl ReleaseArgs {
    pub fn run(&self, out: &Output) -> anyhow::Result<ExitCode> {
        if let Some(Verify::Verify { release }) = &self.verify {
            let problems = verify(release)?;
            for p in &problems {
                out.line(&format!("FAIL {p}"))?;
            }
            out.line(&if problems.is_empty() {
                format!("{}: verified", release.display())
            } else {
                format!("{} problems", problems.len())
            })?;
            return Ok(if problems.is_empty() {
                ExitCode::SUCCESS
            } else {
                crate::cli::problems_found()
            });
        }
        let shards = self
            .shards
            .as_ref()
            .context("give the shards folder (or `release verify RELEASE`)")?;
        let version = self
            .version
            .clone()
            .context("--version X.Y.Z is required")?;
        let target = self.out.as_ref().context("--out is required")?;
        let key_path = self
            .pseudonym_key
            .as_ref()
            .context("--pseudonym-key FILE is required (kept by the lab)")?;
        if key_path.starts_with(target) {
            anyhow::bail!("the pseudonym key must not live inside the release folder");
        }
        let key = if key_path.is_file() {
            fs_err::read(key_path)?
        } else {
            let mut k = vec![0u8; 32];
            fs_err::File::open("/dev/urandom")?.read_exact(&mut k)?;
            narrated_dataset::write_atomic(key_path, &k)?;
            tracing::warn!(
                "created pseudonym key {}: keep it private and safe",
                key_path.display()
            );
            k
        };
        let report = build(
            shards,
            target,
            &ReleaseOptions {
                version,
                date: self
                    .date
                    .clone()
                    .unwrap_or_else(narrated_dataset::clock::today_utc),
                pseudonym_key: key,
                held_out_classes: self.held_out.clone(),
                media_from: self.media_from.clone(),
            },
        )?;
        out.line(&format!(
            "{} {}: {} sessions, protocols {}",
            if report.private {
                "PRIVATE release"
            } else {
                "release"
            },
            report.version,
            report.sessions,
            report
                .splits
                .iter()
                .map(|(p, n)| format!("{p} ({n} folds)"))
                .collect::<Vec<_>>()
                .join(", ")
        ))?;
        if report.private {
            out.line(&format!(
                "  {} media files included: do not distribute this build",
                report.media_files
            ))?;
        }
        for (why, n) in &report.excluded {
            out.line(&format!("  excluded {n} sessions: {why}"))?;
        }
        if report.transcript_rows_dropped > 0 {
            out.line(&format!(
                "  dropped {} transcript rows without consent",
                report.transcript_rows_dropped
            ))?;
        }
        out.line(&format!("→ {}", target.display()))?;
        Ok(ExitCode::SUCCESS)
    }
}
