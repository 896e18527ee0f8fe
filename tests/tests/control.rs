//! Force distribution, trajectories, drives and sensors against independent
//! truths (brute-force scans, finite differences, the exponential step
//! response), and the golden closed-loop run.

use firmware_sim::{Precision, Setup};
use nalgebra::{Vector3, Vector4};
use rand::Rng;
use shoulder_core::control::{ControlLaw, ControllerParams};
use shoulder_core::distribution::{
    self, distribute, null_vector, DistributionMode, DistributionOptions,
};
use shoulder_core::dynamics::{Dynamics, DynamicsParams};
use shoulder_core::kinematics;
use shoulder_core::trajectory::{self, Trajectory, TrajectoryError, ViaPoint};
use shoulder_core::Geometry;
use shoulder_plant::{ForceSetpoints, Plant, PlantParams, SensorParams};
use shoulder_tests::{random_pose, rng};

fn random_tau(r: &mut impl Rng, scale: f64) -> Vector3<f64> {
    Vector3::new(
        r.random_range(-scale..scale),
        r.random_range(-scale..scale),
        r.random_range(-scale..scale),
    )
}

#[test]
fn min_two_norm_solves_the_statics_and_is_shortest() {
    let g = Geometry::default();
    let mut r = rng(21);
    for _ in 0..200 {
        let j = kinematics::jacobian_theta(&g, &random_pose(&mut r, &g, 1.0));
        let tau = random_tau(&mut r, 5.0);
        let d = distribute(&j, &tau, &DistributionOptions::default());
        assert!(!d.invalid && !d.infeasible);
        let f = d.forces.to_vector();
        assert!((j.transpose() * f - tau).norm() < 1e-9 * (1.0 + tau.norm()));
        // Shortest: no point of the solution line F + lambda n is shorter.
        let n = null_vector(&j);
        assert!((j.transpose() * n).norm() < 1e-12);
        for k in -100..=100 {
            let lambda = k as f64 * 0.01 * f.norm();
            assert!(f.norm() <= (f + n * lambda).norm() + 1e-12);
        }
    }
}

#[test]
fn min_inf_norm_is_optimal_against_a_brute_force_scan() {
    let g = Geometry::default();
    let mut r = rng(22);
    let opts = DistributionOptions {
        mode: DistributionMode::MinInfNorm,
        ..DistributionOptions::default()
    };
    for _ in 0..100 {
        let j = kinematics::jacobian_theta(&g, &random_pose(&mut r, &g, 1.0));
        let tau = random_tau(&mut r, 10.0);
        let d = distribute(&j, &tau, &opts);
        let f = d.forces.to_vector();
        assert!((j.transpose() * f - tau).norm() < 1e-9 * (1.0 + tau.norm()));
        let f0 = distribution::min_two_norm(&j, &tau).unwrap();
        let n = null_vector(&j);
        // Dense scan of lambda around the 2-norm solution.
        let span = 4.0 * f0.amax();
        let mut best = f64::INFINITY;
        for k in -20_000..=20_000 {
            let lambda = span * k as f64 / 20_000.0;
            best = best.min((f0 + n * lambda).amax());
        }
        let ours = f.amax();
        assert!(ours <= best + 1e-9, "inf-norm {ours} vs scan {best}");
        assert!(ours >= best - span / 20_000.0, "scan beat by too much");
        assert!(ours <= f0.amax() + 1e-12);
    }
}

#[test]
fn preload_and_limits() {
    let g = Geometry::default();
    let j = kinematics::jacobian_theta(&g, &kinematics::Pose::new(0.1, -0.2, 0.3));
    let tau = Vector3::new(2.0, -1.0, 0.5);
    let f0 = distribution::min_two_norm(&j, &tau).unwrap();
    let n = null_vector(&j);
    // A preload inside the limits is applied exactly.
    let d = distribute(
        &j,
        &tau,
        &DistributionOptions {
            preload: 100.0,
            ..DistributionOptions::default()
        },
    );
    assert!((d.forces.to_vector() - (f0 + n * 100.0)).norm() < 1e-9);
    assert!(!d.limited);
    // A preload beyond the limits is reduced, the statics still hold.
    let d = distribute(
        &j,
        &tau,
        &DistributionOptions {
            preload: 1e5,
            ..DistributionOptions::default()
        },
    );
    assert!(d.limited && !d.infeasible);
    assert!(d.forces.max_abs() <= 1200.0 + 1e-9);
    assert!((j.transpose() * d.forces.to_vector() - tau).norm() < 1e-6);
    // An infeasible torque: clipped, flagged, within limits, never NaN.
    let mut r = rng(23);
    for _ in 0..200 {
        let tau = random_tau(&mut r, 1e4);
        for mode in [DistributionMode::MinTwoNorm, DistributionMode::MinInfNorm] {
            let d = distribute(
                &j,
                &tau,
                &DistributionOptions {
                    mode,
                    limit: 50.0,
                    preload: 0.0,
                },
            );
            assert!(d.forces.is_finite() && d.forces.max_abs() <= 50.0);
            let exact = (j.transpose() * d.forces.to_vector() - tau).norm() < 1e-6 * tau.norm();
            assert!(
                d.infeasible != exact,
                "flag must say whether tau is produced"
            );
        }
    }
    for bad in [f64::NAN, f64::INFINITY] {
        let d = distribute(
            &j,
            &Vector3::new(bad, 0.0, 0.0),
            &DistributionOptions::default(),
        );
        assert!(d.invalid && d.forces == ForceSetpoints::zero());
    }
    // Rank-deficient Jacobian: zero forces, flagged.
    let d = distribute(
        &nalgebra::Matrix4x3::zeros(),
        &tau,
        &DistributionOptions::default(),
    );
    assert!(d.invalid);
    let _ = Vector4::<f64>::zeros();
}

