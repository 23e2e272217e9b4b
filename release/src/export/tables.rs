//! The shard tables: every session of a shard in one record batch per table, with the
//! session id as the first column.

use crate::{Error, Result};
use arrow_array::{
    Array, ArrayRef, BooleanArray, Float32Array, Float64Array, Int64Array, RecordBatch,
    StringArray, UInt16Array,
};
use arrow_schema::{DataType, Field, Schema};
use narrated_dataset::schema::{META_UNIT, imu_column, imu_valid_column};
use narrated_dataset::tables::{intervals, transcript, weak_labels};
use narrated_dataset::{BodyPosition, ChannelGroup, SessionDir, Taxonomy};
use std::collections::HashMap;
use std::sync::Arc;

/// The channel groups of the shard IMU schema.
pub const SHARD_GROUPS: [ChannelGroup; 4] = [
    ChannelGroup::Acc,
    ChannelGroup::FreeAcc,
    ChannelGroup::Gyr,
    ChannelGroup::Quat,
];

fn meta(table: &str, taxonomy: &Taxonomy) -> HashMap<String, String> {
    narrated_dataset::schema::table_metadata(table, taxonomy.version())
}

/// A column computed from a session's batch (name/type, values).
type ExtraColumn<'a> = &'a dyn Fn(&RecordBatch) -> (Field, ArrayRef);

/// Prepends a `session` column to each batch and concatenates them.
fn with_session(
    parts: &[(String, RecordBatch)],
    table: &str,
    taxonomy: &Taxonomy,
    extra: Option<ExtraColumn<'_>>,
) -> Result<Option<RecordBatch>> {
    let Some((_, first)) = parts.first() else {
        return Ok(None);
    };
    let mut fields = vec![Field::new("session", DataType::Utf8, false)];
    fields.extend(first.schema().fields().iter().map(|f| f.as_ref().clone()));
    if let Some(f) = extra {
        fields.push(f(first).0);
    }
    let schema = Arc::new(Schema::new_with_metadata(fields, meta(table, taxonomy)));
    let mut batches = Vec::new();
    for (session, b) in parts {
        let mut cols: Vec<ArrayRef> = vec![Arc::new(StringArray::from_iter_values(
            std::iter::repeat_n(session.as_str(), b.num_rows()),
        ))];
        cols.extend(b.columns().iter().cloned());
        if let Some(f) = extra {
            cols.push(f(b).1);
        }
        batches.push(
            RecordBatch::try_new(schema.clone(), cols).map_err(|source| Error::Arrow {
                path: session.into(),
                source,
            })?,
        );
    }
    arrow_select::concat::concat_batches(&schema, &batches)
        .map(Some)
        .map_err(|source| Error::Arrow {
            path: table.into(),
            source,
        })
}

