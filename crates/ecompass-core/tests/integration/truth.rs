//! Heading against ground-truth orientation from real recordings in `tests/data` (see its
//! README): BROAD (optical motion capture, TU Berlin) and Rasteiro's LSM9DS0 on an industrial
//! robot. Neither truth frame knows magnetic north, so the error is taken after removing one
//! constant offset (the circular mean of our heading minus the true one), over quasi-static
//! samples: gyro below 20°/s, ||A| − 1 g| below 0.05 g, |pitch| below 70°.
//!
//! The limits are the measured values (printed) plus a stated margin: the recordings are fixed,
//! so the figures move only when the product's heading (or its fit, for Rasteiro) does.

use ecompass_core::fit::ellipsoid::{fit_auto, FitOptions};
use ecompass_core::{AccelCalibration, Calibration, Compass, MagCalibration, Matrix3, Vector3};

/// Standard gravity, m/s² (BROAD's accelerometer unit).
const G: f64 = 9.80665;

/// A reading in body axes (x forward, y right, z down) with its true heading.
#[derive(Debug, Clone, Copy)]
struct Truthed {
    /// Gravity-positive accelerometer, g.
    accel: Vector3<f64>,
    /// Magnetometer, the file's unit.
    mag: Vector3<f64>,
    /// |gyro|, degrees per second.
    gyro_dps: f64,
    /// Heading of body x from the truth frame's orientation, clockwise, degrees (arbitrary
    /// zero).
    truth_deg: f64,
}

/// The named columns of a recording in `tests/data`, rows with an empty or unparsable field
/// dropped. A missing file or column fails the test.
fn columns(relative: &str, names: &[&str]) -> Vec<Vec<f64>> {
    let path = format!("{}/../../tests/data/{relative}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{path}: {e} (the recordings ship in tests/data)"));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    let index: Vec<usize> = names
        .iter()
        .map(|n| {
            header
                .iter()
                .position(|h| h.trim() == *n)
                .unwrap_or_else(|| panic!("{path}: no column {n}"))
        })
        .collect();
    let rows: Vec<Vec<f64>> = lines
        .filter_map(|l| {
            let fields: Vec<&str> = l.split(',').collect();
            let row: Option<Vec<f64>> = index
                .iter()
                .map(|&i| fields.get(i)?.trim().parse::<f64>().ok())
                .collect();
            row.filter(|r| r.iter().all(|v| v.is_finite()))
        })
        .collect();
    assert!(rows.len() > 1000, "{path}: only {} usable rows", rows.len());
    rows
}

/// Rotation matrix of a unit quaternion (w first): vectors of the rotated frame into the
/// reference frame.
fn rotation(w: f64, x: f64, y: f64, z: f64) -> Matrix3<f64> {
    let n = (w * w + x * x + y * y + z * z).sqrt();
    let (w, x, y, z) = (w / n, x / n, y / n, z / n);
    Matrix3::new(
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - w * z),
        2.0 * (x * z + w * y),
        2.0 * (x * y + w * z),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - w * x),
        2.0 * (x * z - w * y),
        2.0 * (y * z + w * x),
        1.0 - 2.0 * (x * x + y * y),
    )
}

/// A BROAD trial: IMU frame x forward, y left, z up, so body = (x, −y, −z) and the
/// accelerometer (specific force) is negated for gravity-positive; the optical quaternion is the
/// IMU frame in east-north-up, so the heading of body x is atan2(east, north) of its IMU x axis.
fn broad(trial: &str) -> Vec<Truthed> {
    let rows = columns(
        &format!("broad-tuberlin/{trial}.csv"),
        &[
            "ax_mps2", "ay_mps2", "az_mps2", "gx_rps", "gy_rps", "gz_rps", "mx_uT", "my_uT",
            "mz_uT", "opt_qw", "opt_qx", "opt_qy", "opt_qz",
        ],
    );
    rows.iter()
        .map(|r| {
            let forward = rotation(r[9], r[10], r[11], r[12]).column(0).into_owned();
            Truthed {
                accel: Vector3::new(-r[0], r[1], r[2]) / G,
                mag: Vector3::new(r[6], -r[7], -r[8]),
                gyro_dps: Vector3::new(r[3], r[4], r[5]).norm().to_degrees(),
                truth_deg: forward[0].atan2(forward[1]).to_degrees(),
            }
        })
        .collect()
}

