//! The one error type of the transcriber.

use std::path::PathBuf;

/// Result alias of the transcriber.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Why a session could not be transcribed.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An I/O failure (fs-err names the path).
    #[error(transparent)]
    Io(#[from] std::io::Error),

    /// A file that cannot be used (a model, the session's audio, its report).
    #[error("{}: {message}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },

    /// A model folder the weights crate refused (it names the file and what is wrong).
    #[error(transparent)]
    Weights(#[from] narrated_weights::Error),

    /// An error from the dataset crate (the store's tables).
    #[error(transparent)]
    Dataset(#[from] narrated_dataset::Error),
}
