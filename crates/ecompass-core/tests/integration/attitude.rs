//! Round-trip tests of roll, pitch and heading in f32 and f64.

use crate::synth;

use ecompass_core::{
    heading_from_horizontal, heading_trig, heading_vector, roll_pitch, tilt_compensate,
    true_heading, wrap_two_pi, Vector3,
};
use proptest::prelude::*;
use std::f64::consts::{FRAC_PI_2, PI, TAU};
use synth::{angle_diff, synth};

/// The band around pitch ±90° left out of the round trip (roll is undefined there).
const PITCH_BAND: f64 = 1.0 * PI / 180.0;
/// f64 round-trip bound (radians).
const TOL_F64: f64 = 1e-9;
/// f32 round-trip bound (radians) over the same domain: 1e-5 rad ≈ 0.0006° (3e-6 observed).
const TOL_F32: f64 = 1e-5;

fn attitude_strategy() -> impl Strategy<Value = (f64, f64, f64, f64, f64, f64)> {
    (
        -PI + 1e-6..PI,
        -FRAC_PI_2 + PITCH_BAND..FRAC_PI_2 - PITCH_BAND,
        0.0..TAU,
        -80f64.to_radians()..80f64.to_radians(),
        0.05f64..200.0,
        0.3f64..3.0,
    )
}

fn to_f32(v: &Vector3<f64>) -> Vector3<f32> {
    v.map(|x| x as f32)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(4000))]

    #[test]
    fn trig_route_recovers_every_angle_f64((roll, pitch, heading, dip, field, g) in attitude_strategy()) {
        let (a, m) = synth(roll, pitch, heading, dip, field, g);
        let att = heading_trig(&a, &m);
        prop_assert!(angle_diff(att.roll, roll).abs() < TOL_F64, "roll {} vs {}", att.roll, roll);
        prop_assert!((att.pitch - pitch).abs() < TOL_F64);
        prop_assert!(angle_diff(att.heading, heading).abs() < TOL_F64);
        prop_assert!((0.0..TAU).contains(&att.heading));
    }

    #[test]
    fn vector_route_recovers_heading_f64((roll, pitch, heading, dip, field, g) in attitude_strategy()) {
        let (a, m) = synth(roll, pitch, heading, dip, field, g);
        let psi = heading_vector(&a, &m);
        prop_assert!(angle_diff(psi, heading).abs() < TOL_F64);
        prop_assert!(angle_diff(psi, heading_trig(&a, &m).heading).abs() < TOL_F64);
    }

    #[test]
    fn both_routes_recover_every_angle_f32((roll, pitch, heading, dip, field, g) in attitude_strategy()) {
        let (a, m) = synth(roll, pitch, heading, dip, field, g);
        let (a, m) = (to_f32(&a), to_f32(&m));
        let att = heading_trig(&a, &m);
        prop_assert!(angle_diff(att.roll as f64, roll).abs() < TOL_F32, "roll {} vs {}", att.roll, roll);
        prop_assert!((att.pitch as f64 - pitch).abs() < TOL_F32);
        prop_assert!(angle_diff(att.heading as f64, heading).abs() < TOL_F32);
        let psi = heading_vector(&a, &m) as f64;
        prop_assert!(angle_diff(psi, heading).abs() < TOL_F32, "vector {} vs {}", psi, heading);
        prop_assert!((0.0..std::f32::consts::TAU).contains(&att.heading));
    }

    #[test]
    fn declination_wraps_into_range(h in 0.0..TAU, d in -PI..PI) {
        let t = true_heading(h, d);
        prop_assert!((0.0..TAU).contains(&t));
        prop_assert!(angle_diff(t, h + d).abs() < 1e-12);
        let t32 = true_heading(h as f32, d as f32);
        prop_assert!((0.0..std::f32::consts::TAU).contains(&t32));
    }
}

/// The six positions of seed Table 1 give the expected roll and pitch.
#[test]
fn table1_positions() {
    let cases: [([f64; 3], f64, f64); 6] = [
        ([0.0, 0.0, 1.0], 0.0, 0.0),       // level
        ([0.0, 0.0, -1.0], PI, 0.0),       // upside down
        ([0.0, 1.0, 0.0], FRAC_PI_2, 0.0), // right side down
        ([0.0, -1.0, 0.0], -FRAC_PI_2, 0.0),
        ([1.0, 0.0, 0.0], 0.0, -FRAC_PI_2), // nose down
        ([-1.0, 0.0, 0.0], 0.0, FRAC_PI_2), // nose up
    ];
    for (a, roll, pitch) in cases {
        let (r, p) = roll_pitch(&Vector3::from(a));
        assert!(angle_diff(r, roll).abs() < 1e-12, "{a:?}: roll {r}");
        assert!((p - pitch).abs() < 1e-12, "{a:?}: pitch {p}");
    }
}

