//! Accelerometer calibration against the simulator's independent truth (`Simulator::truth()`,
//! the exact inverse of its physical sensor model), and on a real recording.
#![allow(clippy::unwrap_used, clippy::indexing_slicing, clippy::panic)]

use ecompass_core::fit::accel::{
    AccelCalibrator, AccelError, AccelFit, AccelMethod, AccelOptions, Labelling, SphereUnavailable,
};
use ecompass_core::fit::procrustes::{polar, rotation_angle};
use ecompass_core::fit::still::StillConfig;
use ecompass_core::fit::{Position, Sample};
use ecompass_core::Real;
use ecompass_sim::{gravity_body, Scenario, ShotOptions, TrueCalibration, TruePose};
use nalgebra::{Matrix3, Vector3};

fn v<T: Real>(r: [i16; 3]) -> Vector3<T> {
    Vector3::new(T::from(r[0]), T::from(r[1]), T::from(r[2]))
}

fn f<T: Real>(x: T) -> f64 {
    nalgebra::try_convert(x).unwrap()
}

fn v64<T: Real>(x: &Vector3<T>) -> Vector3<f64> {
    x.map(|e| f(e))
}

fn samples<T: Real>(s: &[ecompass_sim::Sample]) -> Vec<Sample<T>> {
    s.iter()
        .map(|s| Sample {
            accel: v(s.accel),
            mag: v(s.mag),
        })
        .collect()
}

fn truth(t: &TrueCalibration) -> (Matrix3<f64>, Vector3<f64>) {
    (
        Matrix3::from_fn(|i, j| t.accel_matrix[i][j]),
        Vector3::from(t.accel_offset),
    )
}

/// Errors of a fitted (P, P0) against the truth, through `E = P_fit·P_true⁻¹` (identity for a
/// perfect fit): the rotation angle of E's polar factor (degrees), the largest entry of
/// `S − I` of its symmetric factor (scale and skew), the offset error at zero acceleration (g),
/// and the largest angle (degrees) by which E moves any of 400 directions spread over the
/// sphere (what a tilt estimate would see).
struct Errors {
    rotation_deg: f64,
    symmetric: f64,
    offset: f64,
    direction_deg: f64,
}

fn errors<T: Real>(fit: &AccelFit<T>, t: &TrueCalibration) -> Errors {
    let p = fit.calibration.matrix().map(|x| f(x));
    let p0 = v64(&fit.calibration.offset());
    let (pt, p0t) = truth(t);
    let e = p * pt.try_inverse().unwrap();
    let pol = polar(&e).unwrap();
    let direction_deg = (0..400)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / 400.0;
            let a = i as f64 * 2.399_963;
            let r = (1.0 - z * z).sqrt();
            let u = Vector3::new(r * a.cos(), r * a.sin(), z);
            (e * u).angle(&u).to_degrees()
        })
        .fold(0.0, f64::max);
    Errors {
        rotation_deg: rotation_angle(&pol.rotation).to_degrees(),
        symmetric: (pol.symmetric - Matrix3::identity()).amax(),
        // A = E·(A_true − P0t) + P0 at A_true = 0.
        offset: (p0 - e * p0t).norm(),
        direction_deg,
    }
}

fn add_positions<T: Real, const N: usize>(
    cal: &mut AccelCalibrator<T, N>,
    s: &[ecompass_sim::Sample],
    skip: Option<Position>,
) {
    for s in s {
        if let Some(p) = s.position.and_then(Position::from_number) {
            if Some(p) != skip {
                cal.add(p, &v(s.accel)).unwrap();
            }
        }
    }
}

