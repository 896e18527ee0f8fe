//! Rotation, inverse kinematics, Jacobians, singularity measure and the
//! workspace check (docs/design.md §1).
//!
//! Two Jacobians, and every function says which it uses:
//!
//! * [`jacobian`]: `l_dot = J(theta) * omega`, `omega` the angular velocity of
//!   the platform in the base frame; row `i` is `(r_i x s_i)^T`.
//! * [`jacobian_theta`]: `l_dot = J_theta(theta) * theta_dot`, with
//!   `J_theta = J * E(theta)` and `omega = E(theta) * theta_dot`
//!   ([`euler_rate_matrix`]). Its transpose maps actuator forces to the
//!   generalised forces of the angles: `tau_theta = J_theta^T F`.

use crate::geometry::Geometry;
use crate::real::Real;
use nalgebra::{Matrix3, Matrix4x3, Vector3};

/// Platform orientation: the fixed-axis angles of `R = Rz(tz) Ry(ty) Rx(tx)`,
/// in radians.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose<T> {
    /// Rotation about the fixed x axis, applied first (rad).
    pub theta_x: T,
    /// Rotation about the fixed y axis, applied second (rad).
    pub theta_y: T,
    /// Rotation about the fixed z axis, applied last (rad).
    pub theta_z: T,
}

impl<T: Real> Pose<T> {
    /// A pose from its three angles (rad).
    pub fn new(theta_x: T, theta_y: T, theta_z: T) -> Self {
        Pose {
            theta_x,
            theta_y,
            theta_z,
        }
    }
    /// The home pose (all angles zero).
    pub fn home() -> Self {
        Pose::new(T::zero(), T::zero(), T::zero())
    }
    /// The angles as a vector `(tx, ty, tz)`.
    pub fn to_vector(&self) -> Vector3<T> {
        Vector3::new(self.theta_x, self.theta_y, self.theta_z)
    }
    /// A pose from a vector `(tx, ty, tz)`.
    pub fn from_vector(v: &Vector3<T>) -> Self {
        Pose::new(v.x, v.y, v.z)
    }
    /// The angles as an array `[tx, ty, tz]`.
    pub fn to_array(&self) -> [T; 3] {
        [self.theta_x, self.theta_y, self.theta_z]
    }
    /// `true` when all three angles are finite.
    pub fn is_finite(&self) -> bool {
        self.theta_x.finite() && self.theta_y.finite() && self.theta_z.finite()
    }
}

/// The four actuator (leg) lengths, legs 1..4, in metres.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LegLengths<T>(pub [T; 4]);

impl<T: Real> LegLengths<T> {
    /// `true` when all four lengths are finite.
    pub fn is_finite(&self) -> bool {
        self.0.iter().all(|l| l.finite())
    }
}

/// The rotation matrix `R = Rz(tz) Ry(ty) Rx(tx)`, entries of seed 000 eq. (5).
pub fn rotation<T: Real>(pose: &Pose<T>) -> Matrix3<T> {
    let (sx, cx) = pose.theta_x.core_sin_cos();
    let (sy, cy) = pose.theta_y.core_sin_cos();
    let (sz, cz) = pose.theta_z.core_sin_cos();
    Matrix3::new(
        cz * cy,
        cz * sy * sx - sz * cx,
        cz * sy * cx + sz * sx,
        sz * cy,
        sz * sy * sx + cz * cx,
        sz * sy * cx - cz * sx,
        -sy,
        cy * sx,
        cy * cx,
    )
}

/// The angles of a rotation matrix `R = Rz(tz) Ry(ty) Rx(tx)`.
///
/// `ty = asin(-R31)` is taken in `[-pi/2, pi/2]`; the result is exact for any
/// orientation with `|ty| < pi/2`, which covers the workspace.
pub fn angles_from_rotation<T: Real>(r: &Matrix3<T>) -> Pose<T> {
    let s = -r[(2, 0)];
    let s = s.max(-T::one()).min(T::one());
    let theta_y = s.core_asin();
    let theta_x = r[(2, 1)].core_atan2(r[(2, 2)]);
    let theta_z = r[(1, 0)].core_atan2(r[(0, 0)]);
    Pose::new(theta_x, theta_y, theta_z)
}

/// Platform end points `P_i` of legs 1..4 in the base frame (m).
/// Legs 1 and 2 share `P1`, legs 3 and 4 share `P2`.
pub fn platform_points<T: Real>(geometry: &Geometry<T>, r: &Matrix3<T>) -> [Vector3<T>; 4] {
    let h = geometry.platform_height();
    let ld = geometry.ld();
    let y = r.column(1).into_owned();
    let z = r.column(2).into_owned();
    let p1 = z * h - y * ld;
    let p2 = z * h + y * ld;
    [p1, p1, p2, p2]
}

