//! What stage 2 reads: every session's token timeline (stage 1's `tokens.arrow`, one token
//! per 2 s chunk per position, null where a sensor gap masked the chunk) joined with the
//! expert intervals of the export's `intervals` table, and the batches of context windows
//! cut from them.
//!
//! Time is the chunk grid's: `t = 0` is the start of a session's chunk 0, the same instant
//! for every position (stage 1 chunks every position of a session on one sample grid).
//! Windows therefore start on chunk boundaries, which is why the strides must be whole
//! multiples of the chunk; an interval's boundaries are anywhere (continuous targets).

use super::augment::Augment;
use super::windows::{Event, Target, WindowSpec};
use crate::tokenizer::tokens::{self, TokensMeta};
use crate::{Error, Result};
use arrow_array::{Array, Int64Array, StringArray};
use narrated_dataset::BodyPosition;
use narrated_dataset::rng::SplitMix64;
use narrated_release::Shards;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use tch::{Device, Kind, Tensor};

/// One position's tokens over a session, one slot per chunk.
#[derive(Clone, Debug, PartialEq)]
pub struct Track {
    /// Body-position code (`wrist_r`).
    pub position: String,
    /// Its index in [`BodyPosition::ALL`] (what the body embedding reads).
    pub body: usize,
    /// Token per chunk slot; `None` where the chunk was masked.
    pub tokens: Vec<Option<u16>>,
}

/// One session: its tracks and (for training and evaluation) its expert intervals.
#[derive(Clone, Debug, PartialEq)]
pub struct Timeline {
    /// Session id.
    pub session: String,
    /// Participant id.
    pub participant: String,
    /// Session-clock instant of `t = 0` (chunk 0's start), ns.
    pub origin_ns: i64,
    /// Chunk slots (the longest track's).
    pub chunks: usize,
    /// Present positions, in body order.
    pub tracks: Vec<Track>,
    /// Expert intervals on the timeline's clock (seconds from `origin_ns`), by start.
    pub events: Vec<Event>,
}

/// Every session of a token folder.
#[derive(Clone, Debug)]
pub struct Timelines {
    /// `tokens.json` of the folder.
    pub meta: TokensMeta,
    /// Sessions, by id.
    pub sessions: Vec<Timeline>,
    /// The taxonomy classes (`class_key`) of the intervals, sorted; events index it.
    pub classes: Vec<String>,
}

impl Timelines {
    /// Each session's index in [`Timelines::sessions`], by id.
    #[must_use]
    pub fn index(&self) -> std::collections::BTreeMap<&str, usize> {
        self.sessions
            .iter()
            .enumerate()
            .map(|(i, t)| (t.session.as_str(), i))
            .collect()
    }

    /// Reads `tokens_dir` (a `narrated tokenize` output), keeps the positions in `keep`
    /// (all when `None`), and, with `shards`, attaches each session's intervals from the
    /// export's `intervals` table.
    pub fn load(
        tokens_dir: &Path,
        shards: Option<&Path>,
        keep: Option<&BTreeSet<String>>,
    ) -> Result<Self> {
        let (rows, meta) = tokens::read(tokens_dir)?;
        let path = tokens_dir.join("tokens.arrow");
        let mut by_session: BTreeMap<String, Timeline> = BTreeMap::new();
        let mut slots: BTreeMap<(String, usize), BTreeMap<u32, Option<u16>>> = BTreeMap::new();
        for (m, t) in rows.meta.iter().zip(&rows.token) {
            let body = BodyPosition::from_code(&m.position).ok_or_else(|| Error::Model {
                path: path.clone(),
                message: format!(
                    "session {}: position `{}` is not a body position code",
                    m.session, m.position
                ),
            })?;
            if keep.is_some_and(|k| !k.contains(&m.position)) {
                continue;
            }
            let tl = by_session
                .entry(m.session.clone())
                .or_insert_with(|| Timeline {
                    session: m.session.clone(),
                    participant: m.participant.clone(),
                    origin_ns: i64::MAX,
                    chunks: 0,
                    tracks: Vec::new(),
                    events: Vec::new(),
                });
            if m.index == 0 {
                tl.origin_ns = tl.origin_ns.min(m.start_ns);
            }
            let body = BodyPosition::ALL
                .iter()
                .position(|p| *p == body)
                .unwrap_or(0);
            slots
                .entry((m.session.clone(), body))
                .or_default()
                .insert(m.index, *t);
        }
        for ((session, body), chunks) in slots {
            let Some(tl) = by_session.get_mut(&session) else {
                continue;
            };
            let n = chunks.keys().next_back().map_or(0, |&i| i as usize + 1);
            let mut tokens = vec![None; n];
            for (i, t) in chunks {
                tokens[i as usize] = t;
            }
            tl.chunks = tl.chunks.max(n);
            tl.tracks.push(Track {
                position: BodyPosition::ALL[body].code().to_owned(),
                body,
                tokens,
            });
        }
        for tl in by_session.values_mut() {
            if tl.origin_ns == i64::MAX {
                return Err(Error::Model {
                    path: path.clone(),
                    message: format!("session {}: no row for chunk 0", tl.session),
                });
            }
        }
        if by_session.is_empty() {
            return Err(Error::Model {
                path,
                message: match keep {
                    Some(k) => format!(
                        "no tokens of the positions {}",
                        k.iter().cloned().collect::<Vec<_>>().join(",")
                    ),
                    None => "no tokens".to_owned(),
                },
            });
        }
        let classes = match shards {
            Some(shards) => attach_intervals(shards, &mut by_session)?,
            None => Vec::new(),
        };
        Ok(Self {
            meta,
            sessions: by_session.into_values().collect(),
            classes,
        })
    }

