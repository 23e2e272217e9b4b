//! TinyHAR (Zhou et al., ISWC 2022), as its reference code (teco-kit/ISWC22-HAR,
//! `models/TinyHAR.py`) builds it for the paper's configuration:
//!
//! 1. four convolutions of `F = 20` filters with 5 × 1 kernels over each channel, each
//!    followed by ReLU then `BatchNorm2d`; the code strides 2 in time on the second and
//!    fourth only (its README says every layer — we follow the code);
//! 2. cross-channel interaction at every time step: one pre-norm transformer block over
//!    the channels (4 heads of 16, a GELU feed-forward of 16, no dropout inside);
//! 3. dropout 0.1, then cross-channel fusion: the `C × F` features of a time step
//!    flattened (channel-major) into a linear layer of `2F` with `ReLU`;
//! 4. one LSTM layer of `2F` over time;
//! 5. temporal attention: weights `softmax(w · tanh(W x_t))` over time, the context added
//!    to the last step as `x_T + γ · context` with a learnable `γ` that starts at 0;
//! 6. a linear classifier.

use super::conv_5x1;
use tch::nn::{self, Module, ModuleT, RNN};
use tch::{Kind, Tensor};

const HEADS: i64 = 4;
const HEAD_DIM: i64 = 16;
const MLP: i64 = 16;

/// The network.
#[derive(Debug)]
pub struct TinyHar {
    convs: Vec<(nn::Conv<[i64; 2]>, nn::BatchNorm)>,
    norm_attn: nn::LayerNorm,
    qkv: nn::Linear,
    attn_out: nn::Linear,
    norm_ff: nn::LayerNorm,
    ff: [nn::Linear; 2],
    fusion: nn::Linear,
    lstm: nn::LSTM,
    att_proj: nn::Linear,
    att_score: nn::Linear,
    gamma: Tensor,
    prediction: nn::Linear,
    dropout: f64,
}

impl TinyHar {
    /// A network for windows of `channels` channels into `classes` classes, with
    /// `filters` (`F`) filters and `dropout` after the cross-channel interaction.
    #[must_use]
    pub fn new(p: &nn::Path<'_>, channels: i64, classes: i64, filters: i64, dropout: f64) -> Self {
        let f = filters;
        let convs = (0..4)
            .map(|i| {
                let input = if i == 0 { 1 } else { f };
                let stride = if i % 2 == 1 { 2 } else { 1 };
                (
                    conv_5x1(&(p / format!("conv{i}")), input, f, stride),
                    nn::batch_norm2d(p / format!("bn{i}"), f, nn::BatchNormConfig::default()),
                )
            })
            .collect();
        let inner = HEADS * HEAD_DIM;
        let ln = |name: &str| nn::layer_norm(p / name, vec![f], nn::LayerNormConfig::default());
        let lin = |name: &str, i: i64, o: i64| super::linear(p / name, i, o, true);
        Self {
            convs,
            norm_attn: ln("norm_attn"),
            qkv: super::linear(p / "qkv", f, 3 * inner, false),
            attn_out: lin("attn_out", inner, f),
            norm_ff: ln("norm_ff"),
            ff: [lin("ff0", f, MLP), lin("ff1", MLP, f)],
            fusion: lin("fusion", channels * f, 2 * f),
            lstm: super::lstm(p / "lstm", 2 * f, 2 * f),
            att_proj: lin("att_proj", 2 * f, 2 * f),
            att_score: super::linear(p / "att_score", 2 * f, 1, false),
            gamma: p.zeros("gamma", &[1]),
            prediction: lin("prediction", 2 * f, classes),
            dropout,
        }
    }

    /// Multi-head self-attention over the channels of `x` `[N, C, F]`.
    fn attention(&self, x: &Tensor) -> Tensor {
        let (n, c, _) = x.size3().unwrap_or((0, 0, 0));
        let qkv = self.qkv.forward(x).chunk(3, -1);
        let heads = |t: &Tensor| t.reshape([n, c, HEADS, HEAD_DIM]).transpose(1, 2);
        let (q, k, v) = (heads(&qkv[0]), heads(&qkv[1]), heads(&qkv[2]));
        let scale = (HEAD_DIM as f64).powf(-0.5);
        let w = (q.matmul(&k.transpose(-1, -2)) * scale).softmax(-1, Kind::Float);
        let o = w
            .matmul(&v)
            .transpose(1, 2)
            .reshape([n, c, HEADS * HEAD_DIM]);
        self.attn_out.forward(&o)
    }

    /// Logits `[B, classes]` of windows `[B, L, C]`.
    pub fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let mut h = x.unsqueeze(1);
        for (conv, bn) in &self.convs {
            h = bn.forward_t(&conv.forward(&h).relu(), train);
        }
        // [B, F, L', C] → one set of channel tokens per time step, [B·L', C, F].
        let (b, f, l, c) = h.size4().unwrap_or((0, 0, 0, 0));
        let mut t = h.permute([0, 2, 3, 1]).reshape([b * l, c, f]);
        t = &t + self.attention(&self.norm_attn.forward(&t));
        let ff = self.ff[1].forward(&self.ff[0].forward(&self.norm_ff.forward(&t)).gelu("none"));
        t = &t + ff;
        let t = t.reshape([b, l, c * f]).dropout(self.dropout, train);
        let fused = self.fusion.forward(&t).relu();
        let seq = self.lstm.seq(&fused).0;
        let score = self
            .att_score
            .forward(&self.att_proj.forward(&seq).tanh())
            .squeeze_dim(-1)
            .softmax(-1, Kind::Float);
        let context =
            (score.unsqueeze(-1) * &seq).sum_dim_intlist([1].as_slice(), false, Kind::Float);
        let out = seq.select(1, -1) + &self.gamma * context;
        self.prediction.forward(&out)
    }
}
