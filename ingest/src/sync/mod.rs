//! Synchronization: sync events, clock models, alignment, resampling onto one grid.

pub mod audio;
pub mod events;
pub mod imu;
pub mod model;
pub mod resample;
pub mod video;
pub mod xcorr;
