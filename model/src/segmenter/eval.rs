//! Scoring segmentation against the expert intervals with the benchmark's detection
//! measures (`narrated eval detection`: class-agnostic, ActivityNet greedy matching),
//! and the choice of the output threshold on the validation split.

use super::config::SegmenterTrainConfig;
use super::data::{Batcher, Timeline};
use super::infer::{Proposal, choose_threshold, postprocess, propose};
use super::model::Segmenter;
use crate::Result;
use narrated_eval::metrics::detection::{GtEvent, PredEvent, evaluate, recall_at};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The tIoU thresholds of mAP (the paper's and `narrated eval detection`'s default).
pub const TIOU: [f64; 3] = [0.3, 0.5, 0.7];

/// Detection scores of a set of sessions.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Scores {
    /// Sessions scored.
    pub sessions: usize,
    /// Expert intervals.
    pub n_gt: usize,
    /// Proposals output.
    pub n_pred: usize,
    /// Confidence threshold applied.
    pub threshold: f64,
    /// mAP over [`TIOU`] of the output (proposals at or above the threshold), percent:
    /// what `narrated eval detection` gives on the written timeline.
    pub map: f64,
    /// mAP over [`TIOU`] of every ranked proposal, no threshold (ActivityNet's way: a
    /// ranking measure loses recall, never precision, from low-confidence proposals;
    /// the threshold cuts that tail and with it some of the mAP), percent.
    #[serde(default)]
    pub map_ranked: f64,
    /// AP per threshold of [`TIOU`], percent.
    pub ap: Vec<f64>,
    /// Recall@0.5, percent.
    pub recall_05: f64,
    /// Mean boundary error of the tIoU-0.5 matches, s.
    pub boundary_error_s: Option<f64>,
    /// Expert intervals longer than the context window.
    pub n_long: usize,
    /// Recall@0.5 of those, percent (what fragment fusion is for).
    pub recall_05_long: Option<f64>,
    /// Recall@0.5 of the expert intervals of each taxonomy class (class-agnostic output,
    /// the intervals grouped by their class): which kinds of event the segmentation finds,
    /// e.g. HAPT's postural transitions (2–10 s, `other`) apart from the postures around
    /// them. Empty in reports written before it and where the intervals have no class.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub by_class: BTreeMap<String, ClassRecall>,
}

/// The expert intervals of one class and the share of them found.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ClassRecall {
    /// Expert intervals of the class.
    pub n: usize,
    /// Recall@0.5 of those, percent.
    pub recall_05: f64,
}

/// `props` (session name, proposals) as the metrics' predictions.
#[must_use]
pub fn as_pred(session: &str, props: &[Proposal]) -> Vec<PredEvent> {
    props
        .iter()
        .map(|p| PredEvent {
            session: session.to_owned(),
            start: p.start_s,
            end: p.end_s,
            score: p.score,
        })
        .collect()
}

/// The scores against `gt` of the `ranked` proposals at or above `threshold` (and, for
/// [`Scores::map_ranked`], of all of them), events longer than `context_s` counted apart,
/// and each class's recall where `gt_class` gives the class of every `gt` interval (or is
/// empty).
#[must_use]
pub fn scores(
    gt: &[GtEvent],
    gt_class: &[Option<&str>],
    ranked: &[PredEvent],
    context_s: f64,
    threshold: f64,
) -> Scores {
    let pred: Vec<PredEvent> = ranked
        .iter()
        .filter(|p| p.score >= threshold)
        .cloned()
        .collect();
    let pred = pred.as_slice();
    let r = evaluate(gt, pred, &TIOU);
    let map_ranked = if pred.len() == ranked.len() {
        r.map
    } else {
        evaluate(gt, ranked, &TIOU).map
    };
    let at05 = r.thresholds.iter().find(|t| (t.tiou - 0.5).abs() < 1e-9);
    let long: Vec<GtEvent> = gt
        .iter()
        .filter(|g| g.end - g.start > context_s)
        .cloned()
        .collect();
    let mut sessions: Vec<&str> = gt.iter().map(|g| g.session.as_str()).collect();
    sessions.sort_unstable();
    sessions.dedup();
    Scores {
        sessions: sessions.len(),
        n_gt: gt.len(),
        n_pred: pred.len(),
        threshold,
        map: 100.0 * r.map.unwrap_or(0.0),
        map_ranked: 100.0 * map_ranked.unwrap_or(0.0),
        ap: r
            .thresholds
            .iter()
            .map(|t| 100.0 * t.ap.unwrap_or(0.0))
            .collect(),
        recall_05: 100.0 * at05.and_then(|t| t.recall).unwrap_or(0.0),
        boundary_error_s: at05.and_then(|t| t.boundary_error_s),
        n_long: long.len(),
        recall_05_long: recall_at(&long, pred, 0.5).map(|r| 100.0 * r),
        by_class: by_class(gt, gt_class, pred),
    }
}

