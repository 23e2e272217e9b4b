//! Temporal localization from a closed-set model, the way a window classifier is turned
//! into a timeline: consecutive windows of one session predicted as the same class (other
//! than `other`) merge into one interval, from the first window's start to the last one's
//! end, scored by the mean probability of that class over the run. The intervals are
//! scored against the part's expert intervals with the class-agnostic detection measures
//! of stage 2 (`segmenter::eval::scores`), the output threshold chosen on validation as
//! for stage 2 and its sliding-window baseline — so the rows compare.

use super::windows::{Interval, WindowSet};
use narrated_eval::metrics::detection::{GtEvent, PredEvent};

/// The merged intervals of `set` (in session then time order) given each window's
/// predicted class and its probability.
#[must_use]
pub fn intervals(set: &WindowSet, pred: &[(i64, f32)], other: usize) -> Vec<PredEvent> {
    let mut out = Vec::new();
    let mut k = 0;
    while k < set.len() {
        let (class, _) = pred[k];
        let mut j = k;
        while j + 1 < set.len()
            && pred[j + 1].0 == class
            && set.meta[j + 1].session == set.meta[k].session
            && set.meta[j + 1].start_ns < set.meta[j].end_ns
        {
            j += 1;
        }
        if class != other as i64 {
            let mean = (k..=j).map(|i| f64::from(pred[i].1)).sum::<f64>() / (j + 1 - k) as f64;
            out.push(PredEvent {
                session: set.meta[k].session.clone(),
                start: set.meta[k].start_ns as f64 * 1e-9,
                end: set.meta[j].end_ns as f64 * 1e-9,
                score: mean,
            });
        }
        k = j + 1;
    }
    out
}

/// The expert intervals as detection ground truth (seconds on the session clock).
#[must_use]
pub fn ground_truth(intervals: &[Interval]) -> Vec<GtEvent> {
    intervals
        .iter()
        .map(|iv| GtEvent {
            session: iv.session.clone(),
            start: iv.start_ns as f64 * 1e-9,
            end: iv.end_ns as f64 * 1e-9,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baselines::closed_set::windows::WindowMeta;

    #[test]
    fn runs_of_one_class_merge_within_a_session_and_other_is_background() {
        let w = |session: &str, s: i64| WindowMeta {
            session: session.into(),
            participant: String::new(),
            start_ns: s * 1_000_000_000,
            end_ns: (s + 2) * 1_000_000_000,
        };
        let set = WindowSet {
            meta: vec![
                w("a", 0),
                w("a", 1),
                w("a", 2),
                w("a", 3),
                w("b", 0),
                w("b", 1),
            ],
            ..WindowSet::default()
        };
        let pred = [(1, 0.8), (1, 0.6), (2, 0.9), (0, 0.5), (0, 0.7), (0, 0.9)];
        let got = intervals(&set, &pred, 2);
        let spans: Vec<(&str, f64, f64)> = got
            .iter()
            .map(|p| (p.session.as_str(), p.start, p.end))
            .collect();
        assert_eq!(
            spans,
            [("a", 0.0, 3.0), ("a", 3.0, 5.0), ("b", 0.0, 3.0)],
            "`other` (2) is no event; a session ends a run"
        );
        assert!((got[0].score - 0.7).abs() < 1e-6 && (got[2].score - 0.8).abs() < 1e-6);
    }
}
