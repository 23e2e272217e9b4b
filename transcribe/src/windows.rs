//! Packing speech regions into decoder windows, and mapping window time back.
//!
//! Whisper decodes 30 s of audio per encoder pass. The speech regions found by the VAD are
//! concatenated (with [`JOIN_GAP_S`] of silence between them, so the decoder sees a pause
//! and starts a new segment) into windows of at most [`MAX_WINDOW_S`]. A window boundary
//! therefore always falls in a silence the VAD found — no word is ever cut at a seam.
//! Only a region longer than a window (half a minute without a 0.5 s pause) must be cut
//! inside; it is cut at its quietest 10 ms frame in the last third of the window, the
//! likeliest gap between two words.

use super::vad::{FRAME_S, Region, frame_energy_db};

/// Longest window handed to the decoder, seconds (Whisper's receptive field is 30 s; a
/// little headroom keeps the last words away from the edge).
pub const MAX_WINDOW_S: f64 = 28.0;

/// Silence inserted between two regions joined into one window, seconds.
pub const JOIN_GAP_S: f64 = 0.3;

/// One piece of source audio inside a window.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Piece {
    /// First source sample.
    pub src: usize,
    /// Sample count.
    pub len: usize,
    /// Offset inside the window, samples.
    pub at: usize,
}

/// Which end of a span a time is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Edge {
    /// A start (onset).
    Start,
    /// An end (offset).
    End,
}

/// A decoder window: pieces of the source, joined by short silences.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Window {
    /// The pieces, in source order.
    pub pieces: Vec<Piece>,
    /// Window length, samples.
    pub len: usize,
}

impl Window {
    /// The window's samples.
    #[must_use]
    pub fn samples(&self, source: &[f32]) -> Vec<f32> {
        let mut out = vec![0.0; self.len];
        for p in &self.pieces {
            out[p.at..p.at + p.len].copy_from_slice(&source[p.src..p.src + p.len]);
        }
        out
    }

    /// The part of the window from window sample `from` on, as a window of its own (for
    /// decoding what a pass left over; its times still map to the same source samples).
    #[must_use]
    pub fn tail(&self, from: usize) -> Self {
        let pieces: Vec<Piece> = self
            .pieces
            .iter()
            .filter(|p| p.at + p.len > from)
            .map(|p| {
                let skip = from.saturating_sub(p.at);
                Piece {
                    src: p.src + skip,
                    len: p.len - skip,
                    at: p.at + skip - from,
                }
            })
            .collect();
        let len = pieces.last().map_or(0, |p| p.at + p.len);
        Self { pieces, len }
    }

    /// The source sample of window sample `t`. A time inside a joining gap holds no
    /// audio: as the start of something it maps to where the next piece's audio begins,
    /// as an end to where the previous piece's audio ends.
    #[must_use]
    pub fn to_source(&self, t: usize, edge: Edge) -> usize {
        let i = self.pieces.partition_point(|p| p.at <= t);
        let Some(p) = i.checked_sub(1).map(|i| &self.pieces[i]) else {
            return self.pieces.first().map_or(0, |p| p.src);
        };
        if t < p.at + p.len {
            return p.src + (t - p.at);
        }
        match (edge, self.pieces.get(i)) {
            (Edge::Start, Some(next)) => next.src,
            _ => p.src + p.len,
        }
    }

    /// The source span of the window span `[t0, t1)` (samples) of one word. A word is
    /// said inside one piece: the pieces are speech regions the VAD found, joined by
    /// silences, so a word's times that cross a joining gap are the aligner's, not the
    /// speaker's (the path through a pause enters the next text token anywhere in it, and
    /// a segment's first word can start at the timestamp where the previous one ended).
    /// The span is therefore clipped to the piece holding most of it before mapping —
    /// without this, one crossing carried a word's end from its own region to the next
    /// one's, 34 s later. A span inside a gap alone maps as [`Window::to_source`] does.
    #[must_use]
    pub fn to_source_span(&self, t0: usize, t1: usize) -> (usize, usize) {
        let t1 = t1.max(t0);
        let best = self
            .pieces
            .iter()
            .map(|p| (p, t1.min(p.at + p.len).saturating_sub(t0.max(p.at))))
            .filter(|&(_, overlap)| overlap > 0)
            .max_by_key(|&(p, overlap)| (overlap, std::cmp::Reverse(p.at)));
        let (a, b) = match best {
            Some((p, _)) => (t0.max(p.at), t1.min(p.at + p.len)),
            None => (t0, t1),
        };
        let start = self.to_source(a, Edge::Start);
        (start, self.to_source(b, Edge::End).max(start))
    }
}

/// Packs `regions` of `source` (mono, `rate` Hz) into windows.
#[must_use]
pub fn pack(regions: &[Region], source: &[f32], rate: u32) -> Vec<Window> {
    let max = (MAX_WINDOW_S * f64::from(rate)) as usize;
    let gap = (JOIN_GAP_S * f64::from(rate)) as usize;
    let mut out: Vec<Window> = Vec::new();
    let mut current = Window::default();
    for r in regions {
        for (src, len) in split_long(r, source, rate, max) {
            let at = if current.pieces.is_empty() {
                0
            } else {
                current.len + gap
            };
            if at + len > max && !current.pieces.is_empty() {
                out.push(std::mem::take(&mut current));
                current.pieces.push(Piece { src, len, at: 0 });
                current.len = len;
            } else {
                current.pieces.push(Piece { src, len, at });
                current.len = at + len;
            }
        }
    }
    if !current.pieces.is_empty() {
        out.push(current);
    }
    out
}

