//! Cross-correlation of activity envelopes between two streams: coarse-to-fine lag search
//! with sub-sample refinement.
//!
//! Body-worn sensors move together — every step, sit-down and jump shows in all of them at
//! once, with different amplitudes — so the normalized cross-correlation of their motion
//! envelopes peaks at the clock offset. The envelope is the change per sample of
//! `||acc| − g|` (or `|free acc|`), clipped so single impacts do not dominate.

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
            v: change_per_sample(&deviation(raw)),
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

/// The change per sample of the motion deviation, clipped: impacts, steps and the jerks of
/// every movement reach all segments at once, while the slow rise and fall of a posture
/// change leads or lags by segment. Chosen over the deviation itself on the calibration
/// seeds 200–204 (4 and 10 min): p95 of the per-stream max error 8.8 ms against 10.9 ms,
/// median error p95 4.6 against 5.8 ms; a 1 s high-pass of the deviation was worse than
/// either (two sessions out of target).
fn change_per_sample(d: &[f32]) -> Vec<f32> {
    let mut out = vec![0.0; d.len()];
    for k in 1..d.len() {
        out[k] = (d[k] - d[k - 1]).abs().min(CLIP);
    }
    out
}

/// Envelope values are clipped here (m/s² per sample) so that single impacts do not
/// dominate a window.
const CLIP: f32 = 25.0;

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

pub use narrated_dataset::sync::Peak;

/// Whether a peak is clear enough to be evidence: correlated, unambiguous, sharp.
#[must_use]
pub fn is_clear(p: &Peak) -> bool {
    p.corr >= MIN_CORR && p.second_ratio <= MAX_SECOND_RATIO && p.sharpness >= MIN_SHARPNESS
}

/// Peaks weaker than this are not evidence.
pub const MIN_CORR: f64 = 0.3;
/// Peaks whose runner-up reaches this fraction of them are ambiguous.
pub const MAX_SECOND_RATIO: f64 = 0.9;
/// Flatter peaks (1/s²) do not locate a shift to a sample.
pub const MIN_SHARPNESS: f64 = 10.0;
/// How far a runner-up must lie from the peak to count as a second peak, seconds.
pub const SECOND_PEAK_GAP_S: f64 = 0.15;

/// The shift `δ` (seconds) such that the reference window `[from, to)` (reference device
/// time) best matches the stream at reference time + `δ`, searched within `guess ± half`:
/// first at the stream's sample spacing, then finer around the peak, then a parabola
/// through the best three. Returns the peak with its quality.
#[must_use]
pub fn best_shift(
    reference: &Envelope<'_>,
    stream: &Envelope<'_>,
    from: f64,
    to: f64,
    guess: f64,
    half: f64,
) -> Option<Peak> {
    let (rt, rv) = reference.window(from, to);
    if rt.len() < 60 {
        return None;
    }
    let scan = |center: f64, half: f64, step: f64| -> Vec<(f64, f64)> {
        let n = (half / step).ceil() as i64;
        (-n..=n)
            .filter_map(|i| {
                let shift = center + i as f64 * step;
                ncc(&rt, &rv, stream, shift).map(|c| (shift, c))
            })
            .collect()
    };
    let best = |v: &[(f64, f64)]| -> Option<(f64, f64)> {
        v.iter().copied().fold(None, |b: Option<(f64, f64)>, p| {
            if b.is_none_or(|(_, c)| p.1 > c) {
                Some(p)
            } else {
                b
            }
        })
    };
    let coarse_scan = scan(guess, half, 1.0 / 30.0);
    let (coarse, _) = best(&coarse_scan)?;
    let (fine, c) = best(&scan(coarse, 2.0 / 30.0, 1.0 / 300.0))?;
    let step = 1.0 / 300.0;
    let (cm, cp) = (
        ncc(&rt, &rv, stream, fine - step),
        ncc(&rt, &rv, stream, fine + step),
    );
    let (refined, sharpness) = match (cm, cp) {
        (Some(a), Some(b)) if a + b - 2.0 * c < 0.0 => (
            fine + 0.5 * step * (a - b) / (a + b - 2.0 * c),
            -(a + b - 2.0 * c) / (step * step),
        ),
        _ => (fine, 0.0),
    };
    let second = coarse_scan
        .iter()
        .filter(|(s, _)| (s - fine).abs() >= SECOND_PEAK_GAP_S)
        .map(|(_, c)| *c)
        .fold(0.0f64, f64::max);
    Some(Peak {
        shift_s: refined,
        corr: c,
        second_ratio: if c > 0.0 { second / c } else { 1.0 },
        sharpness,
    })
}
