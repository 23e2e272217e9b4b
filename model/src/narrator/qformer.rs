//! The Q-Former: an event's sensor tokens `Z_k` → semantic tokens `Z'_k` in the frozen
//! LM's embedding space.
//!
//! Every input token is embedded as token + body position + time (its chunk's place in
//! the event), as stage 2's timeline encoder embeds it, so each semantic token knows
//! which sensor and when it came from (the paper's "each input token retains the
//! temporal and sensor-position information"; Video-LLaMA's learned position embedding
//! per frame token). Then, by [`QFormerForm`]:
//! - `Preserve`: self-attention layers over the `n·p` tokens (masked chunks are key
//!   padding and produce no output): one semantic token per observed sensor token;
//! - `Queries`: `M` learned queries with self-attention among them and cross-attention to
//!   the tokens in every layer (BLIP-2's bridge, Video-LLaMA's 2-layer video Q-Former):
//!   `M` semantic tokens however many positions are observed;
//! - `Mean` and `Attention`, the weaker bridges of the paper's ablation (Tables 4–5's
//!   "Spectral + mean pooling" and "Spectral + attention"): one semantic token per
//!   observed position, its chunks pooled by their mean, or by one learned query's
//!   multi-head attention over them (Set Transformer's pooling by attention with one
//!   seed). Neither mixes positions nor stacks layers, so the ladder mean → attention →
//!   Q-Former adds first a learned weighting in time, then depth and attention across
//!   positions, at a prefix of about the same length (`p` ≤ 15 against 16 queries).
//!
//! A final LayerNorm and one linear layer map the Q-Former's width to the LM's (BLIP-2's
//! `language_projection`).
//!
//! Trained jointly with stage 2 ([`Input::Memory`]), the Q-Former does not embed the
//! tokens itself: it reads stage 2's timeline encoder's output for the event's tokens
//! (which already carries token, body position and time), through one linear layer to
//! its width, so the caption loss reaches the encoder the segmenter shares.

use super::config::{NarratorConfig, QFormerForm};
use crate::nn::attention::{Attention, DecoderLayer, EncoderLayer};
use crate::segmenter::model::Batch;
use tch::nn::{self, Module};
use tch::{Kind, Tensor};

/// What the Q-Former puts before the LM's header.
#[derive(Debug)]
pub struct Prefix {
    /// `[B, L, D_lm]` semantic tokens.
    pub embeds: Tensor,
    /// `[B, L]` true where a row is a semantic token of its event (false: a masked
    /// input's place in the `Preserve` form, which the prompt leaves out).
    pub keep: Tensor,
    /// `[B, L, d]` the same tokens at the Q-Former's width, before the bridge (what the
    /// alignment objective of [`super::align`] reads, as BLIP-2's contrastive loss reads
    /// the query outputs and not the LM projection).
    pub hidden: Tensor,
}

/// What the Q-Former reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Input {
    /// Stage-1 tokens of a codebook of `codebook` (the masked id is `codebook`), from
    /// `positions` body positions: embedded here.
    Tokens {
        /// Codebook size.
        codebook: i64,
        /// Body positions the position embedding knows.
        positions: i64,
    },
    /// Stage 2's encoded timeline of the event's tokens, `width` features an entry.
    Memory {
        /// The segmenter's width.
        width: i64,
    },
}

/// How input entries become the Q-Former's width.
#[derive(Debug)]
enum Embed {
    Tokens {
        token: nn::Embedding,
        body: nn::Embedding,
        time: nn::Embedding,
    },
    Memory(nn::Linear),
}

/// What runs between the embedded entries and the bridge, by [`QFormerForm`].
#[derive(Debug)]
enum Body {
    Preserve(Vec<EncoderLayer>),
    Queries {
        queries: Tensor,
        layers: Vec<DecoderLayer>,
    },
    Mean,
    Attention {
        query: Tensor,
        attention: Attention,
    },
}

/// The network.
#[derive(Debug)]
pub struct QFormer {
    embed: Embed,
    body: Body,
    norm: nn::LayerNorm,
    bridge: nn::Linear,
    dropout: f64,
}

