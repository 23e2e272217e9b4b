//! The two forms of line `narrated eval classes` reads, and how a prediction is paired
//! with its ground truth.
//!
//! - By id: `{"id", "class"}` on both sides, joined by `id` (a classifier's output over
//!   known intervals).
//! - By span: `{"session", "start", "end", "class"}` (or `"class_key"`) on both sides —
//!   a `narrated narrate` timeline against `narrated annotations export --format
//!   timeline` — matched one to one per session at tIoU ≥ 0.5, maximizing the total tIoU,
//!   as `eval captions` matches captions. Ground truth matched by no prediction is left out
//!   of the scores and counted; so are predictions matched to nothing. Ground-truth spans
//!   without a class are left out with a warning (an interval not yet classified cannot be
//!   scored).
//!
//! Other fields of a line (a narrated line's caption, score, identity) are ignored.

use crate::input::read_jsonl_checked;
use narrated_dataset::Taxonomy;
use narrated_eval::metrics::detection::{GtEvent, PredEvent};
use narrated_eval::metrics::matching::match_one_to_one;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The tIoU at which a span-form prediction counts as its interval's.
pub const MATCH_TIOU: f64 = 0.5;

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum ClassRef {
    Id(u16),
    Key(String),
}

/// One line, of either form.
#[derive(Debug, Deserialize)]
struct Line {
    id: Option<String>,
    session: Option<String>,
    start: Option<f64>,
    end: Option<f64>,
    #[serde(alias = "class_key")]
    class: Option<ClassRef>,
}

/// A line is of one form, with a finite span where it has one.
fn form(l: &Line) -> Result<(), String> {
    match (&l.id, &l.session, l.start, l.end) {
        (Some(_), None, None, None) => Ok(()),
        (None, Some(_), Some(s), Some(e)) if s.is_finite() && e.is_finite() && s <= e => Ok(()),
        (None, Some(_), Some(s), Some(e)) => Err(format!(
            "start {s} and end {e} must be finite seconds, the start not after the end"
        )),
        _ => Err(
            "a line is {\"id\", \"class\"} or {\"session\", \"start\", \"end\", \"class\"}".into(),
        ),
    }
}

/// How span-form lines were matched.
#[derive(Clone, Debug, Serialize)]
pub struct Matching {
    /// The tIoU a match needs.
    pub tiou: f64,
    /// Pairs scored.
    pub matched: usize,
    /// Classified ground-truth spans no prediction matched.
    pub unmatched_gt: usize,
    /// Predictions matched to no ground truth.
    pub unmatched_pred: usize,
    /// Ground-truth spans without a class, left out.
    pub unclassified_gt: usize,
}

/// Each scored pair's true and predicted class ids, and the matching when by span.
pub struct Paired {
    /// True classes.
    pub truth: Vec<u16>,
    /// Predicted classes, in the same order.
    pub guess: Vec<u16>,
    /// How spans were matched (none: joined by id).
    pub matching: Option<Matching>,
}

/// A class reference resolved in `taxonomy`, or an error naming the row.
fn class_id(
    class: Option<&ClassRef>,
    taxonomy: &Taxonomy,
    path: &Path,
    row: usize,
) -> anyhow::Result<u16> {
    match class {
        Some(ClassRef::Id(id)) if usize::from(*id) < taxonomy.len() => Ok(*id),
        Some(ClassRef::Key(key)) if taxonomy.id_of(key).is_some() => {
            Ok(taxonomy.id_of(key).unwrap_or_default())
        }
        None => anyhow::bail!("{}: row {row}: no class", path.display()),
        Some(other) => anyhow::bail!(
            "{}: row {row}: class {other:?} is not in taxonomy {}",
            path.display(),
            taxonomy.version()
        ),
    }
}

/// The lines of `path`, all of one form (`true`: by span).
fn read(path: &Path) -> anyhow::Result<(Vec<Line>, bool)> {
    let lines: Vec<Line> = read_jsonl_checked(path, form)?;
    let spans = lines.first().is_some_and(|l| l.id.is_none());
    if let Some(i) = lines.iter().position(|l| l.id.is_none() != spans) {
        anyhow::bail!(
            "{}: row {}: lines by id and by span mixed in one file",
            path.display(),
            i + 1
        );
    }
    Ok((lines, spans))
}

