//! `narrated ingest`: raw session folders → synchronized session stores.

use crate::commands::defaults::{help, set};
use crate::output::Output;
use clap::Args;
use narrated_ingest::sync::imu::SyncOptions;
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
/// When a Whisper model is available (installed, in the settings, or --whisper-model),
/// every ingested session with audio is then transcribed as by `narrated transcribe`.
///
/// Synchronization states its own uncertainty per stream (±ms in the summary and
/// report/quality.json) and warns, naming the stream, when anchors disagree, when the
/// fitted drift leaves --drift-bound, or when the uncertainty exceeds --uncertainty-warn.
/// With --truth-from (simulated sessions) the report adds every stream's true error.
///
/// Examples:
///   narrated ingest raw/P01_s1 --out store/
///   narrated ingest raw/* --out store/ --max-gap 0.2
///   narrated ingest raw/* --out store/ --no-transcribe
///   narrated ingest raw/* --out store/ --truth-from raw/
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct IngestArgs {
    /// Raw session folders.
    #[arg(required = true)]
    raw: Vec<PathBuf>,
    /// The session store (created if missing).
    #[arg(long)]
    out: PathBuf,
    #[arg(long, value_name = "S", help = help("Longest gap that is interpolated across, seconds.", IngestOptions::default().max_gap_s))]
    max_gap: Option<f64>,
    #[arg(long, value_name = "PPM", help = help("Largest clock drift accepted as physical, ppm; anchors implying more are clamped to it, with a warning.", SyncOptions::default().drift_bound_ppm))]
    drift_bound: Option<f64>,
    #[arg(long, value_name = "MS", help = help("Warn about every stream whose stated typical sync error may exceed this, ms.", SyncOptions::default().uncertainty_warn_ms))]
    uncertainty_warn: Option<f64>,
    #[arg(long, value_name = "MS", help = help("Warn about every stream whose stated worst-instant sync error may exceed this, ms.", SyncOptions::default().uncertainty_max_warn_ms))]
    uncertainty_max_warn: Option<f64>,
    /// Align against the reference only, not along the body graph as well.
    #[arg(long)]
    no_body_graph: bool,
    /// Simulated sessions: a truth.json, or a folder holding <raw folder>/truth.json;
    /// the report adds every stream's true sync error.
    #[arg(long, value_name = "PATH")]
    truth_from: Option<PathBuf>,
    /// Sessions ingested at once (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Do not transcribe the sessions' audio.
    #[arg(long)]
    no_transcribe: bool,
    /// Whisper model for transcription, a CTranslate2 folder or a whisper.cpp ggml file
    /// (default: settings, else the bundled tiny.en when installed).
    #[arg(long, value_name = "PATH", conflicts_with = "no_transcribe")]
    whisper_model: Option<PathBuf>,
}

/// One session's result.
type Outcome = Result<(PathBuf, narrated_ingest::IngestReport), narrated_ingest::Error>;

impl IngestArgs {
    pub fn run(
        &self,
        settings: &crate::settings::Settings,
        quiet: bool,
        out: &Output,
    ) -> anyhow::Result<ExitCode> {
        let mut opts = IngestOptions {
            truth_from: self.truth_from.clone(),
            ..IngestOptions::default()
        };
        set(&mut opts.max_gap_s, self.max_gap);
        set(&mut opts.sync.drift_bound_ppm, self.drift_bound);
        set(&mut opts.sync.uncertainty_warn_ms, self.uncertainty_warn);
        set(
            &mut opts.sync.uncertainty_max_warn_ms,
            self.uncertainty_max_warn,
        );
        opts.sync.body_graph &= !self.no_body_graph;
        anyhow::ensure!(
            opts.sync.drift_bound_ppm > 0.0 && opts.sync.drift_bound_ppm < 1e5,
            "--drift-bound {} must lie in (0, 100000) ppm",
            opts.sync.drift_bound_ppm
        );
        let jobs = self
            .jobs
            .unwrap_or_else(|| {
                std::thread::available_parallelism().map_or(1, std::num::NonZero::get)
            })
            .max(1);
        let results: Vec<(usize, Outcome)> =
            narrated_ingest::par::parallel(Some(jobs), self.raw.len(), |i| {
                (i, ingest(&self.raw[i], &self.out, &opts))
            })
            .into_iter()
            .collect();
        let mut failed = 0;
        let mut ingested = Vec::new();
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
                    ingested.push(dir);
                }
                Err(e) => {
                    failed += 1;
                    eprintln!("error: {}: {e}", self.raw[i].display());
                }
            }
        }
        if !self.no_transcribe {
            self.transcribe(&ingested, settings, quiet, out)?;
        }
        Ok(if failed == 0 {
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        })
    }

    /// Transcribes the ingested sessions, one at a time (whisper uses every core).
    fn transcribe(
        &self,
        dirs: &[PathBuf],
        settings: &crate::settings::Settings,
        quiet: bool,
        out: &Output,
    ) -> anyhow::Result<()> {
        use crate::commands::transcribe::{load_decoder, transcribe_one};
        let with_audio: Vec<&PathBuf> = dirs
            .iter()
            .filter(|d| d.join(narrated_transcribe::AUDIO_FILE).is_file())
            .collect();
        if with_audio.is_empty() {
            return Ok(());
        }
        let opts = narrated_transcribe::TranscribeOptions::default();
        let Some(decoder) = load_decoder(
            self.whisper_model.as_deref(),
            None,
            settings,
            opts.decode.threads,
        )?
        else {
            tracing::info!(
                "no whisper model installed: sessions are not transcribed (`narrated models install whisper-tiny-en-ct2`)"
            );
            return Ok(());
        };
        let bars = crate::progress::Bars::new(quiet);
        for dir in with_audio {
            let dir = narrated_dataset::SessionDir::open(dir)?;
            transcribe_one(&dir, &decoder, &opts, None, &bars, out)?;
        }
        Ok(())
    }
}
