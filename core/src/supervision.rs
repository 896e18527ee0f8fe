//! Motion supervision: every control cycle, from measured data only, is the
//! machine still moving as it may? (issue 14)
//!
//! [`MotionSupervisor::check`] takes the cycle's measured leg lengths, the
//! desired angles and the force setpoints the controller computed, and
//! evaluates, in this order:
//!
//! 1. every input finite ([`MotionLimit::NonFinite`]; NaN is never a pass);
//! 2. each leg inside its stroke, less the legs' stopping distance
//!    ([`MotionLimit::Stroke`]);
//! 3. each leg's speed from two successive samples
//!    ([`MotionLimit::LegRate`]);
//! 4. the pose: the closed-form FK of the measured lengths (its own, not the
//!    controller's estimate, so a wrong FK engine or a stale prediction
//!    cannot hide a motion). When the lengths are not consistent
//!    ([`FkStatus::Inconsistent`], [`FkStatus::NearSingular`], ...) there is no
//!    measured pose this cycle and 5-7 are skipped: that is a sensor fault,
//!    which the FK rule of the controller and the leg-rate plausibility
//!    check own;
//! 5. each angle inside the workspace plus the pose trip margin
//!    ([`MotionLimit::Workspace`]);
//! 6. each angle's rate from two successive poses
//!    ([`MotionLimit::AngularRate`]);
//! 7. the tracking error, measured pose against the desired one
//!    ([`MotionLimit::TrackingError`]);
//! 8. the force setpoints: more than [`SupervisionParams::saturation_cycles`]
//!    consecutive cycles with a setpoint at the force limit
//!    ([`MotionLimit::Saturation`]).
//!
//! The first violation is returned as a [`MotionFault`]: which limit, which
//! axis or leg, the value and the limit as raw numbers (no formatting here;
//! the std side prints them).
//!
//! **Trip thresholds from the stopping distance.** After a trip the safe
//! stop needs [`REACTION_CYCLES`] control periods (the detection cycle, the
//! two-cycle setpoint ramp to the gravity hold, then NMT stop), the drives'
//! force lag to establish their hold, and [`SupervisionParams::hold_time`]
//! for the holding drives to stop the platform. Moving at no more than the
//! rate limit, the platform covers at most
//! `stop = max_angular_rate * reaction_time` in that time
//! ([`Thresholds::reaction_time`]), so the pose trips at
//! `workspace_limit + stop_margin - stop` ([`Thresholds::pose_trip`]) and
//! stops within `workspace_limit + stop_margin`. The legs likewise trip
//! `max_leg_rate * reaction_time` inside their stroke. The derivation and
//! its figures are in docs/reliability.md ("Motion supervision").

use crate::fk::{self, FkOptions, FkStatus};
use crate::geometry::Geometry;
use crate::kinematics::LegLengths;
use crate::real::Real;
use crate::trajectory::DesiredState;
use nalgebra::Vector3;

/// Control periods from the cycle whose sample shows a violation to the NMT
/// stop: the detection cycle plus the two cycles of the safe stop's
/// setpoint ramp (`shoulder_canopen::supervision::SAFE_STOP_CYCLES` + 1;
/// a test there keeps the two equal).
pub const REACTION_CYCLES: u8 = 3;

/// Which limit a [`MotionFault`] names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotionLimit {
    /// An input is NaN or infinite; `index`: 0..=3 a leg length, 4..=6 a
    /// desired angle, 7..=9 a desired rate, 10..=12 a desired acceleration,
    /// 13..=16 a force setpoint, 17 the time step.
    NonFinite,
    /// The desired motion is faster than the angular-rate limit (a
    /// trajectory the supervision would stop anyway, found before the
    /// platform follows it); `index`: the axis.
    DesiredRate,
    /// The desired acceleration exceeds
    /// [`SupervisionParams::max_desired_acceleration`]; `index`: the axis.
    DesiredAcceleration,
    /// A leg outside its stroke (less its stopping distance); `index`: the leg.
    Stroke,
    /// A leg moved faster than the leg-rate limit; `index`: the leg.
    LegRate,
    /// An angle beyond the workspace plus the pose trip margin; `index`:
    /// the axis (0 x, 1 y, 2 z).
    Workspace,
    /// An angle changed faster than the angular-rate limit; `index`: the axis.
    AngularRate,
    /// Measured pose and desired pose differ by more than the limit;
    /// `index`: the axis.
    TrackingError,
    /// A force setpoint at the limit for too many consecutive cycles;
    /// `index`: the first leg at the limit; value and limit are cycles.
    Saturation,
}

impl MotionLimit {
    /// Every limit, in the order they are checked.
    pub const ALL: [MotionLimit; 9] = [
        MotionLimit::NonFinite,
        MotionLimit::DesiredRate,
        MotionLimit::DesiredAcceleration,
        MotionLimit::Stroke,
        MotionLimit::LegRate,
        MotionLimit::Workspace,
        MotionLimit::AngularRate,
        MotionLimit::TrackingError,
        MotionLimit::Saturation,
    ];

