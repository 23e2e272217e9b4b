//! The streams checked against each other at the sync gestures ([`cross_check`]).

use super::{
    ARMS, SAME_EVENT_S, SPACING_TOLERANCE_S, clap_candidates, felt_claps, felt_landings, median,
    members,
};
use crate::RawImu;
use crate::sync::Unaligned;
use crate::sync::imu::SyncOptions;
use narrated_dataset::BodyPosition;
use narrated_dataset::sync::StreamSync;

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
    use super::super::fixtures::{DURATION, arm, as_arms, synced};
    use super::*;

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
