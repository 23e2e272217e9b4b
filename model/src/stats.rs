//! Summary statistics the ablation tables share, and the parsing of their row names.

/// Mean and sample standard deviation (n − 1; 0 for one value).
#[must_use]
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    if values.len() < 2 {
        return (mean, 0.0);
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

/// [`mean_std`] of the values `f` gives for `items` (those it gives at all); NaN ± NaN
/// when it gives none (a column no cell of a row has: the table prints `NaN`).
pub fn column<T>(items: &[T], f: impl Fn(&T) -> Option<f64>) -> (f64, f64) {
    let v: Vec<f64> = items.iter().filter_map(f).collect();
    if v.is_empty() {
        (f64::NAN, f64::NAN)
    } else {
        mean_std(&v)
    }
}

/// Paired differences (ours − theirs, one per matched cell) as the benchmark's
/// comparison sentences state them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Paired {
    /// Matched cells.
    pub n: usize,
    /// Those where the difference is positive.
    pub ahead: usize,
    /// Mean difference.
    pub mean: f64,
    /// Its sample standard deviation.
    pub sd: f64,
    /// Smallest difference.
    pub low: f64,
    /// Largest difference.
    pub high: f64,
}

/// [`Paired`] of `diffs`; `None` when there are none.
#[must_use]
pub fn paired(diffs: &[f64]) -> Option<Paired> {
    if diffs.is_empty() {
        return None;
    }
    let (mean, sd) = mean_std(diffs);
    Some(Paired {
        n: diffs.len(),
        ahead: diffs.iter().filter(|&&d| d > 0.0).count(),
        mean,
        sd,
        low: diffs.iter().copied().fold(f64::INFINITY, f64::min),
        high: diffs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    })
}

/// The value of `all` whose `code` is `s`: an ablation's row named on the command line.
///
/// # Errors
/// On a name none has, listing those there are.
pub fn by_code<T: Copy>(s: &str, all: &[T], code: impl Fn(T) -> &'static str) -> crate::Result<T> {
    all.iter().copied().find(|&t| code(t) == s).ok_or_else(|| {
        let names: Vec<_> = all.iter().map(|&t| code(t)).collect();
        crate::Error::Invalid(format!(
            "unknown ablation row {s:?} (expected one of {})",
            names.join(", ")
        ))
    })
}