/// Exact placement: eq. 6 recovers P and P0 to the noise level (2.5 mg per sample, 100 samples
/// per position), checked by reconstruction at the positions and on independent test poses.
fn exact_positions<T: Real>() {
    for seed in [1u64, 2, 3] {
        let data = Scenario::clean(seed).generate();
        let mut cal = AccelCalibrator::<T>::new();
        add_positions(&mut cal, &data.positions, None);
        let fit = cal.fit().unwrap();
        // Six directions are too few for the 9-parameter sphere fit: eq. 6, and it says why.
        assert_eq!(fit.method, AccelMethod::SixPosition);
        assert!(
            matches!(
                fit.sphere,
                Err(SphereUnavailable::TooFewPoses {
                    distinct: 6,
                    needed: 9
                })
            ),
            "{:?}",
            fit.sphere
        );
        assert_eq!(fit.position_count, 6);
        let e = errors(&fit, &data.truth);
        assert!(
            e.rotation_deg < 0.05,
            "seed {seed}: rotation {}°",
            e.rotation_deg
        );
        assert!(
            e.symmetric < 1e-3,
            "seed {seed}: scale/skew {}",
            e.symmetric
        );
        assert!(e.offset < 1e-3, "seed {seed}: offset {} g", e.offset);
        for r in fit.positions() {
            let p = r.label.unwrap();
            assert_eq!(r.count, 100);
            // P·R̄ + P0 ≈ g at every position, and agrees with the true model there.
            let mean = v64(&r.mean);
            let want = truth(&data.truth).0 * mean + truth(&data.truth).1;
            let got = v64(&fit.calibration.apply(&r.mean));
            assert!((got - want).norm() < 1.5e-3, "{p}: {got} vs {want}");
            assert!(
                f(r.residual_mg) < 1.5,
                "{p}: residual {} mg",
                f(r.residual_mg)
            );
            assert!(
                (2.0..3.0).contains(&f(r.noise_mg)),
                "{p}: noise {}",
                f(r.noise_mg)
            );
        }
        // Independent data: the test poses' mean readings calibrate like the truth.
        for pose in &data.test_poses {
            let n = pose.samples.len() as f64;
            let mean: Vector3<f64> = pose
                .samples
                .iter()
                .map(|s| v::<f64>(s.accel))
                .sum::<Vector3<f64>>()
                / n;
            let want = truth(&data.truth).0 * mean + truth(&data.truth).1;
            let mean_t = mean.map(|x| nalgebra::convert::<f64, T>(x));
            let got = v64(&fit.calibration.apply(&mean_t));
            assert!((got - want).norm() < 1.5e-3, "{got} vs {want}");
        }
    }
}

#[test]
fn exact_positions_f64() {
    exact_positions::<f64>();
}

#[test]
fn exact_positions_f32() {
    exact_positions::<f32>();
}

/// Positions placed 2.5° off: eq. 6 alone turns the placement errors into scale and skew errors
/// of 1-3 % and offsets of ~10 mg; the sphere fit over the dance's still poses plus Procrustes
/// keeps them at the noise level, so the only error left is the rotation, which no method can
/// recover better than the average placement error (both give the same rotation).
fn placement_error<T: Real>(seeds: &[u64]) {
    let (mut sum_s6, mut sum_o6, mut sum_rot) = (0.0, 0.0, 0.0);
    for &seed in seeds {
        let data = Scenario::placement(seed).generate();
        let mut cal = AccelCalibrator::<T>::new();
        add_positions(&mut cal, &data.positions, None);
        let dance = samples::<T>(&data.dance);
        let report = cal.add_segments(
            dance.as_slice(),
            &StillConfig::for_rate(50.0),
            Labelling::Poses,
        );
        assert!(report.segments >= 8, "{report}");
        let six = cal.fit_six_position().unwrap();
        let fit = cal.fit().unwrap();
        assert_eq!(fit.method, AccelMethod::SphereProcrustes, "seed {seed}");
        let sphere = fit.sphere.unwrap();
        assert!(sphere.distinct >= 9 && sphere.poses >= 14, "{sphere:?}");
        let e6 = errors(&six, &data.truth);
        let es = errors(&fit, &data.truth);
        println!(
            "seed {seed}: eq. 6: rotation {:.2}°, S {:.2e}, offset {:.1} mg, directions ≤ {:.2}°; \
             sphere+Procrustes: rotation {:.2}°, S {:.2e}, offset {:.2} mg, directions ≤ {:.2}°",
            e6.rotation_deg,
            e6.symmetric,
            e6.offset * 1e3,
            e6.direction_deg,
            es.rotation_deg,
            es.symmetric,
            es.offset * 1e3,
            es.direction_deg
        );
        // Scale, skew and offset: at the noise level, whatever the placement.
        assert!(es.symmetric < 2.5e-3, "seed {seed}: {}", es.symmetric);
        assert!(es.offset < 1.5e-3, "seed {seed}: {}", es.offset);
        assert!(es.symmetric * 4.0 < e6.symmetric, "seed {seed}");
        // The rotation is the placement errors' average either way.
        assert!(es.rotation_deg < 2.5 && es.rotation_deg < e6.rotation_deg + 0.05);
        assert!(es.direction_deg <= e6.direction_deg + 0.05);
        // |A| = 1 g over the static poses: sphere fit at the noise level, eq. 6 far off.
        assert!(f(fit.magnitude_rms) < 1.5e-3, "{}", f(fit.magnitude_rms));
        assert!(f(fit.magnitude_rms) * 3.0 < f(six.magnitude_rms));
        // The residuals show the misplaced positions (2.5° ≈ 44 mg × |sin| of the axis angle).
        assert!(f(fit.max_residual_mg()) > 15.0);
        // ... and no more than the placement plus the averaged rotation error allow.
        assert!(fit.positions().all(|r| f(r.residual_mg) < 75.0));
        sum_s6 += e6.symmetric;
        sum_o6 += e6.offset;
        sum_rot += es.rotation_deg * es.rotation_deg;
    }
    let n = seeds.len() as f64;
    assert!(sum_s6 / n > 8e-3, "eq. 6 skew {}", sum_s6 / n);
    assert!(sum_o6 / n > 8e-3, "eq. 6 offset {}", sum_o6 / n);
    // Expected RMS rotation error: 2.5°·√(2/3)/2 per axis, √3 axes ≈ 1.25°.
    assert!(
        (sum_rot / n).sqrt() < 1.6,
        "rotation RMS {}",
        (sum_rot / n).sqrt()
    );
}

