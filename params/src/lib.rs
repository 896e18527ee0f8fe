//! # shoulder-params
//!
//! The parameter file (TOML): every parameter of the machine in one place,
//! turned into the core's parameter structs; [`files`], the guarded
//! reading of every file the tools take from outside; and
//! [`trajectory_csv`], the one parser of trajectory CSV files; [`motion`],
//! the reference motion a file describes and its check against the machine.
//!
//! `host params` prints the defaults; any section or key may be left out and
//! takes its default. Unknown keys are an error (a typo must not silently
//! fall back to a default). Sections are added by the modules that own them.

#![deny(missing_docs)]
// `!(x > y)` is deliberate: it is true for NaN, which is the point.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod bus;
pub mod error;
pub mod files;
pub mod fkm;
pub mod hydraulic;
pub mod margins;
pub mod motion;
pub mod motion_check;
pub mod multisine;
pub mod robust;
pub mod trajectory_csv;

pub use error::{FileError, ParamsError};
pub use hydraulic::{HydraulicSection, PayloadSection, PlantModelSetting};

/// Result with [`ParamsError`].
pub type Result<T> = std::result::Result<T, ParamsError>;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use shoulder_core::control::{ControlLaw, ControllerParams, FkMethod};
use shoulder_core::distribution::{DistributionMode, DistributionOptions};
use shoulder_core::dynamics::{Dynamics, DynamicsParams};
use shoulder_core::fk::FkOptions;
use shoulder_core::geometry::GeometryParams;
use shoulder_core::supervision::{MotionSupervisor, SupervisionError, SupervisionParams};
use shoulder_core::Geometry;
use shoulder_plant::{PlantParams, SensorParams};
use std::path::{Path, PathBuf};

/// `[geometry]`: docs/design.md §1, metres and radians.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GeometrySection {
    /// Distance from C to each base point (m).
    pub lb: f64,
    /// Distance from C to the platform centre C1 (m).
    pub lp: f64,
    /// Half distance between P1 and P2 (m).
    pub ld: f64,
    /// Offset of P1, P2 below C1 (m).
    pub lk: f64,
    /// Angle between C-A4 and y0 (rad).
    pub alpha: f64,
    /// Workspace half-width per angle (rad).
    pub workspace_limit: f64,
}

impl Default for GeometrySection {
    fn default() -> Self {
        let p = GeometryParams::default();
        GeometrySection {
            lb: p.lb,
            lp: p.lp,
            ld: p.ld,
            lk: p.lk,
            alpha: p.alpha,
            workspace_limit: p.workspace_limit,
        }
    }
}

impl GeometrySection {
    /// The core's raw parameter struct.
    pub fn to_core(&self) -> GeometryParams {
        GeometryParams {
            lb: self.lb,
            lp: self.lp,
            ld: self.ld,
            lk: self.lk,
            alpha: self.alpha,
            workspace_limit: self.workspace_limit,
        }
    }
}

/// `[fk]`: tolerances of the forward kinematics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FkSection {
    /// Largest RMS leg residual of consistent lengths (m).
    pub max_residual: f64,
    /// Largest Jacobian condition number of a pose that is not near-singular.
    pub max_condition: f64,
    /// Least-squares iteration limit.
    pub max_iterations: u8,
}

impl Default for FkSection {
    fn default() -> Self {
        let o = FkOptions::<f64>::default();
        FkSection {
            max_residual: o.max_residual,
            max_condition: o.max_condition,
            max_iterations: o.max_iterations,
        }
    }
}

/// `[dynamics]`: inertial parameters (docs/design.md §2), kg, m, kg m^2, m/s^2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DynamicsSection {
    /// Platform mass (kg).
    pub platform_mass: f64,
    /// Platform principal inertia about C1, platform axes (kg m^2).
    pub platform_inertia: [f64; 3],
    /// Mass of each cylinder (kg); 0 allowed.
    pub cylinder_mass: f64,
    /// Cylinder centre of mass from a_i along the leg (m).
    pub cylinder_com: f64,
    /// Mass of each piston rod (kg); 0 allowed.
    pub rod_mass: f64,
    /// Rod centre of mass from P_i along the leg (m).
    pub rod_com: f64,
    /// Gravity along -z0 (m/s^2).
    pub gravity: f64,
}

