//! The shoulder on the bus: the core's [`Plant`] behind the simulated
//! drives ([`Legs`]) and the core's [`Controller`] tracking a
//! [`Trajectory`] behind the master loop ([`CycleController`]).

use crate::drives::Legs;
use crate::error::{Result, SimError};
use nalgebra::Vector3;
use shoulder_bus::master_loop::{ControlError, CycleController};
use shoulder_canopen::supervision::{ControlFault, LegRateCheck};
use shoulder_core::control::{ControlLaw, Controller, ControllerParams, FkMethod};
use shoulder_core::fk::FkStatus;
use shoulder_core::supervision::MotionSupervisor;
use shoulder_params::Params;

use shoulder_core::distribution::min_two_norm;
use shoulder_core::dynamics::Dynamics;
use shoulder_core::trajectory::{Reference, Trajectory};
use shoulder_core::{kinematics, Geometry, LegLengths, Pose};
use shoulder_params::motion::Motion;
use shoulder_plant::{ForceSetpoints, Plant, PlantParams};

/// The fastest a leg of this machine can move (m/s): a reading that
/// changes faster is a sensor fault ([`LegRateCheck`]). The sample
/// trajectory needs well under 0.1 m/s; the margin covers the simulated
/// plant catching up after its thread was descheduled (up to 50 ms of
/// motion in one sample, `PlantLegs::advance_to`).
pub const MAX_LEG_RATE: f64 = 2.0;

/// The forces that hold the platform still against gravity at `theta`
/// (minimum 2-norm, `J_theta^T F = G`); zero if the Jacobian is singular.
pub fn gravity_hold(dynamics: &Dynamics<f64>, theta: &Vector3<f64>) -> [f64; 4] {
    let j = kinematics::jacobian_theta(dynamics.geometry(), &Pose::from_vector(theta));
    let g = dynamics.gravity_torque(theta);
    min_two_norm(&j, &g).map_or([0.0; 4], |f| [f[0], f[1], f[2], f[3]])
}

/// The plant as the drives see it.
pub struct PlantLegs {
    plant: Plant<f64>,
    dt: f64,
    /// Largest |theta| component seen (rad).
    pub max_angle: f64,
}

impl PlantLegs {
    /// A plant at rest at `theta0`, its drives already holding it against
    /// gravity.
    pub fn new(dynamics: Dynamics<f64>, params: PlantParams, theta0: Vector3<f64>) -> Result<Self> {
        let hold = gravity_hold(&dynamics, &theta0);
        let mut plant = Plant::new(dynamics, params, theta0).map_err(SimError::Plant)?;
        plant.set_forces(&ForceSetpoints(hold));
        Ok(PlantLegs {
            plant,
            dt: params.dt,
            max_angle: 0.0,
        })
    }

    /// The true orientation now.
    pub fn theta(&self) -> Vector3<f64> {
        self.plant.state().joint.theta
    }
}

impl Legs for PlantLegs {
    fn advance_to(&mut self, t: f64, commands: &[f64; 4]) {
        // The caller's time is a multiple of the step computed in floating
        // point: round, don't truncate 0.9999999 steps to none.
        let steps = ((t - self.plant.state().time) / self.dt + 1e-6).floor();
        if steps >= 1.0 {
            // Cap a stall at 50 ms of simulated time per call (the sim loop
            // asks for one step at a time; this guards other callers).
            let n = steps.min(0.05 / self.dt) as u32;
            self.plant.advance(&ForceSetpoints(*commands), n);
            let th = self.theta();
            self.max_angle = th.iter().fold(self.max_angle, |m, x| m.max(x.abs()));
        }
    }

    fn sensors(&mut self) -> ([f64; 4], [f64; 4]) {
        let r = self.plant.read_sensors();
        (r.lengths.0, r.forces)
    }

    fn hold_forces(&self) -> Option<[f64; 4]> {
        Some(gravity_hold(self.plant.dynamics(), &self.theta()))
    }

    fn healthy(&self) -> bool {
        !self.plant.flags().diverged
    }
}

/// One cycle of a run: time (s), desired angles, estimated angles (rad),
/// forces sent (N).
pub type CycleRecord = (f64, [f64; 3], [f64; 3], [f64; 4]);

