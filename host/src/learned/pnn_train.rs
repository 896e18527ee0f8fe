//! PNN training in the GMDH paradigm (Oh and Pedrycz 2002; seed 000 §IV.C).
//!
//! One network per angle. Layer 1 fits a partial description (PD) to every
//! pair of the four normalised lengths by least squares; the `rempd` PDs with
//! the lowest error on the selection (validation) data survive and their
//! outputs are the next layer's inputs. Layers grow until the best selection
//! error stops improving or `numl` layers exist. The best PD of the best
//! layer is the output; nodes it does not depend on are pruned.

// Index loops mirror the formulas (rules, inputs, functions).
#![allow(clippy::needless_range_loop)]

use super::mlp_train::Problem;
use nalgebra::{DMatrix, DVector};
use shoulder_core::learned::pnn::{PdKind, PdNode, NODE_LIMIT};

/// The polynomial schedule of a PNN (Table III's rows).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PdSchedule {
    /// Every layer bilinear.
    Bilinear,
    /// Every layer biquadratic.
    Biquadratic,
    /// Every layer bicubic.
    Bicubic,
    /// Biquadratic first layer, bicubic after ("Biquadratic to Bicubic").
    BiquadraticToBicubic,
}

impl PdSchedule {
    /// The PD kind of layer `layer` (0-based).
    pub fn kind(self, layer: usize) -> PdKind {
        match self {
            PdSchedule::Bilinear => PdKind::Bilinear,
            PdSchedule::Biquadratic => PdKind::Biquadratic,
            PdSchedule::Bicubic => PdKind::Bicubic,
            PdSchedule::BiquadraticToBicubic if layer == 0 => PdKind::Biquadratic,
            PdSchedule::BiquadraticToBicubic => PdKind::Bicubic,
        }
    }
    /// Name as in Table III / the CLI.
    pub fn as_str(self) -> &'static str {
        match self {
            PdSchedule::Bilinear => "bilinear",
            PdSchedule::Biquadratic => "biquadratic",
            PdSchedule::Bicubic => "bicubic",
            PdSchedule::BiquadraticToBicubic => "biquadratic-to-bicubic",
        }
    }
}

/// PNN settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PnnConfig {
    /// Polynomial schedule.
    pub schedule: PdSchedule,
    /// Maximum number of layers (`numl`, up to 25).
    pub layers: usize,
    /// PDs kept per layer (`rempd`, up to 15).
    pub keep: usize,
}

impl Default for PnnConfig {
    fn default() -> Self {
        PnnConfig {
            schedule: PdSchedule::Bicubic,
            layers: 10,
            keep: 14,
        }
    }
}

/// One trained PNN (one angle), nodes in evaluation order, output last.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainedPnn {
    /// The pruned nodes.
    pub nodes: Vec<PdNode<f64>>,
    /// Layers grown before selection stopped.
    pub layers_grown: usize,
    /// Training MSE of the output node (normalised units).
    pub train_mse: f64,
    /// Selection (validation) MSE of the output node (normalised units).
    pub val_mse: f64,
}

/// A candidate node during growth: its input `k < 4` is length `k`, `k >= 4`
/// the previous layer's survivor `k - 4`.
#[derive(Clone)]
struct Candidate {
    inputs: [usize; 2],
    coeffs: [f64; 10],
    train: Vec<f64>,
    val: Vec<f64>,
    val_mse: f64,
    train_mse: f64,
}

/// A kept node of a layer: its two inputs (`k < 4` a length, `k >= 4` the
/// previous layer's survivor `k - 4`), polynomial, coefficients, training
/// and selection MSE.
type Survivor = (usize, usize, PdKind, [f64; 10], f64, f64);

fn clamp(y: f64) -> f64 {
    if y.is_finite() {
        y.clamp(-NODE_LIMIT, NODE_LIMIT)
    } else {
        0.0
    }
}

