//! The stage-2 network: a multi-position timeline encoder and an event-query decoder.
//!
//! Every observed position's stage-1 tokens of a window are embedded as token + body
//! position + time (chunk index), concatenated into one timeline (`P·N` entries) and
//! encoded with self-attention; masked chunks and absent positions are key padding, so any
//! subset of the 15 positions may be present. `Q` learned queries then attend to each
//! other and to the timeline; after every decoder layer the same heads read each query:
//! a confidence logit, a centre and duration in `[0, 1]` of the window (sigmoids, so
//! boundaries are continuous), and a unit identity embedding. The heads of every layer are
//! returned: the last is the prediction, the others train as DETR's auxiliary losses.
//!
//! With `refine` (the default) the queries are anchored: each has a learned reference
//! span that sets where it attends (sine positional embeddings on attention queries and
//! keys) and that every layer's own head corrects in logit space, the next layer starting
//! from the corrected span (Deformable DETR's iterative box refinement, DAB-DETR's
//! anchors). Without it, one span head reads free queries, as in DETR.

use crate::nn::attention::{DecoderLayer, EncoderLayer, Positions, Width};
use tch::nn::{self, Module};
use tch::{Kind, Tensor};

/// The network's sizes.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SegmenterConfig {
    /// Stage-1 codebook size `K` (token ids `0..K`; `K` is the masked-chunk id).
    pub codebook: i64,
    /// Body positions the position embedding knows (15).
    pub positions: i64,
    /// Chunks per window per position (`T_ctx / chunk`, 10 for 20 s of 2 s chunks).
    pub chunks: i64,
    /// Transformer width.
    pub width: Width,
    /// Encoder layers.
    pub encoder_layers: usize,
    /// Decoder layers.
    pub decoder_layers: usize,
    /// Event queries `Q`.
    pub queries: i64,
    /// Identity embedding size.
    pub identity_dim: i64,
    /// Outputs of the auxiliary class head (the taxonomy classes of the training
    /// intervals and one for intervals without a class); 0: no class head.
    #[serde(default)]
    pub classes: i64,
    /// The dense auxiliary head: every chunk of the encoded timeline (pooled over
    /// positions) predicts background or its interval's class, `classes + 1` outputs.
    #[serde(default)]
    pub dense: bool,
    /// Anchored queries with iterative refinement (Deformable DETR's box refinement,
    /// DAB-DETR's anchors, in one dimension): every query owns a learned reference
    /// `(c, d)`, attends from its sine embedding (keys carry the sine embedding of their
    /// chunk's time), and each decoder layer predicts a correction of the reference in
    /// logit space; false: DETR's free queries and one span head.
    #[serde(default)]
    pub refine: bool,
}

/// One batch of windows.
#[derive(Debug)]
pub struct Batch {
    /// `[B, P, N]` token ids, the masked-chunk id `K` where a chunk had a sensor gap.
    pub tokens: Tensor,
    /// `[B, P]` body-position index of each slot.
    pub body: Tensor,
    /// `[B, P, N]` true where the entry is no evidence (masked chunk or absent position).
    pub padding: Tensor,
}

/// What the heads read from the queries after one decoder layer.
#[derive(Debug)]
pub struct Heads {
    /// `[B, Q]` confidence logits (`p̂ = σ(logit)`).
    pub logit: Tensor,
    /// `[B, Q]` centre in `[0, 1]` of the window.
    pub center: Tensor,
    /// `[B, Q]` duration in `[0, 1]` of the window.
    pub duration: Tensor,
    /// `[B, Q, E]` unit identity embeddings.
    pub identity: Tensor,
    /// `[B, Q, C]` class logits, where the network has a class head.
    pub class: Option<Tensor>,
}

impl Heads {
    /// `[B, Q]` start and end as output, `ŝ = max(0, ĉ − d̂/2)`, `ê = min(1, ĉ + d̂/2)`.
    pub fn bounds(&self) -> (Tensor, Tensor) {
        let (s, e) = self.unclamped_bounds();
        (s.clamp_min(0.0), e.clamp_max(1.0))
    }

    /// `[B, Q]` `ĉ ∓ d̂/2` before the clamp to the window: what the boundary losses
    /// train, since a clamped boundary passes no gradient — a proposal reaching past the
    /// window's start while its target starts inside would never be pulled back.
    pub fn unclamped_bounds(&self) -> (Tensor, Tensor) {
        let half = &self.duration * 0.5;
        (&self.center - &half, &self.center + &half)
    }
}

/// The stage-2 network.
#[derive(Debug)]
pub struct Segmenter {
    cfg: SegmenterConfig,
    token: nn::Embedding,
    body: nn::Embedding,
    time: nn::Embedding,
    encoder: Vec<EncoderLayer>,
    queries: Tensor,
    decoder: Vec<DecoderLayer>,
    norm: nn::LayerNorm,
    confidence: nn::Linear,
    span: nn::Sequential,
    identity: nn::Linear,
    class: Option<nn::Linear>,
    dense: Option<nn::Linear>,
    anchors: Option<Anchors>,
}

