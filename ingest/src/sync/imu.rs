//! Aligning IMU streams: every stream's clock mapped onto the reference stream's.
//!
//! Evidence comes from the whole recording, not only its sync gestures:
//! 1. **Anchors.** The reference's span is cut into correlation windows (30 s, at most
//!    [`MAX_WINDOWS`] of them, evenly spread); in each, the stream's motion envelope is
//!    matched to the reference's (`xcorr::best_shift`), and the match is kept only when
//!    its peak is clear ([`Peak::is_clear`]: correlated, no runner-up within 10 %, sharp).
//! 2. **A start that cannot drift away.** The first clear matches (searched ±4 s around
//!    the first-sample alignment) vote for an initial offset; every other window is then
//!    searched around that offset within the band the drift bound allows for its distance
//!    from it — never around a model fitted so far, so one wrong match cannot steer the
//!    search of the next.
//! 3. **Physics.** The anchors are solved into the model their largest consistent subset
//!    supports within the drift bound (`anchors::solve`).
//! 4. **The body graph.** With the first models known, every window is matched again
//!    along the skeleton's edges (wrist to forearm, forearm to upper arm, …) as well as to
//!    the reference, and each window's shifts are solved jointly (`graph::solve`); the
//!    solved shifts are the anchors of the final fit.
//! 5. **Honesty.** Each stream gets an uncertainty (ms) from its evidence, and a note for
//!    every way the evidence fell short (anchors left out, drift clamped or unobservable,
//!    uncertainty above the threshold), which ingest turns into report warnings.

use super::Unaligned;
use super::anchors::{Anchor, Prior, solve};
use super::events::impacts;
use super::graph::{Edge, body_edges};
use super::model::{ClockModel, Fit};
use super::xcorr::{Envelope, Peak, best_shift, is_clear};
use crate::RawImu;
use crate::par::parallel;
use narrated_dataset::BodyPosition;
use serde::Serialize;

/// Impacts weaker than this (m/s² away from gravity) are ordinary movement.
pub const IMPACT_THRESHOLD: f32 = 20.0;
/// Correlation window length, seconds.
const WINDOW_S: f64 = 30.0;
/// Most windows per stream; longer recordings space them out.
pub const MAX_WINDOWS: usize = 48;
/// The first-sample alignment is good to this, seconds (recordings start together).
const COARSE_SEARCH_S: f64 = 4.0;
/// Clear matches that vote for the initial offset.
const VOTERS: usize = 4;
/// Half-width of the body-graph searches around the first models, seconds.
const GRAPH_SEARCH_S: f64 = 0.06;
/// How IMU anchors err: a fraction of a 30 Hz sample, plus the lead or lag of a limb's
/// motion against the trunk's that no residual shows.
const IMU_PRIOR: Prior = Prior {
    anchor_sd_s: 0.003,
    floor_s: 0.002,
};

/// How synchronization judges its evidence.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SyncOptions {
    /// Largest clock drift accepted as physical, ppm.
    pub drift_bound_ppm: f64,
    /// Streams whose typical error may exceed this get a warning, milliseconds.
    pub uncertainty_warn_ms: f64,
    /// Streams whose worst-instant error may exceed this get a warning, milliseconds.
    pub uncertainty_max_warn_ms: f64,
    /// Whether the body graph refines the reference-only matches.
    pub body_graph: bool,
}

impl Default for SyncOptions {
    fn default() -> Self {
        Self {
            drift_bound_ppm: 200.0,
            uncertainty_warn_ms: 10.0,
            uncertainty_max_warn_ms: 33.0,
            body_graph: true,
        }
    }
}

pub use narrated_dataset::sync::{AnchorRecord, StreamSync};

/// The session clock: the reference stream's device clock, zero at its first sample.
#[must_use]
pub fn reference_model(reference: &RawImu) -> ClockModel {
    ClockModel::shift(-reference.device_time_s.first().copied().unwrap_or(0.0))
}

/// One stream's first-pass result.
struct FirstPass {
    anchors: Vec<AnchorRecord>,
    model: ClockModel,
}

