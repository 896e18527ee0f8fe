//! The trained model (f64) as the host stores it, its host-side inference,
//! and its conversion to the core's fixed-size inference types.
//!
//! The host inference of MLP and RBF here is written independently of the
//! core's (plain loops over `Vec`s, f64): the tests compare the two. PNN and
//! ANFIS use the core's generic code in f64 (their independent checks are
//! in their training modules: finite-difference gradients, selection errors
//! recomputed from the pruned node lists).

use super::{ModelError, Result};
use crate::GeometrySection;
use serde::{Deserialize, Serialize};
use shoulder_core::learned::anfis::{Anfis, AnfisFk, BellMf};
use shoulder_core::learned::mlp::{Activation, Dense, Mlp1, Mlp2};
use shoulder_core::learned::normalize::Scaling;
use shoulder_core::learned::pnn::{eval_nodes_on, Feature, PdKind, PdNode};
use shoulder_core::learned::rbf::Rbf;
use shoulder_core::learned::{LearnedFk, LearnedStatus};
use shoulder_core::Real;

/// Hidden-unit transfer function (file form of the core's [`Activation`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActivationKind {
    /// Hyperbolic tangent.
    Tanh,
    /// Logistic sigmoid.
    Logistic,
}

impl ActivationKind {
    /// The core's activation.
    pub fn to_core(self) -> Activation {
        match self {
            ActivationKind::Tanh => Activation::Tanh,
            ActivationKind::Logistic => Activation::Logistic,
        }
    }
    /// Value and derivative at `x`.
    pub fn eval(self, x: f64) -> (f64, f64) {
        match self {
            ActivationKind::Tanh => {
                let t = x.tanh();
                (t, 1.0 - t * t)
            }
            ActivationKind::Logistic => {
                let s = 1.0 / (1.0 + (-x).exp());
                (s, s * (1.0 - s))
            }
        }
    }
}

/// A dense layer: `weights[j][i]` connects input `i` to output `j`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LayerData {
    /// One row per output.
    pub weights: Vec<Vec<f64>>,
    /// One bias per output.
    pub bias: Vec<f64>,
}

/// The network, in normalised units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Network {
    /// A perceptron: hidden layers with `activation`, then a linear layer.
    Mlp {
        /// Hidden-unit transfer function.
        activation: ActivationKind,
        /// Hidden layers, then the output layer.
        layers: Vec<LayerData>,
    },
    /// A Gaussian RBF network (response 0.5 at distance `spread`) with an
    /// affine tail.
    Rbf {
        /// Spread (normalised input units).
        spread: f64,
        /// Centres, each of 4 normalised inputs.
        centres: Vec<Vec<f64>>,
        /// Output weights, 3 rows of one weight per centre.
        weights: Vec<Vec<f64>>,
        /// Affine tail, 3 rows of 4 input coefficients.
        linear: Vec<Vec<f64>>,
        /// Output biases (3).
        bias: Vec<f64>,
    },
    /// Three polynomial networks (GMDH), one per angle.
    Pnn {
        /// PD schedule (`bilinear`, `biquadratic`, `bicubic`,
        /// `biquadratic-to-bicubic`), for the record.
        schedule: String,
        /// Per angle, the pruned nodes in evaluation order, output last.
        nets: Vec<Vec<PnnNodeData>>,
        /// Engineered network inputs after the four lengths (empty: the
        /// paper's PNN on the lengths alone). Node input `k < 4 +
        /// features.len()` is network input `k`.
        #[serde(default)]
        features: Vec<PnnFeatureData>,
    },
    /// Three ANFIS networks (4 inputs, 3 bell functions each, 81 rules).
    Anfis {
        /// Per angle.
        nets: Vec<AnfisData>,
    },
}

/// An engineered PNN input (see the core's [`Feature`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PnnFeatureData {
    /// Constant term.
    pub bias: f64,
    /// Coefficients of the normalised lengths.
    pub linear: [f64; 4],
    /// Coefficients of their squares.
    pub square: [f64; 4],
}

