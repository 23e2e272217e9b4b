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
//!   `M` semantic tokens however many positions are observed.
//!
//! A final LayerNorm and one linear layer map the Q-Former's width to the LM's (BLIP-2's
//! `language_projection`).
//!
//! Trained jointly with stage 2 ([`Input::Memory`]), the Q-Former does not embed the
//! tokens itself: it reads stage 2's timeline encoder's output for the event's tokens
//! (which already carries token, body position and time), through one linear layer to
//! its width, so the caption loss reaches the encoder the segmenter shares.

use super::config::{NarratorConfig, QFormerForm};
use crate::nn::attention::{DecoderLayer, EncoderLayer};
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

/// The network.
#[derive(Debug)]
pub struct QFormer {
    embed: Embed,
    encoder: Vec<EncoderLayer>,
    decoder: Vec<DecoderLayer>,
    queries: Option<Tensor>,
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
        let (encoder, decoder, queries) = match cfg.form {
            QFormerForm::Preserve => (
                (0..cfg.layers)
                    .map(|l| EncoderLayer::new(&(p / "encoder" / l), cfg.width))
                    .collect(),
                Vec::new(),
                None,
            ),
            QFormerForm::Queries => (
                Vec::new(),
                (0..cfg.layers)
                    .map(|l| DecoderLayer::new(&(p / "decoder" / l), cfg.width))
                    .collect(),
                Some(p.randn("queries", &[cfg.queries as i64, d], 0.0, 1.0)),
            ),
        };
        Self {
            embed,
            encoder,
            decoder,
            queries,
            norm: nn::layer_norm(p / "norm", vec![d], nn::LayerNormConfig::default()),
            bridge: nn::linear(p / "bridge", d, lm_width, nn::LinearConfig::default()),
            dropout: cfg.width.dropout,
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
        let size = batch.tokens.size();
        let (b, p, n) = (size[0], size[1], size[2]);
        let device = batch.tokens.device();
        let t = Tensor::arange(n, (Kind::Int64, device)).apply(time);
        let x =
            batch.tokens.apply(token) + batch.body.apply(body).unsqueeze(2) + t.view([1, 1, n, -1]);
        let d = x.size()[3];
        self.attend(
            &x.view([b, p * n, d]),
            &batch.padding.view([b, p * n]),
            train,
        )
    }

    /// The semantic tokens of stage 2's encoded timeline `[B, L, width]` of a batch of
    /// events, `padding` `[B, L]` (the [`Input::Memory`] form).
    ///
    /// # Panics
    /// On a Q-Former of the [`Input::Tokens`] form.
    #[must_use]
    pub fn forward_memory(&self, memory: &Tensor, padding: &Tensor, train: bool) -> Prefix {
        let Embed::Memory(input) = &self.embed else {
            panic!("a Q-Former of its own token embeddings reads tokens, not stage 2's memory");
        };
        self.attend(&memory.apply(input), padding, train)
    }

    /// The layers over entries `x` `[B, L, d]`, `padding` `[B, L]`.
    fn attend(&self, x: &Tensor, padding: &Tensor, train: bool) -> Prefix {
        let size = x.size();
        let (b, d) = (size[0], size[2]);
        let device = x.device();
        let x = x.dropout(self.dropout, train);
        let (h, keep) = if let Some(queries) = &self.queries {
            let m = queries.size()[0];
            let mut q = queries.unsqueeze(0).expand([b, m, d], true);
            for layer in &self.decoder {
                q = layer.forward(&q, &x, Some(padding), train);
            }
            (q, Tensor::ones([b, m], (Kind::Bool, device)))
        } else {
            let mut h = x;
            for layer in &self.encoder {
                h = layer.forward(&h, Some(padding), train);
            }
            (h, padding.logical_not())
        };
        Prefix {
            embeds: self.bridge.forward(&h.apply(&self.norm)),
            keep,
        }
    }
}
