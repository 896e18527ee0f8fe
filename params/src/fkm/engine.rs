//! A trained model as a forward-kinematics engine at a chosen arithmetic:
//! the host's f64 inference, the core's f32 code (what a Cortex-M4F runs),
//! or the core's integer-only path (MLP and ANFIS models; lengths rounded
//! to the micrometre, angles in microradians). `host kin fk --engine FILE
//! --precision f64|f32|fixed` and the control loop of `firmware-sim
//! --fk FILE.fkm` evaluate through it.

use super::model::{Model, Network};
use super::{ModelError, Result};
use shoulder_core::learned::fixed::{FixedLearnedFk, FixedNetwork};
use shoulder_core::learned::fixed_mlp_n::FixedMlpN;
use shoulder_core::learned::LearnedEstimate;
use shoulder_core::learned::{fixed_anfis, LearnedFk, LearnedStatus, Network as CoreNetwork};
use shoulder_core::{LegLengths, Pose, Real};

/// The arithmetic an engine computes in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Precision {
    /// Double precision (the host's inference).
    F64,
    /// Single precision, through the core's code.
    F32,
    /// The core's integer-only path: lengths in um, angles in urad.
    Fixed,
}

impl Precision {
    /// `f64`, `f32`, `fixed`.
    pub fn as_str(self) -> &'static str {
        match self {
            Precision::F64 => "f64",
            Precision::F32 => "f32",
            Precision::Fixed => "fixed",
        }
    }
}

type Run = Box<dyn Fn(&[f64; 4]) -> ([f64; 3], LearnedStatus)>;

/// A model ready to evaluate at one [`Precision`].
pub struct LearnedEngine {
    precision: Precision,
    run: Run,
}

impl std::fmt::Debug for LearnedEngine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LearnedEngine")
            .field("precision", &self.precision)
            .finish_non_exhaustive()
    }
}

impl LearnedEngine {
    /// The engine of `model` in `precision`; an error if the model has no
    /// such path (an integer path exists for MLP and ANFIS models) or does
    /// not fit it (the quantiser's range proof fails).
    pub fn new(model: &Model, precision: Precision) -> Result<Self> {
        let run: Run = match precision {
            Precision::F64 => {
                let m = model.clone();
                Box::new(move |l| m.predict(l))
            }
            Precision::F32 => match &model.network {
                Network::Mlp { .. } => f32_run(model.to_core_mlp_any::<f32>()?),
                Network::Pnn { .. } => f32_run(model.to_core_pnn_any::<f32>()?),
                Network::Anfis { .. } => f32_run(model.to_core_anfis::<f32>()?),
                Network::Rbf { .. } => f32_run(rbf_any::<f32>(model)?),
            },
            Precision::Fixed => match &model.network {
                Network::Mlp { .. } => fixed_run(fixed_mlp(model)?),
                Network::Anfis { .. } => {
                    let f = fixed_anfis::quantize::anfis(&model.to_core_anfis::<f64>()?).map_err(
                        |e| {
                            ModelError::Unsupported(format!(
                                "integer path: the model does not fit: {e:?}"
                            ))
                        },
                    )?;
                    fixed_run(Box::new(f))
                }
                // Not named after one option: `host kin fk --precision fixed`,
                // `host run --fixed-point` and `firmware-sim --fixed-point` all
                // end here.
                _ => {
                    return Err(ModelError::Unsupported(format!(
                        "integer (fixed-point) arithmetic: the integer path exists for MLP and \
                         ANFIS models, not `{}`",
                        model.describe()
                    )))
                }
            },
        };
        Ok(LearnedEngine { precision, run })
    }

    /// The arithmetic of this engine.
    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// [`LearnedEngine::eval`] in the caller's scalar, as the core's
    /// [`LearnedEstimate`] (what `Controller::update_learned` takes). The
    /// lengths reach the engine as f64 (exact from f32), so an f32 engine
    /// behind an f32 controller sees the controller's values.
    pub fn estimate<T: Real>(&self, lengths: &LegLengths<T>) -> LearnedEstimate<T> {
        let (th, status) = self.eval(&lengths.0.map(|v| v.to_f64()));
        LearnedEstimate {
            pose: Pose::new(T::c(th[0]), T::c(th[1]), T::c(th[2])),
            status,
        }
    }