/// Inverse kinematics: the leg lengths `l_i = |P_i - a_i|` of a pose
/// (seed 000 eqs. (6)-(8)).
pub fn inverse_kinematics<T: Real>(geometry: &Geometry<T>, pose: &Pose<T>) -> LegLengths<T> {
    let r = rotation(pose);
    let p = platform_points(geometry, &r);
    let a = geometry.base_points();
    LegLengths([
        T::core_norm(&(p[0] - a[0])),
        T::core_norm(&(p[1] - a[1])),
        T::core_norm(&(p[2] - a[2])),
        T::core_norm(&(p[3] - a[3])),
    ])
}

/// The Euler-rate matrix `E(theta)`: `omega = E(theta) * theta_dot` for the
/// angles of `R = Rz(tz) Ry(ty) Rx(tx)`, `omega` in the base frame.
///
/// Columns: `Rz Ry e_x`, `Rz e_y`, `e_z`.
pub fn euler_rate_matrix<T: Real>(pose: &Pose<T>) -> Matrix3<T> {
    let (sy, cy) = pose.theta_y.core_sin_cos();
    let (sz, cz) = pose.theta_z.core_sin_cos();
    Matrix3::new(
        cz * cy,
        -sz,
        T::zero(),
        sz * cy,
        cz,
        T::zero(),
        -sy,
        T::zero(),
        T::one(),
    )
}

/// The Jacobian `J` (4x3): `l_dot = J * omega`, `omega` the platform's angular
/// velocity in the base frame. Row `i` is `(r_i x s_i)^T` with `s_i` the unit
/// vector from `a_i` to `P_i` and `r_i = P_i - C`.
pub fn jacobian<T: Real>(geometry: &Geometry<T>, pose: &Pose<T>) -> Matrix4x3<T> {
    let r = rotation(pose);
    jacobian_from_rotation(geometry, &r)
}

/// [`jacobian`] from an already computed rotation matrix.
pub fn jacobian_from_rotation<T: Real>(geometry: &Geometry<T>, r: &Matrix3<T>) -> Matrix4x3<T> {
    let p = platform_points(geometry, r);
    let a = geometry.base_points();
    let mut j = Matrix4x3::zeros();
    for i in 0..4 {
        let d = p[i] - a[i];
        let l = T::core_norm(&d);
        // A zero-length leg is impossible for a valid geometry (P_i is at
        // height lp - lk > 0 over the base plane), but keep the division safe.
        let s = if l > T::zero() { d / l } else { d };
        let row = p[i].cross(&s);
        j[(i, 0)] = row.x;
        j[(i, 1)] = row.y;
        j[(i, 2)] = row.z;
    }
    j
}

/// The Jacobian in angle rates `J_theta = J * E(theta)` (4x3):
/// `l_dot = J_theta * theta_dot`, and `tau_theta = J_theta^T F`.
pub fn jacobian_theta<T: Real>(geometry: &Geometry<T>, pose: &Pose<T>) -> Matrix4x3<T> {
    jacobian(geometry, pose) * euler_rate_matrix(pose)
}

/// Singular values of a 4x3 Jacobian, largest first.
///
/// The square roots of the eigenvalues of the 3x3 `J^T J`, computed in closed
/// form (the trigonometric solution of the characteristic cubic), so the cost
/// is fixed: no iteration. The smallest one is accurate to about
/// `eps * sigma_max^2 / sigma_min^2` relative, ample for a singularity measure.
pub fn singular_values<T: Real>(j: &Matrix4x3<T>) -> [T; 3] {
    let e = symmetric_eigenvalues_3x3(&(j.transpose() * j));
    [
        e[0].max(T::zero()).core_sqrt(),
        e[1].max(T::zero()).core_sqrt(),
        e[2].max(T::zero()).core_sqrt(),
    ]
}

/// Eigenvalues of a symmetric 3x3 matrix, largest first (Smith, 1961).
pub fn symmetric_eigenvalues_3x3<T: Real>(a: &Matrix3<T>) -> [T; 3] {
    let three = T::c(3.0);
    let p1 = a[(0, 1)] * a[(0, 1)] + a[(0, 2)] * a[(0, 2)] + a[(1, 2)] * a[(1, 2)];
    let q = (a[(0, 0)] + a[(1, 1)] + a[(2, 2)]) / three;
    let d0 = a[(0, 0)] - q;
    let d1 = a[(1, 1)] - q;
    let d2 = a[(2, 2)] - q;
    let p2 = d0 * d0 + d1 * d1 + d2 * d2 + T::c(2.0) * p1;
    if !(p2 > T::zero()) {
        // A multiple of the identity (or NaN, which propagates).
        return [q, q, q];
    }
    let p = (p2 / T::c(6.0)).core_sqrt();
    let b = (a - Matrix3::identity() * q) / p;
    let r = (b.determinant() * T::c(0.5)).max(-T::one()).min(T::one());
    let phi = r.core_acos() / three;
    let two_p = p * T::c(2.0);
    let l1 = q + two_p * phi.core_cos();
    let l3 = q + two_p * (phi + T::two_pi() / three).core_cos();
    let l2 = q * three - l1 - l3;
    [l1, l2, l3]
}