/// A Rasteiro recording. The authors map the LSM9DS0 axes to their sensor frame as
/// accelerometer (−y, x, z) and magnetometer (−y, x, −z), a z-up frame; body = (x, −y, −z) of
/// it, the accelerometer negated for gravity-positive. The robot's quaternion, taken as it is,
/// disagrees with gravity; its conjugate (the robot base seen from the tool) agrees with the
/// accelerometer in a tool frame that is x forward, y left, z up (measured: see
/// `rasteiro_frames_agree_with_gravity`), so the heading of body x is −atan2(y, x) of the tool x
/// axis in the z-up base frame.
fn rasteiro(name: &str) -> Vec<Truthed> {
    let rows = columns(
        &format!("rasteiro-lsm9ds0/{name}_LSM9DS0.csv"),
        &[
            "ax_g", "ay_g", "az_g", "gx_dps", "gy_dps", "gz_dps", "mx", "my", "mz", "abb_qw",
            "abb_qx", "abb_qy", "abb_qz",
        ],
    );
    rows.iter()
        // The first row of each file is all zeros (no reading yet).
        .filter(|r| Vector3::new(r[6], r[7], r[8]).norm() > 1.0)
        .map(|r| {
            let tool_in_base = rotation(r[9], r[10], r[11], r[12]).transpose();
            let forward = tool_in_base.column(0).into_owned();
            Truthed {
                accel: Vector3::new(r[1], r[0], r[2]),
                mag: Vector3::new(-r[7], -r[6], r[8]),
                gyro_dps: Vector3::new(r[3], r[4], r[5]).norm(),
                truth_deg: -forward[1].atan2(forward[0]).to_degrees(),
            }
        })
        .collect()
}

fn wrap_deg(d: f64) -> f64 {
    (d + 180.0).rem_euclid(360.0) - 180.0
}

/// Heading error after one constant offset over the quasi-static samples the compass accepts.
#[derive(Debug, Clone, Copy)]
struct Score {
    /// RMS, degrees.
    rms: f64,
    /// Largest |error|, degrees.
    max: f64,
    /// The offset removed, degrees.
    offset: f64,
    /// Quasi-static samples scored.
    scored: usize,
    /// Quasi-static samples the compass refused (no heading).
    refused: usize,
}

fn score(samples: &[Truthed], compass: &Compass<f64>) -> Score {
    let mut errors = Vec::new();
    let mut refused = 0;
    for s in samples {
        if s.gyro_dps >= 20.0 || (s.accel.norm() - 1.0).abs() >= 0.05 {
            continue;
        }
        // Quasi-static by the accelerometer's own tilt: the identity calibration's pitch.
        let pitch = (-s.accel.x).atan2(s.accel.yz().norm()).to_degrees();
        if pitch.abs() >= 70.0 {
            continue;
        }
        match compass.attitude(&s.accel, &s.mag) {
            Ok(att) => errors.push(wrap_deg(att.heading_deg() - s.truth_deg)),
            Err(_) => refused += 1,
        }
    }
    assert!(!errors.is_empty(), "no sample scored");
    let (sin, cos) = errors.iter().fold((0.0, 0.0), |(s, c), e: &f64| {
        (s + e.to_radians().sin(), c + e.to_radians().cos())
    });
    let offset = f64::atan2(sin, cos).to_degrees();
    let residual: Vec<f64> = errors.iter().map(|e| wrap_deg(e - offset)).collect();
    Score {
        rms: (residual.iter().map(|e| e * e).sum::<f64>() / residual.len() as f64).sqrt(),
        max: residual.iter().fold(0.0f64, |m, e| m.max(e.abs())),
        offset,
        scored: residual.len(),
        refused,
    }
}

fn identity() -> Compass<f64> {
    Compass::new(Calibration::new(
        AccelCalibration::identity(),
        MagCalibration::identity(),
    ))
}

/// Mean |M| and mean dip (radians) over the quasi-static samples.
fn field_and_dip(samples: &[Truthed]) -> (f64, f64) {
    let still: Vec<&Truthed> = samples
        .iter()
        .filter(|s| s.gyro_dps < 20.0 && (s.accel.norm() - 1.0).abs() < 0.05)
        .collect();
    let n = still.len() as f64;
    let field = still.iter().map(|s| s.mag.norm()).sum::<f64>() / n;
    let dip = still
        .iter()
        .map(|s| (s.accel.dot(&s.mag) / (s.accel.norm() * s.mag.norm())).asin())
        .sum::<f64>()
        / n;
    (field, dip)
}