impl PnnFeatureData {
    /// The core feature (scalar `T`).
    pub fn to_core<T: Real>(&self) -> Feature<T> {
        Feature {
            bias: T::c(self.bias),
            linear: self.linear.map(T::c),
            square: self.square.map(T::c),
        }
    }
    /// From a core feature.
    pub fn from_core(f: &Feature<f64>) -> Self {
        PnnFeatureData {
            bias: f.bias,
            linear: f.linear,
            square: f.square,
        }
    }
}

/// Most engineered inputs a PNN model may have.
pub const MAX_PNN_FEATURES: usize = 8;

/// One partial description of a PNN.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PnnNodeData {
    /// Inputs: `k < n_in` is network input `k` (the four lengths, then the
    /// engineered features), `k >= n_in` node `k - n_in` (earlier); two,
    /// or three for a `triquadratic` node.
    pub inputs: Vec<u8>,
    /// `bilinear`, `biquadratic`, `bicubic` or `triquadratic`.
    pub kind: String,
    /// Coefficients (3, 6 or 10).
    pub coeffs: Vec<f64>,
}

/// One ANFIS network.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnfisData {
    /// `mfs[i][m] = [a, b, c]` of the bell function `m` of input `i` (4 x 3).
    pub mfs: Vec<Vec<[f64; 3]>>,
    /// Linear consequents, 81 rows of 4.
    pub linear: Vec<Vec<f64>>,
    /// Constant consequents, 81.
    pub constant: Vec<f64>,
}

/// The PD kind of a node name.
pub fn pd_kind(name: &str) -> Option<PdKind> {
    match name {
        "bilinear" => Some(PdKind::Bilinear),
        "biquadratic" => Some(PdKind::Biquadratic),
        "bicubic" => Some(PdKind::Bicubic),
        "triquadratic" => Some(PdKind::Triquadratic),
        "tricubic" => Some(PdKind::Tricubic),
        _ => None,
    }
}

impl PnnNodeData {
    /// The core node (in scalar `T`); `None` for an unknown kind.
    pub fn to_core<T: Real>(&self) -> Option<PdNode<T>> {
        let kind = pd_kind(&self.kind)?;
        let mut coeffs = [T::zero(); shoulder_core::learned::pnn::PD_TERMS];
        for (c, v) in coeffs.iter_mut().zip(&self.coeffs) {
            *c = T::c(*v);
        }
        if self.inputs.len() != kind.arity() {
            return None;
        }
        let mut inputs = [0u8; 3];
        inputs[..kind.arity()].copy_from_slice(&self.inputs);
        Some(PdNode {
            inputs,
            kind,
            coeffs,
        })
    }
    /// From a trained core node.
    pub fn from_core(n: &PdNode<f64>) -> Self {
        PnnNodeData {
            inputs: n.inputs[..n.kind.arity()].to_vec(),
            kind: n.kind.as_str().to_string(),
            coeffs: n.coeffs[..n.kind.terms()].to_vec(),
        }
    }
}

impl AnfisData {
    /// The core network (in scalar `T`). Shapes must have been validated.
    pub fn to_core<T: Real>(&self) -> Anfis<T, 4, 3, 81> {
        let mut net = Anfis {
            mfs: [[BellMf {
                a: T::one(),
                b: T::one(),
                c: T::zero(),
            }; 3]; 4],
            linear: [[T::zero(); 4]; 81],
            constant: [T::zero(); 81],
        };
        for (i, row) in self.mfs.iter().enumerate().take(4) {
            for (m, p) in row.iter().enumerate().take(3) {
                net.mfs[i][m] = BellMf {
                    a: T::c(p[0]),
                    b: T::c(p[1]),
                    c: T::c(p[2]),
                };
            }
        }
        for (r, row) in self.linear.iter().enumerate().take(81) {
            for (j, v) in row.iter().enumerate().take(4) {
                net.linear[r][j] = T::c(*v);
            }
        }
        for (r, v) in self.constant.iter().enumerate().take(81) {
            net.constant[r] = T::c(*v);
        }
        net
    }
    /// From a trained core network.
    pub fn from_core(n: &Anfis<f64, 4, 3, 81>) -> Self {
        AnfisData {
            mfs: n
                .mfs
                .iter()
                .map(|row| row.iter().map(|m| [m.a, m.b, m.c]).collect())
                .collect(),
            linear: n.linear.iter().map(|r| r.to_vec()).collect(),
            constant: n.constant.to_vec(),
        }
    }
}

