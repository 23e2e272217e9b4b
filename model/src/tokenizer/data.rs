//! Chunks to train and tokenize from: every 2 s (configurable) non-overlapping slice of
//! every position's motion channels, from exported shards or a UEA `.ts` archive file.
//!
//! A chunk has `C = 9` channels (acc, free acc, gyro; x y z each) and knows which of the
//! three groups its sensor records: a position without free acceleration (an
//! accelerometer+gyro watch) or without a gyroscope carries a group mask, its channels
//! are zero after normalization *and* excluded from every loss and metric — never a
//! silent zero that the model is asked to reconstruct. A chunk that overlaps masked
//! samples (a gap the resampler would not bridge) is not trained on and gets no token;
//! it is listed in [`Chunks::masked`] so token tables still show the slot.

use crate::{Error, Result};
use arrow_array::{Array, BooleanArray, Float32Array, Float64Array, StringArray};
use narrated_dataset::schema::{imu_column, imu_valid_column};
use narrated_dataset::{Axis, BodyPosition, ChannelGroup};
use narrated_release::Shards;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Channels per chunk.
pub const CHANNELS: usize = 9;
/// The channel groups, in channel order.
pub const GROUPS: [ChannelGroup; 3] = ChannelGroup::MOTION;
const AXES: [Axis; 3] = [Axis::X, Axis::Y, Axis::Z];

/// Where one chunk comes from.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct ChunkMeta {
    /// Session (or archive case) id.
    pub session: String,
    /// Participant id.
    pub participant: String,
    /// Body position code.
    pub position: String,
    /// Index of the chunk in its position's stream.
    pub index: u32,
    /// Start on the session clock, ns.
    pub start_ns: i64,
    /// Class label, where the source has one per case (UEA archives).
    pub label: Option<String>,
}

/// A set of chunks of one length, channel-major per chunk, in source units.
#[derive(Clone, Debug, Default)]
pub struct Chunks {
    /// Samples per chunk.
    pub len: usize,
    /// Sampling rate, Hz.
    pub rate_hz: f64,
    /// `n × C × len` values (zero in absent groups).
    pub x: Vec<f32>,
    /// Per chunk, which of acc / free acc / gyro are present.
    pub groups: Vec<[bool; 3]>,
    /// Per chunk, its origin.
    pub meta: Vec<ChunkMeta>,
    /// Chunk slots not usable (overlapping masked samples), for token tables.
    pub masked: Vec<ChunkMeta>,
}

impl Chunks {
    /// Number of usable chunks.
    #[must_use]
    pub fn len(&self) -> usize {
        self.meta.len()
    }

    /// No usable chunk.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.meta.is_empty()
    }

    /// The values of chunk `i`, `C × len`.
    #[must_use]
    pub fn chunk(&self, i: usize) -> &[f32] {
        let n = CHANNELS * self.len;
        &self.x[i * n..(i + 1) * n]
    }

    fn push(&mut self, values: &[f32], groups: [bool; 3], meta: ChunkMeta) {
        self.x.extend_from_slice(values);
        self.groups.push(groups);
        self.meta.push(meta);
    }

    /// The chunks whose metadata passes `keep`, in order.
    #[must_use]
    pub fn filter(&self, keep: impl Fn(&ChunkMeta) -> bool) -> Self {
        let mut out = Self {
            len: self.len,
            rate_hz: self.rate_hz,
            ..Self::default()
        };
        for i in 0..self.len() {
            if keep(&self.meta[i]) {
                out.push(self.chunk(i), self.groups[i], self.meta[i].clone());
            }
        }
        out.masked = self.masked.iter().filter(|m| keep(m)).cloned().collect();
        out
    }
}

/// Where chunks come from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Source {
    /// An export folder (`index.json` + shards).
    Shards {
        /// The folder.
        path: PathBuf,
    },
    /// UEA/sktime `.ts` files (first dims acc x y z, then gyro x y z).
    Uea {
        /// The files; case ids are `<file stem>-<case index>`.
        paths: Vec<PathBuf>,
        /// The archive's sampling rate, Hz (the format does not store it).
        rate_hz: f64,
        /// Body position the recordings come from.
        position: String,
    },
}

