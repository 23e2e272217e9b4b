//! The one error type of the weights crate.

use std::path::PathBuf;

/// Result alias of the weights crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Errors of installing, verifying and converting model weights.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An I/O failure (fs-err names the path).
    #[error(transparent)]
    Io(#[from] std::io::Error),

    /// A request that cannot be served (unknown model, failed download, bad checksum...).
    #[error("{0}")]
    Invalid(String),

    /// A model file that cannot be used (missing tensor, wrong shape, bad header...).
    #[error("{}: {message}", path.display())]
    Model {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },

    /// An error from the dataset crate (atomic writes).
    #[error(transparent)]
    Dataset(#[from] narrated_dataset::Error),
}
