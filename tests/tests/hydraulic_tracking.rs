//! Closed-loop tracking on the hydraulic plant with the light arm (issue
//! 17): computed torque, f32 at 1 kHz, on seeded random multi-sine
//! trajectories (peak acceleration 10 rad/s^2) the project's figures were
//! not tuned on (seeds 11 and 14, 4 s; docs/control.md). The truth
//! is the simulated machine's own pose; the bound is what the drive's
//! friction and flow compensation make of today's controller (measured
//! figures in docs/control.md, "Drive"), with a margin, so that the
//! uncompensated drive (4.5e-2 rad on the sample trajectory) fails it.

use firmware_sim::{Precision, Setup};
use shoulder_core::control::{ControlLaw, ControllerParams};
use shoulder_core::dynamics::PayloadParams;
use shoulder_params::motion::multisine;
use shoulder_params::Params;
use shoulder_plant::PlantModel;

fn params() -> Params {
    let mut p = Params::default();
    p.plant.model = shoulder_params::hydraulic::PlantModelSetting::Hydraulic;
    let arm = PayloadParams::light_arm();
    p.payload.mass = arm.mass;
    p.payload.com = arm.com;
    p.payload.inertia = arm.inertia;
    p
}

#[test]
fn computed_torque_tracks_random_multisines_on_the_hydraulic_plant_with_the_arm() {
    let params = params();
    let plant = params.plant_params();
    assert_eq!(plant.model, PlantModel::Hydraulic);
    // Seed 23 (10 s) takes the legs to 0.185 m/s: the 15 l/min valve ran
    // out of flow and the run stopped at 6.5 s (docs/control.md, "Drive:
    // the modes of the loop"); the 38 l/min valve completes it.
    for (seed, duration) in [(11, 4.0), (14, 4.0), (23, 10.0)] {
        let m = multisine(&params, 1000.0, seed, duration, 10.0, [0.0; 3]).unwrap();
        let setup = Setup {
            geometry: params.geometry.to_core(),
            dynamics: params.dynamics_params(),
            model_error: 0.0,
            plant,
            controller: ControllerParams {
                law: ControlLaw::ComputedTorque,
                ..params.controller_params::<f64>()
            },
            precision: Precision::F32,
            realtime: false,
            duration: duration + 0.5,
            supervision: Some(params.supervision.to_core()),
            learned: None,
        };
        let s = firmware_sim::run(&setup, &m, &mut |_| {}).unwrap();
        assert!(
            s.motion_fault.is_none(),
            "seed {seed}: {:?}",
            s.motion_fault
        );
        assert_eq!(s.saturation_count, 0, "seed {seed}");
        let worst = s.max_error_rad.iter().fold(0.0f64, |a, &b| a.max(b));
        assert!(worst < BOUND, "seed {seed}: max error {worst:.3e} rad");
    }
}

/// The bound (rad): docs/control.md, "Drive".
const BOUND: f64 = 4e-2;
