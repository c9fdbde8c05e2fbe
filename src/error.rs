//! The library's error type: one variant per kind of failure a user can cause or meet.

use std::path::PathBuf;

/// Errors returned by the needleplan library.
///
/// Each message names the problem and the thing it concerns (file, key, label) in one
/// line, so the binary can print it as `error: ...` without further context.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Reading or writing a file failed at the operating-system level. The cause is
    /// part of the message and deliberately not a `#[source]`, so that error chains
    /// (`{:#}`) print it once.
    #[error("{path}: {cause}")]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
    /// A NIfTI file is malformed, truncated or unsupported.
    #[error("{path}: {msg}")]
    Nifti { path: PathBuf, msg: String },
    /// A scenario file or value is invalid.
    #[error("scenario: {0}")]
    Scenario(String),
    /// A parameter is outside its allowed range.
    #[error("invalid parameter {name}: {msg}")]
    Param { name: &'static str, msg: String },
    /// No usable GPU adapter or device.
    #[error("GPU: {0}")]
    Gpu(String),
    /// Anything else the planner cannot do with the given input.
    #[error("{0}")]
    Input(String),
    /// A run was stopped through its [`crate::sweep::Control`] before it finished
    /// (what it had finished is kept, as after a kill).
    #[error("cancelled")]
    Cancelled,
}

impl Error {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            cause: source,
        }
    }
    pub(crate) fn nifti(path: impl Into<PathBuf>, msg: impl Into<String>) -> Self {
        Error::Nifti {
            path: path.into(),
            msg: msg.into(),
        }
    }
}

/// Result alias for the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;
