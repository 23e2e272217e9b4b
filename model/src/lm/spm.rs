//! The `SentencePiece` tokenizer of a GGUF file whose `tokenizer.ggml.model` is `llama`
//! (Gemma's, and llama 1–2's), built from `tokenizer.ggml.tokens`, `.scores` and
//! `.token_type`, as llama.cpp reads it:
//!
//! 1. the text is split at *special* tokens — control (type 3: `<start_of_turn>`, `<bos>`)
//!    and user-defined (type 4: Gemma's runs of newlines, spaces and tabs) — matched whole,
//!    leftmost and longest first;
//! 2. in each remaining fragment spaces become `▁` (and a `▁` is prepended when
//!    `tokenizer.ggml.add_space_prefix` says so; Gemma's says no);
//! 3. starting from single characters, the adjacent pair whose concatenation is the
//!    highest-scoring vocabulary piece is merged, leftmost first among equals, until no
//!    pair is a piece (`SentencePiece`'s BPE);
//! 4. a symbol that is no piece is spelled in byte tokens `<0xXX>` (byte fallback).
//!
//! Decoding concatenates the pieces, reassembles byte tokens into UTF-8, turns `▁` back
//! into spaces and drops control tokens.

use super::gguf::{Gguf, Value};
use crate::{Error, Result};
use std::collections::HashMap;

/// ggml token types.
const CONTROL: u64 = 3;
const USER_DEFINED: u64 = 4;
const BYTE: u64 = 6;

/// The byte a byte token `<0xXX>` stands for.
fn byte_of(piece: &str) -> Option<u8> {
    let hex = piece.strip_prefix("<0x")?.strip_suffix('>')?;
    u8::from_str_radix(hex, 16).ok()
}

/// A `SentencePiece` vocabulary with its merge scores.
pub struct Spm {
    pieces: Vec<String>,
    scores: Vec<f32>,
    types: Vec<u64>,
    ids: HashMap<String, u32>,
    /// Special tokens by their first character, longest first.
    special: HashMap<char, Vec<(String, u32)>>,
    /// The id of byte token `<0xXX>`, per byte.
    bytes: Vec<Option<u32>>,
    add_space_prefix: bool,
}

impl Spm {
    /// Builds the tokenizer from `g`'s metadata.
    pub fn from_gguf(g: &Gguf, pieces: Vec<String>) -> Result<Self> {
        let err = |message: String| Error::Model {
            path: g.path().to_owned(),
            message,
        };
        let numbers = |key: &str| -> Result<Vec<&Value>> {
            let a = g
                .get(key)?
                .as_array()
                .ok_or_else(|| err(format!("metadata `{key}` is not an array")))?;
            if a.len() != pieces.len() {
                return Err(err(format!(
                    "metadata `{key}` has {} entries for {} tokens",
                    a.len(),
                    pieces.len()
                )));
            }
            Ok(a.iter().collect())
        };
        let scores = numbers("tokenizer.ggml.scores")?
            .into_iter()
            .map(|v| v.as_f64().map(|f| f as f32))
            .collect::<Option<Vec<f32>>>()
            .ok_or_else(|| err("metadata `tokenizer.ggml.scores` holds a non-number".into()))?;
        let types = numbers("tokenizer.ggml.token_type")?
            .into_iter()
            .map(Value::as_u64)
            .collect::<Option<Vec<u64>>>()
            .ok_or_else(
                || err("metadata `tokenizer.ggml.token_type` holds a non-integer".into()),
            )?;
        let add_space_prefix = g
            .metadata
            .get("tokenizer.ggml.add_space_prefix")
            .is_none_or(|v| matches!(v, Value::Bool(true)));
        Ok(Self::new(pieces, scores, types, add_space_prefix))
    }

