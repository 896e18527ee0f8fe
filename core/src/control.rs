//! The position controller, sans-I/O: measured leg lengths and forces plus
//! the desired state in, force setpoints and a status out.
//!
//! One [`Controller::update`] is one control cycle:
//!
//! 1. forward kinematics of the measured lengths (closed form, or least
//!    squares seeded by the prediction of the previous estimate); a failed
//!    solve falls back to that prediction and is counted;
//! 2. the angle rates: backward difference of the FK angles through a
//!    first-order low-pass (there is no rate sensor);
//! 3. the control law, with `e = theta_d - theta`:
//!    * computed torque, seed 001 eq. (18)/(20):
//!      `tau = M0 (theta_d_dd + Kp e + Kv e_dot) + N0`, `N0 = V0 + G0`, with
//!      the controller's own (nominal, possibly wrong) [`Dynamics`] model;
//!    * PD "with the same gains": `tau = M0(0) Kp e + M0(0) Kv e_dot`. The
//!      computed-torque gains `Kp`, `Kv` (1/s^2, 1/s) act on accelerations;
//!      by eq. (42) the torque gains are `M0 Kp`, so the PD gets the torque
//!      gains the computed-torque loop has at home (same linearised loop at
//!      home, without feed-forward, gravity and Coriolis compensation);
//! 4. the force distribution `tau -> F` ([`crate::distribution`]).
//!
//! The output is never NaN and never beyond the force limit.

use crate::distribution::{self, DistributionOptions};
use crate::dynamics::{Dynamics, JointState};
use crate::fk::{self, FkOptions, FkSolution, FkStatus};
use crate::kinematics::{self, LegLengths, Pose};
use crate::learned::LearnedEstimate;
use crate::real::Real;
use crate::signals::ForceSetpoints;
use crate::trajectory::DesiredState;
use nalgebra::{Matrix3, Vector3, Vector4};

/// The spellings of a choice (control law, FK engine), all from its `ALL`
/// and its name table `names()`, `[name, .., help]`: `as_str`, `help`,
/// `from_name` and `Display` (the name).
macro_rules! choice_names {
    ($t:ty) => {
        impl $t {
            /// Short name (command lines, file names, reports).
            pub const fn as_str(self) -> &'static str {
                self.names()[0]
            }

            /// One line of help (command lines).
            pub const fn help(self) -> &'static str {
                let n = self.names();
                n[n.len() - 1]
            }

            /// The value whose `as_str` is `name`.
            pub fn from_name(name: &str) -> Option<Self> {
                Self::ALL.into_iter().find(|v| v.as_str() == name)
            }
        }

        impl core::fmt::Display for $t {
            fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                f.write_str(self.as_str())
            }
        }
    };
}

/// The control law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ControlLaw {
    /// Computed torque with the nominal model (seed 001 eq. (18)).
    #[default]
    ComputedTorque,
    /// PD with the same gains (the paper's comparison).
    Pd,
}

impl ControlLaw {
    /// Every law, in the order the command lines list them.
    pub const ALL: [ControlLaw; 2] = [ControlLaw::ComputedTorque, ControlLaw::Pd];

    /// The name table: short name (command lines, file names, reports),
    /// title (plots), one line of help (command lines).
    const fn names(self) -> [&'static str; 3] {
        match self {
            ControlLaw::ComputedTorque => [
                "ct",
                "computed torque",
                "Computed torque with the nominal model (seed 001 eq. (18))",
            ],
            ControlLaw::Pd => ["pd", "PD", "PD with the same gains"],
        }
    }

    /// Title for a person: `computed torque` or `PD`.
    pub const fn title(self) -> &'static str {
        self.names()[1]
    }
}

choice_names!(ControlLaw);

/// Which forward kinematics runs in the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FkMethod {
    /// The closed form ([`fk::closed_form`]).
    #[default]
    ClosedForm,
    /// Least squares seeded by the previous estimate ([`fk::least_squares`]).
    LeastSquares,
}

