//! Forward kinematics: round trips through the IK, least-squares optimality
//! on noisy lengths, every status on bad input.

#![allow(clippy::needless_range_loop)] // index loops mirror the math

use nalgebra::{Vector3, Vector4};
use rand_distr::{Distribution, Normal};
use shoulder_core::fk::{self, FkOptions, FkStatus};
use shoulder_core::{kinematics, Geometry, LegLengths, Pose};
use shoulder_tests::{random_pose, rng};

#[test]
fn closed_form_round_trip_f64() {
    let g = Geometry::<f64>::default();
    let opts = FkOptions::default();
    let mut rng = rng(10);
    let mut worst = 0.0f64;
    for _ in 0..20_000 {
        let p = random_pose(&mut rng, &g, 1.0);
        let l = kinematics::inverse_kinematics(&g, &p);
        let s = fk::closed_form(&g, &l, &opts);
        assert_eq!(s.status, FkStatus::Ok, "{p:?}");
        worst = worst.max((s.pose.to_vector() - p.to_vector()).amax());
    }
    assert!(worst < 1e-12, "worst {worst}");
}

#[test]
fn closed_form_round_trip_f32() {
    let g64 = Geometry::<f64>::default();
    let g = Geometry::<f32>::default();
    let opts = FkOptions::<f32>::default();
    let mut rng = rng(11);
    let mut worst = 0.0f64;
    for _ in 0..10_000 {
        let p = random_pose(&mut rng, &g64, 1.0);
        // Lengths from the exact (f64) IK, rounded to f32: what an f32 MCU sees.
        let l64 = kinematics::inverse_kinematics(&g64, &p).0;
        let l = LegLengths(l64.map(|x| x as f32));
        let s = fk::closed_form(&g, &l, &opts);
        assert_eq!(s.status, FkStatus::Ok, "{p:?}");
        let got = s.pose.to_array();
        let want = p.to_array();
        for k in 0..3 {
            worst = worst.max((got[k] as f64 - want[k]).abs());
        }
    }
    assert!(worst < 1e-5, "worst {worst}");
}

#[test]
fn least_squares_round_trip_f64_and_f32() {
    let g = Geometry::<f64>::default();
    let g32 = Geometry::<f32>::default();
    let mut rng = rng(12);
    let (mut worst, mut worst32) = (0.0f64, 0.0f64);
    for _ in 0..10_000 {
        let p = random_pose(&mut rng, &g, 1.0);
        let l = kinematics::inverse_kinematics(&g, &p);
        // Seeded by the home pose, not the closed form: the iteration itself
        // must find the pose.
        let s = fk::least_squares(&g, &l, Some(&Pose::home()), &FkOptions::default());
        assert_eq!(s.status, FkStatus::Ok, "{p:?} {s:?}");
        worst = worst.max((s.pose.to_vector() - p.to_vector()).amax());
        let l32 = LegLengths(l.0.map(|x| x as f32));
        let s32 = fk::least_squares(&g32, &l32, None, &FkOptions::default());
        assert_eq!(s32.status, FkStatus::Ok, "{p:?} {s32:?}");
        let got = s32.pose.to_array();
        for k in 0..3 {
            worst32 = worst32.max((got[k] as f64 - p.to_array()[k]).abs());
        }
    }
    assert!(worst < 1e-12, "worst {worst}");
    assert!(worst32 < 1e-5, "worst f32 {worst32}");
}