/// The controller tracking a trajectory, plus its record.
pub struct Tracking {
    controller: Controller<f64>,
    trajectory: Motion,
    settle: f64,
    repeat: u32,
    /// Per cycle: time, desired angles, estimated angles, forces sent.
    pub log: Vec<CycleRecord>,
    /// Largest estimate-vs-desired error component (rad) during the run.
    pub max_error: f64,
    /// Sum of squared error norms, for the RMS.
    sq_error: f64,
    /// Cycles where FK fell back to the prediction.
    pub fk_fallbacks: u64,
    keep_log: bool,
    /// The last estimate the controller trusted (for the safe stop's hold).
    last_theta: Option<Vector3<f64>>,
    last_fault: ControlFault,
    rate_check: LegRateCheck<f64>,
    missed: u32,
    saturated: bool,
    last_t: Option<f64>,
    supervisor: Option<MotionSupervisor<f64>>,
    learned: Option<(shoulder_params::fkm::engine::LearnedEngine, f64)>,
    /// Cycles in which a learned estimate was refined (not vouched for).
    pub fk_refined: u64,
}

impl Tracking {
    /// `controller` follows `trajectory` (via points or samples, from its
    /// start time), then holds its end for `settle` s.
    pub fn new(
        controller: Controller<f64>,
        trajectory: impl Into<Motion>,
        settle: f64,
        keep_log: bool,
    ) -> Self {
        Tracking {
            controller,
            trajectory: trajectory.into(),
            settle,
            repeat: 1,
            log: Vec::new(),
            max_error: 0.0,
            sq_error: 0.0,
            fk_fallbacks: 0,
            keep_log,
            last_theta: None,
            last_fault: ControlFault::Other,
            rate_check: LegRateCheck::new(MAX_LEG_RATE, 1e-6),
            missed: 0,
            saturated: false,
            last_t: None,
            supervisor: None,
            learned: None,
            fk_refined: 0,
        }
    }

    /// A trained model as the FK (`host run --fk FILE.fkm`): each estimate
    /// is checked through the IK (RMS leg residual at most `max_rms` m, e.g.
    /// `shoulder_core::fk::VOUCH_RMS`) and refined by least squares when
    /// it cannot be vouched for (`Controller::update_learned`).
    pub fn with_learned(
        mut self,
        engine: shoulder_params::fkm::engine::LearnedEngine,
        max_rms: f64,
    ) -> Self {
        self.learned = Some((engine, max_rms));
        self
    }

    /// Every cycle also checked by `supervisor` (from the measured lengths,
    /// the desired pose and the computed setpoints): a violation stops the
    /// run safely as a [`ControlFault::Motion`].
    pub fn supervised(mut self, supervisor: MotionSupervisor<f64>) -> Self {
        self.supervisor = Some(supervisor);
        self
    }

    /// Runs the trajectory `n` times back to back (it must end where it
    /// starts, as the sample trajectory does).
    pub fn repeat(mut self, n: u32) -> Self {
        self.repeat = n.max(1);
        self
    }

    /// The last pose estimate the controller trusted.
    pub fn last_theta(&self) -> Option<Vector3<f64>> {
        self.last_theta
    }

    /// The controller.
    pub fn controller(&self) -> &Controller<f64> {
        &self.controller
    }

    /// The trajectory's duration (s).
    fn span(&self) -> f64 {
        self.trajectory.end_time() - self.trajectory.start_time()
    }

    /// RMS of the error norm over the cycles run (rad).
    pub fn rms_error(&self, cycles: u64) -> f64 {
        if cycles == 0 {
            0.0
        } else {
            (self.sq_error / cycles as f64).sqrt()
        }
    }
}

impl CycleController for Tracking {
    fn duration(&self) -> f64 {
        self.span() * self.repeat as f64 + self.settle
    }

