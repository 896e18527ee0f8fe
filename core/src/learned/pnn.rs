//! Polynomial neural networks in the GMDH paradigm (Oh and Pedrycz 2002;
//! seed 000 §IV.C): layers of partial descriptions (PDs), each a polynomial
//! of two inputs (the paper's) or three (Oh and Pedrycz's nodes with more
//! inputs), kept after pruning as a flat, topologically ordered list.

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
    /// Three inputs, full quadratic: `c0 + c1 x1 + c2 x2 + c3 x3 + c4 x1^2 +
    /// c5 x2^2 + c6 x3^2 + c7 x1 x2 + c8 x1 x3 + c9 x2 x3` (10 terms).
    Triquadratic,
    /// Three inputs, full cubic: the triquadratic terms `+ c10 x1^3 + c11
    /// x2^3 + c12 x3^3 + c13 x1^2 x2 + c14 x1^2 x3 + c15 x1 x2^2 + c16 x2^2 x3
    /// + c17 x1 x3^2 + c18 x2 x3^2 + c19 x1 x2 x3` (20 terms).
    Tricubic,
}

/// Most coefficients of a partial description (a [`PdKind::Tricubic`]).
pub const PD_TERMS: usize = 20;

impl PdKind {
    /// Number of coefficients.
    pub const fn terms(self) -> usize {
        match self {
            PdKind::Bilinear => 3,
            PdKind::Biquadratic => 6,
            PdKind::Bicubic => 10,
            PdKind::Triquadratic => 10,
            PdKind::Tricubic => 20,
        }
    }

    /// Number of inputs (2, or 3 for [`PdKind::Triquadratic`] and
    /// [`PdKind::Tricubic`]).
    pub const fn arity(self) -> usize {
        match self {
            PdKind::Triquadratic | PdKind::Tricubic => 3,
            _ => 2,
        }
    }

    /// The monomials of the inputs `x` (`x[2]` unused by the two-input
    /// kinds), in the order of the coefficients.
    #[inline]
    pub fn monomials_of<T: Real>(self, x: [T; 3]) -> [T; PD_TERMS] {
        match self {
            PdKind::Triquadratic | PdKind::Tricubic => {
                let [a, b, c] = x;
                let mut m = [T::zero(); PD_TERMS];
                let (aa, bb, cc) = (a * a, b * b, c * c);
                let (ab, ac, bc) = (a * b, a * c, b * c);
                m[..10].copy_from_slice(&[T::one(), a, b, c, aa, bb, cc, ab, ac, bc]);
                if self == PdKind::Tricubic {
                    m[10..].copy_from_slice(&[
                        aa * a,
                        bb * b,
                        cc * c,
                        aa * b,
                        aa * c,
                        ab * b,
                        bb * c,
                        ac * c,
                        bc * c,
                        ab * c,
                    ]);
                }
                m
            }
            _ => self.monomials(x[0], x[1]),
        }
    }

    /// The monomials of a two-input kind `[1, x1, x2, x1^2, x2^2, x1 x2,
    /// x1^3, x2^3, x1^2 x2, x1 x2^2]` (the unused tail is zero for the lower
    /// kinds; a three-input kind gives its bicubic terms here, use
    /// [`PdKind::monomials_of`]).
    #[inline]
    pub fn monomials<T: Real>(self, x1: T, x2: T) -> [T; PD_TERMS] {
        let mut m = [T::zero(); PD_TERMS];
        m[0] = T::one();
        m[1] = x1;
        m[2] = x2;
        if self.terms() >= 6 {
            m[3] = x1 * x1;
            m[4] = x2 * x2;
            m[5] = x1 * x2;
        }
        if self.terms() >= 10 {
            // (the three-input kinds' cubic terms are in `monomials_of`)
            m[6] = m[3] * x1;
            m[7] = m[4] * x2;
            m[8] = m[3] * x2;
            m[9] = x1 * m[4];
        }
        m
    }

