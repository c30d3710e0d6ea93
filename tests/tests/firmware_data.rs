//! The data embedded in the QEMU firmware (`firmware/qemu-m4f`): a calibration exported by the
//! real exporter and a block of raw readings with the host's roll, pitch and heading for each.
//!
//! The test fails when a checked-in file differs from what this generator writes; refresh with
//! `UPDATE_GOLDEN=1 cargo test -p ecompass-tests --test firmware_data`.
//!
//! - `data/calibration.json`: the exact calibration of a simulated LSM303AGR-like device
//!   (`ecompass-sim`, scenario `clean`, seed [`SEED`]) with the chip-to-body axis maps of a board
//!   whose chip z points up and y left.
//! - `src/generated/calibration.rs`: `ecompass-cli export -c data/calibration.json --format rust`
//!   (the same function the command calls; `scripts/firmware.sh` also diffs it against the
//!   command's output).
//! - `src/generated/heading_cases.rs`: raw readings in *chip* axes (test poses, rotation dance,
//!   six positions, and constructed disturbances that trigger every reachable validity reason),
//!   each with the host's `Compass<f32>` result (to be matched bit for bit) and `Compass<f64>`
//!   result (to be matched within [`F64_BOUND_RAD`]).

use ecompass_cli::args::FloatType;
use ecompass_cli::calfile::{self, AxesRecord, CalibrationFile};
use ecompass_cli::export::to_rust;
use ecompass_core::{
    AccelCalibration, Attitude, AxisMap, Calibration, Compass, Invalid, MagCalibration, Real,
    Vector3,
};
use ecompass_sim::{Scenario, TruePose};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Scenario seed of the simulated device and its recordings.
const SEED: u64 = 6;
/// Magnetometer chip-to-body map of the simulated board (chip z up, chip y left).
const MAG_AXES: &str = "+x-y-z";
/// Accelerometer map: the gravity-positive (negated) form of the same mounting.
const ACCEL_AXES: &str = "-x+y+z";

/// Largest accepted |f32 − f64| of every compared number (radians for angles) on the firmware:
/// the f32 round-trip bound of the core's tests (`TOL_F32` in crates/ecompass-core/tests/integration/
/// attitude.rs). Generated into `heading_cases.rs`; the generator asserts the observed maximum
/// stays below a quarter of it. (Against the host's f32 the firmware must be bit-exact.)
const F64_BOUND_RAD: f64 = 1e-5;

/// Largest roll/pitch error of one still sample through the true calibration against the
/// simulator's true pose (degrees): sensor noise and hand tremor of one sample only. Measured
/// 0.431°; limit ~2×.
const TILT_LIMIT_DEG: f64 = 0.9;
/// RMS heading error of those samples (degrees): measured 0.958°; limit ~2×.
const HEADING_RMS_LIMIT_DEG: f64 = 1.9;
/// Largest heading error of one of them (degrees): measured 2.92° (one test-pose sample);
/// limit ~1.7×. A wrong axis map or sign gives tens of degrees.
const HEADING_LIMIT_DEG: f64 = 5.0;

#[allow(dead_code)]
mod checked_in {
    // The calibration the firmware embeds, as checked in.
    include!("../../firmware/qemu-m4f/src/generated/calibration.rs");
}

fn firmware_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../firmware/qemu-m4f")
}

/// The calibration file of the simulated device.
fn calibration_file() -> CalibrationFile {
    let truth = Scenario::clean(SEED).generate().truth;
    let mut file = CalibrationFile::new(
        AccelCalibration::new(truth.accel_matrix, truth.accel_offset),
        MagCalibration::new(truth.mag_matrix, truth.mag_offset),
    );
    file.field = Some(truth.field);
    file.field_unit = Some("mG".into());
    file.dip_deg = Some(truth.dip_deg);
    file.axes = Some(AxesRecord {
        accel: ACCEL_AXES.into(),
        mag: MAG_AXES.into(),
    });
    file.sensor = Some(format!(
        "ecompass-sim LSM303AGR-like, scenario clean, seed {SEED}"
    ));
    file.created = None;
    file.quality = None;
    file
}

fn calibration_json(file: &CalibrationFile) -> String {
    serde_json::to_string_pretty(file).unwrap() + "\n"
}

