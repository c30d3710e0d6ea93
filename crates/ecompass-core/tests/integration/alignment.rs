//! Run alignment (issue 8): body axes from roll runs and level turns, on simulated survey-style
//! shots with a known accelerometer misalignment to the device axes, and the refusals.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

use ecompass_core::fit::alignment::{
    fit_runs, AlignError, AlignOptions, Determined, ResidualMisalignment, Run, RunKind, RunRefusal,
    RunSample,
};
use ecompass_core::fit::session::{calibrate_shots, Report, Shot, ShotOptions as ShotFitOptions};
use ecompass_core::{Calibration, Compass, Matrix3, Real, Vector3};
use ecompass_sim::{
    angle_diff_deg, circular_mean_deg, rms, Rng, SensorParams, ShotOptions, Simulator, TestPose,
    TestPoseOptions, Tremor, TruePose,
};
use nalgebra::{Rotation3, Unit};

const ROLL_A: Run = Run {
    id: 1,
    kind: RunKind::Roll,
};
const ROLL_B: Run = Run {
    id: 2,
    kind: RunKind::Roll,
};
const LEVEL: Run = Run {
    id: 3,
    kind: RunKind::Level,
};

/// `x` as f64.
fn f<T: Real>(x: T) -> f64 {
    nalgebra::try_convert(x).unwrap()
}

/// Radians `x` in degrees, as f64.
fn deg<T: Real>(x: T) -> f64 {
    f(x).to_degrees()
}

fn rows(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ]
}

fn from_rows(m: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| m[i][j])
}

/// A rotation by `deg` degrees about `axis` (active), as a matrix.
fn rotation(axis: [f64; 3], deg: f64) -> Matrix3<f64> {
    Rotation3::from_axis_angle(&Unit::new_normalize(Vector3::from(axis)), deg.to_radians())
        .into_inner()
}

fn nearest_rotation(m: &Matrix3<f64>) -> Matrix3<f64> {
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
    let d = (u * vt).determinant().signum();
    u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * vt
}

/// The rotation angle of a (nearly) orthogonal matrix, accurate near 0 (from the antisymmetric
/// part, so an f32 matrix's rounding does not show as 0.01°).
fn angle_deg(r: &Matrix3<f64>) -> f64 {
    let w = Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    );
    (w.norm() / 2.0).atan2((r.trace() - 1.0) / 2.0).to_degrees()
}

fn vector_angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b)).to_degrees()
}

/// A device like the LSM303AGR preset whose accelerometer (and with it the magnetometer) sits
/// `deg` degrees off the device axes about `axis`.
fn device(seed: u64, axis: [f64; 3], deg: f64) -> SensorParams {
    let mut params = SensorParams::lsm303agr_like(&mut Rng::new(seed));
    params.accel.misalignment = rows(&rotation(axis, deg));
    params
}

/// Hand-held shots: 2 s at 50 Hz with a steady hand's tremor (0.1° RMS jitter, 2 mg of hand
/// acceleration), as a survey instrument averages its readings for a shot.
fn shot_options() -> ShotOptions {
    ShotOptions {
        samples: 100,
        rate_hz: 50.0,
        tremor: Some(Tremor::hand()),
    }
}

fn to_shot<T: Real>(pose: &TestPose, run: Option<Run>) -> Shot<T> {
    let n = pose.samples.len() as f64;
    let mean = |f: fn(&ecompass_sim::Sample) -> [i16; 3]| {
        pose.samples.iter().fold(Vector3::zeros(), |acc, s| {
            acc + Vector3::from(f(s).map(f64::from))
        }) / n
    };
    let accel = mean(|s| s.accel);
    let mag = mean(|s| s.mag);
    let var = pose.samples.iter().fold(Vector3::zeros(), |acc, s| {
        let d = Vector3::from(s.accel.map(f64::from)) - accel;
        acc + d.component_mul(&d)
    }) / n;
    Shot {
        accel: accel.map(nalgebra::convert),
        accel_std: var.map(|v| nalgebra::convert(v.sqrt())),
        mag: mag.map(nalgebra::convert),
        count: pose.samples.len(),
        run,
    }
}

/// Eight free orientations spread over the sphere (no six positions).
fn free_poses() -> Vec<TruePose> {
    [
        (0.0, 60.0, 10.0),
        (150.0, -50.0, 100.0),
        (-100.0, 15.0, 200.0),
        (80.0, -20.0, 300.0),
        (180.0, 5.0, 45.0),
        (-30.0, -70.0, 250.0),
        (120.0, 40.0, 160.0),
        (-150.0, 30.0, 330.0),
    ]
    .iter()
    .map(|&(r, p, h)| TruePose::new(r, p, h))
    .collect()
}