/// Least-squares coefficients of one PD; `None` when singular.
fn fit_pd(kind: PdKind, a: &[f64], b: &[f64], y: &[f64]) -> Option<[f64; 10]> {
    let t = kind.terms();
    let mut g = DMatrix::<f64>::zeros(t, t);
    let mut h = DVector::<f64>::zeros(t);
    for n in 0..y.len() {
        let m = kind.monomials(a[n], b[n]);
        for i in 0..t {
            h[i] += m[i] * y[n];
            for j in 0..=i {
                g[(i, j)] += m[i] * m[j];
            }
        }
    }
    for i in 0..t {
        for j in 0..i {
            g[(j, i)] = g[(i, j)];
        }
    }
    // A whisper of ridge keeps collinear pairs (x with itself) solvable.
    let ridge = 1e-12 * (0..t).map(|i| g[(i, i)]).sum::<f64>() / t as f64;
    for i in 0..t {
        g[(i, i)] += ridge;
    }
    let sol = g.cholesky()?.solve(&h);
    let mut c = [0.0; 10];
    for i in 0..t {
        c[i] = sol[i];
    }
    c.iter().all(|v| v.is_finite()).then_some(c)
}

fn eval_pd(kind: PdKind, c: &[f64; 10], a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter()
        .zip(b)
        .map(|(&x1, &x2)| {
            let m = kind.monomials(x1, x2);
            clamp(m.iter().zip(c).map(|(m, c)| m * c).sum())
        })
        .collect()
}

fn mse(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len().max(1) as f64
}

/// Trains one PNN for output `k` (0..3) of the normalised problem.
pub fn train_one(train: &Problem, val: &Problem, k: usize, cfg: &PnnConfig) -> TrainedPnn {
    let yt: Vec<f64> = train.y.iter().map(|y| y[k]).collect();
    let yv: Vec<f64> = val.y.iter().map(|y| y[k]).collect();
    // Layer inputs: values on train and val.
    let mut inputs_t: Vec<Vec<f64>> = (0..4)
        .map(|i| train.x.iter().map(|x| x[i]).collect())
        .collect();
    let mut inputs_v: Vec<Vec<f64>> = (0..4)
        .map(|i| val.x.iter().map(|x| x[i]).collect())
        .collect();
    // layers[l] = survivors of layer l, as (inputs into layer l's inputs, kind, coeffs).
    let mut layers: Vec<Vec<Survivor>> = Vec::new();
    let mut best_val = f64::INFINITY;
    let mut best_layer = 0;
    for layer in 0..cfg.layers.max(1) {
        let kind = cfg.schedule.kind(layer);
        let n_in = inputs_t.len();
        let mut cands: Vec<Candidate> = Vec::new();
        for i in 0..n_in {
            for j in (i + 1)..n_in {
                let Some(c) = fit_pd(kind, &inputs_t[i], &inputs_t[j], &yt) else {
                    continue;
                };
                let t = eval_pd(kind, &c, &inputs_t[i], &inputs_t[j]);
                let v = eval_pd(kind, &c, &inputs_v[i], &inputs_v[j]);
                let val_mse = mse(&v, &yv);
                let train_mse = mse(&t, &yt);
                if val_mse.is_finite() {
                    cands.push(Candidate {
                        inputs: [i, j],
                        coeffs: c,
                        train: t,
                        val: v,
                        val_mse,
                        train_mse,
                    });
                }
            }
        }
        if cands.is_empty() {
            break;
        }
        cands.sort_by(|a, b| a.val_mse.total_cmp(&b.val_mse));
        cands.truncate(cfg.keep.max(2));
        let layer_best = cands[0].val_mse;
        layers.push(
            cands
                .iter()
                .map(|c| {
                    (
                        c.inputs[0],
                        c.inputs[1],
                        kind,
                        c.coeffs,
                        c.train_mse,
                        c.val_mse,
                    )
                })
                .collect(),
        );
        if layer_best < best_val {
            best_val = layer_best;
            best_layer = layer;
        } else {
            // The external criterion stopped improving: GMDH's stop.
            break;
        }
        // Next layer's inputs: the four lengths (always available, the
        // "advanced" PNN structure of Oh and Pedrycz) then the survivors.
        inputs_t.truncate(4);
        inputs_v.truncate(4);
        inputs_t.extend(cands.iter().map(|c| c.train.clone()));
        inputs_v.extend(cands.iter().map(|c| c.val.clone()));
    }
    let layers_grown = layers.len();
    prune(&layers, best_layer, best_val, layers_grown)
}