    /// A short stable name (fault kinds, tables): `motion-workspace`, ...
    pub const fn name(self) -> &'static str {
        match self {
            MotionLimit::NonFinite => "motion-non-finite",
            MotionLimit::DesiredRate => "motion-desired-rate",
            MotionLimit::DesiredAcceleration => "motion-desired-acceleration",
            MotionLimit::Stroke => "motion-stroke",
            MotionLimit::LegRate => "motion-leg-rate",
            MotionLimit::Workspace => "motion-workspace",
            MotionLimit::AngularRate => "motion-angular-rate",
            MotionLimit::TrackingError => "motion-tracking-error",
            MotionLimit::Saturation => "motion-saturation",
        }
    }

    /// The unit of [`MotionFault::value`] and [`MotionFault::limit`].
    pub const fn unit(self) -> &'static str {
        match self {
            MotionLimit::NonFinite => "",
            MotionLimit::Stroke => "m",
            MotionLimit::LegRate => "m/s",
            MotionLimit::Workspace | MotionLimit::TrackingError => "rad",
            MotionLimit::AngularRate | MotionLimit::DesiredRate => "rad/s",
            MotionLimit::DesiredAcceleration => "rad/s^2",
            MotionLimit::Saturation => "cycles",
        }
    }

    /// `true` when `index` names an axis (else a leg, or an input).
    pub const fn is_axis(self) -> bool {
        matches!(
            self,
            MotionLimit::Workspace
                | MotionLimit::AngularRate
                | MotionLimit::TrackingError
                | MotionLimit::DesiredRate
                | MotionLimit::DesiredAcceleration
        )
    }
}

/// A violated motion limit: which one, where, the value and the limit
/// (raw numbers, in [`MotionLimit::unit`]; for a stroke violation below the
/// stroke the limit is the lower trip length).
///
/// Equality compares the numbers bit for bit, so a fault with a NaN value
/// equals itself.
#[derive(Debug, Clone, Copy)]
pub struct MotionFault {
    /// The limit.
    pub limit_kind: MotionLimit,
    /// The axis (0..=2) or leg (0..=3), or the input for
    /// [`MotionLimit::NonFinite`].
    pub index: u8,
    /// The value seen.
    pub value: f32,
    /// The limit it crossed.
    pub limit: f32,
}

impl PartialEq for MotionFault {
    fn eq(&self, other: &Self) -> bool {
        self.limit_kind == other.limit_kind
            && self.index == other.index
            && self.value.to_bits() == other.value.to_bits()
            && self.limit.to_bits() == other.limit.to_bits()
    }
}

impl Eq for MotionFault {}

impl MotionFault {
    fn new<T: Real>(limit_kind: MotionLimit, index: usize, value: T, limit: T) -> Self {
        MotionFault {
            limit_kind,
            index: index as u8,
            value: value.to_f64() as f32,
            limit: limit.to_f64() as f32,
        }
    }
}

/// The motion limits (the `[supervision]` section of the parameter file).
/// Defaults: see [`SupervisionParams::default`] and docs/reliability.md.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupervisionParams<T> {
    /// How far beyond the workspace limit (rad, each angle) the platform may
    /// be when it has stopped after a trip.
    pub stop_margin: T,
    /// Largest angle rate (rad/s, each angle).
    pub max_angular_rate: T,
    /// Largest leg speed (m/s).
    pub max_leg_rate: T,
    /// Largest tracking error, measured pose against desired (rad, each angle).
    pub max_tracking_error: T,
    /// Largest desired acceleration (rad/s^2, each angle).
    pub max_desired_acceleration: T,
    /// Shortest leg length of the actuators' stroke (m).
    pub stroke_min: T,
    /// Longest leg length of the actuators' stroke (m).
    pub stroke_max: T,
    /// Consecutive cycles with a force setpoint at the limit that are
    /// tolerated; one more is a fault.
    pub saturation_cycles: u16,
    /// Time the holding drives take to stop the platform after NMT stop (s),
    /// part of the reaction time.
    pub hold_time: T,
    /// Noise allowance of an FK angle between two samples (rad), added to
    /// the allowed change of each angle.
    pub angle_resolution: T,
    /// Noise allowance of a leg length between two samples (m).
    pub length_resolution: T,
}

