//! Text encoding: a BERT-family sentence encoder (all-MiniLM-L6-v2 by default) behind one
//! API, shared by weak labels (nearest class description), retrieval and BERTScore.
//!
//! The model directory is a Hugging Face layout: `config.json`, `model.safetensors`,
//! `tokenizer.json` (WordPiece, run by Hugging Face `tokenizers`), weights read with the
//! `safetensors` crate.

mod bert;
pub mod safetensors;
mod wordpiece;

pub use bert::{Bert, BertConfig};
pub use wordpiece::WordPiece;

use crate::Result;
use std::path::{Path, PathBuf};

/// A sentence encoder: tokenizer + BERT encoder.
pub struct TextEncoder {
    dir: PathBuf,
    tokenizer: WordPiece,
    model: Bert,
}

/// Token-level embeddings of one text at one layer.
#[derive(Clone, Debug)]
pub struct TokenEmbeddings {
    /// Token ids, `[CLS]` first and `[SEP]` last.
    pub ids: Vec<u32>,
    /// One vector per token, `ids.len() × dim`, row-major.
    pub vectors: Vec<f32>,
    /// Vector width.
    pub dim: usize,
}

impl TextEncoder {
    /// Loads a model directory.
    pub fn load(dir: &Path) -> Result<Self> {
        Ok(Self {
            dir: dir.to_owned(),
            tokenizer: WordPiece::from_tokenizer_json(&dir.join("tokenizer.json"))?,
            model: Bert::load(dir)?,
        })
    }

    /// The model directory.
    #[must_use]
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The tokenizer.
    #[must_use]
    pub fn tokenizer(&self) -> &WordPiece {
        &self.tokenizer
    }

    /// Number of transformer layers.
    #[must_use]
    pub fn num_layers(&self) -> usize {
        self.model.config().num_hidden_layers
    }

    /// Token embeddings of `text` at `layer` (0 = embedding output, `num_layers` = last).
    pub fn token_embeddings(&self, text: &str, layer: usize) -> Result<TokenEmbeddings> {
        if layer > self.num_layers() {
            return Err(crate::Error::Invalid(format!(
                "layer {layer} > {} layers",
                self.num_layers()
            )));
        }
        let ids = self
            .tokenizer
            .encode(text.trim(), self.model.config().max_position_embeddings)?;
        let mut states = self.model.hidden_states(&ids)?;
        Ok(TokenEmbeddings {
            ids,
            vectors: states.swap_remove(layer),
            dim: self.model.config().hidden_size,
        })
    }

    /// Sentence embedding as sentence-transformers computes it for all-MiniLM-L6-v2: the
    /// mean of the last layer's token vectors (special tokens included), L2-normalized.
    /// Inputs longer than 256 word pieces are truncated, as `max_seq_length` says.
    pub fn embed(&self, text: &str) -> Result<Vec<f32>> {
        let ids = self.tokenizer.encode(text, 256)?;
        let states = self.model.hidden_states(&ids)?;
        let last = &states[states.len() - 1];
        let dim = self.model.config().hidden_size;
        let mut mean = vec![0.0f32; dim];
        for row in last.chunks_exact(dim) {
            for (m, v) in mean.iter_mut().zip(row) {
                *m += v;
            }
        }
        let n = ids.len() as f32;
        for m in &mut mean {
            *m /= n;
        }
        let norm = mean.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-12);
        for m in &mut mean {
            *m /= norm;
        }
        Ok(mean)
    }
}

/// Cosine similarity of two equally long vectors.
#[must_use]
pub fn cosine(a: &[f32], b: &[f32]) -> f32 {
    let dot: f32 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    let na = a.iter().map(|x| x * x).sum::<f32>().sqrt();
    let nb = b.iter().map(|x| x * x).sum::<f32>().sqrt();
    if na == 0.0 || nb == 0.0 {
        0.0
    } else {
        dot / (na * nb)
    }
}
