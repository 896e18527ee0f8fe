//! A runtime-shaped integer MLP: one or two hidden layers of any width up to
//! a fixed capacity `CAP`, in fixed-size arrays (no allocation). The
//! const-generic [`FixedMlp1`](super::fixed::FixedMlp1) and
//! [`FixedMlp2`](super::fixed::FixedMlp2) are what firmware links for one
//! exported model; this one lets a host (or a bootloader reading a model
//! file) run the integer path of any MLP the trainer produces, with the same
//! arithmetic and the same range proof.

// Index loops mirror the formulas (rows, inputs).
#![allow(clippy::needless_range_loop)]

use super::fixed::{activate_q, shift_round, FixedNetwork, RangeError, ACC_LIMIT, VALUE_LIMIT};
use super::mlp::Activation;

/// A 4-`h1`(-`h2`)-3 perceptron in Q(`frac`), hidden widths at most `CAP`.
#[derive(Debug, Clone, PartialEq)]
pub struct FixedMlpN<const CAP: usize> {
    /// Fraction bits of every value.
    pub frac: u32,
    /// Hidden transfer function.
    pub activation: Activation,
    /// Hidden widths `[h1, h2]`; `h2 == 0` for one hidden layer.
    pub hidden: [usize; 2],
    /// First hidden layer, rows `..h1` used.
    pub w1: [[i32; 4]; CAP],
    /// Its biases.
    pub b1: [i32; CAP],
    /// Second hidden layer, rows `..h2` and columns `..h1` used.
    pub w2: [[i32; CAP]; CAP],
    /// Its biases.
    pub b2: [i32; CAP],
    /// Output layer, columns `..h_last` used.
    pub w_out: [[i32; CAP]; 3],
    /// Its biases.
    pub b_out: [i32; 3],
}

/// `W x + b` over the first `x.len()` columns of each row, in Q(`frac`),
/// accumulated in `i64` (the arithmetic of `FixedDense::affine`).
#[inline]
fn affine<const W: usize>(rows: &[[i32; W]], bias: &[i32], x: &[i32], frac: u32, out: &mut [i32]) {
    for ((y, row), b) in out.iter_mut().zip(rows).zip(bias) {
        let mut acc = (*b as i64) << frac;
        for (w, xi) in row[..x.len()].iter().zip(x) {
            acc += *w as i64 * *xi as i64;
        }
        *y = shift_round(acc, frac);
    }
}

/// Worst `|accumulator|` of the layer for inputs bounded by `x_max` (Q(`frac`))
/// over its first `fan_in` columns, and the largest output value it can
/// store; an error if either can overflow.
fn check<const W: usize>(
    rows: &[[i32; W]],
    bias: &[i32],
    fan_in: usize,
    x_max: i64,
    frac: u32,
    layer: u8,
) -> Result<(), RangeError> {
    let mut worst = 0i128;
    for (row, b) in rows.iter().zip(bias) {
        let mut s = (*b as i128).abs() << frac;
        for w in &row[..fan_in] {
            s += (*w as i128).abs() * x_max as i128;
        }
        worst = worst.max(s);
    }
    let out = (worst >> frac) + 1;
    if worst < ACC_LIMIT && out < VALUE_LIMIT {
        Ok(())
    } else {
        Err(RangeError::Layer { layer })
    }
}

impl<const CAP: usize> FixedMlpN<CAP> {
    /// A network of the given shape with every weight zero; an error if a
    /// width is 0 (first layer) or above `CAP`.
    pub fn zeros(
        activation: Activation,
        hidden: [usize; 2],
        frac: u32,
    ) -> Result<Self, RangeError> {
        if hidden[0] == 0 || hidden[0] > CAP || hidden[1] > CAP {
            return Err(RangeError::Layer { layer: 0 });
        }
        Ok(FixedMlpN {
            frac,
            activation,
            hidden,
            w1: [[0; 4]; CAP],
            b1: [0; CAP],
            w2: [[0; CAP]; CAP],
            b2: [0; CAP],
            w_out: [[0; CAP]; 3],
            b_out: [0; 3],
        })
    }