/// Level device, field pointing in each quadrant: heading per quadrant and wrap-around at north.
#[test]
fn heading_quadrants_and_wrap() {
    let a = Vector3::new(0.0, 0.0, 1.0);
    for deg in [
        0.0, 1e-9, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0, 359.999,
    ] {
        let (_, m) = synth(0.0, 0.0, f64::to_radians(deg), 1.0, 50.0, 1.0);
        let psi = heading_vector(&a, &m).to_degrees();
        assert!(
            angle_diff(psi.to_radians(), deg.to_radians()).abs() < 1e-9,
            "{deg}: {psi}"
        );
        assert!((0.0..360.0).contains(&psi));
    }
    // Just west of north gives just under 360, never a negative heading or 360 itself.
    assert!(heading_from_horizontal(1.0, 1e-12) > TAU - 1e-9);
    assert_eq!(heading_from_horizontal(1.0f64, 0.0), 0.0);
    assert_eq!(wrap_two_pi(-1e-18f64), 0.0);
    assert_eq!(wrap_two_pi(TAU), 0.0);
    assert!((wrap_two_pi(-PI / 2.0) - 1.5 * PI).abs() < 1e-15);
    assert!((wrap_two_pi(7.0 * PI) - PI).abs() < 1e-12);
    assert!(wrap_two_pi(f64::NAN).is_nan());
}

/// Upside down with a heading: roll near ±180° and the heading still right in both routes.
#[test]
fn upside_down() {
    for roll_deg in [150.0, 179.0, -179.0, -120.0] {
        for heading_deg in [10.0, 100.0, 200.0, 300.0] {
            let (a, m) = synth(
                f64::to_radians(roll_deg),
                f64::to_radians(20.0),
                f64::to_radians(heading_deg),
                1.1,
                48.0,
                1.0,
            );
            let att = heading_trig(&a, &m);
            assert!(angle_diff(att.roll, f64::to_radians(roll_deg)).abs() < 1e-9);
            assert!(angle_diff(att.heading, f64::to_radians(heading_deg)).abs() < 1e-9);
            assert!(angle_diff(heading_vector(&a, &m), f64::to_radians(heading_deg)).abs() < 1e-9);
        }
    }
}

/// The seed's eq. 17 as printed (Yh starting with `Mx·sin γ·cos ρ`) is wrong: it agrees with the
/// corrected form only when the roll is zero, and is off by degrees otherwise. Kept as documentation.
#[test]
fn misprinted_eq17_is_wrong() {
    fn misprinted_yh(m: &Vector3<f64>, roll: f64, pitch: f64) -> f64 {
        m.x * roll.sin() * pitch.cos() + m.y * roll.cos() - m.z * roll.sin()
    }
    let (roll, pitch, heading) = (40f64.to_radians(), 30f64.to_radians(), 60f64.to_radians());
    let (a, m) = synth(roll, pitch, heading, 66f64.to_radians(), 48.0, 1.0);
    let (r, p) = roll_pitch(&a);
    let (xh, yh) = tilt_compensate(&m, r, p);
    assert!(angle_diff(heading_from_horizontal(xh, yh), heading).abs() < 1e-9);
    let wrong = heading_from_horizontal(xh, misprinted_yh(&m, r, p));
    assert!(
        angle_diff(wrong, heading).abs() > 1f64.to_radians(),
        "misprint error {}",
        angle_diff(wrong, heading).to_degrees()
    );
    // At zero roll the misprinted term vanishes and the forms agree.
    let (a0, m0) = synth(0.0, pitch, heading, 66f64.to_radians(), 48.0, 1.0);
    let (r0, p0) = roll_pitch(&a0);
    let (xh0, _) = tilt_compensate(&m0, r0, p0);
    assert!(
        angle_diff(
            heading_from_horizontal(xh0, misprinted_yh(&m0, r0, p0)),
            heading
        )
        .abs()
            < 1e-9
    );
}
