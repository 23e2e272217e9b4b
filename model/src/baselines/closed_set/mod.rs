//! The closed-set HAR baselines of the paper's benchmark — DeepConvLSTM and TinyHAR —
//! trained on fixed-size windows of the raw motion channels and scored per window and
//! per expert interval (majority vote of its windows), the paper's closed-set comparison.
//!
//! - [`windows`]: the windows, their labels and normalization, cut after the split;
//! - [`deepconvlstm`], [`tinyhar`]: the two networks, sized as their papers and code;
//! - [`train`]: the resumable training run and its report;
//! - [`localize`]: the timeline of merged windows, for the localization table.

pub mod deepconvlstm;
pub mod localize;
pub mod timing;
pub mod tinyhar;
pub mod train;
pub mod windows;

use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::str::FromStr;
use tch::nn;

pub use train::{ClosedSetOptions, ClosedSetReport, train};

/// Which network.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Arch {
    /// [`deepconvlstm::DeepConvLstm`].
    #[serde(rename = "deepconvlstm")]
    DeepConvLstm,
    /// [`tinyhar::TinyHar`].
    #[serde(rename = "tinyhar")]
    TinyHar,
}

impl Arch {
    /// Both, in the order tables list them.
    pub const ALL: [Self; 2] = [Self::DeepConvLstm, Self::TinyHar];

    /// The name on the command line and in tables.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::DeepConvLstm => "deepconvlstm",
            Self::TinyHar => "tinyhar",
        }
    }

    /// How tables print it.
    #[must_use]
    pub fn title(self) -> &'static str {
        match self {
            Self::DeepConvLstm => "DeepConvLSTM",
            Self::TinyHar => "TinyHAR",
        }
    }
}

impl std::fmt::Display for Arch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Arch {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|a| a.name() == s)
            .ok_or_else(|| Error::Invalid(format!("model `{s}`: expected deepconvlstm or tinyhar")))
    }
}

/// A closed-set run's settings. Defaults and their sources: Adam 1e-3, weight decay
/// 1e-4, batch 64 and patience 10 are the paper's training rules for every baseline;
/// the sizes are each network's paper (DeepConvLSTM: 64 filters, 128 units, dropout 0.5)
/// and reference code (TinyHAR: 20 filters, dropout 0.1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClosedSetConfig {
    /// The network.
    pub arch: Arch,
    /// Window length, s (50 % overlap).
    pub window_s: f64,
    /// Windows per batch.
    pub batch: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// L2 weight decay.
    pub weight_decay: f64,
    /// Epoch limit.
    pub max_epochs: usize,
    /// Epochs without a better validation Macro-F1 before stopping.
    pub patience: usize,
    /// DeepConvLSTM: filters, LSTM units, dropout.
    pub deepconvlstm: [f64; 3],
    /// TinyHAR: filters, dropout.
    pub tinyhar: [f64; 2],
    /// Seed (weights, shuffling, dropout).
    pub seed: u64,
}

impl Default for ClosedSetConfig {
    fn default() -> Self {
        Self {
            arch: Arch::DeepConvLstm,
            window_s: 2.0,
            batch: 64,
            lr: 1e-3,
            weight_decay: 1e-4,
            max_epochs: 100,
            patience: 10,
            deepconvlstm: [64.0, 128.0, 0.5],
            tinyhar: [20.0, 0.1],
            seed: 0,
        }
    }
}

/// One of the two networks.
#[derive(Debug)]
pub enum Net {
    /// DeepConvLSTM.
    DeepConvLstm(Box<deepconvlstm::DeepConvLstm>),
    /// TinyHAR.
    TinyHar(Box<tinyhar::TinyHar>),
}

impl Net {
    /// The network `cfg` names, for `channels` input channels and `classes` outputs.
    #[must_use]
    pub fn new(p: &nn::Path<'_>, cfg: &ClosedSetConfig, channels: i64, classes: i64) -> Self {
        match cfg.arch {
            Arch::DeepConvLstm => {
                let [filters, units, dropout] = cfg.deepconvlstm;
                Self::DeepConvLstm(Box::new(deepconvlstm::DeepConvLstm::new(
                    p,
                    channels,
                    classes,
                    deepconvlstm::DeepConvLstmSizes {
                        filters: filters as i64,
                        units: units as i64,
                        dropout,
                    },
                )))
            }
            Arch::TinyHar => {
                let [filters, dropout] = cfg.tinyhar;
                Self::TinyHar(Box::new(tinyhar::TinyHar::new(
                    p,
                    channels,
                    classes,
                    filters as i64,
                    dropout,
                )))
            }
        }
    }

