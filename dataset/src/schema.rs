//! Arrow schemas of every table in a session store, with units and versions as metadata.
//!
//! Each schema carries `narrated.table` (which table) and `narrated.schema_version`;
//! each physical column carries a `unit` field metadata entry. Readers compare field
//! names, types and nullability exactly, so a file from another format version is
//! refused rather than misread.

use crate::{BodyPosition, ChannelGroup, Sensor};
use arrow_schema::{DataType, Field, Fields, Schema};
use std::collections::HashMap;
use std::sync::Arc;

/// Schema metadata key: which table a file holds.
pub const META_TABLE: &str = "narrated.table";
/// Schema metadata key: the table's schema version.
pub const META_SCHEMA_VERSION: &str = "narrated.schema_version";
/// Schema metadata key: the taxonomy version the class keys refer to.
pub const META_TAXONOMY_VERSION: &str = "narrated.taxonomy_version";
/// Schema metadata key: the grid rate of the IMU table in Hz.
pub const META_SAMPLE_RATE: &str = "narrated.sample_rate_hz";
/// Field metadata key: the column's unit.
pub const META_UNIT: &str = "unit";
/// Field metadata key: the coordinate frame of a vector column.
pub const META_FRAME: &str = "frame";
/// Current schema version of every table.
pub const SCHEMA_VERSION: &str = "1";

/// The metadata of a shard or release table: its name, the schema version, the taxonomy
/// version its class keys refer to.
#[must_use]
pub fn table_metadata(table: &str, taxonomy_version: &str) -> HashMap<String, String> {
    HashMap::from([
        (META_TABLE.to_owned(), table.to_owned()),
        (META_SCHEMA_VERSION.to_owned(), SCHEMA_VERSION.to_owned()),
        (
            META_TAXONOMY_VERSION.to_owned(),
            taxonomy_version.to_owned(),
        ),
    ])
}

fn with_meta(field: Field, pairs: &[(&str, &str)]) -> Field {
    let meta: HashMap<String, String> = pairs
        .iter()
        .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
        .collect();
    field.with_metadata(meta)
}

fn time_field(name: &str) -> Field {
    with_meta(
        Field::new(name, DataType::Int64, false),
        &[(META_UNIT, "ns")],
    )
}

fn table_schema(table: &str, fields: Vec<Field>, extra: &[(&str, &str)]) -> Schema {
    let mut meta = HashMap::from([
        (META_TABLE.to_owned(), table.to_owned()),
        (META_SCHEMA_VERSION.to_owned(), SCHEMA_VERSION.to_owned()),
    ]);
    meta.extend(
        extra
            .iter()
            .map(|(k, v)| ((*k).to_owned(), (*v).to_owned())),
    );
    Schema::new_with_metadata(fields, meta)
}

/// Column name of one axis of one channel group at one position, e.g. `wrist_r.acc_x`.
#[must_use]
pub fn imu_column(position: BodyPosition, group: ChannelGroup, axis: crate::Axis) -> String {
    format!("{}.{}_{}", position.code(), group.code(), axis.code())
}

/// Column name of a position's availability mask, e.g. `wrist_r.valid`.
#[must_use]
pub fn imu_valid_column(position: BodyPosition) -> String {
    format!("{}.valid", position.code())
}

/// The synchronized IMU grid (`imu.arrow`): `t_ns`, then per sensor (canonical position
/// order) its channel columns (f32, null where masked) and a `valid` mask column.
///
/// Wide, one row per grid instant: a 20 s training window is one contiguous row slice.
#[must_use]
pub fn imu_schema(sensors: &[Sensor], sample_rate_hz: f64) -> Schema {
    let mut sorted: Vec<&Sensor> = sensors.iter().collect();
    sorted.sort_by_key(|s| s.position);
    let mut fields = vec![time_field("t_ns")];
    for sensor in sorted {
        for group in ChannelGroup::ALL.into_iter().filter(|g| sensor.has(*g)) {
            for axis in group.axes() {
                fields.push(with_meta(
                    Field::new(
                        imu_column(sensor.position, group, *axis),
                        DataType::Float32,
                        true,
                    ),
                    &[(META_UNIT, group.unit()), (META_FRAME, group.frame())],
                ));
            }
        }
        fields.push(Field::new(
            imu_valid_column(sensor.position),
            DataType::Boolean,
            false,
        ));
    }
    table_schema(
        "imu",
        fields,
        &[(META_SAMPLE_RATE, &sample_rate_hz.to_string())],
    )
}

/// The struct of one narration inside the intervals table.
#[must_use]
pub fn narration_fields() -> Fields {
    Fields::from(vec![
        Field::new("text", DataType::Utf8, false),
        Field::new("source", DataType::Utf8, false),
        Field::new("author", DataType::Utf8, true),
        Field::new("confidence", DataType::Float32, true),
    ])
}

