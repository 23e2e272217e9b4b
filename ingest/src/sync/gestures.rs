//! The sync gestures as the body's IMUs felt them — the double claps in the arms, the jump
//! landings in the legs — timed to a fraction of a sample ([`contact_time`]): the
//! recorder's and the camera's anchors, and a check of the streams against each other.
//!
//! Both hands meet at each clap and both feet touch down together, so every wrist and
//! forearm sensor feels the same clap instant and every leg sensor the same landing.
//! Mapped through each stream's fitted clock, those instants must coincide on the session
//! clock; where one stream's differ from the others' by more than its stated uncertainty
//! allows, its clock is off by at least that much there, whatever its own anchors said.
//! The motion matching never used that evidence (it matches each limb to the trunk, which
//! feels neither the clap nor the landing as sharply), so it catches the stream whose
//! window anchors agreed on a wrong line. It is a check, not an anchor: limbs differ in
//! how an impact reaches them (a forearm rotates less at a clap than a wrist), which
//! biased landing anchors by ~10 ms when they were tried as evidence for the fit.

use super::Unaligned;
use super::events::{contact_time, impacts};
use super::imu::{IMPACT_THRESHOLD, SyncOptions};
use super::model::ClockModel;
use crate::RawImu;
use narrated_dataset::BodyPosition;
use narrated_dataset::sync::StreamSync;

/// The sensors that feel the claps.
pub const ARMS: [BodyPosition; 4] = [
    BodyPosition::WristLeft,
    BodyPosition::WristRight,
    BodyPosition::ForearmLeft,
    BodyPosition::ForearmRight,
];

/// The sensors that feel a jump's landing sharply.
const LEGS: [BodyPosition; 6] = [
    BodyPosition::ThighLeft,
    BodyPosition::ThighRight,
    BodyPosition::ShinLeft,
    BodyPosition::ShinRight,
    BodyPosition::FootLeft,
    BodyPosition::FootRight,
];

/// The opening gestures are looked for in the first, the closing in the last this many s.
const BLOCK_S: f64 = 90.0;
/// A clap's impact, m/s² from gravity, and the least separation between two.
const CLAP_THRESHOLD: f32 = 20.0;
const CLAP_SEPARATION_S: f64 = 0.15;
/// Two streams' events this close (s) are the same event: their clocks agree to
/// milliseconds, and a double clap's two contacts are 0.4 s apart.
const SAME_EVENT_S: f64 = 0.05;

/// The opening and closing double clap (session seconds) one arm felt, where it did.
pub type Claps = [Option<(f64, f64)>; 2];

/// Double claps (two events 0.3–0.5 s apart) among event times.
#[must_use]
pub fn pairs(times: &[f64]) -> Vec<(f64, f64)> {
    times
        .windows(2)
        .filter(|w| (0.3..=0.5).contains(&(w[1] - w[0])))
        .map(|w| (w[0], w[1]))
        .collect()
}

/// The median of a non-empty set (the mean of the middle two for an even count).
pub(super) fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let m = v.len();
    0.5 * (v[(m - 1) / 2] + v[m / 2])
}

/// Event times split into those in the recording's first and last 90 s.
fn blocks(times: &[f64], duration: f64) -> [Vec<f64>; 2] {
    [
        times.iter().copied().filter(|t| *t < BLOCK_S).collect(),
        times
            .iter()
            .copied()
            .filter(|t| *t > duration - BLOCK_S)
            .collect(),
    ]
}

/// Every double clap one arm felt in each block, on the session clock through `model`.
fn clap_candidates(raw: &RawImu, model: &ClockModel, duration: f64) -> [Vec<(f64, f64)>; 2] {
    let times: Vec<f64> = impacts(raw, CLAP_THRESHOLD, CLAP_SEPARATION_S)
        .iter()
        .map(|i| model.to_session(contact_time(raw, i.k)))
        .collect();
    blocks(&times, duration).map(|b| pairs(&b))
}

/// Every landing (an impact out of free fall) one leg felt in each block.
fn landing_candidates(raw: &RawImu, model: &ClockModel, duration: f64) -> [Vec<f64>; 2] {
    let times: Vec<f64> = impacts(raw, IMPACT_THRESHOLD, 0.25)
        .iter()
        .filter(|i| i.after_free_fall)
        .map(|i| model.to_session(contact_time(raw, i.k)))
        .collect();
    blocks(&times, duration)
}