/// Traces the output node (best of `best_layer`, index 0 after sorting)
/// back to the lengths and lays the used nodes out in evaluation order.
fn prune(
    layers: &[Vec<Survivor>],
    best_layer: usize,
    best_val: f64,
    layers_grown: usize,
) -> TrainedPnn {
    if layers.is_empty() {
        return TrainedPnn {
            nodes: Vec::new(),
            layers_grown,
            train_mse: f64::NAN,
            val_mse: f64::NAN,
        };
    }
    // used[l] = indices of layer l's survivors that the output needs.
    let mut used: Vec<Vec<usize>> = vec![Vec::new(); best_layer + 1];
    used[best_layer].push(0);
    for l in (1..=best_layer).rev() {
        let mut need: Vec<usize> = Vec::new();
        for &n in &used[l] {
            let (a, b, ..) = layers[l][n];
            for k in [a, b] {
                if k >= 4 {
                    need.push(k - 4);
                }
            }
        }
        need.sort_unstable();
        need.dedup();
        used[l - 1] = need;
    }
    // Assign flat indices layer by layer.
    let mut flat: Vec<Vec<Option<u8>>> = layers.iter().map(|l| vec![None; l.len()]).collect();
    let mut nodes = Vec::new();
    for l in 0..=best_layer {
        for &n in &used[l] {
            let (a, b, kind, coeffs, ..) = layers[l][n];
            let map = |k: usize| -> u8 {
                if k < 4 {
                    k as u8
                } else {
                    flat[l - 1][k - 4].unwrap_or(0)
                }
            };
            let inputs = [map(a), map(b)];
            flat[l][n] = Some((4 + nodes.len()) as u8);
            nodes.push(PdNode {
                inputs,
                kind,
                coeffs,
            });
        }
    }
    // The output node is layer best_layer's index 0: move it last if needed
    // (it is already last: used[best_layer] == [0]).
    let (.., train_mse, _) = layers[best_layer][0];
    TrainedPnn {
        nodes,
        layers_grown,
        train_mse,
        val_mse: best_val,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shoulder_core::learned::pnn::eval_nodes;

    /// A target that is a composition of two-input polynomials: the grown
    /// network explains nearly all of it, and the pruned node list, evaluated
    /// by the core, reproduces the selection error measured during growth
    /// (so pruning and re-indexing lost nothing).
    #[test]
    fn learns_a_composed_polynomial_and_prunes_consistently() {
        let mut rng = 12345u64;
        let mut next = || {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((rng >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let mut make = |n: usize| {
            let mut p = Problem {
                x: Vec::new(),
                y: Vec::new(),
            };
            for _ in 0..n {
                let x = [next(), next(), next(), next()];
                let u = 0.3 * x[0] + 0.2 * x[1] * x[1];
                let v = 0.5 * x[2] - 0.1 * x[3];
                p.x.push(x);
                p.y.push([u + v + 0.4 * u * v, 0.0, 0.0]);
            }
            p
        };
        let (train, val) = (make(2000), make(500));
        let var = val.y.iter().map(|y| y[0] * y[0]).sum::<f64>() / val.y.len() as f64;
        let cfg = PnnConfig {
            schedule: PdSchedule::Biquadratic,
            layers: 5,
            keep: 6,
        };
        let net = train_one(&train, &val, 0, &cfg);
        assert!(
            net.val_mse < 1e-3 * var,
            "val mse {} of variance {var}",
            net.val_mse
        );
        let mut scratch = vec![0.0; net.nodes.len()];
        let mut err = 0.0;
        for (x, y) in val.x.iter().zip(&val.y) {
            err += (eval_nodes(&net.nodes, x, &mut scratch) - y[0]).powi(2);
        }
        let err = err / val.x.len() as f64;
        assert!(
            (err - net.val_mse).abs() <= 1e-9 * net.val_mse.max(1e-30),
            "{err} vs {}",
            net.val_mse
        );
        assert!(net.layers_grown >= 2);
    }
}