impl FkMethod {
    /// Every FK engine, in the order the command lines list them.
    pub const ALL: [FkMethod; 2] = [FkMethod::ClosedForm, FkMethod::LeastSquares];

    /// The name table: short name (command lines, reports), one line of
    /// help (command lines).
    const fn names(self) -> [&'static str; 2] {
        match self {
            FkMethod::ClosedForm => ["closed-form", "The exact closed form"],
            FkMethod::LeastSquares => [
                "least-squares",
                "Damped Gauss-Newton on all four legs, seeded by the closed form \
                 (in the loop: by the previous estimate)",
            ],
        }
    }
}

choice_names!(FkMethod);

/// Controller settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerParams<T> {
    /// The law.
    pub law: ControlLaw,
    /// The FK engine in the loop.
    pub fk: FkMethod,
    /// FK tolerances.
    pub fk_options: FkOptions<T>,
    /// Position gains `Kp` (diagonal, 1/s^2).
    pub kp: Vector3<T>,
    /// Velocity gains `Kv` (diagonal, 1/s).
    pub kv: Vector3<T>,
    /// Control period (s).
    pub period: T,
    /// Time constant of the rate estimate's low-pass (s); 0 = raw difference.
    pub velocity_filter: T,
    /// Force distribution.
    pub distribution: DistributionOptions<T>,
    /// Consecutive FK failures tolerated before [`ControlStatus::fault`].
    pub max_fk_failures: u16,
    /// Lead of the computed-torque feed-forward (s; 0 = off): the torque
    /// of the desired motion is commanded as `tau_ff + lead d(tau_ff)/dt`,
    /// which cancels a first-order drive lag of `lead` to first order
    /// (`(1 + lead s) / (1 + tau_d s) = 1` for `lead = tau_d`). It is what
    /// the controller assumes of the drives and the hold: the drive lag
    /// plus half a period of the zero-order hold, plus any whole periods
    /// of transport delay (docs/control.md, "Delay compensation").
    pub feedforward_lead: T,
    /// Computed torque only: correct the rate estimate for the lag of the
    /// filtered backward difference, `theta_dot += delta theta_d_dd`,
    /// `delta = T (1/2 + a / (1 - a))`, `a = exp(-T / velocity_filter)`
    /// (the exact lag of the filtered difference on a ramp of the rate).
    pub rate_lag_compensation: bool,
}

impl<T: Real> Default for ControllerParams<T> {
    /// `Kp = 4000 /s^2`, `Kv = 110 /s` (63 rad/s, damping 0.87: the
    /// largest `Kp` whose loop keeps 35 degrees of phase margin and a gain
    /// margin of 3 with a period of bus delay and a rate bound under
    /// 250 Hz, docs/control.md "Gains and margins"), 1 kHz, 1 ms rate filter, minimum 2-norm distribution, 1200 N, feed-forward
    /// lead 3.5 ms (the 3 ms drive lag and half the 1 ms hold), rate-lag
    /// compensation on.
    fn default() -> Self {
        ControllerParams {
            law: ControlLaw::ComputedTorque,
            fk: FkMethod::ClosedForm,
            fk_options: FkOptions {
                check_singularity: false,
                ..FkOptions::default()
            },
            kp: Vector3::repeat(T::c(4000.0)),
            kv: Vector3::repeat(T::c(110.0)),
            period: T::c(1e-3),
            velocity_filter: T::c(1e-3),
            distribution: DistributionOptions::default(),
            max_fk_failures: 5,
            feedforward_lead: T::c(3.5e-3),
            rate_lag_compensation: true,
        }
    }
}

/// Why controller settings were rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControllerError {
    /// A gain is negative or not finite.
    BadGain,
    /// The period is not positive and finite.
    BadPeriod,
    /// The rate filter time constant is negative or not finite.
    BadFilter,
    /// The force limit is not positive, or the preload not finite.
    BadDistribution,
    /// The feed-forward lead is negative, not finite, or over 1 s.
    BadLead,
}

