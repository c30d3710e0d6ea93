//! The on-device calibration data of the QEMU firmware (`firmware/qemu-m4f`, feature `fit`): a
//! short six-position + rotation session as raw counts, and the host's calibration of it.
//!
//! The test fails when a checked-in file differs from what this generator writes; refresh with
//! `UPDATE_GOLDEN=1 cargo test -p ecompass-tests --test firmware_fit_data` (the debug build, as CI
//! runs it: the f32 values, which the firmware matches bit for bit, are the same in every build,
//! but the f64 Calibrator's, compared within bounds, differ from a release build's in the eighth
//! digit: its fits amplify a last-bit difference of the f64 arithmetic between the builds).
//!
//! - `src/generated/fit_stream.rs`: the session of the simulated device of the heading test
//!   (`ecompass-sim`, scenario `clean`, seed [`SEED`]), shortened to fit a small flash budget:
//!   25 Hz, 25 samples per Table 1 position with 1 s transitions, a 20 s rotation dance; raw
//!   counts in body axes with the position label (0 = none).
//! - `src/generated/fit_expected.rs`: the host's calibration of that stream by the streaming
//!   `fit::session::Calibrator<_, CAPACITY>` (the samples pushed one at a time, then `finish`:
//!   what the firmware runs) and by the batch `fit::session::calibrate` (which the firmware also
//!   checks), each in `f32` (the firmware must match it bit for bit) and in `f64` (the firmware
//!   must stay within the bounds generated beside it), plus the host's heading error of them
//!   against the simulator's true test poses.

use ecompass_core::fit::session::{calibrate, AccelInput, Calibrator, Report, SessionOptions};
use ecompass_core::fit::{Position, Sample};
use ecompass_core::{Calibration, Compass, Real, Vector3};
use ecompass_sim::{angle_diff_deg, circular_mean_deg, rms, Scenario, ScenarioData};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The device of the heading test.
const SEED: u64 = 6;
/// Sample rate of the shortened session.
const RATE_HZ: f64 = 25.0;
/// Blocks the firmware's `Calibrator<f32, CAPACITY>` keeps (written into the expected file, which
/// the firmware takes it from). 128: its state is 9 800 B in f32 (256: 14 920 B, 64: 7 240 B but
/// a 3x larger heading error); see docs/PERFORMANCE.md.
const CAPACITY: usize = 128;

/// Largest accepted relative difference of every calibration parameter between the firmware's
/// f32 fit and the host's f64 fit (matrix entries relative to the largest entry of their
/// matrix, offsets relative to the largest offset, field and dip relative to themselves). The
/// generator asserts the host's own f32 fit is within a tenth of it.
const PARAM_BOUND: f64 = 1e-4;
/// Largest accepted heading difference (radians) between a compass with the f32 calibration and
/// one with the f64 calibration: on the firmware over the readings of the heading test that both
/// accept, here over the simulator's test poses. Asserted the same way.
const HEADING_BOUND_RAD: f64 = 1e-4;

/// Limit of the embedded fit's accelerometer matrix error (relative, see [`parameter_errors`]):
/// measured 8.69e-4 (printed by `the_session_calibrates_well`), limit ~2×.
const ACCEL_MATRIX_LIMIT: f64 = 1.7e-3;
/// Accelerometer offset error, g: measured 3.44e-4, limit ~2×.
const ACCEL_OFFSET_LIMIT_G: f64 = 7e-4;
/// Magnetometer matrix error up to scale (relative): measured 1.14e-3, limit ~2×.
const MAG_MATRIX_LIMIT: f64 = 2.3e-3;
/// Hard-iron error relative to the true offset: measured 9.69e-4, limit ~2×.
const HARD_IRON_LIMIT: f64 = 2e-3;
/// Rotation left between the fitted and true magnetometer matrices, degrees: measured 0.056°
/// (of the simulated 2° misalignment), limit ~2×.
const ROTATION_LIMIT_DEG: f64 = 0.11;

