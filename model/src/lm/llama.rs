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

/// Keys (after `RoPE`) and values of every layer for the positions seen so far, before
/// the grouped-query repeat: `[B, n_head_kv, T, head_dim]` each; and, for a batch of
/// left-padded sequences, which of those positions are padding (`[B, T]`, true there),
/// keys no real position attends to.
pub struct KvCache {
    layers: Vec<(Tensor, Tensor)>,
    len: i64,
    pad: Option<Tensor>,
}

impl KvCache {
    /// Positions cached.
    #[must_use]
    pub fn len(&self) -> i64 {
        self.len
    }

    /// Whether nothing is cached yet.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Appends a layer's new keys and values; returns the layer's whole K and V.
    fn append(&mut self, layer: usize, k: Tensor, v: Tensor) -> (Tensor, Tensor) {
        if let Some((ck, cv)) = self.layers.get_mut(layer) {
            *ck = Tensor::cat(&[&*ck, &k], 2);
            *cv = Tensor::cat(&[&*cv, &v], 2);
        } else {
            self.layers.push((k, v));
        }
        let (k, v) = &self.layers[layer];
        (k.shallow_clone(), v.shallow_clone())
    }

    /// The cache of one sequence (batch 1) for a batch of `b` rows that all continue it
    /// (a shared prompt start computed once). Views, not copies: the next append makes
    /// each row its own.
    pub(crate) fn repeat(&self, b: i64) -> Self {
        Self {
            layers: self
                .layers
                .iter()
                .map(|(k, v)| {
                    (
                        k.expand([b, -1, -1, -1], false),
                        v.expand([b, -1, -1, -1], false),
                    )
                })
                .collect(),
            len: self.len,
            pad: self.pad.as_ref().map(|p| p.expand([b, -1], false)),
        }
    }

    /// Keeps only batch rows `rows` (`[R]`, int64 indices, in that order) of every
    /// layer and of the padding.
    pub(crate) fn keep_rows(&mut self, rows: &Tensor) {
        for (k, v) in &mut self.layers {
            *k = k.index_select(0, rows);
            *v = v.index_select(0, rows);
        }
        if let Some(pad) = &mut self.pad {
            *pad = pad.index_select(0, rows);
        }
    }

    /// Whether some cached positions are padding.
    pub(crate) fn is_padded(&self) -> bool {
        self.pad.is_some()
    }

    /// Marks the next positions of every row: `pad` is `[B, t]`, true at padding.
    pub(crate) fn extend_padding(&mut self, pad: &Tensor) {
        self.pad = Some(match &self.pad {
            Some(p) => Tensor::cat(&[p, pad], 1),
            None => pad.shallow_clone(),
        });
    }

    /// The attention mask of `t` new queries after `past` cached positions, true where a
    /// query must not look: the future, and padded keys — but every query sees its own
    /// key, so that a padded query's softmax stays finite (its output is never read).
    fn mask(&self, past: i64, t: i64, device: Device) -> Tensor {
        let causal = Tensor::ones([t, past + t], (Kind::Bool, device)).triu(1 + past);
        let Some(pad) = &self.pad else {
            return causal;
        };
        let own = Tensor::cat(
            &[
                Tensor::zeros([t, past], (Kind::Bool, device)),
                Tensor::eye(t, (Kind::Bool, device)),
            ],
            1,
        );
        // [B, 1, t, past + t] against scores [B, H, t, past + t].
        causal
            .unsqueeze(0)
            .logical_or(
                &pad.unsqueeze(1)
                    .logical_and(&own.logical_not().unsqueeze(0)),
            )
            .unsqueeze(1)
    }
}

impl LlamaConfig {
    /// Two blocks of width 32 (4 query heads on 2 K/V heads) over `vocab` ids: the shape
    /// of [`Llama::random`] in tests.
    #[must_use]
    pub fn tiny(vocab: i64) -> Self {
        Self {
            n_layer: 2,
            n_embd: 32,
            n_head: 4,
            n_head_kv: 2,
            n_ff: 48,
            rope_base: 10_000.0,
            rms_eps: 1e-5,
            vocab,
            context: 256,
        }
    }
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

