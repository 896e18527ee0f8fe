//! firmware-sim: runs the core controller as the firmware would, against the
//! simulated machine ([`shoulder_plant::Plant`]).
//!
//! One control cycle reads only the simulated sensors (leg lengths and
//! forces), runs FK, the control law and the force distribution
//! ([`shoulder_core::Controller::update`]) in the chosen scalar (`f32` as on
//! the MCU, or `f64`), and writes the setpoints to the plant, which then
//! integrates one control period. Two pacings:
//!
//! * lockstep: simulated time only, deterministic for a given seed;
//! * real time: each cycle starts at its wall-clock deadline; the compute
//!   time of the cycle, the start jitter and the deadline misses are
//!   measured.
//!
//! [`run`] is the loop; [`Summary`] the figures of a run; [`write_csv`] the
//! time series; [`plots`] the figures. [`can_node`] runs the same
//! controller as the controller node on a CAN bus (`firmware-sim can`).

pub mod bode;
pub mod can_node;
pub mod learned_fk;
pub mod plots;

pub use learned_fk::LearnedLoop;

use serde::Serialize;
use shoulder_core::control::ControllerParams;
use shoulder_core::distribution::{self, DistributionOptions};
use shoulder_core::dynamics::{Dynamics, DynamicsParams, JointState};
use shoulder_core::fk::FkOptions;
use shoulder_core::geometry::GeometryParams;
use shoulder_core::supervision::{MotionFault, MotionSupervisor, SupervisionParams};
use shoulder_core::trajectory::{DesiredState, Reference};
use shoulder_core::{Controller, Geometry, Real};
use shoulder_params::motion::Motion;
use shoulder_plant::{ForceSetpoints, Plant, PlantParams};
use std::time::{Duration, Instant};

