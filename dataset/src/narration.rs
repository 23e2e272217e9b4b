//! Intervals and their natural-language narrations.

use crate::Interval;
use serde::{Deserialize, Serialize};

crate::coded_enum! {
    /// Who produced a narration.
    #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
    #[serde(rename_all = "snake_case")]
    pub enum NarrationSource: "narration source" {
        /// An expert annotator (the reference labels).
        Expert = "expert",
        /// The participant's own spoken self-narration (transcribed).
        Participant = "participant",
        /// An automatic weak label (rules, embeddings, an external captioner).
        Weak = "weak",
        /// A model prediction.
        Model = "model",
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

crate::coded_enum! {
    /// Review state of an interval.
    #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
    #[serde(rename_all = "snake_case")]
    pub enum ReviewState: "review state" {
        /// Nobody asked for a review.
        #[default]
        None = "none",
        /// Needs a second look (e.g. mapped to `other`, or flagged by an annotator).
        Flagged = "flagged",
        /// Reviewed and accepted.
        Reviewed = "reviewed",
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
