//! The expert intervals a recording's label column carries, put on the session clock.

use crate::raw::{RawImu, Warning};
use crate::sync::imu::StreamSync;
use narrated_dataset::{AnnotatedInterval, BodyPosition, Taxonomy};

/// The intervals of the first stream (in position order) whose file has a label column,
/// through its clock model, clipped to `[0, duration]`. Label columns of other streams
/// (files of one recording often repeat them) are left out with a warning, and so are
/// the labels of a stream that could not be synchronized.
pub(super) fn intervals(
    streams: &[(BodyPosition, RawImu)],
    syncs: &[Option<StreamSync>],
    duration: f64,
    taxonomy: &Taxonomy,
    warnings: &mut Vec<Warning>,
) -> Vec<AnnotatedInterval> {
    let mut out: Option<Vec<AnnotatedInterval>> = None;
    for ((pos, raw), sync) in streams.iter().zip(syncs) {
        let Some(labels) = &raw.labels else { continue };
        let warn = |message: String| Warning {
            file: raw.source.display().to_string(),
            line: None,
            message,
        };
        match (sync, &out) {
            (_, Some(_)) => warnings.push(warn(format!(
                "label column `{}` of {pos} left out: the session's intervals come from \
                 the first labelled stream",
                labels.map.column
            ))),
            (None, None) => warnings.push(warn(format!(
                "label column `{}` left out with {pos}, which could not be synchronized",
                labels.map.column
            ))),
            (Some(sync), None) => {
                let model = sync.fit.model;
                let clip = |t: f64| model.to_session(t).clamp(0.0, duration);
                let mut rows = labels.map.intervals(&labels.runs, clip, taxonomy, 1);
                rows.retain(|iv| iv.interval.end > iv.interval.start);
                for (iv, id) in rows.iter_mut().zip(1..) {
                    iv.id = id;
                }
                out = Some(rows);
            }
        }
    }
    out.unwrap_or_default()
}
