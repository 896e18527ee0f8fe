//! ANFIS training by Jang's hybrid rule (Jang 1993; seed 000 §IV.D).
//!
//! One network per angle: 4 inputs, 3 generalised bell functions per input
//! (81 rules), product t-norm, normalised firing strengths, first-order
//! Takagi-Sugeno consequents. Each epoch: forward pass, consequents by linear
//! least squares (normal equations with a tiny ridge, Cholesky); backward
//! pass, premise parameters by gradient descent with Jang's step-size rule
//! (step x1.1 after 4 successive error decreases, x0.9 after two successive
//! up-down oscillations), the step normalised by the gradient's length. The
//! epoch with the lowest validation error is kept (Jang's checking data).

// Index loops mirror the formulas (rules, inputs, functions).
#![allow(clippy::needless_range_loop)]

use super::mlp_train::Problem;
use nalgebra::{DMatrix, DVector};
use shoulder_core::learned::anfis::{Anfis, BellMf};

/// Inputs, functions per input, rules.
const I: usize = 4;
const M: usize = 3;
const R: usize = 81;
const P: usize = R * (I + 1);

/// One angle's network.
pub type Anfis4 = Anfis<f64, I, M, R>;

/// ANFIS settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnfisConfig {
    /// Training epochs (the paper: 2).
    pub epochs: usize,
    /// Initial premise step size (normalised input units).
    pub step: f64,
}

impl Default for AnfisConfig {
    fn default() -> Self {
        AnfisConfig {
            epochs: 40,
            step: 0.01,
        }
    }
}

/// Per-epoch record of one network.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpochRecord {
    /// Training MSE after the least-squares pass (normalised units).
    pub train_mse: f64,
    /// Validation MSE (normalised units).
    pub val_mse: f64,
    /// Step size used for the premise update that followed.
    pub step: f64,
}

/// A trained network with its learning curve.
#[derive(Debug, Clone)]
pub struct TrainedAnfis {
    /// The network of the best epoch (lowest validation MSE).
    pub net: Anfis4,
    /// Epoch by epoch.
    pub curve: Vec<EpochRecord>,
    /// The epoch kept (0-based).
    pub best_epoch: usize,
}

/// The grid-partition start: centres -1, 0, 1, half widths 0.5, slope 2
/// (MATLAB genfis1 over the normalised range [-1, 1]).
pub fn initial_premise() -> [[BellMf<f64>; M]; I] {
    let mf = |c: f64| BellMf { a: 0.5, b: 2.0, c };
    [[mf(-1.0), mf(0.0), mf(1.0)]; I]
}

/// Firing strengths of one sample: memberships `mu[i][m]`, rule strengths
/// `w[r]` and their sum.
fn firing(
    mfs: &[[BellMf<f64>; M]; I],
    x: &[f64; 4],
    mu: &mut [[f64; M]; I],
    w: &mut [f64; R],
) -> f64 {
    for i in 0..I {
        for m in 0..M {
            mu[i][m] = mfs[i][m].eval(x[i]);
        }
    }
    let mut s = 0.0;
    for (r, wr) in w.iter_mut().enumerate() {
        let mut rem = r;
        let mut p = 1.0;
        for i in (0..I).rev() {
            p *= mu[i][rem % M];
            rem /= M;
        }
        *wr = p;
        s += p;
    }
    s
}

/// Consequents by least squares for the given premise.
fn consequents(
    mfs: &[[BellMf<f64>; M]; I],
    data: &Problem,
    k: usize,
) -> Option<([[f64; I]; R], [f64; R])> {
    let n = data.x.len();
    let mut phi = DMatrix::<f64>::zeros(n, P);
    let mut y = DVector::<f64>::zeros(n);
    let mut mu = [[0.0; M]; I];
    let mut w = [0.0; R];
    for (row, x) in data.x.iter().enumerate() {
        let s = firing(mfs, x, &mut mu, &mut w);
        let s = if s > 0.0 { s } else { f64::MIN_POSITIVE };
        for r in 0..R {
            let wb = w[r] / s;
            for j in 0..I {
                phi[(row, r * (I + 1) + j)] = wb * x[j];
            }
            phi[(row, r * (I + 1) + I)] = wb;
        }
        y[row] = data.y[row][k];
    }
    let phit = phi.transpose();
    // Explicit transpose: nalgebra's `tr_mul` does not use the blocked gemm
    // (measured 1.0 s against 0.17 s for 1500 x 405).
    let g = &phit * &phi;
    let h = &phit * &y;
    let trace: f64 = (0..P).map(|i| g[(i, i)]).sum();
    let mut ridge = 1e-10 * trace / P as f64;
    let sol = loop {
        let mut a = g.clone();
        for i in 0..P {
            a[(i, i)] += ridge;
        }
        if let Some(ch) = a.cholesky() {
            break ch.solve(&h);
        }
        ridge *= 100.0;
        if !(ridge < trace) {
            return None;
        }
    };
    let mut linear = [[0.0; I]; R];
    let mut constant = [0.0; R];
    for r in 0..R {
        for j in 0..I {
            linear[r][j] = sol[r * (I + 1) + j];
        }
        constant[r] = sol[r * (I + 1) + I];
    }
    Some((linear, constant))
}