#[test]
fn placement_error_f64() {
    placement_error::<f64>(&[1, 2, 3, 4, 5, 6]);
}

#[test]
fn placement_error_f32() {
    placement_error::<f32>(&[7, 8, 9]);
}

#[test]
fn missing_position_is_named() {
    let data = Scenario::clean(4).generate();
    let mut cal = AccelCalibrator::<f64>::new();
    add_positions(&mut cal, &data.positions, Some(Position::YUp));
    let err = cal.fit_six_position().unwrap_err();
    assert_eq!(err, AccelError::MissingPosition(Position::YUp));
    assert!(err.to_string().contains("position 4"), "{err}");
    assert_eq!(cal.fit().unwrap_err(), err);
    assert_eq!(cal.count(Position::YUp), 0);
    assert_eq!(cal.count(Position::XUp), 100);
}

/// Readings in a pose (roll, pitch) whose gravity direction is known exactly.
fn shots(
    sim: &mut ecompass_sim::Simulator,
    dirs: &[Vector3<f64>],
    n: usize,
) -> Vec<(Vector3<f64>, Vec<ecompass_sim::Sample>)> {
    let shot = ShotOptions {
        samples: n,
        ..ShotOptions::default()
    };
    dirs.iter()
        .map(|d| {
            let d = d.normalize();
            let pitch = (-d.x).asin().to_degrees();
            let roll = d.y.atan2(d.z).to_degrees();
            let pose = TruePose::new(roll, pitch, 37.0);
            let g = Vector3::from(gravity_body(&pose));
            assert!((g - d).norm() < 1e-9);
            let out = sim.static_poses(&[pose], &shot);
            (g, out.into_iter().next().unwrap().samples)
        })
        .collect()
}

fn cube_directions() -> Vec<Vector3<f64>> {
    let mut dirs = Vec::new();
    for x in -1..=1 {
        for y in -1..=1 {
            for z in -1..=1 {
                if (x, y, z) != (0, 0, 0) {
                    dirs.push(Vector3::new(x as f64, y as f64, z as f64));
                }
            }
        }
    }
    dirs
}

