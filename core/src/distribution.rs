//! Force distribution: from generalised torques `tau` (3) to the four
//! actuator forces `F` with `J_theta^T F = tau` (actuator redundancy).
//!
//! Every solution is `F = F0 + lambda n`, with `F0 = (J_theta^T)^+ tau =
//! J_theta (J_theta^T J_theta)^-1 tau` the minimum 2-norm solution (seed 001
//! eq. (16)) and `n` the unit vector spanning the one-dimensional null space
//! of `J_theta^T` ([`null_vector`]). The modes:
//!
//! * [`DistributionMode::MinTwoNorm`]: `lambda = preload` (0 is the paper's
//!   distribution; a non-zero preload adds internal force along `n`).
//! * [`DistributionMode::MinInfNorm`]: `lambda` minimising `max_i |F_i|`,
//!   exact: the optimum of a convex piecewise-linear function of one
//!   variable lies where two of the eight lines `+-(F0_i + lambda n_i)`
//!   cross, so all crossings are evaluated.
//!
//! Limits: when the chosen `F` has a component beyond `+-limit`, `lambda`
//! is moved to the nearest value of the feasible interval (so `J^T F = tau`
//! still holds exactly). When no `lambda` is feasible, the request is
//! infeasible: the minimum infinity-norm forces are clipped to the limit and
//! [`Distribution::infeasible`] is set (the torque is then not delivered
//! exactly, but the direction of the largest component is kept). Non-finite
//! input or a singular Jacobian gives zero forces and
//! [`Distribution::invalid`]. The output is never NaN and never beyond the
//! limit.

use crate::real::Real;
use crate::signals::ForceSetpoints;
use nalgebra::{Matrix3, Matrix4x3, Vector3, Vector4};

/// How the redundancy is resolved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DistributionMode {
    /// Minimum 2-norm (pseudo-inverse) plus an optional preload along `n`.
    #[default]
    MinTwoNorm,
    /// Minimum largest actuator force (infinity norm).
    MinInfNorm,
}

impl DistributionMode {
    /// A short machine-readable name.
    pub fn as_str(self) -> &'static str {
        match self {
            DistributionMode::MinTwoNorm => "min-two-norm",
            DistributionMode::MinInfNorm => "min-inf-norm",
        }
    }
}

/// Settings of the force distribution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DistributionOptions<T> {
    /// The mode.
    pub mode: DistributionMode,
    /// Internal preload `lambda` along [`null_vector`] (N), used by
    /// [`DistributionMode::MinTwoNorm`].
    pub preload: T,
    /// Actuator force limit (N), positive.
    pub limit: T,
}

impl<T: Real> Default for DistributionOptions<T> {
    fn default() -> Self {
        DistributionOptions {
            mode: DistributionMode::MinTwoNorm,
            preload: T::zero(),
            limit: T::c(1200.0),
        }
    }
}

/// Result of a force distribution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Distribution<T> {
    /// The forces, within `+-limit`.
    pub forces: ForceSetpoints<T>,
    /// The null-space coefficient used (`F = F0 + lambda n`).
    pub lambda: T,
    /// `lambda` was moved from the requested value to respect the limits.
    pub limited: bool,
    /// No force within the limits produces `tau`: the forces were clipped
    /// and `J^T F != tau`.
    pub infeasible: bool,
    /// Non-finite `tau` or singular Jacobian: forces are zero.
    pub invalid: bool,
}

/// The unit vector `n` spanning the null space of `J_theta^T` (4x3 `j`):
/// `j^T n = 0`. It is the generalised cross product of the three columns,
/// `n_i = (-1)^i det(j without row i)`, normalised, with the sign chosen so
/// that its components sum to a non-negative value (more push than pull).
/// Zero when `j` is rank deficient.
pub fn null_vector<T: Real>(j: &Matrix4x3<T>) -> Vector4<T> {
    let minor = |skip: usize| -> T {
        let mut m = Matrix3::zeros();
        let mut r = 0;
        for i in 0..4 {
            if i == skip {
                continue;
            }
            for c in 0..3 {
                m[(r, c)] = j[(i, c)];
            }
            r += 1;
        }
        m.determinant()
    };
    let mut n = Vector4::new(minor(0), -minor(1), minor(2), -minor(3));
    let norm = T::core_norm(&n);
    if norm <= T::zero() || !norm.finite() {
        return Vector4::zeros();
    }
    n /= norm;
    if n.sum() < T::zero() {
        n = -n;
    }
    n
}

/// The minimum 2-norm solution `F0 = J (J^T J)^-1 tau` of `J^T F = tau`;
/// `None` when `J^T J` is singular.
pub fn min_two_norm<T: Real>(j: &Matrix4x3<T>, tau: &Vector3<T>) -> Option<Vector4<T>> {
    let jtj = j.transpose() * j;
    let x = jtj.cholesky()?.solve(tau);
    let f = j * x;
    if f.iter().all(|v| v.finite()) {
        Some(f)
    } else {
        None
    }
}

