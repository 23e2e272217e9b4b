//! Temporal intersection over union on continuous seconds.

use serde::{Deserialize, Serialize};

/// A span `[start, end]` in seconds, as the metrics see intervals.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Span {
    /// Start, in seconds.
    pub start: f64,
    /// End, in seconds.
    pub end: f64,
}

impl Span {
    /// The span `[start, end]`.
    #[must_use]
    pub const fn new(start: f64, end: f64) -> Self {
        Self { start, end }
    }

    /// `end - start`.
    #[must_use]
    pub fn length(&self) -> f64 {
        self.end - self.start
    }
}

/// tIoU = |A ∩ B| / |A ∪ B| on continuous time (no "+1" frame convention).
///
/// Matches ActivityNet's `segment_iou`: intersection clipped at zero, union =
/// |A| + |B| − |A ∩ B|. Where that union is not positive (two zero-length spans) the
/// reference divides by zero; here the tIoU is defined as 0, so degenerate intervals
/// never match anything.
#[must_use]
pub fn tiou(a: Span, b: Span) -> f64 {
    let inter = (a.end.min(b.end) - a.start.max(b.start)).max(0.0);
    let union = a.length() + b.length() - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_tious() {
        assert_eq!(tiou(Span::new(0.0, 10.0), Span::new(5.0, 15.0)), 5.0 / 15.0);
        assert_eq!(tiou(Span::new(0.0, 10.0), Span::new(0.0, 10.0)), 1.0);
        assert_eq!(tiou(Span::new(0.0, 1.0), Span::new(2.0, 3.0)), 0.0);
        assert_eq!(tiou(Span::new(0.0, 1.0), Span::new(1.0, 3.0)), 0.0);
        assert_eq!(tiou(Span::new(2.0, 2.0), Span::new(2.0, 2.0)), 0.0);
        assert_eq!(tiou(Span::new(0.0, 4.0), Span::new(1.0, 2.0)), 0.25);
    }
}
