//! Transcription of the participant's spoken self-narration with Whisper, on either of two
//! engines: CTranslate2 ([`ct2`], the default) or whisper.cpp ([`whispercpp`]).
//!
//! The session's `audio.wav` is already on the session clock (ingest resamples the
//! recorder through its fitted sync model), so sample `k` is session time `k / 16 000`
//! and every timestamp below is a session time without further mapping.
//!
//! Pipeline: [`vad`] finds speech regions → [`windows`] packs them into ≤ 28 s decoder
//! windows (seams only in silences) → [`decode`] runs the engine pass by pass and
//! assembles words from its timed tokens (a token starting with a space opens a word; punctuation joins the
//! previous one) → rows of the store's transcript table (segments and their words).
//! [`quality`] scores a transcript against known words (simulated sessions).

pub mod ct2;
pub mod decode;
mod error;
pub mod quality;
pub mod vad;
pub mod whispercpp;
pub mod windows;

pub use error::{Error, Result};

use decode::{DecodeOptions, Decoder, Engine};
use narrated_dataset::Progress;
use narrated_dataset::wav::SESSION_AUDIO_RATE;
use narrated_dataset::{Interval, SessionDir, Timestamp, TranscriptEntry, TranscriptKind};
use serde::Serialize;
use std::time::Instant;

/// The file a session's audio is stored in.
pub const AUDIO_FILE: &str = "audio.wav";

/// Everything transcription can be told.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TranscribeOptions {
    /// Decoder settings.
    pub decode: DecodeOptions,
    /// Voice-activity detector settings.
    pub vad: vad::VadParams,
}

/// What a transcription run did, for the quality report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Stats {
    /// The engine that decoded.
    pub engine: Engine,
    /// The model: a ggml file (whisper.cpp) or a CTranslate2 folder.
    pub model: String,
    /// Beam width (1 = greedy).
    pub beam: usize,
    /// Whether each pass was prompted with the text before it.
    pub previous_text: bool,
    /// Audio length, seconds.
    pub audio_s: f64,
    /// Speech found by the VAD (with padding), seconds.
    pub speech_s: f64,
    /// Decoder windows.
    pub windows: usize,
    /// Segments kept.
    pub segments: usize,
    /// Words kept.
    pub words: usize,
    /// Wall-clock time of VAD and decoding, seconds.
    pub elapsed_s: f64,
    /// `elapsed_s / audio_s`.
    pub real_time_factor: f64,
    /// Decoder threads.
    pub threads: usize,
}

/// A transcript and how it was made.
#[derive(Clone, Debug, PartialEq)]
pub struct Transcription {
    /// Segment and word rows, by start time (the store's transcript table).
    pub rows: Vec<TranscriptEntry>,
    /// Run statistics.
    pub stats: Stats,
}

/// Transcribes mono `samples` at `rate` Hz (16 kHz for Whisper).
pub fn transcribe(
    decoder: &Decoder,
    samples: &[f32],
    rate: u32,
    opts: &TranscribeOptions,
    progress: &dyn Progress,
) -> Result<Transcription> {
    let began = Instant::now();
    let regions = vad::detect(samples, rate, &opts.vad);
    let windows = windows::pack(&regions, samples, rate);
    progress.start("transcribing", Some(windows.len() as u64));
    let mut segments = Vec::new();
    let mut state = decoder.state()?;
    for w in &windows {
        segments.extend(decoder.decode(&mut state, w, samples, rate, &opts.decode)?);
        progress.advance(1);
    }
    progress.finish();
    let elapsed_s = began.elapsed().as_secs_f64();
    let secs = |k: usize| Timestamp::from_secs_f64(k as f64 / f64::from(rate));
    let mut rows = Vec::new();
    let mut words = 0;
    for (index, s) in segments.iter().enumerate() {
        let segment = index as u32;
        rows.push(TranscriptEntry {
            kind: TranscriptKind::Segment,
            segment,
            interval: Interval::new(secs(s.start), secs(s.end.max(s.start))),
            text: s.text.clone(),
            confidence: s.confidence,
            no_speech_prob: Some(s.no_speech_prob),
        });
        for w in &s.words {
            words += 1;
            rows.push(TranscriptEntry {
                kind: TranscriptKind::Word,
                segment,
                interval: Interval::new(secs(w.start), secs(w.end.max(w.start))),
                text: w.text.clone(),
                confidence: w.confidence,
                no_speech_prob: None,
            });
        }
    }
    // The table is ordered by start; a segment precedes its words at equal times.
    rows.sort_by_key(|r| (r.interval.start, r.kind == TranscriptKind::Word, r.segment));
    let audio_s = samples.len() as f64 / f64::from(rate);
    let stats = Stats {
        engine: decoder.engine(),
        model: decoder.path().display().to_string(),
        beam: opts.decode.beam,
        previous_text: opts.decode.previous_text,
        audio_s,
        speech_s: regions.iter().map(|r| r.end - r.start).sum::<usize>() as f64 / f64::from(rate),
        windows: windows.len(),
        segments: segments.len(),
        words,
        elapsed_s,
        real_time_factor: if audio_s > 0.0 {
            elapsed_s / audio_s
        } else {
            0.0
        },
        threads: opts.decode.threads,
    };
    Ok(Transcription { rows, stats })
}

