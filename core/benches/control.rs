//! One control cycle (FK + model + control law + force distribution) and the
//! dynamics terms (the plant step: `-p shoulder-plant --bench plant`).
//! `cargo bench -p shoulder-core --bench control`.

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector3;
use shoulder_core::control::{ControlLaw, Controller, ControllerParams, FkMethod};
use shoulder_core::dynamics::{Dynamics, DynamicsParams, JointState};
use shoulder_core::kinematics;
use shoulder_core::trajectory::DesiredState;
use shoulder_core::{Geometry, LegLengths, Pose, Real};
use std::hint::black_box;

/// Two nearby poses the controller alternates between, so its state (rate
/// estimate) stays realistic.
fn inputs<T: Real>() -> [LegLengths<T>; 2] {
    let g = Geometry::<T>::default();
    [
        kinematics::inverse_kinematics(&g, &Pose::new(T::c(0.20), T::c(-0.10), T::c(0.15))),
        kinematics::inverse_kinematics(&g, &Pose::new(T::c(0.2003), T::c(-0.1002), T::c(0.1504))),
    ]
}

fn cycle<T: Real>(c: &mut Criterion, name: &str, law: ControlLaw, fk: FkMethod) {
    let g = Geometry::<T>::default();
    let model = Dynamics::new(g, &DynamicsParams::default()).unwrap();
    let params = ControllerParams {
        law,
        fk,
        ..ControllerParams::default()
    };
    let mut ctrl = Controller::new(model, params).unwrap();
    let lengths = inputs::<T>();
    let forces = [T::c(3.0); 4];
    let desired = DesiredState {
        theta: Vector3::new(T::c(0.2), T::c(-0.1), T::c(0.15)),
        theta_dot: Vector3::new(T::c(0.3), T::c(0.2), T::c(-0.1)),
        theta_dd: Vector3::new(T::c(1.0), T::c(-0.5), T::c(0.2)),
    };
    let mut k = 0usize;
    c.bench_function(name, |b| {
        b.iter(|| {
            k ^= 1;
            black_box(ctrl.update(
                black_box(&lengths[k]),
                black_box(&forces),
                black_box(&desired),
            ))
        })
    });
}

fn benches(c: &mut Criterion) {
    cycle::<f32>(
        c,
        "cycle_ct_closed_form_f32",
        ControlLaw::ComputedTorque,
        FkMethod::ClosedForm,
    );
    cycle::<f32>(
        c,
        "cycle_ct_least_squares_f32",
        ControlLaw::ComputedTorque,
        FkMethod::LeastSquares,
    );
    cycle::<f32>(
        c,
        "cycle_pd_closed_form_f32",
        ControlLaw::Pd,
        FkMethod::ClosedForm,
    );
    cycle::<f64>(
        c,
        "cycle_ct_closed_form_f64",
        ControlLaw::ComputedTorque,
        FkMethod::ClosedForm,
    );
    let d = Dynamics::<f64>::new(Geometry::default(), &DynamicsParams::default()).unwrap();
    let s = JointState {
        theta: Vector3::new(0.2, -0.1, 0.15),
        theta_dot: Vector3::new(0.3, 0.2, -0.1),
    };
    c.bench_function("dynamics_terms_f64", |b| {
        b.iter(|| black_box(d.terms(black_box(&s))))
    });
}

criterion_group!(control, benches);
criterion_main!(control);
