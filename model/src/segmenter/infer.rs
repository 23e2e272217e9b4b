//! From a trained segmenter to one timeline per session: overlapping windows, every
//! query's proposal in session time, then
//!
//! 1. **fragment fusion** — an event longer than the window (the simulator's run for
//!    90 s) reaches the edge of every window that holds part of it. Proposals of
//!    different windows that touch or overlap (gap ≤ `fuse_gap_s`), one of them at its
//!    window's edge facing the other, whose identity embeddings agree (cosine ≥
//!    `fuse_identity`), are one event: they become their union, scored by the best of
//!    them. Connected groups fuse transitively, so a 90 s event comes out once. Where
//!    `fuse_agree` asks it, their parts inside the two windows' shared span must also
//!    agree (tIoU ≥ `fuse_agree`): a fragment that begins where the other ends is the
//!    next event, not the same one, and chaining such pairs joins alike neighbours;
//! 2. **duplicate-aware temporal NMS** — in descending score, a proposal is dropped when
//!    a kept one overlaps it with tIoU ≥ `nms_tiou` *and* (identity-aware) their
//!    identities agree (cosine ≥ `nms_identity`): overlapping windows see an event twice,
//!    but two different events can overlap too, and plain NMS would drop one;
//! 3. the **confidence threshold** chosen on the validation split (max F1 at tIoU 0.5,
//!    [`choose_threshold`]) — never on test data.

use super::config::InferenceConfig;
use super::data::{Batcher, Grid, Timeline, Window, windows};
use super::model::{Heads, Segmenter};
use super::windows::WindowSpec;
use crate::Result;
use crate::nn::tensor::to_f32;
use narrated_eval::metrics::detection::{GtEvent, PredEvent, greedy_match};
use narrated_eval::metrics::tiou::{Span, tiou};
use serde::{Deserialize, Serialize};

/// One proposal on a session's timeline.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Proposal {
    /// Start, s on the timeline.
    pub start_s: f64,
    /// End, s.
    pub end_s: f64,
    /// Confidence.
    pub score: f64,
    /// Unit identity embedding.
    pub identity: Vec<f32>,
    /// The window its score comes from (index in the session's windows).
    pub window: usize,
    /// Proposals fused into it (1: none).
    pub fragments: usize,
    /// Whether its start is at its window's start edge (not the session's).
    #[serde(skip)]
    pub at_start_edge: bool,
    /// Whether its end is at its window's end edge.
    #[serde(skip)]
    pub at_end_edge: bool,
    /// Its window's span on the timeline, s (start, end).
    #[serde(skip)]
    pub window_s: (f64, f64),
}

impl Proposal {
    fn span(&self) -> Span {
        Span::new(self.start_s, self.end_s)
    }
}

fn cosine(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| f64::from(*x) * f64::from(*y))
        .sum()
}

/// Every query's proposal (confidence ≥ `floor`) of every window of `session`, at the
/// inference stride.
pub fn propose(
    model: &Segmenter,
    batcher: &Batcher<'_>,
    spec: &WindowSpec,
    cfg: &InferenceConfig,
    session: usize,
) -> Result<Vec<Proposal>> {
    let tl: &Timeline = &batcher.timelines[session];
    let grid: Grid = batcher.grid;
    let wins: Vec<Window> = windows(batcher.timelines, &[session], spec, &grid, cfg.stride_s);
    let context = spec.context_s;
    let session_end = tl.chunks as f64 * grid.chunk_s;
    let mut out = Vec::new();
    let _guard = tch::no_grad_guard();
    for (c, chunk) in wins.chunks(64).enumerate() {
        let refs: Vec<&Window> = chunk.iter().collect();
        let heads = model.forward(&batcher.batch(&refs, None), false);
        let Some(last) = heads.last() else {
            continue;
        };
        let (p, s, e, id, q, dim) = values(last)?;
        for (wi, w) in chunk.iter().enumerate() {
            let w0 = w.start_s(&grid);
            for k in 0..q {
                let at = wi * q + k;
                let score = f64::from(p[at]);
                if score < cfg.floor {
                    continue;
                }
                let (start, end) = (f64::from(s[at]), f64::from(e[at]));
                let start_s = w0 + start * context;
                let end_s = (w0 + end * context).min(session_end);
                if end_s <= start_s {
                    continue;
                }
                out.push(Proposal {
                    start_s,
                    end_s,
                    score,
                    identity: id[at * dim..(at + 1) * dim].to_vec(),
                    window: c * 64 + wi,
                    fragments: 1,
                    at_start_edge: w0 > 0.0 && start * context <= cfg.edge_s,
                    at_end_edge: w0 + context < session_end && (1.0 - end) * context <= cfg.edge_s,
                    window_s: (w0, w0 + context),
                });
            }
        }
    }
    Ok(out)
}