fn mse_of(net: &Anfis4, data: &Problem, k: usize) -> f64 {
    let e: f64 = data
        .x
        .iter()
        .zip(&data.y)
        .map(|(x, y)| (net.eval(x) - y[k]).powi(2))
        .sum();
    e / data.x.len().max(1) as f64
}

/// Gradient of the training SSE with respect to the premise parameters
/// `[i][m] -> (a, b, c)`.
fn premise_gradient(net: &Anfis4, data: &Problem, k: usize) -> [[[f64; 3]; M]; I] {
    let mut grad = [[[0.0; 3]; M]; I];
    let mut mu = [[0.0; M]; I];
    let mut w = [0.0; R];
    for (x, y) in data.x.iter().zip(&data.y) {
        let s = firing(&net.mfs, x, &mut mu, &mut w);
        if !(s > 0.0) {
            continue;
        }
        let mut f = [0.0; R];
        let mut yhat = 0.0;
        for r in 0..R {
            let mut fr = net.constant[r];
            for j in 0..I {
                fr += net.linear[r][j] * x[j];
            }
            f[r] = fr;
            yhat += w[r] * fr;
        }
        yhat /= s;
        let e2 = 2.0 * (yhat - y[k]);
        // dE/dmu[i][m] = e2 * sum over rules using (i, m) of
        // (f_r - yhat) / s * w_r / mu[i][m].
        let mut dmu = [[0.0; M]; I];
        for r in 0..R {
            let c = e2 * (f[r] - yhat) / s * w[r];
            let mut rem = r;
            for i in (0..I).rev() {
                dmu[i][rem % M] += c;
                rem /= M;
            }
        }
        for i in 0..I {
            for m in 0..M {
                let muv = mu[i][m];
                if !(muv > 1e-300) {
                    continue;
                }
                let d = dmu[i][m] / muv;
                let BellMf { a, b, c } = net.mfs[i][m];
                let u = (x[i] - c) / a;
                if u == 0.0 {
                    continue;
                }
                let t = u.abs().powf(2.0 * b);
                let mu2 = muv * muv;
                // mu = 1/(1+t), t = |u|^(2b), u = (x-c)/a.
                let dmu_da = mu2 * 2.0 * b * t / a;
                let dmu_db = -mu2 * 2.0 * t * u.abs().ln();
                let dmu_dc = mu2 * 2.0 * b * t / (u * a);
                grad[i][m][0] += d * dmu_da;
                grad[i][m][1] += d * dmu_db;
                grad[i][m][2] += d * dmu_dc;
            }
        }
    }
    grad
}

/// Trains the network of output `k` (0..3).
pub fn train_one(
    train: &Problem,
    val: &Problem,
    k: usize,
    cfg: &AnfisConfig,
) -> Option<TrainedAnfis> {
    let mut mfs = initial_premise();
    let mut step = cfg.step;
    let mut curve: Vec<EpochRecord> = Vec::new();
    let mut best: Option<(f64, Anfis4, usize)> = None;
    let mut errors: Vec<f64> = Vec::new();
    for epoch in 0..cfg.epochs.max(1) {
        let (linear, constant) = consequents(&mfs, train, k)?;
        let net = Anfis {
            mfs,
            linear,
            constant,
        };
        let train_mse = mse_of(&net, train, k);
        let val_mse = mse_of(&net, val, k);
        curve.push(EpochRecord {
            train_mse,
            val_mse,
            step,
        });
        if best.as_ref().is_none_or(|b| val_mse < b.0) && val_mse.is_finite() {
            best = Some((val_mse, net, epoch));
        }
        errors.push(train_mse);
        // Jang's step-size rule on the history of training errors.
        let n = errors.len();
        if n >= 5 && (n - 5..n - 1).all(|j| errors[j + 1] < errors[j]) {
            step *= 1.1;
        } else if n >= 5 {
            let d: Vec<bool> = (n - 5..n - 1).map(|j| errors[j + 1] < errors[j]).collect();
            // down, up, down, up: two successive oscillations.
            if d == [false, true, false, true] || d == [true, false, true, false] {
                step *= 0.9;
            }
        }
        if epoch + 1 == cfg.epochs {
            break;
        }
        let g = premise_gradient(&net, train, k);
        let norm = g
            .iter()
            .flatten()
            .flatten()
            .map(|v| v * v)
            .sum::<f64>()
            .sqrt();
        if !(norm > 0.0 && norm.is_finite()) {
            break;
        }
        for i in 0..I {
            for m in 0..M {
                let BellMf { a, b, c } = mfs[i][m];
                let na = a - step * g[i][m][0] / norm;
                let nb = b - step * g[i][m][1] / norm;
                let nc = c - step * g[i][m][2] / norm;
                // Keep the functions well-formed: width and slope positive.
                mfs[i][m] = BellMf {
                    a: na.max(1e-3),
                    b: nb.clamp(0.1, 20.0),
                    c: nc,
                };
            }
        }
    }
    best.map(|(_, net, best_epoch)| TrainedAnfis {
        net,
        curve,
        best_epoch,
    })
}

