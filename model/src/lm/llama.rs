//! The llama forward pass (SmolLM2, and other llama-architecture GGUF files) on libtorch,
//! taking input *embeddings* — stage 3 prepends sensor prompts to text embeddings — and
//! returning logits at every position. The weights are frozen (`requires_grad = false`);
//! gradients flow to the inputs.
//!
//! Per block: `h += Wo·attn(RoPE(Wq·n), RoPE(Wk·n), Wv·n)` with `n = RMSNorm(h)`, causal,
//! grouped-query (each K/V head serves `n_head / n_head_kv` query heads); then
//! `h += W_down·(SiLU(W_gate·n) ⊙ W_up·n)` with `n = RMSNorm(h)`. A final `RMSNorm`, and
//! the output projection (tied to the token embedding when the file has no `output.weight`).
//!
//! **`RoPE` layout.** llama.cpp's converter permutes the rows of Q and K so that the two
//! halves of each head HF rotates together (`rotate_half`) become adjacent pairs; GGUF
//! files therefore rotate *interleaved* pairs `(2i, 2i+1)` by `pos·base^(−2i/d)`. Applied
//! to the permuted weights, that is exactly HF's computation (attention scores are
//! invariant to permuting head dimensions consistently in Q and K).

use super::gguf::Gguf;
use crate::{Error, Result};
use tch::{Device, Kind, Tensor};

/// The hyper-parameters read from `llama.*` metadata.
#[derive(Clone, Debug, PartialEq)]
pub struct LlamaConfig {
    /// Transformer blocks.
    pub n_layer: usize,
    /// Model width.
    pub n_embd: i64,
    /// Query heads.
    pub n_head: i64,
    /// Key/value heads.
    pub n_head_kv: i64,
    /// Feed-forward width.
    pub n_ff: i64,
    /// `RoPE` base.
    pub rope_base: f64,
    /// `RMSNorm` ε.
    pub rms_eps: f64,
    /// Vocabulary size.
    pub vocab: i64,
    /// Trained context length.
    pub context: i64,
}

struct Block {
    attn_norm: Tensor,
    wq: Tensor,
    wk: Tensor,
    wv: Tensor,
    wo: Tensor,
    ffn_norm: Tensor,
    gate: Tensor,
    up: Tensor,
    down: Tensor,
}

/// A frozen llama model.
pub struct Llama {
    /// Hyper-parameters.
    pub config: LlamaConfig,
    embed: Tensor,
    output: Tensor,
    norm: Tensor,
    blocks: Vec<Block>,
    device: Device,
}

fn rms_norm(x: &Tensor, w: &Tensor, eps: f64) -> Tensor {
    let var = x.square().mean_dim(-1, true, Kind::Float);
    x * (var + eps).rsqrt() * w
}