impl<T: Real> Default for SupervisionParams<T> {
    /// * `stop_margin` 0.05 rad (about 3 degrees beyond the `pi/6` cube);
    /// * `max_angular_rate` 2 rad/s: 4x the sample trajectory's peak rate
    ///   (0.5 rad/s), 2.4x the FK-evaluation motion's (0.84 rad/s);
    /// * `max_leg_rate` 0.8 m/s: the largest leg speed 2 rad/s can give in
    ///   the workspace (row 1-norm of `J_theta` at most 0.36 m/rad, design
    ///   §1.6), rounded up;
    /// * `max_tracking_error` 0.05 rad (the closed loop tracks to ~1e-3 rad);
    /// * `max_desired_acceleration` 20 rad/s^2: 15x the reference motions'
    ///   peak (1.3 rad/s^2);
    /// * stroke 0.100 to 0.450 m: docs/design.md gives no actuator stroke;
    ///   this one is design §1.7's leg span over the workspace cube (0.159
    ///   to 0.395 m) widened so that the trip lengths (stroke less the legs'
    ///   stopping distance, 47 mm at 500 Hz) stay outside the span of the
    ///   cube plus 0.02 rad (0.154 to 0.397 m);
    /// * `saturation_cycles` 10;
    /// * `hold_time` 50 ms: the simulated drives' hold law (1000 N/m,
    ///   20 N s/m per leg) makes the held platform a spring of natural
    ///   frequency about 22 rad/s (a swing period of about 0.28 s, measured:
    ///   docs/reliability.md), which stops a platform moving at `v` within
    ///   `v / 22 rad/s`, i.e. `v` times 45 ms;
    /// * `angle_resolution` 2e-4 rad: twice the worst FK error of 1 um
    ///   LVDT noise (design §5, 1.1e-4 rad);
    /// * `length_resolution` 2e-6 m: twice the LVDT resolution (design §2.2).
    fn default() -> Self {
        SupervisionParams {
            stop_margin: T::c(0.05),
            max_angular_rate: T::c(2.0),
            max_leg_rate: T::c(0.8),
            max_tracking_error: T::c(0.05),
            max_desired_acceleration: T::c(20.0),
            stroke_min: T::c(0.100),
            stroke_max: T::c(0.450),
            saturation_cycles: 10,
            hold_time: T::c(0.050),
            angle_resolution: T::c(2e-4),
            length_resolution: T::c(2e-6),
        }
    }
}

/// Why supervision settings were rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SupervisionError {
    /// A limit is not a positive finite number (the field's name).
    NotPositive(&'static str),
    /// The stroke is empty (`stroke_min >= stroke_max`).
    EmptyStroke,
    /// The control period or the force lag is not usable.
    BadTiming,
    /// The geometry is not valid (the caller could not build it).
    BadGeometry,
    /// The stopping distance at the rate limit exceeds the workspace plus
    /// the margin: no pose trip can stop the platform in time.
    NoPoseTrip,
    /// The legs' stopping distance leaves nothing of the stroke.
    NoStrokeTrip,
}

impl core::fmt::Display for SupervisionError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SupervisionError::NotPositive(name) => {
                f.write_str(name)?;
                f.write_str(" must be a positive number")
            }
            SupervisionError::EmptyStroke => f.write_str("stroke_min must be below stroke_max"),
            SupervisionError::BadTiming => {
                f.write_str("the control period must be positive and the force lag >= 0")
            }
            SupervisionError::BadGeometry => f.write_str("the geometry is not valid"),
            SupervisionError::NoPoseTrip => f.write_str(
                "max_angular_rate x the reaction time exceeds workspace_limit + stop_margin: \
                 lower the rate limit or raise the margin",
            ),
            SupervisionError::NoStrokeTrip => f.write_str(
                "max_leg_rate x the reaction time leaves nothing of the stroke: lower the leg \
                 rate limit or widen the stroke",
            ),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for SupervisionError {}

/// The trip thresholds derived from the limits, the geometry's workspace,
/// the control period and the drives' force lag.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thresholds<T> {
    /// From the sample showing a violation to a stopped platform (s):
    /// `REACTION_CYCLES * period + force_lag + hold_time`.
    pub reaction_time: T,
    /// Angle covered at the rate limit in the reaction time (rad).
    pub stop_distance: T,
    /// An angle beyond this trips (rad): `workspace_limit + stop_margin -
    /// stop_distance`.
    pub pose_trip: T,
    /// Where the platform has stopped at the latest (rad):
    /// `workspace_limit + stop_margin`.
    pub stop_limit: T,
    /// A leg shorter than this trips (m): `stroke_min + max_leg_rate *
    /// reaction_time`.
    pub leg_trip_min: T,
    /// A leg longer than this trips (m): `stroke_max - max_leg_rate *
    /// reaction_time`.
    pub leg_trip_max: T,
}

