//! Whole calibrations of other people's real recordings (`shared/data`, see its README):
//! physical consistency after calibration, not numbers copied from our own output.

use ecompass_cli::fitting::{fit, to_samples, FitSettings};
use ecompass_cli::samples::{read_samples, ReadOptions, Recording};
use ecompass_core::fit::seed::mag_plain_ellipsoid;
use ecompass_core::fit::Sample;
use ecompass_core::{AccelCalibration, AxisMap, MagCalibration};
use std::path::PathBuf;

fn data(path: &str) -> Option<PathBuf> {
    let p = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data")).join(path);
    if p.exists() {
        Some(p)
    } else {
        eprintln!("skipped: {} is not present", p.display());
        None
    }
}

fn settings() -> FitSettings {
    FitSettings {
        axes: (AxisMap::IDENTITY, AxisMap::IDENTITY),
        accel_given: None,
        field_ut: None,
        sensor: None,
        model: None,
        accept_mismatch: false,
        shots: false,
    }
}

/// Relative |M| spread (std/mean) and dip spread (degrees) over still samples (|A| within 2 %
/// of 1 g).
fn spreads(
    recording: &Recording,
    accel: &AccelCalibration<f64>,
    mag: &MagCalibration<f64>,
) -> (f64, f64, usize) {
    let samples: Vec<Sample<f64>> =
        to_samples(&recording.rows, (AxisMap::IDENTITY, AxisMap::IDENTITY))
            .into_iter()
            .map(|(s, _)| s)
            .collect();
    let (mut norms, mut dips) = (Vec::new(), Vec::new());
    for s in &samples {
        let a = accel.apply(&s.accel);
        if (a.norm() - 1.0).abs() > 0.02 {
            continue;
        }
        let m = mag.apply(&s.mag);
        norms.push(m.norm());
        dips.push((a.dot(&m) / (a.norm() * m.norm())).asin().to_degrees());
    }
    let stats = |v: &[f64]| {
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
        (mean, var.sqrt())
    };
    let (m_mean, m_std) = stats(&norms);
    let (_, dip_std) = stats(&dips);
    (m_std / m_mean, dip_std, norms.len())
}

#[test]
fn ck_explorer_tumble_is_consistent_after_calibration() {
    let Some(path) = data("ck-explorer/acc_mag_log.csv") else {
        return;
    };
    // Accelerometer already calibrated by the author (g); magnetometer raw (gauss).
    let recording = read_samples(
        &path,
        &ReadOptions {
            require_mag: true,
            ..Default::default()
        },
    )
    .unwrap();
    let outcome = fit(None, &recording, &settings()).unwrap();
    eprintln!("{}", outcome.text);
    let accel = AccelCalibration::identity();
    let (field_spread, dip_spread, n) = spreads(&recording, &accel, &outcome.file.mag);
    // The plain ellipsoid fit (no robust weights, no misalignment) on the same file.
    let samples: Vec<Sample<f64>> =
        to_samples(&recording.rows, (AxisMap::IDENTITY, AxisMap::IDENTITY))
            .into_iter()
            .map(|(s, _)| s)
            .collect();
    let plain = mag_plain_ellipsoid(samples.as_slice(), 1.0).unwrap();
    let (plain_field, plain_dip, _) = spreads(&recording, &accel, &plain);
    eprintln!(
        "ck-explorer over {n} still samples: |M| spread {:.2} % (plain {:.2} %), dip spread {dip_spread:.2}° (plain {plain_dip:.2}°)",
        field_spread * 100.0,
        plain_field * 100.0
    );
    assert!(n > 1000);
    assert!(field_spread <= 0.015, "|M| spread {field_spread}");
    assert!(dip_spread <= 2.5, "dip spread {dip_spread}°");
    assert!(field_spread <= plain_field * 1.02 && dip_spread <= plain_dip * 1.02);
    assert!(outcome.accepted, "{}", outcome.text);
}

#[test]
fn ubot_floor_robot_is_reported_planar() {
    let mut planar_seen = 0;
    for name in [
        "etc_LSM303__2021_1_9_5_22_8_32_451.csv",
        "etc_LSM303__2021_1_9_5_22_15_2_281.csv",
        "etc_LSM303__2021_1_9_5_22_28_56_539.csv",
        "etc_LSM303__2021_1_9_5_22_34_55_410.csv",
    ] {
        let Some(path) = data(&format!("ubot-lsm303dlhc/{name}")) else {
            return;
        };
        let recording = read_samples(
            &path,
            &ReadOptions {
                require_mag: true,
                ..Default::default()
            },
        )
        .unwrap();
        // The accelerometer columns are m/s²: the loader converts them to g.
        let outcome = fit(None, &recording, &settings());
        match outcome {
            Ok(outcome) => {
                eprintln!("{name}:\n{}", outcome.text);
                let report = outcome.report.as_ref().expect("a session fit has a report");
                let planar = report
                    .verdict
                    .limitations()
                    .any(|p| matches!(p, ecompass_core::fit::session::Problem::Planar));
                // Either refused, or accepted only as a planar (circle) calibration, said so.
                assert!(!outcome.accepted || planar, "{}", outcome.text);
                assert!(outcome.text.contains("planar") || !outcome.accepted);
                planar_seen += usize::from(planar);
            }
            Err(e) => {
                // Refused outright: the message must say why.
                let text = e.to_string();
                eprintln!("{name}: {text}");
                assert!(
                    text.contains("plane")
                        || text.contains("planar")
                        || text.contains("no surface"),
                    "{text}"
                );
            }
        }
    }
    // The logs with turns are recognised as planar (the still and sliding ones are refused).
    assert!(planar_seen >= 1, "no log was reported planar");
}
