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
use super::model::ScalingData;
use nalgebra::{DMatrix, DVector};
use shoulder_core::learned::pnn::{Feature, PdKind, PdNode, NODE_LIMIT, PD_TERMS};
use shoulder_params::GeometrySection;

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
    /// Every layer a full quadratic of three inputs (Oh and Pedrycz's nodes
    /// with more than two inputs; not a row of Table III).
    Triquadratic,
    /// Every layer a full cubic of three inputs (not a row of Table III).
    Tricubic,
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
            PdSchedule::Triquadratic => PdKind::Triquadratic,
            PdSchedule::Tricubic => PdKind::Tricubic,
        }
    }
    /// Name as in Table III / the CLI.
    pub fn as_str(self) -> &'static str {
        match self {
            PdSchedule::Bilinear => "bilinear",
            PdSchedule::Biquadratic => "biquadratic",
            PdSchedule::Bicubic => "bicubic",
            PdSchedule::BiquadraticToBicubic => "biquadratic-to-bicubic",
            PdSchedule::Triquadratic => "triquadratic",
            PdSchedule::Tricubic => "tricubic",
        }
    }
}

/// The network inputs a PNN's layers see.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PnnInputs {
    /// The four normalised leg lengths (the paper's inputs).
    #[default]
    Lengths,
    /// The lengths plus the four `q_i = (lb^2 + rho^2 - l_i^2) / 2` of the
    /// closed form (affine in the squared lengths), each normalised.
    Squared,
    /// The lengths plus the closed form's end-point coordinates `P1x, P1y,
    /// P2x, P2y` (each affine in two squared lengths), each normalised.
    Planar,
    /// The lengths plus the four rotation-matrix entries `R12, R13, R22,
    /// R23` the closed form solves for (each affine in all four squared
    /// lengths; docs/kinematics.md), each normalised.
    Rotation,
}