/// Eight more, different from [`free_poses`].
fn more_free_poses() -> Vec<TruePose> {
    [
        (60.0, 0.0, 70.0),
        (-60.0, -40.0, 140.0),
        (170.0, 50.0, 280.0),
        (-120.0, -15.0, 20.0),
        (30.0, -55.0, 210.0),
        (100.0, 70.0, 120.0),
        (-170.0, -30.0, 350.0),
        (-45.0, 35.0, 260.0),
    ]
    .iter()
    .map(|&(r, p, h)| TruePose::new(r, p, h))
    .collect()
}

/// A turn about body z on a table tilted by `tilt_deg` (about the body's y axis at the start),
/// `shots` headings spread over a whole turn: the attitude is `Rz(ψ)·C_table`.
fn tilted_turn(shots: usize, tilt_deg: f64, start_heading: f64) -> Vec<TruePose> {
    let table = from_rows(&ecompass_sim::dcm(0.0, tilt_deg.to_radians(), 0.0));
    (0..shots)
        .map(|k| {
            let psi = (start_heading + k as f64 * 360.0 / shots as f64).to_radians();
            // Frame rotation about body z by ψ (seed eq. 12) = active rotation by −ψ.
            let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), -psi).into_inner();
            TruePose::from_dcm(&rows(&(turn * table)))
        })
        .collect()
}

/// The simulated session: shots with their runs, test poses, and the true calibration.
struct Session<T> {
    shots: Vec<Shot<T>>,
    test_poses: Vec<TestPose>,
    truth: Calibration<f64>,
}

#[derive(Clone, Copy)]
struct Plan {
    roll_runs: bool,
    level_turn: Option<f64>,
    free: bool,
    more_free: bool,
}

fn session<T: Real>(seed: u64, params: SensorParams, plan: Plan) -> Session<T> {
    let mut sim = Simulator::new(params, seed);
    let opts = shot_options();
    let mut shots = Vec::new();
    if plan.roll_runs {
        for pose in sim.roll_run(8, 25.0, 40.0, &opts) {
            shots.push(to_shot(&pose, Some(ROLL_A)));
        }
        for pose in sim.roll_run(8, -35.0, 230.0, &opts) {
            shots.push(to_shot(&pose, Some(ROLL_B)));
        }
    }
    if let Some(tilt) = plan.level_turn {
        for pose in sim.static_poses(&tilted_turn(8, tilt, 20.0), &opts) {
            shots.push(to_shot(&pose, Some(LEVEL)));
        }
    }
    if plan.free {
        for pose in sim.static_poses(&free_poses(), &opts) {
            shots.push(to_shot(&pose, None));
        }
    }
    if plan.more_free {
        for pose in sim.static_poses(&more_free_poses(), &opts) {
            shots.push(to_shot(&pose, None));
        }
    }
    let test_poses = sim.test_poses(&TestPoseOptions::default());
    let t = sim.truth();
    let truth = Calibration::new(
        ecompass_core::AccelCalibration::new(t.accel_matrix, t.accel_offset),
        ecompass_core::MagCalibration::new(t.mag_matrix, t.mag_offset),
    );
    Session {
        shots,
        test_poses,
        truth,
    }
}

fn to_f64<T: Real>(cal: &Calibration<T>) -> Calibration<f64> {
    let m = |m: [[T; 3]; 3]| m.map(|r| r.map(|x| nalgebra::try_convert(x).unwrap()));
    let v = |v: [T; 3]| v.map(|x| nalgebra::try_convert(x).unwrap());
    Calibration::new(
        ecompass_core::AccelCalibration::new(m(cal.accel.matrix), v(cal.accel.offset)),
        ecompass_core::MagCalibration::new(m(cal.mag.matrix), v(cal.mag.offset)),
    )
}

/// RMS of the per-pose circular-mean heading error over the test poses, degrees.
fn test_pose_rms(poses: &[TestPose], cal: &Calibration<f64>) -> f64 {
    let compass = Compass::new(*cal);
    let errors: Vec<f64> = poses
        .iter()
        .map(|pose| {
            let headings: Vec<f64> = pose
                .samples
                .iter()
                .filter_map(|s| {
                    let a = Vector3::from(s.accel.map(f64::from));
                    let m = Vector3::from(s.mag.map(f64::from));
                    compass.attitude(&a, &m).ok().map(|att| att.heading_deg())
                })
                .collect();
            angle_diff_deg(circular_mean_deg(&headings), pose.truth.heading_deg)
        })
        .collect();
    rms(&errors)
}

