//! The true synchronization error of a simulated session (`narrated ingest --truth-from`).
//!
//! Reads only the clocks of the simulator's `truth.json` (every stream's
//! `device = offset + session · (1 + drift)`), and judges every fitted model the way a
//! sync test must when the session clock itself is arbitrary: each stream's model is
//! applied to its true device times of the same instants (every second of its
//! recording), one affine map true → session is fitted over all IMU streams together,
//! and a stream's error is its deviation from that map. A constant offset or rate shared
//! by every stream is no error; one stream off the others is. The map is refitted without
//! streams whose median error exceeds [`OUTLIER_MS`] (at most a third of them), so that
//! one stream half a second off is that stream's error alone, not 1/15 of it in every
//! other stream's.

use super::model::ClockModel;
use crate::Result;
use narrated_dataset::BodyPosition;
use serde::Serialize;
use std::path::{Path, PathBuf};

pub use narrated_dataset::truth::{TrueClock, TrueImu, TrueMedia};

/// The true clocks of one simulated session.
#[derive(Debug)]
pub struct TrueClocks {
    /// Session length, seconds.
    pub duration_s: f64,
    /// Every IMU.
    pub imu: Vec<TrueImu>,
    /// The camera.
    pub video: Option<TrueMedia>,
    /// The separate recorder.
    pub audio_recorder: Option<TrueMedia>,
    /// Where they were read from.
    pub source: PathBuf,
}

impl TrueClocks {
    /// Reads the clocks of a `truth.json`; a missing or malformed field is an error
    /// naming the file.
    pub fn read(path: &Path) -> Result<Self> {
        let t = narrated_dataset::truth::Truth::read(path)?;
        Ok(Self {
            duration_s: t.duration_s,
            imu: t.streams.imu,
            video: t.streams.video,
            audio_recorder: t.streams.audio_recorder,
            source: path.to_owned(),
        })
    }
}

/// Streams further than this (median, ms) from the map are left out of its fit.
pub const OUTLIER_MS: f64 = 33.0;

/// A stream's true error over its recording, milliseconds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct TrueError {
    /// Median over every second of the recording.
    pub median_ms: f64,
    /// Worst second.
    pub max_ms: f64,
}

/// The true errors of the fitted IMU models (`None` where a stream was not synchronized
/// or is not in the truth) and media models (`kind` `audio` = the recorder, `video` =
/// the camera).
#[must_use]
pub fn errors(
    truth: &TrueClocks,
    imu: &[(BodyPosition, Option<ClockModel>)],
    media: &[(&str, Option<ClockModel>)],
) -> (Vec<Option<TrueError>>, Vec<Option<TrueError>>) {
    let d = truth.duration_s;
    let points = |clock: &TrueClock, model: &ClockModel, from: f64, to: f64| -> Vec<(f64, f64)> {
        (from.max(0.0).ceil() as usize..to.min(d) as usize)
            .map(|k| {
                let t = k as f64;
                (t, model.to_session(clock.device(t)))
            })
            .collect()
    };
    let imu_points: Vec<Option<Vec<(f64, f64)>>> = imu
        .iter()
        .map(|(pos, model)| {
            let spec = truth.imu.iter().find(|s| s.position == *pos)?;
            Some(points(
                &spec.clock,
                model.as_ref()?,
                spec.start_s,
                spec.end_s,
            ))
        })
        .collect();
    let fit = |use_stream: &[bool]| -> Option<(f64, f64)> {
        let all: Vec<(f64, f64)> = imu_points
            .iter()
            .zip(use_stream)
            .filter(|(_, u)| **u)
            .flat_map(|(p, _)| p.iter().flatten().copied())
            .collect();
        if all.len() < 2 {
            return None;
        }
        let n = all.len() as f64;
        let (mx, my) = all
            .iter()
            .fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
        let sxx: f64 = all.iter().map(|(x, _)| (x - mx) * (x - mx)).sum();
        let b = all.iter().map(|(x, y)| (x - mx) * (y - my)).sum::<f64>() / sxx;
        Some((my - b * mx, b))
    };
    let judge_with = |(a, b): (f64, f64), pts: &[(f64, f64)]| -> Option<TrueError> {
        let mut e: Vec<f64> = pts
            .iter()
            .map(|(t, s)| (s - (a + b * t)).abs() * 1e3)
            .collect();
        if e.is_empty() {
            return None;
        }
        e.sort_by(f64::total_cmp);
        Some(TrueError {
            median_ms: e[e.len() / 2],
            max_ms: e[e.len() - 1],
        })
    };
    let mut use_stream: Vec<bool> = imu_points.iter().map(Option::is_some).collect();
    let Some(mut map) = fit(&use_stream) else {
        return (vec![None; imu.len()], vec![None; media.len()]);
    };
    let present = use_stream.iter().filter(|u| **u).count();
    for _ in 0..3 {
        let mut by_error: Vec<(usize, f64)> = imu_points
            .iter()
            .enumerate()
            .filter_map(|(i, p)| Some((i, judge_with(map, p.as_deref()?)?.median_ms)))
            .collect();
        by_error.sort_by(|a, b| b.1.total_cmp(&a.1));
        let next: Vec<bool> = imu_points
            .iter()
            .enumerate()
            .map(|(i, p)| {
                p.is_some()
                    && !by_error
                        .iter()
                        .take(present / 3)
                        .any(|&(k, e)| k == i && e > OUTLIER_MS)
            })
            .collect();
        if next == use_stream {
            break;
        }
        use_stream = next;
        map = fit(&use_stream).unwrap_or(map);
    }
    let judge = |pts: &[(f64, f64)]| judge_with(map, pts);
    let imu_errors = imu_points
        .iter()
        .map(|p| p.as_deref().and_then(judge))
        .collect();
    let media_errors = media
        .iter()
        .map(|(kind, model)| {
            let clock = if *kind == "video" {
                &truth.video
            } else {
                &truth.audio_recorder
            };
            judge(&points(&clock.as_ref()?.clock, model.as_ref()?, 0.0, d))
        })
        .collect();
    (imu_errors, media_errors)
}
