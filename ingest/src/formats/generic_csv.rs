//! Any lab's CSV exports, described by a small TOML mapping (`imu_format.toml` in the raw
//! session folder):
//!
//! ```toml
//! delimiter = ","           # one character
//! header_row = 1            # 1-based line holding the column names
//! time_column = "time"      # a column name
//! time_unit = "ms"          # s | ms | us | ns
//!
//! [channels.acc]            # acc | free_acc | gyr | mag | quat
//! columns = ["ax", "ay", "az"]
//! unit = "g"                # acc/free_acc: m/s^2 | g; gyr: rad/s | deg/s; quat: 1 (w, x, y, z)
//!
//! [channels.gyr]
//! columns = ["gx", "gy", "gz"]
//! unit = "deg/s"
//! ```
//! The device id is the file stem (map it in `sensors.toml`). Without a packet counter,
//! repeated times are duplicates (dropped) and intervals over 1.5 sampling periods are gaps.

use super::parse_f32;
use crate::raw::{Gap, RawImu, Warning};
use crate::{Error, Result};
use narrated_dataset::ChannelGroup;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

/// A channel group's columns and unit.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelMap {
    /// Column names, in axis order.
    pub columns: Vec<String>,
    /// Unit of the values.
    pub unit: String,
}

/// The mapping of a CSV layout onto channels.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CsvMapping {
    /// Field separator.
    #[serde(default = "comma")]
    pub delimiter: char,
    /// 1-based line of the header.
    #[serde(default = "one")]
    pub header_row: usize,
    /// The time column.
    pub time_column: String,
    /// Its unit.
    pub time_unit: String,
    /// Channel groups by code.
    pub channels: BTreeMap<String, ChannelMap>,
}

fn comma() -> char {
    ','
}

fn one() -> usize {
    1
}

