//! The decoder's hyper-parameters, read from a GGUF file's `{arch}.*` metadata, for the
//! two architectures the forward implements.
//!
//! | | `llama` (SmolLM2) | `gemma3` (Gemma 3 270M) |
//! |---|---|---|
//! | head width | `n_embd / n_head` | `attention.key_length` (256 ≠ 640/4) |
//! | `RoPE` pairs | interleaved `(2i, 2i+1)` (the converter permuted Q, K) | halves `(i, i + d/2)`, as HF (no permutation) |
//! | `RoPE` base | `rope.freq_base` | global layers `rope.freq_base` (10⁶), local layers 10 000 |
//! | attention | causal, every layer | every 6th layer global, the others a sliding window of `attention.sliding_window` (512) |
//! | per head | — | `RMSNorm` of Q and K (`attn_q_norm`, `attn_k_norm`) before `RoPE` |
//! | block | pre-norms | pre-norms and post-norms (`post_attention_norm`, `post_ffw_norm`) |
//! | MLP | `SiLU(gate)·up` | `GELU_tanh(gate)·up` |
//! | embeddings | as stored | × √`n_embd` (the output head stays tied to the unscaled table) |
//!
//! Gemma's `RMSNorm` multiplies by `1 + w`; llama.cpp's converter stores `1 + w`, so a
//! GGUF's norm weights are used as they are in both. The attention scale is
//! `1/√key_length` for both — llama.cpp's choice for every Gemma 3 size but 27B, and HF's
//! `query_pre_attn_scalar` (256) for 270M. Gemma 3 has no logit soft-capping.

use super::gguf::Gguf;
use crate::{Error, Result};

/// Which forward a file needs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Arch {
    /// `llama` (SmolLM2, and other llama-architecture GGUF files).
    Llama,
    /// `gemma3` (text only).
    Gemma3,
}

/// Local attention of Gemma 3: which layers, how far back, which `RoPE` base.
#[derive(Clone, Debug, PartialEq)]
pub struct Sliding {
    /// A query sees the keys less than `window` positions back.
    pub window: i64,
    /// Layer `i` is global (full causal attention) when `(i + 1) % global_every == 0`.
    pub global_every: usize,
    /// `RoPE` base of the local layers.
    pub rope_base: f64,
}

/// The hyper-parameters read from `{arch}.*` metadata.
#[derive(Clone, Debug, PartialEq)]
pub struct LlamaConfig {
    /// The architecture.
    pub arch: Arch,
    /// Transformer blocks.
    pub n_layer: usize,
    /// Model width.
    pub n_embd: i64,
    /// Query heads.
    pub n_head: i64,
    /// Key/value heads.
    pub n_head_kv: i64,
    /// Width of one head.
    pub head_dim: i64,
    /// Feed-forward width.
    pub n_ff: i64,
    /// `RoPE` base (of the global layers, where some are local).
    pub rope_base: f64,
    /// `RMSNorm` ε.
    pub rms_eps: f64,
    /// Vocabulary size.
    pub vocab: i64,
    /// Trained context length.
    pub context: i64,
    /// Local attention layers (Gemma 3), if any.
    pub sliding: Option<Sliding>,
}

/// Gemma 3's pattern: five local layers, then one global (llama.cpp's `set_swa_pattern(6)`,
/// HF's `layer_types`); not in the GGUF.
const GEMMA3_GLOBAL_EVERY: usize = 6;
/// Gemma 3's local `RoPE` base (HF `rope_local_base_freq`); not in the GGUF.
const GEMMA3_LOCAL_ROPE_BASE: f64 = 10_000.0;

