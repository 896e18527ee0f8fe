//! ANFIS on the integer path (see [`super::fixed`] for the conventions).
//!
//! The bell function `1 / (1 + |u|^(2b))`, `u = (x - c) / a`, is computed as
//! `2^(2b log2|u|)` with table-interpolated `log2` (1025 entries) and `exp2`
//! (257 entries), exponents in Q.24: memberships in Q.30 within 1.5e-6 of
//! libm. Rule strengths are scaled so the strongest is in `[2^29, 2^30)`,
//! then taken to Q.22 before they weight the consequents, so the numerator `sum w_r f_r` is below
//! `81 * 2^22 * 2^31 < 2^60` for any consequent that fits an `i32`.

// Index loops mirror the formulas (rules, inputs, functions).
#![allow(clippy::needless_range_loop)]

use super::fixed::{shift_round, FixedNetwork, RangeError};
use super::tables::{EXP2_Q30, LOG2_Q30};

/// `log2(v / 2^frac)` in Q.24 for `v > 0` (`v` in Q(`frac`)).
#[inline]
pub fn log2_q24(v: u64, frac: u32) -> i64 {
    let p = 63 - v.leading_zeros() as i64; // index of the leading one
                                           // Mantissa in [2^62, 2^63): one bit of headroom below u64's top.
    let m = if p <= 62 {
        v << (62 - p) as u32
    } else {
        v >> 1
    };
    let idx = ((m >> 52) & 0x3FF) as usize;
    let f = ((m >> 20) & 0xFFFF_FFFF) as i64; // 32 fraction bits of the step
    let t0 = LOG2_Q30[idx] as i64;
    let t1 = LOG2_Q30[idx + 1] as i64;
    let mant_q30 = t0 + (((t1 - t0) * f) >> 32);
    ((p - frac as i64) << 24) + (mant_q30 >> 6)
}

/// `2^(z / 2^24)` in Q.30 (`z` in Q.24), saturated at `2^61` above and 0
/// below.
#[inline]
pub fn exp2_q30(z: i64) -> u64 {
    if z >= 31 << 24 {
        return 1u64 << 61;
    }
    if z < -31 << 24 {
        return 0;
    }
    let n = z >> 24; // floor
    let r = (z & 0xFF_FFFF) as u64; // 24 fraction bits
    let idx = (r >> 16) as usize;
    let f = r & 0xFFFF;
    let t0 = EXP2_Q30[idx] as u64;
    let t1 = EXP2_Q30[idx + 1] as u64;
    let base = t0 + (((t1 - t0) * f) >> 16); // 2^(r / 2^24) in Q.30
    if n >= 0 {
        base << n as u32
    } else {
        base >> (-n) as u32
    }
}

/// A bell membership function on the integer path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FixedBell {
    /// Centre in Q(`frac`).
    pub c: i32,
    /// `1 / a` in Q.24 (sign irrelevant: `|u|` is used; `|a| > 1/127`).
    pub inv_a_q24: i32,
    /// `2 b` in Q.24 (positive; `b < 64`).
    pub two_b_q24: i32,
}

impl FixedBell {
    /// Membership of `x` (Q(`frac`)) in Q.30.
    #[inline]
    pub fn eval(&self, x: i32, frac: u32) -> u32 {
        let d = (x as i64 - self.c as i64).unsigned_abs();
        // d < 2^33 and 1/a < 2^31: the product fits a u64.
        let u = (d * self.inv_a_q24.unsigned_abs() as u64) >> 24; // Q(frac)
        if u == 0 {
            return 1 << 30;
        }
        // |log2| < 2^30 (Q.24) times 2b < 2^31: below 2^61.
        let z = (log2_q24(u, frac) * self.two_b_q24 as i64) >> 24;
        let t = exp2_q30(z); // |u|^(2b) in Q.30
        ((1u64 << 60) / ((1u64 << 30) + t)) as u32
    }
}

/// One ANFIS (4 inputs, 3 functions each, 81 rules) on the integer path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedAnfis {
    /// Membership functions `[input][function]`.
    pub mfs: [[FixedBell; 3]; 4],
    /// Linear consequents in Q(`frac`), one row per rule.
    pub linear: [[i32; 4]; 81],
    /// Constant consequents in Q(`frac`).
    pub constant: [i32; 81],
}

