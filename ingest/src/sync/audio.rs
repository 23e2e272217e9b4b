//! Aligning audio (the recorder, the camera's microphone) through the sync claps: sharp
//! onsets in the sound, hand impacts in the arm IMUs.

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

/// Fits the audio clock to the session clock from the clap pairs heard at its start and
/// end; `Err` says what was missing.
pub fn align(audio: &Audio, session_claps: &[f64]) -> Result<Fit, String> {
    if session_claps.len() < 2 {
        return Err("no sync claps found in the arm IMUs".into());
    }
    let end = audio.time(audio.samples.len());
    let heard_start = pairs(&onsets(audio, audio.start_s, audio.start_s + 90.0));
    let heard_end = pairs(&onsets(audio, end - 90.0, end));
    let mut matched: Vec<(f64, f64)> = Vec::new();
    if let Some(p) = heard_start.first() {
        matched.push((p.0, session_claps[0]));
        matched.push((p.1, session_claps[1]));
    } else {
        return Err(format!(
            "{}: no double clap heard in its first 90 s",
            audio.source.display()
        ));
    }
    if session_claps.len() >= 4
        && let Some(p) = heard_end.last()
        && p.0 > matched[0].0 + 30.0
    {
        matched.push((p.0, session_claps[2]));
        matched.push((p.1, session_claps[3]));
    }
    fit(&matched, 0.03).ok_or_else(|| "no fit".into())
}
