//! Aligning audio (the recorder, the camera's microphone) through the sync claps: sharp
//! onsets in the sound, hand impacts in the arm IMUs.

use super::Unaligned;
use super::anchors::{Prior, Uncertainty, line_uncertainty};
use super::gestures::{arm_claps, median, pairs};
use super::model::{ClockModel, Fit, fit};
use crate::RawImu;
use crate::media::{Audio, onsets};

/// A double clap on the session clock as the arms felt it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SessionClap {
    /// Its two contacts, session seconds: each the median over the arms that felt it
    /// (one arm whose clock is off — [`super::gestures::cross_check`] says which — moves a
    /// median of three or more not at all, where it moved a mean by a share of its error).
    pub contacts: (f64, f64),
    /// How many arms felt it.
    pub arms: usize,
    /// The median of those arms' stated typical clock errors, ms: what each arm's own
    /// anchors say of it. Not the worst case, which the gesture cross-check raises to the
    /// disagreement it found for every arm party to it, the right one too.
    pub claim_ms: f64,
}

impl SessionClap {
    fn spacing(&self) -> f64 {
        self.contacts.1 - self.contacts.0
    }
}

/// The double claps the arms felt in the recording's opening and closing 90 s, the most
/// credible first: felt by more arms, then by arms claiming a smaller error, then (the
/// sync gestures open and close the session) the earlier in the opening block and the
/// later in the closing. Every candidate is kept, not only the first: an arm swinging up
/// into the claps makes a pair shifted by one contact that all arms feel, and an arm whose
/// clock is seconds off feels the claps where no other does; the recorder's own claps
/// decide between them ([`align`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SessionClaps {
    /// The opening block's candidates.
    pub opening: Vec<SessionClap>,
    /// The closing block's candidates.
    pub closing: Vec<SessionClap>,
}

/// The sync claps on the session clock, from every synchronized arm IMU (its recording,
/// fitted clock and stated typical error in ms).
#[must_use]
pub fn imu_claps(arms: &[(&RawImu, ClockModel, f64)], duration: f64) -> SessionClaps {
    let fitted: Vec<(&RawImu, ClockModel)> = arms.iter().map(|a| (a.0, a.1)).collect();
    let [opening, closing] = arm_claps(&fitted, duration).map(|block| {
        let mut out: Vec<SessionClap> = block
            .iter()
            .map(|felt| {
                let by: Vec<((f64, f64), f64)> = felt
                    .iter()
                    .zip(arms)
                    .filter_map(|(f, a)| Some(((*f)?, a.2)))
                    .collect();
                SessionClap {
                    contacts: (
                        median(by.iter().map(|b| b.0.0).collect()),
                        median(by.iter().map(|b| b.0.1).collect()),
                    ),
                    arms: by.len(),
                    claim_ms: median(by.iter().map(|b| b.1).collect()),
                }
            })
            .collect();
        // Stable: equally credible candidates keep `arm_claps`' order in time.
        out.sort_by(|a, b| b.arms.cmp(&a.arms).then(a.claim_ms.total_cmp(&b.claim_ms)));
        out
    });
    SessionClaps { opening, closing }
}

/// How clap anchors err: each IMU-side clap is an impact sample (30 Hz: ±17 ms) averaged
/// over the arms that felt it, on the arms' own fitted clocks. Set with the coverage
/// factors on the calibration seeds (see `anchors`): the typical bound then covered the
/// recorder's true median error in every session of seeds 200–204.
const CLAP_PRIOR: Prior = Prior {
    anchor_sd_s: 0.006,
    floor_s: 0.002,
};

/// A heard and a felt double clap are the same gesture only if their spacings agree this
/// closely, seconds (the closing pair's test before the two blocks were chosen
/// together): both time their contacts to milliseconds, the arms to a fraction of a
/// sample, the sound at its steep front. The swing into the claps, which the arms feel and the recorder does
/// not hear, made pairs 45–48 ms wider than the claps' 0.40 s in seed 3's P03; the span
/// test of [`align`] rejects a shifted pair whose spacing is closer than that.
const HEARD_SPACING_S: f64 = 0.03;
/// The closing claps must be heard where the opening ones say, within the drift bound and
/// this much more, seconds.
const SPAN_TOLERANCE_S: f64 = 0.05;

