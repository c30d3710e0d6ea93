//! The streaming `Calibrator` against the batch pipeline it feeds and against the simulator's
//! truth: the same accuracy on the benchmark's session shapes, fixed memory over long sessions,
//! monotone progress, f32 and f64, bad readings.

use ecompass_core::fit::ellipsoid::EllipsoidError;
use ecompass_core::fit::session::{
    calibrate, AccelInput, CalibrateError, Calibrator, Report, SessionOptions, Stage,
};
use ecompass_core::fit::{Position, Sample};
use ecompass_core::{AccelCalibration, Calibration, Compass, MagCalibration, Real, Vector3};
use ecompass_sim::{angle_diff_deg, circular_mean_deg, rms, Scenario, ScenarioData};

/// The capacity the command-line tool uses (enough to keep every block of a few minutes).
const HOST: usize = 4096;

pub(super) type Recorded<T> = (Sample<T>, Option<Position>);

fn to_sample<T: Real>(s: &ecompass_sim::Sample) -> Recorded<T> {
    let v = |x: [i16; 3]| Vector3::from(x.map(|c| T::from_subset(&f64::from(c))));
    (
        Sample {
            accel: v(s.accel),
            mag: v(s.mag),
        },
        s.position.and_then(Position::from_number),
    )
}

pub(super) fn session<T: Real>(data: &ScenarioData) -> Vec<Recorded<T>> {
    data.positions
        .iter()
        .chain(data.dance.iter())
        .map(to_sample)
        .collect()
}

/// RMS of the per-pose mean heading error on the simulator's static test poses, degrees.
pub(super) fn heading_error(data: &ScenarioData, calibration: Calibration<f64>) -> f64 {
    let compass = Compass::new(calibration);
    let errors: Vec<f64> = data
        .test_poses
        .iter()
        .map(|pose| {
            let headings: Vec<f64> = pose
                .samples
                .iter()
                .filter_map(|s| {
                    let (sample, _) = to_sample::<f64>(s);
                    compass
                        .attitude(&sample.accel, &sample.mag)
                        .ok()
                        .map(|a| a.heading_deg())
                })
                .collect();
            angle_diff_deg(circular_mean_deg(&headings), pose.truth.heading_deg)
        })
        .collect();
    rms(&errors)
}

/// The same tumble logged at 5 Hz (every tenth sample, 300 in all): each sample is 0.2 s from
/// the next, so the quasi-static weights cannot see the hand accelerations, and the streaming
/// calibrator's sphere fit takes a few dozen two-sample blocks. Their offset alone promised
/// 1.6-1.8° of heading, which the verdict accepted, for errors of 2.0-4.9°; the sphere's
/// covariance (centre and matrix) says 2.5-3.7°, and the verdict refuses all four.
/// (The batch pipeline finds some 150 blocks in the same samples and still accepts them,
/// estimating 1.4-1.6° for 2.2-4.3°: its hand accelerations are not in any estimate.)
#[test]
fn a_tumble_logged_at_five_hertz_is_refused_for_its_tilt() {
    let mut refused = 0;
    for seed in 1..=4 {
        let data = Scenario::continuous(seed, 0.03).generate();
        let tumble: Vec<Recorded<f64>> = data.dance.iter().step_by(10).map(to_sample).collect();
        assert_eq!(tumble.len(), 300);
        let mut calibrator: Calibrator<f64, HOST> = Calibrator::new(SessionOptions::for_rate(5.0));
        for r in &tumble {
            calibrator.push_recorded(r);
        }
        let report = calibrator.finish().expect("a calibration");
        // The truth says the refusal is deserved: measured 2.0-4.9° with the body rotation
        // removed; limit the best seed less a quarter.
        let e = heading_error(&data, body_rotation_removed(&data, report.calibration));
        let estimate = report.quality.heading_uncertainty.to_degrees();
        println!("5 Hz tumble seed {seed}: {e:.3}° with the body rotation removed, estimated {estimate:.3}°");
        assert!(e > 1.5, "seed {seed}: {e:.3}°");
        let uncertain = report.verdict.refusals().any(|p| {
            matches!(
                p,
                ecompass_core::fit::session::Problem::HeadingUncertainty { .. }
            )
        });
        if uncertain && !report.verdict.accepted() {
            refused += 1;
        }
        // The estimate follows the error: measured error / estimate 0.55-1.88 (the offset
        // alone: 1.2-2.7); limits a fifth beyond.
        let ratio = e / estimate;
        assert!(
            (0.45..=2.25).contains(&ratio),
            "seed {seed}: {e:.3}° / {estimate:.3}°"
        );
    }
    assert_eq!(
        refused, 4,
        "refused {refused} of 4 for their heading uncertainty"
    );
}

