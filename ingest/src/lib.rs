//! Ingest of raw recording sessions into synchronized session stores.
//!
//! Readers ([`formats`]) turn each IMU export into a [`RawImu`] on its device clock,
//! counting every oddity as a [`Warning`].

mod error;
pub mod formats;
pub mod media;
pub mod par;
mod raw;
pub mod report;
pub mod session;
pub mod sync;

pub use error::{Error, Result};
pub use raw::{Gap, RawImu, RawStats, Warning};
pub use report::{IngestReport, StreamReport};
pub use session::{IngestOptions, ingest};
