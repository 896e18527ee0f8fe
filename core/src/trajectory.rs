//! Desired trajectories: smooth via-point motion of the three angles with
//! consistent positions, velocities and accelerations.
//!
//! Between consecutive via points each angle follows a quintic Hermite
//! polynomial with the via-point angle, a via-point velocity and zero
//! acceleration at both ends, so angle, velocity and acceleration are
//! continuous (C2) and the jerk is bounded. The velocity at an interior via
//! point is the mean of the adjacent chord slopes when they have the same
//! sign (limited to three times the smaller slope, Fritsch-Carlson), zero
//! when the angle turns there; the motion starts and ends at rest. Before
//! the first via point the trajectory holds it, after the last it holds the
//! last.
//!
//! [`Trajectory::new`] rejects a trajectory that leaves the workspace cube
//! anywhere (checked on a grid of at least 1 kHz and 200 samples per
//! segment), before anything moves.
//!
//! The project's reference motions (the closed loop's and the learned-FK
//! evaluation's) are in [`samples`].
//!
//! A control loop asks a [`Reference`] for the desired state each cycle:
//! the via-point [`Trajectory`] and the sampled [`spline::CubicSpline`]
//! (any length, over borrowed storage) are one (the host's seeded test
//! motion and its check against the machine are in `shoulder-params`).

pub mod samples;
pub mod spline;

use crate::geometry::Geometry;
use crate::real::Real;
use nalgebra::Vector3;

/// Largest number of via points of a [`Trajectory`].
pub const MAX_VIA_POINTS: usize = 64;

/// One via point: a time and the three angles there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViaPoint<T> {
    /// Time (s).
    pub time: T,
    /// Angles `(tx, ty, tz)` (rad).
    pub theta: Vector3<T>,
}

impl<T: Real> ViaPoint<T> {
    /// A via point from `time` and the angles.
    pub fn new(time: T, tx: T, ty: T, tz: T) -> Self {
        ViaPoint {
            time,
            theta: Vector3::new(tx, ty, tz),
        }
    }
}

/// Desired angles, rates and accelerations at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DesiredState<T: Real> {
    /// Angles (rad).
    pub theta: Vector3<T>,
    /// Rates (rad/s).
    pub theta_dot: Vector3<T>,
    /// Accelerations (rad/s^2).
    pub theta_dd: Vector3<T>,
}

impl<T: Real> DesiredState<T> {
    /// Holding still at `theta`.
    pub fn hold(theta: Vector3<T>) -> Self {
        DesiredState {
            theta,
            theta_dot: Vector3::zeros(),
            theta_dd: Vector3::zeros(),
        }
    }
}

/// A reference motion: the desired angles, rates and accelerations the
/// controller tracks, asked for at the time of each cycle.
pub trait Reference<T: Real> {
    /// First instant of the motion (s).
    fn start_time(&self) -> T;
    /// Last instant of the motion (s); after it the motion holds its end.
    fn end_time(&self) -> T;
    /// The desired state at `t` (s): held at the first pose before the
    /// start, at the last after the end; never NaN for a NaN time.
    fn desired(&self, t: T) -> DesiredState<T>;
}

impl<T: Real, R: Reference<T> + ?Sized> Reference<T> for &R {
    fn start_time(&self) -> T {
        (**self).start_time()
    }
    fn end_time(&self) -> T {
        (**self).end_time()
    }
    fn desired(&self, t: T) -> DesiredState<T> {
        (**self).desired(t)
    }
}

impl<T: Real> Reference<T> for Trajectory<T> {
    fn start_time(&self) -> T {
        Trajectory::start_time(self)
    }
    fn end_time(&self) -> T {
        Trajectory::end_time(self)
    }
    fn desired(&self, t: T) -> DesiredState<T> {
        self.sample(t)
    }
}

