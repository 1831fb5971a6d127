//! The library's error type. Every variant says when it occurs; scene errors carry the file
//! and line they come from.

use std::path::PathBuf;

/// Result alias for the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Errors of the radiosity library.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A scene file could not be read from disk.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating-system error.
        source: std::io::Error,
    },
    /// A scene file is malformed or holds values that break the physics (NaN coordinates,
    /// indices out of range, reflectance outside [0, 1), negative emission, no faces).
    #[error("{file}:{line}: {message}")]
    Parse {
        /// The file (or built-in scene name).
        file: String,
        /// 1-based line number; 0 when the problem is not tied to one line.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A scene name that is neither a file nor a built-in scene.
    #[error("unknown scene '{name}': not a file, and not one of the built-in scenes ({valid})")]
    UnknownScene {
        /// What was asked for.
        name: String,
        /// The valid built-in names, comma separated.
        valid: String,
    },
    /// A method, solver or option name that does not exist.
    #[error("unknown {kind} '{name}'; valid: {valid}")]
    UnknownName {
        /// What kind of name (form-factor method, solver, ...).
        kind: &'static str,
        /// What was asked for.
        name: String,
        /// The valid names, comma separated.
        valid: String,
    },
    /// An argument out of its valid range.
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    /// A computation whose memory would exceed the configured limit.
    #[error("{what} needs {needed_mib:.0} MiB, above the limit of {limit_mib:.0} MiB; {hint}")]
    TooLarge {
        /// What was to be allocated.
        what: String,
        /// Memory it needs, MiB.
        needed_mib: f64,
        /// The limit, MiB.
        limit_mib: f64,
        /// What to do instead.
        hint: String,
    },
    /// Writing an output failed.
    #[error("cannot write {path}: {message}")]
    Write {
        /// The output file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The caller's [`crate::progress::Progress`] asked to stop (Ctrl-C in Python); the work
    /// was abandoned between batches and nothing was written.
    #[error("cancelled")]
    Cancelled,
}

impl Error {
    /// A parse error at `file:line`.
    pub fn parse(file: impl Into<String>, line: usize, message: impl Into<String>) -> Self {
        Error::Parse {
            file: file.into(),
            line,
            message: message.into(),
        }
    }
}