/// Errors of a closed-loop run.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A parameter is wrong (already formatted with its section).
    #[error("{0}")]
    Config(String),
    /// A trajectory file cannot be read or does not parse.
    #[error(transparent)]
    TrajectoryCsv(#[from] shoulder_params::trajectory_csv::TrajectoryFileError),
    /// The parameter file.
    #[error(transparent)]
    Params(#[from] shoulder_params::ParamsError),
    /// An input or output file.
    #[error(transparent)]
    File(#[from] shoulder_params::FileError),
    /// The simulated shoulder on the bus.
    #[error(transparent)]
    Shoulder(#[from] shoulder_sim::SimError),
    /// The CAN transport.
    #[error(transparent)]
    Bus(#[from] shoulder_bus::BusError),
    /// The master loop.
    #[error(transparent)]
    Loop(#[from] shoulder_bus::master_loop::LoopError),
    /// An output file could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
}

/// The scalar the controller computes in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// Single precision, as on a Cortex-M4F/M7.
    F32,
    /// Double precision.
    F64,
}

/// Everything a closed-loop run needs.
#[derive(Debug, Clone)]
pub struct Setup {
    /// Geometry of machine and controller.
    pub geometry: GeometryParams,
    /// Inertial parameters of the machine.
    pub dynamics: DynamicsParams,
    /// Relative error of the controller's model masses and inertias.
    pub model_error: f64,
    /// Drives, integrator and sensors.
    pub plant: PlantParams,
    /// Controller settings (`f64`; converted to the run's precision).
    pub controller: ControllerParams<f64>,
    /// Scalar of the controller.
    pub precision: Precision,
    /// Pace by the wall clock.
    pub realtime: bool,
    /// Simulated duration (s).
    pub duration: f64,
    /// The motion limits checked every cycle (`[supervision]`); `None`:
    /// unsupervised (the golden control figures). A violation ends the run
    /// with the safe stop (ramp to the gravity hold, the drives' hold law).
    pub supervision: Option<SupervisionParams<f64>>,
    /// A trained model as the loop's FK (`--fk FILE.fkm`); `None`: the
    /// controller's solver (`controller.fk`).
    pub learned: Option<LearnedLoop>,
}

/// One control cycle, as logged.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time of the cycle (s).
    pub t: f64,
    /// Desired angles (rad).
    pub desired: [f64; 3],
    /// True angles of the machine (rad).
    pub actual: [f64; 3],
    /// The controller's estimate (rad).
    pub estimate: [f64; 3],
    /// Measured leg lengths (m).
    pub lengths: [f64; 4],
    /// Force setpoints sent (N).
    pub setpoints: [f64; 4],
    /// Measured forces (N).
    pub forces: [f64; 4],
    /// Compute time of the control cycle (us).
    pub compute_us: f64,
    /// The distribution saturated this cycle.
    pub saturated: bool,
    /// The FK result was replaced by the prediction this cycle.
    pub fk_fallback: bool,
    /// A learned estimate was refined this cycle (it could not be vouched
    /// for).
    pub fk_refined: bool,
    /// Chamber pressures `[p_A, p_B]` of legs 1..4 (Pa), hydraulic plant
    /// only (true values, not sensor readings).
    pub pressures: Option<[[f64; 2]; 4]>,
}

/// The chamber pressures of a hydraulic plant, `None` for a force source.
pub fn chamber_pressures(plant: &Plant<f64>) -> Option<[[f64; 2]; 4]> {
    plant.hydraulics().map(|legs| legs.map(|l| [l.pa, l.pb]))
}

impl Sample {
    /// Tracking error `desired - actual` (rad).
    pub fn error(&self) -> [f64; 3] {
        [
            self.desired[0] - self.actual[0],
            self.desired[1] - self.actual[1],
            self.desired[2] - self.actual[2],
        ]
    }
}

/// Statistics of a timing quantity (us).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct TimingStats {
    /// Mean.
    pub mean_us: f64,
    /// Median.
    pub p50_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// Maximum.
    pub max_us: f64,
}

impl TimingStats {
    pub(crate) fn of(values: &mut [f64]) -> Self {
        if values.is_empty() {
            return TimingStats::default();
        }
        values.sort_by(|a, b| a.total_cmp(b));
        let n = values.len();
        TimingStats {
            mean_us: values.iter().sum::<f64>() / n as f64,
            p50_us: values[n / 2],
            p99_us: values[((n as f64 * 0.99) as usize).min(n - 1)],
            max_us: values[n - 1],
        }
    }
}

/// The figures of one run (printed and written as `summary.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// `ct` or `pd`.
    pub controller: &'static str,
    /// FK engine (`learned` for a model).
    pub fk: &'static str,
    /// The model of a learned FK, with its arithmetic.
    pub fk_model: Option<String>,
    /// Controller scalar.
    pub precision: Precision,
    /// Control rate (Hz).
    pub rate_hz: f64,
    /// Relative model error of the controller.
    pub model_error: f64,
    /// Paced by the wall clock.
    pub realtime: bool,
    /// Control cycles run.
    pub cycles: u64,
    /// Simulated time (s).
    pub sim_time_s: f64,
    /// Wall time of the run (s).
    pub wall_time_s: f64,
    /// Simulated time over wall time.
    pub speed_factor: f64,
    /// CPU time of the loop's thread (s), when the OS reports it (Linux
    /// `/proc/thread-self/stat`, +-10 ms); unlike the wall time it does not grow
    /// when other processes share the cores.
    pub cpu_time_s: Option<f64>,
    /// Simulated time over CPU time.
    pub speed_factor_cpu: Option<f64>,
    /// Largest absolute tracking error per angle (rad).
    pub max_error_rad: [f64; 3],
    /// RMS tracking error per angle (rad).
    pub rms_error_rad: [f64; 3],
    /// Largest absolute force setpoint (N).
    pub max_setpoint_n: f64,
    /// Largest absolute force the drives applied (N).
    pub max_force_n: f64,
    /// Cycles in which the force distribution saturated (request
    /// infeasible within the limits, forces clipped).
    pub saturation_count: u64,
    /// Cycles in which the FK result was not used.
    pub fk_fallbacks: u64,
    /// Cycles in which a learned estimate was refined (not vouched for).
    pub fk_refined: u64,
    /// Cycles in which the controller reported a fault.
    pub faults: u64,
    /// The machine left the workspace.
    pub left_workspace: bool,
    /// The motion supervision fault that stopped the run, in words.
    pub motion_fault: Option<String>,
    /// Its short name (`motion-workspace`, ...).
    pub motion_fault_kind: Option<&'static str>,
    /// The cycle of the motion fault (0 = the first cycle).
    pub motion_fault_cycle: Option<u64>,
    /// Largest true angle magnitude of the run, the stop included (rad).
    pub max_angle_rad: f64,
    /// True angles at the end of the run (rad).
    pub final_theta_rad: [f64; 3],
    /// Compute time of the control cycle (FK + model + control +
    /// distribution).
    pub compute: TimingStats,
    /// Real time only: lateness of the cycle start after its deadline.
    pub jitter: TimingStats,
    /// Real time only: cycles whose control output was ready after the
    /// next cycle's deadline.
    pub deadline_misses: u64,
}

impl Summary {
    /// The tracking and force figures of `samples` (the error is
    /// `desired - actual` of each sample, the applied forces its measured
    /// ones) for `setup`; the timing fields are zero, for the caller to
    /// fill.
    pub fn of_samples(setup: &Setup, samples: &[Sample]) -> Summary {
        let mut acc = Accumulator::default();
        for s in samples {
            acc.add(s, &s.forces);
        }
        Summary {
            controller: setup.controller.law.as_str(),
            fk: fk_name(setup),
            fk_model: setup.learned.as_ref().map(LearnedLoop::label),
            precision: setup.precision,
            rate_hz: 1.0 / setup.controller.period,
            model_error: setup.model_error,
            realtime: setup.realtime,
            cycles: samples.len() as u64,
            sim_time_s: 0.0,
            wall_time_s: 0.0,
            speed_factor: 0.0,
            cpu_time_s: None,
            speed_factor_cpu: None,
            max_error_rad: acc.max_e,
            rms_error_rad: acc.rms(),
            max_setpoint_n: acc.max_sp,
            max_force_n: acc.max_f,
            saturation_count: acc.saturations,
            fk_fallbacks: acc.fallbacks,
            fk_refined: acc.refined,
            faults: 0,
            left_workspace: false,
            motion_fault: None,
            motion_fault_kind: None,
            motion_fault_cycle: None,
            max_angle_rad: 0.0,
            final_theta_rad: [0.0; 3],
            compute: TimingStats::default(),
            jitter: TimingStats::default(),
            deadline_misses: 0,
        }
    }

    /// Largest of the three per-angle maximum errors (rad).
    pub fn max_error(&self) -> f64 {
        self.max_error_rad.iter().fold(0.0, |m: f64, e| m.max(*e))
    }

    /// A short human-readable report.
    pub fn to_text(&self) -> String {
        let e = self.max_error_rad;
        let r = self.rms_error_rad;
        let mut s = format!(
            "controller {} ({}), fk {}, {:.0} Hz, model error {:+.0} %, {}\n",
            self.controller,
            match self.precision {
                Precision::F32 => "f32",
                Precision::F64 => "f64",
            },
            self.fk,
            self.rate_hz,
            self.model_error * 100.0,
            if self.realtime {
                "real time"
            } else {
                "lockstep"
            },
        );
        if let Some(m) = &self.fk_model {
            s += &format!(
                "  learned FK {m}: {} of {} cycles refined (not vouched for)\n",
                self.fk_refined, self.cycles
            );
        }
        s += &format!(
            "  max |error|  x {:.3e}  y {:.3e}  z {:.3e} rad\n",
            e[0], e[1], e[2]
        );
        s += &format!(
            "  RMS error    x {:.3e}  y {:.3e}  z {:.3e} rad\n",
            r[0], r[1], r[2]
        );
        s += &format!(
            "  max force {:.1} N (setpoint {:.1} N), saturations {}, fk fallbacks {}, faults {}{}\n",
            self.max_force_n,
            self.max_setpoint_n,
            self.saturation_count,
            self.fk_fallbacks,
            self.faults,
            if self.left_workspace {
                ", LEFT THE WORKSPACE"
            } else {
                ""
            }
        );
        if let (Some(f), Some(c)) = (&self.motion_fault, self.motion_fault_cycle) {
            s += &format!(
                "  STOPPED at cycle {c}: {f}; safe stop: ramp to gravity hold, drives hold; \
                 largest true angle {:.4} rad, final {:.4} {:.4} {:.4} rad\n",
                self.max_angle_rad,
                self.final_theta_rad[0],
                self.final_theta_rad[1],
                self.final_theta_rad[2]
            );
        }
        s += &format!(
            "  {} cycles, {:.3} s simulated in {:.3} s wall ({:.0}x real time)",
            self.cycles, self.sim_time_s, self.wall_time_s, self.speed_factor
        );
        if let (Some(c), Some(f)) = (self.cpu_time_s, self.speed_factor_cpu) {
            s += &format!(", {c:.3} s CPU ({f:.0}x)");
        }
        s.push('\n');
        s += &format!(
            "  cycle compute median {:.2} us, mean {:.2} us, p99 {:.2} us, max {:.2} us\n",
            self.compute.p50_us, self.compute.mean_us, self.compute.p99_us, self.compute.max_us
        );
        if self.realtime {
            s += &format!(
                "  start jitter median {:.1} us, p99 {:.1} us, max {:.1} us; deadline misses {}\n",
                self.jitter.p50_us, self.jitter.p99_us, self.jitter.max_us, self.deadline_misses
            );
        }
        s
    }
}

/// The tracking and force figures of a run, accumulated cycle by cycle
/// (shared by the lockstep/real-time loop and the loop on a CAN bus).
#[derive(Debug, Clone, Default)]
struct Accumulator {
    max_e: [f64; 3],
    sum_e2: [f64; 3],
    n: u64,
    max_sp: f64,
    max_f: f64,
    saturations: u64,
    fallbacks: u64,
    refined: u64,
}

impl Accumulator {
    /// Adds one cycle; `applied` are the forces the drives applied.
    fn add(&mut self, s: &Sample, applied: &[f64; 4]) {
        for ((m, sq), e) in self.max_e.iter_mut().zip(&mut self.sum_e2).zip(s.error()) {
            *m = m.max(e.abs());
            *sq += e * e;
        }
        self.n += 1;
        self.max_sp = s.setpoints.iter().fold(self.max_sp, |m, f| m.max(f.abs()));
        self.max_f = applied.iter().fold(self.max_f, |m, f| m.max(f.abs()));
        self.saturations += s.saturated as u64;
        self.fallbacks += s.fk_fallback as u64;
        self.refined += s.fk_refined as u64;
    }

    fn rms(&self) -> [f64; 3] {
        let n = self.n.max(1) as f64;
        self.sum_e2.map(|s| (s / n).sqrt())
    }
}

fn convert_params<T: Real>(p: &ControllerParams<f64>) -> ControllerParams<T> {
    let v = |x: &nalgebra::Vector3<f64>| nalgebra::Vector3::new(T::c(x.x), T::c(x.y), T::c(x.z));
    ControllerParams {
        law: p.law,
        fk: p.fk,
        fk_options: FkOptions {
            max_residual: T::c(p.fk_options.max_residual),
            max_condition: T::c(p.fk_options.max_condition),
            max_iterations: p.fk_options.max_iterations,
            step_tolerance: FkOptions::<T>::default().step_tolerance,
            check_singularity: p.fk_options.check_singularity,
        },
        kp: v(&p.kp),
        kv: v(&p.kv),
        period: T::c(p.period),
        velocity_filter: T::c(p.velocity_filter),
        distribution: DistributionOptions {
            mode: p.distribution.mode,
            preload: T::c(p.distribution.preload),
            limit: T::c(p.distribution.limit),
        },
        max_fk_failures: p.max_fk_failures,
        feedforward_lead: T::c(p.feedforward_lead),
        rate_lag_compensation: p.rate_lag_compensation,
    }
}

/// Builds the controller of a setup in scalar `T` (nominal model with the
/// setup's model error).
pub fn build_controller<T: Real>(setup: &Setup) -> Result<Controller<T>, SimError> {
    let g = Geometry::<T>::new(&setup.geometry)
        .map_err(|e| SimError::Config(format!("[geometry] {e}")))?;
    let nominal = Dynamics::new(g, &setup.dynamics.scaled(setup.model_error))
        .map_err(|e| SimError::Config(format!("[dynamics] nominal model: {e}")))?;
    Controller::new(nominal, convert_params::<T>(&setup.controller))
        .map_err(|e| SimError::Config(format!("[control] {e}")))
}

/// Builds the plant of a setup at rest at `theta0`, its drives already
/// holding the gravity load (minimum 2-norm forces).
pub fn build_plant(setup: &Setup, theta0: [f64; 3]) -> Result<Plant<f64>, SimError> {
    let g = Geometry::<f64>::new(&setup.geometry)
        .map_err(|e| SimError::Config(format!("[geometry] {e}")))?;
    let d = Dynamics::new(g, &setup.dynamics)
        .map_err(|e| SimError::Config(format!("[dynamics] {e}")))?;
    let th = nalgebra::Vector3::from(theta0);
    let mut plant =
        Plant::new(d, setup.plant, th).map_err(|e| SimError::Config(format!("[plant] {e}")))?;
    let t = d.terms(&JointState::at_rest(th));
    let hold = distribution::distribute(
        &t.j_theta,
        &t.g,
        &DistributionOptions {
            limit: setup.plant.force_limit,
            ..DistributionOptions::default()
        },
    );
    plant.set_forces(&hold.forces);
    Ok(plant)
}

fn to_t<T: Real>(x: &[f64; 3]) -> nalgebra::Vector3<T> {
    nalgebra::Vector3::new(T::c(x[0]), T::c(x[1]), T::c(x[2]))
}

pub(crate) fn desired_t<T: Real>(d: &DesiredState<f64>) -> DesiredState<T> {
    DesiredState {
        theta: to_t(&d.theta.into()),
        theta_dot: to_t(&d.theta_dot.into()),
        theta_dd: to_t(&d.theta_dd.into()),
    }
}

/// Runs the closed loop for `setup.duration` on `trajectory` (from its
/// start time), calling `record` once per cycle, and returns the summary.
pub fn run(
    setup: &Setup,
    trajectory: &dyn Reference<f64>,
    record: &mut dyn FnMut(&Sample),
) -> Result<Summary, SimError> {
    run_quantised(setup, trajectory, None, record)
}

/// [`run`] with every force setpoint rounded to a multiple of
/// `setpoint_step` (N) before it reaches the plant, as a bus carries it
/// (the setpoint RPDO's 0.1 N): the reference of a run over the bus.
pub fn run_quantised(
    setup: &Setup,
    trajectory: &dyn Reference<f64>,
    setpoint_step: Option<f64>,
    record: &mut dyn FnMut(&Sample),
) -> Result<Summary, SimError> {
    match setup.precision {
        Precision::F32 => run_in::<f32>(setup, trajectory, setpoint_step, record),
        Precision::F64 => run_in::<f64>(setup, trajectory, setpoint_step, record),
    }
}

fn run_in<T: Real>(
    setup: &Setup,
    trajectory: &dyn Reference<f64>,
    setpoint_step: Option<f64>,
    record: &mut dyn FnMut(&Sample),
) -> Result<Summary, SimError> {
    if let Some(q) = setpoint_step {
        if !(q.is_finite() && q > 0.0) {
            return Err(SimError::Config(format!(
                "the setpoint step {q} N is not positive"
            )));
        }
    }
    let period = setup.controller.period;
    let dt = setup.plant.dt;
    let ratio = period / dt;
    let substeps = ratio.round();
    if !(substeps >= 1.0 && (ratio - substeps).abs() < 1e-6) {
        return Err(SimError::Config(format!(
            "the control period ({period} s) must be a whole multiple of the plant step ({dt} s)"
        )));
    }
    if !(setup.duration.is_finite() && setup.duration > 0.0 && setup.duration < 1e6) {
        return Err(SimError::Config("the duration must be positive".into()));
    }
    let substeps = substeps as u32;
    let mut controller = build_controller::<T>(setup)?;
    let fk = learned_fk::LoopFk::new(setup.learned.as_ref())?;
    let mut supervisor = build_supervisor::<T>(setup)?;
    let mut fault: Option<(u64, MotionFault)> = None;
    let mut last_sent = [0.0f64; 4];
    let mut max_angle = 0.0f64;
    let mut last_estimate: Option<nalgebra::Vector3<f64>> = None;
    let t0 = trajectory.start_time();
    let start = trajectory.desired(t0);
    let mut plant = build_plant(setup, start.theta.into())?;
    let mut readings = plant.read_sensors();
    let cycles = (setup.duration / period).round() as u64;
    let mut acc = Accumulator::default();
    let (mut faults, mut misses) = (0u64, 0u64);
    let mut compute = Vec::with_capacity(cycles as usize);
    let mut jitter = Vec::new();
    let cpu0 = thread_cpu_time();
    let wall0 = Instant::now();
    let period_d = Duration::from_secs_f64(period);
    for k in 0..cycles {
        let t = k as f64 * period;
        let deadline = wall0 + period_d.mul_f64(k as f64);
        if setup.realtime {
            let now = Instant::now();
            if deadline > now {
                std::thread::sleep(deadline - now);
            }
            jitter.push(
                Instant::now()
                    .saturating_duration_since(deadline)
                    .as_secs_f64()
                    * 1e6,
            );
        }
        let desired = trajectory.desired(t0 + t);
        let lengths = shoulder_core::LegLengths(readings.lengths.0.map(T::c));
        let forces = readings.forces.map(T::c);
        let d_t = desired_t::<T>(&desired);
        let c0 = Instant::now();
        let out = fk.update(&mut controller, &lengths, &forces, &d_t);
        let check = supervisor.as_mut().map_or(Ok(()), |s| {
            s.check(&lengths, T::c(period), &d_t, &out.setpoints.0)
        });
        let c_us = c0.elapsed().as_secs_f64() * 1e6;
        if setup.realtime && Instant::now() > deadline + period_d {
            misses += 1;
        }
        compute.push(c_us);
        if let Err(f) = check {
            // This cycle's setpoints are not applied: the safe stop starts
            // from the last ones.
            fault = Some((k, f));
            break;
        }
        let setpoints = ForceSetpoints(out.setpoints.0.map(|f| match setpoint_step {
            Some(q) => (f.to_f64() / q).round() * q,
            None => f.to_f64(),
        }));
        let truth = plant.state();
        let actual: [f64; 3] = truth.joint.theta.into();
        let sample = Sample {
            t,
            desired: desired.theta.into(),
            actual,
            estimate: out.estimate.theta.map(|x| x.to_f64()).into(),
            lengths: readings.lengths.0,
            setpoints: setpoints.0,
            forces: readings.forces,
            compute_us: c_us,
            saturated: out.status.saturated,
            fk_fallback: out.status.fk_fallback,
            fk_refined: out.status.fk_refined,
            pressures: chamber_pressures(&plant),
        };
        acc.add(&sample, &truth.forces);
        faults += out.status.fault as u64;
        if !out.status.fault && !out.status.fk_fallback {
            last_estimate = Some(nalgebra::Vector3::from(sample.estimate));
        }
        record(&sample);
        last_sent = setpoints.0;
        readings = plant.advance(&setpoints, substeps);
        max_angle = truth_max(&plant, max_angle);
    }
    if let Some((k, _)) = fault {
        let hold_theta = last_estimate.unwrap_or_else(|| plant.state().joint.theta);
        let stop = SafeStopRun {
            setup,
            trajectory,
            hold_theta,
            last_sent,
            first_cycle: k,
            substeps,
        };
        stop.run(&mut plant, readings, &mut acc, &mut max_angle, record)?;
    }
    let wall = wall0.elapsed().as_secs_f64();
    let cpu = match (cpu0, thread_cpu_time()) {
        (Some(a), Some(b)) if b > a => Some(b - a),
        _ => None,
    };
    let cycles = acc.n;
    let sim = cycles as f64 * period;
    Ok(Summary {
        controller: setup.controller.law.as_str(),
        fk: fk_name(setup),
        fk_model: setup.learned.as_ref().map(LearnedLoop::label),
        precision: setup.precision,
        rate_hz: 1.0 / period,
        model_error: setup.model_error,
        realtime: setup.realtime,
        cycles,
        sim_time_s: sim,
        wall_time_s: wall,
        speed_factor: if wall > 0.0 {
            sim / wall
        } else {
            f64::INFINITY
        },
        cpu_time_s: cpu,
        speed_factor_cpu: cpu.map(|c| sim / c),
        max_error_rad: acc.max_e,
        rms_error_rad: acc.rms(),
        max_setpoint_n: acc.max_sp,
        max_force_n: acc.max_f,
        saturation_count: acc.saturations,
        fk_fallbacks: acc.fallbacks,
        fk_refined: acc.refined,
        faults,
        left_workspace: plant.flags().left_workspace,
        motion_fault: fault.map(|(_, f)| shoulder_bus::master_loop::motion_text(&f)),
        motion_fault_kind: fault.map(|(_, f)| f.limit_kind.name()),
        motion_fault_cycle: fault.map(|(k, _)| k),
        max_angle_rad: max_angle,
        final_theta_rad: plant.state().joint.theta.into(),
        compute: TimingStats::of(&mut compute),
        jitter: TimingStats::of(&mut jitter),
        deadline_misses: misses,
    })
}

/// The summary's name of the loop's FK.
fn fk_name(setup: &Setup) -> &'static str {
    match setup.learned {
        Some(_) => "learned",
        None => setup.controller.fk.as_str(),
    }
}