/// Why a trajectory was rejected.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TrajectoryError {
    /// Fewer than two via points.
    TooFewPoints,
    /// More than [`MAX_VIA_POINTS`] via points.
    TooManyPoints,
    /// A time or angle is NaN or infinite; carries the via-point index.
    NotFinite(usize),
    /// Times do not strictly increase at this via-point index.
    TimeNotIncreasing(usize),
    /// The first time is negative.
    NegativeStart,
    /// The motion leaves the workspace cube: time (s) and angle index
    /// (0 = x, 1 = y, 2 = z) of the first violation found.
    LeavesWorkspace {
        /// Time of the violation (s).
        time: f64,
        /// Angle index (0 = x, 1 = y, 2 = z).
        axis: usize,
    },
}

impl core::fmt::Display for TrajectoryError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            TrajectoryError::TooFewPoints => {
                f.write_str("a trajectory needs at least 2 via points")
            }
            TrajectoryError::TooManyPoints => {
                write!(f, "a trajectory has at most {MAX_VIA_POINTS} via points")
            }
            TrajectoryError::NotFinite(i) => write!(f, "via point {i} is not finite"),
            TrajectoryError::TimeNotIncreasing(i) => {
                write!(f, "via point {i}: times must strictly increase")
            }
            TrajectoryError::NegativeStart => f.write_str("the first via point time is negative"),
            TrajectoryError::LeavesWorkspace { time, axis } => write!(
                f,
                "the trajectory leaves the workspace (angle theta_{}) at t = {} ms",
                ["x", "y", "z"][*axis % 3],
                libm::round(*time * 1000.0) as i64
            ),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for TrajectoryError {}

/// A via-point trajectory. See the module documentation.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory<T: Real> {
    points: heapless::Vec<ViaPoint<T>, MAX_VIA_POINTS>,
    velocities: heapless::Vec<Vector3<T>, MAX_VIA_POINTS>,
}

/// Quintic Hermite basis with zero end accelerations on `s in [0, 1]`:
/// values and first and second derivatives (in `s`) of `H0` (start value),
/// `H1` (start slope), `H3` (end value) and `H4` (end slope).
fn basis<T: Real>(s: T) -> [[T; 3]; 4] {
    let c = T::c;
    let s2 = s * s;
    let s3 = s2 * s;
    let s4 = s3 * s;
    let s5 = s4 * s;
    let h3 = [
        c(10.0) * s3 - c(15.0) * s4 + c(6.0) * s5,
        c(30.0) * s2 - c(60.0) * s3 + c(30.0) * s4,
        c(60.0) * s - c(180.0) * s2 + c(120.0) * s3,
    ];
    let h0 = [T::one() - h3[0], -h3[1], -h3[2]];
    let h1 = [
        s - c(6.0) * s3 + c(8.0) * s4 - c(3.0) * s5,
        T::one() - c(18.0) * s2 + c(32.0) * s3 - c(15.0) * s4,
        -c(36.0) * s + c(96.0) * s2 - c(60.0) * s3,
    ];
    let h4 = [
        -c(4.0) * s3 + c(7.0) * s4 - c(3.0) * s5,
        -c(12.0) * s2 + c(28.0) * s3 - c(15.0) * s4,
        -c(24.0) * s + c(84.0) * s2 - c(60.0) * s3,
    ];
    [h0, h1, h3, h4]
}

impl<T: Real> Trajectory<T> {
    /// Builds the trajectory through `points` and checks that it stays in
    /// the workspace of `geometry`.
    pub fn new(points: &[ViaPoint<T>], geometry: &Geometry<T>) -> Result<Self, TrajectoryError> {
        if points.len() < 2 {
            return Err(TrajectoryError::TooFewPoints);
        }
        if points.len() > MAX_VIA_POINTS {
            return Err(TrajectoryError::TooManyPoints);
        }
        for (i, p) in points.iter().enumerate() {
            if !p.time.finite() || !p.theta.iter().all(|x| x.finite()) {
                return Err(TrajectoryError::NotFinite(i));
            }
            if i > 0 && !(p.time > points[i - 1].time) {
                return Err(TrajectoryError::TimeNotIncreasing(i));
            }
        }
        if points[0].time < T::zero() {
            return Err(TrajectoryError::NegativeStart);
        }
        let mut pts = heapless::Vec::new();
        let mut vel = heapless::Vec::new();
        let n = points.len();
        for (i, p) in points.iter().enumerate() {
            let _ = pts.push(*p);
            let mut v = Vector3::zeros();
            if i > 0 && i + 1 < n {
                let a = &points[i - 1];
                let b = &points[i + 1];
                for k in 0..3 {
                    let m0 = (p.theta[k] - a.theta[k]) / (p.time - a.time);
                    let m1 = (b.theta[k] - p.theta[k]) / (b.time - p.time);
                    if m0 * m1 > T::zero() {
                        let mean = (m0 + m1) * T::c(0.5);
                        let cap = m0.abs().min(m1.abs()) * T::c(3.0);
                        v[k] = mean.max(-cap).min(cap);
                    }
                }
            }
            let _ = vel.push(v);
        }
        let traj = Trajectory {
            points: pts,
            velocities: vel,
        };
        traj.check_workspace(geometry)?;
        Ok(traj)
    }

