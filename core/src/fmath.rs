//! `f32` elementary functions for the control and master path of an MCU
//! with a single-precision FPU (Cortex-M4F): no `f64` anywhere, so no
//! software double routine is linked (the `libm` crate's `sinf`, `cosf`
//! and `asinf` evaluate their kernels in `f64`, its `sqrtf` is integer
//! code on 32-bit ARM).
//!
//! | function | domain of the bound | error bound (against `f64` `libm`, tested) |
//! |---|---|---|
//! | [`sqrt`] | all | correctly rounded (IEEE 754 §5.4.1): the same bits as `libm::sqrtf` |
//! | [`sin_cos`] | `\|x\| <= 8192` | 2 ulp of the result, or 6e-8 absolute |
//! | [`asin`] | `[-1, 1]` | 2.5 ulp of the result |
//! | [`acos`] | `[-1, 1]` | 4 ulp of the result, or 2.4e-7 absolute (near π) |
//! | [`atan2`] | finite `y`, `x` | 3 ulp of the result, or 1.2e-7 absolute (near ±π) |
//!
//! The tests below measure the errors over each domain (dense sampling
//! plus the ends) and fail above the stated bound. The polynomials and the
//! range reductions are those of Stephen L. Moshier's Cephes single-precision
//! library (`sinf.c`, `asinf.c`, `atanf.c`, `atan2f` in `atanf.c`; Cephes
//! Math Library 2.2, Copyright 1984, 1987, 1989 by Stephen L. Moshier, "may
//! be used freely"), written anew here for Rust; Cephes states a peak relative
//! error of about 1 to 2 ulp for each in IEEE single arithmetic, which the
//! tests confirm.
//!
//! Beyond `|x| = 8192` (no angle of this machine) [`sin_cos`] returns NaN,
//! which the core's finiteness checks turn into a fault; NaN gives NaN.
//! [`atan2`] of two infinities is NaN (IEEE 754 defines ±π/4, ±3π/4; no
//! caller of the core passes infinities: its inputs are checked finite).

// The constants as Cephes publishes them; they round to the same f32s.
#![allow(clippy::excessive_precision)]

/// 2/π.
const FRAC_2_PI: f32 = core::f32::consts::FRAC_2_PI;
/// π/2 in three parts (Cephes `DP1`..`DP3`, doubled): the first has 8
/// significant bits, the second 11, so `k * PIO2_1` and `k * PIO2_2` are
/// exact for `|k| < 2^13`, which covers `|x| <= 8192`.
const PIO2_1: f32 = 1.570_312_5;
const PIO2_2: f32 = 4.837_512_969_970_703_125e-4;
const PIO2_3: f32 = 7.549_789_954_891_882_16e-8;
const FRAC_PI_2: f32 = core::f32::consts::FRAC_PI_2;
const FRAC_PI_4: f32 = core::f32::consts::FRAC_PI_4;
const PI: f32 = core::f32::consts::PI;

/// Square root, correctly rounded. On a 32-bit ARM with a hardware-float
/// ABI (which implies a VFP/FPv4 unit: `thumbv7em-none-eabihf`) the FPU's
/// `vsqrt.f32` (ARMv7-M Architecture Reference Manual, A7.7.241 VSQRT);
/// elsewhere `libm::sqrtf` (the SSE `sqrtss` instruction on x86-64). Both
/// are the IEEE 754 square root, so the bits agree.
#[inline(always)]
pub fn sqrt(x: f32) -> f32 {
    #[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
    {
        // Through s0, saved and restored around the instruction: Rust's
        // `sreg` operands need the `vfp2` feature, which this target's
        // single-precision FPv4 (`vfp4d16sp`) does not name.
        let r: u32;
        // SAFETY: FPU instructions on s0, which is restored; the stack is
        // balanced (push/pop); the FPSCR's cumulative flags are not read by
        // Rust code.
        #[allow(unsafe_code)]
        unsafe {
            core::arch::asm!(
                "vpush {{s0}}",
                "vmov s0, {x}",
                "vsqrt.f32 s0, s0",
                "vmov {r}, s0",
                "vpop {{s0}}",
                r = lateout(reg) r,
                x = in(reg) x.to_bits(),
                options(pure, nomem, preserves_flags)
            );
        }
        f32::from_bits(r)
    }
    #[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
    {
        libm::sqrtf(x)
    }
}

