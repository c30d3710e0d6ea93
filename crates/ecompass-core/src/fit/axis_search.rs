//! Finds the magnetometer's axis map from the data when the dip is not constant.
//!
//! Users get chip axis maps wrong, and public drivers disagree on whether the LSM303AGR
//! magnetometer's z shares the accelerometer's frame. A wrong sign or a swap of the
//! magnetometer's axes relative to the accelerometer's never gives a clean calibration: the
//! angle between gravity and the field (the dip) then changes with the orientation. With the
//! ellipsoid-corrected field `m = W·(R − c)` and calibrated gravity `a`, a different chip-to-body
//! map `P` of the magnetometer turns the corrected field into `P·m` (the ellipsoid of mapped
//! readings is `P·W·Pᵀ` about `P·c`), so every one of the 48 signed permutations, mirrored ones
//! included, is scored by the spread of the dip `asin(â·P m̂)` over gravity-weighted samples
//! without refitting. [`rank_mag_axes`] returns the best two; the data decide, not a handedness
//! rule: a magnetometer whose frame is left-handed relative to the accelerometer needs a
//! mirrored map.
//!
//! Cost: 48 dip statistics per sample, one pass; no heap.

use crate::fit::misalignment::{gravity_weight, DEFAULT_GRAVITY_TOLERANCE};
use crate::fit::Samples;
use crate::{c, AccelCalibration, AxisMap, MagCalibration, Real};

/// One candidate map and the dip it gives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisCandidate<T> {
    /// The map applied after the current one (body → corrected body axes).
    pub map: AxisMap,
    /// Weighted mean dip, radians.
    pub dip: T,
    /// Weighted RMS spread of the dip about its mean, radians.
    pub spread: T,
}

/// The two magnetometer maps (relative to the current one) that make the dip most nearly
/// constant, best first; `None` when no sample has a usable gravity reading.
pub fn rank_mag_axes<T: Real, S: Samples<T> + ?Sized>(
    samples: &S,
    accel: &AccelCalibration<T>,
    mag: &MagCalibration<T>,
) -> Option<[AxisCandidate<T>; 2]> {
    // Per map: Σw, Σw·dip, Σw·dip².
    let mut sums = [(T::zero(), T::zero(), T::zero()); 48];
    let tolerance = c(DEFAULT_GRAVITY_TOLERANCE);
    samples.for_each(|s| {
        let a = accel.apply(&s.accel);
        let m = mag.apply(&s.mag);
        let w = gravity_weight(&a, tolerance);
        let denominator = a.norm() * m.norm();
        if !(w > T::zero() && denominator > T::zero() && denominator.is_finite()) {
            return;
        }
        for (map, sum) in AxisMap::all().zip(sums.iter_mut()) {
            let sin = (a.dot(&map.apply(&m)) / denominator)
                .max(-T::one())
                .min(T::one());
            let dip = sin.asin();
            sum.0 += w;
            sum.1 += w * dip;
            sum.2 += w * dip * dip;
        }
    });
    let mut candidates = [AxisCandidate {
        map: AxisMap::IDENTITY,
        dip: T::zero(),
        spread: T::zero(),
    }; 48];
    for ((map, (w, s1, s2)), out) in AxisMap::all().zip(sums).zip(candidates.iter_mut()) {
        if !(w > T::zero()) {
            return None;
        }
        let dip = s1 / w;
        let spread = (s2 / w - dip * dip).max(T::zero()).sqrt();
        *out = AxisCandidate { map, dip, spread };
    }
    // The current map's dip sign is the hemisphere's (a wrong axis scatters the dip but
    // rarely flips its mean): of a map and its negation, which give the same spread with
    // opposite dips, the one with that sign is kept.
    let hemisphere = candidates.first().is_some_and(|c| c.dip >= T::zero());
    candidates.sort_unstable_by(|a, b| {
        a.spread
            .partial_cmp(&b.spread)
            .unwrap_or(core::cmp::Ordering::Equal)
    });
    let signed = |c: AxisCandidate<T>| {
        if (c.dip >= T::zero()) == hemisphere {
            c
        } else {
            AxisCandidate {
                map: c.map.gravity_positive(),
                dip: -c.dip,
                spread: c.spread,
            }
        }
    };
    let best = signed(*candidates.first()?);
    let second = candidates
        .iter()
        .skip(1)
        .map(|c| signed(*c))
        .find(|c| c.map != best.map)?;
    Some([best, second])
}