/// Sample standard deviation (n − 1) of the heading of the shots of `run`, degrees, computed
/// here with the compass (independently of the alignment module's own report).
fn run_heading_spread<T: Real>(shots: &[Shot<T>], run: Run, cal: &Calibration<f64>) -> f64 {
    let compass = Compass::new(*cal);
    let headings: Vec<f64> = shots
        .iter()
        .filter(|s| s.run == Some(run))
        .map(|s| {
            let a = s.accel.map(|x| nalgebra::try_convert(x).unwrap());
            let m = s.mag.map(|x| nalgebra::try_convert(x).unwrap());
            compass.attitude(&a, &m).unwrap().heading_deg()
        })
        .collect();
    let mean = circular_mean_deg(&headings);
    let d: Vec<f64> = headings.iter().map(|h| angle_diff_deg(*h, mean)).collect();
    let n = d.len() as f64;
    (d.iter().map(|x| x * x).sum::<f64>() / (n - 1.0)).sqrt()
}

/// The rotations between the true body frame and ours, per sensor:
/// `G = nearest_rotation(P_true · P_ours⁻¹)`, so that `A_true ≈ G·A_ours`.
fn frame_errors(truth: &Calibration<f64>, ours: &Calibration<f64>) -> (Matrix3<f64>, Matrix3<f64>) {
    let ga = nearest_rotation(&(truth.accel.matrix() * ours.accel.matrix().try_inverse().unwrap()));
    let gm = nearest_rotation(&(truth.mag.matrix() * ours.mag.matrix().try_inverse().unwrap()));
    (ga, gm)
}

fn calibrate<T: Real + std::fmt::Display + std::fmt::LowerExp>(s: &Session<T>) -> Report<T> {
    let result = calibrate_shots(s.shots.as_slice(), &ShotFitOptions::default())
        .unwrap_or_else(|e| panic!("{e}"));
    eprintln!("{result}");
    result
}

/// The run alignment of a shot calibration that must have one.
fn aligned<T: Real>(result: &Report<T>) -> &ecompass_core::fit::alignment::RunAlignment<T> {
    match &result.runs {
        Some(Ok(alignment)) => alignment,
        other => panic!("no run alignment: {other:?}"),
    }
}

/// The simulation target: accelerometer 2° off the device axes, no six positions,
/// 24 static shots of which two roll runs of 8.
fn survey_target<T: Real + std::fmt::Display + std::fmt::LowerExp>(label: &str) {
    let mut rms_all = Vec::new();
    for seed in [1u64, 2, 3, 4] {
        let axis = [0.0, 0.6, 0.8];
        let s = session::<T>(
            seed,
            device(seed, axis, 2.0),
            Plan {
                roll_runs: true,
                level_turn: None,
                free: true,
                more_free: false,
            },
        );
        assert_eq!(s.shots.len(), 24);
        let result = calibrate(&s);
        let alignment = aligned(&result);
        assert_eq!(alignment.determined, Determined::BodyX);
        assert_eq!(alignment.runs.used(), 2);
        let ours = to_f64(&result.calibration);
        let unaligned = to_f64(&result.unaligned);
        for run in [ROLL_A, ROLL_B] {
            let before = run_heading_spread(&s.shots, run, &unaligned);
            let after = run_heading_spread(&s.shots, run, &ours);
            let floor = run_heading_spread(&s.shots, run, &s.truth);
            let report = alignment.runs.get(run.id).unwrap();
            let reported = deg(report.after.heading);
            eprintln!(
                "{label} seed {seed} run {}: heading spread {before:.3}° → {after:.3}° (reported {reported:.3}°, truth {floor:.3}°)",
                run.id
            );
            assert!(after <= 0.3, "{label} seed {seed}: spread {after}°");
            assert!(
                before > 3.0 * after,
                "{label} seed {seed}: {before}° → {after}°"
            );
            assert!((reported - after).abs() < 0.01 + 0.05 * after);
        }
        let test_rms = test_pose_rms(&s.test_poses, &ours);
        let test_before = test_pose_rms(&s.test_poses, &unaligned);
        let floor = test_pose_rms(&s.test_poses, &s.truth);
        let (ga, gm) = frame_errors(&s.truth, &ours);
        let x_error = vector_angle_deg(&(ga * Vector3::x()), &Vector3::x());
        let sensors = angle_deg(&(gm * ga.transpose()));
        let (ga0, _) = frame_errors(&s.truth, &unaligned);
        eprintln!(
            "{label} seed {seed}: test-pose heading RMS {test_before:.3}° → {test_rms:.3}° (truth {floor:.3}°); \
             body x off by {:.3}° → {x_error:.3}°; magnetometer vs accelerometer {sensors:.3}°; R {:.3}°",
            vector_angle_deg(&(ga0 * Vector3::x()), &Vector3::x()),
            alignment.angle_deg()
        );
        assert!(test_rms <= 0.4, "{label} seed {seed}: {test_rms}°");
        assert!(
            x_error <= 0.2,
            "{label} seed {seed}: body x off by {x_error}°"
        );
        assert!(
            sensors <= 0.2,
            "{label} seed {seed}: sensors {sensors}° apart"
        );
        rms_all.push(test_rms);
    }
    eprintln!("{label}: test-pose RMS per seed {rms_all:?}");
}

