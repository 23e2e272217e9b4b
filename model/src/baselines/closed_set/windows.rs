//! The closed-set baselines' inputs: fixed-size windows of the raw 30 Hz motion channels
//! of every input position, cut per session *after* the split, each with one hard label.
//!
//! - **Geometry.** A window of `w` seconds starts every `w / 2` (50 % overlap, the
//!   paper's protocol). It is read as two consecutive `w / 2` chunks of stage 1's reader
//!   ([`crate::tokenizer::data`]), so masks, channel groups and sample grids are the
//!   tokenizer's: the same samples, the same gaps.
//! - **Channels.** `C = P × 9`: the 9 motion channels (acc, free acc, gyro) of each of the
//!   `P` positions any session of the export records, in body order. A position that a
//!   window cannot use — absent from the session, masked by a sensor gap inside the
//!   window, or not allowed in this part of the split (XSP holds positions out) — is zero
//!   after normalization, i.e. at its training mean. A window no position can fill is
//!   dropped (and counted).
//! - **Labels.** Majority by time over the window: each expert interval adds the time it
//!   covers to its class, the time no interval covers goes to `other` (the taxonomy's
//!   fallback), the largest total wins (ties to the lower class index).
//! - **No leakage.** Windows are cut inside one session, and a part's windows only from
//!   that part's sessions, so overlapping windows of one subject never land in two parts.

use crate::segmenter::data::{IntervalRow, read_intervals};
use crate::tokenizer::data::{CHANNELS, Chunks, Source};
use crate::{Error, Result};
use narrated_dataset::BodyPosition;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// The label of time no interval covers (the taxonomy's fallback class).
pub const OTHER: &str = "other";

/// Where one window comes from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WindowMeta {
    /// Session id.
    pub session: String,
    /// Participant id.
    pub participant: String,
    /// Start on the session clock, ns.
    pub start_ns: i64,
    /// End (exclusive), ns.
    pub end_ns: i64,
}

/// One expert interval, for interval-level scoring.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Interval {
    /// Session id.
    pub session: String,
    /// Start, ns.
    pub start_ns: i64,
    /// End, ns.
    pub end_ns: i64,
    /// Class index (intervals without a class are not scored and not listed).
    pub class: usize,
}

/// A part's windows, ready to batch: `x` is `n × len × channels`, time-major.
#[derive(Clone, Debug, Default)]
pub struct WindowSet {
    /// Samples per window.
    pub len: usize,
    /// Channels per sample (`positions × 9`).
    pub channels: usize,
    /// Values.
    pub x: Vec<f32>,
    /// Per window and channel, whether the value is data (else it is zero-filled).
    pub present: Vec<bool>,
    /// Class index per window.
    pub label: Vec<i64>,
    /// Origin per window.
    pub meta: Vec<WindowMeta>,
    /// Windows dropped because no position could fill them.
    pub dropped: usize,
}

impl WindowSet {
    /// Number of windows.
    #[must_use]
    pub fn len(&self) -> usize {
        self.meta.len()
    }

    /// No window.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.meta.is_empty()
    }

    /// Window `i`'s values, `len × channels`.
    #[must_use]
    pub fn window(&self, i: usize) -> &[f32] {
        let n = self.len * self.channels;
        &self.x[i * n..(i + 1) * n]
    }
}

/// Everything windows are cut from: the half-window chunks of every session and
/// position, the input positions, the classes and the expert intervals.
#[derive(Clone, Debug)]
pub struct Streams {
    /// Window length, s.
    pub window_s: f64,
    /// Sampling rate, Hz.
    pub rate_hz: f64,
    /// Input positions (codes), in body order.
    pub positions: Vec<String>,
    /// Output classes: the intervals' class keys, sorted, then [`OTHER`] if absent.
    pub classes: Vec<String>,
    /// Session → participant.
    pub participants: BTreeMap<String, String>,
    /// The expert intervals with a class, by session then start.
    pub intervals: Vec<Interval>,
    chunks: Chunks,
    /// (session, chunk index) → position index → chunk row.
    slots: BTreeMap<(String, u32), BTreeMap<usize, usize>>,
    /// Session → its chunk indices' starts, ns.
    starts: BTreeMap<(String, u32), i64>,
}