/// 26 known directions (cube faces, edges and corners): accepted, labelled where they are
/// Table 1 rows, and the fit is exact to the noise level; a 33rd direction is refused.
fn more_known_directions<T: Real>() {
    let scenario = Scenario::clean(6);
    let mut sim = scenario.simulator();
    let truth_cal = sim.truth();
    let mut cal = AccelCalibrator::<T>::new();
    for (g, samples) in shots(&mut sim, &cube_directions(), 60) {
        let g_t = g.map(|x| nalgebra::convert::<f64, T>(x));
        for s in &samples {
            cal.add_known(&g_t, &v(s.accel)).unwrap();
        }
    }
    assert_eq!(cal.direction_count(), 26);
    assert_eq!(cal.count(Position::ZDown), 60);
    let six = cal.fit_six_position().unwrap();
    let fit = cal.fit().unwrap();
    assert_eq!(fit.method, AccelMethod::SphereProcrustes);
    assert_eq!(fit.positions().filter(|r| r.label.is_some()).count(), 6);
    for f_ in [&six, &fit] {
        let e = errors(f_, &truth_cal);
        assert!(e.direction_deg < 0.05, "{}", e.direction_deg);
        assert!(
            e.symmetric < 6e-4 && e.offset < 6e-4,
            "{} {}",
            e.symmetric,
            e.offset
        );
        assert!(f(f_.max_residual_mg()) < 1.5);
    }
    // Capacity: 32 directions.
    for k in 0..6 {
        let d =
            Vector3::new(1.0, 0.1 * (k + 1) as f64, 0.3).map(|x| nalgebra::convert::<f64, T>(x));
        cal.add_known(&d, &Vector3::new(T::one(), T::one(), T::one()))
            .unwrap();
    }
    let d = Vector3::new(1.0, 0.7, 0.3).map(|x| nalgebra::convert::<f64, T>(x));
    assert_eq!(
        cal.add_known(&d, &Vector3::zeros()).unwrap_err(),
        AccelError::TooManyDirections
    );
}

#[test]
fn more_known_directions_f64() {
    more_known_directions::<f64>();
}

#[test]
fn more_known_directions_f32() {
    more_known_directions::<f32>();
}

/// No labelled position, a longer dance: the sphere fit alone gives the symmetric factor of the
/// true P (the rotation is not observable, and the result says so). With hand tremor in the
/// pauses (2 mg, 0.15 s correlation: ~1 mg per axis left in a 1.5 s mean, so pose means are
/// off 1 g by up to ±3 mg) the accuracy is tremor-limited; without it, noise-limited.
fn sphere_only<T: Real>(tremor: bool, s_tol: f64, rms_tol: f64, max_tol: f64) {
    for seed in [2u64, 5] {
        let mut scenario = Scenario::clean(seed);
        scenario.dance.duration_s = 120.0;
        if !tremor {
            scenario.dance.pause_tremor = None;
        }
        let data = scenario.generate();
        let mut cal = AccelCalibrator::<T>::new();
        let dance = samples::<T>(&data.dance);
        let report = cal.add_segments(
            dance.as_slice(),
            &StillConfig::for_rate(50.0),
            Labelling::Poses,
        );
        let fit = cal.fit().unwrap();
        assert_eq!(fit.method, AccelMethod::SphereOnly, "{report}");
        assert!(fit.method.to_string().contains("no rotation"));
        let p = fit.calibration.matrix().map(|x| f(x));
        assert!((p - p.transpose()).amax() < 1e-9 * p.amax(), "P symmetric");
        let (pt, p0t) = truth(&data.truth);
        let s_true = polar(&pt).unwrap().symmetric;
        let rel = (p - s_true).amax() / s_true.amax();
        assert!(rel < s_tol, "seed {seed}: S error {rel}");
        // Same zero-acceleration reading as the truth (counts, 1 mg each).
        let zero_true = -(pt.try_inverse().unwrap() * p0t);
        let zero_fit = v64(&fit.sphere.unwrap().centre);
        assert!(
            (zero_fit - zero_true).norm() < 2.0,
            "{zero_fit} vs {zero_true} counts"
        );
        // |A| = 1 g on the independent test poses (near level, |roll|, |pitch| ≤ 35°).
        let mut sum = 0.0;
        for pose in &data.test_poses {
            let n = pose.samples.len() as f64;
            let mean: Vector3<f64> = pose
                .samples
                .iter()
                .map(|s| v::<f64>(s.accel))
                .sum::<Vector3<f64>>()
                / n;
            let a = p * mean + v64(&fit.calibration.offset());
            assert!((a.norm() - 1.0).abs() < max_tol, "|A| = {}", a.norm());
            sum += (a.norm() - 1.0).powi(2);
        }
        let rms = (sum / data.test_poses.len() as f64).sqrt();
        println!("sphere only, tremor {tremor}, seed {seed}: S error {rel:.2e}, test-pose |A| RMS error {:.2} mg", rms * 1e3);
        assert!(rms < rms_tol, "seed {seed}: |A| RMS error {rms}");
    }
}

