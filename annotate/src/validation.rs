//! Validation of annotated intervals: what must be fixed before a session is exported
//! (errors) and what an expert should look at (warnings).

use narrated_dataset::{AnnotatedInterval, Interval, NarrationSource, ReviewState, Taxonomy};
use serde::Serialize;

/// How serious an issue is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Severity {
    /// Blocks export (unless explicitly allowed).
    Error,
    /// Worth a look; never blocks.
    Warning,
}

/// What is wrong.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum IssueKind {
    /// Another interval with the same id exists.
    DuplicateId,
    /// `end <= start`.
    NonPositiveLength,
    /// The interval extends outside the recording.
    OutsideRecording,
    /// No narration at all, or only empty texts.
    NoNarration,
    /// No class assigned.
    NoClass,
    /// A class key the taxonomy does not define.
    UnknownClass {
        /// The key found.
        key: String,
    },
    /// Mapped to the fallback class (`other`) and not yet reviewed.
    OtherToReview,
    /// A narration is still a model's caption (taken from its proposals) and the
    /// interval is not yet reviewed: an expert confirms or rewrites it.
    ModelToReview,
    /// Overlaps another interval (allowed: activities can co-occur; worth a look).
    Overlap {
        /// The other interval's id.
        with: u64,
    },
}

/// One finding, pointing at an interval.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Issue {
    /// The interval's id.
    pub interval_id: u64,
    /// Error or warning.
    pub severity: Severity,
    /// What is wrong.
    #[serde(flatten)]
    pub kind: IssueKind,
    /// A sentence for people.
    pub message: String,
}

/// Checks every interval against the taxonomy and the recording's extent. Issues are
/// ordered by interval start, then by severity.
#[must_use]
pub fn validate(
    intervals: &[AnnotatedInterval],
    taxonomy: &Taxonomy,
    recording: Interval,
) -> Vec<Issue> {
    let mut order: Vec<&AnnotatedInterval> = intervals.iter().collect();
    order.sort_by_key(|iv| (iv.interval.start, iv.interval.end, iv.id));
    let mut issues = Vec::new();
    let mut seen = std::collections::HashSet::new();
    let mut push = |iv: &AnnotatedInterval, severity, kind, message: String| {
        issues.push(Issue {
            interval_id: iv.id,
            severity,
            kind,
            message,
        });
    };
    for (i, iv) in order.iter().enumerate() {
        let span = iv.interval;
        if !seen.insert(iv.id) {
            push(
                iv,
                Severity::Error,
                IssueKind::DuplicateId,
                format!("id {} is used by more than one interval", iv.id),
            );
        }
        if !span.is_proper() {
            push(
                iv,
                Severity::Error,
                IssueKind::NonPositiveLength,
                format!("{} – {} has no positive length", span.start, span.end),
            );
        }
        if span.start < recording.start || span.end > recording.end {
            push(
                iv,
                Severity::Error,
                IssueKind::OutsideRecording,
                format!(
                    "{} – {} lies outside the recording {} – {}",
                    span.start, span.end, recording.start, recording.end
                ),
            );
        }
        if iv.narrations.iter().all(|n| n.text.trim().is_empty()) {
            push(
                iv,
                Severity::Error,
                IssueKind::NoNarration,
                "no narration".to_owned(),
            );
        }
        if iv.review != ReviewState::Reviewed
            && iv
                .narrations
                .iter()
                .any(|n| n.source == NarrationSource::Model)
        {
            push(
                iv,
                Severity::Warning,
                IssueKind::ModelToReview,
                "a model's caption: confirm it (edit, Enter) or rewrite it".to_owned(),
            );
        }
        if let Some((severity, kind, message)) = class_issue(iv, taxonomy) {
            push(iv, severity, kind, message);
        }
        for other in order.iter().skip(i + 1) {
            if other.interval.start >= span.end {
                break;
            }
            if span.overlap(&other.interval).ns() > 0 {
                push(
                    iv,
                    Severity::Warning,
                    IssueKind::Overlap { with: other.id },
                    format!(
                        "overlaps interval {} by {}",
                        other.id,
                        span.overlap(&other.interval)
                    ),
                );
            }
        }
    }
    issues
}

