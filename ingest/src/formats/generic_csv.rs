//! Any lab's CSV exports, described by a small TOML mapping (`imu_format.toml` in the raw
//! session folder):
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
//! The device id is the file stem (map it in `sensors.toml`). Without a packet counter,
//! repeated times are duplicates (dropped) and intervals over 1.5 sampling periods are gaps.
//! Files without a time column (UCI HAPT's raw files are such) declare their rate instead:
//! each data row is one sample, the first at 0 s, so no gap can be detected and none is
//! reported; a mapping names either a time column and its unit or a rate, never both.
//! Cells are read by the `csv` crate (RFC 4180: quoted cells may hold the delimiter,
//! quotes and line breaks); lines above `header_row` are skipped unread, since exports
//! often put free-form metadata there.

use super::labels::{LabelMap, Runs};
use super::parse_f32;
use crate::raw::{Gap, Labels, RawImu, Warning};
use crate::{Error, Result};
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
    /// Channel groups by code.
    pub channels: BTreeMap<String, ChannelMap>,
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
            (Some(_), Some(unit), None) => {
                time_scale(unit)
                    .ok_or_else(|| bad(format!("time_unit `{unit}`: expected s, ms, us or ns")))?;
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
                    "channels.{code}.unit `{}` is not supported (acc, free_acc: m/s^2, g, mg; \
                     gyr: rad/s, deg/s, mdps; mag: any; quat: 1)",
                    ch.unit
                ))
            })?;
            if !(ch.scale.is_finite() && ch.scale != 0.0) {
                return Err(bad(format!(
                    "channels.{code}.scale {}: expected a finite factor other than 0",
                    ch.scale
                )));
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

/// Seconds since 1970-01-01 (or since midnight, without a date) of
/// `[YYYY-MM-DD[T| ]]hh:mm:ss[.fraction][Z|±hh:mm]`; `None` when it is not that.
fn parse_datetime(text: &str) -> Option<f64> {
    let text = text.trim();
    let (date, rest) = match text.find(['T', ' ']) {
        Some(10) => (Some(&text[..10]), &text[11..]),
        _ => (None, text),
    };
    let days = match date {
        Some(d) => {
            let mut parts = d.split('-');
            let y: i64 = parts.next()?.parse().ok()?;
            let m: i64 = parts.next()?.parse().ok()?;
            let day: i64 = parts.next()?.parse().ok()?;
            if parts.next().is_some() || !(1..=12).contains(&m) || !(1..=31).contains(&day) {
                return None;
            }
            days_from_civil(y, m, day)
        }
        None => 0,
    };
    let (clock, offset_s) = match rest.find(['Z', '+', '-']) {
        Some(i) if &rest[i..] == "Z" => (&rest[..i], 0.0),
        Some(i) => {
            let sign = if rest.as_bytes()[i] == b'-' {
                -1.0
            } else {
                1.0
            };
            let (h, m) = rest[i + 1..].split_once(':')?;
            let h: f64 = h.parse().ok()?;
            let m: f64 = m.parse().ok()?;
            (&rest[..i], sign * (h * 3600.0 + m * 60.0))
        }
        None => (rest, 0.0),
    };
    let mut hms = clock.split(':');
    let h: u32 = hms.next()?.parse().ok()?;
    let m: u32 = hms.next()?.parse().ok()?;
    let s: f64 = hms.next()?.parse().ok()?;
    if hms.next().is_some() || h > 23 || m > 59 || !(0.0..61.0).contains(&s) {
        return None;
    }
    Some(days as f64 * 86_400.0 + f64::from(h * 3600 + m * 60) + s - offset_s)
}

/// Days from 1970-01-01 to a proleptic Gregorian date (Howard Hinnant's algorithm).
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let doy = (153 * (m + if m > 2 { -3 } else { 9 }) + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// Reads one CSV with `mapping`.
#[allow(clippy::too_many_lines)] // header, rows, then gaps: one pass each
pub fn read(path: &Path, mapping: &CsvMapping) -> Result<RawImu> {
    let text = fs_err::read_to_string(path)?;
    let file = path.display().to_string();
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
    let header = match records.next() {
        Some(r) => r.map_err(csv_err)?,
        None => {
            return Err(Error::File {
                path: path.to_owned(),
                message: format!("no header at line {}", mapping.header_row),
            });
        }
    };
    let header_line = line_of(&header);
    let names: Vec<String> = header
        .iter()
        .map(|c| String::from_utf8_lossy(c).into_owned())
        .collect();
    let col = |n: &str| {
        names
            .iter()
            .position(|c| *c == n)
            .ok_or_else(|| Error::Line {
                path: path.to_owned(),
                line: header_line,
                message: format!("no column `{n}`"),
            })
    };
    let time = match (&mapping.time_column, mapping.sample_rate_hz) {
        (Some(name), _) if mapping.time_unit.as_deref() == Some(ISO8601) => {
            Time::Datetime(col(name)?)
        }
        (Some(name), _) => Time::Column(
            col(name)?,
            mapping
                .time_unit
                .as_deref()
                .and_then(time_scale)
                .unwrap_or(1.0),
        ),
        (None, rate) => Time::Rate(rate.unwrap_or(1.0)),
    };
    let mut groups: Vec<(ChannelGroup, Vec<usize>, f32)> = Vec::new();
    for (code, ch) in &mapping.channels {
        let g: ChannelGroup = code.parse()?;
        let idx = ch
            .columns
            .iter()
            .map(|c| col(c))
            .collect::<Result<Vec<_>>>()?;
        groups.push((g, idx, ch.scale * unit_scale(g, &ch.unit).unwrap_or(1.0)));
    }
    groups.sort_by_key(|(g, _, _)| *g);
    let label_col = mapping
        .labels
        .as_ref()
        .map(|l| col(&l.column))
        .transpose()?;
    let mut runs = Runs::default();
    let mut raw = RawImu {
        source: path.to_owned(),
        device: path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default(),
        ..RawImu::default()
    };
    raw.groups = groups.iter().map(|(g, _, _)| *g).collect();
    if let Time::Rate(rate) = time {
        raw.stats.declared_rate_hz = Some(rate);
    }
    for (g, _, _) in &groups {
        let unit = &mapping.channels[g.code()].unit;
        raw.source_units.insert(g.code().into(), unit.clone());
    }
    let width: usize = groups.iter().map(|(_, c, _)| c.len()).sum();
    raw.columns = vec![Vec::new(); width];
    let mut prev_t: Option<f64> = None;
    for record in records {
        let record = record.map_err(csv_err)?;
        let n = line_of(&record);
        if record.iter().all(<[u8]>::is_empty) {
            continue;
        }
        let cells: Vec<&[u8]> = record.iter().collect();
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
        let t = match time {
            Time::Column(k, _) | Time::Datetime(k) => {
                let t_text = cells.get(k).copied().unwrap_or_default();
                let text = std::str::from_utf8(t_text).unwrap_or_default();
                let (value, expected) = match time {
                    Time::Column(_, scale) => {
                        (text.parse::<f64>().ok().map(|v| v * scale), "a number")
                    }
                    _ => (
                        parse_datetime(text),
                        "a datetime like 2024-05-01 12:00:00.015",
                    ),
                };
                value.ok_or_else(|| Error::Line {
                    path: path.to_owned(),
                    line: n,
                    message: format!(
                        "time (`{}`): `{}` is not {expected}",
                        names[k],
                        String::from_utf8_lossy(t_text)
                    ),
                })?
            }
            Time::Rate(rate) => raw.device_time_s.len() as f64 / rate,
        };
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
        if let (Some(k), Some(map)) = (label_col, &mapping.labels) {
            let code = String::from_utf8_lossy(cells.get(k).copied().unwrap_or_default());
            if !map.knows(&code) {
                return Err(Error::Line {
                    path: path.to_owned(),
                    line: n,
                    message: format!(
                        "label (`{}`): code `{code}` is neither in labels.names nor unlabelled",
                        names[k]
                    ),
                });
            }
            runs.push(&code, t);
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
    if let Some(map) = &mapping.labels {
        let last = raw.device_time_s.last().copied().unwrap_or_default();
        let period = raw.stats.measured_rate_hz.map_or(0.0, |r| 1.0 / r);
        raw.labels = Some(Labels {
            map: map.clone(),
            runs: runs.finish(last + period),
        });
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::fmt::Write as _;

    fn mapping(delimiter: char, header_row: usize) -> CsvMapping {
        toml::from_str(&format!(
            "delimiter = \"{delimiter}\"\nheader_row = {header_row}\ntime_column = \"t, ms\"\n\
             time_unit = \"ms\"\n[channels.acc]\ncolumns = [\"ax\", \"ay\", \"az\"]\nunit = \"g\"\n"
        ))
        .unwrap()
    }

    #[test]
    fn quoted_cells_and_metadata_lines_above_the_header() {
        // Split by hand, the quoted header name holding the delimiter was two columns, and
        // the metadata line's unbalanced quote would have swallowed the file.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("wrist.csv");
        let text = "exported by \"lab tool, v2\nsubject: 7\n\"t, ms\",ax,ay,az,note\n\
                    0,0,0,1,\"start, sitting\"\n33.3,0,0,1,\"two\nlines\"\n\n66.7,0,0,1,\n";
        fs_err::write(&path, text).unwrap();
        let raw = read(&path, &mapping(',', 3)).unwrap();
        assert_eq!(raw.stats.rows, 3);
        assert!((raw.device_time_s[2] - 0.0667).abs() < 1e-9);
        assert!(
            (raw.columns[2][1] - 9.806_65).abs() < 1e-4,
            "{:?}",
            raw.columns
        );

        let bad = "\"t, ms\";ax;ay;az\n0;0;0;1\n33;0;x;1\n";
        fs_err::write(&path, bad).unwrap();
        let err = read(&path, &mapping(';', 1)).unwrap_err().to_string();
        assert!(err.contains("wrist.csv:3") && err.contains("`x`"), "{err}");
    }

    #[test]
    fn a_file_without_a_time_column_declares_its_rate() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("phone.csv");
        fs_err::write(
            &path,
            "acc-x,acc-y,acc-z,label\n0.9,-0.1,0.5,-1\n0.9,-0.1,0.5,-1\n1,0,0,5\n",
        )
        .unwrap();
        let mapping_path = dir.path().join("imu_format.toml");
        let write = |text: &str| fs_err::write(&mapping_path, text).unwrap();
        let acc = "[channels.acc]\ncolumns = [\"acc-x\", \"acc-y\", \"acc-z\"]\nunit = \"g\"\n";
        write(&format!("sample_rate_hz = 50.0\n{acc}"));
        let raw = read(&path, &CsvMapping::load(&mapping_path).unwrap()).unwrap();
        assert_eq!(raw.device_time_s, vec![0.0, 0.02, 0.04]);
        assert_eq!(raw.stats.measured_rate_hz.map(f64::round), Some(50.0));
        assert_eq!(raw.stats.declared_rate_hz, Some(50.0));
        assert!(raw.stats.gaps.is_empty() && raw.warnings.is_empty());

        for (text, needle) in [
            (
                format!("sample_rate_hz = 50.0\ntime_column = \"t\"\ntime_unit = \"s\"\n{acc}"),
                "either time_column",
            ),
            (acc.to_owned(), "either time_column"),
            (format!("sample_rate_hz = 0.0\n{acc}"), "rate > 0"),
            (format!("time_column = \"t\"\n{acc}"), "needs a time_unit"),
        ] {
            write(&text);
            let err = CsvMapping::load(&mapping_path).unwrap_err().to_string();
            assert!(
                err.contains("imu_format.toml") && err.contains(needle),
                "{err}"
            );
        }
    }

    #[test]
    fn datetimes_with_or_without_a_date_and_zone() {
        let at = |s: &str| parse_datetime(s);
        assert_eq!(at("1970-01-01 00:04:40.015"), Some(280.015));
        assert_eq!(at("00:04:40.015"), Some(280.015));
        assert_eq!(at("1970-01-02T00:00:00Z"), Some(86_400.0));
        assert_eq!(at("2000-03-01T01:00:00+01:00"), Some(951_868_800.0));
        assert_eq!(at("2000-03-01 00:00:00"), Some(951_868_800.0));
        for bad in [
            "",
            "12:00",
            "25:00:00",
            "2000-13-01 00:00:00",
            "1.5",
            "2000-01-01",
        ] {
            assert_eq!(at(bad), None, "{bad}");
        }
    }

    #[test]
    fn a_public_layout_reads_as_it_is_milli_g_and_a_datetime_clock() {
        // 64 Hz with times rounded to the millisecond, values in milli-g: the median step
        // (16 ms) would say 62.5 Hz.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("wrist.csv");
        let mut text = String::from("time,x,y,z\n");
        for k in 0..640u32 {
            let ms = (f64::from(k) * 1000.0 / 64.0).round() as u32 + 280_000;
            let _ = writeln!(
                text,
                "1970-01-01 00:{:02}:{:02}.{:03},0,0,1000",
                ms / 60_000,
                ms / 1000 % 60,
                ms % 1000
            );
        }
        fs_err::write(&path, &text).unwrap();
        let mapping: CsvMapping = toml::from_str(
            "time_column = \"time\"\ntime_unit = \"iso8601\"\n[channels.acc]\n\
             columns = [\"x\", \"y\", \"z\"]\nunit = \"mg\"\n",
        )
        .unwrap();
        let raw = read(&path, &mapping).unwrap();
        assert_eq!(raw.stats.rows, 640);
        assert!((raw.device_time_s[0] - 280.0).abs() < 1e-9);
        assert!((raw.stats.measured_rate_hz.unwrap() - 64.0).abs() < 0.05);
        assert!(raw.stats.gaps.is_empty());
        assert!((raw.columns[2][0] - 9.806_65).abs() < 1e-4);

        // Raw counts with a scale; a cell that is no datetime names its line and column.
        let mapping: CsvMapping = toml::from_str(
            "time_column = \"time\"\ntime_unit = \"iso8601\"\n[channels.acc]\n\
             columns = [\"x\", \"y\", \"z\"]\nunit = \"g\"\nscale = 0.001\n",
        )
        .unwrap();
        assert!((read(&path, &mapping).unwrap().columns[2][5] - 9.806_65).abs() < 1e-4);
        fs_err::write(&path, text.replacen("1970-01-01 00:04:40.016", "soon", 1)).unwrap();
        let err = read(&path, &mapping).unwrap_err().to_string();
        assert!(
            err.contains("wrist.csv:3") && err.contains("`soon`"),
            "{err}"
        );
    }
}
