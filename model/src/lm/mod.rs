//! The frozen small language model stage 3 prompts: a GGUF reader of our own, the
//! decoder forward on libtorch (llama-architecture files such as SmolLM2, and Gemma 3),
//! and the file's tokenizer (byte-level BPE or `SentencePiece`).
//!
//! ```no_run
//! # fn main() -> narrated_model::Result<()> {
//! use narrated_model::lm::LanguageModel;
//! let lm = LanguageModel::open("SmolLM2-135M-Instruct.Q4_1.gguf".as_ref(), tch::Device::Cpu)?;
//! let prompt = lm.tokenizer.chat_prompt("You are a helpful assistant.", "Name a fruit.");
//! println!("{}", lm.complete(&prompt, 20)?);
//! # Ok(()) }
//! ```

pub mod blocks;
pub mod bpe;
pub mod cache;
pub mod config;
pub mod draft;
pub mod generate;
pub mod gguf;
pub mod llama;
pub mod precision;
pub mod spm;
pub mod tokenizer;

use crate::Result;
use std::path::Path;

/// A GGUF model with its tokenizer.
pub struct LanguageModel {
    /// The network.
    pub model: llama::Llama,
    /// Its tokenizer.
    pub tokenizer: tokenizer::Tokenizer,
}

impl LanguageModel {
    /// Opens a GGUF file of an architecture the forward implements (`llama`, `gemma3`).
    pub fn open(path: &Path, device: tch::Device) -> Result<Self> {
        Self::open_with(path, device, precision::Precision::F32)
    }

    /// [`LanguageModel::open`] with the matrix products in `precision`.
    pub fn open_with(
        path: &Path,
        device: tch::Device,
        precision: precision::Precision,
    ) -> Result<Self> {
        let g = gguf::Gguf::open(path)?;
        Ok(Self {
            model: llama::Llama::from_gguf(&g, device)?.with_precision(precision),
            tokenizer: tokenizer::Tokenizer::from_gguf(&g)?,
        })
    }

    /// Greedy completion of `prompt` (text, special tokens recognised) up to the end of
    /// the turn.
    pub fn complete(&self, prompt: &str, max_new: usize) -> Result<String> {
        let ids = self.tokenizer.encode(prompt)?;
        let out = self
            .model
            .generate(&ids, max_new, Some(self.tokenizer.end_of_turn));
        self.tokenizer.decode(&out)
    }
}
