//! Affine scalings between physical units and a network's normalised units.

use crate::real::Real;

/// An affine, per-component scaling `x_norm = (x - center) / half_range`.
///
/// With `center` the midpoint and `half_range` half the span of the training
/// data, the training data maps into `[-1, 1]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scaling<T, const N: usize> {
    /// Midpoint of the training range of each component (physical units).
    pub center: [T; N],
    /// Half the training range of each component (physical units, > 0).
    pub half_range: [T; N],
}

impl<T: Real, const N: usize> Scaling<T, N> {
    /// Physical to normalised: `(x - center) / half_range`.
    #[inline]
    pub fn normalize(&self, x: &[T; N]) -> [T; N] {
        let mut out = *x;
        for ((o, c), h) in out.iter_mut().zip(&self.center).zip(&self.half_range) {
            *o = (*o - *c) / *h;
        }
        out
    }

    /// Normalised to physical: `center + half_range * y`.
    #[inline]
    pub fn denormalize(&self, y: &[T; N]) -> [T; N] {
        let mut out = *y;
        for ((o, c), h) in out.iter_mut().zip(&self.center).zip(&self.half_range) {
            *o = *c + *h * *o;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalize_then_denormalize_is_identity() {
        let s = Scaling::<f64, 3> {
            center: [0.1, -2.0, 5.0],
            half_range: [0.5, 3.0, 0.25],
        };
        let x = [0.35, 1.0, 4.9];
        let back = s.denormalize(&s.normalize(&x));
        for (a, b) in back.iter().zip(&x) {
            assert!((a - b).abs() < 1e-15);
        }
        // the ends of the range map to -1 and +1
        let n = s.normalize(&[0.6, -5.0, 5.25]);
        assert!((n[0] - 1.0).abs() < 1e-15 && (n[1] + 1.0).abs() < 1e-15);
        assert!((n[2] - 1.0).abs() < 1e-15);
    }
}
