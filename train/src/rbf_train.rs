//! RBF training: Gaussian units, centres chosen by orthogonal-least-squares
//! forward selection (Chen, Cowan & Grant, IEEE Trans. Neural Networks 2(2),
//! 1991), output weights by linear least squares.
//!
//! * Candidate centres: the first `candidates` training inputs.
//! * The affine tail (a constant and the four inputs) is selected first; each
//!   further step picks
//!   the candidate whose column, orthogonalised (modified Gram-Schmidt)
//!   against the columns already chosen, has the largest error reduction
//!   ratio summed over the three outputs, `sum_k (w . y_k)^2 / (w . w)`.
//!   Candidates whose orthogonalised column has collapsed (below 1e-10 of
//!   its original norm) are dropped as linearly dependent.
//! * Selection stops at `max_centres` or when the unexplained fraction of
//!   the target energy falls below `tolerance`.
//! * The output weights and biases are then the linear least-squares solution
//!   on the chosen columns, through the SVD with the smallest ridge that keeps
//!   the f32 rounding error within budget ([`RbfConfig::ridge`]): Gaussian
//!   designs are ill-conditioned, and unbounded weights would cancel each
//!   other and lose the f32 accuracy.
//!
//! The spread is a fixed hyper-parameter here; [`super::fit::Learner::Rbf`] trains one
//! network per spread and keeps the best on the validation set, as Table II
//! of seed 000 compares spreads.

use super::mlp_train::Problem;
use super::model::Network;
use super::Progress;
use crate::error::{Result, TrainError};
use nalgebra::DMatrix;

/// RBF training settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RbfConfig {
    /// Distance at which a unit responds 0.5 (normalised input units).
    pub spread: f64,
    /// Largest number of centres.
    pub max_centres: usize,
    /// Number of training inputs offered as candidate centres.
    pub candidates: usize,
    /// Stop when the unexplained fraction of the target energy is below this.
    pub tolerance: f64,
    /// Smallest ridge of the final least squares, relative to the largest
    /// squared singular value of the design matrix. The ridge bounds the
    /// output weights: f32 inference sums `weight * response` over the
    /// centres, and large cancelling weights lose the f32 accuracy. The
    /// trainer tries this ridge, then the decades 1e-12..1e-4 above it, and
    /// keeps the first whose f32 rounding bound is within `f32_budget`.
    pub ridge: f64,
    /// Largest accepted f32 rounding bound `2 eps_f32 max sum |w phi|` of
    /// the outputs, in normalised units (1e-5 is 5.2e-6 rad for the
    /// default workspace).
    pub f32_budget: f64,
}

impl Default for RbfConfig {
    fn default() -> Self {
        RbfConfig {
            spread: 0.8,
            max_centres: 200,
            candidates: 1500,
            tolerance: 1e-12,
            ridge: 0.0,
            f32_budget: 1e-5,
        }
    }
}

/// Bound on the f32 rounding error of the outputs (normalised units):
/// `2 eps_f32 max_x sum_j |w_j phi_j(x)|`, over the training inputs.
fn f32_bound(abs_a: &DMatrix<f64>, sol: &DMatrix<f64>) -> f64 {
    let s = abs_a * sol.abs();
    2.0 * f32::EPSILON as f64 * s.max()
}

fn gaussian(x: &[f64; 4], c: &[f64; 4], k: f64) -> f64 {
    let d2: f64 = x.iter().zip(c).map(|(a, b)| (a - b) * (a - b)).sum();
    (-k * d2).exp()
}

