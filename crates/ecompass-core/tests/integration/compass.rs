//! The compass: calibration applied to raw readings, and every validity reason triggered.

use crate::synth;

use ecompass_core::{
    AccelCalibration, AxisMap, Calibration, Compass, Invalid, Limits, MagCalibration, Vector3,
};
use synth::{angle_diff, synth};

/// A distorted sensor: raw = inverse of the calibration applied to the true vectors.
type Pair = (Vector3<f64>, Vector3<f64>);

fn distorted() -> (
    Calibration<f64>,
    impl Fn(&Vector3<f64>, &Vector3<f64>) -> Pair,
) {
    let pa = nalgebra::Matrix3::new(1.02e-3, 1e-5, -2e-5, 0.0, 0.98e-3, 3e-5, 1e-5, 0.0, 1.01e-3);
    let oa = Vector3::new(0.02, -0.03, 0.05);
    let pm = nalgebra::Matrix3::new(1.1, 0.05, 0.0, 0.05, 0.9, -0.02, 0.0, -0.02, 1.05);
    let om = Vector3::new(120.0, -80.0, 40.0);
    let cal = Calibration::new(
        AccelCalibration::from_parts(&pa, &oa),
        MagCalibration::from_parts(&pm, &om),
    )
    .with_reference(48.0, 66f64.to_radians());
    let pa_inv = pa.try_inverse().unwrap();
    let pm_inv = pm.try_inverse().unwrap();
    (cal, move |a: &Vector3<f64>, m: &Vector3<f64>| {
        (pa_inv * (a - oa), pm_inv * m + om)
    })
}

#[test]
fn raw_readings_round_trip_through_the_calibration() {
    let (cal, raw) = distorted();
    let compass = Compass::new(cal);
    for &(roll, pitch, heading) in &[
        (10.0f64, -20.0f64, 33.0f64),
        (-30.0, 25.0, 250.0),
        (0.0, 0.0, 359.5),
    ] {
        let (a, m) = synth(
            f64::to_radians(roll),
            f64::to_radians(pitch),
            f64::to_radians(heading),
            66f64.to_radians(),
            48.0,
            1.0,
        );
        let (ra, rm) = raw(&a, &m);
        let att = compass.attitude(&ra, &rm).unwrap();
        assert!((att.roll_deg() - roll).abs() < 1e-9);
        assert!((att.pitch_deg() - pitch).abs() < 1e-9);
        assert!(angle_diff(att.heading, heading.to_radians()).abs() < 1e-9);
    }
}

#[test]
fn axis_maps_apply_to_raw_counts() {
    // Chip mounted upside down and turned: body = map(chip). Level device facing east.
    let mag_map: AxisMap = "+y+x-z".parse().unwrap();
    let accel_map = mag_map.gravity_positive();
    let (a, m) = synth(
        0.0,
        0.0,
        90f64.to_radians(),
        60f64.to_radians(),
        500.0,
        1000.0,
    );
    let body_to_chip = |map: AxisMap, v: &Vector3<f64>| {
        let c = map.inverse().apply(v);
        [c.x.round() as i16, c.y.round() as i16, c.z.round() as i16]
    };
    let cal: Calibration<f64> = Calibration::new(
        AccelCalibration::new(
            [[1e-3, 0.0, 0.0], [0.0, 1e-3, 0.0], [0.0, 0.0, 1e-3]],
            [0.0; 3],
        ),
        MagCalibration::identity(),
    );
    let compass = Compass::new(cal).with_axes(accel_map, mag_map);
    let att = compass
        .attitude_from_counts(body_to_chip(accel_map, &a), body_to_chip(mag_map, &m))
        .unwrap();
    assert!(
        (att.heading_deg() - 90.0).abs() < 0.2,
        "{}",
        att.heading_deg()
    );
    // Without the maps the same counts give a heading (the chip z still reads +1 g, so the
    // device looks level), but the wrong one: x and y of the field are swapped.
    let unmapped = Compass::new(cal)
        .attitude_from_counts(body_to_chip(accel_map, &a), body_to_chip(mag_map, &m))
        .expect("level without the maps too");
    assert!(
        (unmapped.heading_deg() - 90.0).abs() > 10.0,
        "{}",
        unmapped.heading_deg()
    );
}

#[test]
fn declination_gives_true_heading() {
    let compass =
        Compass::new(Calibration::<f64>::identity()).with_declination(-10f64.to_radians());
    let (a, m) = synth(0.0, 0.0, 5f64.to_radians(), 1.0, 50.0, 1.0);
    let att = compass.attitude_from_calibrated(&a, &m).unwrap();
    assert!((att.heading_deg() - 355.0).abs() < 1e-9);
}