impl core::fmt::Display for ControllerError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            ControllerError::BadGain => "control gains must be finite and non-negative",
            ControllerError::BadPeriod => "the control period must be positive",
            ControllerError::BadFilter => "the rate filter time constant must be >= 0",
            ControllerError::BadDistribution => {
                "the force limit must be positive and the preload finite"
            }
            ControllerError::BadLead => "the feed-forward lead must be in [0, 1] s",
        })
    }
}

#[cfg(feature = "std")]
impl std::error::Error for ControllerError {}

/// What happened in one cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ControlStatus {
    /// Status of this cycle's FK solve.
    pub fk: FkStatus,
    /// The FK result was not used; the pose is the prediction.
    pub fk_fallback: bool,
    /// A learned estimate could not be vouched for (its engine flagged it,
    /// or its leg residual exceeded the threshold) and was refined by least
    /// squares from it ([`Controller::update_learned`]).
    pub fk_refined: bool,
    /// The distribution moved the preload/optimum to respect the limits.
    pub limited: bool,
    /// The torque could not be produced within the limits: forces clipped.
    pub saturated: bool,
    /// A measured force is not finite or beyond the limit.
    pub force_sensor_fault: bool,
    /// The controller cannot be trusted (too many FK failures, or a
    /// non-finite torque): setpoints are zero.
    pub fault: bool,
}

/// The result of one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput<T: Real> {
    /// Force setpoints for the drives (within the limit, finite).
    pub setpoints: ForceSetpoints<T>,
    /// The controller's estimate of the state.
    pub estimate: JointState<T>,
    /// Tracking error `theta_d - theta_hat` (rad).
    pub error: Vector3<T>,
    /// Requested generalised torque (N m).
    pub tau: Vector3<T>,
    /// Flags.
    pub status: ControlStatus,
}

/// What a [`Controller`] carries from one cycle to the next: for
/// checkpoints, and for linearising the loop by finite differences.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerMemory<T: Real> {
    /// The last estimate (angles, filtered rates); `None` before the first cycle.
    pub estimate: Option<JointState<T>>,
    /// The last cycle's feed-forward leg forces `J^+ tau_ff` (computed
    /// torque only).
    pub feedforward: Option<Vector4<T>>,
}

/// The controller. See the module documentation.
#[derive(Debug, Clone)]
pub struct Controller<T: Real> {
    model: Dynamics<T>,
    params: ControllerParams<T>,
    pd_kp: Matrix3<T>,
    pd_kv: Matrix3<T>,
    estimate: Option<JointState<T>>,
    fk_failures: u16,
    filter_a: T,
    rate_lag: T,
    prev_ff: Option<Vector4<T>>,
    missed: u16,
}

impl<T: Real> Controller<T> {
    /// A controller using `model` as its nominal model `M0, N0`.
    pub fn new(model: Dynamics<T>, params: ControllerParams<T>) -> Result<Self, ControllerError> {
        let gains_ok = params
            .kp
            .iter()
            .chain(params.kv.iter())
            .all(|g| g.finite() && *g >= T::zero());
        if !gains_ok {
            return Err(ControllerError::BadGain);
        }
        if !(params.period.finite() && params.period > T::zero()) {
            return Err(ControllerError::BadPeriod);
        }
        if !(params.velocity_filter.finite() && params.velocity_filter >= T::zero()) {
            return Err(ControllerError::BadFilter);
        }
        let lead = params.feedforward_lead;
        if !(lead.finite() && lead >= T::zero() && lead <= T::one()) {
            return Err(ControllerError::BadLead);
        }
        let d = &params.distribution;
        if !(d.limit.finite() && d.limit > T::zero() && d.preload.finite()) {
            return Err(ControllerError::BadDistribution);
        }
        let m0 = model.mass_matrix(&Vector3::zeros());
        let pd_kp = m0 * Matrix3::from_diagonal(&params.kp);
        let pd_kv = m0 * Matrix3::from_diagonal(&params.kv);
        let filter_a = if params.velocity_filter > T::zero() {
            (-params.period / params.velocity_filter).exp()
        } else {
            T::zero()
        };
        let rate_lag = if params.rate_lag_compensation {
            params.period * (T::c(0.5) + filter_a / (T::one() - filter_a))
        } else {
            T::zero()
        };
        Ok(Controller {
            model,
            params,
            pd_kp,
            pd_kv,
            estimate: None,
            fk_failures: 0,
            filter_a,
            rate_lag,
            prev_ff: None,
            missed: 0,
        })
    }

