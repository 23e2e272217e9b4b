//! Inter-annotator agreement between two sets of intervals of one session.
//!
//! - **Cohen's κ on class per frame**: the recording cut into frames (30 Hz by default),
//!   each frame labelled with the class of the interval covering it (the latest-starting one
//!   where intervals overlap) or `none`; κ = (pₒ − pₑ) / (1 − pₑ) over those labels.
//! - **Interval F1 at tIoU ≥ 0.5**: one-to-one greedy matching by best tIoU, `A` as
//!   reference; F1 = 2·TP / (|A| + |B|), class-agnostic.
//! - **Disagreements**: maximal runs of frames where the two labels differ.

use narrated_dataset::{AnnotatedInterval, Interval};
use serde::Serialize;

/// A run of frames where the annotators disagree.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Disagreement {
    /// Start, seconds.
    pub start_s: f64,
    /// End, seconds.
    pub end_s: f64,
    /// Annotator A's class (`none` where unlabelled).
    pub a: String,
    /// Annotator B's class.
    pub b: String,
}

/// Agreement figures.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Agreement {
    /// Frames compared.
    pub frames: usize,
    /// Fraction of frames with the same label.
    pub observed: f64,
    /// Cohen's kappa (`None` when chance agreement is 1).
    pub kappa: Option<f64>,
    /// Matched intervals at tIoU ≥ 0.5.
    pub matched: usize,
    /// Interval F1 at tIoU ≥ 0.5.
    pub interval_f1: f64,
    /// Where they disagree.
    pub disagreements: Vec<Disagreement>,
}

/// The per-frame class labels of `intervals` over `[0, duration_s)` at `fps`.
#[must_use]
pub fn frame_labels(intervals: &[AnnotatedInterval], duration_s: f64, fps: f64) -> Vec<String> {
    let n = (duration_s * fps).floor() as usize;
    let mut sorted: Vec<&AnnotatedInterval> = intervals.iter().collect();
    sorted.sort_by_key(|iv| (iv.interval.start, iv.id));
    (0..n)
        .map(|k| {
            let t = narrated_dataset::Timestamp::from_secs_f64((k as f64 + 0.5) / fps);
            sorted
                .iter()
                .rev()
                .find(|iv| iv.interval.contains(t))
                .and_then(|iv| iv.class_key.clone())
                .unwrap_or_else(|| "none".into())
        })
        .collect()
}

fn tiou(a: &Interval, b: &Interval) -> f64 {
    let inter = a.overlap(b).as_secs_f64();
    let union = a.duration().as_secs_f64() + b.duration().as_secs_f64() - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

/// Compares annotators `a` and `b` over a recording of `duration_s` seconds.
#[must_use]
pub fn agreement(
    a: &[AnnotatedInterval],
    b: &[AnnotatedInterval],
    duration_s: f64,
    fps: f64,
) -> Agreement {
    let (la, lb) = (
        frame_labels(a, duration_s, fps),
        frame_labels(b, duration_s, fps),
    );
    let n = la.len();
    let same = la.iter().zip(&lb).filter(|(x, y)| x == y).count();
    let observed = if n == 0 { 0.0 } else { same as f64 / n as f64 };
    let mut counts: std::collections::BTreeMap<&str, (usize, usize)> =
        std::collections::BTreeMap::new();
    for (x, y) in la.iter().zip(&lb) {
        counts.entry(x).or_default().0 += 1;
        counts.entry(y).or_default().1 += 1;
    }
    let expected: f64 = counts
        .values()
        .map(|(ca, cb)| (*ca as f64 / n.max(1) as f64) * (*cb as f64 / n.max(1) as f64))
        .sum();
    let kappa = (expected < 1.0).then(|| (observed - expected) / (1.0 - expected));
    // Greedy one-to-one matching by tIoU.
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            let t = tiou(&x.interval, &y.interval);
            if t >= 0.5 {
                pairs.push((t, i, j));
            }
        }
    }
    pairs.sort_by(|p, q| q.0.total_cmp(&p.0).then(p.1.cmp(&q.1)).then(p.2.cmp(&q.2)));
    let (mut used_a, mut used_b, mut matched) = (vec![false; a.len()], vec![false; b.len()], 0);
    for (_, i, j) in pairs {
        if !used_a[i] && !used_b[j] {
            used_a[i] = true;
            used_b[j] = true;
            matched += 1;
        }
    }
    let interval_f1 = if a.len() + b.len() == 0 {
        1.0
    } else {
        2.0 * matched as f64 / (a.len() + b.len()) as f64
    };
    let mut disagreements = Vec::new();
    let mut k = 0;
    while k < n {
        if la[k] == lb[k] {
            k += 1;
            continue;
        }
        let start = k;
        while k < n && la[k] == la[start] && lb[k] == lb[start] {
            k += 1;
        }
        disagreements.push(Disagreement {
            start_s: start as f64 / fps,
            end_s: k as f64 / fps,
            a: la[start].clone(),
            b: lb[start].clone(),
        });
    }
    Agreement {
        frames: n,
        observed,
        kappa,
        matched,
        interval_f1,
        disagreements,
    }
}
