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
    /// `(sin x, cos x)`, the same values as `sin_cos` to within an ulp
    /// (`f64`) or the bound of [`crate::fmath::sin_cos`] (`f32`); for
    /// `f64` with `|x| <= 0.785` a call-free polynomial (the msun kernels,
    /// bit-identical to the `libm` crate), which the plant's dynamics use.
    fn sin_cos_fast(self) -> (Self, Self);
    /// Square root: `f64` as [`nalgebra::ComplexField::sqrt`] (`libm`);
    /// `f32` through [`crate::fmath::sqrt`] (the FPU's `vsqrt.f32` on
    /// a hard-float ARM; the same bits: both are correctly rounded).
    fn core_sqrt(self) -> Self;
    /// `(sin x, cos x)`: `f64` as `sin_cos` (`libm`), `f32` through
    /// [`crate::fmath::sin_cos`] (no `f64` kernel; error bound there).
    fn core_sin_cos(self) -> (Self, Self);
    /// `asin x`: `f64` `libm`, `f32` [`crate::fmath::asin`].
    fn core_asin(self) -> Self;
    /// `atan2(self, x)`: `f64` `libm`, `f32` [`crate::fmath::atan2`].
    fn core_atan2(self, x: Self) -> Self;
    /// `acos x`: `f64` `libm`, `f32` [`crate::fmath::acos`].
    fn core_acos(self) -> Self;
    /// `cos x`: `f64` `libm`, `f32` [`crate::fmath::sin_cos`]'s cosine.
    fn core_cos(self) -> Self;
    /// The Euclidean norm of a vector, `sqrt` of nalgebra's
    /// `norm_squared` through [`Real::core_sqrt`] (for `f64` the same
    /// bits as nalgebra's `norm`, which is `norm_squared().sqrt()`).
    #[inline]
    fn core_norm<const N: usize>(v: &nalgebra::SVector<Self, N>) -> Self {
        v.norm_squared().core_sqrt()
    }
    /// An unsigned integer as this scalar (`as`; exact below 2^24 for `f32`).
    fn of_u32(n: u32) -> Self;
    /// A signed integer as this scalar (`as`; exact below 2^24 for `f32`).
    fn of_i32(n: i32) -> Self;
    /// This scalar as an integer (`as`: towards zero, saturating, NaN to 0).
    fn trunc_i32(self) -> i32;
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
    #[inline]
    fn core_sqrt(self) -> Self {
        <f64 as nalgebra::ComplexField>::sqrt(self)
    }
    #[inline]
    fn core_sin_cos(self) -> (Self, Self) {
        <f64 as nalgebra::ComplexField>::sin_cos(self)
    }
    #[inline]
    fn core_asin(self) -> Self {
        <f64 as nalgebra::ComplexField>::asin(self)
    }
    #[inline]
    fn core_atan2(self, x: Self) -> Self {
        <f64 as nalgebra::RealField>::atan2(self, x)
    }
    #[inline]
    fn core_acos(self) -> Self {
        <f64 as nalgebra::ComplexField>::acos(self)
    }
    #[inline]
    fn core_cos(self) -> Self {
        <f64 as nalgebra::ComplexField>::cos(self)
    }
    #[inline]
    fn of_u32(n: u32) -> Self {
        n as f64
    }
    #[inline]
    fn of_i32(n: i32) -> Self {
        n as f64
    }
    #[inline]
    fn trunc_i32(self) -> i32 {
        self as i32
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
        crate::fmath::sin_cos(self)
    }
    #[inline(always)]
    fn core_sqrt(self) -> Self {
        crate::fmath::sqrt(self)
    }
    #[inline]
    fn core_sin_cos(self) -> (Self, Self) {
        crate::fmath::sin_cos(self)
    }
    #[inline]
    fn core_asin(self) -> Self {
        crate::fmath::asin(self)
    }
    #[inline]
    fn core_atan2(self, x: Self) -> Self {
        crate::fmath::atan2(self, x)
    }
    #[inline]
    fn core_acos(self) -> Self {
        crate::fmath::acos(self)
    }
    #[inline]
    fn core_cos(self) -> Self {
        crate::fmath::sin_cos(self).1
    }
    #[inline]
    fn of_u32(n: u32) -> Self {
        n as f32
    }
    #[inline]
    fn of_i32(n: i32) -> Self {
        n as f32
    }
    #[inline]
    fn trunc_i32(self) -> i32 {
        self as i32
    }
}