    /// Keeps only the sessions named (`narrated segment --sessions`); a name the tokens
    /// do not hold is an error naming `tokens_dir`'s table and the sessions it has.
    pub fn retain_sessions(&mut self, names: &BTreeSet<String>, tokens_dir: &Path) -> Result<()> {
        if let Some(missing) = names
            .iter()
            .find(|n| !self.sessions.iter().any(|t| &t.session == *n))
        {
            let held: Vec<&str> = self.sessions.iter().map(|t| t.session.as_str()).collect();
            return Err(Error::Model {
                path: tokens_dir.join("tokens.arrow"),
                message: format!(
                    "no session `{missing}` in the tokens (they hold {})",
                    held.join(", ")
                ),
            });
        }
        self.sessions.retain(|t| names.contains(&t.session));
        Ok(())
    }

    /// Session id → participant id.
    #[must_use]
    pub fn participants(&self) -> BTreeMap<String, String> {
        self.sessions
            .iter()
            .map(|t| (t.session.clone(), t.participant.clone()))
            .collect()
    }
}

/// One row of an export's `intervals` table.
#[derive(Clone, Debug, PartialEq)]
pub struct IntervalRow {
    /// Session id.
    pub session: String,
    /// Interval id.
    pub id: u64,
    /// Start on the session clock, ns.
    pub start_ns: i64,
    /// End, ns (after the start).
    pub end_ns: i64,
    /// Index into the sorted class keys; `None` for an interval without a class.
    pub class: Option<usize>,
}

/// An export's expert intervals: the sorted class keys they use, and the rows in table
/// order. An export without an `intervals` table has none; a row that ends before it
/// starts is an error naming the table and the row.
pub fn read_intervals(shards: &Path) -> Result<(Vec<String>, Vec<IntervalRow>)> {
    let input = Shards::read_tables(shards, &["intervals"])?;
    let path = shards.join("intervals.arrow");
    let Some(b) = input.tables.get("intervals") else {
        return Ok((Vec::new(), Vec::new()));
    };
    let bad = |c: &str| Error::Model {
        path: path.clone(),
        message: format!("no column `{c}` of the expected type"),
    };
    let sid = b
        .column_by_name("session")
        .and_then(|c| c.as_any().downcast_ref::<StringArray>())
        .ok_or_else(|| bad("session"))?;
    let id = b
        .column_by_name("id")
        .and_then(|c| c.as_any().downcast_ref::<arrow_array::UInt64Array>())
        .ok_or_else(|| bad("id"))?;
    let [start, end] = ["start_ns", "end_ns"].map(|c| {
        b.column_by_name(c)
            .and_then(|x| x.as_any().downcast_ref::<Int64Array>())
            .ok_or_else(|| bad(c))
    });
    let (start, end) = (start?, end?);
    let class = b
        .column_by_name("class_key")
        .and_then(|c| c.as_any().downcast_ref::<StringArray>())
        .ok_or_else(|| bad("class_key"))?;
    let classes: Vec<String> = (0..b.num_rows())
        .filter(|&i| class.is_valid(i))
        .map(|i| class.value(i).to_owned())
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    let mut rows = Vec::with_capacity(b.num_rows());
    for i in 0..b.num_rows() {
        if end.value(i) <= start.value(i) {
            return Err(Error::Model {
                path: path.clone(),
                message: format!("row {i} (session {}): end is not after start", sid.value(i)),
            });
        }
        rows.push(IntervalRow {
            session: sid.value(i).to_owned(),
            id: id.value(i),
            start_ns: start.value(i),
            end_ns: end.value(i),
            class: class
                .is_valid(i)
                .then(|| {
                    classes
                        .binary_search_by(|c| c.as_str().cmp(class.value(i)))
                        .ok()
                })
                .flatten(),
        });
    }
    Ok((classes, rows))
}