fn firmware_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../firmware/qemu-m4f")
}

fn scenario() -> Scenario {
    let mut s = Scenario::clean(SEED);
    s.positions.rate_hz = RATE_HZ;
    s.positions.samples_per_position = 25;
    s.positions.transition_s = 1.0;
    s.dance.rate_hz = RATE_HZ;
    s.dance.duration_s = 20.0;
    s
}

fn to_sample<T: Real>(s: &ecompass_sim::Sample) -> (Sample<T>, Option<Position>) {
    let v = |c: [i16; 3]| Vector3::new(T::from(c[0]), T::from(c[1]), T::from(c[2]));
    (
        Sample {
            accel: v(s.accel),
            mag: v(s.mag),
        },
        s.position.and_then(Position::from_number),
    )
}

fn session<T: Real>(data: &ScenarioData) -> Vec<(Sample<T>, Option<Position>)> {
    data.positions
        .iter()
        .chain(data.dance.iter())
        .map(to_sample)
        .collect()
}

fn fit<T: Real>(data: &ScenarioData) -> Report<T> {
    let samples = session::<T>(data);
    calibrate(
        AccelInput::Fit(samples.as_slice()),
        samples.as_slice(),
        &SessionOptions::for_rate(RATE_HZ),
    )
    .unwrap_or_else(|_| panic!("the session does not calibrate"))
}

/// What the firmware's streaming calibrator counted: blocks kept, still segments, spikes,
/// blocks replaced.
type Counts = [usize; 4];

/// The session through the streaming calibrator, one sample at a time, as the firmware does.
fn stream_fit<T: Real>(data: &ScenarioData) -> (Report<T>, Counts) {
    let mut calibrator = Calibrator::<T, CAPACITY>::new(SessionOptions::for_rate(RATE_HZ));
    for s in session::<T>(data) {
        calibrator.push_recorded(&s);
    }
    let report = calibrator
        .finish()
        .unwrap_or_else(|_| panic!("the session does not calibrate in the Calibrator"));
    let progress = calibrator.progress();
    let counts = [
        progress.kept,
        progress.still_segments,
        calibrator.spikes(),
        calibrator.replaced(),
    ];
    (report, counts)
}

/// RMS of the per-pose mean heading error (degrees) over the simulator's true test poses.
fn heading_error(data: &ScenarioData, calibration: Calibration<f64>) -> f64 {
    let compass = Compass::new(calibration);
    let errors: Vec<f64> = data
        .test_poses
        .iter()
        .map(|pose| {
            let headings: Vec<f64> = pose
                .samples
                .iter()
                .filter_map(|s| {
                    let (x, _) = to_sample::<f64>(s);
                    compass
                        .attitude(&x.accel, &x.mag)
                        .ok()
                        .map(|a| a.heading_deg())
                })
                .collect();
            angle_diff_deg(circular_mean_deg(&headings), pose.truth.heading_deg)
        })
        .collect();
    rms(&errors)
}

fn widen(c: &Calibration<f32>) -> Calibration<f64> {
    let m = |m: [[f32; 3]; 3]| m.map(|r| r.map(f64::from));
    let v = |v: [f32; 3]| v.map(f64::from);
    let cal = Calibration::new(
        ecompass_core::AccelCalibration::new(m(c.accel.matrix), v(c.accel.offset)),
        ecompass_core::MagCalibration::new(m(c.mag.matrix), v(c.mag.offset)),
    );
    match c.reference {
        Some(r) => cal.with_reference(r.field.into(), r.dip.into()),
        None => cal,
    }
}

