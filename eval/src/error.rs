//! The one error type of the evaluation crate.

use std::path::PathBuf;

/// Result alias of the evaluation crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Errors of metric evaluation and text encoding.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An I/O failure (fs-err names the path).
    #[error(transparent)]
    Io(#[from] std::io::Error),

    /// A JSON-lines input whose line does not parse.
    #[error("{}:{line}: {message}", path.display())]
    Input {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },

    /// Arguments that cannot be evaluated together (mismatched lengths, bad thresholds...).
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
}
