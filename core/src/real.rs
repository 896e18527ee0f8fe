//! The scalar abstraction: one code path for `f32` and `f64`.

use nalgebra::RealField;

/// A real scalar the core computes in: `f32` or `f64`.
///
/// It is nalgebra's [`RealField`] (whose math functions come from `libm` in
/// `no_std` builds) plus `Copy` and a lossy conversion from `f64` constants.
pub trait Real: RealField + Copy {
    /// Converts an `f64` constant to this scalar (rounding for `f32`).
    fn c(value: f64) -> Self;
    /// Converts this scalar to `f64` (exact for both `f32` and `f64`).
    fn to_f64(self) -> f64;
    /// Machine epsilon of this scalar.
    fn eps() -> Self;
    /// `true` when the value is neither NaN nor infinite.
    fn finite(self) -> bool;
    /// `e^x` for `x <= 0` (positive arguments count as 0), for the
    /// Gaussian units of [`crate::learned::rbf::Rbf`]: `f64` uses the same
    /// `exp` as [`nalgebra::ComplexField::exp`] (within an ulp); `f32` uses
    /// the branch-free [`crate::fast_exp::exp_nonpositive`], which
    /// vectorises (relative error <= 1e-6 down to `e^-87.3`, below that
    /// 1.2e-38 instead of a smaller number).
    fn exp_nonpositive(self) -> Self;
    /// `(sin x, cos x)`, the same values as `sin_cos` to within an ulp; for
    /// `f64` with `|x| <= 0.785` a call-free polynomial (the msun kernels,
    /// bit-identical to the `libm` crate), which the plant's dynamics use.
    fn sin_cos_fast(self) -> (Self, Self);
}

impl Real for f64 {
    #[inline]
    fn c(value: f64) -> Self {
        value
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self
    }
    #[inline]
    fn eps() -> Self {
        f64::EPSILON
    }
    #[inline]
    fn finite(self) -> bool {
        self.is_finite()
    }
    #[inline]
    fn exp_nonpositive(self) -> Self {
        <f64 as nalgebra::ComplexField>::exp(if self > 0.0 { 0.0 } else { self })
    }
    #[inline]
    fn sin_cos_fast(self) -> (Self, Self) {
        crate::trig::sin_cos_f64(self)
    }
}

impl Real for f32 {
    #[inline]
    fn c(value: f64) -> Self {
        value as f32
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self as f64
    }
    #[inline]
    fn eps() -> Self {
        f32::EPSILON
    }
    #[inline]
    fn finite(self) -> bool {
        self.is_finite()
    }
    #[inline(always)]
    fn exp_nonpositive(self) -> Self {
        crate::fast_exp::exp_nonpositive(self)
    }
    #[inline]
    fn sin_cos_fast(self) -> (Self, Self) {
        <f32 as nalgebra::ComplexField>::sin_cos(self)
    }
}
