//! MLP training: Levenberg-Marquardt with Bayesian regularisation.
//!
//! This is what MATLAB's `trainbr` (seed 000's "Bayesian regularization
//! training") does, after MacKay (1992) and Foresee & Hagan (1997):
//!
//! * objective `F(w) = beta * E_D + alpha * E_W`, with `E_D` the sum of
//!   squared (normalised) output errors over the `n` residuals and `E_W` the
//!   sum of squared weights;
//! * one Levenberg-Marquardt step per epoch:
//!   `(beta J^T J + (alpha + mu) I) dw = -(beta J^T e + alpha w)`; a step that
//!   lowers `F` is taken and `mu` divided by 10, otherwise `mu` is multiplied
//!   by 10 and the step retried (`mu` starts at 0.005, the run stops when it
//!   exceeds 1e10);
//! * after each step, the evidence framework re-estimates the
//!   hyper-parameters from the Gauss-Newton Hessian `H = beta J^T J + alpha I`:
//!   effective number of parameters `gamma = P - alpha tr(H^-1)`, then
//!   `alpha = gamma / (2 E_W)`, `beta = (n - gamma) / (2 E_D)`;
//! * start: `gamma = P`, weights Nguyen-Widrow-like (seeded uniform).
//!
//! `J` is the exact Jacobian of the residuals by back-propagation (one pass
//! per output); `J^T J` is formed with a dense matrix product (nalgebra,
//! `matrixmultiply`), the only O(n P^2) operation.

use super::model::{ActivationKind, LayerData, Network};
use super::Progress;
use crate::error::{Result, TrainError};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

/// MLP training settings.
#[derive(Debug, Clone, PartialEq)]
pub struct MlpConfig {
    /// Hidden layer sizes (one or two entries).
    pub hidden: Vec<usize>,
    /// Hidden-unit transfer function.
    pub activation: ActivationKind,
    /// Maximum number of epochs (LM steps).
    pub epochs: usize,
    /// Seed of the weight initialisation.
    pub seed: u64,
    /// Wall-clock budget (s); training stops after the epoch that exceeds it.
    pub time_limit_s: f64,
}

impl Default for MlpConfig {
    fn default() -> Self {
        MlpConfig {
            hidden: vec![12, 15],
            activation: ActivationKind::Tanh,
            epochs: 1000,
            seed: 1,
            time_limit_s: f64::INFINITY,
        }
    }
}

/// The outcome of a training run.
#[derive(Debug, Clone, PartialEq)]
pub struct MlpReport {
    /// Epochs run.
    pub epochs: usize,
    /// Final effective number of parameters.
    pub gamma: f64,
    /// Final alpha.
    pub alpha: f64,
    /// Final beta.
    pub beta: f64,
    /// Final training sum of squared errors (normalised units).
    pub sse: f64,
    /// Why training stopped: `epochs`, `mu_max`, `time_limit`.
    pub stop: &'static str,
}

/// Inputs and targets in normalised units, row per sample.
#[derive(Debug, Clone)]
pub struct Problem {
    /// Normalised inputs (4 per sample).
    pub x: Vec<[f64; 4]>,
    /// Normalised targets (3 per sample).
    pub y: Vec<[f64; 3]>,
}

struct Shape {
    sizes: Vec<usize>,
    offsets: Vec<usize>,
    params: usize,
    act: ActivationKind,
}

impl Shape {
    fn new(hidden: &[usize], act: ActivationKind) -> Self {
        let mut sizes = vec![4];
        sizes.extend_from_slice(hidden);
        sizes.push(3);
        let mut offsets = Vec::new();
        let mut p = 0;
        for w in sizes.windows(2) {
            offsets.push(p);
            p += w[1] * (w[0] + 1);
        }
        Shape {
            sizes,
            offsets,
            params: p,
            act,
        }
    }

    fn layers(&self) -> usize {
        self.sizes.len() - 1
    }