impl<T: Real> SupervisionParams<T> {
    /// Checks the limits and derives the trip thresholds for a machine with
    /// `workspace_limit` (rad), a control `period` (s) and drives with
    /// `force_lag` (s).
    pub fn thresholds(
        &self,
        workspace_limit: T,
        period: T,
        force_lag: T,
    ) -> Result<Thresholds<T>, SupervisionError> {
        let positive = [
            (self.stop_margin, "stop_margin"),
            (self.max_angular_rate, "max_angular_rate"),
            (self.max_leg_rate, "max_leg_rate"),
            (self.max_tracking_error, "max_tracking_error"),
            (self.max_desired_acceleration, "max_desired_acceleration"),
            (self.stroke_min, "stroke_min"),
            (self.stroke_max, "stroke_max"),
            (self.angle_resolution, "angle_resolution"),
            (self.length_resolution, "length_resolution"),
        ];
        for (v, name) in positive {
            if !(v.finite() && v > T::zero()) {
                return Err(SupervisionError::NotPositive(name));
            }
        }
        if !(self.hold_time.finite() && self.hold_time >= T::zero()) {
            return Err(SupervisionError::NotPositive("hold_time"));
        }
        if self.saturation_cycles == 0 {
            return Err(SupervisionError::NotPositive("saturation_cycles"));
        }
        if !(self.stroke_min < self.stroke_max) {
            return Err(SupervisionError::EmptyStroke);
        }
        if !(period.finite() && period > T::zero() && force_lag.finite() && force_lag >= T::zero())
        {
            return Err(SupervisionError::BadTiming);
        }
        let reaction_time = period * T::c(f64::from(REACTION_CYCLES)) + force_lag + self.hold_time;
        let stop_distance = self.max_angular_rate * reaction_time;
        let stop_limit = workspace_limit + self.stop_margin;
        let pose_trip = stop_limit - stop_distance;
        if !(pose_trip > T::zero()) {
            return Err(SupervisionError::NoPoseTrip);
        }
        let leg_stop = self.max_leg_rate * reaction_time;
        let leg_trip_min = self.stroke_min + leg_stop;
        let leg_trip_max = self.stroke_max - leg_stop;
        if !(leg_trip_min < leg_trip_max) {
            return Err(SupervisionError::NoStrokeTrip);
        }
        Ok(Thresholds {
            reaction_time,
            stop_distance,
            pose_trip,
            stop_limit,
            leg_trip_min,
            leg_trip_max,
        })
    }
}

/// The supervisor: the limits, their trip thresholds and the previous
/// sample. See the module documentation.
#[derive(Debug, Clone)]
pub struct MotionSupervisor<T: Real> {
    geometry: Geometry<T>,
    params: SupervisionParams<T>,
    thresholds: Thresholds<T>,
    fk_options: FkOptions<T>,
    force_limit: T,
    last_lengths: Option<[T; 4]>,
    last_pose: Option<Vector3<T>>,
    saturated: u16,
}

impl<T: Real> MotionSupervisor<T> {
    /// A supervisor for `geometry` at control `period` (s), drives with
    /// `force_lag` (s) and `force_limit` (N); `fk_options` decide when the
    /// measured lengths give a pose (their residual and condition limits).
    pub fn new(
        geometry: Geometry<T>,
        params: SupervisionParams<T>,
        fk_options: FkOptions<T>,
        period: T,
        force_lag: T,
        force_limit: T,
    ) -> Result<Self, SupervisionError> {
        let thresholds = params.thresholds(geometry.workspace_limit(), period, force_lag)?;
        if !(force_limit.finite() && force_limit > T::zero()) {
            return Err(SupervisionError::NotPositive("force_limit"));
        }
        Ok(MotionSupervisor {
            geometry,
            params,
            thresholds,
            fk_options,
            force_limit,
            last_lengths: None,
            last_pose: None,
            saturated: 0,
        })
    }

    /// The limits.
    pub fn params(&self) -> &SupervisionParams<T> {
        &self.params
    }

    /// The trip thresholds.
    pub fn thresholds(&self) -> &Thresholds<T> {
        &self.thresholds
    }

    /// Forgets the previous sample and the saturation count.
    pub fn reset(&mut self) {
        self.last_lengths = None;
        self.last_pose = None;
        self.saturated = 0;
    }

    /// One cycle: `lengths` measured (m), `dt` (s) since the previous
    /// checked sample (the rates are not checked on the first one, nor
    /// after [`MotionSupervisor::reset`] or a fault), the `desired` state
    /// of the cycle, `setpoints` the controller computed for it (N).
    pub fn check(
        &mut self,
        lengths: &LegLengths<T>,
        dt: T,
        desired: &DesiredState<T>,
        setpoints: &[T; 4],
    ) -> Result<(), MotionFault> {
        let r = self.check_inner(lengths, dt, desired, setpoints);
        if r.is_err() {
            self.last_lengths = None;
            self.last_pose = None;
        }
        r
    }