/// Recall@0.5 of `pred` on each class's intervals of `gt` (`gt_class` parallel to it).
fn by_class(
    gt: &[GtEvent],
    gt_class: &[Option<&str>],
    pred: &[PredEvent],
) -> BTreeMap<String, ClassRecall> {
    let mut groups: BTreeMap<&str, Vec<GtEvent>> = BTreeMap::new();
    for (g, class) in gt.iter().zip(gt_class) {
        if let Some(class) = class {
            groups.entry(class).or_default().push(g.clone());
        }
    }
    groups
        .into_iter()
        .map(|(class, events)| {
            let recall = recall_at(&events, pred, 0.5).unwrap_or(0.0);
            (
                class.to_owned(),
                ClassRecall {
                    n: events.len(),
                    recall_05: 100.0 * recall,
                },
            )
        })
        .collect()
}

/// The class names of the expert intervals of the sessions `which`, in [`gt_events`]'
/// order, session by session (none for an interval without a class).
#[must_use]
pub fn gt_classes<'a>(batcher: &Batcher<'a>, which: &[usize]) -> Vec<Option<&'a str>> {
    let classes = batcher.classes;
    which
        .iter()
        .flat_map(|&s| batcher.timelines[s].events.iter())
        .map(|e| e.class.and_then(|c| classes.get(c)).map(String::as_str))
        .collect()
}

/// A session's expert intervals as the metrics' ground truth (timeline seconds).
pub fn gt_events(tl: &Timeline) -> impl Iterator<Item = GtEvent> + '_ {
    tl.events.iter().map(|e| GtEvent {
        session: tl.session.clone(),
        start: e.start_s,
        end: e.end_s,
    })
}

/// Every window's proposals for each session of `which`, before post-processing: what
/// every post-processing of one model's output starts from. The forward passes are the
/// cost, and they depend only on the windows and on the settings [`propose`] reads (the
/// stride, the confidence floor, the edge margin), so the post-processing variants of a
/// run's report (fusion, NMS, shared-span agreement) and its threshold choice share them.
pub struct Proposed<'b, 'a> {
    batcher: &'b Batcher<'a>,
    which: Vec<usize>,
    /// The settings the proposals were made with, where post-processing must match them.
    made_with: (f64, f64, f64),
    raw: Vec<Vec<Proposal>>,
}

impl<'b, 'a> Proposed<'b, 'a> {
    /// Runs `model` over every window of the sessions `which` (`cfg`'s windows and stride).
    pub fn new(
        model: &Segmenter,
        batcher: &'b Batcher<'a>,
        cfg: &SegmenterTrainConfig,
        which: &[usize],
    ) -> Result<Self> {
        let raw = which
            .iter()
            .map(|&s| propose(model, batcher, &cfg.windows, &cfg.inference, s))
            .collect::<Result<_>>()?;
        Ok(Self {
            batcher,
            which: which.to_vec(),
            made_with: made_with(cfg),
            raw,
        })
    }