#[test]
fn trajectory_derivatives_are_consistent() {
    let g = Geometry::default();
    let traj = trajectory::samples::tracking(&g).unwrap();
    let h = 1e-5;
    let mut t = 0.0;
    while t <= traj.end_time() + 0.2 {
        let d = traj.sample(t);
        let (p, m) = (traj.sample(t + h), traj.sample(t - h));
        let vel = (p.theta - m.theta) / (2.0 * h);
        let acc = (p.theta_dot - m.theta_dot) / (2.0 * h);
        assert!((vel - d.theta_dot).amax() < 1e-6, "velocity at t={t}");
        assert!((acc - d.theta_dd).amax() < 1e-4, "acceleration at t={t}");
        assert!(d.theta.amax() <= g.workspace_limit());
        t += 0.0137;
    }
    // Passes through its via points, at rest at both ends.
    for (time, th) in trajectory::samples::TRACKING_VIA_POINTS {
        let d = traj.sample(time);
        assert!((d.theta - Vector3::from(th)).amax() < 1e-12);
    }
    let end = traj.sample(traj.end_time());
    assert!(end.theta_dot.amax() == 0.0 && end.theta_dd.amax() == 0.0);
    // Continuity of the acceleration across an interior via point.
    let a = traj.sample(2.0 - 1e-9).theta_dd;
    let b = traj.sample(2.0 + 1e-9).theta_dd;
    assert!((a - b).amax() < 1e-6);
}

#[test]
fn trajectory_leaving_the_workspace_is_rejected_before_start() {
    let g = Geometry::default();
    let lim = g.workspace_limit();
    // theta_y crosses the limit on the way to the third via point.
    let pts = [
        ViaPoint::new(0.0, 0.0, 0.0, 0.0),
        ViaPoint::new(1.0, 0.1, 0.3, 0.0),
        ViaPoint::new(2.0, 0.2, 0.6, 0.0),
        ViaPoint::new(3.0, 0.0, 0.0, 0.0),
    ];
    match Trajectory::new(&pts, &g) {
        Err(TrajectoryError::LeavesWorkspace { time, axis: 1 }) => {
            // The reported time is where the motion first crosses the limit.
            assert!(time > 1.0 && time < 2.0, "{time}");
            let probe = Trajectory::new(&pts[..2], &g).unwrap();
            assert!(probe.sample(1.0).theta.amax() < lim);
        }
        other => panic!("expected a workspace error, got {other:?}"),
    }
    // NaN and non-increasing times are rejected too.
    let nan = [
        ViaPoint::new(0.0, 0.0, 0.0, 0.0),
        ViaPoint::new(1.0, f64::NAN, 0.0, 0.0),
    ];
    assert_eq!(
        Trajectory::new(&nan, &g).unwrap_err(),
        TrajectoryError::NotFinite(1)
    );
}

#[test]
fn drives_follow_a_first_order_lag_and_saturate() {
    let d = Dynamics::new(Geometry::default(), &DynamicsParams::default()).unwrap();
    let params = PlantParams {
        sensors: SensorParams::ideal(),
        ..PlantParams::default()
    };
    let mut plant = Plant::new(d, params, Vector3::zeros()).unwrap();
    let cmd = ForceSetpoints([10.0, -20.0, 5000.0, 0.0]);
    let steps = (params.force_lag / params.dt).round() as u32;
    plant.advance(&cmd, steps);
    let f = plant.state().forces;
    let k = 1.0 - (-1.0f64).exp();
    assert!((f[0] - 10.0 * k).abs() < 1e-6, "{f:?}");
    assert!((f[1] + 20.0 * k).abs() < 1e-6);
    assert!((f[2] - 1200.0 * k).abs() < 1e-4, "saturated command");
    assert!(plant.flags().command_saturated);
    plant.advance(&ForceSetpoints([f64::NAN, 0.0, 0.0, 0.0]), 1);
    assert!(plant.flags().invalid_command);
    assert!(plant.state().forces.iter().all(|x| x.is_finite()));
}