type Values = (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>, usize, usize);

fn values(h: &Heads) -> Result<Values> {
    let (s, e) = h.bounds();
    let q = usize::try_from(h.logit.size()[1]).unwrap_or(0);
    let dim = usize::try_from(h.identity.size()[2]).unwrap_or(0);
    Ok((
        to_f32(&h.logit.sigmoid())?,
        to_f32(&s)?,
        to_f32(&e)?,
        to_f32(&h.identity)?,
        q,
        dim,
    ))
}

/// Fragment fusion (step 1 of the module docs).
#[must_use]
pub fn fuse(props: &[Proposal], cfg: &InferenceConfig) -> Vec<Proposal> {
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    let n = props.len();
    let mut parent: Vec<usize> = (0..n).collect();
    for i in 0..n {
        for j in 0..n {
            if continues(&props[i], &props[j], cfg) {
                let (ra, rb) = (root(&mut parent, i), root(&mut parent, j));
                parent[ra] = rb;
            }
        }
    }
    let mut groups: std::collections::BTreeMap<usize, Vec<usize>> =
        std::collections::BTreeMap::new();
    for i in 0..n {
        let r = root(&mut parent, i);
        groups.entry(r).or_default().push(i);
    }
    groups
        .into_values()
        .map(|members| {
            let best = *members
                .iter()
                .max_by(|&&x, &&y| props[x].score.total_cmp(&props[y].score))
                .unwrap_or(&members[0]);
            let mut p = props[best].clone();
            p.start_s = members
                .iter()
                .map(|&m| props[m].start_s)
                .fold(f64::INFINITY, f64::min);
            p.end_s = members
                .iter()
                .map(|&m| props[m].end_s)
                .fold(f64::NEG_INFINITY, f64::max);
            p.fragments = members.len();
            p
        })
        .collect()
}

/// Whether `b` continues `a` as a fragment of the same event: `a`'s window comes first, `a`
/// reaches its end edge or `b` its start edge, they touch or overlap (gap ≤
/// `fuse_gap_s`) with `b` reaching further, their parts in the windows' shared span agree
/// (tIoU ≥ `fuse_agree`, where asked: windows that share no span then fuse only when
/// they are consecutive, at a stride of the context or more), and their identities too.
fn continues(a: &Proposal, b: &Proposal, cfg: &InferenceConfig) -> bool {
    if a.window >= b.window || !(a.at_end_edge || b.at_start_edge) {
        return false;
    }
    let gap = b.start_s - a.end_s;
    if gap > cfg.fuse_gap_s || b.end_s <= a.end_s || b.start_s < a.start_s {
        return false;
    }
    if cfg.fuse_agree > 0.0 {
        let (from, to) = (
            a.window_s.0.max(b.window_s.0),
            a.window_s.1.min(b.window_s.1),
        );
        if to > from {
            let part = |p: &Proposal| Span::new(p.start_s.clamp(from, to), p.end_s.clamp(from, to));
            if tiou(part(a), part(b)) < cfg.fuse_agree {
                return false;
            }
        } else if b.window != a.window + 1 {
            // Windows that share nothing, with windows between them that see both: one
            // event's fragments meet in those, so this pair adds nothing but chains.
            return false;
        }
    }
    cosine(&a.identity, &b.identity) >= cfg.fuse_identity
}

