//! Motion supervision (issue 14) in the closed loop of `firmware-sim run`:
//! the reproductions of the issue now stop inside the workspace plus the
//! documented margin with the fault named, the same runs unsupervised do
//! not (so the checks can fail), and slow random trajectories inside the
//! workspace never trip.

use firmware_sim::{Precision, Sample, Setup, Summary};
use shoulder_core::noise::lcg_uniform;
use shoulder_core::trajectory::{samples, Trajectory, ViaPoint};
use shoulder_core::Geometry;
use shoulder_params::Params;

/// The workspace limit plus `[supervision] stop_margin` at the defaults:
/// pi/6 + 0.05 rad (docs/reliability.md).
const STOP_LIMIT: f64 = std::f64::consts::FRAC_PI_6 + 0.05;

fn setup(params: &Params, duration: f64, supervised: bool) -> Setup {
    Setup {
        geometry: params.geometry.to_core(),
        dynamics: params.dynamics_params(),
        model_error: params.control.model_error,
        plant: params.plant_params(),
        controller: params.controller_params::<f64>(),
        precision: Precision::F32,
        realtime: false,
        duration,
        supervision: supervised.then(|| params.supervision.to_core()),
        learned: None,
    }
}

fn run(setup: &Setup, trajectory: &Trajectory<f64>) -> (Summary, Vec<Sample>) {
    let mut samples = Vec::new();
    let s = firmware_sim::run(setup, trajectory, &mut |x| samples.push(*x)).unwrap();
    (s, samples)
}

/// The controller the issue-14 reproductions were recorded with: gains
/// 2500 /s^2, 100 /s and no delay compensation (issue 17 added it, and with
/// it the feed-forward alone tracks the sample trajectory to 1.3e-3 rad and
/// the too-fast motion overshoots only to 0.528 rad: the unsupervised runs
/// below would no longer show what the supervision prevents).
fn issue14_controller() -> Params {
    let mut p = Params::default();
    p.control.kp = [2500.0; 3];
    p.control.kv = [100.0; 3];
    p.control.feedforward_lead = 0.0;
    p.control.rate_lag_compensation = false;
    p
}

fn gains_zero() -> Params {
    let mut p = issue14_controller();
    p.control.kp = [0.0; 3];
    p.control.kv = [0.0; 3];
    p
}

#[test]
fn gains_zero_stops_on_the_tracking_error_inside_the_margin() {
    let p = gains_zero();
    let g = Geometry::<f64>::default();
    let traj = samples::tracking(&g).unwrap();
    // Unsupervised (main before issue 14): the open loop leaves the workspace.
    let (free, _) = run(&setup(&p, 8.5, false), &traj);
    assert!(
        free.left_workspace && free.max_angle_rad > STOP_LIMIT,
        "{free:?}"
    );
    let (s, samples) = run(&setup(&p, 8.5, true), &traj);
    assert_eq!(s.motion_fault_kind, Some("motion-tracking-error"), "{s:?}");
    assert!(s.max_angle_rad <= STOP_LIMIT, "{}", s.max_angle_rad);
    // Stopped: the last 0.1 s of the hold moves less than 0.01 rad.
    let tail = &samples[samples.len() - 100..];
    for k in 0..3 {
        let (a, b) = (tail[0].actual[k], tail[99].actual[k]);
        assert!((a - b).abs() < 0.01, "axis {k}: {a} -> {b}");
    }
}

#[test]
fn a_trajectory_too_fast_to_follow_is_stopped_before_it_is_followed() {
    let g = Geometry::<f64>::default();
    let traj = Trajectory::new(
        &[
            ViaPoint::new(0.0, 0.0, 0.0, 0.0),
            ViaPoint::new(0.04, 0.4, -0.4, 0.4),
            ViaPoint::new(0.08, -0.4, 0.4, -0.4),
            ViaPoint::new(0.12, 0.0, 0.0, 0.0),
        ],
        &g,
    )
    .unwrap();
    let p = issue14_controller();
    let (free, _) = run(&setup(&p, 0.62, false), &traj);
    assert!(free.max_angle_rad > STOP_LIMIT, "{}", free.max_angle_rad);
    // Supervised, with that controller and with today's defaults: the check
    // is on the desired motion, before the controller follows it.
    for p in [p, Params::default()] {
        let (s, _) = run(&setup(&p, 0.62, true), &traj);
        assert_eq!(s.motion_fault_kind, Some("motion-desired-acceleration"));
        assert!(s.motion_fault_cycle.unwrap() <= 2);
        assert!(s.max_angle_rad <= STOP_LIMIT, "{}", s.max_angle_rad);
    }
}

/// Random slow trajectories inside the workspace (seed 14): three via
/// points within +-0.45 rad, 1.5 s apart (peak rates below 1 rad/s,
/// accelerations below 3 rad/s^2: inside the limits), never trip.
#[test]
fn slow_random_trajectories_inside_the_workspace_never_trip() {
    let g = Geometry::<f64>::default();
    let p = Params::default();
    let mut u = lcg_uniform(14);
    for case in 0..6 {
        let mut pts = vec![ViaPoint::new(0.0, 0.0, 0.0, 0.0)];
        for k in 1..=3 {
            pts.push(ViaPoint::new(
                1.5 * k as f64,
                0.45 * u(),
                0.45 * u(),
                0.45 * u(),
            ));
        }
        let traj = Trajectory::new(&pts, &g).unwrap();
        let (s, _) = run(&setup(&p, 4.5, true), &traj);
        assert_eq!(s.motion_fault, None, "case {case}: {pts:?}");
        assert_eq!(s.cycles, 4500, "case {case}");
    }
}
