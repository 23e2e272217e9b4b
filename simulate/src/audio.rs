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
    /// Mono samples.
    pub samples: Vec<f32>,
    /// Their rate, Hz.
    pub rate: f64,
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

/// Parses a 16-bit PCM mono WAV (tolerating the unknown data length of a WAV stream).
#[must_use]
pub fn parse_wav(bytes: &[u8]) -> Option<(Vec<f32>, f64)> {
    if bytes.len() < 12 || &bytes[..4] != b"RIFF" || &bytes[8..12] != b"WAVE" {
        return None;
    }
    let (mut pos, mut rate, mut ok) = (12usize, 0u32, false);
    while pos + 8 <= bytes.len() {
        let id = &bytes[pos..pos + 4];
        let len = u32::from_le_bytes(bytes[pos + 4..pos + 8].try_into().ok()?) as usize;
        let body = pos + 8;
        if id == b"fmt " {
            let fmt = bytes.get(body..body + 16)?;
            let channels = u16::from_le_bytes([fmt[2], fmt[3]]);
            rate = u32::from_le_bytes(fmt[4..8].try_into().ok()?);
            let bits = u16::from_le_bytes([fmt[14], fmt[15]]);
            ok = channels == 1 && bits == 16 && u16::from_le_bytes([fmt[0], fmt[1]]) == 1;
        } else if id == b"data" {
            let end = body.saturating_add(len).min(bytes.len());
            let data = &bytes[body..end];
            let samples = data
                .chunks_exact(2)
                .map(|c| f32::from(i16::from_le_bytes([c[0], c[1]])) / 32768.0)
                .collect();
            return ok.then_some((samples, f64::from(rate)));
        }
        pos = body + len + (len & 1);
    }
    None
}

/// Encodes 16-bit PCM mono samples as a WAV file.
#[must_use]
pub fn wav_bytes(samples: &[i16], rate: u32) -> Vec<u8> {
    let data_len = (samples.len() * 2) as u32;
    let mut b = Vec::with_capacity(44 + samples.len() * 2);
    b.extend_from_slice(b"RIFF");
    b.extend_from_slice(&(36 + data_len).to_le_bytes());
    b.extend_from_slice(b"WAVEfmt ");
    b.extend_from_slice(&16u32.to_le_bytes());
    b.extend_from_slice(&1u16.to_le_bytes()); // PCM
    b.extend_from_slice(&1u16.to_le_bytes()); // mono
    b.extend_from_slice(&rate.to_le_bytes());
    b.extend_from_slice(&(rate * 2).to_le_bytes());
    b.extend_from_slice(&2u16.to_le_bytes());
    b.extend_from_slice(&16u16.to_le_bytes());
    b.extend_from_slice(b"data");
    b.extend_from_slice(&data_len.to_le_bytes());
    for s in samples {
        b.extend_from_slice(&s.to_le_bytes());
    }
    b
}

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wav_round_trip() {
        let samples: Vec<i16> = (0..100).map(|i| (i * 300 - 15000) as i16).collect();
        let (back, rate) = parse_wav(&wav_bytes(&samples, 16_000)).unwrap();
        assert_eq!(rate, 16_000.0);
        assert_eq!(back.len(), 100);
        assert!((back[0] - (-15000.0 / 32768.0)).abs() < 1e-6);
        assert!(parse_wav(b"RIFF....WAVEjunk").is_none());
    }
}