    fn check_inner(
        &mut self,
        lengths: &LegLengths<T>,
        dt: T,
        state: &DesiredState<T>,
        setpoints: &[T; 4],
    ) -> Result<(), MotionFault> {
        let desired = &state.theta;
        let nan = |i: usize, v: T| MotionFault::new(MotionLimit::NonFinite, i, v, T::zero());
        for (i, l) in lengths.0.iter().enumerate() {
            if !l.finite() {
                return Err(nan(i, *l));
            }
        }
        let wanted = state
            .theta
            .iter()
            .chain(state.theta_dot.iter())
            .chain(state.theta_dd.iter());
        for (i, d) in wanted.enumerate() {
            if !d.finite() {
                return Err(nan(4 + i, *d));
            }
        }
        for (i, f) in setpoints.iter().enumerate() {
            if !f.finite() {
                return Err(nan(13 + i, *f));
            }
        }
        if !(dt.finite() && dt > T::zero()) {
            return Err(nan(17, dt));
        }
        let th = self.thresholds;
        let p = self.params;
        // 1b. The desired motion itself (commanded, not measured: a
        // trajectory beyond the limits is stopped before it is followed).
        for i in 0..3 {
            if !(state.theta_dot[i].abs() <= p.max_angular_rate) {
                return Err(MotionFault::new(
                    MotionLimit::DesiredRate,
                    i,
                    state.theta_dot[i],
                    p.max_angular_rate,
                ));
            }
            if !(state.theta_dd[i].abs() <= p.max_desired_acceleration) {
                return Err(MotionFault::new(
                    MotionLimit::DesiredAcceleration,
                    i,
                    state.theta_dd[i],
                    p.max_desired_acceleration,
                ));
            }
        }
        // 2. Stroke.
        for (i, &l) in lengths.0.iter().enumerate() {
            if l < th.leg_trip_min {
                return Err(MotionFault::new(MotionLimit::Stroke, i, l, th.leg_trip_min));
            }
            if l > th.leg_trip_max {
                return Err(MotionFault::new(MotionLimit::Stroke, i, l, th.leg_trip_max));
            }
        }
        // 3. Leg rates.
        if let Some(prev) = self.last_lengths {
            let allowed = p.max_leg_rate * dt + p.length_resolution * T::c(2.0);
            for i in 0..4 {
                let d = (lengths.0[i] - prev[i]).abs();
                if !(d <= allowed) {
                    let rate = (d - p.length_resolution * T::c(2.0)) / dt;
                    return Err(MotionFault::new(
                        MotionLimit::LegRate,
                        i,
                        rate,
                        p.max_leg_rate,
                    ));
                }
            }
        }
        self.last_lengths = Some(lengths.0);
        // 4. The measured pose, when the lengths give one.
        let sol = fk::closed_form(&self.geometry, lengths, &self.fk_options);
        let measured =
            matches!(sol.status, FkStatus::Ok | FkStatus::OutsideWorkspace) && sol.pose.is_finite();
        if measured {
            let theta = sol.pose.to_vector();
            // 5. Workspace.
            for i in 0..3 {
                if !(theta[i].abs() <= th.pose_trip) {
                    return Err(MotionFault::new(
                        MotionLimit::Workspace,
                        i,
                        theta[i],
                        th.pose_trip,
                    ));
                }
            }
            // 6. Angular rates.
            if let Some(prev) = self.last_pose {
                let allowed = p.max_angular_rate * dt + p.angle_resolution * T::c(2.0);
                for i in 0..3 {
                    let d = (theta[i] - prev[i]).abs();
                    if !(d <= allowed) {
                        let rate = (d - p.angle_resolution * T::c(2.0)) / dt;
                        return Err(MotionFault::new(
                            MotionLimit::AngularRate,
                            i,
                            rate,
                            p.max_angular_rate,
                        ));
                    }
                }
            }
            self.last_pose = Some(theta);
            // 7. Tracking error.
            for i in 0..3 {
                let e = desired[i] - theta[i];
                if !(e.abs() <= p.max_tracking_error) {
                    return Err(MotionFault::new(
                        MotionLimit::TrackingError,
                        i,
                        e,
                        p.max_tracking_error,
                    ));
                }
            }
        } else {
            // No measured pose: the next rate check starts afresh.
            self.last_pose = None;
        }
        // 8. Saturation of the commanded forces.
        let at_limit = self.force_limit * T::c(1.0 - 1e-6);
        match setpoints.iter().position(|f| f.abs() >= at_limit) {
            Some(i) => {
                self.saturated = self.saturated.saturating_add(1);
                if self.saturated > p.saturation_cycles {
                    return Err(MotionFault::new(
                        MotionLimit::Saturation,
                        i,
                        T::c(f64::from(self.saturated)),
                        T::c(f64::from(p.saturation_cycles)),
                    ));
                }
            }
            None => self.saturated = 0,
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::GeometryParams;

    const W: f64 = core::f64::consts::FRAC_PI_6;

    /// Leg lengths of the default geometry at `(tx, ty, tz)`, written out
    /// from docs/design.md §1.3-1.4 (R = Rz Ry Rx, a_i, P1/P2), not through
    /// the core's kinematics.
    fn lengths(t: [f64; 3]) -> LegLengths<f64> {
        let (lb, lp, ld, lk, alpha) = (0.2, 0.25, 0.05, 0.01, W);
        let (s, c) = (lb * alpha.sin(), lb * alpha.cos());
        let a = [[s, -c, 0.0], [-s, -c, 0.0], [-s, c, 0.0], [s, c, 0.0]];
        let (sx, cx) = t[0].sin_cos();
        let (sy, cy) = t[1].sin_cos();
        let (sz, cz) = t[2].sin_cos();
        // Rz * Ry * Rx, entry by entry (design §1.3).
        let r = [
            [cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx],
            [sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx],
            [-sy, cy * sx, cy * cx],
        ];
        let h = lp - lk;
        let p = |y: f64| {
            [
                r[0][1] * y + r[0][2] * h,
                r[1][1] * y + r[1][2] * h,
                r[2][1] * y + r[2][2] * h,
            ]
        };
        let (p1, p2) = (p(-ld), p(ld));
        let pts = [p1, p1, p2, p2];
        let mut l = [0.0; 4];
        for i in 0..4 {
            l[i] = ((pts[i][0] - a[i][0]).powi(2)
                + (pts[i][1] - a[i][1]).powi(2)
                + (pts[i][2] - a[i][2]).powi(2))
            .sqrt();
        }
        LegLengths(l)
    }

    fn supervisor(period: f64) -> MotionSupervisor<f64> {
        let g = Geometry::new(&GeometryParams::default()).unwrap();
        MotionSupervisor::new(
            g,
            SupervisionParams::default(),
            FkOptions::default(),
            period,
            3e-3,
            1200.0,
        )
        .unwrap()
    }

    const HOLD: [f64; 4] = [5.0; 4];

    /// A check with the desired state at rest at `d`.
    fn chk(
        s: &mut MotionSupervisor<f64>,
        l: &LegLengths<f64>,
        dt: f64,
        d: &Vector3<f64>,
        f: &[f64; 4],
    ) -> Result<(), MotionFault> {
        s.check(
            l,
            dt,
            &DesiredState {
                theta: *d,
                theta_dot: Vector3::zeros(),
                theta_dd: Vector3::zeros(),
            },
            f,
        )
    }

    #[test]
    fn thresholds_at_the_defaults_are_the_documented_ones() {
        // 500 Hz: reaction 3 * 2 ms + 3 ms lag + 50 ms hold = 59 ms;
        // stop distance 2 rad/s * 59 ms = 0.118 rad; trip pi/6 + 0.05 - 0.118.
        let t = *supervisor(2e-3).thresholds();
        assert!((t.reaction_time - 0.059).abs() < 1e-15);
        assert!((t.stop_distance - 0.118).abs() < 1e-15);
        assert!((t.pose_trip - 0.455_598_775_598_298_8).abs() < 1e-12);
        assert!((t.stop_limit - 0.573_598_775_598_298_8).abs() < 1e-12);
        // Legs: 0.8 m/s * 59 ms = 47.2 mm inside the 0.100..0.450 m stroke.
        assert!((t.leg_trip_min - 0.1472).abs() < 1e-12);
        assert!((t.leg_trip_max - 0.4028).abs() < 1e-12);
        // 1 kHz: 56 ms, 0.112 rad, trip pi/6 - 0.062.
        let t = *supervisor(1e-3).thresholds();
        assert!((t.pose_trip - 0.461_598_775_598_298_8).abs() < 1e-12);
        // The leg span of the workspace cube plus 0.02 rad stays inside the
        // leg trips (design §1.7 span 0.159..0.395 m; 0.154..0.397 m at
        // pi/6 + 0.02, corners of the cube).
        for k in 0..8 {
            let s = |b: u32| {
                if k & (1 << b) != 0 {
                    W + 0.02
                } else {
                    -(W + 0.02)
                }
            };
            for l in lengths([s(0), s(1), s(2)]).0 {
                assert!(l > 0.1472 && l < 0.4028, "{l}");
            }
        }
    }

    #[test]
    fn a_pose_just_outside_the_trip_faults_on_its_axis_and_just_inside_passes() {
        let trip = W + 0.05 - 0.118;
        for axis in 0..3 {
            for sign in [1.0, -1.0] {
                let mut inside = [0.0; 3];
                inside[axis] = sign * (trip - 1e-3);
                let mut outside = [0.0; 3];
                outside[axis] = sign * (trip + 1e-3);
                let mut s = supervisor(2e-3);
                let d = Vector3::from(inside);
                assert_eq!(chk(&mut s, &lengths(inside), 2e-3, &d, &HOLD), Ok(()));
                let mut s = supervisor(2e-3);
                let d = Vector3::from(outside);
                let f = chk(&mut s, &lengths(outside), 2e-3, &d, &HOLD).unwrap_err();
                assert_eq!(f.limit_kind, MotionLimit::Workspace, "{axis} {sign}");
                assert_eq!(f.index as usize, axis);
                assert!((f.value as f64 - sign * (trip + 1e-3)).abs() < 1e-5);
                assert!((f.limit as f64 - trip).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn stroke_trips_inside_the_stroke_by_the_legs_stopping_distance() {
        let mut l = lengths([0.0; 3]);
        l.0[2] = 0.4028 + 1e-4;
        let mut s = supervisor(2e-3);
        let f = chk(&mut s, &l, 2e-3, &Vector3::zeros(), &HOLD).unwrap_err();
        assert_eq!((f.limit_kind, f.index), (MotionLimit::Stroke, 2));
        assert!((f.limit as f64 - 0.4028).abs() < 1e-6);
        l.0[2] = 0.287;
        l.0[0] = 0.1472 - 1e-4;
        let f = chk(&mut s, &l, 2e-3, &Vector3::zeros(), &HOLD).unwrap_err();
        assert_eq!((f.limit_kind, f.index), (MotionLimit::Stroke, 0));
        assert!((f.limit as f64 - 0.1472).abs() < 1e-6);
    }

    #[test]
    fn leg_rate_and_angular_rate_from_successive_samples() {
        let dt = 2e-3;
        // Leg 4 alone 0.9 m/s (limit 0.8 m/s).
        let mut s = supervisor(dt);
        let a = lengths([0.0; 3]);
        assert_eq!(chk(&mut s, &a, dt, &Vector3::zeros(), &HOLD), Ok(()));
        let mut b = a;
        b.0[3] += 0.9 * dt;
        let f = chk(&mut s, &b, dt, &Vector3::zeros(), &HOLD).unwrap_err();
        assert_eq!((f.limit_kind, f.index), (MotionLimit::LegRate, 3));
        assert!((f.value as f64 - 0.9).abs() < 0.01, "{}", f.value);
        // 0.7 m/s passes.
        let mut s = supervisor(dt);
        chk(&mut s, &a, dt, &Vector3::zeros(), &HOLD).unwrap();
        let mut b = a;
        b.0[3] += 0.7 * dt;
        // passes the leg rule; the pose the closed form makes of it jumped,
        // which the angle rule sees.
        let f = chk(&mut s, &b, dt, &Vector3::zeros(), &HOLD).unwrap_err();
        assert_eq!(f.limit_kind, MotionLimit::AngularRate);
        // theta_z at 2.3 rad/s (limit 2): the legs move slower than 0.8 m/s.
        let p0 = [0.1, 0.0, 0.0];
        let p1 = [0.1, 0.0, 2.3 * dt];
        let (l0, l1) = (lengths(p0), lengths(p1));
        for i in 0..4 {
            assert!(
                (l1.0[i] - l0.0[i]).abs() / dt < 0.8,
                "precondition, leg {i}"
            );
        }
        let mut s = supervisor(dt);
        chk(&mut s, &l0, dt, &Vector3::from(p0), &HOLD).unwrap();
        let f = chk(&mut s, &l1, dt, &Vector3::from(p1), &HOLD).unwrap_err();
        assert_eq!((f.limit_kind, f.index), (MotionLimit::AngularRate, 2));
        assert!(
            (f.value as f64 - (2.3 - 4e-4 / dt)).abs() < 0.05,
            "{}",
            f.value
        );
        // 1.5 rad/s passes; over a missed cycle (2 dt) 3 rad/s * dt too.
        let mut s = supervisor(dt);
        chk(&mut s, &l0, dt, &Vector3::from(p0), &HOLD).unwrap();
        let p2 = [0.1, 0.0, 1.5 * dt];
        assert_eq!(
            chk(&mut s, &lengths(p2), dt, &Vector3::from(p2), &HOLD),
            Ok(())
        );
        let p3 = [0.1, 0.0, 1.5 * dt + 3.0 * dt];
        assert_eq!(
            chk(&mut s, &lengths(p3), 2.0 * dt, &Vector3::from(p3), &HOLD),
            Ok(())
        );
    }

    #[test]
    fn tracking_error_beyond_the_limit_faults() {
        let p = [0.2, -0.1, 0.3];
        let mut s = supervisor(1e-3);
        let d = Vector3::new(0.2, -0.1 + 0.049, 0.3);
        assert_eq!(chk(&mut s, &lengths(p), 1e-3, &d, &HOLD), Ok(()));
        let mut s = supervisor(1e-3);
        let d = Vector3::new(0.2, -0.1 - 0.051, 0.3);
        let f = chk(&mut s, &lengths(p), 1e-3, &d, &HOLD).unwrap_err();
        assert_eq!((f.limit_kind, f.index), (MotionLimit::TrackingError, 1));
        assert!((f.value as f64 + 0.051).abs() < 1e-5);
        assert!((f.limit as f64 - 0.05).abs() < 1e-7);
    }

    #[test]
    fn saturation_for_more_than_the_allowed_cycles_faults() {
        let mut s = supervisor(1e-3);
        let l = lengths([0.0; 3]);
        let sat = [5.0, 1200.0, 5.0, -1200.0];
        for _ in 0..10 {
            assert_eq!(chk(&mut s, &l, 1e-3, &Vector3::zeros(), &sat), Ok(()));
        }
        let f = chk(&mut s, &l, 1e-3, &Vector3::zeros(), &sat).unwrap_err();
        assert_eq!((f.limit_kind, f.index), (MotionLimit::Saturation, 1));
        assert_eq!((f.value, f.limit), (11.0, 10.0));
        // One unsaturated cycle resets the count.
        let mut s = supervisor(1e-3);
        for k in 0..40 {
            let f = if k % 10 == 9 { HOLD } else { sat };
            assert_eq!(chk(&mut s, &l, 1e-3, &Vector3::zeros(), &f), Ok(()), "{k}");
        }
    }

    #[test]
    fn nan_anywhere_is_a_fault_never_a_pass() {
        let l = lengths([0.0; 3]);
        for i in 0..18 {
            let mut s = supervisor(1e-3);
            let mut ll = l;
            let mut d = DesiredState {
                theta: Vector3::zeros(),
                theta_dot: Vector3::zeros(),
                theta_dd: Vector3::zeros(),
            };
            let mut f = HOLD;
            let mut dt = 1e-3;
            match i {
                0..=3 => ll.0[i] = f64::NAN,
                4..=6 => d.theta[i - 4] = f64::NAN,
                7..=9 => d.theta_dot[i - 7] = f64::NAN,
                10..=12 => d.theta_dd[i - 10] = f64::NEG_INFINITY,
                13..=16 => f[i - 13] = f64::INFINITY,
                _ => dt = f64::NAN,
            }
            let e = s.check(&ll, dt, &d, &f).unwrap_err();
            assert_eq!(
                (e.limit_kind, e.index as usize),
                (MotionLimit::NonFinite, i)
            );
            assert_eq!(e, e, "a NaN fault equals itself");
        }
    }

    #[test]
    fn a_desired_motion_beyond_the_limits_faults_before_it_is_followed() {
        let l = lengths([0.0; 3]);
        let mut s = supervisor(1e-3);
        let mut d = DesiredState {
            theta: Vector3::zeros(),
            theta_dot: Vector3::new(0.0, 1.9, 0.0),
            theta_dd: Vector3::new(0.0, 0.0, -19.0),
        };
        assert_eq!(s.check(&l, 1e-3, &d, &HOLD), Ok(()));
        d.theta_dot[1] = -2.1;
        let f = s.check(&l, 1e-3, &d, &HOLD).unwrap_err();
        assert_eq!(
            (f.limit_kind, f.index, f.limit),
            (MotionLimit::DesiredRate, 1, 2.0)
        );
        d.theta_dot[1] = 0.0;
        d.theta_dd[2] = -21.0;
        let f = s.check(&l, 1e-3, &d, &HOLD).unwrap_err();
        assert_eq!(
            (f.limit_kind, f.index, f.value),
            (MotionLimit::DesiredAcceleration, 2, -21.0)
        );
    }

    #[test]
    fn inconsistent_lengths_give_no_pose_and_no_pose_fault() {
        // Leg 1 10 mm long: no pose (the FK rule's business), so a desired
        // pose 0.3 rad away is no tracking fault.
        let mut l = lengths([0.0; 3]);
        l.0[0] += 0.01;
        let mut s = supervisor(1e-3);
        assert_eq!(
            chk(&mut s, &l, 1e-3, &Vector3::new(0.3, 0.0, 0.0), &HOLD),
            Ok(())
        );
    }

    #[test]
    fn bad_limits_are_rejected() {
        let g = Geometry::new(&GeometryParams::default()).unwrap();
        let mk = |p: SupervisionParams<f64>, period: f64| {
            MotionSupervisor::new(g, p, FkOptions::default(), period, 3e-3, 1200.0).map(|_| ())
        };
        let d = SupervisionParams::<f64>::default();
        assert_eq!(
            mk(
                SupervisionParams {
                    max_angular_rate: f64::NAN,
                    ..d
                },
                1e-3
            ),
            Err(SupervisionError::NotPositive("max_angular_rate"))
        );
        assert_eq!(
            mk(
                SupervisionParams {
                    stroke_min: 0.5,
                    ..d
                },
                1e-3
            ),
            Err(SupervisionError::EmptyStroke)
        );
        // 0.1 s period: 0.3 s of reaction at 2 rad/s is beyond pi/6 + 0.05.
        assert_eq!(mk(d, 0.1), Err(SupervisionError::NoPoseTrip));
        assert_eq!(
            mk(
                SupervisionParams {
                    max_leg_rate: 10.0,
                    ..d
                },
                1e-3
            ),
            Err(SupervisionError::NoStrokeTrip)
        );
        assert_eq!(mk(d, 0.0), Err(SupervisionError::BadTiming));
    }
}
