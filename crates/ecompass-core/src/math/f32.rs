//! `f32` kernels: the square root, the four-quadrant arctangent and the sine/cosine pair of the
//! [`Compass`](crate::Compass), each with its error bound and how it was checked (the tests at
//! the end of this file repeat each check on a smaller sweep).
//!
//! All three are plain `f32` IEEE 754 arithmetic (Rust never fuses a multiply and an add), so the
//! host and the firmware compute the same bits; the firmware's QEMU test checks that on every
//! embedded sample.

/// `√x`, correctly rounded (error ≤ 0.5 ulp, as IEEE 754 requires of a square root): the FPU's
/// `vsqrt.f32` on hard-float ARM, libm's `sqrtf` elsewhere.
///
/// Under `libm-force` every square root is libm's: on a Cortex-M4F `sqrtf` is a software routine
/// of about 55 instructions, while the FPU's `vsqrt.f32` is one. Both are correctly rounded, so
/// the result is the same bit for bit and host and firmware still agree. Checked: libm's `sqrtf`
/// against the `f64` square root rounded to `f32` (which is correctly rounded, `f64` carrying more
/// than 2·24 + 2 bits) on 10⁶ random bit patterns, bit for bit; the FPU by the firmware's QEMU
/// test, whose headings match the host's bit for bit.
#[inline(always)]
pub(crate) fn sqrt(x: f32) -> f32 {
    #[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
    {
        vsqrt(x)
    }
    #[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
    {
        <f32 as nalgebra::ComplexField>::sqrt(x)
    }
}