    /// Whether no session was proposed for.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.which.is_empty()
    }

    /// The expert intervals and the proposals post-processed under `cfg` (confidence ≥
    /// `threshold`).
    ///
    /// # Panics
    /// If `cfg` changes a setting the proposals were made with (a caller's error).
    #[must_use]
    pub fn segmented(
        &self,
        cfg: &SegmenterTrainConfig,
        threshold: f64,
    ) -> (Vec<GtEvent>, Vec<PredEvent>) {
        assert_eq!(
            made_with(cfg),
            self.made_with,
            "post-processing with other proposal settings than the proposals'"
        );
        let (mut gt, mut pred) = (Vec::new(), Vec::new());
        for (&s, raw) in self.which.iter().zip(&self.raw) {
            let tl = &self.batcher.timelines[s];
            gt.extend(gt_events(tl));
            let props: Vec<Proposal> = postprocess(raw.clone(), &cfg.inference)
                .into_iter()
                .filter(|p| p.score >= threshold)
                .collect();
            pred.extend(as_pred(&tl.session, &props));
        }
        (gt, pred)
    }

    /// The scores of the output post-processed under `cfg` at `threshold`.
    #[must_use]
    pub fn scores(&self, cfg: &SegmenterTrainConfig, threshold: f64) -> Scores {
        let (gt, ranked) = self.segmented(cfg, 0.0);
        scores(
            &gt,
            &gt_classes(self.batcher, &self.which),
            &ranked,
            cfg.windows.context_s,
            threshold,
        )
    }

    /// The output threshold of maximal F1 at tIoU 0.5 under `cfg`, and that F1 (on
    /// validation sessions, where it is chosen).
    #[must_use]
    pub fn threshold(&self, cfg: &SegmenterTrainConfig) -> (f64, f64) {
        let (gt, pred) = self.segmented(cfg, 0.0);
        choose_threshold(&gt, &pred)
    }
}

/// The settings [`propose`] reads: stride, confidence floor, edge margin.
fn made_with(cfg: &SegmenterTrainConfig) -> (f64, f64, f64) {
    let i = &cfg.inference;
    (i.stride_s, i.floor, i.edge_s)
}

/// Segments and scores the sessions `which` at `threshold`.
pub fn score_sessions(
    model: &Segmenter,
    batcher: &Batcher<'_>,
    cfg: &SegmenterTrainConfig,
    which: &[usize],
    threshold: f64,
) -> Result<Scores> {
    Ok(Proposed::new(model, batcher, cfg, which)?.scores(cfg, threshold))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gt(start: f64, end: f64) -> GtEvent {
        GtEvent {
            session: "s".into(),
            start,
            end,
        }
    }

    #[test]
    fn recall_per_class_groups_the_intervals_by_their_class() {
        // Two long `sit` intervals found; one of two 4 s transitions found; one interval
        // without a class counts in the totals only.
        let truth = [
            gt(0.0, 60.0),
            gt(64.0, 120.0),
            gt(60.0, 64.0),
            gt(120.0, 124.0),
            gt(200.0, 210.0),
        ];
        let class = [Some("sit"), Some("sit"), Some("other"), Some("other"), None];
        let pred: Vec<PredEvent> = [(0.0, 58.0), (64.0, 121.0), (60.5, 64.0), (140.0, 150.0)]
            .iter()
            .map(|&(start, end)| PredEvent {
                session: "s".into(),
                start,
                end,
                score: 0.9,
            })
            .collect();
        let s = scores(&truth, &class, &pred, 20.0, 0.5);
        assert_eq!(s.by_class.len(), 2);
        assert_eq!(
            s.by_class["sit"],
            ClassRecall {
                n: 2,
                recall_05: 100.0
            }
        );
        assert_eq!(
            s.by_class["other"],
            ClassRecall {
                n: 2,
                recall_05: 50.0
            }
        );
        assert!((s.recall_05 - 60.0).abs() < 1e-9, "{}", s.recall_05);
        // Without classes, no per-class figures.
        assert!(scores(&truth, &[], &pred, 20.0, 0.5).by_class.is_empty());
    }
}