/// Transcribes a stored session's `audio.wav` and writes its transcript table.
/// `Ok(None)` when the session has no audio.
pub fn transcribe_session(
    dir: &SessionDir,
    decoder: &Decoder,
    opts: &TranscribeOptions,
    progress: &dyn Progress,
) -> Result<Option<Transcription>> {
    let path = dir.path().join(AUDIO_FILE);
    if !path.is_file() {
        return Ok(None);
    }
    let bytes = fs_err::read(&path)?;
    let (samples, rate) =
        narrated_dataset::wav::decode_pcm16_mono(&bytes).ok_or_else(|| Error::File {
            path: path.clone(),
            message: "not a 16-bit PCM mono WAV".into(),
        })?;
    if (rate - f64::from(SESSION_AUDIO_RATE)).abs() > 0.5 {
        return Err(Error::File {
            path,
            message: format!("sample rate {rate} Hz; the store keeps audio at 16 kHz"),
        });
    }
    let t = transcribe(decoder, &samples, SESSION_AUDIO_RATE, opts, progress)?;
    dir.write_transcript(&t.rows)?;
    Ok(Some(t))
}

/// The words of a transcript table, for scoring.
#[must_use]
pub fn timed_words(rows: &[TranscriptEntry]) -> Vec<quality::TimedWord> {
    rows.iter()
        .filter(|r| r.kind == TranscriptKind::Word)
        .map(|r| quality::TimedWord {
            start_s: r.interval.start.as_secs_f64(),
            end_s: r.interval.end.as_secs_f64(),
            text: r.text.clone(),
        })
        .collect()
}

/// The quality report as this stage writes it: its own `transcript` section, typed, and
/// the sections other stages wrote (ingest's counts, sync and warnings), passed through
/// as they are: each stage owns its section, and none rewrites another's.
#[derive(Serialize)]
struct QualityReport<'a> {
    #[serde(flatten)]
    others: serde_json::Map<String, serde_json::Value>,
    transcript: TranscriptSection<'a>,
}

/// The `transcript` section: what the run did and, when scored, how well.
#[derive(Serialize)]
struct TranscriptSection<'a> {
    #[serde(flatten)]
    stats: &'a Stats,
    #[serde(skip_serializing_if = "Option::is_none")]
    quality: Option<&'a quality::Quality>,
}

/// Records the transcription (and its quality when known) under `transcript` in the
/// session's `report/quality.json`, leaving the rest of the report as ingest wrote it.
pub fn update_quality_report(
    dir: &SessionDir,
    stats: &Stats,
    quality: Option<&quality::Quality>,
) -> Result<()> {
    let path = dir.path().join("report/quality.json");
    let invalid = |e: serde_json::Error| Error::File {
        path: path.clone(),
        message: e.to_string(),
    };
    let mut others: serde_json::Map<String, serde_json::Value> = if path.is_file() {
        serde_json::from_slice(&fs_err::read(&path)?).map_err(invalid)?
    } else {
        serde_json::Map::new()
    };
    others.remove("transcript");
    let report = QualityReport {
        others,
        transcript: TranscriptSection { stats, quality },
    };
    let mut text = serde_json::to_vec_pretty(&report).map_err(invalid)?;
    text.push(b'\n');
    fs_err::create_dir_all(dir.path().join("report"))?;
    narrated_dataset::write_atomic(&path, &text)?;
    Ok(())
}
