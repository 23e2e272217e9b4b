//! Intervals and their natural-language narrations.

use crate::{Error, Interval};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Who produced a narration.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NarrationSource {
    /// An expert annotator (the reference labels).
    Expert,
    /// The participant's own spoken self-narration (transcribed).
    Participant,
    /// An automatic weak label (rules, embeddings, an external captioner).
    Weak,
    /// A model prediction.
    Model,
}

impl NarrationSource {
    /// All sources, in canonical order.
    pub const ALL: [NarrationSource; 4] =
        [Self::Expert, Self::Participant, Self::Weak, Self::Model];

    /// Stable code used in files.
    #[must_use]
    pub const fn code(self) -> &'static str {
        match self {
            Self::Expert => "expert",
            Self::Participant => "participant",
            Self::Weak => "weak",
            Self::Model => "model",
        }
    }
}

impl fmt::Display for NarrationSource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.code())
    }
}

impl FromStr for NarrationSource {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self, Error> {
        Self::ALL
            .into_iter()
            .find(|v| v.code() == s)
            .ok_or_else(|| Error::UnknownName {
                kind: "narration source",
                value: s.to_owned(),
                expected: Self::ALL.map(Self::code).join(", "),
            })
    }
}

/// One natural-language description of an interval.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Narration {
    /// The text, as written or spoken.
    pub text: String,
    /// Who produced it.
    pub source: NarrationSource,
    /// Annotator name, model id or weak-label source, where known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub author: Option<String>,
    /// Confidence in `[0, 1]` for automatic sources.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub confidence: Option<f32>,
}

impl Narration {
    /// An expert narration by `author`.
    #[must_use]
    pub fn expert(text: impl Into<String>, author: impl Into<String>) -> Self {
        Self {
            text: text.into(),
            source: NarrationSource::Expert,
            author: Some(author.into()),
            confidence: None,
        }
    }
}

/// Review state of an interval.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReviewState {
    /// Nobody asked for a review.
    #[default]
    None,
    /// Needs a second look (e.g. mapped to `other`, or flagged by an annotator).
    Flagged,
    /// Reviewed and accepted.
    Reviewed,
}

impl ReviewState {
    /// All states, in canonical order.
    pub const ALL: [ReviewState; 3] = [Self::None, Self::Flagged, Self::Reviewed];

    /// Stable code used in files.
    #[must_use]
    pub const fn code(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Flagged => "flagged",
            Self::Reviewed => "reviewed",
        }
    }
}

impl FromStr for ReviewState {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self, Error> {
        Self::ALL
            .into_iter()
            .find(|v| v.code() == s)
            .ok_or_else(|| Error::UnknownName {
                kind: "review state",
                value: s.to_owned(),
                expected: Self::ALL.map(Self::code).join(", "),
            })
    }
}

/// An annotated time interval: one event with one or more narrations (paraphrases,
/// different granularity) and its place in the closed-set taxonomy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AnnotatedInterval {
    /// Id, unique within the session and stable across edits.
    pub id: u64,
    /// The span on the session clock.
    pub interval: Interval,
    /// Narrations, first one is the primary.
    pub narrations: Vec<Narration>,
    /// Action root (head verb lemma), e.g. `pick`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub root: Option<String>,
    /// Taxonomy class key, e.g. `pick`; `None` while unmapped.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub class_key: Option<String>,
    /// Whether an expert set the class by hand (mapping changes then leave it alone).
    #[serde(default)]
    pub class_override: bool,
    /// Review state.
    #[serde(default)]
    pub review: ReviewState,
    /// Free-text note.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}