impl Streams {
    /// Reads an export's motion channels in `window_s / 2` chunks and its intervals.
    pub fn load(shards: &Path, window_s: f64) -> Result<Self> {
        if !(window_s.is_finite() && window_s > 0.0) {
            return Err(Error::Invalid(format!(
                "window length {window_s} s: expected a positive number of seconds"
            )));
        }
        let chunks = Source::Shards {
            path: shards.to_owned(),
        }
        .load(window_s / 2.0)
        .map_err(|e| match e {
            Error::Invalid(m) => Error::Invalid(format!(
                "{window_s} s windows (read as two {} s halves): {m}",
                window_s / 2.0
            )),
            e => e,
        })?;
        if chunks.is_empty() {
            return Err(Error::Model {
                path: shards.to_owned(),
                message: format!("no motion samples to cut {window_s} s windows from"),
            });
        }
        let (classes, rows) = read_intervals(shards)?;
        if classes.is_empty() {
            return Err(Error::Model {
                path: shards.join("intervals.arrow"),
                message: "no interval with a class: a closed-set model has nothing to learn".into(),
            });
        }
        Ok(Self::from_chunks(window_s, chunks, classes, rows))
    }

    /// Streams over `chunks` (of `window_s / 2`) with the intervals `rows` whose classes
    /// index `classes`.
    #[must_use]
    pub fn from_chunks(
        window_s: f64,
        chunks: Chunks,
        mut classes: Vec<String>,
        rows: Vec<IntervalRow>,
    ) -> Self {
        let positions: Vec<String> = BodyPosition::ALL
            .iter()
            .map(|p| p.code().to_owned())
            .filter(|c| chunks.meta.iter().any(|m| &m.position == c))
            .collect();
        let index: BTreeMap<&str, usize> = positions
            .iter()
            .enumerate()
            .map(|(i, p)| (p.as_str(), i))
            .collect();
        let mut slots: BTreeMap<(String, u32), BTreeMap<usize, usize>> = BTreeMap::new();
        let mut starts = BTreeMap::new();
        let mut participants = BTreeMap::new();
        for (row, m) in chunks.meta.iter().enumerate() {
            let key = (m.session.clone(), m.index);
            if let Some(&p) = index.get(m.position.as_str()) {
                slots.entry(key.clone()).or_default().insert(p, row);
            }
            starts.entry(key).or_insert(m.start_ns);
            participants.insert(m.session.clone(), m.participant.clone());
        }
        for m in &chunks.masked {
            starts
                .entry((m.session.clone(), m.index))
                .or_insert(m.start_ns);
            participants.insert(m.session.clone(), m.participant.clone());
        }
        if !classes.iter().any(|c| c == OTHER) {
            classes.push(OTHER.to_owned());
        }
        let mut intervals: Vec<Interval> = rows
            .into_iter()
            .filter_map(|r| {
                Some(Interval {
                    class: r.class?,
                    session: r.session,
                    start_ns: r.start_ns,
                    end_ns: r.end_ns,
                })
            })
            .collect();
        intervals.sort_by(|a, b| {
            (a.session.as_str(), a.start_ns, a.end_ns).cmp(&(
                b.session.as_str(),
                b.start_ns,
                b.end_ns,
            ))
        });
        Self {
            window_s,
            rate_hz: chunks.rate_hz,
            positions,
            classes,
            participants,
            intervals,
            chunks,
            slots,
            starts,
        }
    }

    /// The same streams with only the positions in `keep` as input (fewer channels):
    /// what a model trained on a missing-sensor subset reads.
    #[must_use]
    pub fn restricted(&self, keep: &BTreeSet<String>) -> Self {
        let index: BTreeMap<usize, usize> = self
            .positions
            .iter()
            .enumerate()
            .filter(|(_, p)| keep.contains(*p))
            .enumerate()
            .map(|(new, (old, _))| (old, new))
            .collect();
        let mut out = self.clone();
        out.positions.retain(|p| keep.contains(p));
        for slot in out.slots.values_mut() {
            *slot = slot
                .iter()
                .filter_map(|(p, row)| index.get(p).map(|&n| (n, *row)))
                .collect();
        }
        out
    }

