//! The library's error type: every failure a user can cause or meet, each rendered as one
//! line that names the problem (the binary prints it and exits non-zero).

use std::path::PathBuf;

/// Everything that can go wrong in wingsweep.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The TOML text could not be parsed or has keys the schema does not know.
    #[error("config {source_name}: {message}")]
    ConfigSyntax { source_name: String, message: String },

    /// A value parsed but is not acceptable (names the dotted key).
    #[error("invalid `{key}`: {reason}")]
    Invalid { key: String, reason: String },

    /// A file could not be read or written.
    // The cause is in the message, not a `source()`: `main` prints the whole chain, which
    // would repeat it.
    #[error("{action} {path}: {cause}")]
    Io { action: &'static str, path: PathBuf, cause: std::io::Error },

    /// An output could not be produced (plotting, serialisation).
    #[error("cannot write {path}: {reason}")]
    Output { path: PathBuf, reason: String },

    /// An input could not be read, or what was read cannot be vouched for (a store's
    /// missing or corrupt chunk).
    #[error("cannot read {path}: {reason}")]
    Input { path: PathBuf, reason: String },

    /// The output folder cannot take a result (a file, foreign files, no name).
    #[error("output folder {path} {reason}")]
    OutputFolder { path: PathBuf, reason: String },

    /// The result folder was committed, but some late products (figures) failed.
    #[error("wrote {dir} without {failed}")]
    Incomplete { dir: PathBuf, failed: String },

    /// A size the run would need exceeds what it may use (memory, a format's limit).
    #[error("{what} needs about {need} ({limit}): {advice}")]
    TooLarge { what: String, need: String, limit: String, advice: String },

    /// Standard output was closed by its reader (a pipe into `head`): the binary ends
    /// quietly with exit code 0, as other command-line tools do.
    #[error("standard output closed")]
    ClosedOutput,

    /// No usable GPU adapter, or a GPU operation failed.
    #[error("gpu: {0}")]
    Gpu(String),

    /// A sharded sweep's folder cannot take this shard, or is not complete (`sweep::shard`).
    #[error("sharded sweep {dir}: {reason}")]
    Shards { dir: PathBuf, reason: String },

    /// A numerical procedure failed (singular matrix, no convergence).
    #[error("numerical failure: {0}")]
    Numerical(String),
}

impl Error {
    /// Shorthand for a validation failure on a dotted config key.
    pub fn invalid(key: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::Invalid { key: key.into(), reason: reason.into() }
    }
}

impl Error {
    /// The same validation failure reported under another key (e.g. a CLI flag name).
    pub fn rekey(self, key: &str) -> Self {
        match self {
            Error::Invalid { reason, .. } => Error::Invalid { key: key.to_string(), reason },
            other => other,
        }
    }
}

/// Result alias used throughout the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;
