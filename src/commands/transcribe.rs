//! `narrated transcribe`: the participant's spoken self-narration as a transcript table.

use crate::commands::defaults::{help, set};
use crate::output::Output;
use crate::progress::Bars;
use crate::settings::Settings;
use anyhow::Context as _;
use clap::Args;
use narrated_annotate::interchange::truth;
use narrated_dataset::SessionDir;
use narrated_dataset::truth::Truth;
use narrated_transcribe::{
    self as transcribe, TranscribeOptions,
    decode::{DecodeOptions, Decoder, Engine},
    quality::{self, TimedWord},
};
use narrated_weights::registry;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Transcribe sessions' audio with Whisper: voice-activity detection, then Whisper in
/// ≤ 28 s windows cut only in silences, with segment and word timestamps on the session
/// clock, mean token probabilities and no-speech probabilities. Writes transcript.arrow
/// and a `transcript` section of report/quality.json (engine, model, beam, windows,
/// real-time factor).
///
/// Two engines run the same weights: CTranslate2 (`ct2`, the default: int8,
/// faster-whisper's engine, reads a CT2 model folder) and whisper.cpp (`whispercpp`, reads
/// a ggml file). The model is the bundled Whisper tiny.en (for whisper.cpp converted to
/// ggml on install) unless --model or `[transcribe] model` names another: a CT2 folder (any
/// faster-whisper model) or a whisper.cpp ggml file (base, small, medium, large-v3...);
/// without --engine a folder runs on CT2 and a file on whisper.cpp. With --truth-from
/// (simulated sessions) the transcript is scored against the words the participant spoke:
/// word error rate and word-onset error, printed and added to the report.
///
/// Examples:
///   narrated transcribe store/P01_s1
///   narrated transcribe store/* --truth-from raw/
///   narrated transcribe store/P01_s1 --beam 5
///   narrated transcribe store/P01_s1 --model ~/models/ggml-small.en.bin
///   narrated transcribe store/P01_s1 --engine whispercpp
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct TranscribeArgs {
    /// Session directories.
    #[arg(required = true)]
    sessions: Vec<PathBuf>,
    /// Model: a CTranslate2 folder or a whisper.cpp ggml file (default: settings, else
    /// the bundled tiny.en).
    #[arg(long, value_name = "PATH")]
    model: Option<PathBuf>,
    /// Engine: `ct2` or `whispercpp` (default: settings, else the one the model is for,
    /// else ct2).
    #[arg(long, value_name = "ENGINE")]
    engine: Option<Engine>,
    /// Decoder threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    #[arg(long, help = help("Beam width (1 = greedy).", DecodeOptions::default().beam))]
    beam: Option<usize>,
    #[arg(long, help = help("Spoken language code (`auto` to detect; multilingual models only).", DecodeOptions::default().language.as_deref().unwrap_or("auto")))]
    language: Option<String>,
    /// Encode every window in a full 30 s context, padded with silence (both engines'
    /// default), instead of one fitted to the window: about 1.4x slower, for comparison.
    #[arg(long)]
    full_context: bool,
    /// Prompt each pass with the text decoded before it (whisper's
    /// `condition_on_previous_text`): more consistent wording, but one misheard word or
    /// a hallucination can repeat (off by default; see the README).
    #[arg(long)]
    previous_text: bool,
    #[arg(long, help = help("VAD: energy above the noise floor that counts as speech, dB.", transcribe::vad::VadParams::default().threshold_db))]
    vad_threshold_db: Option<f64>,
    /// Folder holding `<session id>/truth.json` (simulated sessions): score the transcript.
    #[arg(long, value_name = "DIR")]
    truth_from: Option<PathBuf>,
}

/// The engine and model to use: the flags, then the settings, else the bundled tiny.en
/// in the engine's form. `None` when nothing is named and nothing is installed.
pub fn resolve_model(
    flag: Option<&Path>,
    engine: Option<Engine>,
    settings: &Settings,
) -> anyhow::Result<Option<(Engine, PathBuf)>> {
    let named = flag.or(settings.transcribe.model.as_deref());
    let engine = engine
        .or(settings.transcribe.engine)
        .or_else(|| named.map(Engine::for_model))
        .unwrap_or_default();
    if let Some(p) = named {
        return Ok(Some((engine, p.to_owned())));
    }
    let cache = registry::default_cache_dir();
    let bundled = match engine {
        Engine::Ct2 => registry::installed(&cache, registry::WHISPER_CT2)?.map(|m| m.dir),
        Engine::WhisperCpp => registry::whisper_ggml(&cache)?,
    };
    Ok(bundled.map(|p| (engine, p)))
}

