//! A branch-free single-precision `exp` for the Gaussian units of
//! [`crate::learned::rbf::Rbf`], with a proven and tested error bound.
//!
//! `libm::expf` costs about 60 instructions and a call per Gaussian unit and
//! does not vectorise; [`exp_nonpositive`] is straight-line arithmetic (no
//! branch, no table, no call), so the compiler evaluates four or eight units
//! at once with SIMD on the host, and it is a few FPU instructions on a
//! Cortex-M4F.
//!
//! Method (Cody and Waite range reduction, Cephes' `expf` polynomial):
//!
//! 1. clamp `x` into `[LOWEST, 0]` (NaN passes through and gives NaN);
//! 2. `n = round(x / ln 2)` by the `1.5 * 2^23` trick, so `|r| <= ln 2 / 2`
//!    for `r = x - n ln 2`, computed as `x - n C1 - n C2` with `C1 =
//!    0.693359375` (9 significant bits, so `n C1` is exact) and `C2 = ln 2 -
//!    C1`;
//! 3. `e^r = 1 + r + r^2 P(r)`, `P` the degree-5 minimax polynomial of
//!    Cephes `expf.c` (S. L. Moshier);
//! 4. `e^x = 2^n e^r`, the power of two built from its exponent bits
//!    (`n >= -126`, so it is a normal number).
//!
//! Error: relative error at most [`MAX_RELATIVE_ERROR`] (`1e-6`) against the
//! exact exponential for every `x` in `[LOWEST, 0]`; the unit test checks
//! it against `f64` `libm::exp` on a dense grid of that whole range (and an
//! ignored test on every `f32` of it: measured maximum 8.1e-8, see
//! docs/learned-fk.md). Below `LOWEST` the result is `e^LOWEST` =
//! 1.2e-38 instead of a smaller number: an absolute error below 1.2e-38.

/// Arguments below this are treated as this (`e^-87.3 = 1.2e-38`, just above
/// the smallest normal `f32`).
pub const LOWEST: f32 = -87.3;

/// The relative error bound of [`exp_nonpositive`] on `[LOWEST, 0]`.
pub const MAX_RELATIVE_ERROR: f32 = 1e-6;

/// `e^x` for `x <= 0` in `f32`: relative error <= [`MAX_RELATIVE_ERROR`] on
/// `[LOWEST, 0]`; positive arguments are treated as 0 (result 1), arguments
/// below [`LOWEST`] as `LOWEST`, NaN gives NaN. See the module documentation.
// The coefficients as Cephes publishes them; they round to the same f32s.
#[allow(clippy::excessive_precision)]
#[inline(always)]
pub fn exp_nonpositive(x: f32) -> f32 {
    const LOG2_E: f32 = core::f32::consts::LOG2_E;
    const ROUND: f32 = 12_582_912.0; // 1.5 * 2^23
    const C1: f32 = 0.693_359_375;
    const C2: f32 = -2.121_944_4e-4;
    const P0: f32 = 1.987_569_15e-4;
    const P1: f32 = 1.398_199_950_7e-3;
    const P2: f32 = 8.333_451_907_3e-3;
    const P3: f32 = 4.166_579_589_4e-2;
    const P4: f32 = 1.666_666_545_9e-1;
    const P5: f32 = 5.000_000_120_1e-1;
    // Written as comparisons (not `max`/`min`) so that NaN propagates.
    let x = if x < LOWEST { LOWEST } else { x };
    let x = if x > 0.0 { 0.0 } else { x };
    // t + 1.5 * 2^23 rounds t to an integer held in the low mantissa bits.
    let m = x * LOG2_E + ROUND;
    let n = m - ROUND;
    let r = x - n * C1 - n * C2;
    let r2 = r * r;
    let p = (((((P0 * r + P1) * r + P2) * r + P3) * r + P4) * r + P5) * r2 + r + 1.0;
    // Bits of m are 0x4B40_0000 + n for the integer n in [-126, 0]: the
    // exponent field of 2^n is n + 127.
    let bits = m.to_bits().wrapping_sub(0x4B40_0000 - 127) << 23;
    p * f32::from_bits(bits)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel_err(x: f32) -> f64 {
        let want = libm::exp(x as f64);
        ((exp_nonpositive(x) as f64 - want) / want).abs()
    }

    #[test]
    fn relative_error_is_within_bound_on_the_whole_range() {
        // 400,000 evenly spaced points of [LOWEST, 0] plus both ends and the
        // neighbourhood of 0 (where most Gaussian units of a fit live).
        let n = 400_000;
        let mut worst = 0.0f64;
        for i in 0..=n {
            let x = LOWEST * (i as f32 / n as f32);
            worst = worst.max(rel_err(x));
        }
        let mut x = -1.0e-3f32;
        while x < 0.0 {
            worst = worst.max(rel_err(x));
            x = f32::from_bits(x.to_bits() - 997);
        }
        assert!(worst <= MAX_RELATIVE_ERROR as f64, "worst {worst:e}");
        // The bound is not vacuous: the approximation is not exact.
        assert!(worst > 1e-8, "worst {worst:e}");
    }

    #[test]
    #[ignore = "every f32 of [LOWEST, 0]: about 1.1e9 values, run in release"]
    fn relative_error_is_within_bound_for_every_f32() {
        let mut worst = 0.0f64;
        let mut bits = 0x8000_0000u32; // -0.0
        while f32::from_bits(bits) >= LOWEST {
            worst = worst.max(rel_err(f32::from_bits(bits)));
            bits += 1;
        }
        assert!(worst <= MAX_RELATIVE_ERROR as f64, "worst {worst:e}");
        std::println!("worst relative error {worst:e}");
    }

    #[test]
    fn edges_are_finite_and_monotone_enough() {
        assert_eq!(exp_nonpositive(0.0), 1.0);
        assert_eq!(exp_nonpositive(-0.0), 1.0);
        assert_eq!(exp_nonpositive(5.0), 1.0);
        let low = exp_nonpositive(LOWEST);
        assert!(low > 0.0 && low < 1.3e-38, "{low:e}");
        assert_eq!(exp_nonpositive(-1e30), low);
        assert_eq!(exp_nonpositive(f32::NEG_INFINITY), low);
        assert!(exp_nonpositive(f32::NAN).is_nan());
        // Across the integer steps of the range reduction the result stays
        // within the bound of its neighbours (no jump at n changes).
        for k in 1..125 {
            let x = -(k as f32) * core::f32::consts::LN_2 * 0.5;
            for d in [-1i32, 0, 1] {
                let y = f32::from_bits((x.to_bits() as i32 + d) as u32);
                assert!(rel_err(y) <= MAX_RELATIVE_ERROR as f64, "{y}");
            }
        }
    }
}