fn truth(data: &ScenarioData) -> Calibration<f64> {
    let t = &data.truth;
    Calibration::new(
        AccelCalibration::new(t.accel_matrix, t.accel_offset),
        MagCalibration::new(t.mag_matrix, t.mag_offset),
    )
}

fn streamed<T: Real, const N: usize>(samples: &[Recorded<T>]) -> Report<T> {
    let mut calibrator: Calibrator<T, N> = Calibrator::new(SessionOptions::default());
    for r in samples {
        calibrator.push_recorded(r);
    }
    calibrator.finish().expect("a calibration")
}

fn batch(samples: &[Recorded<f64>]) -> Report<f64> {
    calibrate(
        AccelInput::Fit(samples),
        samples,
        &SessionOptions::default(),
    )
    .expect("a calibration")
}

/// Heading error of an accepted report, `None` when refused.
fn scored(data: &ScenarioData, report: &Report<f64>) -> Option<f64> {
    report
        .verdict
        .accepted()
        .then(|| heading_error(data, report.calibration))
}

#[test]
fn the_calibrator_matches_the_batch_pipeline_on_the_benchmark_sessions() {
    let scenarios: [fn(u64) -> Scenario; 5] = [
        Scenario::clean,
        Scenario::placement,
        Scenario::harsh,
        |seed| Scenario::continuous(seed, 0.03),
        |seed| Scenario::continuous_placement(seed, 0.03),
    ];
    let mut accepted = (0, 0);
    for make in scenarios {
        for seed in 1..=3 {
            let scenario = make(seed);
            let data = scenario.generate();
            let samples = session::<f64>(&data);
            let floor = heading_error(&data, truth(&data));
            let whole = scored(&data, &batch(&samples));
            let host = scored(&data, &streamed::<f64, HOST>(&samples));
            let small = scored(&data, &streamed::<f64, 256>(&samples));
            println!(
                "{} seed {seed}: truth {floor:.3}°, batch {whole:.3?}, calibrator {HOST} {host:.3?}, 256 {small:.3?}",
                scenario.name
            );
            let whole = whole.expect("the batch pipeline accepts every benchmark session");
            if let Some(host) = host {
                accepted.0 += 1;
                // Measured: -0.30..+0.08° from the batch result on the accepted sessions
                // (worst: continuous seed 2); limit 0.15° worse.
                let limit = 0.15;
                assert!(
                    host <= whole + limit,
                    "{} seed {seed}: calibrator {host:.3}° vs batch {whole:.3}°",
                    scenario.name
                );
            }
            if let Some(small) = small {
                accepted.1 += 1;
                // 256 blocks keep a quarter of a continuous session's: measured up to 0.59°
                // worse than the batch result (continuous seed 2, continuous placement seed 2),
                // 1.40° on harsh seed 2 (57 % coverage: 0.25° batch, 1.65° here). Limits 0.75°,
                // and 1.6° on the harsh sessions.
                let limit = if scenario.name == "harsh" { 1.6 } else { 0.75 };
                assert!(
                    small <= whole + limit,
                    "{} seed {seed}: 256 blocks {small:.3}° vs batch {whole:.3}°",
                    scenario.name
                );
            }
        }
    }
    // At most one refusal at the host capacity: harsh seed 2 (57 % coverage) sits on a knife's
    // edge; in a release build its dip fit on the blocks finds a 47° misalignment, which the
    // verdict refuses, in a debug build (other rounding) 0.25° (the batch pipeline: 0.25°).
    assert!(
        accepted.0 >= 14,
        "accepted {} of 15 at the host capacity",
        accepted.0
    );
    assert_eq!(accepted.1, 15, "accepted at 256 blocks");
}

