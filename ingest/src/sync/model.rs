//! Clock models: `session = offset + rate · device`, fitted from matched events.

pub use narrated_dataset::sync::{ClockModel, Fit};

/// Fits `session ≈ offset + rate · device` to pairs, rejecting outliers: pairs whose
/// residual exceeds `max(3 × MAD, tolerance)` are dropped and the fit repeated. With one
/// pair the rate is 1.
#[must_use]
pub fn fit(pairs: &[(f64, f64)], tolerance_s: f64) -> Option<Fit> {
    let mut used: Vec<(f64, f64)> = pairs.to_vec();
    let mut rejected = 0;
    loop {
        let model = least_squares(&used)?;
        let residuals: Vec<f64> = used.iter().map(|&(d, s)| s - model.to_session(d)).collect();
        let mut abs: Vec<f64> = residuals.iter().map(|r| r.abs()).collect();
        abs.sort_by(f64::total_cmp);
        let mad = abs[abs.len() / 2] * 1.4826;
        let limit = (3.0 * mad).max(tolerance_s);
        let keep: Vec<(f64, f64)> = used
            .iter()
            .zip(&residuals)
            .filter(|(_, r)| r.abs() <= limit)
            .map(|(p, _)| *p)
            .collect();
        if keep.len() == used.len() || keep.len() < 2 {
            return Some(Fit {
                model,
                events: used.len(),
                rejected,
                residuals_s: residuals,
            });
        }
        rejected += used.len() - keep.len();
        used = keep;
    }
}

/// The least-squares line through (device, session) pairs: one pair gives the drift-free
/// line through it, pairs at one device time their mean offset; `None` without pairs.
pub(crate) fn least_squares(pairs: &[(f64, f64)]) -> Option<ClockModel> {
    match pairs {
        [] => None,
        [(d, s)] => Some(ClockModel::shift(s - d)),
        _ => {
            let n = pairs.len() as f64;
            let (md, ms) = pairs
                .iter()
                .fold((0.0, 0.0), |(a, b), (d, s)| (a + d / n, b + s / n));
            let (mut sxy, mut sxx) = (0.0, 0.0);
            for (d, s) in pairs {
                sxy += (d - md) * (s - ms);
                sxx += (d - md) * (d - md);
            }
            if sxx <= 0.0 {
                return Some(ClockModel::shift(ms - md));
            }
            let rate = sxy / sxx;
            Some(ClockModel {
                offset_s: ms - rate * md,
                rate,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fits_offset_and_drift_and_rejects_outliers() {
        let truth = ClockModel {
            offset_s: -1234.5,
            rate: 1.0 - 55e-6,
        };
        let mut pairs: Vec<(f64, f64)> = (0..10)
            .map(|i| {
                let d = 1300.0 + f64::from(i) * 350.0;
                (
                    d,
                    truth.to_session(d) + if i % 2 == 0 { 0.004 } else { -0.004 },
                )
            })
            .collect();
        pairs.push((2000.0, truth.to_session(2000.0) + 0.5));
        let f = fit(&pairs, 0.02).unwrap();
        assert_eq!(f.rejected, 1);
        assert!(
            (f.model.rate - truth.rate).abs() < 3e-6,
            "rate {}",
            f.model.rate
        );
        assert!(
            (f.model.drift_ppm() - 55.0).abs() < 3.0,
            "{}",
            f.model.drift_ppm()
        );
        assert!(f.residuals_s.iter().all(|r| r.abs() < 0.006));
        assert_eq!(
            fit(&[(5.0, 7.0)], 0.01).unwrap().model,
            ClockModel::shift(2.0)
        );
    }
}
