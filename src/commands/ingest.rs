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
/// When a Whisper model is available (installed, in the settings, or --whisper-model),
/// every ingested session with audio is then transcribed as by `narrated transcribe`.
///
/// Examples:
///   narrated ingest raw/P01_s1 --out store/
///   narrated ingest raw/* --out store/ --max-gap 0.2
///   narrated ingest raw/* --out store/ --no-transcribe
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
    /// Do not transcribe the sessions' audio.
    #[arg(long)]
    no_transcribe: bool,
    /// whisper.cpp ggml model for transcription (default: settings, else the bundled
    /// tiny.en when installed).
    #[arg(long, value_name = "FILE", conflicts_with = "no_transcribe")]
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
        use crate::commands::transcribe::{resolve_model, transcribe_one};
        let with_audio: Vec<&PathBuf> = dirs
            .iter()
            .filter(|d| d.join(narrated_ingest::transcribe::AUDIO_FILE).is_file())
            .collect();
        if with_audio.is_empty() {
            return Ok(());
        }
        let Some(model) = resolve_model(self.whisper_model.as_deref(), settings)? else {
            tracing::info!(
                "no whisper model installed: sessions are not transcribed (`narrated models install whisper-tiny-en-ct2`)"
            );
            return Ok(());
        };
        let decoder = narrated_ingest::transcribe::decode::Decoder::load(&model)?;
        let opts = narrated_ingest::transcribe::TranscribeOptions::default();
        let bars = crate::progress::Bars::new(quiet);
        for dir in with_audio {
            let dir = narrated_dataset::SessionDir::open(dir)?;
            transcribe_one(&dir, &decoder, &opts, None, &bars, out)?;
        }
        Ok(())
    }
}
