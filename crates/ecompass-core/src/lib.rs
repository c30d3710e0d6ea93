//! # ecompass-core
//!
//! Calibration and tilt-compensated heading for an electronic compass built from a triaxial
//! MEMS accelerometer and a triaxial magnetometer, after Kuncar, Sysel and Urbanek (2016),
//! "Calibration of Triaxial Accelerometer and Triaxial Magnetometer for Tilt Compensated
//! Electronic Compass".
//!
//! `#![no_std]`, no heap, every type generic over the float type ([`Real`]: `f32` or `f64`).
//!
//! ## What is here
//! - [`model`]: the 12-parameter calibration models, accelerometer `A = P·R + P0` (seed eq. 4)
//!   and magnetometer `M = P·(R − P0)` (seed eq. 9), and their bundle [`Calibration`], all
//!   `const`-constructible so firmware can embed a calibration as a `const`.
//! - [`axes`]: [`AxisMap`], the signed permutation from a chip's axes to the body axes.
//! - [`attitude`]: roll, pitch, tilt compensation and heading, in the seed's trigonometric form
//!   (with eq. 17 corrected) and in a trig-free vector form; declination to true heading.
//! - [`compass`]: [`Compass`], which takes raw readings, applies the calibration and returns the
//!   attitude or a typed reason why no trustworthy heading exists ([`Invalid`]).
//! - [`fit`]: the calibration fits (six positions, |A| = 1 g sphere, ellipsoid, misalignment
//!   from the dip, roll runs and shots) and [`fit::session::calibrate`], a whole calibration
//!   with its quality figures and verdict; fixed memory, bounded passes over a replayable
//!   sample set, so the firmware runs the same code as the host.
//!
//! ## Conventions
//! | quantity | convention |
//! |---|---|
//! | body frame | x forward, y right, z down (NED body) |
//! | accelerometer | *gravity-positive*: a level, still device reads `A = (0, 0, +1)` g |
//! | roll γ | right side down positive |
//! | pitch ρ | nose up positive |
//! | heading ψ | clockwise from magnetic north, in [0°, 360°) |
//! | true heading | ψ + declination (east positive), wrapped to [0°, 360°) |
//! | rotation | `C = Rγ·Rρ·Rψ` maps earth (NED) vectors into the body frame |
//! | angles | radians in this crate; [`Attitude`] has degree accessors |
//!
//! ## Host and firmware give the same numbers
//! nalgebra is used with `default-features = false` and the feature **`libm-force`**, not
//! `libm`: with plain `libm`, simba switches to the standard library's math as soon as anything
//! in the build enables `std` (the CLI does), so a host build and a firmware build would round
//! `atan2`, `sin` and `sqrt` differently. With `libm-force` both call the same `libm` routines, so a
//! heading computed on the host can be compared with the firmware's to the last bit.
//!
//! ## Features
//! - `serde`: `Serialize`/`Deserialize` for the calibration types (no_std serde), producing the
//!   JSON of the project's design (`{"matrix": [[..],[..],[..]], "offset": [..]}`, row-major).
//! - `baseline`: `fit::seed`, the seed paper's calibration as printed (eq. 5-6 and a plain
//!   ellipsoid), kept only to measure what the project's fits gain over it; not for calibrating a
//!   compass. Off by default.
//!
//! ## Example
//! ```
//! use ecompass_core::{AccelCalibration, Calibration, Compass, MagCalibration};
//!
//! // A calibration as `ecompass-cli export --format rust` writes it.
//! const CAL: Calibration<f32> = Calibration::new(
//!     AccelCalibration::new([[0.001, 0.0, 0.0], [0.0, 0.001, 0.0], [0.0, 0.0, 0.001]], [0.0; 3]),
//!     MagCalibration::new([[1.5, 0.0, 0.0], [0.0, 1.5, 0.0], [0.0, 0.0, 1.5]], [10.0, -4.0, 2.0]),
//! );
//! let compass = Compass::new(CAL);
//! // Raw counts in body axes: level, nose pointing to magnetic north-east.
//! let attitude = compass.attitude_from_counts([0, 0, 1000], [232, -224, 655]).unwrap();
//! assert!(attitude.roll_deg().abs() < 0.1 && attitude.pitch_deg().abs() < 0.1);
//! assert!((attitude.heading_deg() - 45.0).abs() < 1.0);
//! ```
#![cfg_attr(not(test), no_std)]
#![deny(missing_docs)]
#![deny(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]
// `!(x > limit)` is how this crate makes NaN fail a check; `partial_cmp` would only obscure it.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

