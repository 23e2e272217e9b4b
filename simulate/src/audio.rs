//! Sound: the participant's spoken self-narration (espeak-ng), the sync claps as sharp
//! transients, and room noise — rendered on a recorder's own drifting clock.

use crate::imu::Clock;
use crate::{Error, Result};
use narrated_dataset::rng::SplitMix64;
use std::process::Command;

/// Sample rate of every simulated audio stream, Hz (what speech recognition expects).
pub const AUDIO_RATE: u32 = 16_000;

/// A voice for espeak-ng.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Voice {
    /// espeak-ng voice name, e.g. `en-us`.
    pub name: String,
    /// Words per minute.
    pub speed_wpm: u32,
    /// Pitch, 0–99.
    pub pitch: u32,
}

/// One synthesized utterance placed on the session clock.
#[derive(Clone, Debug)]
pub struct Speech {
    /// Start, session seconds.
    pub start: f64,
    /// The words.
    pub text: String,
    /// Each word's audible span, seconds from `start`, with the word as written.
    pub words: Vec<(f64, f64, String)>,
    /// Mono samples.
    pub samples: Vec<f32>,
    /// Their rate, Hz.
    pub rate: f64,
}

/// An utterance spoken word by word, with the exact span of every word.
pub struct Utterance {
    /// Mono samples.
    pub samples: Vec<f32>,
    /// Their rate, Hz.
    pub rate: f64,
    /// `(start, end, word)` in seconds from the first sample.
    pub words: Vec<(f64, f64, String)>,
}

/// Speaks `text` one word at a time and joins the words with short pauses drawn from
/// `rng` (30–90 ms, the range of fluent read speech), so every word's onset and offset is
/// known to the sample — the ground truth for word timestamps. espeak-ng offers no word
/// timing on its command line, and cutting a sentence at silences would be a guess.
/// Each word's own leading and trailing silence is trimmed first.
pub fn speak_words(text: &str, voice: &Voice, rng: &mut SplitMix64) -> Result<Utterance> {
    let mut samples = Vec::new();
    let mut words = Vec::new();
    let mut rate = f64::from(AUDIO_RATE);
    for word in text.split_whitespace() {
        let (w, r) = speak(word, voice)?;
        rate = r;
        let (a, b) = audible(&w);
        if !samples.is_empty() {
            let gap = (rng.range(0.03, 0.09) * r) as usize;
            samples.resize(samples.len() + gap, 0.0);
        }
        let start = samples.len() as f64 / r;
        samples.extend_from_slice(&w[a..b]);
        words.push((start, samples.len() as f64 / r, word.to_owned()));
    }
    Ok(Utterance {
        samples,
        rate,
        words,
    })
}

/// The audible part of a synthesized word: from the first to the last sample above 1 %
/// of its peak.
fn audible(w: &[f32]) -> (usize, usize) {
    let peak = w.iter().fold(0.0f32, |m, x| m.max(x.abs()));
    let loud = |x: &f32| x.abs() > 0.01 * peak;
    let a = w.iter().position(loud).unwrap_or(0);
    let b = w.iter().rposition(loud).map_or(a, |i| i + 1);
    (a, b)
}

impl Speech {
    /// End, session seconds.
    #[must_use]
    pub fn end(&self) -> f64 {
        self.start + self.samples.len() as f64 / self.rate
    }
}

/// Speaks `text` with espeak-ng (`--stdout`, a WAV stream) and returns mono samples.
pub fn speak(text: &str, voice: &Voice) -> Result<(Vec<f32>, f64)> {
    let out = Command::new("espeak-ng")
        .args([
            "-v",
            &voice.name,
            "-s",
            &voice.speed_wpm.to_string(),
            "-p",
            &voice.pitch.to_string(),
            "--stdout",
            text,
        ])
        .output()
        .map_err(|e| Error::Tool {
            tool: "espeak-ng",
            message: format!("cannot run it ({e}); install the Debian package espeak-ng"),
        })?;
    if !out.status.success() {
        return Err(Error::Tool {
            tool: "espeak-ng",
            message: String::from_utf8_lossy(&out.stderr).trim().to_owned(),
        });
    }
    parse_wav(&out.stdout).ok_or_else(|| Error::Tool {
        tool: "espeak-ng",
        message: "output is not a 16-bit mono WAV".into(),
    })
}

pub use narrated_dataset::wav::{decode_pcm16_mono as parse_wav, encode_pcm16 as wav_bytes};

/// The session's sound field: what any microphone in the room hears.
pub struct SoundScene {
    /// Utterances, sorted by start.
    pub speech: Vec<Speech>,
    /// Clap contact instants, session seconds.
    pub claps: Vec<f64>,
}

impl SoundScene {
    /// The scene's pressure at session time `t` (without noise).
    #[must_use]
    pub fn at(&self, t: f64) -> f32 {
        let mut v = 0.0f32;
        let i = self.speech.partition_point(|s| s.end() < t);
        for s in self.speech[i..].iter().take_while(|s| s.start <= t) {
            let x = (t - s.start) * s.rate;
            let k = x.floor() as usize;
            if k + 1 < s.samples.len() {
                let f = (x - k as f64) as f32;
                v += 0.8 * (s.samples[k] * (1.0 - f) + s.samples[k + 1] * f);
            }
        }
        for (ci, &c) in self.claps.iter().enumerate() {
            let tau = t - c;
            if (0.0..0.06).contains(&tau) {
                // A decaying noise burst, the same for every microphone.
                let idx = (tau * 96_000.0) as u64;
                let mut g = SplitMix64::new((ci as u64) << 32 | idx);
                v += 0.7 * (-tau / 0.007).exp() as f32 * (2.0 * g.unit() - 1.0) as f32;
            }
        }
        v
    }

    /// Renders what a recorder with `clock` captured from its media time 0 (sample 0) to
    /// session time `end`, at [`AUDIO_RATE`] on its own clock, with room and self noise.
    #[must_use]
    pub fn record(&self, clock: &Clock, end: f64, rng: &mut SplitMix64) -> Vec<i16> {
        let first = 0i64;
        let last = (clock.device(end) * f64::from(AUDIO_RATE)).floor() as i64;
        let mut hum_phase = rng.unit() * std::f64::consts::TAU;
        let mut out = Vec::with_capacity((last - first).max(0) as usize);
        for k in first..=last {
            let t = clock.session(k as f64 / f64::from(AUDIO_RATE));
            hum_phase += std::f64::consts::TAU * 50.0 / f64::from(AUDIO_RATE);
            let noise = 0.003 * rng.normal() + 0.001 * hum_phase.sin();
            let v = (f64::from(self.at(t)) + noise).clamp(-1.0, 1.0);
            out.push((v * 32767.0).round() as i16);
        }
        out
    }
}
