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

/// `√x`, with the FPU's `vsqrt.f32` for `f32` on hard-float ARM.
///
/// Under `libm-force` every square root is libm's: on a Cortex-M4F `sqrtf` is a software routine
/// of about 55 instructions, while the FPU's `vsqrt.f32` is one. Both are correctly rounded
/// (IEEE 754), so the result is the same bit for bit, and host and firmware still agree. For
/// `f64`, and on every other target, this is `T::sqrt`. The type test is on constant `TypeId`s
/// and folds away.
#[inline(always)]
pub(crate) fn sqrt<T: Real>(x: T) -> T {
    #[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
    {
        use core::any::Any;
        if let Some(&v) = (&x as &dyn Any).downcast_ref::<f32>() {
            if let Some(&r) = (&vsqrt_f32(v) as &dyn Any).downcast_ref::<T>() {
                return r;
            }
        }
    }
    x.sqrt()
}

/// The FPU's square root. Stable Rust has no safe way to reach it without `std` (`f32::sqrt`
/// is a `std` method, and `core`'s float math is unstable in 1.95), so this is the one `unsafe`
/// item of the crate.
#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
#[inline(always)]
#[allow(unsafe_code)]
fn vsqrt_f32(x: f32) -> f32 {
    let bits: u32;
    // SAFETY: every hard-float (eabihf) ARM core has an FPU with VSQRT.F32 (VFPv2 and later,
    // FPv4-SP, FPv5). Stable Rust only offers FPU register operands with the double-precision
    // `vfp2` feature, which single-precision FPUs (Cortex-M4F) lack, so the value goes in and out
    // through a core register and s0 is saved and restored on the stack around its use: the
    // block changes no register but `bits` and touches no memory outside its own stack slot.
    // Like any float operation it may set FPSCR's cumulative exception flags, so
    // `preserves_flags` is not claimed.
    unsafe {
        core::arch::asm!(
            "vpush {{s0}}",
            "vmov s0, {x}",
            "vsqrt.f32 s0, s0",
            "vmov {bits}, s0",
            "vpop {{s0}}",
            x = in(reg) x.to_bits(),
            bits = lateout(reg) bits,
            options(nomem),
        );
    }
    f32::from_bits(bits)
}

/// `atan2(y, x)` for the [`Compass`](crate::Compass): a polynomial for `f32`, `T::atan2` (libm)
/// otherwise.
///
/// libm's `atan2f` costs about 90 instructions on a Cortex-M4F and the compass needs three per
/// reading; [`atan2_f32`] is about 40, and as accurate in absolute terms. It is plain `f32`
/// arithmetic, so host and firmware still compute the same bits. The type test is on constant
/// `TypeId`s and folds away.
#[inline(always)]
pub(crate) fn atan2<T: Real>(y: T, x: T) -> T {
    use core::any::Any;
    if let (Some(&y32), Some(&x32)) = (
        (&y as &dyn Any).downcast_ref::<f32>(),
        (&x as &dyn Any).downcast_ref::<f32>(),
    ) {
        if let Some(&r) = (&atan2_f32(y32, x32) as &dyn Any).downcast_ref::<T>() {
            return r;
        }
    }
    y.atan2(x)
}

/// Coefficients of `atan(t) = t + t·s·(G0 + G1·s + … + G8·s⁸)`, `s = t²`, `t ∈ [0, 1]`: the
/// Chebyshev (near-minimax) fit of degree 8 to `(atan(√s)/√s − 1)/s` (fit error 1.6e-8),
/// rounded to `f32`.
const ATAN_G: [f32; 9] = [
    -0.333_333_3,
    0.199_997_4,
    -0.142_785_68,
    0.110_337_645,
    -0.086_568_8,
    0.062_501_69,
    -0.035_871_54,
    0.013_507_771,
    -0.002_386_997_2,
];

/// `π/2 − FRAC_PI_2` and `π − PI` for `f32`: the rounding of the constants, added back.
const FRAC_PI_2_LO: f32 = -4.371_139e-8;
const PI_LO: f32 = -8.742_278e-8;

