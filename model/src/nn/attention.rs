//! Trainable transformer blocks: multi-head attention with key padding, and the pre-norm
//! encoder and decoder layers built from it — the stage-2 timeline encoder and event
//! decoder, and the stage-3 Q-Former, are stacks of these.
//!
//! Pre-norm (LayerNorm before each sub-layer, residual around it), as in PDVC's deformable
//! transformer and most recent DETR variants: it trains stably without warm-up at the
//! paper's Adam 1e-3. Attention is libtorch's fused `scaled_dot_product_attention`; a
//! boolean mask there marks the keys that *take part*. A query whose keys are all padding
//! (a window with every chunk masked) would divide by zero: such rows attend to every key
//! instead, and the caller ignores their output (nothing in them is evidence).

use tch::Tensor;
use tch::nn;

/// Sizes of a transformer stack.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Width {
    /// Model width `d`.
    pub d_model: i64,
    /// Attention heads (`d` must divide by it).
    pub heads: i64,
    /// Feed-forward width.
    pub ffn: i64,
    /// Dropout on attention outputs and the feed-forward, training only.
    pub dropout: f64,
}

/// Multi-head attention.
#[derive(Debug)]
pub struct Attention {
    q: nn::Linear,
    k: nn::Linear,
    v: nn::Linear,
    out: nn::Linear,
    heads: i64,
}

impl Attention {
    /// Its four projections under `p`.
    #[must_use]
    pub fn new(p: &nn::Path<'_>, w: Width) -> Self {
        let lin =
            |name: &str| nn::linear(p / name, w.d_model, w.d_model, nn::LinearConfig::default());
        Self {
            q: lin("q"),
            k: lin("k"),
            v: lin("v"),
            out: lin("out"),
            heads: w.heads,
        }
    }

    /// `queries` `[B, Lq, d]` attending to `keys` `[B, Lk, d]`; `padding` `[B, Lk]` (true:
    /// not a key) leaves keys out.
    pub fn forward(&self, queries: &Tensor, keys: &Tensor, padding: Option<&Tensor>) -> Tensor {
        self.forward_kv(queries, keys, keys, padding)
    }

    /// [`forward`](Self::forward) with values apart from keys (`[B, Lk, d]` both): where
    /// a positional embedding is added to queries and keys but must not travel in the
    /// values (DETR's positional queries and keys).
    pub fn forward_kv(
        &self,
        queries: &Tensor,
        keys: &Tensor,
        values: &Tensor,
        padding: Option<&Tensor>,
    ) -> Tensor {
        let size = queries.size();
        let (b, lq, d) = (size[0], size[1], size[2]);
        let lk = keys.size()[1];
        let split = |x: Tensor, l: i64| x.view([b, l, self.heads, d / self.heads]).transpose(1, 2);
        let q = split(queries.apply(&self.q), lq);
        let k = split(keys.apply(&self.k), lk);
        let v = split(values.apply(&self.v), lk);
        let mask = padding.map(|pad| {
            let take = pad.logical_not();
            // Rows with no key at all attend to every key rather than to none.
            let none = take.any_dim(-1, true).logical_not();
            take.logical_or(&none).view([b, 1, 1, lk])
        });
        Tensor::scaled_dot_product_attention(&q, &k, &v, mask, 0.0, false, None, false)
            .transpose(1, 2)
            .contiguous()
            .view([b, lq, d])
            .apply(&self.out)
    }
}

/// The two-layer feed-forward of a transformer layer (GELU).
#[derive(Debug)]
struct FeedForward {
    up: nn::Linear,
    down: nn::Linear,
}

impl FeedForward {
    fn new(p: &nn::Path<'_>, w: Width) -> Self {
        Self {
            up: nn::linear(p / "up", w.d_model, w.ffn, nn::LinearConfig::default()),
            down: nn::linear(p / "down", w.ffn, w.d_model, nn::LinearConfig::default()),
        }
    }

    fn forward(&self, x: &Tensor, dropout: f64, train: bool) -> Tensor {
        x.apply(&self.up)
            .gelu("none")
            .dropout(dropout, train)
            .apply(&self.down)
    }
}

