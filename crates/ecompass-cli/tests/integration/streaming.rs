//! `fit` streams the magnetometer file into the calibrator while a second thread reads it
//! (`ecompass_cli::fitting::fit_file`): on real recordings it gives the outcome of the fit of
//! the file read whole (`fitting::fit` of `samples::read_samples`), and the same errors.

use crate::common::{data, plain_settings};
use ecompass_cli::fitting::{fit, fit_file, AccelSource, FitOutcome, FitSettings, HEAD_ROWS};
use ecompass_cli::samples::{read_samples, ReadOptions, Recording};
use std::path::{Path, PathBuf};

fn mag_options() -> ReadOptions {
    ReadOptions {
        require_mag: true,
        ..Default::default()
    }
}

/// Everything a user sees of an outcome: the calibration file, the report, the verdict.
fn seen(outcome: &FitOutcome) -> (String, String, bool) {
    (
        serde_json::to_string(&outcome.file).unwrap(),
        outcome.text.clone(),
        outcome.accepted,
    )
}

/// The same fit streamed and whole (the outcome, or the error); `accel`: none, the
/// magnetometer file itself, or a file.
fn compare(
    mag: &Path,
    accel: Option<Option<&Path>>,
    settings: &FitSettings,
) -> Result<FitOutcome, String> {
    let whole = read_samples(mag, &mag_options()).unwrap();
    let accel_file = accel
        .flatten()
        .map(|p| read_samples(p, &ReadOptions::default()).unwrap());
    let (source, accel_whole) = match (accel, &accel_file) {
        (Some(Some(_)), Some(file)) => (AccelSource::File(file), Some(file)),
        (Some(None), _) => (AccelSource::SameFile, Some(&whole)),
        _ => (AccelSource::None, None),
    };
    let expected = fit(accel_whole, &whole, settings).map_err(|e| describe(&e));
    let streamed = fit_file(mag, &mag_options(), source, settings).map_err(|e| describe(&e));
    assert_eq!(
        streamed.as_ref().map(seen),
        expected.as_ref().map(seen),
        "{}",
        mag.display()
    );
    streamed
}

fn describe(e: &ecompass_cli::error::CliError) -> String {
    format!("{:?}: {} (hint {:?})", e.kind, e.message, e.hint)
}

#[test]
fn a_streamed_fit_is_the_fit_of_the_whole_file() {
    // ck-explorer: 12 000 rows, the accelerometer taken as calibrated (g), then fitted from
    // the file itself, then from its separate accelerometer log.
    let tumble = data("ck-explorer/acc_mag_log.csv");
    let calibrated = compare(&tumble, None, &plain_settings()).unwrap();
    assert!(calibrated.accepted, "{}", calibrated.text);
    // No still pose in a hand tumble: the accelerometer's sphere is fitted from its
    // quasi-static blocks, in the sensor's own axes. Its accelerometer already reads g, so the
    // fit lands near the identity (measured: matrix within 0.2 %, offset 1.2, −3.1, −3.4 mg).
    let itself = compare(&tumble, Some(None), &plain_settings()).unwrap();
    assert!(itself.accepted, "{}", itself.text);
    let accel = itself.file.accel;
    let off_identity = (accel.matrix() - ecompass_core::Matrix3::identity())
        .abs()
        .max();
    assert!(off_identity < 0.01, "{accel:?}");
    assert!(accel.offset().abs().max() < 0.01, "{accel:?}");
    // A simulated session (`record --simulate`: six still positions, then a rotation): the
    // accelerometer fitted from the file itself, and from a separate file (its first rows).
    let session = temp_dir().join("session.csv");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_ecompass-cli"))
        .args(["record", "--simulate", "--duration", "60", "-o"])
        .arg(&session)
        .output()
        .unwrap();
    assert!(status.status.success(), "{status:?}");
    let itself = compare(&session, Some(None), &plain_settings()).unwrap();
    assert!(itself.accepted, "{}", itself.text);
    let text = std::fs::read_to_string(&session).unwrap();
    let head: Vec<&str> = text.lines().take(2500).collect();
    let positions = temp_file("positions.csv", &(head.join("\n") + "\n"));
    let separate = compare(&session, Some(Some(&positions)), &plain_settings()).unwrap();
    assert!(separate.accepted, "{}", separate.text);
    // BROAD trial 03 (5 842 rows with times, m/s² and µT): the rate comes from the head.
    let broad = compare(
        &data("broad-tuberlin/03_undisturbed_slow_rotation_C.csv"),
        None,
        &plain_settings(),
    )
    .unwrap();
    assert!(broad.accepted, "{}", broad.text);
    // A file shorter than the head is fitted whole.
    let short = data("ubot-lsm303dlhc/etc_LSM303__2021_1_9_5_22_8_32_451.csv");
    assert!(read_samples(&short, &mag_options()).unwrap().rows.len() < HEAD_ROWS);
    // Accepted or refused, the streamed outcome must be the whole file's (compare asserts it).
    let _ = compare(&short, None, &plain_settings());
    // --auto-axes keeps the whole file (it may refit every row under another map).
    let mut auto = plain_settings();
    auto.auto_axes = true;
    compare(&tumble, None, &auto).unwrap();
}

fn temp_dir() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ecompass-streaming-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `text` written to a temporary file named `name`.
fn temp_file(name: &str, text: &str) -> PathBuf {
    let path = temp_dir().join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn error_of(result: Result<impl std::fmt::Debug, ecompass_cli::error::CliError>) -> String {
    describe(&result.unwrap_err())
}

#[test]
fn a_streamed_fit_fails_as_the_whole_file_does() {
    let tumble = std::fs::read_to_string(data("ck-explorer/acc_mag_log.csv")).unwrap();
    // A bad row near the end, after the session has started: the read error, not a fit.
    let mut bad = tumble.clone();
    bad.push_str("0.1,0.2,oops,0.1,0.2,0.3\n");
    let path = temp_file("bad-row.csv", &bad);
    let whole = error_of(read_samples(&path, &mag_options()));
    assert!(whole.contains("oops"), "{whole}");
    let streamed = error_of(fit_file(
        &path,
        &mag_options(),
        AccelSource::None,
        &plain_settings(),
    ));
    assert_eq!(streamed, whole);
    // Runs beyond the limit, from row 2 000 on: the fit's error, found mid-stream.
    let mut runs = String::from("ax,ay,az,mx,my,mz,run\n");
    for (i, line) in tumble.lines().skip(1).enumerate() {
        let run = if i >= 2000 {
            format!("r{i}")
        } else {
            String::new()
        };
        runs.push_str(&format!("{line},{run}\n"));
    }
    let path = temp_file("runs.csv", &runs);
    let recording: Recording = read_samples(&path, &mag_options()).unwrap();
    let whole = error_of(fit(None, &recording, &plain_settings()));
    assert!(whole.contains("runs"), "{whole}");
    let streamed = error_of(fit_file(
        &path,
        &mag_options(),
        AccelSource::None,
        &plain_settings(),
    ));
    assert_eq!(streamed, whole);
}
