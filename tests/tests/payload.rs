//! The payload (a rigid body fixed to the platform) against independent
//! truths: the Hessian of a kinetic energy computed from rigid-body
//! velocities, the Lagrange equations by finite differences of the point-mass
//! energies, a closed-form gravity torque for 0 to 10 kg at 0.3 m above C1,
//! energy conservation of the unforced plant carrying it, and the
//! equivalence of a payload at C1 with a heavier platform.

use nalgebra::{Matrix3, Vector3};
use rand::Rng;
use shoulder_core::dynamics::{Dynamics, DynamicsParams, JointState, PayloadParams};
use shoulder_core::Geometry;
use shoulder_plant::{ForceSetpoints, Plant, PlantParams, SensorParams};
use shoulder_tests::lagrange::{random_state, rigid_body_kinetic_energy, torque_by_energy};
use shoulder_tests::{random_pose, rng};

/// An off-axis payload: every term of its inertia tensor about C is non-zero.
fn offset_payload() -> PayloadParams {
    PayloadParams {
        mass: 5.0,
        com: [0.06, -0.04, 0.30],
        inertia: [0.12, 0.10, 0.02],
    }
}

fn with_payload(payload: PayloadParams) -> DynamicsParams {
    DynamicsParams {
        payload,
        ..DynamicsParams::default()
    }
}

fn model(p: &DynamicsParams) -> Dynamics<f64> {
    Dynamics::new(Geometry::default(), p).unwrap()
}

#[test]
fn mass_matrix_with_payload_is_hessian_of_rigid_body_kinetic_energy() {
    let p = with_payload(offset_payload());
    let d = model(&p);
    let g = Geometry::default();
    let mut r = rng(171);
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
        let e = |i: usize| Vector3::from_fn(|k, _| if k == i { 1.0 } else { 0.0 });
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
        // The payload is heavy: M must differ from the bare machine's by
        // far more than the tolerance (so the check above can fail).
        let bare = model(&DynamicsParams::default()).mass_matrix(&th);
        assert!((m - bare).norm() > 0.1);
    }
}

#[test]
fn payload_terms_satisfy_lagrange_equations_by_finite_differences() {
    // tau = d/dt(dT/dtheta_dot) - dT/dtheta + dU/dtheta from the point-mass
    // energies (12 body points + legs), against M, V, G of the fast path.
    let d = model(&with_payload(offset_payload()));
    let g = Geometry::default();
    let mut r = rng(172);
    for _ in 0..100 {
        let s = random_state(&mut r, &g);
        let acc = Vector3::from_fn(|_, _| r.random_range(-5.0..5.0));
        let want = torque_by_energy(&d, &s, &acc);
        let got = d.inverse_dynamics(&s, &acc);
        assert!(
            (got - want).norm() < 1e-5 * (1.0 + want.norm()),
            "inverse dynamics {got:?} vs Lagrange {want:?}"
        );
        let c = d.coriolis_matrix(&s);
        let v = d.terms(&s).v;
        assert!((c * s.theta_dot - v).norm() < 1e-11 * (1.0 + v.norm()));
    }
}

#[test]
fn gravity_torque_of_a_point_payload_above_c1_in_closed_form() {
    // A point mass m at 0.3 m above C1 on z1: U = m g (lp + 0.3) cos tx cos ty,
    // so G = -m g r (sin tx cos ty, cos tx sin ty, 0), added to the bare
    // machine's G. 0 to 10 kg.
    let g = Geometry::<f64>::default();
    let bare = model(&DynamicsParams::default());
    let rr = g.lp() + 0.3;
    let mut r = rng(173);
    for kg in 0..=10 {
        let m = kg as f64;
        let d = model(&with_payload(PayloadParams {
            mass: m,
            com: [0.0, 0.0, 0.3],
            inertia: [0.0; 3],
        }));
        for _ in 0..50 {
            let th = random_pose(&mut r, &g, 1.0).to_vector();
            let (sx, cx) = th.x.sin_cos();
            let (sy, cy) = th.y.sin_cos();
            let want =
                bare.gravity_torque(&th) - Vector3::new(sx * cy, cx * sy, 0.0) * (m * 9.81 * rr);
            let got = d.gravity_torque(&th);
            assert!((got - want).norm() < 1e-12 * (1.0 + want.norm()), "{kg} kg");
            let pts = d.gravity_torque_points(&th);
            assert!((pts - want).norm() < 1e-12 * (1.0 + want.norm()));
        }
    }
}