#[test]
fn survey_shots_two_roll_runs_f64() {
    survey_target::<f64>("f64");
}

#[test]
fn survey_shots_two_roll_runs_f32() {
    survey_target::<f32>("f32");
}

/// Roll runs and a level turn on a table tilted by 3°: the whole rotation is recovered.
fn full_rotation<T: Real + std::fmt::Display + std::fmt::LowerExp>(label: &str) {
    for seed in [5u64, 6, 7] {
        let s = session::<T>(
            seed,
            device(seed, [0.3, -0.5, 0.8], 2.0),
            Plan {
                roll_runs: true,
                level_turn: Some(3.0),
                free: true,
                more_free: false,
            },
        );
        let result = calibrate(&s);
        let alignment = aligned(&result);
        assert_eq!(alignment.determined, Determined::Full);
        assert_eq!(alignment.runs.used(), 3);
        let level = alignment.runs.get(LEVEL.id).unwrap();
        let tilt = deg(level.table_tilt.unwrap());
        assert!((tilt - 3.0).abs() < 0.3, "{label}: table tilt {tilt}°");
        let ours = to_f64(&result.calibration);
        let (ga, gm) = frame_errors(&s.truth, &ours);
        let (ga0, _) = frame_errors(&s.truth, &to_f64(&result.unaligned));
        let test_rms = test_pose_rms(&s.test_poses, &ours);
        eprintln!(
            "{label} seed {seed}: accelerometer frame off by {:.3}° → {:.3}°, magnetometer vs \
             accelerometer {:.3}°, test-pose RMS {test_rms:.3}°, surface tilt {tilt:.2}°",
            angle_deg(&ga0),
            angle_deg(&ga),
            angle_deg(&(gm * ga.transpose()))
        );
        assert!(angle_deg(&ga0) > 1.5);
        assert!(
            angle_deg(&ga) <= 0.2,
            "{label}: rotation off by {}°",
            angle_deg(&ga)
        );
        assert!(angle_deg(&(gm * ga.transpose())) <= 0.2);
        assert!(test_rms <= 0.4);
    }
}

#[test]
fn roll_runs_and_tilted_level_turn_recover_the_whole_rotation_f64() {
    full_rotation::<f64>("f64");
}

#[test]
fn roll_runs_and_tilted_level_turn_recover_the_whole_rotation_f32() {
    full_rotation::<f32>("f32");
}

/// A level turn alone pins body z (roll and pitch zero) but not the heading reference.
fn level_only<T: Real + std::fmt::Display + std::fmt::LowerExp>(label: &str) {
    for seed in [8u64, 9] {
        let s = session::<T>(
            seed,
            device(seed, [1.0, 0.4, 0.0], 2.0),
            Plan {
                roll_runs: false,
                level_turn: Some(0.0),
                free: true,
                more_free: true,
            },
        );
        let result = calibrate(&s);
        let alignment = aligned(&result);
        assert_eq!(alignment.determined, Determined::BodyZ);
        // What a level device reads: the raw reading of gravity along true body z, calibrated.
        let truth_p = s.truth.accel.matrix();
        let raw_level = truth_p.try_inverse().unwrap() * (Vector3::z() - s.truth.accel.offset());
        let level_reading = |cal: &Calibration<f64>| cal.accel.apply(&raw_level);
        let z_before = vector_angle_deg(&level_reading(&to_f64(&result.unaligned)), &Vector3::z());
        let z_after = vector_angle_deg(&level_reading(&to_f64(&result.calibration)), &Vector3::z());
        let level = alignment.runs.get(LEVEL.id).unwrap();
        eprintln!(
            "{label} seed {seed}: body z off by {z_before:.3}° → {z_after:.3}°; roll spread {:.3}° → {:.3}°",
            deg(level.before.roll),
            deg(level.after.roll)
        );
        assert!(z_before > 1.5);
        assert!(z_after <= 0.2, "{label}: body z off by {z_after}°");
    }
}

#[test]
fn level_turn_aligns_body_z_f64() {
    level_only::<f64>("f64");
}

#[test]
fn level_turn_aligns_body_z_f32() {
    level_only::<f32>("f32");
}

// ---------------------------------------------------------------------------------------------
// Exact synthetic data (no noise): fit_runs on calibrated vectors.
// ---------------------------------------------------------------------------------------------

