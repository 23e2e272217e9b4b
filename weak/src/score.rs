//! How good a weak tier is: per 1 s epoch, the predicted label (the first of the given
//! tiers covering the epoch's centre) against the reference label (the reference interval
//! covering it); epochs without a reference label are not scored. Per class: support,
//! predictions, precision, recall and F1 over the scored epochs.

use narrated_dataset::{Interval, Timestamp, WeakLabel};
use serde::Serialize;

/// One class's figures.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ClassScore {
    /// Label.
    pub class: String,
    /// Reference epochs of the class.
    pub support: usize,
    /// Epochs predicted as the class.
    pub predicted: usize,
    /// Precision.
    pub precision: f64,
    /// Recall.
    pub recall: f64,
    /// F1.
    pub f1: f64,
}

/// The score of some tiers.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TierScore {
    /// Tiers consulted, in priority order.
    pub tiers: Vec<String>,
    /// Epochs scored.
    pub epochs: usize,
    /// Per class.
    pub classes: Vec<ClassScore>,
}

/// Scores `labels` of `tiers` against `reference` over `[0, duration_s)`.
#[must_use]
pub fn score(
    labels: &[WeakLabel],
    tiers: &[&str],
    reference: &[(Interval, String)],
    classes: &[&str],
    duration_s: f64,
) -> TierScore {
    let mut counts = vec![(0usize, 0usize, 0usize); classes.len()]; // support, predicted, tp
    let mut epochs = 0;
    for k in 0..duration_s.max(0.0).floor() as usize {
        let t = Timestamp::from_secs_f64(k as f64 + 0.5);
        let Some((_, truth)) = reference.iter().find(|(iv, _)| iv.contains(t)) else {
            continue;
        };
        epochs += 1;
        let predicted = tiers.iter().find_map(|tier| {
            labels
                .iter()
                .find(|l| l.source == *tier && l.interval.contains(t))
                .map(|l| l.label.as_str())
        });
        for (c, (support, pred, tp)) in classes.iter().zip(counts.iter_mut()) {
            let (is_t, is_p) = (truth == c, predicted == Some(*c));
            *support += usize::from(is_t);
            *pred += usize::from(is_p);
            *tp += usize::from(is_t && is_p);
        }
    }
    let ratio = |a: usize, b: usize| if b == 0 { 0.0 } else { a as f64 / b as f64 };
    TierScore {
        tiers: tiers.iter().map(|s| (*s).to_owned()).collect(),
        epochs,
        classes: classes
            .iter()
            .zip(counts)
            .map(|(c, (support, predicted, tp))| {
                let (p, r) = (ratio(tp, predicted), ratio(tp, support));
                ClassScore {
                    class: (*c).to_owned(),
                    support,
                    predicted,
                    precision: p,
                    recall: r,
                    f1: if p + r > 0.0 {
                        2.0 * p * r / (p + r)
                    } else {
                        0.0
                    },
                }
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wl(tier: &str, a: f64, b: f64, label: &str) -> WeakLabel {
        WeakLabel {
            source: tier.into(),
            interval: Interval::from_secs(a, b),
            label: label.into(),
            class_key: None,
            confidence: 1.0,
        }
    }

    #[test]
    fn epochs_count_by_priority_and_reference() {
        let labels = [wl("loc", 0.0, 2.0, "walk"), wl("pos", 0.0, 4.0, "stand")];
        let reference = [
            (Interval::from_secs(0.0, 3.0), "walk".to_owned()),
            (Interval::from_secs(3.0, 4.0), "stand".to_owned()),
        ];
        let s = score(
            &labels,
            &["loc", "pos"],
            &reference,
            &["walk", "stand"],
            5.0,
        );
        assert_eq!(s.epochs, 4);
        let walk = &s.classes[0];
        assert_eq!((walk.support, walk.predicted), (3, 2));
        assert!((walk.precision - 1.0).abs() < 1e-12 && (walk.recall - 2.0 / 3.0).abs() < 1e-12);
        let stand = &s.classes[1];
        assert_eq!((stand.support, stand.predicted), (1, 2));
        assert!((stand.f1 - 2.0 * 0.5 / 1.5).abs() < 1e-12);
    }
}
