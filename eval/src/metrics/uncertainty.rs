//! Fold-wise mean ± standard deviation and percentile-bootstrap confidence intervals.

use serde::{Deserialize, Serialize};

/// A metric summarized over folds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FoldSummary {
    /// Per-fold values, in fold order.
    pub folds: Vec<f64>,
    /// Mean over folds.
    pub mean: f64,
    /// Population standard deviation over folds (ddof = 0, numpy's `std` default).
    pub std: f64,
}

/// Mean and population standard deviation (ddof = 0) of fold values; `None` when empty.
#[must_use]
pub fn summarize_folds(values: &[f64]) -> Option<FoldSummary> {
    if values.is_empty() {
        return None;
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    Some(FoldSummary {
        folds: values.to_vec(),
        mean,
        std: var.sqrt(),
    })
}

/// A bootstrap confidence interval.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConfidenceInterval {
    /// Confidence level, e.g. 0.95.
    pub level: f64,
    /// Lower bound.
    pub low: f64,
    /// Upper bound.
    pub high: f64,
    /// Bootstrap resamples drawn.
    pub resamples: usize,
    /// RNG seed (same seed, same interval).
    pub seed: u64,
}

pub use narrated_dataset::rng::SplitMix64;

/// Percentile bootstrap: resample the `n` units with replacement `resamples` times,
/// recompute `statistic` on each resample (given the chosen unit indices), and take the
/// (1−level)/2 and (1+level)/2 quantiles (linear interpolation, numpy's default).
pub fn bootstrap_ci(
    n: usize,
    resamples: usize,
    level: f64,
    seed: u64,
    mut statistic: impl FnMut(&[usize]) -> f64,
) -> Option<ConfidenceInterval> {
    if n == 0 || resamples == 0 || !(0.0..1.0).contains(&level) {
        return None;
    }
    let mut rng = SplitMix64::new(seed);
    let mut idx = vec![0usize; n];
    let mut stats: Vec<f64> = (0..resamples)
        .map(|_| {
            for slot in &mut idx {
                *slot = rng.below(n);
            }
            statistic(&idx)
        })
        .filter(|v| v.is_finite())
        .collect();
    if stats.is_empty() {
        return None;
    }
    stats.sort_by(f64::total_cmp);
    Some(ConfidenceInterval {
        level,
        low: quantile(&stats, (1.0 - level) / 2.0),
        high: quantile(&stats, f64::midpoint(1.0, level)),
        resamples,
        seed,
    })
}

/// Linear-interpolation quantile of sorted values.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fold_summary_and_bootstrap() {
        let s = summarize_folds(&[1.0, 2.0, 3.0, 4.0]).unwrap();
        assert_eq!(s.mean, 2.5);
        assert!((s.std - 1.25f64.sqrt()).abs() < 1e-12);
        assert!(summarize_folds(&[]).is_none());
        let data: Vec<f64> = (0..200).map(|i| f64::from(i % 10)).collect();
        let mean = |idx: &[usize]| idx.iter().map(|&i| data[i]).sum::<f64>() / idx.len() as f64;
        let a = bootstrap_ci(data.len(), 500, 0.95, 7, mean).unwrap();
        let b = bootstrap_ci(data.len(), 500, 0.95, 7, mean).unwrap();
        assert_eq!(a, b, "same seed, same interval");
        assert!(a.low < 4.5 && 4.5 < a.high && a.high - a.low < 1.5, "{a:?}");
        assert_eq!(quantile(&[0.0, 10.0], 0.25), 2.5);
    }
}
