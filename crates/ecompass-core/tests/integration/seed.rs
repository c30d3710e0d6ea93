//! The seed paper's method as printed (the accuracy baseline): eq. 6 for the accelerometer and a
//! plain algebraic ellipsoid for the magnetometer, against exact synthetic truth and the
//! simulator; and what the misalignment step adds to it.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use ecompass_core::fit::misalignment::{fit_misalignment, MisalignmentOptions};
use ecompass_core::fit::seed::{accel_eq6, mag_plain_ellipsoid, SeedError};
use ecompass_core::fit::{Position, Sample};
use ecompass_core::{heading_vector, AccelCalibration, MagCalibration};
use ecompass_sim::{angle_diff_deg, circular_mean_deg, Scenario};
use nalgebra::{Matrix3, Vector3};

/// Deterministic unit vectors spread over the sphere (a Fibonacci lattice).
fn directions(n: usize) -> Vec<Vector3<f64>> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let t = golden * i as f64;
            Vector3::new(r * t.cos(), r * t.sin(), z)
        })
        .collect()
}

fn accel_truth() -> (Matrix3<f64>, Vector3<f64>) {
    (
        Matrix3::new(
            1.02e-3, 1.5e-5, -2e-5, -1e-5, 0.98e-3, 3e-5, 1e-5, 2e-5, 1.01e-3,
        ),
        Vector3::new(0.02, -0.03, 0.05),
    )
}

/// Raw readings of an exact linear accelerometer placed exactly in the six positions, `reps`
/// each.
fn six_positions(reps: usize) -> Vec<(Position, Vector3<f64>)> {
    let (p, p0) = accel_truth();
    let p_inv = p.try_inverse().unwrap();
    Position::ALL
        .iter()
        .flat_map(|&pos| {
            let raw = p_inv * (pos.gravity::<f64>() - p0);
            std::iter::repeat_n((pos, raw), reps)
        })
        .collect()
}

#[test]
fn eq6_is_exact_for_an_exact_linear_sensor() {
    let (p, p0) = accel_truth();
    let cal = accel_eq6(six_positions(10)).unwrap();
    assert!((cal.matrix() - p).norm() < 1e-12 * p.norm());
    assert!((cal.offset() - p0).norm() < 1e-12);
    // f32, raw values around ±1000 counts.
    let cal32 = accel_eq6(
        six_positions(200)
            .into_iter()
            .map(|(pos, r)| (pos, r.cast::<f32>())),
    )
    .unwrap();
    assert!((cal32.matrix().cast::<f64>() - p).norm() < 2e-6 * p.norm());
    assert!((cal32.offset().cast::<f64>() - p0).norm() < 2e-5);
}

#[test]
fn eq6_needs_all_six_positions_and_skips_non_finite_samples() {
    let without_xup: Vec<_> = six_positions(5)
        .into_iter()
        .filter(|(p, _)| *p != Position::XUp)
        .collect();
    assert_eq!(
        accel_eq6(without_xup),
        Err(SeedError::MissingPosition(Position::XUp))
    );
    assert_eq!(
        accel_eq6(std::iter::empty::<(Position, Vector3<f64>)>()),
        Err(SeedError::MissingPosition(Position::ZDown))
    );
    let mut dirty = six_positions(5);
    dirty.insert(0, (Position::ZDown, Vector3::new(f64::NAN, 0.0, 0.0)));
    dirty.push((Position::XUp, Vector3::new(0.0, f64::INFINITY, 0.0)));
    let (p, _) = accel_truth();
    let cal = accel_eq6(dirty).unwrap();
    assert!((cal.matrix() - p).norm() < 1e-12 * p.norm());
    // Only NaN for one position: that position is missing.
    let mut nan_pos = six_positions(3);
    for (pos, r) in nan_pos.iter_mut() {
        if *pos == Position::YDown {
            r.x = f64::NAN;
        }
    }
    assert_eq!(
        accel_eq6(nan_pos),
        Err(SeedError::MissingPosition(Position::YDown))
    );
}