/// With noisy lengths the least-squares answer is a stationary point of the
/// sum of squared residuals: the gradient J_theta^T r vanishes and no nearby
/// pose has a smaller cost. It is also closer to the truth than the closed
/// form on average.
#[test]
fn least_squares_is_the_optimum_on_noisy_lengths() {
    let g = Geometry::<f64>::default();
    let opts = FkOptions::default();
    let mut rng = rng(13);
    let noise = Normal::new(0.0, 10e-6).unwrap();
    let (mut err_cf, mut err_ls) = (0.0, 0.0);
    let n = 3000;
    for _ in 0..n {
        let p = random_pose(&mut rng, &g, 0.98);
        let mut l = kinematics::inverse_kinematics(&g, &p);
        for li in &mut l.0 {
            *li += noise.sample(&mut rng);
        }
        let cf = fk::closed_form(&g, &l, &opts);
        let ls = fk::least_squares(&g, &l, None, &opts);
        assert_eq!(ls.status, FkStatus::Ok);
        let cost = |q: &Pose<f64>| -> f64 {
            let m = kinematics::inverse_kinematics(&g, q).0;
            (0..4).map(|i| (m[i] - l.0[i]).powi(2)).sum::<f64>()
        };
        // Gradient by the model Jacobian ...
        let jt = kinematics::jacobian_theta(&g, &ls.pose);
        let r = -Vector4::from(ls.residuals); // model minus measured
        let grad = jt.transpose() * r;
        // The Gauss-Newton step from the answer to the optimum of the
        // linearised problem: the answer is the optimum to within it.
        let jtj = jt.transpose() * jt;
        let newton = jtj.cholesky().expect("J_theta has full rank").solve(&grad);
        assert!(newton.amax() < 1e-9, "distance to the optimum {newton:?}");
        // ... and by finite differences of the cost (independent of J).
        let h = 1e-7;
        let mut fd = Vector3::zeros();
        for k in 0..3 {
            let mut a = ls.pose.to_vector();
            let mut b = ls.pose.to_vector();
            a[k] += h;
            b[k] -= h;
            fd[k] = (cost(&Pose::from_vector(&a)) - cost(&Pose::from_vector(&b))) / (2.0 * h);
        }
        let fd_step = jtj.cholesky().expect("full rank").solve(&(fd * 0.5));
        assert!(
            fd_step.amax() < 1e-8,
            "fd distance to the optimum {fd_step:?}"
        );
        assert!(cost(&ls.pose) <= cost(&cf.pose) + 1e-20);
        err_cf += (cf.pose.to_vector() - p.to_vector()).norm();
        err_ls += (ls.pose.to_vector() - p.to_vector()).norm();
    }
    assert!(
        err_ls < err_cf,
        "least squares {err_ls} vs closed form {err_cf}"
    );
    eprintln!(
        "mean error: closed form {:.3e}, least squares {:.3e}",
        err_cf / n as f64,
        err_ls / n as f64
    );
}

#[test]
fn invalid_inputs_get_invalid_input_and_a_finite_pose() {
    let g = Geometry::<f64>::default();
    let opts = FkOptions::default();
    let bad: [[f64; 4]; 7] = [
        [f64::NAN, 0.28, 0.28, 0.28],
        [0.28, f64::INFINITY, 0.28, 0.28],
        [0.28, 0.28, f64::NEG_INFINITY, 0.28],
        [0.28, 0.28, 0.28, -0.28],
        [0.0, 0.28, 0.28, 0.28],
        [0.28, 0.28, 0.28, 1e300],
        [0.28, 5.0, 0.28, 0.28],
    ];
    for l in bad {
        let l = LegLengths(l);
        for s in [
            fk::closed_form(&g, &l, &opts),
            fk::least_squares(&g, &l, None, &opts),
            fk::least_squares(&g, &l, Some(&Pose::new(f64::NAN, 0.0, 0.0)), &opts),
        ] {
            assert_eq!(s.status, FkStatus::InvalidInput, "{l:?}");
            assert!(s.pose.is_finite());
        }
    }
}

#[test]
fn inconsistent_lengths_are_flagged() {
    let g = Geometry::<f64>::default();
    let opts = FkOptions::default();
    let p = Pose::new(0.1, 0.2, -0.1);
    let mut l = kinematics::inverse_kinematics(&g, &p);
    l.0[2] += 0.01; // one LVDT off by 10 mm
    for s in [
        fk::closed_form(&g, &l, &opts),
        fk::least_squares(&g, &l, None, &opts),
    ] {
        assert_eq!(s.status, FkStatus::Inconsistent, "{s:?}");
        assert!(s.pose.is_finite());
        assert!(s.rms_residual() > opts.max_residual);
    }
    // Lengths no pose can have (all legs at their shortest at once, beyond
    // what the geometry allows): the closed form's heights are imaginary.
    let l = LegLengths([0.10, 0.10, 0.10, 0.10]);
    let s = fk::closed_form(&g, &l, &opts);
    assert_eq!(s.status, FkStatus::Inconsistent);
    assert!(s.pose.is_finite());
}

#[test]
fn outside_workspace_is_flagged() {
    let g = Geometry::<f64>::default();
    let opts = FkOptions::default();
    let p = Pose::new(0.6, 0.0, 0.0); // 34 degrees
    let l = kinematics::inverse_kinematics(&g, &p);
    for s in [
        fk::closed_form(&g, &l, &opts),
        fk::least_squares(&g, &l, None, &opts),
    ] {
        assert_eq!(s.status, FkStatus::OutsideWorkspace);
        assert!((s.pose.theta_x - 0.6).abs() < 1e-12);
    }
}