/// Largest relative parameter difference, in the sense of [`PARAM_BOUND`].
fn param_diff(a: &Calibration<f64>, b: &Calibration<f64>) -> f64 {
    let rel = |x: &[f64], y: &[f64]| {
        let scale = x.iter().fold(0f64, |m, v| m.max(v.abs()));
        x.iter()
            .zip(y)
            .fold(0f64, |m, (p, q)| m.max((p - q).abs() / scale))
    };
    let flat = |m: &[[f64; 3]; 3]| m.iter().flatten().copied().collect::<Vec<_>>();
    let (ra, rb) = (a.reference.unwrap(), b.reference.unwrap());
    [
        rel(&flat(&a.accel.matrix), &flat(&b.accel.matrix)),
        rel(&a.accel.offset, &b.accel.offset),
        rel(&flat(&a.mag.matrix), &flat(&b.mag.matrix)),
        rel(&a.mag.offset, &b.mag.offset),
        ((ra.field - rb.field) / ra.field).abs(),
        ((ra.dip - rb.dip) / ra.dip).abs(),
    ]
    .into_iter()
    .fold(0f64, f64::max)
}

/// Largest heading difference (radians) of two calibrations over the heading test's readings
/// that both accept, and how many there were.
fn heading_diff(data: &ScenarioData, a: Calibration<f64>, b: Calibration<f64>) -> (f64, usize) {
    let (ca, cb) = (Compass::new(a), Compass::new(b));
    let mut worst = 0f64;
    let mut n = 0;
    for pose in &data.test_poses {
        for s in &pose.samples {
            let (x, _) = to_sample::<f64>(s);
            if let (Ok(p), Ok(q)) = (ca.attitude(&x.accel, &x.mag), cb.attitude(&x.accel, &x.mag)) {
                let d = (p.heading - q.heading).rem_euclid(std::f64::consts::TAU);
                worst = worst.max(d.min(std::f64::consts::TAU - d));
                n += 1;
            }
        }
    }
    (worst, n)
}

fn result_literal<T: Real + std::fmt::Debug>(r: &Report<T>, ty: &str) -> String {
    let c = &r.calibration;
    let reference = c.reference.unwrap();
    let q = &r.quality;
    format!(
        "FitResult::<{ty}> {{\n    accel_matrix: {:?},\n    accel_offset: {:?},\n    \
         mag_matrix: {:?},\n    mag_offset: {:?},\n    field: {:?},\n    dip: {:?},\n    \
         field_rms: {:?},\n    dip_spread: {:?},\n    coverage: {:?},\n    \
         heading_uncertainty: {:?},\n    mag_used: {},\n    mag_rejected: {},\n    \
         accepted: {},\n}}",
        c.accel.matrix,
        c.accel.offset,
        c.mag.matrix,
        c.mag.offset,
        reference.field,
        reference.dip,
        q.field_rms,
        q.dip_spread,
        q.coverage,
        q.heading_uncertainty,
        q.mag_used,
        q.mag_rejected,
        r.verdict.accepted(),
    )
}

fn stream_file(data: &ScenarioData) -> String {
    let mut rows = String::new();
    let samples: Vec<_> = data.positions.iter().chain(data.dance.iter()).collect();
    for s in &samples {
        writeln!(
            rows,
            "    RawSample {{ accel: {:?}, mag: {:?}, position: {} }},",
            s.accel,
            s.mag,
            s.position.unwrap_or(0)
        )
        .unwrap();
    }
    format!(
        "// Generated by `UPDATE_GOLDEN=1 cargo test -p ecompass-tests --test firmware_fit_data`\n\
         // (tests/tests/firmware_fit_data.rs); do not edit. A six-position + rotation session of\n\
         // the simulated device (ecompass-sim, scenario clean, seed {SEED}) at {RATE_HZ} Hz: {} \
         samples\n// ({} six positions with transitions, {} rotation dance), raw counts in body axes, \
         position 1-6\n// (seed Table 1) or 0.\nuse crate::fit::RawSample;\n\n\
         /// Sample rate of the session, Hz.\npub const FIT_RATE_HZ: f64 = {RATE_HZ:?};\n\n\
         /// The session, in recording order.\npub static FIT_STREAM: [RawSample; {}] = [\n{rows}];\n",
        samples.len(),
        data.positions.len(),
        data.dance.len(),
        samples.len(),
    )
}

