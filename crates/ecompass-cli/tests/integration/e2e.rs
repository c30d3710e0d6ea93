//! End to end through the binary: `calibrate --simulate` runs the real driver against the
//! register-level chip model; `record` → `fit` → `heading --input` on the recorded file.

use ecompass_core::{Compass, Vector3};
use ecompass_sim::{PositionOptions, Scenario, TestPoseOptions};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The simulator's accelerometer LSB (its counts are 1 mg each) and the LSM303AGR's in its
/// default high-resolution ±2 g mode, 0.98 mg/LSB (datasheet DS12144 Table 3): the chip model
/// re-quantises the simulator's counts to the chip's before the driver reads them. (The
/// magnetometer LSB is 1.5 mG in both.)
const SIM_ACCEL_G_PER_LSB: f64 = 1e-3;
/// LSM303AGR LA_So, high-resolution mode, ±2 g: 0.98 mg/LSB.
const AGR_ACCEL_G_PER_LSB: f64 = 0.98e-3;

/// Heading error of the calibration in `cal` on the simulated device it was made for, scored
/// here against the simulator's truth (not by the CLI's own report): fresh static test poses of
/// the same `scenario` (same device, new poses and noise), their body-axis counts converted to
/// what the chip reports, the RMS and max of the error of the per-pose mean heading (degrees; a
/// pose with no valid heading counts 180°).
/// Seeds of the simulated sessions scored against the truth.
const SEEDS: [u64; 3] = [1, 2, 3];
/// Worst clean-session heading error on the truth, degrees RMS: measured 0.158°, 0.146°,
/// 0.133° (seeds 1-3), limit ~1.9× the worst seed.
const CLEAN_LIMIT_DEG: f64 = 0.3;
/// Worst harsh-session heading error on the truth, degrees RMS: measured 0.254°, 0.229°,
/// 0.228° (seeds 1-3), limit ~2× the worst seed.
const HARSH_LIMIT_DEG: f64 = 0.5;
/// RMS of the single-sample heading error of `record` → `fit` → `heading` over the still
/// six-position rows: measured 0.823° (hand tremor and noise of one sample), limit ~2×.
const RECORD_RMS_LIMIT_DEG: f64 = 1.6;

