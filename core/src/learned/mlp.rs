//! Multilayer perceptrons with one or two hidden layers and linear outputs.

use super::Network;
use crate::real::Real;

/// Hidden-unit transfer function.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    /// Hyperbolic tangent (MATLAB `tansig`), range `(-1, 1)`.
    Tanh,
    /// Logistic sigmoid `1 / (1 + exp(-x))` (MATLAB `logsig`), range `(0, 1)`.
    Logistic,
}

impl Activation {
    /// Applies the function; finite for every finite input (and saturates for
    /// infinite ones).
    #[inline]
    pub fn apply<T: Real>(self, x: T) -> T {
        match self {
            Activation::Tanh => x.tanh(),
            Activation::Logistic => T::one() / (T::one() + (-x).exp()),
        }
    }

    /// A short machine-readable name: `tanh` or `logistic`.
    pub fn as_str(self) -> &'static str {
        match self {
            Activation::Tanh => "tanh",
            Activation::Logistic => "logistic",
        }
    }
}

/// A fully connected layer `y = W x + b` (no activation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dense<T, const IN: usize, const OUT: usize> {
    /// Weights, one row per output: `weights[j][i]` connects input `i` to
    /// output `j`.
    pub weights: [[T; IN]; OUT],
    /// Biases, one per output.
    pub bias: [T; OUT],
}

impl<T: Real, const IN: usize, const OUT: usize> Dense<T, IN, OUT> {
    /// `W x + b`.
    #[inline]
    pub fn affine(&self, x: &[T; IN]) -> [T; OUT] {
        let mut y = self.bias;
        for (yj, row) in y.iter_mut().zip(&self.weights) {
            let mut acc = *yj;
            for (w, xi) in row.iter().zip(x) {
                acc += *w * *xi;
            }
            *yj = acc;
        }
        y
    }

    /// `activation(W x + b)`.
    #[inline]
    pub fn activated(&self, x: &[T; IN], activation: Activation) -> [T; OUT] {
        let mut y = self.affine(x);
        for v in y.iter_mut() {
            *v = activation.apply(*v);
        }
        y
    }

    /// Weights plus biases: `OUT * (IN + 1)`.
    pub const fn parameter_count(&self) -> usize {
        OUT * (IN + 1)
    }
}

/// An `I`-`H`-`O` perceptron: one hidden layer, linear outputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mlp1<T, const I: usize, const H: usize, const O: usize> {
    /// Transfer function of the hidden units.
    pub activation: Activation,
    /// Input to hidden layer.
    pub hidden: Dense<T, I, H>,
    /// Hidden to output layer (linear).
    pub output: Dense<T, H, O>,
}

impl<T: Real, const I: usize, const H: usize, const O: usize> Network<T, I, O>
    for Mlp1<T, I, H, O>
{
    #[inline]
    fn evaluate(&self, x: &[T; I]) -> [T; O] {
        let h = self.hidden.activated(x, self.activation);
        self.output.affine(&h)
    }
    fn parameter_count(&self) -> usize {
        self.hidden.parameter_count() + self.output.parameter_count()
    }
}

/// An `I`-`H1`-`H2`-`O` perceptron: two hidden layers (same transfer
/// function), linear outputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mlp2<T, const I: usize, const H1: usize, const H2: usize, const O: usize> {
    /// Transfer function of the hidden units of both layers.
    pub activation: Activation,
    /// Input to first hidden layer.
    pub hidden1: Dense<T, I, H1>,
    /// First to second hidden layer.
    pub hidden2: Dense<T, H1, H2>,
    /// Second hidden to output layer (linear).
    pub output: Dense<T, H2, O>,
}

impl<T: Real, const I: usize, const H1: usize, const H2: usize, const O: usize> Network<T, I, O>
    for Mlp2<T, I, H1, H2, O>
{
    #[inline]
    fn evaluate(&self, x: &[T; I]) -> [T; O] {
        let h1 = self.hidden1.activated(x, self.activation);
        let h2 = self.hidden2.activated(&h1, self.activation);
        self.output.affine(&h2)
    }
    fn parameter_count(&self) -> usize {
        self.hidden1.parameter_count()
            + self.hidden2.parameter_count()
            + self.output.parameter_count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_hidden_layer_matches_hand_computation() {
        let net = Mlp1::<f64, 2, 2, 1> {
            activation: Activation::Tanh,
            hidden: Dense {
                weights: [[1.0, -2.0], [0.5, 0.25]],
                bias: [0.1, -0.3],
            },
            output: Dense {
                weights: [[2.0, -1.0]],
                bias: [0.7],
            },
        };
        let x = [0.3, -0.4];
        let h0 = (0.1f64 + 0.3 + 0.8).tanh();
        let h1 = (-0.3f64 + 0.15 - 0.1).tanh();
        let expect = 0.7 + 2.0 * h0 - h1;
        assert!((net.evaluate(&x)[0] - expect).abs() < 1e-15);
        assert_eq!(net.parameter_count(), 9);
    }

    #[test]
    fn logistic_is_bounded_and_finite() {
        for x in [-1e30f32, -100.0, 0.0, 100.0, 1e30, f32::INFINITY] {
            let y = Activation::Logistic.apply(x);
            assert!((0.0..=1.0).contains(&y), "{x} -> {y}");
        }
        assert!((Activation::Logistic.apply(0.0f64) - 0.5).abs() < 1e-15);
    }

    #[test]
    fn two_hidden_layers_compose() {
        let net = Mlp2::<f64, 1, 1, 1, 1> {
            activation: Activation::Logistic,
            hidden1: Dense {
                weights: [[2.0]],
                bias: [0.0],
            },
            hidden2: Dense {
                weights: [[-1.0]],
                bias: [0.5],
            },
            output: Dense {
                weights: [[3.0]],
                bias: [-1.0],
            },
        };
        let s = |v: f64| 1.0 / (1.0 + (-v).exp());
        let expect = -1.0 + 3.0 * s(0.5 - s(2.0 * 0.2));
        assert!((net.evaluate(&[0.2])[0] - expect).abs() < 1e-15);
        assert_eq!(net.parameter_count(), 6);
    }
}
