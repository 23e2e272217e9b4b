//! Whisper's log-mel features, which CTranslate2 takes as input (whisper.cpp computes them
//! itself): a 400-point STFT every 160 samples (25 ms / 10 ms at 16 kHz) with a periodic
//! Hann window and reflect padding of 200 samples (PyTorch's `stft(center=True)`), power
//! spectra through librosa's Slaney mel bank, `log10` floored at 1e-10, clamped to 8
//! decades below the maximum, then `(x + 4) / 4` — the reference implementation's
//! `log_mel_spectrogram` step for step, so the encoder sees the features it was trained on.

use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

/// STFT window, samples.
const N_FFT: usize = 400;

/// STFT hop, samples (one mel frame per 10 ms).
pub const HOP: usize = 160;

/// Frequency bins of one power spectrum.
const N_FREQ: usize = N_FFT / 2 + 1;

/// The feature extractor for one model's mel count.
pub struct Mel {
    n_mels: usize,
    filters: Vec<f32>,
    window: Vec<f32>,
    fft: Arc<dyn Fft<f32>>,
}

impl Mel {
    /// The extractor for `n_mels` bins (80; 128 for large-v3).
    #[must_use]
    pub fn new(n_mels: usize) -> Self {
        let window = (0..N_FFT)
            .map(|k| {
                let x = 2.0 * std::f64::consts::PI * k as f64 / N_FFT as f64;
                (0.5 - 0.5 * x.cos()) as f32
            })
            .collect();
        Self {
            n_mels,
            filters: narrated_weights::ct2::slaney_mel_filters(n_mels),
            window,
            fft: FftPlanner::new().plan_fft_forward(N_FFT),
        }
    }

    /// Mel bins per frame.
    #[must_use]
    pub const fn n_mels(&self) -> usize {
        self.n_mels
    }

    /// `frames` frames of features for `audio` (zero-padded, or cut, to `frames × HOP`
    /// samples), row-major `[n_mels, frames]`.
    #[must_use]
    pub fn features(&self, audio: &[f32], frames: usize) -> Vec<f32> {
        let len = frames * HOP;
        let pad = N_FFT / 2;
        let sample = |j: isize| -> f32 {
            // Reflect padding about the first and last sample of the padded signal.
            let n = len as isize;
            let i = if j < 0 {
                -j
            } else if j >= n {
                2 * (n - 1) - j
            } else {
                j
            };
            audio
                .get(i.clamp(0, n - 1) as usize)
                .copied()
                .unwrap_or(0.0)
        };
        let mut log = vec![0.0f32; self.n_mels * frames];
        let mut buf = vec![Complex::new(0.0f32, 0.0); N_FFT];
        let mut power = [0.0f32; N_FREQ];
        for f in 0..frames {
            let start = (f * HOP) as isize - pad as isize;
            for (k, b) in buf.iter_mut().enumerate() {
                *b = Complex::new(sample(start + k as isize) * self.window[k], 0.0);
            }
            self.fft.process(&mut buf);
            for (p, b) in power.iter_mut().zip(&buf) {
                *p = b.norm_sqr();
            }
            for m in 0..self.n_mels {
                let row = &self.filters[m * N_FREQ..(m + 1) * N_FREQ];
                let e: f32 = row.iter().zip(&power).map(|(w, p)| w * p).sum();
                log[m * frames + f] = e.max(1e-10).log10();
            }
        }
        let max = log.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        for v in &mut log {
            *v = (v.max(max - 8.0) + 4.0) / 4.0;
        }
        log
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn silence_is_the_floor_and_shapes_follow_the_frames() {
        let mel = Mel::new(80);
        let f = mel.features(&[0.0; 1600], 20);
        assert_eq!(f.len(), 80 * 20);
        // log10(1e-10) = -10, the maximum too: (−10 + 4) / 4.
        assert!(f.iter().all(|&v| (v + 1.5).abs() < 1e-6), "{:?}", &f[..4]);
    }

    #[test]
    fn features_match_the_reference_implementation() {
        // openai/whisper's `log_mel_spectrogram` (torch.stft, faster-whisper's mel bank) on
        // x[i] = 0.3 sin(0.05 i) + 0.1 sin(0.31 i), 8000 samples: [80, 50] features.
        let x: Vec<f32> = (0..8000)
            .map(|i| {
                let t = f64::from(i);
                (0.3 * (t * 0.05).sin() + 0.1 * (t * 0.31).sin()) as f32
            })
            .collect();
        let f = Mel::new(80).features(&x, 50);
        for (m, frame, want) in [
            (0, 0, 1.205_567),
            (3, 10, 1.270_271),
            (10, 25, -0.279_766),
            (40, 49, -0.320_000),
            (79, 30, -0.683_204),
        ] {
            let got = f[m * 50 + frame];
            assert!(
                (got - want).abs() < 1e-3,
                "bin {m} frame {frame}: {got} vs {want}"
            );
        }
    }

    #[test]
    fn a_tone_lights_its_own_mel_bin() {
        // 1 kHz sits in mel bin ~27 of 80 (Slaney: 15 mel at 1 kHz, 80 bins to 8 kHz).
        let tone: Vec<f32> = (0..16_000)
            .map(|i| (2.0 * std::f32::consts::PI * 1000.0 * i as f32 / 16_000.0).sin() * 0.5)
            .collect();
        let mel = Mel::new(80);
        let frames = 100;
        let f = mel.features(&tone, frames);
        let at = |m: usize| f[m * frames + 50];
        let loudest = (0..80).max_by(|&a, &b| at(a).total_cmp(&at(b))).unwrap();
        assert!((25..=29).contains(&loudest), "{loudest}");
        assert!(at(loudest) - at(70) > 1.0, "a tone, not noise");
    }
}