impl Default for DynamicsSection {
    fn default() -> Self {
        let p = DynamicsParams::default();
        DynamicsSection {
            platform_mass: p.platform_mass,
            platform_inertia: p.platform_inertia,
            cylinder_mass: p.cylinder_mass,
            cylinder_com: p.cylinder_com,
            rod_mass: p.rod_mass,
            rod_com: p.rod_com,
            gravity: p.gravity,
        }
    }
}

impl DynamicsSection {
    /// The core's parameter struct.
    pub fn to_core(&self) -> DynamicsParams {
        DynamicsParams {
            platform_mass: self.platform_mass,
            platform_inertia: self.platform_inertia,
            cylinder_mass: self.cylinder_mass,
            cylinder_com: self.cylinder_com,
            rod_mass: self.rod_mass,
            rod_com: self.rod_com,
            gravity: self.gravity,
            payload: shoulder_core::dynamics::PayloadParams::NONE,
        }
    }
}

/// `[plant]`: the simulated drives and the integrator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlantSection {
    /// `force-source` (a first-order lag) or `hydraulic` (`[hydraulic]`).
    pub model: PlantModelSetting,
    /// Plant step (s): RK4 of the force source, the hydraulics' sub-steps
    /// split it.
    pub dt: f64,
    /// Force-loop time constant of each drive (s); 0 = ideal drives.
    pub force_lag: f64,
    /// Drive force limit (N).
    pub force_limit: f64,
    /// Viscous friction of each actuator (N s/m).
    pub actuator_damping: f64,
}

impl Default for PlantSection {
    fn default() -> Self {
        let p = PlantParams::default();
        PlantSection {
            model: PlantModelSetting::ForceSource,
            dt: p.dt,
            force_lag: p.force_lag,
            force_limit: p.force_limit,
            actuator_damping: p.actuator_damping,
        }
    }
}

/// `[sensors]`: LVDT and force sensor models.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorsSection {
    /// LVDT resolution (m); 0 = no quantisation.
    pub length_resolution: f64,
    /// LVDT noise standard deviation (m).
    pub length_noise: f64,
    /// Force sensor resolution (N); 0 = no quantisation.
    pub force_resolution: f64,
    /// Force sensor noise standard deviation (N).
    pub force_noise: f64,
    /// Seed of the noise stream.
    pub seed: u64,
}

impl Default for SensorsSection {
    fn default() -> Self {
        let s = SensorParams::default();
        SensorsSection {
            length_resolution: s.length_resolution,
            length_noise: s.length_noise,
            force_resolution: s.force_resolution,
            force_noise: s.force_noise,
            seed: s.seed,
        }
    }
}

/// `[control]`: gains, rate and force distribution of the controller.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControlSection {
    /// Position gains Kp (1/s^2), per angle.
    pub kp: [f64; 3],
    /// Velocity gains Kv (1/s), per angle.
    pub kv: [f64; 3],
    /// Control rate (Hz).
    pub rate: f64,
    /// Time constant of the rate estimate's low-pass (s).
    pub velocity_filter: f64,
    /// `min-two-norm` or `min-inf-norm`.
    pub distribution: DistributionSetting,
    /// Internal preload along the null space (N), min-two-norm only.
    pub preload: f64,
    /// Consecutive FK failures tolerated before the controller faults.
    pub max_fk_failures: u16,
    /// Relative error of the controller's model masses and inertias
    /// (0.2 = the nominal model is 20 % heavier than the machine).
    pub model_error: f64,
    /// Lead of the computed-torque feed-forward (s): the drive lag the
    /// controller assumes plus half a period of the hold (0 = off;
    /// docs/control.md, "Delay compensation"). A controller parameter,
    /// not read from `[plant]`.
    pub feedforward_lead: f64,
    /// Correct the computed-torque law's rate estimate for its filter's lag.
    pub rate_lag_compensation: bool,
}