/// Calibrated vectors in a sensor frame `sensor` (body → sensor rotation) with the magnetometer
/// further rotated by `mag_off`, at attitude C (earth → body).
fn synth(
    c: &Matrix3<f64>,
    sensor: &Matrix3<f64>,
    mag_off: &Matrix3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let dip = 66f64.to_radians();
    let a = sensor * c * Vector3::z();
    let m = mag_off * sensor * c * Vector3::new(dip.cos(), 0.0, dip.sin()) * 0.48;
    (a, m)
}

fn attitude(roll: f64, pitch: f64, heading: f64) -> Matrix3<f64> {
    from_rows(&ecompass_sim::dcm(
        roll.to_radians(),
        pitch.to_radians(),
        heading.to_radians(),
    ))
}

/// A roll run about body axis `axis` (x unless testing a wrong grip), `rolls` in degrees.
fn roll_about(axis: Vector3<f64>, rolls: &[f64], pitch: f64, heading: f64) -> Vec<Matrix3<f64>> {
    let c0 = attitude(0.0, pitch, heading);
    rolls
        .iter()
        .map(|&g| {
            Rotation3::from_axis_angle(&Unit::new_normalize(axis), -g.to_radians()).into_inner()
                * c0
        })
        .collect()
}

fn whole_turn(n: usize) -> Vec<f64> {
    (0..n).map(|k| k as f64 * 360.0 / n as f64).collect()
}

fn samples<T: Real>(
    runs: &[(Option<Run>, Vec<Matrix3<f64>>)],
    sensor: &Matrix3<f64>,
    mag_off: &Matrix3<f64>,
) -> Vec<RunSample<T>> {
    runs.iter()
        .flat_map(|(run, cs)| {
            cs.iter().map(move |c| {
                let (a, m) = synth(c, sensor, mag_off);
                RunSample::new(a.map(nalgebra::convert), m.map(nalgebra::convert), *run)
            })
        })
        .collect()
}

fn free_attitudes() -> Vec<Matrix3<f64>> {
    free_poses()
        .iter()
        .map(|p| attitude(p.roll_deg, p.pitch_deg, p.heading_deg))
        .collect()
}

/// A known misalignment of the magnetometer against the accelerometer (1.5°), on top of the
/// sensor frame's 2° to the device: `fit_runs` recovers both.
fn known_misalignment<T: Real + std::fmt::Display>(tolerance_deg: f64) {
    let sensor = rotation([0.2, 0.9, -0.4], 2.0);
    let mag_off = rotation([0.7, -0.3, 0.6], 1.5);
    let runs = vec![
        (
            Some(ROLL_A),
            roll_about(Vector3::x(), &whole_turn(8), 25.0, 40.0),
        ),
        (
            Some(ROLL_B),
            roll_about(Vector3::x(), &whole_turn(8), -35.0, 230.0),
        ),
        (None, free_attitudes()),
    ];
    let data = samples::<T>(&runs, &sensor, &mag_off);
    let fit = fit_runs(data.as_slice(), &AlignOptions::default()).unwrap();
    eprintln!("{fit}");
    let r: Matrix3<f64> = fit.rotation.map(|x| nalgebra::try_convert(x).unwrap());
    let q: Matrix3<f64> = fit.mag_rotation.map(|x| nalgebra::try_convert(x).unwrap());
    // Body x recovered; the accelerometer and magnetometer frames agree again.
    let x = r * sensor * Vector3::x();
    let x_error = vector_angle_deg(&x, &Vector3::x());
    let mag_error = angle_deg(&(q * mag_off));
    eprintln!("body x {x_error:.5}°, magnetometer {mag_error:.5}°");
    assert!(x_error <= tolerance_deg);
    assert!(mag_error <= tolerance_deg);
    assert!(matches!(
        fit.misalignment,
        ResidualMisalignment::Estimated { .. }
    ));
    assert!(
        (fit.misalignment_deg() - nalgebra::convert::<f64, T>(1.5)).abs()
            < nalgebra::convert(tolerance_deg)
    );
    for report in fit.runs.iter() {
        let after: f64 = nalgebra::try_convert(report.after.heading).unwrap();
        assert!(after.to_degrees() < tolerance_deg);
        let own: f64 = nalgebra::try_convert(report.own_angle).unwrap();
        assert!(
            own.to_degrees() > 1.0,
            "each run alone sees the sensor's tilt"
        );
    }
    let dip: f64 = nalgebra::try_convert(fit.dip.unwrap()).unwrap();
    assert!((dip.to_degrees() - 66.0).abs() < tolerance_deg);
}

#[test]
fn known_misalignment_is_recovered_f64() {
    known_misalignment::<f64>(1e-6);
}

#[test]
fn known_misalignment_is_recovered_f32() {
    known_misalignment::<f32>(0.01);
}