/// Trains one RBF network; `progress` is called after each selected centre
/// (MSE fields are the unexplained energy fraction, NaN for validation).
pub fn train(
    cfg: &RbfConfig,
    train: &Problem,
    progress: &mut dyn FnMut(Progress),
) -> Result<Network> {
    if !(cfg.spread.is_finite() && cfg.spread > 0.0) {
        return Err(TrainError::arg("--spread", "must be a positive number"));
    }
    if !(cfg.ridge.is_finite() && cfg.ridge >= 0.0) {
        return Err(TrainError::arg("--ridge", "must be a number >= 0"));
    }
    if cfg.max_centres == 0 || cfg.candidates == 0 {
        return Err(TrainError::arg("--centres", "need at least one centre"));
    }
    let n = train.x.len();
    if n < 2 {
        return Err(TrainError::Training("no training data".into()));
    }
    let m = cfg.candidates.min(n);
    let k = std::f64::consts::LN_2 / (cfg.spread * cfg.spread);
    let cand: Vec<[f64; 4]> = train.x[..m].to_vec();
    // Residualised candidate columns, column-major n x m.
    let mut cols = vec![0.0; n * m];
    for (j, c) in cand.iter().enumerate() {
        for (i, x) in train.x.iter().enumerate() {
            cols[j * n + i] = gaussian(x, c, k);
        }
    }
    let norm0: Vec<f64> = (0..m)
        .map(|j| cols[j * n..(j + 1) * n].iter().map(|v| v * v).sum())
        .collect();
    let energy: f64 = train
        .y
        .iter()
        .flatten()
        .map(|v| v * v)
        .sum::<f64>()
        .max(1e-300);
    let mut alive = vec![true; m];
    let mut chosen: Vec<usize> = Vec::new();
    let mut unexplained = 1.0;

    // Orthogonalise every alive column against q (in place).
    let orth = |cols: &mut [f64], alive: &[bool], q: &[f64]| {
        let qq: f64 = q.iter().map(|v| v * v).sum();
        if qq <= 0.0 {
            return;
        }
        for j in 0..m {
            if !alive[j] {
                continue;
            }
            let c = &mut cols[j * n..(j + 1) * n];
            let a = c.iter().zip(q).map(|(x, y)| x * y).sum::<f64>() / qq;
            for (x, y) in c.iter_mut().zip(q) {
                *x -= a * y;
            }
        }
    };
    // The affine tail first: the bias column and the four inputs are
    // regressors of every model; orthogonalise candidates and targets
    // against them (modified Gram-Schmidt).
    let mut y_res: Vec<[f64; 3]> = train.y.clone();
    let mut basis: Vec<Vec<f64>> = Vec::new();
    let tail_cols: Vec<Vec<f64>> = std::iter::once(vec![1.0; n])
        .chain((0..4).map(|i| train.x.iter().map(|x| x[i]).collect()))
        .collect();
    for mut col in tail_cols {
        for q in &basis {
            let qq: f64 = q.iter().map(|v| v * v).sum();
            let a = col.iter().zip(q).map(|(x, y)| x * y).sum::<f64>() / qq;
            for (x, y) in col.iter_mut().zip(q) {
                *x -= a * y;
            }
        }
        let cc: f64 = col.iter().map(|v| v * v).sum();
        if cc <= 1e-12 * n as f64 {
            continue;
        }
        orth(&mut cols, &alive, &col);
        for kk in 0..3 {
            let g = col.iter().zip(&y_res).map(|(a, y)| a * y[kk]).sum::<f64>() / cc;
            for (y, a) in y_res.iter_mut().zip(&col) {
                y[kk] -= g * a;
            }
        }
        basis.push(col);
    }
    let target = cfg.max_centres.min(m);
    while chosen.len() < target {
        let mut best = None;
        let mut best_err = 0.0;
        for j in 0..m {
            if !alive[j] {
                continue;
            }
            let c = &cols[j * n..(j + 1) * n];
            let cc: f64 = c.iter().map(|v| v * v).sum();
            if cc <= 1e-10 * norm0[j] {
                alive[j] = false;
                continue;
            }
            let mut err = 0.0;
            for kk in 0..3 {
                let g: f64 = c.iter().zip(&y_res).map(|(a, y)| a * y[kk]).sum();
                err += g * g / cc;
            }
            if err > best_err {
                best_err = err;
                best = Some(j);
            }
        }
        let Some(j) = best else { break };
        alive[j] = false;
        chosen.push(j);
        let q: Vec<f64> = cols[j * n..(j + 1) * n].to_vec();
        let qq: f64 = q.iter().map(|v| v * v).sum();
        for kk in 0..3 {
            let g = q.iter().zip(&y_res).map(|(a, y)| a * y[kk]).sum::<f64>() / qq;
            for (y, a) in y_res.iter_mut().zip(&q) {
                y[kk] -= g * a;
            }
        }
        orth(&mut cols, &alive, &q);
        unexplained = y_res.iter().flatten().map(|v| v * v).sum::<f64>() / energy;
        progress(Progress {
            step: chosen.len(),
            total: target,
            train_mse: unexplained,
            val_mse: f64::NAN,
        });
        if unexplained < cfg.tolerance {
            break;
        }
    }
    let _ = unexplained;
    // Final weights by linear least squares on [phi(chosen), x1..x4, 1].
    let c = chosen.len();
    let mut a = DMatrix::zeros(n, c + 5);
    let mut b = DMatrix::zeros(n, 3);
    for (i, (x, y)) in train.x.iter().zip(&train.y).enumerate() {
        for (jj, &j) in chosen.iter().enumerate() {
            a[(i, jj)] = gaussian(x, &cand[j], k);
        }
        for d in 0..4 {
            a[(i, c + d)] = x[d];
        }
        a[(i, c + 4)] = 1.0;
        for kk in 0..3 {
            b[(i, kk)] = y[kk];
        }
    }
    // Ridge-regularised least squares through the SVD:
    // w = V diag(s / (s^2 + lambda)) U^T b, lambda = ridge * s_max^2,
    // with the smallest ridge of the ladder whose f32 rounding bound fits
    // the budget.
    let abs_a = a.abs();
    let svd = a.svd(true, true);
    let (Some(u), Some(vt)) = (&svd.u, &svd.v_t) else {
        return Err(TrainError::Training("RBF least squares: SVD failed".into()));
    };
    let s_max = svd.singular_values.max();
    let utb0 = u.transpose() * &b;
    let mut ladder = vec![cfg.ridge];
    ladder.extend(
        (0..=8)
            .map(|e| 1e-12 * 10f64.powi(e))
            .filter(|r| *r > cfg.ridge),
    );
    let mut sol = DMatrix::zeros(c + 5, 3);
    for &ridge in &ladder {
        let lambda = ridge * s_max * s_max;
        let mut utb = utb0.clone();
        for (i, s) in svd.singular_values.iter().enumerate() {
            let f = if *s > 0.0 { s / (s * s + lambda) } else { 0.0 };
            for kk in 0..3 {
                utb[(i, kk)] *= f;
            }
        }
        sol = vt.transpose() * utb;
        if sol.iter().any(|v| !v.is_finite()) {
            return Err(TrainError::Training(
                "RBF least squares gave non-finite weights".into(),
            ));
        }
        let bound = f32_bound(&abs_a, &sol);
        log::info!("rbf ridge {ridge:e}: f32 rounding bound {bound:.2e}");
        if bound <= cfg.f32_budget {
            break;
        }
    }
    Ok(Network::Rbf {
        spread: cfg.spread,
        centres: chosen.iter().map(|&j| cand[j].to_vec()).collect(),
        weights: (0..3)
            .map(|kk| (0..c).map(|jj| sol[(jj, kk)]).collect())
            .collect(),
        linear: (0..3)
            .map(|kk| (0..4).map(|d| sol[(c + d, kk)]).collect())
            .collect(),
        bias: (0..3).map(|kk| sol[(c + 4, kk)]).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn ols_interpolates_a_smooth_function() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut mk = |n: usize| {
            let mut p = Problem {
                x: vec![],
                y: vec![],
            };
            for _ in 0..n {
                let x: [f64; 4] = [0; 4].map(|_| rng.random_range(-1.0..1.0));
                p.y.push([x[0] + 0.3 * x[1] * x[1], (x[2] - x[3]).sin(), x[0] * x[3]]);
                p.x.push(x);
            }
            p
        };
        let (tr, te) = (mk(300), mk(100));
        let mut last = 1.0;
        let net = train(
            &RbfConfig {
                spread: 1.5,
                max_centres: 60,
                // plain least squares: this test is about the selection
                f32_budget: f64::INFINITY,
                ..RbfConfig::default()
            },
            &tr,
            &mut |p| {
                assert!(
                    p.train_mse <= last + 1e-12,
                    "OLS must not increase the error"
                );
                last = p.train_mse;
            },
        )
        .unwrap();
        let Network::Rbf { centres, .. } = &net else {
            panic!()
        };
        assert_eq!(centres.len(), 60);
        // independent evaluation on held-out data
        let model = crate::model::Model {
            input: crate::model::ScalingData {
                center: vec![0.0; 4],
                half_range: vec![1.0; 4],
            },
            output: crate::model::ScalingData {
                center: vec![0.0; 3],
                half_range: vec![1.0; 3],
            },
            domain_margin: 1.0,
            output_limit: 10.0,
            network: net,
            geometry: Default::default(),
            training: Default::default(),
        };
        let (mut err, mut var) = (0.0, 0.0);
        for (x, y) in te.x.iter().zip(&te.y) {
            let o = model.network_output(x);
            for k in 0..3 {
                err += (o[k] - y[k]).powi(2);
                var += y[k] * y[k];
            }
        }
        assert!(err < 1e-3 * var, "err {err} var {var}");
    }
}
