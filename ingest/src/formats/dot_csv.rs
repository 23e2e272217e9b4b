//! Movella DOT CSV exports.
//!
//! The preamble varies by firmware (`sep=,`, `DeviceTag:`, `FirmwareVersion:`, ...), so the
//! header row is found by its `PacketCounter` token and every preamble line before it is
//! kept as metadata. Orientation comes as `Quat_W..Z` or `Euler_X..Z` (degrees, ZYX);
//! `FreeAcc_*`, `Acc_*`, `Gyr_*` (deg/s, converted to rad/s) and `Mag_*` are read when
//! present, other columns (`dq_*`, `dv_*`, ...) are ignored and listed in the metadata.
//! `PacketCounter` (16-bit) and `SampleTimeFine` (µs, 32-bit) are unwrapped; counter gaps
//! are dropped packets, repeated counters with repeated times are duplicates (dropped),
//! an all-zero row is skipped — each counted and reported.

use super::parse_f32;
use crate::raw::{Gap, RawImu, Warning};
use crate::{Error, Result};
use narrated_dataset::ChannelGroup;
use std::path::Path;

/// Reads one export.
pub fn read(path: &Path) -> Result<RawImu> {
    let bytes = fs_err::read(path)?;
    parse(&bytes, path)
}

const GROUPS: [(ChannelGroup, &[&str]); 4] = [
    (ChannelGroup::Acc, &["Acc_X", "Acc_Y", "Acc_Z"]),
    (
        ChannelGroup::FreeAcc,
        &["FreeAcc_X", "FreeAcc_Y", "FreeAcc_Z"],
    ),
    (ChannelGroup::Gyr, &["Gyr_X", "Gyr_Y", "Gyr_Z"]),
    (ChannelGroup::Mag, &["Mag_X", "Mag_Y", "Mag_Z"]),
];

/// Where each value of a row goes.
#[derive(Clone, Copy)]
enum Slot {
    Counter,
    Time,
    Value(usize),
    Euler(usize),
    Ignore,
}

fn lines(bytes: &[u8]) -> impl Iterator<Item = (usize, &[u8])> {
    let mut start = 0;
    let mut n = 0;
    std::iter::from_fn(move || {
        if start > bytes.len() {
            return None;
        }
        let end = memchr::memchr(b'\n', &bytes[start..]).map_or(bytes.len(), |i| start + i);
        let line = &bytes[start..end];
        start = end + 1;
        n += 1;
        Some((n, line.strip_suffix(b"\r").unwrap_or(line)))
    })
}

fn trim(s: &[u8]) -> &[u8] {
    // Fast path: the common field has nothing to trim.
    if let (Some(a), Some(b)) = (s.first(), s.last())
        && (a.is_ascii_alphanumeric() || *a == b'-')
        && (b.is_ascii_alphanumeric() || *b == b'.')
    {
        return s;
    }
    let s = s.strip_prefix(b"\xef\xbb\xbf").unwrap_or(s);
    let start = s
        .iter()
        .position(|b| !b.is_ascii_whitespace() && *b != b'"')
        .unwrap_or(s.len());
    let end = s
        .iter()
        .rposition(|b| !b.is_ascii_whitespace() && *b != b'"')
        .map_or(start, |e| e + 1);
    &s[start..end.max(start)]
}

