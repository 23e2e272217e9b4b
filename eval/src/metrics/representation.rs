//! Representation diagnostics of a tokenizer: time ℓ1, spectral ℓ1 and the Jensen–Shannon
//! divergence between token histograms (paper Appendix A.4).

/// Mean absolute error `1/(T·C) Σ |x − x̂|` over equally long flattened signals
/// (z-scored space in the paper).
pub fn time_l1(x: &[f32], x_hat: &[f32]) -> crate::Result<f64> {
    mean_abs_diff(x, x_hat, "time signal")
}

/// Spectral ℓ1: the mean of the STFT-magnitude ℓ1 and the CWT-magnitude ℓ1, each a mean
/// over all of its bins. Inputs are magnitudes flattened in any (matching) order.
pub fn spectral_l1(
    stft: &[f32],
    stft_hat: &[f32],
    cwt: &[f32],
    cwt_hat: &[f32],
) -> crate::Result<f64> {
    Ok(0.5
        * (mean_abs_diff(stft, stft_hat, "STFT magnitude")?
            + mean_abs_diff(cwt, cwt_hat, "CWT magnitude")?))
}

fn mean_abs_diff(a: &[f32], b: &[f32], what: &str) -> crate::Result<f64> {
    if a.len() != b.len() || a.is_empty() {
        return Err(crate::Error::Invalid(format!(
            "{what}: cannot compare {} values with {} values",
            a.len(),
            b.len()
        )));
    }
    Ok(sum_abs_diff(a, b) / a.len() as f64)
}

/// `Σ |a − b|` over the common length, in f64: the numerator of [`time_l1`] and
/// [`spectral_l1`], for callers that average over a masked subset of a signal (the
/// tokenizer's diagnostics leave out channel groups a sensor lacks).
#[must_use]
pub fn sum_abs_diff(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(x, y)| f64::from((x - y).abs())).sum()
}

/// Codebook perplexity: `exp(H)` of a token histogram (natural log; 0 for an empty one).
/// `K` when every code is used equally, 1 when one code takes everything.
#[must_use]
pub fn perplexity(histogram: &[f64]) -> f64 {
    let n: f64 = histogram.iter().sum();
    if n == 0.0 {
        return 0.0;
    }
    let entropy: f64 = histogram
        .iter()
        .filter(|c| **c > 0.0)
        .map(|c| {
            let p = c / n;
            -p * p.ln()
        })
        .sum();
    entropy.exp()
}

/// The ε added to every token count before normalization.
pub const JS_EPSILON: f64 = 1e-8;

/// Jensen–Shannon divergence between two token histograms, in nats (natural log):
/// `JS = ½ KL(P‖M) + ½ KL(Q‖M)`, `M = ½(P + Q)`, after adding ε = 1e-8 to every count
/// and normalizing. Bounded by ln 2. Equals `scipy.spatial.distance.jensenshannon(p, q)²`
/// on the ε-smoothed counts.
pub fn js_divergence(p_counts: &[f64], q_counts: &[f64]) -> crate::Result<f64> {
    if p_counts.len() != q_counts.len() || p_counts.is_empty() {
        return Err(crate::Error::Invalid(format!(
            "token histograms differ in size ({} vs {})",
            p_counts.len(),
            q_counts.len()
        )));
    }
    if p_counts
        .iter()
        .chain(q_counts)
        .any(|&c| !(c >= 0.0 && c.is_finite()))
    {
        return Err(crate::Error::Invalid(
            "token counts must be finite and non-negative".into(),
        ));
    }
    let normalize = |c: &[f64]| {
        let total: f64 = c.iter().map(|x| x + JS_EPSILON).sum();
        c.iter()
            .map(|x| (x + JS_EPSILON) / total)
            .collect::<Vec<f64>>()
    };
    let (p, q) = (normalize(p_counts), normalize(q_counts));
    let kl_to_m = |a: &[f64], b: &[f64]| -> f64 {
        a.iter()
            .zip(b)
            .map(|(&x, &y)| x * (x / (0.5 * (x + y))).ln())
            .sum()
    };
    Ok((0.5 * kl_to_m(&p, &q) + 0.5 * kl_to_m(&q, &p)).max(0.0))
}

/// Counts token ids into a histogram of `k` bins; ids ≥ k are an error.
pub fn token_histogram(tokens: &[u32], k: usize) -> crate::Result<Vec<f64>> {
    let mut h = vec![0.0; k];
    for &t in tokens {
        *h.get_mut(t as usize).ok_or_else(|| {
            crate::Error::Invalid(format!("token {t} outside a codebook of {k}"))
        })? += 1.0;
    }
    Ok(h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn js_bounds_and_hand_values() {
        assert!(js_divergence(&[1.0, 2.0, 3.0], &[2.0, 4.0, 6.0]).unwrap() < 1e-15);
        let disjoint = js_divergence(&[1.0, 0.0], &[0.0, 1.0]).unwrap();
        assert!(
            (disjoint - std::f64::consts::LN_2).abs() < 1e-6,
            "{disjoint}"
        );
        // P = (1/2, 1/2), Q = (1, 0) (up to ε): M = (3/4, 1/4).
        let want = 0.5 * (0.5 * (0.5f64 / 0.75).ln() + 0.5 * (0.5f64 / 0.25).ln())
            + 0.5 * (1.0f64 / 0.75).ln();
        assert!((js_divergence(&[1.0, 1.0], &[1.0, 0.0]).unwrap() - want).abs() < 1e-7);
        assert!(js_divergence(&[1.0], &[1.0, 2.0]).is_err());
        assert!(js_divergence(&[-1.0], &[1.0]).is_err());
        assert_eq!(token_histogram(&[0, 2, 2], 3).unwrap(), vec![1.0, 0.0, 2.0]);
        assert!(token_histogram(&[3], 3).is_err());
    }

    #[test]
    fn l1_errors() {
        assert_eq!(time_l1(&[0.0, 1.0], &[1.0, 1.0]).unwrap(), 0.5);
        assert_eq!(
            spectral_l1(&[1.0], &[0.0], &[2.0, 2.0], &[2.0, 0.0]).unwrap(),
            0.5 * (1.0 + 1.0)
        );
        assert!(time_l1(&[], &[]).is_err());
        assert_eq!(sum_abs_diff(&[1.0, -1.0], &[0.5, 1.0]), 2.5);
    }

    #[test]
    fn perplexity_spans_one_to_k() {
        assert!((perplexity(&[5.0, 5.0, 5.0, 5.0]) - 4.0).abs() < 1e-12);
        assert!((perplexity(&[0.0, 7.0, 0.0]) - 1.0).abs() < 1e-12);
        assert_eq!(perplexity(&[0.0, 0.0]), 0.0);
    }
}