    fn check_workspace(&self, geometry: &Geometry<T>) -> Result<(), TrajectoryError> {
        let lim = geometry.workspace_limit();
        // 1 kHz grid at least, 200 samples per segment at least.
        for w in 0..self.points.len() - 1 {
            let t0 = self.points[w].time;
            let t1 = self.points[w + 1].time;
            // In `T` (no `f64` on an MCU with an f32 FPU): for `f64` the same
            // values as `(span * 1000.0) as usize` and `i as f64 / n as f64`.
            let n = ((t1 - t0) * T::c(1000.0)).trunc_i32().clamp(200, 1_000_000);
            for i in 0..=n {
                let t = t0 + (t1 - t0) * (T::of_i32(i) / T::of_i32(n));
                let d = self.sample(t);
                for k in 0..3 {
                    if !(d.theta[k].abs() <= lim) {
                        return Err(TrajectoryError::LeavesWorkspace {
                            time: t.to_f64(),
                            axis: k,
                        });
                    }
                }
            }
        }
        Ok(())
    }

    /// Time of the first via point (s).
    pub fn start_time(&self) -> T {
        self.points[0].time
    }

    /// Time of the last via point (s).
    pub fn end_time(&self) -> T {
        self.points[self.points.len() - 1].time
    }

    /// The via points.
    pub fn via_points(&self) -> &[ViaPoint<T>] {
        &self.points
    }

    /// Desired angles, rates and accelerations at time `t` (s). Holds the
    /// end points outside the time span; a NaN time gives the start.
    pub fn sample(&self, t: T) -> DesiredState<T> {
        let first = &self.points[0];
        let last = &self.points[self.points.len() - 1];
        if !(t > first.time) {
            return DesiredState::hold(first.theta);
        }
        if t >= last.time {
            return DesiredState::hold(last.theta);
        }
        // Segment search: via points are few, a linear scan is fine.
        let mut w = 0;
        while w + 2 < self.points.len() && t >= self.points[w + 1].time {
            w += 1;
        }
        let a = &self.points[w];
        let b = &self.points[w + 1];
        let h = b.time - a.time;
        let s = (t - a.time) / h;
        let [h0, h1, h3, h4] = basis(s);
        let va = self.velocities[w] * h;
        let vb = self.velocities[w + 1] * h;
        let mut out = DesiredState::hold(a.theta);
        for k in 0..3 {
            let terms =
                |d: usize| h0[d] * a.theta[k] + h1[d] * va[k] + h3[d] * b.theta[k] + h4[d] * vb[k];
            out.theta[k] = terms(0);
            out.theta_dot[k] = terms(1) / h;
            out.theta_dd[k] = terms(2) / (h * h);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_via_points() {
        let g = Geometry::<f64>::default();
        let p = |t, x| ViaPoint::new(t, x, 0.0, 0.0);
        assert_eq!(
            Trajectory::new(&[p(0.0, 0.0)], &g).unwrap_err(),
            TrajectoryError::TooFewPoints
        );
        assert_eq!(
            Trajectory::new(&[p(0.0, 0.0), p(0.0, 0.1)], &g).unwrap_err(),
            TrajectoryError::TimeNotIncreasing(1)
        );
        assert!(matches!(
            Trajectory::new(&[p(0.0, 0.0), p(1.0, 0.6)], &g).unwrap_err(),
            TrajectoryError::LeavesWorkspace { axis: 0, .. }
        ));
    }
}
