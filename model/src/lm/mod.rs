//! The frozen small language model stage 3 prompts: a GGUF reader of our own, the llama
//! forward on libtorch, and the file's BPE tokenizer.
//!
//! ```no_run
//! # fn main() -> narrated_model::Result<()> {
//! use narrated_model::lm::{LanguageModel, bpe::BpeTokenizer};
//! let lm = LanguageModel::open("SmolLM2-135M-Instruct.Q4_1.gguf".as_ref(), tch::Device::Cpu)?;
//! let prompt = BpeTokenizer::chat_prompt("You are a helpful assistant.", "Name a fruit.");
//! println!("{}", lm.complete(&prompt, 20)?);
//! # Ok(()) }
//! ```

pub mod blocks;
pub mod bpe;
pub mod generate;
pub mod gguf;
pub mod llama;

use crate::Result;
use std::path::Path;

/// A GGUF model with its tokenizer.
pub struct LanguageModel {
    /// The network.
    pub model: llama::Llama,
    /// Its tokenizer.
    pub tokenizer: bpe::BpeTokenizer,
}

impl LanguageModel {
    /// Opens a llama-architecture GGUF file.
    pub fn open(path: &Path, device: tch::Device) -> Result<Self> {
        let g = gguf::Gguf::open(path)?;
        Ok(Self {
            model: llama::Llama::from_gguf(&g, device)?,
            tokenizer: bpe::BpeTokenizer::from_gguf(&g)?,
        })
    }

    /// Greedy completion of `prompt` (text, special tokens recognised).
    pub fn complete(&self, prompt: &str, max_new: usize) -> Result<String> {
        let ids = self.tokenizer.encode(prompt)?;
        let out = self.model.generate(&ids, max_new, self.tokenizer.eos);
        self.tokenizer.decode(&out)
    }
}
