//! The sync gestures as the body's IMUs felt them — the double claps in the arms, the jump
//! landings in the legs — timed to a fraction of a sample ([`contact_time`]): the
//! recorder's and the camera's anchors, a correction of the arms' clocks, and a check of
//! the streams against each other.
//!
//! Both hands meet at each clap and both feet touch down together, so every wrist and
//! forearm sensor feels the same clap instant and every leg sensor the same landing.
//! Mapped through each stream's fitted clock, those instants must coincide on the session
//! clock. The motion matching never used that evidence (it matches each limb to the trunk
//! and its neighbours, which feel neither the clap nor the landing as sharply), so one
//! limb's window anchors can agree on a wrong line.
//!
//! - The claps time the arms against each other to about a millisecond, far finer than
//!   any window anchor: [`correct_arms`] puts every arm on their median timing.
//! - The landings do not: a foot lands flat, its rotation barely changes at the contact,
//!   and its landing is timed only to a sample (±12 ms against the shins' and thighs' at
//!   the 90th percentile, seeds 100–109), and landings used as anchors against the trunk
//!   biased the fits by ~10 ms (`docs/notes/experiments.md`). They stay a check:
//!   [`cross_check`] names the stream further off the others than its claim and theirs
//!   allow.

use super::Unaligned;

use super::events::{contact_time, impacts};
use super::imu::IMPACT_THRESHOLD;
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
/// Arms that must feel a block's claps before their median is a consensus.
const CONSENSUS: usize = 3;
/// How long a jump's landing goes on shaking the arms, seconds.
const REBOUND_S: f64 = 1.0;
/// Consecutive clap-like intervals that make a gait chain, not a double clap.
const CHAIN: usize = 3;
/// A pair's spacing may differ from the arms' median spacing by this much, seconds.
const SPACING_TOLERANCE_S: f64 = 0.005;
/// How precisely the claps time one arm's clock against the others', seconds (see
/// [`correct_arms`]).
const CLAP_FLOOR_S: f64 = 0.002;
/// Two streams' events this close (s) are the same event: their clocks agree to
/// milliseconds, and a double clap's two contacts are 0.4 s apart.
const SAME_EVENT_S: f64 = 0.05;

/// Double claps (two events 0.3–0.5 s apart) among event times.
#[must_use]
pub fn pairs(times: &[f64]) -> Vec<(f64, f64)> {
    times
        .windows(2)
        .filter(|w| (0.3..=0.5).contains(&(w[1] - w[0])))
        .map(|w| (w[0], w[1]))
        .collect()
}