/// A session of 100 000 samples (the positions, then 33 minutes of rotation) is reduced to the
/// same fixed set of blocks as its first 5 000, and calibrates as well: the reservoir keeps one
/// or two of a position's blocks, and the rest come back merged into one dip pair. Measured at
/// 256 blocks, continuous rotation (0.02 g), seeds 1-4: first 5 000 samples 0.43, 0.28, 0.34,
/// 0.33°; all 100 000 0.43, 0.32, 0.26, 0.28° (before the merged pairs, 0.69, 0.35, 0.20,
/// 0.59° and 1.14, 0.66, 0.57, 0.71°: the long session lost the positions' dip). Limits: the
/// long session at most 0.1° worse than its first 5 000, and below 0.55°.
#[test]
fn a_long_session_calibrates_as_well_as_its_first_five_thousand_samples() {
    for seed in 1..=4 {
        let scenario = Scenario::continuous(seed, 0.02);
        let data = scenario.generate();
        let mut simulator = scenario.simulator();
        let mut long = session::<f64>(&data);
        while long.len() < 100_000 {
            long.extend(
                simulator
                    .rotation_dance(&scenario.dance)
                    .iter()
                    .map(to_sample::<f64>),
            );
        }
        long.truncate(100_000);
        let first = streamed::<f64, 256>(&long[..5000]);
        let all = streamed::<f64, 256>(&long);
        let (e_first, e_all) = (
            scored(&data, &first).expect("first 5000 accepted"),
            scored(&data, &all).expect("100 000 accepted"),
        );
        let floor = heading_error(&data, truth(&data));
        println!(
            "seed {seed}: truth {floor:.3}°, first 5000 {e_first:.3}°, all 100 000 {e_all:.3}°"
        );
        assert_eq!(all.inputs, 100_000);
        assert!(
            e_all <= e_first + 0.1,
            "seed {seed}: {e_all:.3}° vs {e_first:.3}°"
        );
        assert!(e_all < 0.55, "seed {seed}: {e_all:.3}°");
        // The reference field found from the two agrees (relative difference).
        let (f1, f2) = (first.quality.field, all.quality.field);
        assert!(
            (f1 - f2).abs() / f2 < 0.005,
            "seed {seed}: field {f1} vs {f2}"
        );
    }
}

#[test]
fn progress_only_moves_forward_and_names_what_is_missing() {
    let data = Scenario::clean(5).generate();
    let samples = session::<f64>(&data);
    let mut calibrator: Calibrator<f64, 256> = Calibrator::new(SessionOptions::default());
    let first = calibrator.push_recorded(&samples[0]);
    assert_eq!(first.stage, Stage::Starting);
    assert_eq!(first.samples, 1);
    let mut previous = first;
    let mut ready_at = None;
    let positions_end = data.positions.len();
    let mut after_positions = None;
    assert_eq!(calibrator.progress(), first);
    for (i, r) in samples.iter().enumerate().skip(1) {
        let p = calibrator.push_recorded(r);
        assert_eq!(p.samples, i + 1);
        assert!(
            p.stage >= previous.stage,
            "sample {i}: {p:?} after {previous:?}"
        );
        assert!(p.coverage >= previous.coverage, "sample {i}: coverage fell");
        assert!(p.still_segments >= previous.still_segments);
        assert!(p.kept <= 256);
        if p.stage == Stage::Ready && ready_at.is_none() {
            ready_at = Some(i);
            assert!(p.missing.is_nothing(), "{p}");
        }
        if i + 1 == positions_end {
            after_positions = Some(p);
        }
        previous = p;
    }
    // The six positions show gravity along every axis both ways, and the turns between them
    // sweep the field through most directions (measured 78 % of the cells).
    let p = after_positions.expect("positions pushed");
    assert!(!p.missing.gravity.iter().any(|m| *m), "{p}");
    let ready_at = ready_at.expect("ready before the end");
    println!(
        "ready after {ready_at} of {} samples: {previous}",
        samples.len()
    );
    assert!(ready_at < samples.len());
    assert!(calibrator
        .finish()
        .expect("a calibration")
        .verdict
        .accepted());

    // One position alone: one field direction, gravity along one axis; both named.
    let mut one: Calibrator<f64, 256> = Calibrator::new(SessionOptions::default());
    let mut last = None;
    for r in samples.iter().filter(|r| r.1 == Some(Position::ZDown)) {
        last = Some(one.push_recorded(r));
    }
    let p = last.expect("pushed");
    assert_eq!(p.stage, Stage::Collecting, "{p}");
    assert!(p.missing.field_directions > 0.5, "{p}");
    assert_eq!(p.missing.gravity.iter().filter(|m| **m).count(), 5, "{p}");
    let text = p.to_string();
    assert!(
        text.contains("field directions") && text.contains("gravity along"),
        "{text}"
    );
}

