//! A model's proposals on the session clock: the segmenter's intervals (confidence,
//! identity embedding) and the captions a captioner adds to them.
//!
//! The table is generated, never typed: `narrated segment --store` replaces it whole, so
//! it lives beside the annotations, not inside them. The annotation editor reads it to
//! offer proposals; stage 3 reads it to caption them.

use super::{check_sorted, column};
use crate::schema::{META_MODEL, META_THRESHOLD, identity_item_field, predictions_schema};
use crate::{Error, Interval, Result, Timestamp};
use arrow_array::{
    Array, ArrayRef, Float32Array, Float64Array, Int64Array, ListArray, RecordBatch, StringArray,
    UInt32Array,
};
use arrow_buffer::OffsetBuffer;
use arrow_schema::Schema;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::Arc;

/// One proposed interval.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Prediction {
    /// Span on the session clock.
    pub interval: Interval,
    /// Confidence in `[0, 1]`.
    pub score: f64,
    /// Unit identity embedding (the same event seen from overlapping windows is close).
    pub identity: Vec<f32>,
    /// Index of the inference window whose query gave the score.
    pub window: u32,
    /// Proposals of adjacent windows fused into this one (1 when none were).
    pub fragments: u32,
    /// The caption, once a captioner has run.
    pub caption: Option<String>,
    /// The caption's taxonomy class, once mapped.
    pub class_key: Option<String>,
}

/// The predictions table: which model made the rows, at which threshold, and the rows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Predictions {
    /// The model run (its folder, as given to the command that wrote the table).
    pub model: String,
    /// The confidence threshold the rows passed (chosen on validation at training).
    pub threshold: f64,
    /// The rows, sorted by start.
    pub rows: Vec<Prediction>,
}

/// Converts predictions to a record batch (model and threshold as schema metadata).
pub fn to_batch(predictions: &Predictions, path: &Path) -> Result<RecordBatch> {
    let arrow_err = |source| Error::Arrow {
        path: path.to_owned(),
        source,
    };
    let rows = &predictions.rows;
    let starts: Vec<i64> = rows.iter().map(|r| r.interval.start.ns()).collect();
    check_sorted(&starts, "start_ns", false, path)?;
    let values = Float32Array::from_iter_values(rows.iter().flat_map(|r| r.identity.clone()));
    let offsets = OffsetBuffer::from_lengths(rows.iter().map(|r| r.identity.len()));
    let identity = ListArray::try_new(identity_item_field(), offsets, Arc::new(values), None)
        .map_err(arrow_err)?;
    let arrays: Vec<ArrayRef> = vec![
        Arc::new(Int64Array::from(starts)),
        Arc::new(Int64Array::from_iter_values(
            rows.iter().map(|r| r.interval.end.ns()),
        )),
        Arc::new(Float64Array::from_iter_values(rows.iter().map(|r| r.score))),
        Arc::new(identity),
        Arc::new(UInt32Array::from_iter_values(rows.iter().map(|r| r.window))),
        Arc::new(UInt32Array::from_iter_values(
            rows.iter().map(|r| r.fragments),
        )),
        Arc::new(
            rows.iter()
                .map(|r| r.caption.as_deref())
                .collect::<StringArray>(),
        ),
        Arc::new(
            rows.iter()
                .map(|r| r.class_key.as_deref())
                .collect::<StringArray>(),
        ),
    ];
    let base = predictions_schema();
    let mut metadata = base.metadata().clone();
    metadata.insert(META_MODEL.to_owned(), predictions.model.clone());
    metadata.insert(META_THRESHOLD.to_owned(), predictions.threshold.to_string());
    let schema = Schema::new_with_metadata(base.fields().clone(), metadata);
    RecordBatch::try_new(Arc::new(schema), arrays).map_err(arrow_err)
}

/// Reads predictions from a record batch.
pub fn from_batch(batch: &RecordBatch, path: &Path) -> Result<Predictions> {
    let start = column::<Int64Array>(batch, "start_ns", path)?;
    let end = column::<Int64Array>(batch, "end_ns", path)?;
    let score = column::<Float64Array>(batch, "score", path)?;
    let identity = column::<ListArray>(batch, "identity", path)?;
    let window = column::<UInt32Array>(batch, "window", path)?;
    let fragments = column::<UInt32Array>(batch, "fragments", path)?;
    let caption = column::<StringArray>(batch, "caption", path)?;
    let class_key = column::<StringArray>(batch, "class_key", path)?;
    let values = identity
        .values()
        .as_any()
        .downcast_ref::<Float32Array>()
        .ok_or_else(|| Error::Schema {
            path: path.to_owned(),
            detail: "column `identity` does not hold f32 lists".to_owned(),
        })?;
    let offsets = identity.value_offsets();
    let schema = batch.schema();
    let meta = |key: &str| {
        schema
            .metadata()
            .get(key)
            .cloned()
            .ok_or_else(|| Error::Schema {
                path: path.to_owned(),
                detail: format!("metadata `{key}` is missing"),
            })
    };
    let threshold_text = meta(META_THRESHOLD)?;
    let threshold = threshold_text.parse::<f64>().map_err(|_| {
        Error::invalid(
            path,
            META_THRESHOLD,
            format!("`{threshold_text}` is not a number"),
        )
    })?;
    let rows = (0..batch.num_rows())
        .map(|i| {
            let (a, b) = (offsets[i].unsigned_abs(), offsets[i + 1].unsigned_abs());
            Prediction {
                interval: Interval::new(
                    Timestamp::from_ns(start.value(i)),
                    Timestamp::from_ns(end.value(i)),
                ),
                score: score.value(i),
                identity: values.values()[a as usize..b as usize].to_vec(),
                window: window.value(i),
                fragments: fragments.value(i),
                caption: caption.is_valid(i).then(|| caption.value(i).to_owned()),
                class_key: class_key.is_valid(i).then(|| class_key.value(i).to_owned()),
            }
        })
        .collect();
    Ok(Predictions {
        model: meta(META_MODEL)?,
        threshold,
        rows,
    })
}