impl Source {
    /// sha256 of an export's `index.json`; empty for UEA files, which have no index.
    pub fn shards_sha256(&self) -> Result<String> {
        match self {
            Self::Shards { path } => crate::nn::inputs::export_digest(path),
            Self::Uea { .. } => Ok(String::new()),
        }
    }

    /// Reads every chunk of `chunk_s` seconds.
    pub fn load(&self, chunk_s: f64) -> Result<Chunks> {
        match self {
            Self::Shards { path } => from_shards(path, chunk_s),
            Self::Uea {
                paths,
                rate_hz,
                position,
            } => {
                let mut all = Chunks::default();
                for p in paths {
                    let c = from_uea(p, *rate_hz, position, chunk_s)?;
                    all.len = c.len;
                    all.rate_hz = c.rate_hz;
                    all.x.extend(c.x);
                    all.groups.extend(c.groups);
                    all.meta.extend(c.meta);
                    all.masked.extend(c.masked);
                }
                Ok(all)
            }
        }
    }
}

fn schema_err(path: &Path, detail: String) -> Error {
    Error::Model {
        path: path.to_owned(),
        message: detail,
    }
}

fn strings<'a>(
    b: &'a arrow_array::RecordBatch,
    name: &str,
    path: &Path,
) -> Result<&'a StringArray> {
    b.column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<StringArray>())
        .ok_or_else(|| schema_err(path, format!("no string column `{name}`")))
}

/// Chunk length in samples for `chunk_s` at `rate_hz`: more than 8, so the STFT's
/// reflect padding (half of its 16-sample window) stays inside the chunk.
pub fn chunk_samples(chunk_s: f64, rate_hz: f64) -> Result<usize> {
    let n = (chunk_s * rate_hz).round() as usize;
    if n <= 8 {
        return Err(Error::Invalid(format!(
            "a {chunk_s} s chunk at {rate_hz} Hz has {n} samples; the views need at least 9"
        )));
    }
    Ok(n)
}

fn from_shards(path: &Path, chunk_s: f64) -> Result<Chunks> {
    let shards = Shards::read_tables(path, &["imu"])?;
    let sessions = &shards.tables["sessions"];
    let ids = strings(sessions, "session", path)?;
    let who = strings(sessions, "participant", path)?;
    let rates = sessions
        .column_by_name("sample_rate_hz")
        .and_then(|c| c.as_any().downcast_ref::<Float64Array>())
        .ok_or_else(|| schema_err(path, "sessions: no f64 column `sample_rate_hz`".into()))?;
    let participant: BTreeMap<&str, &str> = (0..sessions.num_rows())
        .map(|i| (ids.value(i), who.value(i)))
        .collect();
    let rate = if rates.is_empty() {
        30.0
    } else {
        rates.value(0)
    };
    if let Some(i) = (0..rates.len()).find(|&i| (rates.value(i) - rate).abs() > 1e-6) {
        return Err(schema_err(
            path,
            format!(
                "session {} is sampled at {} Hz, the others at {rate} Hz; one rate per training set",
                ids.value(i),
                rates.value(i)
            ),
        ));
    }
    let len = chunk_samples(chunk_s, rate)?;
    let Some(imu) = shards.tables.get("imu") else {
        return Err(schema_err(path, "no imu table".into()));
    };
    let imu_path = path.join("imu.arrow");
    let session_col = strings(imu, "session", &imu_path)?;
    let t_col = imu
        .column_by_name("t_ns")
        .and_then(|c| c.as_any().downcast_ref::<arrow_array::Int64Array>())
        .ok_or_else(|| schema_err(&imu_path, "no i64 column `t_ns`".into()))?;
    let mut out = Chunks {
        len,
        rate_hz: rate,
        ..Chunks::default()
    };
    // Sessions are contiguous row runs.
    let mut start = 0;
    while start < imu.num_rows() {
        let sid = session_col.value(start);
        let mut end = start;
        while end < imu.num_rows() && session_col.value(end) == sid {
            end += 1;
        }
        let pid = participant.get(sid).copied().unwrap_or("");
        for p in BodyPosition::ALL {
            session_position(imu, &imu_path, p, start, end, t_col, sid, pid, &mut out)?;
        }
        start = end;
    }
    Ok(out)
}