#[test]
fn a_rotation_alone_asks_for_the_gravity_directions_it_has_not_seen() {
    // The dance without the positions, cut after two seconds: few orientations yet.
    let data = Scenario::clean(6).generate();
    let dance: Vec<Recorded<f64>> = data.dance.iter().take(100).map(to_sample).collect();
    let mut calibrator: Calibrator<f64, 256> = Calibrator::new(SessionOptions::default());
    let mut last = None;
    for r in &dance {
        last = Some(calibrator.push_recorded(r));
    }
    let p = last.expect("pushed");
    assert_eq!(p.stage, Stage::Collecting, "{p}");
    assert!(p.missing.gravity.iter().any(|m| *m), "{p}");
    assert!(p.to_string().contains("gravity along"), "{p}");
}

#[test]
fn f32_and_f64_calibrators_agree() {
    for seed in [1, 2] {
        let data = Scenario::clean(seed).generate();
        let r64 = streamed::<f64, 256>(&session::<f64>(&data));
        let r32 = streamed::<f32, 256>(&session::<f32>(&data));
        assert!(r32.verdict.accepted() && r64.verdict.accepted());
        let c = &r32.calibration;
        let m = |m: [[f32; 3]; 3]| m.map(|row| row.map(f64::from));
        let widened = Calibration::new(
            AccelCalibration::new(m(c.accel.matrix), c.accel.offset.map(f64::from)),
            MagCalibration::new(m(c.mag.matrix), c.mag.offset.map(f64::from)),
        );
        let (e32, e64) = (
            heading_error(&data, widened),
            heading_error(&data, r64.calibration),
        );
        println!("seed {seed}: f32 {e32:.3}°, f64 {e64:.3}°");
        // Measured within 0.01° of each other; limit 0.05°.
        assert!(
            (e32 - e64).abs() < 0.05,
            "seed {seed}: f32 {e32:.3}° vs f64 {e64:.3}°"
        );
    }
}

#[test]
fn non_finite_readings_are_skipped_and_nothing_non_finite_comes_out() {
    let data = Scenario::clean(7).generate();
    let mut samples = session::<f64>(&data);
    for (i, r) in samples.iter_mut().enumerate() {
        match i % 97 {
            0 => r.0.mag.x = f64::NAN,
            1 => r.0.accel.z = f64::INFINITY,
            _ => {}
        }
    }
    let report = streamed::<f64, 256>(&samples);
    assert!(report.calibration.is_valid());
    assert!(report.verdict.accepted(), "{report}");
    let e = heading_error(&data, report.calibration);
    assert!(e < 0.5, "{e:.3}°");

    // Nothing usable at all: an error, not a panic or a NaN calibration.
    let mut calibrator: Calibrator<f64, 64> = Calibrator::new(SessionOptions::default());
    for _ in 0..500 {
        calibrator.push(&Vector3::repeat(f64::NAN), &Vector3::repeat(f64::NAN));
    }
    assert!(calibrator.finish().is_err());
}

#[test]
fn a_given_accelerometer_calibration_fits_the_magnetometer_alone() {
    let data = Scenario::clean(8).generate();
    let samples = session::<f64>(&data);
    let accel = truth(&data).accel;
    let mut calibrator: Calibrator<f64, 256> =
        Calibrator::with_accel(SessionOptions::default(), accel);
    for r in &samples {
        calibrator.push(&r.0.accel, &r.0.mag);
    }
    let p = calibrator.progress();
    assert!(!p.missing.gravity.iter().any(|m| *m), "{p}");
    let report = calibrator.finish().expect("a calibration");
    assert!(report.accel.is_none());
    assert_eq!(report.calibration.accel, accel);
    let e = heading_error(&data, report.calibration);
    assert!(report.verdict.accepted() && e < 0.5, "{e:.3}°\n{report}");
}