/// f32 against f64 on the host: the largest relative parameter difference, the largest heading
/// difference (radians), and the RMS heading errors against the true poses (f32, f64).
fn compare(data: &ScenarioData, r32: &Report<f32>, r64: &Report<f64>) -> [f64; 4] {
    let (c32, c64) = (widen(&r32.calibration), r64.calibration);
    let params = param_diff(&c64, &c32);
    let (heading, n) = heading_diff(data, c64, c32);
    assert!(n > 1000, "only {n} readings compared");
    [
        params,
        heading,
        heading_error(data, c32),
        heading_error(data, c64),
    ]
}

fn expected_file(data: &ScenarioData) -> (String, [f64; 2], [f64; 2]) {
    let (s32, counts) = stream_fit::<f32>(data);
    let (s64, counts64) = stream_fit::<f64>(data);
    let b32 = fit::<f32>(data);
    let b64 = fit::<f64>(data);
    assert!(
        s32.verdict.accepted(),
        "the Calibrator's f32 fit is refused"
    );
    let [sp, sh, se32, se64] = compare(data, &s32, &s64);
    let [bp, bh, be32, be64] = compare(data, &b32, &b64);
    let text = format!(
        "// Generated by `UPDATE_GOLDEN=1 cargo test -p ecompass-tests --test firmware_fit_data`\n\
         // (tests/tests/firmware_fit_data.rs); do not edit. The host's calibrations of `FIT_STREAM`\n\
         // with `SessionOptions::for_rate(FIT_RATE_HZ)`: the streaming `Calibrator<_, CAPACITY>` (every\n\
         // sample pushed in order with its position, then `finish`) and the batch `calibrate`.\n\
         // On the host, f32 vs f64 (largest relative parameter difference, largest heading\n\
         // difference over the test-pose readings; RMS heading error against the simulator's true\n\
         // poses, f32 and f64): Calibrator {sp:.2e}, {sh:.2e} rad; {se32:.3} deg, {se64:.3} deg;\n\
         // calibrate {bp:.2e}, {bh:.2e} rad; {be32:.3} deg, {be64:.3} deg. Counts in f64: {counts64:?}.\n\
         use crate::fit::FitResult;\n\n\
         /// Blocks the firmware's `Calibrator<f32, CAPACITY>` keeps.\n\
         pub const CAPACITY: usize = {CAPACITY};\n\n\
         /// Largest accepted relative parameter difference between the firmware's fit and the host's f64 one.\n\
         pub const PARAM_BOUND: f64 = {PARAM_BOUND:?};\n\n\
         /// Largest accepted heading difference (radians) between a compass with the firmware's\n\
         /// calibration and one with the host's f64 one, over the heading test's readings both accept.\n\
         pub const HEADING_BOUND_RAD: f64 = {HEADING_BOUND_RAD:?};\n\n\
         /// The host's f32 `Calibrator` after the stream: blocks kept, still segments, spikes,\n\
         /// blocks replaced.\n\
         pub const STREAM_COUNTS: [usize; 4] = {counts:?};\n\n\
         /// The host's `Calibrator<f32, CAPACITY>`: the firmware must reproduce it bit for bit.\n\
         pub const STREAM_F32: FitResult<f32> = {};\n\n\
         /// The host's `Calibrator<f64, CAPACITY>`.\n\
         pub const STREAM_F64: FitResult<f64> = {};\n\n\
         /// The host's batch `calibrate` in f32: the firmware must reproduce it bit for bit.\n\
         pub const BATCH_F32: FitResult<f32> = {};\n\n\
         /// The host's batch `calibrate` in f64.\n\
         pub const BATCH_F64: FitResult<f64> = {};\n",
        result_literal(&s32, "f32"),
        result_literal(&s64, "f64"),
        result_literal(&b32, "f32"),
        result_literal(&b64, "f64"),
    );
    (text, [sp, sh], [bp, bh])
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
            "{} is stale: run `UPDATE_GOLDEN=1 cargo test -p ecompass-tests --test firmware_fit_data`",
            path.display()
        ))
    }
}

