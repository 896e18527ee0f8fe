//! The simulation's error type.

use shoulder_bus::clock::ClockError;
use shoulder_bus::master_loop::LoopError;
use shoulder_bus::BusError;
use shoulder_core::control::ControllerError;
use shoulder_core::dynamics::DynamicsError;
use shoulder_core::trajectory::TrajectoryError;
use shoulder_params::ParamsError;
use shoulder_plant::PlantError;

/// What can stop the simulated shoulder from starting or running.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The parameter file describes an impossible machine.
    #[error(transparent)]
    Params(#[from] ParamsError),
    /// A simulation setting out of its range (the message names it).
    #[error("simulation: {0}")]
    Config(String),
    /// A command-line value out of its range.
    #[error("invalid argument {arg}: {message}")]
    Argument {
        /// The argument.
        arg: &'static str,
        /// What is wrong.
        message: String,
    },
    /// The clock could not be started.
    #[error(transparent)]
    Clock(#[from] ClockError),
    /// The transport failed.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// The nominal (controller's) dynamic model is impossible.
    #[error("[dynamics] nominal model: {0}")]
    NominalModel(DynamicsError),
    /// The plant could not be built.
    #[error("plant: {0}")]
    Plant(PlantError),
    /// The controller could not be built.
    #[error("[control] {0}")]
    Controller(ControllerError),
    /// The motion limits are not usable at this rate.
    #[error("[supervision] {0}")]
    Supervision(shoulder_core::supervision::SupervisionError),
    /// The trajectory is impossible.
    #[error("trajectory: {0:?}")]
    Trajectory(TrajectoryError),
    /// A trajectory the machine refuses to follow (it leaves the workspace).
    #[error("{0}")]
    TrajectoryRejected(TrajectoryError),
    /// The plant's state went non-finite or left any plausible range.
    #[error("simulation: the plant diverged at t = {t:.4} s (plant time, {slipped:.3} s slipped); stopped")]
    Diverged {
        /// Plant time, s.
        t: f64,
        /// Plant time lost to a slow machine, s.
        slipped: f64,
    },
    /// The plant step is not a whole number of nanoseconds (lockstep).
    #[error("lockstep: the plant step {step} s is not a whole number of nanoseconds")]
    StepNotWholeNs {
        /// The step, s.
        step: f64,
    },
    /// A lockstep run must start on a clock at 0.
    #[error("lockstep: the clock of a new run must be at 0")]
    ClockNotAtZero,
    /// The master loop could not run.
    #[error(transparent)]
    Loop(#[from] LoopError),
    /// The simulation thread panicked.
    #[error("simulation thread panicked")]
    ThreadPanicked,
    /// The bus observer thread of a campaign run panicked.
    #[error("observer thread panicked")]
    ObserverPanicked,
}

/// Result with [`SimError`].
pub type Result<T> = std::result::Result<T, SimError>;
