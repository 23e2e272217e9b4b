//! Resampling synchronized streams onto the session's common grid.
//!
//! Linear interpolation between the two samples around each grid instant; quaternions by
//! normalized linear interpolation on the shorter arc. A grid instant is masked (NaN,
//! `valid = false`) when it lies outside the stream, when either neighbour is invalid, or
//! when the neighbours are further apart than `max_gap_s` — gaps are never bridged.

use super::model::ClockModel;
use crate::RawImu;
use narrated_dataset::{ChannelGroup, PositionChannels, Sensor};

/// Resamples `raw` (mapped by `model`) at `grid` session times.
#[must_use]
pub fn resample(
    raw: &RawImu,
    model: &ClockModel,
    grid: &[f64],
    max_gap_s: f64,
    sensor: Sensor,
) -> PositionChannels {
    let s: Vec<f64> = raw
        .device_time_s
        .iter()
        .map(|&d| model.to_session(d))
        .collect();
    let mut columns = vec![vec![f32::NAN; grid.len()]; raw.columns.len()];
    let mut valid = vec![false; grid.len()];
    let quat_at = {
        let mut off = 0;
        let mut at = None;
        for g in &raw.groups {
            if *g == ChannelGroup::Quat {
                at = Some(off);
            }
            off += g.axes().len();
        }
        at
    };
    // A gap is longer than the limit and than 1.5 of the stream's own sampling periods
    // (a 10 Hz watch is not "gapped" between its samples).
    let limit = max_gap_s.max(raw.stats.measured_rate_hz.map_or(0.0, |r| 1.5 / r));
    let mut j = 0;
    for (k, &t) in grid.iter().enumerate() {
        while j + 1 < s.len() && s[j + 1] <= t {
            j += 1;
        }
        if s[j] > t || (j + 1 >= s.len() && (t - s[j]).abs() > 1e-9) {
            continue;
        }
        // The last sample itself is a grid instant's exact value, not a gap.
        let (a, b) = if j + 1 >= s.len() {
            (j - usize::from(j > 0), j)
        } else {
            (j, j + 1)
        };
        if s[b] - s[a] > limit || !raw.valid[a] || !raw.valid[b] {
            continue;
        }
        let w = ((t - s[a]) / (s[b] - s[a])) as f32;
        valid[k] = true;
        for (c, col) in raw.columns.iter().enumerate() {
            columns[c][k] = col[a] + (col[b] - col[a]) * w;
        }
        if let Some(q) = quat_at {
            let qa: [f32; 4] = std::array::from_fn(|i| raw.columns[q + i][a]);
            let mut qb: [f32; 4] = std::array::from_fn(|i| raw.columns[q + i][b]);
            if qa.iter().zip(&qb).map(|(x, y)| x * y).sum::<f32>() < 0.0 {
                for v in &mut qb {
                    *v = -*v;
                }
            }
            let mixed: [f32; 4] = std::array::from_fn(|i| qa[i] + (qb[i] - qa[i]) * w);
            let n = mixed.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-12);
            for (i, m) in mixed.iter().enumerate() {
                columns[q + i][k] = m / n;
            }
        }
    }
    PositionChannels {
        sensor,
        columns,
        valid,
    }
}
