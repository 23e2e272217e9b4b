//! ActNarrator stage 1: the Spectral VQ-VAE IMU tokenizer (paper Section 3.1,
//! Appendix B.1). Every 2 s chunk of every sensor position becomes one of K = 128
//! motion tokens; stage 2 reads them per position and time.
//!
//! - [`data`]: chunks from exported shards or UEA archives, z-scored with training
//!   statistics, channel groups a sensor lacks masked;
//! - [`views`]: STFT and Morlet CWT magnitudes on tensors (differentiable) and with
//!   rustfft (the reference);
//! - [`model`]: the encoders, the shared codebook, the decoder and the losses;
//! - [`train`]: the resumable training loop and the run folder;
//! - [`tokens`]: `narrated tokenize` — token tables as Arrow;
//! - [`diagnostics`] and [`ablation`]: the paper's Table 3 and Appendix C.1;
//! - [`fold`]: a fold's tokenizer and tokens, as stage 2's and stage 3's ablations train them;
//! - [`probe`]: the linear probe on token histograms (acceptance on real data).

pub mod ablation;
pub mod config;
pub mod data;
pub mod diagnostics;
pub mod fold;
pub mod model;
pub mod probe;
mod run;
pub mod tokens;
pub mod train;
pub mod views;

pub use config::{TokenizerConfig, Variant};
pub use data::{Chunks, Normalization, Source};
pub use model::SpectralVqVae;
pub use train::{RunConfig, TrainOptions, TrainReport, train};

use crate::Result;
use crate::nn::checkpoint::load_json;
use std::path::Path;
use tch::{Device, nn::VarStore};

/// A trained tokenizer loaded from its run folder (best weights).
pub struct Trained {
    /// Its configuration, normalization and provenance.
    pub run: RunConfig,
    /// The network (its variables live in `vs`).
    pub model: SpectralVqVae,
    /// The variables.
    pub vs: VarStore,
}

impl Trained {
    /// Loads `RUN/config.json` and `RUN/model.safetensors` onto `device`.
    pub fn load(run_dir: &Path, device: Device) -> Result<Self> {
        let run: RunConfig = load_json(&run_dir.join("config.json"))?;
        if run.format != train::RUN_FORMAT {
            return Err(crate::Error::Model {
                path: run_dir.join("config.json"),
                message: format!("format `{}` is not {}", run.format, train::RUN_FORMAT),
            });
        }
        let mut vs = VarStore::new(device);
        let model = SpectralVqVae::new(&vs.root(), &run.tokenizer, run.chunk_len, device);
        train::load_into(&mut vs, &run_dir.join("model.safetensors"))?;
        vs.freeze();
        Ok(Self { run, model, vs })
    }
}
