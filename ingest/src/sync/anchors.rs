//! From anchors to a clock model that physics allows, and an honest statement of how far
//! it can be off.
//!
//! An anchor is one matched instant: a device time and the session time it corresponds
//! to. Anchors come from correlation windows spread over the whole recording; any one of
//! them can be wrong (a gait period off, a window where the two sensors moved
//! differently), so the model is the one the *largest consistent subset* supports:
//!
//! 1. every pair of anchors at least 10 s apart proposes the line through them, and every
//!    single anchor the drift-free line through it; the proposal with the most anchors
//!    within [`INLIER_TOLERANCE_S`] wins (ties: one whose drift lies within the physical
//!    bound — real crystals stay well inside ±200 ppm — then the smaller squared residual);
//! 2. least squares over its inliers gives the model; should that leave the bound (an
//!    inlier set too short in time to pin the drift), the drift is clamped to the bound
//!    and only the offset fitted, which the caller reports;
//! 3. the uncertainty is the standard error of the fitted line over the stream's span,
//!    from the inliers' residual spread blended with a prior per anchor kind (two anchors
//!    fit any line exactly, which is no evidence of precision), times a coverage factor,
//!    plus a floor for what residuals cannot see (a sensor whose motion systematically
//!    leads or lags the trunk's).

use super::model::{ClockModel, least_squares};

/// Anchors further than this from the proposed line are not its support, seconds.
pub const INLIER_TOLERANCE_S: f64 = 0.015;
/// Coverage factors of the two stated uncertainties: the typical (median over the
/// recording) error, and the error at the recording's worst instant. Calibrated on
/// simulated sessions of seeds 200–204 (4 and 10 min, 3 participants; not the acceptance
/// seeds 100–109): with them the typical bound covered the true median error of 95 % of
/// the streams, the worst-instant bound the true max error of 98 %.
const Z_TYPICAL: f64 = 1.5;
const Z_WORST: f64 = 3.0;
/// Pseudo-observations of the prior anchor spread in the variance estimate.
const PRIOR_WEIGHT: f64 = 2.0;

pub use narrated_dataset::sync::Anchor;

/// What the evidence supports, and how well.
#[derive(Clone, Debug, PartialEq)]
pub struct Solved {
    /// The clock model.
    pub model: ClockModel,
    /// Residuals of the used anchors, seconds (session − model).
    pub residuals_s: Vec<f64>,
    /// Anchors left out as inconsistent.
    pub rejected: usize,
    /// Largest disagreement of a rejected anchor with the model, seconds.
    pub worst_rejected_s: f64,
    /// How far the rejected anchors would have moved the model, had they been kept:
    /// the largest difference over the span between the least-squares line through every
    /// anchor and the model, seconds.
    pub pull_s: f64,
    /// The least-squares drift of the inliers when it left the bound (then clamped), ppm.
    pub clamped_from_ppm: Option<f64>,
    /// Whether the drift could not be observed at all (one anchor, or all at one instant):
    /// the model is offset only.
    pub offset_only: bool,
    /// Stated uncertainty of its session times.
    pub uncertainty: Uncertainty,
}

/// How far a clock model's session times may be off, seconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Uncertainty {
    /// The typical error: a bound on the median over the recording.
    pub typical_s: f64,
    /// The error at the worst instant: a bound on the maximum over the recording.
    pub worst_s: f64,
}

impl Uncertainty {
    /// No evidence at all.
    pub const UNKNOWN: Self = Self {
        typical_s: f64::INFINITY,
        worst_s: f64::INFINITY,
    };

    fn at_least(self, s: f64) -> Self {
        Self {
            typical_s: self.typical_s.max(s),
            worst_s: self.worst_s.max(s),
        }
    }
}

/// How an anchor kind's errors behave, for the uncertainty.
#[derive(Clone, Copy, Debug)]
pub struct Prior {
    /// Typical error of one anchor, seconds.
    pub anchor_sd_s: f64,
    /// What residuals cannot reveal, seconds, added to the stated uncertainty.
    pub floor_s: f64,
}

/// The drift bound as a range of rates (`session = offset + rate · device`).
fn rate_range(bound_ppm: f64) -> (f64, f64) {
    (
        1.0 / (1.0 + bound_ppm * 1e-6),
        1.0 / (1.0 - bound_ppm * 1e-6),
    )
}

