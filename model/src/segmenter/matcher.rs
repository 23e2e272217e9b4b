//! The one-to-one assignment of a window's event queries to its targets.
//!
//! The cost of giving target `t` to query `q` is the paper's (Section 3.2):
//! `λconf·(−log p̂_q) + λℓ1·(|ŝ_q − s_t| + |ê_q − e_t|) + λtiou·(1 − tIoU(q, t))`, in
//! window-normalized time, solved exactly by the Hungarian algorithm (the one the metrics
//! use, checked against scipy). Queries left unassigned are "no event" in the loss. The
//! default weights are DETR's matcher weights (`main.py`: `set_cost_class` 1,
//! `set_cost_bbox` 5, `set_cost_giou` 2) with the paper's log-confidence term in place of
//! DETR's `−p` and tIoU in place of the generalized overlap.

use super::windows::Target;
use narrated_eval::metrics::matching::linear_sum_assignment;
use narrated_eval::metrics::tiou::{Span, tiou};

/// The confidence floor inside the log, so that a query sure of "no event" costs a
/// finite amount (`−ln 1e-6 ≈ 13.8`) rather than infinity.
const MIN_CONFIDENCE: f64 = 1e-6;

/// Weights of the matching cost.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MatchWeights {
    /// λconf, on `−log p̂`.
    pub confidence: f64,
    /// λℓ1, on the boundary distance.
    pub l1: f64,
    /// λtiou, on `1 − tIoU`.
    pub tiou: f64,
    /// λclass, on `−log p̂(class)` where the network has a class head.
    #[serde(default = "one")]
    pub class: f64,
}

const fn one() -> f64 {
    1.0
}

impl Default for MatchWeights {
    fn default() -> Self {
        Self {
            confidence: 1.0,
            l1: 5.0,
            tiou: 2.0,
            class: 1.0,
        }
    }
}

/// One query's proposal, in window-normalized time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Proposal {
    /// Confidence `p̂ ∈ [0, 1]` that the query holds an event.
    pub confidence: f64,
    /// Start `ŝ ∈ [0, 1]`.
    pub start: f64,
    /// End `ê ∈ [0, 1]`.
    pub end: f64,
}

impl Proposal {
    /// From the heads' normalized centre and duration: `ŝ = max(0, ĉ − d̂/2)`,
    /// `ê = min(1, ĉ + d̂/2)`.
    #[must_use]
    pub fn from_center(confidence: f64, center: f64, duration: f64) -> Self {
        Self {
            confidence,
            start: (center - 0.5 * duration).max(0.0),
            end: (center + 0.5 * duration).min(1.0),
        }
    }

    /// Its span in window-normalized time.
    #[must_use]
    pub const fn span(&self) -> Span {
        Span::new(self.start, self.end)
    }
}

/// The cost of giving `target` to the query that proposed `p`.
#[must_use]
pub fn cost(p: &Proposal, target: &Target, w: &MatchWeights) -> f64 {
    w.confidence * -p.confidence.max(MIN_CONFIDENCE).ln()
        + w.l1 * ((p.start - target.start).abs() + (p.end - target.end).abs())
        + w.tiou * (1.0 - tiou(p.span(), target.span()))
}

/// The assignment of minimal total cost: `(query, target)` pairs, by query. With more
/// targets than queries, the queries each get one and the rest go unmatched.
#[must_use]
pub fn assign(proposals: &[Proposal], targets: &[Target], w: &MatchWeights) -> Vec<(usize, usize)> {
    assign_with(proposals, targets, w, |_, _| 0.0)
}

/// [`assign`] with `extra(query, target)` added to every cost (the class term of a run
/// with a class head).
#[must_use]
pub fn assign_with(
    proposals: &[Proposal],
    targets: &[Target],
    w: &MatchWeights,
    extra: impl Fn(usize, usize) -> f64,
) -> Vec<(usize, usize)> {
    let costs: Vec<Vec<f64>> = proposals
        .iter()
        .enumerate()
        .map(|(q, p)| {
            targets
                .iter()
                .enumerate()
                .map(|(k, t)| cost(p, t, w) + extra(q, k))
                .collect()
        })
        .collect();
    let mut pairs = linear_sum_assignment(&costs);
    pairs.sort_unstable();
    pairs
}

