//! Learned FK II: PNN and ANFIS through the host (training, model files),
//! the core's f32 inference against the host's f64, and the integer path
//! against the f32 path of the same model, both against the true angles.

#![allow(clippy::needless_range_loop)] // index loops mirror the math

use shoulder_core::learned::fixed::{self, FixedLearnedFk, FixedNetwork};
use shoulder_core::learned::fixed_anfis;
use shoulder_core::learned::pnn::eval_nodes_on;
use shoulder_core::learned::{LearnedFk, LearnedStatus, Network};
use shoulder_core::LegLengths;
use shoulder_params::GeometrySection;
use shoulder_train::anfis_train::AnfisConfig;
use shoulder_train::data::{DataConfig, Sample};
use shoulder_train::file;
use shoulder_train::fit::{self, Fitted, Learner};
use shoulder_train::fixed_eval;
use shoulder_train::mlp_train::MlpConfig;
use shoulder_train::model::{Network as ModelNetwork, PnnFeatureData};
use shoulder_train::pnn_train::{PdSchedule, PnnConfig, PnnInputs};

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
            inputs: PnnInputs::Lengths,
            screen: None,
            ridge: shoulder_train::pnn_train::PNN_RIDGE_WHISPER,
            ridge_growth: 1.0,
        }),
        2000,
        23,
    );
    assert!(f.test.all.mse.sqrt() < 0.05, "{:?}", f.test.all);
    // f32 through the core's node evaluator against the host's f64 (no
    // engineered inputs: the network inputs are the lengths alone).
    let worst = pnn_f32_vs_f64(&f);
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
            inputs: PnnInputs::Lengths,
            screen: None,
            ridge: shoulder_train::pnn_train::PNN_RIDGE_WHISPER,
            ridge_growth: 1.0,
        }),
        600,
        24,
    );
    let mut m = f.model.clone();
    if let ModelNetwork::Pnn { nets, .. } = &mut m.network {
        let n = nets[0].len() as u8;
        nets[0][0].inputs = vec![0, 4 + n]; // a node that does not exist yet
    }
    assert!(m.validate().is_err());
    let mut m = f.model.clone();
    if let ModelNetwork::Pnn { nets, .. } = &mut m.network {
        nets[0][0].inputs.push(1); // three inputs to a two-input node
    }
    assert!(m.validate().is_err());
    let mut m = f.model.clone();
    if let ModelNetwork::Pnn { features, .. } = &mut m.network {
        features.push(PnnFeatureData {
            bias: f64::NAN,
            linear: [0.0; 4],
            square: [0.0; 4],
        });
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

/// The integer path of an MLP of a shape no const-generic type was written
/// for (one hidden layer of 9), as `host fk eval --fixed-point` builds it:
/// the range proof holds, the extreme `i32` lengths run without overflow
/// (overflow checks are on in this profile's debug assertions), and the
/// error on the test set is within 2 times the f32 path's.
#[test]
fn mlp_of_any_shape_runs_the_integer_path() {
    let f = fit_with(
        Learner::Mlp(MlpConfig {
            hidden: vec![9],
            epochs: 40,
            seed: 6,
            ..MlpConfig::default()
        }),
        600,
        26,
    );
    let fx = fixed_eval::fixed_mlp(&f.model).expect("quantises");
    assert_eq!(fx.check_ranges(), Ok(()));
    let core32 = f.model.to_core_mlp1::<f32, 9>().expect("mlp1");
    let (e32, efx, e_host) = compare(&f, &core32, &*fx);
    eprintln!("mlp 4-9-3: f32 {e32:.3e} fixed {efx:.3e} f32-vs-f64 {e_host:.3e} rad");
    assert!(e_host < 1e-5);
    assert!(efx <= 2.0 * e32, "fixed {efx:e} vs f32 {e32:e}");
    // The host's any-shape f32 network is the core's Mlp1 (same operations).
    let any32 = f.model.to_core_mlp_any::<f32>().expect("mlp");
    for s in f.data.test.iter().take(200) {
        let l = LegLengths(s.lengths.map(|v| v as f32));
        assert_eq!(any32.infer(&l), core32.infer(&l));
    }
    for v in [i32::MIN, -1, 0, 1, i32::MAX] {
        for k in 0..4 {
            let mut l = [280_000; 4];
            l[k] = v;
            let e = fx.infer(&l);
            assert!(e
                .theta_urad
                .iter()
                .all(|t| t.unsigned_abs() <= fx.output_limit_urad as u32));
        }
        let e = fx.infer(&[v; 4]);
        assert!(e
            .theta_urad
            .iter()
            .all(|t| t.unsigned_abs() <= fx.output_limit_urad as u32));
    }
    // Wider than the command line's capacity: a clear error, not a panic.
    let mut wide = f.model.clone();
    if let ModelNetwork::Mlp { layers, .. } = &mut wide.network {
        layers[0].weights = vec![vec![0.0; 4]; fixed_eval::FIXED_MLP_CAP + 1];
        layers[0].bias = vec![0.0; fixed_eval::FIXED_MLP_CAP + 1];
        layers[1].weights = vec![vec![0.0; fixed_eval::FIXED_MLP_CAP + 1]; 3];
    }
    assert!(fixed_eval::fixed_mlp(&wide).is_err());
}

/// The `planar` engineered inputs are the closed form's end-point
/// coordinates: each is an affine function of the true `P1x, P1y, P2x,
/// P2y` of the pose (computed here from the rotation, independently of the
/// squared-length formulas), and a PNN on them with three-input PDs trains,
/// round-trips through the model file and runs in the core's f32 code.
#[test]
fn pnn_planar_inputs_are_the_end_point_coordinates() {
    use shoulder_core::{kinematics, Pose};
    let f = fit_with(
        Learner::Pnn(PnnConfig {
            schedule: PdSchedule::Triquadratic,
            layers: 2,
            keep: 4,
            inputs: PnnInputs::Planar,
            screen: None,
            ridge: shoulder_train::pnn_train::PNN_RIDGE_WHISPER,
            ridge_growth: 1.0,
        }),
        900,
        27,
    );
    let ModelNetwork::Pnn { features, .. } = &f.model.network else {
        panic!("not a PNN");
    };
    assert_eq!(features.len(), 4);
    let geo = GeometrySection::default();
    let h = geo.lp - geo.lk;
    let truth = |s: &Sample| -> [f64; 4] {
        let r = kinematics::rotation(&Pose::new(s.theta[0], s.theta[1], s.theta[2]));
        let p1 = r * nalgebra::Vector3::new(0.0, -geo.ld, h);
        let p2 = r * nalgebra::Vector3::new(0.0, geo.ld, h);
        [p1.x, p1.y, p2.x, p2.y]
    };
    assert_features_are_affine_in(&f, features, truth);
    let bytes = file::to_bytes(&f.model).expect("serialises");
    let back = file::from_bytes(&bytes, "pnn.fkm").expect("reads");
    assert_eq!(back, f.model);
    let worst = pnn_f32_vs_f64(&f);
    assert!(worst < 2e-5, "pnn f32 vs f64 {worst:e}");
    assert!(f.test.all.mse.sqrt() < 0.05, "{:?}", f.test.all);
}

fn cli(args: &[&str]) -> Result<String, String> {
    use clap::Parser;
    let cli = shoulder_host::cli::Cli::try_parse_from(
        std::iter::once("host").chain(args.iter().copied()),
    )
    .map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    shoulder_host::cli::run(&cli, &mut out).map_err(|e| e.to_string())?;
    Ok(String::from_utf8(out).expect("utf-8"))
}

/// `host fk table` on small models trained through the CLI: every engine
/// has a row; the closed form is exact to f32 (independent truth: the
/// trajectory's own angles), its 10 um noise row is the mechanism's
/// sensitivity (between 1e-5 and 1e-3 rad RMS), sizes are 4 bytes per
/// parameter; `--count` runs one engine; bad inputs are clear errors. Also
/// `fk eval --fixed-point` on an MLP.
#[test]
fn cli_table_has_every_engine() {
    let dir = std::env::temp_dir().join(format!("shoulder-fk-table-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp dir");
    let d = dir.to_str().expect("utf-8 path");
    let train = |file: &str, args: &[&str]| {
        let out = dir.join(file);
        let mut a = vec!["fk", "train", "--out", out.to_str().expect("path")];
        a.extend_from_slice(args);
        cli(&a).expect("trains");
    };
    train(
        "mlp2.fkm",
        &[
            "--model",
            "mlp",
            "--hidden",
            "4",
            "--epochs",
            "5",
            "--samples",
            "200",
        ],
    );
    train(
        "rbf.fkm",
        &[
            "--model",
            "rbf",
            "--centres",
            "8",
            "--candidates",
            "60",
            "--spread",
            "0.5",
            "--samples",
            "200",
        ],
    );
    train(
        "pnn.fkm",
        &[
            "--model",
            "pnn",
            "--layers",
            "2",
            "--keep",
            "3",
            "--samples",
            "300",
        ],
    );
    train(
        "anfis.fkm",
        &[
            "--model",
            "anfis",
            "--anfis-epochs",
            "1",
            "--samples",
            "200",
        ],
    );
    let v: serde_json::Value = serde_json::from_str(
        &cli(&["fk", "table", "--models", d, "--noise-reps", "1", "--json"]).expect("table"),
    )
    .expect("json");
    let rows = v["rows"].as_array().expect("rows");
    let ids: Vec<&str> = rows.iter().filter_map(|r| r["engine"].as_str()).collect();
    assert_eq!(
        ids,
        [
            "closed_form",
            "least_squares",
            "mlp",
            "mlp_fixed",
            "refined_1",
            "refined_2",
            "rbf",
            "pnn",
            "anfis",
            "anfis_fixed"
        ]
    );
    let cf = &rows[0];
    assert!(cf["emax"].as_f64().expect("emax") < 1e-5, "{cf}");
    let n10 = cf["rms_noise_10um"].as_f64().expect("rms");
    assert!((1e-5..1e-3).contains(&n10), "{cf}");
    // Refinement improves the tiny MLP by far (Gauss-Newton from its estimate).
    let mlp_emax = rows[2]["emax"].as_f64().expect("emax");
    assert!(
        rows[5]["emax"].as_f64().expect("emax") < 0.1 * mlp_emax,
        "{}",
        rows[5]
    );
    assert_eq!(rows[2]["weight_bytes"], 4 * (4 * 4 + 4 + 4 * 3 + 3));
    assert!(rows
        .iter()
        .all(|r| r["ns_per_call"].as_f64().is_some_and(|t| t > 0.0)));
    let out = cli(&[
        "fk",
        "table",
        "--models",
        d,
        "--count",
        "mlp_fixed",
        "--calls",
        "10",
    ])
    .expect("count");
    assert!(out.starts_with("mlp_fixed: 10 calls"), "{out}");
    let err = cli(&["fk", "table", "--models", d, "--count", "bogus"]).expect_err("unknown");
    assert!(err.contains("unknown engine"), "{err}");
    let bad = dir.join("counts.txt");
    std::fs::write(&bad, "mlp 12\nrbf twelve\n").expect("write");
    let err = cli(&[
        "fk",
        "table",
        "--models",
        d,
        "--instructions",
        bad.to_str().expect("p"),
    ])
    .expect_err("bad line");
    assert!(err.contains(":2:"), "{err}");
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).expect("dir");
    assert!(cli(&["fk", "table", "--models", empty.to_str().expect("p")]).is_err());
    let m = dir.join("mlp2.fkm");
    // One JSON document on stdout: the float report and the integer path.
    let v: serde_json::Value = serde_json::from_str(
        &cli(&[
            "fk",
            "eval",
            "--model",
            m.to_str().expect("p"),
            "--fixed-point",
            "--json",
        ])
        .expect("eval"),
    )
    .expect("one json document");
    assert!(v["trajectory"]["all"]["emax"].as_f64().is_some(), "{v}");
    let fx = &v["fixed_point"];
    for k in 0..3 {
        let (a, b) = (
            fx["emax_f32"][k].as_f64().expect("f32"),
            fx["emax_fixed"][k].as_f64().expect("fx"),
        );
        assert!(b <= 2.0 * a, "{fx}");
    }
    let p = dir.join("pnn.fkm");
    assert!(cli(&[
        "fk",
        "eval",
        "--model",
        p.to_str().expect("p"),
        "--fixed-point"
    ])
    .is_err());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Each engineered input of a PNN is an affine function of `truth` (the
/// quantity it stands for, computed independently from the true pose):
/// the gain and offset from two training samples predict it on 100 test
/// samples to 1e-9.
fn assert_features_are_affine_in(
    f: &Fitted,
    features: &[PnnFeatureData],
    truth: impl Fn(&Sample) -> [f64; 4],
) {
    let feat = |s: &Sample, k: usize| -> f64 {
        let x = f.model.input.normalize(&s.lengths);
        features[k].to_core::<f64>().eval(&[x[0], x[1], x[2], x[3]])
    };
    let (a, b) = (&f.data.train[0], &f.data.train[1]);
    for k in 0..4 {
        let gain = (feat(a, k) - feat(b, k)) / (truth(a)[k] - truth(b)[k]);
        let off = feat(a, k) - gain * truth(a)[k];
        for s in f.data.test.iter().take(100) {
            let want = off + gain * truth(s)[k];
            assert!((feat(s, k) - want).abs() < 1e-9, "feature {k}");
        }
    }
}

/// Worst |f32 - f64| over the test set of a PNN (with or without engineered inputs):
/// the core's f32 node evaluator (lengths then features) against the
/// host's f64 prediction.
fn pnn_f32_vs_f64(f: &Fitted) -> f64 {
    let nets32 = f.model.to_core_pnn::<f32>().expect("pnn");
    let feats32 = f.model.pnn_features::<f32>().expect("features");
    let mut worst = 0.0f64;
    for s in &f.data.test {
        let (host, status) = f.model.predict(&s.lengths);
        if status != LearnedStatus::Ok {
            continue;
        }
        let x = f.model.input.normalize(&s.lengths);
        let x32 = [x[0] as f32, x[1] as f32, x[2] as f32, x[3] as f32];
        let mut inputs = x32.to_vec();
        inputs.extend(feats32.iter().map(|f| f.eval(&x32)));
        for k in 0..3 {
            let mut scratch = vec![0.0f32; nets32[k].len()];
            let y = eval_nodes_on(&nets32[k], &inputs, &mut scratch) as f64;
            let theta = f.model.output.center[k] + f.model.output.half_range[k] * y;
            worst = worst.max((theta - host[k]).abs());
        }
    }
    worst
}

/// Worst |prediction - truth| over the built-in sample trajectory (exact
/// lengths from the IK; truth: the trajectory's own angles).
fn trajectory_emax(f: &Fitted) -> f64 {
    use shoulder_core::{kinematics, Geometry, Pose};
    let g = Geometry::<f64>::default();
    let mut worst = 0.0f64;
    for p in shoulder_train::trajectory::builtin() {
        let pose = Pose::new(p.theta[0], p.theta[1], p.theta[2]);
        let lengths = kinematics::inverse_kinematics(&g, &pose).0;
        let (est, _) = f.model.predict(&lengths);
        for k in 0..3 {
            worst = worst.max((est[k] - p.theta[k]).abs());
        }
    }
    worst
}

/// The `rotation` engineered inputs are the rotation entries `R12, R13,
/// R22, R23` the closed form solves for: each is an affine function of the
/// true entry (computed here from the pose's rotation matrix, independently
/// of the squared-length formulas). A PNN of three-input cubic PDs on them,
/// with candidate screening, is several times more accurate on the sample
/// trajectory than the paper's structure (two-input PDs on the lengths) of
/// the same size and data, and runs in the core's f32 code.
#[test]
fn pnn_rotation_inputs_and_tricubic_pds_beat_the_paper_structure() {
    use shoulder_core::{kinematics, Pose};
    let cfg = |schedule, inputs, screen| {
        Learner::Pnn(PnnConfig {
            schedule,
            layers: 5,
            keep: 8,
            inputs,
            screen,
            ridge: shoulder_train::pnn_train::PNN_RIDGE_WHISPER,
            ridge_growth: 1.0,
        })
    };
    let improved = fit_with(
        cfg(PdSchedule::Tricubic, PnnInputs::Rotation, Some(800)),
        3000,
        29,
    );
    let paper = fit_with(
        cfg(PdSchedule::BiquadraticToBicubic, PnnInputs::Lengths, None),
        3000,
        29,
    );
    let ModelNetwork::Pnn { features, .. } = &improved.model.network else {
        panic!("not a PNN");
    };
    assert_eq!(features.len(), 4);
    let truth = |s: &Sample| -> [f64; 4] {
        let r = kinematics::rotation(&Pose::new(s.theta[0], s.theta[1], s.theta[2]));
        [r[(0, 1)], r[(0, 2)], r[(1, 1)], r[(1, 2)]]
    };
    assert_features_are_affine_in(&improved, features, truth);
    let (e_improved, e_paper) = (trajectory_emax(&improved), trajectory_emax(&paper));
    eprintln!(
        "trajectory emax: tricubic on rotation {e_improved:.3e}, paper structure {e_paper:.3e} rad"
    );
    assert!(e_improved < 5e-3, "{e_improved:e}");
    assert!(e_improved < 0.25 * e_paper, "{e_improved:e} vs {e_paper:e}");
    let worst = pnn_f32_vs_f64(&improved);
    // Cubics of cubics amplify f32 round-off more than the paper's PDs
    // (measured 3.9e-5 rad at the test set's corners): the bound is a
    // fourteenth of the accuracy goal (1.4e-3 rad).
    assert!(worst < 1e-4, "tricubic pnn f32 vs f64 {worst:e}");
    let bytes = file::to_bytes(&improved.model).expect("serialises");
    let back = file::from_bytes(&bytes, "pnn.fkm").expect("reads");
    assert_eq!(back, improved.model);
}