/// In each block, the event most streams felt (ties: the first of the opening block, the
/// last of the closing, where the sync gestures are), and each stream's own timing of
/// it. Streams choosing alone picked a jump's landing for a clap, or a pair shifted by one
/// contact, wherever a movement near the gesture made another impact.
fn matched<T: Copy>(all: &[[Vec<T>; 2]], at: impl Fn(&T) -> f64) -> Vec<[Option<T>; 2]> {
    let nearest = |own: &[T], t: f64| -> Option<T> {
        own.iter()
            .copied()
            .filter(|e| (at(e) - t).abs() <= SAME_EVENT_S)
            .min_by(|a, b| (at(a) - t).abs().total_cmp(&(at(b) - t).abs()))
    };
    let chosen: [Option<f64>; 2] = std::array::from_fn(|block| {
        let support = |t: f64| {
            all.iter()
                .filter(|c| nearest(&c[block], t).is_some())
                .count()
        };
        all.iter()
            .flat_map(|c| c[block].iter().map(&at))
            .max_by(|&a, &b| {
                support(a).cmp(&support(b)).then(if block == 0 {
                    b.total_cmp(&a)
                } else {
                    a.total_cmp(&b)
                })
            })
    });
    all.iter()
        .map(|c| std::array::from_fn(|block| nearest(&c[block], chosen[block]?)))
        .collect()
}

/// The opening and closing double clap of every arm, matched across the arms.
#[must_use]
pub fn arm_claps(arms: &[(&RawImu, ClockModel)], duration: f64) -> Vec<Claps> {
    let all: Vec<[Vec<(f64, f64)>; 2]> = arms
        .iter()
        .map(|(raw, model)| clap_candidates(raw, model, duration))
        .collect();
    matched(&all, |p| p.0)
}