#[test]
fn a_magnetometer_only_stream_fits_the_ellipsoid_without_gravity() {
    // No accelerometer at all (NaN, as a magnetometer-only log reads): the hard and soft iron
    // from the field alone, no dip, the misalignment not estimated.
    let data = Scenario::clean(9).generate();
    let samples = session::<f64>(&data);
    let t = truth(&data);
    let mut calibrator: Calibrator<f64, 256> =
        Calibrator::with_accel(SessionOptions::default(), t.accel);
    for r in &samples {
        calibrator.push(&Vector3::repeat(f64::NAN), &r.0.mag);
    }
    let report = calibrator.finish().expect("a calibration");
    assert!(report.misalignment.is_err(), "{report}");
    assert!(report.calibration.reference.is_none(), "{report}");
    assert_eq!(report.inputs, samples.len());
    // The field's magnitude after calibration is constant (|M| residual), as from the batch fit.
    let whole = calibrate(
        AccelInput::<[Sample<f64>], f64>::Given(t.accel),
        &samples
            .iter()
            .map(|r| Sample {
                accel: Vector3::repeat(f64::NAN),
                mag: r.0.mag,
            })
            .collect::<Vec<_>>()[..],
        &SessionOptions::default(),
    )
    .expect("a batch calibration");
    println!(
        "|M| RMS: calibrator {:.3} %, batch {:.3} %",
        report.quality.field_rms * 100.0,
        whole.quality.field_rms * 100.0
    );
    // Measured 0.24 % (blocks) and 0.53 % (samples: their noise is not averaged); limit 1 %.
    assert!(report.quality.field_rms < 0.01, "{report}");
}

#[test]
fn identical_readings_are_refused_as_the_batch_refuses_them() {
    // One reading over and over: every block's field sits at the hard-iron estimate and has no
    // direction, yet the blocks are kept, so the ellipsoid step names the problem (the points
    // are all the same) as over the whole recording, not "0 valid points".
    let reading = Sample {
        accel: Vector3::new(12.0, -30.0, 1001.0),
        mag: Vector3::new(231.0, -12.0, 455.0),
    };
    let samples: Vec<Recorded<f64>> = (0..2000).map(|_| (reading, None)).collect();
    // A magnetometer log with its accelerometer taken as calibrated (in mg): as `fit` without
    // --accel.
    let accel = AccelCalibration::new(
        [[0.001, 0.0, 0.0], [0.0, 0.001, 0.0], [0.0, 0.0, 0.001]],
        [0.0; 3],
    );
    let mut calibrator: Calibrator<f64, 256> =
        Calibrator::with_accel(SessionOptions::default(), accel);
    for r in &samples {
        calibrator.push_recorded(r);
    }
    assert!(calibrator.progress().kept > 0);
    let streamed = calibrator.finish().map(|r| r.verdict.accepted());
    let whole = calibrate(
        AccelInput::<[Recorded<f64>], f64>::Given(accel),
        &samples[..],
        &SessionOptions::default(),
    )
    .map(|r| r.verdict.accepted());
    assert_eq!(streamed, whole);
    assert!(
        matches!(
            streamed,
            Err(CalibrateError::Mag(EllipsoidError::Identical))
        ),
        "{streamed:?}"
    );
}

/// `calibration` turned as a whole (both sensors) by the rotation that best matches its
/// accelerometer to the true one: what six positions or runs would fix, which a tumble cannot.
fn body_rotation_removed(data: &ScenarioData, calibration: Calibration<f64>) -> Calibration<f64> {
    let true_accel = truth(data).accel;
    let inverse = calibration
        .accel
        .matrix()
        .try_inverse()
        .expect("invertible");
    let r = ecompass_core::fit::procrustes::nearest_rotation(&(true_accel.matrix() * inverse))
        .expect("a rotation");
    let (a, m) = (calibration.accel, calibration.mag);
    Calibration::new(
        AccelCalibration::from_parts(&(r * a.matrix()), &(r * a.offset())),
        MagCalibration::from_parts(&(r * m.matrix()), &m.offset()),
    )
}