/// Trains the three networks, one thread each (they are independent).
pub fn train(train: &Problem, val: &Problem, cfg: &AnfisConfig) -> Option<[TrainedAnfis; 3]> {
    let results: Vec<Option<TrainedAnfis>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..3)
            .map(|k| s.spawn(move || train_one(train, val, k, cfg)))
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().ok().flatten())
            .collect()
    });
    let mut it = results.into_iter();
    Some([it.next()??, it.next()??, it.next()??])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The analytic premise gradient agrees with central finite differences
    /// of the training SSE (consequents held fixed).
    #[test]
    fn premise_gradient_matches_finite_differences() {
        let mut next = shoulder_core::noise::lcg_uniform(99);
        let mut p = Problem {
            x: Vec::new(),
            y: Vec::new(),
        };
        for _ in 0..300 {
            let x = [next(), next(), next(), next()];
            p.x.push(x);
            p.y.push([(x[0] * 1.3).sin() * x[1] + 0.2 * x[2] * x[3], 0.0, 0.0]);
        }
        let mut mfs = initial_premise();
        mfs[1][2].b = 2.7;
        mfs[2][0].a = 0.7;
        let (linear, constant) = consequents(&mfs, &p, 0).expect("solvable");
        let net = Anfis {
            mfs,
            linear,
            constant,
        };
        let g = premise_gradient(&net, &p, 0);
        let sse = |n: &Anfis4| mse_of(n, &p, 0) * p.x.len() as f64;
        let h = 1e-6;
        for i in 0..I {
            for m in 0..M {
                for q in 0..3 {
                    let mut plus = net;
                    let mut minus = net;
                    let bump = |mf: &mut BellMf<f64>, d: f64| match q {
                        0 => mf.a += d,
                        1 => mf.b += d,
                        _ => mf.c += d,
                    };
                    bump(&mut plus.mfs[i][m], h);
                    bump(&mut minus.mfs[i][m], -h);
                    let fd = (sse(&plus) - sse(&minus)) / (2.0 * h);
                    let tol = 1e-5 * (1.0 + fd.abs());
                    assert!(
                        (g[i][m][q] - fd).abs() < tol,
                        "[{i}][{m}][{q}] {} vs fd {fd}",
                        g[i][m][q]
                    );
                }
            }
        }
    }

    /// Least squares plus premise descent lowers the training error, and the
    /// network learns a smooth map of 4 inputs well.
    #[test]
    fn hybrid_learning_reduces_the_error() {
        let mut next = shoulder_core::noise::lcg_uniform(7);
        let mut make = |n: usize| {
            let mut p = Problem {
                x: Vec::new(),
                y: Vec::new(),
            };
            for _ in 0..n {
                let x = [next(), next(), next(), next()];
                p.x.push(x);
                p.y.push([
                    0.0,
                    (1.5 * x[0]).tanh() * (0.5 + 0.3 * x[1]) - 0.2 * x[2] * x[3],
                    0.0,
                ]);
            }
            p
        };
        let (train, val) = (make(1200), make(300));
        let t = train_one(
            &train,
            &val,
            1,
            &AnfisConfig {
                epochs: 8,
                step: 0.02,
            },
        )
        .expect("trains");
        let first = t.curve[0].train_mse;
        let last = t.curve.last().expect("epochs").train_mse;
        assert!(last < first, "{last} !< {first}");
        let var = val.y.iter().map(|y| y[1] * y[1]).sum::<f64>() / val.y.len() as f64;
        assert!(t.curve[t.best_epoch].val_mse < 1e-2 * var);
    }
}
