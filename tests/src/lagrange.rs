//! The dynamics' independent truth by finite differences of the energies:
//! Lagrange's equations `tau = d/dt(dT/dtheta_dot) - dT/dtheta + dU/dtheta`,
//! every derivative a central difference of `kinetic_energy` and
//! `potential_energy` (never of M, V or G), and the random joint states the
//! dynamics tests draw.

use crate::random_pose;
use nalgebra::{Matrix3, Vector3};
use rand::Rng;
use shoulder_core::dynamics::{Dynamics, DynamicsParams, JointState};
use shoulder_core::kinematics;
use shoulder_core::{Geometry, Pose};

/// A state with the pose uniform in the workspace cube of `g` and rates
/// uniform in +-2 rad/s.
pub fn random_state(r: &mut impl Rng, g: &Geometry<f64>) -> JointState<f64> {
    JointState {
        theta: random_pose(r, g, 1.0).to_vector(),
        theta_dot: Vector3::from_fn(|_, _| r.random_range(-2.0..2.0)),
    }
}

/// The torque Lagrange's equations give for state `s` and acceleration
/// `acc`, from the model's energy functions alone (steps of 1e-5 in angle,
/// rate and time).
pub fn torque_by_energy(
    d: &Dynamics<f64>,
    s: &JointState<f64>,
    acc: &Vector3<f64>,
) -> Vector3<f64> {
    let h = 1e-5;
    let t = |th: Vector3<f64>, om: Vector3<f64>| {
        d.kinetic_energy(&JointState {
            theta: th,
            theta_dot: om,
        })
    };
    // p(theta, omega) = dT/d omega, by differences in omega.
    let p = |th: Vector3<f64>, om: Vector3<f64>| -> Vector3<f64> {
        Vector3::from_fn(|i, _| {
            let mut e = Vector3::zeros();
            e[i] = h;
            (t(th, om + e) - t(th, om - e)) / (2.0 * h)
        })
    };
    // d/dt p along theta(t) = theta + t theta_dot + t^2/2 acc.
    let dt = 1e-5;
    let p_dot = (p(
        s.theta + s.theta_dot * dt + acc * (dt * dt / 2.0),
        s.theta_dot + acc * dt,
    ) - p(
        s.theta - s.theta_dot * dt + acc * (dt * dt / 2.0),
        s.theta_dot - acc * dt,
    )) / (2.0 * dt);
    let grad = |f: &dyn Fn(Vector3<f64>) -> f64| -> Vector3<f64> {
        Vector3::from_fn(|i, _| {
            let mut e = Vector3::zeros();
            e[i] = h;
            (f(s.theta + e) - f(s.theta - e)) / (2.0 * h)
        })
    };
    p_dot - grad(&|th| t(th, s.theta_dot)) + grad(&|th| d.potential_energy(&th))
}

/// Kinetic energy of platform and payload (none: zero mass) as two rigid bodies
/// (`1/2 m |v_c|^2 + 1/2 w_b^T I w_b` each, angular velocity from
/// `R_dot R^T` by central differences) plus the legs as point masses moved
/// by central differences. Uses nothing of the dynamics module.
pub fn rigid_body_kinetic_energy(p: &DynamicsParams, s: &JointState<f64>) -> f64 {
    let g = Geometry::<f64>::default();
    let h = 1e-6;
    let at = |k: f64| Pose::from_vector(&(s.theta + s.theta_dot * k));
    let r = kinematics::rotation(&s.pose());
    let r_dot = (kinematics::rotation(&at(h)) - kinematics::rotation(&at(-h))) / (2.0 * h);
    let w_hat: Matrix3<f64> = r_dot * r.transpose();
    let w = Vector3::new(w_hat[(2, 1)], w_hat[(0, 2)], w_hat[(1, 0)]);
    let w_b = r.transpose() * w;
    let body = |mass: f64, centre: Vector3<f64>, inertia: [f64; 3]| {
        let v = w.cross(&(r * centre));
        let i = Matrix3::from_diagonal(&Vector3::from(inertia));
        0.5 * mass * v.norm_squared() + 0.5 * w_b.dot(&(i * w_b))
    };
    let c1 = Vector3::new(0.0, 0.0, g.lp());
    let l = &p.payload;
    let mut t = body(p.platform_mass, c1, p.platform_inertia)
        + body(l.mass, c1 + Vector3::from(l.com), l.inertia);
    let leg_points = |pose: &Pose<f64>| -> Vec<Vector3<f64>> {
        let r = kinematics::rotation(pose);
        let ends = kinematics::platform_points(&g, &r);
        let mut out = Vec::new();
        for (i, end) in ends.iter().enumerate() {
            let a = g.base_point(i);
            let s = (end - a).normalize();
            out.push(a + s * p.cylinder_com);
            out.push(end - s * p.rod_com);
        }
        out
    };
    let (plus, minus) = (leg_points(&at(h)), leg_points(&at(-h)));
    for k in 0..8 {
        let m = if k % 2 == 0 {
            p.cylinder_mass
        } else {
            p.rod_mass
        };
        t += 0.5 * m * ((plus[k] - minus[k]) / (2.0 * h)).norm_squared();
    }
    t
}
