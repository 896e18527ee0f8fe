//! The host's error type: the library crates' errors, and the CLI's own
//! argument errors, each printed as one line by the binary.

use std::path::PathBuf;

/// Everything that can go wrong in a `host` command, with context.
#[derive(Debug, thiserror::Error)]
pub enum HostError {
    /// A file could not be written (an output of the command).
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A command-line value that clap accepted but that is wrong.
    #[error("invalid argument {arg}: {message}")]
    Argument {
        /// The argument.
        arg: &'static str,
        /// What is wrong.
        message: String,
    },
    /// An input or output file that cannot be used.
    #[error(transparent)]
    File(#[from] shoulder_params::FileError),
    /// The parameter file.
    #[error(transparent)]
    Params(#[from] shoulder_params::ParamsError),
    /// A CAN transport error.
    #[error(transparent)]
    Bus(#[from] shoulder_bus::BusError),
    /// A candump log that cannot be used.
    #[error(transparent)]
    Log(#[from] shoulder_bus::candump::LogFileError),
    /// The master loop.
    #[error(transparent)]
    Loop(#[from] shoulder_bus::master_loop::LoopError),
    /// The clock or the real-time settings.
    #[error(transparent)]
    Clock(#[from] shoulder_bus::clock::ClockError),
    /// An SDO transfer or an NMT command of the bring-up tools.
    #[error(transparent)]
    Tool(#[from] shoulder_bus::sdo_tool::ToolError),
    /// The simulated shoulder or the campaign.
    #[error(transparent)]
    Sim(#[from] shoulder_sim::SimError),
    /// The bring-up procedure could not run (a failed stage is a
    /// [`HostError::Check`]).
    #[error(transparent)]
    Bringup(shoulder_sim::bringup::BringupError),
    /// Training, model files, export, evaluation.
    #[error(transparent)]
    Train(#[from] shoulder_train::TrainError),
    /// A model file or a model (`shoulder_params::fkm`).
    #[error(transparent)]
    Model(#[from] shoulder_params::fkm::ModelError),
    /// A frame that cannot be encoded.
    #[error("{0}")]
    Encode(shoulder_canopen::EncodeError),
    /// The robust-stability check could not be evaluated.
    #[error("robust check: {0}")]
    Robust(shoulder_params::robust::RobustError),
    /// A trajectory file that cannot be read, parsed, built, or run on
    /// this machine.
    #[error(transparent)]
    TrajectoryFile(#[from] shoulder_params::trajectory_csv::TrajectoryFileError),
    /// The sample trajectory is impossible for this geometry.
    #[error("trajectory: {0}")]
    Trajectory(shoulder_core::trajectory::TrajectoryError),
    /// An input file line that is not valid.
    #[error("{}:{line}: {message}", path.display())]
    Line {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A worker thread of the command panicked.
    #[error("{0} thread panicked")]
    ThreadPanicked(&'static str),
    /// The operator stopped the command by a signal; every output was
    /// written. Exit code 128 + the signal ([`HostError::exit_code`]).
    #[error("stopped by the operator ({}): {detail}", shoulder_bus::signals::name(*signal))]
    Interrupted {
        /// The signal.
        signal: i32,
        /// What was done.
        detail: String,
    },
    /// A check the command makes failed (e.g. campaign scenarios failed, a
    /// decoded log does not check out); the message says which.
    #[error("{0}")]
    Check(String),
}

impl HostError {
    /// The process exit code for this error: 128 + the signal for an
    /// operator stop (130 for SIGINT, 143 for SIGTERM, 129 for SIGHUP),
    /// 1 for everything else (clap's own usage errors exit with 2).
    pub fn exit_code(&self) -> u8 {
        match self {
            HostError::Interrupted { signal, .. } => (128 + signal).clamp(1, 255) as u8,
            _ => 1,
        }
    }

    /// Shorthand for [`HostError::Argument`].
    pub fn arg(arg: &'static str, message: impl Into<String>) -> Self {
        HostError::Argument {
            arg,
            message: message.into(),
        }
    }
}

impl From<shoulder_sim::bringup::BringupError> for HostError {
    /// An operator stop keeps its exit code (128 + signal) and an option
    /// its `invalid argument` form.
    fn from(e: shoulder_sim::bringup::BringupError) -> Self {
        use shoulder_sim::bringup::BringupError as B;
        match e {
            B::Interrupted { signal, detail } => HostError::Interrupted { signal, detail },
            B::Argument { arg, message } => HostError::Argument { arg, message },
            other => HostError::Bringup(other),
        }
    }
}

/// Result with [`HostError`].
pub type Result<T> = std::result::Result<T, HostError>;