/// Attaches each session's intervals; returns the sorted class keys they use.
fn attach_intervals(
    shards: &Path,
    sessions: &mut BTreeMap<String, Timeline>,
) -> Result<Vec<String>> {
    let (classes, rows) = read_intervals(shards)?;
    for r in rows {
        let Some(tl) = sessions.get_mut(&r.session) else {
            continue;
        };
        tl.events.push(Event {
            id: usize::try_from(r.id).unwrap_or(usize::MAX),
            start_s: (r.start_ns - tl.origin_ns) as f64 * 1e-9,
            end_s: (r.end_ns - tl.origin_ns) as f64 * 1e-9,
            class: r.class,
        });
    }
    for tl in sessions.values_mut() {
        tl.events
            .sort_by(|a, b| a.start_s.total_cmp(&b.start_s).then(a.id.cmp(&b.id)));
    }
    Ok(classes)
}

/// Window geometry on the chunk grid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grid {
    /// Chunk duration, s.
    pub chunk_s: f64,
    /// Chunks per window.
    pub chunks: usize,
}

impl Grid {
    /// The grid of `spec` over chunks of `chunk_s`; the context and `strides` must be whole
    /// multiples of the chunk.
    pub fn new(spec: &WindowSpec, chunk_s: f64, strides: &[f64]) -> Result<Self> {
        let whole = |x: f64| {
            let k = x / chunk_s;
            (k.round() - k).abs() < 1e-6 && k.round() >= 1.0
        };
        for (name, v) in std::iter::once(("context", spec.context_s))
            .chain(strides.iter().map(|s| ("stride", *s)))
        {
            if !whole(v) {
                return Err(Error::Invalid(format!(
                    "window {name} {v} s is not a whole number of {chunk_s} s chunks"
                )));
            }
        }
        Ok(Self {
            chunk_s,
            chunks: (spec.context_s / chunk_s).round() as usize,
        })
    }

    /// The first chunk of each window of `spec` with `stride_s` over a session of `chunks`.
    #[must_use]
    pub fn starts(&self, spec: &WindowSpec, stride_s: f64, chunks: usize) -> Vec<usize> {
        let s = WindowSpec { stride_s, ..*spec };
        let mut out: Vec<usize> = s
            .starts(0.0, chunks as f64 * self.chunk_s)
            .into_iter()
            .map(|t| (t / self.chunk_s).round() as usize)
            .collect();
        out.dedup();
        out
    }
}

/// One context window of a session.
#[derive(Clone, Debug, PartialEq)]
pub struct Window {
    /// Index of its session in [`Timelines::sessions`].
    pub session: usize,
    /// Its first chunk.
    pub first: usize,
    /// Its targets (empty at inference).
    pub targets: Vec<Target>,
}

impl Window {
    /// Its start on the timeline, s.
    #[must_use]
    pub fn start_s(&self, grid: &Grid) -> f64 {
        self.first as f64 * grid.chunk_s
    }
}

/// The windows of the sessions `which` at `stride_s`, with targets.
#[must_use]
pub fn windows(
    timelines: &[Timeline],
    which: &[usize],
    spec: &WindowSpec,
    grid: &Grid,
    stride_s: f64,
) -> Vec<Window> {
    let mut out = Vec::new();
    for &s in which {
        let tl = &timelines[s];
        for first in grid.starts(spec, stride_s, tl.chunks) {
            let start_s = first as f64 * grid.chunk_s;
            out.push(Window {
                session: s,
                first,
                targets: spec.targets(&tl.events, start_s),
            });
        }
    }
    out
}

/// Builds model batches of windows.
#[derive(Clone, Copy, Debug)]
pub struct Batcher<'a> {
    /// The sessions the windows index.
    pub timelines: &'a [Timeline],
    /// The window grid.
    pub grid: Grid,
    /// Codebook size `K` (the masked id).
    pub codebook: usize,
    /// The data's class list, which the events' `class` indexes (scores per class).
    pub classes: &'a [String],
    /// Where tensors go.
    pub device: Device,
}

