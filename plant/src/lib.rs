//! # shoulder-plant
//!
//! The simulated machine of the Hydraulic Shoulder: rigid-body dynamics, the four force-controlled
//! hydraulic drives, and the sensors (sans-I/O).
//!
//! * Mechanics: `M theta_dd = J_theta^T F - V - G - tau_e - tau_f`
//!   ([`Dynamics`]), with optional viscous friction in the actuators
//!   (`tau_f = J_theta^T b l_dot`) and a settable external torque `tau_e`.
//! * Drives, two models ([`PlantModel`]):
//!   - `ForceSource` (the default): each drive closes a force loop, modelled
//!     as a first-order lag `F_dot = (sat(F_cmd) - F) / tau` with the
//!     command saturated at `+-force_limit` (docs/design.md §2: 3 ms,
//!     1200 N);
//!   - `Hydraulic`: servo valve, cylinder, oil, friction and the drive's
//!     own force loop per leg ([`hydraulic`]).
//! * Integration: force source: fixed-step classical RK4 on `(theta,
//!   theta_dot, F)` with the command held over the step (zero-order hold),
//!   10 kHz by default. Hydraulic: `substeps` sub-steps per step, each the
//!   hydraulics' linearly implicit step ([`LegHydraulics::step`]) then
//!   semi-implicit (symplectic) Euler of the mechanics with those forces.
//! * Sensors: LVDT leg lengths and Hall-effect forces, each with seeded
//!   Gaussian noise and then quantised to the sensor resolution.
//!
//! [`Plant::step`] advances one integration step and returns the sensor
//! readings at its end; the controller never sees [`Plant::state`].
//!
//! The controller never needs this crate: it is the machine's stand-in for
//! the simulators (`sim`, `firmware-sim`) and the emulated node image of
//! `firmware/`, which compiles it for the Cortex-M4F beside the controller.
//! `no_std` and allocation-free like `shoulder-core`, on whose dynamics,
//! kinematics and signal types it builds.
#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![deny(missing_docs)]
#![deny(unsafe_code)]
// Index loops over the four legs read like the equations they implement.
#![allow(clippy::needless_range_loop)]
// `!(x > y)` is deliberate throughout: it is true for NaN, which is the point.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod hydraulic;

use crate::hydraulic::{HydraulicError, HydraulicParams, LegHydraulics};
use nalgebra::{Vector3, Vector4};
use shoulder_core::dynamics::{solve_spd, Dynamics, JointState};
use shoulder_core::kinematics::{self, LegLengths, Pose};
use shoulder_core::noise::NoiseRng;
use shoulder_core::real::Real;
pub use shoulder_core::signals::{ForceSetpoints, SensorReadings};

/// Sensor models (docs/design.md §2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorParams {
    /// LVDT resolution (m); 0 switches quantisation off. Default 1 um.
    pub length_resolution: f64,
    /// LVDT noise, standard deviation (m). Default 1 um.
    pub length_noise: f64,
    /// Force sensor resolution (N); 0 switches quantisation off. Default 0.1 N.
    pub force_resolution: f64,
    /// Force sensor noise, standard deviation (N). Default 0.2 N.
    pub force_noise: f64,
    /// Seed of the noise stream.
    pub seed: u64,
}

impl Default for SensorParams {
    fn default() -> Self {
        SensorParams {
            length_resolution: 1e-6,
            length_noise: 1e-6,
            force_resolution: 0.1,
            force_noise: 0.2,
            seed: 1,
        }
    }
}

impl SensorParams {
    /// Ideal sensors: no noise, no quantisation.
    pub fn ideal() -> Self {
        SensorParams {
            length_resolution: 0.0,
            length_noise: 0.0,
            force_resolution: 0.0,
            force_noise: 0.0,
            seed: 1,
        }
    }
}

/// Which model of the drives the plant uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PlantModel {
    /// Ideal force source behind a first-order lag (`force_lag`).
    #[default]
    ForceSource,
    /// Valve-controlled cylinders with the drives' force loops
    /// ([`PlantParams::hydraulic`]).
    Hydraulic,
}