    /// This engine with the IK residual check folded into its status
    /// ([`shoulder_core::fk::vouch::vouch_estimate`], in f64, the model's
    /// geometry): an `ok` answer whose RMS leg residual exceeds `max_rms`
    /// (m; the default threshold is
    /// [`shoulder_core::fk::vouch::VOUCH_RMS`]) comes back
    /// [`LearnedStatus::Unvouched`], so a caller sees the answers the check
    /// cannot vouch for without running it. An error if the model's
    /// geometry is invalid or `max_rms` is not positive.
    pub fn checked(self, model: &Model, max_rms: f64) -> Result<Self> {
        if !(max_rms.is_finite() && max_rms > 0.0) {
            return Err(ModelError::arg(
                "--vouch-rms",
                "the residual threshold must be a positive length (m)",
            ));
        }
        let g = shoulder_core::Geometry::<f64>::new(&model.geometry.to_core())
            .map_err(|e| ModelError::Unsupported(format!("the model's geometry: {e}")))?;
        let inner = self.run;
        let run: Run = Box::new(move |l| {
            let (th, status) = inner(l);
            let est = LearnedEstimate {
                pose: Pose::new(th[0], th[1], th[2]),
                status,
            };
            let v = shoulder_core::fk::vouch::vouch_estimate(&g, &LegLengths(*l), &est, max_rms);
            (th, v.status)
        });
        Ok(LearnedEngine {
            precision: self.precision,
            run,
        })
    }

    /// The angles (rad) of four leg lengths (m), and their status. In f32
    /// the lengths are rounded to f32 first; in fixed point to the
    /// micrometre (a length beyond the i32 range of micrometres, 2147 m, is
    /// `InvalidInput`).
    pub fn eval(&self, lengths: &[f64; 4]) -> ([f64; 3], LearnedStatus) {
        (self.run)(lengths)
    }
}

fn f32_run<N: CoreNetwork<f32, 4, 3> + 'static>(m: LearnedFk<f32, N>) -> Run {
    Box::new(move |l| {
        let e = m.infer(&LegLengths(l.map(|v| v as f32)));
        (e.pose.to_array().map(f64::from), e.status)
    })
}

/// Largest length the integer path takes (um): the i32 range.
const MAX_UM: f64 = i32::MAX as f64;

fn fixed_run<N: FixedNetwork + 'static>(m: Box<FixedLearnedFk<N>>) -> Run {
    Box::new(move |l| {
        let um = l.map(|v| (v * 1e6).round());
        if um.iter().any(|v| !(v.abs() <= MAX_UM)) {
            return ([0.0; 3], LearnedStatus::InvalidInput);
        }
        let e = m.infer(&um.map(|v| v as i32));
        (e.theta_urad.map(|v| f64::from(v) * 1e-6), e.status)
    })
}

/// An RBF network of any number of centres in scalar `T`: the formula of
/// the core's [`shoulder_core::learned::rbf::Rbf`] (same Gaussian, same
/// [`Real::exp_nonpositive`]), the units summed in order rather than in the
/// core's SIMD lanes (so an f32 output may differ from the const-generic
/// core type's in the last bits).
#[derive(Debug, Clone, PartialEq)]
pub struct RbfAny<T> {
    /// Centres, each of 4 normalised inputs.
    pub centres: Vec<[T; 4]>,
    /// Spread (normalised units).
    pub spread: T,
    /// Output weights, 3 rows of one weight per centre.
    pub weights: [Vec<T>; 3],
    /// Affine tail, one row of 4 per output.
    pub linear: [[T; 4]; 3],
    /// Output biases.
    pub bias: [T; 3],
}

