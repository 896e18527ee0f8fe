//! Sine and cosine of small `f64` angles without a library call, for the
//! plant's dynamics (four evaluations of [`crate::dynamics::Dynamics::terms`]
//! per 10 kHz step, three angles each).
//!
//! For `|x| <= pi/4` these are the polynomial kernels `__kernel_sin` and
//! `__kernel_cos` of FreeBSD's msun (also musl's and the `libm` crate's),
//! error below one ulp; `libm::sin`/`libm::cos` evaluate exactly these
//! kernels for such arguments (after a check for tiny `x`, where the
//! kernels return the same values), which the tests check bit for bit
//! (except the sign of sin(-0)).
//! Larger angles fall back to the ordinary `sin_cos`.
//!
//! The kernels are Copyright (C) 1993 by Sun Microsystems, Inc.:
//! "Developed at SunSoft, a Sun Microsystems, Inc. business. Permission to
//! use, copy, modify, and distribute this software is freely granted,
//! provided that this notice is preserved."

/// Largest `|x|` the kernels serve (just below pi/4 = 0.78539816...).
pub(crate) const KERNEL_LIMIT: f64 = 0.785;

/// `(sin x, cos x)` of an `f64`; a polynomial for `|x| <= KERNEL_LIMIT`.
#[inline]
pub(crate) fn sin_cos_f64(x: f64) -> (f64, f64) {
    if x.abs() <= KERNEL_LIMIT {
        (kernel_sin(x), kernel_cos(x))
    } else {
        <f64 as nalgebra::ComplexField>::sin_cos(x)
    }
}

// The coefficients as published (msun); they round to the same doubles.
#[allow(clippy::excessive_precision)]
#[inline(always)]
fn kernel_sin(x: f64) -> f64 {
    const S1: f64 = -1.666_666_666_666_663_243_48e-01;
    const S2: f64 = 8.333_333_333_322_489_461_24e-03;
    const S3: f64 = -1.984_126_982_985_794_931_34e-04;
    const S4: f64 = 2.755_731_370_707_006_767_89e-06;
    const S5: f64 = -2.505_076_025_340_686_341_95e-08;
    const S6: f64 = 1.589_690_995_211_550_102_21e-10;
    let z = x * x;
    let w = z * z;
    let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let v = z * x;
    x + v * (S1 + z * r)
}

#[allow(clippy::excessive_precision)]
#[inline(always)]
fn kernel_cos(x: f64) -> f64 {
    const C1: f64 = 4.166_666_666_666_660_190_37e-02;
    const C2: f64 = -1.388_888_888_887_410_957_49e-03;
    const C3: f64 = 2.480_158_728_947_672_941_78e-05;
    const C4: f64 = -2.755_731_435_139_066_330_35e-07;
    const C5: f64 = 2.087_572_321_298_174_827_90e-09;
    const C6: f64 = -1.135_964_755_778_819_482_65e-11;
    let z = x * x;
    let w = z * z;
    let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    w + (((1.0 - w) - hz) + z * r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernels_equal_libm_bit_for_bit_on_their_range() {
        let mut next = crate::noise::lcg_uniform(11);
        let mut xs: std::vec::Vec<f64> = (0..200_000).map(|_| next() * KERNEL_LIMIT).collect();
        xs.extend([
            0.0,
            -0.0,
            1e-300,
            -1e-12,
            1e-8,
            KERNEL_LIMIT,
            -KERNEL_LIMIT,
            0.5237,
        ]);
        for x in xs {
            let (s, c) = sin_cos_f64(x);
            // `==`: equal bits, except that sin(-0) may come out +0.
            assert!(s == libm::sin(x), "sin {x:e}");
            assert!(c == libm::cos(x), "cos {x:e}");
        }
    }

    #[test]
    fn large_angles_fall_back_and_stay_accurate() {
        for x in [0.786, -0.9, 1.5, 3.0, -20.0, 1e6] {
            let (s, c) = sin_cos_f64(x);
            assert!((s - libm::sin(x)).abs() <= 2e-16 * (1.0 + x.abs()), "{x}");
            assert!((c - libm::cos(x)).abs() <= 2e-16 * (1.0 + x.abs()), "{x}");
        }
        let (s, c) = sin_cos_f64(f64::NAN);
        assert!(s.is_nan() && c.is_nan());
    }
}