/// Temporal NMS, identity-aware when configured (step 2 of the module docs); the kept
/// proposals by descending score.
#[must_use]
pub fn nms(mut props: Vec<Proposal>, cfg: &InferenceConfig) -> Vec<Proposal> {
    props.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut kept: Vec<Proposal> = Vec::new();
    for p in props {
        let duplicate = kept.iter().any(|k| {
            tiou(k.span(), p.span()) >= cfg.nms_tiou
                && (!cfg.identity_nms || cosine(&k.identity, &p.identity) >= cfg.nms_identity)
        });
        if !duplicate {
            kept.push(p);
        }
    }
    kept
}

/// Steps 1 and 2 for one session's proposals, sorted by start.
#[must_use]
pub fn postprocess(props: Vec<Proposal>, cfg: &InferenceConfig) -> Vec<Proposal> {
    let props = if cfg.fuse { fuse(&props, cfg) } else { props };
    let mut out = nms(props, cfg);
    out.sort_by(|a, b| {
        a.start_s
            .total_cmp(&b.start_s)
            .then(b.score.total_cmp(&a.score))
    });
    out
}

/// The confidence threshold of maximal F1 at tIoU 0.5 over `gt` and the (unthresholded)
/// `pred`; ties keep the lowest threshold. Returns `(threshold, f1)`.
#[must_use]
pub fn choose_threshold(gt: &[GtEvent], pred: &[PredEvent]) -> (f64, f64) {
    if gt.is_empty() || pred.is_empty() {
        return (0.5, 0.0);
    }
    // Ranked greedy matching once: the predictions above any threshold are a prefix of
    // the ranking, and ActivityNet's greedy matching of a prefix is the prefix of the
    // matching (each prediction is matched in rank order against what is still free).
    let matches = greedy_match(gt, pred, 0.5);
    let mut order: Vec<(f64, bool)> = matches
        .iter()
        .map(|&(p, g)| (pred[p].score, g.is_some()))
        .collect();
    order.sort_by(|a, b| b.0.total_cmp(&a.0));
    let (mut tp, mut best) = (0usize, (0.5, 0.0));
    for (k, &(score, hit)) in order.iter().enumerate() {
        tp += usize::from(hit);
        let precision = tp as f64 / (k + 1) as f64;
        let recall = tp as f64 / gt.len() as f64;
        let f1 = if tp == 0 {
            0.0
        } else {
            2.0 * precision * recall / (precision + recall)
        };
        let next_differs = order.get(k + 1).is_none_or(|n| n.0 < score);
        if next_differs && f1 > best.1 {
            best = (score, f1);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn prop(start_s: f64, end_s: f64, score: f64, id: [f32; 2], window: usize) -> Proposal {
        Proposal {
            start_s,
            end_s,
            score,
            identity: id.to_vec(),
            window,
            fragments: 1,
            at_start_edge: false,
            at_end_edge: false,
            // Windows of 20 s every 10 s.
            window_s: (10.0 * window as f64, 10.0 * window as f64 + 20.0),
        }
    }

    #[test]
    fn fragments_of_one_long_event_fuse_and_neighbours_do_not() {
        for agree in [0.0, 0.5] {
            one_long_event_and_a_neighbour(&InferenceConfig {
                fuse_agree: agree,
                ..InferenceConfig::default()
            });
        }
    }

    fn one_long_event_and_a_neighbour(cfg: &InferenceConfig) {
        let a = [1.0, 0.0];
        let b = [0.0, 1.0];
        // A 50 s event in windows 0 (0–20), 1 (10–30), 2 (20–40), 3 (30–50): each sees
        // it to its edges.
        let mut props: Vec<Proposal> = (0..4)
            .map(|w| {
                let mut p = prop(
                    10.0 * w as f64,
                    10.0 * w as f64 + 20.0,
                    0.6 + 0.1 * w as f64,
                    a,
                    w,
                );
                p.at_start_edge = w > 0;
                p.at_end_edge = w < 3;
                p
            })
            .collect();
        // Another event right after, in window 3, with another identity.
        props.push(prop(50.0, 52.0, 0.9, b, 3));
        let out = postprocess(props, cfg);
        assert_eq!(out.len(), 2, "{out:?}");
        assert_eq!(
            (out[0].start_s, out[0].end_s, out[0].fragments),
            (0.0, 50.0, 4)
        );
        assert!((out[0].score - 0.9).abs() < 1e-12);
        assert_eq!(out[1].fragments, 1);
    }

    #[test]
    fn fragments_must_agree_in_the_shared_span_where_asked() {
        // Two alike events either side of a 0.5 s gap, X = 2–20 s and Y = 20.5–38 s, seen
        // by windows 0 (0–20), 1 (10–30) and 2 (20–40).
        let id = [1.0, 0.0];
        let mut x0 = prop(2.0, 20.0, 0.9, id, 0);
        x0.at_end_edge = true;
        let mut x1 = prop(10.0, 20.0, 0.8, id, 1);
        x1.at_start_edge = true;
        let mut y1 = prop(20.5, 30.0, 0.8, id, 1);
        y1.at_end_edge = true;
        let y2 = prop(20.5, 38.0, 0.9, id, 2);
        let props = vec![x0, x1, y1, y2];
        let spans = |cfg: &InferenceConfig| -> Vec<(f64, f64)> {
            let mut out: Vec<(f64, f64)> = postprocess(props.clone(), cfg)
                .iter()
                .map(|p| (p.start_s, p.end_s))
                .collect();
            out.sort_by(|a, b| a.0.total_cmp(&b.0));
            out
        };
        // Touching at window 0's edge, alike: the rule without agreement chains them (and
        // window 1's view of X, a third of the chain, survives NMS beside it).
        assert_eq!(
            spans(&InferenceConfig::default()),
            [(2.0, 38.0), (10.0, 20.0)]
        );
        // In windows 0 and 1's shared span (10–20 s) X covers all of it and Y none.
        let agree = InferenceConfig {
            fuse_agree: 0.5,
            ..InferenceConfig::default()
        };
        assert_eq!(spans(&agree), [(2.0, 20.0), (20.5, 38.0)]);
    }

    #[test]
    fn identity_aware_nms_keeps_overlapping_different_events() {
        let mut cfg = InferenceConfig::default();
        let props = vec![
            prop(0.0, 10.0, 0.9, [1.0, 0.0], 0),
            prop(1.0, 10.0, 0.8, [1.0, 0.0], 1),
            prop(0.5, 9.0, 0.7, [0.0, 1.0], 0),
        ];
        assert_eq!(nms(props.clone(), &cfg).len(), 2);
        cfg.identity_nms = false;
        assert_eq!(nms(props, &cfg).len(), 1);
    }

    #[test]
    fn the_threshold_maximizes_f1_on_the_given_split() {
        let gt: Vec<GtEvent> = (0..4)
            .map(|k| GtEvent {
                session: "s".into(),
                start: 10.0 * f64::from(k),
                end: 10.0 * f64::from(k) + 5.0,
            })
            .collect();
        let mut pred: Vec<PredEvent> = gt
            .iter()
            .zip([0.9, 0.8, 0.7, 0.3])
            .map(|(g, score)| PredEvent {
                session: g.session.clone(),
                start: g.start,
                end: g.end,
                score,
            })
            .collect();
        // Two confident false alarms, and weak ones below.
        for (k, score) in [(0, 0.6), (1, 0.5), (2, 0.2), (3, 0.1)] {
            pred.push(PredEvent {
                session: "s".into(),
                start: 100.0 + 10.0 * f64::from(k),
                end: 101.0 + 10.0 * f64::from(k),
                score,
            });
        }
        // F1 at 0.7: 3 of 3 right, 3 of 4 found → 6/7; at 0.3: 4 of 6, 4 of 4 → 0.8.
        let (t, f1) = choose_threshold(&gt, &pred);
        assert!((t - 0.7).abs() < 1e-12, "{t}");
        assert!((f1 - 6.0 / 7.0).abs() < 1e-12);
    }
}