impl CsvMapping {
    /// Reads and checks a mapping file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = fs_err::read_to_string(path)?;
        let m: Self = toml::from_str(&text).map_err(|e| Error::File {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        let bad = |message: String| Error::File {
            path: path.to_owned(),
            message,
        };
        time_scale(&m.time_unit).ok_or_else(|| {
            bad(format!(
                "time_unit `{}`: expected s, ms, us or ns",
                m.time_unit
            ))
        })?;
        for (code, ch) in &m.channels {
            let group: ChannelGroup = code
                .parse()
                .map_err(|e: narrated_dataset::Error| bad(format!("channels.{code}: {e}")))?;
            if ch.columns.len() != group.axes().len() {
                return Err(bad(format!(
                    "channels.{code}: {} columns, expected {}",
                    ch.columns.len(),
                    group.axes().len()
                )));
            }
            unit_scale(group, &ch.unit).ok_or_else(|| {
                bad(format!(
                    "channels.{code}.unit `{}` is not supported",
                    ch.unit
                ))
            })?;
        }
        if m.header_row == 0 || m.channels.is_empty() {
            return Err(bad(
                "header_row must be ≥ 1 and at least one channel group mapped".into(),
            ));
        }
        Ok(m)
    }
}

fn time_scale(unit: &str) -> Option<f64> {
    Some(match unit {
        "s" => 1.0,
        "ms" => 1e-3,
        "us" | "µs" => 1e-6,
        "ns" => 1e-9,
        _ => return None,
    })
}

fn unit_scale(group: ChannelGroup, unit: &str) -> Option<f32> {
    Some(match (group, unit) {
        (ChannelGroup::Acc | ChannelGroup::FreeAcc, "m/s^2" | "m/s2")
        | (ChannelGroup::Gyr, "rad/s")
        | (ChannelGroup::Quat, "1")
        | (ChannelGroup::Mag, _) => 1.0,
        (ChannelGroup::Acc | ChannelGroup::FreeAcc, "g") => 9.80665,
        (ChannelGroup::Gyr, "deg/s") => std::f32::consts::PI / 180.0,
        _ => return None,
    })
}

/// Reads one CSV with `mapping`.
#[allow(clippy::too_many_lines)] // header, rows, then gaps: one pass each
pub fn read(path: &Path, mapping: &CsvMapping) -> Result<RawImu> {
    let text = fs_err::read_to_string(path)?;
    let file = path.display().to_string();
    let mut lines = text.lines().enumerate().skip(mapping.header_row - 1);
    let Some((_, header)) = lines.next() else {
        return Err(Error::File {
            path: path.to_owned(),
            message: format!("no header at line {}", mapping.header_row),
        });
    };
    let names: Vec<&str> = header
        .split(mapping.delimiter)
        .map(|c| c.trim().trim_matches('"'))
        .collect();
    let col = |n: &str| {
        names
            .iter()
            .position(|c| *c == n)
            .ok_or_else(|| Error::Line {
                path: path.to_owned(),
                line: mapping.header_row,
                message: format!("no column `{n}`"),
            })
    };
    let time_col = col(&mapping.time_column)?;
    let time_scale = time_scale(&mapping.time_unit).unwrap_or(1.0);
    let mut groups: Vec<(ChannelGroup, Vec<usize>, f32)> = Vec::new();
    for (code, ch) in &mapping.channels {
        let g: ChannelGroup = code.parse()?;
        let idx = ch
            .columns
            .iter()
            .map(|c| col(c))
            .collect::<Result<Vec<_>>>()?;
        groups.push((g, idx, unit_scale(g, &ch.unit).unwrap_or(1.0)));
    }
    groups.sort_by_key(|(g, _, _)| *g);
    let mut raw = RawImu {
        source: path.to_owned(),
        device: path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default(),
        ..RawImu::default()
    };
    raw.groups = groups.iter().map(|(g, _, _)| *g).collect();
    for (g, _, _) in &groups {
        let unit = &mapping.channels[g.code()].unit;
        raw.source_units.insert(g.code().into(), unit.clone());
    }
    let width: usize = groups.iter().map(|(_, c, _)| c.len()).sum();
    raw.columns = vec![Vec::new(); width];
    let mut prev_t: Option<f64> = None;
    for (i, line) in lines {
        let n = i + 1;
        if line.trim().is_empty() {
            continue;
        }
        let cells: Vec<&[u8]> = line
            .split(mapping.delimiter)
            .map(|c| c.trim().as_bytes())
            .collect();
        let num = |k: usize, what: &str| -> Result<f32> {
            let cell = cells.get(k).ok_or_else(|| Error::Line {
                path: path.to_owned(),
                line: n,
                message: format!("expected {} fields, found {}", names.len(), cells.len()),
            })?;
            parse_f32(cell).ok_or_else(|| Error::Line {
                path: path.to_owned(),
                line: n,
                message: format!(
                    "{what} (`{}`): `{}` is not a number",
                    names[k],
                    String::from_utf8_lossy(cell)
                ),
            })
        };
        let t_text = cells.get(time_col).copied().unwrap_or_default();
        let t = std::str::from_utf8(t_text)
            .ok()
            .and_then(|s| s.parse::<f64>().ok())
            .ok_or_else(|| Error::Line {
                path: path.to_owned(),
                line: n,
                message: format!("time `{}` is not a number", String::from_utf8_lossy(t_text)),
            })?
            * time_scale;
        if let Some(p) = prev_t {
            if t < p {
                return Err(Error::Line {
                    path: path.to_owned(),
                    line: n,
                    message: format!("time goes back from {p} s to {t} s"),
                });
            }
            if t == p {
                raw.stats.duplicates += 1;
                continue;
            }
        }
        let mut values = Vec::with_capacity(width);
        for (_, cols, scale) in &groups {
            for &c in cols {
                values.push(num(c, "value")? * scale);
            }
        }
        let finite = values.iter().all(|v| v.is_finite());
        raw.stats.non_finite_rows += usize::from(!finite);
        for (c, v) in raw.columns.iter_mut().zip(values) {
            c.push(v);
        }
        raw.valid.push(finite);
        raw.counter.push(raw.device_time_s.len() as u64);
        raw.device_time_s.push(t);
        raw.stats.rows += 1;
        prev_t = Some(t);
    }
    if raw.is_empty() {
        return Err(Error::File {
            path: path.to_owned(),
            message: "no data rows".into(),
        });
    }
    raw.measure_rate();
    if let Some(rate) = raw.stats.measured_rate_hz {
        for w in raw.device_time_s.clone().windows(2) {
            let missing = ((w[1] - w[0]) * rate).round() as u64;
            if missing >= 2 && w[1] - w[0] > 1.5 / rate {
                raw.stats.gaps.push(Gap {
                    after_counter: 0,
                    missing: missing - 1,
                });
                raw.stats.dropped_packets += missing - 1;
            }
        }
    }
    if raw.stats.duplicates > 0 {
        raw.warnings.push(Warning {
            file,
            line: None,
            message: format!("{} rows with repeated times dropped", raw.stats.duplicates),
        });
    }
    Ok(raw)
}