/// The calibration as `ecompass-cli` reads the JSON (serde_json's float parsing may differ from
/// the simulator's value in the last bit; everything downstream uses what the CLI sees).
fn read_back(json: &str) -> CalibrationFile {
    calfile::parse(json).unwrap()
}

/// The f32 calibration exactly as the exported literals read back.
fn calibration_f32(file: &CalibrationFile) -> Calibration<f32> {
    let m = |m: [[f64; 3]; 3]| m.map(|r| r.map(|x| x as f32));
    let v = |v: [f64; 3]| v.map(|x| x as f32);
    let cal = Calibration::new(
        AccelCalibration::new(m(file.accel.matrix), v(file.accel.offset)),
        MagCalibration::new(m(file.mag.matrix), v(file.mag.offset)),
    );
    cal.with_reference(
        file.field.unwrap() as f32,
        file.dip_deg.unwrap().to_radians() as f32,
    )
}

fn compass<T: Real>(cal: Calibration<T>) -> Compass<T> {
    Compass::new(cal).with_axes(
        AxisMap::parse_mirrored(ACCEL_AXES).unwrap(),
        AxisMap::parse(MAG_AXES).unwrap(),
    )
}

/// The firmware's status codes, in this order (0 = ok).
const CODES: [&str; 7] = [
    "ok",
    "non_finite",
    "acceleration",
    "near_vertical",
    "no_horizontal_field",
    "field_strength",
    "dip",
];

/// A result as (code, three numbers): ok → roll, pitch, heading; magnetic reasons → roll,
/// pitch and the reason's number (ratio, dip or 0); acceleration → |A|; near vertical → pitch.
/// The firmware encodes its results the same way.
fn encode<T: Real>(result: &Result<Attitude<T>, Invalid<T>>) -> (u8, [T; 3]) {
    let zero = T::zero();
    let (name, values) = match *result {
        Ok(a) => ("ok", [a.roll, a.pitch, a.heading]),
        Err(Invalid::NonFinite) => ("non_finite", [zero; 3]),
        Err(Invalid::Acceleration { magnitude }) => ("acceleration", [magnitude, zero, zero]),
        Err(Invalid::NearVertical { pitch }) => ("near_vertical", [zero, pitch, zero]),
        Err(Invalid::NoHorizontalField { roll, pitch }) => {
            ("no_horizontal_field", [roll, pitch, zero])
        }
        Err(Invalid::FieldStrength { ratio, roll, pitch }) => {
            ("field_strength", [roll, pitch, ratio])
        }
        Err(Invalid::Dip { dip, roll, pitch }) => ("dip", [roll, pitch, dip]),
    };
    let code = CODES.iter().position(|c| *c == name).unwrap() as u8;
    (code, values)
}

/// Difference of two angles wrapped to (−π, π] (roll and heading wrap; the rest do not reach π).
fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::TAU);
    if d > std::f64::consts::PI {
        d - std::f64::consts::TAU
    } else {
        d
    }
}

/// A raw reading in body axes, where it comes from, and the simulator's true attitude when
/// the device was still (test poses and six positions).
type Reading = ([i16; 3], [i16; 3], &'static str, Option<TruePose>);

/// Raw readings in body axes, with a short label of where each comes from.
fn body_readings(file: &CalibrationFile) -> Vec<Reading> {
    let data = Scenario::clean(SEED).generate();
    let mut out = Vec::new();
    for pose in &data.test_poses {
        for k in [0, 25] {
            let s = &pose.samples[k];
            out.push((s.accel, s.mag, "test pose", Some(pose.truth)));
        }
    }
    let step = data.dance.len() / 120;
    for s in data.dance.iter().step_by(step).take(120) {
        out.push((s.accel, s.mag, "dance", None));
    }
    for p in 1..=6u8 {
        let s = data
            .positions
            .iter()
            .find(|s| s.position == Some(p))
            .unwrap();
        out.push((s.accel, s.mag, "six positions", Some(s.pose)));
    }
    // Constructed disturbances, from calibrated vectors back to raw counts.
    let cal = file.calibration();
    let pa = cal.accel.matrix().try_inverse().unwrap();
    let pm = cal.mag.matrix().try_inverse().unwrap();
    let raw_a = |a: Vector3<f64>| to_i16(pa * (a - cal.accel.offset()));
    let raw_m = |m: Vector3<f64>| to_i16(pm * m + cal.mag.offset());
    let base = &data.test_poses[3].samples[0];
    let a0 = cal.accel.apply(&to_f64(base.accel));
    let m0 = cal.mag.apply(&to_f64(base.mag));
    out.push((raw_a(a0 * 0.2), base.mag, "free fall", None));
    out.push((raw_a(a0 * 1.6), base.mag, "high g", None));
    out.push((base.accel, raw_m(m0 * 1.35), "magnet: field strength", None));
    out.push((base.accel, raw_m(m0 * 0.7), "magnet: field strength", None));
    // Same |M|, dip moved by 10°: rotate M about the horizontal axis A × M.
    let axis = a0.cross(&m0).normalize();
    let rot = nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_unchecked(axis), 0.17);
    out.push((base.accel, raw_m(rot * m0), "magnet: dip", None));
    out.push((
        base.accel,
        raw_m(a0.normalize() * m0.norm()),
        "magnet: no horizontal field",
        None,
    ));
    out
}