/// The reference points of anchored queries and what reads them.
#[derive(Debug)]
struct Anchors {
    /// `[Q, 2]` each query's initial centre and duration, in logit space.
    reference: Tensor,
    /// Sine embedding of a reference `(c, d)` → the query's positional embedding.
    position: nn::Sequential,
    /// One correction head per decoder layer, `d → 2` logit offsets.
    refine: Vec<nn::Sequential>,
}

impl Segmenter {
    /// A freshly initialised network under `p`.
    #[must_use]
    pub fn new(p: &nn::Path<'_>, cfg: SegmenterConfig) -> Self {
        let d = cfg.width.d_model;
        let emb =
            |name: &str, n: i64| nn::embedding(p / name, n, d, nn::EmbeddingConfig::default());
        let lin = nn::LinearConfig::default();
        Self {
            cfg,
            token: emb("token", cfg.codebook + 1),
            body: emb("body", cfg.positions),
            time: emb("time", cfg.chunks),
            encoder: (0..cfg.encoder_layers)
                .map(|l| EncoderLayer::new(&(p / "encoder" / l), cfg.width))
                .collect(),
            queries: p.randn("queries", &[cfg.queries, d], 0.0, 1.0),
            decoder: (0..cfg.decoder_layers)
                .map(|l| DecoderLayer::new(&(p / "decoder" / l), cfg.width))
                .collect(),
            norm: nn::layer_norm(p / "norm", vec![d], nn::LayerNormConfig::default()),
            confidence: nn::linear(p / "confidence", d, 1, lin),
            span: nn::seq()
                .add(nn::linear(p / "span" / 0, d, d, lin))
                .add_fn(Tensor::relu)
                .add(nn::linear(p / "span" / 1, d, 2, lin)),
            identity: nn::linear(p / "identity", d, cfg.identity_dim, lin),
            class: (cfg.classes > 0).then(|| nn::linear(p / "class", d, cfg.classes, lin)),
            dense: (cfg.dense && cfg.classes > 0)
                .then(|| nn::linear(p / "dense", d, cfg.classes + 1, lin)),
            anchors: cfg.refine.then(|| Anchors::new(&(p / "anchors"), &cfg)),
        }
    }

    /// Its sizes.
    #[must_use]
    pub const fn config(&self) -> &SegmenterConfig {
        &self.cfg
    }

    /// The heads after every decoder layer (the last is the prediction).
    #[must_use]
    pub fn forward(&self, batch: &Batch, train: bool) -> Vec<Heads> {
        self.forward_dense(batch, train).0
    }

    /// [`forward`](Self::forward), and the dense head's `[B, N, classes + 1]` logits per
    /// chunk where the network has one (chunks without any token get zero features).
    #[must_use]
    pub fn forward_dense(&self, batch: &Batch, train: bool) -> (Vec<Heads>, Option<Tensor>) {
        let size = batch.tokens.size();
        let (b, p, n) = (size[0], size[1], size[2]);
        let d = self.cfg.width.d_model;
        let padding = batch.padding.view([b, p * n]);
        let memory = self.encode(batch, train);
        let mut q = self
            .queries
            .unsqueeze(0)
            .expand([b, self.cfg.queries, d], true);
        let mut out = Vec::with_capacity(self.decoder.len());
        match &self.anchors {
            None => {
                for layer in &self.decoder {
                    q = layer.forward(&q, &memory, Some(&padding), train);
                    let h = q.apply(&self.norm);
                    let span = self.span.forward(&h).sigmoid();
                    out.push(self.heads(&h, &span));
                }
            }
            Some(anchors) => {
                let memory_pos = sine(&chunk_centres(n, batch.tokens.device()), d)
                    .view([1, 1, n, d])
                    .expand([1, p, n, d], true)
                    .reshape([1, p * n, d]);
                let mut reference = anchors
                    .reference
                    .unsqueeze(0)
                    .expand([b, self.cfg.queries, 2], true);
                for (layer, refine) in self.decoder.iter().zip(&anchors.refine) {
                    let pos = anchors.positions(&reference.sigmoid(), &memory_pos, d);
                    q = layer.forward_with(&q, &memory, Some(&padding), Some(&pos), train);
                    let h = q.apply(&self.norm);
                    let logits = &reference + refine.forward(&h);
                    out.push(self.heads(&h, &logits.sigmoid()));
                    // Each layer corrects the previous one's span; the gradient of a
                    // layer's span stops at its reference (Deformable DETR).
                    reference = logits.detach();
                }
            }
        }
        let dense = self.dense.as_ref().map(|head| {
            let keep = batch
                .padding
                .logical_not()
                .to_kind(Kind::Float)
                .unsqueeze(-1);
            let per_chunk =
                (memory.view([b, p, n, d]) * &keep).sum_dim_intlist(1, false, Kind::Float)
                    / keep.sum_dim_intlist(1, false, Kind::Float).clamp_min(1.0);
            per_chunk.apply(head)
        });
        (out, dense)
    }

