//! End to end through the binary: `calibrate --simulate` runs the real driver against the
//! register-level chip model; `record` → `fit` → `heading --input` on the recorded file.

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ecompass-cli"))
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ecompass-e2e-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The "after calibration: RMS x°" figure of the simulated run's report.
fn after_rms(stdout: &str) -> f64 {
    let line = stdout
        .lines()
        .find(|l| l.trim_start().starts_with("after calibration:"))
        .unwrap_or_else(|| panic!("no after-calibration line in:\n{stdout}"));
    let rms = line.split("RMS").nth(1).unwrap().trim_start();
    rms[..rms.find('°').unwrap()].trim().parse().unwrap()
}

fn run_ok(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{cmd:?} failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

#[test]
fn calibrate_simulate_through_the_driver() {
    let dir = temp_dir("calibrate");
    let cal = dir.join("calibration.json");
    let stdout = run_ok(bin().args(["calibrate", "--simulate", "-o"]).arg(&cal));
    let rms = after_rms(&stdout);
    assert!(rms <= 0.5, "heading error after calibration {rms}° RMS");
    // The files written load back: the calibration validates, the samples parse and refit.
    let file = ecompass_cli::calfile::read(&cal).unwrap();
    assert_eq!(file.field_unit.as_deref(), Some("uT"));
    let field = file.field.unwrap();
    assert!(
        (40.0..56.0).contains(&field),
        "field {field} µT (simulated 48 µT)"
    );
    let samples = dir.join("calibration-samples.csv");
    let recording = ecompass_cli::samples::read_samples(&samples, &Default::default()).unwrap();
    assert!(
        recording
            .rows
            .iter()
            .filter(|r| r.position.is_some())
            .count()
            >= 600
    );
    // Refitting the saved samples offline gives the same calibration (counts in, counts out).
    let refit = dir.join("refit.json");
    run_ok(
        bin()
            .args(["fit", "--accel"])
            .arg(&samples)
            .arg("--mag")
            .arg(&samples)
            .arg("-o")
            .arg(&refit),
    );
    let again = ecompass_cli::calfile::read(&refit).unwrap();
    let a = file.mag.matrix();
    let b = again.mag.matrix();
    // Same data, same fit; the offline fit works in counts, the live one in µT then folds the
    // scale back, so both map counts to the same field directions.
    let scale = a.determinant().cbrt() / b.determinant().cbrt();
    assert!((a - b * scale).norm() / a.norm() < 1e-6, "{a} vs {b}");
    // An existing calibration is kept as a backup when replaced.
    run_ok(
        bin()
            .args(["calibrate", "--simulate", "--seed", "2", "-o"])
            .arg(&cal),
    );
    assert!(Path::new(&format!("{}.bak", cal.display())).exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn harsh_simulation_is_accurate_or_refused() {
    let dir = temp_dir("harsh");
    let cal = dir.join("calibration.json");
    let out = bin()
        .args(["calibrate", "--simulate", "--scenario", "harsh", "-o"])
        .arg(&cal)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    if out.status.success() {
        assert!(after_rms(&stdout) <= 1.5, "{stdout}");
    } else {
        assert!(stdout.contains("REFUSED"), "{stdout}");
        assert!(!cal.exists());
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn record_fit_heading() {
    let dir = temp_dir("record");
    let rec = dir.join("session.csv");
    run_ok(
        bin()
            .args(["record", "--simulate", "--duration", "90", "-o"])
            .arg(&rec),
    );
    let cal = dir.join("cal.json");
    let report = run_ok(
        bin()
            .args(["fit", "--accel"])
            .arg(&rec)
            .arg("--mag")
            .arg(&rec)
            .arg("-o")
            .arg(&cal),
    );
    // The continuous recording has no labels: the six positions are found as still segments.
    assert!(report.contains("6 at Table 1 positions"), "{report}");
    let headings = run_ok(
        bin()
            .args(["heading", "-c"])
            .arg(&cal)
            .arg("--input")
            .arg(&rec),
    );
    let mut lines = headings.lines();
    assert_eq!(lines.next(), Some("roll_deg,pitch_deg,heading_deg,status"));
    let rows: Vec<&str> = lines.collect();
    let input_rows = std::fs::read_to_string(&rec).unwrap().lines().count() - 1;
    assert_eq!(rows.len(), input_rows, "one output row per input row");
    // The first rows are the device lying level (position 1): roll and pitch near zero.
    let first: Vec<&str> = rows[0].split(',').collect();
    assert_eq!(first[3], "ok");
    assert!(first[0].parse::<f64>().unwrap().abs() < 2.0);
    assert!(first[1].parse::<f64>().unwrap().abs() < 2.0);
    // Every status is `ok` or a known reason, and nearly all rows of a clean session are ok.
    let known = [
        "ok",
        "acceleration",
        "near_vertical",
        "no_horizontal_field",
        "field_strength",
        "dip",
    ];
    assert!(rows
        .iter()
        .all(|r| known.contains(&r.rsplit(',').next().unwrap())));
    let ok = rows.iter().filter(|r| r.ends_with(",ok")).count();
    assert!(
        ok as f64 > 0.9 * rows.len() as f64,
        "{ok} of {} rows ok",
        rows.len()
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn export_of_a_simulated_calibration() {
    let dir = temp_dir("export");
    let cal = dir.join("calibration.json");
    run_ok(bin().args(["calibrate", "--simulate", "-o"]).arg(&cal));
    let header = run_ok(bin().args(["export", "--format", "c", "-c"]).arg(&cal));
    assert!(header.contains("ECOMPASS_MAG_MATRIX[3][3]"));
    assert!(header.contains("ECOMPASS_REFERENCE_DIP"));
    let rust = run_ok(bin().args(["export", "--format", "rust", "-c"]).arg(&cal));
    assert!(rust.contains("pub const CALIBRATION: Calibration<f32>"));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The guided flow on a pseudo-terminal (util-linux `script` provides one): progress bars and
/// the live coverage map are drawn, and the run still ends with a written calibration.
#[test]
fn guided_flow_on_a_pseudo_terminal() {
    let dir = temp_dir("pty");
    let cal = dir.join("calibration.json");
    let command = format!(
        "{} calibrate --simulate -o {}",
        env!("CARGO_BIN_EXE_ecompass-cli"),
        cal.display()
    );
    let out = Command::new("script")
        .args(["-qec", &command, "/dev/null"])
        .output()
        .expect("`script` (util-linux, Debian package bsdutils) runs the CLI on a pseudo-terminal");
    let screen = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{screen}");
    assert!(screen.contains("Position 6 of 6"), "{screen}");
    assert!(
        screen.contains("capturing ["),
        "no progress bar on the terminal:\n{screen}"
    );
    assert!(screen.contains("+z  "), "no coverage map");
    assert!(screen.contains("Press Enter to finish early"));
    assert!(ecompass_cli::calfile::read(&cal).is_ok());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The optional roll runs of `calibrate`: with the six positions placed 2.5° off, the runs pin
/// body x and the heading error falls to the noise floor.
#[test]
fn calibrate_with_roll_runs_fixes_placement_errors() {
    let dir = temp_dir("rollruns");
    let run = |runs: &str| {
        let cal = dir.join(format!("cal-{runs}.json"));
        let stdout = run_ok(
            bin()
                .args([
                    "calibrate",
                    "--simulate",
                    "--scenario",
                    "placement",
                    "--roll-runs",
                    runs,
                    "-o",
                ])
                .arg(&cal),
        );
        (after_rms(&stdout), stdout)
    };
    let (without, _) = run("0");
    let (with, stdout) = run("2");
    assert!(stdout.contains("Roll run 2 of 2"), "{stdout}");
    assert!(
        stdout.contains("run alignment: body x from roll runs"),
        "{stdout}"
    );
    assert!(
        with <= 0.3 && with < without,
        "with runs {with}°, without {without}°"
    );
    let samples = std::fs::read_to_string(dir.join("cal-2-samples.csv")).unwrap();
    assert!(
        samples.lines().next().unwrap().contains("run"),
        "the samples CSV keeps the run labels"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