fn to_f64(v: [i16; 3]) -> Vector3<f64> {
    Vector3::new(v[0] as f64, v[1] as f64, v[2] as f64)
}

fn to_i16(v: Vector3<f64>) -> [i16; 3] {
    [v.x, v.y, v.z].map(|x| x.round().clamp(-32767.0, 32767.0) as i16)
}

/// `heading_cases.rs` and the largest |f32 − f64| seen (radians).
fn heading_cases(file: &CalibrationFile) -> (String, f64) {
    let c32 = compass(calibration_f32(file));
    let c64 = compass(file.calibration());
    let to_chip_a = AxisMap::parse_mirrored(ACCEL_AXES).unwrap().inverse();
    let to_chip_m = AxisMap::parse(MAG_AXES).unwrap().inverse();
    let mut rows = String::new();
    let mut counts = [0usize; CODES.len()];
    let mut max_diff = 0f64;
    let readings = body_readings(file);
    for (body_a, body_m, label, _) in &readings {
        let (a, m) = (to_chip_a.apply_array(body_a), to_chip_m.apply_array(body_m));
        let (code32, v32) = encode(&c32.attitude_from_counts(a, m));
        let (code64, v64) = encode(&c64.attitude_from_counts(a, m));
        assert_eq!(
            code32, code64,
            "{label} {a:?} {m:?}: f32 and f64 disagree on validity; pick another sample"
        );
        for (x, y) in v32.iter().zip(&v64) {
            max_diff = max_diff.max(angle_diff(*x as f64, *y).abs());
        }
        counts[code32 as usize] += 1;
        writeln!(
            rows,
            "    HeadingCase {{ accel: {a:?}, mag: {m:?}, code: {code32}, \
             host_f32: [{:?}, {:?}, {:?}], host_f64: [{:?}, {:?}, {:?}] }}, // {label}, {}",
            v32[0], v32[1], v32[2], v64[0], v64[1], v64[2], CODES[code32 as usize]
        )
        .unwrap();
    }
    // Every reason the raw path can reach (i16 counts are never NaN) appears at least once.
    for (code, n) in counts.iter().enumerate() {
        assert!(
            *n > 0 || CODES[code] == "non_finite",
            "no case for {}",
            CODES[code]
        );
    }
    let summary: Vec<String> = CODES
        .iter()
        .zip(counts)
        .filter(|(_, n)| *n > 0)
        .map(|(c, n)| format!("{n} {c}"))
        .collect();
    let text = format!(
        "// Generated by `UPDATE_GOLDEN=1 cargo test -p ecompass-tests --test firmware_data`\n\
         // (tests/tests/firmware_data.rs); do not edit. Readings are raw counts in chip axes\n\
         // (ecompass-sim, scenario clean, seed {SEED}); expected values are the host's\n\
         // `Compass::attitude_from_counts` with the calibration of `calibration.rs` and axis maps\n\
         // accelerometer {ACCEL_AXES}, magnetometer {MAG_AXES}. Cases: {}.\n\
         // Largest |f32 - f64| over all cases: {max_diff:.3e} rad.\n\
         use crate::HeadingCase;\n\n\
         /// Largest accepted |f32 - f64| (radians) of every compared number.\n\
         pub const F64_BOUND_RAD: f64 = {F64_BOUND_RAD:?};\n\n\
         /// The raw readings and the host's results.\n\
         pub static HEADING_CASES: [HeadingCase; {}] = [\n{rows}];\n",
        summary.join(", "),
        readings.len(),
    );
    (text, max_diff)
}