/// BROAD's factory-calibrated magnetometer with an identity calibration: the heading follows
/// the optical truth to about 3° RMS in the undisturbed trials, and a magnet fixed 2 cm from the
/// IMU makes it several times worse.
#[test]
fn broad_identity_heading_follows_the_optical_truth() {
    // Measured (this test's output): 2.93° (03), 3.14° (09), 10.80° (33). Limits: about 1.25×
    // (undisturbed; the data are fixed, so only a change of the heading code moves them) and
    // the magnet trial must stay at least 3× the worse undisturbed one.
    let cases = [
        ("03_undisturbed_slow_rotation_C", 2.926, 3.7),
        ("09_undisturbed_fast_rotation_with_breaks_B", 3.139, 3.9),
    ];
    let compass = identity();
    let mut worst = 0.0f64;
    for (trial, measured, limit) in cases {
        let s = score(&broad(trial), &compass);
        println!(
            "BROAD {trial}: {:.3}° RMS (max {:.1}°) over {} quasi-static samples, offset {:.2}°, \
             {} refused (README: {measured}°)",
            s.rms, s.max, s.scored, s.offset, s.refused
        );
        assert!(s.scored > 2000, "{trial}: {} samples", s.scored);
        assert_eq!(
            s.refused, 0,
            "{trial}: identity calibration refuses nothing"
        );
        assert!(s.rms <= limit, "{trial}: {:.3}° RMS > {limit}°", s.rms);
        // The error is physical, not a frame mistake (which would give tens of degrees).
        assert!(
            s.rms > 1.0,
            "{trial}: {:.3}° is better than the sensor",
            s.rms
        );
        worst = worst.max(s.rms);
    }
    let magnet = score(&broad("33_disturbed_attached_magnet_2cm"), &compass);
    println!(
        "BROAD 33 (magnet 2 cm): {:.3}° RMS (max {:.1}°) over {} samples, offset {:.2}°",
        magnet.rms, magnet.max, magnet.scored, magnet.offset
    );
    assert!(magnet.scored > 1500);
    assert!(
        (8.0..14.0).contains(&magnet.rms),
        "magnet trial {:.3}° RMS (measured 10.8°)",
        magnet.rms
    );
    assert!(magnet.rms > 3.0 * worst);
}

/// The disturbance check against a reference taken from an undisturbed trial (|M| and dip of
/// trial 03): in trial 09 (same room, no magnet) it refuses almost nothing; with the magnet it
/// refuses some, and the samples it keeps have a better heading than all of them.
#[test]
fn broad_disturbance_check_flags_the_attached_magnet() {
    let (field, dip) = field_and_dip(&broad("03_undisturbed_slow_rotation_C"));
    println!(
        "reference from trial 03: |M| {field:.2} µT, dip {:.2}°",
        dip.to_degrees()
    );
    let checked = Compass::new(
        Calibration::new(AccelCalibration::identity(), MagCalibration::identity())
            .with_reference(field, dip),
    );
    let clean = score(
        &broad("09_undisturbed_fast_rotation_with_breaks_B"),
        &checked,
    );
    let magnet_samples = broad("33_disturbed_attached_magnet_2cm");
    let all = score(&magnet_samples, &identity());
    let kept = score(&magnet_samples, &checked);
    let fraction = |s: &Score| s.refused as f64 / (s.refused + s.scored) as f64;
    println!(
        "trial 09: {:.1} % refused, {:.3}° RMS on the rest; trial 33: {:.1} % refused, \
         {:.3}° RMS on the rest ({:.3}° on all)",
        100.0 * fraction(&clean),
        clean.rms,
        100.0 * fraction(&kept),
        kept.rms,
        all.rms
    );
    // Measured: 0.4 % refused in trial 09, 7.8 % in trial 33, whose kept samples have 6.52°
    // RMS against 10.80° for all: the default 15 % field window catches the magnet only where it
    // changes |M| most. Limits: 2× (refusals) and 1.25× (error).
    assert!(
        fraction(&clean) < 0.01,
        "trial 09 refused {}",
        clean.refused
    );
    assert!(fraction(&kept) > 0.04, "trial 33 refused {}", kept.refused);
    assert!(kept.rms < 8.2, "kept samples of trial 33: {:.3}°", kept.rms);
    assert!(kept.rms < 0.8 * all.rms);
}

