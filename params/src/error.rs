//! The errors of reading outside files and parameter files: each names the
//! file, and prints as one line.

use std::path::PathBuf;

/// A file from outside that cannot be used, with context.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// An output path that cannot be written (checked before the command
    /// does its work).
    #[error("{path}: cannot write the output: {message}")]
    Output {
        /// The output file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// The file is larger than any valid file of its kind.
    #[error("{path}: too large for a {what} (more than {limit} bytes)")]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// What kind of file it should have been.
        what: String,
        /// The size limit of that kind, bytes.
        limit: u64,
    },
    /// The file is not UTF-8 text.
    #[error(
        "{origin}:{line}: not UTF-8 text (bad byte 0x{byte:02x} at offset {offset}): not a {what}?"
    )]
    NotText {
        /// The file (or another origin of the text).
        origin: String,
        /// 1-based line of the first bad byte.
        line: usize,
        /// Byte offset of the first bad byte.
        offset: usize,
        /// The bad byte.
        byte: u8,
        /// What kind of file it should have been.
        what: String,
    },
}

/// A parameter file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ParamsError {
    /// The file could not be read.
    #[error(transparent)]
    File(#[from] FileError),
    /// Not valid TOML, or unknown or mistyped keys.
    #[error("{path}: {message}")]
    Syntax {
        /// The file.
        path: PathBuf,
        /// What the TOML parser said (first line).
        message: String,
    },
    /// The file parses but describes an impossible machine.
    #[error("{path}: {message}")]
    Value {
        /// The file (or `<defaults>`).
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}
