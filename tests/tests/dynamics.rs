//! The dynamic model against independent truths: positive definiteness,
//! the skew-symmetry of M_dot - 2C, energy conservation of the simulated
//! machine, the Lagrange equations by finite differences of the energies,
//! and M against the Hessian of a kinetic energy computed from rigid-body
//! velocities.

use nalgebra::{Matrix3, Vector3};
use rand::Rng;
use shoulder_core::dynamics::{Dynamics, DynamicsParams, JointState};
use shoulder_core::kinematics;
use shoulder_core::{Geometry, Pose};
use shoulder_plant::{ForceSetpoints, Plant, PlantParams, SensorParams};
use shoulder_tests::lagrange::{random_state, rigid_body_kinetic_energy, torque_by_energy};
use shoulder_tests::{random_pose, rng};

fn model(p: &DynamicsParams) -> Dynamics<f64> {
    Dynamics::new(Geometry::default(), p).unwrap()
}

#[test]
fn mass_matrix_is_spd_over_the_workspace() {
    let d = model(&DynamicsParams::default());
    let g = Geometry::default();
    let mut r = rng(11);
    for _ in 0..500 {
        let th = random_pose(&mut r, &g, 1.0).to_vector();
        let m = d.mass_matrix(&th);
        assert!((m - m.transpose()).norm() <= 1e-15 * m.norm());
        let eig = m.symmetric_eigenvalues();
        assert!(eig.min() > 1e-4, "min eigenvalue {} at {th:?}", eig.min());
    }
}

#[test]
fn m_dot_minus_two_c_is_skew() {
    let d = model(&DynamicsParams::default());
    let g = Geometry::default();
    let mut r = rng(12);
    let h = 1e-6;
    for _ in 0..200 {
        let s = random_state(&mut r, &g);
        // M_dot along the motion by central differences.
        let m_dot = (d.mass_matrix(&(s.theta + s.theta_dot * h))
            - d.mass_matrix(&(s.theta - s.theta_dot * h)))
            / (2.0 * h);
        let c = d.coriolis_matrix(&s);
        let n = m_dot - c * 2.0;
        let sym = (n + n.transpose()) * 0.5;
        assert!(
            sym.norm() < 1e-7 * (1.0 + m_dot.norm()),
            "symmetric part {sym} of M_dot - 2C"
        );
        // and C theta_dot is the V of the one-pass evaluation.
        let v = d.terms(&s).v;
        assert!((c * s.theta_dot - v).norm() < 1e-12 * (1.0 + v.norm()));
    }
}

/// Simulates `seconds` of free motion from `s0`, with ideal zero-force
/// drives, and returns the largest relative drift of T + U.
fn energy_drift(p: &DynamicsParams, s0: JointState<f64>, seconds: f64) -> f64 {
    let d = model(p);
    let params = PlantParams {
        force_lag: 0.0,
        sensors: SensorParams::ideal(),
        ..PlantParams::default()
    };
    let mut plant = Plant::new(d, params, s0.theta).unwrap();
    assert!(plant.set_joint_state(s0));
    let energy = |s: &JointState<f64>| d.kinetic_energy(s) + d.potential_energy(&s.theta);
    let e0 = energy(&s0);
    let scale = d.kinetic_energy(&s0).max(1e-9);
    let steps = (seconds / params.dt) as usize;
    let mut worst: f64 = 0.0;
    for _ in 0..steps {
        plant.step(&ForceSetpoints::zero());
        let e = energy(&plant.state().joint);
        worst = worst.max((e - e0).abs() / scale);
    }
    worst
}

#[test]
fn kinetic_energy_is_conserved_without_forces_or_gravity() {
    let p = DynamicsParams {
        gravity: 0.0,
        ..DynamicsParams::default()
    };
    let s0 = JointState {
        theta: Vector3::new(0.05, -0.1, 0.1),
        theta_dot: Vector3::new(0.4, 0.3, -0.5),
    };
    let drift = energy_drift(&p, s0, 0.3);
    assert!(drift < 1e-9, "relative kinetic energy drift {drift:e}");
}

#[test]
fn total_energy_is_conserved_with_gravity() {
    let s0 = JointState {
        theta: Vector3::new(0.1, 0.05, -0.1),
        theta_dot: Vector3::new(-0.3, 0.2, 0.6),
    };
    let drift = energy_drift(&DynamicsParams::default(), s0, 0.2);
    assert!(drift < 1e-8, "relative T + U drift {drift:e}");
}

