//! Ingest of raw recording sessions into synchronized session stores.
//!
//! Readers ([`formats`]) turn each IMU export into a [`RawImu`] on its device clock,
//! counting every oddity as a [`Warning`].

mod error;
pub mod formats;
mod raw;

pub use error::{Error, Result};
pub use raw::{Gap, RawImu, RawStats, Warning};
