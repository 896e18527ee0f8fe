//! Vouching for a learned answer: a cheap residual check through the IK.
//!
//! A learned engine maps leg lengths to angles without knowing how wrong it
//! is. Its answer `theta` can be checked for one IK evaluation: the legs of
//! `theta` against the measured legs. If the answer is off by `d` (rad),
//! the residual is `r = J_theta d` to first order, so
//! `|d| <= |r| / sigma_min(J_theta) = 2 rms(r) / sigma_min` (four legs:
//! `|r| = 2 rms`). An RMS residual below `tol * sigma_min / 2` therefore
//! bounds the error of the answer by `tol`. Over the workspace cube of the
//! default geometry `sigma_min(J_theta)` is at least
//! [`SIGMA_MIN_WORKSPACE`] m/rad (test `sigma_min_bound_holds_over_the_workspace`,
//! 21^3 grid including the faces and corners), so with `tol =`
//! [`VOUCH_ANGLE`] the default threshold is [`VOUCH_RMS`].
//!
//! What cannot be vouched for is refined: `k` Gauss-Newton steps from the
//! learned guess ([`super::refine`]), whose status then says what the
//! lengths allow (a sensor fault stays `Inconsistent`).

use super::{assess, refine, FkOptions, FkSolution, FkStatus};
use crate::geometry::Geometry;
use crate::kinematics::{self, LegLengths, Pose};
use crate::learned::{LearnedEstimate, LearnedStatus};
use crate::real::Real;

/// The smallest singular value of `J_theta` (m/rad) over the workspace cube
/// (+-30 deg on every angle) of the default geometry, rounded down: the
/// grid minimum is 0.0239 m/rad, at the cube's corners, where the Euler
/// angles are least well conditioned (test
/// `sigma_min_bound_holds_over_the_workspace`).
pub const SIGMA_MIN_WORKSPACE: f64 = 0.023;

/// The largest error (rad) a vouched-for answer may have (to first order):
/// half the 1e-2 rad that no unflagged answer may exceed, the other half a
/// margin for the linearisation.
pub const VOUCH_ANGLE: f64 = 5e-3;

/// The default RMS leg-residual threshold (m): `VOUCH_ANGLE *
/// SIGMA_MIN_WORKSPACE / 2` = 57.5 um: above the 1 um LVDT resolution and
/// the residual of a good learned answer (an error of 1e-4 rad leaves at
/// most `sigma_max 1e-4`, about 25 um), below what an answer off by more
/// than 5e-3 rad leaves anywhere in the workspace.
pub const VOUCH_RMS: f64 = VOUCH_ANGLE * SIGMA_MIN_WORKSPACE / 2.0;

/// A learned answer after the check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Checked<T> {
    /// The answer: the learned pose (vouched for) or the refined one.
    pub solution: FkSolution<T>,
    /// The learned answer could not be vouched for and was refined.
    pub refined: bool,
}

/// `true` if the learned pose `guess` explains `lengths` to within
/// `max_rms` (m, RMS over the four legs), i.e. (to first order) is within
/// `2 max_rms / sigma_min(J_theta)` rad of the pose of the lengths.
pub fn vouches<T: Real>(
    g: &Geometry<T>,
    lengths: &LegLengths<T>,
    guess: &Pose<T>,
    max_rms: T,
) -> bool {
    let l = kinematics::inverse_kinematics(g, guess);
    let mut s = T::zero();
    for i in 0..4 {
        let r = lengths.0[i] - l.0[i];
        s += r * r;
    }
    let rms = (s / T::c(4.0)).core_sqrt();
    rms.finite() && rms <= max_rms
}

/// The estimate `est` of `lengths` with the residual check folded into its
/// status: an `Ok` estimate whose RMS leg residual exceeds `max_rms` (or is
/// not finite) becomes [`LearnedStatus::Unvouched`]; any other status is
/// kept (it is already flagged). The pose is unchanged.
pub fn vouch_estimate<T: Real>(
    g: &Geometry<T>,
    lengths: &LegLengths<T>,
    est: &LearnedEstimate<T>,
    max_rms: T,
) -> LearnedEstimate<T> {
    let mut out = *est;
    if est.status == LearnedStatus::Ok && !vouches(g, lengths, &est.pose, max_rms) {
        out.status = LearnedStatus::Unvouched;
    }
    out
}

