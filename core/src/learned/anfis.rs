//! ANFIS (Jang 1993): first-order Takagi-Sugeno fuzzy inference with
//! generalised bell membership functions, product t-norm and normalised
//! firing strengths (seed 000 §IV.D). One network per output angle.

// Index loops mirror the formulas (rules, inputs, functions).
#![allow(clippy::needless_range_loop)]

use super::Network;
use crate::real::Real;

/// Generalised bell membership function `1 / (1 + |(x - c) / a|^(2 b))`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BellMf<T> {
    /// Half width at membership 0.5 (non-zero).
    pub a: T,
    /// Slope exponent (> 0).
    pub b: T,
    /// Centre.
    pub c: T,
}

impl<T: Real> BellMf<T> {
    /// Membership degree of `x`, in `[0, 1]`.
    #[inline]
    pub fn eval(&self, x: T) -> T {
        let u = ((x - self.c) / self.a).abs();
        if u == T::zero() {
            return T::one();
        }
        let p = u.powf(self.b * T::c(2.0));
        T::one() / (T::one() + p)
    }
}

/// `M^I`, the number of rules of a grid partition.
pub const fn rule_count(inputs: usize, mfs: usize) -> usize {
    let mut r = 1;
    let mut i = 0;
    while i < inputs {
        r *= mfs;
        i += 1;
    }
    r
}

/// One ANFIS with `I` inputs, `M` bell functions per input and the full grid
/// of `R = M^I` rules, each with a first-order consequent
/// `f_r = linear[r] . x + constant[r]`.
///
/// Rule `r` combines function `m_i = (r / M^(I-1-i)) % M` of input `i` (the
/// first input is the most significant digit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Anfis<T, const I: usize, const M: usize, const R: usize> {
    /// Membership functions, `mfs[i][m]` for input `i`.
    pub mfs: [[BellMf<T>; M]; I],
    /// Linear consequent coefficients, one row per rule.
    pub linear: [[T; I]; R],
    /// Constant consequent terms, one per rule.
    pub constant: [T; R],
}

impl<T: Real, const I: usize, const M: usize, const R: usize> Anfis<T, I, M, R> {
    const GRID_OK: () = assert!(R == rule_count(I, M), "R must be M^I");

    /// The network output: `sum_r w_r f_r / sum_r w_r`, with `w_r` the
    /// product of the memberships of rule `r`. Zero when no rule fires at all
    /// (impossible for inputs in the training domain).
    pub fn eval(&self, x: &[T; I]) -> T {
        let () = Self::GRID_OK;
        let mut mu = [[T::zero(); M]; I];
        for i in 0..I {
            for m in 0..M {
                mu[i][m] = self.mfs[i][m].eval(x[i]);
            }
        }
        let mut num = T::zero();
        let mut den = T::zero();
        for r in 0..R {
            let mut rem = r;
            let mut w = T::one();
            for i in (0..I).rev() {
                w *= mu[i][rem % M];
                rem /= M;
            }
            let mut f = self.constant[r];
            for i in 0..I {
                f += self.linear[r][i] * x[i];
            }
            num += w * f;
            den += w;
        }
        if den > T::zero() && (num / den).finite() {
            num / den
        } else {
            T::zero()
        }
    }

    /// Premise (3 per function) plus consequent (`I + 1` per rule) parameters.
    pub const fn parameter_count(&self) -> usize {
        3 * I * M + R * (I + 1)
    }
}

/// Three ANFIS networks of 4 inputs and 3 bell functions each (81 rules), one
/// per angle: the structure of seed 000.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnfisFk<T> {
    /// The networks of theta_x, theta_y, theta_z.
    pub angles: [Anfis<T, 4, 3, 81>; 3],
}

impl<T: Real> Network<T, 4, 3> for AnfisFk<T> {
    fn evaluate(&self, x: &[T; 4]) -> [T; 3] {
        [
            self.angles[0].eval(x),
            self.angles[1].eval(x),
            self.angles[2].eval(x),
        ]
    }
    fn parameter_count(&self) -> usize {
        self.angles.iter().map(Anfis::parameter_count).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bell_function_shape() {
        let mf = BellMf {
            a: 0.5f64,
            b: 2.0,
            c: 0.1,
        };
        assert_eq!(mf.eval(0.1), 1.0);
        assert!((mf.eval(0.6) - 0.5).abs() < 1e-15);
        assert!((mf.eval(-0.4) - 0.5).abs() < 1e-15);
        // 1 / (1 + 2^4) at two half-widths.
        assert!((mf.eval(1.1) - 1.0 / 17.0).abs() < 1e-15);
    }

    /// With constant consequents equal to a rule's index parity and one
    /// dominant rule, the output follows that rule.
    #[test]
    fn output_is_the_weighted_mean_of_consequents() {
        let mf = |c: f64| BellMf { a: 0.3, b: 2.0, c };
        let net = Anfis::<f64, 1, 3, 3> {
            mfs: [[mf(-1.0), mf(0.0), mf(1.0)]],
            linear: [[0.0], [0.0], [0.0]],
            constant: [10.0, 20.0, 30.0],
        };
        let x = 0.37;
        let w: Vec<f64> = [-1.0, 0.0, 1.0].iter().map(|c| mf(*c).eval(x)).collect();
        let want = (10.0 * w[0] + 20.0 * w[1] + 30.0 * w[2]) / (w[0] + w[1] + w[2]);
        assert!((net.eval(&[x]) - want).abs() < 1e-12);
    }
}
