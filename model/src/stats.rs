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
