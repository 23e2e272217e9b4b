//! Typed tables and their conversion to and from Arrow record batches.

pub mod imu;
pub mod intervals;
pub mod predictions;
pub mod transcript;
pub mod weak_labels;

use crate::{Error, Result};
use arrow_array::{Array, RecordBatch};
use std::path::Path;

/// The column `name` of `batch`, downcast to `T`; errors name the file and column.
pub(crate) fn column<'a, T: Array + 'static>(
    batch: &'a RecordBatch,
    name: &str,
    path: &Path,
) -> Result<&'a T> {
    batch
        .column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<T>())
        .ok_or_else(|| Error::Schema {
            path: path.to_owned(),
            detail: format!("column `{name}` is missing or has the wrong type"),
        })
}

/// Checks that a time column is non-decreasing; `strict` demands increasing.
pub(crate) fn check_sorted(values: &[i64], column: &str, strict: bool, path: &Path) -> Result<()> {
    for (row, w) in values.windows(2).enumerate() {
        let bad = if strict { w[1] <= w[0] } else { w[1] < w[0] };
        if bad {
            return Err(Error::invalid(
                path,
                format!("{column}[{}]", row + 1),
                format!("time goes from {} to {} ns (must increase)", w[0], w[1]),
            ));
        }
    }
    Ok(())
}