    fn update(
        &mut self,
        t: f64,
        lengths: &[f64; 4],
        forces: &[f64; 4],
    ) -> std::result::Result<[f64; 4], ControlError> {
        let span = self.span();
        let lap = (t / span).floor().min(self.repeat as f64 - 1.0).max(0.0);
        let desired = self
            .trajectory
            .desired(self.trajectory.start_time() + (t - lap * span));
        // The drives sampled at the SYNCs: the time between two samples is
        // the time between their SYNCs (a stalled master sends a SYNC late
        // without missing a cycle), at least the periods elapsed.
        let periods = self.controller.params().period * (self.missed as f64 + 1.0);
        let dt = self.last_t.map_or(periods, |l| (t - l).max(periods));
        self.last_t = Some(t);
        self.missed = 0;
        if let Err(f) = self.rate_check.check(lengths, dt) {
            self.last_fault = f;
            return Err(ControlError::ImplausibleLengths { t });
        }
        let l = LegLengths(*lengths);
        let out = match &self.learned {
            None => self.controller.update(&l, forces, &desired),
            Some((engine, max_rms)) => {
                let est = engine.estimate(&l);
                self.controller
                    .update_learned(&l, &est, *max_rms, 0, forces, &desired)
            }
        };
        self.fk_refined += out.status.fk_refined as u64;
        if out.status.fault {
            self.last_fault = if out.status.fk != FkStatus::Ok && out.status.fk_fallback {
                ControlFault::Fk(out.status.fk)
            } else {
                ControlFault::NonFinite
            };
            return Err(ControlError::Controller {
                t,
                fk: out.status.fk,
                fallback: out.status.fk_fallback,
            });
        }
        if let Some(sup) = self.supervisor.as_mut() {
            if let Err(fault) = sup.check(&LegLengths(*lengths), dt, &desired, &out.setpoints.0) {
                self.last_fault = ControlFault::Motion(fault);
                return Err(ControlError::Motion { t, fault });
            }
        }
        self.fk_fallbacks += out.status.fk_fallback as u64;
        self.saturated = out.status.saturated;
        if !out.status.fk_fallback && out.estimate.theta.iter().all(|x| x.is_finite()) {
            self.last_theta = Some(out.estimate.theta);
        }
        let e = desired.theta - out.estimate.theta;
        self.max_error = e.iter().fold(self.max_error, |m, x| m.max(x.abs()));
        self.sq_error += e.norm_squared();
        if self.keep_log {
            let d = desired.theta;
            let s = out.estimate.theta;
            self.log
                .push((t, [d[0], d[1], d[2]], [s[0], s[1], s[2]], out.setpoints.0));
        }
        Ok(out.setpoints.0)
    }

    fn missed_cycle(&mut self) {
        self.missed += 1;
        self.controller.cycle_missed();
    }

    fn hold_forces(&self) -> Option<[f64; 4]> {
        let theta = self.last_theta?;
        let f = gravity_hold(self.controller.model(), &theta);
        f.iter().all(|x| x.is_finite()).then_some(f)
    }

    fn fault_kind(&self) -> ControlFault {
        self.last_fault
    }

    fn saturated(&self) -> bool {
        self.saturated
    }
}

/// Everything `run` and `sim` build from the parameter file.
pub struct ShoulderModel {
    /// Geometry.
    pub geometry: Geometry<f64>,
    /// The machine's dynamics (the simulated plant).
    pub dynamics: Dynamics<f64>,
    /// The controller's nominal model (`[control] model_error` applied).
    pub nominal: Dynamics<f64>,
    /// Drives, integrator, sensors (`[plant]`, `[sensors]`).
    pub plant: PlantParams,
    /// Controller settings (`[control]`, `[fk]`); law, FK engine and period
    /// are set per run.
    pub control: ControllerParams<f64>,
    /// The parameter file (for the motion supervisor at a run's rate).
    params: Params,
}

impl ShoulderModel {
    /// The machine of the parameter file.
    pub fn from_params(params: &Params) -> Result<Self> {
        let geometry = params.geometry::<f64>()?;
        let dynamics = params.dynamics::<f64>()?;
        let nominal = Dynamics::new(
            geometry,
            &params.dynamics_params().scaled(params.control.model_error),
        )
        .map_err(SimError::NominalModel)?;
        Ok(ShoulderModel {
            geometry,
            dynamics,
            nominal,
            plant: params.plant_params(),
            control: params.controller_params(),
            params: params.clone(),
        })
    }

    /// The motion supervisor (`[supervision]`) at `rate_hz`.
    pub fn supervisor(&self, rate_hz: f64) -> Result<MotionSupervisor<f64>> {
        self.params
            .motion_supervisor(rate_hz)
            .map_err(SimError::Supervision)
    }

    /// A controller at `rate_hz` with `law` and `fk`.
    pub fn controller(
        &self,
        law: ControlLaw,
        fk: FkMethod,
        rate_hz: f64,
    ) -> Result<Controller<f64>> {
        let params = ControllerParams {
            law,
            fk,
            period: 1.0 / rate_hz,
            ..self.control
        };
        Controller::new(self.nominal, params).map_err(SimError::Controller)
    }

    /// The sample trajectory.
    pub fn sample_trajectory(&self) -> Result<Trajectory<f64>> {
        shoulder_core::trajectory::samples::tracking(&self.geometry).map_err(SimError::Trajectory)
    }
}
