//! Sync events in IMU streams: impacts (jump landings, hand claps) — samples whose
//! specific force departs from gravity far more than any movement does, at a local
//! maximum.

use crate::RawImu;
use narrated_dataset::ChannelGroup;

/// Standard gravity, m/s².
pub const G: f32 = 9.81;

/// A sharp acceleration event on a device clock.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Impact {
    /// Device time, seconds.
    pub t: f64,
    /// Peak |a − g| (or |free acc|), m/s².
    pub magnitude: f32,
    /// Whether the preceding 0.1–0.3 s read like free fall (a jump landing).
    pub after_free_fall: bool,
}

/// The deviation from rest of every sample: `||acc| − g|` when the accelerometer is
/// there, else `|free acc|`; 0 for masked samples.
#[must_use]
pub fn deviation(raw: &RawImu) -> Vec<f32> {
    let cols = |g: ChannelGroup| {
        (0..3)
            .map(|a| raw.column(g, a))
            .collect::<Option<Vec<&[f32]>>>()
    };
    let (cols, with_gravity) = match (cols(ChannelGroup::Acc), cols(ChannelGroup::FreeAcc)) {
        (Some(c), _) => (c, true),
        (None, Some(c)) => (c, false),
        _ => return vec![0.0; raw.len()],
    };
    (0..raw.len())
        .map(|k| {
            if !raw.valid[k] {
                return 0.0;
            }
            let n = (cols[0][k].powi(2) + cols[1][k].powi(2) + cols[2][k].powi(2)).sqrt();
            if with_gravity { (n - G).abs() } else { n }
        })
        .collect()
}

/// The magnitude of specific force (free fall reads ≈ 0); `None` without an accelerometer.
fn magnitude(raw: &RawImu, k: usize) -> Option<f32> {
    let x = raw.column(ChannelGroup::Acc, 0)?[k];
    let y = raw.column(ChannelGroup::Acc, 1)?[k];
    let z = raw.column(ChannelGroup::Acc, 2)?[k];
    Some((x * x + y * y + z * z).sqrt())
}

/// Impacts stronger than `threshold` m/s², each the maximum within ±`separation` s.
#[must_use]
pub fn impacts(raw: &RawImu, threshold: f32, separation: f64) -> Vec<Impact> {
    let dev = deviation(raw);
    let t = &raw.device_time_s;
    let mut out: Vec<Impact> = Vec::new();
    for k in 0..dev.len() {
        if dev[k] < threshold {
            continue;
        }
        let lo = t.partition_point(|&x| x < t[k] - separation);
        let hi = t.partition_point(|&x| x <= t[k] + separation);
        if (lo..hi).any(|j| dev[j] > dev[k] || (dev[j] == dev[k] && j < k)) {
            continue;
        }
        let ff_lo = t.partition_point(|&x| x < t[k] - 0.25);
        let ff_hi = t.partition_point(|&x| x < t[k] - 0.06);
        let after_free_fall =
            ff_hi > ff_lo && (ff_lo..ff_hi).all(|j| magnitude(raw, j).is_some_and(|m| m < 3.0));
        out.push(Impact {
            t: t[k],
            magnitude: dev[k],
            after_free_fall,
        });
    }
    out
}
