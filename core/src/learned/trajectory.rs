//! The sample trajectory: a smooth point-to-point motion through the
//! workspace, in the spirit of seed 000's Fig. 5.
//!
//! Seed 000 §V.A defines its test motion only by "the initial and final
//! points and the time to reach the final point"; its Table V statistics
//! (SSE / MSE = 200) imply 200 samples. This module fixes that motion for the
//! project:
//!
//! * start [`SAMPLE_START`] `(-0.35, 0.25, -0.45)` rad, end [`SAMPLE_END`]
//!   `(0.40, -0.30, 0.45)` rad, both inside the `±pi/6` cube, so that each
//!   angle sweeps most of its range (theta_z 86 % of it) in the opposite
//!   direction of its neighbour;
//! * duration [`SAMPLE_DURATION`] = 2 s;
//! * each angle follows the quintic (minimum-jerk) blend
//!   `s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`, `tau = t / T`: zero velocity
//!   and acceleration at both ends;
//! * [`SAMPLE_POINTS`] = 200 samples, `t_k = k T / (SAMPLE_POINTS - 1)`.
//!
//! Anyone needing a reference motion (FK evaluation, control tests) can use
//! [`sample_state`] at any `t` (clamped to `[0, T]`).

use crate::kinematics::Pose;
use crate::real::Real;

/// Start orientation `(theta_x, theta_y, theta_z)` (rad).
pub const SAMPLE_START: [f64; 3] = [-0.35, 0.25, -0.45];
/// End orientation `(theta_x, theta_y, theta_z)` (rad).
pub const SAMPLE_END: [f64; 3] = [0.40, -0.30, 0.45];
/// Duration of the motion (s).
pub const SAMPLE_DURATION: f64 = 2.0;
/// Number of samples of [`sample`], both ends included.
pub const SAMPLE_POINTS: usize = 200;

/// Pose, angle rates and angle accelerations at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryState<T> {
    /// Time (s).
    pub t: T,
    /// Orientation (rad).
    pub pose: Pose<T>,
    /// `d theta / dt` (rad/s).
    pub rate: [T; 3],
    /// `d^2 theta / dt^2` (rad/s^2).
    pub acceleration: [T; 3],
}

/// The state of the sample trajectory at time `t` (s), clamped to
/// `[0, SAMPLE_DURATION]`; a NaN time gives the start.
pub fn sample_state<T: Real>(t: T) -> TrajectoryState<T> {
    let big_t = T::c(SAMPLE_DURATION);
    let t = if t.finite() {
        t.max(T::zero()).min(big_t)
    } else if t > T::zero() {
        big_t
    } else {
        T::zero()
    };
    let tau = t / big_t;
    let tau2 = tau * tau;
    let tau3 = tau2 * tau;
    let s = tau3 * (T::c(10.0) - T::c(15.0) * tau + T::c(6.0) * tau2);
    let ds = tau2 * (T::c(30.0) - T::c(60.0) * tau + T::c(30.0) * tau2) / big_t;
    let dds = tau * (T::c(60.0) - T::c(180.0) * tau + T::c(120.0) * tau2) / (big_t * big_t);
    let mut th = [T::zero(); 3];
    let mut rate = [T::zero(); 3];
    let mut acc = [T::zero(); 3];
    for i in 0..3 {
        let a = T::c(SAMPLE_START[i]);
        let d = T::c(SAMPLE_END[i] - SAMPLE_START[i]);
        th[i] = a + d * s;
        rate[i] = d * ds;
        acc[i] = d * dds;
    }
    TrajectoryState {
        t,
        pose: Pose::new(th[0], th[1], th[2]),
        rate,
        acceleration: acc,
    }
}

/// Sample `k` (`0..SAMPLE_POINTS`, clamped) of the sample trajectory: its time
/// (s) and pose.
pub fn sample<T: Real>(k: usize) -> (T, Pose<T>) {
    let k = k.min(SAMPLE_POINTS - 1);
    let t = T::c(SAMPLE_DURATION * k as f64 / (SAMPLE_POINTS - 1) as f64);
    (t, sample_state(t).pose)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ends_and_derivatives_match_finite_differences() {
        let (t0, p0) = sample::<f64>(0);
        let (t1, p1) = sample::<f64>(SAMPLE_POINTS - 1);
        assert_eq!(t0, 0.0);
        assert!((t1 - SAMPLE_DURATION).abs() < 1e-15);
        assert_eq!(p0.to_array(), SAMPLE_START);
        for (a, b) in p1.to_array().iter().zip(&SAMPLE_END) {
            assert!((a - b).abs() < 1e-12);
        }
        let h = 1e-5;
        for &t in &[0.3f64, 1.0, 1.7] {
            let s = sample_state(t);
            let sp = sample_state(t + h);
            let sm = sample_state(t - h);
            for i in 0..3 {
                let fd = (sp.pose.to_array()[i] - sm.pose.to_array()[i]) / (2.0 * h);
                let fdd = (sp.rate[i] - sm.rate[i]) / (2.0 * h);
                assert!((fd - s.rate[i]).abs() < 1e-8);
                assert!((fdd - s.acceleration[i]).abs() < 1e-6);
            }
        }
        // stays inside the workspace and is finite for silly times
        let lim = core::f64::consts::FRAC_PI_6;
        for k in 0..SAMPLE_POINTS {
            assert!(sample::<f64>(k).1.to_array().iter().all(|a| a.abs() <= lim));
        }
        assert_eq!(sample_state(f64::NAN).pose.to_array(), SAMPLE_START);
        assert_eq!(sample_state(-5.0).pose.to_array(), SAMPLE_START);
    }
}