    /// A tokenizer of `pieces` (in id order) with their merge `scores` and ggml token
    /// `types`.
    #[must_use]
    pub fn new(
        pieces: Vec<String>,
        scores: Vec<f32>,
        types: Vec<u64>,
        add_space_prefix: bool,
    ) -> Self {
        let mut ids = HashMap::with_capacity(pieces.len());
        let mut special: HashMap<char, Vec<(String, u32)>> = HashMap::new();
        let mut bytes = vec![None; 256];
        for (i, (piece, &ty)) in pieces.iter().zip(&types).enumerate() {
            let id = i as u32;
            ids.entry(piece.clone()).or_insert(id);
            if (ty == CONTROL || ty == USER_DEFINED)
                && let Some(first) = piece.chars().next()
            {
                special.entry(first).or_default().push((piece.clone(), id));
            }
            if ty == BYTE
                && let Some(b) = byte_of(piece)
            {
                bytes[usize::from(b)] = Some(id);
            }
        }
        for list in special.values_mut() {
            list.sort_by(|a, b| b.0.len().cmp(&a.0.len()).then(a.1.cmp(&b.1)));
        }
        Self {
            pieces,
            scores,
            types,
            ids,
            special,
            bytes,
            add_space_prefix,
        }
    }

    /// The id of a piece, if the vocabulary has it.
    #[must_use]
    pub fn id(&self, piece: &str) -> Option<u32> {
        self.ids.get(piece).copied()
    }

    /// Token ids of `text` (special tokens in the text are recognised; no BOS added).
    pub fn encode(&self, text: &str) -> Result<Vec<u32>> {
        let mut out = Vec::new();
        let mut fragment_start = 0;
        let mut at = 0;
        while at < text.len() {
            let rest = &text[at..];
            let Some(c) = rest.chars().next() else { break };
            let hit = self
                .special
                .get(&c)
                .and_then(|list| list.iter().find(|(s, _)| rest.starts_with(s.as_str())));
            if let Some((s, id)) = hit {
                self.encode_fragment(&text[fragment_start..at], &mut out)?;
                out.push(*id);
                at += s.len();
                fragment_start = at;
            } else {
                at += c.len_utf8();
            }
        }
        self.encode_fragment(&text[fragment_start..], &mut out)?;
        Ok(out)
    }

    /// `SentencePiece` BPE of one fragment free of special tokens.
    fn encode_fragment(&self, fragment: &str, out: &mut Vec<u32>) -> Result<()> {
        if fragment.is_empty() {
            return Ok(());
        }
        let mut text = String::with_capacity(fragment.len() + 3);
        if self.add_space_prefix {
            text.push('▁');
        }
        text.extend(fragment.chars().map(|c| if c == ' ' { '▁' } else { c }));
        // Symbols as byte ranges of `text`; `best[i]` scores merging symbols i and i + 1.
        let mut symbols: Vec<(usize, usize)> = text
            .char_indices()
            .map(|(i, c)| (i, i + c.len_utf8()))
            .collect();
        let pair = |s: &[(usize, usize)], i: usize| -> Option<f32> {
            let (a, b) = (s[i].0, s[i + 1].1);
            self.id(&text[a..b]).map(|id| self.scores[id as usize])
        };
        let mut best: Vec<Option<f32>> = (0..symbols.len().saturating_sub(1))
            .map(|i| pair(&symbols, i))
            .collect();
        loop {
            let mut top: Option<(usize, f32)> = None;
            for (i, s) in best.iter().enumerate() {
                if let Some(s) = *s
                    && top.is_none_or(|(_, t)| s > t)
                {
                    top = Some((i, s));
                }
            }
            let Some((i, _)) = top else { break };
            symbols[i].1 = symbols[i + 1].1;
            symbols.remove(i + 1);
            best.remove(i);
            if i + 1 < symbols.len() {
                best[i] = pair(&symbols, i);
            }
            if i > 0 {
                best[i - 1] = pair(&symbols, i - 1);
            }
        }
        for (a, b) in symbols {
            let piece = &text[a..b];
            if let Some(id) = self.id(piece) {
                out.push(id);
                continue;
            }
            for byte in piece.bytes() {
                out.push(self.bytes[usize::from(byte)].ok_or_else(|| {
                    Error::Invalid(format!(
                        "tokenizing: `{piece}` is no piece and the vocabulary has no byte token <0x{byte:02X}>"
                    ))
                })?);
            }
        }
        Ok(())
    }

