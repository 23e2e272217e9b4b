//! Annotated intervals with their narrations (a list of structs per row).

use super::column;
use crate::schema::{intervals_schema, narration_fields, narration_item_field};
use crate::{AnnotatedInterval, Error, Interval, Narration, Result, Timestamp};
use arrow_array::{
    Array, ArrayRef, BooleanArray, Float32Array, Int64Array, ListArray, RecordBatch, StringArray,
    StructArray, UInt64Array,
};
use arrow_buffer::OffsetBuffer;
use std::path::Path;
use std::sync::Arc;

/// Converts intervals to a record batch; `taxonomy_version` is recorded as metadata.
pub fn to_batch(
    rows: &[AnnotatedInterval],
    taxonomy_version: Option<&str>,
    path: &Path,
) -> Result<RecordBatch> {
    let arrow_err = |source| Error::Arrow {
        path: path.to_owned(),
        source,
    };
    let narrations: Vec<&Narration> = rows.iter().flat_map(|r| &r.narrations).collect();
    let items = StructArray::try_new(
        narration_fields(),
        vec![
            Arc::new(StringArray::from_iter_values(
                narrations.iter().map(|n| n.text.as_str()),
            )),
            Arc::new(StringArray::from_iter_values(
                narrations.iter().map(|n| n.source.code()),
            )),
            Arc::new(
                narrations
                    .iter()
                    .map(|n| n.author.as_deref())
                    .collect::<StringArray>(),
            ),
            Arc::new(
                narrations
                    .iter()
                    .map(|n| n.confidence)
                    .collect::<Float32Array>(),
            ),
        ],
        None,
    )
    .map_err(arrow_err)?;
    let offsets = OffsetBuffer::from_lengths(rows.iter().map(|r| r.narrations.len()));
    let list = ListArray::try_new(narration_item_field(), offsets, Arc::new(items), None)
        .map_err(arrow_err)?;
    let arrays: Vec<ArrayRef> = vec![
        Arc::new(UInt64Array::from_iter_values(rows.iter().map(|r| r.id))),
        Arc::new(Int64Array::from_iter_values(
            rows.iter().map(|r| r.interval.start.ns()),
        )),
        Arc::new(Int64Array::from_iter_values(
            rows.iter().map(|r| r.interval.end.ns()),
        )),
        Arc::new(list),
        Arc::new(
            rows.iter()
                .map(|r| r.root.as_deref())
                .collect::<StringArray>(),
        ),
        Arc::new(
            rows.iter()
                .map(|r| r.class_key.as_deref())
                .collect::<StringArray>(),
        ),
        Arc::new(
            rows.iter()
                .map(|r| Some(r.class_override))
                .collect::<BooleanArray>(),
        ),
        Arc::new(StringArray::from_iter_values(
            rows.iter().map(|r| r.review.code()),
        )),
        Arc::new(
            rows.iter()
                .map(|r| r.note.as_deref())
                .collect::<StringArray>(),
        ),
    ];
    RecordBatch::try_new(Arc::new(intervals_schema(taxonomy_version)), arrays).map_err(arrow_err)
}

/// Reads intervals from a record batch.
pub fn from_batch(batch: &RecordBatch, path: &Path) -> Result<Vec<AnnotatedInterval>> {
    let id = column::<UInt64Array>(batch, "id", path)?;
    let start = column::<Int64Array>(batch, "start_ns", path)?;
    let end = column::<Int64Array>(batch, "end_ns", path)?;
    let list = column::<ListArray>(batch, "narrations", path)?;
    let root = column::<StringArray>(batch, "root", path)?;
    let class_key = column::<StringArray>(batch, "class_key", path)?;
    let class_override = column::<BooleanArray>(batch, "class_override", path)?;
    let review = column::<StringArray>(batch, "review", path)?;
    let note = column::<StringArray>(batch, "note", path)?;
    let items = list
        .values()
        .as_any()
        .downcast_ref::<StructArray>()
        .ok_or_else(|| Error::Schema {
            path: path.to_owned(),
            detail: "column `narrations` does not hold structs".to_owned(),
        })?;
    let field = |name: &str| {
        items.column_by_name(name).ok_or_else(|| Error::Schema {
            path: path.to_owned(),
            detail: format!("narrations lack field `{name}`"),
        })
    };
    let downcast_err = |name: &str| Error::Schema {
        path: path.to_owned(),
        detail: format!("narration field `{name}` has the wrong type"),
    };
    let text = field("text")?
        .as_any()
        .downcast_ref::<StringArray>()
        .ok_or_else(|| downcast_err("text"))?;
    let source = field("source")?
        .as_any()
        .downcast_ref::<StringArray>()
        .ok_or_else(|| downcast_err("source"))?;
    let author = field("author")?
        .as_any()
        .downcast_ref::<StringArray>()
        .ok_or_else(|| downcast_err("author"))?;
    let confidence = field("confidence")?
        .as_any()
        .downcast_ref::<Float32Array>()
        .ok_or_else(|| downcast_err("confidence"))?;
    let opt = |a: &StringArray, i: usize| a.is_valid(i).then(|| a.value(i).to_owned());
    let offsets = list.value_offsets();
    let mut out = Vec::with_capacity(batch.num_rows());
    for i in 0..batch.num_rows() {
        let mut narrations = Vec::new();
        for j in offsets[i] as usize..offsets[i + 1] as usize {
            narrations.push(Narration {
                text: text.value(j).to_owned(),
                source: source.value(j).parse().map_err(|e: Error| {
                    Error::invalid(
                        path,
                        format!("narrations[{i}][{}].source", j - offsets[i] as usize),
                        e.to_string(),
                    )
                })?,
                author: opt(author, j),
                confidence: confidence.is_valid(j).then(|| confidence.value(j)),
            });
        }
        out.push(AnnotatedInterval {
            id: id.value(i),
            interval: Interval::new(
                Timestamp::from_ns(start.value(i)),
                Timestamp::from_ns(end.value(i)),
            ),
            narrations,
            root: opt(root, i),
            class_key: opt(class_key, i),
            class_override: class_override.value(i),
            review: review
                .value(i)
                .parse()
                .map_err(|e: Error| Error::invalid(path, format!("review[{i}]"), e.to_string()))?,
            note: opt(note, i),
        });
    }
    Ok(out)
}
