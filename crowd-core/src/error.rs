//! Typed errors of crowd-core. Every error that comes from a file names the file and the object.

use std::path::PathBuf;

/// What went wrong while importing, validating or building character data.
#[derive(Debug, thiserror::Error)]
pub enum CoreError {
    /// The file could not be opened or read.
    #[error("{path}: cannot read file: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not a valid asset of its format (truncated, malformed, unsupported).
    #[error("{path}: {what}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the object (mesh, primitive, accessor, node) where known.
        what: String,
    },
    /// The data parsed but breaks an invariant the pipeline relies on.
    #[error("{context}: invalid data: {what}")]
    Invalid {
        /// The file or character the data came from.
        context: String,
        /// What is wrong.
        what: String,
    },
    /// A limit of the pool or of the pipeline was exceeded.
    #[error("{context}: {what} exceeds the limit of {limit}")]
    Limit {
        /// The file or character.
        context: String,
        /// The quantity.
        what: String,
        /// The largest allowed value.
        limit: u64,
    },
}

/// Result alias of crowd-core.
pub type Result<T, E = CoreError> = std::result::Result<T, E>;

impl CoreError {
    /// A format error for `path`.
    pub fn format(path: impl Into<PathBuf>, what: impl Into<String>) -> Self {
        CoreError::Format {
            path: path.into(),
            what: what.into(),
        }
    }

    /// An invariant broken in the data of `context`.
    pub fn invalid(context: impl Into<String>, what: impl Into<String>) -> Self {
        CoreError::Invalid {
            context: context.into(),
            what: what.into(),
        }
    }
}