/// The condition number `sigma_max / sigma_min` of a 4x3 Jacobian: the
/// singularity measure. Infinite (or very large) at a singular pose.
pub fn condition_number<T: Real>(j: &Matrix4x3<T>) -> T {
    let s = singular_values(j);
    if s[2] > T::zero() {
        s[0] / s[2]
    } else {
        T::max_value().unwrap_or_else(|| T::c(f64::MAX))
    }
}

/// `true` when every angle lies in `[-limit, +limit]` (and is finite).
pub fn in_workspace<T: Real>(geometry: &Geometry<T>, pose: &Pose<T>) -> bool {
    let lim = geometry.workspace_limit();
    pose.to_array().iter().all(|a| a.finite() && a.abs() <= lim)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn f32_eigenvalues_without_f64_kernels_match_f64() {
        // The f32 path (fmath's acos and cos, no libm f64 kernel) against
        // the f64 one on random symmetric matrices J^T J (seed 11) and the
        // machine's Jacobians: within 2e-5 of the largest eigenvalue, and
        // no worse than the same solution with libm's f32 functions (the
        // cubic's trigonometric solution in f32 loses bits to clustered
        // eigenvalues whatever the acos and cos).
        let mut next = crate::noise::lcg_uniform(11);
        let g64 = Geometry::<f64>::default();
        let mut mats: Vec<Matrix3<f64>> = (0..20_000)
            .map(|_| {
                let j = Matrix4x3::from_fn(|_, _| next() * 2.0 - 1.0);
                j.transpose() * j
            })
            .collect();
        for k in 0..2_000 {
            let a = |i: f64| 0.5 * libm::sin(0.37 * k as f64 + i);
            let p = Pose::from_vector(&Vector3::new(a(0.0), a(1.0), a(2.0)));
            let j = jacobian_theta(&g64, &p);
            mats.push(j.transpose() * j);
        }
        // The same solution with libm's f32 acos and cos (their f64
        // kernels): what the f32 path computed before.
        let libm_f32 = |a: &Matrix3<f32>| {
            let q = a.trace() / 3.0;
            let b0 = a - Matrix3::identity() * q;
            let p = (b0.norm_squared() / 6.0).sqrt();
            let r = ((b0 / p).determinant() * 0.5).clamp(-1.0, 1.0);
            let phi = libm::acosf(r) / 3.0;
            let l1 = q + 2.0 * p * libm::cosf(phi);
            let l3 = q + 2.0 * p * libm::cosf(phi + 2.0 * core::f32::consts::PI / 3.0);
            [l1, 3.0 * q - l1 - l3, l3]
        };
        let (mut worst, mut worst_libm) = (0.0f64, 0.0f64);
        for m in &mats {
            let want = symmetric_eigenvalues_3x3(m);
            let m32 = m.map(|x| x as f32);
            let got = symmetric_eigenvalues_3x3(&m32);
            let before = libm_f32(&m32);
            for k in 0..3 {
                let scale = want[0].abs().max(1e-30);
                worst = worst.max((got[k] as f64 - want[k]).abs() / scale);
                worst_libm = worst_libm.max((before[k] as f64 - want[k]).abs() / scale);
            }
        }
        std::eprintln!(
            "eigenvalues, relative to the largest: {worst:.2e} (libm f32 {worst_libm:.2e})"
        );
        assert!(worst <= 2e-5, "{worst:e}");
        assert!(
            worst <= 1.5 * worst_libm,
            "{worst:e} against {worst_libm:e}"
        );
    }

    #[test]
    fn home_lengths_match_design() {
        let g = Geometry::<f64>::default();
        let l = inverse_kinematics(&g, &Pose::home());
        for li in l.0 {
            assert!((li - 0.287714).abs() < 1e-6, "{li}");
        }
    }

    #[test]
    fn rotation_is_rz_ry_rx() {
        let p = Pose::new(0.3_f64, -0.2, 0.4);
        let rx = Matrix3::new(
            1.0,
            0.0,
            0.0,
            0.0,
            0.3f64.cos(),
            -0.3f64.sin(),
            0.0,
            0.3f64.sin(),
            0.3f64.cos(),
        );
        let ry = Matrix3::new(
            (-0.2f64).cos(),
            0.0,
            (-0.2f64).sin(),
            0.0,
            1.0,
            0.0,
            -(-0.2f64).sin(),
            0.0,
            (-0.2f64).cos(),
        );
        let rz = Matrix3::new(
            0.4f64.cos(),
            -0.4f64.sin(),
            0.0,
            0.4f64.sin(),
            0.4f64.cos(),
            0.0,
            0.0,
            0.0,
            1.0,
        );
        let want = rz * ry * rx;
        assert!((rotation(&p) - want).norm() < 1e-15);
        let back = angles_from_rotation(&want);
        assert!((back.to_vector() - p.to_vector()).norm() < 1e-15);
    }
}
