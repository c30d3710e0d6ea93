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
//! let attitude = compass.update_raw([0, 0, 1000], [232, -224, 655]).unwrap();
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
pub mod model;

pub use attitude::{
    heading_from_horizontal, heading_trig, heading_vector, roll_pitch, tilt_compensate,
    true_heading, wrap_two_pi, Attitude,
};
pub use axes::{AxisError, AxisMap};
pub use compass::{Compass, Invalid, Limits};
pub use model::{AccelCalibration, Calibration, MagCalibration, Reference};
pub use nalgebra::{Matrix3, Vector3};

/// The float type every public item is generic over: `f32` or `f64`.
///
/// Anything nalgebra calls a real field, that is `Copy` and converts losslessly from the `i16`
/// counts a sensor produces.
pub trait Real: nalgebra::RealField + Copy + From<i16> {}

impl<T: nalgebra::RealField + Copy + From<i16>> Real for T {}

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
