//! Still vs moving from the camera's per-frame motion energy (`video.json`, written by
//! ingest: mean absolute frame difference at reduced resolution, on the session clock).
//!
//! Energy is averaged over 1 s epochs; an epoch is `moving` when its mean exceeds a
//! threshold, else `still`. The right threshold is a property of the camera and scene (the
//! noise floor of a still scene, the size of the person in frame); the default,
//! [`MOVING_THRESHOLD`], separates lying, reading and typing (≤ 3·10⁻⁵) from walking,
//! picking and sitting down (≥ 1·10⁻⁴) on the simulated camera — set your own with
//! `--video-threshold`. Confidence grows with the ratio to the threshold; runs merge.

use narrated_dataset::{Interval, Timestamp, WeakLabel};

/// Mean motion energy above which an epoch is `moving`.
pub const MOVING_THRESHOLD: f64 = 6e-5;

/// Labels from frame times (s, session clock) and their motion energy.
#[must_use]
pub fn label(frame_times_s: &[f64], energy: &[f64], threshold: f64) -> Vec<WeakLabel> {
    let (Some(&first), Some(&last)) = (frame_times_s.first(), frame_times_s.last()) else {
        return Vec::new();
    };
    let start = first.max(0.0).floor();
    let epochs = ((last - start).max(0.0)).floor() as usize;
    let mut sums = vec![(0.0, 0usize); epochs];
    for (t, e) in frame_times_s.iter().zip(energy) {
        let k = (t - start).floor();
        if k >= 0.0 && (k as usize) < epochs && e.is_finite() {
            sums[k as usize].0 += e;
            sums[k as usize].1 += 1;
        }
    }
    let mut out: Vec<WeakLabel> = Vec::new();
    for (k, (s, n)) in sums.into_iter().enumerate() {
        if n == 0 {
            continue;
        }
        let mean = s / n as f64;
        let moving = mean > threshold;
        let ratio = if moving {
            mean / threshold
        } else {
            threshold / mean.max(1e-12)
        };
        let conf = (0.5 + 0.5 * ((ratio - 1.0).min(1.0))) as f32;
        let label = if moving { "moving" } else { "still" };
        let (a, b) = (start + k as f64, start + k as f64 + 1.0);
        if let Some(prev) = out.last_mut()
            && prev.label == label
            && (prev.interval.end.as_secs_f64() - a).abs() < 1e-6
        {
            let len = prev.interval.duration().as_secs_f64();
            prev.confidence =
                ((f64::from(prev.confidence) * len + f64::from(conf)) / (len + 1.0)) as f32;
            prev.interval = Interval::new(prev.interval.start, Timestamp::from_secs_f64(b));
            continue;
        }
        out.push(WeakLabel {
            source: "video.motion".into(),
            interval: Interval::from_secs(a, b),
            label: label.into(),
            class_key: None,
            confidence: conf,
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_above_the_threshold_move_and_runs_merge() {
        // 30 fps for 4 s: still, still, moving, moving.
        let times: Vec<f64> = (0..120).map(|i| f64::from(i) / 30.0).collect();
        let energy: Vec<f64> = times
            .iter()
            .map(|t| if *t < 2.0 { 1e-5 } else { 4e-4 })
            .collect();
        let labels = label(&times, &energy, 1e-4);
        assert_eq!(labels.len(), 2, "{labels:?}");
        assert_eq!(
            (labels[0].label.as_str(), labels[1].label.as_str()),
            ("still", "moving")
        );
        assert_eq!(labels[0].interval, Interval::from_secs(0.0, 2.0));
        assert_eq!(labels[1].interval, Interval::from_secs(2.0, 3.0));
        assert!((labels[1].confidence - 1.0).abs() < 1e-6);
    }
}
