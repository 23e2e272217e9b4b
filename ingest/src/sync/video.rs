//! Cameras without a sound track: synchronized by their motion instead of the claps.
//!
//! A camera's motion energy (the mean absolute luma change per frame) rises whenever the
//! participant moves, exactly when the body-worn sensors feel it. The whole-body envelope
//! — every synchronized IMU's `||acc| − g|` binned onto a 30 Hz session grid and summed —
//! is cross-correlated with the motion energy around the opening sync gestures (±30 s
//! search, frame steps, then sub-frame refinement) and again around the closing ones
//! (±0.5 s around the first answer); the two anchors give offset and drift, one gives
//! offset only. This is coarser than clap onsets (1 ms): expect errors of a fraction of
//! a frame, and a report that says the camera was synchronized by motion.

use super::Unaligned;
use super::anchors::{Prior, Uncertainty, line_uncertainty};
use super::model::{ClockModel, Fit, fit};
use super::xcorr::{Envelope, best_shift};
use crate::RawImu;

/// Bin width of the session envelope, seconds.
const BIN_S: f64 = 1.0 / 30.0;
/// Length of the correlation windows, seconds.
const WINDOW_S: f64 = 40.0;

/// The whole-body envelope on the session clock from synchronized streams.
#[must_use]
pub fn session_envelope(streams: &[(&RawImu, ClockModel)], duration: f64) -> Envelope<'static> {
    let n = (duration / BIN_S).ceil() as usize + 1;
    let mut v = vec![0.0f32; n];
    for (raw, model) in streams {
        let mut bins = vec![0.0f32; n];
        for (t, d) in raw.device_time_s.iter().zip(super::events::deviation(raw)) {
            let k = (model.to_session(*t) / BIN_S).round();
            if k >= 0.0 && (k as usize) < n {
                let b = &mut bins[k as usize];
                *b = b.max(d.min(25.0));
            }
        }
        for (a, b) in v.iter_mut().zip(bins) {
            *a += b;
        }
    }
    Envelope::from_series((0..n).map(|k| k as f64 * BIN_S).collect(), v)
}

/// How motion anchors of a camera err: a frame is 40 ms, and motion energy is a frame
/// difference smeared over the movement (calibrated on seeds 200–204 like the others:
/// silent cameras were 15–75 ms off at the median there).
const MOTION_PRIOR: Prior = Prior {
    anchor_sd_s: 0.045,
    floor_s: 0.01,
};

/// The camera's clock model from its frame times (media clock) and motion energy, with
/// its stated uncertainty (seconds).
pub fn align(
    session: &Envelope<'_>,
    frame_times: &[f64],
    energy: &[f32],
    duration: f64,
    drift_bound_ppm: f64,
) -> Result<(Fit, Uncertainty), Unaligned> {
    // Frame k's energy is the change since frame k − 1: it belongs to the middle of the
    // interval between them, half a frame before frame k's time.
    let half = frame_times.windows(2).map(|w| w[1] - w[0]).sum::<f64>()
        / (2.0 * (frame_times.len().max(2) - 1) as f64);
    let camera = Envelope::from_series(
        frame_times.iter().map(|t| t - half).collect(),
        energy.to_vec(),
    );
    let window = WINDOW_S.min(duration);
    // `best_shift` finds δ with camera time = session time + δ over a session window.
    let opening =
        best_shift(session, &camera, 0.0, window, 0.0, 30.0).ok_or(Unaligned::NoMotionOverlap)?;
    let (first, c1) = (opening.shift_s, opening.corr);
    if c1 < 0.3 {
        return Err(Unaligned::WeakMotion { corr: c1 });
    }
    let mut pairs = vec![(window / 2.0 + first, window / 2.0)];
    if duration > 3.0 * window
        && let Some(closing) = best_shift(session, &camera, duration - window, duration, first, 0.5)
        && closing.corr >= 0.3
    {
        let s = duration - window / 2.0;
        pairs.push((s + closing.shift_s, s));
    }
    let f = fit(&pairs, 0.05).ok_or(Unaligned::NoMotionFit)?;
    let span = (
        frame_times.first().copied().unwrap_or(0.0),
        frame_times.last().copied().unwrap_or(0.0),
    );
    let u = line_uncertainty(
        &pairs,
        &f.model,
        pairs.len() < 2,
        MOTION_PRIOR,
        span,
        drift_bound_ppm,
    );
    Ok((f, u))
}
