//! Learned FK II: PNN and ANFIS through the host (training, model files),
//! the core's f32 inference against the host's f64, and the integer path
//! against the f32 path of the same model, both against the true angles.

#![allow(clippy::needless_range_loop)] // index loops mirror the math

use shoulder_core::learned::fixed::{self, FixedLearnedFk, FixedNetwork};
use shoulder_core::learned::fixed_anfis;
use shoulder_core::learned::pnn::eval_nodes;
use shoulder_core::learned::{LearnedFk, LearnedStatus, Network};
use shoulder_core::LegLengths;
use shoulder_host::learned::anfis_train::AnfisConfig;
use shoulder_host::learned::data::{DataConfig, Sample};
use shoulder_host::learned::file;
use shoulder_host::learned::fit::{self, Fitted, Learner};
use shoulder_host::learned::mlp_train::MlpConfig;
use shoulder_host::learned::model::Network as ModelNetwork;
use shoulder_host::learned::pnn_train::{PdSchedule, PnnConfig};
use shoulder_host::params::GeometrySection;

fn fit_with(learner: Learner, samples: usize, seed: u64) -> Fitted {
    let data = DataConfig {
        samples,
        seed,
        ..DataConfig::default()
    };
    fit::fit(&GeometrySection::default(), &data, &learner, &mut |_| {}).expect("trains")
}

/// Test-set lengths rounded to the LVDT's 1 um, as both paths see them.
fn um(s: &Sample) -> [i32; 4] {
    s.lengths.map(|l| (l * 1e6).round() as i32)
}

/// Worst |f32 - truth| and |fixed - truth| over the test set (same rounded
/// lengths), and worst |f32 - f64 host|.
fn compare<N: Network<f32, 4, 3>, F: FixedNetwork>(
    fitted: &Fitted,
    f32_model: &LearnedFk<f32, N>,
    fixed_model: &FixedLearnedFk<F>,
) -> (f64, f64, f64) {
    let (mut e32, mut efx, mut e_host) = (0.0f64, 0.0f64, 0.0f64);
    for s in &fitted.data.test {
        let q = um(s);
        let l = q.map(|v| v as f64 * 1e-6);
        let (host, hs) = fitted.model.predict(&l);
        let est = f32_model.infer(&LegLengths(l.map(|v| v as f32)));
        let fx = fixed_model.infer(&q);
        assert_eq!(est.status, hs);
        if hs != LearnedStatus::Ok {
            continue;
        }
        for k in 0..3 {
            let p32 = est.pose.to_array()[k] as f64;
            e32 = e32.max((p32 - s.theta[k]).abs());
            efx = efx.max((fx.theta_urad[k] as f64 * 1e-6 - s.theta[k]).abs());
            e_host = e_host.max((p32 - host[k]).abs());
        }
    }
    (e32, efx, e_host)
}

#[test]
fn anfis_core_f32_host_f64_and_fixed_point_agree() {
    let f = fit_with(
        Learner::Anfis(AnfisConfig {
            epochs: 4,
            ..AnfisConfig::default()
        }),
        900,
        21,
    );
    let core32 = f.model.to_core_anfis::<f32>().expect("anfis");
    let core64 = f.model.to_core_anfis::<f64>().expect("anfis");
    let fx = fixed_anfis::quantize::anfis(&core64).expect("quantises");
    assert_eq!(fx.check_ranges(), Ok(()));
    let (e32, efx, e_host) = compare(&f, &core32, &fx);
    eprintln!("anfis: f32 {e32:.3e} fixed {efx:.3e} f32-vs-f64 {e_host:.3e} rad");
    assert!(e_host < 1e-5, "f32 vs f64 {e_host:e}");
    assert!(efx <= 2.0 * e32, "fixed {efx:e} vs f32 {e32:e}");
    // It learned: far below the RMS of a uniform angle (0.30 rad).
    assert!(f.test.all.mse.sqrt() < 0.02, "{:?}", f.test.all);
}

