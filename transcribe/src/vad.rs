//! Energy voice-activity detection: where the recording holds something worth decoding.
//!
//! Whisper hallucinates on long silences and spends a full 30 s encoder pass on each of
//! them; cutting them out first is what faster-whisper's `vad_filter` does (with Silero).
//! No VAD network ships with the bundled models, so this is the classic energy detector
//! with an adaptive floor, tuned for close-talk and room microphones:
//!
//! 1. 10 ms frames; log energy in dB.
//! 2. The noise floor is the 10th percentile of the frame energies of the whole
//!    recording (speech rarely fills 90 % of a session); a frame is *active* when it is
//!    [`VadParams::threshold_db`] above the floor and above an absolute −70 dBFS.
//! 3. Active runs closer than [`VadParams::min_silence_s`] are bridged (pauses between
//!    words and sentences stay inside one region); regions with less than
//!    [`VadParams::min_speech_s`] of active frames are dropped (claps, door knocks are
//!    transients of tens of milliseconds); each region is padded by
//!    [`VadParams::pad_s`] on both sides so soft onsets and plosive releases survive.

/// Frame length, seconds.
pub const FRAME_S: f64 = 0.010;

/// Detector settings (the defaults are the documented behaviour).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VadParams {
    /// Energy above the noise floor that counts as activity, dB.
    pub threshold_db: f64,
    /// Pauses shorter than this stay inside a region, seconds.
    pub min_silence_s: f64,
    /// Regions with less activity than this are dropped, seconds.
    pub min_speech_s: f64,
    /// Padding added to both ends of a region, seconds.
    pub pad_s: f64,
}

impl Default for VadParams {
    fn default() -> Self {
        Self {
            threshold_db: 12.0,
            min_silence_s: 0.5,
            min_speech_s: 0.15,
            pad_s: 0.25,
        }
    }
}

/// A detected speech region, in samples `[start, end)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Region {
    /// First sample.
    pub start: usize,
    /// One past the last sample.
    pub end: usize,
}

/// Frame energies in dB (10 ms frames).
#[must_use]
pub fn frame_energy_db(samples: &[f32], rate: u32) -> Vec<f64> {
    let n = (f64::from(rate) * FRAME_S) as usize;
    samples
        .chunks(n.max(1))
        .map(|c| {
            let e = c.iter().map(|&x| f64::from(x) * f64::from(x)).sum::<f64>() / c.len() as f64;
            10.0 * (e + 1e-12).log10()
        })
        .collect()
}

/// The speech regions of `samples` (mono, `rate` Hz), sorted and disjoint.
#[must_use]
pub fn detect(samples: &[f32], rate: u32, p: &VadParams) -> Vec<Region> {
    let db = frame_energy_db(samples, rate);
    if db.is_empty() {
        return Vec::new();
    }
    let mut sorted = db.clone();
    sorted.sort_by(f64::total_cmp);
    let floor = sorted[sorted.len() / 10];
    let threshold = (floor + p.threshold_db).max(-70.0);
    let frames = |s: f64| (s / FRAME_S).round() as usize;
    // Active runs, bridged across short pauses: (first frame, last frame + 1, active count).
    let mut runs: Vec<(usize, usize, usize)> = Vec::new();
    for (i, _) in db.iter().enumerate().filter(|(_, e)| **e > threshold) {
        match runs.last_mut() {
            Some(r) if i - r.1 < frames(p.min_silence_s) => {
                r.1 = i + 1;
                r.2 += 1;
            }
            _ => runs.push((i, i + 1, 1)),
        }
    }
    let frame_len = (f64::from(rate) * FRAME_S) as usize;
    let pad = frames(p.pad_s) * frame_len;
    let mut out: Vec<Region> = Vec::new();
    for (a, b, active) in runs {
        if active < frames(p.min_speech_s) {
            continue;
        }
        let start = (a * frame_len).saturating_sub(pad);
        let end = (b * frame_len + pad).min(samples.len());
        match out.last_mut() {
            Some(last) if start <= last.end => last.end = end,
            _ => out.push(Region { start, end }),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tone(rate: u32, seconds: f64, amp: f32) -> Vec<f32> {
        (0..(f64::from(rate) * seconds) as usize)
            .map(|k| amp * (k as f32 * 0.2).sin())
            .collect()
    }

    #[test]
    fn finds_bursts_bridges_pauses_and_drops_transients() {
        let rate = 16_000;
        let quiet = |s: f64| tone(rate, s, 0.001);
        let mut x = quiet(2.0);
        x.extend(tone(rate, 1.0, 0.3)); // speech 2.0–3.0
        x.extend(quiet(0.2)); // a pause inside the phrase
        x.extend(tone(rate, 0.5, 0.3)); // 3.2–3.7
        x.extend(quiet(2.0));
        x.extend(tone(rate, 0.04, 0.5)); // a clap at 5.7
        x.extend(quiet(3.0));
        let r = detect(&x, rate, &VadParams::default());
        assert_eq!(r.len(), 1, "{r:?}");
        let s = |i: usize| i as f64 / f64::from(rate);
        assert!((s(r[0].start) - 1.75).abs() < 0.011, "{r:?}");
        assert!((s(r[0].end) - 3.95).abs() < 0.011, "{r:?}");
    }

    #[test]
    fn silence_has_no_regions() {
        assert!(detect(&vec![0.0; 16_000], 16_000, &VadParams::default()).is_empty());
        assert!(detect(&[], 16_000, &VadParams::default()).is_empty());
    }
}
