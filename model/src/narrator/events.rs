//! The events stage 3 captions and the sensor tokens each one reads.
//!
//! An event is an interval of a session's token timeline: an expert interval with its
//! narrations (training, validation, test), or a segmenter proposal (inference). Its
//! tokens `Z_k` are every observed position's stage-1 tokens of the chunks that fall in
//! `[s, e]` — a chunk falls in when its centre does, and an event shorter than a chunk
//! reads the chunk holding its midpoint — at most `max_chunks` per position, the middle
//! ones of a longer interval. Masked chunks (sensor gaps) stay masked: they are padding
//! for the Q-Former, never evidence.

use crate::segmenter::data::Timeline;
use crate::segmenter::model::Batch;
use crate::{Error, Result};
use arrow_array::{Array, ListArray, StringArray, StructArray, UInt64Array};
use narrated_release::Shards;
use std::collections::BTreeMap;
use std::path::Path;
use tch::{Device, Kind, Tensor};

/// One interval to caption.
#[derive(Clone, Debug, PartialEq)]
pub struct CaptionEvent {
    /// Index of its session in the timelines.
    pub session: usize,
    /// Start on the timeline, s.
    pub start_s: f64,
    /// End on the timeline, s.
    pub end_s: f64,
    /// The expert narrations (empty at inference), normalized by [`normalize_caption`].
    pub references: Vec<String>,
    /// The expert interval's taxonomy class (none at inference).
    pub class: Option<String>,
}

/// A 2 s event of session 0 with `class` and no narration: the closed-set tests' event.
#[cfg(test)]
pub(crate) fn class_event(class: &str) -> CaptionEvent {
    CaptionEvent {
        session: 0,
        start_s: 0.0,
        end_s: 2.0,
        references: Vec::new(),
        class: Some(class.to_owned()),
    }
}

/// A caption as stage 3 trains on and outputs it: lowercased, whitespace collapsed, a
/// final full stop dropped (the paper's "lowercased and stripped", nothing semantic).
#[must_use]
pub fn normalize_caption(text: &str) -> String {
    let t = text.split_whitespace().collect::<Vec<_>>().join(" ");
    t.trim_end_matches('.').trim().to_lowercase()
}

/// Every interval's narrations in the export's `intervals` table, by (session, interval
/// id), normalized; intervals without one are left out.
pub fn read_narrations(shards: &Path) -> Result<BTreeMap<(String, u64), Vec<String>>> {
    let input = Shards::read_tables(shards, &["intervals"])?;
    let path = shards.join("intervals.arrow");
    let Some(b) = input.tables.get("intervals") else {
        return Err(Error::Model {
            path,
            message: "the export has no intervals: stage 3 trains on narrated intervals".into(),
        });
    };
    let bad = |c: &str| Error::Model {
        path: path.clone(),
        message: format!("no column `{c}` of the expected type"),
    };
    let session = b
        .column_by_name("session")
        .and_then(|c| c.as_any().downcast_ref::<StringArray>())
        .ok_or_else(|| bad("session"))?;
    let id = b
        .column_by_name("id")
        .and_then(|c| c.as_any().downcast_ref::<UInt64Array>())
        .ok_or_else(|| bad("id"))?;
    let narrations = b
        .column_by_name("narrations")
        .and_then(|c| c.as_any().downcast_ref::<ListArray>())
        .ok_or_else(|| bad("narrations"))?;
    let mut out = BTreeMap::new();
    for i in 0..b.num_rows() {
        let items = narrations.value(i);
        let items = items
            .as_any()
            .downcast_ref::<StructArray>()
            .ok_or_else(|| bad("narrations"))?;
        let text = items
            .column_by_name("text")
            .and_then(|c| c.as_any().downcast_ref::<StringArray>())
            .ok_or_else(|| bad("narrations.text"))?;
        let mut refs: Vec<String> = (0..text.len())
            .map(|j| normalize_caption(text.value(j)))
            .filter(|t| !t.is_empty())
            .collect();
        refs.dedup();
        if !refs.is_empty() {
            out.insert((session.value(i).to_owned(), id.value(i)), refs);
        }
    }
    Ok(out)
}

/// The narrated expert intervals of the sessions `which` (`classes`: the class keys the
/// events' class indices point into).
#[must_use]
pub fn caption_events(
    timelines: &[Timeline],
    which: &[usize],
    narrations: &BTreeMap<(String, u64), Vec<String>>,
    classes: &[String],
) -> Vec<CaptionEvent> {
    let mut out = Vec::new();
    for &s in which {
        let tl = &timelines[s];
        for e in &tl.events {
            let key = (tl.session.clone(), e.id as u64);
            if let Some(refs) = narrations.get(&key) {
                out.push(CaptionEvent {
                    session: s,
                    start_s: e.start_s,
                    end_s: e.end_s,
                    references: refs.clone(),
                    class: e.class.and_then(|c| classes.get(c).cloned()),
                });
            }
        }
    }
    out
}

/// The chunks `[first, last)` an event reads, at most `max_chunks`.
#[must_use]
pub fn event_chunks(start_s: f64, end_s: f64, chunk_s: f64, max_chunks: usize) -> (usize, usize) {
    let max_chunks = max_chunks.max(1);
    // Chunk k's centre (k + 0.5)·c lies in [s, e].
    let first = (start_s / chunk_s - 0.5).ceil().max(0.0) as usize;
    let last = ((end_s / chunk_s - 0.5).floor() + 1.0).max(0.0) as usize;
    let (first, last) = if last > first {
        (first, last)
    } else {
        let mid = ((start_s + end_s) * 0.5 / chunk_s).floor().max(0.0) as usize;
        (mid, mid + 1)
    };
    let n = last - first;
    if n <= max_chunks {
        return (first, last);
    }
    let skip = (n - max_chunks) / 2;
    (first + skip, first + skip + max_chunks)
}