/// The robot's frames, as `rasteiro` reads them, agree with the accelerometer: gravity in the
/// tool frame from the conjugated quaternion matches the gravity-positive reading.
#[test]
fn rasteiro_frames_agree_with_gravity() {
    let rows = columns(
        "rasteiro-lsm9ds0/eV50p_Sequencia1_LSM9DS0.csv",
        &[
            "ax_g", "ay_g", "az_g", "abb_qw", "abb_qx", "abb_qy", "abb_qz",
        ],
    );
    let angles: Vec<f64> = rows
        .iter()
        .filter_map(|r| {
            let a = Vector3::new(r[1], r[0], r[2]);
            if (a.norm() - 1.0).abs() >= 0.05 {
                return None;
            }
            // Down in the tool frame (x forward, y left, z up), then body (x, −y, −z).
            let down_tool = rotation(r[3], r[4], r[5], r[6]) * Vector3::new(0.0, 0.0, -1.0);
            let down_body = Vector3::new(down_tool.x, -down_tool.y, -down_tool.z);
            Some(a.angle(&down_body).to_degrees())
        })
        .collect();
    let mean = angles.iter().sum::<f64>() / angles.len() as f64;
    println!(
        "Rasteiro eV50p 1: gravity vs robot truth {mean:.2}° mean over {} samples",
        angles.len()
    );
    // Measured 4.2° (the accelerometer is uncalibrated and the streams are not synchronised);
    // a wrong frame gives 20° or more.
    assert!(angles.len() > 2000);
    assert!(mean < 6.0, "{mean}°");
}

/// What the product should do with a Rasteiro file.
#[derive(Debug, Clone, Copy)]
enum Expect {
    /// A 3-D fit whose heading follows the robot: (measured RMS, limit), degrees.
    Follows(f64, f64),
    /// Turned about the vertical only: the fit says it is planar (a circle, offset along the
    /// normal undetermined), so its heading at tilt is not claimed.
    Planar,
    /// The field varies so much from pose to pose that no ellipsoid fits: refused.
    Refused,
}

/// Rasteiro's raw magnetometer, calibrated by the product's own ellipsoid fit on each file, then
/// scored against the robot's orientation. The robot cell distorts the field differently at
/// each pose (after the crude hard-iron centre |M| still varies by 10-20 % and the dip by 7-11°),
/// so the heading is good to 6-20° RMS only; the fit must beat the raw readings by far, stay
/// where it is, and say so when it cannot fit.
#[test]
fn rasteiro_fitted_heading_follows_the_robot() {
    // Measured with this test (printed): fitted 11.54, 19.25, 6.15, 10.72, 9.47° RMS against raw
    // 87, 80, 38, 99, 75°. Limits 1.5× the measured value.
    let cases = [
        ("eV50p_Sequencia1", Expect::Follows(11.54, 17.3)),
        ("eV50p_Sequencia2", Expect::Planar),
        ("eV50p_Sequencia3", Expect::Follows(19.25, 28.9)),
        ("eV50p_Sequencia4", Expect::Follows(6.15, 9.2)),
        ("V_300_Sequencia1", Expect::Follows(10.72, 16.1)),
        ("V_300_Sequencia3", Expect::Refused),
        ("V_300_Sequencia4", Expect::Follows(9.47, 14.2)),
    ];
    let mut follows = 0;
    for (name, expect) in cases {
        let samples = rasteiro(name);
        let mag: Vec<Vector3<f64>> = samples.iter().map(|s| s.mag).collect();
        let raw = score(&samples, &identity());
        let fit = fit_auto(mag.as_slice(), &FitOptions::default());
        match (expect, fit) {
            (Expect::Follows(measured, limit), Ok(auto)) => {
                let compass = Compass::new(Calibration::new(
                    AccelCalibration::identity(),
                    auto.fit.ellipsoid.mag_calibration(),
                ));
                let ours = score(&samples, &compass);
                println!(
                    "Rasteiro {name}: fitted {:?}: {:.2}° RMS (max {:.1}°) over {} samples, raw \
                     {:.2}° RMS (measured {measured}°, limit {limit}°)",
                    auto.fit.model, ours.rms, ours.max, ours.scored, raw.rms
                );
                assert!(ours.scored > 1500, "{name}: {} samples", ours.scored);
                assert!(ours.rms <= limit, "{name}: {:.2}° RMS > {limit}°", ours.rms);
                assert!(ours.rms < raw.rms / 3.0, "{name}: the fit does not help");
                follows += 1;
            }
            (Expect::Planar, Ok(auto)) => {
                println!(
                    "Rasteiro {name}: {:?} ({}), raw {:.2}° RMS",
                    auto.fit.model, auto.reason, raw.rms
                );
                assert!(
                    matches!(
                        auto.reason,
                        ecompass_core::fit::ellipsoid::ModelReason::Planar { .. }
                    ),
                    "{name}: {}",
                    auto.reason
                );
            }
            (Expect::Refused, Err(e)) => println!("Rasteiro {name}: refused: {e}"),
            (expect, fit) => panic!("{name}: expected {expect:?}, got {fit:?}"),
        }
    }
    assert_eq!(follows, 5);
}

