//! The error types of annotate: [`FormatError`] for what is wrong inside an annotation
//! file (located by line or byte), [`Error`] for the library as a whole (naming the file).

use std::fmt;
use std::path::PathBuf;

/// Result alias of annotate's interchange.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Where in a file a problem is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum At {
    /// A 1-based line (text formats: TextGrid, CSV, JSON lines).
    Line(usize),
    /// A byte offset (XML: EAF).
    Byte(u64),
    /// The file as a whole (its tiers, its encoding, a reference between annotations).
    File,
}

impl fmt::Display for At {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Line(n) => write!(f, "line {n}: "),
            Self::Byte(b) => write!(f, "byte {b}: "),
            Self::File => Ok(()),
        }
    }
}

/// What is wrong inside an annotation file, and where.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{at}{message}")]
pub struct FormatError {
    /// Where.
    pub at: At,
    /// What was expected and found.
    pub message: String,
}

impl FormatError {
    /// A problem on 1-based line `line`.
    pub fn line(line: usize, message: impl Into<String>) -> Self {
        Self {
            at: At::Line(line),
            message: message.into(),
        }
    }

    /// A problem at byte `offset`.
    pub fn byte(offset: u64, message: impl Into<String>) -> Self {
        Self {
            at: At::Byte(offset),
            message: message.into(),
        }
    }

    /// A problem of the file as a whole.
    pub fn file(message: impl Into<String>) -> Self {
        Self {
            at: At::File,
            message: message.into(),
        }
    }
}

/// Errors of annotate's import and export.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An annotation file that cannot be read.
    #[error("{}: {source}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What and where.
        #[source]
        source: FormatError,
    },

    /// A simulator truth file whose streams the session's `sync.json` does not know.
    #[error("{}: {source}", path.display())]
    Truth {
        /// The truth file.
        path: PathBuf,
        /// Why.
        #[source]
        source: crate::interchange::truth::NoCommonStream,
    },

    /// An I/O failure (fs-err names the path).
    #[error(transparent)]
    Io(#[from] std::io::Error),

    /// An error from the dataset crate (the store, its sidecars, a truth file).
    #[error(transparent)]
    Dataset(#[from] narrated_dataset::Error),
}