/// Double claps that are not a stride: pairs not inside a chain of [`CHAIN`] or more
/// consecutive clap-like intervals. Running makes a chain of arm impacts a stride
/// (~0.37 s) apart, every neighbouring two of which look like a double clap, and all four
/// arms feel each stride within the matching tolerance: a closing block with a run and an
/// arm that lost the real claps to a packet burst chose a stride (seed 204, a wrist 30 ms
/// off after it). Requiring quiet around a pair instead lost real claps: the wrists swing
/// up into them hard enough to register an impact half a second before.
fn clap_pairs(times: &[f64]) -> Vec<(f64, f64)> {
    let clap_like = |k: usize| (0.3..=0.5).contains(&(times[k + 1] - times[k]));
    (0..times.len().saturating_sub(1))
        .filter(|&k| clap_like(k))
        .filter(|&k| {
            let before = (0..k).rev().take_while(|&j| clap_like(j)).count();
            let after = (k + 1..times.len() - 1)
                .take_while(|&j| clap_like(j))
                .count();
            before + 1 + after < CHAIN
        })
        .map(|k| (times[k], times[k + 1]))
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
/// A jump's landing shakes the arms too, and the rebound can make two more impacts a
/// clap's spacing apart: pairs starting within [`REBOUND_S`] of a landing (an impact out
/// of free fall) are its rebound, not claps (seed 104, where a wrist missed one real
/// contact and the rebound then had as many arms as the claps).
fn clap_candidates(raw: &RawImu, model: &ClockModel, duration: f64) -> [Vec<(f64, f64)>; 2] {
    let found = impacts(raw, CLAP_THRESHOLD, CLAP_SEPARATION_S);
    let at = |i: &super::events::Impact| model.to_session(contact_time(raw, i.k));
    let times: Vec<f64> = found.iter().map(at).collect();
    let landings: Vec<f64> = found.iter().filter(|i| i.after_free_fall).map(at).collect();
    blocks(&times, duration).map(|b| {
        clap_pairs(&b)
            .into_iter()
            .filter(|p| !landings.iter().any(|l| (p.0 - REBOUND_S..=p.1).contains(l)))
            .collect()
    })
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

/// Each block's events, ranked, each as every stream's own timing of it (where it felt it).
pub type Ranked<T> = [Vec<Vec<Option<T>>>; 2];

/// In each block, every event some stream felt, the most-felt first (ties: the earlier in
/// the opening block, the later in the closing, where the sync gestures are), each with
/// every stream's own timing of it; an event within [`SAME_EVENT_S`] of a better-ranked
/// one is that one. Streams choosing alone picked a jump's landing for a clap, or a pair
/// shifted by one contact, wherever a movement near the gesture made another impact.
fn ranked<T: Copy>(all: &[[Vec<T>; 2]], at: impl Fn(&T) -> f64) -> Ranked<T> {
    let nearest = |own: &[T], t: f64| -> Option<T> {
        own.iter()
            .copied()
            .filter(|e| (at(e) - t).abs() <= SAME_EVENT_S)
            .min_by(|a, b| (at(a) - t).abs().total_cmp(&(at(b) - t).abs()))
    };
    std::array::from_fn(|block| {
        let support = |t: f64| {
            all.iter()
                .filter(|c| nearest(&c[block], t).is_some())
                .count()
        };
        let mut events: Vec<(usize, f64)> = all
            .iter()
            .flat_map(|c| c[block].iter().map(&at))
            .map(|t| (support(t), t))
            .collect();
        events.sort_by(|a, b| {
            b.0.cmp(&a.0).then(if block == 0 {
                a.1.total_cmp(&b.1)
            } else {
                b.1.total_cmp(&a.1)
            })
        });
        let mut taken: Vec<f64> = Vec::new();
        for (_, t) in events {
            if taken.iter().all(|u| (u - t).abs() > SAME_EVENT_S) {
                taken.push(t);
            }
        }
        taken
            .into_iter()
            .map(|t| all.iter().map(|c| nearest(&c[block], t)).collect())
            .collect()
    })
}

/// In each block, the event most streams felt ([`ranked`]'s first) and each stream's own
/// timing of it.
fn matched<T: Copy>(all: &[[Vec<T>; 2]], at: impl Fn(&T) -> f64) -> Vec<[Option<T>; 2]> {
    let [opening, closing] = ranked(all, at);
    (0..all.len())
        .map(|s| {
            [
                opening.first().and_then(|e| e[s]),
                closing.first().and_then(|e| e[s]),
            ]
        })
        .collect()
}

/// Every double clap the arms felt in the opening and in the closing block, the most-felt
/// first ([`ranked`]), each as every arm's own timing of its two contacts (session
/// seconds), where that arm felt it.
#[must_use]
pub fn arm_claps(arms: &[(&RawImu, ClockModel)], duration: f64) -> Ranked<(f64, f64)> {
    let all: Vec<[Vec<(f64, f64)>; 2]> = arms
        .iter()
        .map(|(raw, model)| clap_candidates(raw, model, duration))
        .collect();
    ranked(&all, |p| p.0)
}

/// The aligned streams of `group`: index, recording, fitted clock.
fn members<'a>(
    streams: &[(BodyPosition, &'a RawImu)],
    results: &[Result<StreamSync, Unaligned>],
    group: &[BodyPosition],
) -> Vec<(usize, &'a RawImu, ClockModel)> {
    (0..streams.len())
        .filter(|&i| group.contains(&streams[i].0))
        .filter_map(|i| Some((i, streams[i].1, results[i].as_ref().ok()?.fit.model)))
        .collect()
}

/// Every aligned arm with the opening and closing claps it felt, matched across the arms,
/// each as the midpoint of its two contacts on the session clock. A pair whose spacing
/// differs from the others' by more than [`SPACING_TOLERANCE_S`] had one contact timed a
/// sample off (a packet lost at the contact): its midpoint is no measure of the clock, and
/// the arm counts as not having felt it.
fn felt_claps(
    streams: &[(BodyPosition, &RawImu)],
    results: &[Result<StreamSync, Unaligned>],
    duration: f64,
) -> Felt {
    let arms = members(streams, results, &ARMS);
    let all: Vec<[Vec<(f64, f64)>; 2]> = arms
        .iter()
        .map(|(_, raw, m)| clap_candidates(raw, m, duration))
        .collect();
    let pairs = matched(&all, |p| 0.5 * (p.0 + p.1));
    let spacing: [Option<f64>; 2] = std::array::from_fn(|block| {
        let d: Vec<f64> = pairs
            .iter()
            .filter_map(|p| p[block])
            .map(|p| p.1 - p.0)
            .collect();
        (!d.is_empty()).then(|| median(d))
    });
    let times = pairs
        .iter()
        .map(|p| {
            std::array::from_fn(|block| {
                let (a, b) = p[block]?;
                (((b - a) - spacing[block]?).abs() <= SPACING_TOLERANCE_S).then_some(0.5 * (a + b))
            })
        })
        .collect();
    Felt {
        members: arms.iter().map(|(i, _, m)| (*i, *m)).collect(),
        times,
    }
}

/// Every aligned leg with the opening and closing landing it felt, matched across legs.
fn felt_landings(
    streams: &[(BodyPosition, &RawImu)],
    results: &[Result<StreamSync, Unaligned>],
    duration: f64,
) -> Felt {
    let legs = members(streams, results, &LEGS);
    let all: Vec<[Vec<f64>; 2]> = legs
        .iter()
        .map(|(_, raw, m)| landing_candidates(raw, m, duration))
        .collect();
    Felt {
        members: legs.iter().map(|(i, _, m)| (*i, *m)).collect(),
        times: matched(&all, |t| *t),
    }
}

/// One group's gesture as each member felt it: (stream index, fitted clock) and its
/// session times of the opening and the closing gesture.
struct Felt {
    members: Vec<(usize, ClockModel)>,
    times: Vec<[Option<f64>; 2]>,
}

mod check;
mod correct;
#[cfg(test)]
mod fixtures;

pub use check::cross_check;
pub use correct::correct_arms;

#[cfg(test)]
mod tests {
    use super::fixtures::{CLAPS, DURATION, arm};
    use super::*;

    #[test]
    fn a_running_chain_of_impacts_is_no_double_clap() {
        let strides: Vec<f64> = (0..12).map(|k| 100.0 + 0.37 * f64::from(k)).collect();
        assert!(clap_pairs(&strides).is_empty());
        let mut times = strides;
        times.extend([110.0, 110.4, 113.0]);
        assert_eq!(clap_pairs(&times), vec![(110.0, 110.4)]);
        // Wrists swinging up into the claps: an impact 0.45 s before the first contact
        // leaves the claps a candidate (matching picks the pair the other arms felt).
        assert_eq!(
            clap_pairs(&[216.51, 216.71, 217.16, 217.56]),
            vec![(216.71, 217.16), (217.16, 217.56)]
        );
    }

    #[test]
    fn claps_are_matched_across_arms_to_a_millisecond() {
        let raws = [arm(100.0), arm(250.0)];
        let arms: Vec<(&RawImu, ClockModel)> = vec![
            (&raws[0], ClockModel::shift(-100.0)),
            (&raws[1], ClockModel::shift(-250.0)),
        ];
        let [opening, closing] = arm_claps(&arms, DURATION);
        // Each block's best-felt double clap is the clap, felt by both arms.
        for (block, truth) in [(&opening, &CLAPS[..2]), (&closing, &CLAPS[2..])] {
            assert_eq!(block[0].len(), 2);
            for felt in &block[0] {
                let (a, b) = felt.expect("an arm that did not feel the claps");
                assert!((a - truth[0]).abs() < 1e-3, "{a} for {}", truth[0]);
                assert!((b - truth[1]).abs() < 1e-3, "{b} for {}", truth[1]);
            }
        }
    }
}