/// Fits the audio clock to the session clock from the clap pairs heard at its start and
/// end, with the fit's stated uncertainty (seconds; `drift_bound_ppm` bounds what an
/// offset-only fit, from the opening claps alone, cannot see); `Err` says what was
/// missing.
///
/// The opening and closing claps are chosen together: of every felt candidate and heard
/// pair of each block with the same spacing, the four whose spans agree — the time from
/// the opening to the closing claps on the session clock and in the recording differ by
/// no more than the drift bound allows — felt by the most arms, then by the most certain,
/// then the first heard opening pair and the last closing. Chosen alone, the opening
/// claps were the arms' most-felt pair even when that was the swing into the claps, or an
/// arm seconds off (seeds 3 and 4 of `make bench-transcribe-sessions`: the recorder 0.4 s
/// and 2 s off, its closing claps then "not heard"). Where no closing pair agrees, the
/// most credible opening candidate heard with its spacing gives an offset only.
pub fn align(
    audio: &Audio,
    claps: &SessionClaps,
    drift_bound_ppm: f64,
) -> Result<(Fit, Uncertainty), Unaligned> {
    if claps.opening.is_empty() {
        return Err(Unaligned::NoImuClaps);
    }
    let end = audio.time(audio.samples.len());
    let heard_start = pairs(&onsets(audio, audio.start_s, audio.start_s + 90.0));
    let heard_end = pairs(&onsets(audio, end - 90.0, end));
    let Some(matched) = chosen(claps, &heard_start, &heard_end, drift_bound_ppm) else {
        tracing::debug!(file = %audio.source.display(), ?claps, ?heard_start, "no heard opening claps spaced as the felt ones");
        return Err(Unaligned::NoOpeningClaps {
            file: audio.source.clone(),
        });
    };
    tracing::debug!(file = %audio.source.display(), ?claps, ?heard_start, ?heard_end, chosen = ?matched, "claps matched");
    let offset_only = matched.len() < 4;
    let f = if offset_only {
        // Two claps 0.4 s apart say nothing about drift: offset only.
        let offset = matched.iter().map(|(d, s)| s - d).sum::<f64>() / matched.len() as f64;
        let model = ClockModel::shift(offset);
        Fit {
            model,
            events: matched.len(),
            rejected: 0,
            residuals_s: matched
                .iter()
                .map(|&(d, s)| s - model.to_session(d))
                .collect(),
        }
    } else {
        fit(&matched, 0.03).ok_or_else(|| Unaligned::NoClapFit {
            file: audio.source.clone(),
        })?
    };
    // The two claps of a pair share their errors (the same arms, the same instant of the
    // fit): as evidence they are one anchor, at their mean.
    let anchors: Vec<(f64, f64)> = matched
        .chunks(2)
        .map(|p| (0.5 * (p[0].0 + p[1].0), 0.5 * (p[0].1 + p[1].1)))
        .collect();
    let u = line_uncertainty(
        &anchors,
        &f.model,
        offset_only,
        CLAP_PRIOR,
        (audio.start_s, end),
        drift_bound_ppm,
    );
    Ok((f, u))
}

/// The (media, session) instants of the claps [`align`] fits: both blocks' where a
/// closing pair agrees with an opening one, else the opening pair's alone.
fn chosen(
    claps: &SessionClaps,
    heard_start: &[(f64, f64)],
    heard_end: &[(f64, f64)],
    drift_bound_ppm: f64,
) -> Option<Vec<(f64, f64)>> {
    let same = |heard: &(f64, f64), felt: &SessionClap| {
        ((heard.1 - heard.0) - felt.spacing()).abs() < HEARD_SPACING_S
    };
    let as_anchors = |heard: &(f64, f64), felt: &SessionClap| {
        [(heard.0, felt.contacts.0), (heard.1, felt.contacts.1)]
    };
    let mut best: Option<(Credibility, Vec<(f64, f64)>)> = None;
    for (i, felt_open) in claps.opening.iter().enumerate() {
        for (a, heard_open) in heard_start.iter().enumerate() {
            if !same(heard_open, felt_open) {
                continue;
            }
            for (j, felt_close) in claps.closing.iter().enumerate() {
                for (b, heard_close) in heard_end.iter().enumerate() {
                    let felt_span = felt_close.contacts.0 - felt_open.contacts.0;
                    let heard_span = heard_close.0 - heard_open.0;
                    let band = drift_bound_ppm * 1e-6 * felt_span.abs() + SPAN_TOLERANCE_S;
                    if heard_close.0 <= heard_open.0 + 30.0
                        || !same(heard_close, felt_close)
                        || (felt_span - heard_span).abs() > band
                    {
                        continue;
                    }
                    let key = Credibility {
                        arms: felt_open.arms + felt_close.arms,
                        claim_ms: felt_open.claim_ms.max(felt_close.claim_ms),
                        rank: i + j,
                        heard: (a, heard_end.len() - b),
                    };
                    if best.as_ref().is_none_or(|(k, _)| key.better_than(k)) {
                        let mut m = as_anchors(heard_open, felt_open).to_vec();
                        m.extend(as_anchors(heard_close, felt_close));
                        best = Some((key, m));
                    }
                }
            }
        }
    }
    best.map(|(_, m)| m).or_else(|| {
        claps.opening.iter().find_map(|felt| {
            let heard = heard_start.iter().find(|h| same(h, felt))?;
            Some(as_anchors(heard, felt).to_vec())
        })
    })
}

