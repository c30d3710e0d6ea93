//! Magnetometer-only logs (`mx,my,mz`, what Magneto, MotionCal and most Arduino sketches
//! record): hard and soft iron are calibrated, and the report says what is not.

use crate::common::{cli, data, plain_settings, s, Tmp};
use ecompass_cli::fitting::{fit, to_samples};
use ecompass_cli::samples::{read_samples, ReadOptions};
use ecompass_core::fit::seed::mag_plain_ellipsoid;
use ecompass_core::fit::Sample;
use ecompass_core::MagCalibration;

/// Relative RMS spread of |M| over all samples.
fn field_spread(samples: &[Sample<f64>], mag: &MagCalibration<f64>) -> f64 {
    let norms: Vec<f64> = samples.iter().map(|s| mag.apply(&s.mag).norm()).collect();
    let mean = norms.iter().sum::<f64>() / norms.len() as f64;
    let var = norms.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / norms.len() as f64;
    var.sqrt() / mean
}

#[test]
fn a_magnetometer_only_tumble_is_calibrated_with_its_limitation_stated() {
    // The ck-explorer hand tumble, its accelerometer columns dropped.
    let full = std::fs::read_to_string(data("ck-explorer/acc_mag_log.csv")).unwrap();
    let mut text = String::from("mx,my,mz\n");
    for line in full.lines().skip(1) {
        let cells: Vec<&str> = line.split(',').collect();
        text.push_str(&cells[3..6].join(","));
        text.push('\n');
    }
    let dir = std::env::temp_dir().join(format!("ecompass-mag-only-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("mag.csv");
    std::fs::write(&path, text).unwrap();
    let options = ReadOptions {
        require_mag: true,
        ..Default::default()
    };
    let recording = read_samples(&path, &options).unwrap();
    assert!(!has_accel(&recording));
    let settings = plain_settings();
    let outcome = fit(None, &recording, &settings).unwrap();
    println!("{}", outcome.text);
    assert!(outcome.accepted, "{}", outcome.text);
    assert!(
        outcome.text.contains("no accelerometer readings"),
        "{}",
        outcome.text
    );
    assert!(
        outcome.text.contains("misalignment not determined"),
        "{}",
        outcome.text
    );
    // Its heading uncertainty (the ellipsoid's alone) says what it leaves out.
    assert!(
        outcome
            .text
            .contains("the misalignment to the accelerometer not included"),
        "{}",
        outcome.text
    );
    // No dip without gravity: none stored (so no disturbance check on a made-up dip).
    assert_eq!(outcome.file.dip_deg, None);
    let quality = outcome.file.quality.as_ref().unwrap();
    assert!(quality.dip_deg.flatten().is_none(), "{quality:?}");

    let samples: Vec<Sample<f64>> = to_samples(&recording.rows, settings.axes)
        .into_iter()
        .map(|(s, _)| s)
        .collect();
    let ours = field_spread(&samples, &outcome.file.mag);
    let plain = field_spread(
        &samples,
        &mag_plain_ellipsoid(samples.as_slice(), 1.0).unwrap(),
    );
    println!(
        "|M| spread over all {} samples: ours {:.3} %, plain ellipsoid {:.3} %",
        samples.len(),
        ours * 100.0,
        plain * 100.0
    );
    // Magneto 1.2 leaves 1.55 % on a real LSM303 tumble; the plain least-squares ellipsoid on
    // this file is the floor a robust fit should reach (measured: both about 1.2 %).
    assert!(ours <= 0.0155, "|M| spread {:.3} %", ours * 100.0);
    assert!(ours <= plain * 1.02, "ours {ours}, plain {plain}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn partial_accelerometer_columns_are_still_an_error() {
    let dir = std::env::temp_dir().join(format!("ecompass-mag-partial-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("partial.csv");
    std::fs::write(&path, "ax,mx,my,mz\n0.1,1,2,3\n").unwrap();
    let options = ReadOptions {
        require_mag: true,
        ..Default::default()
    };
    let e = read_samples(&path, &options).unwrap_err().to_string();
    assert!(e.contains("no column ay, az"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

/// `false` for a magnetometer-only file (no `ax,ay,az` columns: the reader leaves NaN there).
fn has_accel(recording: &ecompass_cli::samples::Recording) -> bool {
    recording
        .rows
        .iter()
        .any(|r| r.accel.iter().all(|x| x.is_finite()))
}

#[test]
fn a_magneto_log_without_a_header_calibrates_as_its_csv_form() {
    // Magneto's input: `x y z` a row, split by spaces, no header, CRLF line ends.
    let full = std::fs::read_to_string(data("ck-explorer/acc_mag_log.csv")).unwrap();
    let (mut csv, mut magneto) = (String::from("mx,my,mz\n"), String::new());
    for line in full.lines().skip(1) {
        let cells: Vec<&str> = line.split(',').collect();
        csv.push_str(&format!("{}\n", cells[3..6].join(",")));
        magneto.push_str(&format!(" {}\r\n", cells[3..6].join("  ")));
    }
    let tmp = Tmp::new("magneto");
    let fit = |name: &str, text: &str| {
        let input = tmp.write(name, text);
        let output = tmp.path(&format!("{name}.json"));
        let run = cli(&["fit", "--mag", s(&input), "-o", s(&output)]);
        assert_eq!(run.code, Some(0), "{run:?}");
        let json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&output).unwrap()).unwrap();
        (run, json)
    };
    let (csv_run, csv_cal) = fit("mag.csv", &csv);
    let (magneto_run, magneto_cal) = fit("magneto.txt", &magneto);
    assert!(
        magneto_run
            .stderr
            .contains("has no header: its three columns are read as mx,my,mz"),
        "{}",
        magneto_run.stderr
    );
    assert!(!csv_run.stderr.contains("no header"), "{}", csv_run.stderr);
    // The same numbers, so the same calibration, bit for bit.
    assert_eq!(magneto_cal["mag"], csv_cal["mag"]);
    assert!(magneto_cal["mag"].is_object(), "{magneto_cal}");
    // Such a log has no gravity to level a heading by: `heading` says so, and prints no row.
    let calibration = tmp.path("magneto.txt.json");
    let heading = cli(&[
        "heading",
        "--calibration",
        s(&calibration),
        "--input",
        s(&tmp.path("magneto.txt")),
    ]);
    assert_eq!(heading.code, Some(1), "{heading:?}");
    assert!(
        heading.stderr.contains("has no accelerometer columns"),
        "{}",
        heading.stderr
    );
    assert_eq!(heading.stdout, "");
}
