//! Whisper's vocabulary as CTranslate2 stores it, and a generated sequence cut into
//! timestamped segments.
//!
//! Token strings are GPT-2 byte-level (`Ġ` for a leading space): mapped back to bytes,
//! then UTF-8. Special tokens are found by name, not by fixed ids, so English-only and
//! multilingual vocabularies (whose ids differ by one) both work.

use crate::{Error, Result};
use narrated_weights::ct2::{WhisperFolder, byte_decoder};
use std::collections::HashMap;

/// Timestamp tokens are 20 ms apart.
const TIMESTAMP_CS: i64 = 2;

/// A model's vocabulary with the ids the decoder needs.
#[derive(Clone, Debug)]
pub struct Vocabulary {
    /// Token strings as stored (byte-level), by id.
    strings: Vec<String>,
    /// Their bytes, by id (empty for special tokens).
    bytes: Vec<Vec<u8>>,
    /// `<|endoftext|>`: ids at or above it are special or timestamps.
    pub eot: usize,
    /// `<|startoftranscript|>`.
    pub sot: usize,
    /// `<|0.00|>`: the first timestamp token.
    pub timestamp_begin: usize,
    /// `<|startofprev|>`, which opens a previous-text prompt (`None`: the vocabulary has
    /// none, and passes are never prompted).
    pub sot_prev: Option<usize>,
    ids: HashMap<String, usize>,
}

impl Vocabulary {
    /// The vocabulary of a checked folder.
    pub fn new(folder: &WhisperFolder) -> Result<Self> {
        let decoder = byte_decoder();
        let ids: HashMap<String, usize> = folder
            .vocabulary
            .iter()
            .enumerate()
            .map(|(i, s)| (s.clone(), i))
            .collect();
        let find = |name: &str| {
            ids.get(name).copied().ok_or_else(|| Error::File {
                path: folder.dir.join("vocabulary.txt"),
                message: format!("no `{name}` token: not a Whisper vocabulary"),
            })
        };
        let (eot, sot, timestamp_begin) = (
            find("<|endoftext|>")?,
            find("<|startoftranscript|>")?,
            find("<|0.00|>")?,
        );
        let bytes = folder
            .vocabulary
            .iter()
            .enumerate()
            .map(|(i, s)| {
                if i >= eot {
                    Vec::new()
                } else {
                    s.chars().filter_map(|c| decoder.get(&c).copied()).collect()
                }
            })
            .collect();
        Ok(Self {
            strings: folder.vocabulary.clone(),
            bytes,
            eot,
            sot,
            timestamp_begin,
            sot_prev: ids.get("<|startofprev|>").copied(),
            ids,
        })
    }

    /// The id of a token string (`<|en|>`, `<|transcribe|>`...).
    #[must_use]
    pub fn id(&self, token: &str) -> Option<usize> {
        self.ids.get(token).copied()
    }

    /// The stored string of an id.
    #[must_use]
    pub fn string(&self, id: usize) -> &str {
        self.strings.get(id).map_or("", String::as_str)
    }

    /// Whether `id` is a timestamp token.
    #[must_use]
    pub const fn is_timestamp(&self, id: usize) -> bool {
        id >= self.timestamp_begin
    }

    /// The timestamp token of `cs` centiseconds of pass time (rounded down to 20 ms).
    #[must_use]
    pub fn timestamp_id(&self, cs: i64) -> usize {
        self.timestamp_begin + (cs.max(0) / TIMESTAMP_CS) as usize
    }

    /// A timestamp token's time, centiseconds of pass time.
    #[must_use]
    pub fn timestamp_cs(&self, id: usize) -> i64 {
        (id.saturating_sub(self.timestamp_begin) as i64) * TIMESTAMP_CS
    }

    /// The text of text tokens (specials and timestamps skipped).
    #[must_use]
    pub fn text(&self, ids: &[usize]) -> String {
        let bytes: Vec<u8> = ids
            .iter()
            .filter(|&&i| i < self.eot)
            .flat_map(|&i| self.bytes.get(i).into_iter().flatten().copied())
            .collect();
        String::from_utf8_lossy(&bytes).into_owned()
    }
}

/// A segment cut from a generated sequence: its timestamps (centiseconds of pass time)
/// and text tokens.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Cut {
    /// Opening timestamp.
    pub start_cs: i64,
    /// Closing timestamp.
    pub end_cs: i64,
    /// Its text tokens.
    pub tokens: Vec<usize>,
}

/// A generated sequence, cut into segments the way the reference decoder does.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Cuts {
    /// The complete segments.
    pub segments: Vec<Cut>,
    /// Where decoding should resume, centiseconds of pass time; `None` when the pass's
    /// audio is done.
    pub resume_cs: Option<i64>,
}

