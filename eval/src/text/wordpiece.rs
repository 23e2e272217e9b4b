//! BERT's tokenizer: the `BertNormalizer` (clean text, pad CJK characters, strip accents,
//! lower-case), the `BertPreTokenizer` (split on whitespace and punctuation) and greedy
//! longest-match-first WordPiece, reading the vocabulary from a `tokenizer.json`.

use crate::{Error, Result};
use std::collections::HashMap;
use std::path::Path;
use unicode_normalization::UnicodeNormalization as _;
use unicode_properties::{GeneralCategoryGroup, UnicodeGeneralCategory as _};

/// A WordPiece tokenizer for uncased BERT models.
#[derive(Clone, Debug)]
pub struct WordPiece {
    vocab: HashMap<String, u32>,
    unk: u32,
    cls: u32,
    sep: u32,
    lowercase: bool,
    strip_accents: bool,
    max_chars_per_word: usize,
    prefix: String,
}

impl WordPiece {
    /// Reads `tokenizer.json` (Hugging Face tokenizers format, WordPiece model).
    pub fn from_tokenizer_json(path: &Path) -> Result<Self> {
        let bad = |message: String| Error::Model {
            path: path.to_owned(),
            message,
        };
        let json: serde_json::Value = serde_json::from_str(&fs_err::read_to_string(path)?)
            .map_err(|e| bad(format!("not JSON: {e}")))?;
        let model = &json["model"];
        if model["type"] != "WordPiece" {
            return Err(bad(format!(
                "model type {} is not WordPiece",
                model["type"]
            )));
        }
        let vocab: HashMap<String, u32> = serde_json::from_value(model["vocab"].clone())
            .map_err(|e| bad(format!("model.vocab: {e}")))?;
        let id = |token: &str| {
            vocab
                .get(token)
                .copied()
                .ok_or_else(|| bad(format!("vocabulary lacks `{token}`")))
        };
        let normalizer = &json["normalizer"];
        let lowercase = normalizer["lowercase"].as_bool().unwrap_or(true);
        // BERT semantics: strip_accents = null follows lowercase.
        let strip_accents = normalizer["strip_accents"].as_bool().unwrap_or(lowercase);
        Ok(Self {
            unk: id(model["unk_token"].as_str().unwrap_or("[UNK]"))?,
            cls: id("[CLS]")?,
            sep: id("[SEP]")?,
            lowercase,
            strip_accents,
            max_chars_per_word: model["max_input_chars_per_word"].as_u64().unwrap_or(100) as usize,
            prefix: model["continuing_subword_prefix"]
                .as_str()
                .unwrap_or("##")
                .to_owned(),
            vocab,
        })
    }

    /// The `[CLS]` id.
    #[must_use]
    pub fn cls_id(&self) -> u32 {
        self.cls
    }

    /// The `[SEP]` id.
    #[must_use]
    pub fn sep_id(&self) -> u32 {
        self.sep
    }

    /// Token ids of `text` with `[CLS]` … `[SEP]`, truncated to `max_len` tokens in all.
    #[must_use]
    pub fn encode(&self, text: &str, max_len: usize) -> Vec<u32> {
        let mut ids = vec![self.cls];
        for word in Self::pre_tokenize(&self.normalize(text)) {
            ids.extend(self.word_pieces(&word));
        }
        ids.truncate(max_len.saturating_sub(1).max(1));
        ids.push(self.sep);
        ids
    }

    fn normalize(&self, text: &str) -> String {
        let mut out = String::with_capacity(text.len());
        for c in text.chars() {
            if c == '\0' || c == '\u{fffd}' || (is_control(c) && !c.is_whitespace()) {
                continue;
            }
            if is_cjk(c) {
                out.push(' ');
                out.push(c);
                out.push(' ');
            } else if c.is_whitespace() {
                out.push(' ');
            } else {
                out.push(c);
            }
        }
        let out = if self.strip_accents {
            out.nfd()
                .filter(|c| {
                    c.general_category() != unicode_properties::GeneralCategory::NonspacingMark
                })
                .collect()
        } else {
            out
        };
        if self.lowercase {
            out.to_lowercase()
        } else {
            out
        }
    }