impl QFormer {
    /// A freshly initialised Q-Former under `p` reading `input`, for an LM of width
    /// `lm_width`.
    #[must_use]
    pub fn new(p: &nn::Path<'_>, cfg: &NarratorConfig, input: Input, lm_width: i64) -> Self {
        let d = cfg.width.d_model;
        let emb =
            |name: &str, n: i64| nn::embedding(p / name, n, d, nn::EmbeddingConfig::default());
        let embed = match input {
            Input::Tokens {
                codebook,
                positions,
            } => Embed::Tokens {
                token: emb("token", codebook + 1),
                body: emb("body", positions),
                time: emb("time", cfg.max_chunks.max(1) as i64),
            },
            Input::Memory { width } => Embed::Memory(nn::linear(
                p / "input",
                width,
                d,
                nn::LinearConfig::default(),
            )),
        };
        let body = match cfg.form {
            QFormerForm::Preserve => Body::Preserve(
                (0..cfg.layers)
                    .map(|l| EncoderLayer::new(&(p / "encoder" / l), cfg.width))
                    .collect(),
            ),
            QFormerForm::Queries => {
                let layers = (0..cfg.layers)
                    .map(|l| DecoderLayer::new(&(p / "decoder" / l), cfg.width))
                    .collect();
                Body::Queries {
                    queries: p.randn("queries", &[cfg.queries as i64, d], 0.0, 1.0),
                    layers,
                }
            }
            QFormerForm::Mean => Body::Mean,
            QFormerForm::Attention => Body::Attention {
                query: p.randn("pool_query", &[d], 0.0, 1.0),
                attention: Attention::new(&(p / "pool"), cfg.width),
            },
        };
        Self {
            embed,
            body,
            norm: nn::layer_norm(p / "norm", vec![d], nn::LayerNormConfig::default()),
            bridge: nn::linear(p / "bridge", d, lm_width, nn::LinearConfig::default()),
            dropout: cfg.width.dropout,
        }
    }

    /// Scales the bridge's weights and bias so that, over a unit-variance input (the
    /// LayerNorm's output at initialisation), the semantic tokens have a root mean square
    /// of `rms` a dimension ([`super::config::BridgeInit::TokenRms`]). Used on fresh
    /// weights; it draws nothing from the generator, so every other weight stays as the
    /// seed made it.
    pub fn scale_bridge(&mut self, rms: f64) {
        let _guard = tch::no_grad_guard();
        let w = &self.bridge.ws;
        let fan_in = w.size()[1] as f64;
        let now = w.square().mean(Kind::Double).sqrt().double_value(&[]) * fan_in.sqrt();
        let factor = rms / now;
        let _ = self.bridge.ws.g_mul_scalar_(factor);
        if let Some(b) = self.bridge.bs.as_mut() {
            let _ = b.g_mul_scalar_(factor);
        }
    }

    /// The semantic tokens of a batch of events' tokens (the [`Input::Tokens`] form).
    ///
    /// # Panics
    /// On a Q-Former of the [`Input::Memory`] form.
    #[must_use]
    pub fn forward(&self, batch: &Batch, train: bool) -> Prefix {
        let Embed::Tokens { token, body, time } = &self.embed else {
            panic!("a Q-Former trained on stage 2's memory reads it, not tokens");
        };
        let n = batch.tokens.size()[2];
        let device = batch.tokens.device();
        let t = Tensor::arange(n, (Kind::Int64, device)).apply(time);
        let x =
            batch.tokens.apply(token) + batch.body.apply(body).unsqueeze(2) + t.view([1, 1, n, -1]);
        self.attend(&x, &batch.padding, train)
    }

    /// The semantic tokens of stage 2's encoded timeline `[B, P·N, width]` of a batch of
    /// events, `padding` `[B, P, N]` (the [`Input::Memory`] form: the timeline's entries
    /// are position-major, `N` chunks of each of `P` positions).
    ///
    /// # Panics
    /// On a Q-Former of the [`Input::Tokens`] form.
    #[must_use]
    pub fn forward_memory(&self, memory: &Tensor, padding: &Tensor, train: bool) -> Prefix {
        let Embed::Memory(input) = &self.embed else {
            panic!("a Q-Former of its own token embeddings reads tokens, not stage 2's memory");
        };
        let x = memory.apply(input);
        let (s, d) = (padding.size(), x.size()[2]);
        self.attend(&x.view([s[0], s[1], s[2], d]), padding, train)
    }