/// Four-quadrant arctangent in `f32`, for every input: signed zeros, ±π/2, ±π and NaN exactly as
/// IEEE 754 / libm give them, infinities as their finite limits (45° one ulp below libm's).
///
/// `|y|/|x|` or its inverse is reduced to `t ∈ [0, 1]`, `atan(t)` comes from [`ATAN_G`], and the
/// quadrant is one addition of 0, π/2 or π (carried in two parts). Over 2·10⁷ random pairs
/// (random bit patterns and uniform in [−1, 1]²) against `f64` `atan2`: largest error
/// 2.0·10⁻⁷ rad or 1.75 ulp; libm's `atan2f` on the same pairs: 2.5·10⁻⁷ rad or 1.49 ulp.
#[inline]
pub(crate) fn atan2_f32(y: f32, x: f32) -> f32 {
    use core::f32::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    let steep = ay > ax;
    let (n, d) = if steep { (ax, ay) } else { (ay, ax) };
    // n ≤ d, so besides the usual n < d there are n == d (both zero: 0; equal, also two
    // infinities: t = 1, 45°) and NaN.
    let t = if n < d {
        n / d
    } else if n == d {
        if d == 0.0 {
            0.0
        } else {
            1.0
        }
    } else {
        n + d
    };
    let s = t * t;
    let [g0, g1, g2, g3, g4, g5, g6, g7, g8] = ATAN_G;
    let q =
        ((((((((g8 * s + g7) * s + g6) * s + g5) * s + g4) * s + g3) * s + g2) * s + g1) * s) + g0;
    let p = t + (t * s) * q;
    // Quadrant: angle = offset ± p, offset ∈ {0, π/2, π}.
    let (offset, offset_lo, p) = match (steep, x.is_sign_negative()) {
        (false, false) => (0.0, 0.0, p),
        (true, false) => (FRAC_PI_2, FRAC_PI_2_LO, -p),
        (false, true) => (PI, PI_LO, -p),
        (true, true) => (FRAC_PI_2, FRAC_PI_2_LO, p),
    };
    ((p + offset_lo) + offset).copysign(y)
}

/// `(sin x, cos x)` for the [`Compass`](crate::Compass)'s thresholds: a polynomial for `f32`,
/// `T::sin_cos` (libm) otherwise.
///
/// libm's `sinf`/`cosf` bring about 8 KiB of flash to a Cortex-M4F (the large-argument
/// reduction and software `f64`) when a compass is built from a calibration known only at run
/// time; [`sin_cos_f32`] is a few hundred bytes.
#[inline]
pub(crate) fn sin_cos<T: Real>(x: T) -> (T, T) {
    use core::any::Any;
    if let Some(&x32) = (&x as &dyn Any).downcast_ref::<f32>() {
        let (s, c) = sin_cos_f32(x32);
        if let (Some(&s), Some(&c)) = (
            (&s as &dyn Any).downcast_ref::<T>(),
            (&c as &dyn Any).downcast_ref::<T>(),
        ) {
            return (s, c);
        }
    }
    x.sin_cos()
}