fn truth_max(plant: &Plant<f64>, m: f64) -> f64 {
    plant
        .state()
        .joint
        .theta
        .iter()
        .fold(m, |m, x| m.max(x.abs()))
}

/// Builds the motion supervisor of a setup in scalar `T` (`None` when the
/// setup is unsupervised).
pub fn build_supervisor<T: Real>(setup: &Setup) -> Result<Option<MotionSupervisor<T>>, SimError> {
    let Some(p) = &setup.supervision else {
        return Ok(None);
    };
    let g = Geometry::<T>::new(&setup.geometry)
        .map_err(|e| SimError::Config(format!("[geometry] {e}")))?;
    let c = &setup.controller;
    let fk = FkOptions {
        max_residual: T::c(c.fk_options.max_residual),
        max_condition: T::c(c.fk_options.max_condition),
        max_iterations: c.fk_options.max_iterations,
        step_tolerance: FkOptions::<T>::default().step_tolerance,
        check_singularity: c.fk_options.check_singularity,
    };
    let params = SupervisionParams {
        stop_margin: T::c(p.stop_margin),
        max_angular_rate: T::c(p.max_angular_rate),
        max_leg_rate: T::c(p.max_leg_rate),
        max_tracking_error: T::c(p.max_tracking_error),
        max_desired_acceleration: T::c(p.max_desired_acceleration),
        stroke_min: T::c(p.stroke_min),
        stroke_max: T::c(p.stroke_max),
        saturation_cycles: p.saturation_cycles,
        hold_time: T::c(p.hold_time),
        angle_resolution: T::c(p.angle_resolution),
        length_resolution: T::c(p.length_resolution),
    };
    MotionSupervisor::new(
        g,
        params,
        fk,
        T::c(c.period),
        T::c(setup.plant.force_lag),
        T::c(setup.plant.force_limit),
    )
    .map(Some)
    .map_err(|e| SimError::Config(format!("[supervision] {e}")))
}