/// The force distribution mode as it appears in the parameter file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum DistributionSetting {
    /// Minimum 2-norm (pseudo-inverse).
    #[default]
    MinTwoNorm,
    /// Minimum infinity norm.
    MinInfNorm,
}

impl Default for ControlSection {
    fn default() -> Self {
        let c = ControllerParams::<f64>::default();
        ControlSection {
            kp: c.kp.into(),
            kv: c.kv.into(),
            rate: 1.0 / c.period,
            velocity_filter: c.velocity_filter,
            distribution: DistributionSetting::MinTwoNorm,
            preload: c.distribution.preload,
            max_fk_failures: c.max_fk_failures,
            model_error: 0.0,
            feedforward_lead: c.feedforward_lead,
            rate_lag_compensation: c.rate_lag_compensation,
        }
    }
}

/// `[supervision]`: the motion limits (docs/reliability.md, "Motion
/// supervision"; [`shoulder_core::supervision::SupervisionParams`] has the
/// defaults and where they come from).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SupervisionSection {
    /// How far beyond `[geometry] workspace_limit` the platform may be once
    /// stopped after a trip (rad).
    pub stop_margin: f64,
    /// Largest angle rate (rad/s).
    pub max_angular_rate: f64,
    /// Largest leg speed (m/s).
    pub max_leg_rate: f64,
    /// Largest tracking error, measured against desired pose (rad).
    pub max_tracking_error: f64,
    /// Largest desired acceleration (rad/s^2).
    pub max_desired_acceleration: f64,
    /// The actuators' stroke `[shortest, longest]` leg length (m).
    pub stroke: [f64; 2],
    /// Consecutive cycles with a force setpoint at the limit tolerated.
    pub saturation_cycles: u16,
    /// Time the holding drives take to stop the platform (s).
    pub hold_time: f64,
    /// Noise allowance of an FK angle between two samples (rad).
    pub angle_resolution: f64,
    /// Noise allowance of a leg length between two samples (m).
    pub length_resolution: f64,
}

impl Default for SupervisionSection {
    fn default() -> Self {
        let p = SupervisionParams::<f64>::default();
        SupervisionSection {
            stop_margin: p.stop_margin,
            max_angular_rate: p.max_angular_rate,
            max_leg_rate: p.max_leg_rate,
            max_tracking_error: p.max_tracking_error,
            max_desired_acceleration: p.max_desired_acceleration,
            stroke: [p.stroke_min, p.stroke_max],
            saturation_cycles: p.saturation_cycles,
            hold_time: p.hold_time,
            angle_resolution: p.angle_resolution,
            length_resolution: p.length_resolution,
        }
    }
}

impl SupervisionSection {
    /// The core's parameter struct in scalar `T`.
    pub fn to_core<T: shoulder_core::Real>(&self) -> SupervisionParams<T> {
        SupervisionParams {
            stop_margin: T::c(self.stop_margin),
            max_angular_rate: T::c(self.max_angular_rate),
            max_leg_rate: T::c(self.max_leg_rate),
            max_tracking_error: T::c(self.max_tracking_error),
            max_desired_acceleration: T::c(self.max_desired_acceleration),
            stroke_min: T::c(self.stroke[0]),
            stroke_max: T::c(self.stroke[1]),
            saturation_cycles: self.saturation_cycles,
            hold_time: T::c(self.hold_time),
            angle_resolution: T::c(self.angle_resolution),
            length_resolution: T::c(self.length_resolution),
        }
    }
}

/// The whole parameter file.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// `[geometry]`
    pub geometry: GeometrySection,
    /// `[fk]`
    pub fk: FkSection,
    /// `[dynamics]`
    pub dynamics: DynamicsSection,
    /// `[payload]`
    pub payload: PayloadSection,
    /// `[plant]`
    pub plant: PlantSection,
    /// `[hydraulic]`
    pub hydraulic: HydraulicSection,
    /// `[sensors]`
    pub sensors: SensorsSection,
    /// `[control]`
    pub control: ControlSection,
    /// `[supervision]`
    pub supervision: SupervisionSection,
}

