//! The measures of the ActivityNarrated benchmark, and the sentence encoder they share.
//!
//! - [`metrics`]: every measure of the benchmark, defined once and checked against the
//!   reference implementations' semantics;
//! - [`text`]: the MiniLM sentence encoder (plain Rust) used by BERTScore, retrieval and
//!   the weak labeller's class matching.
//!
//! Nothing here needs libtorch: a lab scoring another model's outputs
//! (`narrated eval ...`) builds this crate and the vocabulary only.
//!
//! ```
//! use narrated_eval::metrics::detection::{evaluate, GtEvent, PredEvent, DEFAULT_TIOU};
//!
//! let gt = [GtEvent { session: "s1".into(), start: 0.0, end: 10.0 }];
//! let pred = [PredEvent { session: "s1".into(), start: 1.0, end: 10.0, score: 0.9 }];
//! let report = evaluate(&gt, &pred, &DEFAULT_TIOU);
//! // tIoU = 0.9 clears 0.3, 0.5 and 0.7: AP = 1 at each threshold.
//! assert_eq!(report.map, Some(1.0));
//! ```

mod error;
pub mod metrics;
pub mod text;

pub use error::{Error, Result};
