//! A trained model as the loop's forward kinematics (`--fk FILE.fkm`).
//!
//! Each cycle the model estimates the pose from the measured lengths, at
//! the chosen arithmetic (the core's f32 code, f64, or the integer path on
//! micrometres); [`shoulder_core::Controller::update_learned`] checks the
//! estimate through the IK (RMS leg residual at most [`LearnedLoop::max_rms`],
//! by default [`shoulder_core::fk::VOUCH_RMS`]) and refines one it cannot
//! vouch for by least squares from it; an unusable refined answer is an
//! FK failure like any other (prediction, then a fault after
//! `max_fk_failures`). Decision: refine rather than fault at once, because
//! the refined answer is as good as the least-squares engine's and costs
//! only in the cycles that need it.

use crate::SimError;
use shoulder_core::control::ControlOutput;
use shoulder_core::trajectory::DesiredState;
use shoulder_core::{Controller, LegLengths, Real};
use shoulder_params::fkm::engine::{LearnedEngine, Precision};
use shoulder_params::fkm::model::Model;

/// The model and how to run it.
#[derive(Debug, Clone)]
pub struct LearnedLoop {
    /// The trained model (checked against the run's geometry by the caller,
    /// `shoulder_params::fkm::load_for`).
    pub model: Model,
    /// Its arithmetic.
    pub precision: Precision,
    /// RMS leg residual (m) up to which an estimate is used as it is.
    pub max_rms: f64,
    /// Gauss-Newton steps applied to every estimate (0: only to those that
    /// cannot be vouched for): the learned-plus-refined FK.
    pub refine_steps: u8,
}

impl LearnedLoop {
    /// `model` in the controller's scalar (`f32` or `f64`), or on the
    /// integer path when `fixed_point`.
    pub fn new(model: Model, controller_f32: bool, fixed_point: bool) -> Self {
        let precision = match (fixed_point, controller_f32) {
            (true, _) => Precision::Fixed,
            (false, true) => Precision::F32,
            (false, false) => Precision::F64,
        };
        LearnedLoop {
            model,
            precision,
            max_rms: shoulder_core::fk::VOUCH_RMS,
            refine_steps: 0,
        }
    }

    /// `anfis 4x3 bell, 81 rules x 3 (f32)`, as the summary names it.
    pub fn label(&self) -> String {
        let refined = match self.refine_steps {
            0 => String::new(),
            k => format!(" + {k} Gauss-Newton steps"),
        };
        format!(
            "{} ({}){refined}",
            self.model.describe(),
            self.precision.as_str()
        )
    }
}

/// The FK stage of a run: the controller's own solver, or a model.
pub(crate) struct LoopFk {
    engine: Option<(LearnedEngine, f64, u8)>,
}

impl LoopFk {
    pub(crate) fn new(learned: Option<&LearnedLoop>) -> Result<Self, SimError> {
        let engine = match learned {
            None => None,
            Some(l) => {
                if !(l.max_rms.is_finite() && l.max_rms > 0.0) {
                    return Err(SimError::Config(
                        "the learned FK's residual threshold must be positive".into(),
                    ));
                }
                let e = LearnedEngine::new(&l.model, l.precision).map_err(|e| {
                    let arg = if l.precision == Precision::Fixed {
                        "--fixed-point"
                    } else {
                        "--fk"
                    };
                    SimError::Config(format!("{arg}: {e}"))
                })?;
                Some((e, l.max_rms, l.refine_steps))
            }
        };
        Ok(LoopFk { engine })
    }

    /// One control cycle through this FK stage.
    pub(crate) fn update<T: Real>(
        &self,
        c: &mut Controller<T>,
        lengths: &LegLengths<T>,
        forces: &[T; 4],
        desired: &DesiredState<T>,
    ) -> ControlOutput<T> {
        match &self.engine {
            None => c.update(lengths, forces, desired),
            Some((e, max_rms, steps)) => {
                let est = e.estimate(lengths);
                c.update_learned(lengths, &est, T::c(*max_rms), *steps, forces, desired)
            }
        }
    }
}