impl FixedAnfis {
    /// The network output in Q(`frac`).
    pub fn eval(&self, x: &[i32; 4], frac: u32) -> i32 {
        let mut mu = [[0u32; 3]; 4];
        for i in 0..4 {
            for m in 0..3 {
                mu[i][m] = self.mfs[i][m].eval(x[i], frac);
            }
        }
        // Rule strengths in Q.30, then scaled by a common power of two so the
        // strongest is in [2^29, 2^30) (the ratio num / den is invariant):
        // weak total firing near the box corners keeps its precision.
        let mut w = [0u64; 81];
        let mut w_max = 0u64;
        for (r, wr) in w.iter_mut().enumerate() {
            let mut rem = r;
            let mut p: u64 = 1 << 30;
            for i in (0..4).rev() {
                p = (p * mu[i][rem % 3] as u64) >> 30;
                rem /= 3;
            }
            *wr = p;
            w_max = w_max.max(p);
        }
        if w_max == 0 {
            return 0;
        }
        let shift = (w_max.leading_zeros() as i32 - 34).max(0) as u32; // 2^29 <= w_max << shift
        let mut num = 0i64;
        let mut den = 0i64;
        for r in 0..81 {
            let w22 = ((w[r] << shift) >> 8) as i64;
            if w22 == 0 {
                continue;
            }
            let mut acc = (self.constant[r] as i64) << frac;
            for i in 0..4 {
                acc += self.linear[r][i] as i64 * x[i] as i64;
            }
            let f = shift_round(acc, frac) as i64;
            num += w22 * f;
            den += w22;
        }
        if den == 0 {
            0
        } else {
            (num / den).clamp(i32::MIN as i64, i32::MAX as i64) as i32
        }
    }

    /// Interval bound of every consequent over `|x| <= x_max` (Q(`frac`)),
    /// in Q(`frac`); the accumulator is at most this times `2^frac`.
    pub fn consequent_bound(&self, x_max: i64, frac: u32) -> i128 {
        let mut worst = 0i128;
        for r in 0..81 {
            let mut s = (self.constant[r] as i128).abs() << frac;
            for i in 0..4 {
                s += (self.linear[r][i] as i128).abs() * x_max as i128;
            }
            worst = worst.max(s >> frac);
        }
        worst
    }
}

/// Three integer ANFIS networks, one per angle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedAnfisFk {
    /// Fraction bits of inputs, consequents and outputs.
    pub frac: u32,
    /// Networks of theta_x, theta_y, theta_z.
    pub angles: [FixedAnfis; 3],
}

impl FixedNetwork for FixedAnfisFk {
    fn frac(&self) -> u32 {
        self.frac
    }
    fn evaluate(&self, x: &[i32; 4]) -> [i32; 3] {
        [
            self.angles[0].eval(x, self.frac),
            self.angles[1].eval(x, self.frac),
            self.angles[2].eval(x, self.frac),
        ]
    }
    /// Bounds: `|x - c| / a` products below `2^64` (inputs and centres are
    /// `i32`, `1/a` below `2^31`: `2^33 * 2^31`), the exponent product
    /// below `2^63` (`log2` below `2^30` in Q.24 times `2b` below `2^31`),
    /// consequent accumulators below `2^62` and consequents below `2^31`
    /// (then `num < 81 * 2^22 * 2^31`).
    fn check_ranges(&self, x_max: i64) -> Result<(), RangeError> {
        if !(8..=30).contains(&self.frac) {
            return Err(RangeError::FractionBits);
        }
        for (k, net) in self.angles.iter().enumerate() {
            for mf in net.mfs.iter().flatten() {
                if mf.two_b_q24 <= 0 || mf.inv_a_q24 == 0 {
                    return Err(RangeError::Layer { layer: k as u8 });
                }
            }
            let b = net.consequent_bound(x_max, self.frac);
            if (b << self.frac) >= 1i128 << 62 || b >= i32::MAX as i128 {
                return Err(RangeError::Layer { layer: k as u8 });
            }
        }
        Ok(())
    }
}