    /// Width of the last hidden layer.
    pub fn last_width(&self) -> usize {
        if self.hidden[1] == 0 {
            self.hidden[0]
        } else {
            self.hidden[1]
        }
    }

    /// Quantises a trained network: `param(layer, j, i)` is the weight from
    /// input `i` to unit `j` of layer `layer` (0, 1 hidden, the last the
    /// output layer), `i == None` its bias. Picks the largest `frac` (at
    /// most 28) for which every value and accumulator bound fits for inputs
    /// up to `x_max` (normalised), then proves it with
    /// [`FixedNetwork::check_ranges`].
    pub fn quantize(
        activation: Activation,
        hidden: [usize; 2],
        x_max: f64,
        param: impl Fn(usize, usize, Option<usize>) -> f64,
    ) -> Result<Self, RangeError> {
        let two = hidden[1] > 0;
        let fan_in = [4, hidden[0], if two { hidden[1] } else { hidden[0] }];
        let outs = [hidden[0], hidden[1], 3];
        let layers: &[usize] = if two { &[0, 1, 2] } else { &[0, 2] };
        // Largest |b| + sum |w| x_in of any layer (x_in = x_max for the
        // first, 1 after a bounded activation), and any |w|.
        let mut bound = x_max;
        for (n, &l) in layers.iter().enumerate() {
            let file_layer = n;
            let x_in = if l == 0 { x_max } else { 1.0 };
            for j in 0..outs[l] {
                let mut s = libm::fabs(param(file_layer, j, None));
                for i in 0..fan_in[l] {
                    let w = libm::fabs(param(file_layer, j, Some(i)));
                    s += w * x_in;
                    bound = bound.max(w);
                }
                bound = bound.max(s);
            }
        }
        if !bound.is_finite() {
            return Err(RangeError::Scaling);
        }
        let mut frac = 28u32;
        while frac > 8 && bound * (1u64 << frac) as f64 >= (1u64 << 30) as f64 {
            frac -= 1;
        }
        let q = |v: f64| super::fixed::quantize::q(v, frac);
        let mut net = Self::zeros(activation, hidden, frac)?;
        for (n, &l) in layers.iter().enumerate() {
            for j in 0..outs[l] {
                let b = q(param(n, j, None));
                for i in 0..fan_in[l] {
                    let w = q(param(n, j, Some(i)));
                    match l {
                        0 => net.w1[j][i] = w,
                        1 => net.w2[j][i] = w,
                        _ => net.w_out[j][i] = w,
                    }
                }
                match l {
                    0 => net.b1[j] = b,
                    1 => net.b2[j] = b,
                    _ => net.b_out[j] = b,
                }
            }
        }
        let x_q = super::fixed::quantize::q(x_max, frac) as i64;
        net.check_ranges(x_q)?;
        Ok(net)
    }
}

impl<const CAP: usize> FixedNetwork for FixedMlpN<CAP> {
    fn frac(&self) -> u32 {
        self.frac
    }

    fn evaluate(&self, x: &[i32; 4]) -> [i32; 3] {
        let f = self.frac;
        let [n1, n2] = [self.hidden[0].min(CAP), self.hidden[1].min(CAP)];
        let mut h1 = [0i32; CAP];
        affine(&self.w1[..n1], &self.b1[..n1], x, f, &mut h1[..n1]);
        for v in &mut h1[..n1] {
            *v = activate_q(self.activation, *v, f);
        }
        let mut y = [0i32; 3];
        if n2 == 0 {
            affine(&self.w_out, &self.b_out, &h1[..n1], f, &mut y);
        } else {
            let mut h2 = [0i32; CAP];
            affine(&self.w2[..n2], &self.b2[..n2], &h1[..n1], f, &mut h2[..n2]);
            for v in &mut h2[..n2] {
                *v = activate_q(self.activation, *v, f);
            }
            affine(&self.w_out, &self.b_out, &h2[..n2], f, &mut y);
        }
        y
    }