/// Per-component affine scaling (see the core's [`Scaling`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScalingData {
    /// Midpoints (physical units).
    pub center: Vec<f64>,
    /// Half ranges (physical units, > 0).
    pub half_range: Vec<f64>,
}

impl ScalingData {
    /// Normalises `x`.
    pub fn normalize(&self, x: &[f64]) -> Vec<f64> {
        x.iter()
            .zip(&self.center)
            .zip(&self.half_range)
            .map(|((x, c), h)| (x - c) / h)
            .collect()
    }
    fn to_core<T: Real, const N: usize>(&self) -> Scaling<T, N> {
        let mut s = Scaling {
            center: [T::zero(); N],
            half_range: [T::one(); N],
        };
        for i in 0..N {
            s.center[i] = T::c(self.center[i]);
            s.half_range[i] = T::c(self.half_range[i]);
        }
        s
    }
}

/// What a model was trained on and how (kept in the file for the record).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct TrainingInfo {
    /// Seed of the data generator (and of the weight initialisation).
    pub seed: u64,
    /// Training / validation / test sample counts.
    pub samples: [usize; 3],
    /// Length noise standard deviation (m).
    pub noise_std: f64,
    /// Validation and test fractions of the data set (with `seed`, the
    /// samples and `noise_std`, enough to regenerate the test set).
    pub split: [f64; 2],
    /// The training box as a multiple of the workspace cube (angles drawn
    /// from `[-b limit, b limit]^3`); absent: 1, the cube itself (files
    /// written before issue 16's wider boxes).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub box_scale: Option<f64>,
    /// How the angles were drawn (`uniform` or `arcsine`); absent: uniform.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sampling: Option<String>,
    /// Epochs run (MLP) or centres selected (RBF).
    pub steps: usize,
    /// Wall-clock training time (s).
    pub train_time_s: f64,
    /// Training MSE (rad^2, over all three angles).
    pub train_mse: f64,
    /// Validation MSE (rad^2).
    pub val_mse: f64,
    /// Bayesian regularisation: effective number of parameters gamma.
    pub gamma: Option<f64>,
    /// Bayesian regularisation: weight-decay hyper-parameter alpha.
    pub alpha: Option<f64>,
    /// Bayesian regularisation: noise hyper-parameter beta.
    pub beta: Option<f64>,
    /// Free-form description of the run (algorithm, hyper-parameters).
    pub notes: String,
}

/// A trained forward-kinematics model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Model {
    /// Leg lengths (m) to network inputs.
    pub input: ScalingData,
    /// Network outputs to angles (rad).
    pub output: ScalingData,
    /// Tolerance (normalised units) outside `[-1, 1]` before inputs are
    /// flagged out of domain and clamped.
    pub domain_margin: f64,
    /// Largest magnitude of an estimated angle (rad).
    pub output_limit: f64,
    /// The network.
    pub network: Network,
    /// The geometry the training data came from.
    pub geometry: GeometrySection,
    /// The training record.
    pub training: TrainingInfo,
}

/// A perceptron of any shape in scalar `T` (layers of `(weights, bias)`,
/// hidden layers with `activation`, the last linear): the host's f32 path
/// for models whose shape has no const-generic core type at hand. The
/// arithmetic is the core `Mlp1`/`Mlp2`'s (same operations, same order).
#[derive(Debug, Clone, PartialEq)]
pub struct MlpAny<T> {
    /// Hidden transfer function.
    pub activation: Activation,
    /// `(weights[j][i], bias[j])` per layer.
    pub layers: Vec<(Vec<Vec<T>>, Vec<T>)>,
}

impl<T: Real> shoulder_core::learned::Network<T, 4, 3> for MlpAny<T> {
    fn evaluate(&self, x: &[T; 4]) -> [T; 3] {
        let mut a: Vec<T> = x.to_vec();
        let n = self.layers.len();
        for (k, (w, b)) in self.layers.iter().enumerate() {
            a = w
                .iter()
                .zip(b)
                .map(|(row, b)| {
                    let mut z = *b;
                    for (wi, xi) in row.iter().zip(&a) {
                        z += *wi * *xi;
                    }
                    if k + 1 < n {
                        self.activation.apply(z)
                    } else {
                        z
                    }
                })
                .collect();
        }
        let mut y = [T::zero(); 3];
        for (d, v) in y.iter_mut().zip(a) {
            *d = v;
        }
        y
    }
    fn parameter_count(&self) -> usize {
        self.layers
            .iter()
            .map(|(w, b)| b.len() + w.iter().map(Vec::len).sum::<usize>())
            .sum()
    }
}