    /// Forward pass; `acts[l]` are the inputs of layer `l` (acts[0] = x),
    /// `derivs[l]` the activation derivatives of hidden layer `l`'s outputs.
    fn forward(
        &self,
        w: &[f64],
        x: &[f64; 4],
        acts: &mut [Vec<f64>],
        derivs: &mut [Vec<f64>],
    ) -> [f64; 3] {
        acts[0].clear();
        acts[0].extend_from_slice(x);
        let nl = self.layers();
        let mut out = [0.0; 3];
        for l in 0..nl {
            let (n_in, n_out) = (self.sizes[l], self.sizes[l + 1]);
            let base = self.offsets[l];
            let (wm, b) = w[base..base + n_out * (n_in + 1)].split_at(n_out * n_in);
            let (before, after) = acts.split_at_mut(l + 1);
            let input = &before[l];
            for j in 0..n_out {
                let row = &wm[j * n_in..(j + 1) * n_in];
                let z = b[j] + row.iter().zip(input).map(|(a, b)| a * b).sum::<f64>();
                if l + 1 == nl {
                    out[j] = z;
                } else {
                    let (v, d) = self.act.eval(z);
                    if j == 0 {
                        after[0].clear();
                        derivs[l].clear();
                    }
                    after[0].push(v);
                    derivs[l].push(d);
                }
            }
        }
        out
    }
}

/// Flat parameters to the file's layer form.
fn to_layers(shape: &Shape, w: &[f64]) -> Vec<LayerData> {
    (0..shape.layers())
        .map(|l| {
            let (n_in, n_out) = (shape.sizes[l], shape.sizes[l + 1]);
            let base = shape.offsets[l];
            LayerData {
                weights: (0..n_out)
                    .map(|j| w[base + j * n_in..base + (j + 1) * n_in].to_vec())
                    .collect(),
                bias: w[base + n_out * n_in..base + n_out * (n_in + 1)].to_vec(),
            }
        })
        .collect()
}

struct Workspace {
    acts: Vec<Vec<f64>>,
    derivs: Vec<Vec<f64>>,
    delta: Vec<f64>,
    delta_prev: Vec<f64>,
}

impl Workspace {
    fn new(shape: &Shape) -> Self {
        Workspace {
            acts: shape.sizes.iter().map(|&n| Vec::with_capacity(n)).collect(),
            derivs: shape.sizes.iter().map(|&n| Vec::with_capacity(n)).collect(),
            delta: Vec::new(),
            delta_prev: Vec::new(),
        }
    }
}

/// Sum of squared errors of `w` on `p`.
fn sse(shape: &Shape, w: &[f64], p: &Problem, ws: &mut Workspace) -> f64 {
    let mut s = 0.0;
    for (x, y) in p.x.iter().zip(&p.y) {
        let o = shape.forward(w, x, &mut ws.acts, &mut ws.derivs);
        for k in 0..3 {
            s += (o[k] - y[k]).powi(2);
        }
    }
    s
}

/// Residuals `e` (output minus target, 3 per sample) and `J^T` (one column
/// of parameter derivatives per residual).
fn residuals_and_jacobian(
    shape: &Shape,
    w: &[f64],
    p: &Problem,
    ws: &mut Workspace,
) -> (DVector<f64>, DMatrix<f64>) {
    let n = p.x.len() * 3;
    let np = shape.params;
    let mut e = DVector::zeros(n);
    let mut jt = DMatrix::zeros(np, n);
    let nl = shape.layers();
    for (s, (x, y)) in p.x.iter().zip(&p.y).enumerate() {
        let o = shape.forward(w, x, &mut ws.acts, &mut ws.derivs);
        for k in 0..3 {
            let r = 3 * s + k;
            e[r] = o[k] - y[k];
            let col = &mut jt.as_mut_slice()[r * np..(r + 1) * np];
            ws.delta.clear();
            ws.delta.resize(3, 0.0);
            ws.delta[k] = 1.0;
            for l in (0..nl).rev() {
                let (n_in, n_out) = (shape.sizes[l], shape.sizes[l + 1]);
                let base = shape.offsets[l];
                let input = &ws.acts[l];
                for j in 0..n_out {
                    let d = ws.delta[j];
                    if d != 0.0 {
                        let g = &mut col[base + j * n_in..base + (j + 1) * n_in];
                        for (gi, a) in g.iter_mut().zip(input) {
                            *gi = d * a;
                        }
                    }
                    col[base + n_out * n_in + j] = d;
                }
                if l > 0 {
                    ws.delta_prev.clear();
                    ws.delta_prev.resize(n_in, 0.0);
                    for j in 0..n_out {
                        let d = ws.delta[j];
                        if d == 0.0 {
                            continue;
                        }
                        let row = &w[base + j * n_in..base + (j + 1) * n_in];
                        for (dp, wji) in ws.delta_prev.iter_mut().zip(row) {
                            *dp += wji * d;
                        }
                    }
                    for (dp, dv) in ws.delta_prev.iter_mut().zip(&ws.derivs[l - 1]) {
                        *dp *= dv;
                    }
                    std::mem::swap(&mut ws.delta, &mut ws.delta_prev);
                }
            }
        }
    }
    (e, jt)
}

