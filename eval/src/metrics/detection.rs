//! Class-agnostic temporal event detection: Recall@τ, AP@τ and mAP with ActivityNet
//! semantics, and boundary error. Events are pooled over sessions; a prediction can only
//! match ground truth of its own session.

use super::tiou::{Span, tiou};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// A ground-truth event.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GtEvent {
    /// Session (ActivityNet's `video-id`).
    pub session: String,
    /// Start, seconds.
    pub start: f64,
    /// End, seconds.
    pub end: f64,
}

/// A scored predicted event.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PredEvent {
    /// Session.
    pub session: String,
    /// Start, seconds.
    pub start: f64,
    /// End, seconds.
    pub end: f64,
    /// Confidence; higher ranks first.
    pub score: f64,
}

impl GtEvent {
    /// The event's span.
    #[must_use]
    pub fn span(&self) -> Span {
        Span::new(self.start, self.end)
    }
}

impl PredEvent {
    /// The event's span.
    #[must_use]
    pub fn span(&self) -> Span {
        Span::new(self.start, self.end)
    }
}

/// Results at one tIoU threshold.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ThresholdResult {
    /// The threshold τ.
    pub tiou: f64,
    /// Fraction of ground truth overlapped by some prediction with tIoU ≥ τ (`None` without ground truth).
    pub recall: Option<f64>,
    /// Average precision (`None` without ground truth).
    pub ap: Option<f64>,
    /// True positives of the greedy matching.
    pub true_positives: usize,
    /// Mean |Δstart| over the greedy matches, seconds (`None` without matches).
    pub start_error_s: Option<f64>,
    /// Mean |Δend| over the greedy matches, seconds.
    pub end_error_s: Option<f64>,
    /// Mean of the two: the paper's "Bnd. Err.", seconds.
    pub boundary_error_s: Option<f64>,
}

/// Detection results over all thresholds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DetectionReport {
    /// Number of ground-truth events.
    pub n_gt: usize,
    /// Number of predictions.
    pub n_pred: usize,
    /// One entry per threshold, in the order given.
    pub thresholds: Vec<ThresholdResult>,
    /// Mean of AP over the thresholds (`None` without ground truth).
    pub map: Option<f64>,
}

/// The paper's thresholds.
pub const DEFAULT_TIOU: [f64; 3] = [0.3, 0.5, 0.7];

/// Recall@τ: the fraction of ground-truth events that at least one prediction of the same
/// session overlaps with tIoU ≥ τ (many-to-one allowed, as the paper defines it).
#[must_use]
pub fn recall_at(gt: &[GtEvent], pred: &[PredEvent], tau: f64) -> Option<f64> {
    if gt.is_empty() {
        return None;
    }
    let by_session = group(pred, |p| &p.session);
    let hit = gt
        .iter()
        .filter(|g| {
            by_session
                .get(g.session.as_str())
                .is_some_and(|ps| ps.iter().any(|&i| tiou(pred[i].span(), g.span()) >= tau))
        })
        .count();
    Some(hit as f64 / gt.len() as f64)
}

fn group<T>(items: &[T], key: impl Fn(&T) -> &String) -> HashMap<&str, Vec<usize>> {
    let mut map: HashMap<&str, Vec<usize>> = HashMap::new();
    for (i, item) in items.iter().enumerate() {
        map.entry(key(item).as_str()).or_default().push(i);
    }
    map
}

/// Predictions in ranking order: descending score, ties in input order (a stable sort;
/// ActivityNet's `argsort()[::-1]` leaves tie order to numpy's sort, so ties are
/// documented here instead). NaN scores rank last.
#[must_use]
pub fn ranking(pred: &[PredEvent]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..pred.len()).collect();
    order.sort_by(|&a, &b| {
        let (sa, sb) = (pred[a].score, pred[b].score);
        match (sa.is_nan(), sb.is_nan()) {
            (true, true) => std::cmp::Ordering::Equal,
            (true, false) => std::cmp::Ordering::Greater,
            (false, true) => std::cmp::Ordering::Less,
            (false, false) => sb.total_cmp(&sa),
        }
    });
    order
}

/// Greedy matching at threshold `tau`, ActivityNet style: predictions in [`ranking`]
/// order, each to the unmatched ground truth of its session with the highest tIoU if that
/// tIoU ≥ τ (ties: the earlier ground truth). Returns, per ranked prediction, the matched
/// ground-truth index.
#[must_use]
pub fn greedy_match(gt: &[GtEvent], pred: &[PredEvent], tau: f64) -> Vec<(usize, Option<usize>)> {
    let by_session = group(gt, |g| &g.session);
    let mut locked = vec![false; gt.len()];
    ranking(pred)
        .into_iter()
        .map(|p| {
            let mut best: Option<(usize, f64)> = None;
            for &g in by_session
                .get(pred[p].session.as_str())
                .map_or(&[][..], Vec::as_slice)
            {
                if locked[g] {
                    continue;
                }
                let t = tiou(pred[p].span(), gt[g].span());
                if t >= tau && best.is_none_or(|(_, bt)| t > bt) {
                    best = Some((g, t));
                }
            }
            if let Some((g, _)) = best {
                locked[g] = true;
            }
            (p, best.map(|(g, _)| g))
        })
        .collect()
}

