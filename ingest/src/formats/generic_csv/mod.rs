//! Any lab's CSV exports, described by a small TOML mapping (`imu_format.toml` in the raw
//! session folder), read as they are:
//!
//! ```toml
//! delimiter = ","           # one character
//! header_row = 1            # 1-based line holding the column names
//! time_column = "time"      # a column name
//! time_unit = "ms"          # s | ms | us | ns | iso8601 ([YYYY-MM-DD[T| ]]hh:mm:ss[.f][Z|±hh:mm])
//! # sample_rate_hz = 50.0   # instead of a time column: row k is at k / rate
//!
//! [channels.acc]            # acc | free_acc | gyr | mag | quat
//! columns = ["ax", "ay", "az"]
//! unit = "g"                # acc/free_acc: m/s^2 | g | mg; gyr: rad/s | deg/s | mdps; quat: 1 (w, x, y, z)
//! # scale = 0.000244        # optional: values × scale are in `unit` (raw counts, for example)
//!
//! [channels.gyr]
//! columns = ["gx", "gy", "gz"]
//! unit = "deg/s"
//!
//! # [labels]: a per-sample label column as expert intervals (see `formats::labels`)
//! ```
//! The device id is the file stem (map it in `sensors.toml`). A file holding several
//! devices side by side names each with its channel groups instead of `[channels]`:
//!
//! ```toml
//! [devices.wrist.channels.acc]   # device tag `wrist`
//! columns = ["wrist_x", "wrist_y", "wrist_z"]
//! unit = "mg"
//! [devices.hip.channels.acc]
//! columns = ["hip_x", "hip_y", "hip_z"]
//! unit = "mg"
//! ```
//! Streams read from one file share its clock: ingest fits one of them and gives the others
//! its clock model, never cross-correlating them with each other (`sync_method = "shared
//! clock"` in the report).
//!
//! Without a packet counter, repeated times are duplicates (dropped) and intervals over 1.5
//! sampling periods are gaps. Files without a time column (UCI HAPT's raw files are such)
//! declare their rate instead: each data row is one sample, the first at 0 s, so no gap can
//! be detected and none is reported; a mapping names either a time column and its unit or
//! a rate, never both. Cells are read by the `csv` crate (RFC 4180: quoted cells may hold
//! the delimiter, quotes and line breaks); lines above `header_row` are skipped unread,
//! since exports often put free-form metadata there.

mod datetime;

use super::labels::{LabelMap, Runs};
use super::parse_f32;
use crate::raw::{Gap, Labels, RawImu, Warning};
use crate::{Error, Result};
use datetime::parse_datetime;
use narrated_dataset::{ChannelGroup, Taxonomy};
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
    /// Factor the values are multiplied by to be in `unit` (1 by default).
    #[serde(default = "unit_factor")]
    pub scale: f32,
}

fn unit_factor() -> f32 {
    1.0
}