impl Llama {
    /// Loads every tensor of `g`, dequantized to f32, onto `device`.
    pub fn from_gguf(g: &Gguf, device: Device) -> Result<Self> {
        let arch = g
            .get("general.architecture")?
            .as_str()
            .unwrap_or_default()
            .to_owned();
        if arch != "llama" {
            return Err(Error::Model {
                path: g.path().to_owned(),
                message: format!("architecture `{arch}`; this forward implements `llama`"),
            });
        }
        let u = |k: &str| g.get_u64(&format!("llama.{k}")).map(|v| v as i64);
        let n_embd = u("embedding_length")?;
        let vocab = g
            .tensors
            .get("token_embd.weight")
            .map(|t| t.shape()[0])
            .ok_or_else(|| Error::Model {
                path: g.path().to_owned(),
                message: "tensor `token_embd.weight` missing".into(),
            })?;
        let config = LlamaConfig {
            n_layer: u("block_count")? as usize,
            n_embd,
            n_head: u("attention.head_count")?,
            n_head_kv: u("attention.head_count_kv").unwrap_or(u("attention.head_count")?),
            n_ff: u("feed_forward_length")?,
            rope_base: g.get_f64("llama.rope.freq_base").unwrap_or(10_000.0),
            rms_eps: g.get_f64("llama.attention.layer_norm_rms_epsilon")?,
            vocab,
            context: u("context_length")?,
        };
        let load = |name: &str| -> Result<Tensor> {
            let (data, shape) = g.dequantize(name)?;
            Ok(Tensor::from_slice(&data)
                .reshape(shape.as_slice())
                .to_device(device)
                .set_requires_grad(false))
        };
        let embed = load("token_embd.weight")?;
        let output = if g.tensors.contains_key("output.weight") {
            load("output.weight")?
        } else {
            embed.shallow_clone()
        };
        let blocks = (0..config.n_layer)
            .map(|i| {
                let b = |n: &str| load(&format!("blk.{i}.{n}.weight"));
                Ok(Block {
                    attn_norm: b("attn_norm")?,
                    wq: b("attn_q")?,
                    wk: b("attn_k")?,
                    wv: b("attn_v")?,
                    wo: b("attn_output")?,
                    ffn_norm: b("ffn_norm")?,
                    gate: b("ffn_gate")?,
                    up: b("ffn_up")?,
                    down: b("ffn_down")?,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            config,
            embed,
            output,
            norm: load("output_norm.weight")?,
            blocks,
            device,
        })
    }

    /// The device the weights live on.
    #[must_use]
    pub fn device(&self) -> Device {
        self.device
    }

    /// Token embeddings `[1, T, D]` of `ids`.
    pub fn embed(&self, ids: &[u32]) -> Tensor {
        let idx: Vec<i64> = ids.iter().map(|&i| i64::from(i)).collect();
        self.embed
            .index_select(0, &Tensor::from_slice(&idx).to_device(self.device))
            .unsqueeze(0)
    }

    /// (cos, sin) of the interleaved rotary embedding for positions `0..t`, `[t, d/2]`.
    fn rope_tables(&self, t: i64, head_dim: i64) -> (Tensor, Tensor) {
        let opts = (Kind::Float, self.device);
        let i = Tensor::arange(head_dim / 2, (Kind::Double, self.device));
        let inv = (i * (-2.0 / head_dim as f64) * self.config.rope_base.ln()).exp();
        let pos = Tensor::arange(t, (Kind::Double, self.device));
        let ang = pos.unsqueeze(1) * inv.unsqueeze(0);
        (ang.cos().to_kind(opts.0), ang.sin().to_kind(opts.0))
    }

    /// Rotates interleaved pairs of `x: [B, H, T, d]`.
    fn rope(x: &Tensor, cos: &Tensor, sin: &Tensor) -> Tensor {
        let s = x.size();
        let pairs = x.reshape([s[0], s[1], s[2], s[3] / 2, 2]);
        let (x0, x1) = (pairs.select(-1, 0), pairs.select(-1, 1));
        let (c, n) = (cos.unsqueeze(0).unsqueeze(0), sin.unsqueeze(0).unsqueeze(0));
        let r0 = &x0 * &c - &x1 * &n;
        let r1 = &x0 * &n + &x1 * &c;
        Tensor::stack(&[r0, r1], -1).reshape(s.as_slice())
    }

    /// Final hidden states `[B, T, D]` of input embeddings `[B, T, D]`.
    pub fn hidden(&self, x: &Tensor) -> Tensor {
        let c = &self.config;
        let (b, t) = (x.size()[0], x.size()[1]);
        let hd = c.n_embd / c.n_head;
        let group = c.n_head / c.n_head_kv;
        let (cos, sin) = self.rope_tables(t, hd);
        let mask = Tensor::ones([t, t], (Kind::Bool, self.device)).triu(1);
        let mut h = x.shallow_clone();
        for blk in &self.blocks {
            let n = rms_norm(&h, &blk.attn_norm, c.rms_eps);
            let heads =
                |w: &Tensor, nh: i64| n.matmul(&w.tr()).reshape([b, t, nh, hd]).transpose(1, 2);
            let q = Self::rope(&heads(&blk.wq, c.n_head), &cos, &sin);
            let k = Self::rope(&heads(&blk.wk, c.n_head_kv), &cos, &sin)
                .repeat_interleave_self_int(group, 1, None);
            let v = heads(&blk.wv, c.n_head_kv).repeat_interleave_self_int(group, 1, None);
            let scores = (q.matmul(&k.transpose(-2, -1)) / (hd as f64).sqrt())
                .masked_fill(&mask, f64::NEG_INFINITY);
            let attn = scores
                .softmax(-1, Kind::Float)
                .matmul(&v)
                .transpose(1, 2)
                .reshape([b, t, c.n_embd]);
            // Out of place: `h` starts as the caller's input, a leaf that may need its grad.
            h = &h + attn.matmul(&blk.wo.tr());
            let n = rms_norm(&h, &blk.ffn_norm, c.rms_eps);
            let ff = n.matmul(&blk.gate.tr()).silu() * n.matmul(&blk.up.tr());
            h = &h + ff.matmul(&blk.down.tr());
        }
        rms_norm(&h, &self.norm, c.rms_eps)
    }

    /// Logits `[B, T, V]` at every position of input embeddings `[B, T, D]`.
    pub fn forward_embeds(&self, x: &Tensor) -> Tensor {
        self.hidden(x).matmul(&self.output.tr())
    }

    /// Greedy continuation of `prompt` (token ids) by up to `max_new` tokens, stopping at
    /// `eos`. Recomputes the prefix each step (no KV cache): prompts here are short.
    #[must_use]
    pub fn generate(&self, prompt: &[u32], max_new: usize, eos: Option<u32>) -> Vec<u32> {
        let _guard = tch::no_grad_guard();
        let mut ids = prompt.to_vec();
        let mut out = Vec::new();
        for _ in 0..max_new {
            let h = self.hidden(&self.embed(&ids));
            let last = h.select(1, h.size()[1] - 1);
            let next = last
                .matmul(&self.output.tr())
                .argmax(-1, false)
                .int64_value(&[0]) as u32;
            if Some(next) == eos {
                break;
            }
            ids.push(next);
            out.push(next);
        }
        out
    }
}