/// Reads both files and pairs their lines.
pub fn pair(gt_path: &Path, pred_path: &Path, taxonomy: &Taxonomy) -> anyhow::Result<Paired> {
    let (gt, gt_spans) = read(gt_path)?;
    let (pred, pred_spans) = read(pred_path)?;
    anyhow::ensure!(!gt.is_empty(), "{}: no ground truth", gt_path.display());
    match (gt_spans, pred_spans) {
        (false, false) => by_id(&gt, &pred, taxonomy, (gt_path, pred_path)),
        (true, true) => by_span(&gt, &pred, taxonomy, (gt_path, pred_path)),
        _ => anyhow::bail!(
            "{} is by {} and {} by {}: give both by id or both by span",
            gt_path.display(),
            if gt_spans { "span" } else { "id" },
            pred_path.display(),
            if pred_spans { "span" } else { "id" }
        ),
    }
}

/// `id` → class, each id once.
fn ids(lines: &[Line], taxonomy: &Taxonomy, path: &Path) -> anyhow::Result<BTreeMap<String, u16>> {
    let mut out = BTreeMap::new();
    for (i, l) in lines.iter().enumerate() {
        let id = l.id.clone().unwrap_or_default();
        let class = class_id(l.class.as_ref(), taxonomy, path, i + 1)?;
        if out.insert(id.clone(), class).is_some() {
            anyhow::bail!("{}: row {}: id {id:?} appears twice", path.display(), i + 1);
        }
    }
    Ok(out)
}

fn by_id(
    gt: &[Line],
    pred: &[Line],
    taxonomy: &Taxonomy,
    (gt_path, pred_path): (&Path, &Path),
) -> anyhow::Result<Paired> {
    let gt = ids(gt, taxonomy, gt_path)?;
    let pred = ids(pred, taxonomy, pred_path)?;
    let missing: Vec<&String> = gt.keys().filter(|k| !pred.contains_key(*k)).collect();
    if !missing.is_empty() {
        anyhow::bail!(
            "{} has no prediction for {} ground-truth ids (first: {:?})",
            pred_path.display(),
            missing.len(),
            missing[0]
        );
    }
    let extra = pred.keys().filter(|k| !gt.contains_key(*k)).count();
    if extra > 0 {
        tracing::warn!("{extra} predictions have no ground truth and are ignored");
    }
    Ok(Paired {
        truth: gt.values().copied().collect(),
        guess: gt.keys().map(|k| pred[k]).collect(),
        matching: None,
    })
}

/// The span-form lines as events with their classes (`None`: no class).
fn events(lines: &[Line]) -> Vec<(GtEvent, Option<&ClassRef>)> {
    lines
        .iter()
        .map(|l| {
            let event = GtEvent {
                session: l.session.clone().unwrap_or_default(),
                start: l.start.unwrap_or_default(),
                end: l.end.unwrap_or_default(),
            };
            (event, l.class.as_ref())
        })
        .collect()
}

fn by_span(
    gt: &[Line],
    pred: &[Line],
    taxonomy: &Taxonomy,
    (gt_path, pred_path): (&Path, &Path),
) -> anyhow::Result<Paired> {
    let mut gt_classes = Vec::new();
    let mut gt_events = Vec::new();
    let mut unclassified_gt = 0;
    for (i, (event, class)) in events(gt).into_iter().enumerate() {
        if class.is_none() {
            unclassified_gt += 1;
            continue;
        }
        gt_classes.push(class_id(class, taxonomy, gt_path, i + 1)?);
        gt_events.push(event);
    }
    if unclassified_gt > 0 {
        tracing::warn!(
            "{}: {unclassified_gt} intervals without a class are left out",
            gt_path.display()
        );
    }
    let mut pred_classes = Vec::new();
    let mut pred_events = Vec::new();
    for (i, (event, class)) in events(pred).into_iter().enumerate() {
        pred_classes.push(class_id(class, taxonomy, pred_path, i + 1)?);
        pred_events.push(PredEvent {
            session: event.session,
            start: event.start,
            end: event.end,
            score: 1.0,
        });
    }
    let matches = match_one_to_one(&gt_events, &pred_events, MATCH_TIOU);
    anyhow::ensure!(
        !matches.is_empty(),
        "no prediction of {} matches a classified interval of {} at tIoU ≥ {MATCH_TIOU}",
        pred_path.display(),
        gt_path.display()
    );
    let matching = Matching {
        tiou: MATCH_TIOU,
        matched: matches.len(),
        unmatched_gt: gt_events.len() - matches.len(),
        unmatched_pred: pred_events.len() - matches.len(),
        unclassified_gt,
    };
    Ok(Paired {
        truth: matches.iter().map(|m| gt_classes[m.gt]).collect(),
        guess: matches.iter().map(|m| pred_classes[m.pred]).collect(),
        matching: Some(matching),
    })
}
