//! The arms' clocks put on their claps ([`correct_arms`]).

use super::{CLAP_FLOOR_S, CONSENSUS, felt_claps, median};
use crate::RawImu;
use crate::sync::Unaligned;
use crate::sync::imu::{SyncOptions, uncertainty_note};
use crate::sync::model::ClockModel;
use narrated_dataset::BodyPosition;
use narrated_dataset::sync::{GestureCorrection, StreamSync};

/// Puts every arm that felt both the opening and the closing claps onto the arms' median
/// timing of them: its clock becomes the line through its own device times of the two
/// claps and their median session times. The claps time the arms' clocks against each
/// other to about a millisecond (corrected so, the arms' true clocks agreed at the claps
/// within 1.7 ms, median 0.3 ms, over the 238 corrected arms of seeds 200–204), far
/// finer than the motion windows (a wrist correlates loosely with the trunk), and a clock
/// error is a straight line, so two instants correct it everywhere. With at least three
/// arms in a block one arm off cannot move the median; with two, or a block missing,
/// nothing is changed and [`super::cross_check`] judges the stream as its anchors left it. The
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

#[cfg(test)]
mod tests {
    use super::super::cross_check;
    use super::super::fixtures::{DURATION, arm, as_arms, synced};
    use super::*;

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
}