#[test]
fn sphere_only_f64() {
    sphere_only::<f64>(true, 3e-3, 2.5e-3, 4e-3);
    sphere_only::<f64>(false, 1e-3, 0.8e-3, 1.5e-3);
}

#[test]
fn sphere_only_f32() {
    sphere_only::<f32>(true, 3e-3, 2.5e-3, 4e-3);
    sphere_only::<f32>(false, 1e-3, 0.8e-3, 1.5e-3);
}

/// Too few or too concentrated static poses: the sphere fit is not used and the result (or
/// the error, without positions) says why.
#[test]
fn insufficient_poses_fall_back_to_eq6() {
    let scenario = Scenario::clean(3);
    let data = scenario.generate();
    let mut sim = scenario.simulator();
    // Two extra poses: 8 distinct directions.
    let mut cal = AccelCalibrator::<f64>::new();
    add_positions(&mut cal, &data.positions, None);
    let extra = [Vector3::new(1.0, 1.0, 1.0), Vector3::new(-1.0, 1.0, -1.0)];
    for (_, s) in shots(&mut sim, &extra, 50) {
        let n = s.len();
        let mean = s.iter().map(|x| v::<f64>(x.accel)).sum::<Vector3<f64>>() / n as f64;
        cal.add_pose(&mean, n, &Vector3::repeat(2.5)).unwrap();
    }
    let fit = cal.fit().unwrap();
    assert_eq!(fit.method, AccelMethod::SixPosition);
    assert!(
        matches!(
            fit.sphere,
            Err(SphereUnavailable::TooFewPoses {
                distinct: 8,
                needed: 9
            })
        ),
        "{:?}",
        fit.sphere
    );
    assert!(
        fit.to_string()
            .contains("sphere fit not used: only 8 distinct"),
        "{fit}"
    );

    // Poses only, all on one great circle (a roll run): spread too small, no positions.
    let mut cal = AccelCalibrator::<f64>::new();
    let run = sim.roll_run(16, 0.0, 10.0, &ShotOptions::default());
    for pose in &run {
        let n = pose.samples.len();
        let mean = pose
            .samples
            .iter()
            .map(|x| v::<f64>(x.accel))
            .sum::<Vector3<f64>>()
            / n as f64;
        cal.add_pose(&mean, n, &Vector3::repeat(2.5)).unwrap();
    }
    let err = cal.fit().unwrap_err();
    assert!(
        matches!(
            err,
            AccelError::Sphere(SphereUnavailable::PoorSpread { .. })
        ),
        "{err:?}"
    );
    assert!(err.to_string().contains("concentrated"), "{err}");

    // One orientation only (level turns).
    let mut cal = AccelCalibrator::<f64>::new();
    for pose in &sim.level_turn(12, 0.0, &ShotOptions::default()) {
        let n = pose.samples.len();
        let mean = pose
            .samples
            .iter()
            .map(|x| v::<f64>(x.accel))
            .sum::<Vector3<f64>>()
            / n as f64;
        cal.add_pose(&mean, n, &Vector3::repeat(2.5)).unwrap();
    }
    assert!(matches!(
        cal.fit().unwrap_err(),
        AccelError::Sphere(SphereUnavailable::TooFewPoses { .. })
    ));
}