    /// The sessions that record every position of `positions` (a missing-sensor subset
    /// is evaluated on those, as the release's `missing_sensor.json` lists them).
    #[must_use]
    pub fn sessions_with(&self, positions: &BTreeSet<String>) -> BTreeSet<String> {
        let want: BTreeSet<usize> = self
            .positions
            .iter()
            .enumerate()
            .filter(|(_, p)| positions.contains(*p))
            .map(|(i, _)| i)
            .collect();
        if want.len() < positions.len() {
            return BTreeSet::new();
        }
        let mut have: BTreeMap<&str, BTreeSet<usize>> = BTreeMap::new();
        for ((session, _), slot) in &self.slots {
            have.entry(session.as_str())
                .or_default()
                .extend(slot.keys().copied());
        }
        have.into_iter()
            .filter(|(_, ps)| want.is_subset(ps))
            .map(|(s, _)| s.to_owned())
            .collect()
    }

    /// Channels per sample.
    #[must_use]
    pub fn channels(&self) -> usize {
        self.positions.len() * CHANNELS
    }

    /// Index of [`OTHER`] in [`Self::classes`].
    #[must_use]
    pub fn other(&self) -> usize {
        self.classes.iter().position(|c| c == OTHER).unwrap_or(0)
    }

    /// The windows of `sessions`, with only the positions `allowed(session, position)`
    /// filled, in session then time order (unnormalized).
    pub fn cut(
        &self,
        sessions: &BTreeSet<String>,
        allowed: impl Fn(&str, &str) -> bool,
    ) -> WindowSet {
        let half = self.chunks.len;
        let (len, channels) = (2 * half, self.channels());
        let mut out = WindowSet {
            len,
            channels,
            ..WindowSet::default()
        };
        let duration_ns = (len as f64 / self.chunks.rate_hz * 1e9).round() as i64;
        let mut values = vec![0f32; len * channels];
        let mut present = vec![false; len * channels];
        for ((session, k), start_ns) in &self.starts {
            if !sessions.contains(session) {
                continue;
            }
            let next = (session.clone(), k + 1);
            if !self.starts.contains_key(&next) {
                continue;
            }
            values.fill(0.0);
            present.fill(false);
            let mut any = false;
            for (p, code) in self.positions.iter().enumerate() {
                if !allowed(session, code) {
                    continue;
                }
                let row = |key: &(String, u32)| self.slots.get(key).and_then(|m| m.get(&p));
                let (Some(&a), Some(&b)) = (row(&(session.clone(), *k)), row(&next)) else {
                    continue;
                };
                any = true;
                let groups = self.chunks.groups[a];
                for (part, chunk) in [a, b].into_iter().enumerate() {
                    let v = self.chunks.chunk(chunk);
                    for ch in 0..CHANNELS {
                        if !groups[ch / 3] {
                            continue;
                        }
                        for t in 0..half {
                            let i = (part * half + t) * channels + p * CHANNELS + ch;
                            values[i] = v[ch * half + t];
                            present[i] = true;
                        }
                    }
                }
            }
            if !any {
                out.dropped += 1;
                continue;
            }
            let end_ns = start_ns + duration_ns;
            out.x.extend_from_slice(&values);
            out.present.extend_from_slice(&present);
            out.label
                .push(self.label(session, *start_ns, end_ns) as i64);
            out.meta.push(WindowMeta {
                session: session.clone(),
                participant: self.participants.get(session).cloned().unwrap_or_default(),
                start_ns: *start_ns,
                end_ns,
            });
        }
        out
    }

    /// Majority by time over `[start_ns, end_ns)`; uncovered time is [`OTHER`].
    #[must_use]
    pub fn label(&self, session: &str, start_ns: i64, end_ns: i64) -> usize {
        let mut covered = vec![0i64; self.classes.len()];
        let mut total = 0i64;
        let first = self
            .intervals
            .partition_point(|iv| iv.session.as_str() < session);
        for iv in self.intervals[first..]
            .iter()
            .take_while(|iv| iv.session == session)
        {
            let overlap = iv.end_ns.min(end_ns) - iv.start_ns.max(start_ns);
            if overlap > 0 {
                covered[iv.class] += overlap;
                total += overlap;
            }
        }
        let other = self.other();
        covered[other] += (end_ns - start_ns - total).max(0);
        let mut best = 0;
        for (c, &t) in covered.iter().enumerate() {
            if t > covered[best] {
                best = c;
            }
        }
        best
    }