/// All-point interpolated AP from a ranked TP/FP sequence: the precision envelope
/// `p_interp(r) = max_{r' ≥ r} p(r')` summed over recall steps, exactly as
/// ActivityNet's `interpolated_prec_rec`.
#[must_use]
pub fn average_precision(is_tp: &[bool], n_gt: usize) -> Option<f64> {
    if n_gt == 0 {
        return None;
    }
    let mut prec = Vec::with_capacity(is_tp.len() + 2);
    let mut rec = Vec::with_capacity(is_tp.len() + 2);
    prec.push(0.0);
    rec.push(0.0);
    let (mut tp, mut fp) = (0usize, 0usize);
    for &hit in is_tp {
        if hit {
            tp += 1;
        } else {
            fp += 1;
        }
        prec.push(tp as f64 / (tp + fp) as f64);
        rec.push(tp as f64 / n_gt as f64);
    }
    prec.push(0.0);
    rec.push(1.0);
    for i in (0..prec.len() - 1).rev() {
        prec[i] = prec[i].max(prec[i + 1]);
    }
    Some(
        (1..rec.len())
            .filter(|&i| rec[i] != rec[i - 1])
            .map(|i| (rec[i] - rec[i - 1]) * prec[i])
            .sum(),
    )
}

/// Evaluates detection at each threshold.
#[must_use]
pub fn evaluate(gt: &[GtEvent], pred: &[PredEvent], thresholds: &[f64]) -> DetectionReport {
    let results: Vec<ThresholdResult> = thresholds
        .iter()
        .map(|&tau| {
            let matches = greedy_match(gt, pred, tau);
            let is_tp: Vec<bool> = matches.iter().map(|(_, g)| g.is_some()).collect();
            let pairs: Vec<(usize, usize)> = matches
                .iter()
                .filter_map(|&(p, g)| g.map(|g| (p, g)))
                .collect();
            let mean = |f: &dyn Fn(usize, usize) -> f64| {
                (!pairs.is_empty())
                    .then(|| pairs.iter().map(|&(p, g)| f(p, g)).sum::<f64>() / pairs.len() as f64)
            };
            let start_error_s = mean(&|p, g| (pred[p].start - gt[g].start).abs());
            let end_error_s = mean(&|p, g| (pred[p].end - gt[g].end).abs());
            ThresholdResult {
                tiou: tau,
                recall: recall_at(gt, pred, tau),
                ap: average_precision(&is_tp, gt.len()),
                true_positives: pairs.len(),
                start_error_s,
                end_error_s,
                boundary_error_s: start_error_s.zip(end_error_s).map(|(s, e)| 0.5 * (s + e)),
            }
        })
        .collect();
    let aps: Option<Vec<f64>> = results.iter().map(|r| r.ap).collect();
    let map = aps
        .filter(|a| !a.is_empty())
        .map(|a| a.iter().sum::<f64>() / a.len() as f64);
    DetectionReport {
        n_gt: gt.len(),
        n_pred: pred.len(),
        thresholds: results,
        map,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn g(s: &str, a: f64, b: f64) -> GtEvent {
        GtEvent {
            session: s.into(),
            start: a,
            end: b,
        }
    }
    fn p(s: &str, a: f64, b: f64, score: f64) -> PredEvent {
        PredEvent {
            session: s.into(),
            start: a,
            end: b,
            score,
        }
    }

    #[test]
    fn hand_computed_ap() {
        // Two GT; ranked predictions: TP, FP, TP -> precision 1, 1/2, 2/3; recall .5, .5, 1.
        // Envelope: 1 at r=.5, 2/3 at r=1 -> AP = .5*1 + .5*2/3 = 5/6.
        let gt = [g("a", 0.0, 10.0), g("a", 20.0, 30.0)];
        let pred = [
            p("a", 0.0, 10.0, 0.9),
            p("a", 40.0, 50.0, 0.8),
            p("a", 21.0, 30.0, 0.7),
        ];
        let r = evaluate(&gt, &pred, &[0.5]);
        assert!((r.thresholds[0].ap.unwrap() - 5.0 / 6.0).abs() < 1e-12);
        assert_eq!(r.thresholds[0].recall, Some(1.0));
        assert_eq!(r.thresholds[0].true_positives, 2);
        assert!((r.thresholds[0].boundary_error_s.unwrap() - 0.25).abs() < 1e-12);
    }

    #[test]
    fn duplicates_are_false_positives_but_count_for_recall() {
        let gt = [g("a", 0.0, 10.0)];
        let pred = [p("a", 0.0, 10.0, 0.5), p("a", 0.0, 10.0, 0.9)];
        let matches = greedy_match(&gt, &pred, 0.5);
        assert_eq!(matches, vec![(1, Some(0)), (0, None)]);
        let r = evaluate(&gt, &pred, &[0.5]);
        assert_eq!(r.thresholds[0].ap, Some(1.0));
        // Sessions never cross.
        assert_eq!(recall_at(&gt, &[p("b", 0.0, 10.0, 1.0)], 0.1), Some(0.0));
    }

    #[test]
    fn edge_cases() {
        let gt = [g("a", 0.0, 1.0)];
        let r = evaluate(&gt, &[], &DEFAULT_TIOU);
        assert_eq!(r.map, Some(0.0));
        assert_eq!(r.thresholds[0].boundary_error_s, None);
        let r = evaluate(&[], &[p("a", 0.0, 1.0, 1.0)], &DEFAULT_TIOU);
        assert_eq!(r.map, None);
        assert_eq!(r.thresholds[1].recall, None);
        // Zero-length intervals never match.
        let r = evaluate(&[g("a", 1.0, 1.0)], &[p("a", 1.0, 1.0, 1.0)], &[0.0001]);
        assert_eq!(r.thresholds[0].ap, Some(0.0));
        // Ties keep input order.
        let tied = [p("a", 0.0, 1.0, 0.5), p("a", 0.0, 1.0, 0.5)];
        assert_eq!(ranking(&tied), vec![0, 1]);
    }
}
