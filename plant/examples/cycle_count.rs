//! Runs one control cycle (FK + model + control law + force distribution)
//! N times, for instruction counting with `valgrind --tool=callgrind`
//! (see `scripts/count-cycle-instructions.sh`).
//!
//! `cargo run --release -p shoulder-plant --example cycle_count -- ROUTINE N`
//! with ROUTINE one of `ct_closed_form`, `ct_least_squares`, `pd_closed_form`,
//! `plant_step`, `plant_held`, each control cycle with suffix `_f32` for f32.
//! `plant_step` drives the plant open loop with fixed forces (it leaves the
//! workspace within a second); `plant_held` holds it at its start pose with
//! the gravity-holding forces (angles inside the workspace, as in closed
//! loop), and advances 10 steps between sensor reads as `firmware-sim` does
//! (count per step = per call / 10).

use nalgebra::Vector3;
use shoulder_core::control::{ControlLaw, Controller, ControllerParams, FkMethod};
use shoulder_core::dynamics::{Dynamics, DynamicsParams};
use shoulder_core::trajectory::DesiredState;
use shoulder_core::{kinematics, Geometry, Pose, Real};
use shoulder_plant::{ForceSetpoints, Plant, PlantParams};
use std::hint::black_box;

fn cycle<T: Real>(law: ControlLaw, fk: FkMethod, n: u64) -> T {
    let g = Geometry::<T>::default();
    let model = Dynamics::new(g, &DynamicsParams::default()).expect("valid model");
    let params = ControllerParams {
        law,
        fk,
        ..ControllerParams::default()
    };
    let mut ctrl = Controller::new(model, params).expect("valid params");
    let l = [
        kinematics::inverse_kinematics(&g, &Pose::new(T::c(0.20), T::c(-0.10), T::c(0.15))),
        kinematics::inverse_kinematics(&g, &Pose::new(T::c(0.2003), T::c(-0.1002), T::c(0.1504))),
    ];
    let forces = [T::c(3.0); 4];
    let desired = DesiredState {
        theta: Vector3::new(T::c(0.2), T::c(-0.1), T::c(0.15)),
        theta_dot: Vector3::new(T::c(0.3), T::c(0.2), T::c(-0.1)),
        theta_dd: Vector3::new(T::c(1.0), T::c(-0.5), T::c(0.2)),
    };
    let mut acc = T::zero();
    for k in 0..n {
        let out = ctrl.update(black_box(&l[(k & 1) as usize]), &forces, &desired);
        acc += out.setpoints.0[0];
    }
    acc
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(routine), Some(n)) = (args.get(1), args.get(2).and_then(|s| s.parse::<u64>().ok()))
    else {
        eprintln!("usage: cycle_count ROUTINE[_f32] N");
        std::process::exit(2);
    };
    let (base, f32_) = match routine.strip_suffix("_f32") {
        Some(b) => (b, true),
        None => (routine.as_str(), false),
    };
    let (law, fk) = match base {
        "ct_closed_form" => (ControlLaw::ComputedTorque, FkMethod::ClosedForm),
        "ct_least_squares" => (ControlLaw::ComputedTorque, FkMethod::LeastSquares),
        "pd_closed_form" => (ControlLaw::Pd, FkMethod::ClosedForm),
        "plant_step" => {
            let d = Dynamics::<f64>::new(Geometry::default(), &DynamicsParams::default())
                .expect("valid model");
            let mut p = Plant::new(d, PlantParams::default(), Vector3::new(0.2, -0.1, 0.15))
                .expect("valid plant");
            let f = ForceSetpoints([1.0, -2.0, 3.0, 0.5]);
            for _ in 0..n {
                black_box(p.step(&f));
            }
            return;
        }
        "plant_held" => {
            let d = Dynamics::<f64>::new(Geometry::default(), &DynamicsParams::default())
                .expect("valid model");
            let th = Vector3::new(0.2, -0.1, 0.15);
            let mut p = Plant::new(d, PlantParams::default(), th).expect("valid plant");
            let t = d.terms(&shoulder_core::JointState::at_rest(th));
            let hold = shoulder_core::distribution::distribute(
                &t.j_theta,
                &t.g,
                &shoulder_core::distribution::DistributionOptions::default(),
            );
            p.set_forces(&hold.forces);
            for _ in 0..n {
                black_box(p.advance(&hold.forces, 10));
            }
            return;
        }
        _ => {
            eprintln!("unknown routine `{routine}`");
            std::process::exit(2);
        }
    };
    let x = if f32_ {
        cycle::<f32>(law, fk, n) as f64
    } else {
        cycle::<f64>(law, fk, n)
    };
    println!("{}", black_box(x));
}