fn check(path: &Path, generated: &str) -> Result<(), String> {
    if std::env::var_os("UPDATE_GOLDEN").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, generated).unwrap();
    }
    let checked_in = std::fs::read_to_string(path).unwrap_or_default();
    if checked_in == generated {
        Ok(())
    } else {
        Err(format!(
            "{} is stale: run `UPDATE_GOLDEN=1 cargo test -p ecompass-tests --test firmware_data`",
            path.display()
        ))
    }
}

#[test]
fn firmware_generated_files_are_current() {
    let dir = firmware_dir();
    let json = calibration_json(&calibration_file());
    let file = read_back(&json);
    let rust = to_rust(&file, FloatType::F32);
    let (cases, max_diff) = heading_cases(&file);
    assert!(
        max_diff < F64_BOUND_RAD / 4.0,
        "f32 vs f64 differ by {max_diff:e} rad"
    );
    let errors: Vec<String> = [
        (dir.join("data/calibration.json"), json),
        (dir.join("src/generated/calibration.rs"), rust),
        (dir.join("src/generated/heading_cases.rs"), cases),
    ]
    .iter()
    .filter_map(|(path, text)| check(path, text).err())
    .collect();
    assert!(errors.is_empty(), "{}", errors.join("\n"));
}

/// The golden cases are right, not only consistent: every still reading (test poses, six
/// positions) that the host accepts has the simulator's true roll, pitch and heading, to the
/// sensor noise of one sample (the calibration is the simulator's true one), and the test poses
/// are all accepted.
#[test]
fn still_cases_match_the_simulators_truth() {
    let file = read_back(&calibration_json(&calibration_file()));
    let c64 = compass(file.calibration());
    let to_chip_a = AxisMap::parse_mirrored(ACCEL_AXES).unwrap().inverse();
    let to_chip_m = AxisMap::parse(MAG_AXES).unwrap().inverse();
    let (mut worst_tilt, mut worst_heading) = (0f64, 0f64);
    let (mut checked, mut poses, mut sum_sq) = (0, 0, 0.0);
    for (body_a, body_m, label, truth) in body_readings(&file) {
        let Some(truth) = truth else { continue };
        let (a, m) = (
            to_chip_a.apply_array(&body_a),
            to_chip_m.apply_array(&body_m),
        );
        let result = c64.attitude_from_counts(a, m);
        if label == "test pose" {
            poses += 1;
            assert!(result.is_ok(), "test pose {truth:?}: {result:?}");
        }
        // Six positions with the nose up or down are near vertical: no heading, rightly.
        let Ok(att) = result else { continue };
        let d =
            |ours: f64, true_deg: f64| angle_diff(ours, true_deg.to_radians()).abs().to_degrees();
        worst_tilt = worst_tilt
            .max(d(att.roll, truth.roll_deg))
            .max(d(att.pitch, truth.pitch_deg));
        let e = d(att.heading, truth.heading_deg);
        worst_heading = worst_heading.max(e);
        sum_sq += e * e;
        checked += 1;
    }
    let rms = (sum_sq / f64::from(checked)).sqrt();
    println!(
        "{checked} still cases ({poses} test-pose samples): worst roll/pitch error {worst_tilt:.3}°, \
         heading error {rms:.3}° RMS (worst {worst_heading:.3}°) against the simulator's truth"
    );
    assert!(rms < HEADING_RMS_LIMIT_DEG, "heading {rms}° RMS");
    assert!(
        poses >= 20 && checked >= poses + 4,
        "{checked} checked, {poses} poses"
    );
    assert!(worst_tilt < TILT_LIMIT_DEG, "roll/pitch {worst_tilt}°");
    assert!(
        worst_heading < HEADING_LIMIT_DEG,
        "heading {worst_heading}°"
    );
}

/// The firmware's constant is the host's f32 calibration, literal for literal.
#[test]
fn embedded_calibration_is_the_host_f32_calibration() {
    let file = read_back(&calibration_json(&calibration_file()));
    assert_eq!(checked_in::CALIBRATION, calibration_f32(&file));
    assert_eq!(checked_in::ACCEL_AXES, ACCEL_AXES);
    assert_eq!(checked_in::MAG_AXES, MAG_AXES);
}