impl<T: Real> CoreNetwork<T, 4, 3> for RbfAny<T> {
    fn evaluate(&self, x: &[T; 4]) -> [T; 3] {
        let k = -T::c(core::f64::consts::LN_2) / (self.spread * self.spread);
        let mut y = self.bias;
        for (yk, row) in y.iter_mut().zip(&self.linear) {
            for (l, xi) in row.iter().zip(x) {
                *yk += *l * *xi;
            }
        }
        for (j, c) in self.centres.iter().enumerate() {
            let mut d2 = T::zero();
            for (xi, ci) in x.iter().zip(c) {
                let d = *xi - *ci;
                d2 += d * d;
            }
            let phi = (k * d2).exp_nonpositive();
            for (yk, w) in y.iter_mut().zip(&self.weights) {
                *yk += w.get(j).copied().unwrap_or_else(T::zero) * phi;
            }
        }
        y
    }
    fn parameter_count(&self) -> usize {
        self.centres.len() * 7 + 16
    }
}

/// The RBF network of `model` as [`RbfAny`] behind the core's
/// [`LearnedFk`] (its normalisation and domain rules).
pub fn rbf_any<T: Real>(model: &Model) -> Result<LearnedFk<T, RbfAny<T>>> {
    let Network::Rbf {
        spread,
        centres,
        weights,
        linear,
        bias,
    } = &model.network
    else {
        return Err(ModelError::Unsupported(format!(
            "`{}` is not an RBF network",
            model.describe()
        )));
    };
    let row4 =
        |r: &[f64]| -> [T; 4] { core::array::from_fn(|i| T::c(r.get(i).copied().unwrap_or(0.0))) };
    let net = RbfAny {
        centres: centres.iter().map(|c| row4(c)).collect(),
        spread: T::c(*spread),
        weights: core::array::from_fn(|k| {
            weights
                .get(k)
                .map(|w| w.iter().map(|v| T::c(*v)).collect())
                .unwrap_or_default()
        }),
        linear: core::array::from_fn(|k| linear.get(k).map_or([T::zero(); 4], |r| row4(r))),
        bias: core::array::from_fn(|k| T::c(bias.get(k).copied().unwrap_or(0.0))),
    };
    let c = model.core_scalings::<T>();
    Ok(LearnedFk {
        input: c.input,
        output: c.output,
        domain_margin: c.domain_margin,
        output_limit: c.output_limit,
        network: net,
    })
}

/// Widest hidden layer the runtime-shaped integer MLP takes.
pub const FIXED_MLP_CAP: usize = 64;

/// The integer path of an MLP model (any shape up to [`FIXED_MLP_CAP`]
/// units per hidden layer), range-proved; boxed (the capacity's arrays
/// are 17 kB).
pub fn fixed_mlp(model: &Model) -> Result<Box<FixedLearnedFk<FixedMlpN<FIXED_MLP_CAP>>>> {
    let Network::Mlp { activation, layers } = &model.network else {
        return Err(ModelError::Unsupported(format!(
            "`{}` is not an MLP",
            model.describe()
        )));
    };
    let sizes = model.hidden_sizes();
    if sizes.iter().any(|&h| h > FIXED_MLP_CAP) {
        return Err(ModelError::Unsupported(format!(
            "integer path: hidden layers of at most {FIXED_MLP_CAP} units (the model has {sizes:?})"
        )));
    }
    let hidden = [
        sizes.first().copied().unwrap_or(0),
        sizes.get(1).copied().unwrap_or(0),
    ];
    let fail = |e| ModelError::Unsupported(format!("integer path: the model does not fit: {e:?}"));
    let net = FixedMlpN::quantize(
        activation.to_core(),
        hidden,
        1.0 + model.domain_margin,
        |l, j, i| match i {
            Some(i) => layers[l].weights[j][i],
            None => layers[l].bias[j],
        },
    )
    .map_err(fail)?;
    let scalings = model.core_scalings::<f64>();
    let fixed =
        shoulder_core::learned::fixed::quantize::with_scalings(&scalings, net).map_err(fail)?;
    Ok(Box::new(fixed))
}
