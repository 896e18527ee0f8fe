//! The vectorised f32 RBF inference (chunks of units, polynomial `exp`)
//! against a plain f64 evaluation of the network's formula, on the
//! project's trained 400- and 150-centre models: on the sample trajectory
//! and on random inputs over the whole clamped input box.
//!
//! The bound is derived, not tuned: for output `k` with Gaussian terms
//! `t_j = w_kj phi_j`,
//!
//! * the polynomial `exp` has relative error <= 1e-6 (`fast_exp`), the f32
//!   rounding of `z_j = k |x - c_j|^2` (I + 2 operations) perturbs `phi_j`
//!   by at most `(I + 2) u |z_j| phi_j`, `u = 2^-24`;
//! * any order of summing `n` f32 terms errs by at most `(n - 1) u sum |t|`
//!   (Higham, Accuracy and Stability, eq. 4.4), whatever the chunking.

#![allow(clippy::needless_range_loop)] // index loops mirror the formula

use shoulder_core::learned::rbf::Rbf;
use shoulder_core::learned::Network;
use shoulder_core::noise::lcg_uniform;
use shoulder_core::trajectory::samples::{fk_eval_sample, FK_EVAL_POINTS};
use shoulder_core::{kinematics, Geometry};

#[rustfmt::skip]
#[allow(dead_code)]
#[path = "../benches/models/rbf.rs"]
mod rbf400;
#[rustfmt::skip]
#[allow(dead_code)]
#[path = "../benches/models/rbf150.rs"]
mod rbf150;

const U: f64 = 1.0 / 16_777_216.0; // 2^-24

/// The formula of `Rbf`, in f64, unit by unit: the reference.
/// Returns the outputs and the error bound of an f32 evaluation per output.
fn reference<const C: usize>(net: &Rbf<f32, 4, C, 3>, x: &[f32; 4]) -> ([f64; 3], [f64; 3]) {
    let s = net.spread as f64;
    let k = -core::f64::consts::LN_2 / (s * s);
    let mut y = [0.0f64; 3];
    let mut abs_sum = [0.0f64; 3];
    let mut phi_err = [0.0f64; 3];
    for (o, yo) in y.iter_mut().enumerate() {
        *yo = net.bias[o] as f64;
        abs_sum[o] = (net.bias[o] as f64).abs();
        for i in 0..4 {
            let t = net.linear[o][i] as f64 * x[i] as f64;
            *yo += t;
            abs_sum[o] += t.abs();
        }
    }
    for j in 0..C {
        let d2: f64 = (0..4)
            .map(|i| {
                let d = x[i] as f64 - net.centres[i][j] as f64;
                d * d
            })
            .sum();
        let z = k * d2;
        let phi = z.exp();
        for o in 0..3 {
            let t = net.weights[o][j] as f64 * phi;
            y[o] += t;
            abs_sum[o] += t.abs();
            phi_err[o] += t.abs() * (1e-6 + 2.0 * U + 6.0 * U * z.abs());
        }
    }
    let n = (C + 4 + 1) as f64;
    let bound = [0, 1, 2].map(|o| phi_err[o] + n * U * abs_sum[o] * 1.01);
    (y, bound)
}

/// The evaluation before vectorisation: f32, unit by unit, `libm::expf`.
fn plain_f32<const C: usize>(net: &Rbf<f32, 4, C, 3>, x: &[f32; 4]) -> [f32; 3] {
    let k = -core::f32::consts::LN_2 / (net.spread * net.spread);
    let mut y = net.bias;
    for (yk, row) in y.iter_mut().zip(&net.linear) {
        for (a, xi) in row.iter().zip(x) {
            *yk += *a * *xi;
        }
    }
    for j in 0..C {
        let mut d2 = 0.0f32;
        for i in 0..4 {
            let d = x[i] - net.centres[i][j];
            d2 += d * d;
        }
        let phi = libm::expf(k * d2);
        for (yk, row) in y.iter_mut().zip(&net.weights) {
            *yk += row[j] * phi;
        }
    }
    y
}