#[test]
fn firmware_fit_files_are_current() {
    let data = scenario().generate();
    let stream = stream_file(&data);
    let (expected, streaming, batch) = expected_file(&data);
    for (name, [params, heading]) in [("Calibrator", streaming), ("calibrate", batch)] {
        assert!(
            params < PARAM_BOUND / 10.0,
            "{name}: f32 vs f64 parameters {params:e}"
        );
        assert!(
            heading < HEADING_BOUND_RAD / 10.0,
            "{name}: f32 vs f64 heading {heading:e}"
        );
    }
    let dir = firmware_dir();
    let errors: Vec<String> = [
        (dir.join("src/generated/fit_stream.rs"), stream),
        (dir.join("src/generated/fit_expected.rs"), expected),
    ]
    .iter()
    .filter_map(|(path, text)| check(path, text).err())
    .collect();
    assert!(errors.is_empty(), "{}", errors.join("\n"));
}

/// How far a fitted calibration is from the simulator's true one: accelerometer matrix
/// (relative, Frobenius), accelerometer offset (g), magnetometer matrix up to its scale
/// (relative), hard iron (relative to the true offset) and the rotation left between the two
/// magnetometer matrices (degrees).
fn parameter_errors(ours: &Calibration<f64>, data: &ScenarioData) -> [f64; 5] {
    let t = &data.truth;
    let m = |m: &[[f64; 3]; 3]| ecompass_core::Matrix3::from_fn(|i, j| m[i][j]);
    let v = |v: &[f64; 3]| Vector3::from(*v);
    let (pa, ta) = (m(&ours.accel.matrix), m(&t.accel_matrix));
    let (pm, tm) = (m(&ours.mag.matrix), m(&t.mag_matrix));
    let scale = (tm.determinant() / pm.determinant()).cbrt();
    let r = pm * scale * tm.try_inverse().unwrap();
    let svd = r.svd(true, true);
    let q = svd.u.unwrap() * svd.v_t.unwrap();
    let angle = ((q.trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos();
    [
        (pa - ta).norm() / ta.norm(),
        (v(&ours.accel.offset) - v(&t.accel_offset)).norm(),
        (pm * scale - tm).norm() / tm.norm(),
        (v(&ours.mag.offset) - v(&t.mag_offset)).norm() / v(&t.mag_offset).norm(),
        angle.to_degrees(),
    ]
}

/// The session is a usable one: accepted, close to the true calibration's heading accuracy, and
/// the embedded fit (the f32 one the firmware must reproduce) is near the simulator's true
/// parameters, not only near a good heading.
#[test]
fn the_session_calibrates_well() {
    let data = scenario().generate();
    let report = fit::<f32>(&data);
    assert!(report.verdict.accepted());
    let ours = widen(&report.calibration);
    let error = heading_error(&data, ours);
    let [accel_matrix, accel_offset, mag_matrix, hard_iron, rotation] =
        parameter_errors(&ours, &data);
    println!(
        "fit_expected (f32): heading {error:.3}° RMS; against the true parameters: accelerometer \
         matrix {accel_matrix:.2e} (relative), offset {accel_offset:.2e} g, magnetometer matrix \
         {mag_matrix:.2e} (relative, up to scale), hard iron {hard_iron:.2e} (relative), \
         rotation {rotation:.3}°"
    );
    // Measured 0.166°; limit ~1.8×.
    assert!(error < 0.3, "{error}°");
    assert!(accel_matrix < ACCEL_MATRIX_LIMIT, "{accel_matrix}");
    assert!(accel_offset < ACCEL_OFFSET_LIMIT_G, "{accel_offset} g");
    assert!(mag_matrix < MAG_MATRIX_LIMIT, "{mag_matrix}");
    assert!(hard_iron < HARD_IRON_LIMIT, "{hard_iron}");
    assert!(rotation < ROTATION_LIMIT_DEG, "{rotation}°");
}
