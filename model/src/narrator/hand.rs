//! Which arm a session's wearer favours, read from the gyroscopes: the memory's
//! handedness gate (`--recall-hand`, [`super::memory`]).
//!
//! A manipulation (drinking, pouring, reaching) moves the dominant hand, so the same
//! activity puts its motion on the right arm's sensors of a right-handed wearer and on
//! the left arm's of a left-handed one, and a memory that compares positions as they
//! are finds a left-handed subject's drinking among nobody's. The gate swaps the arm
//! positions of every session whose left arm moves more than its right, in the memory's
//! entries and in the events it is asked about, so both sides of a search stand in the
//! right-handed frame.
//!
//! The measure is the mean squared angular rate (`|ω|²`, rad²/s²) over a session's
//! valid samples, summed over the arm positions (upper arm, forearm, wrist) a session
//! has on both sides, compared left against right. Why the gyroscope: the angular rate
//! carries no gravity and no orientation, so a sensor mounted at another angle or on the
//! other side reads the same magnitude, and the dominant arm of a day's activities
//! rotates more. On the simulated 22 participants the log ratio `ln(left / right)` is
//! positive for exactly the three left-handed ones (+0.52, +1.01, +0.32 at the wrist) and
//! negative for the 19 others (−0.08 to −1.35), with no threshold chosen: the arm that
//! moves more is the dominant one (docs/notes/experiments.md). A session without an arm
//! position on both sides, or without gyroscopes there, has no estimate and is left as
//! it is (UCI HAPT's single waist sensor, a wrist-only recording).

use crate::{Error, Result};
use arrow_array::{Array, BooleanArray, Float32Array, RecordBatch, StringArray};
use narrated_dataset::schema::{imu_column, imu_valid_column};
use narrated_dataset::{Axis, BodyPosition, ChannelGroup};
use narrated_release::Shards;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The arm positions, left then right, most distal last.
pub const ARMS: [(BodyPosition, BodyPosition); 3] = [
    (BodyPosition::UpperArmLeft, BodyPosition::UpperArmRight),
    (BodyPosition::ForearmLeft, BodyPosition::ForearmRight),
    (BodyPosition::WristLeft, BodyPosition::WristRight),
];

/// How much a session's two arms rotate.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArmActivity {
    /// Mean `|ω|²` of the left arm's positions, summed over the pairs both sides have.
    pub left: f64,
    /// The same of the right arm.
    pub right: f64,
    /// How many arm pairs were compared (1–3).
    pub pairs: usize,
}

impl ArmActivity {
    /// `ln(left / right)`: positive where the left arm moves more.
    #[must_use]
    pub fn log_ratio(&self) -> f64 {
        (self.left.max(f64::MIN_POSITIVE) / self.right.max(f64::MIN_POSITIVE)).ln()
    }

    /// Whether the wearer favours the left arm (the gate swaps the session's arms).
    #[must_use]
    pub fn left_dominant(&self) -> bool {
        self.left > self.right
    }
}

/// Each session's arm activity in the export at `shards` (sessions with no arm pair
/// observed on both sides, with gyroscopes, are absent).
///
/// # Errors
/// The shards cannot be read, or their `imu` table lacks a column its schema promises.
pub fn arm_activity(shards: &Path) -> Result<BTreeMap<String, ArmActivity>> {
    let tables = Shards::read_tables(shards, &["imu"])?;
    let path = shards.join("imu.arrow");
    let Some(imu) = tables.tables.get("imu") else {
        return Err(schema_error(&path, "no imu table"));
    };
    let session = imu
        .column_by_name("session")
        .and_then(|c| c.as_any().downcast_ref::<StringArray>())
        .ok_or_else(|| schema_error(&path, "no string column `session`"))?;
    let mut out = BTreeMap::new();
    // Sessions are contiguous row runs (the export writes them so).
    let mut start = 0;
    while start < imu.num_rows() {
        let id = session.value(start);
        let end = (start..imu.num_rows())
            .find(|&i| session.value(i) != id)
            .unwrap_or(imu.num_rows());
        if let Some(a) = session_activity(imu, &path, start..end)? {
            out.insert(id.to_owned(), a);
        }
        start = end;
    }
    Ok(out)
}

fn schema_error(path: &Path, message: &str) -> Error {
    Error::Model {
        path: path.to_owned(),
        message: message.to_owned(),
    }
}

/// The arm activity of the rows `rows` (one session).
fn session_activity(
    imu: &RecordBatch,
    path: &Path,
    rows: std::ops::Range<usize>,
) -> Result<Option<ArmActivity>> {
    let mut activity = ArmActivity {
        left: 0.0,
        right: 0.0,
        pairs: 0,
    };
    for (l, r) in ARMS {
        let (Some(left), Some(right)) = (
            rotation(imu, path, l, rows.clone())?,
            rotation(imu, path, r, rows.clone())?,
        ) else {
            continue;
        };
        activity.left += left;
        activity.right += right;
        activity.pairs += 1;
    }
    Ok((activity.pairs > 0).then_some(activity))
}

/// The mean `|ω|²` at `position` over `rows`' valid samples with all three gyroscope
/// axes; `None` when the position has no such sample (or no columns: a foreign export
/// of fewer positions).
fn rotation(
    imu: &RecordBatch,
    path: &Path,
    position: BodyPosition,
    rows: std::ops::Range<usize>,
) -> Result<Option<f64>> {
    let Some(valid) = imu.column_by_name(&imu_valid_column(position)) else {
        return Ok(None);
    };
    let valid = valid
        .as_any()
        .downcast_ref::<BooleanArray>()
        .ok_or_else(|| {
            schema_error(
                path,
                &format!("`{}` is not bool", imu_valid_column(position)),
            )
        })?;
    let mut axes: Vec<&Float32Array> = Vec::with_capacity(3);
    for axis in [Axis::X, Axis::Y, Axis::Z] {
        let name = imu_column(position, ChannelGroup::Gyr, axis);
        let Some(column) = imu.column_by_name(&name) else {
            return Ok(None);
        };
        axes.push(
            column
                .as_any()
                .downcast_ref::<Float32Array>()
                .ok_or_else(|| schema_error(path, &format!("`{name}` is not f32")))?,
        );
    }
    let (mut sum, mut n) = (0f64, 0usize);
    for i in rows {
        if !valid.value(i) || axes.iter().any(|a| !a.is_valid(i)) {
            continue;
        }
        let w2: f64 = axes.iter().map(|a| f64::from(a.value(i)).powi(2)).sum();
        if w2.is_finite() {
            sum += w2;
            n += 1;
        }
    }
    Ok((n > 0).then(|| sum / n as f64))
}

/// Whether `position` is one of the [`ARMS`] (what the gate swaps).
#[must_use]
pub fn is_arm(position: BodyPosition) -> bool {
    ARMS.iter().any(|&(l, r)| position == l || position == r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_arm_that_rotates_more_is_the_dominant_one() {
        let a = ArmActivity {
            left: 2.0,
            right: 1.0,
            pairs: 3,
        };
        assert!(a.left_dominant());
        assert!((a.log_ratio() - 2f64.ln()).abs() < 1e-12);
        let b = ArmActivity { left: 1.0, ..a };
        assert!(!b.left_dominant(), "a tie is not left-dominant");
    }

    #[test]
    fn the_arms_are_the_upper_limbs_on_both_sides() {
        assert!(is_arm(BodyPosition::WristLeft) && is_arm(BodyPosition::UpperArmRight));
        assert!(!is_arm(BodyPosition::Pelvis) && !is_arm(BodyPosition::ThighLeft));
    }
}
