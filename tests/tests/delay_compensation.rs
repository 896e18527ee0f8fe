//! Issue 17's accuracy goal with the delay compensation (docs/control.md,
//! "Delay compensation"): computed torque, f32 at 1 kHz, lockstep, the
//! force-source plant with its 3 ms drive lag, default sensor noise,
//! supervised, the light arm as payload, on random multi-sine trajectories
//! at 10 rad/s^2 whose seeds (21, 22) no other test and no figure of the
//! design used (the gains were designed from the loop model; the figures in
//! the docs are seeds 11-15): max error <= 5e-4 rad nominal (here 3e-4, the
//! margin aimed at) and <= 1.5e-3 rad with +-20 % model error, no
//! saturation, no motion fault. The same run without the compensation is
//! more than 5x worse (measured 10x), so the test sees it go.
//!
//! The payload sweep (issue 17: "0-10 kg at 0.3 m tested"): the bare
//! platform and 10 kg at 0.3 m above C1 (the light arm's shape scaled to
//! the mass: the same radii of gyration), seeds 23 and 24 (used nowhere
//! else), nominal and +-20 %, against the goals themselves (<= 5e-4
//! and <= 1.5e-3 rad, no saturation). The table of docs/control.md
//! ("Payload sweep") has 2.5 and 5 kg and seeds 31-33 beside it.

use firmware_sim::{Precision, Setup};
use shoulder_core::control::{ControlLaw, ControllerParams};
use shoulder_core::dynamics::{DynamicsParams, PayloadParams};
use shoulder_core::Geometry;
use shoulder_params::motion::{multisine, parse_motion, samples_csv};
use shoulder_params::Params;
use shoulder_plant::PlantParams;

fn setup(payload: PayloadParams, model_error: f64, compensated: bool) -> Setup {
    let c = ControllerParams::default();
    Setup {
        geometry: Geometry::<f64>::default().params(),
        dynamics: DynamicsParams {
            payload,
            ..DynamicsParams::default()
        },
        model_error,
        plant: PlantParams::default(),
        controller: ControllerParams {
            law: ControlLaw::ComputedTorque,
            feedforward_lead: if compensated { c.feedforward_lead } else { 0.0 },
            rate_lag_compensation: compensated,
            ..c
        },
        precision: Precision::F32,
        realtime: false,
        duration: 10.5,
        supervision: Some(Default::default()),
        learned: None,
    }
}

/// The worst angle's max error of a run, after checking it ran clean.
fn run(seed: u64, model_error: f64, compensated: bool) -> f64 {
    run_with(PayloadParams::light_arm(), seed, model_error, compensated)
}

/// [`run`] with `payload` on the platform (the trajectory kept inside the
/// envelope of the machine carrying it).
fn run_with(payload: PayloadParams, seed: u64, model_error: f64, compensated: bool) -> f64 {
    let params = Params {
        payload: shoulder_params::PayloadSection::from_core(&payload),
        ..Params::default()
    };
    let m = multisine(&params, 1000.0, seed, 10.0, 10.0, [0.0; 3]).unwrap();
    let g = Geometry::<f64>::default();
    let motion = parse_motion(&samples_csv(&m, 100.0), "gen.csv", &g).unwrap();
    let s = firmware_sim::run(
        &setup(payload, model_error, compensated),
        &motion,
        &mut |_| {},
    )
    .unwrap();
    let what = format!("{} kg, seed {seed}, u {model_error}", payload.mass);
    assert_eq!(s.motion_fault, None, "{what}");
    assert_eq!(s.saturation_count, 0, "{what}");
    assert_eq!(s.faults, 0, "{what}");
    // The payload is carried: its weight at 0.55 m from C needs legs forces
    // well above the bare platform's (3-5 N on these motions).
    if payload.mass > 0.0 {
        assert!(s.max_force_n > 20.0, "{what}: {}", s.max_force_n);
    }
    s.max_error()
}

/// `mass` at 0.3 m above C1 with the light arm's radii of gyration.
fn payload_at_0_3_m(mass: f64) -> PayloadParams {
    if mass == 0.0 {
        return PayloadParams::NONE;
    }
    let arm = PayloadParams::light_arm();
    PayloadParams {
        com: [0.0, 0.0, 0.3],
        ..arm.scaled(mass / arm.mass)
    }
}

#[test]
fn computed_torque_with_the_arm_meets_the_goals_on_unseen_multisines() {
    for seed in [21, 22] {
        let nominal = run(seed, 0.0, true);
        println!("seed {seed}: nominal {nominal:e}");
        assert!(
            nominal <= 3e-4 && nominal > 1e-6,
            "seed {seed}: {nominal:e}"
        );
        for u in [0.2, -0.2] {
            let e = run(seed, u, true);
            println!("seed {seed}: model error {u}: {e:e}");
            assert!(e <= 1.5e-3, "seed {seed} u {u}: {e:e}");
        }
    }
    // Without the compensation the same loop lags: 5x worse at least.
    let plain = run(21, 0.0, false);
    let with = run(21, 0.0, true);
    println!("seed 21 uncompensated: {plain:e}");
    assert!(plain > 5.0 * with, "{plain:e} vs {with:e}");
}

#[test]
fn computed_torque_meets_the_goals_from_no_payload_to_10_kg_at_0_3_m() {
    for mass in [0.0, 10.0] {
        let payload = payload_at_0_3_m(mass);
        for seed in [23, 24] {
            let nominal = run_with(payload, seed, 0.0, true);
            println!("{mass} kg, seed {seed}: nominal {nominal:e}");
            assert!(
                nominal <= 5e-4 && nominal > 1e-6,
                "{mass} kg, seed {seed}: {nominal:e}"
            );
            for u in [0.2, -0.2] {
                let e = run_with(payload, seed, u, true);
                println!("{mass} kg, seed {seed}: model error {u}: {e:e}");
                assert!(e <= 1.5e-3, "{mass} kg, seed {seed}, u {u}: {e:e}");
            }
        }
    }
}