#[test]
fn sensors_are_quantised_and_noisy_with_a_seed() {
    let d = Dynamics::new(Geometry::default(), &DynamicsParams::default()).unwrap();
    let params = PlantParams::default();
    let mut a: Plant<f64> = Plant::new(d, params, Vector3::new(0.1, 0.0, 0.0)).unwrap();
    let mut b: Plant<f64> = Plant::new(d, params, Vector3::new(0.1, 0.0, 0.0)).unwrap();
    let truth =
        kinematics::inverse_kinematics(&Geometry::default(), &kinematics::Pose::new(0.1, 0.0, 0.0));
    let mut dev2: f64 = 0.0;
    let n = 2000;
    for _ in 0..n {
        let ra = a.read_sensors();
        let rb = b.read_sensors();
        assert_eq!(ra, rb, "same seed, same readings");
        for i in 0..4 {
            let q: f64 = ra.lengths.0[i] / 1e-6;
            assert!(
                (q - q.round()).abs() < 1e-6,
                "LVDT reading on the 1 um grid"
            );
            let fq: f64 = ra.forces[i] / 0.1;
            assert!(
                (fq - fq.round()).abs() < 1e-6,
                "force reading on the 0.1 N grid"
            );
            dev2 += (ra.lengths.0[i] - truth.0[i]).powi(2);
        }
    }
    // 1 um noise plus 1 um quantisation: sigma^2 = 1 + 1/12 um^2.
    let sigma = (dev2 / (4 * n) as f64).sqrt();
    assert!(sigma > 0.9e-6 && sigma < 1.2e-6, "LVDT noise {sigma:e}");
}

fn golden_setup(law: ControlLaw, model_error: f64) -> Setup {
    Setup {
        geometry: Geometry::<f64>::default().params(),
        // The default parameter file's machine: the light arm carried.
        dynamics: shoulder_params::Params::default().dynamics_params(),
        model_error,
        plant: PlantParams::default(),
        controller: ControllerParams {
            law,
            ..ControllerParams::default()
        },
        precision: Precision::F32,
        realtime: false,
        duration: 2.5,
        // Supervised as the binaries run it: the golden run must not trip.
        supervision: Some(Default::default()),
        learned: None,
    }
}