    /// The settings.
    pub fn params(&self) -> &ControllerParams<T> {
        &self.params
    }

    /// The nominal model.
    pub fn model(&self) -> &Dynamics<T> {
        &self.model
    }

    /// The PD torque gains `M0(0) Kp`, `M0(0) Kv`.
    pub fn pd_gains(&self) -> (Matrix3<T>, Matrix3<T>) {
        (self.pd_kp, self.pd_kv)
    }

    /// Forgets the state estimate (next cycle starts from its FK, at rest).
    pub fn reset(&mut self) {
        self.estimate = None;
        self.prev_ff = None;
        self.fk_failures = 0;
        self.missed = 0;
    }

    /// The state carried between cycles.
    pub fn memory(&self) -> ControllerMemory<T> {
        ControllerMemory {
            estimate: self.estimate,
            feedforward: self.prev_ff,
        }
    }

    /// Replaces the state carried between cycles (see [`Controller::memory`]).
    pub fn set_memory(&mut self, m: ControllerMemory<T>) {
        self.estimate = m.estimate;
        self.prev_ff = m.feedforward;
    }

    /// The lag `delta` (s) of the filtered rate estimate that the
    /// computed-torque law corrects for (0 when
    /// [`ControllerParams::rate_lag_compensation`] is off).
    pub fn rate_lag(&self) -> T {
        self.rate_lag
    }

    /// A cycle passed without an update (its feedback was incomplete): the
    /// next update spans one more period, so its rate estimate divides by
    /// the true elapsed time (and the FK seed is predicted over it) instead
    /// of seeing a two-period step as a doubled rate.
    pub fn cycle_missed(&mut self) {
        self.missed = self.missed.saturating_add(1);
    }

    /// Periods since the last update (1 when no cycle was missed).
    fn periods(&self) -> T {
        // In T (no f64 on an f32 MCU); for f64 the same value as before.
        T::of_u32(self.missed.into()) + T::one()
    }

    /// One control cycle from the sensors. `forces` are the measured
    /// actuator forces (N), used for monitoring. The FK solver is
    /// [`ControllerParams::fk`], chosen at run time (both are linked).
    pub fn update(
        &mut self,
        lengths: &LegLengths<T>,
        forces: &[T; 4],
        desired: &DesiredState<T>,
    ) -> ControlOutput<T> {
        match self.params.fk {
            FkMethod::ClosedForm => self.update_with(&fk::ClosedForm, lengths, forces, desired),
            FkMethod::LeastSquares => self.update_with(&fk::LeastSquares, lengths, forces, desired),
        }
    }

    /// [`Controller::update`] with the FK solver `solver` instead of
    /// [`ControllerParams::fk`]: an image built around one solver links
    /// only that one (docs/firmware.md).
    pub fn update_with<S: fk::FkSolver<T>>(
        &mut self,
        solver: &S,
        lengths: &LegLengths<T>,
        forces: &[T; 4],
        desired: &DesiredState<T>,
    ) -> ControlOutput<T> {
        let predicted = self.estimate.map(|s| {
            Pose::from_vector(&(s.theta + s.theta_dot * (self.params.period * self.periods())))
        });
        let g = self.model.geometry();
        let opts = &self.params.fk_options;
        let sol = solver.solve(g, lengths, predicted.as_ref(), opts);
        self.finish(sol, predicted, false, forces, desired)
    }

