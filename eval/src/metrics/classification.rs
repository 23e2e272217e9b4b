//! Closed-set diagnostics: accuracy, per-class precision/recall/F1, Macro-F1 over all
//! classes of the taxonomy, the held-out variants, and the confusion matrix.

use narrated_dataset::svg::Svg;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;

/// Per-class scores.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClassScore {
    /// Class id.
    pub class: u16,
    /// Ground-truth instances.
    pub support: usize,
    /// Predicted instances.
    pub predicted: usize,
    /// Precision (0 when nothing was predicted as the class).
    pub precision: f64,
    /// Recall (0 when the class has no ground truth).
    pub recall: f64,
    /// F1 (0 when precision + recall is 0).
    pub f1: f64,
}

/// Closed-set results.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClassificationReport {
    /// Intervals evaluated.
    pub n: usize,
    /// Fraction correct (`None` when `n == 0`).
    pub accuracy: Option<f64>,
    /// Unweighted mean F1 over the evaluated classes.
    pub macro_f1: f64,
    /// One entry per evaluated class, in the order given.
    pub per_class: Vec<ClassScore>,
}

/// A confusion matrix: `counts[truth][prediction]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConfusionMatrix {
    /// Number of classes.
    pub n_classes: usize,
    /// Row = ground truth, column = prediction.
    pub counts: Vec<Vec<u64>>,
}

impl ConfusionMatrix {
    /// Counts `(truth, prediction)` pairs; ids ≥ `n_classes` are an error.
    pub fn new(truth: &[u16], pred: &[u16], n_classes: usize) -> crate::Result<Self> {
        if truth.len() != pred.len() {
            return Err(crate::Error::Invalid(format!(
                "{} ground-truth labels but {} predictions",
                truth.len(),
                pred.len()
            )));
        }
        let mut counts = vec![vec![0u64; n_classes]; n_classes];
        for (i, (&t, &p)) in truth.iter().zip(pred).enumerate() {
            let (t, p) = (usize::from(t), usize::from(p));
            if t >= n_classes || p >= n_classes {
                return Err(crate::Error::Invalid(format!(
                    "item {i}: class id {} is outside the {n_classes} classes",
                    t.max(p)
                )));
            }
            counts[t][p] += 1;
        }
        Ok(Self { n_classes, counts })
    }

    /// Scores restricted to `classes`: precision, recall and F1 per class with
    /// zero-division → 0 (scikit-learn's `zero_division=0`), Macro-F1 their unweighted mean.
    #[must_use]
    pub fn report(&self, classes: &[u16]) -> ClassificationReport {
        let n: u64 = self.counts.iter().flatten().sum();
        let correct: u64 = (0..self.n_classes).map(|c| self.counts[c][c]).sum();
        let ratio = |a: u64, b: u64| if b == 0 { 0.0 } else { a as f64 / b as f64 };
        let per_class: Vec<ClassScore> = classes
            .iter()
            .map(|&c| {
                let c_idx = usize::from(c);
                let tp = self.counts[c_idx][c_idx];
                let support: u64 = self.counts[c_idx].iter().sum();
                let predicted: u64 = self.counts.iter().map(|row| row[c_idx]).sum();
                let precision = ratio(tp, predicted);
                let recall = ratio(tp, support);
                let f1 = if precision + recall > 0.0 {
                    2.0 * precision * recall / (precision + recall)
                } else {
                    0.0
                };
                ClassScore {
                    class: c,
                    support: support as usize,
                    predicted: predicted as usize,
                    precision,
                    recall,
                    f1,
                }
            })
            .collect();
        let macro_f1 = if per_class.is_empty() {
            0.0
        } else {
            per_class.iter().map(|s| s.f1).sum::<f64>() / per_class.len() as f64
        };
        ClassificationReport {
            n: n as usize,
            accuracy: (n > 0).then(|| ratio(correct, n)),
            macro_f1,
            per_class,
        }
    }

    /// The matrix as CSV with class names as header and first column.
    #[must_use]
    pub fn to_csv(&self, names: &[String]) -> String {
        let name = |i: usize| names.get(i).cloned().unwrap_or_else(|| i.to_string());
        let mut out = String::from("truth\\prediction");
        for j in 0..self.n_classes {
            let _ = write!(out, ",{}", name(j));
        }
        out.push('\n');
        for (i, row) in self.counts.iter().enumerate() {
            out.push_str(&name(i));
            for v in row {
                let _ = write!(out, ",{v}");
            }
            out.push('\n');
        }
        out
    }