impl Params {
    /// The lowest control rate (Hz) at which the sampled control loop is
    /// stable with this file's gains (`[control] kp`, `kv`,
    /// `velocity_filter`) and drive lag (`[plant] force_lag`), one period
    /// of delay (docs/control.md, "Sampling-rate bound";
    /// [`shoulder_core::sampling`]). `None` if the gains give no bound.
    pub fn min_control_rate(&self) -> Option<f64> {
        shoulder_core::sampling::min_stable_rate(
            &self.control.kp,
            &self.control.kv,
            self.control.velocity_filter,
            self.plant_params().effective_force_lag(),
        )
    }

    /// Checks a control rate (Hz, the `--rate` of a command) against
    /// [`Params::min_control_rate`]: `Err` with a one-line message naming
    /// the bound for a rate below it.
    pub fn check_control_rate(&self, rate_hz: f64) -> std::result::Result<(), String> {
        match self.min_control_rate() {
            Some(min) if !(rate_hz >= min) => Err(format!(
                "{rate_hz} Hz is below {min:.1} Hz, the lowest rate at which the control loop is \
                 stable with the parameter file's gains (kp, kv, velocity_filter, force_lag; \
                 docs/control.md)"
            )),
            _ => Ok(()),
        }
    }

    /// Reads and validates a parameter file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = crate::files::read_text(path, "parameter file", crate::files::PARAMS_MAX_BYTES)?;
        Self::parse(&text, path)
    }

    /// Parses and validates parameter text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &Path) -> Result<Self> {
        // A 0-byte file is a failed copy far more often than a wish for the
        // defaults (which leaving out --params gives).
        if text.trim().is_empty() {
            return Err(ParamsError::Value {
                path: origin.to_path_buf(),
                message: "empty parameter file (leave out --params for the defaults)".into(),
            });
        }
        let params: Params = toml::from_str(text).map_err(|e| ParamsError::Syntax {
            path: origin.to_path_buf(),
            message: crate::files::printable(&one_line(&e.to_string())),
        })?;
        params.validate(origin)?;
        Ok(params)
    }

    /// Loads `path` when given, the defaults otherwise.
    pub fn load_or_default(path: Option<&Path>) -> Result<Self> {
        match path {
            Some(p) => Self::load(p),
            None => Ok(Params::default()),
        }
    }

    /// Checks every section; the first problem found is the error.
    pub fn validate(&self, origin: &Path) -> Result<()> {
        let bad = |message: String| ParamsError::Value {
            path: origin.to_path_buf(),
            message,
        };
        Geometry::<f64>::new(&self.geometry.to_core())
            .map_err(|e| bad(format!("[geometry] {e}")))?;
        let fk = &self.fk;
        if !(fk.max_residual.is_finite() && fk.max_residual > 0.0) {
            return Err(bad("[fk] max_residual must be a positive number (m)".into()));
        }
        if !(fk.max_condition.is_finite() && fk.max_condition >= 1.0) {
            return Err(bad("[fk] max_condition must be a number >= 1".into()));
        }
        if fk.max_iterations == 0 {
            return Err(bad("[fk] max_iterations must be at least 1".into()));
        }
        let g = Geometry::<f64>::new(&self.geometry.to_core())
            .map_err(|e| bad(format!("[geometry] {e}")))?;
        check_leg_range(&g).map_err(bad)?;
        Dynamics::new(g, &self.dynamics_params()).map_err(|e| bad(format!("[dynamics] {e}")))?;
        self.plant_params()
            .validate()
            .map_err(|e| bad(format!("[plant]/[sensors] {e}")))?;
        let c = &self.control;
        if !(c.rate.is_finite() && c.rate > 0.0 && c.rate <= 100_000.0) {
            return Err(bad("[control] rate must be in (0, 100000] Hz".into()));
        }
        if !(c.model_error.is_finite() && c.model_error > -1.0 && c.model_error < 10.0) {
            return Err(bad("[control] model_error must be in (-1, 10)".into()));
        }
        shoulder_core::Controller::new(
            Dynamics::new(g, &self.dynamics_params())
                .map_err(|e| bad(format!("[dynamics] {e}")))?,
            self.controller_params::<f64>(),
        )
        .map_err(|e| bad(format!("[control] {e}")))?;
        self.motion_supervisor::<f64>(c.rate)
            .map_err(|e| bad(format!("[supervision] {e}")))?;
        Ok(())
    }

    /// The motion supervisor of this machine at `rate_hz` (the geometry's
    /// workspace, `[plant] force_lag` and `force_limit`, `[fk]`'s
    /// consistency limits, `[supervision]`): `Err` names the first limit
    /// that is wrong, or says why no trip can stop the platform in time at
    /// this rate.
    pub fn motion_supervisor<T: shoulder_core::Real>(
        &self,
        rate_hz: f64,
    ) -> std::result::Result<MotionSupervisor<T>, SupervisionError> {
        let g = Geometry::<T>::new(&self.geometry.to_core())
            .map_err(|_| SupervisionError::BadGeometry)?;
        MotionSupervisor::new(
            g,
            self.supervision.to_core(),
            self.fk_options(),
            T::c(1.0 / rate_hz),
            T::c(self.plant_params().effective_force_lag()),
            T::c(self.plant.force_limit),
        )
    }

    /// The dynamic model of the machine.
    pub fn dynamics<T: shoulder_core::Real>(&self) -> Result<Dynamics<T>> {
        let g = self.geometry::<T>()?;
        Dynamics::new(g, &self.dynamics_params()).map_err(|e| ParamsError::Value {
            path: PathBuf::from("<params>"),
            message: format!("[dynamics] {e}"),
        })
    }

    /// The inertial parameters of `[dynamics]` with the `[payload]`.
    pub fn dynamics_params(&self) -> DynamicsParams {
        DynamicsParams {
            payload: self.payload.to_core(),
            ..self.dynamics.to_core()
        }
    }

    /// Plant and sensor parameters.
    pub fn plant_params(&self) -> PlantParams {
        let p = &self.plant;
        let s = &self.sensors;
        PlantParams {
            model: p.model.to_core(),
            hydraulic: self.hydraulic.to_core(),
            dt: p.dt,
            force_lag: p.force_lag,
            force_limit: p.force_limit,
            actuator_damping: p.actuator_damping,
            sensors: SensorParams {
                length_resolution: s.length_resolution,
                length_noise: s.length_noise,
                force_resolution: s.force_resolution,
                force_noise: s.force_noise,
                seed: s.seed,
            },
        }
    }

    /// Controller settings (law and FK engine default to computed torque and
    /// closed form; callers set them). The force limit is the plant's.
    pub fn controller_params<T: shoulder_core::Real>(&self) -> ControllerParams<T> {
        let c = &self.control;
        let v = |a: [f64; 3]| Vector3::new(T::c(a[0]), T::c(a[1]), T::c(a[2]));
        ControllerParams {
            law: ControlLaw::ComputedTorque,
            fk: FkMethod::ClosedForm,
            fk_options: shoulder_core::fk::FkOptions {
                check_singularity: false,
                ..self.fk_options()
            },
            kp: v(c.kp),
            kv: v(c.kv),
            period: T::c(1.0 / c.rate),
            velocity_filter: T::c(c.velocity_filter),
            distribution: DistributionOptions {
                mode: match c.distribution {
                    DistributionSetting::MinTwoNorm => DistributionMode::MinTwoNorm,
                    DistributionSetting::MinInfNorm => DistributionMode::MinInfNorm,
                },
                preload: T::c(c.preload),
                limit: T::c(self.plant.force_limit),
            },
            max_fk_failures: c.max_fk_failures,
            feedforward_lead: T::c(c.feedforward_lead),
            rate_lag_compensation: c.rate_lag_compensation,
        }
    }

    /// The validated geometry in scalar `T`.
    pub fn geometry<T: shoulder_core::Real>(&self) -> Result<Geometry<T>> {
        Geometry::new(&self.geometry.to_core()).map_err(|e| ParamsError::Value {
            path: PathBuf::from("<params>"),
            message: format!("[geometry] {e}"),
        })
    }

    /// The FK options in scalar `T`.
    pub fn fk_options<T: shoulder_core::Real>(&self) -> FkOptions<T> {
        FkOptions {
            max_residual: T::c(self.fk.max_residual),
            max_condition: T::c(self.fk.max_condition),
            max_iterations: self.fk.max_iterations,
            ..FkOptions::default()
        }
    }

    /// The parameter file text of these parameters, with a header comment.
    pub fn to_toml(&self) -> String {
        let body = toml::to_string(self).unwrap_or_default();
        format!(
            "# Hydraulic Shoulder parameter file (units: m, rad, kg, N, s).\n\
             # Every key is optional and defaults to the value shown.\n\n{body}"
        )
    }
}