/// Adds a note to every arm (claps) and leg (landings) stream whose gesture, on the
/// session clock, falls further from the others' (their median) than its stated
/// worst-case error and theirs together allow (each at least the warning threshold): then
/// one of the claims is false. With two streams a disagreement cannot say which is off:
/// both get it; with three, the others' median is the mean of two, which one stream off
/// moves by half, so a stream beside it may be named too (a false alarm, never a miss).
pub fn cross_check(
    streams: &[(BodyPosition, &RawImu)],
    results: &mut [Result<StreamSync, Unaligned>],
    duration: f64,
    opts: &SyncOptions,
) {
    let members = |group: &[BodyPosition]| -> Vec<(usize, &RawImu, ClockModel)> {
        (0..streams.len())
            .filter(|&i| group.contains(&streams[i].0))
            .filter_map(|i| Some((i, streams[i].1, results[i].as_ref().ok()?.fit.model)))
            .collect()
    };
    // Each stream's claim, as ingest stated it: its error is within its worst case (or the
    // warning threshold, where that is larger).
    let stated: Vec<f64> = results
        .iter()
        .map(|r| {
            r.as_ref().map_or(f64::INFINITY, |s| {
                s.uncertainty_max_ms.max(opts.uncertainty_warn_ms)
            })
        })
        .collect();
    let arms = members(&ARMS);
    let claps: Vec<[Vec<f64>; 2]> = arms
        .iter()
        .map(|(_, raw, m)| {
            clap_candidates(raw, m, duration).map(|b| b.iter().map(|p| 0.5 * (p.0 + p.1)).collect())
        })
        .collect();
    let legs = members(&LEGS);
    let landings: Vec<[Vec<f64>; 2]> = legs
        .iter()
        .map(|(_, raw, m)| landing_candidates(raw, m, duration))
        .collect();
    for (group, events, what) in [(&arms, claps, "claps"), (&legs, landings, "landing")] {
        let felt = matched(&events, |t| *t);
        for (block, name) in [(0, "opening"), (1, "closing")] {
            let seen: Vec<(usize, f64)> = group
                .iter()
                .zip(&felt)
                .filter_map(|((i, _, _), f)| Some((*i, f[block]?)))
                .collect();
            let claims: Vec<f64> = seen.iter().map(|&(i, _)| stated[i]).collect();
            if seen.len() < 2 {
                continue;
            }
            for (n, &(i, t)) in seen.iter().enumerate() {
                // Each against the others' median: a consensus it is no part of.
                let others = |v: &dyn Fn(usize) -> f64| -> f64 {
                    median((0..seen.len()).filter(|&j| j != n).map(v).collect())
                };
                let consensus = others(&|j| seen[j].1);
                let their = others(&|j| claims[j]);
                let off_ms = (t - consensus) * 1e3;
                // Both claims hold only if the two disagree by less than their sum.
                let bound = claims[n] + their;
                let Ok(s) = results[i].as_mut() else { continue };
                tracing::debug!(file = %streams[i].1.source.display(), stream = %streams[i].0, what, block = name, off_ms, bound, "gesture cross-check");
                if off_ms.abs() > bound {
                    s.notes.push(format!(
                        "{}: its {name} {what} {} {off_ms:+.0} ms from the other {}' ({}), more than its stated ±{:.0} ms and theirs (±{their:.0} ms) allow",
                        streams[i].0,
                        if what == "claps" { "are" } else { "is" },
                        if what == "claps" { "arms" } else { "legs" },
                        if seen.len() == 2 { "one of the two is off" } else { "it is off" },
                        s.uncertainty_max_ms
                    ));
                    // Its worst case is at least what the gesture shows.
                    s.uncertainty_max_ms = s.uncertainty_max_ms.max(off_ms.abs());
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sync::events::G;
    use narrated_dataset::ChannelGroup;
    use narrated_dataset::sync::Fit;

    const DURATION: f64 = 200.0;
    /// Session instants of the opening and closing double claps.
    const CLAPS: [f64; 4] = [10.013, 10.413, 180.021, 180.421];

    /// A 30 Hz arm stream whose device clock is the session's plus `device_offset`, feeling
    /// every clap: an impulse in the accelerometer, a reversal of the rotation in the gyro.
    fn arm(device_offset: f64) -> RawImu {
        let n = (DURATION * 30.0) as usize;
        let session: Vec<f64> = (0..n).map(|i| i as f64 / 30.0).collect();
        let half = 0.5 / 30.0;
        let mut acc_z = vec![G; n];
        let mut gyr_z = vec![0.0; n];
        for (k, &s) in session.iter().enumerate() {
            let c = CLAPS
                .iter()
                .copied()
                .min_by(|a, b| (a - s).abs().total_cmp(&(b - s).abs()))
                .unwrap_or(0.0);
            let before = ((c - (s - half)) / (2.0 * half)).clamp(0.0, 1.0) as f32;
            gyr_z[k] = 4.0 * before - 4.0 * (1.0 - before);
            if (s - c).abs() <= half {
                acc_z[k] += 40.0;
            }
        }
        RawImu {
            source: format!("arm{device_offset}.csv").into(),
            groups: vec![ChannelGroup::Acc, ChannelGroup::Gyr],
            device_time_s: session.iter().map(|s| s + device_offset).collect(),
            counter: (0..n as u64).collect(),
            columns: vec![
                vec![0.0; n],
                vec![0.0; n],
                acc_z,
                vec![0.0; n],
                vec![0.0; n],
                gyr_z,
            ],
            valid: vec![true; n],
            ..RawImu::default()
        }
    }

    fn synced(offset_s: f64) -> StreamSync {
        StreamSync {
            device: String::new(),
            fit: Fit {
                model: ClockModel::shift(offset_s),
                events: 7,
                rejected: 0,
                residuals_s: Vec::new(),
            },
            anchors: Vec::new(),
            uncertainty_ms: 3.0,
            uncertainty_max_ms: 8.0,
            notes: Vec::new(),
        }
    }

    #[test]
    fn claps_are_matched_across_arms_to_a_millisecond() {
        let raws = [arm(100.0), arm(250.0)];
        let arms: Vec<(&RawImu, ClockModel)> = vec![
            (&raws[0], ClockModel::shift(-100.0)),
            (&raws[1], ClockModel::shift(-250.0)),
        ];
        for claps in arm_claps(&arms, DURATION) {
            let [Some(open), Some(close)] = claps else {
                panic!("a block without its claps: {claps:?}");
            };
            for (found, truth) in [open.0, open.1, close.0, close.1].into_iter().zip(CLAPS) {
                assert!((found - truth).abs() < 1e-3, "{found} for {truth}");
            }
        }
    }

    #[test]
    fn the_arm_whose_clock_disagrees_with_the_others_is_named() {
        let raws = [arm(100.0), arm(250.0), arm(40.0), arm(7.0)];
        let streams = [
            (BodyPosition::WristLeft, &raws[0]),
            (BodyPosition::WristRight, &raws[1]),
            (BodyPosition::ForearmLeft, &raws[2]),
            (BodyPosition::ForearmRight, &raws[3]),
        ];
        let check = |forearm_offset: f64| {
            // Each stream claims ±8 ms at worst (±10 ms, the warning threshold, counts).
            let mut results: Vec<Result<StreamSync, Unaligned>> =
                [-100.0, -250.0, forearm_offset, -7.0]
                    .map(|o| Ok(synced(o)))
                    .into();
            cross_check(&streams, &mut results, DURATION, &SyncOptions::default());
            results.into_iter().map(|r| r.unwrap()).collect::<Vec<_>>()
        };
        // The left forearm's fitted clock is 45 ms off.
        let out = check(-40.045);
        let notes: Vec<&Vec<String>> = out.iter().map(|s| &s.notes).collect();
        assert!(
            notes[0].is_empty() && notes[1].is_empty() && notes[3].is_empty(),
            "{notes:?}"
        );
        assert_eq!(notes[2].len(), 2, "{notes:?}");
        assert!(
            notes[2][0].starts_with("forearm_l: its opening claps are -45 ms"),
            "{notes:?}"
        );
        assert!(out[2].uncertainty_max_ms >= 45.0);
        // Within what the claims allow (15 ms < 10 + 10), nothing is said.
        let out = check(-40.015);
        assert!(out.iter().all(|s| s.notes.is_empty()));
    }
}
