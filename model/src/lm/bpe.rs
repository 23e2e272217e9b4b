//! The byte-level BPE tokenizer of a GGUF file, built from its metadata with the
//! `tokenizers` crate: `tokenizer.ggml.tokens` (id order), `tokenizer.ggml.merges`
//! (rank order) and `tokenizer.ggml.token_type` (3 = control tokens such as
//! `<|im_start|>`, matched whole). Pre-tokenization follows `tokenizer.ggml.pre`:
//! `smollm` splits every digit apart before GPT-2's byte-level regex (as SmolLM2's own
//! `tokenizer.json` does); `gpt2` (and a file without the key, as llama.cpp reads it) uses
//! the byte-level regex alone. Any other value (llama3's `llama-bpe`, `qwen2`, …) splits
//! text differently, so it is refused with its name rather than tokenized wrongly.

use super::gguf::{Gguf, Value};
use crate::{Error, Result};
use tokenizers::decoders::byte_level::ByteLevel as ByteLevelDecoder;
use tokenizers::models::bpe::{BPE, Vocab};
use tokenizers::pre_tokenizers::byte_level::ByteLevel;
use tokenizers::pre_tokenizers::digits::Digits;
use tokenizers::pre_tokenizers::sequence::Sequence;
use tokenizers::{AddedToken, PreTokenizerWrapper, Tokenizer};

/// A byte-level BPE vocabulary with its merges.
pub struct Bpe {
    inner: Tokenizer,
}

/// The pre-tokenizer a `tokenizer.ggml.pre` value names, or why it is not supported.
fn pre_tokenizer(pre: &str) -> std::result::Result<PreTokenizerWrapper, String> {
    let byte_level: PreTokenizerWrapper = ByteLevel::new(false, true, true).into();
    match pre {
        "gpt2" | "default" => Ok(byte_level),
        "smollm" => Ok(Sequence::new(vec![Digits::new(true).into(), byte_level]).into()),
        other => Err(format!(
            "tokenizer.ggml.pre `{other}` is not supported (known: gpt2, default, smollm): its pre-tokenizer splits text differently"
        )),
    }
}

/// The string array `key` of `g`'s metadata.
pub(crate) fn strings(g: &Gguf, key: &str) -> Result<Vec<String>> {
    let bad = || Error::Model {
        path: g.path().to_owned(),
        message: format!("metadata `{key}` is not an array of strings"),
    };
    g.get(key)?
        .as_array()
        .ok_or_else(bad)?
        .iter()
        .map(|v| v.as_str().map(str::to_owned).ok_or_else(bad))
        .collect()
}

impl Bpe {
    /// Builds the tokenizer of `tokens` (the vocabulary, in id order) from `g`'s metadata.
    pub fn from_gguf(g: &Gguf, tokens: &[String]) -> Result<Self> {
        let err = |message: String| Error::Model {
            path: g.path().to_owned(),
            message,
        };
        let merges: Vec<(String, String)> = strings(g, "tokenizer.ggml.merges")?
            .into_iter()
            .map(|m| {
                m.split_once(' ')
                    .map(|(a, b)| (a.to_owned(), b.to_owned()))
                    .ok_or_else(|| err(format!("merge `{m}` is not two symbols")))
            })
            .collect::<Result<_>>()?;
        let vocab: Vocab = tokens
            .iter()
            .enumerate()
            .map(|(i, t)| (t.clone(), i as u32))
            .collect();
        let bpe = BPE::builder()
            .vocab_and_merges(vocab, merges)
            .build()
            .map_err(|e| err(format!("BPE: {e}")))?;
        let mut inner = Tokenizer::new(bpe);
        let pre = g
            .metadata
            .get("tokenizer.ggml.pre")
            .and_then(Value::as_str)
            .unwrap_or("gpt2");
        let pre_tokenizer = pre_tokenizer(pre).map_err(err)?;
        inner.with_pre_tokenizer(Some::<PreTokenizerWrapper>(pre_tokenizer));
        inner.with_decoder(Some(ByteLevelDecoder::default()));
        let types: Vec<u64> = g
            .metadata
            .get("tokenizer.ggml.token_type")
            .and_then(Value::as_array)
            .map(|a| a.iter().filter_map(Value::as_u64).collect())
            .unwrap_or_default();
        let special: Vec<AddedToken> = tokens
            .iter()
            .zip(&types)
            .filter(|(_, t)| **t == 3)
            .map(|(s, _)| AddedToken::from(s.clone(), true))
            .collect();
        inner.add_special_tokens(&special);
        Ok(Self { inner })
    }

    /// Token ids of `text` (special tokens in the text are recognised; no BOS added).
    pub fn encode(&self, text: &str) -> Result<Vec<u32>> {
        let enc = self
            .inner
            .encode(text, false)
            .map_err(|e| Error::Invalid(format!("tokenizing: {e}")))?;
        Ok(enc.get_ids().to_vec())
    }

    /// Text of `ids` (special tokens dropped).
    pub fn decode(&self, ids: &[u32]) -> Result<String> {
        self.inner
            .decode(ids, true)
            .map_err(|e| Error::Invalid(format!("decoding: {e}")))
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn unknown_pre_tokenizers_are_refused_by_name() {
        assert!(super::pre_tokenizer("smollm").is_ok());
        assert!(super::pre_tokenizer("gpt2").is_ok());
        let e = super::pre_tokenizer("llama-bpe").err().unwrap_or_default();
        assert!(e.contains("`llama-bpe`"), "{e}");
    }
}
