//! Sampled trajectories end to end: the sample trajectory written as 100 Hz
//! samples (through `shoulder_params::motion::samples_csv`, parsed back by
//! the one parser) is the same motion as its via points and tracks like
//! them; the checks before the start catch a motion that is too fast at the
//! right time and name the limit.

use firmware_sim::{Precision, Setup};
use nalgebra::Vector3;
use shoulder_core::control::{ControlLaw, ControllerParams};
use shoulder_core::dynamics::DynamicsParams;
use shoulder_core::trajectory::{samples, Reference};
use shoulder_core::Geometry;
use shoulder_params::motion::{check_motion, multisine, parse_motion, samples_csv, Motion};
use shoulder_params::multisine::{MultiSine, MultiSineSpec};
use shoulder_params::Params;
use shoulder_plant::PlantParams;

fn setup() -> Setup {
    Setup {
        geometry: Geometry::<f64>::default().params(),
        dynamics: DynamicsParams::default(),
        model_error: 0.0,
        plant: PlantParams::default(),
        controller: ControllerParams {
            law: ControlLaw::ComputedTorque,
            ..ControllerParams::default()
        },
        precision: Precision::F32,
        realtime: false,
        duration: 2.5,
        supervision: Some(Default::default()),
        learned: None,
    }
}

#[test]
fn the_sample_trajectory_as_samples_is_the_same_motion_and_tracks_alike() {
    let g = Geometry::<f64>::default();
    let via = samples::tracking(&g).unwrap();
    let text = samples_csv(&via, 100.0);
    let sampled = parse_motion(&text, "sample100.csv", &g).unwrap();
    assert!(matches!(sampled, Motion::Samples(_)));
    // The spline through 100 Hz samples of the quintic segments, against
    // the segments themselves, every 1 ms: the angle error of a cubic
    // spline is h^4/384 max|f''''| (de Boor) and the quintics' fourth
    // derivative is at most about 4 rad/s^4 here, so well under 1e-7 rad.
    let (mut e0, mut e1, mut e2) = (0.0f64, 0.0f64, 0.0f64);
    for i in 0..=8000 {
        let t = i as f64 * 1e-3;
        let (a, b) = (via.desired(t), sampled.desired(t));
        e0 = e0.max((a.theta - b.theta).amax());
        e1 = e1.max((a.theta_dot - b.theta_dot).amax());
        e2 = e2.max((a.theta_dd - b.theta_dd).amax());
    }
    assert!(e0 < 1e-7 && e1 < 1e-5 && e2 < 2e-2, "{e0} {e1} {e2}");
    let track = |r: &dyn Reference<f64>| firmware_sim::run(&setup(), r, &mut |_| {}).unwrap();
    let (a, b) = (track(&via), track(&sampled));
    assert!(a.motion_fault.is_none() && b.motion_fault.is_none());
    // The same noise stream and nearly the same reference: the tracking
    // figures agree to a few per cent (the runs part at the first reading
    // that crosses a quantisation step differently).
    for k in 0..3 {
        let (x, y) = (a.max_error_rad[k], b.max_error_rad[k]);
        assert!((x - y).abs() <= 0.1 * x, "axis {k}: {x} vs {y}");
        let (x, y) = (a.rms_error_rad[k], b.rms_error_rad[k]);
        assert!((x - y).abs() <= 0.05 * x, "axis {k}: {x} vs {y}");
    }
}

#[test]
fn the_check_catches_a_too_fast_motion_at_the_right_time() {
    let params = Params::default();
    let g = Geometry::<f64>::default();
    // Seed 11, 3.5 to 4.5 Hz scaled to 30 rad/s^2: beyond the
    // supervision's 20 rad/s^2, within its 2 rad/s.
    let spec = MultiSineSpec {
        max_excursion: 0.45,
        max_rate: 1.9,
        f_min: 3.5,
        f_max: 4.5,
        ..MultiSineSpec::new(11, 8.0, 30.0, [0.0; 3])
    };
    let m = MultiSine::new(spec).unwrap();
    let peak = (0..8000).fold(0.0f64, |p, i| {
        p.max(m.desired(i as f64 * 1e-3).theta_dd.amax())
    });
    assert!((peak - 30.0).abs() < 1e-6, "{peak}");
    // Independent truth: the first instant on the 1 ms grid at which the
    // closed-form motion's acceleration exceeds the limit, and its axis.
    let limit = params.supervision.max_desired_acceleration;
    let (t_true, axis) = (0..=8000)
        .map(|i| i as f64 * 1e-3)
        .find_map(|t| {
            let a = m.desired(t).theta_dd;
            (0..3).find(|&k| a[k].abs() > limit).map(|k| (t, k))
        })
        .unwrap();
    let motion = parse_motion(&samples_csv(&m, 100.0), "fast.csv", &g).unwrap();
    let e = check_motion(&motion, &params, 1000.0).unwrap_err();
    let want = format!("theta_{} acceleration", ["x", "y", "z"][axis]);
    assert!(
        e.contains(&want) && e.contains("over the 20.000 rad/s^2 limit"),
        "{e} ({want})"
    );
    let t: f64 = e["trajectory at t=".len()..]
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!((t - t_true).abs() <= 0.003, "{e}: truth {t_true}");
    // The generator of `host traj gen` keeps inside the envelope: three
    // seeds at 10 rad/s^2 pass, and their peak reaches the request.
    for seed in 1..=3 {
        let m = multisine(&params, 1000.0, seed, 10.0, 10.0, [0.0; 3]).unwrap();
        let s = parse_motion(&samples_csv(&m, 100.0), "gen.csv", &g).unwrap();
        let p = check_motion(&s, &params, 1000.0).unwrap();
        let peak = p.acceleration.iter().fold(0.0f64, |a, b| a.max(*b));
        assert!((9.5..10.1).contains(&peak), "seed {seed}: {peak}");
        assert_eq!(s.desired(10.0).theta, Vector3::zeros());
    }
    // Leg force: the same motion with 3 N drives needs more (peaks of the
    // seeds are 45-71 N with the default light arm, 4-6 N bare, `host traj
    // check`).
    let mut weak = params.clone();
    weak.plant.force_limit = 3.0;
    let m = multisine(&params, 1000.0, 3, 10.0, 10.0, [0.0; 3]).unwrap();
    let s = parse_motion(&samples_csv(&m, 100.0), "gen.csv", &g).unwrap();
    let e = check_motion(&s, &weak, 1000.0).unwrap_err();
    assert!(
        e.contains("force") && e.contains("over the 3 N limit"),
        "{e}"
    );
}
