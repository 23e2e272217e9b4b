//! A GGUF model's tokenizer — byte-level BPE ([`super::bpe`], SmolLM2) or
//! `SentencePiece` ([`super::spm`], Gemma), as `tokenizer.ggml.model` says — with its
//! special ids and the chat template its vocabulary implies.

use super::bpe::{Bpe, strings};
use super::gguf::{Gguf, Value};
use super::spm::Spm;
use crate::{Error, Result};

enum Model {
    Bpe(Box<Bpe>),
    Spm(Spm),
}

/// The turn format of a chat model, recognised by its special tokens (GGUF files often
/// carry no Jinja template, and this project renders none).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChatTemplate {
    /// `<|im_start|>role\n … <|im_end|>\n` (SmolLM2, Qwen…).
    ChatMl,
    /// `<start_of_turn>user\n … <end_of_turn>\n<start_of_turn>model\n`, after `<bos>`; no
    /// system role (a system text opens the user turn, as Gemma's own template does).
    Gemma,
}

impl ChatTemplate {
    /// Opens the user turn (and, for Gemma, the sequence: `<bos>`).
    #[must_use]
    pub fn user_open(self) -> &'static str {
        match self {
            Self::ChatMl => "<|im_start|>user\n",
            Self::Gemma => "<bos><start_of_turn>user\n",
        }
    }

    /// Closes the user turn and opens the model's.
    #[must_use]
    pub fn assistant_open(self) -> &'static str {
        match self {
            Self::ChatMl => "<|im_end|>\n<|im_start|>assistant\n",
            Self::Gemma => "<end_of_turn>\n<start_of_turn>model\n",
        }
    }

    /// What ends a turn: the model's answer ends there.
    #[must_use]
    pub fn end_of_turn(self) -> &'static str {
        match self {
            Self::ChatMl => "<|im_end|>",
            Self::Gemma => "<end_of_turn>",
        }
    }

    /// A whole prompt: a system text, the user turn, and the open assistant turn.
    #[must_use]
    pub fn prompt(self, system: &str, user: &str) -> String {
        match self {
            Self::ChatMl => format!(
                "<|im_start|>system\n{system}<|im_end|>\n{}{user}{}",
                self.user_open(),
                self.assistant_open()
            ),
            Self::Gemma => format!(
                "{}{system}\n\n{user}{}",
                self.user_open(),
                self.assistant_open()
            ),
        }
    }
}

/// A GGUF model's tokenizer and its special ids.
pub struct Tokenizer {
    model: Model,
    /// Beginning-of-sequence id.
    pub bos: Option<u32>,
    /// End-of-sequence id.
    pub eos: Option<u32>,
    /// The chat template.
    pub template: ChatTemplate,
    /// The id of the template's end of turn: where an answer (a caption) ends, and
    /// generation stops.
    pub end_of_turn: u32,
}

impl Tokenizer {
    /// Builds the tokenizer from `g`'s metadata.
    pub fn from_gguf(g: &Gguf) -> Result<Self> {
        let err = |message: String| Error::Model {
            path: g.path().to_owned(),
            message,
        };
        let tokens = strings(g, "tokenizer.ggml.tokens")?;
        let has = |t: &str| tokens.iter().position(|s| s == t).map(|i| i as u32);
        let template = if has("<start_of_turn>").is_some() {
            ChatTemplate::Gemma
        } else if has("<|im_start|>").is_some() {
            ChatTemplate::ChatMl
        } else {
            return Err(err(
                "no known chat template: the vocabulary has neither ChatML's `<|im_start|>` \
                 nor Gemma's `<start_of_turn>`"
                    .into(),
            ));
        };
        let end_of_turn = has(template.end_of_turn()).ok_or_else(|| {
            err(format!(
                "`{}` is not in the vocabulary",
                template.end_of_turn()
            ))
        })?;
        let name = g.get("tokenizer.ggml.model")?.as_str().unwrap_or_default();
        let model = match name {
            "gpt2" => Model::Bpe(Box::new(Bpe::from_gguf(g, &tokens)?)),
            "llama" => Model::Spm(Spm::from_gguf(g, tokens)?),
            other => {
                return Err(err(format!(
                    "tokenizer.ggml.model `{other}`: byte-level BPE (`gpt2`) and \
                     SentencePiece (`llama`) are supported"
                )));
            }
        };
        let id = |key: &str| {
            g.metadata
                .get(key)
                .and_then(Value::as_u64)
                .map(|v| v as u32)
        };
        Ok(Self {
            model,
            bos: id("tokenizer.ggml.bos_token_id"),
            eos: id("tokenizer.ggml.eos_token_id"),
            template,
            end_of_turn,
        })
    }

    /// Token ids of `text` (special tokens in the text are recognised; no BOS added).
    pub fn encode(&self, text: &str) -> Result<Vec<u32>> {
        match &self.model {
            Model::Bpe(m) => m.encode(text),
            Model::Spm(m) => m.encode(text),
        }
    }

    /// Text of `ids` (special tokens dropped).
    pub fn decode(&self, ids: &[u32]) -> Result<String> {
        match &self.model {
            Model::Bpe(m) => m.decode(ids),
            Model::Spm(m) => m.decode(ids),
        }
    }

    /// [`ChatTemplate::prompt`] of this model's template.
    #[must_use]
    pub fn chat_prompt(&self, system: &str, user: &str) -> String {
        self.template.prompt(system, user)
    }
}
