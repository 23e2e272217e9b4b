//! ROS 2 IMU recordings in MCAP: `sensor_msgs/msg/Imu` messages, CDR- or JSON-encoded,
//! one topic per sensor. Read through the summary's chunk index when the file has one
//! (each chunk's CRC checked by the mcap crate), streamed record by record when not.
//! A covariance whose first element is −1 marks its field as absent (REP 145), so such a
//! group is left out rather than filled with zeros. Times are message log times, on the
//! recording device's clock; sequence numbers play the role of packet counters.
//!
//! Before the mcap crate sees the bytes, every chunk's sizes are checked (`check_chunks`):
//! the crate reserves buffers from sizes it has not yet checked, and corrupt ones made it
//! panic or abort on allocation — found by the mutation fuzzing of
//! `tests/fuzz_readers.rs`. A panic the checks miss is caught and reported as the file's.

use crate::raw::{Gap, RawImu, Warning};
use crate::{Error, Result};
use mcap::{Message, MessageStream, Summary};
use narrated_dataset::ChannelGroup;
use std::collections::BTreeMap;
use std::path::Path;

/// One decoded IMU message.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Imu {
    quat_wxyz: [f64; 4],
    gyr: [f64; 3],
    acc: [f64; 3],
    has: [bool; 3], // orientation, angular velocity, linear acceleration
}

/// Little- or big-endian CDR with alignment relative to the payload start.
struct Cdr<'a> {
    b: &'a [u8],
    pos: usize,
    le: bool,
}

impl<'a> Cdr<'a> {
    fn new(b: &'a [u8]) -> Option<Self> {
        let le = match b.get(..2)? {
            [0x00, 0x01 | 0x03] => true,
            [0x00, 0x00 | 0x02] => false,
            _ => return None,
        };
        Some(Self { b, pos: 4, le })
    }

    fn take<const N: usize>(&mut self) -> Option<[u8; N]> {
        let pad = (N - (self.pos - 4) % N) % N;
        self.pos += pad;
        let bytes: [u8; N] = self.b.get(self.pos..self.pos + N)?.try_into().ok()?;
        self.pos += N;
        Some(bytes)
    }

    fn u32(&mut self) -> Option<u32> {
        let b = self.take::<4>()?;
        Some(if self.le {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        })
    }

    fn f64(&mut self) -> Option<f64> {
        let b = self.take::<8>()?;
        Some(if self.le {
            f64::from_le_bytes(b)
        } else {
            f64::from_be_bytes(b)
        })
    }

    fn skip_string(&mut self) -> Option<()> {
        let n = self.u32()? as usize;
        self.pos = self.pos.checked_add(n).filter(|p| *p <= self.b.len())?;
        Some(())
    }
}

fn decode_cdr(data: &[u8]) -> Option<Imu> {
    let mut c = Cdr::new(data)?;
    c.u32()?; // stamp.sec
    c.u32()?; // stamp.nanosec
    c.skip_string()?;
    let mut v = [0.0f64; 10];
    let mut cov0 = [0.0f64; 3];
    for (g, n) in [(0usize, 4usize), (1, 3), (2, 3)] {
        let start = [0, 4, 7][g];
        for k in 0..n {
            v[start + k] = c.f64()?;
        }
        cov0[g] = c.f64()?;
        for _ in 0..8 {
            c.f64()?;
        }
    }
    Some(Imu {
        quat_wxyz: [v[3], v[0], v[1], v[2]],
        gyr: [v[4], v[5], v[6]],
        acc: [v[7], v[8], v[9]],
        has: cov0.map(|c| c != -1.0),
    })
}

fn decode_json(data: &[u8]) -> Option<Imu> {
    let j: serde_json::Value = serde_json::from_slice(data).ok()?;
    let vec3 = |k: &str| -> Option<[f64; 3]> {
        Some([
            j[k]["x"].as_f64()?,
            j[k]["y"].as_f64()?,
            j[k]["z"].as_f64()?,
        ])
    };
    let cov = |k: &str| {
        j[k].get(0)
            .and_then(serde_json::Value::as_f64)
            .unwrap_or(0.0)
            != -1.0
    };
    let o = &j["orientation"];
    Some(Imu {
        quat_wxyz: [
            o["w"].as_f64().unwrap_or(1.0),
            o["x"].as_f64().unwrap_or(0.0),
            o["y"].as_f64().unwrap_or(0.0),
            o["z"].as_f64().unwrap_or(0.0),
        ],
        gyr: vec3("angular_velocity")?,
        acc: vec3("linear_acceleration")?,
        has: [
            cov("orientation_covariance") && o.is_object(),
            cov("angular_velocity_covariance"),
            cov("linear_acceleration_covariance"),
        ],
    })
}