/// How credible a choice of opening and closing claps is ([`align`]).
struct Credibility {
    /// Arms that felt the two, together.
    arms: usize,
    /// The larger of the two candidates' claims, ms.
    claim_ms: f64,
    /// The two candidates' ranks, summed.
    rank: usize,
    /// Which heard pairs: the opening's index from the first, the closing's from the last.
    heard: (usize, usize),
}

impl Credibility {
    fn better_than(&self, other: &Self) -> bool {
        other
            .arms
            .cmp(&self.arms)
            .then(self.claim_ms.total_cmp(&other.claim_ms))
            .then(self.rank.cmp(&other.rank))
            .then(self.heard.cmp(&other.heard))
            .is_lt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::media::AUDIO_RATE;

    /// The recorder's clock: media time = session time + this.
    const MEDIA_OFFSET: f64 = 5.0;

    /// A 200 s recording of faint noise with a sharp click at each session instant of
    /// `claps`.
    fn recording(claps: &[f64]) -> Audio {
        let rate = f64::from(AUDIO_RATE);
        let mut samples: Vec<f32> = (0..(200.0 * rate) as usize)
            .map(|k| 0.01 * ((k * 7919 % 97) as f32 / 97.0 - 0.5))
            .collect();
        for &c in claps {
            let at = ((c + MEDIA_OFFSET) * rate) as usize;
            for (i, s) in samples[at..at + 480].iter_mut().enumerate() {
                let decay = (-(i as f32) / (0.01 * rate as f32)).exp();
                *s += 0.6 * decay * if i % 2 == 0 { 1.0 } else { -1.0 };
            }
        }
        Audio {
            source: "recorder.wav".into(),
            start_s: 0.0,
            samples,
        }
    }

    fn felt(contacts: (f64, f64), arms: usize, claim_ms: f64) -> SessionClap {
        SessionClap {
            contacts,
            arms,
            claim_ms,
        }
    }

    fn offset_error_ms(fit: &Fit) -> f64 {
        (fit.model.to_session(100.0 + MEDIA_OFFSET) - 100.0) * 1e3
    }

    #[test]
    fn the_swing_into_the_claps_is_not_taken_for_them() {
        let audio = recording(&[10.0, 10.4, 180.0, 180.4]);
        // Both arms felt the swing 0.41 s before the first contact (a spacing the sound
        // cannot tell from the claps'), and it comes first in time.
        let claps = SessionClaps {
            opening: vec![felt((9.59, 10.0), 2, 8.0), felt((10.0, 10.4), 2, 8.0)],
            closing: vec![felt((180.0, 180.4), 2, 8.0)],
        };
        let (fit, _) = align(&audio, &claps, 200.0).unwrap();
        assert_eq!(fit.events, 4);
        assert!(offset_error_ms(&fit).abs() < 1.0, "{fit:?}");
        // Without the closing claps, spacing alone decides: the 0.45 s swing is no clap.
        let audio = recording(&[10.0, 10.4]);
        let claps = SessionClaps {
            opening: vec![felt((9.55, 10.0), 2, 8.0), felt((10.0, 10.4), 2, 8.0)],
            closing: Vec::new(),
        };
        let (fit, _) = align(&audio, &claps, 200.0).unwrap();
        assert_eq!(fit.events, 2);
        assert!(offset_error_ms(&fit).abs() < 1.0, "{fit:?}");
    }

    #[test]
    fn of_two_arms_seconds_apart_the_more_certain_is_followed() {
        let audio = recording(&[10.0, 10.4, 180.0, 180.4]);
        // One arm's clock is 2 s early; each arm felt both blocks' claps alone, and its
        // two pairs agree with the sound's span as well as the other's do.
        let early = 105.0;
        let claps = SessionClaps {
            opening: vec![felt((8.0, 8.4), 1, early), felt((10.0, 10.4), 1, 8.0)],
            closing: vec![felt((180.0, 180.4), 1, 8.0), felt((178.0, 178.4), 1, early)],
        };
        let (fit, _) = align(&audio, &claps, 200.0).unwrap();
        assert_eq!(fit.events, 4);
        assert!(offset_error_ms(&fit).abs() < 1.0, "{fit:?}");
    }

    #[test]
    fn claps_spaced_unlike_any_the_arms_felt_are_not_matched() {
        let audio = recording(&[10.0, 10.4]);
        let claps = SessionClaps {
            opening: vec![felt((10.0, 10.3), 2, 8.0)],
            closing: Vec::new(),
        };
        let err = align(&audio, &claps, 200.0).unwrap_err();
        assert!(matches!(err, Unaligned::NoOpeningClaps { .. }), "{err}");
        assert!(
            err.to_string()
                .starts_with("recorder.wav: no double clap heard")
        );
        let none = SessionClaps::default();
        assert_eq!(
            align(&audio, &none, 200.0).unwrap_err(),
            Unaligned::NoImuClaps
        );
    }
}