#[test]
fn inverse_dynamics_satisfies_lagrange_equations_by_finite_differences() {
    // tau = d/dt(dT/dtheta_dot) - dT/dtheta + dU/dtheta, every derivative by
    // central differences of the energy functions (not of M, V or G).
    let d = model(&DynamicsParams::default());
    let g = Geometry::default();
    let mut r = rng(13);
    for _ in 0..100 {
        let s = random_state(&mut r, &g);
        let acc = Vector3::new(
            r.random_range(-5.0..5.0),
            r.random_range(-5.0..5.0),
            r.random_range(-5.0..5.0),
        );
        let want = torque_by_energy(&d, &s, &acc);
        let got = d.inverse_dynamics(&s, &acc);
        assert!(
            (got - want).norm() < 1e-5 * (1.0 + want.norm()),
            "inverse dynamics {got:?} vs Lagrange {want:?}"
        );
        // and the forward dynamics inverts it.
        let back = d.forward_dynamics(&s, &got);
        assert!((back - acc).norm() < 1e-9 * (1.0 + acc.norm()));
    }
}

#[test]
fn mass_matrix_is_hessian_of_rigid_body_kinetic_energy() {
    let p = DynamicsParams::default();
    let d = model(&p);
    let g = Geometry::default();
    let mut r = rng(14);
    for _ in 0..100 {
        let th = random_pose(&mut r, &g, 1.0).to_vector();
        let t = |om: Vector3<f64>| {
            rigid_body_kinetic_energy(
                &p,
                &JointState {
                    theta: th,
                    theta_dot: om,
                },
            )
        };
        // T is quadratic in omega: M_ij = T(e_i + e_j) - T(e_i) - T(e_j).
        let e = |i: usize| {
            let mut v = Vector3::zeros();
            v[i] = 1.0;
            v
        };
        let want = Matrix3::from_fn(|i, j| {
            if i == j {
                2.0 * t(e(i))
            } else {
                t(e(i) + e(j)) - t(e(i)) - t(e(j))
            }
        });
        let m = d.mass_matrix(&th);
        assert!(
            (m - want).norm() < 1e-8 * want.norm(),
            "M {m} vs Hessian {want}"
        );
    }
}

#[test]
fn leg_masses_change_the_model_and_zero_legs_match_the_platform() {
    let g = Geometry::<f64>::default();
    let full = model(&DynamicsParams::default());
    let bare = model(&DynamicsParams::default().platform_only());
    let th = Vector3::new(0.2, -0.1, 0.3);
    assert!((full.mass_matrix(&th) - bare.mass_matrix(&th)).norm() > 1e-3);
    // Platform only, at any pose: M = E^T R I_c R^T E with I_c the inertia
    // about C (parallel axis theorem).
    let pose = Pose::from_vector(&th);
    let r = kinematics::rotation(&pose);
    let e = kinematics::euler_rate_matrix(&pose);
    let lp = g.lp();
    let ic = Matrix3::from_diagonal(&Vector3::new(1e-3 + lp * lp, 1e-3 + lp * lp, 1.5e-3));
    let want = e.transpose() * r * ic * r.transpose() * e;
    assert!((bare.mass_matrix(&th) - want).norm() < 1e-14);
    // G of the platform only: m g dz_c1/dtheta.
    let gt = bare.gravity_torque(&th);
    let z = |t: Vector3<f64>| {
        (kinematics::rotation(&Pose::from_vector(&t)) * Vector3::new(0.0, 0.0, lp)).z
    };
    let hh = 1e-6;
    for i in 0..3 {
        let mut dv = Vector3::zeros();
        dv[i] = hh;
        let want = 9.81 * (z(th + dv) - z(th - dv)) / (2.0 * hh);
        assert!((gt[i] - want).abs() < 1e-8, "G[{i}] {} vs {want}", gt[i]);
    }
}

#[test]
fn per_body_terms_match_the_point_mass_model() {
    // terms() (rigid platform + leg formula) against the 14-point-mass sums.
    let d = model(&DynamicsParams::default());
    let g = Geometry::default();
    let mut r = rng(15);
    for _ in 0..200 {
        let s = random_state(&mut r, &g);
        let t = d.terms(&s);
        let m = d.mass_matrix_points(&s.theta);
        assert!((t.m - m).norm() < 1e-13, "{} vs {}", t.m, m);
        let gp = d.gravity_torque_points(&s.theta);
        assert!((t.g - gp).norm() < 1e-12, "{:?} vs {gp:?}", t.g);
        let jt = kinematics::jacobian_theta(&g, &s.pose());
        assert!((t.j_theta - jt).norm() < 1e-14);
    }
}
