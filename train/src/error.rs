//! The training side's error type.

use shoulder_params::trajectory_csv::TrajectoryFileError;
use shoulder_params::{FileError, ParamsError};
use std::path::PathBuf;

/// What can go wrong in training, model files, export and evaluation.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A training or evaluation setting out of its range (named as the
    /// command-line argument that sets it).
    #[error("invalid argument {arg}: {message}")]
    Argument {
        /// The argument.
        arg: &'static str,
        /// What is wrong.
        message: String,
    },
    /// A file could not be read, or is not text.
    #[error(transparent)]
    File(#[from] FileError),
    /// A file could not be written.
    #[error("{}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The parameters describe an impossible machine.
    #[error(transparent)]
    Params(#[from] ParamsError),
    /// A model file that is not a valid model file (the message quotes it).
    #[error("{origin}: {message}")]
    ModelFile {
        /// The file.
        origin: String,
        /// What is wrong, control characters escaped.
        message: String,
    },
    /// A model trained for another geometry than the parameter file's.
    #[error("{}: the model was trained for a different geometry than the parameter file's [geometry] (pass the --params it was trained with)", path.display())]
    GeometryMismatch {
        /// The model file.
        path: PathBuf,
    },
    /// A model whose contents are inconsistent.
    #[error("invalid model: {0}")]
    InvalidModel(String),
    /// A model that cannot be encoded.
    #[error("cannot encode model: {0}")]
    Encode(String),
    /// A trajectory file that cannot be read or does not parse.
    #[error(transparent)]
    Trajectory(#[from] TrajectoryFileError),
    /// Training could not produce a model from this data.
    #[error("{0}")]
    Training(String),
}

impl TrainError {
    /// Shorthand for [`TrainError::Argument`].
    pub fn arg(arg: &'static str, message: impl Into<String>) -> Self {
        TrainError::Argument {
            arg,
            message: message.into(),
        }
    }
}

/// Result with [`TrainError`].
pub type Result<T> = std::result::Result<T, TrainError>;