/// Solves the anchors (marking `used`) into a model over `span` (device seconds).
#[must_use]
pub fn solve(
    anchors: &mut [Anchor],
    bound_ppm: f64,
    span: (f64, f64),
    prior: Prior,
) -> Option<Solved> {
    if anchors.is_empty() {
        return None;
    }
    let (lo, hi) = rate_range(bound_ppm);
    let line = |a: &Anchor, rate: f64| ClockModel {
        offset_s: a.session_s - rate * a.device_s,
        rate,
    };
    let mut proposals: Vec<ClockModel> = anchors.iter().map(|a| line(a, 1.0)).collect();
    for (i, a) in anchors.iter().enumerate() {
        for b in &anchors[i + 1..] {
            let dd = b.device_s - a.device_s;
            if dd.abs() < 10.0 {
                continue;
            }
            // Lines outside the bound are proposed too: anchors that agree on an
            // unphysical drift are a finding to report (clamped below), not to hide.
            proposals.push(line(a, (b.session_s - a.session_s) / dd));
        }
    }
    // Most support first; among equals, a physical drift, then the smaller squared residual.
    let score = |m: &ClockModel| {
        let (n, sq) = anchors.iter().fold((0usize, 0.0f64), |(n, sq), a| {
            let r = a.session_s - m.to_session(a.device_s);
            if r.abs() <= INLIER_TOLERANCE_S {
                (n + 1, sq + r * r)
            } else {
                (n, sq)
            }
        });
        (n, (lo..=hi).contains(&m.rate), sq)
    };
    let better = |a: &(usize, bool, f64), b: &(usize, bool, f64)| {
        (a.0, a.1)
            .cmp(&(b.0, b.1))
            .then(b.2.total_cmp(&a.2))
            .is_gt()
    };
    let best = proposals.iter().map(|m| (score(m), *m)).fold(
        None,
        |b: Option<((usize, bool, f64), ClockModel)>, p| match b {
            Some(ref q) if !better(&p.0, &q.0) => b,
            _ => Some(p),
        },
    )?;
    let seed = best.1;
    for a in anchors.iter_mut() {
        a.used = (a.session_s - seed.to_session(a.device_s)).abs() <= INLIER_TOLERANCE_S;
    }
    let used: Vec<(f64, f64)> = anchors
        .iter()
        .filter(|a| a.used)
        .map(|a| (a.device_s, a.session_s))
        .collect();
    let n = used.len() as f64;
    let md = used.iter().map(|p| p.0).sum::<f64>() / n;
    let ms = used.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = used.iter().map(|p| (p.0 - md) * (p.0 - md)).sum();
    let sxy: f64 = used.iter().map(|p| (p.0 - md) * (p.1 - ms)).sum();
    let offset_only = used.len() < 2 || sxx < 1.0;
    let (rate, clamped_from_ppm) = if offset_only {
        (1.0, None)
    } else {
        let r = sxy / sxx;
        if (lo..=hi).contains(&r) {
            (r, None)
        } else {
            (r.clamp(lo, hi), Some((1.0 / r - 1.0) * 1e6))
        }
    };
    let model = ClockModel {
        offset_s: ms - rate * md,
        rate,
    };
    let residuals_s: Vec<f64> = used.iter().map(|&(d, s)| s - model.to_session(d)).collect();
    let pull_s = pull(anchors, &model, span);
    let worst_rejected_s = anchors
        .iter()
        .filter(|a| !a.used)
        .map(|a| (a.session_s - model.to_session(a.device_s)).abs())
        .fold(0.0, f64::max);
    let mut uncertainty = line_uncertainty(&used, &model, offset_only, prior, span, bound_ppm);
    if clamped_from_ppm.is_some() {
        // The inliers themselves disagree with physics: the clamped line explains them
        // no better than its largest residual.
        uncertainty = uncertainty.at_least(residuals_s.iter().fold(0.0f64, |m, r| m.max(r.abs())));
    }
    Some(Solved {
        model,
        residuals_s,
        rejected: anchors.iter().filter(|a| !a.used).count(),
        worst_rejected_s,
        pull_s,
        clamped_from_ppm,
        offset_only,
        uncertainty,
    })
}

/// How far the least-squares line through every anchor (rejected ones included) is from
/// `model` over `span`, seconds; 0 when none was rejected.
fn pull(anchors: &[Anchor], model: &ClockModel, span: (f64, f64)) -> f64 {
    if anchors.iter().all(|a| a.used) {
        return 0.0;
    }
    let all: Vec<(f64, f64)> = anchors.iter().map(|a| (a.device_s, a.session_s)).collect();
    least_squares(&all).map_or(f64::INFINITY, |m| {
        [span.0, span.1]
            .iter()
            .map(|&t| (m.to_session(t) - model.to_session(t)).abs())
            .fold(0.0, f64::max)
    })
}