/// The Q-Former's input for `events`: `[B, P, N]` tokens (the masked id `codebook` where
/// a chunk is masked or past the track), `N = max_chunks`; the time index of a token is
/// its chunk's place in the event.
#[must_use]
pub fn sensor_batch(
    timelines: &[Timeline],
    events: &[&CaptionEvent],
    chunk_s: f64,
    max_chunks: usize,
    codebook: usize,
    device: Device,
) -> Batch {
    let n = max_chunks.max(1);
    let p = events
        .iter()
        .map(|e| timelines[e.session].tracks.len())
        .max()
        .unwrap_or(1)
        .max(1);
    let b = events.len();
    let masked = codebook as i64;
    let mut tokens = vec![masked; b * p * n];
    let mut padding = vec![true; b * p * n];
    let mut body = vec![0i64; b * p];
    for (ei, e) in events.iter().enumerate() {
        let (first, last) = event_chunks(e.start_s, e.end_s, chunk_s, n);
        for (pi, track) in timelines[e.session].tracks.iter().enumerate() {
            body[ei * p + pi] = track.body as i64;
            for (k, chunk) in (first..last).enumerate() {
                if let Some(t) = track.tokens.get(chunk).copied().flatten() {
                    let at = (ei * p + pi) * n + k;
                    tokens[at] = i64::from(t);
                    padding[at] = false;
                }
            }
        }
    }
    let shape = [b as i64, p as i64, n as i64];
    Batch {
        tokens: Tensor::from_slice(&tokens).view(shape).to_device(device),
        body: Tensor::from_slice(&body)
            .view([b as i64, p as i64])
            .to_device(device),
        padding: Tensor::from_slice(&padding)
            .view(shape)
            .to_kind(Kind::Bool)
            .to_device(device),
    }
}

/// Whether an event has at least one unmasked token (one with none has no evidence to
/// caption from, and trains nothing).
#[must_use]
pub fn has_evidence(
    timeline: &Timeline,
    e: &CaptionEvent,
    chunk_s: f64,
    max_chunks: usize,
) -> bool {
    let (first, last) = event_chunks(e.start_s, e.end_s, chunk_s, max_chunks);
    timeline
        .tracks
        .iter()
        .any(|t| (first..last).any(|k| t.tokens.get(k).copied().flatten().is_some()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::segmenter::data::Track;

    #[test]
    fn an_event_reads_the_chunks_whose_centres_it_holds_and_at_most_the_cap() {
        // 2 s chunks: centres 1, 3, 5, 7, ...
        assert_eq!(event_chunks(3.0, 7.0, 2.0, 10), (1, 4), "centres 3, 5, 7");
        assert_eq!(event_chunks(3.1, 6.9, 2.0, 10), (2, 3), "only 5 inside");
        assert_eq!(
            event_chunks(3.2, 4.8, 2.0, 10),
            (2, 3),
            "no centre: the midpoint's"
        );
        assert_eq!(
            event_chunks(0.0, 60.0, 2.0, 10),
            (10, 20),
            "the middle 10 of 30"
        );
        assert_eq!(event_chunks(0.0, 0.4, 2.0, 10), (0, 1));
    }

    #[test]
    fn captions_are_lowercased_and_stripped_only() {
        assert_eq!(
            normalize_caption("  Walking to the  Table. "),
            "walking to the table"
        );
        assert_eq!(normalize_caption("sit, then stand"), "sit, then stand");
    }

    #[test]
    fn sensor_batches_mask_gaps_and_place_tokens_by_their_chunk_in_the_event() {
        let tl = Timeline {
            session: "s".into(),
            participant: "P01".into(),
            origin_ns: 0,
            chunks: 6,
            tracks: vec![
                Track {
                    position: "pelvis".into(),
                    body: 2,
                    tokens: vec![Some(0), Some(1), None, Some(3), Some(4), Some(5)],
                },
                Track {
                    position: "wrist_r".into(),
                    body: 8,
                    tokens: vec![Some(10), Some(11)],
                },
            ],
            events: Vec::new(),
        };
        let e = CaptionEvent {
            session: 0,
            start_s: 2.0,
            end_s: 8.0,
            references: Vec::new(),
            class: None,
        };
        let b = sensor_batch(std::slice::from_ref(&tl), &[&e], 2.0, 4, 64, Device::Cpu);
        assert_eq!(b.tokens.size(), [1, 2, 4]);
        let tok = |p: i64, k: i64| b.tokens.int64_value(&[0, p, k]);
        // Chunks 1, 2, 3 (centres 3, 5, 7): pelvis 1, masked, 3; the wrist only chunk 1.
        assert_eq!([tok(0, 0), tok(0, 1), tok(0, 2), tok(0, 3)], [1, 64, 3, 64]);
        assert_eq!([tok(1, 0), tok(1, 1)], [11, 64]);
        assert_eq!(b.padding.int64_value(&[0, 0, 1]), 1);
        assert!(has_evidence(&tl, &e, 2.0, 4));
        let gap = CaptionEvent {
            start_s: 4.2,
            end_s: 5.8,
            ..e
        };
        assert!(
            !has_evidence(&tl, &gap, 2.0, 4),
            "chunk 2 is masked everywhere"
        );
    }
}
