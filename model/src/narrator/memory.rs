//! The training events as a memory of captions: each validation, test or narrated
//! event recalls the captions of the training events whose sensor tokens look most like
//! its own, for a retrieval-augmented prompt (SmallCap, Ramos et al. 2023: a frozen
//! decoder prompted with "Similar images show …" and the retrieved captions) and for the
//! nearest-neighbour captioner the report scores beside the model's captions.
//!
//! **Why.** The tokens carry the class (a linear probe on them reaches 81 % on P03) and
//! the captions did not say it: the frozen LM reads the Q-Former's soft prefix badly
//! (`docs/notes/experiments.md`). Text in the prompt is what a frozen instruction-tuned
//! LM reads best, and a caption recalled from the training data is text that already
//! names the activity in the experts' words.
//!
//! **What is compared.** An event is its tokens over the chunks the Q-Former reads
//! ([`event_chunks`]): per observed position, the histogram of its stage-1 codes (masked
//! chunks in a bin of their own), and its length. Two events' similarity is the mean,
//! over the query's positions, of the Bhattacharyya coefficient `Σ √(p·q)` of their
//! histograms (0 at a position the memory entry lacks: the missing-sensor protocols need
//! no special case), less `length_weight · |ln ℓ₁ − ln ℓ₂|`. The coefficient is the
//! cosine of the square-rooted histograms, the Hellinger kernel, which is what a
//! nearest-neighbour search over histograms is usually given. `length_weight` is 0.1:
//! in a leave-one-participant-out sweep over the 21 simulated participants other than
//! P03 (with P03's tokenizer), 1-NN Macro-F1 over present classes was 0.64 without the
//! length term, 0.70 at 0.1, 0.70 at 0.3 (`docs/notes/experiments.md`).
//! [`RecallKernel::TfIdf`] replaces the coefficient by the cosine of the histograms'
//! TF-IDF vectors (each share times `ln((1 + n) / (1 + df)) + 1`, `df` of the `n`
//! entries observing the position hold the code there), so that a code nearly every
//! event holds weighs little; on nine tokenizer draws its nearest caption was level with
//! Hellinger's (validation Macro-F1 +0.007 ± 0.020, test −0.004 ± 0.005), which stays the
//! default.
//!
//! **Mirrored** ([`MemoryFile::mirror`], `--recall-mirror`). The simulated participants
//! are right- or left-handed, and a manipulation (drinking, pouring, picking up, placing,
//! reaching) moves the dominant hand's wrist and forearm. A left-handed subject's drink
//! then has a right-handed one's codes, if anywhere, at the other side's positions, where
//! the plain search does not look. A mirror-invariant memory compares each event as it is and
//! with its left and right positions swapped and keeps the better similarity. On the
//! simulated set's fold P01, whose held-out subject is left-handed (with 2 of the 21
//! others), it lifted the nearest caption's test Macro-F1 from 0.556 and 0.642 to 0.789
//! and 0.785 on two tokenizer draws of three (`docs/notes/experiments.md`).
//!
//! **Gated by handedness** ([`MemoryFile::hand`], `--recall-hand`). The mirror above
//! decides per event and per entry, so a right-handed subject's event can prefer a
//! swapped match over the right one. The gate decides per session, from the signals
//! ([`super::hand`]: the arm whose gyroscopes rotate more is the dominant one): the arm
//! positions of every left-dominant session, entries and queries alike, are read as the
//! other side's, and the search is then the plain one. Only the arms move, since
//! handedness is an arm's; the legs, head and trunk stay as they are. Leave one
//! participant out inside P03's memory, 1-NN put a left-handed participant's
//! manipulations in their class 25.9 % of the time plain, 48.1 % mirrored per event,
//! and 66.7 % gated, with the right-handed unchanged or better
//! (`docs/notes/experiments.md`).
//!
//! **No leak in training.** A training event recalls only from other participants'
//! events, so the prompt it learns from is as informative as a test subject's will be
//! (SmallCap leaves out only the image's own captions; here a subject's other events
//! would be neighbours no test subject has). Validation, test and narrated events recall
//! from the whole memory.
//!
//! **What a recalled entry says.** Each entry keeps every expert narration of its
//! interval, the first as its caption. A prompt says the first by default, or all of
//! them ([`RecallNarrations::All`]: `fixing the glasses / adjusting the glasses`). Why
//! the option: a training step's target is one of the interval's narrations drawn at
//! random (two paraphrases an interval in the simulated set), so a neighbour of the right
//! activity that shows only its first narration states the target's words about half the
//! time, and the LM learns to depart from a right neighbour about as often. With every
//! narration shown, a right neighbour holds the target's words whenever the two
//! intervals share their paraphrases, so a departure has to come from the evidence more
//! often. Screened on three folds it moved the words, not the classes
//! (`docs/notes/experiments.md`), so the default stays the first.
//!
//! The memory is `RUN/memory.json`, written when training starts, read by `narrated
//! narrate`.

use super::config::{RecallKernel, RecallNarrations};
use super::events::{CaptionEvent, event_chunks};
use super::hand::{ArmActivity, is_arm};
use crate::segmenter::data::Timeline;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::Path;

/// The memory's file in a narrator run folder.
pub const MEMORY_FILE: &str = "memory.json";

/// `format` of `RUN/memory.json`.
pub const MEMORY_FORMAT: &str = "narrated.narrator-memory/1";

