//! BERT's tokenizer from the model's own `tokenizer.json`, run by Hugging Face
//! `tokenizers` (normalizer, pre-tokenizer and WordPiece exactly as the file declares);
//! `[CLS]` … `[SEP]` are added here so that truncation always keeps `[SEP]`, as BERT's
//! own truncation does.

use crate::{Error, Result};
use std::path::{Path, PathBuf};
use tokenizers::Tokenizer;

/// A WordPiece tokenizer of a BERT-family model.
#[derive(Clone)]
pub struct WordPiece {
    tokenizer: Tokenizer,
    cls: u32,
    sep: u32,
    path: PathBuf,
}

impl std::fmt::Debug for WordPiece {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WordPiece")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

impl WordPiece {
    /// Reads `tokenizer.json` (Hugging Face tokenizers format, WordPiece model).
    pub fn from_tokenizer_json(path: &Path) -> Result<Self> {
        let bad = |message: String| Error::Model {
            path: path.to_owned(),
            message,
        };
        let text = fs_err::read_to_string(path)?;
        let mut tokenizer: Tokenizer = text
            .parse()
            .map_err(|e| bad(format!("not a tokenizer.json: {e}")))?;
        // Specials and the length limit are the caller's (see `encode`).
        tokenizer.with_padding(None);
        tokenizer
            .with_truncation(None)
            .map_err(|e| bad(e.to_string()))?;
        let id = |token: &str| {
            tokenizer
                .token_to_id(token)
                .ok_or_else(|| bad(format!("vocabulary lacks `{token}`")))
        };
        Ok(Self {
            cls: id("[CLS]")?,
            sep: id("[SEP]")?,
            tokenizer,
            path: path.to_owned(),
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
    pub fn encode(&self, text: &str, max_len: usize) -> Result<Vec<u32>> {
        let pieces = self
            .tokenizer
            .encode(text, false)
            .map_err(|e| Error::Model {
                path: self.path.clone(),
                message: format!("tokenizing `{text}`: {e}"),
            })?;
        let keep = max_len.saturating_sub(2);
        let mut ids = Vec::with_capacity(keep.min(pieces.len()) + 2);
        ids.push(self.cls);
        ids.extend(pieces.get_ids().iter().take(keep));
        ids.push(self.sep);
        Ok(ids)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> (tempfile::TempDir, WordPiece) {
        let vocab: Vec<String> = [
            "[PAD]", "[UNK]", "[CLS]", "[SEP]", "pick", "##ing", "up", "the", "cup", ",", "cafe",
            "un", "##aff", "##able", "-", "a", "b", "c",
        ]
        .iter()
        .enumerate()
        .map(|(i, t)| format!("\"{t}\": {i}"))
        .collect();
        let json = format!(
            r###"{{"version": "1.0", "truncation": {{"direction": "Right", "max_length": 4,
                "strategy": "LongestFirst", "stride": 0}}, "padding": null, "added_tokens": [],
              "normalizer": {{"type": "BertNormalizer", "clean_text": true,
                "handle_chinese_chars": true, "strip_accents": null, "lowercase": true}},
              "pre_tokenizer": {{"type": "BertPreTokenizer"}}, "post_processor": null,
              "decoder": null,
              "model": {{"type": "WordPiece", "unk_token": "[UNK]",
                "continuing_subword_prefix": "##", "max_input_chars_per_word": 100,
                "vocab": {{{}}}}}}}"###,
            vocab.join(", ")
        );
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tokenizer.json");
        fs_err::write(&path, json).unwrap();
        let t = WordPiece::from_tokenizer_json(&path).unwrap();
        (dir, t)
    }

    #[test]
    fn bert_tokenization_rules() {
        let (_dir, t) = tiny();
        assert_eq!(
            t.encode("Picking UP the cup,", 512).unwrap(),
            vec![2, 4, 5, 6, 7, 8, 9, 3],
            "the file's own truncation (4) is not applied"
        );
        assert_eq!(
            t.encode("Café unaffable", 512).unwrap(),
            vec![2, 10, 11, 12, 13, 3]
        );
        assert_eq!(
            t.encode("xyz", 512).unwrap(),
            vec![2, 1, 3],
            "unknown word → [UNK]"
        );
        assert_eq!(
            t.encode("pick up the cup", 3).unwrap(),
            vec![2, 4, 3],
            "truncation keeps [SEP]"
        );
        assert_eq!(t.encode("a-b  c", 512).unwrap(), vec![2, 15, 14, 16, 17, 3]);
    }

    #[test]
    fn a_file_that_is_not_a_tokenizer_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tokenizer.json");
        fs_err::write(&path, "{\"model\": {\"type\": \"Unigram\"}}").unwrap();
        let err = WordPiece::from_tokenizer_json(&path)
            .unwrap_err()
            .to_string();
        assert!(err.contains("tokenizer.json"), "{err}");
    }
}