impl Batcher<'_> {
    /// The batch of `windows`; with `augment`, training-time token augmentations drawn
    /// from `rng` (never at validation or inference).
    #[must_use]
    pub fn batch(
        &self,
        windows: &[&Window],
        augment: Option<(&Augment, &mut SplitMix64)>,
    ) -> super::model::Batch {
        let n = self.grid.chunks;
        let p = windows
            .iter()
            .map(|w| self.timelines[w.session].tracks.len())
            .max()
            .unwrap_or(1)
            .max(1);
        let b = windows.len();
        let masked = self.codebook as i64;
        let mut tokens = vec![masked; b * p * n];
        let mut padding = vec![true; b * p * n];
        let mut body = vec![0i64; b * p];
        let mut augment = augment;
        let mut seq: Vec<Option<u16>> = vec![None; n];
        for (wi, w) in windows.iter().enumerate() {
            for (pi, track) in self.timelines[w.session].tracks.iter().enumerate() {
                body[wi * p + pi] = track.body as i64;
                for (k, slot) in seq.iter_mut().enumerate() {
                    *slot = track.tokens.get(w.first + k).copied().flatten();
                }
                if let Some((aug, rng)) = augment.as_mut() {
                    aug.apply(&mut seq, rng);
                }
                for (k, t) in seq.iter().enumerate() {
                    if let Some(t) = t {
                        let at = (wi * p + pi) * n + k;
                        tokens[at] = i64::from(*t);
                        padding[at] = false;
                    }
                }
            }
        }
        let shape = [b as i64, p as i64, n as i64];
        super::model::Batch {
            tokens: Tensor::from_slice(&tokens)
                .view(shape)
                .to_device(self.device),
            body: Tensor::from_slice(&body)
                .view([b as i64, p as i64])
                .to_device(self.device),
            padding: Tensor::from_slice(&padding)
                .view(shape)
                .to_kind(Kind::Bool)
                .to_device(self.device),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn timeline() -> Timeline {
        Timeline {
            session: "s".into(),
            participant: "P01".into(),
            origin_ns: 0,
            chunks: 25,
            tracks: vec![
                Track {
                    position: "pelvis".into(),
                    body: 2,
                    tokens: (0..25).map(|i| (i != 3).then_some(i as u16)).collect(),
                },
                Track {
                    position: "wrist_r".into(),
                    body: 8,
                    tokens: (0..20).map(|i| Some(100 + i as u16)).collect(),
                },
            ],
            events: vec![Event {
                id: 7,
                start_s: 3.0,
                end_s: 30.5,
                class: None,
            }],
        }
    }

    #[test]
    fn windows_lie_on_the_chunk_grid_and_batches_mask_gaps_and_short_tracks() {
        let spec = WindowSpec::default();
        let grid = Grid::new(&spec, 2.0, &[10.0, 2.0]).unwrap();
        assert_eq!(grid.chunks, 10);
        assert!(Grid::new(&spec, 2.0, &[5.0]).is_err(), "5 s is 2.5 chunks");
        let tls = [timeline()];
        // 50 s: windows at 0, 10, 20 s and the tail at 30 s.
        let w = windows(&tls, &[0], &spec, &grid, 10.0);
        assert_eq!(
            w.iter().map(|w| w.first).collect::<Vec<_>>(),
            [0, 5, 10, 15]
        );
        assert!(w[0].targets[0].cut_end && !w[0].targets[0].cut_start);
        let batcher = Batcher {
            timelines: &tls,
            grid,
            codebook: 128,
            classes: &[],
            device: Device::Cpu,
        };
        let b = batcher.batch(&[&w[0], &w[3]], None);
        assert_eq!(b.tokens.size(), [2, 2, 10]);
        let tok = |wi: i64, p: i64, k: i64| b.tokens.int64_value(&[wi, p, k]);
        let pad = |wi: i64, p: i64, k: i64| b.padding.int64_value(&[wi, p, k]) != 0;
        // Chunk 3 of the pelvis is masked: the masked id, padding.
        assert_eq!((tok(0, 0, 3), pad(0, 0, 3)), (128, true));
        assert_eq!((tok(0, 0, 4), pad(0, 0, 4)), (4, false));
        // The wrist ends at chunk 20: the last window (chunks 15–24) sees five of it.
        assert_eq!((tok(1, 1, 4), pad(1, 1, 4)), (119, false));
        assert_eq!((tok(1, 1, 5), pad(1, 1, 5)), (128, true));
        assert_eq!(b.body.int64_value(&[1, 1]), 8);
    }
}
