//! ActNarrator stage 2: dense event segmentation over the multi-position token timeline
//! (paper Section 3.2, Appendix B.2, B.3, B.5, B.6). In a context window of
//! `T_ctx` = 20 s, a set of learnable event queries each proposes an interval (a
//! confidence, a continuous centre and duration) and an identity embedding; training
//! matches the queries one to one with the window's expert intervals (Hungarian, as DETR
//! and PDVC do), so the model needs no anchors, no fixed grid and no NMS to learn.
//!
//! - [`windows`]: the context windows over a session and their targets — the expert
//!   intervals clipped to each window, in window-normalized time, edges that the window
//!   cut marked so;
//! - [`matcher`]: the per-window assignment of queries to targets under the paper's cost
//!   `λconf·(−log p̂) + λℓ1·(|ŝ−s| + |ê−e|) + λtiou·(1 − tIoU)` — plain Rust over `f64`:
//!   the matching is not differentiated (DETR runs it under `no_grad` too);
//! - [`model`]: the timeline encoder, the event queries and their heads (libtorch);
//! - [`loss`]: the set loss over the matched queries, every decoder layer.

pub mod loss;
pub mod matcher;
pub mod model;
pub mod windows;