/// One position's codes over an event's chunks.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PositionCounts {
    /// The position's index in [`narrated_dataset::BodyPosition::ALL`].
    pub body: usize,
    /// `(code, chunks)`, by code; the masked bin is the codebook size.
    pub counts: Vec<(u16, u16)>,
}

/// One training event of the memory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    /// Its session.
    pub session: String,
    /// Its participant (a training event never recalls its own participant's).
    pub participant: String,
    /// Start on the session's token clock, s.
    pub start_s: f64,
    /// End, s.
    pub end_s: f64,
    /// Its codes, per observed position in body order.
    pub tokens: Vec<PositionCounts>,
    /// The caption it gives a prompt: the interval's first expert narration, normalized.
    pub caption: String,
    /// The interval's other expert narrations, normalized, distinct from `caption` and
    /// from each other (absent in memories written before they were kept: those recall
    /// the first alone).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub paraphrases: Vec<String>,
    /// The interval's taxonomy class.
    pub class: Option<String>,
    /// Whether the handedness gate reads its arm positions as the other side's (its
    /// session is left-dominant; absent when not, and in memories without the gate).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub arms_swapped: bool,
}

impl Entry {
    /// What a prompt says of the entry: its caption, or every narration, the caption
    /// first.
    #[must_use]
    pub fn said(&self, narrations: RecallNarrations) -> Vec<String> {
        let mut said = vec![self.caption.clone()];
        if narrations == RecallNarrations::All {
            said.extend(self.paraphrases.iter().cloned());
        }
        said
    }
}

/// One entry recalled for an event.
#[derive(Clone, Debug, PartialEq)]
pub struct Recalled {
    /// The narrations the prompt says of it ([`Entry::said`]).
    pub said: Vec<String>,
    /// Its similarity to the event.
    pub similarity: f64,
}

impl Recalled {
    /// The narrations as one phrase of the prompt: `fixing the glasses / adjusting the
    /// glasses`.
    #[must_use]
    pub fn text(&self) -> String {
        self.said.join(" / ")
    }
}

/// `RUN/memory.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MemoryFile {
    /// Always [`MEMORY_FORMAT`].
    pub format: String,
    /// Codebook size of the tokens (the masked bin).
    pub codebook: usize,
    /// Chunk duration, s.
    pub chunk_s: f64,
    /// Chunks per position an event reads.
    pub max_chunks: usize,
    /// The length term's weight.
    pub length_weight: f64,
    /// How two histograms at a position compare (memories written before the choice
    /// existed are Hellinger's, and a Hellinger memory is written as they were).
    #[serde(default, skip_serializing_if = "is_hellinger")]
    pub kernel: RecallKernel,
    /// Whether an event is compared with each entry twice, as it is and with its two
    /// sides swapped ([`mirrored`]), the better of the two counting (memories written
    /// before the option did not, and one that does not is written as they were).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mirror: bool,
    /// Whether the handedness gate is on ([`Memory::with_hand`]): the entries marked
    /// [`Entry::arms_swapped`], and every event asked about whose session is
    /// left-dominant, are compared with their arms swapped (absent when off, so memories
    /// without it read and are written as before).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub hand: bool,
    /// The training events, in the part's order.
    pub entries: Vec<Entry>,
}

#[allow(clippy::trivially_copy_pass_by_ref)] // serde's skip_serializing_if passes a reference
fn is_hellinger(k: &RecallKernel) -> bool {
    *k == RecallKernel::Hellinger
}

/// An event as the search compares it: per position, a unit vector over the codes (the
/// square-rooted shares for Hellinger's kernel, the normalized TF-IDF weights for the
/// other), so that a position's similarity is the dot product of two of them.
#[derive(Clone, Debug)]
struct Key {
    positions: Vec<(usize, Vec<(u16, f32)>)>,
    log_len: f64,
}

/// The memory, searchable.
#[derive(Clone, Debug)]
pub struct Memory {
    file: MemoryFile,
    keys: Vec<Key>,
    /// TF-IDF's weights (none for Hellinger's kernel).
    idf: Option<Idf>,
    /// With the handedness gate, the sessions asked about that are left-dominant;
    /// `None` until [`Memory::set_query_hands`] gives them.
    left_queries: Option<BTreeSet<String>>,
}

/// Inverse document frequencies of the entries' codes.
#[derive(Clone, Debug)]
struct Idf {
    /// Per (position, code).
    code: HashMap<(usize, u16), f32>,
    /// Per position, of a code no entry holds there.
    unseen: HashMap<usize, f32>,
}

/// What the memory reads of an event's session.
#[derive(Clone, Copy, Debug)]
pub struct Reading {
    /// Codebook size (the masked bin).
    pub codebook: usize,
    /// Chunk duration, s.
    pub chunk_s: f64,
    /// Chunks per position an event reads.
    pub max_chunks: usize,
}

impl Reading {
    /// The codes of `[start_s, end_s]` per observed position of `timeline`.
    #[must_use]
    pub fn counts(&self, timeline: &Timeline, start_s: f64, end_s: f64) -> Vec<PositionCounts> {
        let (first, last) = event_chunks(start_s, end_s, self.chunk_s, self.max_chunks);
        let masked = u16::try_from(self.codebook).unwrap_or(u16::MAX);
        timeline
            .tracks
            .iter()
            .map(|track| {
                let mut counts = std::collections::BTreeMap::<u16, u16>::new();
                for chunk in first..last {
                    let code = track.tokens.get(chunk).copied().flatten().unwrap_or(masked);
                    *counts.entry(code).or_default() += 1;
                }
                PositionCounts {
                    body: track.body,
                    counts: counts.into_iter().collect(),
                }
            })
            .collect()
    }
}