fn init_weights(shape: &Shape, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15);
    let mut w = vec![0.0; shape.params];
    for l in 0..shape.layers() {
        let (n_in, n_out) = (shape.sizes[l], shape.sizes[l + 1]);
        let base = shape.offsets[l];
        // Nguyen-Widrow-like: rows of norm ~ 0.7 n_out^(1/n_in) for the first
        // layer, Glorot-uniform elsewhere; biases spread over the same range.
        let scale = if l == 0 {
            0.7 * (n_out as f64).powf(1.0 / n_in as f64) / (n_in as f64).sqrt()
        } else {
            (6.0 / (n_in + n_out) as f64).sqrt()
        };
        for v in &mut w[base..base + n_out * n_in] {
            *v = rng.random_range(-scale..scale);
        }
        for v in &mut w[base + n_out * n_in..base + n_out * (n_in + 1)] {
            *v = if l + 1 == shape.layers() {
                0.0
            } else {
                rng.random_range(-scale..scale)
            };
        }
    }
    w
}

/// Trains an MLP on `train`; `val` (may be empty) is only reported.
/// `progress` is called once per epoch with MSEs in normalised units.
pub fn train(
    cfg: &MlpConfig,
    train: &Problem,
    val: &Problem,
    progress: &mut dyn FnMut(Progress),
) -> Result<(Network, MlpReport)> {
    if cfg.hidden.is_empty() || cfg.hidden.len() > 2 || cfg.hidden.contains(&0) {
        return Err(TrainError::arg(
            "--hidden",
            "one or two hidden layer sizes, each at least 1",
        ));
    }
    if cfg.hidden.iter().any(|&h| h > 200) {
        return Err(TrainError::arg("--hidden", "at most 200 units per layer"));
    }
    if cfg.epochs == 0 {
        return Err(TrainError::arg("--epochs", "at least 1 epoch"));
    }
    let shape = Shape::new(&cfg.hidden, cfg.activation);
    let np = shape.params;
    let n = train.x.len() * 3;
    if n == 0 {
        return Err(TrainError::Training("no training data".into()));
    }
    let mut ws = Workspace::new(&shape);
    let mut w = init_weights(&shape, cfg.seed);
    let start = Instant::now();

    let wsq = |w: &[f64]| w.iter().map(|v| v * v).sum::<f64>();
    let mut ed = sse(&shape, &w, train, &mut ws);
    let mut gamma = np as f64;
    let mut alpha = if wsq(&w) > 0.0 {
        gamma / (2.0 * wsq(&w))
    } else {
        0.0
    };
    let mut beta = if n as f64 > gamma && ed > 0.0 {
        (n as f64 - gamma) / (2.0 * ed)
    } else {
        1.0
    };
    let mut mu = 0.005;
    let mut stop = "epochs";
    let mut epochs = 0;
    for epoch in 1..=cfg.epochs {
        let (e, jt) = residuals_and_jacobian(&shape, &w, train, &mut ws);
        let jj = &jt * jt.transpose();
        let je = &jt * &e;
        let wv = DVector::from_column_slice(&w);
        let f_old = beta * ed + alpha * wsq(&w);
        let rhs = -(je * beta + &wv * alpha);
        let mut accepted = false;
        while mu <= 1e10 {
            let mut a = &jj * beta;
            for i in 0..np {
                a[(i, i)] += alpha + mu;
            }
            if let Some(ch) = a.cholesky() {
                let dw = ch.solve(&rhs);
                let w_new: Vec<f64> = w.iter().zip(dw.iter()).map(|(a, b)| a + b).collect();
                let ed_new = sse(&shape, &w_new, train, &mut ws);
                let f_new = beta * ed_new + alpha * wsq(&w_new);
                if f_new.is_finite() && f_new < f_old {
                    w = w_new;
                    ed = ed_new;
                    mu = (mu * 0.1).max(1e-20);
                    accepted = true;
                    break;
                }
            }
            mu *= 10.0;
        }
        epochs = epoch;
        if !accepted {
            stop = "mu_max";
            break;
        }
        // Evidence re-estimation with the Hessian at the step's start.
        let mut h = &jj * beta;
        for i in 0..np {
            h[(i, i)] += alpha;
        }
        if let Some(ch) = h.cholesky() {
            let tr = ch.inverse().trace();
            let g = (np as f64 - alpha * tr).clamp(0.0, np as f64);
            let ew = wsq(&w);
            if ew > 0.0 && ed > 0.0 && (n as f64) > g {
                gamma = g;
                alpha = gamma / (2.0 * ew);
                beta = (n as f64 - gamma) / (2.0 * ed);
            }
        }
        let val_mse = if val.x.is_empty() {
            f64::NAN
        } else {
            sse(&shape, &w, val, &mut ws) / (val.x.len() * 3) as f64
        };
        progress(Progress {
            step: epoch,
            total: cfg.epochs,
            train_mse: ed / n as f64,
            val_mse,
        });
        if start.elapsed().as_secs_f64() > cfg.time_limit_s {
            stop = "time_limit";
            break;
        }
    }
    let network = Network::Mlp {
        activation: cfg.activation,
        layers: to_layers(&shape, &w),
    };
    Ok((
        network,
        MlpReport {
            epochs,
            gamma,
            alpha,
            beta,
            sse: ed,
            stop,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Model, ScalingData, TrainingInfo};

    fn wrap(network: Network) -> Model {
        Model {
            input: ScalingData {
                center: vec![0.0; 4],
                half_range: vec![1.0; 4],
            },
            output: ScalingData {
                center: vec![0.0; 3],
                half_range: vec![1.0; 3],
            },
            domain_margin: 10.0,
            output_limit: 100.0,
            network,
            geometry: Default::default(),
            training: TrainingInfo::default(),
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        for act in [ActivationKind::Tanh, ActivationKind::Logistic] {
            let shape = Shape::new(&[3, 2], act);
            let w = init_weights(&shape, 7);
            let p = Problem {
                x: vec![[0.3, -0.2, 0.5, 0.9], [-0.7, 0.1, 0.0, 0.4]],
                y: vec![[0.1, 0.2, 0.3], [0.0, -0.5, 0.25]],
            };
            let mut ws = Workspace::new(&shape);
            let (e, jt) = residuals_and_jacobian(&shape, &w, &p, &mut ws);
            let h = 1e-6;
            for i in 0..shape.params {
                let mut wp = w.clone();
                wp[i] += h;
                let mut wm = w.clone();
                wm[i] -= h;
                let (ep, _) = residuals_and_jacobian(&shape, &wp, &p, &mut ws);
                let (em, _) = residuals_and_jacobian(&shape, &wm, &p, &mut ws);
                for r in 0..e.len() {
                    let fd = (ep[r] - em[r]) / (2.0 * h);
                    assert!((fd - jt[(i, r)]).abs() < 1e-7, "param {i} residual {r}");
                }
            }
        }
    }

    #[test]
    fn lm_br_learns_a_smooth_function() {
        // y = (sin(x0) cos(x1), x2 * x3, 0.5 x0^2 - x3) on [-1, 1]^4.
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut mk = |n: usize| {
            let mut p = Problem {
                x: vec![],
                y: vec![],
            };
            for _ in 0..n {
                let x: [f64; 4] = [0; 4].map(|_| rng.random_range(-1.0..1.0));
                p.y.push([
                    x[0].sin() * x[1].cos(),
                    x[2] * x[3],
                    0.5 * x[0] * x[0] - x[3],
                ]);
                p.x.push(x);
            }
            p
        };
        let (tr, te) = (mk(150), mk(100));
        let cfg = MlpConfig {
            hidden: vec![8],
            epochs: 60,
            ..MlpConfig::default()
        };
        let mut mses = Vec::new();
        let (net, report) = train(&cfg, &tr, &te, &mut |p| mses.push(p.val_mse)).unwrap();
        // independent check: host inference of the stored network on test data
        let model = wrap(net);
        let mut test_mse = 0.0;
        let mut var = 0.0;
        for (x, y) in te.x.iter().zip(&te.y) {
            let o = model.network_output(x);
            for k in 0..3 {
                test_mse += (o[k] - y[k]).powi(2);
                var += y[k] * y[k];
            }
        }
        // at least a 1000-fold reduction of the error against predicting 0
        assert!(test_mse < 1e-3 * var, "test {test_mse} var {var}");
        assert!(mses[mses.len() - 1] < 0.01 * mses[0]);
        assert!(report.gamma > 1.0 && report.gamma < model.parameter_count() as f64);
        assert!(report.alpha > 0.0 && report.beta > 0.0);
    }

    #[test]
    fn bad_configs_are_errors() {
        let p = Problem {
            x: vec![[0.0; 4]; 3],
            y: vec![[0.0; 3]; 3],
        };
        for hidden in [vec![], vec![0], vec![1, 2, 3], vec![1000]] {
            let cfg = MlpConfig {
                hidden,
                ..MlpConfig::default()
            };
            assert!(train(&cfg, &p, &p, &mut |_| {}).is_err());
        }
    }
}