/// Drive and integration parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantParams {
    /// The drive model. Default [`PlantModel::ForceSource`].
    pub model: PlantModel,
    /// The hydraulic legs (used when `model` is `Hydraulic`).
    pub hydraulic: HydraulicParams,
    /// Integration step (s). Default 1e-4 (10 kHz).
    pub dt: f64,
    /// Time constant of each drive's force loop (s); 0 means ideal drives.
    /// Default 3 ms.
    pub force_lag: f64,
    /// Drive force limit (N), symmetric. Default 1200 N.
    pub force_limit: f64,
    /// Viscous friction of each actuator (N s/m). Default 0.
    pub actuator_damping: f64,
    /// Sensor models.
    pub sensors: SensorParams,
}

impl Default for PlantParams {
    fn default() -> Self {
        PlantParams {
            model: PlantModel::ForceSource,
            hydraulic: HydraulicParams::default(),
            dt: 1e-4,
            force_lag: 3e-3,
            force_limit: 1200.0,
            actuator_damping: 0.0,
            sensors: SensorParams::default(),
        }
    }
}

/// Why a set of plant parameters was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlantError {
    /// A parameter is NaN or infinite.
    NotFinite(&'static str),
    /// A parameter that must be positive is not.
    NotPositive(&'static str),
    /// A parameter that must not be negative is.
    Negative(&'static str),
    /// The initial state is not finite.
    BadInitialState,
    /// Parameters that are each valid do not fit together (says which).
    Inconsistent(&'static str),
}

impl core::fmt::Display for PlantError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            PlantError::NotFinite(n) => write!(f, "plant parameter `{n}` is not finite"),
            PlantError::NotPositive(n) => write!(f, "plant parameter `{n}` must be positive"),
            PlantError::Negative(n) => write!(f, "plant parameter `{n}` must not be negative"),
            PlantError::BadInitialState => f.write_str("initial plant state is not finite"),
            PlantError::Inconsistent(m) => write!(f, "plant parameters: {m}"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for PlantError {}

impl From<HydraulicError> for PlantError {
    fn from(e: HydraulicError) -> Self {
        match e {
            HydraulicError::NotFinite(n) => PlantError::NotFinite(n),
            HydraulicError::NotPositive(n) => PlantError::NotPositive(n),
            HydraulicError::Negative(n) => PlantError::Negative(n),
            HydraulicError::Inconsistent(m) => PlantError::Inconsistent(m),
        }
    }
}

impl PlantParams {
    /// Checks every value.
    pub fn validate(&self) -> Result<(), PlantError> {
        let s = &self.sensors;
        let all = [
            ("dt", self.dt),
            ("force_lag", self.force_lag),
            ("force_limit", self.force_limit),
            ("actuator_damping", self.actuator_damping),
            ("length_resolution", s.length_resolution),
            ("length_noise", s.length_noise),
            ("force_resolution", s.force_resolution),
            ("force_noise", s.force_noise),
        ];
        for (n, v) in all {
            if !v.is_finite() {
                return Err(PlantError::NotFinite(n));
            }
        }
        for (n, v) in [("dt", self.dt), ("force_limit", self.force_limit)] {
            if v <= 0.0 {
                return Err(PlantError::NotPositive(n));
            }
        }
        for (n, v) in all.iter().skip(1) {
            if *v < 0.0 {
                return Err(PlantError::Negative(n));
            }
        }
        if self.model == PlantModel::Hydraulic {
            self.hydraulic.validate(self.force_limit, self.dt)?;
        }
        Ok(())
    }

    /// The time constant of a first-order lag that stands for the drives'
    /// force loop (s): `force_lag` for the force source, the linearised
    /// loop's [`HydraulicParams::force_loop_time_constant`] for the
    /// hydraulic model (its measured bandwidth and delay are in
    /// docs/control.md). What a controller's lag compensation and the
    /// supervision's reaction time take as the drive lag.
    pub fn effective_force_lag(&self) -> f64 {
        match self.model {
            PlantModel::ForceSource => self.force_lag,
            PlantModel::Hydraulic => self.hydraulic.force_loop_time_constant(),
        }
    }
}

/// The true state of the simulated machine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantState<T: Real> {
    /// Simulated time (s).
    pub time: f64,
    /// Angles and rates.
    pub joint: JointState<T>,
    /// Forces the drives actually apply (N).
    pub forces: [T; 4],
}

/// Flags the plant raises (sticky until [`Plant::clear_flags`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PlantFlags {
    /// A force command beyond the limit was clipped.
    pub command_saturated: bool,
    /// A non-finite force command was replaced by zero.
    pub invalid_command: bool,
    /// The platform left the workspace cube.
    pub left_workspace: bool,
    /// The integration produced a non-finite state; the state was frozen.
    pub diverged: bool,
}

/// The simulated shoulder. See the module documentation.
#[derive(Debug, Clone)]
pub struct Plant<T: Real> {
    dynamics: Dynamics<T>,
    params: PlantParams,
    state: PlantState<T>,
    external_torque: Vector3<T>,
    rng: NoiseRng,
    flags: PlantFlags,
    steps: u64,
    /// The hydraulic legs, when the model is hydraulic.
    legs: Option<[LegHydraulics; 4]>,
    /// Sub-steps between two updates of the drives' force loops.
    drive_every: u32,
}

/// Derivative of the integrated state `(theta, theta_dot, F)`.
type Deriv<T> = (Vector3<T>, Vector3<T>, Vector4<T>);

impl<T: Real> Plant<T> {
    /// A plant at rest at `theta0` with the drives applying zero force.
    pub fn new(
        dynamics: Dynamics<T>,
        params: PlantParams,
        theta0: Vector3<T>,
    ) -> Result<Self, PlantError> {
        params.validate()?;
        if !theta0.iter().all(|x| x.finite()) {
            return Err(PlantError::BadInitialState);
        }
        Ok(Plant {
            dynamics,
            params,
            state: PlantState {
                time: 0.0,
                joint: JointState::at_rest(theta0),
                forces: [T::zero(); 4],
            },
            external_torque: Vector3::zeros(),
            rng: NoiseRng::new(params.sensors.seed),
            flags: PlantFlags::default(),
            steps: 0,
            legs: match params.model {
                PlantModel::ForceSource => None,
                PlantModel::Hydraulic => Some([LegHydraulics::new(&params.hydraulic, 0.0); 4]),
            },
            drive_every: params.hydraulic.substeps_per_drive_update(params.dt),
        })
    }

    /// Starts the drives already applying `forces` (clipped to the limit),
    /// e.g. the gravity-holding forces of the initial pose.
    pub fn set_forces(&mut self, forces: &ForceSetpoints<T>) {
        let (f, _, _) = self.clip(forces);
        self.state.forces = f.into();
        if let Some(legs) = &mut self.legs {
            let hp = &self.params.hydraulic;
            for (leg, fi) in legs.iter_mut().zip(f.iter()) {
                *leg = LegHydraulics::new(hp, fi.to_f64());
            }
        }
    }

    /// The hydraulic legs' states (chamber pressures, spools, drives), or
    /// `None` for the force-source model.
    pub fn hydraulics(&self) -> Option<&[LegHydraulics; 4]> {
        self.legs.as_ref()
    }

    /// Replaces the hydraulic legs' states (e.g. to linearise the loop by
    /// finite differences); ignored (and `false` returned) for the
    /// force-source model or when a pressure or spool value is not finite.
    pub fn set_hydraulics(&mut self, legs: [LegHydraulics; 4]) -> bool {
        let finite = legs.iter().all(|l| {
            [l.pa, l.pb, l.xv, l.xv_dot, l.u, l.integral]
                .iter()
                .all(|x| x.is_finite())
        });
        match &mut self.legs {
            Some(own) if finite => {
                *own = legs;
                true
            }
            _ => false,
        }
    }

    /// Places the machine at `joint` (angles and rates); ignored (and
    /// `false` returned) when not finite.
    pub fn set_joint_state(&mut self, joint: JointState<T>) -> bool {
        if joint.is_finite() {
            self.state.joint = joint;
            true
        } else {
            false
        }
    }

    /// Sets the external torque `tau_e` (N m, generalised, on the angles).
    /// Non-finite values are ignored.
    pub fn set_external_torque(&mut self, tau_e: Vector3<T>) {
        if tau_e.iter().all(|x| x.finite()) {
            self.external_torque = tau_e;
        }
    }

    /// The true state (for logging and tests; the controller must not use it).
    pub fn state(&self) -> &PlantState<T> {
        &self.state
    }

    /// The dynamic model of the plant.
    pub fn dynamics(&self) -> &Dynamics<T> {
        &self.dynamics
    }

    /// The parameters.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// Flags raised so far.
    pub fn flags(&self) -> PlantFlags {
        self.flags
    }

    /// Clears the flags.
    pub fn clear_flags(&mut self) {
        self.flags = PlantFlags::default();
    }

    /// Integration steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    fn clip(&self, cmd: &ForceSetpoints<T>) -> (Vector4<T>, bool, bool) {
        let lim = T::c(self.params.force_limit);
        let mut out = Vector4::zeros();
        let (mut sat, mut bad) = (false, false);
        for i in 0..4 {
            let f = cmd.0[i];
            out[i] = if !f.finite() {
                bad = true;
                T::zero()
            } else if f > lim {
                sat = true;
                lim
            } else if f < -lim {
                sat = true;
                -lim
            } else {
                f
            };
        }
        (out, sat, bad)
    }

    fn derivative(
        &self,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        forces: &Vector4<T>,
        cmd: &Vector4<T>,
    ) -> Deriv<T> {
        let joint = JointState {
            theta: *theta,
            theta_dot: *theta_dot,
        };
        let t = self.dynamics.terms(&joint);
        let jt = t.j_theta.transpose();
        let mut tau = jt * forces - t.v - t.g - self.external_torque;
        if self.params.actuator_damping > 0.0 {
            let l_dot = t.j_theta * theta_dot;
            tau -= jt * l_dot * T::c(self.params.actuator_damping);
        }
        let theta_dd = solve_spd(&t.m, &tau);
        let f_dot = if self.params.force_lag > 0.0 {
            (cmd - forces) * T::c(1.0 / self.params.force_lag)
        } else {
            Vector4::zeros()
        };
        (*theta_dot, theta_dd, f_dot)
    }

    /// Advances one integration step with `setpoints` held, and returns the
    /// sensor readings at the end of the step.
    pub fn step(&mut self, setpoints: &ForceSetpoints<T>) -> SensorReadings<T> {
        self.integrate(setpoints);
        self.read_sensors()
    }

    /// Advances `n` integration steps with `setpoints` held (one control
    /// period when `n = period / dt`), and returns the readings at the end.
    pub fn advance(&mut self, setpoints: &ForceSetpoints<T>, n: u32) -> SensorReadings<T> {
        for _ in 0..n {
            self.integrate(setpoints);
        }
        self.read_sensors()
    }

    fn integrate(&mut self, setpoints: &ForceSetpoints<T>) {
        let (cmd, sat, bad) = self.clip(setpoints);
        self.flags.command_saturated |= sat;
        self.flags.invalid_command |= bad;
        if let Some(legs) = self.legs {
            self.integrate_hydraulic(&cmd, legs);
            return;
        }
        let h = T::c(self.params.dt);
        let half = h * T::c(0.5);
        let th = self.state.joint.theta;
        let om = self.state.joint.theta_dot;
        let f = if self.params.force_lag > 0.0 {
            Vector4::from(self.state.forces)
        } else {
            cmd
        };
        let k1 = self.derivative(&th, &om, &f, &cmd);
        let k2 = self.derivative(
            &(th + k1.0 * half),
            &(om + k1.1 * half),
            &(f + k1.2 * half),
            &cmd,
        );
        let k3 = self.derivative(
            &(th + k2.0 * half),
            &(om + k2.1 * half),
            &(f + k2.2 * half),
            &cmd,
        );
        let k4 = self.derivative(&(th + k3.0 * h), &(om + k3.1 * h), &(f + k3.2 * h), &cmd);
        let sixth = h / T::c(6.0);
        let two = T::c(2.0);
        let th_n = th + (k1.0 + k2.0 * two + k3.0 * two + k4.0) * sixth;
        let om_n = om + (k1.1 + k2.1 * two + k3.1 * two + k4.1) * sixth;
        let f_n = if self.params.force_lag > 0.0 {
            f + (k1.2 + k2.2 * two + k3.2 * two + k4.2) * sixth
        } else {
            cmd
        };
        let finite = th_n.iter().all(|x| x.finite())
            && om_n.iter().all(|x| x.finite())
            && f_n.iter().all(|x| x.finite());
        if !finite {
            self.flags.diverged = true;
            return;
        }
        self.accept(th_n, om_n, f_n);
    }

    /// Takes the new state of a step and checks the workspace.
    fn accept(&mut self, th_n: Vector3<T>, om_n: Vector3<T>, f_n: Vector4<T>) {
        self.state.joint.theta = th_n;
        self.state.joint.theta_dot = om_n;
        self.state.forces = f_n.into();
        self.steps += 1;
        self.state.time = self.steps as f64 * self.params.dt;
        let pose = Pose::from_vector(&th_n);
        if !kinematics::in_workspace(self.dynamics.geometry(), &pose) {
            self.flags.left_workspace = true;
        }
    }

    /// One plant step with the hydraulic legs: `substeps` sub-steps of the
    /// legs (pressures, spools, drives) and of the mechanics. `legs` is a
    /// copy, committed only when the step stays finite.
    fn integrate_hydraulic(&mut self, cmd: &Vector4<T>, mut legs: [LegHydraulics; 4]) {
        let hp = self.params.hydraulic;
        let h = self.params.dt / hp.substeps as f64;
        let ht = T::c(h);
        let mut th = self.state.joint.theta;
        let mut om = self.state.joint.theta_dot;
        let mut f = Vector4::zeros();
        for _ in 0..hp.substeps {
            let t = self.dynamics.terms(&JointState {
                theta: th,
                theta_dot: om,
            });
            let l_dot = t.j_theta * om;
            let pose = Pose::from_vector(&th);
            let l = kinematics::inverse_kinematics(self.dynamics.geometry(), &pose);
            for i in 0..4 {
                let v = l_dot[i].to_f64();
                let x = hp.piston_position(l.0[i].to_f64());
                legs[i].step(&hp, cmd[i].to_f64(), x, v, h, self.drive_every);
                f[i] = T::c(legs[i].leg_force(&hp, v));
            }
            let jt = t.j_theta.transpose();
            let mut tau = jt * f - t.v - t.g - self.external_torque;
            if self.params.actuator_damping > 0.0 {
                tau -= jt * l_dot * T::c(self.params.actuator_damping);
            }
            om += solve_spd(&t.m, &tau) * ht;
            th += om * ht;
        }
        let finite = th.iter().all(|x| x.finite())
            && om.iter().all(|x| x.finite())
            && f.iter().all(|x| x.finite());
        if !finite {
            self.flags.diverged = true;
            return;
        }
        self.legs = Some(legs);
        self.accept(th, om, f);
    }

    /// Samples every sensor at the current state (draws fresh noise).
    pub fn read_sensors(&mut self) -> SensorReadings<T> {
        let s = self.params.sensors;
        let pose = self.state.joint.pose();
        let l = kinematics::inverse_kinematics(self.dynamics.geometry(), &pose);
        let mut lengths = [T::zero(); 4];
        let mut forces = [T::zero(); 4];
        for i in 0..4 {
            let noisy = l.0[i].to_f64() + s.length_noise * self.noise(s.length_noise);
            lengths[i] = T::c(quantise(noisy, s.length_resolution));
            let f = self.state.forces[i].to_f64() + s.force_noise * self.noise(s.force_noise);
            forces[i] = T::c(quantise(f, s.force_resolution));
        }
        SensorReadings {
            time: self.state.time,
            lengths: LegLengths(lengths),
            forces,
        }
    }

    /// A standard normal sample, or 0 (without drawing) when `sigma` is 0.
    fn noise(&mut self, sigma: f64) -> f64 {
        if sigma > 0.0 {
            self.rng.gaussian()
        } else {
            0.0
        }
    }
}

/// Rounds `x` to the nearest multiple of `resolution` (0: unchanged).
pub fn quantise(x: f64, resolution: f64) -> f64 {
    if resolution > 0.0 {
        libm::round(x / resolution) * resolution
    } else {
        x
    }
}