/// Every sample of a BROAD trial (truth or not) as a session sample: body axes, g.
fn broad_all(trial: &str) -> Vec<ecompass_core::fit::Sample<f64>> {
    columns(
        &format!("broad-tuberlin/{trial}.csv"),
        &[
            "t_s", "ax_mps2", "ay_mps2", "az_mps2", "mx_uT", "my_uT", "mz_uT",
        ],
    )
    .iter()
    .map(|r| ecompass_core::fit::Sample {
        accel: Vector3::new(-r[1], r[2], r[3]) / G,
        mag: Vector3::new(r[4], -r[5], -r[6]),
    })
    .collect()
}

/// The whole pipeline on a real recording with optical truth: a session calibrated from all
/// samples of trial 03 (a slow rotation through 96 % of the field directions, the accelerometer
/// given: factory-calibrated, in g) is accepted, and on trial 09's quasi-static samples it is no
/// worse than the factory calibration. Before, the session was refused ("the dip angle varies
/// by 2.55°", and "field nearly parallel to gravity" at a 68° dip: a dip fit that had drifted).
/// The magnet trial 33 is then mostly refused by the calibration's own disturbance check.
#[test]
fn broad_session_fit_is_accepted_and_no_worse_than_the_factory() {
    use ecompass_core::fit::session::{calibrate, AccelInput, SessionOptions};
    let samples = broad_all("03_undisturbed_slow_rotation_C");
    let report = calibrate(
        AccelInput::<[ecompass_core::fit::Sample<f64>], f64>::Given(AccelCalibration::identity()),
        samples.as_slice(),
        &SessionOptions::for_rate(28.57),
    )
    .unwrap();
    println!("{report}");
    assert!(report.verdict.accepted(), "{report}");
    let ours = Compass::new(report.calibration);
    let trial09 = broad("09_undisturbed_fast_rotation_with_breaks_B");
    let fitted = score(&trial09, &ours);
    let factory = score(&trial09, &identity());
    println!(
        "BROAD 09 with the trial-03 session: {:.3}° RMS over {} samples ({} refused); factory \
         {:.3}°",
        fitted.rms, fitted.scored, fitted.refused, factory.rms
    );
    // Measured: 3.08° against the factory's 3.14° (a plain ellipsoid: 3.17°); limit: the
    // factory figure plus 2 %.
    assert!(fitted.rms <= factory.rms * 1.02, "{:.3}°", fitted.rms);
    assert!(
        fitted.refused * 100 <= fitted.scored,
        "{} refused",
        fitted.refused
    );

    // Trial 33 (magnet 2 cm away) through the same calibration, disturbance check on: of the
    // samples reported ok, few are off by more than 10° (after the offset found on them).
    let magnet = broad("33_disturbed_attached_magnet_2cm");
    let mut ok = Vec::new();
    let mut considered = 0;
    for s in &magnet {
        if s.gyro_dps >= 20.0 || (s.accel.norm() - 1.0).abs() >= 0.05 {
            continue;
        }
        considered += 1;
        if let Ok(att) = ours.attitude(&s.accel, &s.mag) {
            ok.push(wrap_deg(att.heading_deg() - s.truth_deg));
        }
    }
    let (sin, cos) = ok.iter().fold((0.0, 0.0), |(s, c), e: &f64| {
        (s + e.to_radians().sin(), c + e.to_radians().cos())
    });
    let offset = f64::atan2(sin, cos).to_degrees();
    let bad = ok
        .iter()
        .filter(|e| wrap_deg(*e - offset).abs() > 10.0)
        .count();
    let fraction = bad as f64 / considered as f64;
    println!(
        "BROAD 33: {} of {considered} quasi-static samples reported ok, {bad} of them off by > \
         10° ({:.1} % of all)",
        ok.len(),
        fraction * 100.0
    );
    assert!(
        fraction <= 0.05,
        "{:.1} % off by > 10° reported ok",
        fraction * 100.0
    );
}
