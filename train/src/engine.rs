//! A trained model as a forward-kinematics engine at a chosen arithmetic
//! (`shoulder_params::fkm::engine`, re-exported: the control loop of
//! `firmware-sim` uses it without the trainers).

pub use shoulder_params::fkm::engine::*;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::DataConfig;
    use crate::fit::{fit, Learner};
    use crate::model::Network;
    use crate::rbf_train::RbfConfig;
    use shoulder_core::LegLengths;
    use shoulder_params::GeometrySection;

    /// `RbfAny` against two other evaluations of the same file model: the
    /// host's f64 inference (`Model::predict`) and the core's const-generic
    /// `Rbf` in f32.
    #[test]
    fn rbf_any_matches_the_host_and_the_core_rbf() {
        let fitted = fit(
            &GeometrySection::default(),
            &DataConfig {
                samples: 400,
                seed: 4,
                ..DataConfig::default()
            },
            &Learner::Rbf {
                config: RbfConfig {
                    max_centres: 24,
                    candidates: 200,
                    ..RbfConfig::default()
                },
                spreads: vec![0.8],
            },
            &mut |_| {},
        )
        .expect("trains");
        let m = &fitted.model;
        let Network::Rbf { centres, .. } = &m.network else {
            panic!("not an RBF")
        };
        assert_eq!(centres.len(), 24);
        let any64 = rbf_any::<f64>(m).expect("rbf");
        let any32 = LearnedEngine::new(m, Precision::F32).expect("f32");
        let core32 = m.to_core_rbf::<f32, 24>().expect("24 centres");
        for s in &fitted.data.test {
            let (host, status) = m.predict(&s.lengths);
            let a = any64.infer(&LegLengths(s.lengths)).pose.to_array();
            let (b, st32) = any32.eval(&s.lengths);
            let c = core32
                .infer(&LegLengths(s.lengths.map(|v| v as f32)))
                .pose
                .to_array();
            assert_eq!(st32, status);
            for k in 0..3 {
                // f64: the same formula, so rounding only.
                assert!((a[k] - host[k]).abs() < 1e-9, "{} {}", a[k], host[k]);
                // f32: f32 rounding and the fast exp (relative 1e-6).
                assert!((b[k] - host[k]).abs() < 2e-5, "{} {}", b[k], host[k]);
                assert!((b[k] - f64::from(c[k])).abs() < 2e-6, "{} {}", b[k], c[k]);
            }
        }
        assert!(LearnedEngine::new(m, Precision::Fixed).is_err());
    }

    /// The checked engine's status against an independent residual: the
    /// IK of the answer against the lengths of a random pose (seed 21, an
    /// ANFIS of 3 epochs; the default threshold and a tenth of it, so that both
    /// outcomes occur), computed
    /// here; `unvouched` exactly when the RMS exceeds the threshold, a
    /// vouched-for answer within VOUCH_ANGLE of the truth, the angles
    /// those of the unchecked engine.
    #[test]
    fn checked_engine_flags_what_the_residual_check_refuses() {
        use crate::anfis_train::AnfisConfig;
        use shoulder_core::fk::vouch::{VOUCH_ANGLE, VOUCH_RMS};
        use shoulder_core::learned::LearnedStatus;
        use shoulder_core::{kinematics, Geometry, Pose};
        let fitted = fit(
            &GeometrySection::default(),
            &DataConfig {
                samples: 600,
                seed: 21,
                ..DataConfig::default()
            },
            &Learner::Anfis(AnfisConfig {
                epochs: 3,
                ..AnfisConfig::default()
            }),
            &mut |_| {},
        )
        .expect("trains");
        let m = &fitted.model;
        let g = Geometry::<f64>::new(&m.geometry.to_core()).expect("geometry");
        let lim = g.workspace_limit();
        let plain = LearnedEngine::new(m, Precision::F32).expect("f32");
        let mut u = shoulder_core::noise::lcg_uniform(21);
        let (mut ok, mut unvouched) = (0, 0);
        for n in 0..2000 {
            let max_rms = if n % 2 == 0 {
                VOUCH_RMS
            } else {
                0.1 * VOUCH_RMS
            };
            let checked = LearnedEngine::new(m, Precision::F32)
                .expect("f32")
                .checked(m, max_rms)
                .expect("checked");
            let truth = Pose::new(lim * u(), lim * u(), lim * u());
            let l = kinematics::inverse_kinematics(&g, &truth).0;
            let (th, st) = checked.eval(&l);
            let (th0, st0) = plain.eval(&l);
            assert_eq!(th, th0);
            let back = kinematics::inverse_kinematics(&g, &Pose::new(th[0], th[1], th[2])).0;
            let rms = ((0..4).map(|i| (back[i] - l[i]).powi(2)).sum::<f64>() / 4.0).sqrt();
            if st0 != LearnedStatus::Ok {
                assert_eq!(st, st0);
                continue;
            }
            if rms > max_rms {
                assert_eq!(st, LearnedStatus::Unvouched, "rms {rms:e}");
                unvouched += 1;
            } else {
                assert_eq!(st, LearnedStatus::Ok, "rms {rms:e}");
                let t = truth.to_array();
                let e = (0..3).map(|k| (th[k] - t[k]).abs()).fold(0.0, f64::max);
                assert!(e <= VOUCH_ANGLE, "vouched for an error of {e:e}");
                ok += 1;
            }
        }
        assert!(ok > 50 && unvouched > 50, "{ok} {unvouched}");
        assert!(LearnedEngine::new(m, Precision::F64)
            .expect("f64")
            .checked(m, 0.0)
            .is_err());
    }
}