/// `tokens` as a [`Key`]: with no `idf`, the square roots of the shares (unit vectors
/// since the shares sum to 1: their dot product is the Bhattacharyya coefficient); with
/// one, the shares weighted by it and scaled to unit length (a cosine).
fn key(tokens: &[PositionCounts], start_s: f64, end_s: f64, idf: Option<&Idf>) -> Key {
    let positions = tokens
        .iter()
        .map(|p| {
            let total = p
                .counts
                .iter()
                .map(|&(_, n)| f32::from(n))
                .sum::<f32>()
                .max(1.0);
            let shares = p
                .counts
                .iter()
                .map(|&(code, n)| (code, f32::from(n) / total));
            let vector: Vec<(u16, f32)> = match idf {
                Some(idf) => {
                    unit(shares.map(|(code, share)| (code, share * idf.weight(p.body, code))))
                }
                None => shares.map(|(code, share)| (code, share.sqrt())).collect(),
            };
            (p.body, vector)
        })
        .collect();
    Key {
        positions,
        log_len: (end_s - start_s).max(1e-3).ln(),
    }
}

impl Idf {
    /// The weight of `code` at position `body`.
    fn weight(&self, body: usize, code: u16) -> f32 {
        self.code
            .get(&(body, code))
            .or_else(|| self.unseen.get(&body))
            .copied()
            .unwrap_or(1.0)
    }
}

/// `v` scaled to unit length.
fn unit(v: impl Iterator<Item = (u16, f32)>) -> Vec<(u16, f32)> {
    let v: Vec<(u16, f32)> = v.collect();
    let norm = v.iter().map(|(_, x)| x * x).sum::<f32>().sqrt().max(1e-12);
    v.into_iter().map(|(code, x)| (code, x / norm)).collect()
}

/// Smoothed inverse document frequencies of the entries' codes, per position:
/// `ln((1 + n) / (1 + df)) + 1` (scikit-learn's `smooth_idf`), `n` the entries that
/// observe the position, `df` those whose histogram there holds the code (0 for a code
/// no entry holds there).
fn inverse_frequencies(entries: &[Entry]) -> Idf {
    let mut df: HashMap<(usize, u16), u32> = HashMap::new();
    let mut n: HashMap<usize, u32> = HashMap::new();
    for e in entries {
        for p in &e.tokens {
            *n.entry(p.body).or_default() += 1;
            for &(code, _) in &p.counts {
                *df.entry((p.body, code)).or_default() += 1;
            }
        }
    }
    let idf = |n: u32, df: u32| (f64::from(1 + n) / f64::from(1 + df)).ln() as f32 + 1.0;
    Idf {
        code: df
            .into_iter()
            .map(|((body, code), d)| ((body, code), idf(n[&body], d)))
            .collect(),
        unseen: n
            .into_iter()
            .map(|(body, count)| (body, idf(count, 0)))
            .collect(),
    }
}

/// `tokens` with the positions `moved` picks at their
/// [`narrated_dataset::BodyPosition::mirror`], the others as they are (positions in body
/// order again).
fn sides_swapped(
    tokens: &[PositionCounts],
    moved: impl Fn(narrated_dataset::BodyPosition) -> bool,
) -> Vec<PositionCounts> {
    let all = narrated_dataset::BodyPosition::ALL;
    let mut out: Vec<PositionCounts> = tokens
        .iter()
        .map(|p| PositionCounts {
            body: all
                .get(p.body)
                .filter(|b| moved(**b))
                .map_or(p.body, |b| b.mirror().index()),
            counts: p.counts.clone(),
        })
        .collect();
    out.sort_by_key(|p| p.body);
    out
}

/// `tokens` as the other side of the body would carry them: every position's codes at
/// its mirror.
///
/// Why a swap can stand for a mirror of the motion: a left-handed wearer's drinking moves
/// the left wrist as a right-handed one's moves the right, mirrored through the body's
/// midplane, which in a sensor's frame flips the sign of axes, and the Spectral tokenizer
/// reads magnitude spectra (|STFT|, |CWT|), which a sign flip leaves as they are. How
/// alike a tokenizer draw codes the two sides is measured, not assumed: the search keeps
/// the plain similarity and takes the swapped one only where it is higher.
fn mirrored(tokens: &[PositionCounts]) -> Vec<PositionCounts> {
    sides_swapped(tokens, |_| true)
}

/// `tokens` with only the arm positions ([`is_arm`]) on the other side: the gate's view
/// of a left-dominant session.
fn arms_swapped(tokens: &[PositionCounts]) -> Vec<PositionCounts> {
    sides_swapped(tokens, is_arm)
}

/// `Σ √(p·q)` of two square-rooted histograms sorted by code.
fn coefficient(a: &[(u16, f32)], b: &[(u16, f32)]) -> f32 {
    let (mut i, mut j, mut sum) = (0, 0, 0.0);
    while i < a.len() && j < b.len() {
        match a[i].0.cmp(&b[j].0) {
            std::cmp::Ordering::Less => i += 1,
            std::cmp::Ordering::Greater => j += 1,
            std::cmp::Ordering::Equal => {
                sum += a[i].1 * b[j].1;
                i += 1;
                j += 1;
            }
        }
    }
    sum
}