    fn pre_tokenize(text: &str) -> Vec<String> {
        let mut words = Vec::new();
        let mut current = String::new();
        for c in text.chars() {
            if c.is_whitespace() {
                if !current.is_empty() {
                    words.push(std::mem::take(&mut current));
                }
            } else if is_punctuation(c) {
                if !current.is_empty() {
                    words.push(std::mem::take(&mut current));
                }
                words.push(c.to_string());
            } else {
                current.push(c);
            }
        }
        if !current.is_empty() {
            words.push(current);
        }
        words
    }

    fn word_pieces(&self, word: &str) -> Vec<u32> {
        let chars: Vec<char> = word.chars().collect();
        if chars.len() > self.max_chars_per_word {
            return vec![self.unk];
        }
        let mut pieces = Vec::new();
        let mut start = 0;
        while start < chars.len() {
            let mut end = chars.len();
            let mut found = None;
            while start < end {
                let mut piece: String = chars[start..end].iter().collect();
                if start > 0 {
                    piece.insert_str(0, &self.prefix);
                }
                if let Some(&id) = self.vocab.get(&piece) {
                    found = Some(id);
                    break;
                }
                end -= 1;
            }
            match found {
                Some(id) => pieces.push(id),
                None => return vec![self.unk],
            }
            start = end;
        }
        pieces
    }
}

fn is_control(c: char) -> bool {
    !matches!(c, '\t' | '\n' | '\r') && c.general_category_group() == GeneralCategoryGroup::Other
}

/// BERT's punctuation: all non-alphanumeric ASCII symbols, and Unicode category P*.
fn is_punctuation(c: char) -> bool {
    (c.is_ascii() && (c.is_ascii_punctuation()))
        || c.general_category_group() == GeneralCategoryGroup::Punctuation
}

/// The CJK Unified Ideographs blocks BERT pads with spaces.
fn is_cjk(c: char) -> bool {
    matches!(c as u32,
        0x4E00..=0x9FFF | 0x3400..=0x4DBF | 0x20000..=0x2A6DF | 0x2A700..=0x2B73F
        | 0x2B740..=0x2B81F | 0x2B820..=0x2CEAF | 0xF900..=0xFAFF | 0x2F800..=0x2FA1F)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> WordPiece {
        let vocab: HashMap<String, u32> = [
            "[PAD]", "[UNK]", "[CLS]", "[SEP]", "pick", "##ing", "up", "the", "cup", ",", "cafe",
            "un", "##aff", "##able",
        ]
        .iter()
        .enumerate()
        .map(|(i, t)| ((*t).to_owned(), i as u32))
        .collect();
        WordPiece {
            vocab,
            unk: 1,
            cls: 2,
            sep: 3,
            lowercase: true,
            strip_accents: true,
            max_chars_per_word: 100,
            prefix: "##".into(),
        }
    }

    #[test]
    fn bert_tokenization_rules() {
        let t = tiny();
        assert_eq!(
            t.encode("Picking UP the cup,", 512),
            vec![2, 4, 5, 6, 7, 8, 9, 3]
        );
        assert_eq!(t.encode("Café unaffable", 512), vec![2, 10, 11, 12, 13, 3]);
        assert_eq!(t.encode("xyz", 512), vec![2, 1, 3], "unknown word → [UNK]");
        assert_eq!(
            t.encode("pick up the cup", 3),
            vec![2, 4, 3],
            "truncation keeps [SEP]"
        );
        assert_eq!(WordPiece::pre_tokenize("a-b  c"), vec!["a", "-", "b", "c"]);
    }
}