/// Parses the bytes of one export; `path` names it in errors and warnings.
#[allow(clippy::too_many_lines)] // one pass: preamble, header, rows, unwrapping
pub fn parse(bytes: &[u8], path: &Path) -> Result<RawImu> {
    let file = path.display().to_string();
    let mut raw = RawImu {
        source: path.to_owned(),
        ..RawImu::default()
    };
    let mut it = lines(bytes);
    // Preamble up to the header row.
    let header = loop {
        let Some((n, line)) = it.next() else {
            return Err(Error::File {
                path: path.to_owned(),
                message: "no header row (a line starting with PacketCounter)".into(),
            });
        };
        let first = trim(line.split(|&b| b == b',').next().unwrap_or_default());
        if first == b"PacketCounter" {
            break (n, line);
        }
        let text = String::from_utf8_lossy(line);
        if let Some((k, v)) = text.split_once(',') {
            let key = k.trim().trim_end_matches(':').trim();
            if !key.is_empty() && key != "sep=" {
                raw.metadata
                    .insert(key.to_owned(), v.trim().trim_end_matches(',').to_owned());
            }
        }
    };
    raw.device = raw.metadata.get("DeviceTag").cloned().unwrap_or_else(|| {
        path.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    });
    raw.stats.declared_rate_hz = raw
        .metadata
        .get("OutputRate")
        .and_then(|r| r.trim_end_matches("Hz").trim().parse().ok());

    let names: Vec<String> = header
        .1
        .split(|&b| b == b',')
        .map(|c| String::from_utf8_lossy(trim(c)).into_owned())
        .collect();
    let col = |n: &str| names.iter().position(|c| c == n);
    let (Some(_), Some(_)) = (col("PacketCounter"), col("SampleTimeFine")) else {
        return Err(Error::Line {
            path: path.to_owned(),
            line: header.0,
            message: "header lacks SampleTimeFine".into(),
        });
    };
    let euler = ["Euler_X", "Euler_Y", "Euler_Z"];
    let mut slots = vec![Slot::Ignore; names.len()];
    slots[col("PacketCounter").unwrap_or_default()] = Slot::Counter;
    slots[col("SampleTimeFine").unwrap_or_default()] = Slot::Time;
    let mut n_values = 0;
    let quat = ["Quat_W", "Quat_X", "Quat_Y", "Quat_Z"];
    let mut euler_at = None;
    // A group with some of its columns is not read; say which column is missing.
    let partial = |cols: &[&str]| -> Option<String> {
        let missing: Vec<&str> = cols.iter().copied().filter(|c| col(c).is_none()).collect();
        (!missing.is_empty() && missing.len() < cols.len()).then(|| missing.join(", "))
    };
    for (group, cols) in GROUPS.iter().chain(std::iter::once(&(
        ChannelGroup::Quat,
        &["Quat_W", "Quat_X", "Quat_Y", "Quat_Z"][..],
    ))) {
        if let Some(missing) = partial(cols)
            && !(*group == ChannelGroup::Quat && euler.iter().all(|c| col(c).is_some()))
        {
            raw.warnings.push(Warning {
                file: file.clone(),
                line: Some(header.0),
                message: format!("the header lacks {missing}: the {group} columns are not read"),
            });
        }
    }
    for (group, cols) in GROUPS.iter().take(3) {
        if let Some(idx) = cols.iter().map(|c| col(c)).collect::<Option<Vec<_>>>() {
            raw.groups.push(*group);
            for i in idx {
                slots[i] = Slot::Value(n_values);
                n_values += 1;
            }
        }
    }
    if let Some(idx) = quat.iter().map(|c| col(c)).collect::<Option<Vec<_>>>() {
        raw.groups.push(ChannelGroup::Quat);
        for i in idx {
            slots[i] = Slot::Value(n_values);
            n_values += 1;
        }
    } else if let Some(idx) = euler.iter().map(|c| col(c)).collect::<Option<Vec<_>>>() {
        raw.groups.push(ChannelGroup::Quat);
        euler_at = Some(n_values);
        for (k, i) in idx.into_iter().enumerate() {
            slots[i] = Slot::Euler(k);
        }
        n_values += 4;
        raw.source_units
            .insert("quat".into(), "euler deg (ZYX)".into());
    }
    if let Some(idx) = GROUPS[3]
        .1
        .iter()
        .map(|c| col(c))
        .collect::<Option<Vec<_>>>()
    {
        raw.groups.push(ChannelGroup::Mag);
        for i in idx {
            slots[i] = Slot::Value(n_values);
            n_values += 1;
        }
    }
    if raw
        .groups
        .iter()
        .all(|g| matches!(g, ChannelGroup::Quat | ChannelGroup::Mag))
    {
        return Err(Error::Line {
            path: path.to_owned(),
            line: header.0,
            message: "no Acc_*, FreeAcc_* or Gyr_* columns".into(),
        });
    }
    let ignored: Vec<&str> = names
        .iter()
        .zip(&slots)
        .filter(|(_, s)| matches!(s, Slot::Ignore))
        .map(|(n, _)| n.as_str())
        .collect();
    if !ignored.is_empty() {
        raw.metadata
            .insert("ignored_columns".into(), ignored.join(","));
    }
    if raw.groups.contains(&ChannelGroup::Gyr) {
        raw.source_units.insert("gyr".into(), "deg/s".into());
    }
    // Canonical group order for the columns: reorder at the end.
    // Row-major while reading (one push per row), transposed once at the end.
    let mut flat: Vec<f32> = Vec::with_capacity(bytes.len() / 150 * n_values);
    let (mut prev_counter, mut prev_time): (Option<u64>, Option<u64>) = (None, None);
    let (mut counter_unwrapped, mut time_unwrapped) = (0u64, 0u64);
    let mut row_vals = vec![0f32; n_values];
    let mut eul = [0f32; 3];
    let total_lines = memchr::memchr_iter(b'\n', bytes).count() + 1;
    let mut resent: Option<Resent> = None;
    let mut resent_blocks: Vec<(usize, usize, usize)> = Vec::new();
    for (n, line) in it {
        if line.is_empty() || line.iter().all(u8::is_ascii_whitespace) {
            continue;
        }
        let (mut counter, mut time) = (None, None);
        let mut fields = 0;
        let mut bad: Option<String> = None;
        let mut non_finite = false;
        if let Some((c, t)) = fast_row(line, &slots, &mut row_vals, &mut eul) {
            counter = Some(c);
            time = Some(t);
            fields = slots.len();
        } else {
            for (i, field) in memchr::memchr_iter(b',', line)
                .chain(std::iter::once(line.len()))
                .scan(0usize, |from, to| {
                    let f = &line[*from..to];
                    *from = to + 1;
                    Some(f)
                })
                .enumerate()
            {
                fields += 1;
                let Some(slot) = slots.get(i) else { continue };
                let f = trim(field);
                match *slot {
                    Slot::Counter => counter = parse_u64(f),
                    Slot::Time => time = parse_u64(f),
                    Slot::Value(k) | Slot::Euler(k) => match parse_f32(f) {
                        Some(v) => {
                            non_finite |= !v.is_finite();
                            if let Slot::Euler(e) = *slot {
                                eul[e] = v;
                            } else {
                                row_vals[k] = v;
                            }
                        }
                        None if bad.is_none() => {
                            bad = Some(format!(
                                "column {} (`{}`): `{}` is not a number",
                                i + 1,
                                names[i],
                                String::from_utf8_lossy(f)
                            ));
                        }
                        None => {}
                    },
                    Slot::Ignore => {}
                }
            }
        }
        let last_line = n == total_lines && !bytes.ends_with(b"\n");
        let unparsed = fields < names.len() || bad.is_some() || counter.is_none() || time.is_none();
        if last_line {
            // The DOT app ends every row; a last row without its line end was cut short
            // (an interrupted copy), even when what is left of it still parses.
            raw.warnings.push(Warning {
                file: file.clone(),
                line: Some(n),
                message: if unparsed {
                    "truncated last row dropped".into()
                } else {
                    "last row has no line end (the file was cut short?): dropped".into()
                },
            });
            break;
        }
        if unparsed {
            let message = if fields < names.len() {
                format!("expected {} fields, found {fields}", names.len())
            } else if let Some(b) = bad {
                b
            } else {
                "PacketCounter and SampleTimeFine must be non-negative integers".into()
            };
            return Err(Error::Line {
                path: path.to_owned(),
                line: n,
                message,
            });
        }
        let (c, t) = (counter.unwrap_or_default(), time.unwrap_or_default());
        if c == 0 && t == 0 && row_vals.iter().chain(&eul).all(|v| *v == 0.0) {
            raw.stats.zero_rows += 1;
            raw.warnings.push(Warning {
                file: file.clone(),
                line: Some(n),
                message: "all-zero row skipped".into(),
            });
            continue;
        }
        if let Some(at) = euler_at {
            let q = euler_to_quat(eul);
            row_vals[at..at + 4].copy_from_slice(&q);
        }
        // Inside a re-sent block: rows that repeat the ones read after its first row.
        if let Some(block) = &mut resent {
            if block.next < raw.counter.len() && same_row(&raw, &flat, block.next, c, t, &row_vals)
            {
                block.next += 1;
                block.rows += 1;
                block.last_line = n;
                continue;
            }
            resent_blocks.push(
                resent
                    .take()
                    .map(|b| (b.first_line, b.last_line, b.rows))
                    .unwrap_or_default(),
            );
        }
        if let (Some(pc), Some(pt)) = (prev_counter, prev_time) {
            let dc = (c.wrapping_sub(pc)) & 0xFFFF;
            let dt = (t.wrapping_sub(pt)) & 0xFFFF_FFFF;
            if dt >= 1 << 31 {
                // A Bluetooth re-send writes a block of packets again: the same counter,
                // time and values as a row already read. Anything else going back is a
                // clock reset or reordered rows.
                if let Some(k) = repeated_row(&raw, &flat, c, t, &row_vals) {
                    resent = Some(Resent {
                        next: k + 1,
                        first_line: n,
                        last_line: n,
                        rows: 1,
                    });
                    continue;
                }
                return Err(Error::Line {
                    path: path.to_owned(),
                    line: n,
                    message: format!(
                        "SampleTimeFine goes back from {pt} to {t} µs (clock reset or rows out of order)"
                    ),
                });
            }
            if dc == 0 && dt == 0 {
                raw.stats.duplicates += 1;
                continue;
            }
            if dt == 0 {
                return Err(Error::Line {
                    path: path.to_owned(),
                    line: n,
                    message: format!("SampleTimeFine {t} repeats with a new PacketCounter"),
                });
            }
            if dc > 1 {
                raw.stats.gaps.push(Gap {
                    after_counter: counter_unwrapped,
                    missing: dc - 1,
                });
                raw.stats.dropped_packets += dc - 1;
            }
            if dt > 60_000_000 {
                raw.warnings.push(Warning {
                    file: file.clone(),
                    line: Some(n),
                    message: format!("device clock jumps {:.1} s forward", dt as f64 / 1e6),
                });
            }
            counter_unwrapped += dc;
            time_unwrapped += dt;
        } else {
            counter_unwrapped = c;
            time_unwrapped = t;
        }
        prev_counter = Some(c);
        prev_time = Some(t);
        if non_finite {
            raw.stats.non_finite_rows += 1;
        }
        raw.valid.push(!non_finite);
        raw.counter.push(counter_unwrapped);
        raw.device_time_s.push(time_unwrapped as f64 * 1e-6);
        flat.extend_from_slice(&row_vals);
        raw.stats.rows += 1;
    }
    if raw.stats.non_finite_rows > 0 {
        raw.warnings.push(Warning {
            file: file.clone(),
            line: None,
            message: format!(
                "{} rows with NaN/inf values masked",
                raw.stats.non_finite_rows
            ),
        });
    }
    if raw.stats.duplicates > 0 {
        raw.warnings.push(Warning {
            file: file.clone(),
            line: None,
            message: format!("{} duplicated packets dropped", raw.stats.duplicates),
        });
    }
    resent_blocks.extend(resent.map(|b| (b.first_line, b.last_line, b.rows)));
    for (first, last, rows) in resent_blocks {
        raw.stats.duplicates += rows;
        raw.warnings.push(Warning {
            file: file.clone(),
            line: Some(first),
            message: format!(
                "lines {first}–{last} repeat {rows} packets already read (a re-sent block): dropped"
            ),
        });
    }
    if raw.is_empty() {
        return Err(Error::File {
            path: path.to_owned(),
            message: "no data rows".into(),
        });
    }
    let rows = raw.len();
    // Transposed in blocks that stay in cache.
    let mut values: Vec<Vec<f32>> = (0..n_values).map(|_| Vec::with_capacity(rows)).collect();
    for block in flat.chunks(4096 * n_values.max(1)) {
        for (c, col) in values.iter_mut().enumerate() {
            col.extend(block.chunks_exact(n_values).map(|row| row[c]));
        }
    }
    drop(flat);
    // Gyroscope deg/s → rad/s; reorder columns canonically (acc, free_acc, gyr, quat, mag).
    let mut order: Vec<(ChannelGroup, Vec<Vec<f32>>)> = Vec::new();
    let mut offset = 0;
    for g in &raw.groups {
        let width = g.axes().len();
        let mut cols: Vec<Vec<f32>> = values[offset..offset + width].to_vec();
        if *g == ChannelGroup::Gyr {
            for c in &mut cols {
                for v in c.iter_mut() {
                    *v = v.to_radians();
                }
            }
        }
        order.push((*g, cols));
        offset += width;
    }
    order.sort_by_key(|(g, _)| *g);
    raw.groups = order.iter().map(|(g, _)| *g).collect();
    raw.columns = order.into_iter().flat_map(|(_, c)| c).collect();
    raw.measure_rate();
    Ok(raw)
}