#[test]
fn without_the_misalignment_step_the_magnetometer_is_left_alone() {
    let sensor = rotation([0.2, 0.9, -0.4], 2.0);
    let runs = vec![
        (
            Some(ROLL_A),
            roll_about(Vector3::x(), &whole_turn(8), 25.0, 40.0),
        ),
        (
            Some(ROLL_B),
            roll_about(Vector3::x(), &whole_turn(6), -35.0, 230.0),
        ),
    ];
    let data = samples::<f64>(&runs, &sensor, &Matrix3::identity());
    let options = AlignOptions {
        misalignment: false,
        ..AlignOptions::default()
    };
    let fit = fit_runs(data.as_slice(), &options).unwrap();
    assert_eq!(fit.misalignment, ResidualMisalignment::Disabled);
    assert_eq!(fit.mag_rotation, Matrix3::identity());
    assert!(vector_angle_deg(&(fit.rotation * sensor * Vector3::x()), &Vector3::x()) < 1e-6);
    // Roll runs leave the rotation about x free: the minimal rotation is taken.
    assert!(
        (fit.angle_deg() - vector_angle_deg(&(sensor * Vector3::x()), &Vector3::x())).abs() < 1e-6
    );
}

// ---------------------------------------------------------------------------------------------
// Refusals
// ---------------------------------------------------------------------------------------------

fn refusal_of<T: Real>(
    fit: &ecompass_core::fit::alignment::RunAlignment<T>,
    id: u8,
) -> RunRefusal<T> {
    fit.runs.get(id).unwrap().refusal.unwrap()
}

fn refusals<T: Real + std::fmt::Display>() {
    let sensor = rotation([0.0, 1.0, 0.0], 2.0);
    let id = Matrix3::identity();
    let little = Run {
        id: 10,
        kind: RunKind::Roll,
    };
    let short = Run {
        id: 11,
        kind: RunKind::Roll,
    };
    let inconsistent = Run {
        id: 12,
        kind: RunKind::Roll,
    };
    let wrong_grip = Run {
        id: 13,
        kind: RunKind::Roll,
    };
    let mut moved = roll_about(Vector3::x(), &whole_turn(8)[..4], 10.0, 100.0);
    moved.extend(roll_about(Vector3::x(), &whole_turn(8)[4..], 10.0, 108.0));
    let runs = vec![
        (
            Some(ROLL_A),
            roll_about(Vector3::x(), &whole_turn(8), 25.0, 40.0),
        ),
        (
            Some(ROLL_B),
            roll_about(Vector3::x(), &whole_turn(8), -35.0, 230.0),
        ),
        // Rolled over ±10° only (a 20° sweep).
        (
            Some(little),
            roll_about(Vector3::x(), &[-10.0, -5.0, 0.0, 5.0, 10.0], 0.0, 10.0),
        ),
        (
            Some(short),
            roll_about(Vector3::x(), &[0.0, 120.0, 240.0], 5.0, 300.0),
        ),
        // The aim moved by 8° half way through.
        (Some(inconsistent), moved),
        // Held in a wrong grip: rolled about an axis 10° from body x.
        (
            Some(wrong_grip),
            roll_about(
                Vector3::new(1.0, 10f64.to_radians().tan(), 0.0),
                &whole_turn(8),
                0.0,
                150.0,
            ),
        ),
        (None, free_attitudes()),
    ];
    let data = samples::<T>(&runs, &sensor, &id);
    let fit = fit_runs(data.as_slice(), &AlignOptions::default()).unwrap();
    eprintln!("{fit}");
    assert!(matches!(
        refusal_of(&fit, 10),
        RunRefusal::TooLittleRotation { .. }
    ));
    assert!(matches!(
        refusal_of(&fit, 11),
        RunRefusal::TooFewShots {
            shots: 3,
            needed: 4
        }
    ));
    assert!(matches!(
        refusal_of(&fit, 12),
        RunRefusal::Inconsistent { .. }
    ));
    assert!(matches!(refusal_of(&fit, 13), RunRefusal::Disagrees { .. }));
    assert_eq!(fit.runs.used(), 2);
    let text = format!("{fit}");
    assert!(text.contains("not rotated enough about one axis"), "{text}");
    assert!(text.contains("too short: 3 shots"), "{text}");
    assert!(text.contains("inconsistent"), "{text}");
    assert!(text.contains("disagrees with the other runs"), "{text}");
    // The refused runs did not spoil the fit.
    let r: Matrix3<f64> = fit.rotation.map(|x| nalgebra::try_convert(x).unwrap());
    let tolerance = if core::mem::size_of::<T>() == 4 {
        0.01
    } else {
        1e-6
    };
    assert!(vector_angle_deg(&(r * sensor * Vector3::x()), &Vector3::x()) < tolerance);
    // The roll spread is reported: 5 shots over ±10° give about 7° RMS.
    let spread = deg(fit.runs.get(10).unwrap().roll_spread);
    assert!((spread - 7.07).abs() < 0.1, "{spread}");
}

