//! The one error type of ingest. Every variant about a file names it, and the line or
//! byte offset where that makes sense.

use std::path::PathBuf;

/// Result alias of ingest.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What makes a raw session unreadable.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An I/O failure (fs-err names the path).
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// A malformed line of a text export.
    #[error("{}:{line}: {message}", path.display())]
    Line {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What was expected and found.
        message: String,
    },
    /// A file that is structurally wrong (no header row, missing columns, empty...).
    #[error("{}: {message}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The session cannot be synchronized (no sync events, inconsistent clocks).
    #[error("{}: synchronization failed: {reason}", session.display())]
    Sync {
        /// The raw session folder.
        session: PathBuf,
        /// Why.
        #[source]
        reason: crate::sync::Unaligned,
    },
    /// An error from the dataset crate (sensor map, store).
    #[error(transparent)]
    Dataset(#[from] narrated_dataset::Error),
}