impl Memory {
    /// The memory of `events` (training events of `timelines` with a narration).
    #[must_use]
    pub fn build(
        timelines: &[Timeline],
        events: &[CaptionEvent],
        reading: Reading,
        length_weight: f64,
        kernel: RecallKernel,
    ) -> Self {
        let entries = events
            .iter()
            .filter_map(|e| {
                let t = &timelines[e.session];
                let (caption, rest) = e.references.split_first()?;
                let mut paraphrases: Vec<String> = Vec::new();
                for r in rest {
                    if r != caption && !paraphrases.contains(r) {
                        paraphrases.push(r.clone());
                    }
                }
                Some(Entry {
                    session: t.session.clone(),
                    participant: t.participant.clone(),
                    start_s: e.start_s,
                    end_s: e.end_s,
                    tokens: reading.counts(t, e.start_s, e.end_s),
                    caption: caption.clone(),
                    paraphrases,
                    class: e.class.clone(),
                    arms_swapped: false,
                })
            })
            .collect();
        Self::from_file(MemoryFile {
            format: MEMORY_FORMAT.to_owned(),
            codebook: reading.codebook,
            chunk_s: reading.chunk_s,
            max_chunks: reading.max_chunks,
            length_weight,
            kernel,
            mirror: false,
            hand: false,
            entries,
        })
    }

    /// The memory comparing events mirrored too when `on` ([`MemoryFile::mirror`]): a
    /// left-handed subject's dominant-hand events then find a right-handed one's.
    #[must_use]
    pub fn with_mirror(mut self, on: bool) -> Self {
        self.file.mirror = on;
        self
    }

    /// The memory with the handedness gate on ([`MemoryFile::hand`]): each entry whose
    /// session `activity` finds left-dominant is compared with its arms swapped, and so
    /// is each event asked about whose session is (`activity` holds the sessions of the
    /// events to come too, or [`Memory::set_query_hands`] gives them later).
    #[must_use]
    pub fn with_hand(mut self, activity: &BTreeMap<String, ArmActivity>) -> Self {
        self.file.hand = true;
        for e in &mut self.file.entries {
            e.arms_swapped = activity
                .get(&e.session)
                .is_some_and(ArmActivity::left_dominant);
        }
        let mut memory = Self::from_file(self.file);
        memory.set_query_hands(activity);
        memory
    }

    /// The sessions asked about, by arm activity: with the gate on, the left-dominant
    /// ones are compared with their arms swapped (a session `activity` lacks is compared
    /// as it is). Without the gate, nothing changes.
    pub fn set_query_hands(&mut self, activity: &BTreeMap<String, ArmActivity>) {
        self.left_queries = Some(
            activity
                .iter()
                .filter(|(_, a)| a.left_dominant())
                .map(|(s, _)| s.clone())
                .collect(),
        );
    }

    /// Whether the handedness gate is on, so that the sessions asked about need their arm
    /// activity ([`Memory::set_query_hands`]).
    #[must_use]
    pub fn hand(&self) -> bool {
        self.file.hand
    }

    /// The sessions the gate reads with their arms swapped (none when it is off).
    #[must_use]
    pub fn swapped_sessions(&self) -> Vec<String> {
        if !self.file.hand {
            return Vec::new();
        }
        self.left_queries.iter().flatten().cloned().collect()
    }

    /// Whether the gate is on and the sessions asked about have not been given yet
    /// (searching now would read a left-handed subject's arms as they are).
    #[must_use]
    pub fn awaits_hands(&self) -> bool {
        self.file.hand && self.left_queries.is_none()
    }

    fn from_file(file: MemoryFile) -> Self {
        let idf = match file.kernel {
            RecallKernel::Hellinger => None,
            RecallKernel::TfIdf => Some(inverse_frequencies(&file.entries)),
        };
        let keys = file
            .entries
            .iter()
            .map(|e| {
                let tokens = if e.arms_swapped {
                    arms_swapped(&e.tokens)
                } else {
                    e.tokens.clone()
                };
                key(&tokens, e.start_s, e.end_s, idf.as_ref())
            })
            .collect();
        Self {
            file,
            keys,
            idf,
            left_queries: None,
        }
    }

    /// Reads `path` (a [`MemoryFile`]).
    ///
    /// # Errors
    /// The file is missing, not JSON, of another format, or empty.
    pub fn load(path: &Path) -> Result<Self> {
        let bad = |message: String| Error::Model {
            path: path.to_owned(),
            message,
        };
        let file: MemoryFile = serde_json::from_slice(&fs_err::read(path)?)
            .map_err(|e| bad(format!("not a narrator memory: {e}")))?;
        if file.format != MEMORY_FORMAT {
            return Err(bad(format!(
                "format `{}`, expected `{MEMORY_FORMAT}`",
                file.format
            )));
        }
        if file.entries.is_empty() {
            return Err(bad("no entries: nothing to recall".into()));
        }
        Ok(Self::from_file(file))
    }