#[cfg(test)]
mod tests {
    use super::*;

    fn target(event: usize, start: f64, end: f64) -> Target {
        Target {
            event,
            start,
            end,
            cut_start: false,
            cut_end: false,
            class: None,
        }
    }

    /// A small deterministic generator (xorshift), so the cases are the same every run.
    fn uniform(state: &mut u64) -> f64 {
        *state ^= *state << 13;
        *state ^= *state >> 7;
        *state ^= *state << 17;
        (*state >> 11) as f64 / (1u64 << 53) as f64
    }

    /// The least total cost over every injective map of targets to queries.
    fn brute_force(c: &[Vec<f64>], t: usize, used: &mut Vec<bool>) -> f64 {
        if t == c[0].len() {
            return 0.0;
        }
        let mut best = f64::INFINITY;
        for q in 0..c.len() {
            if !used[q] {
                used[q] = true;
                best = best.min(c[q][t] + brute_force(c, t + 1, used));
                used[q] = false;
            }
        }
        best
    }

    #[test]
    fn each_target_gets_the_query_that_fits_it() {
        let proposals = [
            Proposal::from_center(0.9, 0.7, 0.2),
            Proposal::from_center(0.1, 0.5, 0.9),
            Proposal::from_center(0.8, 0.2, 0.3),
        ];
        let targets = [target(4, 0.05, 0.35), target(9, 0.6, 0.8)];
        assert_eq!(
            assign(&proposals, &targets, &MatchWeights::default()),
            vec![(0, 1), (2, 0)]
        );
        // Boundaries are clamped to the window.
        let p = Proposal::from_center(0.5, 0.95, 0.3);
        assert!((p.start - 0.8).abs() < 1e-12 && (p.end - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_assignment_is_the_optimum_of_every_injective_map() {
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        let w = MatchWeights::default();
        for case in 0..200 {
            let queries = 2 + case % 5;
            let n_targets = 1 + case % queries;
            let proposals: Vec<Proposal> = (0..queries)
                .map(|_| {
                    Proposal::from_center(
                        uniform(&mut state),
                        uniform(&mut state),
                        uniform(&mut state),
                    )
                })
                .collect();
            let targets: Vec<Target> = (0..n_targets)
                .map(|k| {
                    let (a, b) = (uniform(&mut state), uniform(&mut state));
                    target(k, a.min(b), a.max(b))
                })
                .collect();
            let pairs = assign(&proposals, &targets, &w);
            assert_eq!(pairs.len(), n_targets);
            let mut seen = vec![false; n_targets];
            for &(_, t) in &pairs {
                assert!(!seen[t]);
                seen[t] = true;
            }
            let total: f64 = pairs
                .iter()
                .map(|&(q, t)| cost(&proposals[q], &targets[t], &w))
                .sum();
            let c: Vec<Vec<f64>> = proposals
                .iter()
                .map(|p| targets.iter().map(|t| cost(p, t, &w)).collect())
                .collect();
            let best = brute_force(&c, 0, &mut vec![false; queries]);
            assert!(
                (total - best).abs() < 1e-9,
                "case {case}: {total} vs {best}"
            );
        }
    }

    #[test]
    fn a_confident_query_is_preferred_at_equal_fit() {
        let t = [target(0, 0.2, 0.4)];
        let sure = Proposal::from_center(0.95, 0.3, 0.2);
        let unsure = Proposal {
            confidence: 0.05,
            ..sure
        };
        assert_eq!(
            assign(&[unsure, sure], &t, &MatchWeights::default()),
            vec![(1, 0)]
        );
        // p̂ = 0 costs a finite amount.
        assert!(
            cost(
                &Proposal {
                    confidence: 0.0,
                    ..sure
                },
                &t[0],
                &MatchWeights::default()
            )
            .is_finite()
        );
    }
}
