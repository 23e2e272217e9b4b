//! Cross-correlation of activity envelopes between two streams: coarse-to-fine lag search
//! with sub-sample refinement.
//!
//! Body-worn sensors move together — every step, sit-down and jump shows in all of them at
//! once, with different amplitudes — so the normalized cross-correlation of their motion
//! envelopes peaks at the clock offset. The envelope is `||acc| − g|` (or `|free acc|`),
//! clipped so single impacts do not dominate.

use super::events::deviation;
use crate::RawImu;

/// A stream's motion envelope and its device times.
pub struct Envelope<'a> {
    t: std::borrow::Cow<'a, [f64]>,
    v: Vec<f32>,
}

impl<'a> Envelope<'a> {
    /// The clipped envelope of `raw`.
    #[must_use]
    pub fn new(raw: &'a RawImu) -> Self {
        Self {
            t: std::borrow::Cow::Borrowed(&raw.device_time_s),
            v: deviation(raw).into_iter().map(|d| d.min(25.0)).collect(),
        }
    }

    /// Any activity series: increasing times and values (a camera's motion energy, a
    /// whole-body envelope on the session clock).
    #[must_use]
    pub fn from_series(t: Vec<f64>, v: Vec<f32>) -> Envelope<'static> {
        Envelope {
            t: std::borrow::Cow::Owned(t),
            v,
        }
    }

    /// Samples of the reference window `[from, to)` (device times of this stream).
    fn window(&self, from: f64, to: f64) -> (Vec<f64>, Vec<f32>) {
        let lo = self.t.partition_point(|&s| s < from);
        let hi = self.t.partition_point(|&s| s < to);
        (self.t[lo..hi].to_vec(), self.v[lo..hi].to_vec())
    }
}

fn ncc(rt: &[f64], rv: &[f32], s: &Envelope<'_>, shift: f64) -> Option<f64> {
    // The window's times increase: walk the stream with one pointer instead of searching,
    // and accumulate the moments in one pass.
    let first = rt.first()?;
    let mut j = s.t.partition_point(|&x| x <= first + shift);
    let (mut n, mut sx, mut sy, mut sxx, mut syy, mut sxy) =
        (0usize, 0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (t, v) in rt.iter().zip(rv) {
        let x = t + shift;
        while j < s.t.len() && s.t[j] <= x {
            j += 1;
        }
        if j == 0 || j >= s.t.len() {
            continue;
        }
        let (a, b) = (s.t[j - 1], s.t[j]);
        if b - a > 0.2 {
            continue;
        }
        let w = ((x - a) / (b - a)) as f32;
        let (p, q) = (
            f64::from(*v),
            f64::from(s.v[j - 1] + (s.v[j] - s.v[j - 1]) * w),
        );
        n += 1;
        sx += p;
        sy += q;
        sxx += p * p;
        syy += q * q;
        sxy += p * q;
    }
    if n < rt.len() * 3 / 4 || n < 30 {
        return None;
    }
    let nf = n as f64;
    let cov = sxy - sx * sy / nf;
    let (vx, vy) = (sxx - sx * sx / nf, syy - sy * sy / nf);
    (vx > 0.0 && vy > 0.0).then(|| cov / (vx * vy).sqrt())
}

/// The shift `δ` (seconds) such that the reference window `[from, to)` (reference device
/// time) best matches the stream at reference time + `δ`, searched within `guess ± half`:
/// first at the stream's sample spacing, then finer around the peak, then a parabola
/// through the best three. Returns the shift and its correlation.
#[must_use]
pub fn best_shift(
    reference: &Envelope<'_>,
    stream: &Envelope<'_>,
    from: f64,
    to: f64,
    guess: f64,
    half: f64,
) -> Option<(f64, f64)> {
    let (rt, rv) = reference.window(from, to);
    if rt.len() < 60 {
        return None;
    }
    let search = |center: f64, half: f64, step: f64| -> Option<(f64, f64)> {
        let n = (half / step).ceil() as i64;
        let mut best: Option<(f64, f64)> = None;
        for i in -n..=n {
            let shift = center + i as f64 * step;
            if let Some(c) = ncc(&rt, &rv, stream, shift)
                && best.is_none_or(|(_, b)| c > b)
            {
                best = Some((shift, c));
            }
        }
        best
    };
    let (coarse, _) = search(guess, half, 1.0 / 30.0)?;
    let (fine, c) = search(coarse, 2.0 / 30.0, 1.0 / 300.0)?;
    let step = 1.0 / 300.0;
    let (cm, cp) = (
        ncc(&rt, &rv, stream, fine - step),
        ncc(&rt, &rv, stream, fine + step),
    );
    let refined = match (cm, cp) {
        (Some(a), Some(b)) if a + b - 2.0 * c < 0.0 => {
            fine + 0.5 * step * (a - b) / (a + b - 2.0 * c)
        }
        _ => fine,
    };
    Some((refined, c))
}