    /// The intervals of `sessions`, for interval-level scoring.
    #[must_use]
    pub fn intervals_of(&self, sessions: &BTreeSet<String>) -> Vec<Interval> {
        self.intervals
            .iter()
            .filter(|iv| sessions.contains(&iv.session))
            .cloned()
            .collect()
    }
}

/// Per-channel mean and standard deviation over the present values of a training part.
#[derive(Clone, Debug, PartialEq)]
pub struct Normalization {
    /// Mean per channel.
    pub mean: Vec<f32>,
    /// Standard deviation per channel (1 where a channel has no spread).
    pub std: Vec<f32>,
}

impl Normalization {
    /// Fits on `set`'s present values.
    #[must_use]
    pub fn fit(set: &WindowSet) -> Self {
        let c = set.channels;
        let (mut sum, mut sq, mut n) = (vec![0f64; c], vec![0f64; c], vec![0u64; c]);
        for (i, (&v, &p)) in set.x.iter().zip(&set.present).enumerate() {
            if p {
                let ch = i % c;
                sum[ch] += f64::from(v);
                sq[ch] += f64::from(v) * f64::from(v);
                n[ch] += 1;
            }
        }
        let mut mean = vec![0f32; c];
        let mut std = vec![1f32; c];
        for ch in 0..c {
            if n[ch] > 0 {
                let m = sum[ch] / n[ch] as f64;
                let var = (sq[ch] / n[ch] as f64 - m * m).max(0.0);
                mean[ch] = m as f32;
                if var.sqrt() > 1e-6 {
                    std[ch] = var.sqrt() as f32;
                }
            }
        }
        Self { mean, std }
    }

    /// Normalizes `set` in place: present values standardized, the rest zero.
    pub fn apply(&self, set: &mut WindowSet) {
        let c = set.channels;
        for (i, (v, &p)) in set.x.iter_mut().zip(&set.present).enumerate() {
            let ch = i % c;
            *v = if p {
                (*v - self.mean[ch]) / self.std[ch]
            } else {
                0.0
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn streams(intervals: Vec<Interval>) -> Streams {
        Streams {
            window_s: 1.0,
            rate_hz: 30.0,
            positions: vec!["wrist_r".into()],
            classes: vec!["sit".into(), "walk".into(), OTHER.into()],
            participants: BTreeMap::new(),
            intervals,
            chunks: Chunks::default(),
            slots: BTreeMap::new(),
            starts: BTreeMap::new(),
        }
    }

    fn iv(session: &str, s: i64, e: i64, class: usize) -> Interval {
        Interval {
            session: session.into(),
            start_ns: s,
            end_ns: e,
            class,
        }
    }

    #[test]
    fn a_window_takes_the_class_covering_most_of_it_and_other_for_the_rest() {
        let s = streams(vec![
            iv("a", 0, 400, 0),
            iv("a", 400, 1000, 1),
            iv("b", 0, 300, 0),
        ]);
        assert_eq!(s.label("a", 0, 1000), 1, "walk covers 600 of 1000");
        assert_eq!(s.label("a", 0, 500), 0, "sit covers 400 of 500");
        assert_eq!(s.label("b", 0, 1000), 2, "700 of 1000 uncovered: other");
        assert_eq!(s.label("c", 0, 1000), 2, "a session without intervals");
        assert_eq!(
            s.label("a", 200, 600),
            0,
            "a tie (200 each) goes to the lower class"
        );
    }

    #[test]
    fn normalization_standardizes_present_values_and_zeroes_the_rest() {
        let mut set = WindowSet {
            len: 2,
            channels: 2,
            x: vec![1.0, 5.0, 3.0, 7.0],
            present: vec![true, false, true, false],
            label: vec![0],
            meta: vec![WindowMeta {
                session: "a".into(),
                participant: "P01".into(),
                start_ns: 0,
                end_ns: 1,
            }],
            dropped: 0,
        };
        let n = Normalization::fit(&set);
        assert_eq!((n.mean[0], n.std[0]), (2.0, 1.0));
        assert_eq!((n.mean[1], n.std[1]), (0.0, 1.0), "no present value");
        n.apply(&mut set);
        assert_eq!(set.x, vec![-1.0, 0.0, 1.0, 0.0]);
    }
}