    /// The body over entries `x` `[B, P, N, d]` (`N` chunks of `P` positions), `padding`
    /// `[B, P, N]`.
    fn attend(&self, x: &Tensor, padding: &Tensor, train: bool) -> Prefix {
        let size = x.size();
        let (b, p, n, d) = (size[0], size[1], size[2], size[3]);
        let device = x.device();
        let x = x.dropout(self.dropout, train);
        // A position with no observed chunk gives no semantic token in the pooling forms.
        let observed = || padding.logical_not().any_dim(2, false);
        let (h, keep) = match &self.body {
            Body::Queries { queries, layers } => {
                let m = queries.size()[0];
                let flat = x.view([b, p * n, d]);
                let pad = padding.view([b, p * n]);
                let mut q = queries.unsqueeze(0).expand([b, m, d], true);
                for layer in layers {
                    q = layer.forward(&q, &flat, Some(&pad), train);
                }
                (q, Tensor::ones([b, m], (Kind::Bool, device)))
            }
            Body::Preserve(layers) => {
                let pad = padding.view([b, p * n]);
                let mut h = x.view([b, p * n, d]);
                for layer in layers {
                    h = layer.forward(&h, Some(&pad), train);
                }
                (h, pad.logical_not())
            }
            Body::Mean => {
                let w = padding.logical_not().to_kind(x.kind()).unsqueeze(-1);
                let sum = (&x * &w).sum_dim_intlist(2, false, x.kind());
                let count = w.sum_dim_intlist(2, false, x.kind()).clamp_min(1.0);
                (sum / count, observed())
            }
            Body::Attention { query, attention } => {
                let q = query.view([1, 1, d]).expand([b * p, 1, d], true);
                let pooled =
                    attention.forward(&q, &x.view([b * p, n, d]), Some(&padding.view([b * p, n])));
                (pooled.view([b, p, d]), observed())
            }
        };
        let hidden = h.apply(&self.norm);
        Prefix {
            embeds: self.bridge.forward(&hidden),
            keep,
            hidden,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::attention::Width;
    use tch::Device;

    fn qformer(form: QFormerForm, vs: &nn::VarStore) -> QFormer {
        let cfg = NarratorConfig {
            form,
            queries: 3,
            layers: 1,
            max_chunks: 3,
            width: Width {
                d_model: 8,
                heads: 2,
                ffn: 16,
                dropout: 0.0,
            },
            ..NarratorConfig::default()
        };
        QFormer::new(&vs.root(), &cfg, Input::Memory { width: 8 }, 5)
    }

    /// `[1, 2, 3, 8]` entries: position 0 has chunks 0 and 1 observed, position 1 none.
    fn entries() -> (Tensor, Tensor) {
        let x = Tensor::randn([1, 2, 3, 8], (Kind::Float, Device::Cpu));
        let padding = Tensor::from_slice(&[false, false, true, true, true, true]).view([1, 2, 3]);
        (x, padding)
    }

    #[test]
    fn mean_pooling_averages_each_positions_observed_chunks() {
        tch::manual_seed(3);
        let vs = nn::VarStore::new(Device::Cpu);
        let q = qformer(QFormerForm::Mean, &vs);
        let (x, padding) = entries();
        let out = q.forward_memory(&x.view([1, 6, 8]), &padding, false);
        assert_eq!(out.embeds.size(), [1, 2, 5]);
        assert_eq!(
            Vec::<bool>::try_from(out.keep.view([-1])).unwrap(),
            [true, false]
        );
        let mean = (x.get(0).get(0).get(0) + x.get(0).get(0).get(1)) / 2.0;
        let input = match &q.embed {
            Embed::Memory(l) => l,
            Embed::Tokens { .. } => unreachable!(),
        };
        // The input projection is affine, so the mean commutes with it.
        let want = q.bridge.forward(&mean.apply(input).apply(&q.norm));
        let got = out.embeds.get(0).get(0);
        assert!(
            got.allclose(&want, 1e-5, 1e-6, false),
            "{got:?} vs {want:?}"
        );
    }

    /// The pooling bridges give each position its own token: another position's chunks
    /// change nothing in it; the Q-Former's queries read every position.
    #[test]
    fn only_the_q_former_mixes_positions() {
        for form in QFormerForm::ALL {
            tch::manual_seed(4);
            let vs = nn::VarStore::new(Device::Cpu);
            let q = qformer(form, &vs);
            let (x, _) = entries();
            let padding = Tensor::zeros([1, 2, 3], (Kind::Bool, Device::Cpu));
            let first = |x: &Tensor| {
                q.forward_memory(&x.view([1, 6, 8]), &padding, false)
                    .embeds
                    .get(0)
                    .get(0)
            };
            let changed = x.copy();
            let _ = changed.get(0).get(1).fill_(3.0);
            let same = first(&x).allclose(&first(&changed), 1e-6, 1e-6, false);
            let pooled = matches!(form, QFormerForm::Mean | QFormerForm::Attention);
            assert_eq!(same, pooled, "{form}");
        }
    }

    /// `scale_bridge` puts the fresh semantic tokens at the asked root mean square and
    /// leaves every other weight as the seed made it.
    #[test]
    fn the_bridge_scales_the_semantic_tokens_to_the_asked_rms() {
        tch::manual_seed(5);
        let vs = nn::VarStore::new(Device::Cpu);
        let cfg = NarratorConfig {
            width: Width {
                d_model: 64,
                heads: 4,
                ffn: 64,
                dropout: 0.0,
            },
            layers: 1,
            ..NarratorConfig::default()
        };
        let mut q = QFormer::new(&vs.root(), &cfg, Input::Memory { width: 64 }, 96);
        let x = Tensor::randn([4, 30, 64], (Kind::Float, Device::Cpu));
        let padding = Tensor::zeros([4, 3, 10], (Kind::Bool, Device::Cpu));
        let rms = |q: &QFormer| {
            let e = q.forward_memory(&x, &padding, false).embeds;
            e.square().mean(Kind::Double).sqrt().double_value(&[])
        };
        let before = rms(&q);
        let others: Vec<(String, Tensor)> = vs
            .variables()
            .into_iter()
            .filter(|(name, _)| !name.starts_with("bridge"))
            .map(|(name, t)| (name, t.copy()))
            .collect();
        q.scale_bridge(0.136);
        let after = rms(&q);
        assert!(before > 1.0, "tch's default bridge starts at {before}");
        assert!((after / 0.136 - 1.0).abs() < 0.1, "scaled to {after}");
        for (name, t) in others {
            assert!(t.equal(&vs.variables()[&name]), "{name} changed");
        }
    }
}