/// A region as pieces no longer than `max` samples, cut at quiet frames.
fn split_long(r: &Region, source: &[f32], rate: u32, max: usize) -> Vec<(usize, usize)> {
    let frame = (f64::from(rate) * FRAME_S) as usize;
    let mut out = Vec::new();
    let mut start = r.start;
    while r.end - start > max {
        // The quietest frame in the last third of a full window.
        let lo = start + max * 2 / 3;
        let hi = start + max - frame;
        let db = frame_energy_db(&source[lo..hi], rate);
        let quietest = db
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .map_or(0, |(i, _)| i);
        let cut = lo + quietest * frame + frame / 2;
        out.push((start, cut - start));
        start = cut;
    }
    out.push((start, r.end - start));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const RATE: u32 = 1000; // small numbers keep the arithmetic readable

    #[test]
    fn joins_regions_until_full_and_maps_time_back() {
        let source = vec![0.5f32; 100_000];
        let regions = [
            Region {
                start: 1_000,
                end: 11_000,
            }, // 10 s
            Region {
                start: 20_000,
                end: 35_000,
            }, // 15 s → 10 + 0.3 + 15 = 25.3 s
            Region {
                start: 40_000,
                end: 45_000,
            }, // would make 30.6 s: next window
        ];
        let w = pack(&regions, &source, RATE);
        assert_eq!(w.len(), 2);
        assert_eq!(w[0].len, 25_300);
        assert_eq!(
            w[0].pieces[1],
            Piece {
                src: 20_000,
                len: 15_000,
                at: 10_300
            }
        );
        assert_eq!(w[0].to_source(500, Edge::Start), 1_500);
        assert_eq!(w[0].to_source(10_300 + 7, Edge::End), 20_007);
        assert_eq!(
            w[0].to_source(10_100, Edge::Start),
            20_000,
            "a start in the gap"
        );
        assert_eq!(
            w[0].to_source(10_100, Edge::End),
            11_000,
            "an end in the gap"
        );
        assert_eq!(
            w[1].to_source(9_000, Edge::Start),
            45_000,
            "past the last piece"
        );
        let s = w[0].samples(&source);
        assert_eq!(s[10_100], 0.0);
        assert_eq!(s[10_300], 0.5);
        assert_eq!(
            w[1].pieces,
            vec![Piece {
                src: 40_000,
                len: 5_000,
                at: 0
            }]
        );
    }

    /// A word's window span that crosses a joining gap stays in the piece holding most
    /// of it: a last word running on into the next region ends where its own ends, a
    /// first word starting back in the previous region starts where its own begins.
    #[test]
    fn a_word_span_stays_in_the_piece_that_holds_most_of_it() {
        let w = Window {
            pieces: vec![
                Piece {
                    src: 1_000,
                    len: 10_000,
                    at: 0,
                },
                Piece {
                    src: 40_000,
                    len: 5_000,
                    at: 10_300,
                },
            ],
            len: 15_300,
        };
        // Inside one piece: plain mapping.
        assert_eq!(w.to_source_span(2_000, 2_500), (3_000, 3_500));
        // 9 500 → 10 400: 500 samples in piece 0, 100 in piece 1.
        assert_eq!(w.to_source_span(9_500, 10_400), (10_500, 11_000));
        // 9 900 → 11 000: 100 in piece 0, 700 in piece 1.
        assert_eq!(w.to_source_span(9_900, 11_000), (40_000, 40_700));
        // In the gap alone: no audio, a zero-length span where the next piece begins.
        assert_eq!(w.to_source_span(10_050, 10_250), (40_000, 40_000));
        // Reversed ends are an empty span at the start.
        assert_eq!(w.to_source_span(2_500, 2_000), (3_500, 3_500));
    }

    #[test]
    fn a_tail_keeps_the_samples_and_the_source_times_after_its_start() {
        let source: Vec<f32> = (0..50_000).map(|i| i as f32).collect();
        let w = Window {
            pieces: vec![
                Piece {
                    src: 1_000,
                    len: 10_000,
                    at: 0,
                },
                Piece {
                    src: 20_000,
                    len: 15_000,
                    at: 10_300,
                },
            ],
            len: 25_300,
        };
        // Inside the second piece, in the joining gap, and inside the first piece.
        for from in [12_000, 10_100, 4_000] {
            let t = w.tail(from);
            assert_eq!(t.len, w.len - from, "from {from}");
            assert_eq!(
                t.samples(&source),
                w.samples(&source)[from..],
                "from {from}"
            );
            for k in (0..t.len).step_by(997) {
                assert_eq!(
                    t.to_source(k, Edge::Start),
                    w.to_source(from + k, Edge::Start),
                    "from {from}, sample {k}"
                );
            }
        }
        let t = w.tail(12_000);
        assert_eq!(
            t.pieces,
            vec![Piece {
                src: 21_700,
                len: 13_300,
                at: 0
            }]
        );
        assert_eq!(w.tail(25_300), Window::default());
    }

    #[test]
    fn a_region_longer_than_a_window_is_cut_at_its_quietest_frame() {
        let mut source = vec![0.5f32; 70_000];
        // A pause at 24.0–24.2 s of the region (which starts at 1 s).
        for x in &mut source[25_000..25_200] {
            *x = 0.0;
        }
        let w = pack(
            &[Region {
                start: 1_000,
                end: 61_000,
            }],
            &source,
            RATE,
        );
        let cut = w[0].pieces[0].src + w[0].pieces[0].len;
        assert!((25_000..25_200).contains(&cut), "cut at {cut}");
        let total: usize = w.iter().flat_map(|w| &w.pieces).map(|p| p.len).sum();
        assert_eq!(total, 60_000, "no sample lost");
        assert!(w.iter().all(|w| w.len <= 28_000));
    }
}