/// Builds every table of a shard.
#[allow(clippy::too_many_lines)] // five tables, each assembled in a few lines
pub fn build(
    group: &[&SessionDir],
    taxonomy: &Taxonomy,
) -> Result<Vec<(&'static str, RecordBatch)>> {
    let mut out = Vec::new();

    // sessions
    let ids: Vec<String> = group
        .iter()
        .map(|s| s.meta().session_id.to_string())
        .collect();
    let positions: Vec<Option<Vec<Option<String>>>> = group
        .iter()
        .map(|s| {
            Some(
                s.meta()
                    .positions()
                    .iter()
                    .map(|p| Some(p.code().to_owned()))
                    .collect(),
            )
        })
        .collect();
    let sessions_schema = Schema::new_with_metadata(
        vec![
            Field::new("session", DataType::Utf8, false),
            Field::new("participant", DataType::Utf8, false),
            Field::new("date", DataType::Utf8, true),
            Field::new("duration_ns", DataType::Int64, false)
                .with_metadata(HashMap::from([(META_UNIT.to_owned(), "ns".to_owned())])),
            Field::new("sample_rate_hz", DataType::Float64, false),
            Field::new(
                "positions",
                DataType::List(Arc::new(Field::new("item", DataType::Utf8, true))),
                true,
            ),
            Field::new("provenance", DataType::Utf8, false),
            // Consent as recorded (null where the store predates it): release builds filter on it.
            Field::new("consent_withdrawn", DataType::Boolean, true),
            Field::new("consent_transcript_release", DataType::Boolean, true),
        ],
        meta("sessions", taxonomy),
    );
    let positions_array = {
        let mut b =
            arrow_array::builder::ListBuilder::new(arrow_array::builder::StringBuilder::new());
        for p in &positions {
            for v in p.iter().flatten() {
                b.values().append_option(v.as_deref());
            }
            b.append(true);
        }
        b.finish()
    };
    out.push((
        "sessions",
        RecordBatch::try_new(
            Arc::new(sessions_schema),
            vec![
                Arc::new(StringArray::from_iter_values(ids.iter())),
                Arc::new(StringArray::from_iter_values(
                    group.iter().map(|s| s.meta().participant.to_string()),
                )),
                Arc::new(
                    group
                        .iter()
                        .map(|s| s.meta().date.clone())
                        .collect::<StringArray>(),
                ),
                Arc::new(Int64Array::from_iter_values(
                    group.iter().map(|s| s.meta().duration_ns.ns()),
                )),
                Arc::new(Float64Array::from_iter_values(
                    group.iter().map(|s| s.meta().sample_rate_hz),
                )),
                Arc::new(positions_array),
                Arc::new(StringArray::from_iter_values(group.iter().map(|s| {
                    serde_json::to_string(&s.meta().provenance).unwrap_or_default()
                }))),
                Arc::new(
                    group
                        .iter()
                        .map(|s| s.meta().consent.as_ref().map(|c| c.withdrawn))
                        .collect::<BooleanArray>(),
                ),
                Arc::new(
                    group
                        .iter()
                        .map(|s| s.meta().consent.as_ref().map(|c| c.transcript_release))
                        .collect::<BooleanArray>(),
                ),
            ],
        )
        .map_err(|source| Error::Arrow {
            path: "sessions".into(),
            source,
        })?,
    ));

    // imu: fixed wide schema
    let mut fields = vec![
        Field::new("session", DataType::Utf8, false),
        Field::new("t_ns", DataType::Int64, false)
            .with_metadata(HashMap::from([(META_UNIT.to_owned(), "ns".to_owned())])),
    ];
    let mut columns: Vec<Vec<Option<f32>>> = Vec::new();
    let mut valid: Vec<Vec<bool>> = vec![Vec::new(); 15];
    for p in BodyPosition::ALL {
        for g in SHARD_GROUPS {
            for a in g.axes() {
                fields.push(
                    Field::new(imu_column(p, g, *a), DataType::Float32, true).with_metadata(
                        HashMap::from([
                            (META_UNIT.to_owned(), g.unit().to_owned()),
                            ("frame".to_owned(), g.frame().to_owned()),
                        ]),
                    ),
                );
                columns.push(Vec::new());
            }
        }
    }
    for p in BodyPosition::ALL {
        fields.push(Field::new(imu_valid_column(p), DataType::Boolean, false));
    }
    let (mut session_col, mut t_col) = (Vec::new(), Vec::new());
    for s in group {
        let imu = s.read_imu()?;
        let n = imu.t_ns.len();
        session_col.extend(std::iter::repeat_n(s.meta().session_id.to_string(), n));
        t_col.extend_from_slice(&imu.t_ns);
        let mut c = 0;
        for (pi, p) in BodyPosition::ALL.into_iter().enumerate() {
            let at = imu.at(p);
            for g in SHARD_GROUPS {
                for a in 0..g.axes().len() {
                    let values = at.and_then(|pc| pc.channel(g, a));
                    match (values, at) {
                        (Some(v), Some(pc)) => columns[c]
                            .extend(v.iter().zip(&pc.valid).map(|(x, ok)| ok.then_some(*x))),
                        _ => columns[c].extend(std::iter::repeat_n(None, n)),
                    }
                    c += 1;
                }
            }
            match at {
                Some(pc) => valid[pi].extend_from_slice(&pc.valid),
                None => valid[pi].extend(std::iter::repeat_n(false, n)),
            }
        }
    }
    let mut arrays: Vec<ArrayRef> = vec![
        Arc::new(StringArray::from_iter_values(session_col.iter())),
        Arc::new(Int64Array::from(t_col)),
    ];
    arrays.extend(
        columns
            .into_iter()
            .map(|c| Arc::new(Float32Array::from(c)) as ArrayRef),
    );
    arrays.extend(
        valid
            .into_iter()
            .map(|v| Arc::new(BooleanArray::from(v)) as ArrayRef),
    );
    out.push((
        "imu",
        RecordBatch::try_new(
            Arc::new(Schema::new_with_metadata(fields, meta("imu", taxonomy))),
            arrays,
        )
        .map_err(|source| Error::Arrow {
            path: "imu".into(),
            source,
        })?,
    ));

    // intervals, with the class id of the taxonomy in force
    let mut parts = Vec::new();
    for s in group {
        let rows = s.read_intervals()?;
        let path = s.table_path(narrated_dataset::TableKind::Intervals);
        parts.push((
            s.meta().session_id.to_string(),
            intervals::to_batch(&rows, Some(taxonomy.version()), &path)?,
        ));
    }
    let class_id = |b: &RecordBatch| -> (Field, ArrayRef) {
        let keys = b
            .column_by_name("class_key")
            .and_then(|c| c.as_any().downcast_ref::<StringArray>().cloned());
        let ids: UInt16Array = (0..b.num_rows())
            .map(|i| {
                keys.as_ref()
                    .filter(|k| k.is_valid(i))
                    .and_then(|k| taxonomy.id_of(k.value(i)))
            })
            .collect();
        (
            Field::new("class_id", DataType::UInt16, true),
            Arc::new(ids),
        )
    };
    // A shard holds at least one session, so every table has at least one part.
    if let Some(b) = with_session(&parts, "intervals", taxonomy, Some(&class_id))? {
        out.push(("intervals", b));
    }

    // transcripts and weak labels
    let mut t_parts = Vec::new();
    let mut w_parts = Vec::new();
    for s in group {
        let id = s.meta().session_id.to_string();
        t_parts.push((
            id.clone(),
            transcript::to_batch(&s.read_transcript()?, s.path())?,
        ));
        w_parts.push((id, weak_labels::to_batch(&s.read_weak_labels()?, s.path())?));
    }
    if let Some(b) = with_session(&t_parts, "transcript", taxonomy, None)? {
        out.push(("transcript", b));
    }
    if let Some(b) = with_session(&w_parts, "weak_labels", taxonomy, None)? {
        out.push(("weak_labels", b));
    }
    Ok(out)
}