/// The learned estimate `est` of `lengths`, checked: if the engine flagged
/// it (status not `Ok`) or its RMS leg residual exceeds `max_rms`, it is
/// refined by `steps` Gauss-Newton steps from the learned pose; otherwise
/// it is the answer as it is, with its residuals and workspace status.
pub fn check_learned<T: Real>(
    g: &Geometry<T>,
    lengths: &LegLengths<T>,
    est: &LearnedEstimate<T>,
    max_rms: T,
    steps: u8,
    opts: &FkOptions<T>,
) -> Checked<T> {
    if est.status == LearnedStatus::Ok && vouches(g, lengths, &est.pose, max_rms) {
        let r = kinematics::rotation(&est.pose);
        let sol = assess(g, lengths, est.pose, &r, 0, true, opts);
        if matches!(sol.status, FkStatus::Ok | FkStatus::OutsideWorkspace) {
            return Checked {
                solution: sol,
                refined: false,
            };
        }
    }
    let seed = if est.pose.is_finite() {
        est.pose
    } else {
        Pose::home()
    };
    Checked {
        solution: refine(g, lengths, &seed, steps, opts),
        refined: true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::GeometryParams;
    use crate::noise::lcg_uniform;

    fn geometry() -> Geometry<f64> {
        Geometry::new(&GeometryParams::default()).expect("geometry")
    }

    #[test]
    fn sigma_min_bound_holds_over_the_workspace() {
        let g = geometry();
        let lim = g.workspace_limit();
        let n = 20;
        let mut min = f64::INFINITY;
        for i in 0..=n {
            for j in 0..=n {
                for k in 0..=n {
                    let a = |m: i32| -lim + 2.0 * lim * f64::from(m) / f64::from(n);
                    let p = Pose::new(a(i), a(j), a(k));
                    let s = kinematics::singular_values(&kinematics::jacobian_theta(&g, &p));
                    min = min.min(s[2]);
                }
            }
        }
        assert!(min >= SIGMA_MIN_WORKSPACE, "{min}");
        assert!(min < SIGMA_MIN_WORKSPACE * 1.05, "bound too loose: {min}");
    }

    /// Perturbed true poses (seed 11): an answer the check vouches for is
    /// within VOUCH_ANGLE of the truth (largest angle error, against the
    /// pose whose IK made the lengths); answers off by 3 VOUCH_ANGLE are
    /// all refused, and refinement (up to 20 steps, stopping at the step
    /// tolerance) takes them below 1e-6 rad.
    #[test]
    fn vouched_answers_are_within_the_bound_and_bad_ones_are_refined() {
        let g = geometry();
        let lim = g.workspace_limit();
        let mut u = lcg_uniform(11); // [-1, 1)
        let opts = FkOptions::default();
        let (mut vouched, mut refused) = (0, 0);
        for n in 0..2000 {
            let truth = Pose::new(lim * u(), lim * u(), lim * u());
            let l = kinematics::inverse_kinematics(&g, &truth);
            let mag = if n % 2 == 0 {
                3.0 * VOUCH_ANGLE
            } else {
                VOUCH_ANGLE * 0.5 * (u() + 1.0)
            };
            let d = [u(), u(), u()];
            let norm = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-9);
            let t = truth.to_array();
            let guess = Pose::new(
                t[0] + mag * d[0] / norm,
                t[1] + mag * d[1] / norm,
                t[2] + mag * d[2] / norm,
            );
            let est = LearnedEstimate {
                pose: guess,
                status: LearnedStatus::Ok,
            };
            let c = check_learned(&g, &l, &est, VOUCH_RMS, 20, &opts);
            let err = c
                .solution
                .pose
                .to_array()
                .iter()
                .zip(t)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            if c.refined {
                refused += 1;
                assert!(err < 1e-6, "refined {err:e} {truth:?} {:?}", c.solution);
            } else {
                vouched += 1;
                assert!(err <= VOUCH_ANGLE, "vouched for an answer off by {err:e}");
                assert!(n % 2 == 1, "an answer off by 1.5e-2 rad was vouched for");
            }
        }
        assert!(vouched > 100 && refused >= 1000, "{vouched} {refused}");
    }

    #[test]
    fn flagged_or_non_finite_estimates_are_refined() {
        let g = geometry();
        let truth = Pose::new(0.2, -0.1, 0.3);
        let l = kinematics::inverse_kinematics(&g, &truth);
        let opts = FkOptions::default();
        for est in [
            LearnedEstimate {
                pose: truth,
                status: LearnedStatus::OutOfDomain,
            },
            LearnedEstimate {
                pose: Pose::new(f64::NAN, 0.0, 0.0),
                status: LearnedStatus::Ok,
            },
        ] {
            let c = check_learned(&g, &l, &est, VOUCH_RMS, 20, &opts);
            assert!(c.refined);
            assert!(c.solution.pose.is_finite());
        }
        // A sensor fault (one leg 5 mm long) stays flagged after refinement.
        let mut bad = l;
        bad.0[2] += 5e-3;
        let est = LearnedEstimate {
            pose: truth,
            status: LearnedStatus::Ok,
        };
        let c = check_learned(&g, &bad, &est, VOUCH_RMS, 3, &opts);
        assert!(c.refined);
        assert_eq!(c.solution.status, FkStatus::Inconsistent);
    }

    /// The status carries the check: perturbed true poses (seed 12), the
    /// error against the pose whose IK made the lengths: every `Ok` answer
    /// within VOUCH_ANGLE, every answer off by 3 VOUCH_ANGLE `Unvouched`,
    /// every answer off by at most 1e-4 rad `Ok`, a flagged status kept, the
    /// pose never changed.
    #[test]
    fn vouch_estimate_folds_the_check_into_the_status() {
        let g = geometry();
        let lim = g.workspace_limit();
        let mut u = lcg_uniform(12);
        let (mut ok, mut unvouched) = (0, 0);
        for n in 0..1000 {
            let truth = Pose::new(lim * u(), lim * u(), lim * u());
            let l = kinematics::inverse_kinematics(&g, &truth);
            let mag = if n % 2 == 0 {
                3.0 * VOUCH_ANGLE
            } else {
                VOUCH_ANGLE * 0.01 * (u() + 1.0)
            };
            let t = truth.to_array();
            let guess = Pose::new(t[0] + mag, t[1] - mag * u(), t[2] + mag * u());
            let err = (0..3)
                .map(|k| (guess.to_array()[k] - t[k]).abs())
                .fold(0.0, f64::max);
            let est = LearnedEstimate {
                pose: guess,
                status: LearnedStatus::Ok,
            };
            let v = vouch_estimate(&g, &l, &est, VOUCH_RMS);
            assert_eq!(v.pose, guess);
            match v.status {
                LearnedStatus::Ok => {
                    ok += 1;
                    assert!(err <= VOUCH_ANGLE, "Ok with an error of {err:e}");
                }
                LearnedStatus::Unvouched => unvouched += 1,
                s => panic!("unexpected status {s:?}"),
            }
            if n % 2 == 0 {
                assert_eq!(v.status, LearnedStatus::Unvouched, "off by {err:e}");
            } else {
                // At most 1e-4 rad: at most sigma_max 1e-4, about 25 um.
                assert_eq!(v.status, LearnedStatus::Ok, "off by {err:e}");
            }
            let flagged = LearnedEstimate {
                pose: guess,
                status: LearnedStatus::OutOfDomain,
            };
            assert_eq!(
                vouch_estimate(&g, &l, &flagged, VOUCH_RMS).status,
                LearnedStatus::OutOfDomain
            );
        }
        assert!(ok == 500 && unvouched == 500, "{ok} {unvouched}");
        let nan = LearnedEstimate {
            pose: Pose::new(f64::NAN, 0.0, 0.0),
            status: LearnedStatus::Ok,
        };
        let l = kinematics::inverse_kinematics(&g, &Pose::home());
        assert_eq!(
            vouch_estimate(&g, &l, &nan, VOUCH_RMS).status,
            LearnedStatus::Unvouched
        );
    }
}