impl PnnInputs {
    /// Name as in the CLI / the model notes.
    pub fn as_str(self) -> &'static str {
        match self {
            PnnInputs::Lengths => "lengths",
            PnnInputs::Squared => "squared",
            PnnInputs::Planar => "planar",
            PnnInputs::Rotation => "rotation",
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
    /// Network inputs (besides the PDs of the previous layer).
    pub inputs: PnnInputs,
    /// Screening: when `Some(n)` and the training set is larger, every
    /// candidate PD is first fitted on `n` evenly spaced training samples;
    /// the `2 rempd` with the lowest selection error are refitted on the
    /// whole training set and ranked again. `None`: every candidate on the
    /// whole set (the paper's procedure).
    pub screen: Option<usize>,
    /// Ridge of every PD's least squares, relative to the mean diagonal of
    /// its normal equations (`PNN_RIDGE_WHISPER`, 1e-12, keeps collinear
    /// pairs solvable and changes nothing else). Larger values bound the
    /// coefficients: every node approximates the same angle, so a deeper
    /// node's inputs are nearly collinear, and unbounded coefficients on
    /// their differences amplify the small disagreements that grow at the
    /// corners of the workspace into a runaway (docs/learned-fk-iii.md).
    pub ridge: f64,
    /// Growth of the ridge with depth: layer `l` (0 = the first) fits with
    /// `ridge x ridge_growth^l`, capped at 1e-2 (1.0: the same ridge in
    /// every layer). The first layer's inputs (lengths, features) are not
    /// collinear; the deeper ones are more and more so.
    pub ridge_growth: f64,
}

/// The default [`PnnConfig::ridge`]: a whisper that only keeps collinear
/// pairs solvable (the paper's plain least squares otherwise).
pub const PNN_RIDGE_WHISPER: f64 = 1e-12;

impl Default for PnnConfig {
    fn default() -> Self {
        PnnConfig {
            schedule: PdSchedule::Bicubic,
            layers: 10,
            keep: 14,
            inputs: PnnInputs::Lengths,
            screen: None,
            ridge: PNN_RIDGE_WHISPER,
            ridge_growth: 1.0,
        }
    }
}

/// The engineered inputs of `inputs` (empty for [`PnnInputs::Lengths`]),
/// in normalised lengths `x` (`l_i = center_i + half_range_i x_i`), each
/// rescaled so that the training data `train` spans `[-1, 1]`.
pub fn features(
    inputs: PnnInputs,
    geometry: &GeometrySection,
    scaling: &ScalingData,
    train: &Problem,
) -> Vec<Feature<f64>> {
    // q_i = (k - l_i^2) / 2 with l_i = c_i + h_i x_i.
    let h = geometry.lp - geometry.lk;
    let k = geometry.lb * geometry.lb + geometry.ld * geometry.ld + h * h;
    let q = |i: usize| -> Feature<f64> {
        let (c, hr) = (scaling.center[i], scaling.half_range[i]);
        let mut f = Feature {
            bias: 0.5 * (k - c * c),
            linear: [0.0; 4],
            square: [0.0; 4],
        };
        f.linear[i] = -c * hr;
        f.square[i] = -0.5 * hr * hr;
        f
    };
    // sum_j w_j q_j, for the weights w.
    let comb = |w: [f64; 4]| -> Feature<f64> {
        let mut f = Feature {
            bias: 0.0,
            linear: [0.0; 4],
            square: [0.0; 4],
        };
        for (j, &wj) in w.iter().enumerate() {
            let fq = q(j);
            f.bias += wj * fq.bias;
            for i in 0..4 {
                f.linear[i] += wj * fq.linear[i];
                f.square[i] += wj * fq.square[i];
            }
        }
        f
    };
    let (s, c) = (
        geometry.lb * geometry.alpha.sin(),
        geometry.lb * geometry.alpha.cos(),
    );
    let raw: Vec<Feature<f64>> = match inputs {
        PnnInputs::Lengths => Vec::new(),
        PnnInputs::Squared => (0..4).map(q).collect(),
        PnnInputs::Planar => vec![
            comb([0.5 / s, -0.5 / s, 0.0, 0.0]),  // P1x = (q1 - q2) / 2s
            comb([-0.5 / c, -0.5 / c, 0.0, 0.0]), // P1y = -(q1 + q2) / 2c
            comb([0.0, 0.0, -0.5 / s, 0.5 / s]),  // P2x = (q4 - q3) / 2s
            comb([0.0, 0.0, 0.5 / c, 0.5 / c]),   // P2y = (q3 + q4) / 2c
        ],
        // With P1 = R (0, -ld, h) and P2 = R (0, ld, h):
        // R12 = (P2x - P1x) / 2ld, R13 = (P1x + P2x) / 2h,
        // R22 = (P2y - P1y) / 2ld, R23 = (P1y + P2y) / 2h.
        PnnInputs::Rotation => {
            let (a, b) = (0.25 / (s * geometry.ld), 0.25 / (c * geometry.ld));
            let (d, e) = (0.25 / (s * h), 0.25 / (c * h));
            vec![
                comb([-a, a, -a, a]), // R12
                comb([d, -d, -d, d]), // R13
                comb([b, b, b, b]),   // R22
                comb([-e, -e, e, e]), // R23
            ]
        }
    };
    raw.into_iter()
        .map(|f| {
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for x in &train.x {
                let v = f.eval(x);
                lo = lo.min(v);
                hi = hi.max(v);
            }
            let (mid, half) = (0.5 * (lo + hi), (0.5 * (hi - lo)).max(1e-300));
            Feature {
                bias: (f.bias - mid) / half,
                linear: f.linear.map(|v| v / half),
                square: f.square.map(|v| v / half),
            }
        })
        .collect()
}

/// The network inputs of sample `x`: the lengths, then the features.
pub fn network_inputs(x: &[f64; 4], features: &[Feature<f64>]) -> Vec<f64> {
    let mut v = x.to_vec();
    v.extend(features.iter().map(|f| f.eval(x)));
    v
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

/// A candidate node during growth: its inputs `k < n_in` are network
/// inputs `k`, `k >= n_in` the previous layer's survivor `k - n_in` (the
/// first `kind.arity()` are used).
#[derive(Clone)]
struct Candidate {
    inputs: [usize; 3],
    coeffs: [f64; PD_TERMS],
    val_mse: f64,
}

/// A kept node of a layer: its inputs (`k < n_in` a network input, `k >=
/// n_in` the previous layer's survivor `k - n_in`; the first
/// `kind.arity()` used), polynomial, coefficients, training and selection
/// MSE.
type Survivor = ([usize; 3], PdKind, [f64; PD_TERMS], f64, f64);

fn clamp(y: f64) -> f64 {
    if y.is_finite() {
        y.clamp(-NODE_LIMIT, NODE_LIMIT)
    } else {
        0.0
    }
}

/// Least-squares coefficients of one PD on the input columns `cols`
/// (`kind.arity()` of them); `None` when singular.
fn fit_pd(kind: PdKind, cols: [&[f64]; 3], y: &[f64], ridge: f64) -> Option<[f64; PD_TERMS]> {
    let t = kind.terms();
    // Design matrix (samples x terms), then the normal equations by a
    // blocked matrix product (nalgebra's gemm; a scalar loop over the
    // samples was several times slower for the 20-term PDs).
    let rows = y.len();
    let mut mt = DMatrix::<f64>::zeros(t, rows);
    for n in 0..rows {
        let mono = kind.monomials_of([cols[0][n], cols[1][n], cols[2][n]]);
        mt.column_mut(n).copy_from_slice(&mono[..t]);
    }
    let m = mt.transpose();
    let mut g = &mt * &m;
    let h = &mt * DVector::<f64>::from_column_slice(y);
    // A whisper of ridge keeps collinear pairs (x with itself) solvable;
    // more bounds the coefficients (`PnnConfig::ridge`).
    let ridge = ridge * (0..t).map(|i| g[(i, i)]).sum::<f64>() / t as f64;
    for i in 0..t {
        g[(i, i)] += ridge;
    }
    let sol = g.cholesky()?.solve(&h);
    let mut c = [0.0; PD_TERMS];
    for i in 0..t {
        c[i] = sol[i];
    }
    c.iter().all(|v| v.is_finite()).then_some(c)
}

/// The PD's clamped outputs, by the core's own evaluation
/// ([`PdKind::evaluate`]), so selection sees what inference will compute.
fn eval_pd(kind: PdKind, c: &[f64; PD_TERMS], cols: [&[f64]; 3]) -> Vec<f64> {
    (0..cols[0].len())
        .map(|n| clamp(kind.evaluate(c, [cols[0][n], cols[1][n], cols[2][n]])))
        .collect()
}

/// Every set of `arity` distinct inputs out of `n_in`, as index triples
/// (the third repeats the second for two-input PDs).
fn combinations(n_in: usize, arity: usize) -> Vec<[usize; 3]> {
    let mut v = Vec::new();
    for i in 0..n_in {
        for j in (i + 1)..n_in {
            if arity == 2 {
                v.push([i, j, j]);
            } else {
                for k in (j + 1)..n_in {
                    v.push([i, j, k]);
                }
            }
        }
    }
    v
}

/// The ridge of layer `layer`: `ridge x ridge_growth^layer`, at most 1e-2
/// (a non-finite product, from bad settings, falls back to the base ridge).
fn layer_ridge(cfg: &PnnConfig, layer: usize) -> f64 {
    let r = cfg.ridge * cfg.ridge_growth.powi(layer.min(64) as i32);
    if r.is_finite() {
        r.clamp(0.0, 1e-2)
    } else {
        cfg.ridge
    }
}

fn mse(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len().max(1) as f64
}

/// Trains one PNN for output `k` (0..3) of the normalised problem; the
/// network inputs are the four lengths then `features` (node input `k <
/// 4 + features.len()` is network input `k`).
pub fn train_one(
    train: &Problem,
    val: &Problem,
    k: usize,
    cfg: &PnnConfig,
    features: &[Feature<f64>],
) -> TrainedPnn {
    let yt: Vec<f64> = train.y.iter().map(|y| y[k]).collect();
    let yv: Vec<f64> = val.y.iter().map(|y| y[k]).collect();
    let n_base = 4 + features.len();
    // Layer inputs: values on train and val.
    let column = |p: &Problem, i: usize| -> Vec<f64> {
        p.x.iter()
            .map(|x| if i < 4 { x[i] } else { features[i - 4].eval(x) })
            .collect()
    };
    let mut inputs_t: Vec<Vec<f64>> = (0..n_base).map(|i| column(train, i)).collect();
    let mut inputs_v: Vec<Vec<f64>> = (0..n_base).map(|i| column(val, i)).collect();
    // layers[l] = survivors of layer l, as (inputs into layer l's inputs, kind, coeffs).
    let mut layers: Vec<Vec<Survivor>> = Vec::new();
    let mut best_val = f64::INFINITY;
    let mut best_layer = 0;
    for layer in 0..cfg.layers.max(1) {
        let kind = cfg.schedule.kind(layer);
        let ridge = layer_ridge(cfg, layer);
        let n_in = inputs_t.len();
        // Screening subset (evenly spaced rows of the training set).
        let screen_rows: Option<Vec<usize>> = cfg
            .screen
            .filter(|&n| n >= 4 * kind.terms() && n < yt.len())
            .map(|n| (0..n).map(|i| i * yt.len() / n).collect());
        let pick = |v: &[f64], rows: &[usize]| -> Vec<f64> { rows.iter().map(|&r| v[r]).collect() };
        let (screen_t, screen_y): (Vec<Vec<f64>>, Vec<f64>) = match &screen_rows {
            Some(rows) => (
                inputs_t.iter().map(|c| pick(c, rows)).collect(),
                pick(&yt, rows),
            ),
            None => (Vec::new(), Vec::new()),
        };
        let fit_on = |ix: [usize; 3], sample_t: &[Vec<f64>], y: &[f64]| -> Option<Candidate> {
            let ct = [&sample_t[ix[0]][..], &sample_t[ix[1]], &sample_t[ix[2]]];
            let cv = [&inputs_v[ix[0]][..], &inputs_v[ix[1]], &inputs_v[ix[2]]];
            let c = fit_pd(kind, ct, y, ridge)?;
            let val_mse = mse(&eval_pd(kind, &c, cv), &yv);
            val_mse.is_finite().then_some(Candidate {
                inputs: ix,
                coeffs: c,
                val_mse,
            })
        };
        let all = combinations(n_in, kind.arity());
        let mut cands: Vec<Candidate> = if screen_rows.is_some() {
            let mut screened: Vec<Candidate> = all
                .iter()
                .filter_map(|&ix| fit_on(ix, &screen_t, &screen_y))
                .collect();
            screened.sort_by(|a, b| a.val_mse.total_cmp(&b.val_mse));
            screened
                .iter()
                .take(2 * cfg.keep.max(2))
                .filter_map(|c| fit_on(c.inputs, &inputs_t, &yt))
                .collect()
        } else {
            all.iter()
                .filter_map(|&ix| fit_on(ix, &inputs_t, &yt))
                .collect()
        };
        if cands.is_empty() {
            break;
        }
        cands.sort_by(|a, b| a.val_mse.total_cmp(&b.val_mse));
        cands.truncate(cfg.keep.max(2));
        let layer_best = cands[0].val_mse;
        log::debug!(
            "pnn angle {k} layer {layer}: best selection mse {layer_best:.3e}, worst kept {:.3e}",
            cands.last().map_or(0.0, |c| c.val_mse)
        );
        let outputs: Vec<(Vec<f64>, Vec<f64>)> = cands
            .iter()
            .map(|c| {
                let ix = c.inputs;
                let ct = [&inputs_t[ix[0]][..], &inputs_t[ix[1]], &inputs_t[ix[2]]];
                let cv = [&inputs_v[ix[0]][..], &inputs_v[ix[1]], &inputs_v[ix[2]]];
                (eval_pd(kind, &c.coeffs, ct), eval_pd(kind, &c.coeffs, cv))
            })
            .collect();
        layers.push(
            cands
                .iter()
                .zip(&outputs)
                .map(|(c, (t, _))| (c.inputs, kind, c.coeffs, mse(t, &yt), c.val_mse))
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
        inputs_t.truncate(n_base);
        inputs_v.truncate(n_base);
        for (t, v) in outputs {
            inputs_t.push(t);
            inputs_v.push(v);
        }
    }
    let layers_grown = layers.len();
    prune(&layers, best_layer, best_val, layers_grown, n_base)
}

/// Traces the output node (best of `best_layer`, index 0 after sorting)
/// back to the lengths and lays the used nodes out in evaluation order.
fn prune(
    layers: &[Vec<Survivor>],
    best_layer: usize,
    best_val: f64,
    layers_grown: usize,
    n_base: usize,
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
            let (ix, kind, ..) = layers[l][n];
            for &k in &ix[..kind.arity()] {
                if k >= n_base {
                    need.push(k - n_base);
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
            let (ix, kind, coeffs, ..) = layers[l][n];
            let map = |k: usize| -> u8 {
                if k < n_base {
                    k as u8
                } else {
                    flat[l - 1][k - n_base].unwrap_or(0)
                }
            };
            let mut inputs = [0u8; 3];
            for (d, &k) in inputs.iter_mut().zip(&ix[..kind.arity()]) {
                *d = map(k);
            }
            flat[l][n] = Some((n_base + nodes.len()) as u8);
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

    /// `n` samples uniform in [-1, 1]^4 with output 0 `target(x)`.
    fn problem(
        next: &mut impl FnMut() -> f64,
        n: usize,
        target: impl Fn(&[f64; 4]) -> f64,
    ) -> Problem {
        let mut p = Problem {
            x: Vec::new(),
            y: Vec::new(),
        };
        for _ in 0..n {
            let x = [next(), next(), next(), next()];
            p.y.push([target(&x), 0.0, 0.0]);
            p.x.push(x);
        }
        p
    }

    /// A target that is a composition of two-input polynomials: the grown
    /// network explains nearly all of it, and the pruned node list, evaluated
    /// by the core, reproduces the selection error measured during growth
    /// (so pruning and re-indexing lost nothing).
    #[test]
    fn learns_a_composed_polynomial_and_prunes_consistently() {
        let mut next = shoulder_core::noise::lcg_uniform(12345);
        let target = |x: &[f64; 4]| {
            let u = 0.3 * x[0] + 0.2 * x[1] * x[1];
            let v = 0.5 * x[2] - 0.1 * x[3];
            u + v + 0.4 * u * v
        };
        let (train, val) = (
            problem(&mut next, 2000, target),
            problem(&mut next, 500, target),
        );
        let var = val.y.iter().map(|y| y[0] * y[0]).sum::<f64>() / val.y.len() as f64;
        let cfg = PnnConfig {
            schedule: PdSchedule::Biquadratic,
            layers: 5,
            keep: 6,
            inputs: PnnInputs::Lengths,
            screen: None,
            ridge: PNN_RIDGE_WHISPER,
            ridge_growth: 1.0,
        };
        let net = train_one(&train, &val, 0, &cfg, &[]);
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

    /// `PnnConfig::ridge_growth`: layer `l` fits with `ridge x growth^l`
    /// (values by hand: 1e-9 x 2^3 = 8e-9), capped at 1e-2; growth 1 is the
    /// same ridge everywhere.
    #[test]
    fn layer_ridge_grows_geometrically_and_is_capped() {
        let cfg = |ridge, ridge_growth| PnnConfig {
            ridge,
            ridge_growth,
            ..PnnConfig::default()
        };
        let c = cfg(1e-9, 2.0);
        assert_eq!(layer_ridge(&c, 0), 1e-9);
        assert!((layer_ridge(&c, 3) - 8e-9).abs() < 1e-22);
        assert_eq!(layer_ridge(&cfg(1e-3, 10.0), 5), 1e-2);
        assert_eq!(layer_ridge(&cfg(1e-8, 1.0), 14), 1e-8);
        assert!((layer_ridge(&cfg(1e-8, 0.5), 2) - 2.5e-9).abs() < 1e-22);
    }

    /// Why `PnnConfig::ridge`: three inputs that are the same target plus
    /// small independent errors (1e-3, as the nodes of a deep GMDH layer,
    /// which all approximate the same angle) make a tricubic's normal
    /// equations nearly singular in the directions of their differences.
    /// Plain least squares (the whisper) spends coefficients on those
    /// differences and the fit runs away off the diagonal (at the corners of
    /// the input cube), while a ridge of 1e-8 keeps it within 2x the
    /// target's range; on the data both fit to within 1e-3 RMS (seed 41).
    #[test]
    fn ridge_bounds_a_tricubic_of_nearly_collinear_inputs() {
        let mut next = shoulder_core::noise::lcg_uniform(41);
        let n = 5000;
        let (mut a, mut b, mut c, mut y) = (vec![], vec![], vec![], vec![]);
        for _ in 0..n {
            let x = next();
            a.push(x + 1e-3 * next());
            b.push(x + 1e-3 * next());
            c.push(x + 1e-3 * next());
            y.push((1.2 * x).sin() / 1.2f64.sin());
        }
        let off_diagonal = |coef: &[f64; PD_TERMS]| -> f64 {
            let mut worst = 0.0f64;
            for corner in 0..8 {
                let s = |k: usize| if corner >> k & 1 == 1 { 1.0 } else { -1.0 };
                let v = PdKind::Tricubic.evaluate(coef, [s(0), s(1), s(2)]);
                worst = worst.max(v.abs());
            }
            worst
        };
        let rms = |coef: &[f64; PD_TERMS]| -> f64 {
            let e: f64 = (0..n)
                .map(|i| (PdKind::Tricubic.evaluate(coef, [a[i], b[i], c[i]]) - y[i]).powi(2))
                .sum();
            (e / n as f64).sqrt()
        };
        let cols = [&a[..], &b[..], &c[..]];
        let plain = fit_pd(PdKind::Tricubic, cols, &y, PNN_RIDGE_WHISPER).expect("fits");
        let ridged = fit_pd(PdKind::Tricubic, cols, &y, 1e-8).expect("fits");
        let (wp, wr) = (off_diagonal(&plain), off_diagonal(&ridged));
        eprintln!(
            "corners: plain {wp:.3e}, ridge {wr:.3e}; rms {:.2e} / {:.2e}",
            rms(&plain),
            rms(&ridged)
        );
        assert!(rms(&plain) < 1e-3 && rms(&ridged) < 1e-3);
        assert!(wr < 2.0, "ridge: {wr}");
        assert!(wp > 10.0 * wr, "plain {wp} vs ridge {wr}");
    }

    /// A cubic of three of the four inputs: one tricubic layer fits it to
    /// round-off, with or without screening (a subset of exact data gives
    /// the same exact fit), while the paper's two-input bicubic PDs cannot
    /// in one layer (the target couples three inputs).
    #[test]
    fn tricubic_fits_a_cubic_of_three_inputs_with_and_without_screening() {
        let mut next = shoulder_core::noise::lcg_uniform(777);
        let target = |x: &[f64; 4]| {
            let (a, b, c) = (x[0], x[1], x[3]);
            0.1 + 0.3 * a - 0.2 * b * c + 0.25 * a * b * c - 0.15 * c * c * c + 0.1 * a * a * b
        };
        let (train, val) = (
            problem(&mut next, 1500, target),
            problem(&mut next, 400, target),
        );
        let var = val.y.iter().map(|y| y[0] * y[0]).sum::<f64>() / val.y.len() as f64;
        let cfg = |schedule, screen| PnnConfig {
            schedule,
            layers: 1,
            keep: 4,
            inputs: PnnInputs::Lengths,
            screen,
            ridge: PNN_RIDGE_WHISPER,
            ridge_growth: 1.0,
        };
        for screen in [None, Some(200)] {
            let net = train_one(&train, &val, 0, &cfg(PdSchedule::Tricubic, screen), &[]);
            assert!(net.val_mse < 1e-20 * var, "{screen:?}: {}", net.val_mse);
            let node = net.nodes.last().expect("a node");
            let mut used = node.inputs;
            used.sort_unstable();
            assert_eq!(used, [0, 1, 3]);
        }
        let net = train_one(&train, &val, 0, &cfg(PdSchedule::Bicubic, None), &[]);
        assert!(net.val_mse > 1e-3 * var, "{}", net.val_mse);
    }
}