#[cfg(test)]
extern crate std;

pub mod attitude;
pub mod axes;
pub mod compass;
pub mod fit;
mod math;
pub mod model;

pub use attitude::{
    heading_from_horizontal, heading_trig, heading_vector, roll_pitch, tilt_compensate,
    true_heading, wrap_two_pi, Attitude,
};
pub use axes::{AxisError, AxisMap};
pub use compass::{Compass, Invalid, Limits};
pub use model::{AccelCalibration, Calibration, MagCalibration, Reference};
pub use nalgebra::{Matrix3, Vector3};

/// The float type every public item is generic over: `f32` or `f64`, and no other (the trait is
/// sealed).
///
/// A real field for nalgebra, `Copy`, converting losslessly from the `i16` counts a sensor
/// produces, and carrying the math kernels of the [`Compass`]: for `f32` a polynomial `atan2` and
/// `sin`/`cos` and, on hard-float ARM, the FPU's square root; for `f64` libm. Each kernel gives
/// the same bits on the host and on the firmware.
pub trait Real: nalgebra::RealField + Copy + From<i16> + sealed::Sealed {
    /// `√self`, correctly rounded for both types (error ≤ 0.5 ulp).
    ///
    /// `f32`: the FPU's `vsqrt.f32` on hard-float ARM (one instruction, against about 55 for
    /// libm's `sqrtf` on a Cortex-M4F), libm's `sqrtf` elsewhere; both correctly rounded, so the
    /// result is the same bit for bit. `f64`: libm's `sqrt`.
    fn fast_sqrt(self) -> Self;

    /// The four-quadrant arctangent `atan2(self, x)` (`self` is `y`), in [−π, π].
    ///
    /// `f32`: a degree-8 polynomial, error at most 2.0·10⁻⁷ rad (1.75 ulp; a C library's
    /// `atan2f`: 2.5·10⁻⁷ rad), measured against `f64` over 2·10⁷ random pairs; about 40
    /// instructions on a Cortex-M4F against libm's 90. Signed zeros, ±π/2, ±π and NaN as IEEE 754
    /// gives them. `f64`: libm's `atan2`.
    fn fast_atan2(self, x: Self) -> Self;

    /// `(sin self, cos self)`.
    ///
    /// `f32`: Cody–Waite reduction and short polynomials, error at most 1.2·10⁻⁷ absolute for
    /// |x| ≤ 100 (a C library's pair: 6·10⁻⁸), measured against `f64` on a grid of step 10⁻³;
    /// a few hundred bytes of flash where libm's `sinf`/`cosf` bring about 8 KiB. NaN and
    /// infinities give NaN. `f64`: libm's `sin` and `cos`.
    fn fast_sin_cos(self) -> (Self, Self);
}

/// [`Real`] is implemented for `f32` and `f64` only (in `math`).
mod sealed {
    /// The supertrait no other crate can implement.
    pub trait Sealed {}
}

/// Converts an `f64` constant into `T` (exact for `f64`, rounded to nearest for `f32`).
#[inline(always)]
pub(crate) fn c<T: Real>(value: f64) -> T {
    nalgebra::convert(value)
}

/// Radians to degrees.
#[inline]
pub fn degrees<T: Real>(radians: T) -> T {
    radians * c(180.0 / core::f64::consts::PI)
}

/// Degrees to radians.
#[inline]
pub fn radians<T: Real>(degrees: T) -> T {
    degrees * c(core::f64::consts::PI / 180.0)
}
