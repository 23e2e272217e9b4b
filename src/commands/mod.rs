//! One module per command, each an `Args` struct with a `run` method.

pub mod annotate;
pub mod annotations;
pub mod benchmark;
pub mod completions;
pub mod defaults;
pub mod eval;
pub mod export;
pub mod info;
pub mod ingest;
pub mod jobs;
pub mod man;
pub mod model_data;
pub mod models;
pub mod narrate;
pub mod release;
pub mod segment;
pub mod simulate;
pub mod taxonomy;
pub mod tokenize;
pub mod train;
pub mod transcribe;
pub mod weak_label;