/// What is wrong with an interval's class, if anything: none, one the taxonomy lacks, or
/// the fallback class not yet reviewed.
fn class_issue(
    iv: &AnnotatedInterval,
    taxonomy: &Taxonomy,
) -> Option<(Severity, IssueKind, String)> {
    match &iv.class_key {
        None => Some((Severity::Error, IssueKind::NoClass, "no class".to_owned())),
        Some(key) if taxonomy.id_of(key).is_none() => Some((
            Severity::Error,
            IssueKind::UnknownClass { key: key.clone() },
            format!("class `{key}` is not in taxonomy {}", taxonomy.version()),
        )),
        Some(key) if *key == taxonomy.fallback().key && iv.review != ReviewState::Reviewed => {
            Some((
                Severity::Warning,
                IssueKind::OtherToReview,
                format!("mapped to `{key}`: review the narration or choose a class"),
            ))
        }
        Some(_) => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use narrated_dataset::Narration;

    fn iv(id: u64, a: f64, b: f64, class: Option<&str>) -> AnnotatedInterval {
        AnnotatedInterval {
            id,
            interval: Interval::from_secs(a, b),
            narrations: vec![Narration::expert("walking", "ann")],
            root: None,
            class_key: class.map(str::to_owned),
            class_override: false,
            review: ReviewState::None,
            note: None,
        }
    }

    #[test]
    fn every_rule_fires_once_where_it_should() {
        let t = Taxonomy::default_v1();
        let rec = Interval::from_secs(0.0, 100.0);
        let mut reviewed_other = iv(6, 60.0, 61.0, Some("other"));
        reviewed_other.review = ReviewState::Reviewed;
        let mut silent = iv(7, 70.0, 71.0, Some("walk"));
        silent.narrations[0].text = "  ".into();
        let mut drafted = iv(9, 85.0, 86.0, Some("walk"));
        drafted.narrations[0].source = NarrationSource::Model;
        let mut confirmed = drafted.clone();
        confirmed.id = 10;
        confirmed.interval = Interval::from_secs(87.0, 88.0);
        confirmed.review = ReviewState::Reviewed;
        let items = vec![
            iv(1, 0.0, 10.0, Some("walk")),
            iv(2, 5.0, 12.0, Some("gesture")),
            iv(3, 20.0, 20.0, Some("walk")),
            iv(4, 30.0, 31.0, Some("dance")),
            iv(5, 40.0, 41.0, Some("other")),
            reviewed_other,
            silent,
            iv(8, 95.0, 101.0, None),
            iv(8, 80.0, 81.0, Some("walk")),
            drafted,
            confirmed,
        ];
        let issues = validate(&items, &t, rec);
        let kinds: Vec<(u64, &IssueKind)> =
            issues.iter().map(|i| (i.interval_id, &i.kind)).collect();
        assert_eq!(
            kinds,
            vec![
                (1, &IssueKind::Overlap { with: 2 }),
                (3, &IssueKind::NonPositiveLength),
                (
                    4,
                    &IssueKind::UnknownClass {
                        key: "dance".into()
                    }
                ),
                (5, &IssueKind::OtherToReview),
                (7, &IssueKind::NoNarration),
                (9, &IssueKind::ModelToReview),
                (8, &IssueKind::DuplicateId),
                (8, &IssueKind::OutsideRecording),
                (8, &IssueKind::NoClass),
            ]
        );
        assert_eq!(
            issues
                .iter()
                .filter(|i| i.severity == Severity::Warning)
                .count(),
            3
        );
        assert!(
            issues[0].message.contains("5.000 s"),
            "{}",
            issues[0].message
        );
    }
}