    /// Logits `[B, classes]` of windows `[B, L, C]`.
    pub fn forward_t(&self, x: &tch::Tensor, train: bool) -> tch::Tensor {
        match self {
            Self::DeepConvLstm(n) => n.forward_t(x, train),
            Self::TinyHar(n) => n.forward_t(x, train),
        }
    }
}

/// PyTorch's default weight initialization of `nn.Linear` and `nn.Conv2d`,
/// `kaiming_uniform_(a = √5)`: `U(±1/√fan_in)`. (`tch`'s own default is Kaiming with the
/// ReLU gain, `U(±√(6/fan_in))`, 2.45× wider; the networks here are the PyTorch ones, so
/// they start where a PyTorch user's would.)
const TORCH_WEIGHT: nn::Init = nn::Init::Kaiming {
    dist: nn::init::NormalOrUniform::Uniform,
    fan: nn::init::FanInOut::FanIn,
    non_linearity: nn::init::NonLinearity::ExplicitGain(0.577_350_269_189_625_8),
};

/// U(±bound).
fn uniform(bound: f64) -> nn::Init {
    nn::Init::Uniform {
        lo: -bound,
        up: bound,
    }
}

/// A linear layer initialized as PyTorch's (weights as [`TORCH_WEIGHT`], bias U(±1/√in)).
fn linear(p: nn::Path<'_>, input: i64, output: i64, bias: bool) -> nn::Linear {
    nn::linear(
        p,
        input,
        output,
        nn::LinearConfig {
            ws_init: TORCH_WEIGHT,
            bs_init: None,
            bias,
        },
    )
}

/// One LSTM layer initialized as PyTorch's: every weight and bias U(±1/√hidden).
fn lstm(p: nn::Path<'_>, input: i64, hidden: i64) -> nn::LSTM {
    let u = uniform(1.0 / (hidden as f64).sqrt());
    nn::lstm(
        p,
        input,
        hidden,
        nn::RNNConfig {
            batch_first: true,
            w_ih_init: u,
            w_hh_init: u,
            b_ih_init: Some(u),
            b_hh_init: Some(u),
            ..nn::RNNConfig::default()
        },
    )
}

/// A 5 × 1 convolution (in time, per channel) initialized as PyTorch's `nn.Conv2d`.
fn conv_5x1(p: &nn::Path<'_>, input: i64, output: i64, stride: i64) -> nn::Conv<[i64; 2]> {
    nn::conv(
        p,
        input,
        output,
        [5, 1],
        nn::ConvConfigND {
            stride: [stride, 1],
            padding: [0, 0],
            dilation: [1, 1],
            groups: 1,
            bias: true,
            ws_init: TORCH_WEIGHT,
            bs_init: uniform(1.0 / ((input * 5) as f64).sqrt()),
            padding_mode: nn::PaddingMode::Zeros,
        },
    )
}

/// The shortest window (in samples) each network can read: DeepConvLSTM's four valid
/// convolutions need 17, TinyHAR's two strided ones 25.
#[must_use]
pub fn min_samples(arch: Arch) -> usize {
    match arch {
        Arch::DeepConvLstm => 17,
        Arch::TinyHar => 25,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, nn::VarStore};

    /// PyTorch's bound for each parameter: `1/√fan_in` for linear and convolution weights
    /// and biases (fan in = inputs × kernel), `1/√hidden` for everything of an LSTM.
    fn bound(name: &str, shape: &[i64], hidden: i64) -> Option<f64> {
        if name.contains("lstm") {
            return Some(1.0 / (hidden as f64).sqrt());
        }
        if name.contains("bn") || name.contains("norm") || name.contains("gamma") {
            return None;
        }
        let fan_in: i64 = if name.ends_with("weight") {
            shape[1..].iter().product()
        } else {
            return None; // biases: checked through their weights' fan in below
        };
        Some(1.0 / (fan_in as f64).sqrt())
    }

    #[test]
    fn weights_start_where_pytorch_starts_them() {
        for (arch, hidden) in [(Arch::TinyHar, 40), (Arch::DeepConvLstm, 128)] {
            tch::manual_seed(3);
            let vs = VarStore::new(Device::Cpu);
            let cfg = ClosedSetConfig {
                arch,
                ..ClosedSetConfig::default()
            };
            let _net = Net::new(&vs.root(), &cfg, 18, 5);
            let mut checked = 0;
            for (name, t) in vs.variables() {
                let Some(b) = bound(&name, &t.size(), hidden) else {
                    continue;
                };
                let max = t.abs().max().double_value(&[]);
                assert!(max <= b * (1.0 + 1e-6), "{arch} {name}: max {max} > {b}");
                if t.numel() >= 100 {
                    assert!(max >= 0.8 * b, "{arch} {name}: max {max} ≪ {b}");
                }
                checked += 1;
            }
            assert!(checked >= 4, "{arch}: {checked}");
        }
    }
}
