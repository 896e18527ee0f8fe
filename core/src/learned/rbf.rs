//! Gaussian radial-basis-function networks.

use super::Network;
use crate::real::Real;

/// An RBF network with `C` Gaussian units, an affine tail and linear
/// outputs:
///
/// `y_k = bias_k + sum_i linear[k][i] x_i
///        + sum_j weights[k][j] * exp(-ln 2 * |x - centres[j]|^2 / spread^2)`.
///
/// The affine tail carries the near-linear trend of the map, so the Gaussian
/// weights only fit the curvature: they stay small, and f32 inference loses
/// no accuracy to cancelling large weights.
///
/// A unit's response is 0.5 at distance `spread` from its centre (the
/// convention of MATLAB's `newrb`, whose spread parameter seed 000's Table II
/// sweeps).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rbf<T, const I: usize, const C: usize, const O: usize> {
    /// Unit centres in normalised input space.
    pub centres: [[T; I]; C],
    /// Distance at which a unit's response falls to 0.5 (normalised units,
    /// > 0).
    pub spread: T,
    /// Output weights, one row per output.
    pub weights: [[T; C]; O],
    /// Affine tail, one row per output: `linear[k][i]` multiplies input `i`.
    pub linear: [[T; I]; O],
    /// Output biases.
    pub bias: [T; O],
}

impl<T: Real, const I: usize, const C: usize, const O: usize> Network<T, I, O> for Rbf<T, I, C, O> {
    #[inline]
    fn evaluate(&self, x: &[T; I]) -> [T; O] {
        let k = -T::c(core::f64::consts::LN_2) / (self.spread * self.spread);
        let mut y = self.bias;
        for (yk, row) in y.iter_mut().zip(&self.linear) {
            for (a, xi) in row.iter().zip(x) {
                *yk += *a * *xi;
            }
        }
        for (j, c) in self.centres.iter().enumerate() {
            let mut d2 = T::zero();
            for (xi, ci) in x.iter().zip(c) {
                let d = *xi - *ci;
                d2 += d * d;
            }
            let phi = (k * d2).exp();
            for (yk, row) in y.iter_mut().zip(&self.weights) {
                *yk += row[j] * phi;
            }
        }
        y
    }
    fn parameter_count(&self) -> usize {
        C * I + C * O + O * I + O + 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_response_is_half_at_spread() {
        let net = Rbf::<f64, 2, 1, 1> {
            centres: [[0.5, -0.5]],
            spread: 0.8,
            weights: [[1.0]],
            linear: [[0.0, 0.0]],
            bias: [0.0],
        };
        assert!((net.evaluate(&[0.5, -0.5])[0] - 1.0).abs() < 1e-15);
        assert!((net.evaluate(&[0.5, 0.3])[0] - 0.5).abs() < 1e-15);
        assert!((net.evaluate(&[1.3, -0.5])[0] - 0.5).abs() < 1e-15);
        assert_eq!(net.parameter_count(), 2 + 1 + 2 + 1 + 1);
        let tail = Rbf::<f64, 2, 1, 1> {
            linear: [[2.0, -1.0]],
            bias: [0.25],
            ..net
        };
        let far = [100.0, 50.0];
        assert!((tail.evaluate(&far)[0] - (0.25 + 200.0 - 50.0)).abs() < 1e-12);
    }
}