/// A continuous hand-held tumble and nothing else (no six positions, no pause, 0.03 g of white
/// jitter on every sample besides the smooth hand accelerations): no still segment exists, so
/// the accelerometer's sphere fit takes the quasi-static blocks, and the session is calibrated
/// in the sensors' own axes (a limitation, not a refusal), batch and streamed alike. Before,
/// both refused it: "no labelled position, and only 0 distinct static orientations".
/// Measured over seeds 1-4, with the body rotation removed: batch 0.91, 0.92, 0.82, 1.96°;
/// streamed (the CLI's 4096 blocks) 0.87, 0.95, 0.57, 2.31°. That is 2-5× the same tumble with
/// the six positions before it (0.27-0.43°) and what its information allows: each 0.1 s block
/// carries some 30 mg of hand acceleration in |A| (0.03 g smooth, correlated over 0.3 s, plus
/// the white jitter), which leaves the sphere's offset and scale a few mg off (5 mg of tilt is
/// 0.7° of heading at a 66° dip), and the dip fit then turns the magnetometer to match. The
/// report's heading uncertainty says so.
#[test]
fn a_continuous_tumble_without_positions_is_calibrated_in_the_sensor_axes() {
    let (mut errors, mut estimates) = (Vec::new(), Vec::new());
    for seed in 1..=4 {
        let data = Scenario::continuous(seed, 0.03).generate();
        let tumble: Vec<Recorded<f64>> = data.dance.iter().map(to_sample).collect();
        let reports = [
            ("batch", batch(&tumble)),
            ("streamed", streamed::<f64, HOST>(&tumble)),
        ];
        for (what, report) in reports {
            assert!(report.verdict.accepted(), "seed {seed} {what}:\n{report}");
            let fit = report.accel.as_ref().expect("fitted");
            assert_eq!(
                fit.method,
                ecompass_core::fit::accel::AccelMethod::SphereOnly
            );
            assert!(
                report
                    .verdict
                    .limitations()
                    .any(|p| matches!(p, ecompass_core::fit::session::Problem::BodyAxesUnknown)),
                "seed {seed} {what}:\n{report}"
            );
            let e = heading_error(&data, body_rotation_removed(&data, report.calibration));
            let estimate = report.quality.heading_uncertainty.to_degrees();
            println!(
                "tumble seed {seed} {what}: {e:.3}° with the body rotation removed, estimated \
                 {estimate:.3}°"
            );
            errors.push(e);
            estimates.push(estimate);
            // Measured 0.82-1.96° batch, 0.57-2.31° streamed; limit worst + 30 %.
            assert!(e < 3.0, "seed {seed} {what}: {e:.3}°");
        }
    }
    // Four seconds of it turn through too little: refused with the blocks' own reason (their
    // spread), not "0 distinct static orientations" (measured: spread 0.004 against 0.05).
    let data = Scenario::continuous(1, 0.03).generate();
    let short: Vec<Recorded<f64>> = data.dance.iter().take(200).map(to_sample).collect();
    let refused = calibrate(
        AccelInput::Fit(short.as_slice()),
        short.as_slice(),
        &SessionOptions::default(),
    );
    assert!(
        matches!(
            refused,
            Err(CalibrateError::Accel(
                ecompass_core::fit::accel::AccelError::Sphere(
                    ecompass_core::fit::accel::SphereUnavailable::PoorSpread { .. }
                )
            ))
        ),
        "{refused:?}"
    );
    // The report's own 1σ heading uncertainty counts the sphere's offset (its |A| error over
    // the distinct directions): measured 0.86-0.98° against an RMS error of 1.30° over the
    // eight fits, ratio 1.4 (0.19-0.47° before, ratio 4). Limit: the ratio within 0.5-2.5.
    let ratio = rms(&errors) / (estimates.iter().sum::<f64>() / estimates.len() as f64);
    assert!((0.5..=2.5).contains(&ratio), "error / estimate {ratio:.2}");
}