/// Aligns every stream of `streams` to `streams[reference]`; `Err` says why a stream
/// could not be aligned (for the reference itself: why the session cannot be).
#[must_use]
pub fn align_all(
    streams: &[(BodyPosition, &RawImu)],
    reference: usize,
    opts: &SyncOptions,
) -> Vec<Result<StreamSync, Unaligned>> {
    let rraw = streams[reference].1;
    let ref_model = reference_model(rraw);
    let (r0, r1) = (
        rraw.device_time_s.first().copied().unwrap_or(0.0),
        rraw.device_time_s.last().copied().unwrap_or(0.0),
    );
    let jumps = impacts(rraw, IMPACT_THRESHOLD, 0.25)
        .into_iter()
        .filter(|i| i.after_free_fall)
        .count();
    if jumps == 0 && r1 - r0 < 60.0 {
        let why = Unaligned::NoReferenceEvidence {
            file: rraw.source.clone(),
        };
        // The reference needs no evidence (it is the session clock); the others cannot
        // be aligned to it.
        return (0..streams.len())
            .map(|i| {
                if i == reference {
                    Ok(reference_sync(rraw, ref_model))
                } else {
                    Err(why.clone())
                }
            })
            .collect();
    }
    let envs: Vec<Envelope<'_>> = streams.iter().map(|(_, r)| Envelope::new(r)).collect();
    let windows = windows(r0, r1);
    let starts = initial_offsets(streams, reference, &envs, &windows);
    let first: Vec<Result<FirstPass, Unaligned>> = parallel(None, streams.len(), |i| {
        if i == reference {
            return Ok(FirstPass {
                anchors: Vec::new(),
                model: ref_model,
            });
        }
        let start = starts[i].ok_or_else(|| Unaligned::NoMatch {
            file: streams[i].1.source.clone(),
        })?;
        first_pass(
            &envs[reference],
            &envs[i],
            streams[i].1,
            start,
            &windows,
            ref_model,
            opts,
        )
    });
    let models: Vec<Option<ClockModel>> = first
        .iter()
        .map(|f| f.as_ref().ok().map(|f| f.model))
        .collect();
    let graph = (opts.body_graph && models.iter().flatten().count() >= 3)
        .then(|| graph_anchors(streams, reference, &envs, &windows, &models, ref_model));
    let mut out: Vec<Result<StreamSync, Unaligned>> = first
        .into_iter()
        .enumerate()
        .map(|(i, f)| {
            let f = f?;
            let raw = streams[i].1;
            let (mut anchors, bias) = match &graph {
                Some((g, bias)) if g[i].len() >= 2 => (g[i].clone(), bias[i]),
                _ => (f.anchors, 0.0),
            };
            if i == reference {
                return Ok(reference_sync(raw, ref_model));
            }
            Ok(
                finish(streams[i].0, raw, &mut anchors, bias, opts).unwrap_or_else(|| StreamSync {
                    device: raw.device.clone(),
                    fit: Fit {
                        model: f.model,
                        events: 0,
                        rejected: 0,
                        residuals_s: Vec::new(),
                    },
                    anchors: anchors.clone(),
                    uncertainty_ms: f64::INFINITY,
                    uncertainty_max_ms: f64::INFINITY,
                    notes: vec![format!("{}: no anchor survived", streams[i].0)],
                    correction: None,
                }),
            )
        })
        .collect();
    reference_uncertainty(&mut out, reference, streams[reference].0, opts);
    out
}

/// Sets the reference's uncertainty from the others' (see the comment inside).
fn reference_uncertainty(
    out: &mut [Result<StreamSync, Unaligned>],
    reference: usize,
    position: BodyPosition,
    opts: &SyncOptions,
) {
    // The reference defines the session clock, but every other stream was measured
    // against its motion: the noise of its windows is common to all of them, so it is as
    // uncertain relative to the rest as the typical other stream is relative to it.
    let median = |f: fn(&StreamSync) -> f64| {
        let mut v: Vec<f64> = out
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != reference)
            .filter_map(|(_, r)| r.as_ref().ok().map(f))
            .filter(|v| v.is_finite())
            .collect();
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2)
            .copied()
            .unwrap_or(IMU_PRIOR.floor_s * 1e3)
    };
    let (typical, worst) = (
        median(|s| s.uncertainty_ms),
        median(|s| s.uncertainty_max_ms),
    );
    if let Some(Ok(r)) = out.get_mut(reference) {
        r.uncertainty_ms = typical;
        r.uncertainty_max_ms = worst;
        r.notes.extend(uncertainty_note(
            &position.to_string(),
            typical,
            worst,
            opts,
        ));
    }
}

/// The reference's own synchronization: the session clock, no anchors (its uncertainty
/// is set once the others are known).
fn reference_sync(raw: &RawImu, model: ClockModel) -> StreamSync {
    StreamSync {
        device: raw.device.clone(),
        fit: Fit {
            model,
            events: 0,
            rejected: 0,
            residuals_s: Vec::new(),
        },
        anchors: Vec::new(),
        uncertainty_ms: IMU_PRIOR.floor_s * 1e3,
        uncertainty_max_ms: IMU_PRIOR.floor_s * 1e3,
        notes: Vec::new(),
        correction: None,
    }
}