/// A block of rows being read a second time.
struct Resent {
    /// Index of the stored row the next repeated row would match.
    next: usize,
    first_line: usize,
    last_line: usize,
    rows: usize,
}

/// How far back a re-sent block may start, rows.
const RESEND_LOOKBACK: usize = 4096;

/// Whether stored row `k` has the wrapped counter `c`, time `t` and `values`.
fn same_row(raw: &RawImu, flat: &[f32], k: usize, c: u64, t: u64, values: &[f32]) -> bool {
    let n = values.len();
    raw.counter[k] & 0xFFFF == c
        && ((raw.device_time_s[k] * 1e6).round() as u64) & 0xFFFF_FFFF == t
        && flat[k * n..(k + 1) * n]
            .iter()
            .zip(values)
            .all(|(a, b)| a.to_bits() == b.to_bits())
}

/// The stored row (among the last [`RESEND_LOOKBACK`]) that this row repeats exactly.
fn repeated_row(raw: &RawImu, flat: &[f32], c: u64, t: u64, values: &[f32]) -> Option<usize> {
    let rows = raw.counter.len();
    (rows.saturating_sub(RESEND_LOOKBACK)..rows)
        .rev()
        .find(|&k| same_row(raw, flat, k, c, t, values))
}

const INV_POW10: [f64; 19] = [
    1e0, 1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12, 1e-13, 1e-14,
    1e-15, 1e-16, 1e-17, 1e-18,
];

