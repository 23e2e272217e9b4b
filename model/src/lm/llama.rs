//! The decoder forward pass of llama-architecture GGUF files (SmolLM2) and Gemma 3 on
//! libtorch, taking input *embeddings* — stage 3 prepends sensor prompts to text
//! embeddings — and returning logits at every position. The weights are frozen
//! (`requires_grad = false`); gradients flow to the inputs.
//!
//! Per block: `h += Wo·attn(RoPE(Wq·n), RoPE(Wk·n), Wv·n)` with `n = RMSNorm(h)`, causal,
//! grouped-query (each K/V head serves `n_head / n_head_kv` query heads); then
//! `h += W_down·(act(W_gate·n) ⊙ W_up·n)` with `n = RMSNorm(h)`. A final `RMSNorm`, and
//! the output projection (tied to the token embedding when the file has no `output.weight`).
//! Gemma 3 adds norms and local layers; [`super::config`] lists every difference.
//!
//! **`RoPE` layout.** llama.cpp's converter permutes the rows of Q and K of a llama model
//! so that the two halves of each head HF rotates together (`rotate_half`) become
//! adjacent pairs; llama GGUF files therefore rotate *interleaved* pairs `(2i, 2i+1)` by
//! `pos·base^(−2i/d)`. Applied to the permuted weights, that is exactly HF's computation
//! (attention scores are invariant to permuting head dimensions consistently in Q and K).
//! Gemma 3's rows are not permuted, so it rotates the halves `(i, i + d/2)`.

use super::cache::KvCache;
pub use super::config::{Arch, LlamaConfig};
use super::gguf::Gguf;
pub use super::precision::Precision;
use crate::Result;
use tch::{Device, Kind, Tensor};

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
    /// Gemma 3: `RMSNorm` of each query and key head, and the norms after attention and
    /// after the MLP.
    gemma: Option<GemmaNorms>,
}

struct GemmaNorms {
    q: Tensor,
    k: Tensor,
    post_attn: Tensor,
    post_ffn: Tensor,
}

/// A frozen decoder: a llama-architecture model, or Gemma 3 ([`Arch`]).
pub struct Llama {
    /// Hyper-parameters.
    pub config: LlamaConfig,
    embed: Tensor,
    output: Tensor,
    norm: Tensor,
    blocks: Vec<Block>,
    device: Device,
    precision: Precision,
}

fn rms_norm(x: &Tensor, w: &Tensor, eps: f64) -> Tensor {
    let var = x.square().mean_dim(-1, true, Kind::Float);
    x * (var + eps).rsqrt() * w
}

/// (cos, sin) of the rotary angles of `positions` (`[N]`, double) for heads of `head_dim`
/// and `base`, `[N, d/2]`.
fn rope_angles(positions: &Tensor, head_dim: i64, base: f64) -> (Tensor, Tensor) {
    let i = Tensor::arange(head_dim / 2, (Kind::Double, positions.device()));
    let inv = (i * (-2.0 / head_dim as f64) * base.ln()).exp();
    let ang = positions.unsqueeze(1) * inv.unsqueeze(0);
    (
        ang.cos().to_kind(Kind::Float),
        ang.sin().to_kind(Kind::Float),
    )
}

