//! Calibration fits, all `no_std` and without heap: every fit either accumulates fixed-size
//! sums in one pass or visits a [`Samples`] set a bounded number of times, so the same code
//! runs on a microcontroller over a replayable stream (e.g. samples in flash) and on a host over
//! a slice.
//!
//! - [`source`]: the one trait for replayable sample sets, with `map`/`step_by` adapters.
//! - [`accel`]: the accelerometer, from the six positions of seed Table 1 (eq. 5-6) and refined
//!   by the |A| = 1 g sphere constraint over static poses of unknown orientation (or, for a
//!   rotation that is never still, jointly with its quasi-static blocks).
//! - [`axis_search`]: the magnetometer axis map that makes the dip constant (wrong signs).
//! - [`still`]: finds the stationary stretches of a continuous recording.
//! - [`ellipsoid`]: algebraic ellipsoid fit with a positive-definite result, then robust
//!   geometric refinement (hard iron and symmetric soft iron).
//! - [`misalignment`]: the rotation between magnetometer and accelerometer from the constant dip.
//! - [`coverage`]: how much of the sphere of directions the samples cover.
//! - [`field_hold`]: the field of samples that repeat a magnetometer read more slowly than the
//!   accelerometer, interpolated between its readings.
//! - [`procrustes`]: the rotation that best maps one set of directions onto another.
//! - [`session`]: the calibration pipeline: a whole calibration (all of the above) from a
//!   session, static shots or a magnetometer-only log, with its quality figures.
//! - [`verdict`]: the acceptance thresholds and the one verdict every input shape gets.
//! - [`alignment`]: the body axes from rotation runs (rolls about body x, level turns).

pub mod accel;
pub mod alignment;
pub mod axis_search;
pub mod coverage;
pub mod ellipsoid;
pub mod field_hold;
pub mod misalignment;
pub(crate) mod numeric;
pub mod procrustes;
pub(crate) mod rotation;
#[cfg(feature = "baseline")]
pub mod seed;
pub mod session;
pub mod source;
pub mod still;
pub mod verdict;

use crate::Real;
use nalgebra::Vector3;
pub use source::Source;

/// One paired reading: raw (or partly calibrated) accelerometer and magnetometer vectors in body
/// axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample<T> {
    /// Accelerometer reading.
    pub accel: Vector3<T>,
    /// Magnetometer reading.
    pub mag: Vector3<T>,
}

/// A set of [`Sample`]s that a fit may visit more than once, in the same order each time: any
/// [`Source`] of them (slices and arrays; firmware can implement [`Source`] for a stream stored
/// in flash or for a sensor log that can be replayed).
pub trait Samples<T>: Source<Item = Sample<T>> {}

impl<T, S: Source<Item = Sample<T>> + ?Sized> Samples<T> for S {}

/// The six stationary positions of seed Table 1, named by the gravity-positive reading each
/// gives (the body axis that points down).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Position {
    /// 1: level, z down: A = (0, 0, +1).
    ZDown = 1,
    /// 2: upside down, z up: A = (0, 0, −1).
    ZUp = 2,
    /// 3: right side down, y down: A = (0, +1, 0).
    YDown = 3,
    /// 4: left side down, y up: A = (0, −1, 0).
    YUp = 4,
    /// 5: nose down, x down: A = (+1, 0, 0).
    XDown = 5,
    /// 6: nose up, x up: A = (−1, 0, 0).
    XUp = 6,
}

impl Position {
    /// All six, in Table 1 order.
    pub const ALL: [Position; 6] = [
        Position::ZDown,
        Position::ZUp,
        Position::YDown,
        Position::YUp,
        Position::XDown,
        Position::XUp,
    ];

    /// The Table 1 row number, 1..=6.
    pub const fn number(self) -> u8 {
        self as u8
    }

    /// The position of Table 1 row `number` (1..=6).
    pub const fn from_number(number: u8) -> Option<Position> {
        match number {
            1 => Some(Position::ZDown),
            2 => Some(Position::ZUp),
            3 => Some(Position::YDown),
            4 => Some(Position::YUp),
            5 => Some(Position::XDown),
            6 => Some(Position::XUp),
            _ => None,
        }
    }

    /// The gravity-positive acceleration in this position, in g.
    pub fn gravity<T: Real>(self) -> Vector3<T> {
        let (o, l) = (T::zero(), T::one());
        match self {
            Position::ZDown => Vector3::new(o, o, l),
            Position::ZUp => Vector3::new(o, o, -l),
            Position::YDown => Vector3::new(o, l, o),
            Position::YUp => Vector3::new(o, -l, o),
            Position::XDown => Vector3::new(l, o, o),
            Position::XUp => Vector3::new(-l, o, o),
        }
    }

    /// Which face goes down, in plain words.
    pub const fn description(self) -> &'static str {
        match self {
            Position::ZDown => "level, top side up (z down)",
            Position::ZUp => "upside down (z up)",
            Position::YDown => "right side down (y down)",
            Position::YUp => "left side down (y up)",
            Position::XDown => "nose down (x down)",
            Position::XUp => "nose up (x up)",
        }
    }

    /// The position whose gravity direction is nearest to `a` (any scale), with the cosine of
    /// the angle between them; `None` for a zero or non-finite vector.
    pub fn nearest<T: Real>(a: &Vector3<T>) -> Option<(Position, T)> {
        let norm = a.norm();
        if !(norm.is_finite() && norm > T::zero()) {
            return None;
        }
        let (ax, ay, az) = (a.x.abs(), a.y.abs(), a.z.abs());
        let (axis, component) = if ax >= ay && ax >= az {
            (0, a.x)
        } else if ay >= az {
            (1, a.y)
        } else {
            (2, a.z)
        };
        let position = match (axis, component > T::zero()) {
            (0, true) => Position::XDown,
            (0, false) => Position::XUp,
            (1, true) => Position::YDown,
            (1, false) => Position::YUp,
            (_, true) => Position::ZDown,
            (_, false) => Position::ZUp,
        };
        Some((position, component.abs() / norm))
    }
}

impl core::fmt::Display for Position {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "position {} ({})", self.number(), self.description())
    }
}
