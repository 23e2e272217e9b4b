//! The one error type of this crate. Every variant that concerns a file names it.

use std::path::PathBuf;

/// Result alias used throughout the crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong while reading, validating or writing dataset files.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An I/O failure; `fs-err` already puts the path in the message.
    #[error(transparent)]
    Io(#[from] std::io::Error),

    /// A JSON file that does not parse or does not match its schema.
    #[error("{}: invalid JSON: {source}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// What serde said, with line and column.
        source: serde_json::Error,
    },

    /// A TOML file that does not parse or does not match its schema.
    #[error("{}: invalid TOML: {source}", path.display())]
    Toml {
        /// The file.
        path: PathBuf,
        /// What the TOML parser said, with line and column.
        source: Box<toml::de::Error>,
    },

    /// An Arrow IPC file that cannot be read (truncated, corrupted, not Arrow).
    #[error("{}: unreadable Arrow IPC file: {source}", path.display())]
    Arrow {
        /// The file.
        path: PathBuf,
        /// The Arrow error.
        source: arrow_schema::ArrowError,
    },

    /// A file written by a newer (or unknown) version of the format.
    #[error(
        "{}: format version {found} is not supported by this build (supports up to {supported}); upgrade narrated",
        path.display()
    )]
    UnsupportedVersion {
        /// The file.
        path: PathBuf,
        /// The version found in the file.
        found: u32,
        /// The newest version this build reads.
        supported: u32,
    },

    /// A table whose schema is not the one this version of the format defines.
    #[error("{}: schema mismatch: {detail}", path.display())]
    Schema {
        /// The file.
        path: PathBuf,
        /// What differs.
        detail: String,
    },

    /// A value that parses but violates the data model (a field named, with why).
    #[error("{}: field `{field}`: {message}", path.display())]
    Invalid {
        /// The file (or the logical source, such as `<taxonomy>`).
        path: PathBuf,
        /// The offending field, row or key.
        field: String,
        /// What is wrong with it.
        message: String,
    },

    /// A value that is not one of the accepted names (positions, channels, sources...).
    #[error("unknown {kind} `{value}` (expected one of: {expected})")]
    UnknownName {
        /// What kind of name was parsed.
        kind: &'static str,
        /// The text given.
        value: String,
        /// The accepted names.
        expected: String,
    },

    /// A folder that is not a session directory.
    #[error("{}: not a session directory (no session.json)", path.display())]
    NotASession {
        /// The folder.
        path: PathBuf,
    },
}

impl Error {
    /// Builds an [`Error::Invalid`] for `path`.
    pub fn invalid(
        path: impl Into<PathBuf>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Self::Invalid {
            path: path.into(),
            field: field.into(),
            message: message.into(),
        }
    }
}