    fn check_ranges(&self, x_max: i64) -> Result<(), RangeError> {
        if !(8..=30).contains(&self.frac) {
            return Err(RangeError::FractionBits);
        }
        let [n1, n2] = self.hidden;
        if n1 == 0 || n1 > CAP || n2 > CAP {
            return Err(RangeError::Layer { layer: 0 });
        }
        let one = 1i64 << self.frac;
        check(&self.w1[..n1], &self.b1[..n1], 4, x_max, self.frac, 0)?;
        if n2 > 0 {
            check(&self.w2[..n2], &self.b2[..n2], n1, one, self.frac, 1)?;
            check(&self.w_out, &self.b_out, n2, one, self.frac, 2)?;
        } else {
            check(&self.w_out, &self.b_out, n1, one, self.frac, 1)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learned::fixed::FixedDense;
    use crate::learned::fixed::FixedMlp2;

    /// A 4-7-5-3 network through the runtime-shaped type and through the
    /// const-generic `FixedMlp2` (independent code): bit-identical outputs.
    #[test]
    fn runtime_shaped_matches_const_generic_bit_for_bit() {
        let mut r = crate::noise::lcg_uniform(3);
        let w: Vec<Vec<Vec<f64>>> = [(7, 4), (5, 7), (3, 5)]
            .iter()
            .map(|&(o, i)| {
                (0..o)
                    .map(|_| (0..=i).map(|_| 1.5 * r()).collect())
                    .collect()
            })
            .collect();
        let param = |l: usize, j: usize, i: Option<usize>| -> f64 {
            let row = &w[l][j];
            match i {
                Some(i) => row[i],
                None => row[row.len() - 1],
            }
        };
        let n = FixedMlpN::<16>::quantize(Activation::Tanh, [7, 5], 1.05, param).expect("fits");
        let f = n.frac;
        let dense = |l: usize| {
            let mut d = FixedDense::<16, 16> {
                weights: [[0; 16]; 16],
                bias: [0; 16],
            };
            for j in 0..w[l].len() {
                for i in 0..w[l][j].len() - 1 {
                    d.weights[j][i] = crate::learned::fixed::quantize::q(w[l][j][i], f);
                }
                d.bias[j] = crate::learned::fixed::quantize::q(param(l, j, None), f);
            }
            d
        };
        let (d0, d1, d2) = (dense(0), dense(1), dense(2));
        let mut h1 = FixedDense::<4, 7> {
            weights: [[0; 4]; 7],
            bias: [0; 7],
        };
        let mut h2 = FixedDense::<7, 5> {
            weights: [[0; 7]; 5],
            bias: [0; 5],
        };
        let mut o = FixedDense::<5, 3> {
            weights: [[0; 5]; 3],
            bias: [0; 3],
        };
        for j in 0..7 {
            h1.weights[j].copy_from_slice(&d0.weights[j][..4]);
            h1.bias[j] = d0.bias[j];
        }
        for j in 0..5 {
            h2.weights[j].copy_from_slice(&d1.weights[j][..7]);
            h2.bias[j] = d1.bias[j];
        }
        for j in 0..3 {
            o.weights[j].copy_from_slice(&d2.weights[j][..5]);
            o.bias[j] = d2.bias[j];
        }
        let c = FixedMlp2 {
            frac: f,
            activation: Activation::Tanh,
            hidden1: h1,
            hidden2: h2,
            output: o,
        };
        let lim = crate::learned::fixed::quantize::q(1.05, f);
        for _ in 0..2000 {
            let x = [0; 4].map(|_: i32| (r() * lim as f64) as i32);
            assert_eq!(n.evaluate(&x), c.evaluate(&x));
        }
        assert_eq!(n.check_ranges(lim as i64), c.check_ranges(lim as i64));
    }

    /// Over-large weights are rejected by the proof, not wrapped at run time.
    #[test]
    fn range_proof_rejects_what_could_overflow() {
        let mut n = FixedMlpN::<4>::zeros(Activation::Tanh, [2, 0], 24).expect("shape");
        n.w1[0] = [i32::MAX; 4];
        assert_eq!(n.check_ranges(1 << 24), Err(RangeError::Layer { layer: 0 }));
        assert!(FixedMlpN::<4>::zeros(Activation::Tanh, [5, 0], 24).is_err());
        assert!(FixedMlpN::<4>::zeros(Activation::Tanh, [0, 2], 24).is_err());
    }
}
