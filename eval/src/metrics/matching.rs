//! One-to-one matching of predictions to ground truth for the semantic metrics
//! (BERTScore, retrieval): per session, the assignment that maximizes the total tIoU over
//! pairs with tIoU ≥ τ (τ = 0.5 in the paper), found with the Hungarian algorithm.

use super::detection::{GtEvent, PredEvent};
use super::tiou::tiou;

/// Solves the rectangular assignment problem: minimizes `Σ cost[i][assign[i]]` with each
/// row assigned to a distinct column. Rows ≤ columns is handled by transposition.
///
/// This is the shortest-augmenting-path Hungarian algorithm (O(n² m)); it returns the
/// same optimum as `scipy.optimize.linear_sum_assignment`.
#[must_use]
pub fn linear_sum_assignment(cost: &[Vec<f64>]) -> Vec<(usize, usize)> {
    let n = cost.len();
    let m = cost.first().map_or(0, Vec::len);
    if n == 0 || m == 0 {
        return Vec::new();
    }
    if n > m {
        let transposed: Vec<Vec<f64>> = (0..m)
            .map(|j| (0..n).map(|i| cost[i][j]).collect())
            .collect();
        let mut pairs: Vec<(usize, usize)> = linear_sum_assignment(&transposed)
            .into_iter()
            .map(|(j, i)| (i, j))
            .collect();
        pairs.sort_unstable();
        return pairs;
    }
    // Potentials u (rows), v (columns); way[j] = previous column on the augmenting path;
    // p[j] = row matched to column j (1-based, 0 = none). Column 0 is a virtual start.
    let mut u = vec![0.0; n + 1];
    let mut v = vec![0.0; m + 1];
    let mut p = vec![0usize; m + 1];
    let mut way = vec![0usize; m + 1];
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0;
        let mut minv = vec![f64::INFINITY; m + 1];
        let mut used = vec![false; m + 1];
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = f64::INFINITY;
            let mut j1 = 0;
            for j in 1..=m {
                if !used[j] {
                    let cur = cost[i0 - 1][j - 1] - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=m {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut pairs: Vec<(usize, usize)> = (1..=m)
        .filter(|&j| p[j] != 0)
        .map(|j| (p[j] - 1, j - 1))
        .collect();
    pairs.sort_unstable();
    pairs
}

/// A matched pair: indices into the ground-truth and prediction slices, and their tIoU.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Match {
    /// Ground-truth index.
    pub gt: usize,
    /// Prediction index.
    pub pred: usize,
    /// Their tIoU (≥ the threshold).
    pub tiou: f64,
}

/// One-to-one matching per session maximizing total tIoU among pairs with tIoU ≥ `tau`.
/// Pairs are returned sorted by ground-truth index.
#[must_use]
pub fn match_one_to_one(gt: &[GtEvent], pred: &[PredEvent], tau: f64) -> Vec<Match> {
    let mut sessions: Vec<&str> = gt.iter().map(|g| g.session.as_str()).collect();
    sessions.sort_unstable();
    sessions.dedup();
    let mut out = Vec::new();
    for session in sessions {
        let gi: Vec<usize> = (0..gt.len())
            .filter(|&i| gt[i].session == session)
            .collect();
        let pi: Vec<usize> = (0..pred.len())
            .filter(|&j| pred[j].session == session)
            .collect();
        let t: Vec<Vec<f64>> = gi
            .iter()
            .map(|&i| {
                pi.iter()
                    .map(|&j| tiou(gt[i].span(), pred[j].span()))
                    .collect()
            })
            .collect();
        let cost: Vec<Vec<f64>> = t
            .iter()
            .map(|row| {
                row.iter()
                    .map(|&x| if x >= tau { -x } else { 0.0 })
                    .collect()
            })
            .collect();
        for (r, c) in linear_sum_assignment(&cost) {
            if t[r][c] >= tau {
                out.push(Match {
                    gt: gi[r],
                    pred: pi[c],
                    tiou: t[r][c],
                });
            }
        }
    }
    out.sort_by_key(|m| m.gt);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn assignment_beats_greedy() {
        // Greedy on row 0 would take column 0 (cost 1) and force row 1 to cost 10.
        let cost = vec![vec![1.0, 2.0], vec![2.0, 10.0]];
        assert_eq!(linear_sum_assignment(&cost), vec![(0, 1), (1, 0)]);
        let wide = vec![vec![4.0, 1.0, 3.0], vec![2.0, 0.0, 5.0]];
        let pairs = linear_sum_assignment(&wide);
        let total: f64 = pairs.iter().map(|&(i, j)| wide[i][j]).sum();
        assert_eq!(total, 3.0); // (0,1)+(1,0) = 1+2
        let tall: Vec<Vec<f64>> = (0..3)
            .map(|j| (0..2).map(|i| wide[i][j]).collect())
            .collect();
        let pairs = linear_sum_assignment(&tall);
        assert_eq!(pairs.len(), 2);
        assert_eq!(pairs.iter().map(|&(i, j)| tall[i][j]).sum::<f64>(), 3.0);
    }

    #[test]
    fn matching_respects_threshold_and_sessions() {
        let g = |s: &str, a, b| GtEvent {
            session: s.into(),
            start: a,
            end: b,
        };
        let p = |s: &str, a, b| PredEvent {
            session: s.into(),
            start: a,
            end: b,
            score: 1.0,
        };
        let gt = [g("a", 0.0, 10.0), g("a", 10.0, 20.0), g("b", 0.0, 10.0)];
        let pred = [p("a", 0.0, 14.0), p("a", 11.0, 20.0), p("b", 8.0, 30.0)];
        let m = match_one_to_one(&gt, &pred, 0.5);
        assert_eq!(
            m.iter().map(|m| (m.gt, m.pred)).collect::<Vec<_>>(),
            vec![(0, 0), (1, 1)]
        );
    }
}
