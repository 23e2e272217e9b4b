//! ActNarrator and the ActivityNarrated benchmark.
//!
//! Today this crate holds the benchmark's [`metrics`], each defined once and checked
//! against the reference implementations' semantics; the model stages build on them.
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