#[test]
fn near_singular_is_flagged() {
    let g = Geometry::<f64>::default();
    // Condition numbers in the workspace are 7..14: a threshold of 7.5 makes
    // part of it "near-singular", and the flag must follow the true condition
    // number computed by SVD.
    let opts = FkOptions {
        max_condition: 9.0,
        ..FkOptions::default()
    };
    let mut rng = rng(14);
    let (mut flagged, mut clean) = (0, 0);
    for _ in 0..500 {
        let p = random_pose(&mut rng, &g, 1.0);
        let l = kinematics::inverse_kinematics(&g, &p);
        let s = fk::closed_form(&g, &l, &opts);
        let sv = kinematics::jacobian(&g, &p)
            .svd(false, false)
            .singular_values;
        let cond = sv.max() / sv.min();
        if cond > 9.0 {
            assert_eq!(s.status, FkStatus::NearSingular);
            flagged += 1;
        } else {
            assert_eq!(s.status, FkStatus::Ok);
            clean += 1;
        }
    }
    assert!(flagged > 0 && clean > 0);
}

#[test]
fn not_converged_is_flagged() {
    let g = Geometry::<f64>::default();
    let opts = FkOptions {
        max_iterations: 1,
        ..FkOptions::default()
    };
    let p = Pose::new(0.4, -0.4, 0.4);
    let l = kinematics::inverse_kinematics(&g, &p);
    let s = fk::least_squares(&g, &l, Some(&Pose::new(-0.4, 0.4, -0.4)), &opts);
    assert_eq!(s.status, FkStatus::NotConverged);
    assert!(s.pose.is_finite());
}

/// The design card: with 1 um noise the best FK error is about 2e-5 rad
/// (median) and 1e-4 rad (worst).
#[test]
fn one_micron_noise_gives_the_design_error_level() {
    let g = Geometry::<f64>::default();
    let opts = FkOptions::default();
    let mut rng = rng(15);
    let noise = Normal::new(0.0, 1e-6).unwrap();
    let mut errs = Vec::new();
    for _ in 0..5000 {
        let p = random_pose(&mut rng, &g, 0.98);
        let mut l = kinematics::inverse_kinematics(&g, &p);
        for li in &mut l.0 {
            *li += noise.sample(&mut rng);
        }
        let s = fk::least_squares(&g, &l, None, &opts);
        errs.push((s.pose.to_vector() - p.to_vector()).amax());
    }
    errs.sort_by(|a, b| a.total_cmp(b));
    let median = errs[errs.len() / 2];
    let worst = errs[errs.len() - 1];
    assert!(median > 5e-6 && median < 5e-5, "median {median}");
    assert!(worst < 3e-4, "worst {worst}");
}

/// Refinement of a coarse estimate (as a learned FK gives, 1e-2 rad off):
/// Gauss-Newton converges quadratically on consistent lengths,
/// `e_{k+1} <= C e_k^2` (worst over the poses: C about 6, then 20).
#[test]
fn refine_improves_a_coarse_estimate_step_by_step() {
    let g = Geometry::<f64>::default();
    let opts = FkOptions::default();
    let mut rng = rng(16);
    let (mut e0, mut e1, mut e2) = (0.0f64, 0.0f64, 0.0f64);
    for _ in 0..500 {
        let p = random_pose(&mut rng, &g, 0.95);
        let l = kinematics::inverse_kinematics(&g, &p);
        let coarse = Pose::new(p.theta_x + 0.01, p.theta_y - 0.008, p.theta_z + 0.012);
        let r1 = fk::refine(&g, &l, &coarse, 1, &opts);
        let r2 = fk::refine(&g, &l, &coarse, 2, &opts);
        assert_eq!(r1.iterations, 1);
        assert_eq!(r2.status, FkStatus::Ok);
        e0 = e0.max((coarse.to_vector() - p.to_vector()).amax());
        e1 = e1.max((r1.pose.to_vector() - p.to_vector()).amax());
        e2 = e2.max((r2.pose.to_vector() - p.to_vector()).amax());
    }
    assert!(e1 < 10.0 * e0 * e0, "one step: {e1:e} from {e0:e}");
    assert!(e2 < 30.0 * e1 * e1, "two steps: {e2:e} from {e1:e}");
    assert!(e2 < 3e-5, "two steps: {e2:e}");
}