fn norm(p: &nn::Path<'_>, name: &str, d: i64) -> nn::LayerNorm {
    nn::layer_norm(p / name, vec![d], nn::LayerNormConfig::default())
}

/// Self-attention and feed-forward over a sequence.
#[derive(Debug)]
pub struct EncoderLayer {
    norm1: nn::LayerNorm,
    attn: Attention,
    norm2: nn::LayerNorm,
    ffn: FeedForward,
    dropout: f64,
}

impl EncoderLayer {
    /// A layer under `p`.
    #[must_use]
    pub fn new(p: &nn::Path<'_>, w: Width) -> Self {
        Self {
            norm1: norm(p, "norm1", w.d_model),
            attn: Attention::new(&(p / "attn"), w),
            norm2: norm(p, "norm2", w.d_model),
            ffn: FeedForward::new(&(p / "ffn"), w),
            dropout: w.dropout,
        }
    }

    /// `x` `[B, L, d]`, `padding` `[B, L]` (true: padding).
    pub fn forward(&self, x: &Tensor, padding: Option<&Tensor>, train: bool) -> Tensor {
        let h = x.apply(&self.norm1);
        let x = x + self
            .attn
            .forward(&h, &h, padding)
            .dropout(self.dropout, train);
        let h = x.apply(&self.norm2);
        &x + self
            .ffn
            .forward(&h, self.dropout, train)
            .dropout(self.dropout, train)
    }
}

/// Positional embeddings of a decoder layer's attention (each broadcast onto its operand).
#[derive(Debug)]
pub struct Positions {
    /// Added to the queries and keys of the self-attention among queries, `[B, Q, d]`.
    pub query: Tensor,
    /// Added to the queries of the cross-attention, `[B, Q, d]`.
    pub cross: Tensor,
    /// Added to the memory as keys of the cross-attention, `[1 or B, L, d]`.
    pub memory: Tensor,
}

/// Self-attention among queries, cross-attention to a memory, feed-forward.
#[derive(Debug)]
pub struct DecoderLayer {
    norm1: nn::LayerNorm,
    self_attn: Attention,
    norm2: nn::LayerNorm,
    cross_attn: Attention,
    norm3: nn::LayerNorm,
    ffn: FeedForward,
    dropout: f64,
}

impl DecoderLayer {
    /// A layer under `p`.
    #[must_use]
    pub fn new(p: &nn::Path<'_>, w: Width) -> Self {
        Self {
            norm1: norm(p, "norm1", w.d_model),
            self_attn: Attention::new(&(p / "self_attn"), w),
            norm2: norm(p, "norm2", w.d_model),
            cross_attn: Attention::new(&(p / "cross_attn"), w),
            norm3: norm(p, "norm3", w.d_model),
            ffn: FeedForward::new(&(p / "ffn"), w),
            dropout: w.dropout,
        }
    }

    /// Queries `x` `[B, Q, d]` over `memory` `[B, L, d]` (`padding` `[B, L]`).
    pub fn forward(
        &self,
        x: &Tensor,
        memory: &Tensor,
        padding: Option<&Tensor>,
        train: bool,
    ) -> Tensor {
        self.forward_with(x, memory, padding, None, train)
    }

    /// [`forward`](Self::forward) with positional embeddings added to the attention
    /// queries and keys, never to the values or the residual stream (DETR's and
    /// Conditional DETR's decoder): the content of a query and where it looks stay apart.
    pub fn forward_with(
        &self,
        x: &Tensor,
        memory: &Tensor,
        padding: Option<&Tensor>,
        pos: Option<&Positions>,
        train: bool,
    ) -> Tensor {
        let h = x.apply(&self.norm1);
        let attended = match pos {
            Some(pos) => {
                let qk = &h + &pos.query;
                self.self_attn.forward_kv(&qk, &qk, &h, None)
            }
            None => self.self_attn.forward(&h, &h, None),
        };
        let x = x + attended.dropout(self.dropout, train);
        let h = x.apply(&self.norm2);
        let attended = match pos {
            Some(pos) => self.cross_attn.forward_kv(
                &(&h + &pos.cross),
                &(memory + &pos.memory),
                memory,
                padding,
            ),
            None => self.cross_attn.forward(&h, memory, padding),
        };
        let x = &x + attended.dropout(self.dropout, train);
        let h = x.apply(&self.norm3);
        &x + self
            .ffn
            .forward(&h, self.dropout, train)
            .dropout(self.dropout, train)
    }
}