/// The leg lengths at the home pose and at the corners of the workspace must
/// fit the feedback position signal of the CAN layout (0 to 1.048575 m): a
/// geometry beyond it is not a machine this bus can run.
fn check_leg_range(g: &Geometry<f64>) -> std::result::Result<(), String> {
    use shoulder_canopen::pdo::{POSITION_FACTOR_M, POSITION_RAW_MAX};
    use shoulder_core::kinematics::{inverse_kinematics, Pose};
    let max = POSITION_RAW_MAX as f64 * POSITION_FACTOR_M;
    let w = g.workspace_limit();
    let mut poses = vec![Pose::home()];
    for k in 0..8 {
        let s = |bit: u32| if k & (1 << bit) != 0 { w } else { -w };
        poses.push(Pose::new(s(0), s(1), s(2)));
    }
    for p in poses {
        let l = inverse_kinematics(g, &p);
        if let Some(x) =
            l.0.iter()
                .find(|x| !(x.is_finite() && **x > 0.0 && **x <= max))
        {
            return Err(format!(
                "[geometry] a leg length of {x:.6} m (pose {:.3} {:.3} {:.3} rad) is outside \
                 the CAN feedback position range (0, {max}] m",
                p.theta_x, p.theta_y, p.theta_z
            ));
        }
    }
    Ok(())
}

