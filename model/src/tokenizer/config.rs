//! The tokenizer's configuration, saved as `config.json` in every run folder so a run
//! can be resumed, reloaded for tokenization and compared in ablations.

use super::views::ViewConfig;
use serde::{Deserialize, Serialize};

narrated_dataset::coded_enum! {
    /// Which views the encoder sees and which spectral losses train it (paper Table 3).
    ///
    /// Every variant reconstructs the time signal (its Time ℓ1 is always measured); the
    /// spectral variants also see their spectral view and are trained on its magnitude.
    #[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
    #[serde(rename_all = "snake_case")]
    pub enum Variant: "tokenizer variant" {
        /// Time-domain encoder, time loss.
        Raw = "raw",
        /// STFT encoder, time + STFT losses.
        Stft = "stft",
        /// CWT encoder, time + CWT losses.
        Wavelet = "wavelet",
        /// All three encoders fused, all three losses (the paper's Spectral VQ-VAE).
        Spectral = "spectral",
    }
}

impl Variant {
    /// (time, stft, cwt) encoders used.
    #[must_use]
    pub fn views(self) -> [bool; 3] {
        match self {
            Self::Raw => [true, false, false],
            Self::Stft => [false, true, false],
            Self::Wavelet => [false, false, true],
            Self::Spectral => [true, true, true],
        }
    }

    /// The name in tables.
    #[must_use]
    pub fn label(self) -> &'static str {
        match self {
            Self::Raw => "Raw VQ-VAE",
            Self::Stft => "STFT VQ-VAE",
            Self::Wavelet => "Wavelet VQ-VAE",
            Self::Spectral => "Spectral VQ-VAE",
        }
    }
}

/// Architecture and training settings (defaults: the paper's Appendix B.1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TokenizerConfig {
    /// Views and losses.
    pub variant: Variant,
    /// Chunk (and token stride) duration, s.
    pub chunk_s: f64,
    /// Codebook entries K.
    pub codebook: usize,
    /// Latent (code) dimension d.
    pub latent: usize,
    /// Width of each view's embedding before fusion.
    pub embed: usize,
    /// Convolution channels (first layer; later layers double it).
    pub width: usize,
    /// Spectral view parameters.
    pub views: ViewConfig,
    /// Weight of the STFT-magnitude loss.
    pub lambda_stft: f64,
    /// Weight of the CWT-magnitude loss.
    pub lambda_cwt: f64,
    /// Commitment weight β.
    pub beta: f64,
    /// Adam learning rate.
    pub lr: f64,
    /// Learning-rate factor on a plateau (PyTorch's `ReduceLROnPlateau`): after every
    /// [`lr_patience`](Self::lr_patience) epochs without a better validation loss the
    /// rate is multiplied by it. 1 keeps the paper's constant rate.
    #[serde(default = "one")]
    pub lr_factor: f64,
    /// Epochs without improvement before each reduction.
    #[serde(default = "three")]
    pub lr_patience: usize,
    /// Adam L2 weight decay.
    pub weight_decay: f64,
    /// Chunks per batch.
    pub batch: usize,
    /// Epoch limit.
    pub max_epochs: usize,
    /// Epochs without a better validation loss before stopping.
    pub patience: usize,
    /// Chunks the codebook's k-means initialisation draws from the training set.
    pub kmeans_sample: usize,
    /// Lloyd iterations of that initialisation.
    pub kmeans_iters: usize,
    /// Seed of initialisation, shuffling and code restarts.
    pub seed: u64,
}

// Defaults of settings added after the run format was fixed (older configs load).
fn one() -> f64 {
    1.0
}

fn three() -> usize {
    3
}

impl Default for TokenizerConfig {
    fn default() -> Self {
        Self {
            variant: Variant::Spectral,
            chunk_s: 2.0,
            codebook: 128,
            latent: 64,
            embed: 128,
            width: 32,
            views: ViewConfig::default(),
            lambda_stft: 1.0,
            lambda_cwt: 1.0,
            beta: 0.25,
            lr: 1e-3,
            lr_factor: 1.0,
            lr_patience: 3,
            weight_decay: 1e-4,
            batch: 64,
            max_epochs: 300,
            patience: 10,
            kmeans_sample: 4096,
            kmeans_iters: 20,
            seed: 0,
        }
    }
}

impl TokenizerConfig {
    /// `--quick`: the same model, trained briefly (tests, smoke runs).
    #[must_use]
    pub fn quick(mut self) -> Self {
        self.max_epochs = self.max_epochs.min(8);
        self.patience = self.patience.min(3);
        self
    }

    /// The learning rate after an epoch that left `bad_epochs` epochs without
    /// improvement, given the rate it ran at.
    #[must_use]
    pub fn next_lr(&self, lr: f64, bad_epochs: usize) -> f64 {
        let plateau =
            self.lr_patience > 0 && bad_epochs > 0 && bad_epochs.is_multiple_of(self.lr_patience);
        if plateau { lr * self.lr_factor } else { lr }
    }

    /// The loss weights the variant trains with: (stft, cwt).
    #[must_use]
    pub fn spectral_weights(&self) -> (f64, f64) {
        let [_, s, c] = self.variant.views();
        (
            if s { self.lambda_stft } else { 0.0 },
            if c { self.lambda_cwt } else { 0.0 },
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rate_drops_once_per_patience_window_of_bad_epochs() {
        let cfg = TokenizerConfig {
            lr_factor: 0.5,
            lr_patience: 3,
            ..TokenizerConfig::default()
        };
        let mut lr = 1e-3;
        let mut seen = Vec::new();
        // Improvement resets the count (0); rates drop after the 3rd and 6th bad epoch.
        for bad in [1, 2, 3, 4, 0, 1, 2, 3, 4, 5, 6] {
            lr = cfg.next_lr(lr, bad);
            seen.push(lr);
        }
        let want = [
            1e-3, 1e-3, 5e-4, 5e-4, 5e-4, 5e-4, 5e-4, 2.5e-4, 2.5e-4, 2.5e-4, 1.25e-4,
        ];
        assert_eq!(seen, want);
        // The default keeps the paper's constant rate.
        assert_eq!(TokenizerConfig::default().next_lr(1e-3, 3), 1e-3);
    }
}