/// The FPU's square root. Stable Rust has no safe way to reach it without `std` (`f32::sqrt`
/// is a `std` method, and `core`'s float math is unstable in 1.95), so this is the one `unsafe`
/// item of the crate.
#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
#[inline(always)]
#[allow(unsafe_code)]
fn vsqrt(x: f32) -> f32 {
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

/// Four-quadrant arctangent `atan2(y, x)` in `f32`. **Error: at most 2.0·10⁻⁷ rad (1.75 ulp)**,
/// the C library's `atan2f` reaching 2.5·10⁻⁷ rad (1.49 ulp); about 40 instructions on a
/// Cortex-M4F against 90 for libm's `atan2f`, and the compass needs three per reading.
///
/// `|y|/|x|` or its inverse is reduced to `t ∈ [0, 1]`, `atan(t)` comes from [`ATAN_G`], and the
/// quadrant is one addition of 0, π/2 or π (carried in two parts). Defined for every input:
/// signed zeros, ±π/2, ±π and NaN exactly as IEEE 754 and the C library give them, infinities as
/// their finite limits (45° one ulp below the nearest `f32`).
///
/// How the bound was checked: 2·10⁷ random pairs (random bit patterns, and uniform in
/// [−1, 1]²) against the `f64` `atan2`, the largest error found being the figure above (the test
/// `atan2_is_as_accurate_as_atan2f` repeats this on 4·10⁵ pairs, with the host C library's
/// `atan2f` alongside); the special values one by one (`atan2_special_values_match_ieee`).
#[inline]
pub(crate) fn atan2(y: f32, x: f32) -> f32 {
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

/// `(sin x, cos x)` in `f32`. **Error: at most 1.2·10⁻⁷ absolute for |x| ≤ 100** (the C
/// library's `sinf`/`cosf`: 6·10⁻⁸). A few hundred bytes of flash, where libm's pair brings
/// about 8 KiB to a Cortex-M4F (the large-argument reduction and software `f64`) when a compass
/// is built from a calibration known only at run time; the compass uses it only to derive its
/// thresholds.
///
/// Cody–Waite reduction by π/2 in three parts (exact products for |x| < 10⁴ or so) and Cephes'
/// `sinf`/`cosf` polynomials on [−π/4, π/4]. NaN and infinities give NaN; the sign of a zero sine
/// is not kept.
///
/// How the bound was checked: against the `f64` sine and cosine on the 200 001 points of step
/// 10⁻³ over [−100, 100] (the test `sin_cos_is_within_its_bound`).
pub(crate) fn sin_cos(x: f32) -> (f32, f32) {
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

    /// The host C library's `atan2f` (`std`), the reference of the stated figures. (The `libm`
    /// crate's, which `libm-force` gives the generic code, is one ulp below π/2 at
    /// `atan2(∞, 1)`.)
    fn libc_atan2(y: f32, x: f32) -> f32 {
        y.atan2(x)
    }

    /// The bound stated on [`atan2`] (2.0e-7 rad, 1.75 ulp over 2·10⁷ pairs), on a smaller
    /// sweep with a little margin; the C library's `atan2f` is measured alongside for comparison.
    #[test]
    fn atan2_is_as_accurate_as_atan2f() {
        let mut state = 0x9E37_79B9_7F4A_7C15;
        let (mut worst, mut worst_ulp, mut worst_c) = (0f64, 0f64, 0f64);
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
            let fast = atan2(y, x);
            let err = (fast as f64 - exact).abs();
            worst = worst.max(err);
            worst_ulp = worst_ulp.max(err / ulp(exact as f32));
            worst_c = worst_c.max((libc_atan2(y, x) as f64 - exact).abs());
        }
        assert!(worst < 2.1e-7, "largest error {worst:e} rad");
        assert!(worst_ulp < 2.0, "largest error {worst_ulp} ulp");
        assert!(
            worst_c > 1e-7,
            "the sweep reaches the C library's error too ({worst_c:e})"
        );
    }

    #[test]
    fn atan2_special_values_match_ieee() {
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
            let got = atan2(y, x);
            assert_eq!(got.to_bits(), want.to_bits(), "atan2({y}, {x}) = {got}");
            assert_eq!(
                got.to_bits(),
                libc_atan2(y, x).to_bits(),
                "the C library differs at ({y}, {x})"
            );
        }
        // 45°: the polynomial is one ulp low (within the stated bound).
        for (y, x, want) in [
            (1.0, 1.0, FRAC_PI_4),
            (inf, inf, FRAC_PI_4),
            (-inf, -inf, -3.0 * FRAC_PI_4),
        ] {
            let got = atan2(y, x);
            assert!((got - want).abs() <= 2.5e-7, "atan2({y}, {x}) = {got}");
        }
        assert!(atan2(f32::NAN, 1.0).is_nan());
        assert!(atan2(1.0, f32::NAN).is_nan());
        assert!(atan2(f32::NAN, 0.0).is_nan());
    }

    /// The bound stated on [`sin_cos`], on the grid it was measured on; the C library's pair
    /// alongside.
    #[test]
    fn sin_cos_is_within_its_bound() {
        let (mut worst, mut worst_c) = (0f64, 0f64);
        for k in 0..=200_000 {
            let x = -100.0 + k as f32 * 1e-3;
            let (s, c) = sin_cos(x);
            let (es, ec) = (x as f64).sin_cos();
            worst = worst.max((s as f64 - es).abs()).max((c as f64 - ec).abs());
            let (ls, lc) = x.sin_cos();
            worst_c = worst_c
                .max((ls as f64 - es).abs())
                .max((lc as f64 - ec).abs());
        }
        assert!(worst < 1.2e-7, "largest error {worst:e}");
        assert!(worst_c < 6e-8, "C library {worst_c:e}");
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        let (s, c) = sin_cos(-0.0);
        assert!(s == 0.0 && c == 1.0);
        assert!(sin_cos(f32::NAN).0.is_nan() && sin_cos(f32::INFINITY).1.is_nan());
    }

    /// [`sqrt`] is correctly rounded: equal, bit for bit, to the `f64` square root rounded to
    /// `f32` (which is correctly rounded), NaN for negative inputs and NaN, on 10⁶ random bit
    /// patterns and the special values.
    #[test]
    fn sqrt_is_correctly_rounded() {
        let mut state = 0x2545_F491_4F6C_DD1D;
        let specials = [
            0.0,
            -0.0,
            1.0,
            f32::MIN_POSITIVE,
            1e-45,
            f32::MAX,
            f32::INFINITY,
        ];
        for k in 0..1_000_000 {
            let x = match specials.get(k) {
                Some(x) => *x,
                None => f32::from_bits(next(&mut state) as u32),
            };
            let got = sqrt(x);
            if x.is_nan() || x < 0.0 {
                assert!(got.is_nan(), "sqrt({x}) = {got}");
            } else {
                let want = (x as f64).sqrt() as f32;
                assert_eq!(got.to_bits(), want.to_bits(), "sqrt({x:e})");
            }
        }
    }
}
