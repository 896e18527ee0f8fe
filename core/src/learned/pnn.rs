//! Polynomial neural networks in the GMDH paradigm (Oh and Pedrycz 2002;
//! seed 000 §IV.C): layers of partial descriptions (PDs), each a polynomial
//! of two inputs, kept after pruning as a flat, topologically ordered list.

// Index loops mirror the formulas (rules, inputs, functions).
#![allow(clippy::needless_range_loop)]

use super::Network;
use crate::real::Real;

/// The polynomial of a partial description (seed 000 §IV.C).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PdKind {
    /// `c0 + c1 x1 + c2 x2` (3 terms).
    Bilinear,
    /// Bilinear `+ c3 x1^2 + c4 x2^2 + c5 x1 x2` (6 terms).
    Biquadratic,
    /// Biquadratic `+ c6 x1^3 + c7 x2^3 + c8 x1^2 x2 + c9 x1 x2^2` (10 terms).
    Bicubic,
}

impl PdKind {
    /// Number of coefficients.
    pub const fn terms(self) -> usize {
        match self {
            PdKind::Bilinear => 3,
            PdKind::Biquadratic => 6,
            PdKind::Bicubic => 10,
        }
    }

    /// The monomials `[1, x1, x2, x1^2, x2^2, x1 x2, x1^3, x2^3, x1^2 x2,
    /// x1 x2^2]` (the unused tail is zero for the lower kinds).
    #[inline]
    pub fn monomials<T: Real>(self, x1: T, x2: T) -> [T; 10] {
        let mut m = [T::zero(); 10];
        m[0] = T::one();
        m[1] = x1;
        m[2] = x2;
        if self.terms() >= 6 {
            m[3] = x1 * x1;
            m[4] = x2 * x2;
            m[5] = x1 * x2;
        }
        if self.terms() >= 10 {
            m[6] = m[3] * x1;
            m[7] = m[4] * x2;
            m[8] = m[3] * x2;
            m[9] = x1 * m[4];
        }
        m
    }

    /// A short machine-readable name.
    pub fn as_str(self) -> &'static str {
        match self {
            PdKind::Bilinear => "bilinear",
            PdKind::Biquadratic => "biquadratic",
            PdKind::Bicubic => "bicubic",
        }
    }
}

/// One partial description.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PdNode<T> {
    /// Its two inputs: index `k < 4` is network input `k`, `k >= 4` the output
    /// of node `k - 4` (always an earlier node).
    pub inputs: [u8; 2],
    /// Its polynomial.
    pub kind: PdKind,
    /// Coefficients of [`PdKind::monomials`] (unused ones zero).
    pub coeffs: [T; 10],
}

/// Bound on every node output (normalised units): a polynomial of a
/// polynomial can grow fast outside the training data, so each node output
/// is clamped to `[-NODE_LIMIT, NODE_LIMIT]` (the training targets lie in
/// `[-1, 1]`). This also bounds the fixed-point ranges.
pub const NODE_LIMIT: f64 = 4.0;

/// A PNN of `N` nodes estimating one output; the last node is the output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pnn<T, const N: usize> {
    /// The nodes, each using only network inputs and earlier nodes.
    pub nodes: [PdNode<T>; N],
}

/// Evaluates a node list (the last node is the output) with `scratch` for
/// the node outputs (`scratch.len() >= nodes.len()`; extra nodes are
/// ignored). Nodes whose inputs are out of order read zero: a malformed
/// network gives a finite value. No allocation, so the same code serves a
/// fixed-size [`Pnn`] and a host's growable list.
pub fn eval_nodes<T: Real>(nodes: &[PdNode<T>], x: &[T; 4], scratch: &mut [T]) -> T {
    let lim = T::c(NODE_LIMIT);
    let n_nodes = nodes.len().min(scratch.len());
    for n in 0..n_nodes {
        let node = &nodes[n];
        let read = |k: u8| -> T {
            let k = k as usize;
            if k < 4 {
                x[k]
            } else if k - 4 < n {
                scratch[k - 4]
            } else {
                T::zero()
            }
        };
        let m = node
            .kind
            .monomials(read(node.inputs[0]), read(node.inputs[1]));
        let mut y = T::zero();
        for (c, v) in node.coeffs.iter().zip(m.iter()) {
            y += *c * *v;
        }
        scratch[n] = if y.finite() {
            y.max(-lim).min(lim)
        } else {
            T::zero()
        };
    }
    if n_nodes == 0 {
        T::zero()
    } else {
        scratch[n_nodes - 1]
    }
}

impl<T: Real, const N: usize> Pnn<T, N> {
    /// Evaluates the network (the last node's output), see [`eval_nodes`].
    pub fn eval(&self, x: &[T; 4]) -> T {
        let mut scratch = [T::zero(); N];
        eval_nodes(&self.nodes, x, &mut scratch)
    }

    /// Number of coefficients actually used.
    pub fn parameter_count(&self) -> usize {
        self.nodes.iter().map(|n| n.kind.terms()).sum()
    }
}

/// Three PNNs, one per angle (each its own structure, as in seed 000).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PnnFk<T, const NX: usize, const NY: usize, const NZ: usize> {
    /// Network of theta_x.
    pub x: Pnn<T, NX>,
    /// Network of theta_y.
    pub y: Pnn<T, NY>,
    /// Network of theta_z.
    pub z: Pnn<T, NZ>,
}

impl<T: Real, const NX: usize, const NY: usize, const NZ: usize> Network<T, 4, 3>
    for PnnFk<T, NX, NY, NZ>
{
    fn evaluate(&self, x: &[T; 4]) -> [T; 3] {
        [self.x.eval(x), self.y.eval(x), self.z.eval(x)]
    }
    fn parameter_count(&self) -> usize {
        self.x.parameter_count() + self.y.parameter_count() + self.z.parameter_count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_layer_network_composes() {
        // node0 = x0 * x1 (biquadratic), node1 = node0 + x2^3 (bicubic).
        let mut c0 = [0.0f64; 10];
        c0[5] = 1.0;
        let mut c1 = [0.0f64; 10];
        c1[1] = 1.0;
        c1[7] = 1.0;
        let net = Pnn {
            nodes: [
                PdNode {
                    inputs: [0, 1],
                    kind: PdKind::Biquadratic,
                    coeffs: c0,
                },
                PdNode {
                    inputs: [4, 2],
                    kind: PdKind::Bicubic,
                    coeffs: c1,
                },
            ],
        };
        let x = [0.5, -0.4, 0.3, 0.9];
        assert!((net.eval(&x) - (0.5 * -0.4 + 0.027)).abs() < 1e-15);
        assert_eq!(net.parameter_count(), 16);
    }

    #[test]
    fn outputs_are_clamped_and_finite() {
        let mut c = [0.0f64; 10];
        c[6] = 1e300;
        let net = Pnn {
            nodes: [PdNode {
                inputs: [0, 0],
                kind: PdKind::Bicubic,
                coeffs: c,
            }],
        };
        assert_eq!(net.eval(&[1.0, 0.0, 0.0, 0.0]), NODE_LIMIT);
        assert_eq!(net.eval(&[f64::MAX, 0.0, 0.0, 0.0]), 0.0);
    }
}