/// A PNN model's three node lists and engineered inputs in scalar `T`,
/// evaluated by the core's [`eval_nodes_on`] with a stack scratch (no
/// allocation per call): the f32 path of a PNN of any structure.
#[derive(Debug, Clone, PartialEq)]
pub struct PnnAny<T> {
    /// Engineered inputs after the four lengths.
    pub features: Vec<Feature<T>>,
    /// Node lists per angle.
    pub nets: [Vec<PdNode<T>>; 3],
}

/// Scratch size of [`PnnAny`] (a model file has at most 250 nodes per net).
const PNN_SCRATCH: usize = 256;

impl<T: Real> shoulder_core::learned::Network<T, 4, 3> for PnnAny<T> {
    fn evaluate(&self, x: &[T; 4]) -> [T; 3] {
        let mut inputs = [T::zero(); 4 + MAX_PNN_FEATURES];
        inputs[..4].copy_from_slice(x);
        let n = self.features.len().min(MAX_PNN_FEATURES);
        for (v, f) in inputs[4..4 + n].iter_mut().zip(&self.features) {
            *v = f.eval(x);
        }
        let mut scratch = [T::zero(); PNN_SCRATCH];
        let mut y = [T::zero(); 3];
        for (d, net) in y.iter_mut().zip(&self.nets) {
            *d = eval_nodes_on(net, &inputs[..4 + n], &mut scratch);
        }
        y
    }
    fn parameter_count(&self) -> usize {
        self.nets
            .iter()
            .flatten()
            .map(|n| n.kind.terms())
            .sum::<usize>()
            + 9 * self.features.len()
    }
}

/// Widest layer a model file may have.
pub const MAX_UNITS: usize = 256;

fn bad(message: impl Into<String>) -> ModelError {
    ModelError::InvalidModel(message.into())
}

fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl Model {
    /// A short description: `mlp 4-12-15-3 tanh`, `rbf 4-150-3 spread 0.8`.
    pub fn describe(&self) -> String {
        match &self.network {
            Network::Mlp { activation, layers } => {
                let mut s = String::from("mlp 4");
                for l in layers {
                    s.push_str(&format!("-{}", l.bias.len()));
                }
                s + " " + activation.to_core().as_str()
            }
            Network::Rbf {
                spread, centres, ..
            } => format!("rbf 4-{}-3 spread {spread}", centres.len()),
            Network::Pnn {
                schedule,
                nets,
                features,
            } => format!(
                "pnn {schedule} nodes {}{}",
                nets.iter()
                    .map(|n| n.len().to_string())
                    .collect::<Vec<_>>()
                    .join("/"),
                if features.is_empty() {
                    String::new()
                } else {
                    format!(" + {} engineered inputs", features.len())
                }
            ),
            Network::Anfis { .. } => "anfis 4x3 bell, 81 rules x 3".to_string(),
        }
    }

    /// The hidden-layer sizes of an MLP (empty for an RBF).
    pub fn hidden_sizes(&self) -> Vec<usize> {
        match &self.network {
            Network::Mlp { layers, .. } => layers[..layers.len().saturating_sub(1)]
                .iter()
                .map(|l| l.bias.len())
                .collect(),
            Network::Rbf { .. } | Network::Pnn { .. } | Network::Anfis { .. } => Vec::new(),
        }
    }

    /// Number of trainable parameters (for the RBF: centres, spread, weights,
    /// biases).
    pub fn parameter_count(&self) -> usize {
        match &self.network {
            Network::Mlp { layers, .. } => layers
                .iter()
                .map(|l| l.bias.len() * (l.weights.first().map_or(0, Vec::len) + 1))
                .sum(),
            Network::Rbf { centres, .. } => centres.len() * 4 + centres.len() * 3 + 12 + 3 + 1,
            Network::Pnn { nets, features, .. } => {
                nets.iter().flatten().map(|n| n.coeffs.len()).sum::<usize>() + 9 * features.len()
            }
            Network::Anfis { nets } => nets.len() * (4 * 3 * 3 + 81 * 5),
        }
    }

    /// Checks shapes, finiteness and ranges; every loaded file goes through
    /// this.
    pub fn validate(&self) -> Result<()> {
        for (name, s, n) in [("input", &self.input, 4), ("output", &self.output, 3)] {
            if s.center.len() != n || s.half_range.len() != n {
                return Err(bad(format!("{name} scaling must have {n} components")));
            }
            if !all_finite(&s.center) || !s.half_range.iter().all(|h| h.is_finite() && *h > 0.0) {
                return Err(bad(format!(
                    "{name} scaling must be finite with positive half ranges"
                )));
            }
        }
        if !(self.domain_margin.is_finite() && self.domain_margin >= 0.0) {
            return Err(bad("domain_margin must be >= 0"));
        }
        if !(self.output_limit.is_finite() && self.output_limit > 0.0) {
            return Err(bad("output_limit must be > 0"));
        }
        match &self.network {
            Network::Mlp { layers, .. } => {
                if !(2..=3).contains(&layers.len()) {
                    return Err(bad("an MLP has one or two hidden layers"));
                }
                let mut fan_in = 4;
                for (k, l) in layers.iter().enumerate() {
                    let out = l.bias.len();
                    if out > MAX_UNITS {
                        return Err(bad(format!("layer {k}: more than {MAX_UNITS} units")));
                    }
                    if out == 0 || l.weights.len() != out {
                        return Err(bad(format!("layer {k}: weights/bias size mismatch")));
                    }
                    if l.weights
                        .iter()
                        .any(|r| r.len() != fan_in || !all_finite(r))
                        || !all_finite(&l.bias)
                    {
                        return Err(bad(format!(
                            "layer {k}: rows must have {fan_in} finite weights"
                        )));
                    }
                    fan_in = out;
                }
                if fan_in != 3 {
                    return Err(bad("the output layer must have 3 units"));
                }
            }
            Network::Rbf {
                spread,
                centres,
                weights,
                linear,
                bias,
            } => {
                if linear.len() != 3 || linear.iter().any(|r| r.len() != 4 || !all_finite(r)) {
                    return Err(bad("RBF linear tail must be 3 rows of 4 finite values"));
                }
                if !(spread.is_finite() && *spread > 0.0) {
                    return Err(bad("spread must be > 0"));
                }
                if centres.is_empty() || centres.iter().any(|c| c.len() != 4 || !all_finite(c)) {
                    return Err(bad("RBF centres must be non-empty, 4 finite values each"));
                }
                if weights.len() != 3
                    || weights
                        .iter()
                        .any(|r| r.len() != centres.len() || !all_finite(r))
                    || bias.len() != 3
                    || !all_finite(bias)
                {
                    return Err(bad("RBF weights must be 3 rows of one weight per centre"));
                }
            }
            Network::Pnn { nets, features, .. } => {
                if nets.len() != 3 {
                    return Err(bad("a PNN model has 3 networks"));
                }
                if features.len() > MAX_PNN_FEATURES {
                    return Err(bad(format!(
                        "a PNN has at most {MAX_PNN_FEATURES} engineered inputs"
                    )));
                }
                if features.iter().any(|f| {
                    !f.bias.is_finite() || !all_finite(&f.linear) || !all_finite(&f.square)
                }) {
                    return Err(bad("PNN engineered inputs must be finite"));
                }
                let n_in = 4 + features.len();
                for (k, net) in nets.iter().enumerate() {
                    if net.is_empty() || net.len() > 250 {
                        return Err(bad(format!("PNN {k}: 1 to 250 nodes")));
                    }
                    for (n, node) in net.iter().enumerate() {
                        let Some(kind) = pd_kind(&node.kind) else {
                            return Err(bad(format!(
                                "PNN {k} node {n}: unknown kind `{}`",
                                node.kind
                            )));
                        };
                        if node.coeffs.len() != kind.terms() || !all_finite(&node.coeffs) {
                            return Err(bad(format!(
                                "PNN {k} node {n}: {} finite coefficients",
                                kind.terms()
                            )));
                        }
                        if node.inputs.len() != kind.arity() {
                            return Err(bad(format!(
                                "PNN {k} node {n}: a {} node has {} inputs",
                                node.kind,
                                kind.arity()
                            )));
                        }
                        if node.inputs.iter().any(|&i| i as usize >= n_in + n) {
                            return Err(bad(format!(
                                "PNN {k} node {n}: input refers to a later node"
                            )));
                        }
                    }
                }
            }
            Network::Anfis { nets } => {
                if nets.len() != 3 {
                    return Err(bad("an ANFIS model has 3 networks"));
                }
                for (k, net) in nets.iter().enumerate() {
                    if net.mfs.len() != 4 || net.mfs.iter().any(|r| r.len() != 3) {
                        return Err(bad(format!("ANFIS {k}: 4 inputs x 3 membership functions")));
                    }
                    if net
                        .mfs
                        .iter()
                        .flatten()
                        .any(|p| !all_finite(p) || p[0] == 0.0 || !(p[1] > 0.0))
                    {
                        return Err(bad(format!(
                            "ANFIS {k}: membership functions need a != 0, b > 0"
                        )));
                    }
                    if net.linear.len() != 81
                        || net.linear.iter().any(|r| r.len() != 4 || !all_finite(r))
                        || net.constant.len() != 81
                        || !all_finite(&net.constant)
                    {
                        return Err(bad(format!(
                            "ANFIS {k}: 81 rules of 4 + 1 finite consequents"
                        )));
                    }
                }
            }
        }
        Ok(())
    }

    /// Evaluates the network on normalised inputs.
    pub fn network_output(&self, x: &[f64]) -> [f64; 3] {
        match &self.network {
            Network::Mlp { activation, layers } => {
                // Two stack buffers (no allocation per call); validate()
                // bounds the layer widths by MAX_UNITS.
                let mut a = [0.0; MAX_UNITS];
                let mut b = [0.0; MAX_UNITS];
                let mut width = x.len().min(MAX_UNITS);
                a[..width].copy_from_slice(&x[..width]);
                for (k, l) in layers.iter().enumerate() {
                    let last = k + 1 == layers.len();
                    let n_out = l.bias.len().min(MAX_UNITS);
                    for (j, (row, bias)) in l.weights.iter().zip(&l.bias).take(n_out).enumerate() {
                        let z = bias + row.iter().zip(&a[..width]).map(|(w, v)| w * v).sum::<f64>();
                        b[j] = if last { z } else { activation.eval(z).0 };
                    }
                    std::mem::swap(&mut a, &mut b);
                    width = n_out;
                }
                [a[0], a[1], a[2]]
            }
            Network::Rbf {
                spread,
                centres,
                weights,
                linear,
                bias,
            } => {
                let mut y = [bias[0], bias[1], bias[2]];
                for k in 0..3 {
                    y[k] += linear[k].iter().zip(x).map(|(a, x)| a * x).sum::<f64>();
                }
                for (j, c) in centres.iter().enumerate() {
                    let d2: f64 = c.iter().zip(x).map(|(c, x)| (x - c) * (x - c)).sum();
                    let phi = (-std::f64::consts::LN_2 * d2 / (spread * spread)).exp();
                    for k in 0..3 {
                        y[k] += weights[k][j] * phi;
                    }
                }
                y
            }
            Network::Pnn { nets, features, .. } => {
                let xa = [x[0], x[1], x[2], x[3]];
                let mut inputs = xa.to_vec();
                inputs.extend(features.iter().map(|f| f.to_core::<f64>().eval(&xa)));
                let mut y = [0.0; 3];
                for (k, net) in nets.iter().enumerate().take(3) {
                    let nodes: Vec<PdNode<f64>> =
                        net.iter().filter_map(PnnNodeData::to_core).collect();
                    let mut scratch = vec![0.0; nodes.len()];
                    y[k] = eval_nodes_on(&nodes, &inputs, &mut scratch);
                }
                y
            }
            Network::Anfis { nets } => {
                let xa = [x[0], x[1], x[2], x[3]];
                let mut y = [0.0; 3];
                for (k, net) in nets.iter().enumerate().take(3) {
                    y[k] = net.to_core::<f64>().eval(&xa);
                }
                y
            }
        }
    }

    /// The core's ANFIS of this model (scalar `T`).
    pub fn to_core_anfis<T: Real>(&self) -> Result<LearnedFk<T, AnfisFk<T>>> {
        match &self.network {
            Network::Anfis { nets } if nets.len() == 3 => Ok(self.core_common(AnfisFk {
                angles: [nets[0].to_core(), nets[1].to_core(), nets[2].to_core()],
            })),
            _ => Err(self.shape_error("an ANFIS")),
        }
    }

    /// The PNN node lists of this model in scalar `T` (evaluate with
    /// `shoulder_core::learned::pnn::eval_nodes_on` on the lengths followed
    /// by the features of [`Model::pnn_features`]).
    pub fn to_core_pnn<T: Real>(&self) -> Result<[Vec<PdNode<T>>; 3]> {
        match &self.network {
            Network::Pnn { nets, .. } if nets.len() == 3 => {
                let conv = |n: &Vec<PnnNodeData>| -> Vec<PdNode<T>> {
                    n.iter().filter_map(PnnNodeData::to_core).collect()
                };
                Ok([conv(&nets[0]), conv(&nets[1]), conv(&nets[2])])
            }
            _ => Err(self.shape_error("a PNN")),
        }
    }

    /// The PNN of this model behind the core's [`LearnedFk`] (scalar `T`).
    pub fn to_core_pnn_any<T: Real>(&self) -> Result<LearnedFk<T, PnnAny<T>>> {
        Ok(self.core_common(PnnAny {
            features: self.pnn_features()?,
            nets: self.to_core_pnn()?,
        }))
    }

    /// The engineered inputs of a PNN model (scalar `T`; empty for the
    /// paper's PNN on the lengths).
    pub fn pnn_features<T: Real>(&self) -> Result<Vec<Feature<T>>> {
        match &self.network {
            Network::Pnn { features, .. } => Ok(features.iter().map(|f| f.to_core()).collect()),
            _ => Err(self.shape_error("a PNN")),
        }
    }

    /// Host inference (f64), with the same domain rules as the core's
    /// `LearnedFk::infer`.
    pub fn predict(&self, lengths: &[f64; 4]) -> ([f64; 3], LearnedStatus) {
        if !all_finite(lengths) {
            return ([0.0; 3], LearnedStatus::InvalidInput);
        }
        let mut status = LearnedStatus::Ok;
        let bound = 1.0 + self.domain_margin;
        let mut x = [0.0; 4];
        for (i, v) in x.iter_mut().enumerate() {
            *v = (lengths[i] - self.input.center[i]) / self.input.half_range[i];
        }
        for v in &mut x {
            if v.abs() > bound {
                *v = v.clamp(-bound, bound);
                status = LearnedStatus::OutOfDomain;
            }
        }
        let y = self.network_output(&x);
        let mut theta = [0.0; 3];
        for k in 0..3 {
            let t = self.output.center[k] + self.output.half_range[k] * y[k];
            if !t.is_finite() {
                return ([0.0; 3], LearnedStatus::InvalidInput);
            }
            if t.abs() > self.output_limit {
                status = LearnedStatus::OutOfDomain;
            }
            theta[k] = t.clamp(-self.output_limit, self.output_limit);
        }
        (theta, status)
    }

    fn core_common<T: Real, N>(&self, network: N) -> LearnedFk<T, N> {
        LearnedFk {
            input: self.input.to_core(),
            output: self.output.to_core(),
            domain_margin: T::c(self.domain_margin),
            output_limit: T::c(self.output_limit),
            network,
        }
    }

    fn shape_error(&self, want: &str) -> ModelError {
        bad(format!("the model is `{}`, not {want}", self.describe()))
    }

    /// This model's scalings and limits around a placeholder network (for
    /// quantisers that take the network separately).
    pub fn core_scalings<T: Real>(&self) -> LearnedFk<T, ()> {
        self.core_common(())
    }

    /// An MLP of any shape in scalar `T` behind the core's [`LearnedFk`]
    /// (its normalisation and domain rules), evaluated by [`MlpAny`].
    pub fn to_core_mlp_any<T: Real>(&self) -> Result<LearnedFk<T, MlpAny<T>>> {
        match &self.network {
            Network::Mlp { activation, layers } => Ok(self.core_common(MlpAny {
                activation: activation.to_core(),
                layers: layers
                    .iter()
                    .map(|l| {
                        (
                            l.weights
                                .iter()
                                .map(|r| r.iter().map(|v| T::c(*v)).collect())
                                .collect(),
                            l.bias.iter().map(|v| T::c(*v)).collect(),
                        )
                    })
                    .collect(),
            })),
            _ => Err(self.shape_error("an MLP")),
        }
    }

    /// The core's fixed-size one-hidden-layer MLP of this model; an error if
    /// the sizes differ.
    pub fn to_core_mlp1<T: Real, const H: usize>(&self) -> Result<LearnedFk<T, Mlp1<T, 4, H, 3>>> {
        match &self.network {
            Network::Mlp { activation, layers }
                if layers.len() == 2 && layers[0].bias.len() == H =>
            {
                Ok(self.core_common(Mlp1 {
                    activation: activation.to_core(),
                    hidden: dense(&layers[0]),
                    output: dense(&layers[1]),
                }))
            }
            _ => Err(self.shape_error(&format!("mlp 4-{H}-3"))),
        }
    }

    /// The core's fixed-size two-hidden-layer MLP of this model; an error if
    /// the sizes differ.
    pub fn to_core_mlp2<T: Real, const H1: usize, const H2: usize>(
        &self,
    ) -> Result<LearnedFk<T, Mlp2<T, 4, H1, H2, 3>>> {
        match &self.network {
            Network::Mlp { activation, layers }
                if layers.len() == 3
                    && layers[0].bias.len() == H1
                    && layers[1].bias.len() == H2 =>
            {
                Ok(self.core_common(Mlp2 {
                    activation: activation.to_core(),
                    hidden1: dense(&layers[0]),
                    hidden2: dense(&layers[1]),
                    output: dense(&layers[2]),
                }))
            }
            _ => Err(self.shape_error(&format!("mlp 4-{H1}-{H2}-3"))),
        }
    }

    /// The core's fixed-size RBF network of this model; an error if the
    /// number of centres differs.
    pub fn to_core_rbf<T: Real, const C: usize>(&self) -> Result<LearnedFk<T, Rbf<T, 4, C, 3>>> {
        match &self.network {
            Network::Rbf {
                spread,
                centres,
                weights,
                linear,
                bias,
            } if centres.len() == C => {
                let mut net = Rbf {
                    centres: [[T::zero(); C]; 4],
                    spread: T::c(*spread),
                    weights: [[T::zero(); C]; 3],
                    linear: [[T::zero(); 4]; 3],
                    bias: [T::zero(); 3],
                };
                for (dst, src) in net.linear.iter_mut().zip(linear) {
                    for (d, s) in dst.iter_mut().zip(src) {
                        *d = T::c(*s);
                    }
                }
                // The core stores the centres as one row per input.
                for (j, src) in centres.iter().enumerate() {
                    for (row, s) in net.centres.iter_mut().zip(src) {
                        row[j] = T::c(*s);
                    }
                }
                for (dst, src) in net.weights.iter_mut().zip(weights) {
                    for (d, s) in dst.iter_mut().zip(src) {
                        *d = T::c(*s);
                    }
                }
                for (d, s) in net.bias.iter_mut().zip(bias) {
                    *d = T::c(*s);
                }
                Ok(self.core_common(net))
            }
            _ => Err(self.shape_error(&format!("rbf 4-{C}-3"))),
        }
    }
}

fn dense<T: Real, const IN: usize, const OUT: usize>(l: &LayerData) -> Dense<T, IN, OUT> {
    let mut d = Dense {
        weights: [[T::zero(); IN]; OUT],
        bias: [T::zero(); OUT],
    };
    for (dst, src) in d.weights.iter_mut().zip(&l.weights) {
        for (x, s) in dst.iter_mut().zip(src) {
            *x = T::c(*s);
        }
    }
    for (x, s) in d.bias.iter_mut().zip(&l.bias) {
        *x = T::c(*s);
    }
    d
}