    /// Writes the memory to `path`, whole or not at all.
    ///
    /// # Errors
    /// Writing.
    pub fn save(&self, path: &Path) -> Result<()> {
        let bytes = serde_json::to_vec(&self.file)
            .map_err(|e| Error::Invalid(format!("narrator memory: {e}")))?;
        narrated_dataset::write_atomic(path, &bytes)?;
        Ok(())
    }

    /// What the memory reads of an event (the run's, checked at load by the caller).
    #[must_use]
    pub fn reading(&self) -> Reading {
        Reading {
            codebook: self.file.codebook,
            chunk_s: self.file.chunk_s,
            max_chunks: self.file.max_chunks,
        }
    }

    /// Its entries.
    #[must_use]
    pub fn entries(&self) -> &[Entry] {
        &self.file.entries
    }

    /// The similarity of the event `q` to the entry `m`: the mean over `q`'s positions of
    /// their histograms' kernel (0 where `m` lacks the position), less the length term.
    fn similarity(&self, q: &Key, m: &Key) -> f64 {
        let n = q.positions.len().max(1) as f32;
        let shared: f32 = q
            .positions
            .iter()
            .filter_map(|(body, a)| {
                let (_, b) = m.positions.iter().find(|(p, _)| p == body)?;
                Some(coefficient(a, b))
            })
            .sum();
        f64::from(shared / n) - self.file.length_weight * (q.log_len - m.log_len).abs()
    }

    /// The entries by similarity to `e`, best first (ties by entry order), with their
    /// similarities, leaving out `participant`'s.
    fn ranked(
        &self,
        timelines: &[Timeline],
        e: &CaptionEvent,
        participant: Option<&str>,
    ) -> Vec<(usize, f64)> {
        let timeline = &timelines[e.session];
        let mut counts = self.reading().counts(timeline, e.start_s, e.end_s);
        if self.file.hand
            && self
                .left_queries
                .as_ref()
                .is_some_and(|left| left.contains(&timeline.session))
        {
            counts = arms_swapped(&counts);
        }
        let idf = self.idf.as_ref();
        let q = key(&counts, e.start_s, e.end_s, idf);
        let swapped = self
            .file
            .mirror
            .then(|| key(&mirrored(&counts), e.start_s, e.end_s, idf));
        let mut scored: Vec<(usize, f64)> = self
            .keys
            .iter()
            .enumerate()
            .filter(|&(i, _)| participant != Some(self.file.entries[i].participant.as_str()))
            .map(|(i, m)| {
                let s = self.similarity(&q, m);
                (
                    i,
                    swapped.as_ref().map_or(s, |q| s.max(self.similarity(q, m))),
                )
            })
            .collect();
        scored.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        scored
    }

    /// The `k` most similar entries' captions for each of `events`, distinct, best
    /// first; with `own_out`, never an event's own participant's.
    #[must_use]
    pub fn recall(
        &self,
        timelines: &[Timeline],
        events: &[CaptionEvent],
        k: usize,
        own_out: bool,
    ) -> Vec<Vec<String>> {
        self.recall_scored(timelines, events, k, own_out, RecallNarrations::First)
            .into_iter()
            .map(|said| said.into_iter().flat_map(|r| r.said).collect())
            .collect()
    }

    /// The `k` most similar entries for each of `events`, each with what a prompt says of
    /// it under `narrations` and its similarity: best first, no two saying the same
    /// (an entry that says what a more similar one said is passed over, so the
    /// similarity of what is said is that of its most similar entry); with `own_out`,
    /// never an event's own participant's.
    #[must_use]
    pub fn recall_scored(
        &self,
        timelines: &[Timeline],
        events: &[CaptionEvent],
        k: usize,
        own_out: bool,
        narrations: RecallNarrations,
    ) -> Vec<Vec<Recalled>> {
        events
            .iter()
            .map(|e| {
                let own = own_out.then(|| timelines[e.session].participant.as_str());
                let mut out: Vec<Recalled> = Vec::with_capacity(k);
                for (i, similarity) in self.ranked(timelines, e, own) {
                    if out.len() == k {
                        break;
                    }
                    let said = self.file.entries[i].said(narrations);
                    if !out.iter().any(|r| r.said == said) {
                        out.push(Recalled { said, similarity });
                    }
                }
                out
            })
            .collect()
    }

    /// The captions of each event's `k` most similar entries, best first, with repeats:
    /// every entry is one vote (what [`super::consensus`] reads); the first is
    /// [`Memory::nearest`]'s caption.
    #[must_use]
    pub fn neighbours(
        &self,
        timelines: &[Timeline],
        events: &[CaptionEvent],
        k: usize,
    ) -> Vec<Vec<String>> {
        events
            .iter()
            .map(|e| {
                self.ranked(timelines, e, None)
                    .into_iter()
                    .take(k)
                    .map(|(i, _)| self.file.entries[i].caption.clone())
                    .collect()
            })
            .collect()
    }