    /// The polynomial with coefficients `c` (in the order of
    /// [`PdKind::monomials_of`]) at the inputs `x`, written out per kind
    /// (no monomial array: the paper's two-input kinds cost only their own
    /// terms).
    #[inline]
    pub fn evaluate<T: Real>(self, c: &[T; PD_TERMS], x: [T; 3]) -> T {
        let [a, b, d] = x;
        match self {
            PdKind::Bilinear => c[0] + c[1] * a + c[2] * b,
            PdKind::Biquadratic | PdKind::Bicubic => {
                let (aa, bb) = (a * a, b * b);
                let q = c[0] + c[1] * a + c[2] * b + c[3] * aa + c[4] * bb + c[5] * a * b;
                if self == PdKind::Bicubic {
                    q + (c[6] * a + c[8] * b) * aa + (c[7] * b + c[9] * a) * bb
                } else {
                    q
                }
            }
            PdKind::Triquadratic | PdKind::Tricubic => {
                let (aa, bb, dd) = (a * a, b * b, d * d);
                let (ab, ad, bd) = (a * b, a * d, b * d);
                let q = c[0]
                    + c[1] * a
                    + c[2] * b
                    + c[3] * d
                    + c[4] * aa
                    + c[5] * bb
                    + c[6] * dd
                    + c[7] * ab
                    + c[8] * ad
                    + c[9] * bd;
                if self == PdKind::Tricubic {
                    q + (c[10] * a + c[13] * b + c[14] * d) * aa
                        + (c[11] * b + c[15] * a + c[16] * d) * bb
                        + (c[12] * d + c[17] * a + c[18] * b) * dd
                        + c[19] * ab * d
                } else {
                    q
                }
            }
        }
    }

    /// A short machine-readable name.
    pub fn as_str(self) -> &'static str {
        match self {
            PdKind::Bilinear => "bilinear",
            PdKind::Biquadratic => "biquadratic",
            PdKind::Bicubic => "bicubic",
            PdKind::Triquadratic => "triquadratic",
            PdKind::Tricubic => "tricubic",
        }
    }
}

/// One partial description.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PdNode<T> {
    /// Its inputs (the first [`PdKind::arity`] are used): index `k < n_in` is
    /// network input `k`, `k >= n_in` the output of node `k - n_in` (always
    /// an earlier node); `n_in` is 4 plus the engineered inputs.
    pub inputs: [u8; 3],
    /// Its polynomial.
    pub kind: PdKind,
    /// Coefficients of [`PdKind::monomials_of`] (unused ones zero).
    pub coeffs: [T; PD_TERMS],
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

/// An engineered network input: `bias + sum_i (linear_i x_i + square_i x_i^2)`
/// of the four normalised lengths `x`. With the lengths' scaling folded in,
/// this is any affine function of the squared leg lengths, for example the
/// closed form's end-point coordinates `P1x, P1y, P2x, P2y` (see
/// `docs/kinematics.md`), which are affine in `l_i^2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Feature<T> {
    /// Constant term.
    pub bias: T,
    /// Coefficients of `x_i`.
    pub linear: [T; 4],
    /// Coefficients of `x_i^2`.
    pub square: [T; 4],
}

impl<T: Real> Feature<T> {
    /// The feature's value at the normalised lengths `x`.
    #[inline]
    pub fn eval(&self, x: &[T; 4]) -> T {
        let mut y = self.bias;
        for i in 0..4 {
            y += (self.linear[i] + self.square[i] * x[i]) * x[i];
        }
        y
    }
}

/// Evaluates a node list on the four normalised lengths (node input
/// `k < 4` is length `k`), see [`eval_nodes_on`].
pub fn eval_nodes<T: Real>(nodes: &[PdNode<T>], x: &[T; 4], scratch: &mut [T]) -> T {
    eval_nodes_on(nodes, x, scratch)
}

