//! Arm recordings with known claps, and fitted clocks, for the gestures' tests.

use super::ARMS;
use crate::RawImu;
use crate::sync::events::G;
use crate::sync::model::ClockModel;
use narrated_dataset::sync::{Fit, StreamSync};
use narrated_dataset::{BodyPosition, ChannelGroup};

pub(super) const DURATION: f64 = 200.0;
/// Session instants of the opening and closing double claps.
pub(super) const CLAPS: [f64; 4] = [10.013, 10.413, 180.021, 180.421];

/// A 30 Hz arm stream whose device clock is the session's plus `device_offset`, feeling
/// every clap: an impulse in the accelerometer, a reversal of the rotation in the gyro.
pub(super) fn arm(device_offset: f64) -> RawImu {
    let n = (DURATION * 30.0) as usize;
    let session: Vec<f64> = (0..n).map(|i| i as f64 / 30.0).collect();
    let half = 0.5 / 30.0;
    let mut acc_z = vec![G; n];
    let mut gyr_z = vec![0.0; n];
    for (k, &s) in session.iter().enumerate() {
        let c = CLAPS
            .iter()
            .copied()
            .min_by(|a, b| (a - s).abs().total_cmp(&(b - s).abs()))
            .unwrap_or(0.0);
        let before = ((c - (s - half)) / (2.0 * half)).clamp(0.0, 1.0) as f32;
        gyr_z[k] = 4.0 * before - 4.0 * (1.0 - before);
        if (s - c).abs() <= half {
            acc_z[k] += 40.0;
        }
    }
    RawImu {
        source: format!("arm{device_offset}.csv").into(),
        groups: vec![ChannelGroup::Acc, ChannelGroup::Gyr],
        device_time_s: session.iter().map(|s| s + device_offset).collect(),
        counter: (0..n as u64).collect(),
        columns: vec![
            vec![0.0; n],
            vec![0.0; n],
            acc_z,
            vec![0.0; n],
            vec![0.0; n],
            gyr_z,
        ],
        valid: vec![true; n],
        ..RawImu::default()
    }
}

/// The recordings as the arms, in [`ARMS`] order.
pub(super) fn as_arms(raws: &[RawImu]) -> Vec<(BodyPosition, &RawImu)> {
    ARMS.iter().copied().zip(raws).collect()
}

pub(super) fn synced(offset_s: f64) -> StreamSync {
    StreamSync {
        device: String::new(),
        fit: Fit {
            model: ClockModel::shift(offset_s),
            events: 7,
            rejected: 0,
            residuals_s: Vec::new(),
        },
        anchors: Vec::new(),
        uncertainty_ms: 3.0,
        uncertainty_max_ms: 8.0,
        notes: Vec::new(),
        correction: None,
    }
}