    /// Each event's nearest entry's caption: the nearest-neighbour captioner.
    #[must_use]
    pub fn nearest(&self, timelines: &[Timeline], events: &[CaptionEvent]) -> Vec<String> {
        self.recall(timelines, events, 1, false)
            .into_iter()
            .map(|mut c| c.pop().unwrap_or_default())
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::segmenter::data::Track;

    fn timeline(session: &str, participant: &str, chest: Vec<Option<u16>>) -> Timeline {
        Timeline {
            session: session.into(),
            participant: participant.into(),
            origin_ns: 0,
            chunks: chest.len(),
            tracks: vec![Track {
                position: "chest".into(),
                body: 0,
                tokens: chest,
            }],
            events: Vec::new(),
        }
    }

    fn event(session: usize, start_s: f64, caption: &str) -> CaptionEvent {
        CaptionEvent {
            session,
            start_s,
            end_s: start_s + 4.0,
            references: vec![caption.into(), format!("{caption}, said otherwise")],
            class: Some(caption.split(' ').next().unwrap_or_default().into()),
        }
    }

    const READING: Reading = Reading {
        codebook: 8,
        chunk_s: 2.0,
        max_chunks: 10,
    };

    /// Two participants whose chest says code 1 while walking and code 2 while sitting
    /// (a masked chunk inside one sit); a third participant's events recall by code.
    #[test]
    fn events_recall_the_captions_of_the_events_whose_tokens_they_share() {
        let walk_sit = |p: &str| {
            timeline(
                &format!("{p}_s1"),
                p,
                vec![Some(1), Some(1), Some(2), None, Some(1), Some(1)],
            )
        };
        let timelines = vec![
            walk_sit("P01"),
            walk_sit("P02"),
            timeline("P03_s1", "P03", vec![Some(2), Some(2), Some(1), Some(1)]),
        ];
        let train = vec![
            event(0, 0.0, "walk forward"),
            event(0, 4.0, "sit down"),
            event(1, 0.0, "walk ahead"),
            event(1, 4.0, "sit still"),
            event(1, 8.0, "walk on"),
        ];
        let memory = Memory::build(&timelines, &train, READING, 0.1, RecallKernel::Hellinger);
        assert_eq!(memory.entries().len(), 5);
        assert_eq!(memory.entries()[1].tokens[0].counts, vec![(2, 1), (8, 1)]);
        let test = vec![event(2, 0.0, "sit"), event(2, 4.0, "walk")];
        assert_eq!(
            memory.nearest(&timelines, &test),
            vec!["sit down".to_owned(), "walk forward".to_owned()]
        );
        // Training events recall other participants only, distinct captions, best first.
        let recalled = memory.recall(&timelines, &train[..2], 2, true);
        assert_eq!(
            recalled[0],
            vec!["walk ahead".to_owned(), "walk on".to_owned()]
        );
        assert_eq!(recalled[1][0], "sit still");
        // Without the exclusion an event finds itself first, at similarity 1 (the same
        // histogram, the same length).
        assert_eq!(
            memory.recall(&timelines, &train[..1], 1, false)[0],
            vec!["walk forward".to_owned()]
        );
        let scored =
            memory.recall_scored(&timelines, &train[..1], 3, false, RecallNarrations::First);
        assert!((scored[0][0].similarity - 1.0).abs() < 1e-6, "{scored:?}");
        assert!(
            scored[0]
                .windows(2)
                .all(|w| w[0].similarity >= w[1].similarity),
            "{scored:?}"
        );
    }

    /// A code every kind of event holds (standing still, at the start of most intervals)
    /// decides Hellinger's kernel; TF-IDF weighs it down and the rarer code decides.
    #[test]
    fn tf_idf_weighs_down_the_codes_most_events_hold() {
        let reading = Reading {
            chunk_s: 1.0,
            ..READING
        };
        let chunks = |codes: &[u16]| codes.iter().map(|&c| Some(c)).collect::<Vec<_>>();
        let train_codes = [0, 0, 0, 0, 2, 2, 2, 3, 0, 0, 1, 1, 0, 0, 0, 1];
        let timelines = vec![
            timeline("P01_s1", "P01", chunks(&train_codes)),
            timeline("P02_s1", "P02", chunks(&[0, 0, 2, 2])),
        ];
        let train = vec![
            event(0, 0.0, "stand still"),
            event(0, 4.0, "stir the pot"),
            event(0, 8.0, "walk on"),
            event(0, 12.0, "walk ahead"),
        ];
        let test = vec![event(1, 0.0, "stir")];
        let hellinger = Memory::build(&timelines, &train, reading, 0.1, RecallKernel::Hellinger);
        let tf_idf = Memory::build(&timelines, &train, reading, 0.1, RecallKernel::TfIdf);
        assert_eq!(
            hellinger.nearest(&timelines, &test),
            vec!["stand still".to_owned()]
        );
        assert_eq!(
            tf_idf.nearest(&timelines, &test),
            vec!["stir the pot".to_owned()]
        );
        // An event is still its own nearest, at similarity 1 (unit vectors).
        let own = tf_idf.recall_scored(&timelines, &train[1..2], 1, false, RecallNarrations::First);
        assert!((own[0][0].similarity - 1.0).abs() < 1e-6, "{own:?}");
        // The kernel travels with the memory; a Hellinger memory is written as before it
        // existed.
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("h.json"), dir.path().join("t.json"));
        hellinger.save(&a).unwrap();
        tf_idf.save(&b).unwrap();
        assert!(!fs_err::read_to_string(&a).unwrap().contains("kernel"));
        let loaded = Memory::load(&b).unwrap();
        assert_eq!(
            loaded.nearest(&timelines, &test),
            vec!["stir the pot".to_owned()]
        );
    }

