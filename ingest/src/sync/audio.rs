//! Aligning audio (the recorder, the camera's microphone) through the sync claps: sharp
//! onsets in the sound, hand impacts in the arm IMUs.

use super::Unaligned;
use super::anchors::{Prior, Uncertainty, line_uncertainty};
use super::gestures::{arm_claps, median, pairs};
use super::model::{ClockModel, Fit, fit};
use crate::RawImu;
use crate::media::{Audio, onsets};

/// The sync claps on the session clock, from every synchronized arm IMU: the opening and
/// closing double claps ([`arm_claps`]), each instant the median over the arms that felt
/// it (one arm whose clock is off — [`super::gestures::cross_check`] says which — moves a
/// median of three or more not at all, where it moved a mean by a share of its error).
#[must_use]
pub fn imu_claps(arms: &[(&RawImu, ClockModel)], duration: f64) -> Vec<f64> {
    let felt = arm_claps(arms, duration);
    let mut out = Vec::new();
    for block in 0..2 {
        let seen: Vec<(f64, f64)> = felt.iter().filter_map(|c| c[block]).collect();
        if !seen.is_empty() {
            out.push(median(seen.iter().map(|p| p.0).collect()));
            out.push(median(seen.iter().map(|p| p.1).collect()));
        }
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
        } else {
            tracing::debug!(file = %audio.source.display(), expected, band, spacing, end, heard = ?heard_end, onsets = ?onsets(audio, end - 90.0, end), "closing claps not heard");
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