#[allow(clippy::too_many_arguments)]
fn session_position(
    imu: &arrow_array::RecordBatch,
    path: &Path,
    p: BodyPosition,
    start: usize,
    end: usize,
    t_col: &arrow_array::Int64Array,
    sid: &str,
    pid: &str,
    out: &mut Chunks,
) -> Result<()> {
    let valid = imu
        .column_by_name(&imu_valid_column(p))
        .and_then(|c| c.as_any().downcast_ref::<BooleanArray>())
        .ok_or_else(|| schema_err(path, format!("no bool column `{}`", imu_valid_column(p))))?;
    if !(start..end).any(|i| valid.value(i)) {
        return Ok(());
    }
    let mut cols: Vec<&Float32Array> = Vec::with_capacity(CHANNELS);
    for g in GROUPS {
        for a in AXES {
            let name = imu_column(p, g, a);
            cols.push(
                imu.column_by_name(&name)
                    .and_then(|c| c.as_any().downcast_ref::<Float32Array>())
                    .ok_or_else(|| schema_err(path, format!("no f32 column `{name}`")))?,
            );
        }
    }
    // A group is present when any of its values in this session is.
    let groups: [bool; 3] =
        std::array::from_fn(|g| (start..end).any(|i| (0..3).any(|a| cols[g * 3 + a].is_valid(i))));
    let len = out.len;
    let mut values = vec![0f32; CHANNELS * len];
    for k in 0..(end - start) / len {
        let r0 = start + k * len;
        let meta = ChunkMeta {
            session: sid.to_owned(),
            participant: pid.to_owned(),
            position: p.code().to_owned(),
            index: k as u32,
            start_ns: t_col.value(r0),
            label: None,
        };
        let mut ok = (r0..r0 + len).all(|i| valid.value(i));
        for c in 0..CHANNELS {
            if !groups[c / 3] {
                values[c * len..(c + 1) * len].fill(0.0);
                continue;
            }
            for t in 0..len {
                let i = r0 + t;
                ok &= cols[c].is_valid(i) && cols[c].value(i).is_finite();
                values[c * len + t] = cols[c].value(i);
            }
        }
        if ok {
            out.push(&values, groups, meta);
        } else {
            out.masked.push(meta);
        }
    }
    Ok(())
}

