//! The compass's math kernels, behind the methods of [`Real`](crate::Real).
//!
//! For `f32`, [`f32`] has a polynomial `atan2`, a small `sin`/`cos` pair and, on hard-float ARM,
//! the FPU's square root; everything else (and all of `f64`) is libm through nalgebra's
//! `libm-force`, so that host and firmware round the same way. Every kernel is plain IEEE 754
//! arithmetic without fused operations, so it gives the same bits on every target.

pub(crate) mod f32;

use crate::Real;
use nalgebra::{ComplexField, RealField};

impl crate::sealed::Sealed for f32 {}
impl crate::sealed::Sealed for f64 {}

impl Real for f32 {
    #[inline(always)]
    fn fast_sqrt(self) -> Self {
        f32::sqrt(self)
    }

    #[inline(always)]
    fn fast_atan2(self, x: Self) -> Self {
        f32::atan2(self, x)
    }

    #[inline]
    fn fast_sin_cos(self) -> (Self, Self) {
        f32::sin_cos(self)
    }
}

/// `f64` keeps libm for everything: correctly rounded `sqrt`, and `atan2`, `sin`, `cos` within
/// an ulp; the Cortex-M4F has no double-precision FPU to gain from.
impl Real for f64 {
    #[inline(always)]
    fn fast_sqrt(self) -> Self {
        <f64 as ComplexField>::sqrt(self)
    }

    #[inline(always)]
    fn fast_atan2(self, x: Self) -> Self {
        <f64 as RealField>::atan2(self, x)
    }

    #[inline]
    fn fast_sin_cos(self) -> (Self, Self) {
        <f64 as ComplexField>::sin_cos(self)
    }
}

#[cfg(test)]
mod tests {
    use crate::Real;
    use nalgebra::{ComplexField, RealField};

    /// `f32` takes the kernels of [`super::f32`], `f64` takes libm (the generic
    /// `RealField`/`ComplexField` methods, which `libm-force` routes to libm).
    #[test]
    fn f32_uses_the_kernels_and_f64_uses_libm() {
        let (y, x) = (0.3f32, -0.7f32);
        assert_eq!(y.fast_atan2(x).to_bits(), super::f32::atan2(y, x).to_bits());
        assert_eq!(0.5f32.fast_sin_cos(), super::f32::sin_cos(0.5));
        assert_eq!(2.0f32.fast_sqrt(), <f32 as ComplexField>::sqrt(2.0));
        let (y, x) = (0.3f64, -0.7f64);
        assert_eq!(
            y.fast_atan2(x).to_bits(),
            <f64 as RealField>::atan2(y, x).to_bits()
        );
        assert_eq!(0.5f64.fast_sin_cos(), <f64 as ComplexField>::sin_cos(0.5));
        assert_eq!(2.0f64.fast_sqrt(), <f64 as ComplexField>::sqrt(2.0));
    }
}
