//! ActNarrator stage 2: dense event segmentation over the multi-position token timeline
//! (paper Section 3.2, Appendix B.2, B.3, B.5, B.6). In a context window of
//! `T_ctx` = 20 s, a set of learnable event queries each proposes an interval (a
//! confidence, a continuous centre and duration) and an identity embedding; training
//! matches the queries one to one with the window's expert intervals (Hungarian, as DETR
//! and PDVC do), so the model needs no hand-set anchors and no fixed grid: the
//! queries' reference spans are learned and refined layer by layer.
//!
//! - [`data`]: token timelines (stage 1's `tokens.arrow`) joined with the export's expert
//!   intervals, windows on the chunk grid, model batches;
//! - [`windows`]: the context windows over a session and their targets — the expert
//!   intervals clipped to each window, in window-normalized time, edges that the window
//!   cut marked so;
//! - [`augment`]: token-space augmentations of training, in grid-preserving form;
//! - [`matcher`]: the per-window assignment of queries to targets under the paper's cost
//!   `λconf·(−log p̂) + λℓ1·(|ŝ−s| + |ê−e|) + λtiou·(1 − tIoU)` — plain Rust over `f64`:
//!   the matching is not differentiated (DETR runs it under `no_grad` too);
//! - [`model`]: the timeline encoder, the event queries and their heads (libtorch);
//! - [`loss`]: the set loss over the matched queries, every decoder layer, and the
//!   identity term;
//! - [`config`]: every setting of a run, with where its default comes from;
//! - [`train`]: the resumable training run, early-stopped on validation mAP;
//! - [`infer`]: proposals → timeline (fragment fusion, identity-aware NMS, threshold);
//! - [`eval`]: detection scores and the validation-chosen threshold;
//! - [`segment`]: a trained run applied to a token folder (`narrated segment`);
//! - [`ablation`]: the ablation rows over folds and seeds, as one table.

pub mod ablation;
pub mod augment;
pub mod config;
pub mod data;
pub mod eval;
pub mod infer;
pub mod loss;
pub mod matcher;
pub mod model;
pub mod segment;
pub mod train;
pub mod windows;

pub use config::{InferenceConfig, SegmenterTrainConfig};
pub use segment::TrainedSegmenter;
pub use train::{TrainOptions, TrainReport, train};
