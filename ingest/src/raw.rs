//! What every IMU reader produces: one sensor's samples on its own device clock, as read,
//! with everything odd about them counted.

use narrated_dataset::ChannelGroup;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// A recoverable oddity, kept for the quality report (never silently dropped).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Warning {
    /// The file concerned.
    pub file: String,
    /// 1-based line, where it applies.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub line: Option<usize>,
    /// What happened and what ingest did about it.
    pub message: String,
}

/// A run of lost packets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Gap {
    /// Unwrapped counter of the last packet before the gap.
    pub after_counter: u64,
    /// Packets missing.
    pub missing: u64,
}

/// Counts of what a reader found.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RawStats {
    /// Data rows read.
    pub rows: usize,
    /// All-zero rows skipped (some DOT firmware writes one first).
    pub zero_rows: usize,
    /// Duplicated packets dropped.
    pub duplicates: usize,
    /// Gaps in the packet counter.
    pub gaps: Vec<Gap>,
    /// Packets lost in all gaps.
    pub dropped_packets: u64,
    /// Rows with NaN or infinite values (kept, masked).
    pub non_finite_rows: usize,
    /// Rate declared by the file, Hz (e.g. `OutputRate: 30Hz`).
    pub declared_rate_hz: Option<f64>,
    /// Rate measured from the device timestamps, Hz.
    pub measured_rate_hz: Option<f64>,
}

/// One sensor's samples as read, on its device clock.
#[derive(Clone, Debug, Default)]
pub struct RawImu {
    /// The file read.
    pub source: PathBuf,
    /// Device identity (DOT `DeviceTag`, MCAP topic, generic CSV file stem).
    pub device: String,
    /// File-level metadata (DOT preamble keys and values).
    pub metadata: BTreeMap<String, String>,
    /// Channel groups present, canonical order.
    pub groups: Vec<ChannelGroup>,
    /// Units the source used, per group code (`gyr` → `deg/s`), before conversion to SI.
    pub source_units: BTreeMap<String, String>,
    /// Device time of each sample, seconds, unwrapped and strictly increasing.
    pub device_time_s: Vec<f64>,
    /// Packet counter of each sample, unwrapped (synthesized 0.. when the format has none).
    pub counter: Vec<u64>,
    /// One column per axis of every present group (canonical order), SI units.
    pub columns: Vec<Vec<f32>>,
    /// Whether each sample's values are all finite.
    pub valid: Vec<bool>,
    /// What was found.
    pub stats: RawStats,
    /// Recoverable oddities.
    pub warnings: Vec<Warning>,
    /// The file's label column, where its mapping names one.
    pub labels: Option<Labels>,
    /// The clock the device times come from, where streams share one (the devices of
    /// one file): streams with the same id are synchronized together, never to each other.
    pub clock: Option<String>,
}

/// A label column as read: the mapping and the runs of codes on the device clock.
#[derive(Clone, Debug)]
pub struct Labels {
    /// The `[labels]` table it was read with.
    pub map: crate::formats::labels::LabelMap,
    /// Runs of equal codes, in time order.
    pub runs: Vec<crate::formats::labels::LabelRun>,
}

impl RawImu {
    /// The column of `group`'s `axis`-th axis, if present.
    #[must_use]
    pub fn column(&self, group: ChannelGroup, axis: usize) -> Option<&[f32]> {
        let mut offset = 0;
        for g in &self.groups {
            if *g == group {
                return self.columns.get(offset + axis).map(Vec::as_slice);
            }
            offset += g.axes().len();
        }
        None
    }

    /// Number of samples.
    #[must_use]
    pub fn len(&self) -> usize {
        self.device_time_s.len()
    }

    /// Whether there are no samples.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.device_time_s.is_empty()
    }

    /// Measures the sample rate (median interval) and records it.
    pub fn measure_rate(&mut self) {
        let steps: Vec<f64> = self.device_time_s.windows(2).map(|w| w[1] - w[0]).collect();
        if let Some(rate) = rate_from_steps(&steps) {
            self.stats.measured_rate_hz = Some(rate);
        }
    }
}

/// The sampling rate of a clock's steps: samples over span across the regular steps (those
/// within 1.5 median steps, so a gap does not stretch the span). Timestamps quantized to
/// a coarser tick than the period (64 Hz in whole milliseconds steps 15, 16, 16, 16 ms)
/// give the true rate this way, where the median step would give 62.5 Hz.
#[must_use]
pub fn rate_from_steps(steps: &[f64]) -> Option<f64> {
    let mut sorted: Vec<f64> = steps.iter().copied().filter(|d| *d > 0.0).collect();
    if sorted.is_empty() {
        return None;
    }
    let mid = sorted.len() / 2;
    let median = *sorted.select_nth_unstable_by(mid, f64::total_cmp).1;
    let (n, span) = steps
        .iter()
        .filter(|d| **d > 0.0 && **d <= 1.5 * median)
        .fold((0usize, 0.0), |(n, span), d| (n + 1, span + d));
    (span > 0.0).then(|| n as f64 / span)
}

#[cfg(test)]
mod tests {
    use super::rate_from_steps;

    #[test]
    fn quantized_timestamps_give_the_true_rate_and_gaps_do_not_lower_it() {
        // 64 Hz written in whole milliseconds, with one lost sample.
        let mut t: Vec<f64> = (0..6400)
            .map(|k| (f64::from(k) * 1000.0 / 64.0).round() / 1000.0)
            .collect();
        t.remove(3000);
        let steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
        let rate = rate_from_steps(&steps).unwrap();
        assert!((rate - 64.0).abs() < 0.01, "{rate}");
        assert_eq!(rate_from_steps(&[]), None);
        assert_eq!(rate_from_steps(&[0.0, 0.0]), None);
    }
}
