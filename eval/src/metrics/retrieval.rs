//! Sensor → text retrieval over a fixed candidate pool: Hit@K, MRR and nDCG@K with binary
//! relevance and possibly several valid descriptions per event (paper Appendix A.2).

use serde::{Deserialize, Serialize};

/// One query: similarity to every candidate of the pool, and which candidates are valid.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RetrievalQuery {
    /// Similarity `s(x_i, t_j)` for every candidate `j` of the pool.
    pub scores: Vec<f64>,
    /// Indices of the valid descriptions (`𝒯_i`) in the pool.
    pub relevant: Vec<usize>,
}

/// Retrieval results.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RetrievalReport {
    /// Candidate-pool size (reported with the results, as the paper asks).
    pub pool_size: usize,
    /// Queries evaluated.
    pub n_queries: usize,
    /// Queries excluded because none of their valid descriptions is in the pool.
    pub n_excluded: usize,
    /// Hit@1 as a fraction (`None` when nothing was evaluated).
    pub hit_at_1: Option<f64>,
    /// Hit@5 as a fraction.
    pub hit_at_5: Option<f64>,
    /// Mean reciprocal rank of the first valid description.
    pub mrr: Option<f64>,
    /// nDCG@5 with binary relevance.
    pub ndcg_at_5: Option<f64>,
}

/// Candidate indices in rank order: descending score, ties by pool order (stable), NaN last.
#[must_use]
pub fn rank(scores: &[f64]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| {
        let (x, y) = (scores[a], scores[b]);
        match (x.is_nan(), y.is_nan()) {
            (true, true) => std::cmp::Ordering::Equal,
            (true, false) => std::cmp::Ordering::Greater,
            (false, true) => std::cmp::Ordering::Less,
            (false, false) => y.total_cmp(&x),
        }
    });
    order
}

/// nDCG@k for one ranking with binary relevance: `DCG = Σ_{i≤k} rel_i / log2(i+1)`,
/// `IDCG` = the same for `min(k, |relevant|)` relevant items at the top.
#[must_use]
pub fn ndcg_at(ranked: &[usize], relevant: &[usize], k: usize) -> f64 {
    let dcg: f64 = ranked
        .iter()
        .take(k)
        .enumerate()
        .filter(|(_, c)| relevant.contains(c))
        .map(|(i, _)| 1.0 / ((i + 2) as f64).log2())
        .sum();
    let ideal: f64 = (0..k.min(relevant.len()))
        .map(|i| 1.0 / ((i + 2) as f64).log2())
        .sum();
    if ideal > 0.0 { dcg / ideal } else { 0.0 }
}

/// Evaluates queries against a pool of `pool_size` candidates.
pub fn evaluate(queries: &[RetrievalQuery], pool_size: usize) -> crate::Result<RetrievalReport> {
    let (mut h1, mut h5, mut rr, mut nd, mut n, mut excluded) =
        (0.0, 0.0, 0.0, 0.0, 0usize, 0usize);
    for (qi, q) in queries.iter().enumerate() {
        if q.scores.len() != pool_size {
            return Err(crate::Error::Invalid(format!(
                "query {qi} has {} scores for a pool of {pool_size}",
                q.scores.len()
            )));
        }
        let mut relevant: Vec<usize> = q
            .relevant
            .iter()
            .copied()
            .filter(|&j| j < pool_size)
            .collect();
        relevant.sort_unstable();
        relevant.dedup();
        if relevant.is_empty() {
            excluded += 1;
            continue;
        }
        let ranked = rank(&q.scores);
        let first = ranked
            .iter()
            .position(|c| relevant.contains(c))
            .unwrap_or(pool_size)
            + 1;
        n += 1;
        h1 += f64::from(u8::from(first <= 1));
        h5 += f64::from(u8::from(first <= 5));
        rr += 1.0 / first as f64;
        nd += ndcg_at(&ranked, &relevant, 5);
    }
    let mean = |x: f64| (n > 0).then(|| x / n as f64);
    Ok(RetrievalReport {
        pool_size,
        n_queries: n,
        n_excluded: excluded,
        hit_at_1: mean(h1),
        hit_at_5: mean(h5),
        mrr: mean(rr),
        ndcg_at_5: mean(nd),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_retrieval() {
        // Pool of 6. Query A: valid {2}, ranked third. Query B: valid {0, 5}, ranked 1st and 4th.
        let a = RetrievalQuery {
            scores: vec![0.9, 0.8, 0.7, 0.1, 0.2, 0.3],
            relevant: vec![2],
        };
        let b = RetrievalQuery {
            scores: vec![0.9, 0.8, 0.7, 0.1, 0.2, 0.3],
            relevant: vec![0, 5],
        };
        let none = RetrievalQuery {
            scores: vec![0.0; 6],
            relevant: vec![],
        };
        let r = evaluate(&[a, b, none], 6).unwrap();
        assert_eq!((r.n_queries, r.n_excluded), (2, 1));
        assert_eq!(r.hit_at_1, Some(0.5));
        assert_eq!(r.hit_at_5, Some(1.0));
        assert!((r.mrr.unwrap() - f64::midpoint(1.0 / 3.0, 1.0)).abs() < 1e-12);
        let nd_a = 0.5; // 1/log2(4) / 1
        let nd_b = (1.0 + 1.0 / 5f64.log2()) / (1.0 + 1.0 / 3f64.log2());
        assert!((r.ndcg_at_5.unwrap() - f64::midpoint(nd_a, nd_b)).abs() < 1e-12);
        assert!(
            evaluate(
                &[RetrievalQuery {
                    scores: vec![1.0],
                    relevant: vec![0]
                }],
                2
            )
            .is_err()
        );
        assert_eq!(evaluate(&[], 3).unwrap().mrr, None);
    }
}