/// `max_i |f0_i + lambda n_i|`.
pub fn inf_norm_at<T: Real>(f0: &Vector4<T>, n: &Vector4<T>, lambda: T) -> T {
    (0..4).fold(T::zero(), |m, i| m.max((f0[i] + lambda * n[i]).abs()))
}

/// The `lambda` minimising `max_i |f0_i + lambda n_i|`, exactly, and the
/// minimum. Candidates: every crossing of two of the lines
/// `+-(f0_i + lambda n_i)` (the optimum of the convex piecewise-linear
/// envelope is one of them).
pub fn min_inf_norm<T: Real>(f0: &Vector4<T>, n: &Vector4<T>) -> (T, T) {
    let mut best = (T::zero(), inf_norm_at(f0, n, T::zero()));
    let mut consider = |lambda: T| {
        if lambda.finite() {
            let v = inf_norm_at(f0, n, lambda);
            if v < best.1 {
                best = (lambda, v);
            }
        }
    };
    for i in 0..4 {
        if n[i] != T::zero() {
            consider(-f0[i] / n[i]);
        }
        for k in (i + 1)..4 {
            let dm = n[i] - n[k];
            if dm != T::zero() {
                consider((f0[k] - f0[i]) / dm);
            }
            let dp = n[i] + n[k];
            if dp != T::zero() {
                consider(-(f0[i] + f0[k]) / dp);
            }
        }
    }
    best
}

/// The interval of `lambda` with `|f0_i + lambda n_i| <= limit` for all `i`,
/// or `None` when it is empty.
pub fn feasible_interval<T: Real>(f0: &Vector4<T>, n: &Vector4<T>, limit: T) -> Option<(T, T)> {
    let big = T::c(1e30);
    let (mut lo, mut hi) = (-big, big);
    for i in 0..4 {
        if n[i] == T::zero() {
            if f0[i].abs() > limit {
                return None;
            }
            continue;
        }
        let a = (-limit - f0[i]) / n[i];
        let b = (limit - f0[i]) / n[i];
        let (a, b) = if a <= b { (a, b) } else { (b, a) };
        lo = lo.max(a);
        hi = hi.min(b);
    }
    if lo <= hi {
        Some((lo, hi))
    } else {
        None
    }
}

/// Distributes `tau` over the four actuators. See the module documentation.
pub fn distribute<T: Real>(
    j_theta: &Matrix4x3<T>,
    tau: &Vector3<T>,
    opts: &DistributionOptions<T>,
) -> Distribution<T> {
    let invalid = Distribution {
        forces: ForceSetpoints::zero(),
        lambda: T::zero(),
        limited: false,
        infeasible: false,
        invalid: true,
    };
    let limit = opts.limit;
    if !tau.iter().all(|t| t.finite()) || !(limit > T::zero()) || !opts.preload.finite() {
        return invalid;
    }
    let f0 = match min_two_norm(j_theta, tau) {
        Some(f) => f,
        None => return invalid,
    };
    let n = null_vector(j_theta);
    let wanted = match opts.mode {
        DistributionMode::MinTwoNorm => opts.preload,
        DistributionMode::MinInfNorm => min_inf_norm(&f0, &n).0,
    };
    let (lambda, limited, infeasible) = match feasible_interval(&f0, &n, limit) {
        Some((lo, hi)) => {
            let l = wanted.max(lo).min(hi);
            (l, l != wanted, false)
        }
        None => (min_inf_norm(&f0, &n).0, true, true),
    };
    let f = f0 + n * lambda;
    let mut out = [T::zero(); 4];
    for i in 0..4 {
        // Clipping is exact for feasible requests up to rounding, and the
        // defined saturation for infeasible ones.
        out[i] = f[i].max(-limit).min(limit);
        if !out[i].finite() {
            return invalid;
        }
    }
    Distribution {
        forces: ForceSetpoints(out),
        lambda,
        limited,
        infeasible,
        invalid: false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_j() -> Matrix4x3<f64> {
        Matrix4x3::new(
            0.1, -0.2, 0.05, 0.12, 0.18, -0.04, -0.09, 0.21, 0.03, -0.11, -0.17, -0.06,
        )
    }

    #[test]
    fn null_vector_is_in_null_space() {
        let j = sample_j();
        let n = null_vector(&j);
        assert!((j.transpose() * n).norm() < 1e-15);
        assert!((n.norm() - 1.0).abs() < 1e-15);
    }

    #[test]
    fn infeasible_request_is_clipped_and_flagged() {
        let j = sample_j();
        let tau = Vector3::new(1e6, 0.0, 0.0);
        let d = distribute(&j, &tau, &DistributionOptions::default());
        assert!(d.infeasible);
        assert!(d.forces.max_abs() <= 1200.0);
        let nan = distribute(
            &j,
            &Vector3::new(f64::NAN, 0.0, 0.0),
            &DistributionOptions::default(),
        );
        assert!(nan.invalid && nan.forces == ForceSetpoints::zero());
    }
}
