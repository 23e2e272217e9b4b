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
    /// Its sample index.
    pub k: usize,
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
            k,
            magnitude: dev[k],
            after_free_fall,
        });
    }
    out
}

/// The least angular-velocity step (rad/s) across an impact that times its contact.
const MIN_STEP: f32 = 0.5;

/// The contact instant (device seconds) of the impact at sample `k`, to a fraction of a
/// sample, or the sample's time where the stream cannot say.
///
/// An impact stops or reverses the limb's rotation at the contact: the gyroscope steps
/// from `ω_before` (sample `k − 1`) to `ω_after` (`k + 1`), and sample `k`, the mean of its
/// period, reads `f·ω_before + (1 − f)·ω_after` with `f` the part of the period before the
/// contact. The impulse itself lands wholly in sample `k` and says nothing finer, which
/// left every clap uncertain by ±½ sample (±17 ms at 30 Hz) — the error the audio path
/// inherited. A sample's time names the middle of its period (a boxcar's group delay:
/// Movella's strapdown increments, the simulator's means).
#[must_use]
pub fn contact_time(raw: &RawImu, k: usize) -> f64 {
    let t = &raw.device_time_s;
    let Some(cols) = (0..3)
        .map(|a| raw.column(ChannelGroup::Gyr, a))
        .collect::<Option<Vec<&[f32]>>>()
    else {
        return t[k];
    };
    if k == 0 || k + 1 >= raw.len() || !(raw.valid[k - 1] && raw.valid[k] && raw.valid[k + 1]) {
        return t[k];
    }
    let (before, after) = (t[k] - t[k - 1], t[k + 1] - t[k]);
    if (before - after).abs() > 0.25 * before {
        return t[k]; // a dropped sample beside the impact
    }
    let w = |j: usize| [cols[0][j], cols[1][j], cols[2][j]];
    let (b, m, a) = (w(k - 1), w(k), w(k + 1));
    let d: [f32; 3] = std::array::from_fn(|i| b[i] - a[i]);
    let dd: f32 = d.iter().map(|x| x * x).sum();
    if dd < MIN_STEP * MIN_STEP {
        return t[k];
    }
    let f = (0..3).map(|i| (m[i] - a[i]) * d[i]).sum::<f32>() / dd;
    let dt = 0.5 * (before + after);
    t[k] + (f64::from(f.clamp(0.0, 1.0)) - 0.5) * dt
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 30 Hz gyroscope whose rotation reverses (a clap's bounce) or stops at `contact`
    /// s, each sample the mean over its centred period.
    fn clap(contact: f64, after: f32) -> RawImu {
        let n = 60;
        let t: Vec<f64> = (0..n).map(|i| 50.0 + i as f64 / 30.0).collect();
        let half = 0.5 / 30.0;
        let z: Vec<f32> = t
            .iter()
            .map(|&s| {
                let (a, b) = (s - 50.0 - half, s - 50.0 + half);
                let before = ((contact.min(b) - a).max(0.0) / (b - a)) as f32;
                before * 4.0 + (1.0 - before) * after
            })
            .collect();
        RawImu {
            groups: vec![ChannelGroup::Gyr],
            device_time_s: t,
            counter: (0..n as u64).collect(),
            columns: vec![vec![0.0; n], vec![0.3; n], z],
            valid: vec![true; n],
            ..RawImu::default()
        }
    }

    #[test]
    fn a_contact_is_timed_to_a_fraction_of_a_sample_by_the_rotation_it_stops() {
        for (contact, after) in [(1.0101, -4.0), (1.0101, 0.0), (0.9841, -2.5), (1.0160, 0.5)] {
            let raw = clap(contact, after);
            // The sample whose period holds the contact.
            let k = ((contact * 30.0).round()) as usize;
            let err = (contact_time(&raw, k) - 50.0 - contact).abs();
            assert!(err < 1e-3, "{contact} {after}: off by {:.2} ms", err * 1e3);
        }
        // A stream without a step keeps the sample's time.
        let still = clap(5.0, 4.0);
        assert!((contact_time(&still, 30) - still.device_time_s[30]).abs() < 1e-12);
    }
}