/// Raw magnetometer readings `R = T⁻¹·(field·u) + c` of an ideal ellipsoid.
fn ellipsoid_samples(t: &Matrix3<f64>, c: &Vector3<f64>, field: f64, n: usize) -> Vec<Sample<f64>> {
    let t_inv = t.try_inverse().unwrap();
    directions(n)
        .into_iter()
        .map(|u| Sample {
            accel: Vector3::new(0.0, 0.0, 1.0),
            mag: t_inv * (u * field) + c,
        })
        .collect()
}

#[test]
fn plain_ellipsoid_is_exact_for_a_symmetric_soft_iron() {
    // T symmetric positive definite: the fit returns it exactly (P = field·W = T).
    let t = Matrix3::new(1.1, 0.05, -0.02, 0.05, 0.9, 0.03, -0.02, 0.03, 1.05) * 1.5;
    let c = Vector3::new(120.0, -80.0, 40.0);
    let data = ellipsoid_samples(&t, &c, 480.0, 500);
    let cal = mag_plain_ellipsoid(data.as_slice(), 480.0).unwrap();
    assert!(
        (cal.matrix() - t).norm() < 1e-9 * t.norm(),
        "{:?}",
        cal.matrix()
    );
    assert!((cal.offset() - c).norm() < 1e-9);
    // Unit field scale: |W·(R − c)| = 1.
    let unit = mag_plain_ellipsoid(data.as_slice(), 1.0).unwrap();
    for s in &data {
        assert!((unit.apply(&s.mag).norm() - 1.0).abs() < 1e-9);
    }
    // f32 with raw counts of a few hundred and an offset of the same size.
    let data32: Vec<Sample<f32>> = data
        .iter()
        .map(|s| Sample {
            accel: s.accel.cast(),
            mag: s.mag.cast(),
        })
        .collect();
    let cal32 = mag_plain_ellipsoid(data32.as_slice(), 480.0f32).unwrap();
    assert!((cal32.matrix().cast::<f64>() - t).norm() < 1e-4 * t.norm());
    assert!((cal32.offset().cast::<f64>() - c).norm() < 1e-2);
}

#[test]
fn plain_ellipsoid_gives_the_symmetric_part_of_a_rotated_soft_iron() {
    // T = Q·H with a 2° rotation Q: the fit can only find H (P symmetric), which is why the
    // misalignment step exists.
    let q = *nalgebra::Rotation3::from_axis_angle(
        &nalgebra::Unit::new_normalize(Vector3::new(0.3, -0.5, 0.8)),
        2f64.to_radians(),
    )
    .matrix();
    let h = Matrix3::new(1.1, 0.05, -0.02, 0.05, 0.9, 0.03, -0.02, 0.03, 1.05);
    let c = Vector3::new(-30.0, 15.0, 200.0);
    let data = ellipsoid_samples(&(q * h), &c, 1.0, 400);
    let cal = mag_plain_ellipsoid(data.as_slice(), 1.0).unwrap();
    let p = cal.matrix();
    assert!((p - p.transpose()).norm() < 1e-12);
    assert!((p - h).norm() < 1e-9);
    assert!((cal.offset() - c).norm() < 1e-9);
}

#[test]
fn plain_ellipsoid_rejects_what_is_not_an_ellipsoid() {
    let c = Vector3::new(10.0, 20.0, 30.0);
    // A level turn: all points on one circle.
    let planar: Vec<Sample<f64>> = (0..200)
        .map(|i| {
            let t = i as f64 * 0.0314;
            Sample {
                accel: Vector3::new(0.0, 0.0, 1.0),
                mag: Vector3::new(t.cos(), t.sin(), 0.5) * 400.0 + c,
            }
        })
        .collect();
    assert_eq!(
        mag_plain_ellipsoid(planar.as_slice(), 1.0),
        Err(SeedError::Singular)
    );
    // A hyperboloid of one sheet: x² + y² − z² = 1.
    let hyper: Vec<Sample<f64>> = (0..400)
        .map(|i| {
            let t = i as f64 * 0.1;
            let z = ((i % 20) as f64 - 9.5) * 0.1;
            let r = (1.0 + z * z).sqrt();
            Sample {
                accel: Vector3::zeros(),
                mag: Vector3::new(r * t.cos(), r * t.sin(), z) * 100.0 + c,
            }
        })
        .collect();
    assert_eq!(
        mag_plain_ellipsoid(hyper.as_slice(), 1.0),
        Err(SeedError::NotAnEllipsoid)
    );
    // Too few / non-finite.
    let nan = vec![
        Sample {
            accel: Vector3::zeros(),
            mag: Vector3::new(f64::NAN, 0.0, 0.0),
        };
        50
    ];
    assert_eq!(
        mag_plain_ellipsoid(nan.as_slice(), 1.0),
        Err(SeedError::TooFewSamples)
    );
    for e in [
        SeedError::MissingPosition(Position::ZUp),
        SeedError::TooFewSamples,
        SeedError::Singular,
        SeedError::NotAnEllipsoid,
        SeedError::NonFinite,
    ] {
        assert!(e.to_string().len() > 10);
    }
}

