//! Aligning IMU streams: every stream's clock mapped onto the reference stream's.
//!
//! The protocol's jumps land on every sensor at once. For each stream:
//! 1. coarse: recordings start within seconds of each other, so first samples align the
//!    clocks to a few seconds;
//! 2. the opening and closing sync jumps (impacts after free fall) of the reference are
//!    found in the stream near their coarse positions — two events give offset and drift;
//! 3. every other impact the reference saw (jumps during the session) is matched in time
//!    order, the model refitted after each match, so drift never outruns the window;
//! 4. a least-squares fit with outlier rejection gives the final model and residuals.

use super::events::{Impact, impacts};
use super::model::{ClockModel, Fit, fit};
use super::xcorr::{Envelope, best_shift};
use crate::RawImu;
use serde::Serialize;

/// Impacts weaker than this (m/s² away from gravity) are ordinary movement.
pub const IMPACT_THRESHOLD: f32 = 20.0;
const OUTLIER_TOLERANCE_S: f64 = 0.025;

/// One matched sync event.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MatchedEvent {
    /// What it was.
    pub kind: &'static str,
    /// On the stream's own clock, seconds.
    pub device_s: f64,
    /// On the session clock (the reference's), seconds.
    pub session_s: f64,
}

/// The synchronization of one stream.
#[derive(Clone, Debug, Serialize)]
pub struct StreamSync {
    /// Device identity.
    pub device: String,
    /// The clock model and its residuals.
    pub fit: Fit,
    /// Events used for the fit.
    pub events: Vec<MatchedEvent>,
    /// 0–1: how much to trust the model (events, residuals).
    pub confidence: f64,
}

/// The session clock: the reference stream's device clock, zero at its first sample.
#[must_use]
pub fn reference_model(reference: &RawImu) -> ClockModel {
    ClockModel::shift(-reference.device_time_s.first().copied().unwrap_or(0.0))
}

/// Everything about the reference that aligning a stream needs, computed once per session.
pub struct Aligner<'a> {
    reference: &'a RawImu,
    model: ClockModel,
    jumps: Vec<Impact>,
    envelope: Envelope<'a>,
}

impl<'a> Aligner<'a> {
    /// Prepares alignment to `reference` (its clock becomes the session clock).
    #[must_use]
    pub fn new(reference: &'a RawImu) -> Self {
        let jumps = impacts(reference, IMPACT_THRESHOLD, 0.25)
            .into_iter()
            .filter(|i| i.after_free_fall)
            .collect();
        Self {
            reference,
            model: reference_model(reference),
            jumps,
            envelope: Envelope::new(reference),
        }
    }

    /// Synchronizes `stream` to the reference; `Err` names what could not be found.
    ///
    /// Anchors come from cross-correlating motion envelopes in 40 s windows every 4 minutes
    /// (and one at the very end): the first searched ±4 s around the first-sample alignment,
    /// each later one ±0.25 s around the model fitted so far, so drift never outruns the
    /// search. A least-squares fit with outlier rejection over the anchors gives the model.
    pub fn align(&self, stream: &RawImu) -> Result<StreamSync, String> {
        let (reference, ref_model, jumps, renv) =
            (self.reference, self.model, &self.jumps, &self.envelope);
        let (r0, r1) = (
            reference.device_time_s[0],
            *reference.device_time_s.last().unwrap_or(&0.0),
        );
        if std::ptr::eq(reference, stream) {
            let events: Vec<MatchedEvent> = jumps
                .iter()
                .map(|j| MatchedEvent {
                    kind: "jump",
                    device_s: j.t,
                    session_s: ref_model.to_session(j.t),
                })
                .collect();
            let fit = Fit {
                model: ref_model,
                events: events.len(),
                rejected: 0,
                residuals_s: vec![0.0; events.len()],
            };
            return Ok(StreamSync {
                device: stream.device.clone(),
                fit,
                events,
                confidence: 1.0,
            });
        }
        if jumps.is_empty() && r1 - r0 < 60.0 {
            return Err(format!(
                "no sync jump and too little motion in {}",
                reference.source.display()
            ));
        }
        let senv = Envelope::new(stream);
        let width = 40.0f64.min(r1 - r0 - 4.0);
        let mut windows: Vec<(f64, f64)> = Vec::new();
        // Sync blocks open and close the session, so the first and last windows hold sharp
        // whole-body events; windows between (every 4 minutes) track drift in long sessions.
        let step = 240.0;
        let mut from = r0 + 2.0;
        while from + width <= r1 - 2.0 {
            windows.push((from, from + width));
            from += step;
        }
        if windows.last().is_none_or(|w| w.1 < r1 - 2.0 - 1.0) {
            windows.push((r1 - 2.0 - width, r1 - 2.0));
        }
        let coarse = stream.device_time_s[0] - r0;
        let mut pairs: Vec<(f64, f64)> = Vec::new();
        let mut events = Vec::new();
        let mut model: Option<ClockModel> = None;
        for (k, &(a, b)) in windows.iter().enumerate() {
            let mid = 0.5 * (a + b);
            let (guess, half) = match model {
                Some(m) => (m.to_device(ref_model.to_session(mid)) - mid, 0.25),
                None => (coarse, if k == 0 { 4.0 } else { 0.5 }),
            };
            let Some((shift, c)) = best_shift(renv, &senv, a, b, guess, half) else {
                continue;
            };
            if c < 0.3 {
                continue;
            }
            pairs.push((mid + shift, ref_model.to_session(mid)));
            events.push(MatchedEvent {
                kind: "motion",
                device_s: mid + shift,
                session_s: ref_model.to_session(mid),
            });
            model = fit(&pairs, OUTLIER_TOLERANCE_S).map(|f| f.model);
        }
        let f = fit(&pairs, 0.01).ok_or_else(|| {
            format!(
                "{}: its motion matches the reference nowhere",
                stream.source.display()
            )
        })?;
        let rms =
            (f.residuals_s.iter().map(|r| r * r).sum::<f64>() / f.residuals_s.len() as f64).sqrt();
        let confidence = ((f.events as f64) / 3.0).min(1.0) * (-rms / 0.02).exp();
        Ok(StreamSync {
            device: stream.device.clone(),
            fit: f,
            events,
            confidence,
        })
    }
}