impl Llama {
    /// Loads every tensor of `g`, dequantized to f32, onto `device`.
    pub fn from_gguf(g: &Gguf, device: Device) -> Result<Self> {
        let config = LlamaConfig::from_gguf(g)?;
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
                    gemma: match config.arch {
                        Arch::Llama => None,
                        Arch::Gemma3 => Some(GemmaNorms {
                            q: b("attn_q_norm")?,
                            k: b("attn_k_norm")?,
                            post_attn: b("post_attention_norm")?,
                            post_ffn: b("post_ffw_norm")?,
                        }),
                    },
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
            precision: Precision::F32,
        })
    }

    /// A model of `config` with random weights (normal, σ 0.3; norms around 1) from
    /// libtorch's generator: what unit tests of the code around the LM run on, where the
    /// real weights would cost seconds to load and a network to fetch.
    #[must_use]
    pub fn random(config: &LlamaConfig, device: Device) -> Self {
        let r = |shape: &[i64]| Tensor::randn(shape, (Kind::Float, device)) * 0.3;
        let (d, ff, q, kv) = (config.n_embd, config.n_ff, config.q_dim(), config.kv_dim());
        let hd = config.head_dim;
        let blocks = (0..config.n_layer)
            .map(|_| Block {
                attn_norm: r(&[d]) + 1.0,
                wq: r(&[q, d]),
                wk: r(&[kv, d]),
                wv: r(&[kv, d]),
                wo: r(&[d, q]),
                ffn_norm: r(&[d]) + 1.0,
                gate: r(&[ff, d]),
                up: r(&[ff, d]),
                down: r(&[d, ff]),
                gemma: (config.arch == Arch::Gemma3).then(|| GemmaNorms {
                    q: r(&[hd]) + 1.0,
                    k: r(&[hd]) + 1.0,
                    post_attn: r(&[d]) + 1.0,
                    post_ffn: r(&[d]) + 1.0,
                }),
            })
            .collect();
        Self {
            embed: r(&[config.vocab, d]),
            output: r(&[config.vocab, d]),
            norm: r(&[d]) + 1.0,
            blocks,
            device,
            precision: Precision::F32,
            config: config.clone(),
        }
    }

    /// The model with its blocks' matrix products in `precision` ([`Precision`]): their
    /// weights are rounded once, here; the token table, the norms, the activations
    /// between products and the output projection stay f32. The projection's logits are
    /// what greedy decoding compares, and bf16 would round a logit of 25 by up to 0.1,
    /// the margin of a near tie (SmolLM2's first answer token to "What is the capital of
    /// France?" leads the second by 0.08 and flipped with a bf16 projection, not without
    /// it: `tests/lm_reference.rs`); it is one product a decoded token and a prompt's
    /// last position, not the prompt's cost. Converting a bf16 model back to f32 does
    /// not restore the rounded digits.
    #[must_use]
    pub fn with_precision(mut self, precision: Precision) -> Self {
        if precision == self.precision {
            return self;
        }
        let kind = precision.kind();
        let to = |w: &mut Tensor| *w = w.to_kind(kind);
        for b in &mut self.blocks {
            for w in [
                &mut b.wq,
                &mut b.wk,
                &mut b.wv,
                &mut b.wo,
                &mut b.gate,
                &mut b.up,
                &mut b.down,
            ] {
                to(w);
            }
        }
        self.precision = precision;
        self
    }

    /// The format of the matrix products.
    #[must_use]
    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// `x · wᵀ` in the model's precision, f32 out.
    fn linear(&self, x: &Tensor, w: &Tensor) -> Tensor {
        match self.precision {
            Precision::F32 => x.matmul(&w.tr()),
            Precision::Bf16 => x
                .to_kind(Kind::BFloat16)
                .matmul(&w.tr())
                .to_kind(Kind::Float),
        }
    }

    /// The device the weights live on.
    #[must_use]
    pub fn device(&self) -> Device {
        self.device
    }

    /// The root mean square of the token embeddings, over the whole vocabulary, as the
    /// first block receives them (scaled, in Gemma): the scale of the LM's own inputs.
    #[must_use]
    pub fn token_rms(&self) -> f64 {
        let rms = self
            .embed
            .square()
            .mean(Kind::Double)
            .sqrt()
            .double_value(&[]);
        match self.config.arch {
            Arch::Llama => rms,
            Arch::Gemma3 => rms * (self.config.n_embd as f64).sqrt(),
        }
    }

    /// Token embeddings `[1, T, D]` of `ids`, as the first block receives them (scaled,
    /// in Gemma).
    pub fn embed(&self, ids: &[u32]) -> Tensor {
        let idx: Vec<i64> = ids.iter().map(|&i| i64::from(i)).collect();
        let rows = self
            .embed
            .index_select(0, &Tensor::from_slice(&idx).to_device(self.device))
            .unsqueeze(0);
        match self.config.arch {
            Arch::Llama => rows,
            Arch::Gemma3 => rows * (self.config.n_embd as f64).sqrt(),
        }
    }

    /// The `RoPE` bases of the layers, each once, and which one layer `i` uses.
    fn rope_bases(&self) -> (Vec<f64>, Vec<usize>) {
        let mut bases: Vec<f64> = Vec::new();
        let of = (0..self.config.n_layer)
            .map(|i| {
                let base = self.config.rope_base_of(i);
                bases.iter().position(|&b| b == base).unwrap_or_else(|| {
                    bases.push(base);
                    bases.len() - 1
                })
            })
            .collect();
        (bases, of)
    }

    /// A batch-1 cache repeated for `shifts.len()` rows, row `i`'s keys moved on by
    /// `shifts[i]` positions. Rotary angles add, so rotating a cached key by `δ` makes
    /// it the key of position `p + δ`: a shared prompt start can then be followed by
    /// left-padded rests, row `i` padded by `δ_i`, and every rest token still sits at
    /// its own distance from every start token — as if the row were alone. (A sliding
    /// window measures the same distances: the cache records where the keys now stand.)
    pub(crate) fn repeat_shifted(&self, cache: &KvCache, shifts: &[i64]) -> KvCache {
        let mut out = cache.repeat(shifts.len() as i64);
        if shifts.iter().any(|&s| s != 0) {
            self.move_keys_on(&mut out, shifts);
        }
        out
    }

    /// Rotates every cached key of row `i` by `shifts[i]` positions and records where
    /// the keys now stand: the keys of positions `p + shifts[i]`, values unchanged.
    pub(super) fn move_keys_on(&self, cache: &mut KvCache, shifts: &[i64]) {
        let b = shifts.len() as i64;
        let hd = self.config.head_dim;
        let delta = Tensor::from_slice(shifts).to_device(self.device);
        let (bases, of) = self.rope_bases();
        let tables: Vec<(Tensor, Tensor)> = bases
            .iter()
            .map(|&base| {
                let (cos, sin) = rope_angles(&delta.to_kind(Kind::Double), hd, base);
                (cos.view([b, 1, 1, hd / 2]), sin.view([b, 1, 1, hd / 2]))
            })
            .collect();
        for (layer, (k, _)) in cache.layers.iter_mut().enumerate() {
            let (c, n) = &tables[of[layer]];
            *k = self.rotate(k, c, n);
        }
        cache.shift_positions(&delta);
    }

    /// Rotates the pairs of `x: [B, H, T, d]` (interleaved, or halves in Gemma) by the
    /// angles whose cos and sin broadcast against `[B, H, T, d/2]`.
    fn rotate(&self, x: &Tensor, cos: &Tensor, sin: &Tensor) -> Tensor {
        let s = x.size();
        match self.config.arch {
            Arch::Llama => {
                let pairs = x.reshape([s[0], s[1], s[2], s[3] / 2, 2]);
                let (x0, x1) = (pairs.select(-1, 0), pairs.select(-1, 1));
                let r0 = &x0 * cos - &x1 * sin;
                let r1 = &x0 * sin + &x1 * cos;
                Tensor::stack(&[r0, r1], -1).reshape(s.as_slice())
            }
            Arch::Gemma3 => {
                let (x0, x1) = (x.narrow(-1, 0, s[3] / 2), x.narrow(-1, s[3] / 2, s[3] / 2));
                let r0 = &x0 * cos - &x1 * sin;
                let r1 = &x0 * sin + &x1 * cos;
                Tensor::cat(&[r0, r1], -1)
            }
        }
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
        KvCache::new(self.blocks.len())
    }

    fn blocks_forward(&self, x: &Tensor, mut cache: Option<&mut KvCache>) -> Tensor {
        let c = &self.config;
        let (b, t) = (x.size()[0], x.size()[1]);
        let past = cache.as_ref().map_or(0, |c| c.len);
        let hd = c.head_dim;
        let group = c.n_head / c.n_head_kv;
        let positions = Tensor::arange_start(past, past + t, (Kind::Double, self.device));
        let (bases, of) = self.rope_bases();
        let tables: Vec<(Tensor, Tensor)> = bases
            .iter()
            .map(|&base| {
                let (cos, sin) = rope_angles(&positions, hd, base);
                (cos.view([1, 1, t, hd / 2]), sin.view([1, 1, t, hd / 2]))
            })
            .collect();
        // Query i (position past + i) sees keys 0..=past + i, padding excepted, and in a
        // local layer only the last `window` of them.
        let empty = self.cache();
        let masks = cache.as_deref().unwrap_or(&empty);
        let global = masks.mask(past, t, None, self.device);
        let local = c
            .sliding
            .as_ref()
            .map(|s| masks.mask(past, t, Some(s.window), self.device));
        let mut h = x.shallow_clone();
        for (layer, blk) in self.blocks.iter().enumerate() {
            let n = rms_norm(&h, &blk.attn_norm, c.rms_eps);
            let heads = |w: &Tensor, nh: i64| self.linear(&n, w).reshape([b, t, nh, hd]);
            let (mut q, mut k) = (heads(&blk.wq, c.n_head), heads(&blk.wk, c.n_head_kv));
            if let Some(g) = &blk.gemma {
                q = rms_norm(&q, &g.q, c.rms_eps);
                k = rms_norm(&k, &g.k, c.rms_eps);
            }
            let (cos, sin) = &tables[of[layer]];
            let q = self.rotate(&q.transpose(1, 2), cos, sin);
            let mut k = self.rotate(&k.transpose(1, 2), cos, sin);
            let mut v = heads(&blk.wv, c.n_head_kv).transpose(1, 2);
            if let Some(cache) = cache.as_deref_mut() {
                (k, v) = cache.append(layer, k, v);
            }
            let k = k.repeat_interleave_self_int(group, 1, None);
            let v = v.repeat_interleave_self_int(group, 1, None);
            let mask = match &local {
                Some(local) if c.is_local(layer) => local,
                _ => &global,
            };
            let scores = (q.matmul(&k.transpose(-2, -1)) / (hd as f64).sqrt())
                .masked_fill(mask, f64::NEG_INFINITY);
            let mixed = scores
                .softmax(-1, Kind::Float)
                .matmul(&v)
                .transpose(1, 2)
                .reshape([b, t, c.q_dim()]);
            let mut attn = self.linear(&mixed, &blk.wo);
            if let Some(g) = &blk.gemma {
                attn = rms_norm(&attn, &g.post_attn, c.rms_eps);
            }
            // Out of place: `h` starts as the caller's input, a leaf that may need its grad.
            h = &h + attn;
            let n = rms_norm(&h, &blk.ffn_norm, c.rms_eps);
            let gate = self.linear(&n, &blk.gate);
            let gate = match c.arch {
                Arch::Llama => gate.silu(),
                Arch::Gemma3 => gate.gelu("tanh"),
            };
            let mut ff = self.linear(&(gate * self.linear(&n, &blk.up)), &blk.down);
            if let Some(g) = &blk.gemma {
                ff = rms_norm(&ff, &g.post_ffn, c.rms_eps);
            }
            h = &h + ff;
        }
        if let Some(cache) = cache {
            cache.advance(t);
        }
        rms_norm(&h, &self.norm, c.rms_eps)
    }

    /// Logits `[B, T, V]` at every position of input embeddings `[B, T, D]`.
    pub fn forward_embeds(&self, x: &Tensor) -> Tensor {
        self.project(&self.hidden(x))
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

    /// Small models with random weights: a llama (grouped-query, 4 query heads on 2 K/V
    /// heads), and a Gemma 3 whose sliding window (3) is shorter than the sequences.
    fn tiny_models() -> [Llama; 2] {
        tch::manual_seed(3);
        [
            Llama::random(&LlamaConfig::tiny(40), Device::Cpu),
            Llama::random(&LlamaConfig::tiny_gemma3(40, 3), Device::Cpu),
        ]
    }

    fn max_abs_diff(a: &Tensor, b: &Tensor) -> f64 {
        (a - b).abs().max().double_value(&[])
    }

    #[test]
    fn token_rms_is_that_of_the_embeddings_the_first_block_receives() {
        for lm in tiny_models() {
            let ids: Vec<u32> = (0..lm.config.vocab as u32).collect();
            let e = lm.embed(&ids);
            let want = e.square().mean(Kind::Double).sqrt().double_value(&[]);
            assert!(
                (lm.token_rms() / want - 1.0).abs() < 1e-6,
                "{:?}",
                lm.config.arch
            );
        }
    }

    #[test]
    fn the_kv_cache_gives_the_full_forwards_logits() {
        let _guard = tch::no_grad_guard();
        for lm in tiny_models() {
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
            assert!(
                d < 1e-4,
                "{:?}: cached and full logits differ by {d}",
                lm.config.arch
            );
        }
    }

    /// The local layers' window is applied: the logits of a position within the window
    /// of the start are those of a wide window, and a later one's differ.
    #[test]
    fn gemmas_sliding_window_hides_keys_it_has_passed() {
        let _guard = tch::no_grad_guard();
        let [_, narrow] = tiny_models();
        let mut config = narrow.config.clone();
        if let Some(s) = &mut config.sliding {
            s.window = 64;
        }
        let wide = Llama {
            config,
            ..narrow.shallow()
        };
        let ids = [1, 7, 3, 22, 5, 9, 13, 2];
        let (a, b) = (
            narrow.forward_embeds(&narrow.embed(&ids)),
            wide.forward_embeds(&wide.embed(&ids)),
        );
        assert!(max_abs_diff(&a.narrow(1, 0, 3), &b.narrow(1, 0, 3)) < 1e-5);
        assert!(max_abs_diff(&a.narrow(1, 3, 5), &b.narrow(1, 3, 5)) > 1e-3);
    }

    /// A cached prefix moved on by two positions, two padding positions, then the rest:
    /// the rest's hidden states are those of the whole prompt alone — with Gemma's window
    /// measured from where the moved keys stand, not from their index.
    #[test]
    fn moved_prefix_keys_keep_every_distance() {
        let _guard = tch::no_grad_guard();
        for lm in tiny_models() {
            let (prefix, rest) = ([3u32, 14, 15, 9], [2u32, 6, 11]);
            let alone = lm.hidden(&lm.embed(&[&prefix[..], &rest].concat()));
            let mut cache = lm.repeat_shifted(&lm.prefill(&lm.embed(&prefix).squeeze_dim(0)), &[2]);
            let pad =
                Tensor::from_slice(&[false, false, false, false, true, true, false, false, false])
                    .view([1, 9]);
            cache.extend_padding(&pad);
            let x = Tensor::cat(&[lm.embed(&[0, 0]), lm.embed(&rest)], 1);
            let h = lm.hidden_cached(&x, &mut cache);
            let d = max_abs_diff(&h.narrow(1, 2, 3), &alone.narrow(1, 4, 3));
            assert!(d < 1e-4, "{:?}: differ by {d}", lm.config.arch);
        }
    }

    #[test]
    fn greedy_generation_follows_the_full_forwards_argmax() {
        for lm in tiny_models() {
            let prompt = [4u32, 8, 15];
            let out = lm.generate(&prompt, 6, None);
            assert_eq!(out.len(), 6);
            let all: Vec<u32> = prompt.iter().chain(&out).copied().collect();
            let logits = tch::no_grad(|| lm.forward_embeds(&lm.embed(&all)));
            for (i, &tok) in out.iter().enumerate() {
                let at = (prompt.len() + i - 1) as i64;
                let best = logits.get(0).get(at).argmax(-1, false).int64_value(&[]);
                assert_eq!(best, i64::from(tok), "{:?} step {i}", lm.config.arch);
            }
            // Stopping at an end token: the first generated token, as eos, ends at once.
            assert!(lm.generate(&prompt, 6, Some(out[0])).is_empty());
        }
    }

    impl Llama {
        /// The same weights under another handle (tests vary the configuration).
        fn shallow(&self) -> Self {
            let blocks = self
                .blocks
                .iter()
                .map(|b| Block {
                    attn_norm: b.attn_norm.shallow_clone(),
                    wq: b.wq.shallow_clone(),
                    wk: b.wk.shallow_clone(),
                    wv: b.wv.shallow_clone(),
                    wo: b.wo.shallow_clone(),
                    ffn_norm: b.ffn_norm.shallow_clone(),
                    gate: b.gate.shallow_clone(),
                    up: b.up.shallow_clone(),
                    down: b.down.shallow_clone(),
                    gemma: b.gemma.as_ref().map(|g| GemmaNorms {
                        q: g.q.shallow_clone(),
                        k: g.k.shallow_clone(),
                        post_attn: g.post_attn.shallow_clone(),
                        post_ffn: g.post_ffn.shallow_clone(),
                    }),
                })
                .collect();
            Self {
                config: self.config.clone(),
                embed: self.embed.shallow_clone(),
                output: self.output.shallow_clone(),
                norm: self.norm.shallow_clone(),
                blocks,
                device: self.device,
                precision: self.precision,
            }
        }
    }

    /// bf16 products (`--lm-precision bf16`) round each product's inputs to 8
    /// significant bits, so the logits move by about a percent of their range and no more,
    /// and the KV cache still gives the full forward's logits, since everything between
    /// the products stays f32.
    #[test]
    fn bf16_products_stay_within_rounding_of_f32_and_keep_the_cache_exact() {
        let _guard = tch::no_grad_guard();
        for lm in tiny_models() {
            let ids = [1, 7, 3, 22, 5, 9, 13, 2];
            let f32_logits = lm.forward_embeds(&lm.embed(&ids));
            let arch = lm.config.arch;
            let bf16 = lm.with_precision(Precision::Bf16);
            assert_eq!(bf16.precision(), Precision::Bf16);
            assert_eq!(bf16.blocks[0].wq.kind(), Kind::BFloat16);
            assert_eq!(bf16.embed.kind(), Kind::Float, "prompts embed from f32");
            let full = bf16.forward_embeds(&bf16.embed(&ids));
            assert_eq!(full.kind(), Kind::Float);
            let range = f32_logits.abs().max().double_value(&[]);
            let d = max_abs_diff(&full, &f32_logits) / range;
            assert!(
                d > 0.0 && d < 0.05,
                "{arch:?}: bf16 off by {d} of the range"
            );
            let mut cache = bf16.cache();
            let mut parts = vec![bf16.hidden_cached(&bf16.embed(&ids[..3]), &mut cache)];
            for &id in &ids[3..] {
                parts.push(bf16.hidden_cached(&bf16.embed(&[id]), &mut cache));
            }
            let cached = bf16.project(&Tensor::cat(&parts, 1));
            let d = max_abs_diff(&cached, &full) / range;
            assert!(
                d < 1e-2,
                "{arch:?}: cached and full bf16 logits differ by {d}"
            );
        }
    }
}
