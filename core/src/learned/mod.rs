//! Learned forward kinematics: allocation-free inference of trained networks.
//!
//! Seed 000 approximates the forward kinematics (four leg lengths to three
//! angles) with neural networks. The networks are trained on the host
//! (`shoulder-host`, `host fk train`); this module only evaluates them, with
//! fixed sizes (const generics), no allocation, in `f32` or `f64`:
//!
//! * [`mlp::Mlp1`], [`mlp::Mlp2`]: multilayer perceptrons with one or two
//!   hidden layers of [`mlp::Activation::Tanh`] or
//!   [`mlp::Activation::Logistic`] units and linear outputs;
//! * [`rbf::Rbf`]: a Gaussian radial-basis-function network.
//!
//! A network sees normalised values. [`LearnedFk`] wraps one with the input
//! and output scalings it was trained with ([`normalize::Scaling`]) and with a
//! domain check: lengths outside the box spanned by the training data (plus a
//! margin) are clamped into it, the estimate is computed from the clamped
//! values and flagged [`LearnedStatus::OutOfDomain`]; non-finite lengths give
//! the home pose flagged [`LearnedStatus::InvalidInput`]. The estimate is
//! always finite, never NaN.
//!
//! Activations use `libm` (`tanh`, `exp`) through [`Real`], except the
//! Gaussians of an `f32` [`rbf::Rbf`]: [`fast_exp::exp_nonpositive`], a
//! vectorisable polynomial with relative error <= 1e-6 (tested on every
//! `f32` of its range). No approximation library is involved.
//!
//! The evaluation harness's reference motion is
//! [`crate::trajectory::samples::fk_eval_state`].
//!
//! ```
//! use shoulder_core::learned::{mlp::{Activation, Dense, Mlp1}, normalize::Scaling,
//!     LearnedFk, LearnedStatus};
//! use shoulder_core::LegLengths;
//!
//! // A toy 4-2-3 network: theta_x follows the first leg, the others stay 0.
//! let net = Mlp1::<f32, 4, 2, 3> {
//!     activation: Activation::Tanh,
//!     hidden: Dense { weights: [[0.1, 0.0, 0.0, 0.0], [0.0; 4]], bias: [0.0; 2] },
//!     output: Dense { weights: [[10.0, 0.0], [0.0; 2], [0.0; 2]], bias: [0.0; 3] },
//! };
//! let fk = LearnedFk {
//!     input: Scaling { center: [0.28; 4], half_range: [0.12; 4] },
//!     output: Scaling { center: [0.0; 3], half_range: [0.5236; 3] },
//!     domain_margin: 0.05,
//!     output_limit: 0.6,
//!     network: net,
//! };
//! let est = fk.infer(&LegLengths([0.30, 0.28, 0.28, 0.28]));
//! assert_eq!(est.status, LearnedStatus::Ok);
//! let wild = fk.infer(&LegLengths([0.90, 0.28, 0.28, 0.28]));
//! assert_eq!(wild.status, LearnedStatus::OutOfDomain);
//! assert!(wild.pose.is_finite());
//! ```

pub mod anfis;
pub use crate::fast_exp;
pub mod fixed;
pub mod fixed_anfis;
pub mod fixed_mlp_n;
pub mod mlp;
pub mod normalize;
pub mod pnn;
pub mod rbf;
#[rustfmt::skip]
mod tables;

use crate::kinematics::{LegLengths, Pose};
use crate::real::Real;
use normalize::Scaling;

/// How far an estimate can be trusted, most severe last.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LearnedStatus {
    /// The lengths lie inside the training domain; the estimate is as good as
    /// the model.
    Ok,
    /// A length lies outside the training box (beyond the margin) or the
    /// estimated angle beyond [`LearnedFk::output_limit`]. The estimate was
    /// computed from lengths clamped into the box (and clamped to the output
    /// limit): finite, but an extrapolation.
    OutOfDomain,
    /// The answer fails the IK residual check
    /// ([`crate::fk::vouch::vouch_estimate`]): the legs of the estimated pose
    /// differ from the measured legs by more than the threshold (RMS), so
    /// the estimate may be off by more than the check's bound. Set only by a
    /// caller that runs the check ([`LearnedFk::infer`] does not).
    Unvouched,
    /// A length is NaN or infinite (or the network produced a non-finite
    /// value from corrupt weights). The pose is the home pose and means
    /// nothing.
    InvalidInput,
}