    /// The matrix as an SVG heat map (rows normalized by support), readable in any browser.
    #[must_use]
    pub fn to_svg(&self, names: &[String]) -> String {
        let (cell, label) = (24.0, 90.0);
        let size = label + cell * self.n_classes as f64 + 10.0;
        let name = |i: usize| names.get(i).cloned().unwrap_or_else(|| i.to_string());
        let mut svg = Svg::new(size, size, 10);
        for i in 0..self.n_classes {
            let y = label + i as f64 * cell;
            let x = label + i as f64 * cell + cell / 2.0;
            svg.text(
                label - 4.0,
                y + cell / 2.0 + 3.0,
                "text-anchor=\"end\"",
                &name(i),
            )
            .text(
                0.0,
                0.0,
                &format!(
                    "transform=\"translate({x:.1},{:.1}) rotate(-60)\"",
                    label - 4.0
                ),
                &name(i),
            );
            let support: u64 = self.counts[i].iter().sum();
            for j in 0..self.n_classes {
                let v = self.counts[i][j];
                let frac = if support == 0 {
                    0.0
                } else {
                    v as f64 / support as f64
                };
                let shade = 255 - (frac * 200.0).round() as u8;
                let x = label + j as f64 * cell;
                svg.rect(
                    (x, y),
                    (cell, cell),
                    &format!("fill=\"rgb({shade},{shade},255)\" stroke=\"#ddd\""),
                    Some(&format!("{} → {}: {v}", name(i), name(j))),
                );
                if v > 0 {
                    svg.text(
                        x + cell / 2.0,
                        y + cell / 2.0 + 3.0,
                        "text-anchor=\"middle\"",
                        &v.to_string(),
                    );
                }
            }
        }
        svg.finish()
    }
}

/// Accuracy and Macro-F1 over all `n_classes` classes (a class absent from both truth and
/// prediction has F1 = 0 and still counts in the mean, as the paper states).
pub fn evaluate(
    truth: &[u16],
    pred: &[u16],
    n_classes: usize,
) -> crate::Result<(ClassificationReport, ConfusionMatrix)> {
    let cm = ConfusionMatrix::new(truth, pred, n_classes)?;
    let classes: Vec<u16> = (0..n_classes as u16).collect();
    Ok((cm.report(&classes), cm))
}

/// Held-out Accuracy and Macro-F1: only intervals whose ground truth is a held-out class,
/// F1 averaged over the held-out classes only.
pub fn evaluate_held_out(
    truth: &[u16],
    pred: &[u16],
    n_classes: usize,
    held_out: &[u16],
) -> crate::Result<ClassificationReport> {
    if truth.len() != pred.len() {
        return Err(crate::Error::Invalid(format!(
            "{} ground-truth labels but {} predictions",
            truth.len(),
            pred.len()
        )));
    }
    let (t, p): (Vec<u16>, Vec<u16>) = truth
        .iter()
        .zip(pred)
        .filter(|(t, _)| held_out.contains(t))
        .map(|(t, p)| (*t, *p))
        .unzip();
    Ok(ConfusionMatrix::new(&t, &p, n_classes)?.report(held_out))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_macro_f1_counts_absent_classes() {
        // 4 classes; class 3 never appears. Class 0: P=1/2 R=1/2; class 1: P=1 R=1/2;
        // class 2: P=1/2 R=1.
        let truth = [0, 0, 1, 1, 2];
        let pred = [0, 2, 1, 0, 2];
        let (r, cm) = evaluate(&truth, &pred, 4).unwrap();
        assert_eq!(r.accuracy, Some(0.6));
        let f1 = [0.5, 2.0 / 3.0, 2.0 / 3.0, 0.0];
        assert!((r.macro_f1 - f1.iter().sum::<f64>() / 4.0).abs() < 1e-12);
        assert_eq!(cm.counts[0], vec![1, 0, 1, 0]);
        let csv = cm.to_csv(&["a".into(), "b".into(), "c".into(), "d".into()]);
        assert!(
            csv.starts_with("truth\\prediction,a,b,c,d\na,1,0,1,0\n"),
            "{csv}"
        );
        assert!(cm.to_svg(&[]).contains("<svg"));
        let ho = evaluate_held_out(&truth, &pred, 4, &[1, 3]).unwrap();
        assert_eq!(ho.n, 2);
        assert_eq!(ho.accuracy, Some(0.5));
        // Within held-out intervals class 1: P = 1, R = 1/2 -> F1 2/3; class 3: 0.
        assert!((ho.macro_f1 - (2.0 / 3.0) / 2.0).abs() < 1e-12);
        assert!(evaluate(&[5], &[0], 4).is_err());
        assert!(evaluate(&[0], &[], 4).is_err());
    }
}