/// One device of a file that holds several.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeviceMap {
    /// Its channel groups by code.
    pub channels: BTreeMap<String, ChannelMap>,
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
    /// The time column (absent when `sample_rate_hz` is declared).
    #[serde(default)]
    pub time_column: Option<String>,
    /// Its unit.
    #[serde(default)]
    pub time_unit: Option<String>,
    /// The rate of a file without a time column, Hz.
    #[serde(default)]
    pub sample_rate_hz: Option<f64>,
    /// Channel groups by code, of the one device a file holds (named by the file stem).
    #[serde(default)]
    pub channels: BTreeMap<String, ChannelMap>,
    /// Devices by tag, for files that hold several side by side.
    #[serde(default)]
    pub devices: BTreeMap<String, DeviceMap>,
    /// A per-sample label column.
    #[serde(default)]
    pub labels: Option<LabelMap>,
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
        match (&m.time_column, &m.time_unit, m.sample_rate_hz) {
            (Some(_), Some(unit), None) if unit == ISO8601 || time_scale(unit).is_some() => {}
            (Some(_), Some(unit), None) => {
                return Err(bad(format!(
                    "time_unit `{unit}`: expected s, ms, us, ns or {ISO8601}"
                )));
            }
            (None, None, Some(rate)) if rate.is_finite() && rate > 0.0 => {}
            (None, None, Some(rate)) => {
                return Err(bad(format!("sample_rate_hz {rate}: expected a rate > 0")));
            }
            (Some(_), None, None) => return Err(bad("time_column needs a time_unit".into())),
            _ => {
                return Err(bad(
                    "name either time_column and time_unit, or sample_rate_hz (a file \
                     without a time column)"
                        .into(),
                ));
            }
        }
        match (m.channels.is_empty(), m.devices.is_empty()) {
            (false, true) => check_channels(&m.channels, "channels", path)?,
            (true, false) => {
                for (tag, device) in &m.devices {
                    check_channels(&device.channels, &format!("devices.{tag}.channels"), path)?;
                }
            }
            _ => {
                return Err(bad(
                    "map either [channels] (one device per file) or [devices.<tag>.channels] \
                     (several in one file)"
                        .into(),
                ));
            }
        }
        if !m.delimiter.is_ascii() {
            return Err(bad(format!(
                "delimiter `{}`: expected one ASCII character",
                m.delimiter
            )));
        }
        if let Some(labels) = &m.labels {
            labels.check(path, &Taxonomy::default_v1())?;
        }
        if m.header_row == 0 {
            return Err(bad("header_row must be ≥ 1".into()));
        }
        Ok(m)
    }

    /// Where the rows' times come from, in `header`'s columns.
    fn time(&self, header: &Header<'_>) -> Result<Time> {
        Ok(match (&self.time_column, self.sample_rate_hz) {
            (Some(name), _) if self.time_unit.as_deref() == Some(ISO8601) => {
                Time::Datetime(header.index(name)?)
            }
            (Some(name), _) => Time::Column(
                header.index(name)?,
                self.time_unit
                    .as_deref()
                    .and_then(time_scale)
                    .unwrap_or(1.0),
            ),
            (None, rate) => Time::Rate(rate.unwrap_or(1.0)),
        })
    }

    /// The devices of a file named `stem`: `(tag, channel groups)`.
    fn device_list<'a>(&'a self, stem: &str) -> Vec<(String, &'a BTreeMap<String, ChannelMap>)> {
        if self.devices.is_empty() {
            vec![(stem.to_owned(), &self.channels)]
        } else {
            self.devices
                .iter()
                .map(|(tag, d)| (tag.clone(), &d.channels))
                .collect()
        }
    }
}

/// Checks one device's channel groups (`at` names them in errors).
fn check_channels(channels: &BTreeMap<String, ChannelMap>, at: &str, path: &Path) -> Result<()> {
    let bad = |message: String| Error::File {
        path: path.to_owned(),
        message,
    };
    if channels.is_empty() {
        return Err(bad(format!("{at}: no channel group mapped")));
    }
    for (code, ch) in channels {
        let group: ChannelGroup = code
            .parse()
            .map_err(|e: narrated_dataset::Error| bad(format!("{at}.{code}: {e}")))?;
        if ch.columns.len() != group.axes().len() {
            return Err(bad(format!(
                "{at}.{code}: {} columns, expected {}",
                ch.columns.len(),
                group.axes().len()
            )));
        }
        unit_scale(group, &ch.unit).ok_or_else(|| {
            bad(format!(
                "{at}.{code}.unit `{}` is not supported (acc, free_acc: m/s^2, g, mg; \
                 gyr: rad/s, deg/s, mdps; mag: any; quat: 1)",
                ch.unit
            ))
        })?;
        if !(ch.scale.is_finite() && ch.scale != 0.0) {
            return Err(bad(format!(
                "{at}.{code}.scale {}: expected a finite factor other than 0",
                ch.scale
            )));
        }
    }
    Ok(())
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

/// `time_unit` of ISO-8601-like datetimes.
const ISO8601: &str = "iso8601";

fn unit_scale(group: ChannelGroup, unit: &str) -> Option<f32> {
    const G: f32 = 9.80665;
    const DEG: f32 = std::f32::consts::PI / 180.0;
    Some(match (group, unit) {
        (ChannelGroup::Acc | ChannelGroup::FreeAcc, "m/s^2" | "m/s2" | "m/s²")
        | (ChannelGroup::Gyr, "rad/s")
        | (ChannelGroup::Quat, "1")
        | (ChannelGroup::Mag, _) => 1.0,
        (ChannelGroup::Acc | ChannelGroup::FreeAcc, "g") => G,
        (ChannelGroup::Acc | ChannelGroup::FreeAcc, "mg") => G * 1e-3,
        (ChannelGroup::Gyr, "deg/s" | "°/s" | "dps") => DEG,
        (ChannelGroup::Gyr, "mdps") => DEG * 1e-3,
        _ => return None,
    })
}

/// The byte offset of 0-based line `skip` of `text` (its length when shorter).
fn line_offset(text: &str, skip: usize) -> usize {
    if skip == 0 {
        return 0;
    }
    memchr::memchr_iter(b'\n', text.as_bytes())
        .nth(skip - 1)
        .map_or(text.len(), |i| i + 1)
}

/// Where a row's time comes from.
#[derive(Clone, Copy)]
enum Time {
    /// A column (its index) in a unit (seconds per unit).
    Column(usize, f64),
    /// The row's index at a declared rate, Hz.
    Rate(f64),
    /// A column of ISO-8601-like datetimes (its index).
    Datetime(usize),
}

/// The header's column names, looked up by the mapping.
struct Header<'a> {
    names: Vec<String>,
    line: usize,
    path: &'a Path,
}

