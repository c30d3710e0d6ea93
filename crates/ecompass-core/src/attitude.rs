//! Roll, pitch, tilt compensation and heading.
//!
//! Two formulations, both public and equal to rounding:
//! - the seed's trigonometric one (eq. 15-18), with the roll/pitch in robust `atan2` form and
//!   the tilt compensation of eq. 17 **corrected** (the paper's printed eq. 17 is garbled; the
//!   form here is derived from eq. 13): [`roll_pitch`], [`tilt_compensate`],
//!   [`heading_from_horizontal`], combined in [`heading_trig`];
//! - a trig-free vector form with a single `atan2` and one square root: [`heading_vector`].
//!
//! All angles are radians. Headings are wrapped to `[0, 2π)`.

use crate::Real;
use nalgebra::Vector3;

/// Roll, pitch and heading in radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Attitude<T> {
    /// Roll γ, right side down positive, in (−π, π].
    pub roll: T,
    /// Pitch ρ, nose up positive, in [−π/2, π/2].
    pub pitch: T,
    /// Heading ψ, clockwise from north (magnetic, or true when a declination was applied), in [0, 2π).
    pub heading: T,
}

impl<T: Real> Attitude<T> {
    /// Roll in degrees.
    pub fn roll_deg(&self) -> T {
        crate::degrees(self.roll)
    }
    /// Pitch in degrees.
    pub fn pitch_deg(&self) -> T {
        crate::degrees(self.pitch)
    }
    /// Heading in degrees, in [0, 360).
    pub fn heading_deg(&self) -> T {
        crate::degrees(self.heading)
    }
}

/// Wraps any finite angle into `[0, 2π)`; NaN stays NaN.
#[inline]
pub fn wrap_two_pi<T: Real>(angle: T) -> T {
    let tau = T::two_pi();
    let mut wrapped = if angle >= T::zero() && angle < tau {
        angle
    } else {
        angle - tau * (angle / tau).floor()
    };
    // `-tiny + 2π` rounds to 2π; [0, 2π) excludes it.
    if wrapped >= tau {
        wrapped = T::zero();
    }
    if wrapped < T::zero() {
        wrapped += tau;
    }
    // Above about 2^24·2π (f32) or 2^53·2π (f64) `tau·floor(angle/tau)` is off by more than 2π;
    // the remainder is exact.
    if !(wrapped >= T::zero() && wrapped < tau) && angle.is_finite() {
        wrapped = angle % tau;
        if wrapped < T::zero() {
            wrapped += tau;
        }
        if !(wrapped < tau) {
            wrapped = T::zero();
        }
    }
    wrapped
}

/// Roll γ and pitch ρ from a gravity-positive acceleration (any scale), seed eq. 15-16 in a form
/// that holds for every attitude:
///
/// `γ = atan2(Ay, Az)`, `ρ = atan2(−Ax, Ay·sin γ + Az·cos γ)`.
///
/// Upside down (`Az < 0`) gives |γ| > 90°. At pitch ±90° the roll is undefined (Ay = Az = 0):
/// the result is then `γ = 0` (or ±π) and the correct pitch.
#[inline]
pub fn roll_pitch<T: Real>(a: &Vector3<T>) -> (T, T) {
    let roll = a.y.atan2(a.z);
    let (s, co) = roll.sin_cos();
    let pitch = (-a.x).atan2(a.y * s + a.z * co);
    (roll, pitch)
}

/// De-rotates a magnetometer vector into the horizontal plane (the corrected seed eq. 17):
///
/// `Xh = Mx·cos ρ + (My·sin γ + Mz·cos γ)·sin ρ`, `Yh = My·cos γ − Mz·sin γ`.
#[inline]
pub fn tilt_compensate<T: Real>(m: &Vector3<T>, roll: T, pitch: T) -> (T, T) {
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let xh = m.x * cp + (m.y * sr + m.z * cr) * sp;
    let yh = m.y * cr - m.z * sr;
    (xh, yh)
}

/// Heading from the horizontal components, seed eq. 18 in four-quadrant form:
/// `ψ = atan2(−Yh, Xh)`, wrapped to `[0, 2π)`.
#[inline]
pub fn heading_from_horizontal<T: Real>(xh: T, yh: T) -> T {
    wrap_two_pi((-yh).atan2(xh))
}