/// The list item field of the `narrations` column.
#[must_use]
pub fn narration_item_field() -> Arc<Field> {
    Arc::new(Field::new(
        "item",
        DataType::Struct(narration_fields()),
        false,
    ))
}

/// Annotated intervals (`annotations/intervals.arrow`), one row per interval.
#[must_use]
pub fn intervals_schema(taxonomy_version: Option<&str>) -> Schema {
    let fields = vec![
        Field::new("id", DataType::UInt64, false),
        time_field("start_ns"),
        time_field("end_ns"),
        Field::new("narrations", DataType::List(narration_item_field()), false),
        Field::new("root", DataType::Utf8, true),
        Field::new("class_key", DataType::Utf8, true),
        Field::new("class_override", DataType::Boolean, false),
        Field::new("review", DataType::Utf8, false),
        Field::new("note", DataType::Utf8, true),
    ];
    let extra: Vec<(&str, &str)> = taxonomy_version
        .map(|v| vec![(META_TAXONOMY_VERSION, v)])
        .unwrap_or_default();
    table_schema("intervals", fields, &extra)
}

/// Transcript segments and words (`transcript.arrow`), in time order.
#[must_use]
pub fn transcript_schema() -> Schema {
    table_schema(
        "transcript",
        vec![
            Field::new("kind", DataType::Utf8, false),
            Field::new("segment", DataType::UInt32, false),
            time_field("start_ns"),
            time_field("end_ns"),
            Field::new("text", DataType::Utf8, false),
            Field::new("confidence", DataType::Float32, false),
            Field::new("no_speech_prob", DataType::Float32, true),
        ],
        &[],
    )
}

/// Weak labels (`weak_labels.arrow`), one tier per `source`.
#[must_use]
pub fn weak_labels_schema() -> Schema {
    table_schema(
        "weak_labels",
        vec![
            Field::new("source", DataType::Utf8, false),
            time_field("start_ns"),
            time_field("end_ns"),
            Field::new("label", DataType::Utf8, false),
            Field::new("class_key", DataType::Utf8, true),
            Field::new("confidence", DataType::Float32, false),
        ],
        &[],
    )
}

/// Schema metadata key of the predictions table: the model run that produced them.
pub const META_MODEL: &str = "narrated.model";
/// Schema metadata key of the predictions table: the confidence threshold applied.
pub const META_THRESHOLD: &str = "narrated.threshold";

/// The list item field of the predictions' `identity` column.
#[must_use]
pub fn identity_item_field() -> Arc<Field> {
    Arc::new(Field::new("item", DataType::Float32, false))
}

/// A model's proposals (`predictions.arrow`), one row per interval, sorted by start: the
/// segmenter's confidence and identity embedding, and — once a captioner has run — the
/// caption and its taxonomy class. The model and threshold are schema metadata.
#[must_use]
pub fn predictions_schema() -> Schema {
    table_schema(
        "predictions",
        vec![
            time_field("start_ns"),
            time_field("end_ns"),
            Field::new("score", DataType::Float64, false),
            Field::new("identity", DataType::List(identity_item_field()), false),
            Field::new("window", DataType::UInt32, false),
            Field::new("fragments", DataType::UInt32, false),
            Field::new("caption", DataType::Utf8, true),
            Field::new("class_key", DataType::Utf8, true),
        ],
        &[],
    )
}

/// Describes how `found` differs from `expected` (names, types, nullability, table tag),
/// or `None` when they agree. Extra schema metadata (such as a taxonomy version) is allowed.
#[must_use]
pub fn schema_difference(expected: &Schema, found: &Schema) -> Option<String> {
    for key in [META_TABLE, META_SCHEMA_VERSION] {
        let (want, got) = (expected.metadata.get(key), found.metadata.get(key));
        if want != got {
            return Some(format!(
                "metadata `{key}` is {:?}, expected {:?}",
                got.map_or("missing", String::as_str),
                want.map_or("missing", String::as_str)
            ));
        }
    }
    if expected.fields().len() != found.fields().len() {
        return Some(format!(
            "{} columns, expected {}",
            found.fields().len(),
            expected.fields().len()
        ));
    }
    for (want, got) in expected.fields().iter().zip(found.fields()) {
        if want.name() != got.name()
            || want.data_type() != got.data_type()
            || want.is_nullable() != got.is_nullable()
        {
            return Some(format!(
                "column `{}: {}{}`, expected `{}: {}{}`",
                got.name(),
                got.data_type(),
                if got.is_nullable() { "?" } else { "" },
                want.name(),
                want.data_type(),
                if want.is_nullable() { "?" } else { "" },
            ));
        }
    }
    None
}
