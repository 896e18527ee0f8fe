//! The project's two reference motions, both given as [`DesiredState`]s:
//!
//! * **tracking** ([`tracking`], through [`TRACKING_VIA_POINTS`]): the
//!   closed loop's sample trajectory, 8 s of via points from home back to
//!   home, every angle swinging through most of the workspace, the three out
//!   of phase. `host run`, `host sim`, the fault campaign, `firmware-sim` and
//!   the golden control tests track it (docs/control.md).
//! * **FK evaluation** ([`fk_eval_state`], [`fk_eval_sample`]): the learned-FK
//!   paper's test motion (seed 000 Fig. 5, Table V), a 2 s quintic
//!   point-to-point motion from [`FK_EVAL_START`] to [`FK_EVAL_END`] sampled
//!   at [`FK_EVAL_POINTS`] = 200 instants. `host fk eval`, `host fk table`
//!   and the learned-FK tests and benches evaluate on it
//!   (docs/learned-fk.md).
//!
//! There are two because they serve two documented sets of figures: the
//! closed-loop results (golden run, campaign bounds) need a motion that
//! starts and ends at rest at home and exercises the dynamics for seconds;
//! Table V's statistics need the paper's 200 samples of one point-to-point
//! sweep (its SSE depends on the sample count). Changing either motion would
//! change the figures documented for it.
//!
//! The FK-evaluation motion, in detail. Seed 000 §V.A defines its test motion
//! only by "the initial and final points and the time to reach the final
//! point"; its Table V statistics (SSE / MSE = 200) imply 200 samples. This
//! module fixes that motion for the project:
//!
//! * start [`FK_EVAL_START`] `(-0.35, 0.25, -0.45)` rad, end [`FK_EVAL_END`]
//!   `(0.40, -0.30, 0.45)` rad, both inside the `±pi/6` cube, so that each
//!   angle sweeps most of its range (theta_z 86 % of it) in the opposite
//!   direction of its neighbour;
//! * duration [`FK_EVAL_DURATION`] = 2 s;
//! * each angle follows the quintic (minimum-jerk) blend
//!   `s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`, `tau = t / T`: zero velocity
//!   and acceleration at both ends;
//! * [`FK_EVAL_POINTS`] = 200 samples, `t_k = k T / (FK_EVAL_POINTS - 1)`.

use super::{DesiredState, Trajectory, TrajectoryError, ViaPoint};
use crate::geometry::Geometry;
use crate::kinematics::Pose;
use crate::real::Real;
use nalgebra::Vector3;

/// Via points of the tracking trajectory: starts and ends at rest at home,
/// 8 s, every angle swinging between about -0.4 and +0.4 rad (76 % of the
/// +-pi/6 workspace), the three angles out of phase so that the motion
/// couples all axes. Peak rates about 0.5 rad/s, peak accelerations about
/// 1.3 rad/s^2.
pub const TRACKING_VIA_POINTS: [(f64, [f64; 3]); 5] = [
    (0.0, [0.0, 0.0, 0.0]),
    (2.0, [0.35, -0.25, 0.20]),
    (4.0, [-0.20, 0.30, 0.40]),
    (6.0, [-0.40, -0.30, -0.25]),
    (8.0, [0.0, 0.0, 0.0]),
];

/// The tracking trajectory ([`TRACKING_VIA_POINTS`]) for `geometry`.
///
/// Fails only when the geometry's workspace is smaller than +-0.4 rad.
pub fn tracking<T: Real>(geometry: &Geometry<T>) -> Result<Trajectory<T>, TrajectoryError> {
    let mut pts = [ViaPoint::new(T::zero(), T::zero(), T::zero(), T::zero()); 5];
    for (dst, (t, th)) in pts.iter_mut().zip(TRACKING_VIA_POINTS.iter()) {
        *dst = ViaPoint::new(T::c(*t), T::c(th[0]), T::c(th[1]), T::c(th[2]));
    }
    Trajectory::new(&pts, geometry)
}

/// Start orientation of the FK-evaluation motion `(theta_x, theta_y,
/// theta_z)` (rad).
pub const FK_EVAL_START: [f64; 3] = [-0.35, 0.25, -0.45];
/// End orientation of the FK-evaluation motion (rad).
pub const FK_EVAL_END: [f64; 3] = [0.40, -0.30, 0.45];
/// Duration of the FK-evaluation motion (s).
pub const FK_EVAL_DURATION: f64 = 2.0;
/// Number of samples of [`fk_eval_sample`], both ends included.
pub const FK_EVAL_POINTS: usize = 200;

/// The state of the FK-evaluation motion at time `t` (s), clamped to
/// `[0, FK_EVAL_DURATION]`; a NaN time gives the start.
pub fn fk_eval_state<T: Real>(t: T) -> DesiredState<T> {
    let big_t = T::c(FK_EVAL_DURATION);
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
    let mut out = DesiredState::hold(Vector3::zeros());
    for i in 0..3 {
        let a = T::c(FK_EVAL_START[i]);
        let d = T::c(FK_EVAL_END[i] - FK_EVAL_START[i]);
        out.theta[i] = a + d * s;
        out.theta_dot[i] = d * ds;
        out.theta_dd[i] = d * dds;
    }
    out
}

/// Sample `k` (`0..FK_EVAL_POINTS`, clamped) of the FK-evaluation motion: its
/// time (s) and pose.
pub fn fk_eval_sample<T: Real>(k: usize) -> (T, Pose<T>) {
    let k = k.min(FK_EVAL_POINTS - 1);
    let t = T::c(FK_EVAL_DURATION * k as f64 / (FK_EVAL_POINTS - 1) as f64);
    (t, Pose::from_vector(&fk_eval_state(t).theta))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracking_fits_the_default_workspace() {
        let g = Geometry::<f64>::default();
        let traj = tracking::<f64>(&g).unwrap();
        assert_eq!(traj.start_time(), 0.0);
        assert_eq!(traj.end_time(), 8.0);
    }

    #[test]
    fn fk_eval_ends_and_derivatives_match_finite_differences() {
        let (t0, p0) = fk_eval_sample::<f64>(0);
        let (t1, p1) = fk_eval_sample::<f64>(FK_EVAL_POINTS - 1);
        assert_eq!(t0, 0.0);
        assert!((t1 - FK_EVAL_DURATION).abs() < 1e-15);
        assert_eq!(p0.to_array(), FK_EVAL_START);
        for (a, b) in p1.to_array().iter().zip(&FK_EVAL_END) {
            assert!((a - b).abs() < 1e-12);
        }
        let h = 1e-5;
        for &t in &[0.3f64, 1.0, 1.7] {
            let s = fk_eval_state(t);
            let sp = fk_eval_state(t + h);
            let sm = fk_eval_state(t - h);
            for i in 0..3 {
                let fd = (sp.theta[i] - sm.theta[i]) / (2.0 * h);
                let fdd = (sp.theta_dot[i] - sm.theta_dot[i]) / (2.0 * h);
                assert!((fd - s.theta_dot[i]).abs() < 1e-8);
                assert!((fdd - s.theta_dd[i]).abs() < 1e-6);
            }
        }
        // stays inside the workspace and is finite for silly times
        let lim = core::f64::consts::FRAC_PI_6;
        for k in 0..FK_EVAL_POINTS {
            assert!(fk_eval_sample::<f64>(k)
                .1
                .to_array()
                .iter()
                .all(|a| a.abs() <= lim));
        }
        let start = Vector3::from(FK_EVAL_START);
        assert_eq!(fk_eval_state(f64::NAN).theta, start);
        assert_eq!(fk_eval_state(-5.0).theta, start);
    }
}