/// `(sin x, cos x)` in `f32`: Cody–Waite reduction by π/2 in three parts (exact products for
/// |x| < 10⁴ or so) and Cephes' `sinf`/`cosf` polynomials on [−π/4, π/4]. Against `f64` over
/// |x| ≤ 100: within 1.2·10⁻⁷ absolute; libm's `sinf`/`cosf` within 6·10⁻⁸. NaN and infinities
/// give NaN; the sign of a zero sine is not kept.
pub(crate) fn sin_cos_f32(x: f32) -> (f32, f32) {
    const C1: f32 = 1.570_312_5; // π/2 in three parts; C1 and C2 have trailing zero bits
    const C2: f32 = 4.837_513e-4;
    const C3: f32 = 7.549_79e-8;
    let k = x * core::f32::consts::FRAC_2_PI;
    // Round to nearest (half away from zero); `as` saturates, and maps NaN to 0.
    let k = (k + 0.5f32.copysign(k)) as i32;
    let kf = k as f32;
    let r = ((x - kf * C1) - kf * C2) - kf * C3;
    let z = r * r;
    let sin = r + r * z * ((-1.951_529_6e-4 * z + 8.332_161e-3) * z - 1.666_665_5e-1);
    let cos = 1.0 - 0.5 * z + z * z * ((2.443_315_7e-5 * z - 1.388_731_6e-3) * z + 4.166_664_6e-2);
    let (s, c) = match k & 3 {
        0 => (sin, cos),
        1 => (cos, -sin),
        2 => (-sin, -cos),
        _ => (-cos, sin),
    };
    if x.is_finite() {
        (s, c)
    } else {
        (f32::NAN, f32::NAN)
    }
}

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
    wrap_two_pi((east.x * sqrt(a.norm_squared())).atan2(north.x))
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
    let roll = atan2(a.y, a.z);
    let pitch = atan2(-a.x, sqrt(a.y * a.y + a.z * a.z));
    let east = a.cross(m);
    let north = east.cross(a);
    Attitude {
        roll,
        pitch,
        heading: wrap_atan2(atan2(east.x * norm_a, north.x)),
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
    use std::f32::consts::{FRAC_PI_2, FRAC_PI_4, PI};

    /// xorshift64: enough randomness for an accuracy sweep, no dependency.
    fn next(state: &mut u64) -> u64 {
        *state ^= *state << 13;
        *state ^= *state >> 7;
        *state ^= *state << 17;
        *state
    }

    fn ulp(x: f32) -> f64 {
        let b = x.abs().to_bits();
        (f32::from_bits(b + 1) - f32::from_bits(b)) as f64
    }

    /// The bound stated on `atan2_f32` (2.0e-7 rad, 1.75 ulp over 2·10⁷ pairs), on a smaller
    /// sweep with a little margin; libm's `atan2f` is measured alongside for comparison.
    #[test]
    fn atan2_f32_is_as_accurate_as_libm() {
        let mut state = 0x9E37_79B9_7F4A_7C15;
        let (mut worst, mut worst_ulp, mut worst_libm) = (0f64, 0f64, 0f64);
        for i in 0..400_000 {
            let (y, x) = if i % 2 == 0 {
                (
                    f32::from_bits(next(&mut state) as u32),
                    f32::from_bits(next(&mut state) as u32),
                )
            } else {
                let u = |s: &mut u64| (next(s) >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0;
                (u(&mut state), u(&mut state))
            };
            if !(x.is_finite() && y.is_finite()) {
                continue;
            }
            let exact = (y as f64).atan2(x as f64);
            let fast = atan2_f32(y, x);
            let err = (fast as f64 - exact).abs();
            worst = worst.max(err);
            worst_ulp = worst_ulp.max(err / ulp(exact as f32));
            worst_libm = worst_libm.max((y.atan2(x) as f64 - exact).abs());
        }
        assert!(worst < 2.1e-7, "largest error {worst:e} rad");
        assert!(worst_ulp < 2.0, "largest error {worst_ulp} ulp");
        assert!(
            worst_libm > 1e-7,
            "the sweep reaches libm's error too ({worst_libm:e})"
        );
    }

    #[test]
    fn atan2_f32_special_values_match_ieee() {
        let inf = f32::INFINITY;
        let cases = [
            (0.0, 1.0, 0.0),
            (-0.0, 1.0, -0.0),
            (0.0, -1.0, PI),
            (-0.0, -1.0, -PI),
            (0.0, 0.0, 0.0),
            (-0.0, 0.0, -0.0),
            (0.0, -0.0, PI),
            (-0.0, -0.0, -PI),
            (1.0, 0.0, FRAC_PI_2),
            (1.0, -0.0, FRAC_PI_2),
            (-1.0, 0.0, -FRAC_PI_2),
            (1.0, inf, 0.0),
            (1.0, -inf, PI),
            (inf, 1.0, FRAC_PI_2),
            (1e-30, 1.0, 1e-30),
        ];
        for (y, x, want) in cases {
            let got = atan2_f32(y, x);
            assert_eq!(got.to_bits(), want.to_bits(), "atan2({y}, {x}) = {got}");
            assert_eq!(
                got.to_bits(),
                y.atan2(x).to_bits(),
                "libm differs at ({y}, {x})"
            );
        }
        // 45°: the polynomial is one ulp low (within the stated bound).
        for (y, x, want) in [
            (1.0, 1.0, FRAC_PI_4),
            (inf, inf, FRAC_PI_4),
            (-inf, -inf, -3.0 * FRAC_PI_4),
        ] {
            let got = atan2_f32(y, x);
            assert!((got - want).abs() <= 2.5e-7, "atan2({y}, {x}) = {got}");
        }
        assert!(atan2_f32(f32::NAN, 1.0).is_nan());
        assert!(atan2_f32(1.0, f32::NAN).is_nan());
        assert!(atan2_f32(f32::NAN, 0.0).is_nan());
    }

    #[test]
    fn dispatch_uses_the_polynomial_for_f32_only() {
        let (y, x) = (0.3f32, -0.7f32);
        assert_eq!(atan2(y, x).to_bits(), atan2_f32(y, x).to_bits());
        let (y, x) = (0.3f64, -0.7f64);
        assert_eq!(atan2(y, x).to_bits(), y.atan2(x).to_bits());
        assert_eq!(sqrt(2.0f32), 2.0f32.sqrt());
        assert_eq!(sqrt(2.0f64), 2.0f64.sqrt());
    }

    #[test]
    fn sin_cos_f32_is_within_its_bound() {
        let (mut worst, mut worst_libm) = (0f64, 0f64);
        for k in 0..=200_000 {
            let x = -100.0 + k as f32 * 1e-3;
            let (s, c) = sin_cos_f32(x);
            let (es, ec) = (x as f64).sin_cos();
            worst = worst.max((s as f64 - es).abs()).max((c as f64 - ec).abs());
            let (ls, lc) = x.sin_cos();
            worst_libm = worst_libm
                .max((ls as f64 - es).abs())
                .max((lc as f64 - ec).abs());
        }
        assert!(worst < 1.2e-7, "largest error {worst:e}");
        assert!(worst_libm < 6e-8, "libm {worst_libm:e}");
        assert_eq!(sin_cos_f32(0.0), (0.0, 1.0));
        let (s, c) = sin_cos_f32(-0.0);
        assert!(s == 0.0 && c == 1.0);
        assert!(sin_cos_f32(f32::NAN).0.is_nan() && sin_cos_f32(f32::INFINITY).1.is_nan());
        let (s, c) = sin_cos(0.5f64);
        assert_eq!((s, c), 0.5f64.sin_cos());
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
