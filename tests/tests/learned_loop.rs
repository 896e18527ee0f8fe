//! A trained model as the FK of the closed loop (`firmware-sim run --fk
//! FILE.fkm`, issue 16): its estimates are checked through the IK and the
//! ones it cannot vouch for are refined. Truth: the true angles of the
//! simulated plant (the tracking error) and the closed-form run on the same
//! trajectory.

use firmware_sim::{LearnedLoop, Precision, Setup, Summary};
use shoulder_core::fk::vouch::VOUCH_ANGLE;
use shoulder_core::trajectory::samples;
use shoulder_core::Geometry;
use shoulder_params::fkm::model::Model;
use shoulder_params::{GeometrySection, Params};
use shoulder_train::anfis_train::AnfisConfig;
use shoulder_train::data::DataConfig;
use shoulder_train::fit::{self, Learner};

fn model() -> Model {
    let data = DataConfig {
        samples: 900,
        seed: 21,
        ..DataConfig::default()
    };
    let learner = Learner::Anfis(AnfisConfig {
        epochs: 4,
        ..AnfisConfig::default()
    });
    fit::fit(&GeometrySection::default(), &data, &learner, &mut |_| {})
        .expect("trains")
        .model
}

fn run(learned: Option<LearnedLoop>) -> Summary {
    run_with(learned, Params::default())
}

fn run_with(learned: Option<LearnedLoop>, params: Params) -> Summary {
    let setup = Setup {
        geometry: params.geometry.to_core(),
        dynamics: params.dynamics_params(),
        model_error: params.control.model_error,
        plant: params.plant_params(),
        controller: params.controller_params::<f64>(),
        precision: Precision::F32,
        realtime: false,
        duration: 2.0,
        supervision: Some(params.supervision.to_core()),
        learned,
    };
    let g = Geometry::<f64>::new(&setup.geometry).expect("geometry");
    let traj = samples::tracking(&g).expect("trajectory");
    firmware_sim::run(&setup, &traj, &mut |_| {}).expect("runs")
}

/// A small ANFIS (f32 and integer path; test-set error a few 1e-4 rad)
/// tracks within the vouched-for bound of the closed form's error, and with
/// one Gauss-Newton step within 1.5 x of it (the bound); a model whose every answer is
/// 0.004 rad off on every angle (0.0069 rad in all, an RMS leg residual
/// of at least 0.0069 * SIGMA_MIN_WORKSPACE / 2 = 80 um > VOUCH_RMS) is
/// refused every cycle and refined, so it tracks as well, while the same
/// model used unchecked (threshold 1 m) is off by about 0.004 rad: the
/// check is what makes the difference.
#[test]
fn learned_fk_in_the_loop_tracks_and_bad_answers_are_refined() {
    let cf = run(None);
    assert!(cf.max_error() < 2e-4, "{}", cf.to_text());
    let m = model();
    for fixed in [false, true] {
        // As it is: within the vouched-for bound of the closed form's run.
        let l = LearnedLoop::new(m.clone(), true, fixed);
        let s = run(Some(l.clone()));
        eprint!("{}", s.to_text());
        assert_eq!((s.faults, s.fk_fallbacks), (0, 0), "{}", s.to_text());
        assert!(
            s.max_error() <= cf.max_error() + VOUCH_ANGLE,
            "{}",
            s.to_text()
        );
        assert!(s.motion_fault.is_none());
        // Plus one Gauss-Newton step: within 1.5 x the closed form's error.
        let s = run(Some(LearnedLoop {
            refine_steps: 1,
            ..l
        }));
        eprint!("{}", s.to_text());
        assert!(s.max_error() <= 1.5 * cf.max_error(), "{}", s.to_text());
    }
    let mut off = m.clone();
    for c in off.output.center.iter_mut() {
        *c += 0.004;
    }
    let checked = run(Some(LearnedLoop::new(off.clone(), true, false)));
    assert_eq!(checked.fk_refined, checked.cycles, "{}", checked.to_text());
    assert!(
        checked.max_error() <= 1.5 * cf.max_error(),
        "{}",
        checked.to_text()
    );
    let mut unchecked = LearnedLoop::new(off, true, false);
    unchecked.max_rms = 1.0;
    // ... and the loop's consistency limit ([fk] max_residual, 0.5 mm)
    // opened too, which would otherwise refuse the worst of these answers.
    let mut open = Params::default();
    open.fk.max_residual = 0.01;
    let u = run_with(Some(unchecked), open);
    eprint!("{}", u.to_text());
    assert_eq!(u.fk_refined, 0);
    assert!(u.max_error() > 0.003, "{}", u.to_text());
}