    /// A model of `config` with random weights (normal, σ 0.3; norms around 1) from
    /// libtorch's generator: what unit tests of the code around the LM run on, where the
    /// real weights would cost seconds to load and a network to fetch.
    #[must_use]
    pub fn random(config: &LlamaConfig, device: Device) -> Self {
        let r = |shape: &[i64]| Tensor::randn(shape, (Kind::Float, device)) * 0.3;
        let (d, ff) = (config.n_embd, config.n_ff);
        let kv = d / config.n_head * config.n_head_kv;
        let blocks = (0..config.n_layer)
            .map(|_| Block {
                attn_norm: r(&[d]) + 1.0,
                wq: r(&[d, d]),
                wk: r(&[kv, d]),
                wv: r(&[kv, d]),
                wo: r(&[d, d]),
                ffn_norm: r(&[d]) + 1.0,
                gate: r(&[ff, d]),
                up: r(&[ff, d]),
                down: r(&[d, ff]),
            })
            .collect();
        Self {
            embed: r(&[config.vocab, d]),
            output: r(&[config.vocab, d]),
            norm: r(&[d]) + 1.0,
            blocks,
            device,
            config: config.clone(),
        }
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

    /// (cos, sin) of the interleaved rotary embedding for positions `start..start + t`,
    /// `[t, d/2]`.
    fn rope_tables(&self, start: i64, t: i64, head_dim: i64) -> (Tensor, Tensor) {
        let pos = Tensor::arange_start(start, start + t, (Kind::Double, self.device));
        self.rope_angles(&pos, head_dim)
    }

    /// (cos, sin) of the rotary angles of `positions` (`[N]`, double), `[N, d/2]`.
    fn rope_angles(&self, positions: &Tensor, head_dim: i64) -> (Tensor, Tensor) {
        let i = Tensor::arange(head_dim / 2, (Kind::Double, self.device));
        let inv = (i * (-2.0 / head_dim as f64) * self.config.rope_base.ln()).exp();
        let ang = positions.unsqueeze(1) * inv.unsqueeze(0);
        (
            ang.cos().to_kind(Kind::Float),
            ang.sin().to_kind(Kind::Float),
        )
    }

    /// A batch-1 cache repeated for `shifts.len()` rows, row `i`'s keys moved on by
    /// `shifts[i]` positions. Rotary angles add, so rotating a cached key by `δ` makes
    /// it the key of position `p + δ`: a shared prompt start can then be followed by
    /// left-padded rests, row `i` padded by `δ_i`, and every rest token still sits at
    /// its own distance from every start token — as if the row were alone.
    pub(crate) fn repeat_shifted(&self, cache: &KvCache, shifts: &[i64]) -> KvCache {
        let b = shifts.len() as i64;
        let mut out = cache.repeat(b);
        if shifts.iter().all(|&s| s == 0) {
            return out;
        }
        let hd = self.config.n_embd / self.config.n_head;
        let delta = Tensor::from_slice(shifts)
            .to_kind(Kind::Double)
            .to_device(self.device);
        let (cos, sin) = self.rope_angles(&delta, hd);
        let (c, n) = (cos.view([b, 1, 1, hd / 2]), sin.view([b, 1, 1, hd / 2]));
        for (k, _) in &mut out.layers {
            let s = k.size();
            let pairs = k.reshape([s[0], s[1], s[2], s[3] / 2, 2]);
            let (x0, x1) = (pairs.select(-1, 0), pairs.select(-1, 1));
            let r0 = &x0 * &c - &x1 * &n;
            let r1 = &x0 * &n + &x1 * &c;
            *k = Tensor::stack(&[r0, r1], -1).reshape(s.as_slice());
        }
        out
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
        self.blocks_forward(x, None)
    }

    /// Final hidden states `[B, T, D]` of embeddings `[B, T, D]` that continue the
    /// sequence in `cache` (positions `cache.len()..`); their keys and values are appended.
    pub fn hidden_cached(&self, x: &Tensor, cache: &mut KvCache) -> Tensor {
        self.blocks_forward(x, Some(cache))
    }

    /// The cache of `prefix` embeddings `[P, D]` (batch 1), computed without gradients:
    /// a prompt start that every row of a batch shares, and that depends on nothing
    /// trained, is run once instead of once per row (see [`KvCache::repeat`]).
    #[must_use]
    pub fn prefill(&self, prefix: &Tensor) -> KvCache {
        let _guard = tch::no_grad_guard();
        let mut cache = self.cache();
        if prefix.size()[0] > 0 {
            let _ = self.hidden_cached(&prefix.unsqueeze(0), &mut cache);
        }
        cache
    }

    /// A cache for [`Llama::hidden_cached`], empty.
    #[must_use]
    pub fn cache(&self) -> KvCache {
        KvCache {
            layers: Vec::with_capacity(self.blocks.len()),
            len: 0,
            pad: None,
        }
    }

    fn blocks_forward(&self, x: &Tensor, mut cache: Option<&mut KvCache>) -> Tensor {
        let c = &self.config;
        let (b, t) = (x.size()[0], x.size()[1]);
        let past = cache.as_ref().map_or(0, |c| c.len);
        let hd = c.n_embd / c.n_head;
        let group = c.n_head / c.n_head_kv;
        let (cos, sin) = self.rope_tables(past, t, hd);
        // Query i (position past + i) sees keys 0..=past + i, padding excepted.
        let mask = match cache.as_deref() {
            Some(cache) => cache.mask(past, t, self.device),
            None => Tensor::ones([t, past + t], (Kind::Bool, self.device)).triu(1 + past),
        };
        let mut h = x.shallow_clone();
        for (layer, blk) in self.blocks.iter().enumerate() {
            let n = rms_norm(&h, &blk.attn_norm, c.rms_eps);
            let heads =
                |w: &Tensor, nh: i64| n.matmul(&w.tr()).reshape([b, t, nh, hd]).transpose(1, 2);
            let q = Self::rope(&heads(&blk.wq, c.n_head), &cos, &sin);
            let mut k = Self::rope(&heads(&blk.wk, c.n_head_kv), &cos, &sin);
            let mut v = heads(&blk.wv, c.n_head_kv);
            if let Some(cache) = cache.as_deref_mut() {
                (k, v) = cache.append(layer, k, v);
            }
            let k = k.repeat_interleave_self_int(group, 1, None);
            let v = v.repeat_interleave_self_int(group, 1, None);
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
        if let Some(cache) = cache {
            cache.len += t;
        }
        rms_norm(&h, &self.norm, c.rms_eps)
    }

    /// Logits `[B, T, V]` at every position of input embeddings `[B, T, D]`.
    pub fn forward_embeds(&self, x: &Tensor) -> Tensor {
        self.hidden(x).matmul(&self.output.tr())
    }

    /// Logits `[.., V]` of final hidden states `[.., D]` (the output projection alone:
    /// a trainer that scores a few positions of a long sequence projects only those).
    pub fn project(&self, hidden: &Tensor) -> Tensor {
        hidden.matmul(&self.output.tr())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small llama with random weights (grouped-query: 4 query heads on 2 K/V heads).
    fn tiny() -> Llama {
        tch::manual_seed(3);
        Llama::random(&LlamaConfig::tiny(40), Device::Cpu)
    }

    fn max_abs_diff(a: &Tensor, b: &Tensor) -> f64 {
        (a - b).abs().max().double_value(&[])
    }

    #[test]
    fn the_kv_cache_gives_the_full_forwards_logits() {
        let lm = tiny();
        let _guard = tch::no_grad_guard();
        let ids = [1, 7, 3, 22, 5, 9, 13, 2];
        let full = lm.forward_embeds(&lm.embed(&ids));
        // A prefix of three in one pass, then one token at a time.
        let mut cache = lm.cache();
        let mut parts = vec![lm.hidden_cached(&lm.embed(&ids[..3]), &mut cache)];
        for &id in &ids[3..] {
            parts.push(lm.hidden_cached(&lm.embed(&[id]), &mut cache));
        }
        assert_eq!(cache.len(), ids.len() as i64);
        let cached = Tensor::cat(&parts, 1).matmul(&lm.output.tr());
        let d = max_abs_diff(&cached, &full);
        assert!(d < 1e-4, "cached and full logits differ by {d}");
    }

    #[test]
    fn greedy_generation_follows_the_full_forwards_argmax() {
        let lm = tiny();
        let prompt = [4u32, 8, 15];
        let out = lm.generate(&prompt, 6, None);
        assert_eq!(out.len(), 6);
        let all: Vec<u32> = prompt.iter().chain(&out).copied().collect();
        let logits = tch::no_grad(|| lm.forward_embeds(&lm.embed(&all)));
        for (i, &tok) in out.iter().enumerate() {
            let at = (prompt.len() + i - 1) as i64;
            let best = logits.get(0).get(at).argmax(-1, false).int64_value(&[]);
            assert_eq!(best, i64::from(tok), "step {i}");
        }
        // Stopping at an end token: the first generated token, as eos, ends at once.
        assert!(lm.generate(&prompt, 6, Some(out[0])).is_empty());
    }
}