#[test]
fn bad_runs_are_refused_with_the_reason_f64() {
    refusals::<f64>();
}

#[test]
fn bad_runs_are_refused_with_the_reason_f32() {
    refusals::<f32>();
}

#[test]
fn when_every_run_is_refused_the_error_says_why() {
    let sensor = rotation([0.0, 1.0, 0.0], 2.0);
    let runs = vec![(
        Some(ROLL_A),
        roll_about(Vector3::x(), &[0.0, 4.0, 8.0, 12.0, 16.0], 10.0, 10.0),
    )];
    let data = samples::<f64>(&runs, &sensor, &Matrix3::identity());
    let err = fit_runs(data.as_slice(), &AlignOptions::default()).unwrap_err();
    let AlignError::NoUsableRun(reports) = &err else {
        panic!("{err}");
    };
    assert!(matches!(
        reports.get(1).unwrap().refusal,
        Some(RunRefusal::TooLittleRotation { .. })
    ));
    let text = format!("{err}");
    assert!(
        text.contains("no usable run") && text.contains("not rotated enough"),
        "{text}"
    );

    let none: Vec<RunSample<f64>> =
        samples(&[(None, free_attitudes())], &sensor, &Matrix3::identity());
    assert_eq!(
        fit_runs(none.as_slice(), &AlignOptions::default()).unwrap_err(),
        AlignError::NoRuns
    );
}

#[test]
fn a_level_turn_on_a_tilted_surface_or_mixed_kinds_are_refused() {
    let sensor = Matrix3::identity();
    let tilted: Vec<Matrix3<f64>> = tilted_turn(8, 9.0, 0.0)
        .iter()
        .map(|p| attitude(p.roll_deg, p.pitch_deg, p.heading_deg))
        .collect();
    let mut data = samples::<f64>(
        &[
            (Some(LEVEL), tilted),
            (
                Some(ROLL_A),
                roll_about(Vector3::x(), &whole_turn(8), 25.0, 40.0),
            ),
        ],
        &sensor,
        &Matrix3::identity(),
    );
    // One sample of run 1 labelled as a level turn.
    data[8].run = Some(Run {
        id: ROLL_A.id,
        kind: RunKind::Level,
    });
    let err = fit_runs(data.as_slice(), &AlignOptions::default()).unwrap_err();
    let AlignError::NoUsableRun(reports) = err else {
        panic!("{err}");
    };
    assert!(matches!(
        reports.get(LEVEL.id).unwrap().refusal,
        Some(RunRefusal::NotLevel { .. })
    ));
    assert_eq!(
        reports.get(ROLL_A.id).unwrap().refusal,
        Some(RunRefusal::MixedKinds)
    );
    let tilt = reports
        .get(LEVEL.id)
        .unwrap()
        .table_tilt
        .unwrap()
        .to_degrees();
    assert!((tilt - 9.0).abs() < 1e-6, "{tilt}");
}

#[test]
fn roll_runs_alone_fix_the_misalignment_across_body_x() {
    // Without the dip, roll runs see the magnetometer's rotation across body x only.
    let sensor = rotation([0.2, 0.9, -0.4], 2.0);
    let mag_off = rotation([0.7, -0.3, 0.6], 1.5);
    let runs = vec![
        (
            Some(ROLL_A),
            roll_about(Vector3::x(), &whole_turn(8), 25.0, 40.0),
        ),
        (
            Some(ROLL_B),
            roll_about(Vector3::x(), &whole_turn(8), -35.0, 230.0),
        ),
    ];
    let data = samples::<f64>(&runs, &sensor, &mag_off);
    let options = AlignOptions {
        dip_weight: 0.0,
        ..AlignOptions::default()
    };
    let fit = fit_runs(data.as_slice(), &options).unwrap();
    eprintln!("{fit}");
    let ResidualMisalignment::Estimated { components, .. } = fit.misalignment else {
        panic!("{:?}", fit.misalignment);
    };
    assert_eq!(components, 2);
    // What is left of the magnetometer's rotation is about the sensor's view of body x.
    let left = fit.mag_rotation * mag_off;
    let axis = Vector3::new(
        left[(2, 1)] - left[(1, 2)],
        left[(0, 2)] - left[(2, 0)],
        left[(1, 0)] - left[(0, 1)],
    );
    let u = sensor * Vector3::x();
    let across = (axis - u * u.dot(&axis)).norm() / 2.0;
    assert!(across.to_degrees() < 1e-6, "{}°", across.to_degrees());
    assert!(angle_deg(&left) > 0.1);
    // Heading spreads vanish all the same: a rotation about the roll axis is invisible in a run.
    for report in fit.runs.iter() {
        assert!(deg(report.after.heading) < 1e-6);
    }
}