    /// Every narration of an interval is kept (the repeated one once); a prompt says the
    /// first, or all of them, and under `All` entries are distinct by all they say.
    #[test]
    fn entries_keep_every_narration_and_say_all_of_them_when_asked() {
        let timelines = vec![
            timeline("P01_s1", "P01", vec![Some(1); 6]),
            timeline("P02_s1", "P02", vec![Some(1); 2]),
        ];
        let mut twice = event(0, 4.0, "walk forward");
        twice.references = vec!["walk forward".into(), "walk forward".into()];
        let train = vec![event(0, 0.0, "walk forward"), twice];
        let memory = Memory::build(&timelines, &train, READING, 0.1, RecallKernel::Hellinger);
        assert_eq!(
            memory.entries()[0].paraphrases,
            ["walk forward, said otherwise"]
        );
        assert!(memory.entries()[1].paraphrases.is_empty());
        let q = [event(1, 0.0, "walk")];
        let first = memory.recall_scored(&timelines, &q, 4, false, RecallNarrations::First);
        assert_eq!(
            first[0].len(),
            1,
            "both entries say `walk forward`: {first:?}"
        );
        let all = memory.recall_scored(&timelines, &q, 4, false, RecallNarrations::All);
        assert_eq!(all[0].len(), 2, "{all:?}");
        assert_eq!(
            all[0][0].text(),
            "walk forward / walk forward, said otherwise"
        );
        assert_eq!(all[0][1].text(), "walk forward");
        // A memory written before the paraphrases were kept reads them as none.
        let mut old = serde_json::to_value(&memory.file).unwrap();
        old["entries"][0]
            .as_object_mut()
            .unwrap()
            .remove("paraphrases");
        let old: MemoryFile = serde_json::from_value(old).unwrap();
        assert!(old.entries[0].paraphrases.is_empty());
        assert_eq!(old.entries[0].said(RecallNarrations::All), ["walk forward"]);
    }

    #[test]
    fn swapping_arms_leaves_the_midline_and_the_legs() {
        use narrated_dataset::BodyPosition as B;
        let at = |p: B, code| PositionCounts {
            body: p.index(),
            counts: vec![(code, 1)],
        };
        let items = vec![
            at(B::Pelvis, 0),
            at(B::ForearmLeft, 1),
            at(B::WristRight, 2),
            at(B::ThighLeft, 3),
        ];
        let swapped = arms_swapped(&items);
        assert_eq!(
            swapped,
            vec![
                at(B::Pelvis, 0),
                at(B::ForearmRight, 1),
                at(B::WristLeft, 2),
                at(B::ThighLeft, 3),
            ]
        );
        assert_eq!(arms_swapped(&swapped), items);
    }

    /// Two wrists' tracks of one chunk pair each.
    fn wrists(session: &str, l: u16, r: u16) -> Timeline {
        let track = |position: narrated_dataset::BodyPosition, code| Track {
            position: position.code().into(),
            body: position.index(),
            tokens: vec![Some(code); 2],
        };
        Timeline {
            chunks: 2,
            tracks: vec![
                track(narrated_dataset::BodyPosition::WristLeft, l),
                track(narrated_dataset::BodyPosition::WristRight, r),
            ],
            ..timeline(session, &session[..3], Vec::new())
        }
    }

