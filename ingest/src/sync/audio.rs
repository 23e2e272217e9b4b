//! Aligning audio (the recorder, the camera's microphone) through the sync claps: sharp
//! onsets in the sound, hand impacts in the arm IMUs.

use super::Unaligned;
use super::anchors::{Prior, Uncertainty, line_uncertainty};
use super::events::impacts;
use super::model::{ClockModel, Fit, fit};
use crate::RawImu;
use crate::media::{Audio, onsets};

/// First and last clap pairs (0.3–0.5 s apart) among event times.
fn pairs(times: &[f64]) -> Vec<(f64, f64)> {
    times
        .windows(2)
        .filter(|w| (0.3..=0.5).contains(&(w[1] - w[0])))
        .map(|w| (w[0], w[1]))
        .collect()
}

/// The sync claps on the session clock, from every synchronized arm IMU (averaged over
/// the arms that saw them): the first pair in the first 90 s, the last pair in the last 90 s.
#[must_use]
pub fn imu_claps(arms: &[(&RawImu, ClockModel)], duration: f64) -> Vec<f64> {
    let mut starts: Vec<(f64, f64)> = Vec::new();
    let mut ends: Vec<(f64, f64)> = Vec::new();
    for (raw, model) in arms {
        let times: Vec<f64> = impacts(raw, 20.0, 0.15)
            .iter()
            .map(|i| model.to_session(i.t))
            .collect();
        let early: Vec<f64> = times.iter().copied().filter(|t| *t < 90.0).collect();
        let late: Vec<f64> = times
            .iter()
            .copied()
            .filter(|t| *t > duration - 90.0)
            .collect();
        if let Some(p) = pairs(&early).first() {
            starts.push(*p);
        }
        if let Some(p) = pairs(&late).last() {
            ends.push(*p);
        }
    }
    let mean = |v: &[(f64, f64)]| -> Option<(f64, f64)> {
        // Arms agree to a sample; drop any arm far from the others' median.
        let mut a: Vec<f64> = v.iter().map(|p| p.0).collect();
        a.sort_by(f64::total_cmp);
        let med = *a.get(a.len() / 2)?;
        let keep: Vec<&(f64, f64)> = v.iter().filter(|p| (p.0 - med).abs() < 0.1).collect();
        let n = keep.len() as f64;
        Some((
            keep.iter().map(|p| p.0).sum::<f64>() / n,
            keep.iter().map(|p| p.1).sum::<f64>() / n,
        ))
    };
    let mut out = Vec::new();
    for p in [mean(&starts), mean(&ends)].into_iter().flatten() {
        out.extend([p.0, p.1]);
    }
    out
}

/// How clap anchors err: each IMU-side clap is an impact sample (30 Hz: ±17 ms) averaged
/// over the arms that felt it, on the arms' own fitted clocks. Set with the coverage
/// factors on the calibration seeds (see `anchors`): the typical bound then covered the
/// recorder's true median error in every session of seeds 200–204.
const CLAP_PRIOR: Prior = Prior {
    anchor_sd_s: 0.006,
    floor_s: 0.002,
};

/// Fits the audio clock to the session clock from the clap pairs heard at its start and
/// end, with the fit's stated uncertainty (seconds; `drift_bound_ppm` bounds what an
/// offset-only fit, from the opening claps alone, cannot see); `Err` says what was
/// missing.
pub fn align(
    audio: &Audio,
    session_claps: &[f64],
    drift_bound_ppm: f64,
) -> Result<(Fit, Uncertainty), Unaligned> {
    if session_claps.len() < 2 {
        return Err(Unaligned::NoImuClaps);
    }
    let end = audio.time(audio.samples.len());
    let heard_start = pairs(&onsets(audio, audio.start_s, audio.start_s + 90.0));
    let heard_end = pairs(&onsets(audio, end - 90.0, end));
    let mut matched: Vec<(f64, f64)> = Vec::new();
    if let Some(p) = heard_start.first() {
        matched.push((p.0, session_claps[0]));
        matched.push((p.1, session_claps[1]));
    } else {
        return Err(Unaligned::NoOpeningClaps {
            file: audio.source.clone(),
        });
    }
    if session_claps.len() >= 4 {
        // The closing pair is looked for where the opening pair says it must be heard,
        // within the drift the bound allows (and with the same spacing): the closing block
        // also holds a jump, whose landing can sound like a clap.
        let offset = 0.5 * ((matched[0].1 - matched[0].0) + (matched[1].1 - matched[1].0));
        let expected = session_claps[2] - offset;
        let band = drift_bound_ppm * 1e-6 * (expected - matched[0].0).abs() + 0.05;
        let spacing = session_claps[3] - session_claps[2];
        if let Some(p) = heard_end
            .iter()
            .filter(|p| p.0 > matched[0].0 + 30.0)
            .filter(|p| ((p.1 - p.0) - spacing).abs() < 0.03 && (p.0 - expected).abs() <= band)
            .min_by(|a, b| (a.0 - expected).abs().total_cmp(&(b.0 - expected).abs()))
        {
            matched.push((p.0, session_claps[2]));
            matched.push((p.1, session_claps[3]));
        }
    }
    let offset_only = matched.len() < 4;
    let f = if offset_only {
        // Two claps 0.4 s apart say nothing about drift: offset only.
        let offset = matched.iter().map(|(d, s)| s - d).sum::<f64>() / matched.len() as f64;
        let model = ClockModel::shift(offset);
        Fit {
            model,
            events: matched.len(),
            rejected: 0,
            residuals_s: matched
                .iter()
                .map(|&(d, s)| s - model.to_session(d))
                .collect(),
        }
    } else {
        fit(&matched, 0.03).ok_or_else(|| Unaligned::NoClapFit {
            file: audio.source.clone(),
        })?
    };
    // The two claps of a pair share their errors (the same arms, the same instant of the
    // fit): as evidence they are one anchor, at their mean.
    let anchors: Vec<(f64, f64)> = matched
        .chunks(2)
        .map(|p| (0.5 * (p[0].0 + p[1].0), 0.5 * (p[0].1 + p[1].1)))
        .collect();
    let u = line_uncertainty(
        &anchors,
        &f.model,
        offset_only,
        CLAP_PRIOR,
        (audio.start_s, end),
        drift_bound_ppm,
    );
    Ok((f, u))
}