#[test]
fn every_reason_is_reported() {
    let cal = Calibration::<f64>::identity().with_reference(50.0, 60f64.to_radians());
    let compass = Compass::new(cal);
    let (a, m) = synth(0.1, 0.2, 1.0, 60f64.to_radians(), 50.0, 1.0);
    assert!(compass.attitude_from_calibrated(&a, &m).is_ok());

    assert_eq!(
        compass.attitude_from_calibrated(&Vector3::new(f64::NAN, 0.0, 1.0), &m),
        Err(Invalid::NonFinite)
    );
    assert_eq!(
        compass.attitude_from_calibrated(&a, &Vector3::new(0.0, f64::INFINITY, 1.0)),
        Err(Invalid::NonFinite)
    );

    let free_fall = compass.attitude_from_calibrated(&(a * 0.1), &m);
    assert!(
        matches!(free_fall, Err(Invalid::Acceleration { magnitude }) if (magnitude - 0.1).abs() < 1e-12)
    );
    assert!(matches!(
        compass.attitude_from_calibrated(&(a * 2.0), &m),
        Err(Invalid::Acceleration { .. })
    ));
    assert!(matches!(
        compass.attitude_from_calibrated(&(a * 1e200), &m),
        Err(Invalid::Acceleration { .. })
    ));

    let (av, mv) = synth(0.3, 87f64.to_radians(), 1.0, 60f64.to_radians(), 50.0, 1.0);
    assert!(
        matches!(compass.attitude_from_calibrated(&av, &mv), Err(Invalid::NearVertical { pitch }) if (pitch.to_degrees() - 87.0).abs() < 1e-9)
    );
    let (av, mv) = synth(0.3, 84f64.to_radians(), 1.0, 60f64.to_radians(), 50.0, 1.0);
    assert!(compass.attitude_from_calibrated(&av, &mv).is_ok());

    let strong = compass.attitude_from_calibrated(&a, &(m * 1.3));
    assert!(
        matches!(strong, Err(Invalid::FieldStrength { ratio, .. }) if (ratio - 1.3).abs() < 1e-9)
    );
    assert_eq!(
        strong.unwrap_err().tilt().map(|t| (t.0 - 0.1).abs() < 1e-9),
        Some(true)
    );

    let (a2, m2) = synth(0.1, 0.2, 1.0, 70f64.to_radians(), 50.0, 1.0);
    assert!(
        matches!(compass.attitude_from_calibrated(&a2, &m2), Err(Invalid::Dip { dip, .. }) if (dip.to_degrees() - 70.0).abs() < 1e-9)
    );

    let (a3, _) = synth(0.1, 0.2, 1.0, 0.0, 50.0, 1.0);
    let parallel = a3 * 50.0;
    let plain = Compass::new(Calibration::<f64>::identity());
    assert!(matches!(
        plain.attitude_from_calibrated(&a3, &parallel),
        Err(Invalid::NoHorizontalField { .. })
    ));
    assert!(matches!(
        plain.attitude_from_calibrated(&a3, &Vector3::zeros()),
        Err(Invalid::NoHorizontalField { .. })
    ));

    // Limits are honoured.
    let strict = plain.with_limits(Limits {
        accel_min: 0.99,
        accel_max: 1.01,
        ..Limits::default()
    });
    assert!(matches!(
        strict.attitude_from_calibrated(&(a3 * 1.02), &m),
        Err(Invalid::Acceleration { .. })
    ));

    // Every reason has a message that says what was seen (with its number) and a distinct
    // code.
    let reasons = [
        (Invalid::NonFinite, "non_finite", "not finite"),
        (
            Invalid::Acceleration { magnitude: 0.1 },
            "acceleration",
            "0.100 g",
        ),
        (
            Invalid::NearVertical { pitch: 1.55 },
            "near_vertical",
            "88.8°",
        ),
        (
            Invalid::NoHorizontalField {
                roll: 0.0,
                pitch: 0.0,
            },
            "no_horizontal_field",
            "no horizontal",
        ),
        (
            Invalid::FieldStrength {
                ratio: 1.3,
                roll: 0.0,
                pitch: 0.0,
            },
            "field_strength",
            "130.0 %",
        ),
        (
            Invalid::Dip {
                dip: 1.2,
                roll: 0.0,
                pitch: 0.0,
            },
            "dip",
            "68.8°",
        ),
    ];
    for (reason, code, needle) in reasons {
        assert_eq!(reason.code(), code);
        let text = reason.to_string();
        assert!(text.contains(needle), "{code}: {text}");
    }
}

#[test]
fn f32_compass_matches_f64() {
    let (cal, raw) = distorted();
    let to32 = |m: [[f64; 3]; 3]| m.map(|r| r.map(|x| x as f32));
    let cal32 = Calibration::new(
        AccelCalibration::new(to32(cal.accel.matrix), cal.accel.offset.map(|x| x as f32)),
        MagCalibration::new(to32(cal.mag.matrix), cal.mag.offset.map(|x| x as f32)),
    );
    let (a, m) = synth(0.3, -0.4, 4.0, 66f64.to_radians(), 48.0, 1.0);
    let (ra, rm) = raw(&a, &m);
    let att64 = Compass::new(cal).attitude(&ra, &rm).unwrap();
    let att32 = Compass::new(cal32)
        .attitude(&ra.map(|x| x as f32), &rm.map(|x| x as f32))
        .unwrap();
    assert!(angle_diff(att32.heading as f64, att64.heading).abs() < 1e-4);
    assert!((att32.roll as f64 - att64.roll).abs() < 1e-4);
}
