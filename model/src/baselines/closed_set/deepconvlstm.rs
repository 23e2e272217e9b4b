//! DeepConvLSTM (Ordóñez & Roggen, *Sensors* 16(1), 2016): four temporal convolutions of
//! 64 filters with 5 × 1 kernels (ReLU, no padding, stride 1) over each channel, the
//! feature maps of all channels concatenated per time step into two LSTM layers of 128
//! units, dropout 0.5 on the input of each LSTM layer and of the classifier (as in the
//! authors' Lasagne code), and the class read from the last time step.

use super::conv_5x1;
use tch::Tensor;
use tch::nn::{self, Module, RNN};

/// The network.
#[derive(Debug)]
pub struct DeepConvLstm {
    convs: Vec<nn::Conv<[i64; 2]>>,
    lstm: [nn::LSTM; 2],
    fc: nn::Linear,
    dropout: f64,
}

/// Its sizes (the paper's, as defaults in [`super::ClosedSetConfig`]).
#[derive(Clone, Copy, Debug)]
pub struct DeepConvLstmSizes {
    /// Filters per convolution.
    pub filters: i64,
    /// LSTM units.
    pub units: i64,
    /// Dropout probability.
    pub dropout: f64,
}

impl DeepConvLstm {
    /// A network for windows of `channels` channels into `classes` classes.
    #[must_use]
    pub fn new(p: &nn::Path<'_>, channels: i64, classes: i64, s: DeepConvLstmSizes) -> Self {
        let convs = (0..4)
            .map(|i| {
                let input = if i == 0 { 1 } else { s.filters };
                conv_5x1(&(p / format!("conv{i}")), input, s.filters, 1)
            })
            .collect();
        let lstm = [
            super::lstm(p / "lstm0", channels * s.filters, s.units),
            super::lstm(p / "lstm1", s.units, s.units),
        ];
        Self {
            convs,
            lstm,
            fc: super::linear(p / "fc", s.units, classes, true),
            dropout: s.dropout,
        }
    }

    /// Logits `[B, classes]` of windows `[B, L, C]`.
    pub fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let mut h = x.unsqueeze(1);
        for c in &self.convs {
            h = c.forward(&h).relu();
        }
        // [B, F, L', C] → [B, L', F·C]: every channel's feature maps at one time step.
        let (b, f, l, c) = h.size4().unwrap_or((0, 0, 0, 0));
        let mut seq = h.permute([0, 2, 1, 3]).reshape([b, l, f * c]);
        for lstm in &self.lstm {
            seq = lstm.seq(&seq.dropout(self.dropout, train)).0;
        }
        let last = seq.select(1, -1);
        self.fc.forward(&last.dropout(self.dropout, train))
    }
}