/// A continuous recording of the six positions with no position column: the still segments
/// are found and labelled, and together with the dance's pauses give the same calibration
/// quality as the labelled samples.
#[test]
fn continuous_recording_end_to_end() {
    let data = Scenario::placement(11).generate();
    let mut cal = AccelCalibrator::<f32>::new();
    let positions = samples::<f32>(&data.positions);
    let config = StillConfig::for_rate(50.0);
    let report = cal.add_segments(
        positions.as_slice(),
        &config,
        Labelling::Nearest {
            max_angle: 25f32.to_radians(),
        },
    );
    assert_eq!(report.per_position, [1; 6], "{report}");
    assert_eq!(cal.direction_count(), 6);
    let dance = samples::<f32>(&data.dance);
    cal.add_segments(dance.as_slice(), &config, Labelling::Poses);
    let fit = cal.fit().unwrap();
    assert_eq!(fit.method, AccelMethod::SphereProcrustes);
    let e = errors(&fit, &data.truth);
    assert!(
        e.symmetric < 2.5e-3 && e.offset < 1.5e-3,
        "{} {}",
        e.symmetric,
        e.offset
    );
    assert!(fit.positions().all(|r| r.count >= 80));
    let text = fit.to_string();
    assert!(
        text.contains("Procrustes") && text.contains("position 6"),
        "{text}"
    );
}

#[test]
fn refused_inputs_and_capacity() {
    let mut cal = AccelCalibrator::<f64, 2>::with_options(AccelOptions::default());
    assert_eq!(
        cal.add_known(&Vector3::zeros(), &Vector3::new(1.0, 2.0, 3.0))
            .unwrap_err(),
        AccelError::InvalidDirection
    );
    assert_eq!(
        cal.add(Position::ZDown, &Vector3::new(f64::NAN, 0.0, 0.0))
            .unwrap_err(),
        AccelError::NonFinite
    );
    assert_eq!(cal.count(Position::ZDown), 0);
    let z = Vector3::new(0.0, 0.0, 1000.0);
    cal.add_pose(&z, 10, &Vector3::zeros()).unwrap();
    cal.add_pose(&z, 10, &Vector3::zeros()).unwrap();
    assert_eq!(
        cal.add_pose(&z, 10, &Vector3::zeros()).unwrap_err(),
        AccelError::TooManyPoses
    );
    assert_eq!(cal.pose_count(), 2);
    assert!(matches!(cal.fit().unwrap_err(), AccelError::Sphere(_)));
}

/// The ck-explorer accelerometer log (tests/data); a missing file fails the test.
fn read_acc_log() -> Vec<Sample<f64>> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../tests/data/ck-explorer/acc_log.csv"
    );
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{path}: {e} (the recordings ship in tests/data)"));
    text.lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.trim().parse().unwrap()).collect();
            Sample {
                accel: Vector3::new(v[0], v[1], v[2]),
                mag: Vector3::zeros(),
            }
        })
        .collect()
}

/// The real recording (16,000 rows in g, 160 blocks of 100 samples at static-ish orientations,
/// no labels): the sphere fit over its still segments brings |A| to 1 g.
fn real_recording<T: Real>() {
    let rows = read_acc_log();
    let rows: Vec<Sample<T>> = rows
        .iter()
        .map(|s| Sample {
            accel: s.accel.map(|x| nalgebra::convert::<f64, T>(x)),
            mag: Vector3::zeros(),
        })
        .collect();
    let mut cal = AccelCalibrator::<T, 256>::with_options(AccelOptions::default());
    let report = cal.add_segments(
        rows.as_slice(),
        &StillConfig::for_rate(50.0),
        Labelling::Poses,
    );
    assert!(report.segments >= 100 && report.dropped == 0, "{report}");
    let fit = cal.fit().unwrap();
    assert_eq!(fit.method, AccelMethod::SphereOnly);
    let sphere = fit.sphere.unwrap();
    // RMS of |A| − 1 over the still segments, before (the file's own values) and after.
    let mut before = 0.0;
    let mut after = 0.0;
    let mut n = 0.0;
    ecompass_core::fit::still::detect(rows.as_slice(), &StillConfig::for_rate(50.0), |e| {
        if let ecompass_core::fit::still::Event::Segment(s) = e {
            before += (f(s.accel.norm()) - 1.0).powi(2);
            after += (f(fit.calibration.apply(&s.accel).norm()) - 1.0).powi(2);
            n += 1.0;
        }
    });
    let (before, after) = ((before / n).sqrt(), (after / n).sqrt());
    println!(
        "acc_log.csv: {report}; |A| − 1 g RMS over {n} still segments: before {:.2} mg, after {:.2} mg \
         ({} poses used, {} rejected)",
        before * 1e3,
        after * 1e3,
        sphere.poses,
        sphere.rejected
    );
    assert!(after < 0.01, "after {after}");
    assert!(after < before / 2.0, "before {before}, after {after}");
    assert!((f(fit.magnitude_rms) - after).abs() < 2e-3);
}