/// Golden closed-loop run: the first 2.5 s of the sample trajectory (the
/// first swing and its turn), f32 controller, default noise, the default
/// light arm. The bounds sit about 2x above the figures measured
/// (docs/control.md, "Golden test": CT 2.95e-5 rad, 37.5 N; +20 % 2.62e-4
/// rad), so a regression of the model, the controller, the FK in the loop
/// or the plant shows; the lower force bound fails if the arm is not
/// carried (the bare platform needs 7 N).
#[test]
fn golden_closed_loop_run() {
    let g = Geometry::default();
    let traj = trajectory::samples::tracking(&g).unwrap();
    let ct = firmware_sim::run(
        &golden_setup(ControlLaw::ComputedTorque, 0.0),
        &traj,
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(ct.cycles, 2500);
    assert!(ct.max_error() < 6e-5, "CT max error {:e}", ct.max_error());
    assert!(
        ct.max_error() > 1e-6,
        "CT error implausibly small: is the noise on?"
    );
    assert_eq!((ct.saturation_count, ct.fk_fallbacks, ct.faults), (0, 0, 0));
    assert!(
        ct.max_force_n < 75.0 && ct.max_force_n > 20.0,
        "{}",
        ct.max_force_n
    );
    let heavy = firmware_sim::run(
        &golden_setup(ControlLaw::ComputedTorque, 0.2),
        &traj,
        &mut |_| {},
    )
    .unwrap();
    assert!(
        heavy.max_error() < 6e-4,
        "CT +20 % max error {:e}",
        heavy.max_error()
    );
    let pd = firmware_sim::run(&golden_setup(ControlLaw::Pd, 0.0), &traj, &mut |_| {}).unwrap();
    assert!(
        pd.max_error() > 10.0 * ct.max_error(),
        "PD {:e} vs CT {:e}",
        pd.max_error(),
        ct.max_error()
    );
}

#[test]
fn controller_output_is_finite_and_within_limits_for_any_input() {
    use shoulder_core::control::Controller;
    use shoulder_core::trajectory::DesiredState;
    use shoulder_core::LegLengths;
    let g = Geometry::<f64>::default();
    let model = Dynamics::new(g, &DynamicsParams::default()).unwrap();
    let params = ControllerParams::<f64> {
        distribution: DistributionOptions {
            limit: 100.0,
            ..DistributionOptions::default()
        },
        ..ControllerParams::default()
    };
    let mut r = rng(24);
    for law in [ControlLaw::ComputedTorque, ControlLaw::Pd] {
        let mut c = Controller::new(model, ControllerParams { law, ..params }).unwrap();
        // First cycle without a usable FK result and no history: fault, zero forces.
        let nan = LegLengths([f64::NAN; 4]);
        let hold = DesiredState::hold(Vector3::zeros());
        let out = c.update(&nan, &[0.0; 4], &hold);
        assert!(out.status.fault && out.setpoints == ForceSetpoints::zero());
        for _ in 0..300 {
            let pose = random_pose(&mut r, &g, 1.0);
            let l = kinematics::inverse_kinematics(&g, &pose);
            // Desired states far away and fast: the torque exceeds the limits.
            let desired = DesiredState {
                theta: random_tau(&mut r, 0.5),
                theta_dot: random_tau(&mut r, 50.0),
                theta_dd: random_tau(&mut r, 5000.0),
            };
            let out = c.update(&l, &[0.0; 4], &desired);
            assert!(out.setpoints.is_finite() && out.setpoints.max_abs() <= 100.0);
            assert!(!out.status.fault);
        }
        // Garbage lengths: the prediction carries on for a while, then fault.
        let mut faulted = false;
        for k in 0..10 {
            let out = c.update(&nan, &[f64::NAN; 4], &hold);
            assert!(out.status.fk_fallback && out.status.force_sensor_fault);
            assert!(out.setpoints.is_finite() && out.setpoints.max_abs() <= 100.0);
            if out.status.fault {
                assert!(k >= 5, "faulted after {k} failures");
                faulted = true;
            }
        }
        assert!(faulted);
        // A NaN desired state is a fault, never a NaN command.
        let bad = DesiredState::hold(Vector3::new(f64::NAN, 0.0, 0.0));
        let l = kinematics::inverse_kinematics(&g, &kinematics::Pose::home());
        c.reset();
        let out = c.update(&l, &[0.0; 4], &bad);
        assert!(out.status.fault && out.setpoints == ForceSetpoints::zero());
    }
}

/// `Controller::update_with(&solver)` is the FK of that solver whatever
/// `ControllerParams::fk` says: against a controller configured for it
/// and driven by `update`, the same outputs bit for bit over 200 cycles of
/// noisy lengths (seed 31), where the two solvers differ (so a swapped
/// dispatch would fail).
#[test]
fn update_with_a_solver_is_update_with_that_fk_configured() {
    use shoulder_core::control::{Controller, FkMethod};
    use shoulder_core::fk;
    use shoulder_core::trajectory::DesiredState;
    use shoulder_core::LegLengths;
    let g = Geometry::<f64>::default();
    let model = Dynamics::new(g, &DynamicsParams::default()).unwrap();
    let with = |fk| ControllerParams::<f64> {
        fk,
        ..ControllerParams::default()
    };
    let mut r = rng(31);
    let mut cf = Controller::new(model, with(FkMethod::ClosedForm)).unwrap();
    let mut ls = Controller::new(model, with(FkMethod::LeastSquares)).unwrap();
    // Configured for the other solver, driven by update_with.
    let mut cf_with = Controller::new(model, with(FkMethod::LeastSquares)).unwrap();
    let mut ls_with = Controller::new(model, with(FkMethod::ClosedForm)).unwrap();
    let mut differ = 0;
    for _ in 0..200 {
        let pose = random_pose(&mut r, &g, 0.5);
        let mut l = kinematics::inverse_kinematics(&g, &pose);
        for x in l.0.iter_mut() {
            *x += r.random_range(-2e-5..2e-5); // inconsistent: the solvers differ
        }
        let d = DesiredState::hold(Vector3::new(0.01, -0.02, 0.03));
        let f = [0.0; 4];
        let a = cf.update(&l, &f, &d);
        let b = cf_with.update_with(&fk::ClosedForm, &l, &f, &d);
        assert_eq!(a.setpoints, b.setpoints);
        assert_eq!(a.estimate.theta, b.estimate.theta);
        let c = ls.update(&l, &f, &d);
        let e = ls_with.update_with(&fk::LeastSquares, &LegLengths(l.0), &f, &d);
        assert_eq!(c.setpoints, e.setpoints);
        assert_eq!(c.estimate.theta, e.estimate.theta);
        differ += (a.estimate.theta != c.estimate.theta) as u32;
    }
    assert!(
        differ > 100,
        "the solvers agreed in {} of 200 cycles",
        200 - differ
    );
}