    /// The encoded timeline `[B, P·N, d]` of a batch (entry `p·N + k` is slot `p`'s chunk
    /// `k`; padded entries are computed but attend to nothing and are attended by
    /// nothing). Stage 3 reads it when trained jointly: the Q-Former's input is what
    /// this encoder makes of an event's tokens, so the caption loss trains it too.
    /// `N` may be fewer than the window's chunks (an event's), never more.
    pub fn encode(&self, batch: &Batch, train: bool) -> Tensor {
        let size = batch.tokens.size();
        let (b, p, n) = (size[0], size[1], size[2]);
        let d = self.cfg.width.d_model;
        let time = Tensor::arange(n, (Kind::Int64, batch.tokens.device()));
        let x = batch.tokens.apply(&self.token)
            + batch.body.apply(&self.body).unsqueeze(2)
            + time.apply(&self.time).view([1, 1, n, d]);
        let padding = batch.padding.view([b, p * n]);
        let mut memory = x.view([b, p * n, d]).dropout(self.cfg.width.dropout, train);
        for layer in &self.encoder {
            memory = layer.forward(&memory, Some(&padding), train);
        }
        memory
    }

    /// The heads of normalized query features `h`, `span` `[B, Q, 2]` the centre and
    /// duration already read.
    fn heads(&self, h: &Tensor, span: &Tensor) -> Heads {
        let identity = h.apply(&self.identity);
        let norm = identity
            .pow_tensor_scalar(2)
            .sum_dim_intlist(-1, true, Kind::Float)
            .sqrt()
            .clamp_min(1e-6);
        Heads {
            logit: h.apply(&self.confidence).squeeze_dim(-1),
            center: span.select(-1, 0),
            duration: span.select(-1, 1),
            identity: identity / norm,
            class: self.class.as_ref().map(|c| h.apply(c)),
        }
    }
}

impl Anchors {
    fn new(p: &nn::Path<'_>, cfg: &SegmenterConfig) -> Self {
        let d = cfg.width.d_model;
        let lin = nn::LinearConfig::default();
        // Centres spread evenly over the window, durations cycling through 2, 4 and 8 s
        // of a 20 s window (the intervals' median is 2.4 s): every query starts somewhere
        // else, as DAB-DETR's uniformly spread anchors do.
        let q = cfg.queries;
        let mut init = Vec::with_capacity(2 * q as usize);
        for i in 0..q {
            let centre = (i as f64 + 0.5) / q as f64;
            let duration = [0.1, 0.2, 0.4][i as usize % 3];
            init.extend([logit(centre), logit(duration)]);
        }
        let reference = p.var_copy(
            "reference",
            &Tensor::from_slice(&init).view([q, 2]).to_kind(Kind::Float),
        );
        let position = nn::seq()
            .add(nn::linear(p / "position" / 0, d, d, lin))
            .add_fn(Tensor::relu)
            .add(nn::linear(p / "position" / 1, d, d, lin));
        let refine = (0..cfg.decoder_layers)
            .map(|l| {
                let p = p / "refine" / l;
                // The last layer starts at zero, so the first predictions are the anchors
                // (Deformable DETR's initialisation of its box-refinement heads).
                let zero = nn::LinearConfig {
                    ws_init: nn::Init::Const(0.0),
                    bs_init: Some(nn::Init::Const(0.0)),
                    bias: true,
                };
                nn::seq()
                    .add(nn::linear(&p / 0, d, d, lin))
                    .add_fn(Tensor::relu)
                    .add(nn::linear(&p / 1, d, 2, zero))
            })
            .collect();
        Self {
            reference,
            position,
            refine,
        }
    }

    /// The attention positions of queries at `span` `[B, Q, 2]` (centre, duration in
    /// `[0, 1]`): self-attention from the embedding of both, cross-attention from the
    /// centre's sine embedding, which meets the keys' (`memory`) in the same space, so a
    /// query's dot product with a chunk peaks where its centre is (Conditional DETR).
    fn positions(&self, span: &Tensor, memory: &Tensor, d: i64) -> Positions {
        let half = d / 2;
        let both = Tensor::cat(
            &[
                sine(&span.select(-1, 0), half),
                sine(&span.select(-1, 1), half),
            ],
            -1,
        );
        Positions {
            query: self.position.forward(&both),
            cross: sine(&span.select(-1, 0), d),
            memory: memory.shallow_clone(),
        }
    }
}

/// `[N]` the centre of every chunk of a window, in `[0, 1]`.
fn chunk_centres(n: i64, device: tch::Device) -> Tensor {
    (Tensor::arange(n, (Kind::Float, device)) + 0.5) / n as f64
}

/// The sine embedding of positions `x` in `[0, 1]` (any shape) into `dim` features (even):
/// `sin` and `cos` of `2π·x / 10000^(2i/dim)`, the transformer's and DETR's.
fn sine(x: &Tensor, dim: i64) -> Tensor {
    let half = dim / 2;
    let i = Tensor::arange(half, (Kind::Float, x.device()));
    let freq = (i * (-2.0 * 10_000f64.ln() / dim as f64)).exp();
    let phase = (x * (2.0 * std::f64::consts::PI)).unsqueeze(-1) * freq;
    Tensor::cat(&[phase.sin(), phase.cos()], -1)
}

fn logit(p: f64) -> f64 {
    (p / (1.0 - p)).ln()
}