/// Conversion of a trained floating-point ANFIS model (host side).
pub mod quantize {
    use super::*;
    use crate::learned::anfis::AnfisFk;
    use crate::learned::fixed::quantize::{q, with_scalings};
    use crate::learned::fixed::FixedLearnedFk;
    use crate::learned::LearnedFk;

    /// Quantises a trained ANFIS model: the largest `frac` (at most 28) for
    /// which every consequent bound fits, then the range proof.
    pub fn anfis(
        m: &LearnedFk<f64, AnfisFk<f64>>,
    ) -> Result<FixedLearnedFk<FixedAnfisFk>, RangeError> {
        let x_max = 1.0 + m.domain_margin;
        let mut bound = x_max;
        for net in &m.network.angles {
            for r in 0..81 {
                let mut s = libm::fabs(net.constant[r]);
                for i in 0..4 {
                    s += libm::fabs(net.linear[r][i]) * x_max;
                    bound = bound.max(libm::fabs(net.linear[r][i]));
                }
                bound = bound.max(s);
            }
            for mf in net.mfs.iter().flatten() {
                bound = bound.max(libm::fabs(mf.c) + x_max);
            }
        }
        if !bound.is_finite() {
            return Err(RangeError::Scaling);
        }
        let mut frac = 28u32;
        while frac > 8 && bound * (1u64 << frac) as f64 >= (1u64 << 30) as f64 {
            frac -= 1;
        }
        let zero = FixedAnfis {
            mfs: [[FixedBell {
                c: 0,
                inv_a_q24: 1,
                two_b_q24: 1,
            }; 3]; 4],
            linear: [[0; 4]; 81],
            constant: [0; 81],
        };
        let mut angles = [zero; 3];
        for (k, net) in m.network.angles.iter().enumerate() {
            for i in 0..4 {
                for j in 0..3 {
                    let mf = net.mfs[i][j];
                    if !(libm::fabs(mf.a) > 1.0 / 127.0 && mf.b > 0.0 && mf.b < 60.0) {
                        return Err(RangeError::Layer { layer: k as u8 });
                    }
                    angles[k].mfs[i][j] = FixedBell {
                        c: q(mf.c, frac),
                        inv_a_q24: q(1.0 / libm::fabs(mf.a), 24),
                        two_b_q24: q(2.0 * mf.b, 24),
                    };
                }
            }
            for r in 0..81 {
                for i in 0..4 {
                    angles[k].linear[r][i] = q(net.linear[r][i], frac);
                }
                angles[k].constant[r] = q(net.constant[r], frac);
            }
        }
        with_scalings(m, FixedAnfisFk { frac, angles })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learned::anfis::{Anfis, AnfisFk, BellMf};
    use crate::learned::normalize::Scaling;
    use crate::learned::LearnedFk;

    #[test]
    fn log2_and_exp2_tables_are_exact_and_interpolation_accurate() {
        for (k, v) in LOG2_Q30.iter().enumerate() {
            let want = libm::round(libm::log2(1.0 + k as f64 / 1024.0) * (1u64 << 30) as f64);
            assert!((*v as f64 - want).abs() <= 1.0);
        }
        for (k, v) in EXP2_Q30.iter().enumerate() {
            let want = libm::round(libm::exp2(k as f64 / 256.0) * (1u64 << 30) as f64);
            assert!((*v as f64 - want).abs() <= 1.0);
        }
        let frac = 20;
        for i in 1..5000u64 {
            let v = i * 997;
            let got = log2_q24(v, frac) as f64 / (1u64 << 24) as f64;
            let want = libm::log2(v as f64 / (1u64 << frac) as f64);
            assert!((got - want).abs() < 5e-7, "log2 {v}: {got} vs {want}");
        }
        for z in (-20i64 << 24..20i64 << 24).step_by(250_007) {
            let got = exp2_q30(z) as f64 / (1u64 << 30) as f64;
            let want = libm::exp2(z as f64 / (1u64 << 24) as f64);
            assert!(
                (got - want).abs() <= 4e-6 * want + 2e-9,
                "exp2 {z}: {got} vs {want}"
            );
        }
        assert!((log2_q24(u64::MAX, 0) as f64 / (1u64 << 24) as f64 - 64.0).abs() < 1e-6);
    }

    #[test]
    fn bell_membership_matches_float() {
        let frac = 22;
        for (a, b, c) in [
            (0.5, 2.0, 0.0),
            (0.37, 1.3, -0.6),
            (1.2, 4.5, 0.9),
            (0.2, 0.7, 0.1),
        ] {
            let mf = BellMf { a, b, c };
            let fx = FixedBell {
                c: libm::round(c * (1u64 << frac) as f64) as i32,
                inv_a_q24: libm::round((1u64 << 24) as f64 / a) as i32,
                two_b_q24: libm::round(2.0 * b * (1u64 << 24) as f64) as i32,
            };
            for s in -300..=300 {
                let x = s as f64 / 100.0;
                let xq = libm::round(x * (1u64 << frac) as f64) as i32;
                let got = fx.eval(xq, frac) as f64 / (1u64 << 30) as f64;
                let want = mf.eval(xq as f64 / (1u64 << frac) as f64);
                assert!(
                    (got - want).abs() < 1.5e-6,
                    "({a},{b},{c}) x={x}: {got} vs {want}"
                );
            }
        }
        // Extreme inputs do not overflow (overflow checks are on in tests).
        let fx = FixedBell {
            c: i32::MIN,
            inv_a_q24: i32::MAX,
            two_b_q24: i32::MAX,
        };
        assert_eq!(fx.eval(i32::MAX, 8), 0);
    }

    fn random_anfis(seed: u64) -> LearnedFk<f64, AnfisFk<f64>> {
        let mut next = crate::noise::lcg_uniform(seed);
        let mut nets = [Anfis::<f64, 4, 3, 81> {
            mfs: [[BellMf {
                a: 0.5,
                b: 2.0,
                c: 0.0,
            }; 3]; 4],
            linear: [[0.0; 4]; 81],
            constant: [0.0; 81],
        }; 3];
        for net in nets.iter_mut() {
            for i in 0..4 {
                for (m, c) in [-1.0, 0.0, 1.0].iter().enumerate() {
                    net.mfs[i][m] = BellMf {
                        a: 0.5 + 0.1 * next(),
                        b: 2.0 + 0.5 * next(),
                        c: c + 0.1 * next(),
                    };
                }
            }
            for r in 0..81 {
                for i in 0..4 {
                    net.linear[r][i] = 2.0 * next();
                }
                net.constant[r] = next();
            }
        }
        LearnedFk {
            input: Scaling {
                center: [0.277; 4],
                half_range: [0.117; 4],
            },
            output: Scaling {
                center: [0.0; 3],
                half_range: [core::f64::consts::FRAC_PI_6; 3],
            },
            domain_margin: 0.05,
            output_limit: 10.0,
            network: AnfisFk { angles: nets },
        }
    }

    /// Integer ANFIS against the f64 ANFIS of the same parameters over the
    /// input box, and extreme inputs (overflow checks on).
    #[test]
    fn fixed_anfis_tracks_the_float_anfis() {
        use crate::kinematics::LegLengths;
        let m = random_anfis(5);
        let fx = quantize::anfis(&m).expect("quantises");
        let steps = 7i32;
        let mut worst = 0.0f64;
        for a in 0..steps {
            for b in 0..steps {
                for c in 0..steps {
                    for d in 0..steps {
                        let span = |k: i32| 160_000 + k * 234_000 / (steps - 1);
                        let um = [span(a), span(b), span(c), span(d)];
                        let got = fx.infer(&um);
                        let want = m.infer(&LegLengths(um.map(|v| v as f64 * 1e-6)));
                        for k in 0..3 {
                            let e =
                                (got.theta_urad[k] as f64 * 1e-6 - want.pose.to_array()[k]).abs();
                            worst = worst.max(e);
                        }
                    }
                }
            }
        }
        // The membership error (1.5e-6) is amplified by the spread of the
        // consequents between neighbouring rules: here up to about 9 in
        // normalised units, more than a smooth trained model has.
        assert!(worst < 2e-5, "worst {worst} rad");
        for v in [i32::MIN, 0, i32::MAX] {
            let e = fx.infer(&[v, i32::MIN, i32::MAX, v]);
            assert!(e.theta_urad.iter().all(|t| t.abs() <= fx.output_limit_urad));
        }
    }
}