/// Worst |fast - reference|, worst ratio of it to the bound (must stay
/// below 1), worst |plain f32 - reference| and worst |fast - plain f32|.
fn check<const C: usize>(net: &Rbf<f32, 4, C, 3>, inputs: &[[f32; 4]]) -> [f64; 4] {
    let mut w = [0.0f64; 4];
    for x in inputs {
        let fast = net.evaluate(x);
        let old = plain_f32(net, x);
        let (want, bound) = reference(net, x);
        for o in 0..3 {
            assert!(fast[o].is_finite(), "{x:?}");
            let e = (fast[o] as f64 - want[o]).abs();
            w[0] = w[0].max(e);
            w[1] = w[1].max(e / bound[o]);
            w[2] = w[2].max((old[o] as f64 - want[o]).abs());
            w[3] = w[3].max((fast[o] - old[o]).abs() as f64);
        }
    }
    w
}

/// Checks one model and prints the figures docs/learned-fk.md records.
fn check_model<const C: usize>(
    name: &str,
    m: &shoulder_core::learned::LearnedFk<f32, Rbf<f32, 4, C, 3>>,
) -> [f64; 4] {
    let (traj, random) = inputs(m);
    let mut all = [0.0f64; 4];
    for (what, xs) in [("trajectory", &traj), ("random", &random)] {
        let [e, r, old, diff] = check(&m.network, xs);
        println!(
            "{name} {what}: max |fast - f64| {e:.2e} ({r:.3} of bound), \
             max |old f32 - f64| {old:.2e}, max |fast - old f32| {diff:.2e}"
        );
        assert!(r < 1.0, "{name} {what}: {r}");
        for (a, b) in all.iter_mut().zip([e, r, old, diff]) {
            *a = a.max(b);
        }
    }
    all
}

fn inputs<const C: usize>(
    model: &shoulder_core::learned::LearnedFk<f32, Rbf<f32, 4, C, 3>>,
) -> (Vec<[f32; 4]>, Vec<[f32; 4]>) {
    let g = Geometry::<f32>::default();
    let traj = (0..FK_EVAL_POINTS)
        .map(|k| {
            let l = kinematics::inverse_kinematics(&g, &fk_eval_sample::<f32>(k).1);
            model.input.normalize(&l.0)
        })
        .collect();
    // Uniform over the box the inference clamps into, [-1.05, 1.05]^4.
    let mut next = lcg_uniform(0x1234_5678_9abc_def0);
    let mut uni = move || next() as f32 * 1.05;
    let random = (0..5000).map(|_| [uni(), uni(), uni(), uni()]).collect();
    (traj, random)
}

#[test]
fn rbf400_matches_the_formula_within_the_derived_bound() {
    let [fast, _, old, _] = check_model("rbf 4-400-3", &rbf400::MODEL);
    // The a-priori bound is loose (worst-case rounding); in practice the
    // new evaluation is as accurate as the old one: within 3x its error
    // plus 1e-6 (the exp bound times the output scale, weights ~0.1-1).
    assert!(fast <= 3.0 * old + 1e-6, "{fast:e} vs {old:e}");
}

#[test]
fn rbf150_matches_the_formula_within_the_derived_bound() {
    let [fast, _, old, _] = check_model("rbf 4-150-3", &rbf150::MODEL);
    assert!(fast <= 3.0 * old + 1e-6, "{fast:e} vs {old:e}");
}

#[test]
fn odd_unit_counts_use_the_tail_path_and_agree() {
    // 4 + 32 + 3 units: one full chunk, one lane group, a scalar tail.
    const C: usize = 39;
    let mut net = Rbf::<f32, 4, C, 3> {
        centres: [[0.0; C]; 4],
        spread: 0.35,
        weights: [[0.0; C]; 3],
        linear: [[0.1, -0.2, 0.05, 0.3], [0.0; 4], [-0.4, 0.0, 0.2, 0.1]],
        bias: [0.01, -0.02, 0.03],
    };
    let mut next = lcg_uniform(7);
    let mut uni = move || next() as f32;
    for j in 0..C {
        for i in 0..4 {
            net.centres[i][j] = uni();
        }
        for o in 0..3 {
            net.weights[o][j] = uni() * 0.5;
        }
    }
    let xs: Vec<[f32; 4]> = (0..2000).map(|_| [uni(), uni(), uni(), uni()]).collect();
    let [_, ratio, _, _] = check(&net, &xs);
    assert!(ratio < 1.0, "{ratio}");
    // A single unit far away contributes (almost) nothing, never NaN.
    let far = net.evaluate(&[1e6, -1e6, 1e6, 0.0]);
    assert!(far.iter().all(|v| v.is_finite()));
}
