//! Ingest of raw recording sessions into synchronized session stores.
//!
//! This crate will own the raw formats (Movella DOT CSV, generic CSV, MCAP), the ffmpeg
//! demux, clock synchronization, transcripts and weak labels. It has no code yet; the
//! sensor map that a raw session folder carries is parsed by
//! [`narrated_dataset::SensorMap`], which both the simulator and ingest share.
