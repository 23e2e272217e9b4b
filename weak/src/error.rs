//! The one error type of the weak labeller.

/// Result alias of the weak labeller.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// A failure of an embedding model or a source's error, boxed: the labeller does not
/// know (nor need to know) which model the caller plugged in.
pub type SourceError = Box<dyn std::error::Error + Send + Sync>;

/// Why a tier could not be labelled.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The external captioner could not be started or run to its end.
    #[error("captioner `{command}`: {source}")]
    CaptionerIo {
        /// The shell command line.
        command: String,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },

    /// The external captioner exited unsuccessfully.
    #[error("captioner `{command}` exited with {status}")]
    CaptionerFailed {
        /// The shell command line.
        command: String,
        /// Its exit status.
        status: std::process::ExitStatus,
    },

    /// A line of the captioner's output that is not a caption.
    #[error("captioner output line {line} (`{command}`): {message}")]
    CaptionerOutput {
        /// The shell command line.
        command: String,
        /// 1-based line of its standard output.
        line: usize,
        /// What is wrong.
        message: String,
    },

    /// The class embedder failed on a transcript segment.
    #[error("embedding `{text}`: {source}")]
    Embedding {
        /// The segment's text.
        text: String,
        /// The embedder's error.
        #[source]
        source: SourceError,
    },
}