/// How long `firmware-sim run` simulates the holding drives after a motion
/// fault's safe stop (s): long enough for the platform to come to rest.
pub const HOLD_AFTER_STOP_S: f64 = 0.3;

/// The safe stop of `firmware-sim run` after a motion fault, as the bus's
/// safe stop does it (docs/reliability.md): in the cycle of the fault the
/// setpoints go halfway from the last ones applied to the gravity hold at
/// the last trusted estimate, the next cycle to that hold, then the drives
/// hold (NMT stop): each closes the simulated drives' hold law
/// ([`shoulder_sim::drives::HoldLaw`], around the gravity-hold force) on
/// its leg at every plant step, for [`HOLD_AFTER_STOP_S`].
struct SafeStopRun<'a> {
    setup: &'a Setup,
    trajectory: &'a dyn Reference<f64>,
    hold_theta: nalgebra::Vector3<f64>,
    last_sent: [f64; 4],
    first_cycle: u64,
    substeps: u32,
}

impl SafeStopRun<'_> {
    fn run(
        &self,
        plant: &mut Plant<f64>,
        mut readings: shoulder_core::SensorReadings<f64>,
        acc: &mut Accumulator,
        max_angle: &mut f64,
        record: &mut dyn FnMut(&Sample),
    ) -> Result<(), SimError> {
        let setup = self.setup;
        let period = setup.controller.period;
        let g = Geometry::<f64>::new(&setup.geometry)
            .map_err(|e| SimError::Config(format!("[geometry] {e}")))?;
        let nominal = Dynamics::new(g, &setup.dynamics.scaled(setup.model_error))
            .map_err(|e| SimError::Config(format!("[dynamics] nominal model: {e}")))?;
        let hold = shoulder_sim::model::gravity_hold(&nominal, &self.hold_theta);
        let limit = setup.plant.force_limit;
        let law = shoulder_sim::drives::HoldLaw::default();
        let dt = setup.plant.dt;
        let alpha = dt / (law.rate_filter + dt);
        let hold_cycles = (HOLD_AFTER_STOP_S / period).ceil() as u64;
        let mut l0: Option<[f64; 4]> = None;
        let mut rates = [0.0; 4];
        for c in 0..(2 + hold_cycles) {
            let k = self.first_cycle + c;
            let t = k as f64 * period;
            let mut applied = [0.0; 4];
            if c < 2 {
                let a = (c + 1) as f64 / 2.0;
                for i in 0..4 {
                    applied[i] = (self.last_sent[i] + (hold[i] - self.last_sent[i]) * a)
                        .clamp(-limit, limit);
                }
                let truth_before = *plant.state();
                readings = plant.advance(&ForceSetpoints(applied), self.substeps);
                self.note(t, &truth_before, &readings, applied, acc, record);
            } else {
                let truth_before = *plant.state();
                for _ in 0..self.substeps {
                    let l = readings.lengths.0;
                    let start = *l0.get_or_insert(l);
                    let g_true = shoulder_sim::model::gravity_hold(
                        plant.dynamics(),
                        &plant.state().joint.theta,
                    );
                    let prev = readings.lengths.0;
                    for i in 0..4 {
                        applied[i] = (g_true[i]
                            - law.stiffness * (l[i] - start[i])
                            - law.damping * rates[i])
                            .clamp(-limit, limit);
                    }
                    readings = plant.advance(&ForceSetpoints(applied), 1);
                    for i in 0..4 {
                        let raw = (readings.lengths.0[i] - prev[i]) / dt;
                        rates[i] += alpha * (raw - rates[i]);
                    }
                    *max_angle = truth_max(plant, *max_angle);
                }
                self.note(t, &truth_before, &readings, applied, acc, record);
            }
            *max_angle = truth_max(plant, *max_angle);
        }
        Ok(())
    }

    fn note(
        &self,
        t: f64,
        truth: &shoulder_plant::PlantState<f64>,
        readings: &shoulder_core::SensorReadings<f64>,
        applied: [f64; 4],
        acc: &mut Accumulator,
        record: &mut dyn FnMut(&Sample),
    ) {
        let sample = Sample {
            t,
            desired: self
                .trajectory
                .desired(self.trajectory.start_time() + t)
                .theta
                .into(),
            actual: truth.joint.theta.into(),
            estimate: self.hold_theta.into(),
            lengths: readings.lengths.0,
            setpoints: applied,
            forces: readings.forces,
            compute_us: 0.0,
            saturated: false,
            fk_fallback: false,
            fk_refined: false,
            pressures: None,
        };
        acc.add(&sample, &truth.forces);
        record(&sample);
    }
}

