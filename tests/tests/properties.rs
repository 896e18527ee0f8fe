//! Property tests of the kinematics invariants (proptest).

#![allow(clippy::needless_range_loop)] // index loops mirror the math

use proptest::prelude::*;
use shoulder_core::fk::{self, FkOptions, FkStatus};
use shoulder_core::geometry::GeometryParams;
use shoulder_core::{kinematics, Geometry, LegLengths, Pose};

/// Any f64 at all, NaN and infinities included, with extra weight near the
/// physical range.
fn any_length() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => 0.1f64..0.45,
        1 => any::<f64>(),
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(-0.3),
        1 => Just(0.0),
    ]
}

fn angle() -> impl Strategy<Value = f64> {
    -core::f64::consts::FRAC_PI_6..=core::f64::consts::FRAC_PI_6
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    /// For any input: no panic, a finite pose, and "ok" means ok.
    #[test]
    fn fk_total_and_honest(l in prop::array::uniform4(any_length()), seed in prop::option::of((angle(), angle(), angle()))) {
        let g = Geometry::<f64>::default();
        let opts = FkOptions::default();
        let seed = seed.map(|(a, b, c)| Pose::new(a, b, c));
        let lengths = LegLengths(l);
        for s in [fk::closed_form(&g, &lengths, &opts), fk::least_squares(&g, &lengths, seed.as_ref(), &opts)] {
            prop_assert!(s.pose.is_finite());
            prop_assert!(s.residuals.iter().all(|r| r.is_finite()));
            if s.status == FkStatus::Ok {
                prop_assert!(kinematics::in_workspace(&g, &s.pose));
                prop_assert!(s.rms_residual() <= opts.max_residual);
                // Independent check: the IK of the answer reproduces the
                // lengths to within the tolerance.
                let back = kinematics::inverse_kinematics(&g, &s.pose).0;
                for i in 0..4 {
                    prop_assert!((back[i] - l[i]).abs() <= 2.0 * opts.max_residual);
                }
            }
        }
    }

    /// f32 is total too.
    #[test]
    fn fk_total_f32(l in prop::array::uniform4(any::<f32>())) {
        let g = Geometry::<f32>::default();
        let opts = FkOptions::default();
        let lengths = LegLengths(l);
        for s in [fk::closed_form(&g, &lengths, &opts), fk::least_squares(&g, &lengths, None, &opts)] {
            prop_assert!(s.pose.is_finite());
        }
    }

    /// Round trip on other (valid) geometries: the code is not tuned to the
    /// default parameters.
    #[test]
    fn round_trip_on_random_geometry(
        lb in 0.1f64..0.3, lp in 0.15f64..0.35, ld in 0.02f64..0.08, lk in 0.0f64..0.02,
        alpha in 0.3f64..1.2, tx in angle(), ty in angle(), tz in angle(),
    ) {
        let params = GeometryParams { lb, lp, ld, lk, alpha, ..GeometryParams::default() };
        let g = Geometry::<f64>::new(&params).unwrap();
        let p = Pose::new(tx, ty, tz);
        let l = kinematics::inverse_kinematics(&g, &p);
        let opts = FkOptions { max_condition: 1e6, ..FkOptions::default() };
        let s = fk::closed_form(&g, &l, &opts);
        prop_assert_eq!(s.status, FkStatus::Ok);
        prop_assert!((s.pose.to_vector() - p.to_vector()).amax() < 1e-9);
    }

    /// Leg rates: l(theta + dt * theta_dot) - l(theta) ~ dt * J_theta theta_dot.
    #[test]
    fn jacobian_predicts_motion(tx in angle(), ty in angle(), tz in angle(),
                                wx in -1.0f64..1.0, wy in -1.0f64..1.0, wz in -1.0f64..1.0) {
        let g = Geometry::<f64>::default();
        let p = Pose::new(tx, ty, tz);
        let rate = nalgebra::Vector3::new(wx, wy, wz);
        let dt = 1e-7;
        let l0 = kinematics::inverse_kinematics(&g, &p).0;
        let l1 = kinematics::inverse_kinematics(&g, &Pose::from_vector(&(p.to_vector() + rate * dt))).0;
        let pred = kinematics::jacobian_theta(&g, &p) * rate;
        for i in 0..4 {
            prop_assert!(((l1[i] - l0[i]) / dt - pred[i]).abs() < 1e-6);
        }
    }
}