    /// One control cycle whose FK is a learned estimate `est` of `lengths`
    /// (a trained model run by the caller): the estimate is checked through
    /// the IK ([`fk::check_learned`], RMS leg residual at most `max_rms`,
    /// e.g. [`fk::VOUCH_RMS`]); one it cannot vouch for is refined by least
    /// squares from it (up to `fk_options.max_iterations` steps), and if
    /// even that answer is unusable the cycle falls back to the prediction
    /// like any FK failure (counted towards `max_fk_failures`, then a
    /// fault). `refine_steps > 0` refines every vouched-for estimate too,
    /// by exactly that many Gauss-Newton steps ([`fk::refine`]: the
    /// learned-plus-refined FK).
    pub fn update_learned(
        &mut self,
        lengths: &LegLengths<T>,
        est: &LearnedEstimate<T>,
        max_rms: T,
        refine_steps: u8,
        forces: &[T; 4],
        desired: &DesiredState<T>,
    ) -> ControlOutput<T> {
        let predicted = self.estimate.map(|s| {
            Pose::from_vector(&(s.theta + s.theta_dot * (self.params.period * self.periods())))
        });
        let o = &self.params.fk_options;
        let g = self.model.geometry();
        let c = fk::check_learned(g, lengths, est, max_rms, o.max_iterations, o);
        let sol = if refine_steps > 0 && !c.refined {
            fk::refine(g, lengths, &est.pose, refine_steps, o)
        } else {
            c.solution
        };
        self.finish(sol, predicted, c.refined, forces, desired)
    }

    fn finish(
        &mut self,
        sol: FkSolution<T>,
        predicted: Option<Pose<T>>,
        refined: bool,
        forces: &[T; 4],
        desired: &DesiredState<T>,
    ) -> ControlOutput<T> {
        let usable = matches!(sol.status, FkStatus::Ok | FkStatus::OutsideWorkspace);
        let (pose, fallback) = match (usable, predicted) {
            (true, _) => (Some(sol.pose), false),
            (false, Some(p)) => (Some(p), true),
            (false, None) => (None, true),
        };
        let mut out = self.update_from_pose(pose, desired, sol.status, fallback);
        out.status.fk_refined = refined;
        let lim = self.params.distribution.limit;
        out.status.force_sensor_fault = forces
            .iter()
            .any(|f| !f.finite() || f.abs() > lim * T::c(1.05));
        out
    }