impl LearnedStatus {
    /// `true` for [`LearnedStatus::Ok`].
    pub fn is_ok(self) -> bool {
        self == LearnedStatus::Ok
    }
    /// A short machine-readable name: `ok`, `out_of_domain`, `unvouched`,
    /// `invalid_input`.
    pub fn as_str(self) -> &'static str {
        match self {
            LearnedStatus::Ok => "ok",
            LearnedStatus::OutOfDomain => "out_of_domain",
            LearnedStatus::Unvouched => "unvouched",
            LearnedStatus::InvalidInput => "invalid_input",
        }
    }
}

/// The result of one learned FK call: always a finite pose, plus its status.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearnedEstimate<T> {
    /// The estimated orientation (rad).
    pub pose: Pose<T>,
    /// Whether the estimate can be trusted.
    pub status: LearnedStatus,
}

/// A network mapping `I` normalised inputs to `O` normalised outputs.
pub trait Network<T: Real, const I: usize, const O: usize> {
    /// Evaluates the network.
    fn evaluate(&self, x: &[T; I]) -> [T; O];
    /// The number of trainable parameters (weights and biases, plus the
    /// centres of an RBF network).
    fn parameter_count(&self) -> usize;
}

/// A trained forward-kinematics model: normalisation, network, domain check.
///
/// All fields are public so that a model exported as Rust source
/// (`host fk export`) can be a `const` item.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearnedFk<T, N> {
    /// Leg lengths (m) to network inputs: `x = (l - center) / half_range`,
    /// so the training lengths map into `[-1, 1]`.
    pub input: Scaling<T, 4>,
    /// Network outputs to angles (rad): `theta = center + half_range * y`.
    pub output: Scaling<T, 3>,
    /// How far (in normalised units) an input may lie outside `[-1, 1]`
    /// before it is flagged [`LearnedStatus::OutOfDomain`] and clamped.
    pub domain_margin: T,
    /// Largest magnitude of an estimated angle (rad); beyond it the angle is
    /// clamped and flagged [`LearnedStatus::OutOfDomain`].
    pub output_limit: T,
    /// The network, in normalised units.
    pub network: N,
}

impl<T: Real, N: Network<T, 4, 3>> LearnedFk<T, N> {
    /// Estimates the orientation of four leg lengths (m).
    ///
    /// Never panics and never returns NaN; see [`LearnedStatus`].
    pub fn infer(&self, lengths: &LegLengths<T>) -> LearnedEstimate<T> {
        let invalid = LearnedEstimate {
            pose: Pose::home(),
            status: LearnedStatus::InvalidInput,
        };
        if !lengths.is_finite() {
            return invalid;
        }
        let mut status = LearnedStatus::Ok;
        let mut x = self.input.normalize(&lengths.0);
        let bound = T::one() + self.domain_margin;
        // A huge length normalises to +-infinity and is clamped like any
        // other out-of-domain value; NaN cannot arise from finite lengths and
        // a valid scaling (and would be caught on the output below).
        for xi in x.iter_mut() {
            if *xi > bound {
                *xi = bound;
                status = LearnedStatus::OutOfDomain;
            } else if *xi < -bound {
                *xi = -bound;
                status = LearnedStatus::OutOfDomain;
            }
        }
        let y = self.network.evaluate(&x);
        let mut theta = self.output.denormalize(&y);
        for t in theta.iter_mut() {
            if !t.finite() {
                return invalid;
            }
            if *t > self.output_limit {
                *t = self.output_limit;
                status = LearnedStatus::OutOfDomain;
            } else if *t < -self.output_limit {
                *t = -self.output_limit;
                status = LearnedStatus::OutOfDomain;
            }
        }
        LearnedEstimate {
            pose: Pose::new(theta[0], theta[1], theta[2]),
            status,
        }
    }

    /// The number of trainable parameters of the network.
    pub fn parameter_count(&self) -> usize {
        self.network.parameter_count()
    }
}
