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
use super::imu::{IMPACT_THRESHOLD, SyncOptions, uncertainty_note};
use super::model::ClockModel;
use crate::RawImu;
use narrated_dataset::BodyPosition;
use narrated_dataset::sync::{GestureCorrection, StreamSync};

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

/// Puts every arm that felt both the opening and the closing claps onto the arms' median
/// timing of them: its clock becomes the line through its own device times of the two
/// claps and their median session times. The claps time the arms' clocks against each
/// other to about a millisecond (corrected so, the arms' true clocks agreed at the claps
/// within 1.7 ms, median 0.3 ms, over the 238 corrected arms of seeds 200–204), far
/// finer than the motion windows (a wrist correlates loosely with the trunk), and a clock
/// error is a straight line, so two instants correct it everywhere. With at least three
/// arms in a block one arm off cannot move the median; with two, or a block missing,
/// nothing is changed and [`cross_check`] judges the stream as its anchors left it. The
/// reference stream defines the session clock and is not moved.
///
/// A corrected stream's error is then the consensus's: it states the median of the arms'
/// stated bounds shrunk as the median of n independent errors is (1.25/√n), plus the
/// claps' own precision; its own anchors' notes give way to one saying how far they had
/// it, where that is further than its claim and theirs allowed.
pub fn correct_arms(
    streams: &[(BodyPosition, &RawImu)],
    results: &mut [Result<StreamSync, Unaligned>],
    reference: usize,
    duration: f64,
    opts: &SyncOptions,
) {
    let felt = felt_claps(streams, results, duration);
    let consensus: [Option<(f64, usize)>; 2] = std::array::from_fn(|block| {
        let t: Vec<f64> = felt.times.iter().filter_map(|f| f[block]).collect();
        (t.len() >= CONSENSUS).then(|| (median(t.clone()), t.len()))
    });
    let [Some(c0), Some(c1)] = consensus else {
        return;
    };
    // The claims of the arms that felt both, before any is changed.
    let both: Vec<(usize, f64, f64)> = felt
        .members
        .iter()
        .zip(&felt.times)
        .filter(|(_, f)| f[0].is_some() && f[1].is_some())
        .filter_map(|((i, _), _)| {
            let s = results[*i].as_ref().ok()?;
            Some((*i, s.uncertainty_ms, s.uncertainty_max_ms))
        })
        .collect();
    if both.len() < 2 {
        return;
    }
    let claims = |skip: Option<usize>| -> (f64, f64) {
        let of = |v: &dyn Fn(&(usize, f64, f64)) -> f64| {
            median(both.iter().filter(|b| Some(b.0) != skip).map(v).collect())
        };
        (of(&|b| b.1), of(&|b| b.2))
    };
    // The median of n independent errors spreads about 1.25/√n as far as one of them.
    let shrink = 1.25 / (c0.1.min(c1.1) as f64).sqrt();
    let consensus_claim = {
        let (typical, worst) = claims(None);
        (
            shrink * typical + CLAP_FLOOR_S * 1e3,
            shrink * worst + CLAP_FLOOR_S * 1e3,
        )
    };
    for (&(i, model), f) in felt.members.iter().zip(&felt.times) {
        let [Some(t0), Some(t1)] = *f else { continue };
        if i == reference {
            continue;
        }
        let their = claims(Some(i)).1.max(opts.uncertainty_warn_ms);
        let Ok(s) = results[i].as_mut() else { continue };
        tracing::debug!(file = %streams[i].1.source.display(), stream = %streams[i].0, what = "claps", opening_ms = (t0 - c0.0) * 1e3, closing_ms = (t1 - c1.0) * 1e3, "gesture correction");
        correct(
            s,
            streams[i].0,
            model,
            [(t0, c0), (t1, c1)],
            (their, consensus_claim),
            opts,
        );
    }
}

