//! Kinematics against independent truth: rotation matrices built from
//! elementary rotations, finite differences of the IK, the design card's
//! figures.

#![allow(clippy::needless_range_loop)] // index loops mirror the math

use nalgebra::{Matrix3, Vector3};
use shoulder_core::{kinematics, Geometry, Pose};
use shoulder_tests::{random_pose, rng};

fn rx(a: f64) -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, 0.0, 0.0, a.cos(), -a.sin(), 0.0, a.sin(), a.cos())
}
fn ry(a: f64) -> Matrix3<f64> {
    Matrix3::new(a.cos(), 0.0, a.sin(), 0.0, 1.0, 0.0, -a.sin(), 0.0, a.cos())
}
fn rz(a: f64) -> Matrix3<f64> {
    Matrix3::new(a.cos(), -a.sin(), 0.0, a.sin(), a.cos(), 0.0, 0.0, 0.0, 1.0)
}

/// IK computed from scratch with the design card's formulas.
fn reference_ik(p: &Pose<f64>) -> [f64; 4] {
    let (lb, lp, ld, lk, al) = (0.20, 0.25, 0.05, 0.01, 30f64.to_radians());
    let r = rz(p.theta_z) * ry(p.theta_y) * rx(p.theta_x);
    let p1 = r * Vector3::new(0.0, -ld, lp - lk);
    let p2 = r * Vector3::new(0.0, ld, lp - lk);
    let a = [
        Vector3::new(lb * al.sin(), -lb * al.cos(), 0.0),
        Vector3::new(-lb * al.sin(), -lb * al.cos(), 0.0),
        Vector3::new(-lb * al.sin(), lb * al.cos(), 0.0),
        Vector3::new(lb * al.sin(), lb * al.cos(), 0.0),
    ];
    [
        (p1 - a[0]).norm(),
        (p1 - a[1]).norm(),
        (p2 - a[2]).norm(),
        (p2 - a[3]).norm(),
    ]
}

#[test]
fn ik_matches_reference_and_design_figures() {
    let g = Geometry::<f64>::default();
    let mut rng = rng(1);
    let (mut lmin, mut lmax) = (f64::MAX, 0.0f64);
    for _ in 0..5000 {
        let p = random_pose(&mut rng, &g, 1.0);
        let l = kinematics::inverse_kinematics(&g, &p).0;
        let want = reference_ik(&p);
        for i in 0..4 {
            assert!(
                (l[i] - want[i]).abs() < 1e-14,
                "leg {i}: {} vs {}",
                l[i],
                want[i]
            );
            lmin = lmin.min(l[i]);
            lmax = lmax.max(l[i]);
        }
    }
    // docs/design.md: lengths span about 0.160 m to 0.393 m over the cube.
    assert!(lmin > 0.150 && lmin < 0.175, "lmin {lmin}");
    assert!(lmax > 0.380 && lmax < 0.400, "lmax {lmax}");
}

#[test]
fn rotation_matches_elementary_product_and_angles_invert() {
    let g = Geometry::<f64>::default();
    let mut rng = rng(2);
    for _ in 0..2000 {
        let p = random_pose(&mut rng, &g, 1.0);
        let r = kinematics::rotation(&p);
        let want = rz(p.theta_z) * ry(p.theta_y) * rx(p.theta_x);
        assert!((r - want).norm() < 1e-14);
        assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-14);
        let back = kinematics::angles_from_rotation(&r);
        assert!((back.to_vector() - p.to_vector()).amax() < 1e-14);
    }
}

/// Central finite differences of the IK along the angles: J_theta.
#[test]
fn jacobian_theta_matches_finite_differences() {
    let g = Geometry::<f64>::default();
    let mut rng = rng(3);
    let h = 1e-6;
    for _ in 0..500 {
        let p = random_pose(&mut rng, &g, 1.0);
        let jt = kinematics::jacobian_theta(&g, &p);
        for k in 0..3 {
            let mut plus = p.to_vector();
            let mut minus = p.to_vector();
            plus[k] += h;
            minus[k] -= h;
            let lp = kinematics::inverse_kinematics(&g, &Pose::from_vector(&plus)).0;
            let lm = kinematics::inverse_kinematics(&g, &Pose::from_vector(&minus)).0;
            for i in 0..4 {
                let fd = (lp[i] - lm[i]) / (2.0 * h);
                assert!(
                    (jt[(i, k)] - fd).abs() < 1e-8,
                    "J_theta[{i},{k}] {} vs fd {fd}",
                    jt[(i, k)]
                );
            }
        }
    }
}

