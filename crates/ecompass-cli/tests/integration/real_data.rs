//! Whole calibrations of other people's real recordings (`tests/data`, see its README):
//! physical consistency after calibration, not numbers copied from our own output.

use crate::common::{data, plain_settings};
use ecompass_cli::fitting::{fit, to_samples};
use ecompass_cli::samples::{read_samples, ReadOptions, Recording};
use ecompass_core::fit::seed::mag_plain_ellipsoid;
use ecompass_core::fit::Sample;
use ecompass_core::{AccelCalibration, AxisMap, MagCalibration};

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
    let path = data("ck-explorer/acc_mag_log.csv");
    // Accelerometer already calibrated by the author (g); magnetometer raw (gauss).
    let recording = read_samples(
        &path,
        &ReadOptions {
            require_mag: true,
            ..Default::default()
        },
    )
    .unwrap();
    let outcome = fit(None, &recording, &plain_settings()).unwrap();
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

/// The ubot floor robot (nearly level throughout). The still and sliding logs trace no surface:
/// no calibration, with the reason. The logs with turns are fitted as a planar circle and the
/// report says so; the whole session is refused (a circle leaves the offset along the vertical
/// undetermined, so no heading away from level can be trusted), as the README states.
#[test]
fn ubot_floor_robot_is_reported_planar() {
    // (file, turns)
    let files = [
        ("etc_LSM303__2021_1_9_5_22_8_32_451.csv", false),
        ("etc_LSM303__2021_1_9_5_22_15_2_281.csv", true),
        ("etc_LSM303__2021_1_9_5_22_28_56_539.csv", false),
        ("etc_LSM303__2021_1_9_5_22_34_55_410.csv", true),
    ];
    let (mut planar_refused, mut no_surface) = (0, 0);
    for (name, turns) in files {
        let path = data(&format!("ubot-lsm303dlhc/{name}"));
        let recording = read_samples(
            &path,
            &ReadOptions {
                require_mag: true,
                ..Default::default()
            },
        )
        .unwrap();
        // The accelerometer columns are m/s²: the loader converts them to g.
        match (turns, fit(None, &recording, &plain_settings())) {
            (true, Ok(outcome)) => {
                eprintln!("{name}: accepted {}:\n{}", outcome.accepted, outcome.text);
                let report = outcome.report.as_ref().expect("a session fit has a report");
                let planar = report
                    .verdict
                    .limitations()
                    .any(|p| matches!(p, ecompass_core::fit::session::Problem::Planar));
                assert!(planar, "{name}: not reported planar:\n{}", outcome.text);
                assert!(outcome.text.contains("planar"), "{}", outcome.text);
                assert!(!outcome.accepted, "{name}: accepted:\n{}", outcome.text);
                planar_refused += 1;
            }
            (false, Err(e)) => {
                let text = e.to_string();
                eprintln!("{name}: {text}");
                assert!(text.contains("no surface"), "{name}: {text}");
                no_surface += 1;
            }
            (turns, outcome) => panic!(
                "{name} (turns: {turns}): unexpected outcome {:?}",
                outcome.map(|o| o.text)
            ),
        }
    }
    assert_eq!((planar_refused, no_surface), (2, 2));
}