    /// Text of `ids` (control tokens dropped).
    pub fn decode(&self, ids: &[u32]) -> Result<String> {
        let mut bytes = Vec::new();
        for &id in ids {
            let i = id as usize;
            let piece = self.pieces.get(i).ok_or_else(|| {
                Error::Invalid(format!("decoding: token id {id} is out of the vocabulary"))
            })?;
            match self.types[i] {
                CONTROL => {}
                BYTE => bytes.extend(byte_of(piece)),
                _ => bytes.extend(piece.replace('▁', " ").as_bytes()),
            }
        }
        let text = String::from_utf8_lossy(&bytes).into_owned();
        Ok(if self.add_space_prefix {
            text.strip_prefix(' ').map(str::to_owned).unwrap_or(text)
        } else {
            text
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pieces with scores chosen so that the order of merges matters, a control token, a
    /// user-defined run of spaces, and the 256 byte tokens.
    fn tiny(add_space_prefix: bool) -> Spm {
        let mut v: Vec<(String, f32, u64)> = vec![
            ("<bos>".into(), 0.0, CONTROL),
            ("<turn>".into(), 0.0, CONTROL),
            ("  ".into(), 0.0, USER_DEFINED),
        ];
        for (p, s) in [
            ("a", -1.0),
            ("b", -1.0),
            ("c", -1.0),
            ("▁", -1.0),
            ("ab", -5.0),
            ("bc", -2.0),
            ("abc", -3.0),
            ("▁a", -4.0),
            ("▁abc", -0.5),
        ] {
            v.push((p.into(), s, 1));
        }
        v.extend((0..=255u8).map(|b| (format!("<0x{b:02X}>"), 0.0, BYTE)));
        let (pieces, rest): (Vec<String>, Vec<(f32, u64)>) =
            v.into_iter().map(|(p, s, t)| (p, (s, t))).unzip();
        let (scores, types) = rest.into_iter().unzip();
        Spm::new(pieces, scores, types, add_space_prefix)
    }

    fn pieces(spm: &Spm, text: &str) -> Vec<String> {
        spm.encode(text)
            .unwrap()
            .iter()
            .map(|&i| spm.pieces[i as usize].clone())
            .collect()
    }

    #[test]
    fn the_best_scoring_merge_goes_first_and_unknown_text_falls_back_to_bytes() {
        let spm = tiny(false);
        // "bc" (−2) before "ab" (−5); then "a"+"bc" = "abc" (−3).
        assert_eq!(pieces(&spm, "abc"), ["abc"]);
        // "▁a" (−4) loses "bc" (−2) first, then "abc" (−3) beats "▁a", and "▁abc" follows.
        assert_eq!(pieces(&spm, " abc"), ["▁abc"]);
        assert_eq!(pieces(&spm, "ab"), ["ab"]);
        // 'é' is no piece: its two UTF-8 bytes.
        assert_eq!(pieces(&spm, "aé"), ["a", "<0xC3>", "<0xA9>"]);
        assert_eq!(spm.decode(&spm.encode("aé b").unwrap()).unwrap(), "aé b");
    }

    #[test]
    fn special_tokens_split_the_text_and_match_whole() {
        let spm = tiny(false);
        assert_eq!(
            pieces(&spm, "<bos>ab<turn>c"),
            ["<bos>", "ab", "<turn>", "c"]
        );
        // The user-defined double space is taken before spaces become ▁.
        assert_eq!(pieces(&spm, "a  abc"), ["a", "  ", "abc"]);
        // Control tokens are dropped from decoded text, user-defined ones kept.
        assert_eq!(
            spm.decode(&spm.encode("<bos>a  b").unwrap()).unwrap(),
            "a  b"
        );
        // With a space prefix, a fragment starts with ▁, which decoding removes again.
        let prefixed = tiny(true);
        assert_eq!(pieces(&prefixed, "abc"), ["▁abc"]);
        assert_eq!(
            prefixed.decode(&prefixed.encode("abc").unwrap()).unwrap(),
            "abc"
        );
    }
}