/// The first line of a (possibly multi-line) message, trimmed.
pub(crate) fn one_line(s: &str) -> String {
    let joined: Vec<&str> = s.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
    joined.join(" ")
}

#[cfg(test)]
mod supervision_section_tests {
    use super::*;

    fn parse(text: &str) -> Result<Params> {
        Params::parse(text, Path::new("p.toml"))
    }

    #[test]
    fn supervision_defaults_when_absent_and_values_when_given() {
        let p = parse("[control]\nrate = 500.0\n").unwrap();
        assert_eq!(p.supervision, SupervisionSection::default());
        assert_eq!(p.supervision.stroke, [0.100, 0.450]);
        let p = parse("[supervision]\nmax_angular_rate = 1.5\nstroke = [0.12, 0.43]\n").unwrap();
        assert_eq!(p.supervision.max_angular_rate, 1.5);
        assert_eq!(p.supervision.to_core::<f64>().stroke_max, 0.43);
    }

    #[test]
    fn bad_supervision_values_are_refused_with_the_key_named() {
        let e = parse("[supervision]\nmax_angular_rate = -1.0\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("[supervision] max_angular_rate must be a positive number"),
            "{e}"
        );
        let e = parse("[supervision]\nstroke = [0.4, 0.2]\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("[supervision] stroke_min must be below stroke_max"),
            "{e}"
        );
        // 10 rad/s over the 59 ms reaction at 500 Hz is 0.59 rad: more than
        // pi/6 + 0.05, no pose trip can stop the platform in time.
        let e = parse("[control]\nrate = 500.0\n[supervision]\nmax_angular_rate = 10.0\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("[supervision] max_angular_rate x the reaction time"),
            "{e}"
        );
        let e = parse("[supervision]\nmax_speed = 1.0\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("max_speed"), "{e}");
    }
}