    /// With the gate, a left-dominant session's arms are read as the other side's on
    /// both sides of the search, and a gated memory is saved and read back as one.
    #[test]
    fn the_handedness_gate_reads_left_dominant_sessions_arms_as_the_other_sides() {
        use crate::narrator::hand::ArmActivity;
        // Training: P01 right-handed (drinks with the right), P02 left-handed (pours with
        // the left), P05 right-handed at rest. Test: P03 left-handed drinking, P04
        // right-handed pouring.
        let timelines = vec![
            wrists("P01_s1", 0, 3),
            wrists("P05_s1", 0, 0),
            wrists("P02_s1", 5, 0),
            wrists("P03_s1", 3, 0),
            wrists("P04_s1", 0, 5),
        ];
        let train = vec![
            event(0, 0.0, "drink water"),
            event(1, 0.0, "rest a while"),
            event(2, 0.0, "pour the tea"),
        ];
        let test = vec![event(3, 0.0, "drink"), event(4, 0.0, "pour")];
        let hand = |left: f64| ArmActivity {
            left,
            right: 1.0,
            pairs: 1,
        };
        let activity: BTreeMap<String, ArmActivity> = [
            ("P01_s1", hand(0.5)),
            ("P05_s1", hand(0.9)),
            ("P02_s1", hand(2.0)),
            ("P03_s1", hand(1.5)),
            ("P04_s1", hand(0.7)),
        ]
        .into_iter()
        .map(|(s, a)| (s.to_owned(), a))
        .collect();
        let plain = Memory::build(&timelines, &train, READING, 0.1, RecallKernel::Hellinger);
        assert_eq!(
            plain.nearest(&timelines, &test),
            vec!["rest a while".to_owned(), "drink water".to_owned()]
        );
        let gated = plain.clone().with_hand(&activity);
        assert!(gated.hand() && !gated.awaits_hands());
        let swapped: Vec<bool> = gated.entries().iter().map(|e| e.arms_swapped).collect();
        assert_eq!(swapped, vec![false, false, true]);
        // The left-handed subject's drink finds the right-handed drink, and the
        // right-handed subject's pour the left-handed pour.
        assert_eq!(
            gated.nearest(&timelines, &test),
            vec!["drink water".to_owned(), "pour the tea".to_owned()]
        );
        // A right-handed session's events against right-handed entries: as plain.
        assert_eq!(
            gated.nearest(&timelines, &train[..2]),
            plain.nearest(&timelines, &train[..2])
        );
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("plain.json"), dir.path().join("gated.json"));
        plain.save(&a).unwrap();
        gated.save(&b).unwrap();
        let text = fs_err::read_to_string(&a).unwrap();
        assert!(!text.contains("\"hand\"") && !text.contains("\"arms_swapped\""));
        // Loaded, the entries keep their sides; the sessions asked about must be given.
        let mut loaded = Memory::load(&b).unwrap();
        assert!(loaded.awaits_hands());
        loaded.set_query_hands(&activity);
        assert_eq!(
            loaded.nearest(&timelines, &test),
            vec!["drink water".to_owned(), "pour the tea".to_owned()]
        );
    }

    /// A right-handed participant drinks with the right wrist (code 3 there), a
    /// left-handed one with the left: only the mirrored comparison finds the drink, and
    /// a mirror-invariant memory is saved and read back as one.
    #[test]
    fn a_mirrored_memory_matches_the_other_hand() {
        let wrists =
            |session: &str, participant: &str, l: Vec<Option<u16>>, r: Vec<Option<u16>>| {
                let track = |position: narrated_dataset::BodyPosition, tokens| Track {
                    position: position.code().into(),
                    body: position.index(),
                    tokens,
                };
                Timeline {
                    chunks: l.len(),
                    tracks: vec![
                        track(narrated_dataset::BodyPosition::WristLeft, l),
                        track(narrated_dataset::BodyPosition::WristRight, r),
                    ],
                    ..timeline(session, participant, Vec::new())
                }
            };
        let s = |c: u16| vec![Some(c); 2];
        let timelines = vec![
            wrists(
                "P01_s1",
                "P01",
                [s(0), s(0)].concat(),
                [s(3), s(0)].concat(),
            ),
            wrists("P02_s1", "P02", s(3), s(0)),
        ];
        let train = vec![event(0, 0.0, "drink water"), event(0, 4.0, "rest a while")];
        let test = vec![event(1, 0.0, "drink")];
        let plain = Memory::build(&timelines, &train, READING, 0.1, RecallKernel::Hellinger);
        assert_eq!(
            plain.nearest(&timelines, &test),
            vec!["rest a while".to_owned()]
        );
        let mirror = plain.clone().with_mirror(true);
        assert_eq!(
            mirror.nearest(&timelines, &test),
            vec!["drink water".to_owned()]
        );
        // Its own events are unchanged: as they are, they match at least as well.
        assert_eq!(
            mirror.nearest(&timelines, &train),
            vec!["drink water".to_owned(), "rest a while".to_owned()]
        );
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (
            dir.path().join("plain.json"),
            dir.path().join("mirror.json"),
        );
        plain.save(&a).unwrap();
        mirror.save(&b).unwrap();
        assert!(!fs_err::read_to_string(&a).unwrap().contains("mirror"));
        let loaded = Memory::load(&b).unwrap();
        assert_eq!(
            loaded.nearest(&timelines, &test),
            vec!["drink water".to_owned()]
        );
    }

    /// A query with a position the memory lacks (and one it has) is compared on the
    /// shared one; the missing one counts 0 for every entry, so it ranks nothing.
    #[test]
    fn a_position_the_memory_lacks_counts_nothing() {
        let mut query = timeline("P09_s1", "P09", vec![Some(2), Some(2)]);
        query.tracks.push(Track {
            position: "wrist_r".into(),
            body: 8,
            tokens: vec![Some(1), Some(1)],
        });
        let timelines = vec![
            timeline("P01_s1", "P01", vec![Some(1), Some(1), Some(2), Some(2)]),
            query,
        ];
        let train = vec![event(0, 0.0, "walk forward"), event(0, 4.0, "sit down")];
        let memory = Memory::build(&timelines, &train, READING, 0.0, RecallKernel::Hellinger);
        let q = CaptionEvent {
            end_s: 4.0,
            ..event(1, 0.0, "sit")
        };
        assert_eq!(
            memory.recall(&timelines, std::slice::from_ref(&q), 2, false)[0],
            vec!["sit down".to_owned(), "walk forward".to_owned()],
            "the chest decides; the wrist's code 1 matches nothing in the memory"
        );
    }

    #[test]
    fn the_memory_file_round_trips_and_bad_files_name_themselves() {
        let timelines = vec![timeline("s", "P01", vec![Some(3); 4])];
        let memory = Memory::build(
            &timelines,
            &[event(0, 0.0, "stand")],
            READING,
            0.1,
            RecallKernel::Hellinger,
        );
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("memory.json");
        memory.save(&path).unwrap();
        let back = Memory::load(&path).unwrap();
        assert_eq!(back.file, memory.file);
        fs_err::write(&path, b"{\"format\": \"other\"}").unwrap();
        let err = Memory::load(&path).unwrap_err().to_string();
        assert!(err.contains("memory.json"), "{err}");
        let empty = Memory::build(&timelines, &[], READING, 0.1, RecallKernel::Hellinger);
        empty.save(&path).unwrap();
        let err = Memory::load(&path).unwrap_err().to_string();
        assert!(err.contains("no entries"), "{err}");
    }
}
