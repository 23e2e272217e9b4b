//! The taxonomy as released tables: `taxonomy` (id, key, description, instance count in
//! this release) and `synonyms` (verb lemma or phrasal verb → class key).

use super::input::arrow_err;
use crate::Result;
use arrow_array::{Array, RecordBatch, StringArray, UInt16Array, UInt64Array};
use arrow_schema::{DataType, Field, Schema};
use narrated_dataset::Taxonomy;
use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

fn meta(table: &str, taxonomy: &Taxonomy) -> HashMap<String, String> {
    narrated_dataset::schema::table_metadata(table, taxonomy.version())
}

/// The `taxonomy` and `synonyms` tables; instances are counted over `intervals` (the
/// released rows), by `class_key`.
pub(crate) fn tables(
    taxonomy: &Taxonomy,
    intervals: Option<&RecordBatch>,
) -> Result<[(&'static str, RecordBatch); 2]> {
    let mut counts: HashMap<&str, u64> = HashMap::new();
    let keys = intervals
        .and_then(|b| b.column_by_name("class_key"))
        .and_then(|c| c.as_any().downcast_ref::<StringArray>());
    for k in keys.into_iter().flat_map(|k| k.iter().flatten()) {
        *counts.entry(k).or_default() += 1;
    }
    let classes = taxonomy.classes();
    let schema = Schema::new_with_metadata(
        vec![
            Field::new("id", DataType::UInt16, false),
            Field::new("key", DataType::Utf8, false),
            Field::new("description", DataType::Utf8, false),
            Field::new("instances", DataType::UInt64, false),
        ],
        meta("taxonomy", taxonomy),
    );
    let classes_batch = RecordBatch::try_new(
        Arc::new(schema),
        vec![
            Arc::new(UInt16Array::from_iter_values(classes.iter().map(|c| c.id))),
            Arc::new(StringArray::from_iter_values(
                classes.iter().map(|c| c.key.as_str()),
            )),
            Arc::new(StringArray::from_iter_values(
                classes.iter().map(|c| c.description.as_str()),
            )),
            Arc::new(UInt64Array::from_iter_values(
                classes
                    .iter()
                    .map(|c| counts.get(c.key.as_str()).copied().unwrap_or(0)),
            )),
        ],
    )
    .map_err(arrow_err(Path::new("taxonomy")))?;
    let synonyms = taxonomy.synonyms();
    let schema = Schema::new_with_metadata(
        vec![
            Field::new("lemma", DataType::Utf8, false),
            Field::new("class_key", DataType::Utf8, false),
        ],
        meta("synonyms", taxonomy),
    );
    let synonyms_batch = RecordBatch::try_new(
        Arc::new(schema),
        vec![
            Arc::new(StringArray::from_iter_values(
                synonyms.keys().map(String::as_str),
            )),
            Arc::new(StringArray::from_iter_values(
                synonyms.values().map(String::as_str),
            )),
        ],
    )
    .map_err(arrow_err(Path::new("synonyms")))?;
    Ok([("taxonomy", classes_batch), ("synonyms", synonyms_batch)])
}