#[test]
fn real_recording_f64() {
    real_recording::<f64>();
}

#[test]
fn real_recording_f32() {
    real_recording::<f32>();
}

/// A mirrored axis map (raw y negated): both methods still calibrate, with det P < 0.
#[test]
fn mirrored_axis_map() {
    let data = Scenario::placement(12).generate();
    let flip = |r: [i16; 3]| Vector3::new(f64::from(r[0]), -f64::from(r[1]), f64::from(r[2]));
    let mut cal = AccelCalibrator::<f64>::new();
    for s in &data.positions {
        if let Some(p) = s.position.and_then(Position::from_number) {
            cal.add(p, &flip(s.accel)).unwrap();
        }
    }
    let dance: Vec<Sample<f64>> = data
        .dance
        .iter()
        .map(|s| Sample {
            accel: flip(s.accel),
            mag: v(s.mag),
        })
        .collect();
    cal.add_segments(
        dance.as_slice(),
        &StillConfig::for_rate(50.0),
        Labelling::Poses,
    );
    let mut mirrored_truth = data.truth.clone();
    for row in &mut mirrored_truth.accel_matrix {
        row[1] = -row[1];
    }
    for fit in [cal.fit_six_position().unwrap(), cal.fit().unwrap()] {
        assert!(fit.mirrored, "{:?}", fit.method);
        // The report says so: the fit corrects it, the user's map deserves a look.
        assert!(fit.to_string().contains("mirror image"), "{fit}");
        let p = fit.calibration.matrix();
        let (pt, _) = truth(&mirrored_truth);
        // E = P·P_true⁻¹ is a proper near-identity again.
        let e = p * pt.try_inverse().unwrap();
        assert!(e.determinant() > 0.0 && (e - Matrix3::identity()).amax() < 0.05);
    }
    assert_eq!(cal.fit().unwrap().method, AccelMethod::SphereProcrustes);
    let e = errors(&cal.fit().unwrap(), &mirrored_truth);
    assert!(
        e.symmetric < 2.5e-3 && e.offset < 1.5e-3,
        "{} {}",
        e.symmetric,
        e.offset
    );
}

/// Timing (release): `cargo test --release -p ecompass-core --test integration accel::timing -- --ignored --nocapture`.
#[test]
#[ignore]
fn timing() {
    let mut scenario = Scenario::placement(1);
    scenario.dance.duration_s = 1200.0; // 60,000 samples
    let data = scenario.generate();
    let dance = samples::<f32>(&data.dance);
    let mut all = Vec::new();
    for _ in 0..5 {
        all.extend_from_slice(&dance);
    }
    let labelled: Vec<(Position, Vector3<f32>)> = data
        .positions
        .iter()
        .filter_map(|s| Some((Position::from_number(s.position?)?, v(s.accel))))
        .collect();
    for _ in 0..3 {
        let t = std::time::Instant::now();
        let r =
            ecompass_core::fit::still::detect(all.as_slice(), &StillConfig::for_rate(50.0), |_| {});
        println!(
            "detector alone: {:?} ({} segments)",
            t.elapsed(),
            r.segments
        );
    }
    let t0 = std::time::Instant::now();
    let mut cal = AccelCalibrator::<f32, 1024>::with_options(AccelOptions::default());
    for (p, r) in &labelled {
        cal.add(*p, r).unwrap();
    }
    let report = cal.add_segments(
        all.as_slice(),
        &StillConfig::for_rate(50.0),
        Labelling::Poses,
    );
    let t1 = t0.elapsed();
    let fit = cal.fit().unwrap();
    let t2 = t0.elapsed();
    println!(
        "{} samples: detection {:?}, total {:?}; {report}\n{fit}",
        all.len() + labelled.len(),
        t1,
        t2
    );
}