/// Loads the resolved model, or says how to get one.
pub fn load_decoder(
    flag: Option<&Path>,
    engine: Option<Engine>,
    settings: &Settings,
    threads: usize,
) -> anyhow::Result<Option<Decoder>> {
    let Some((engine, model)) = resolve_model(flag, engine, settings)? else {
        return Ok(None);
    };
    Ok(Some(Decoder::load(engine, &model, threads)?))
}

impl TranscribeArgs {
    pub fn run(&self, settings: &Settings, quiet: bool, out: &Output) -> anyhow::Result<ExitCode> {
        let mut decode = DecodeOptions {
            fit_context: !self.full_context,
            previous_text: self.previous_text,
            ..DecodeOptions::default()
        };
        set(
            &mut decode.language,
            self.language
                .as_ref()
                .map(|l| (l != "auto").then(|| l.clone())),
        );
        set(&mut decode.beam, self.beam.map(|b| b.max(1)));
        set(&mut decode.threads, self.threads.map(|t| t.max(1)));
        let decoder = load_decoder(self.model.as_deref(), self.engine, settings, decode.threads)?
            .ok_or_else(|| {
                anyhow::anyhow!(
                    "no whisper model: run `narrated models install whisper-tiny-en-ct2` or pass --model PATH"
                )
            })?;
        let mut vad = transcribe::vad::VadParams::default();
        set(&mut vad.threshold_db, self.vad_threshold_db);
        let opts = TranscribeOptions { decode, vad };
        let bars = Bars::new(quiet);
        for path in &self.sessions {
            let dir = SessionDir::open(path)?;
            transcribe_one(
                &dir,
                &decoder,
                &opts,
                self.truth_from.as_deref(),
                &bars,
                out,
            )?;
        }
        Ok(ExitCode::SUCCESS)
    }
}

/// Transcribes one session, prints a summary, and records it in the quality report.
pub fn transcribe_one(
    dir: &SessionDir,
    decoder: &Decoder,
    opts: &TranscribeOptions,
    truth_from: Option<&Path>,
    progress: &dyn narrated_dataset::Progress,
    out: &Output,
) -> anyhow::Result<()> {
    let Some(t) = transcribe::transcribe_session(dir, decoder, opts, progress)? else {
        out.line(&format!(
            "{}: no audio.wav, nothing to transcribe",
            dir.path().display()
        ))?;
        return Ok(());
    };
    let s = &t.stats;
    out.heading(&format!("{} transcript", dir.meta().session_id))?;
    out.line(&format!(
        "  {} segments, {} words from {:.0} s of speech in {:.0} s of audio ({} windows)",
        s.segments, s.words, s.speech_s, s.audio_s, s.windows
    ))?;
    out.line(&format!(
        "  {:.1} s on {} threads: real-time factor {:.3}",
        s.elapsed_s, s.threads, s.real_time_factor
    ))?;
    let q = match truth_from {
        Some(from) => {
            let id = dir.meta().session_id.to_string();
            Some(score(dir, &from.join(&id).join("truth.json"), &t.rows)?)
        }
        None => None,
    };
    if let Some(q) = &q {
        let ms = |v: Option<f64>| v.map_or("–".into(), |v| format!("{v:.0}"));
        out.line(&format!(
            "  WER {:.1} % ({} S, {} D, {} I of {} words); word onset error median {} ms, p90 {} ms; \
             word end error median {} ms, p90 {} ms",
            q.wer * 100.0,
            q.substitutions,
            q.deletions,
            q.insertions,
            q.reference_words,
            ms(q.onset_error_median_ms),
            ms(q.onset_error_p90_ms),
            ms(q.end_error_median_ms),
            ms(q.end_error_p90_ms),
        ))?;
    }
    transcribe::update_quality_report(dir, s, q.as_ref())?;
    Ok(())
}

/// The transcript's quality against the simulator's spoken words.
fn score(
    dir: &SessionDir,
    truth_path: &Path,
    rows: &[narrated_dataset::TranscriptEntry],
) -> anyhow::Result<quality::Quality> {
    let truth = Truth::read(truth_path)?;
    let sync = dir.require_sync("scoring maps the truth's times through it")?;
    let reference: Vec<TimedWord> = truth::spoken_words(&truth, &sync)
        .with_context(|| truth_path.display().to_string())?
        .into_iter()
        .map(|(start_s, end_s, text)| TimedWord {
            start_s,
            end_s,
            text,
        })
        .collect();
    Ok(quality::score(&reference, &transcribe::timed_words(rows)))
}