/// J maps the angular velocity: rotate by a small rotation about each base
/// axis (R' = exp(eps [e_k]x) R) and difference the leg lengths.
#[test]
fn jacobian_omega_matches_finite_differences() {
    let g = Geometry::<f64>::default();
    let mut rng = rng(4);
    let h = 1e-6;
    let lengths_of = |r: &Matrix3<f64>| -> [f64; 4] {
        let p = kinematics::platform_points(&g, r);
        let a = g.base_points();
        [
            (p[0] - a[0]).norm(),
            (p[1] - a[1]).norm(),
            (p[2] - a[2]).norm(),
            (p[3] - a[3]).norm(),
        ]
    };
    for _ in 0..500 {
        let p = random_pose(&mut rng, &g, 1.0);
        let r = kinematics::rotation(&p);
        let j = kinematics::jacobian(&g, &p);
        for k in 0..3 {
            let mut axis = Vector3::zeros();
            axis[k] = 1.0;
            let rp = nalgebra::Rotation3::from_scaled_axis(axis * h).into_inner() * r;
            let rm = nalgebra::Rotation3::from_scaled_axis(axis * -h).into_inner() * r;
            let (lp, lm) = (lengths_of(&rp), lengths_of(&rm));
            for i in 0..4 {
                let fd = (lp[i] - lm[i]) / (2.0 * h);
                assert!(
                    (j[(i, k)] - fd).abs() < 1e-8,
                    "J[{i},{k}] {} vs fd {fd}",
                    j[(i, k)]
                );
            }
        }
    }
}

/// E(theta): omega = E theta_dot, checked against the rotation's derivative
/// ([omega]x = R_dot R^T) by finite differences.
#[test]
fn euler_rate_matrix_matches_rotation_derivative() {
    let g = Geometry::<f64>::default();
    let mut rng = rng(5);
    let h = 1e-6;
    for _ in 0..500 {
        let p = random_pose(&mut rng, &g, 1.0);
        let e = kinematics::euler_rate_matrix(&p);
        for k in 0..3 {
            let mut plus = p.to_vector();
            let mut minus = p.to_vector();
            plus[k] += h;
            minus[k] -= h;
            let rdot = (kinematics::rotation(&Pose::from_vector(&plus))
                - kinematics::rotation(&Pose::from_vector(&minus)))
                / (2.0 * h);
            let w = rdot * kinematics::rotation(&p).transpose();
            let omega = Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]);
            assert!((omega - e.column(k)).amax() < 1e-8);
        }
    }
}

#[test]
fn condition_number_stays_in_design_range() {
    let g = Geometry::<f64>::default();
    let mut rng = rng(6);
    let lim = g.workspace_limit();
    // Random poses plus the eight corners of the cube, where the extremes are.
    let mut poses: Vec<Pose<f64>> = (0..5000).map(|_| random_pose(&mut rng, &g, 1.0)).collect();
    for c in 0..8 {
        let s = |bit: usize| if c & bit == 0 { -lim } else { lim };
        poses.push(Pose::new(s(1), s(2), s(4)));
    }
    let mut range_j = (f64::MAX, 0.0f64);
    let mut range_jt = (f64::MAX, 0.0f64);
    for p in &poses {
        for (j, range) in [
            (kinematics::jacobian(&g, p), &mut range_j),
            (kinematics::jacobian_theta(&g, p), &mut range_jt),
        ] {
            let c = kinematics::condition_number(&j);
            // Independent: SVD from nalgebra.
            let s = j.svd(false, false).singular_values;
            let want = s.max() / s.min();
            assert!((c - want).abs() < 1e-9 * want, "{c} vs {want}");
            range.0 = range.0.min(c);
            range.1 = range.1.max(c);
        }
    }
    // docs/design.md: "between about 7 and 14" over the workspace; that is the
    // figure of J_theta (angle rates). J (angular velocity) spans 6.8 to 9.7.
    assert!(
        range_jt.0 > 6.0 && range_jt.0 < 7.5,
        "J_theta min {}",
        range_jt.0
    );
    assert!(
        range_jt.1 > 13.0 && range_jt.1 < 14.5,
        "J_theta max {}",
        range_jt.1
    );
    assert!(range_j.0 > 6.0 && range_j.0 < 7.5, "J min {}", range_j.0);
    assert!(range_j.1 > 9.0 && range_j.1 < 10.5, "J max {}", range_j.1);
}

#[test]
fn workspace_check() {
    let g = Geometry::<f64>::default();
    let lim = g.workspace_limit();
    assert!(kinematics::in_workspace(&g, &Pose::new(lim, -lim, 0.0)));
    assert!(!kinematics::in_workspace(
        &g,
        &Pose::new(lim + 1e-9, 0.0, 0.0)
    ));
    assert!(!kinematics::in_workspace(
        &g,
        &Pose::new(0.0, f64::NAN, 0.0)
    ));
    assert!(!kinematics::in_workspace(
        &g,
        &Pose::new(0.0, 0.0, f64::INFINITY)
    ));
}
