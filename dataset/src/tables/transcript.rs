//! Transcript segments and words on the session clock.

use super::{check_sorted, column};
use crate::schema::transcript_schema;
use crate::{Error, Interval, Result, Timestamp};
use arrow_array::{
    Array, ArrayRef, Float32Array, Int64Array, RecordBatch, StringArray, UInt32Array,
};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::Arc;

/// Whether a transcript row is a whole segment or one word of it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TranscriptKind {
    /// A decoded segment (a phrase or sentence).
    Segment,
    /// One word of a segment, with its own timestamps.
    Word,
}

impl TranscriptKind {
    const fn code(self) -> &'static str {
        match self {
            Self::Segment => "segment",
            Self::Word => "word",
        }
    }
}

/// One transcript row.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TranscriptEntry {
    /// Segment or word.
    pub kind: TranscriptKind,
    /// Index of the segment (a word's parent segment).
    pub segment: u32,
    /// Span on the session clock.
    pub interval: Interval,
    /// The text.
    pub text: String,
    /// Mean token probability in `[0, 1]`.
    pub confidence: f32,
    /// Probability that the segment holds no speech (segments only).
    pub no_speech_prob: Option<f32>,
}

/// Converts transcript rows (sorted by start) to a record batch.
pub fn to_batch(rows: &[TranscriptEntry], path: &Path) -> Result<RecordBatch> {
    let arrays: Vec<ArrayRef> = vec![
        Arc::new(StringArray::from_iter_values(
            rows.iter().map(|r| r.kind.code()),
        )),
        Arc::new(UInt32Array::from_iter_values(
            rows.iter().map(|r| r.segment),
        )),
        Arc::new(Int64Array::from_iter_values(
            rows.iter().map(|r| r.interval.start.ns()),
        )),
        Arc::new(Int64Array::from_iter_values(
            rows.iter().map(|r| r.interval.end.ns()),
        )),
        Arc::new(StringArray::from_iter_values(
            rows.iter().map(|r| r.text.as_str()),
        )),
        Arc::new(Float32Array::from_iter_values(
            rows.iter().map(|r| r.confidence),
        )),
        Arc::new(
            rows.iter()
                .map(|r| r.no_speech_prob)
                .collect::<Float32Array>(),
        ),
    ];
    RecordBatch::try_new(Arc::new(transcript_schema()), arrays).map_err(|source| Error::Arrow {
        path: path.to_owned(),
        source,
    })
}

/// Reads transcript rows from a record batch.
pub fn from_batch(batch: &RecordBatch, path: &Path) -> Result<Vec<TranscriptEntry>> {
    let kind = column::<StringArray>(batch, "kind", path)?;
    let segment = column::<UInt32Array>(batch, "segment", path)?;
    let start = column::<Int64Array>(batch, "start_ns", path)?;
    let end = column::<Int64Array>(batch, "end_ns", path)?;
    let text = column::<StringArray>(batch, "text", path)?;
    let confidence = column::<Float32Array>(batch, "confidence", path)?;
    let no_speech = column::<Float32Array>(batch, "no_speech_prob", path)?;
    check_sorted(start.values(), "start_ns", false, path)?;
    (0..batch.num_rows())
        .map(|i| {
            let kind = match kind.value(i) {
                "segment" => TranscriptKind::Segment,
                "word" => TranscriptKind::Word,
                other => {
                    return Err(Error::invalid(
                        path,
                        format!("kind[{i}]"),
                        format!("`{other}` is not segment or word"),
                    ));
                }
            };
            Ok(TranscriptEntry {
                kind,
                segment: segment.value(i),
                interval: Interval::new(
                    Timestamp::from_ns(start.value(i)),
                    Timestamp::from_ns(end.value(i)),
                ),
                text: text.value(i).to_owned(),
                confidence: confidence.value(i),
                no_speech_prob: no_speech.is_valid(i).then(|| no_speech.value(i)),
            })
        })
        .collect()
}