impl Header<'_> {
    /// The index of column `name`; an error naming the header line when there is none.
    fn index(&self, name: &str) -> Result<usize> {
        self.names
            .iter()
            .position(|c| c == name)
            .ok_or_else(|| Error::Line {
                path: self.path.to_owned(),
                line: self.line,
                message: format!("no column `{name}`"),
            })
    }
}

/// One device's columns: per channel group (canonical order) the column indices and
/// the factor to SI units, and the stream being filled.
struct DeviceColumns {
    groups: Vec<(ChannelGroup, Vec<usize>, f32)>,
    raw: RawImu,
}

impl DeviceColumns {
    fn new(
        tag: String,
        channels: &BTreeMap<String, ChannelMap>,
        header: &Header<'_>,
        clock: Option<String>,
    ) -> Result<Self> {
        let mut groups: Vec<(ChannelGroup, Vec<usize>, f32)> = Vec::new();
        for (code, ch) in channels {
            let g: ChannelGroup = code.parse()?;
            let idx = ch
                .columns
                .iter()
                .map(|c| header.index(c))
                .collect::<Result<Vec<_>>>()?;
            groups.push((g, idx, ch.scale * unit_scale(g, &ch.unit).unwrap_or(1.0)));
        }
        groups.sort_by_key(|(g, _, _)| *g);
        let mut raw = RawImu {
            source: header.path.to_owned(),
            device: tag,
            clock,
            ..RawImu::default()
        };
        raw.groups = groups.iter().map(|(g, _, _)| *g).collect();
        for (g, _, _) in &groups {
            raw.source_units
                .insert(g.code().into(), channels[g.code()].unit.clone());
        }
        raw.columns = vec![Vec::new(); groups.iter().map(|(_, c, _)| c.len()).sum()];
        Ok(Self { groups, raw })
    }

    /// Appends one row's values (SI units); an unparsable cell is an error at `line`.
    fn push(&mut self, cells: &[&[u8]], header: &Header<'_>, line: usize) -> Result<()> {
        let mut finite = true;
        let mut c = 0;
        for (_, cols, scale) in &self.groups {
            for &k in cols {
                let text = cell(cells, k, header, line)?;
                let v = parse_f32(text).ok_or_else(|| Error::Line {
                    path: header.path.to_owned(),
                    line,
                    message: format!(
                        "value (`{}`): `{}` is not a number",
                        header.names[k],
                        String::from_utf8_lossy(text)
                    ),
                })? * scale;
                finite &= v.is_finite();
                self.raw.columns[c].push(v);
                c += 1;
            }
        }
        self.raw.stats.non_finite_rows += usize::from(!finite);
        self.raw.valid.push(finite);
        Ok(())
    }
}

/// Cell `k` of a row; a short row is an error at `line`.
fn cell<'c>(cells: &[&'c [u8]], k: usize, header: &Header<'_>, line: usize) -> Result<&'c [u8]> {
    cells.get(k).copied().ok_or_else(|| Error::Line {
        path: header.path.to_owned(),
        line,
        message: format!(
            "expected {} fields, found {}",
            header.names.len(),
            cells.len()
        ),
    })
}

/// A row's time in seconds (`index`: rows kept so far, for a declared rate).
fn row_time(
    time: Time,
    cells: &[&[u8]],
    header: &Header<'_>,
    line: usize,
    index: usize,
) -> Result<f64> {
    let (k, value, expected) = match time {
        Time::Rate(rate) => return Ok(index as f64 / rate),
        Time::Column(k, scale) => {
            let text = std::str::from_utf8(cell(cells, k, header, line)?).unwrap_or_default();
            (k, text.parse::<f64>().ok().map(|v| v * scale), "a number")
        }
        Time::Datetime(k) => {
            let text = std::str::from_utf8(cell(cells, k, header, line)?).unwrap_or_default();
            (
                k,
                parse_datetime(text),
                "a datetime like 2024-05-01 12:00:00.015",
            )
        }
    };
    value.ok_or_else(|| Error::Line {
        path: header.path.to_owned(),
        line,
        message: format!(
            "time (`{}`): `{}` is not {expected}",
            header.names[k],
            String::from_utf8_lossy(cells[k])
        ),
    })
}