/// Cuts `ids` (generated tokens, prompt excluded) into segments.
///
/// Two timestamps in a row close one segment and open the next. A sequence ending in a
/// single timestamp has decoded its whole audio; one ending in text after the last pair
/// stopped early, so that text is left to the next pass, which resumes at the pair's
/// time (openai/whisper's `transcribe`, faster-whisper alike). A sequence without a pair
/// is one segment up to its last timestamp, or the whole pass (`pass_cs`) without one.
#[must_use]
pub fn cut(ids: &[usize], vocab: &Vocabulary, pass_cs: i64) -> Cuts {
    let ids: Vec<usize> = ids
        .iter()
        .copied()
        .filter(|&i| i < vocab.eot || vocab.is_timestamp(i))
        .collect();
    let ts = |i: usize| vocab.is_timestamp(ids[i]);
    let n = ids.len();
    let single_ending = n >= 2 && ts(n - 1) && !ts(n - 2);
    let pairs: Vec<usize> = (1..n).filter(|&i| ts(i) && ts(i - 1)).collect();
    let text_of = |s: &[usize]| s.iter().copied().filter(|&i| i < vocab.eot).collect();
    if pairs.is_empty() {
        let last = ids.iter().rev().find(|&&i| vocab.is_timestamp(i));
        let end_cs = match last {
            Some(&t) if vocab.timestamp_cs(t) > 0 => vocab.timestamp_cs(t),
            _ => pass_cs,
        };
        let start_cs = ids
            .first()
            .filter(|&&i| vocab.is_timestamp(i))
            .map_or(0, |&t| vocab.timestamp_cs(t));
        let tokens: Vec<usize> = text_of(&ids);
        let segments = if tokens.is_empty() {
            Vec::new()
        } else {
            vec![Cut {
                start_cs,
                end_cs,
                tokens,
            }]
        };
        return Cuts {
            segments,
            resume_cs: None,
        };
    }
    let mut slices = pairs;
    if single_ending {
        slices.push(n);
    }
    let mut segments = Vec::new();
    let mut from = 0;
    for &to in &slices {
        let s = &ids[from..to];
        let tokens: Vec<usize> = text_of(s);
        if !tokens.is_empty() {
            segments.push(Cut {
                start_cs: vocab.timestamp_cs(s[0]),
                end_cs: vocab.timestamp_cs(s[s.len() - 1]),
                tokens,
            });
        }
        from = to;
    }
    let resume_cs = (!single_ending).then(|| vocab.timestamp_cs(ids[from - 1]));
    Cuts {
        segments,
        resume_cs,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Text ids 0..10 ("a".."j" with a leading space), then specials, then timestamps.
    pub(crate) fn vocab() -> Vocabulary {
        let mut v: Vec<String> = (b'a'..=b'j').map(|c| format!("Ġ{}", c as char)).collect();
        v.extend(["<|endoftext|>", "<|startoftranscript|>", "<|notimestamps|>"].map(String::from));
        v.extend((0..1501).map(|i| format!("<|{:.2}|>", f64::from(i) * 0.02)));
        let folder = WhisperFolder {
            dir: "m".into(),
            vocabulary: v,
            n_mels: 80,
            n_audio_ctx: 1500,
            layers: (4, 4),
        };
        Vocabulary::new(&folder).unwrap()
    }

    const T0: usize = 13;

    #[test]
    fn text_is_byte_level_decoded() {
        let v = vocab();
        assert_eq!(v.text(&[0, 1, 10, T0]), " a b");
        assert_eq!((v.eot, v.sot, v.timestamp_begin), (10, 11, T0));
        assert_eq!(v.timestamp_cs(T0 + 50), 100);
        assert_eq!(v.timestamp_id(100), T0 + 50);
        assert_eq!(v.timestamp_id(101), T0 + 50, "rounded down to 20 ms");
    }

    #[test]
    fn pairs_close_segments_and_a_single_ending_finishes_the_pass() {
        let v = vocab();
        // <0.00> a b <1.00><1.20> c <2.00>
        let ids = [T0, 0, 1, T0 + 50, T0 + 60, 2, T0 + 100];
        let c = cut(&ids, &v, 500);
        assert_eq!(c.resume_cs, None);
        assert_eq!(c.segments.len(), 2);
        assert_eq!((c.segments[0].start_cs, c.segments[0].end_cs), (0, 100));
        assert_eq!(c.segments[0].tokens, vec![0, 1]);
        assert_eq!((c.segments[1].start_cs, c.segments[1].end_cs), (120, 200));
    }

    #[test]
    fn text_after_the_last_pair_is_left_to_the_next_pass() {
        let v = vocab();
        // <0.00> a <1.00><1.20> b c   (stopped mid-segment)
        let ids = [T0, 0, T0 + 50, T0 + 60, 1, 2];
        let c = cut(&ids, &v, 500);
        assert_eq!(c.segments.len(), 1);
        assert_eq!(c.resume_cs, Some(100));
    }

    #[test]
    fn no_pair_is_one_segment_up_to_the_last_timestamp() {
        let v = vocab();
        let c = cut(&[T0, 0, 1, T0 + 75], &v, 500);
        assert_eq!(c.segments[0].end_cs, 150);
        assert_eq!(c.resume_cs, None);
        let c = cut(&[0, 1], &v, 500);
        assert_eq!((c.segments[0].start_cs, c.segments[0].end_cs), (0, 500));
        assert!(cut(&[T0, T0], &v, 500).segments.is_empty());
    }
}