/// Evaluates a node list (the last node is the output) on the network
/// inputs `inputs` (node input `k < inputs.len()` is `inputs[k]`, `k >=
/// inputs.len()` the output of node `k - inputs.len()`), with `scratch` for
/// the node outputs (`scratch.len() >= nodes.len()`; extra nodes are
/// ignored). Nodes whose inputs are out of order read zero: a malformed
/// network gives a finite value. No allocation, so the same code serves a
/// fixed-size [`Pnn`] and a host's growable list.
pub fn eval_nodes_on<T: Real>(nodes: &[PdNode<T>], inputs: &[T], scratch: &mut [T]) -> T {
    let lim = T::c(NODE_LIMIT);
    let n_in = inputs.len();
    let n_nodes = nodes.len().min(scratch.len());
    for n in 0..n_nodes {
        let node = &nodes[n];
        let read = |k: u8| -> T {
            let k = k as usize;
            if k < n_in {
                inputs[k]
            } else if k - n_in < n {
                scratch[k - n_in]
            } else {
                T::zero()
            }
        };
        let y = node.kind.evaluate(
            &node.coeffs,
            [
                read(node.inputs[0]),
                read(node.inputs[1]),
                read(node.inputs[2]),
            ],
        );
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

/// Most engineered inputs ([`Feature`]) a [`PnnFk`] uses; more are ignored.
pub const MAX_FEATURES: usize = 8;

/// Three PNNs, one per angle (each its own structure, as in seed 000), on
/// the four lengths followed by `F` engineered inputs (`F = 0`: the paper's
/// PNN on the lengths alone).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PnnFk<T, const NX: usize, const NY: usize, const NZ: usize, const F: usize = 0> {
    /// Engineered inputs, network inputs `4..4 + F`.
    pub features: [Feature<T>; F],
    /// Network of theta_x.
    pub x: Pnn<T, NX>,
    /// Network of theta_y.
    pub y: Pnn<T, NY>,
    /// Network of theta_z.
    pub z: Pnn<T, NZ>,
}

impl<T: Real, const N: usize> Pnn<T, N> {
    /// Evaluates the network on `inputs` (lengths then features), see
    /// [`eval_nodes_on`].
    pub fn eval_on(&self, inputs: &[T]) -> T {
        let mut scratch = [T::zero(); N];
        eval_nodes_on(&self.nodes, inputs, &mut scratch)
    }
}

impl<T: Real, const NX: usize, const NY: usize, const NZ: usize, const F: usize> Network<T, 4, 3>
    for PnnFk<T, NX, NY, NZ, F>
{
    fn evaluate(&self, x: &[T; 4]) -> [T; 3] {
        let mut inputs = [T::zero(); 4 + MAX_FEATURES];
        inputs[..4].copy_from_slice(x);
        let n = F.min(MAX_FEATURES);
        for (v, f) in inputs[4..4 + n].iter_mut().zip(self.features.iter()) {
            *v = f.eval(x);
        }
        let inputs = &inputs[..4 + n];
        [
            self.x.eval_on(inputs),
            self.y.eval_on(inputs),
            self.z.eval_on(inputs),
        ]
    }
    fn parameter_count(&self) -> usize {
        self.x.parameter_count()
            + self.y.parameter_count()
            + self.z.parameter_count()
            + 9 * F.min(MAX_FEATURES)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_layer_network_composes() {
        // node0 = x0 * x1 (biquadratic), node1 = node0 + x2^3 (bicubic).
        let mut c0 = [0.0f64; PD_TERMS];
        c0[5] = 1.0;
        let mut c1 = [0.0f64; PD_TERMS];
        c1[1] = 1.0;
        c1[7] = 1.0;
        let net = Pnn {
            nodes: [
                PdNode {
                    inputs: [0, 1, 0],
                    kind: PdKind::Biquadratic,
                    coeffs: c0,
                },
                PdNode {
                    inputs: [4, 2, 0],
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
        let mut c = [0.0f64; PD_TERMS];
        c[6] = 1e300;
        let net = Pnn {
            nodes: [PdNode {
                inputs: [0, 0, 0],
                kind: PdKind::Bicubic,
                coeffs: c,
            }],
        };
        assert_eq!(net.eval(&[1.0, 0.0, 0.0, 0.0]), NODE_LIMIT);
        assert_eq!(net.eval(&[f64::MAX, 0.0, 0.0, 0.0]), 0.0);
    }

    /// A tricubic node is the full cubic of its three inputs: with
    /// coefficients `1..=20` it equals the polynomial written out term by
    /// term in the documented order, and its 20 monomials are linearly
    /// independent (no term is missing or doubled: their matrix over 20
    /// random points has full rank).
    #[test]
    fn tricubic_is_the_full_cubic_of_three_inputs() {
        let mut c = [0.0f64; PD_TERMS];
        for (i, v) in c.iter_mut().enumerate() {
            *v = (i + 1) as f64;
        }
        let net = Pnn {
            nodes: [PdNode {
                inputs: [1, 3, 2],
                kind: PdKind::Tricubic,
                coeffs: c,
            }],
        };
        let x = [0.9, 0.3, -0.7, 0.45];
        let (a, b, d) = (x[1], x[3], x[2]);
        let want = 1.0
            + 2.0 * a
            + 3.0 * b
            + 4.0 * d
            + 5.0 * a * a
            + 6.0 * b * b
            + 7.0 * d * d
            + 8.0 * a * b
            + 9.0 * a * d
            + 10.0 * b * d
            + 11.0 * a * a * a
            + 12.0 * b * b * b
            + 13.0 * d * d * d
            + 14.0 * a * a * b
            + 15.0 * a * a * d
            + 16.0 * a * b * b
            + 17.0 * b * b * d
            + 18.0 * a * d * d
            + 19.0 * b * d * d
            + 20.0 * a * b * d;
        let got = net.eval(&x);
        // The clamp would hide the value: check the raw polynomial first.
        let raw: f64 = PdKind::Tricubic
            .monomials_of([a, b, d])
            .iter()
            .zip(&c)
            .map(|(m, c)| m * c)
            .sum();
        assert!((raw - want).abs() < 1e-12, "{raw} vs {want}");
        assert!((got - want.clamp(-NODE_LIMIT, NODE_LIMIT)).abs() < 1e-12);
        let mut next = crate::noise::lcg_uniform(7);
        let mut m = nalgebra::SMatrix::<f64, 20, 20>::zeros();
        for r in 0..20 {
            let row = PdKind::Tricubic.monomials_of([next(), next(), next()]);
            for (j, v) in row.iter().enumerate() {
                m[(r, j)] = *v;
            }
        }
        let sv = m.singular_values();
        let (hi, lo) = (sv.max(), sv.min());
        assert!(lo > 1e-9 * hi, "rank-deficient: {lo} of {hi}");
        assert_eq!(
            (PdKind::Tricubic.terms(), PdKind::Tricubic.arity()),
            (20, 3)
        );
    }

    /// The written-out polynomial of every kind equals the sum of its
    /// coefficients times [`PdKind::monomials_of`] (two separate codings of
    /// the same terms), at random inputs and coefficients.
    #[test]
    fn evaluate_matches_the_monomials_for_every_kind() {
        let mut next = crate::noise::lcg_uniform(11);
        let kinds = [
            PdKind::Bilinear,
            PdKind::Biquadratic,
            PdKind::Bicubic,
            PdKind::Triquadratic,
            PdKind::Tricubic,
        ];
        for kind in kinds {
            for _ in 0..200 {
                let mut c = [0.0f64; PD_TERMS];
                for v in c.iter_mut().take(kind.terms()) {
                    *v = next();
                }
                let x = [next(), next(), next()];
                let want: f64 = kind
                    .monomials_of(x)
                    .iter()
                    .zip(&c)
                    .map(|(m, c)| m * c)
                    .sum();
                let got = kind.evaluate(&c, x);
                assert!(
                    (got - want).abs() < 1e-13,
                    "{}: {got} vs {want}",
                    kind.as_str()
                );
            }
        }
    }
}