#[test]
fn more_runs_than_the_capacity_is_an_error() {
    let runs: Vec<_> = (0..17u8)
        .map(|id| {
            (
                Some(Run {
                    id,
                    kind: RunKind::Roll,
                }),
                roll_about(Vector3::x(), &whole_turn(4), 10.0, 20.0 * f64::from(id)),
            )
        })
        .collect();
    let data = samples::<f64>(&runs, &Matrix3::identity(), &Matrix3::identity());
    assert_eq!(
        fit_runs(data.as_slice(), &AlignOptions::default()).unwrap_err(),
        AlignError::TooManyRuns
    );
    // Sixteen are fine, and they agree.
    let fit = fit_runs(&data[..64], &AlignOptions::default()).unwrap();
    assert_eq!(fit.runs.len(), 16);
    assert_eq!(fit.runs.used(), 16);
    assert!(fit.angle_deg() < 1e-6);
    assert!(deg(fit.runs.median_heading_spread().unwrap()) < 1e-6);
}

/// Survey shots with no run (16 free orientations): no body-axis reference, which is a stated
/// limitation, not a refusal. The per-sensor calibration is still checked against the truth:
/// the heading error on the test poses once the one rotation between the sensors' frame and
/// the body (what the runs would have fixed) is removed.
fn shots_without_runs<T: Real + std::fmt::Display + std::fmt::LowerExp>(label: &str) {
    let mut accepted = 0;
    for seed in [1u64, 2, 3, 4] {
        let s = session::<T>(
            seed,
            device(seed, [0.0, 0.6, 0.8], 2.0),
            Plan {
                roll_runs: false,
                level_turn: None,
                free: true,
                more_free: true,
            },
        );
        let result = calibrate(&s);
        assert!(
            result.runs.as_ref().is_some_and(Result::is_err),
            "{label} seed {seed}"
        );
        let limited = result
            .verdict
            .limitations()
            .any(|p| matches!(p, ecompass_core::fit::session::Problem::BodyAxesUnknown));
        assert!(limited, "{label} seed {seed}: limitation stated\n{result}");
        if !result.verdict.accepted() {
            continue;
        }
        accepted += 1;
        // Remove the accelerometer's frame error (the body rotation no shot can show).
        let ours = to_f64(&result.calibration);
        let (ga, _) = frame_errors(&s.truth, &ours);
        let aligned = Calibration::new(
            ecompass_core::AccelCalibration::from_parts(
                &(ga * ours.accel.matrix()),
                &(ga * ours.accel.offset()),
            ),
            ecompass_core::MagCalibration::from_parts(
                &(ga * ours.mag.matrix()),
                &ours.mag.offset(),
            ),
        );
        let e = test_pose_rms(&s.test_poses, &aligned);
        println!(
            "{label} seed {seed}: body frame off by {:.2}°, heading after removing it {e:.3}° RMS",
            angle_deg(&ga)
        );
        // Measured 0.147-0.221° over these seeds (f64 and f32 alike); limit with a 2× margin.
        assert!(e < 0.45, "{label} seed {seed}: {e:.3}°\n{result}");
    }
    // Measured: all four accepted.
    assert_eq!(accepted, 4, "{label}: accepted {accepted} of 4");
}

#[test]
fn shots_without_runs_are_calibrated_in_the_sensor_axes_f64() {
    shots_without_runs::<f64>("f64");
}

#[test]
fn shots_without_runs_are_calibrated_in_the_sensor_axes_f32() {
    shots_without_runs::<f32>("f32");
}

/// A magnet near some of the free shots: the shot path judges the field residual like a
/// session and refuses, naming it; the same shots undisturbed are accepted (above).
#[test]
fn shots_disturbed_by_a_magnet_are_refused_for_the_field() {
    let mut s = session::<f64>(
        1,
        device(1, [0.0, 0.6, 0.8], 2.0),
        Plan {
            roll_runs: false,
            level_turn: None,
            free: true,
            more_free: true,
        },
    );
    // 15 % of the field added to four shots, each in its own direction (raw units ≈ field
    // units here: the device's magnetometer counts).
    let field = s.shots[0].mag.norm();
    for (k, shot) in s.shots.iter_mut().enumerate().skip(2).step_by(4) {
        let dir = Vector3::new(1.0, (k as f64).sin(), (k as f64).cos()).normalize();
        shot.mag += dir * (0.15 * field);
    }
    let result = calibrate(&s);
    assert!(!result.verdict.accepted(), "{result}");
    let named = result.verdict.refusals().any(|p| {
        matches!(
            p,
            ecompass_core::fit::session::Problem::FieldResidual { .. }
                | ecompass_core::fit::session::Problem::Outliers { .. }
        )
    });
    assert!(named, "{result}");
}
