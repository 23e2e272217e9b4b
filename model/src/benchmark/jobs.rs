//! The grid one cell at a time, for `narrated benchmark --jobs N`: the command trains the
//! [`pending`] cells in N child processes of itself (each [`train_one`]), then runs the
//! grid as usual, which reads every finished cell back and writes the report. A process
//! per cell, because libtorch's random generator is process-global: in its own process a
//! cell is trained exactly as the sequential grid trains it. The missing-sensor
//! protocol's subset cells are trained by the final pass.

use super::{Benchmark, Runner, cell_dir, grid, is_finished};
use crate::baselines::closed_set::windows::Streams;
use crate::{Error, Result};
use narrated_dataset::Progress;
use std::path::Path;

/// The grid's cells without a `report.json`, as their folders under the benchmark folder
/// (`cells/xs-P03-tinyhar-w2-s0`), in table order.
#[must_use]
pub fn pending(b: &Benchmark) -> Vec<String> {
    grid(b)
        .iter()
        .map(|k| cell_dir(k, None))
        .filter(|rel| !is_finished(&b.out, rel))
        .map(|rel| rel.display().to_string())
        .collect()
}

/// Trains (or resumes) the cell in folder `name` (one of [`pending`]'s) to its report.
pub fn train_one(b: &Benchmark, name: &str, progress: &dyn Progress) -> Result<()> {
    let key = grid(b)
        .into_iter()
        .find(|k| cell_dir(k, None) == Path::new(name))
        .ok_or_else(|| Error::Invalid(format!("cell `{name}` is not in this grid")))?;
    let mut runner = Runner::new(b, progress)?;
    runner
        .streams
        .insert(key.3.to_string(), Streams::load(&b.shards, key.3)?);
    runner.cell(&key, None)?;
    Ok(())
}
