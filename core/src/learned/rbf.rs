//! Gaussian radial-basis-function networks.

use super::Network;
use crate::real::Real;

/// An RBF network with `C` Gaussian units, an affine tail and linear
/// outputs:
///
/// `y_k = bias_k + sum_i linear[k][i] x_i
///        + sum_j weights[k][j] * exp(-ln 2 * |x - c_j|^2 / spread^2)`,
///
/// with centre `c_j = (centres[0][j], ..., centres[I-1][j])`.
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
    /// Unit centres in normalised input space, one row per input
    /// (structure of arrays: `centres[i][j]` is coordinate `i` of centre
    /// `j`), so that the distances of neighbouring units are computed
    /// lane by lane with SIMD.
    pub centres: [[T; C]; I],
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

/// Gaussian units evaluated together: a chunk's distances and
/// exponentials are independent lanes the compiler turns into SIMD.
const CHUNK: usize = 32;
/// Partial sums per output (the lanes of the output dot products).
const LANES: usize = 4;

impl<T: Real, const I: usize, const C: usize, const O: usize> Rbf<T, I, C, O> {
    /// Adds `w[k][j] phi_j` of the units `first..first + N` to `acc`, unit
    /// `j` to lane `j % LANES` (`N` a multiple of `LANES`).
    #[inline(always)]
    fn chunk<const N: usize>(&self, x: &[T; I], k: T, first: usize, acc: &mut [[T; LANES]; O]) {
        let mut phi = [T::zero(); N];
        for (xi, row) in x.iter().zip(&self.centres) {
            for (p, c) in phi.iter_mut().zip(&row[first..first + N]) {
                let d = *xi - *c;
                *p += d * d;
            }
        }
        for p in phi.iter_mut() {
            *p = (k * *p).exp_nonpositive();
        }
        for (a, row) in acc.iter_mut().zip(&self.weights) {
            for (w, p) in row[first..first + N]
                .chunks_exact(LANES)
                .zip(phi.chunks_exact(LANES))
            {
                for ((al, wl), pl) in a.iter_mut().zip(w).zip(p) {
                    *al += *wl * *pl;
                }
            }
        }
    }
}

impl<T: Real, const I: usize, const C: usize, const O: usize> Network<T, I, O> for Rbf<T, I, C, O> {
    /// Evaluates the network in chunks of 32 units. In `f32` the Gaussians use
    /// [`Real::exp_nonpositive`] (relative error <= 1e-6), so an output
    /// differs from the exact formula by at most `1e-6 sum_j |w_kj| phi_j`
    /// plus the `f32` rounding of the sums (tested against a plain
    /// evaluation in `core/tests/rbf_fast.rs`).
    #[inline]
    fn evaluate(&self, x: &[T; I]) -> [T; O] {
        let k = -T::c(core::f64::consts::LN_2) / (self.spread * self.spread);
        let mut acc = [[T::zero(); LANES]; O];
        let full = C - C % CHUNK;
        let mut first = 0;
        while first < full {
            self.chunk::<CHUNK>(x, k, first, &mut acc);
            first += CHUNK;
        }
        while first + LANES <= C {
            self.chunk::<LANES>(x, k, first, &mut acc);
            first += LANES;
        }
        // The last C % LANES units, one at a time.
        let mut tail = [T::zero(); O];
        for j in first..C {
            let mut d2 = T::zero();
            for (xi, row) in x.iter().zip(&self.centres) {
                let d = *xi - row[j];
                d2 += d * d;
            }
            let phi = (k * d2).exp_nonpositive();
            for (t, row) in tail.iter_mut().zip(&self.weights) {
                *t += row[j] * phi;
            }
        }
        let mut y = self.bias;
        for (((yk, row), a), t) in y.iter_mut().zip(&self.linear).zip(&acc).zip(&tail) {
            for (l, xi) in row.iter().zip(x) {
                *yk += *l * *xi;
            }
            // Pairwise sum of the lanes, then the remainder.
            let mut lanes = *a;
            let mut width = LANES;
            while width > 1 {
                width /= 2;
                for i in 0..width {
                    lanes[i] += lanes[i + width];
                }
            }
            *yk += lanes[0] + *t;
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
            centres: [[0.5], [-0.5]],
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