#[derive(Default)]
struct Topic {
    encoding: String,
    frame_id: Option<String>,
    messages: Vec<(u64, u32, Imu)>,
    undecodable: usize,
    /// The latest log time seen in file order, and the first backwards jump beyond
    /// [`RESET_S`] (from, to), if any.
    latest: u64,
    reset: Option<(u64, u64)>,
}

/// A log time going back more than this in file order is a recorder clock reset, not
/// the jitter of a multi-threaded writer (which sorting by log time absorbs), seconds.
const RESET_S: f64 = 1.0;

/// Largest ratio of a chunk's declared uncompressed size to its compressed size accepted
/// (zstd and lz4 on IMU messages stay near 5–10; uncompressed chunks are 1).
pub const MAX_CHUNK_RATIO: u64 = 1024;

/// Walks the top-level records (`opcode u8, length u64, content`) and checks every chunk
/// (opcode 0x06): its declared uncompressed size against its compressed size, then — zstd
/// chunks decompressed into at most that size — that every record inside fits the chunk.
/// The mcap crate reserves buffers from both numbers before it checks them, so a corrupt
/// header or record length made it panic or abort on allocation (found by the mutation
/// fuzzing of `tests/fuzz_readers.rs`). `Err((offset, why))` for the first bad chunk; a
/// file cut short ends the walk (the mcap crate reports it).
fn check_chunks(bytes: &[u8]) -> std::result::Result<(), (usize, String)> {
    const MAGIC: usize = 8;
    let mut at = MAGIC;
    while let (Some(&op), Some(len)) = (bytes.get(at), u64_at(bytes, at + 1)) {
        let content = at + 9;
        let Some(end) = usize::try_from(len)
            .ok()
            .and_then(|l| content.checked_add(l))
        else {
            return Err((at, format!("record length {len} is beyond the file")));
        };
        if op == 0x06 {
            check_chunk(bytes.get(content..end.min(bytes.len())).unwrap_or_default())
                .map_err(|why| (at, why))?;
        }
        at = end;
    }
    Ok(())
}

fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    let s = b.get(at..at.checked_add(8)?)?;
    Some(u64::from_le_bytes(s.try_into().ok()?))
}

fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    let s = b.get(at..at.checked_add(4)?)?;
    Some(u32::from_le_bytes(s.try_into().ok()?))
}

/// One chunk's content: start u64, end u64, uncompressed size u64, crc u32, compression
/// (u32 length + name), records (u64 length + bytes). A chunk cut short passes (the mcap
/// crate reports it).
fn check_chunk(c: &[u8]) -> std::result::Result<(), String> {
    let (Some(size), Some(name_len)) = (u64_at(c, 16), u32_at(c, 28)) else {
        return Ok(());
    };
    let name_end = 32 + name_len as usize;
    let (Some(name), Some(records_len)) = (c.get(32..name_end), u64_at(c, name_end)) else {
        return Ok(());
    };
    if size > records_len.max(1).saturating_mul(MAX_CHUNK_RATIO) {
        return Err(format!(
            "declares {size} uncompressed bytes for {records_len} compressed: a corrupt chunk \
             header"
        ));
    }
    let records = c.get(name_end + 8..).unwrap_or_default();
    let records = &records[..records.len().min(records_len as usize)];
    let plain;
    let inner: &[u8] = match name {
        b"" => records,
        b"zstd" => {
            plain = zstd::bulk::decompress(records, size as usize)
                .map_err(|e| format!("zstd data does not decompress to its {size} bytes: {e}"))?;
            &plain
        }
        _ => return Ok(()), // the crate refuses what it cannot decompress
    };
    let mut at = 0;
    while at < inner.len() {
        let Some(len) = u64_at(inner, at + 1) else {
            return Err(format!(
                "a record cut short at byte {at} of the chunk's data"
            ));
        };
        match usize::try_from(len)
            .ok()
            .and_then(|l| (at + 9).checked_add(l))
        {
            Some(end) if end <= inner.len() => at = end,
            _ => {
                return Err(format!(
                    "a record at byte {at} of the chunk's data claims {len} bytes, more than \
                     the chunk holds"
                ));
            }
        }
    }
    Ok(())
}