    /// One control cycle from a pose estimated elsewhere (e.g. a learned FK
    /// model). `pose = None` means no estimate is available this cycle.
    pub fn update_from_pose(
        &mut self,
        pose: Option<Pose<T>>,
        desired: &DesiredState<T>,
        fk_status: FkStatus,
        fallback: bool,
    ) -> ControlOutput<T> {
        let mut status = ControlStatus {
            fk: fk_status,
            fk_fallback: fallback,
            fk_refined: false,
            limited: false,
            saturated: false,
            force_sensor_fault: false,
            fault: false,
        };
        if fallback {
            self.fk_failures = self.fk_failures.saturating_add(1);
        } else {
            self.fk_failures = 0;
        }
        let desired_ok = desired
            .theta
            .iter()
            .chain(desired.theta_dot.iter())
            .chain(desired.theta_dd.iter())
            .all(|x| x.finite());
        let theta = match pose {
            Some(p) if p.is_finite() && desired_ok => p.to_vector(),
            _ => return self.faulted(status),
        };
        if self.fk_failures > self.params.max_fk_failures {
            return self.faulted(status);
        }
        let estimate = match self.estimate {
            None => JointState::at_rest(theta),
            Some(prev) => {
                let n = self.missed as i32 + 1;
                let raw = (theta - prev.theta) / (self.params.period * self.periods());
                let a = self.filter_a.powi(n);
                JointState {
                    theta,
                    theta_dot: prev.theta_dot * a + raw * (T::one() - a),
                }
            }
        };
        self.estimate = Some(estimate);
        let elapsed = self.params.period * self.periods();
        self.missed = 0;
        let (tau, j_theta, estimate) = match self.params.law {
            ControlLaw::ComputedTorque => {
                // The filtered difference lags the rate by `rate_lag`; the
                // motion's acceleration is the desired one (to the
                // tracking error), so the rate now is ahead by that much.
                let estimate = JointState {
                    theta: estimate.theta,
                    theta_dot: estimate.theta_dot + desired.theta_dd * self.rate_lag,
                };
                let t = self.model.terms(&estimate);
                let e = desired.theta - estimate.theta;
                let e_dot = desired.theta_dot - estimate.theta_dot;
                // The drives lag the leg forces, not the torque: lead the
                // feed-forward's forces `F_ff = J^+ tau_ff` and map the lead
                // back, `J^T lead (F_ff - F_ff,prev) / dt`, which is
                // `lead (tau_ff - J^T F_ff,prev) / dt` (`J^T J^+ = I`).
                let ff = t.m * desired.theta_dd + t.v + t.g;
                let f_ff = distribution::min_two_norm(&t.j_theta, &ff);
                let lead = match (self.prev_ff, f_ff) {
                    (Some(p), Some(_)) => {
                        (ff - t.j_theta.transpose() * p) * (self.params.feedforward_lead / elapsed)
                    }
                    _ => Vector3::zeros(),
                };
                self.prev_ff = f_ff;
                let fb = self.params.kp.component_mul(&e) + self.params.kv.component_mul(&e_dot);
                (ff + lead + t.m * fb, t.j_theta, estimate)
            }
            ControlLaw::Pd => {
                let e = desired.theta - estimate.theta;
                let e_dot = desired.theta_dot - estimate.theta_dot;
                (
                    self.pd_kp * e + self.pd_kv * e_dot,
                    kinematics::jacobian_theta(self.model.geometry(), &estimate.pose()),
                    estimate,
                )
            }
        };
        let e = desired.theta - estimate.theta;
        let d = distribution::distribute(&j_theta, &tau, &self.params.distribution);
        if d.invalid {
            return self.faulted(status);
        }
        status.limited = d.limited;
        status.saturated = d.infeasible;
        ControlOutput {
            setpoints: d.forces,
            estimate,
            error: e,
            tau,
            status,
        }
    }

    fn faulted(&self, mut status: ControlStatus) -> ControlOutput<T> {
        status.fault = true;
        let estimate = self
            .estimate
            .unwrap_or_else(|| JointState::at_rest(Vector3::zeros()));
        ControlOutput {
            setpoints: ForceSetpoints::zero(),
            estimate,
            error: Vector3::zeros(),
            tau: Vector3::zeros(),
            status,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_parses_back_and_names_are_distinct() {
        for l in ControlLaw::ALL {
            assert_eq!(ControlLaw::from_name(l.as_str()), Some(l));
            assert_eq!(std::format!("{l}"), l.as_str());
        }
        for m in FkMethod::ALL {
            assert_eq!(FkMethod::from_name(m.as_str()), Some(m));
            assert_eq!(std::format!("{m}"), m.as_str());
        }
        assert_ne!(ControlLaw::ALL[0].as_str(), ControlLaw::ALL[1].as_str());
        assert_ne!(FkMethod::ALL[0].as_str(), FkMethod::ALL[1].as_str());
        assert_eq!(ControlLaw::from_name("both"), None);
        assert_eq!(FkMethod::from_name(""), None);
    }
}