impl LlamaConfig {
    /// Reads the configuration of `g`, refusing an architecture the forward does not
    /// implement.
    pub fn from_gguf(g: &Gguf) -> Result<Self> {
        let err = |message: String| Error::Model {
            path: g.path().to_owned(),
            message,
        };
        let name = g
            .get("general.architecture")?
            .as_str()
            .unwrap_or_default()
            .to_owned();
        let arch = match name.as_str() {
            "llama" => Arch::Llama,
            "gemma3" => Arch::Gemma3,
            other => {
                return Err(err(format!(
                    "architecture `{other}`; this forward implements `llama` and `gemma3`"
                )));
            }
        };
        let key = |k: &str| format!("{name}.{k}");
        let u = |k: &str| g.get_u64(&key(k)).map(|v| v as i64);
        let n_embd = u("embedding_length")?;
        let n_head = u("attention.head_count")?;
        let vocab = g
            .tensors
            .get("token_embd.weight")
            .map(|t| t.shape()[0])
            .ok_or_else(|| err("tensor `token_embd.weight` missing".into()))?;
        let head_dim = match arch {
            Arch::Llama => n_embd / n_head,
            Arch::Gemma3 => u("attention.key_length")?,
        };
        let sliding = match arch {
            Arch::Llama => None,
            Arch::Gemma3 => Some(Sliding {
                window: u("attention.sliding_window")?,
                global_every: GEMMA3_GLOBAL_EVERY,
                rope_base: GEMMA3_LOCAL_ROPE_BASE,
            }),
        };
        if g.metadata.contains_key(&key("rope.scaling.type"))
            || g.metadata.contains_key(&key("rope.scaling.factor"))
        {
            return Err(err(
                "`RoPE` scaling (larger Gemma 3 and long-context llama files) is not implemented"
                    .into(),
            ));
        }
        Ok(Self {
            arch,
            n_layer: u("block_count")? as usize,
            n_embd,
            n_head,
            n_head_kv: u("attention.head_count_kv").unwrap_or(n_head),
            head_dim,
            n_ff: u("feed_forward_length")?,
            rope_base: g.get_f64(&key("rope.freq_base")).unwrap_or(10_000.0),
            rms_eps: g.get_f64(&key("attention.layer_norm_rms_epsilon"))?,
            vocab,
            context: u("context_length")?,
            sliding,
        })
    }

    /// Two llama blocks of width 32 (4 query heads on 2 K/V heads) over `vocab` ids: the
    /// shape of [`super::llama::Llama::random`] in tests.
    #[must_use]
    pub fn tiny(vocab: i64) -> Self {
        Self {
            arch: Arch::Llama,
            n_layer: 2,
            n_embd: 32,
            n_head: 4,
            n_head_kv: 2,
            head_dim: 8,
            n_ff: 48,
            rope_base: 10_000.0,
            rms_eps: 1e-5,
            vocab,
            context: 256,
            sliding: None,
        }
    }

    /// Three Gemma 3 blocks (local, local, global) of width 32 with heads of 16 (wider
    /// than `n_embd / n_head`, as in Gemma), one K/V head, and a sliding window of
    /// `window` positions: small enough that tests cross it.
    #[must_use]
    pub fn tiny_gemma3(vocab: i64, window: i64) -> Self {
        Self {
            arch: Arch::Gemma3,
            n_layer: 3,
            n_head: 4,
            n_head_kv: 1,
            head_dim: 16,
            rms_eps: 1e-6,
            rope_base: 1_000_000.0,
            sliding: Some(Sliding {
                window,
                global_every: 3,
                rope_base: 10_000.0,
            }),
            ..Self::tiny(vocab)
        }
    }

    /// Whether layer `i` attends through the sliding window.
    #[must_use]
    pub fn is_local(&self, layer: usize) -> bool {
        self.sliding
            .as_ref()
            .is_some_and(|s| !(layer + 1).is_multiple_of(s.global_every))
    }

    /// The `RoPE` base of layer `i`.
    #[must_use]
    pub fn rope_base_of(&self, layer: usize) -> f64 {
        match &self.sliding {
            Some(s) if self.is_local(layer) => s.rope_base,
            _ => self.rope_base,
        }
    }

    /// Query width `n_head · head_dim` (640 → 1024 in Gemma 3 270M).
    #[must_use]
    pub fn q_dim(&self) -> i64 {
        self.n_head * self.head_dim
    }

    /// Key/value width `n_head_kv · head_dim`.
    #[must_use]
    pub fn kv_dim(&self) -> i64 {
        self.n_head_kv * self.head_dim
    }
}