/// Moves one arm's clock so that its own timings `t` of the two claps land on the
/// consensus `c` (session seconds, how many arms felt each); `claims` are the others'
/// worst case (for the note) and the consensus's stated (typical, worst) bounds, ms.
fn correct(
    s: &mut StreamSync,
    position: BodyPosition,
    model: ClockModel,
    [(t0, (c0, n0)), (t1, (c1, n1))]: [(f64, (f64, usize)); 2],
    (their, (typical, worst)): (f64, (f64, f64)),
    opts: &SyncOptions,
) {
    let (x0, x1) = (t0 - c0, t1 - c1);
    // session' = session − (x0 + k·(session − t0)): the two claps land on the medians.
    let k = (x1 - x0) / (t1 - t0);
    let corrected = ClockModel {
        offset_s: model.offset_s * (1.0 - k) - (x0 - k * t0),
        rate: model.rate * (1.0 - k),
    };
    if corrected.drift_ppm().abs() > opts.drift_bound_ppm {
        // Claps that imply an unphysical clock are no correction: the check names it.
        return;
    }
    let own = s.uncertainty_max_ms.max(opts.uncertainty_warn_ms);
    let (block, off_ms) = if x0.abs() >= x1.abs() {
        ("opening", x0 * 1e3)
    } else {
        ("closing", x1 * 1e3)
    };
    let mut notes = Vec::new();
    if off_ms.abs() > own + their {
        notes.push(format!(
            "{position}: its own anchors put its {block} claps {off_ms:+.0} ms from the arms' median, more than its stated ±{:.0} ms and theirs (±{their:.0} ms) allow: its clock is now the line through the arms' claps",
            s.uncertainty_max_ms
        ));
    }
    s.uncertainty_ms = typical;
    s.uncertainty_max_ms = worst;
    notes.extend(uncertainty_note(
        &position.to_string(),
        typical,
        worst,
        opts,
    ));
    s.notes = notes;
    s.fit.model = corrected;
    s.fit.residuals_s = s
        .anchors
        .iter()
        .filter(|a| a.anchor.used)
        .map(|a| a.anchor.session_s - corrected.to_session(a.anchor.device_s))
        .collect();
    s.correction = Some(GestureCorrection {
        gesture: "claps".into(),
        session_s: [c0, c1],
        offsets_ms: [x0 * 1e3, x1 * 1e3],
        felt_by: [n0, n1],
    });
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
    let groups = [
        (felt_claps(streams, results, duration), "claps"),
        (felt_landings(streams, results, duration), "landing"),
    ];
    for (felt, what) in groups {
        for (block, name) in [(0, "opening"), (1, "closing")] {
            let seen: Vec<(usize, f64)> = felt
                .members
                .iter()
                .zip(&felt.times)
                .filter_map(|((i, _), f)| Some((*i, f[block]?)))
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
    check_displaced_claps(streams, results, duration, opts, &stated);
}

/// How far (seconds, `a` − `b`) two arms felt the same double claps apart, where they are
/// seconds apart: pairs of the same spacing in the opening block and in the closing one,
/// displaced alike in both (within [`SAME_EVENT_S`] and what the two clocks' drift over
/// the session, `drift_s`, allows); the smallest such displacement. A clock off by a
/// constant puts both blocks' claps the same distance from the other arm's, which chance
/// pairs of 0.3–0.5 s impacts matching to [`SPACING_TOLERANCE_S`] twice over do not.
fn displacement(a: &[Vec<(f64, f64)>; 2], b: &[Vec<(f64, f64)>; 2], drift_s: f64) -> Option<f64> {
    let shifts = |block: usize| -> Vec<f64> {
        let mut out = Vec::new();
        for p in &a[block] {
            for q in &b[block] {
                if ((p.1 - p.0) - (q.1 - q.0)).abs() <= SPACING_TOLERANCE_S {
                    out.push(p.0 - q.0);
                }
            }
        }
        out
    };
    let closing = shifts(1);
    shifts(0)
        .into_iter()
        .flat_map(|d0| {
            closing
                .iter()
                .filter(move |&&d1| (d0 - d1).abs() <= SAME_EVENT_S + drift_s)
                .map(move |&d1| 0.5 * (d0 + d1))
        })
        .min_by(|x, y| x.abs().total_cmp(&y.abs()))
}

/// The claps' check for an arm whose clock is seconds off: [`cross_check`] compares the
/// arms at the claps most of them felt, and an arm that felt them seconds from the others
/// is then no part of that event, so nothing was compared (seed 4 of `make
/// bench-transcribe-sessions`: a wrist fitted offset-only from one motion anchor, 2.04 s
/// off, claimed ±105 ms). Each arm's claps are matched to every other arm's
/// ([`displacement`]); where the median displacement is beyond [`SAME_EVENT_S`] (nearer,
/// the event check judged it) and beyond its stated worst case and the others', it gets
/// the note and that distance and their worst case together as its own. With two arms
/// either may be the one off: both get it.
fn check_displaced_claps(
    streams: &[(BodyPosition, &RawImu)],
    results: &mut [Result<StreamSync, Unaligned>],
    duration: f64,
    opts: &SyncOptions,
    stated: &[f64],
) {
    let arms = members(streams, results, &ARMS);
    let all: Vec<[Vec<(f64, f64)>; 2]> = arms
        .iter()
        .map(|(_, raw, m)| clap_candidates(raw, m, duration))
        .collect();
    // Both clocks may drift the bound's worth over the session, in opposite directions.
    let drift_s = 2.0 * opts.drift_bound_ppm * 1e-6 * duration;
    for (n, &(i, _, _)) in arms.iter().enumerate() {
        let found: Vec<(f64, f64)> = (0..arms.len())
            .filter(|&m| m != n)
            .filter_map(|m| Some((displacement(&all[n], &all[m], drift_s)?, stated[arms[m].0])))
            .collect();
        if found.is_empty() {
            continue;
        }
        let off_ms = median(found.iter().map(|f| f.0).collect()) * 1e3;
        let their = median(found.iter().map(|f| f.1).collect());
        if off_ms.abs() <= SAME_EVENT_S * 1e3 || off_ms.abs() <= stated[i] + their {
            continue;
        }
        let Ok(s) = results[i].as_mut() else { continue };
        tracing::debug!(file = %streams[i].1.source.display(), stream = %streams[i].0, off_ms, "displaced claps");
        s.notes.push(format!(
            "{}: its opening and closing claps are both {off_ms:+.0} ms from the other arms' ({}), more than its stated ±{:.0} ms and theirs (±{their:.0} ms) allow",
            streams[i].0,
            if arms.len() == 2 { "one of the two is off" } else { "it is off" },
            s.uncertainty_max_ms
        ));
        // The others' clocks err too: the distance to theirs plus their worst case.
        s.uncertainty_max_ms = s.uncertainty_max_ms.max(off_ms.abs() + their);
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

    /// The recordings as the arms, in [`ARMS`] order.
    fn as_arms(raws: &[RawImu]) -> Vec<(BodyPosition, &RawImu)> {
        ARMS.iter().copied().zip(raws).collect()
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
            correction: None,
        }
    }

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

    #[test]
    fn an_arm_off_the_others_is_put_on_their_claps() {
        let raws = [arm(100.0), arm(250.0), arm(40.0), arm(7.0)];
        let streams = as_arms(&raws);
        let mut results: Vec<Result<StreamSync, Unaligned>> =
            [-100.0, -250.0, -40.0, -7.0].map(|o| Ok(synced(o))).into();
        // The left forearm's anchors agreed on a wrong line: 30 ms late at the opening
        // claps, 5 ms early at the closing ones.
        let k = 0.035 / (180.221 - 10.213);
        let wrong = ClockModel {
            offset_s: -40.0 * (1.0 - k) + 0.030 + k * 10.213,
            rate: 1.0 - k,
        };
        if let Ok(s) = results[2].as_mut() {
            s.fit.model = wrong;
        }
        // The right forearm is the reference: it defines the session clock.
        correct_arms(&streams, &mut results, 3, DURATION, &SyncOptions::default());
        let out: Vec<StreamSync> = results.into_iter().map(Result::unwrap).collect();
        let device = [100.0, 250.0, 40.0, 7.0];
        for (k, s) in out.iter().enumerate() {
            for t in [0.0, 100.0, DURATION] {
                let err = s.fit.model.to_session(t + device[k]) - t;
                assert!(err.abs() < 1e-3, "{k} at {t}: {err}");
            }
        }
        let c = out[2].correction.as_ref().unwrap();
        assert!((c.offsets_ms[0] - 30.0).abs() < 1.0, "{c:?}");
        assert!((c.offsets_ms[1] + 5.0).abs() < 1.0, "{c:?}");
        assert_eq!(c.felt_by, [4, 4]);
        assert!(
            out[2].notes[0].starts_with("forearm_l: its own anchors put its opening claps +30 ms"),
            "{:?}",
            out[2].notes
        );
        assert!(out[3].correction.is_none());
        assert!(out[0].notes.is_empty() && out[1].notes.is_empty());
        // Then the check finds nothing more to say.
        let before: Vec<usize> = out.iter().map(|s| s.notes.len()).collect();
        let mut results: Vec<Result<StreamSync, Unaligned>> = out.into_iter().map(Ok).collect();
        cross_check(&streams, &mut results, DURATION, &SyncOptions::default());
        let after: Vec<usize> = results
            .iter()
            .map(|r| r.as_ref().unwrap().notes.len())
            .collect();
        assert_eq!(before, after);
    }

    #[test]
    fn two_arms_are_no_consensus() {
        let raws = [arm(100.0), arm(250.0)];
        let streams = as_arms(&raws);
        let mut results: Vec<Result<StreamSync, Unaligned>> =
            vec![Ok(synced(-100.0)), Ok(synced(-250.045))];
        correct_arms(&streams, &mut results, 0, DURATION, &SyncOptions::default());
        let out: Vec<StreamSync> = results.into_iter().map(Result::unwrap).collect();
        assert!(out.iter().all(|s| s.correction.is_none()));
        assert_eq!(out[1].fit.model, ClockModel::shift(-250.045));
    }

    #[test]
    fn an_arm_seconds_off_is_named_though_no_arm_felt_its_claps_where_it_did() {
        let check = |raws: &[RawImu], offsets: &[f64]| {
            let streams = as_arms(raws);
            let mut results: Vec<Result<StreamSync, Unaligned>> =
                offsets.iter().map(|&o| Ok(synced(o))).collect();
            cross_check(&streams, &mut results, DURATION, &SyncOptions::default());
            results.into_iter().map(|r| r.unwrap()).collect::<Vec<_>>()
        };
        // Two arms, the right wrist's fitted clock 2.037 s early: either may be the one.
        let out = check(&[arm(100.0), arm(250.0)], &[-100.0, -252.037]);
        for (s, sign) in out.iter().zip(["+", "-"]) {
            assert_eq!(s.notes.len(), 1, "{:?}", s.notes);
            assert!(
                s.notes[0].contains(&format!(
                    "claps are both {sign}2037 ms from the other arms' (one of the two is off)"
                )),
                "{:?}",
                s.notes
            );
            assert!(s.uncertainty_max_ms >= 2036.0, "{}", s.uncertainty_max_ms);
        }
        // Four arms: the one off, and only it.
        let raws = [arm(100.0), arm(250.0), arm(40.0), arm(7.0)];
        let out = check(&raws, &[-100.0, -252.037, -40.0, -7.0]);
        let notes: Vec<&Vec<String>> = out.iter().map(|s| &s.notes).collect();
        assert!(
            notes[0].is_empty() && notes[2].is_empty() && notes[3].is_empty(),
            "{notes:?}"
        );
        assert!(
            notes[1] == &vec!["wrist_r: its opening and closing claps are both -2037 ms from the other arms' (it is off), more than its stated ±8 ms and theirs (±10 ms) allow".to_owned()],
            "{notes:?}"
        );
        // Arms that agree have nothing said of them.
        let out = check(&raws, &[-100.0, -250.0, -40.0, -7.0]);
        assert!(out.iter().all(|s| s.notes.is_empty()));
    }

    #[test]
    fn the_arm_whose_clock_disagrees_with_the_others_is_named() {
        let raws = [arm(100.0), arm(250.0), arm(40.0), arm(7.0)];
        let streams = as_arms(&raws);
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