/// Non-overlapping correlation windows over the reference span (reference device time).
fn windows(r0: f64, r1: f64) -> Vec<(f64, f64)> {
    let (from, to) = (r0 + 2.0, r1 - 2.0);
    let width = WINDOW_S.min(to - from);
    if width <= 2.0 {
        return Vec::new();
    }
    let count = (((to - from) / width).floor() as usize).clamp(1, MAX_WINDOWS);
    let stride = if count > 1 {
        (to - from - width) / (count - 1) as f64
    } else {
        0.0
    };
    (0..count)
        .map(|k| {
            let a = from + k as f64 * stride;
            (a, a + width)
        })
        .collect()
}

/// The pairs matched with each other: every stream with the reference, and the body
/// graph's edges between the others.
fn pairs(streams: &[(BodyPosition, &RawImu)], reference: usize) -> Vec<(usize, usize)> {
    let index = |p: BodyPosition| streams.iter().position(|(q, _)| *q == p);
    let mut pairs: Vec<(usize, usize)> = (0..streams.len())
        .filter(|&i| i != reference)
        .map(|i| (reference, i))
        .collect();
    for (a, b) in body_edges() {
        if let (Some(i), Some(j)) = (index(a), index(b))
            && i != reference
            && j != reference
        {
            pairs.push((i, j));
        }
    }
    pairs
}

