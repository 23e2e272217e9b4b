//! Weak labels: automatic drafts, one tier per source, each label with a confidence, so an
//! annotator starts from a timeline instead of an empty one.
//!
//! - [`imu`] — posture, locomotion, activity level and jumps (Acti4-style rules);
//! - [`video`] — still vs moving from the camera's motion energy;
//! - [`transcript`] — the participant's narration segments mapped to classes (head verb,
//!   else the nearest class description by sentence embedding);
//! - [`external`] — any captioner behind a documented JSON-lines protocol;
//! - [`score`] — per-class precision/recall/F1 of a tier against reference intervals.

mod error;
pub mod external;
pub mod imu;
pub mod score;
pub mod transcript;
pub mod video;

pub use error::{Error, Result, SourceError};