#[test]
fn a_payload_at_c1_is_a_heavier_platform() {
    // Payload of mass m2, inertia I2 centred on C1 == platform m1 + m2,
    // inertia I1 + I2: two different code paths, the same body.
    let base = DynamicsParams::default();
    let load = PayloadParams {
        mass: 2.0,
        com: [0.0; 3],
        inertia: [0.02, 0.03, 0.04],
    };
    let a = model(&with_payload(load));
    let heavier = DynamicsParams {
        platform_mass: base.platform_mass + load.mass,
        platform_inertia: [
            base.platform_inertia[0] + load.inertia[0],
            base.platform_inertia[1] + load.inertia[1],
            base.platform_inertia[2] + load.inertia[2],
        ],
        ..base
    };
    let b = model(&heavier);
    let g = Geometry::default();
    let mut r = rng(174);
    for _ in 0..200 {
        let s = random_state(&mut r, &g);
        let (ta, tb) = (a.terms(&s), b.terms(&s));
        assert!((ta.m - tb.m).norm() < 1e-13, "{} vs {}", ta.m, tb.m);
        assert!((ta.v - tb.v).norm() < 1e-12 * (1.0 + tb.v.norm()));
        assert!((ta.g - tb.g).norm() < 1e-12 * (1.0 + tb.g.norm()));
    }
}

#[test]
fn zero_payload_is_the_bare_machine_bit_for_bit() {
    let d0 = model(&DynamicsParams::default());
    let d1 = model(&with_payload(PayloadParams::NONE));
    let mut r = rng(175);
    let g = Geometry::default();
    for _ in 0..100 {
        let s = random_state(&mut r, &g);
        assert_eq!(d0.terms(&s), d1.terms(&s));
    }
}

#[test]
fn unforced_plant_with_payload_conserves_energy() {
    let d = model(&with_payload(offset_payload()));
    let params = PlantParams {
        force_lag: 0.0,
        sensors: SensorParams::ideal(),
        ..PlantParams::default()
    };
    let s0 = JointState {
        theta: Vector3::new(0.1, 0.05, -0.1),
        theta_dot: Vector3::new(-0.3, 0.2, 0.6),
    };
    let mut plant = Plant::new(d, params, s0.theta).unwrap();
    assert!(plant.set_joint_state(s0));
    let energy = |s: &JointState<f64>| d.kinetic_energy(s) + d.potential_energy(&s.theta);
    let e0 = energy(&s0);
    let scale = d.kinetic_energy(&s0).max(1e-9);
    let mut worst: f64 = 0.0;
    for _ in 0..2000 {
        plant.step(&ForceSetpoints::zero());
        worst = worst.max((energy(&plant.state().joint) - e0).abs() / scale);
    }
    // The platform falls (the payload is top-heavy): the kinetic energy
    // more than doubles, so this is a real test of the exchange T <-> U.
    let (t0, t_end) = (
        d.kinetic_energy(&s0),
        d.kinetic_energy(&plant.state().joint),
    );
    assert!(t_end > 2.0 * t0, "T from {t0} to {t_end}");
    assert!(worst < 1e-7, "relative T + U drift {worst:e}");
}

#[test]
fn bad_payloads_are_refused() {
    let g = Geometry::<f64>::default();
    for bad in [
        PayloadParams {
            mass: -1.0,
            ..offset_payload()
        },
        PayloadParams {
            mass: 0.0,
            ..offset_payload()
        },
        PayloadParams {
            com: [f64::NAN, 0.0, 0.0],
            ..offset_payload()
        },
        PayloadParams {
            inertia: [0.01, 0.01, 0.05],
            ..offset_payload()
        },
    ] {
        assert!(Dynamics::new(g, &with_payload(bad)).is_err(), "{bad:?}");
    }
    assert!(Dynamics::new(g, &with_payload(PayloadParams::light_arm())).is_ok());
}