fn vec3(r: [i16; 3]) -> Vector3<f64> {
    Vector3::from(r.map(f64::from))
}

/// RMS over the simulator's test poses of the error of the per-pose mean heading, degrees.
fn heading_rms_deg(
    poses: &[ecompass_sim::TestPose],
    accel: &AccelCalibration<f64>,
    mag: &MagCalibration<f64>,
) -> f64 {
    let sq: f64 = poses
        .iter()
        .map(|pose| {
            let headings: Vec<f64> = pose
                .samples
                .iter()
                .map(|s| {
                    let a = accel.apply(&vec3(s.accel));
                    let m = mag.apply(&vec3(s.mag));
                    heading_vector(&a, &m).to_degrees()
                })
                .collect();
            angle_diff_deg(circular_mean_deg(&headings), pose.truth.heading_deg).powi(2)
        })
        .sum();
    (sq / poses.len() as f64).sqrt()
}

/// The seed as printed on the simulator's clean scenario misses by degrees (a prototype measured 2.4-3.1°
/// in a prototype); the misalignment from the dip brings it near the noise floor.
#[test]
fn simulator_baseline_and_what_the_misalignment_adds() {
    for seed in 1..=3u64 {
        let data = Scenario::clean(seed).generate();
        let positions = data.positions.iter().filter_map(|s| {
            let p = Position::from_number(s.position?)?;
            Some((p, vec3(s.accel)))
        });
        let accel = accel_eq6(positions).unwrap();
        let dance: Vec<Sample<f64>> = data
            .dance
            .iter()
            .map(|s| Sample {
                accel: vec3(s.accel),
                mag: vec3(s.mag),
            })
            .collect();
        let field = data.truth.field;
        let mag = mag_plain_ellipsoid(dance.as_slice(), field).unwrap();
        let baseline = heading_rms_deg(&data.test_poses, &accel, &mag);

        // The same ellipsoid, plus Q from the still moments of the dance.
        let unit = MagCalibration::from_parts(&(mag.matrix() / field), &mag.offset());
        let pairs: Vec<_> = data
            .dance
            .iter()
            .zip(&dance)
            .map(|(s, r)| {
                let w = if s.still { 1.0 } else { 0.0 };
                (accel.apply(&r.accel), unit.apply(&r.mag), w)
            })
            .collect();
        let q = fit_misalignment(pairs.as_slice(), &MisalignmentOptions::default()).unwrap();
        let improved = heading_rms_deg(&data.test_poses, &accel, &q.mag_calibration(&unit, field));

        // The noise floor: the true calibration.
        let t = &data.truth;
        let rows = |m: &[[f64; 3]; 3]| Matrix3::from_fn(|i, j| m[i][j]);
        let floor = heading_rms_deg(
            &data.test_poses,
            &AccelCalibration::from_parts(&rows(&t.accel_matrix), &Vector3::from(t.accel_offset)),
            &MagCalibration::from_parts(&rows(&t.mag_matrix), &Vector3::from(t.mag_offset)),
        );
        println!(
            "seed {seed}: seed as printed {baseline:.3}°, + misalignment {improved:.3}° \
             (Q {:.2}°), true calibration {floor:.3}°",
            q.angle_deg()
        );
        assert!(baseline > 1.0, "baseline unexpectedly good: {baseline}°");
        // Measured 0.162°, 0.191°, 0.166° (seeds 1-3); limit ~1.8× the worst.
        assert!(improved < 0.35, "with the misalignment: {improved}°");
        assert!(improved < 0.3 * baseline);
    }
}