/// The common row in one pass: plain integers and `-?digits[.digits]` numbers, exactly
/// one per header column. Anything else returns `None` and the row takes the careful path,
/// which produces the precise error or warning.
#[inline]
fn fast_row(
    line: &[u8],
    slots: &[Slot],
    vals: &mut [f32],
    eul: &mut [f32; 3],
) -> Option<(u64, u64)> {
    let n = line.len();
    let mut i = 0;
    let (mut counter, mut time) = (0, 0);
    for (k, slot) in slots.iter().enumerate() {
        if k > 0 {
            if i >= n || line[i] != b',' {
                return None;
            }
            i += 1;
        }
        match *slot {
            Slot::Counter | Slot::Time => {
                let start = i;
                let mut v = 0u64;
                while i < n && line[i].is_ascii_digit() && i - start < 19 {
                    v = v * 10 + u64::from(line[i] - b'0');
                    i += 1;
                }
                if i == start {
                    return None;
                }
                if matches!(slot, Slot::Counter) {
                    counter = v;
                } else {
                    time = v;
                }
            }
            Slot::Value(idx) | Slot::Euler(idx) => {
                let neg = i < n && line[i] == b'-';
                if neg {
                    i += 1;
                }
                let start = i;
                let mut int = 0u64;
                while i < n && line[i].is_ascii_digit() && i - start < 18 {
                    int = int * 10 + u64::from(line[i] - b'0');
                    i += 1;
                }
                if i == start {
                    return None;
                }
                let mut v = int as i64 as f64;
                if i < n && line[i] == b'.' {
                    i += 1;
                    let fs = i;
                    let mut frac = 0u64;
                    while i < n && line[i].is_ascii_digit() && i - fs < 18 {
                        frac = frac * 10 + u64::from(line[i] - b'0');
                        i += 1;
                    }
                    v += frac as i64 as f64 * INV_POW10[i - fs];
                }
                let v = if neg { -v } else { v } as f32;
                if let Slot::Euler(e) = *slot {
                    eul[e] = v;
                } else {
                    vals[idx] = v;
                }
            }
            Slot::Ignore => {
                while i < n && line[i] != b',' {
                    i += 1;
                }
            }
        }
    }
    (i == n).then_some((counter, time))
}

/// A non-negative decimal integer.
fn parse_u64(s: &[u8]) -> Option<u64> {
    if s.is_empty() || s.len() > 19 {
        return None;
    }
    s.iter().try_fold(0u64, |acc, &b| {
        b.is_ascii_digit().then(|| acc * 10 + u64::from(b - b'0'))
    })
}

/// Movella's Euler angles (roll X, pitch Y, yaw Z, degrees, applied Z·Y·X) as (w, x, y, z).
fn euler_to_quat(e: [f32; 3]) -> [f32; 4] {
    let (r, p, y) = (
        f64::from(e[0]).to_radians() * 0.5,
        f64::from(e[1]).to_radians() * 0.5,
        f64::from(e[2]).to_radians() * 0.5,
    );
    let (sr, cr) = r.sin_cos();
    let (sp, cp) = p.sin_cos();
    let (sy, cy) = y.sin_cos();
    [
        (cr * cp * cy + sr * sp * sy) as f32,
        (sr * cp * cy - cr * sp * sy) as f32,
        (cr * sp * cy + sr * cp * sy) as f32,
        (cr * cp * sy - sr * sp * cy) as f32,
    ]
}

#[cfg(test)]
mod tests;
