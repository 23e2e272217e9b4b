//! Global consistency: every stream's offset in a window solved jointly from its match to
//! the reference *and* to its neighbours on the body.
//!
//! A wrist correlates poorly with the pelvis (the hand does its own thing) but well with
//! the forearm, the forearm with the upper arm, the upper arm with the chest. Matching
//! every stream against the reference only lets one bad window pull one stream; matching
//! along the body graph gives every stream several paths to the reference, and a robust
//! least-squares solve of all of them (Huber weights, then edges far off the solution left
//! out) lets the consistent majority outvote one bad pair.
//!
//! The unknowns of a window are the shifts `x_i = device_i(t) − t` of every stream at the
//! window's reference time `t`, with the reference's shift fixed at 0; an edge `(i, j)`
//! measures `x_j − x_i`.

use narrated_dataset::BodyPosition;

/// Huber scale of the edge residuals, seconds.
const HUBER_S: f64 = 0.005;
/// Edges further than this from the solution are dropped in the final solve, seconds.
const DROP_S: f64 = 0.03;

/// Pairs of positions whose motion envelopes resemble each other: the skeleton's
/// segments and their neighbours once removed. Left–right pairs are absent on purpose:
/// in gait the two legs alternate, and their envelopes match half a stride apart.
#[must_use]
pub fn body_edges() -> Vec<(BodyPosition, BodyPosition)> {
    use BodyPosition::{
        Chest, FootLeft, FootRight, ForearmLeft, ForearmRight, Head, Pelvis, ShinLeft, ShinRight,
        ThighLeft, ThighRight, UpperArmLeft, UpperArmRight, WristLeft, WristRight,
    };
    vec![
        (Head, Chest),
        (Head, Pelvis),
        (Chest, Pelvis),
        (Chest, UpperArmLeft),
        (Chest, UpperArmRight),
        (Chest, ForearmLeft),
        (Chest, ForearmRight),
        (UpperArmLeft, ForearmLeft),
        (UpperArmRight, ForearmRight),
        (UpperArmLeft, WristLeft),
        (UpperArmRight, WristRight),
        (ForearmLeft, WristLeft),
        (ForearmRight, WristRight),
        (Pelvis, ThighLeft),
        (Pelvis, ThighRight),
        (Pelvis, ShinLeft),
        (Pelvis, ShinRight),
        (Chest, ThighLeft),
        (Chest, ThighRight),
        (ThighLeft, ShinLeft),
        (ThighRight, ShinRight),
        (ThighLeft, FootLeft),
        (ThighRight, FootRight),
        (ShinLeft, FootLeft),
        (ShinRight, FootRight),
    ]
}

/// One measured difference `x[to] − x[from]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Edge {
    /// Index of the first stream.
    pub from: usize,
    /// Index of the second stream.
    pub to: usize,
    /// Measured `x[to] − x[from]`, seconds.
    pub shift_s: f64,
    /// Base weight (the match's quality).
    pub weight: f64,
}

/// Solves the shifts of `n` streams (stream `fixed` at 0) from `edges`; `None` for a
/// stream no used edge reaches.
#[must_use]
pub fn solve(n: usize, fixed: usize, edges: &[Edge]) -> Vec<Option<f64>> {
    let mut x = vec![0.0; n];
    let mut weights: Vec<f64> = edges.iter().map(|e| e.weight).collect();
    let mut reached = vec![false; n];
    for round in 0..12 {
        let Some((sol, r)) = weighted(n, fixed, edges, &weights) else {
            break;
        };
        x = sol;
        reached = r;
        for (w, e) in weights.iter_mut().zip(edges) {
            let res = (x[e.to] - x[e.from] - e.shift_s).abs();
            let huber = if res <= HUBER_S { 1.0 } else { HUBER_S / res };
            *w = if round >= 8 && res > DROP_S {
                0.0
            } else {
                e.weight * huber
            };
        }
    }
    x.into_iter()
        .zip(reached)
        .map(|(v, r)| r.then_some(v))
        .collect()
}

/// Weighted least squares over the reduced graph Laplacian (Gaussian elimination with
/// partial pivoting; n ≤ 15). Streams not connected to `fixed` get 0 and `false`.
fn weighted(n: usize, fixed: usize, edges: &[Edge], w: &[f64]) -> Option<(Vec<f64>, Vec<bool>)> {
    // Which streams the used edges connect to the fixed one.
    let mut reached = vec![false; n];
    reached[fixed] = true;
    loop {
        let mut grew = false;
        for (e, &we) in edges.iter().zip(w) {
            if we > 0.0 && reached[e.from] != reached[e.to] {
                reached[e.from] = true;
                reached[e.to] = true;
                grew = true;
            }
        }
        if !grew {
            break;
        }
    }
    let unknown: Vec<usize> = (0..n).filter(|&i| i != fixed && reached[i]).collect();
    let index = |i: usize| unknown.iter().position(|&u| u == i);
    let m = unknown.len();
    let mut a = vec![vec![0.0f64; m + 1]; m];
    for (e, &we) in edges.iter().zip(w) {
        if we <= 0.0 || !reached[e.from] || !reached[e.to] {
            continue;
        }
        // Residual x_to − x_from − shift; gradient rows for each unknown end.
        let (p, q) = (index(e.from), index(e.to));
        if let Some(q) = q {
            a[q][q] += we;
            a[q][m] += we * e.shift_s;
        }
        if let Some(p) = p {
            a[p][p] += we;
            a[p][m] -= we * e.shift_s;
        }
        if let (Some(p), Some(q)) = (p, q) {
            a[p][q] -= we;
            a[q][p] -= we;
        }
    }
    for col in 0..m {
        let pivot = (col..m).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[pivot][col].abs() < 1e-12 {
            return None;
        }
        a.swap(col, pivot);
        let pivot_row = a[col].clone();
        for (row, r) in a.iter_mut().enumerate() {
            let f = r[col] / pivot_row[col];
            if row != col && f != 0.0 {
                for (x, p) in r.iter_mut().zip(&pivot_row).skip(col) {
                    *x -= f * p;
                }
            }
        }
    }
    let mut x = vec![0.0; n];
    for (k, &u) in unknown.iter().enumerate() {
        x[u] = a[k][m] / a[k][k];
    }
    Some((x, reached))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_bad_pair_is_outvoted() {
        // Streams 0 (fixed), 1, 2, 3 with true shifts 0, 0.5, −0.2, 1.0.
        let truth = [0.0, 0.5, -0.2, 1.0];
        let mut edges = Vec::new();
        for i in 0..4 {
            for j in i + 1..4 {
                edges.push(Edge {
                    from: i,
                    to: j,
                    shift_s: truth[j] - truth[i],
                    weight: 1.0,
                });
            }
        }
        // The reference's own match to stream 3 is a gait period off.
        edges[2].shift_s += 0.5;
        let x = solve(4, 0, &edges);
        for (got, want) in x.iter().zip(truth) {
            assert!((got.unwrap() - want).abs() < 1e-6, "{x:?}");
        }
        // A stream no edge reaches has no solution.
        let x = solve(5, 0, &edges);
        assert_eq!(x[4], None);
    }

    #[test]
    fn every_edge_is_between_distinct_positions_once() {
        let e = body_edges();
        let mut seen = std::collections::BTreeSet::new();
        for (a, b) in &e {
            assert_ne!(a, b);
            assert!(seen.insert((*a.min(b), *a.max(b))), "{a} {b} twice");
        }
    }
}
