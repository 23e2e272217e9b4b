//! The one error type of the simulator.

use std::path::PathBuf;

/// Result alias of the simulator.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What can go wrong while simulating a session.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An I/O failure (fs-err names the path).
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// Invalid options.
    #[error("{0}")]
    Invalid(String),
    /// An external tool (espeak-ng, ffmpeg) failed.
    #[error("{tool}: {message}")]
    Tool {
        /// The tool.
        tool: &'static str,
        /// What happened.
        message: String,
    },
    /// Writing an output file failed.
    #[error("{}: {message}", path.display())]
    Output {
        /// The file.
        path: PathBuf,
        /// What happened.
        message: String,
    },
    /// An error from the dataset crate.
    #[error(transparent)]
    Dataset(#[from] narrated_dataset::Error),
}