/// `sin r` for `|r| <= π/4` (Cephes `sinf.c` polynomial).
#[inline(always)]
fn sin_kernel(r: f32, z: f32) -> f32 {
    ((-1.951_529_589_1e-4 * z + 8.332_160_873_6e-3) * z - 1.666_665_461_1e-1) * z * r + r
}

/// `cos r` for `|r| <= π/4`, `z = r²` (Cephes `sinf.c` polynomial).
#[inline(always)]
fn cos_kernel(z: f32) -> f32 {
    ((2.443_315_711_809_948e-5 * z - 1.388_731_625_493_765e-3) * z + 4.166_664_568_298_827e-2)
        * z
        * z
        - 0.5 * z
        + 1.0
}

/// `(sin x, cos x)`; see the module table for the error bound.
#[inline]
pub fn sin_cos(x: f32) -> (f32, f32) {
    // The quadrant k = round(x * 2/π) and r = x - k π/2 (|r| <= π/4 + a
    // few ulp).
    if !(x.abs() <= 8192.0) {
        // Outside the domain (or NaN): no meaningful reduction in f32.
        return (f32::NAN, f32::NAN);
    }
    let kf = x * FRAC_2_PI;
    let k = (kf + if kf < 0.0 { -0.5 } else { 0.5 }) as i32;
    let kf = k as f32;
    let r = ((x - kf * PIO2_1) - kf * PIO2_2) - kf * PIO2_3;
    let z = r * r;
    let s = sin_kernel(r, z);
    let c = cos_kernel(z);
    match k & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// `asin x` for `x` in `[-1, 1]` (NaN outside); see the module table.
#[inline]
pub fn asin(x: f32) -> f32 {
    let a = x.abs();
    if a > 1.0 || x.is_nan() {
        return f32::NAN;
    }
    // Cephes asinf.c: above 1/2, asin a = π/2 - 2 asin sqrt((1 - a)/2).
    let (t, z, far) = if a > 0.5 {
        let z = 0.5 * (1.0 - a);
        (sqrt(z), z, true)
    } else if a < 1e-4 {
        return x;
    } else {
        (a, a * a, false)
    };
    let p = ((((4.216_319_904_8e-2 * z + 2.418_131_104_9e-2) * z + 4.547_002_599_8e-2) * z
        + 7.495_300_268_6e-2)
        * z
        + 1.666_675_242_2e-1)
        * z
        * t
        + t;
    let r = if far { FRAC_PI_2 - (p + p) } else { p };
    if x < 0.0 {
        -r
    } else {
        r
    }
}

/// `atan x` (Cephes `atanf.c`).
#[inline]
fn atan(x: f32) -> f32 {
    let a = x.abs();
    // tan(3π/8) = 2.414..., tan(π/8) = 0.414...
    let (base, t) = if a > 2.414_213_562_373_095 {
        (FRAC_PI_2, -1.0 / a)
    } else if a > 0.414_213_562_373_095 {
        (FRAC_PI_4, (a - 1.0) / (a + 1.0))
    } else {
        (0.0, a)
    };
    let z = t * t;
    let r = base
        + (((8.053_744_495_38e-2 * z - 1.387_768_560_32e-1) * z + 1.997_771_064_78e-1) * z
            - 3.333_294_915_39e-1)
            * z
            * t
        + t;
    if x < 0.0 {
        -r
    } else {
        r
    }
}

/// `acos x` for `x` in `[-1, 1]` (NaN outside): `atan2(sqrt((1 - x)(1 + x)), x)`,
/// without the cancellation of `π/2 - asin x` near `x = 1`; see the module table.
#[inline]
pub fn acos(x: f32) -> f32 {
    if !(x.abs() <= 1.0) {
        return f32::NAN;
    }
    atan2(sqrt((1.0 - x) * (1.0 + x)), x)
}

/// `atan2(y, x)`, the angle of `(x, y)` in `[-π, π]`; see the module table.
#[inline]
pub fn atan2(y: f32, x: f32) -> f32 {
    if x.is_nan() || y.is_nan() {
        return f32::NAN;
    }
    if x == 0.0 {
        return if y > 0.0 {
            FRAC_PI_2
        } else if y < 0.0 {
            -FRAC_PI_2
        } else if x.is_sign_negative() {
            if y.is_sign_negative() {
                -PI
            } else {
                PI
            }
        } else {
            y
        };
    }
    if y == 0.0 {
        return if x < 0.0 {
            if y.is_sign_negative() {
                -PI
            } else {
                PI
            }
        } else {
            y
        };
    }
    let z = atan(y / x);
    if x < 0.0 {
        if y < 0.0 {
            z - PI
        } else {
            z + PI
        }
    } else {
        z
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::vec::Vec;

    /// The spacing of `f32` at `v` (an ulp of the result).
    fn ulp(v: f64) -> f64 {
        let a = (v.abs() as f32).max(f32::MIN_POSITIVE);
        let next = f32::from_bits(a.to_bits() + 1);
        (next - a) as f64
    }

    /// Worst error of `got` against `want` in ulps of `want`, and the
    /// worst absolute error.
    fn errors(pairs: impl Iterator<Item = (f32, f64)>) -> (f64, f64) {
        pairs.fold((0.0f64, 0.0f64), |(u, a), (g, w)| {
            let e = (g as f64 - w).abs();
            assert!(e.is_finite(), "{g} against {w}");
            (u.max(e / ulp(w)), a.max(e))
        })
    }

    fn grid(lo: f32, hi: f32, n: usize) -> Vec<f32> {
        let mut next = crate::noise::lcg_uniform(5);
        let mut v: Vec<f32> = (0..n)
            .map(|_| lo + (hi - lo) * next() as f32)
            .chain((0..=1000).map(|i| lo + (hi - lo) * i as f32 / 1000.0))
            .collect();
        v.extend([lo, hi, 0.0, -0.0, 1e-30, -1e-30, 1e-5, -1e-5]);
        v.retain(|x| (lo..=hi).contains(x));
        v
    }

    #[test]
    fn sqrt_is_correctly_rounded() {
        // f64's sqrt of an f32 rounded to f32 is the correctly rounded f32
        // sqrt (53 >= 2 x 24 + 2 bits: no double-rounding error).
        let mut next = crate::noise::lcg_uniform(3);
        let mut xs: Vec<f32> = (0..200_000)
            .map(|_| f32::from_bits((next() * f64::from(0x7f80_0000u32)) as u32))
            .collect();
        xs.extend([0.0, -0.0, 1.0, 2.0, 4.0, f32::MIN_POSITIVE, 1e-45, f32::MAX]);
        for x in xs {
            let want = (x as f64).sqrt() as f32;
            assert_eq!(sqrt(x).to_bits(), want.to_bits(), "sqrt {x:e}");
        }
        assert!(sqrt(-1.0).is_nan() && sqrt(f32::NAN).is_nan());
        assert_eq!(sqrt(f32::INFINITY), f32::INFINITY);
    }

    #[test]
    fn sin_cos_within_2_ulp_or_6e_8_on_8192() {
        for (lo, hi) in [
            (-0.8f32, 0.8f32),
            (-3.2, 3.2),
            (-100.0, 100.0),
            (-8192.0, 8192.0),
        ] {
            let xs = grid(lo, hi, 300_000);
            let (us, as_) = errors(xs.iter().map(|&x| (sin_cos(x).0, libm::sin(x as f64))));
            let (uc, ac) = errors(xs.iter().map(|&x| (sin_cos(x).1, libm::cos(x as f64))));
            std::eprintln!("[{lo}, {hi}]: sin {us:.2} ulp {as_:.2e}, cos {uc:.2} ulp {ac:.2e}");
            for &x in &xs {
                let (s, c) = sin_cos(x);
                for (g, w) in [(s, libm::sin(x as f64)), (c, libm::cos(x as f64))] {
                    let e = (g as f64 - w).abs();
                    assert!(
                        e <= 2.0 * ulp(w) || e <= 6e-8,
                        "x {x:e}: {g:e} against {w:e}"
                    );
                }
            }
        }
        let (s, c) = sin_cos(f32::NAN);
        assert!(s.is_nan() && c.is_nan());
        let (s, c) = sin_cos(f32::INFINITY);
        assert!(s.is_nan() && c.is_nan());
        let (s, c) = sin_cos(8192.5);
        assert!(s.is_nan() && c.is_nan());
    }

    #[test]
    fn asin_within_2_5_ulp() {
        let xs = grid(-1.0, 1.0, 400_000);
        let (u, a) = errors(xs.iter().map(|&x| (asin(x), libm::asin(x as f64))));
        std::eprintln!("asin: {u:.2} ulp, {a:.2e}");
        assert!(u <= 2.5, "{u} ulp");
        assert!(asin(1.0000001).is_nan() && asin(f32::NAN).is_nan());
        assert_eq!(asin(1.0), FRAC_PI_2);
        assert_eq!(asin(-0.0).to_bits(), (-0.0f32).to_bits());
    }

    #[test]
    fn acos_within_4_ulp_or_2_4e_7() {
        let mut xs = grid(-1.0, 1.0, 400_000);
        // Dense next to both ends, where sqrt((1 - x)(1 + x)) is small.
        xs.extend((0..20_000).map(|k| 1.0 - k as f32 * f32::EPSILON / 2.0));
        xs.extend((0..20_000).map(|k| -1.0 + k as f32 * f32::EPSILON));
        let mut worst = (0.0f64, 0.0f64);
        for &x in &xs {
            let (g, w) = (acos(x), libm::acos(x as f64));
            let e = (g as f64 - w).abs();
            worst = (worst.0.max(e / ulp(w)), worst.1.max(e));
            assert!(
                e <= 4.0 * ulp(w) || e <= 2.4e-7,
                "acos {x:e}: {g:e} against {w:e}"
            );
        }
        std::eprintln!("acos: {:.2} ulp, {:.2e} absolute", worst.0, worst.1);
        assert!(acos(1.0000001).is_nan() && acos(f32::NAN).is_nan());
        assert_eq!(acos(1.0), 0.0);
        assert_eq!(acos(-1.0), PI);
    }

    #[test]
    fn atan2_within_3_ulp_or_1_2e_7() {
        let mut next = crate::noise::lcg_uniform(9);
        let mut pairs: Vec<(f32, f32)> = (0..400_000)
            .map(|_| {
                let a = (next() * 2.0 - 1.0) * std::f64::consts::PI;
                let r = 1e-3 + 10.0 * next();
                ((r * a.sin()) as f32, (r * a.cos()) as f32)
            })
            .collect();
        for y in [-2.0f32, -1.0, -1e-6, 1e-6, 0.5, 1.0, 3.0] {
            for x in [-3.0f32, -1.0, -1e-7, 1e-7, 0.3, 1.0, 2.5] {
                pairs.push((y, x));
            }
        }
        let mut worst = 0.0f64;
        for &(y, x) in &pairs {
            let g = atan2(y, x);
            let w = libm::atan2(y as f64, x as f64);
            let e = (g as f64 - w).abs();
            worst = worst.max(e / ulp(w));
            assert!(
                e <= 3.0 * ulp(w) || e <= 1.2e-7,
                "atan2({y:e}, {x:e}) = {g:e}, {w:e}"
            );
        }
        std::eprintln!("atan2: {worst:.2} ulp");
        for (y, x, want) in [
            (0.0f32, 1.0f32, 0.0f32),
            (1.0, 0.0, FRAC_PI_2),
            (-1.0, 0.0, -FRAC_PI_2),
            (0.0, -1.0, PI),
            (-0.0, -1.0, -PI),
            (2.0, f32::INFINITY, 0.0),
        ] {
            assert_eq!(atan2(y, x), want, "atan2({y}, {x})");
        }
        assert!(atan2(f32::NAN, 1.0).is_nan() && atan2(1.0, f32::NAN).is_nan());
    }
}