/// Textbook single-head attention, `softmax(q kᵀ / √d) v` over the keys `take` marks.
#[cfg(test)]
fn reference(q: &Tensor, k: &Tensor, v: &Tensor, take: &Tensor) -> Tensor {
    use tch::Kind;
    let d = q.size()[q.dim() - 1] as f64;
    let scores = q.matmul(&k.transpose(-2, -1)) / d.sqrt();
    let scores = scores.masked_fill(&take.logical_not(), f64::NEG_INFINITY);
    scores.softmax(-1, Kind::Float).matmul(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind, nn::VarStore};

    const W: Width = Width {
        d_model: 16,
        heads: 4,
        ffn: 32,
        dropout: 0.0,
    };

    #[test]
    fn padded_keys_have_no_influence() {
        tch::manual_seed(3);
        let vs = VarStore::new(Device::Cpu);
        let attn = Attention::new(&vs.root(), W);
        let q = Tensor::randn([2, 3, 16], (Kind::Float, Device::Cpu));
        let k = Tensor::randn([2, 5, 16], (Kind::Float, Device::Cpu));
        let pad = Tensor::from_slice(&[
            false, false, true, false, true, false, false, false, false, true,
        ])
        .view([2, 5]);
        let a = attn.forward(&q, &k, Some(&pad));
        // Change only the padded keys: nothing moves.
        let noise = Tensor::randn([2, 5, 16], (Kind::Float, Device::Cpu))
            * pad.unsqueeze(-1).to_kind(Kind::Float);
        let b = attn.forward(&q, &(&k + noise), Some(&pad));
        assert!(f64::try_from((a - b).abs().max()).unwrap() < 1e-6);
        // A row with every key padded stays finite.
        let all = Tensor::ones([2, 5], (Kind::Bool, Device::Cpu));
        assert!(bool::try_from(attn.forward(&q, &k, Some(&all)).isfinite().all()).unwrap());
    }

    #[test]
    fn one_head_is_the_textbook_attention() {
        tch::manual_seed(5);
        let vs = VarStore::new(Device::Cpu);
        let w = Width { heads: 1, ..W };
        let attn = Attention::new(&vs.root(), w);
        let q = Tensor::randn([1, 2, 16], (Kind::Float, Device::Cpu));
        let k = Tensor::randn([1, 4, 16], (Kind::Float, Device::Cpu));
        let take = Tensor::from_slice(&[true, true, false, true]).view([1, 1, 4]);
        let ours = attn.forward(&q, &k, Some(&take.logical_not().view([1, 4])));
        let textbook = reference(
            &q.apply(&attn.q),
            &k.apply(&attn.k),
            &k.apply(&attn.v),
            &take,
        )
        .apply(&attn.out);
        assert!(f64::try_from((ours - textbook).abs().max()).unwrap() < 1e-5);
    }

    #[test]
    fn gradients_reach_every_layer() {
        tch::manual_seed(7);
        let vs = VarStore::new(Device::Cpu);
        let enc = EncoderLayer::new(&(vs.root() / "enc"), W);
        let dec = DecoderLayer::new(&(vs.root() / "dec"), W);
        let x = Tensor::randn([2, 6, 16], (Kind::Float, Device::Cpu));
        let queries = Tensor::randn([2, 3, 16], (Kind::Float, Device::Cpu));
        let memory = enc.forward(&x, None, true);
        let y = dec.forward(&queries, &memory, None, true);
        y.pow_tensor_scalar(2).sum(Kind::Float).backward();
        for (name, t) in vs.variables() {
            let g = t.grad();
            assert!(
                g.defined() && f64::try_from(g.abs().sum(Kind::Float)).unwrap() > 0.0,
                "{name}"
            );
        }
    }
}
