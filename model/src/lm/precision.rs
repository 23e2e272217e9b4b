//! The number format of the frozen LM's matrix products.
//!
//! **Why bf16 at all.** Narrating a recording is the frozen LM's forward over every
//! event's prompt, and on a CPU those matrix products are the cost (≈ 70 % of
//! captioning time, `docs/notes/experiments.md`). On CPUs with native bf16 dot products
//! (AVX-512 BF16, AMX) oneDNN multiplies bf16 matrices several times faster than f32
//! ones (a 1 040 × 576 by 576 × 1 536 product, one thread: 38 ms in f32, 7 ms in bf16).
//! Only the blocks' products change: their weights are rounded to bf16 once at load,
//! each product's input is rounded on the way in and its output is f32 again, so the
//! residual stream, the norms, the rotary embedding, attention, the KV cache and the
//! output projection (the logits greedy decoding compares) stay in f32. On a CPU without native bf16 the
//! products are emulated and slower than f32, so f32 stays the default and the choice
//! is the user's (`narrated narrate --lm-precision`). Training keeps f32: the gradient
//! that reaches the Q-Former passes through every product.

/// The format of the LM's matrix products.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// Products in f32, as the GGUF's weights dequantize (the default).
    #[default]
    F32,
    /// Weights and product inputs rounded to bf16, outputs in f32.
    Bf16,
}

impl Precision {
    /// Whether this is f32 (what a summary leaves unsaid).
    #[must_use]
    pub fn is_f32(&self) -> bool {
        *self == Self::F32
    }

    /// The element kind of the weights of the products, and of their inputs.
    pub(super) const fn kind(self) -> tch::Kind {
        match self {
            Self::F32 => tch::Kind::Float,
            Self::Bf16 => tch::Kind::BFloat16,
        }
    }
}

impl std::str::FromStr for Precision {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "f32" => Ok(Self::F32),
            "bf16" => Ok(Self::Bf16),
            _ => Err(format!("precision `{s}`: expected f32 or bf16")),
        }
    }
}

impl std::fmt::Display for Precision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::F32 => "f32",
            Self::Bf16 => "bf16",
        })
    }
}