/// CPU time (user + system) of the calling thread (s), from
/// `/proc/thread-self/stat` (Linux, 100 Hz clock ticks, so +-10 ms);
/// `None` elsewhere.
pub(crate) fn thread_cpu_time() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    let rest = &text[text.rfind(')')? + 1..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // After the command name: state is field 3, utime 14, stime 15.
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

/// Parses a trajectory CSV ([`shoulder_params::motion::parse_motion`]: the
/// one parser, via points or samples) into its motion; via points are
/// checked against the workspace here, every motion against the machine by
/// [`shoulder_params::motion::check_motion`] before a run. `origin` names
/// the text in errors.
pub fn parse_trajectory_csv(
    text: &str,
    origin: &str,
    geometry: &Geometry<f64>,
) -> Result<Motion, SimError> {
    Ok(shoulder_params::motion::parse_motion(
        text, origin, geometry,
    )?)
}

/// Reads ([`shoulder_params::motion::load_motion`], guarded) and parses a
/// trajectory CSV file as [`parse_trajectory_csv`] does.
pub fn load_trajectory_csv(
    path: &std::path::Path,
    geometry: &Geometry<f64>,
) -> Result<Motion, SimError> {
    Ok(shoulder_params::motion::load_motion(path, geometry)?)
}

/// Writes the time series as CSV (one row per control cycle).
pub fn write_csv(path: &std::path::Path, samples: &[Sample]) -> Result<(), SimError> {
    use std::fmt::Write as _;
    let mut s = String::from(
        "t,thd_x,thd_y,thd_z,th_x,th_y,th_z,e_x,e_y,e_z,est_x,est_y,est_z,\
         l1,l2,l3,l4,fcmd1,fcmd2,fcmd3,fcmd4,f1,f2,f3,f4,compute_us,saturated,fk_fallback",
    );
    // The hydraulic plant adds the chamber pressures (MPa); a row without
    // them (the safe stop's) leaves the fields empty.
    let hydraulic = samples.iter().any(|x| x.pressures.is_some());
    if hydraulic {
        s.push_str(",pa1,pb1,pa2,pb2,pa3,pb3,pa4,pb4");
    }
    s.push('\n');
    for x in samples {
        let e = x.error();
        let _ = write!(s, "{:.4}", x.t);
        for v in x
            .desired
            .iter()
            .chain(&x.actual)
            .chain(&e)
            .chain(&x.estimate)
        {
            let _ = write!(s, ",{v:.9e}");
        }
        for v in &x.lengths {
            let _ = write!(s, ",{v:.7}");
        }
        for v in x.setpoints.iter().chain(&x.forces) {
            let _ = write!(s, ",{v:.3}");
        }
        let _ = write!(
            s,
            ",{:.3},{},{}",
            x.compute_us, x.saturated as u8, x.fk_fallback as u8
        );
        if hydraulic {
            match &x.pressures {
                Some(p) => {
                    for v in p.iter().flatten() {
                        let _ = write!(s, ",{:.4}", v * 1e-6);
                    }
                }
                None => s.push_str(",,,,,,,,"),
            }
        }
        s.push('\n');
    }
    Ok(shoulder_params::files::write_atomic(path, s.as_bytes())?)
}
