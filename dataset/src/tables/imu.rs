//! The synchronized IMU grid of a session.

use super::{check_sorted, column};
use crate::schema::{imu_column, imu_schema, imu_valid_column};
use crate::{BodyPosition, ChannelGroup, Error, Result, Sensor};
use arrow_array::{Array, ArrayRef, BooleanArray, Float32Array, Int64Array, RecordBatch};
use arrow_buffer::NullBuffer;
use std::path::Path;
use std::sync::Arc;

/// The channels of one sensor on the common grid.
#[derive(Clone, Debug, PartialEq)]
pub struct PositionChannels {
    /// The sensor (position and channel groups present).
    pub sensor: Sensor,
    /// One column per axis of every present group, in canonical order; masked samples
    /// are NaN in memory and null in the file.
    pub columns: Vec<Vec<f32>>,
    /// Whether each grid sample is backed by data (false inside gaps and outside the
    /// sensor's recording).
    pub valid: Vec<bool>,
}

impl PositionChannels {
    /// The column of `group`'s `axis_index`-th axis, if the sensor has that group.
    #[must_use]
    pub fn channel(&self, group: ChannelGroup, axis_index: usize) -> Option<&[f32]> {
        let mut offset = 0;
        for g in ChannelGroup::ALL
            .into_iter()
            .filter(|g| self.sensor.has(*g))
        {
            if g == group {
                return self.columns.get(offset + axis_index).map(Vec::as_slice);
            }
            offset += g.axes().len();
        }
        None
    }
}

/// The synchronized IMU of a session: a common time grid and every sensor's channels.
#[derive(Clone, Debug, PartialEq)]
pub struct ImuTable {
    /// Grid rate in Hz.
    pub sample_rate_hz: f64,
    /// Grid instants on the session clock (strictly increasing).
    pub t_ns: Vec<i64>,
    /// One entry per sensor, in canonical position order.
    pub positions: Vec<PositionChannels>,
}

impl ImuTable {
    /// A fully valid table of `n` samples at `rate_hz` from t = 0, every sensor's
    /// columns from `value(sensor index, column, sample)`: fixtures, examples and
    /// benchmarks, where the signal is a formula.
    #[must_use]
    pub fn from_fn(
        rate_hz: f64,
        n: usize,
        sensors: &[Sensor],
        value: impl Fn(usize, usize, usize) -> f32,
    ) -> Self {
        let positions = sensors
            .iter()
            .enumerate()
            .map(|(k, sensor)| {
                let width: usize = sensor.channels.iter().map(|g| g.axes().len()).sum();
                PositionChannels {
                    sensor: sensor.clone(),
                    columns: (0..width)
                        .map(|c| (0..n).map(|i| value(k, c, i)).collect())
                        .collect(),
                    valid: vec![true; n],
                }
            })
            .collect();
        Self {
            sample_rate_hz: rate_hz,
            t_ns: (0..n)
                .map(|i| (i as f64 * 1e9 / rate_hz).round() as i64)
                .collect(),
            positions,
        }
    }

    /// The sensors of the table.
    #[must_use]
    pub fn sensors(&self) -> Vec<Sensor> {
        self.positions.iter().map(|p| p.sensor.clone()).collect()
    }

    /// The channels worn at `position`.
    #[must_use]
    pub fn at(&self, position: BodyPosition) -> Option<&PositionChannels> {
        self.positions
            .iter()
            .find(|p| p.sensor.position == position)
    }

    /// Converts to one record batch with the [`imu_schema`]; `path` names the target in errors.
    pub fn to_batch(&self, path: &Path) -> Result<RecordBatch> {
        let n = self.t_ns.len();
        let mut positions: Vec<&PositionChannels> = self.positions.iter().collect();
        positions.sort_by_key(|p| p.sensor.position);
        let mut arrays: Vec<ArrayRef> = vec![Arc::new(Int64Array::from(self.t_ns.clone()))];
        for p in positions {
            let width: usize = p.sensor.channels.iter().map(|g| g.axes().len()).sum();
            if p.columns.len() != width
                || p.valid.len() != n
                || p.columns.iter().any(|c| c.len() != n)
            {
                return Err(Error::invalid(
                    path,
                    p.sensor.position.code(),
                    format!("expected {width} columns of {n} samples and a mask of {n}"),
                ));
            }
            let nulls = NullBuffer::from(p.valid.clone());
            for col in &p.columns {
                arrays.push(Arc::new(Float32Array::new(
                    col.clone().into(),
                    Some(nulls.clone()),
                )));
            }
            arrays.push(Arc::new(BooleanArray::from(p.valid.clone())));
        }
        let schema = Arc::new(imu_schema(&self.sensors(), self.sample_rate_hz));
        RecordBatch::try_new(schema, arrays).map_err(|source| Error::Arrow {
            path: path.to_owned(),
            source,
        })
    }

    /// Reads a batch written by [`ImuTable::to_batch`], for the given sensors.
    pub fn from_batch(
        batch: &RecordBatch,
        sensors: &[Sensor],
        sample_rate_hz: f64,
        path: &Path,
    ) -> Result<Self> {
        let t_ns = column::<Int64Array>(batch, "t_ns", path)?.values().to_vec();
        check_sorted(&t_ns, "t_ns", true, path)?;
        let mut sorted: Vec<Sensor> = sensors.to_vec();
        sorted.sort_by_key(|s| s.position);
        let mut positions = Vec::with_capacity(sorted.len());
        for sensor in sorted {
            let mut columns = Vec::new();
            for group in ChannelGroup::ALL.into_iter().filter(|g| sensor.has(*g)) {
                for axis in group.axes() {
                    let name = imu_column(sensor.position, group, *axis);
                    let array = column::<Float32Array>(batch, &name, path)?;
                    columns.push(
                        (0..array.len())
                            .map(|i| {
                                if array.is_valid(i) {
                                    array.value(i)
                                } else {
                                    f32::NAN
                                }
                            })
                            .collect(),
                    );
                }
            }
            let valid_name = imu_valid_column(sensor.position);
            let valid: Vec<bool> = column::<BooleanArray>(batch, &valid_name, path)?
                .iter()
                .map(|v| v.unwrap_or(false))
                .collect();
            positions.push(PositionChannels {
                sensor,
                columns,
                valid,
            });
        }
        Ok(Self {
            sample_rate_hz,
            t_ns,
            positions,
        })
    }
}
