//! Weak labels: automatic, confidence-weighted interval labels, one tier per source.

use super::column;
use crate::schema::weak_labels_schema;
use crate::{Error, Interval, Result, Timestamp};
use arrow_array::{Array, ArrayRef, Float32Array, Int64Array, RecordBatch, StringArray};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::Arc;

/// One weak label.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WeakLabel {
    /// The tier: `transcript`, `imu.posture`, `imu.locomotion`, `video.motion`, `external:<name>`...
    pub source: String,
    /// Span on the session clock.
    pub interval: Interval,
    /// The label text (a class key, a posture name or a caption).
    pub label: String,
    /// Taxonomy class key, where the label maps to one.
    pub class_key: Option<String>,
    /// Confidence in `[0, 1]`.
    pub confidence: f32,
}

/// Converts weak labels to a record batch.
pub fn to_batch(rows: &[WeakLabel], path: &Path) -> Result<RecordBatch> {
    let arrays: Vec<ArrayRef> = vec![
        Arc::new(StringArray::from_iter_values(
            rows.iter().map(|r| r.source.as_str()),
        )),
        Arc::new(Int64Array::from_iter_values(
            rows.iter().map(|r| r.interval.start.ns()),
        )),
        Arc::new(Int64Array::from_iter_values(
            rows.iter().map(|r| r.interval.end.ns()),
        )),
        Arc::new(StringArray::from_iter_values(
            rows.iter().map(|r| r.label.as_str()),
        )),
        Arc::new(
            rows.iter()
                .map(|r| r.class_key.as_deref())
                .collect::<StringArray>(),
        ),
        Arc::new(Float32Array::from_iter_values(
            rows.iter().map(|r| r.confidence),
        )),
    ];
    RecordBatch::try_new(Arc::new(weak_labels_schema()), arrays).map_err(|source| Error::Arrow {
        path: path.to_owned(),
        source,
    })
}

/// Reads weak labels from a record batch.
pub fn from_batch(batch: &RecordBatch, path: &Path) -> Result<Vec<WeakLabel>> {
    let source = column::<StringArray>(batch, "source", path)?;
    let start = column::<Int64Array>(batch, "start_ns", path)?;
    let end = column::<Int64Array>(batch, "end_ns", path)?;
    let label = column::<StringArray>(batch, "label", path)?;
    let class_key = column::<StringArray>(batch, "class_key", path)?;
    let confidence = column::<Float32Array>(batch, "confidence", path)?;
    Ok((0..batch.num_rows())
        .map(|i| WeakLabel {
            source: source.value(i).to_owned(),
            interval: Interval::new(
                Timestamp::from_ns(start.value(i)),
                Timestamp::from_ns(end.value(i)),
            ),
            label: label.value(i).to_owned(),
            class_key: class_key.is_valid(i).then(|| class_key.value(i).to_owned()),
            confidence: confidence.value(i),
        })
        .collect())
}