/// The stated uncertainty of a line fitted to `used` (device, session) points over `span`
/// (device seconds). The line's standard error at time `t` is `sd · √(1/n + (t − t̄)²/Sxx)`,
/// with `sd` the residual spread blended with the prior (`n − parameters` degrees of
/// freedom: two anchors fit any line exactly, which is no evidence of precision); the
/// typical bound takes its RMS over the span, the worst bound its value at the span's
/// worse end, each times its coverage factor, plus the prior's floor. An offset-only line
/// adds the drift it could not observe, anywhere within the bound.
#[must_use]
pub fn line_uncertainty(
    used: &[(f64, f64)],
    model: &ClockModel,
    offset_only: bool,
    prior: Prior,
    span: (f64, f64),
    bound_ppm: f64,
) -> Uncertainty {
    if used.is_empty() {
        return Uncertainty::UNKNOWN;
    }
    let n = used.len() as f64;
    let md = used.iter().map(|p| p.0).sum::<f64>() / n;
    let sxx: f64 = used.iter().map(|p| (p.0 - md) * (p.0 - md)).sum();
    let params = if offset_only { 1.0 } else { 2.0 };
    let ss: f64 = used
        .iter()
        .map(|&(d, s)| (s - model.to_session(d)).powi(2))
        .sum();
    let dof = (n - params).max(0.0);
    let sd = ((ss + PRIOR_WEIGHT * prior.anchor_sd_s.powi(2)) / (dof + PRIOR_WEIGHT)).sqrt();
    // (t − t̄)² at the worse end, and averaged over a uniform span.
    let worst_sq = [span.0, span.1]
        .iter()
        .map(|t| (t - md).powi(2))
        .fold(0.0, f64::max);
    let mean_sq = (span.1 - span.0).powi(2) / 12.0 + (0.5 * (span.0 + span.1) - md).powi(2);
    let (typical, worst) = if offset_only || sxx < 1.0 {
        let drift = bound_ppm * 1e-6;
        (
            sd / n.sqrt() + drift * mean_sq.sqrt(),
            sd / n.sqrt() + drift * worst_sq.sqrt(),
        )
    } else {
        (
            sd * (1.0 / n + mean_sq / sxx).sqrt(),
            sd * (1.0 / n + worst_sq / sxx).sqrt(),
        )
    };
    Uncertainty {
        typical_s: Z_TYPICAL * typical + prior.floor_s,
        worst_s: Z_WORST * worst + prior.floor_s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PRIOR: Prior = Prior {
        anchor_sd_s: 0.003,
        floor_s: 0.002,
    };

    fn anchors(truth: ClockModel, at: &[f64], noise: f64) -> Vec<Anchor> {
        at.iter()
            .enumerate()
            .map(|(k, &d)| Anchor {
                device_s: d,
                session_s: truth.to_session(d) + if k % 2 == 0 { noise } else { -noise },
                corr: 0.8,
                used: false,
            })
            .collect()
    }

    #[test]
    fn one_wrong_anchor_cannot_pull_the_drift() {
        let truth = ClockModel {
            offset_s: -3.2,
            rate: 1.0 - 60e-6,
        };
        let mut a = anchors(
            truth,
            &[10.0, 40.0, 70.0, 100.0, 130.0, 160.0, 190.0, 220.0],
            0.002,
        );
        // The closing window matched 0.2 s off: least squares over all would read ≈ +900 ppm.
        a[7].session_s += 0.2;
        let s = solve(&mut a, 200.0, (0.0, 230.0), PRIOR).unwrap();
        assert_eq!(s.rejected, 1);
        assert!(!a[7].used);
        assert!(
            (s.model.drift_ppm() - 60.0).abs() < 25.0,
            "{}",
            s.model.drift_ppm()
        );
        assert!((s.worst_rejected_s - 0.2).abs() < 0.01);
        for t in [0.0, 115.0, 230.0] {
            assert!((s.model.to_session(t) - truth.to_session(t)).abs() < s.uncertainty.worst_s);
        }
        assert!(s.uncertainty.typical_s < 0.01, "{:?}", s.uncertainty);
        assert!(s.uncertainty.typical_s < s.uncertainty.worst_s);
    }

    #[test]
    fn drift_beyond_the_bound_is_clamped_and_says_so() {
        let truth = ClockModel {
            offset_s: 1.0,
            rate: 1.0 / (1.0 + 600e-6),
        };
        let mut a = anchors(truth, &[10.0, 40.0, 70.0], 0.0);
        let s = solve(&mut a, 200.0, (0.0, 80.0), PRIOR).unwrap();
        let from = s.clamped_from_ppm.unwrap();
        assert!((from - 600.0).abs() < 1.0, "{from}");
        assert!((s.model.drift_ppm() - 200.0).abs() < 1e-6);
    }

    #[test]
    fn two_anchors_are_not_proof_of_precision() {
        let truth = ClockModel {
            offset_s: 0.5,
            rate: 1.0,
        };
        let mut two = anchors(truth, &[10.0, 200.0], 0.0);
        let mut many = anchors(truth, &[10.0, 40.0, 70.0, 100.0, 130.0, 160.0, 200.0], 0.0);
        let (a, b) = (
            solve(&mut two, 200.0, (0.0, 210.0), PRIOR).unwrap(),
            solve(&mut many, 200.0, (0.0, 210.0), PRIOR).unwrap(),
        );
        assert!(
            a.uncertainty.worst_s > b.uncertainty.worst_s,
            "{:?} vs {:?}",
            a.uncertainty,
            b.uncertainty
        );
        let mut one = anchors(truth, &[10.0], 0.0);
        let s = solve(&mut one, 200.0, (0.0, 600.0), PRIOR).unwrap();
        assert!(s.offset_only);
        // Unobserved drift within ±200 ppm over 590 s: up to 118 ms.
        assert!(s.uncertainty.worst_s > 0.1, "{:?}", s.uncertainty);
    }
}