fn truth_score(cal: &Path, scenario: &Scenario) -> (f64, f64) {
    let file = ecompass_cli::calfile::read(cal).unwrap();
    let compass = Compass::new(file.calibration());
    let poses = scenario.simulator().test_poses(&TestPoseOptions::default());
    assert!(poses.len() >= 20);
    let errors: Vec<f64> = poses
        .iter()
        .map(|pose| {
            let headings: Vec<f64> = pose
                .samples
                .iter()
                .filter_map(|s| {
                    let a = Vector3::from(s.accel.map(|c| {
                        (f64::from(c) * SIM_ACCEL_G_PER_LSB / AGR_ACCEL_G_PER_LSB).round()
                    }));
                    let m = Vector3::from(s.mag.map(f64::from));
                    compass.attitude(&a, &m).ok().map(|att| att.heading_deg())
                })
                .collect();
            if headings.is_empty() {
                180.0
            } else {
                ecompass_sim::angle_diff_deg(
                    ecompass_sim::circular_mean_deg(&headings),
                    pose.truth.heading_deg,
                )
            }
        })
        .collect();
    (
        ecompass_sim::rms(&errors),
        errors.iter().fold(0.0f64, |m, e| m.max(e.abs())),
    )
}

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
    let dialogue = run_ok(bin().args(["calibrate", "--simulate", "-o"]).arg(&cal));
    // The capture feeds the calibrator as it goes and shows its progress: after each position
    // (gravity faces still missing), and at the end of the rotation.
    assert!(
        dialogue.contains("calibrator: collecting") && dialogue.contains("missing: "),
        "{dialogue}"
    );
    assert!(dialogue.contains("calibrator: ready"), "{dialogue}");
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
fn harsh_simulation_is_accepted_and_accurate() {
    let dir = temp_dir("harsh");
    let mut accepted = 0;
    let mut worst = 0.0f64;
    for seed in SEEDS {
        let cal = dir.join(format!("calibration-{seed}.json"));
        let out = bin()
            .args(["calibrate", "--simulate", "--scenario", "harsh", "--seed"])
            .arg(seed.to_string())
            .arg("-o")
            .arg(&cal)
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        if !out.status.success() {
            eprintln!(
                "harsh seed {seed} refused:\n{stdout}\n{}",
                String::from_utf8_lossy(&out.stderr)
            );
            assert!(!cal.exists(), "refused, but a calibration was written");
            continue;
        }
        accepted += 1;
        let (rms, max) = truth_score(&cal, &Scenario::harsh(seed));
        eprintln!(
            "harsh seed {seed}: {rms:.3}° RMS (max {max:.3}°) on fresh test poses; the CLI \
             reported {:.3}°",
            after_rms(&stdout)
        );
        worst = worst.max(rms);
    }
    // The README's harsh row says "none refused": every session is accepted, and accurate.
    assert_eq!(accepted, SEEDS.len(), "harsh sessions refused");
    assert!(worst <= HARSH_LIMIT_DEG, "harsh: {worst}° RMS");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `calibrate --simulate` on the clean scenario over [`SEEDS`]: every session accepted, and the
/// calibration accurate on the simulator's truth.
#[test]
fn clean_simulations_are_accepted_and_accurate() {
    let dir = temp_dir("clean-seeds");
    let mut worst = 0.0f64;
    for seed in SEEDS {
        let cal = dir.join(format!("calibration-{seed}.json"));
        let stdout = run_ok(
            bin()
                .args(["calibrate", "--simulate", "--seed"])
                .arg(seed.to_string())
                .arg("-o")
                .arg(&cal),
        );
        let (rms, max) = truth_score(&cal, &Scenario::clean(seed));
        eprintln!(
            "clean seed {seed}: {rms:.3}° RMS (max {max:.3}°) on fresh test poses; the CLI \
             reported {:.3}°",
            after_rms(&stdout)
        );
        worst = worst.max(rms);
    }
    assert!(worst <= CLEAN_LIMIT_DEG, "clean: {worst}° RMS");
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
    // Against the simulator's truth. The recording starts with the simulator's six-position
    // samples (drawn first, when the simulated source opens: 200 per position, 2 s
    // transitions); they are found in the file by their counts, and each heading the CLI gives
    // for a still one is compared with its true pose.
    let scenario = Scenario::clean(1);
    let positions = scenario.simulator().six_positions(&PositionOptions {
        samples_per_position: 200,
        transition_s: 2.0,
        ..scenario.positions.clone()
    });
    let chip = |c: i16| (f64::from(c) * SIM_ACCEL_G_PER_LSB / AGR_ACCEL_G_PER_LSB).round();
    let recorded = ecompass_cli::samples::read_samples(&rec, &Default::default()).unwrap();
    let matches = |offset: usize| {
        positions.iter().take(300).enumerate().all(|(k, s)| {
            recorded.rows.get(offset + k).is_some_and(|r| {
                (0..3).all(|i| (r.accel[i] - chip(s.accel[i])).abs() <= 1.0)
                    && r.mag
                        .is_some_and(|m| (0..3).all(|i| m[i] == f64::from(s.mag[i])))
            })
        })
    };
    let offset = (0..20)
        .find(|&o| matches(o))
        .expect("the six-position samples of the simulator start the recording");
    let mut errors = Vec::new();
    for (k, s) in positions.iter().enumerate() {
        if s.position.is_none() || !s.still {
            continue;
        }
        let fields: Vec<&str> = rows[offset + k].split(',').collect();
        if fields[3] == "ok" {
            let heading: f64 = fields[2].parse().unwrap();
            errors.push(ecompass_sim::angle_diff_deg(heading, s.pose.heading_deg));
        }
    }
    let (rms, max) = (
        ecompass_sim::rms(&errors),
        errors.iter().fold(0.0f64, |m, e| m.max(e.abs())),
    );
    eprintln!(
        "record → fit → heading: {} still six-position rows (offset {offset}) within {max:.2}° of \
         the true heading, {rms:.3}° RMS",
        errors.len()
    );
    // Positions 1, 2, 5, 6 have a heading (3 and 4 point the nose up or down).
    assert!(errors.len() >= 600, "{} rows scored", errors.len());
    assert!(rms <= RECORD_RMS_LIMIT_DEG, "{rms}° RMS");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn export_of_a_simulated_calibration() {
    let dir = temp_dir("export");
    let cal = dir.join("calibration.json");
    let dialogue = run_ok(bin().args(["calibrate", "--simulate", "-o"]).arg(&cal));
    // The capture feeds the calibrator as it goes and shows its progress: after each position
    // (gravity faces still missing), and at the end of the rotation.
    assert!(
        dialogue.contains("calibrator: collecting") && dialogue.contains("missing: "),
        "{dialogue}"
    );
    assert!(dialogue.contains("calibrator: ready"), "{dialogue}");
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
        (truth_score(&cal, &Scenario::placement(1)).0, stdout)
    };
    let (without, _) = run("0");
    let (with, stdout) = run("2");
    eprintln!("placement seed 1 on fresh test poses: with 2 roll runs {with:.3}° RMS, without {without:.3}°");
    assert!(stdout.contains("Roll run 2 of 2"), "{stdout}");
    assert!(
        stdout.contains("run alignment: body x from roll runs"),
        "{stdout}"
    );
    // Measured with runs 0.155°, without 0.518° (seed 1, scored on the truth); limit ~1.9×.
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
