//! ActNarrator: the trainable models of the ActivityNarrated benchmark, on libtorch.
//!
//! - [`nn`]: the libtorch (`tch`) foundation — devices, resumable Adam, checkpoints;
//! - [`tokenizer`]: stage 1, the Spectral VQ-VAE IMU tokenizer (train, tokenize, diagnose);
//! - [`segmenter`]: stage 2, dense event segmentation (data, training, inference);
//! - [`narrator`]: stage 3, the Q-Former into the frozen LM, joint training, `narrate`;
//! - [`baselines`]: the conventional methods the stages are compared with;
//! - [`benchmark`]: the paper's comparison as one resumable grid, written as its tables;
//! - [`grid`]: the folds × seeds × rows an ablation walks, and the files it writes;
//! - [`lm`]: the frozen small language model (GGUF reader, llama forward, BPE tokenizer);
//! - [`split`]: the `--split` protocols (the release's folds) a training run uses.
//!
//! The measures live in `narrated-eval`, the weights registry in `narrated-weights`.

pub mod baselines;
pub mod benchmark;
mod error;
pub mod grid;
pub mod lm;
pub mod narrator;
pub mod nn;
mod plot;
pub mod segmenter;
pub mod split;
pub mod stats;
pub mod tokenizer;

pub use error::{Error, Result};
