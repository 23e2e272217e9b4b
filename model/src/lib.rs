//! ActNarrator and the ActivityNarrated benchmark.
//!
//! - [`metrics`]: every measure of the benchmark, defined once and checked against the
//!   reference implementations' semantics;
//! - [`nn`]: the libtorch (`tch`) foundation — devices, resumable Adam, checkpoints;
//! - [`tokenizer`]: stage 1, the Spectral VQ-VAE IMU tokenizer (train, tokenize, diagnose);
//! - [`lm`]: the frozen small language model (GGUF reader, llama forward, BPE tokenizer);
//! - [`text`]: the MiniLM sentence encoder (plain Rust) shared by metrics and weak labels;
//! - [`split`], [`registry`], [`whisper_ggml`]: protocols, model weights, Whisper conversion.
//!
//! ```
//! use narrated_model::metrics::detection::{evaluate, GtEvent, PredEvent, DEFAULT_TIOU};
//!
//! let gt = [GtEvent { session: "s1".into(), start: 0.0, end: 10.0 }];
//! let pred = [PredEvent { session: "s1".into(), start: 1.0, end: 10.0, score: 0.9 }];
//! let report = evaluate(&gt, &pred, &DEFAULT_TIOU);
//! // tIoU = 0.9 clears 0.3, 0.5 and 0.7: AP = 1 at each threshold.
//! assert_eq!(report.map, Some(1.0));
//! ```

mod error;
pub mod lm;
pub mod metrics;
pub mod nn;
mod plot;
pub mod registry;
pub mod split;
pub mod text;
pub mod tokenizer;
pub mod whisper_ggml;

pub use error::{Error, Result};