/// Reads every IMU topic of an MCAP file, one [`RawImu`] per topic.
#[allow(clippy::too_many_lines)] // read (indexed or streamed), then assemble each topic
pub fn read(path: &Path) -> Result<Vec<RawImu>> {
    let bytes = fs_err::read(path)?;
    check_chunks(&bytes).map_err(|(offset, message)| Error::File {
        path: path.to_owned(),
        message: format!("chunk at byte offset {offset}: {message}"),
    })?;
    let file = path.display().to_string();
    let mut topics: BTreeMap<String, Topic> = BTreeMap::new();
    let mut skipped: BTreeMap<String, String> = BTreeMap::new();
    let mut visit = |m: Message<'_>| {
        let schema = m.channel.schema.as_ref().map_or("", |s| s.name.as_str());
        if !matches!(schema, "sensor_msgs/msg/Imu" | "sensor_msgs/Imu") {
            skipped.insert(m.channel.topic.clone(), schema.to_owned());
            return;
        }
        let t = topics.entry(m.channel.topic.clone()).or_default();
        t.encoding.clone_from(&m.channel.message_encoding);
        t.frame_id = m.channel.metadata.get("frame_id").cloned();
        let decoded = match m.channel.message_encoding.as_str() {
            "cdr" => decode_cdr(&m.data),
            "json" => decode_json(&m.data),
            _ => None,
        };
        if t.reset.is_none() && (t.latest as f64 - m.log_time as f64) * 1e-9 > RESET_S {
            t.reset = Some((t.latest, m.log_time));
        }
        t.latest = t.latest.max(m.log_time);
        match decoded {
            Some(imu) => t.messages.push((m.log_time, m.sequence, imu)),
            None => t.undecodable += 1,
        }
    };
    // The mcap crate can panic on a corrupt compressed chunk (a reservation computed
    // from a size the data contradicts); that is this file's defect, reported as such.
    let walked = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| -> Result<bool> {
        let summary = Summary::read(&bytes)
            .ok()
            .flatten()
            .filter(|s| !s.chunk_indexes.is_empty());
        if let Some(summary) = &summary {
            for index in &summary.chunk_indexes {
                let chunk_err = |e: mcap::McapError| Error::File {
                    path: path.to_owned(),
                    message: format!("chunk at byte offset {}: {e}", index.chunk_start_offset),
                };
                for m in summary.stream_chunk(&bytes, index).map_err(chunk_err)? {
                    visit(m.map_err(chunk_err)?);
                }
            }
        } else {
            let stream = MessageStream::new(&bytes).map_err(|e| Error::File {
                path: path.to_owned(),
                message: format!("not an MCAP file: {e}"),
            })?;
            for m in stream {
                visit(m.map_err(|e| Error::File {
                    path: path.to_owned(),
                    message: format!("corrupt record: {e}"),
                })?);
            }
        }
        Ok(summary.is_some())
    }));
    let indexed = walked.unwrap_or_else(|_| {
        Err(Error::File {
            path: path.to_owned(),
            message: "a corrupt record made the MCAP decoder fail".into(),
        })
    })?;
    if topics.is_empty() {
        return Err(Error::File {
            path: path.to_owned(),
            message: "no sensor_msgs/msg/Imu topics".into(),
        });
    }
    let mut out = Vec::new();
    for (topic, mut t) in topics {
        let mut raw = RawImu {
            source: path.to_owned(),
            device: topic.clone(),
            ..RawImu::default()
        };
        raw.metadata.insert("topic".into(), topic.clone());
        raw.metadata
            .insert("message_encoding".into(), t.encoding.clone());
        raw.metadata.insert(
            "index".into(),
            if indexed {
                "summary".into()
            } else {
                "streamed".into()
            },
        );
        if let Some(f) = &t.frame_id {
            raw.metadata.insert("frame_id".into(), f.clone());
        }
        if t.undecodable > 0 {
            raw.warnings.push(Warning {
                file: file.clone(),
                line: None,
                message: format!(
                    "{topic}: {} messages could not be decoded and were skipped",
                    t.undecodable
                ),
            });
        }
        if let Some((from, to)) = t.reset {
            // Sorting would interleave the two timelines: refuse, naming the jump.
            return Err(Error::File {
                path: path.to_owned(),
                message: format!(
                    "{topic}: log time goes back from {:.3} s to {:.3} s in file order — the recorder's clock was reset mid-recording; split the file at the reset and ingest the parts as separate sessions",
                    from as f64 * 1e-9,
                    to as f64 * 1e-9
                ),
            });
        }
        t.messages.sort_by_key(|m| (m.0, m.1));
        let has = t.messages.first().map_or([false; 3], |m| m.2.has);
        raw.groups = [
            (has[2], ChannelGroup::Acc),
            (has[1], ChannelGroup::Gyr),
            (has[0], ChannelGroup::Quat),
        ]
        .into_iter()
        .filter(|(h, _)| *h)
        .map(|(_, g)| g)
        .collect();
        let width: usize = raw.groups.iter().map(|g| g.axes().len()).sum();
        raw.columns = vec![Vec::with_capacity(t.messages.len()); width];
        let mut prev: Option<(u64, u32, Imu)> = None;
        for m in &t.messages {
            if let Some(p) = prev {
                if p.0 == m.0 && p.2 == m.2 {
                    raw.stats.duplicates += 1;
                    continue;
                }
                if m.0 == p.0 {
                    raw.warnings.push(Warning {
                        file: file.clone(),
                        line: None,
                        message: format!(
                            "{topic}: two different messages at log time {} ns; the second dropped",
                            m.0
                        ),
                    });
                    continue;
                }
                let dseq = m.1.wrapping_sub(p.1);
                if dseq > 1 && dseq < 1 << 31 {
                    raw.stats.gaps.push(Gap {
                        after_counter: u64::from(p.1),
                        missing: u64::from(dseq - 1),
                    });
                    raw.stats.dropped_packets += u64::from(dseq - 1);
                }
            }
            prev = Some(*m);
            let (_, seq, imu) = *m;
            let mut values: Vec<f64> = Vec::with_capacity(width);
            if has[2] {
                values.extend(imu.acc);
            }
            if has[1] {
                values.extend(imu.gyr);
            }
            if has[0] {
                values.extend(imu.quat_wxyz);
            }
            let finite = values.iter().all(|v| v.is_finite());
            raw.stats.non_finite_rows += usize::from(!finite);
            for (c, v) in raw.columns.iter_mut().zip(values) {
                c.push(v as f32);
            }
            raw.valid.push(finite);
            raw.counter.push(u64::from(seq));
            raw.device_time_s.push(m.0 as f64 * 1e-9);
            raw.stats.rows += 1;
        }
        if raw.stats.duplicates > 0 {
            raw.warnings.push(Warning {
                file: file.clone(),
                line: None,
                message: format!(
                    "{topic}: {} duplicated messages dropped",
                    raw.stats.duplicates
                ),
            });
        }
        raw.measure_rate();
        out.push(raw);
    }
    if let Some(w) = out.first_mut() {
        for (topic, schema) in &skipped {
            w.warnings.push(Warning {
                file: file.clone(),
                line: None,
                message: format!("topic {topic} ({schema}) is not an IMU topic; ignored"),
            });
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_json_imu(path: &Path, log_times: &[u64]) {
        let msg = br#"{"header":{"stamp":{"sec":0,"nanosec":0},"frame_id":"w"},"orientation":{"x":0,"y":0,"z":0,"w":1},"orientation_covariance":[-1,0,0,0,0,0,0,0,0],"angular_velocity":{"x":0,"y":0,"z":0},"angular_velocity_covariance":[0,0,0,0,0,0,0,0,0],"linear_acceleration":{"x":0,"y":0,"z":9.81},"linear_acceleration_covariance":[0,0,0,0,0,0,0,0,0]}"#;
        let file = std::io::BufWriter::new(fs_err::File::create(path).unwrap());
        let mut w = mcap::WriteOptions::new().create(file).unwrap();
        let schema = w
            .add_schema("sensor_msgs/msg/Imu", "jsonschema", b"{}")
            .unwrap();
        let ch = w
            .add_channel(schema, "/imu/w", "json", &BTreeMap::new())
            .unwrap();
        for (k, t) in log_times.iter().enumerate() {
            let header = mcap::records::MessageHeader {
                channel_id: ch,
                sequence: k as u32,
                log_time: *t,
                publish_time: *t,
            };
            w.write_to_known_channel(&header, msg).unwrap();
        }
        w.finish().unwrap();
    }

    #[test]
    fn a_recorder_clock_reset_is_refused_and_jitter_is_not() {
        let dir = tempfile::tempdir().unwrap();
        let ms = 1_000_000u64;
        // 10 s at 100 Hz, then the clock restarts near zero.
        let mut times: Vec<u64> = (0..1000).map(|k| 5_000 * ms + k * 10 * ms).collect();
        times.extend((0..100).map(|k| 200 * ms + k * 10 * ms));
        let reset = dir.path().join("reset.mcap");
        write_json_imu(&reset, &times);
        let err = read(&reset).unwrap_err().to_string();
        assert!(
            err.contains("reset.mcap") && err.contains("/imu/w"),
            "{err}"
        );
        assert!(err.contains("from 14.990 s to 0.200 s"), "{err}");
        // Out-of-order writes within a few milliseconds are only sorted.
        let mut jitter: Vec<u64> = (0..300).map(|k| k * 10 * ms).collect();
        jitter.swap(10, 11);
        let ok = dir.path().join("jitter.mcap");
        write_json_imu(&ok, &jitter);
        let raw = read(&ok).unwrap();
        assert_eq!(raw[0].stats.rows, 300);
        assert!(raw[0].device_time_s.windows(2).all(|w| w[1] > w[0]));
    }

    #[test]
    fn json_messages_and_absent_fields() {
        let msg = br#"{"header":{"stamp":{"sec":1,"nanosec":5},"frame_id":"w"},"orientation":{"x":0,"y":0,"z":0,"w":1},"orientation_covariance":[-1,0,0,0,0,0,0,0,0],"angular_velocity":{"x":0.1,"y":0.2,"z":0.3},"angular_velocity_covariance":[0,0,0,0,0,0,0,0,0],"linear_acceleration":{"x":0,"y":0,"z":9.81},"linear_acceleration_covariance":[0,0,0,0,0,0,0,0,0]}"#;
        let imu = decode_json(msg).unwrap();
        assert_eq!(
            imu.has,
            [false, true, true],
            "orientation covariance −1: no orientation"
        );
        assert_eq!(imu.acc, [0.0, 0.0, 9.81]);
        assert!(decode_json(b"{}").is_none());
    }

    #[test]
    fn cdr_round_trip_and_truncation() {
        // Little-endian CDR: header, empty-ish frame id, then the doubles aligned to 8.
        let mut b = vec![0x00, 0x01, 0x00, 0x00];
        b.extend_from_slice(&3i32.to_le_bytes());
        b.extend_from_slice(&7u32.to_le_bytes());
        b.extend_from_slice(&2u32.to_le_bytes());
        b.extend_from_slice(b"w\0");
        while (b.len() - 4) % 8 != 0 {
            b.push(0);
        }
        let mut push = |v: f64| b.extend_from_slice(&v.to_le_bytes());
        for v in [0.0, 0.0, 0.0, 1.0] {
            push(v);
        }
        for i in 0..9 {
            push(if i == 0 { 0.01 } else { 0.0 });
        }
        for v in [0.1, 0.2, 0.3] {
            push(v);
        }
        for i in 0..9 {
            push(if i == 0 { -1.0 } else { 0.0 });
        }
        for v in [0.0, 0.0, 9.81] {
            push(v);
        }
        for _ in 0..9 {
            push(0.0);
        }
        let imu = decode_cdr(&b).unwrap();
        assert_eq!(imu.quat_wxyz, [1.0, 0.0, 0.0, 0.0]);
        assert_eq!(imu.gyr, [0.1, 0.2, 0.3]);
        assert_eq!(imu.has, [true, false, true]);
        assert!(
            decode_cdr(&b[..b.len() - 8]).is_none(),
            "a truncated message is rejected"
        );
    }
}
