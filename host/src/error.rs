//! The host's error type: one variant per kind of outside input that can be
//! wrong, each printed as one line by the binary.

use std::path::PathBuf;

/// Everything that can go wrong in the host, with context.
#[derive(Debug, thiserror::Error)]
pub enum HostError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A parameter file is not valid TOML or has unknown or mistyped keys.
    #[error("{path}: {message}")]
    ParamSyntax {
        /// The file.
        path: PathBuf,
        /// What the TOML parser said (first line).
        message: String,
    },
    /// A parameter file parses but describes an impossible machine.
    #[error("{path}: {message}")]
    ParamValue {
        /// The file (or `<defaults>`).
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A command-line value that clap accepted but that is wrong.
    #[error("invalid argument {arg}: {message}")]
    Argument {
        /// The argument.
        arg: &'static str,
        /// What is wrong.
        message: String,
    },
    /// A CAN transport error.
    #[error(transparent)]
    Bus(#[from] crate::can::BusError),
    /// Anything else, already formatted.
    #[error("{0}")]
    Other(String),
}

impl HostError {
    /// Shorthand for [`HostError::Argument`].
    pub fn arg(arg: &'static str, message: impl Into<String>) -> Self {
        HostError::Argument {
            arg,
            message: message.into(),
        }
    }
}

/// Result with [`HostError`].
pub type Result<T> = std::result::Result<T, HostError>;
