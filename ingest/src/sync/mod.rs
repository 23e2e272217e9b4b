//! Synchronization: sync events, clock models, alignment, resampling onto one grid.

pub mod anchors;
pub mod audio;
pub mod events;
pub mod gestures;
pub mod graph;
pub mod imu;
pub mod model;
pub mod resample;
pub mod shared;
pub mod truth;
mod unaligned;
pub mod video;
pub mod xcorr;

pub use unaligned::Unaligned;