/// The label code of a row, checked against the mapping.
fn label_code(
    map: &LabelMap,
    cells: &[&[u8]],
    k: usize,
    header: &Header<'_>,
    line: usize,
) -> Result<String> {
    let code = String::from_utf8_lossy(cell(cells, k, header, line)?).into_owned();
    if map.knows(&code) {
        return Ok(code);
    }
    Err(Error::Line {
        path: header.path.to_owned(),
        line,
        message: format!(
            "label (`{}`): code `{code}` is neither in labels.names nor unlabelled",
            header.names[k]
        ),
    })
}

/// Reads one CSV with `mapping`: a stream per device (the file stem's, or each of
/// `[devices]`), all on the file's clock; the label column goes with the first.
pub fn read(path: &Path, mapping: &CsvMapping) -> Result<Vec<RawImu>> {
    let text = fs_err::read_to_string(path)?;
    let skip = mapping.header_row - 1;
    let mut reader = csv::ReaderBuilder::new()
        .delimiter(mapping.delimiter as u8)
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(&text.as_bytes()[line_offset(&text, skip)..]);
    let mut records = reader.byte_records();
    // 1-based line of a record in the whole file.
    let line_of = |r: &csv::ByteRecord| skip + r.position().map_or(1, |p| p.line() as usize);
    let csv_err = |e: csv::Error| Error::Line {
        path: path.to_owned(),
        line: skip + e.position().map_or(1, |p| p.line() as usize),
        message: e.to_string(),
    };
    let first = records.next().ok_or_else(|| Error::File {
        path: path.to_owned(),
        message: format!("no header at line {}", mapping.header_row),
    })?;
    let first = first.map_err(csv_err)?;
    let header = Header {
        names: first
            .iter()
            .map(|c| String::from_utf8_lossy(c).into_owned())
            .collect(),
        line: line_of(&first),
        path,
    };
    let time = mapping.time(&header)?;
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let devices = mapping.device_list(&stem);
    let clock = (devices.len() > 1).then(|| path.display().to_string());
    let mut devs = devices
        .into_iter()
        .map(|(tag, channels)| DeviceColumns::new(tag, channels, &header, clock.clone()))
        .collect::<Result<Vec<_>>>()?;
    let label_col = mapping
        .labels
        .as_ref()
        .map(|l| header.index(&l.column))
        .transpose()?;
    let mut runs = Runs::default();
    let mut times: Vec<f64> = Vec::new();
    let mut duplicates = 0;
    for record in records {
        let record = record.map_err(csv_err)?;
        let n = line_of(&record);
        if record.iter().all(<[u8]>::is_empty) {
            continue;
        }
        let cells: Vec<&[u8]> = record.iter().collect();
        let t = row_time(time, &cells, &header, n, times.len())?;
        if let Some(&p) = times.last() {
            if t < p {
                return Err(Error::Line {
                    path: path.to_owned(),
                    line: n,
                    message: format!("time goes back from {p} s to {t} s"),
                });
            }
            if t == p {
                duplicates += 1;
                continue;
            }
        }
        for dev in &mut devs {
            dev.push(&cells, &header, n)?;
        }
        if let (Some(k), Some(map)) = (label_col, &mapping.labels) {
            runs.push(&label_code(map, &cells, k, &header, n)?, t);
        }
        times.push(t);
    }
    if times.is_empty() {
        return Err(Error::File {
            path: path.to_owned(),
            message: "no data rows".into(),
        });
    }
    let mut raws: Vec<RawImu> = devs
        .into_iter()
        .map(|d| finish(d.raw, &times, duplicates, time))
        .collect();
    if let Some(map) = &mapping.labels {
        let period = raws[0].stats.measured_rate_hz.map_or(0.0, |r| 1.0 / r);
        raws[0].labels = Some(Labels {
            map: map.clone(),
            runs: runs.finish(times[times.len() - 1] + period),
        });
    }
    Ok(raws)
}

/// A device's stream once every row is read: its times, rate, gaps and warnings.
fn finish(mut raw: RawImu, times: &[f64], duplicates: usize, time: Time) -> RawImu {
    if let Time::Rate(rate) = time {
        raw.stats.declared_rate_hz = Some(rate);
    }
    raw.device_time_s = times.to_vec();
    raw.counter = (0..times.len() as u64).collect();
    raw.stats.rows = times.len();
    raw.stats.duplicates = duplicates;
    raw.measure_rate();
    if let Some(rate) = raw.stats.measured_rate_hz {
        for w in times.windows(2) {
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
    if duplicates > 0 {
        raw.warnings.push(Warning {
            file: raw.source.display().to_string(),
            line: None,
            message: format!("{duplicates} rows with repeated times dropped"),
        });
    }
    raw
}

#[cfg(test)]
mod tests;
