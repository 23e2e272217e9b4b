//! The conventional baselines ActNarrator's stages are compared with, trained and scored
//! with the same data, splits and measures.
//!
//! - [`closed_set`]: the closed-set HAR networks (DeepConvLSTM, TinyHAR) on windows of
//!   the raw motion channels, the paper's closed-set comparison;
//! - [`sliding_window`]: segmentation by classifying 2 s windows of the stage-1 tokens
//!   and merging runs of one class (the baseline of stage 2).

pub mod closed_set;
pub mod sliding_window;