#[test]
fn mlp_fixed_point_within_twice_the_f32_error() {
    let f = fit_with(
        Learner::Mlp(MlpConfig {
            hidden: vec![8, 6],
            epochs: 40,
            seed: 5,
            ..MlpConfig::default()
        }),
        600,
        22,
    );
    let core32 = f.model.to_core_mlp2::<f32, 8, 6>().expect("mlp2");
    let core64 = f.model.to_core_mlp2::<f64, 8, 6>().expect("mlp2");
    let fx = fixed::quantize::mlp2(&core64).expect("quantises");
    let (e32, efx, e_host) = compare(&f, &core32, &fx);
    eprintln!("mlp: f32 {e32:.3e} fixed {efx:.3e} f32-vs-f64 {e_host:.3e} rad");
    assert!(e_host < 1e-5);
    assert!(efx <= 2.0 * e32, "fixed {efx:e} vs f32 {e32:e}");
}

#[test]
fn pnn_trains_round_trips_and_runs_in_f32() {
    let f = fit_with(
        Learner::Pnn(PnnConfig {
            schedule: PdSchedule::BiquadraticToBicubic,
            layers: 4,
            keep: 6,
        }),
        2000,
        23,
    );
    assert!(f.test.all.mse.sqrt() < 0.05, "{:?}", f.test.all);
    // f32 through the core's node evaluator against the host's f64.
    let nets32 = f.model.to_core_pnn::<f32>().expect("pnn");
    let mut worst = 0.0f64;
    for s in &f.data.test {
        let (host, status) = f.model.predict(&s.lengths);
        if status != LearnedStatus::Ok {
            continue;
        }
        let x = f.model.input.normalize(&s.lengths);
        let x32 = [x[0] as f32, x[1] as f32, x[2] as f32, x[3] as f32];
        for k in 0..3 {
            let mut scratch = vec![0.0f32; nets32[k].len()];
            let y = eval_nodes(&nets32[k], &x32, &mut scratch) as f64;
            let theta = f.model.output.center[k] + f.model.output.half_range[k] * y;
            worst = worst.max((theta - host[k]).abs());
        }
    }
    assert!(worst < 2e-5, "pnn f32 vs f64 {worst:e}");
    // Model file round trip.
    let bytes = file::to_bytes(&f.model).expect("serialises");
    let back = file::from_bytes(&bytes, "pnn.fkm").expect("reads");
    assert_eq!(back, f.model);
}

#[test]
fn damaged_pnn_and_anfis_models_are_rejected() {
    let f = fit_with(
        Learner::Pnn(PnnConfig {
            schedule: PdSchedule::Biquadratic,
            layers: 2,
            keep: 4,
        }),
        600,
        24,
    );
    let mut m = f.model.clone();
    if let ModelNetwork::Pnn { nets, .. } = &mut m.network {
        let n = nets[0].len() as u8;
        nets[0][0].inputs = [0, 4 + n]; // a node that does not exist yet
    }
    assert!(m.validate().is_err());
    let mut m = f.model.clone();
    if let ModelNetwork::Pnn { nets, .. } = &mut m.network {
        nets[1][0].kind = "biquintic".into();
    }
    let err = m.validate().expect_err("unknown kind");
    assert!(err.to_string().contains("biquintic"), "{err}");
    let mut m = f.model.clone();
    if let ModelNetwork::Pnn { nets, .. } = &mut m.network {
        nets[2][0].coeffs.pop();
    }
    assert!(m.validate().is_err());

    let a = fit_with(
        Learner::Anfis(AnfisConfig {
            epochs: 1,
            ..AnfisConfig::default()
        }),
        400,
        25,
    );
    let mut m = a.model.clone();
    if let ModelNetwork::Anfis { nets } = &mut m.network {
        nets[0].mfs[1][2][0] = 0.0; // a = 0
    }
    assert!(m.validate().is_err());
    let mut m = a.model.clone();
    if let ModelNetwork::Anfis { nets } = &mut m.network {
        nets[2].constant[5] = f64::NAN;
    }
    assert!(m.validate().is_err());
    let mut m = a.model.clone();
    if let ModelNetwork::Anfis { nets } = &mut m.network {
        nets[1].linear.pop();
    }
    assert!(m.validate().is_err());
    // The file layer refuses them too (validation on load).
    let bytes = file::to_bytes(&a.model).expect("serialises");
    let mut bad = bytes.clone();
    let mid = bad.len() / 2;
    bad[mid] ^= 0x55;
    assert!(file::from_bytes(&bad, "anfis.fkm").is_err());
}
