//! The session simulator: raw recording sessions whose truth is known.
//!
//! A participant ([`participant::Participant`]: body proportions and motion style) follows
//! a semi-naturalistic [`script::Script`] of activities; [`body`] turns each instant's
//! joint angles into segment poses; [`imu`] measures them as 30 Hz IMUs on drifting
//! device clocks with noise, misplacement and Bluetooth losses. Writers produce the files a
//! real session folder holds; `truth.json` records everything ingest must recover.

pub mod activities;
pub mod audio;
pub mod body;
pub mod dot_csv;
mod error;
pub mod imu;
pub mod math;
pub mod mcap_writer;
pub mod participant;
pub mod script;
pub mod session;
pub mod truth;
pub mod video;

pub use error::{Error, Result};