/// Every stream's initial offset (device − reference time, and the reference time it
/// holds at), solved over the body graph: each pair votes with its first clear matches,
/// searched ±4 s around the first-sample alignment, for the offset most of them agree on;
/// the pairs' offsets are solved jointly, so a reference match that is a gait period off
/// is outvoted by the stream's neighbours. `None` for a stream no pair reaches.
fn initial_offsets(
    streams: &[(BodyPosition, &RawImu)],
    reference: usize,
    envs: &[Envelope<'_>],
    windows: &[(f64, f64)],
) -> Vec<Option<(f64, f64)>> {
    let r0 = streams[reference]
        .1
        .device_time_s
        .first()
        .copied()
        .unwrap_or(0.0);
    let coarse: Vec<f64> = streams
        .iter()
        .map(|(_, r)| r.device_time_s.first().copied().unwrap_or(0.0) - r0)
        .collect();
    let pairs = pairs(streams, reference);
    // Per pair: (offset x_j − x_i, reference time of the vote, support).
    let votes: Vec<Option<(f64, f64, usize, f64)>> = parallel(None, pairs.len(), |k| {
        let (i, j) = pairs[k];
        let mut found: Vec<(f64, Peak)> = Vec::new();
        for &(a, b) in windows {
            if found.len() >= VOTERS {
                break;
            }
            let (ci, cj) = (coarse[i], coarse[j]);
            if let Some(p) =
                best_shift(&envs[i], &envs[j], a + ci, b + ci, cj - ci, COARSE_SEARCH_S)
                && is_clear(&p)
            {
                found.push((0.5 * (a + b), p));
            }
        }
        let support = |x: &(f64, Peak)| {
            found
                .iter()
                .filter(|y| (y.1.shift_s - x.1.shift_s).abs() < 0.05)
                .count()
        };
        found
            .iter()
            .max_by(|x, y| {
                support(x)
                    .cmp(&support(y))
                    .then(x.1.corr.total_cmp(&y.1.corr))
            })
            .map(|x| (x.1.shift_s, x.0, support(x), x.1.corr))
    });
    let edges: Vec<Edge> = pairs
        .iter()
        .zip(&votes)
        .filter_map(|(&(i, j), v)| {
            let (shift, _, support, corr) = (*v)?;
            Some(Edge {
                from: i,
                to: j,
                shift_s: shift,
                weight: support as f64 * corr,
            })
        })
        .collect();
    let x = super::graph::solve(streams.len(), reference, &edges);
    // Where each stream's offset holds: the time of its own vote with the reference, else
    // the first window (the drift over seconds between votes is far below the search band).
    let first_mid = windows.first().map_or(r0, |w| 0.5 * (w.0 + w.1));
    x.iter()
        .enumerate()
        .map(|(i, v)| {
            let at = pairs
                .iter()
                .zip(&votes)
                .find(|((a, b), _)| *a == reference && *b == i)
                .and_then(|(_, v)| v.map(|v| v.1))
                .unwrap_or(first_mid);
            v.map(|v| (v, at))
        })
        .collect()
}

/// Anchors of one stream against the reference, searched around its initial offset `x0`
/// (device − reference time, valid at reference time `m0`) within the band the drift
/// bound allows, and the model they support.
#[allow(clippy::too_many_arguments)] // the stream, its start, and the session's shared parts
fn first_pass(
    renv: &Envelope<'_>,
    senv: &Envelope<'_>,
    stream: &RawImu,
    (x0, m0): (f64, f64),
    windows: &[(f64, f64)],
    ref_model: ClockModel,
    opts: &SyncOptions,
) -> Result<FirstPass, Unaligned> {
    let mut anchors: Vec<AnchorRecord> = Vec::new();
    for &(a, b) in windows {
        let mid = 0.5 * (a + b);
        let half = 0.1 + (opts.drift_bound_ppm + 50.0) * 1e-6 * (mid - m0).abs();
        if let Some(p) = best_shift(renv, senv, a, b, x0, half)
            && is_clear(&p)
        {
            anchors.push(AnchorRecord {
                anchor: Anchor {
                    device_s: mid + p.shift_s,
                    session_s: ref_model.to_session(mid),
                    corr: p.corr,
                    used: false,
                },
                peak: p,
            });
        }
    }
    let mut plain: Vec<Anchor> = anchors.iter().map(|a| a.anchor).collect();
    let span = device_span(stream);
    let solved = solve(&mut plain, opts.drift_bound_ppm, span, IMU_PRIOR).ok_or_else(|| {
        Unaligned::NoClearMatch {
            file: stream.source.clone(),
        }
    })?;
    for (a, p) in anchors.iter_mut().zip(plain) {
        a.anchor = p;
    }
    Ok(FirstPass {
        anchors,
        model: solved.model,
    })
}

fn device_span(raw: &RawImu) -> (f64, f64) {
    (
        raw.device_time_s.first().copied().unwrap_or(0.0),
        raw.device_time_s.last().copied().unwrap_or(0.0),
    )
}

/// Every window's shifts solved jointly over the reference and body-graph edges; the
/// anchors per stream (empty for the reference and unaligned streams).
fn graph_anchors(
    streams: &[(BodyPosition, &RawImu)],
    reference: usize,
    envs: &[Envelope<'_>],
    windows: &[(f64, f64)],
    models: &[Option<ClockModel>],
    ref_model: ClockModel,
) -> (Vec<Vec<AnchorRecord>>, Vec<f64>) {
    let mut pairs = pairs(streams, reference);
    pairs.retain(|&(i, j)| models[i].is_some() && models[j].is_some());
    let per_window: Vec<Window> = parallel(None, windows.len(), |k| {
        let (a, b) = windows[k];
        let mid = 0.5 * (a + b);
        let session = ref_model.to_session(mid);
        let predicted: Vec<Option<f64>> = models
            .iter()
            .map(|m| m.map(|m| m.to_device(session) - mid))
            .collect();
        let mut edges = Vec::new();
        let mut peaks: Vec<Option<Peak>> = vec![None; streams.len()];
        for &(i, j) in &pairs {
            let (Some(xi), Some(xj)) = (predicted[i], predicted[j]) else {
                continue;
            };
            let Some(p) = best_shift(&envs[i], &envs[j], a + xi, b + xi, xj - xi, GRAPH_SEARCH_S)
            else {
                continue;
            };
            if p.corr < super::xcorr::MIN_CORR || p.sharpness < super::xcorr::MIN_SHARPNESS {
                continue;
            }
            if i == reference {
                peaks[j] = Some(p);
            }
            edges.push(Edge {
                from: i,
                to: j,
                shift_s: p.shift_s,
                weight: p.corr,
            });
        }
        let x = super::graph::solve(streams.len(), reference, &edges);
        // How far each edge is from the joint solution: a path that disagrees with the
        // others window after window is a bias no anchor residual shows.
        let residuals: Vec<(usize, usize, f64)> = edges
            .iter()
            .filter_map(|e| Some((e.from, e.to, x[e.to]? - x[e.from]? - e.shift_s)))
            .collect();
        let anchors = x
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != reference)
            .filter_map(|(i, v)| {
                let v = (*v)?;
                let corr = edges
                    .iter()
                    .filter(|e| e.to == i || e.from == i)
                    .map(|e| e.weight)
                    .fold(0.0, f64::max);
                Some((
                    i,
                    AnchorRecord {
                        anchor: Anchor {
                            device_s: mid + v,
                            session_s: session,
                            corr,
                            used: false,
                        },
                        peak: peaks[i].unwrap_or(Peak {
                            shift_s: v,
                            corr,
                            second_ratio: 0.0,
                            sharpness: 0.0,
                        }),
                    },
                ))
            })
            .collect();
        (anchors, residuals)
    });
    let mut out = vec![Vec::new(); streams.len()];
    // Per edge: sum and count of its residuals over the windows.
    let mut by_edge: std::collections::BTreeMap<(usize, usize), (f64, usize)> =
        std::collections::BTreeMap::new();
    for (w, residuals) in per_window {
        for (from, to, r) in residuals {
            let e = by_edge.entry((from, to)).or_default();
            e.0 += r;
            e.1 += 1;
        }
        for (i, a) in w {
            out[i].push(a);
        }
    }
    // A stream's path bias: the RMS over its edges (seen in at least three windows) of
    // their mean disagreement with the joint solution.
    let bias = (0..streams.len())
        .map(|i| {
            let means: Vec<f64> = by_edge
                .iter()
                .filter(|((a, b), (_, n))| (*a == i || *b == i) && *n >= 3)
                .map(|(_, (sum, n))| sum / *n as f64)
                .collect();
            if means.is_empty() {
                0.0
            } else {
                (means.iter().map(|m| m * m).sum::<f64>() / means.len() as f64).sqrt()
            }
        })
        .collect();
    (out, bias)
}

/// One window of the body-graph pass: the solved anchors per stream, and every edge's
/// residual against the joint solution (from, to, seconds).
type Window = (Vec<(usize, AnchorRecord)>, Vec<(usize, usize, f64)>);

/// The final fit of one stream from its anchors, with the notes for the report; `bias_s`
/// (the body graph's disagreement about it) adds to both stated bounds.
fn finish(
    position: BodyPosition,
    raw: &RawImu,
    anchors: &mut [AnchorRecord],
    bias_s: f64,
    opts: &SyncOptions,
) -> Option<StreamSync> {
    let mut plain: Vec<Anchor> = anchors.iter().map(|a| a.anchor).collect();
    let s = solve(
        &mut plain,
        opts.drift_bound_ppm,
        device_span(raw),
        IMU_PRIOR,
    )?;
    for (a, p) in anchors.iter_mut().zip(&plain) {
        a.anchor = *p;
    }
    let mut notes = Vec::new();
    let total = anchors.len();
    // Anchors left out are evidence that disagrees. Isolated ones (a window where two
    // sensors moved differently) are counted in the report (`anchors` used/rejected) and
    // kept in sync.json; they need a warning when they matter: when keeping them would
    // have moved the clock by more than the worst-instant threshold.
    if s.rejected > 0 && s.pull_s * 1e3 > opts.uncertainty_max_warn_ms {
        notes.push(format!(
            "{position}: {} of {total} sync anchors disagree with the rest (by up to {:.0} ms) and were left out; kept, they would have moved its clock by up to {:.0} ms",
            s.rejected,
            s.worst_rejected_s * 1e3,
            s.pull_s * 1e3
        ));
    }
    if let Some(from) = s.clamped_from_ppm {
        notes.push(format!(
            "{position}: the anchors imply a clock drift of {from:+.0} ppm, outside ±{:.0} ppm: drift clamped to the bound",
            opts.drift_bound_ppm
        ));
    }
    if s.offset_only {
        notes.push(format!(
            "{position}: clock drift unobservable (too few anchors): offset only"
        ));
    }
    let (uncertainty_ms, uncertainty_max_ms) = (
        (s.uncertainty.typical_s + bias_s) * 1e3,
        (s.uncertainty.worst_s + bias_s) * 1e3,
    );
    if let Some(n) = uncertainty_note(
        &position.to_string(),
        uncertainty_ms,
        uncertainty_max_ms,
        opts,
    ) {
        notes.push(n);
    }
    Some(StreamSync {
        device: raw.device.clone(),
        fit: Fit {
            model: s.model,
            events: total - s.rejected,
            rejected: s.rejected,
            residuals_s: s.residuals_s,
        },
        anchors: anchors.to_vec(),
        uncertainty_ms,
        uncertainty_max_ms,
        notes,
        correction: None,
    })
}

/// The warning for a stream (`what`) whose stated uncertainty exceeds a threshold.
#[must_use]
pub fn uncertainty_note(
    what: &str,
    typical_ms: f64,
    worst_ms: f64,
    opts: &SyncOptions,
) -> Option<String> {
    (typical_ms > opts.uncertainty_warn_ms || worst_ms > opts.uncertainty_max_warn_ms).then(|| {
        format!(
            "{what}: synchronized only to ±{typical_ms:.0} ms typical, ±{worst_ms:.0} ms at worst (warning thresholds {:.0} / {:.0} ms)",
            opts.uncertainty_warn_ms, opts.uncertainty_max_warn_ms
        )
    })
}
