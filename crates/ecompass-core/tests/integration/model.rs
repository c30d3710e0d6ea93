//! The calibration models: const construction, application by reconstruction, JSON shape.

use ecompass_core::{AccelCalibration, Calibration, MagCalibration, Matrix3, Vector3};

const ACCEL: AccelCalibration<f32> = AccelCalibration::new(
    [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 10.0]],
    [0.5, -0.5, 1.0],
);
const MAG: MagCalibration<f32> = MagCalibration::new(
    [[2.0, 0.0, 0.0], [0.0, 3.0, 0.0], [0.0, 0.0, 4.0]],
    [1.0, 2.0, 3.0],
);
const BOTH: Calibration<f32> = Calibration::new(ACCEL, MAG).with_reference(48.0, 1.15);

#[test]
fn const_calibration_applies_row_major() {
    let a = BOTH.accel.apply(&Vector3::new(1.0, 0.0, 0.0));
    assert_eq!(a, Vector3::new(1.5, 3.5, 8.0)); // first column + offset
    let m = BOTH.mag.apply(&Vector3::new(2.0, 2.0, 2.0));
    assert_eq!(m, Vector3::new(2.0, 0.0, -4.0));
}

/// The reference of a const calibration drives the compass's disturbance check: a field 30 %
/// stronger than the reference is refused, the reference field itself is not.
#[test]
fn const_reference_drives_the_disturbance_check() {
    use ecompass_core::{Compass, Invalid};
    let id = Calibration::<f32>::identity().with_reference(48.0, 1.15);
    let compass = Compass::new(id);
    // Level, nose north, a 48 µT field dipping 1.15 rad (down is +z in the body frame).
    let a = Vector3::new(0.0, 0.0, 1.0);
    let m = Vector3::new(48.0 * 1.15f32.cos(), 0.0, 48.0 * 1.15f32.sin());
    assert!(compass.attitude(&a, &m).is_ok());
    assert!(matches!(
        compass.attitude(&a, &(m * 1.3)),
        Err(Invalid::FieldStrength { .. })
    ));
}

#[test]
fn apply_matches_the_nalgebra_formula() {
    let p = Matrix3::new(0.9, 0.1, -0.2, 0.05, 1.1, 0.3, -0.1, 0.2, 1.05);
    let o = Vector3::new(3.0, -2.0, 7.5);
    let accel = AccelCalibration::from_parts(&p, &o);
    let mag = MagCalibration::from_parts(&p, &o);
    // Stored row-major (the layout `export` writes and firmware constants use).
    assert_eq!(accel.matrix[1], [0.05, 1.1, 0.3]);
    assert_eq!(mag.offset, [3.0, -2.0, 7.5]);
    for r in [Vector3::new(1.0, 2.0, 3.0), Vector3::new(-40.0, 5.5, 0.25)] {
        approx::assert_relative_eq!(accel.apply(&r), p * r + o, epsilon = 1e-12);
        approx::assert_relative_eq!(mag.apply(&r), p * (r - o), epsilon = 1e-12);
        // Reconstruction: the inverse model gives back the raw reading.
        let inv = p.try_inverse().unwrap();
        approx::assert_relative_eq!(inv * mag.apply(&r) + o, r, epsilon = 1e-12);
    }
}

#[test]
fn identity_and_validity() {
    let id = Calibration::<f64>::default();
    let v = Vector3::new(1.0, -2.0, 3.0);
    assert_eq!(id.accel.apply(&v), v);
    assert_eq!(id.mag.apply(&v), v);
    assert!(id.is_valid());
    let singular = MagCalibration::new(
        [[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]],
        [0.0; 3],
    );
    assert!(!singular.is_valid());
    let nan = AccelCalibration::new(
        [[1.0, 0.0, 0.0], [0.0, f64::NAN, 0.0], [0.0, 0.0, 1.0]],
        [0.0; 3],
    );
    assert!(!nan.is_valid());
    assert!(!Calibration::<f64>::identity()
        .with_reference(-1.0, 0.5)
        .is_valid());
}

#[test]
fn json_has_the_design_shape_and_round_trips() {
    let json = serde_json::to_value(BOTH).unwrap();
    assert_eq!(json["accel"]["matrix"][2][2], 10.0);
    assert_eq!(json["accel"]["matrix"][0][1], 2.0); // row-major
    assert_eq!(json["mag"]["offset"][1], 2.0);
    let back: Calibration<f32> = serde_json::from_value(json).unwrap();
    assert_eq!(back, BOTH);
    // Without a reference the field is omitted and defaults to None.
    let plain = serde_json::to_string(&Calibration::new(ACCEL, MAG)).unwrap();
    assert!(!plain.contains("reference"));
    let back: Calibration<f32> = serde_json::from_str(&plain).unwrap();
    assert_eq!(back.reference, None);
    // Wrong shapes are refused.
    assert!(serde_json::from_str::<MagCalibration<f64>>(
        r#"{"matrix":[[1,0],[0,1]],"offset":[0,0,0]}"#
    )
    .is_err());
}
