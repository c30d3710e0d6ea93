//! The 12-parameter calibration models of the seed paper.
//!
//! Both models are plain data (row-major arrays), `const`-constructible, and applying one is
//! nine multiply-adds and three additions.

use crate::Real;
use nalgebra::{Matrix3, Vector3};

/// Accelerometer calibration, seed eq. 4: **`A = P·R + P0`**.
///
/// `R` is the raw reading in body axes (counts or any unit), `A` the calibrated,
/// gravity-positive acceleration in g (a level, still device gives `(0, 0, 1)`).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct AccelCalibration<T> {
    /// `P`, row-major: scale, cross-axis coupling and misalignment.
    pub matrix: [[T; 3]; 3],
    /// `P0`: the offset added after the matrix, in g.
    pub offset: [T; 3],
}

/// Magnetometer calibration, seed eq. 9: **`M = P·(R − P0)`**.
///
/// `P0` is the hard-iron offset (in raw units); `P` removes soft iron, scale and the
/// misalignment to the accelerometer. `M` is in whatever unit the fit chose (the project's fits
/// keep the field strength in the raw unit times the sensor scale when that is known).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct MagCalibration<T> {
    /// `P`, row-major: soft iron, scale and misalignment.
    pub matrix: [[T; 3]; 3],
    /// `P0`: the hard-iron offset, subtracted before the matrix, in raw units.
    pub offset: [T; 3],
}

/// The earth field seen during calibration, used by [`Compass`](crate::Compass) to detect
/// magnetic disturbances.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Reference<T> {
    /// Mean |M| after calibration, in the calibrated unit.
    pub field: T,
    /// Mean dip (inclination) angle between the horizontal and M, in radians, positive down.
    pub dip: T,
}

/// Both calibrations, plus the optional reference field for the disturbance check.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Calibration<T> {
    /// Accelerometer model.
    pub accel: AccelCalibration<T>,
    /// Magnetometer model.
    pub mag: MagCalibration<T>,
    /// Field strength and dip at calibration time, if known.
    #[cfg_attr(
        feature = "serde",
        serde(default, skip_serializing_if = "Option::is_none")
    )]
    pub reference: Option<Reference<T>>,
}

/// `matrix · v`, written out (nine multiply-adds, no temporaries).
#[inline(always)]
fn mul<T: Real>(m: &[[T; 3]; 3], v: &Vector3<T>) -> Vector3<T> {
    let [[a, b, c], [d, e, f], [g, h, i]] = *m;
    Vector3::new(
        a * v.x + b * v.y + c * v.z,
        d * v.x + e * v.y + f * v.z,
        g * v.x + h * v.y + i * v.z,
    )
}

fn to_matrix<T: Real>(m: &[[T; 3]; 3]) -> Matrix3<T> {
    let [[a, b, c], [d, e, f], [g, h, i]] = *m;
    Matrix3::new(a, b, c, d, e, f, g, h, i)
}

fn from_matrix<T: Real>(m: &Matrix3<T>) -> [[T; 3]; 3] {
    [
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ]
}

fn all_finite<T: Real>(m: &[[T; 3]; 3], v: &[T; 3]) -> bool {
    m.iter().flatten().chain(v.iter()).all(|x| x.is_finite())
}

/// The parts both 12-parameter models share: construction, conversion, validity, default.
macro_rules! twelve_parameter_model {
    ($Model:ident, $identity_doc:literal) => {
        impl<T: Real> $Model<T> {
            /// A calibration from `P` (row-major) and `P0`; usable in `const` items.
            pub const fn new(matrix: [[T; 3]; 3], offset: [T; 3]) -> Self {
                Self { matrix, offset }
            }

            #[doc = $identity_doc]
            pub fn identity() -> Self {
                Self::from_parts(&Matrix3::identity(), &Vector3::zeros())
            }

            /// A calibration from nalgebra types.
            pub fn from_parts(matrix: &Matrix3<T>, offset: &Vector3<T>) -> Self {
                Self::new(from_matrix(matrix), [offset.x, offset.y, offset.z])
            }

            /// `P` as a nalgebra matrix.
            pub fn matrix(&self) -> Matrix3<T> {
                to_matrix(&self.matrix)
            }

            /// `P0` as a nalgebra vector.
            pub fn offset(&self) -> Vector3<T> {
                Vector3::from(self.offset)
            }

            /// `true` when every parameter is finite and `P` is invertible.
            pub fn is_valid(&self) -> bool {
                all_finite(&self.matrix, &self.offset) && self.matrix().determinant() != T::zero()
            }
        }

        impl<T: Real> Default for $Model<T> {
            fn default() -> Self {
                Self::identity()
            }
        }
    };
}

twelve_parameter_model!(
    AccelCalibration,
    "The identity calibration: `A = R` (raw readings already in g)."
);
twelve_parameter_model!(MagCalibration, "The identity calibration: `M = R`.");

impl<T: Real> AccelCalibration<T> {
    /// Applies the model: `A = P·R + P0`.
    #[inline]
    pub fn apply(&self, raw: &Vector3<T>) -> Vector3<T> {
        mul(&self.matrix, raw) + Vector3::from(self.offset)
    }
}

impl<T: Real> MagCalibration<T> {
    /// Applies the model: `M = P·(R − P0)`.
    #[inline]
    pub fn apply(&self, raw: &Vector3<T>) -> Vector3<T> {
        mul(&self.matrix, &(raw - Vector3::from(self.offset)))
    }
}

impl<T: Real> Calibration<T> {
    /// Both calibrations, without a reference field; usable in `const` items.
    pub const fn new(accel: AccelCalibration<T>, mag: MagCalibration<T>) -> Self {
        Self {
            accel,
            mag,
            reference: None,
        }
    }

    /// The same calibration with the field strength and dip (radians) seen when it was made.
    pub const fn with_reference(mut self, field: T, dip: T) -> Self {
        self.reference = Some(Reference { field, dip });
        self
    }

    /// The identity calibration for both sensors.
    pub fn identity() -> Self {
        Self::new(AccelCalibration::identity(), MagCalibration::identity())
    }

    /// `true` when both models are finite and invertible and the reference (if any) is finite,
    /// with a positive field.
    pub fn is_valid(&self) -> bool {
        self.accel.is_valid()
            && self.mag.is_valid()
            && self
                .reference
                .is_none_or(|r| r.field.is_finite() && r.field > T::zero() && r.dip.is_finite())
    }
}

impl<T: Real> Default for Calibration<T> {
    fn default() -> Self {
        Self::identity()
    }
}
