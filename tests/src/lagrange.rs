//! The dynamics' independent truth by finite differences of the energies:
//! Lagrange's equations `tau = d/dt(dT/dtheta_dot) - dT/dtheta + dU/dtheta`,
//! every derivative a central difference of `kinetic_energy` and
//! `potential_energy` (never of M, V or G), and the random joint states the
//! dynamics tests draw.

use crate::random_pose;
use nalgebra::Vector3;
use rand::Rng;
use shoulder_core::dynamics::{Dynamics, JointState};
use shoulder_core::Geometry;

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