/// Reads a UEA/sktime `.ts` file: `@`-header lines, then one case per line, dimensions
/// separated by `:`, values by `,`, the class label last. Dimensions 1–3 are taken as
/// acceleration and 4–6 (when present) as gyroscope; free acceleration is absent.
fn from_uea(path: &Path, rate_hz: f64, position: &str, chunk_s: f64) -> Result<Chunks> {
    let text = fs_err::read_to_string(path)?;
    let len = chunk_samples(chunk_s, rate_hz)?;
    let stem = path
        .file_stem()
        .map_or_else(|| "case".to_owned(), |s| s.to_string_lossy().into_owned());
    let mut out = Chunks {
        len,
        rate_hz,
        ..Chunks::default()
    };
    let bad = |line: usize, message: String| Error::Input {
        path: path.to_owned(),
        line,
        message,
    };
    let mut in_data = false;
    let mut case = 0usize;
    for (i, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        if !in_data {
            if line.eq_ignore_ascii_case("@data") {
                in_data = true;
            } else if !line.starts_with('@') {
                return Err(bad(i + 1, "expected an @-header line or @data".into()));
            }
            continue;
        }
        let mut fields: Vec<&str> = line.split(':').collect();
        let label = fields.pop().map(str::trim).unwrap_or_default().to_owned();
        if fields.len() != 3 && fields.len() != 6 {
            return Err(bad(
                i + 1,
                format!(
                    "{} dimensions; expected 3 (acc) or 6 (acc + gyro)",
                    fields.len()
                ),
            ));
        }
        let dims: Vec<Vec<f32>> = fields
            .iter()
            .enumerate()
            .map(|(d, f)| {
                f.split(',')
                    .map(|v| {
                        v.trim().parse::<f32>().map_err(|e| {
                            bad(i + 1, format!("dimension {}: `{}`: {e}", d + 1, v.trim()))
                        })
                    })
                    .collect::<Result<Vec<f32>>>()
            })
            .collect::<Result<_>>()?;
        let n = dims[0].len();
        if dims.iter().any(|d| d.len() != n) {
            return Err(bad(i + 1, "dimensions of unequal length".into()));
        }
        let groups = [true, false, dims.len() == 6];
        let session = format!("{stem}-{case:04}");
        for k in 0..n / len {
            let mut values = vec![0f32; CHANNELS * len];
            let mut ok = true;
            for (d, series) in dims.iter().enumerate() {
                // acc → channels 0..3, gyro → channels 6..9
                let c = if d < 3 { d } else { d + 3 };
                for t in 0..len {
                    let v = series[k * len + t];
                    ok &= v.is_finite();
                    values[c * len + t] = v;
                }
            }
            let meta = ChunkMeta {
                session: session.clone(),
                participant: session.clone(),
                position: position.to_owned(),
                index: k as u32,
                start_ns: (k as f64 * len as f64 / rate_hz * 1e9).round() as i64,
                label: Some(label.clone()),
            };
            if ok {
                out.push(&values, groups, meta);
            } else {
                out.masked.push(meta);
            }
        }
        case += 1;
    }
    if !in_data {
        return Err(bad(text.lines().count(), "no @data section".into()));
    }
    Ok(out)
}

/// Per-channel z-score statistics over the present channels of a chunk set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Normalization {
    /// Mean per channel.
    pub mean: [f64; CHANNELS],
    /// Standard deviation per channel (1 where a channel never occurs or is constant).
    pub std: [f64; CHANNELS],
}

impl Normalization {
    /// Statistics of `chunks` (the training split only), pooled over positions: one
    /// codebook serves every position, so one scale does too.
    #[must_use]
    pub fn fit(chunks: &Chunks) -> Self {
        let mut sum = [0f64; CHANNELS];
        let mut sq = [0f64; CHANNELS];
        let mut n = [0f64; CHANNELS];
        for i in 0..chunks.len() {
            let x = chunks.chunk(i);
            for c in 0..CHANNELS {
                if !chunks.groups[i][c / 3] {
                    continue;
                }
                for &v in &x[c * chunks.len..(c + 1) * chunks.len] {
                    sum[c] += f64::from(v);
                    sq[c] += f64::from(v) * f64::from(v);
                    n[c] += 1.0;
                }
            }
        }
        let mut mean = [0f64; CHANNELS];
        let mut std = [1f64; CHANNELS];
        for c in 0..CHANNELS {
            if n[c] > 0.0 {
                mean[c] = sum[c] / n[c];
                let var = (sq[c] / n[c] - mean[c] * mean[c]).max(0.0);
                if var > 1e-12 {
                    std[c] = var.sqrt();
                }
            }
        }
        Self { mean, std }
    }

    /// `chunks`' values z-scored, absent channels zero.
    #[must_use]
    pub fn apply(&self, chunks: &Chunks) -> Vec<f32> {
        let mut out = chunks.x.clone();
        let len = chunks.len;
        for i in 0..chunks.len() {
            for c in 0..CHANNELS {
                let row = &mut out[(i * CHANNELS + c) * len..(i * CHANNELS + c + 1) * len];
                if chunks.groups[i][c / 3] {
                    for v in row {
                        *v = ((f64::from(*v) - self.mean[c]) / self.std[c]) as f32;
                    }
                } else {
                    row.fill(0.0);
                }
            }
        }
        out
    }
}