/// Roll, pitch and magnetic heading by the seed's trigonometric route (eq. 15-18, corrected).
#[inline]
pub fn heading_trig<T: Real>(a: &Vector3<T>, m: &Vector3<T>) -> Attitude<T> {
    let (roll, pitch) = roll_pitch(a);
    let (xh, yh) = tilt_compensate(m, roll, pitch);
    Attitude {
        roll,
        pitch,
        heading: heading_from_horizontal(xh, yh),
    }
}

/// Magnetic heading by the trig-free vector route: with `E' = A × M` (east, unnormalised) and
/// `N' = E' × A` (north), `ψ = atan2(E'x·|A|, N'x)`.
///
/// Equivalent to `D = A/|A|`, `E = D×M/|D×M|`, `N = E×D`, `ψ = atan2(Ex, Nx)`, because both
/// arguments carry the same positive factor. One `atan2`, one square root, no sin/cos.
#[inline]
pub fn heading_vector<T: Real>(a: &Vector3<T>, m: &Vector3<T>) -> T {
    let east = a.cross(m);
    let north = east.cross(a);
    wrap_two_pi((east.x * a.norm_squared().fast_sqrt()).atan2(north.x))
}

/// True heading from a magnetic heading and the declination (east positive), both radians,
/// wrapped to `[0, 2π)`.
#[inline]
pub fn true_heading<T: Real>(magnetic: T, declination: T) -> T {
    wrap_two_pi(magnetic + declination)
}

/// Roll, pitch (trig-free: `ρ = atan2(−Ax, √(Ay² + Az²))`) and heading by the vector route;
/// used by [`Compass`](crate::Compass). `norm_a` is `|A|`.
#[inline(always)]
pub(crate) fn attitude_vector<T: Real>(a: &Vector3<T>, m: &Vector3<T>, norm_a: T) -> Attitude<T> {
    let roll = a.y.fast_atan2(a.z);
    let pitch = (-a.x).fast_atan2((a.y * a.y + a.z * a.z).fast_sqrt());
    let east = a.cross(m);
    let north = east.cross(a);
    Attitude {
        roll,
        pitch,
        heading: wrap_atan2((east.x * norm_a).fast_atan2(north.x)),
    }
}

/// [`wrap_two_pi`] for an angle in [−π, π] (an `atan2` result): the same value, without `floor`.
#[inline(always)]
pub(crate) fn wrap_atan2<T: Real>(angle: T) -> T {
    if angle < T::zero() {
        // As in `wrap_two_pi`: `angle − 2π·floor(angle/2π)` is `angle + 2π` here, and
        // `-tiny + 2π` rounds to 2π, which [0, 2π) excludes.
        let wrapped = angle + T::two_pi();
        if wrapped >= T::two_pi() {
            T::zero()
        } else {
            wrapped
        }
    } else {
        angle
    }
}

/// `true` when |ρ| > `max_pitch` (radians, in (0, π/2)), without trigonometry: compares
/// `Ax²·cos²` against `(Ay² + Az²)·sin²`.
#[inline]
pub(crate) fn pitch_beyond<T: Real>(a: &Vector3<T>, sin2_max: T, cos2_max: T) -> bool {
    a.x * a.x * cos2_max > (a.y * a.y + a.z * a.z) * sin2_max
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::PI;

    /// xorshift64: enough randomness for a sweep, no dependency.
    fn next(state: &mut u64) -> u64 {
        *state ^= *state << 13;
        *state ^= *state >> 7;
        *state ^= *state << 17;
        *state
    }

    #[test]
    fn wrap_atan2_equals_wrap_two_pi_on_atan2_results() {
        let mut state = 12345;
        let specials = [0.0, -0.0, PI, -PI, -1e-30, -f32::EPSILON, 1e-30, f32::NAN];
        for k in 0..100_000 {
            let h = match specials.get(k) {
                Some(h) => *h,
                None => ((next(&mut state) >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0) * PI,
            };
            assert_eq!(wrap_atan2(h).to_bits(), wrap_two_pi(h).to_bits(), "{h}");
            let h = h as f64;
            assert_eq!(wrap_atan2(h).to_bits(), wrap_two_pi(h).to_bits(), "{h}");
        }
    }
}
