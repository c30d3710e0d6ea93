//! A whole calibration on simulated sessions: heading error on the simulator's true test poses.

use ecompass_core::fit::session::{calibrate, AccelInput, Report, SessionOptions};
use ecompass_core::fit::{Position, Sample};
use ecompass_core::{Compass, Vector3};
use ecompass_sim::{angle_diff_deg, circular_mean_deg, rms, Scenario, ScenarioData};

fn to_sample(s: &ecompass_sim::Sample) -> (Sample<f64>, Option<Position>) {
    (
        Sample {
            accel: Vector3::from(s.accel.map(f64::from)),
            mag: Vector3::from(s.mag.map(f64::from)),
        },
        s.position.and_then(Position::from_number),
    )
}

fn session(data: &ScenarioData) -> Vec<(Sample<f64>, Option<Position>)> {
    data.positions
        .iter()
        .chain(data.dance.iter())
        .map(to_sample)
        .collect()
}

/// RMS and max of the per-pose mean heading error, degrees.
fn heading_error(data: &ScenarioData, compass: &Compass<f64>) -> (f64, f64) {
    let errors: Vec<f64> = data
        .test_poses
        .iter()
        .map(|pose| {
            let headings: Vec<f64> = pose
                .samples
                .iter()
                .filter_map(|s| {
                    let (sample, _) = to_sample(s);
                    compass
                        .attitude(&sample.accel, &sample.mag)
                        .ok()
                        .map(|a| a.heading_deg())
                })
                .collect();
            angle_diff_deg(circular_mean_deg(&headings), pose.truth.heading_deg)
        })
        .collect();
    (
        rms(&errors),
        errors.iter().fold(0.0f64, |m, e| m.max(e.abs())),
    )
}

fn run(scenario: &Scenario) -> (ScenarioData, Report<f64>) {
    let data = scenario.generate();
    let samples = session(&data);
    let report = calibrate(
        AccelInput::Fit(samples.as_slice()),
        samples.as_slice(),
        &SessionOptions::default(),
    )
    .unwrap_or_else(|e| panic!("{}: {e}", scenario.name));
    (data, report)
}

#[test]
fn clean_sessions_reach_the_noise_floor() {
    for seed in [1, 2, 3] {
        let (data, report) = run(&Scenario::clean(seed));
        let truth = &data.truth;
        let true_cal = ecompass_core::Calibration::new(
            ecompass_core::AccelCalibration::new(truth.accel_matrix, truth.accel_offset),
            ecompass_core::MagCalibration::new(truth.mag_matrix, truth.mag_offset),
        );
        let (floor, _) = heading_error(&data, &Compass::new(true_cal));
        let (ours, max) = heading_error(&data, &Compass::new(report.calibration));
        eprintln!(
            "clean {seed}: ours {ours:.3}° RMS (max {max:.3}°), truth {floor:.3}°, verdict {:?}",
            report.verdict.accepted()
        );
        eprintln!("  {:?}", report.quality);
        assert!(
            report.verdict.accepted(),
            "{:?}",
            report.verdict.refusals().collect::<Vec<_>>()
        );
        assert!(
            ours <= 0.25 && ours <= 2.0 * floor.max(0.1),
            "clean {seed}: {ours}° vs floor {floor}°"
        );
        // The magnetometer matrix matches the truth up to scale: the rotation left between them
        // (misalignment included) is a small fraction of the simulated 2°.
        assert!(report.misalignment.is_ok());
        let ours = report.calibration.mag.matrix();
        let truth_p = true_cal.mag.matrix();
        let r = ours * truth_p.try_inverse().unwrap();
        let svd = r.svd(true, true);
        let q = svd.u.unwrap() * svd.v_t.unwrap();
        let angle = ((q.trace() - 1.0) / 2.0)
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees();
        assert!(angle < 0.3, "mag frame off the truth by {angle}°");
        assert!((report.quality.dip.to_degrees() - truth.dip_deg).abs() < 0.3);
    }
}

#[test]
fn placement_errors_do_not_bias_the_heading() {
    // Every position tilted by exactly 2.5° about a random axis. The body frame is known only
    // through the faces, so the achievable error depends on how the six errors happen to
    // average; the target is about the typical (RMS over seeds) case.
    let mut all = Vec::new();
    let mut accepted = 0;
    for seed in 1..=10 {
        let (data, report) = run(&Scenario::placement(seed));
        let (ours, max) = heading_error(&data, &Compass::new(report.calibration));
        eprintln!(
            "placement {seed}: ours {ours:.3}° RMS (max {max:.3}°) accepted {}",
            report.verdict.accepted()
        );
        // Measured 0.15-1.49° (worst seed 2).
        assert!(ours <= 2.0, "placement {seed}: {ours}°");
        accepted += usize::from(report.verdict.accepted());
        all.push(ours);
    }
    let typical = rms(&all);
    eprintln!("placement: {accepted} of 10 accepted, RMS over seeds {typical:.3}°");
    // The README's placement row: none refused.
    assert_eq!(accepted, 10, "placement sessions refused");
    assert!(typical <= 1.0, "placement: {typical}° RMS over seeds");
}

/// Harsh sessions (20 % soft iron, large hard iron, 2 % spikes, partial coverage) are all
/// accepted (the README's "none refused") and accurate.
#[test]
fn harsh_sessions_are_accepted_and_accurate() {
    let mut accepted = 0;
    let mut worst = 0.0f64;
    for seed in HARSH_SEEDS {
        let (data, report) = run(&Scenario::harsh(seed));
        let (ours, max) = heading_error(&data, &Compass::new(report.calibration));
        eprintln!(
            "harsh {seed}: ours {ours:.3}° RMS (max {max:.3}°) accepted {} {:?} {:?}",
            report.verdict.accepted(),
            report.verdict.refusals().collect::<Vec<_>>(),
            report.verdict.limitations().collect::<Vec<_>>()
        );
        if report.verdict.accepted() {
            accepted += 1;
            worst = worst.max(ours);
        }
    }
    eprintln!(
        "harsh: {accepted} of {} accepted, worst {worst:.3}° RMS",
        HARSH_SEEDS.len()
    );
    assert_eq!(accepted, HARSH_SEEDS.len(), "harsh sessions refused");
    assert!(worst <= HARSH_LIMIT_DEG, "harsh: accepted with {worst}°");
}

/// Seeds of the harsh test.
const HARSH_SEEDS: [u64; 3] = [1, 2, 3];
/// The harsh sessions' worst heading error with a margin: measured 0.197°, 0.251°, 0.170°
/// (seeds 1-3), limit 2× the worst.
const HARSH_LIMIT_DEG: f64 = 0.5;

#[test]
#[ignore]
fn diagnose() {
    for scenario in [
        Scenario::clean(1),
        Scenario::clean(2),
        Scenario::clean(3),
        Scenario::clean(4),
        Scenario::placement(2),
    ] {
        let (data, report) = run(&scenario);
        let truth = &data.truth;
        let true_accel =
            ecompass_core::AccelCalibration::new(truth.accel_matrix, truth.accel_offset);
        let true_mag = ecompass_core::MagCalibration::new(truth.mag_matrix, truth.mag_offset);
        let ours = report.calibration;
        let mixed_a = ecompass_core::Calibration::new(true_accel, ours.mag);
        let mixed_m = ecompass_core::Calibration::new(ours.accel, true_mag);
        let e = |c| heading_error(&data, &Compass::new(c)).0;
        let accel = report.accel.unwrap();
        eprintln!(
            "{}: ours {:.3}, true accel+our mag {:.3}, our accel+true mag {:.3}",
            scenario.name,
            e(ours),
            e(mixed_a),
            e(mixed_m)
        );
        eprintln!(
            "  accel method {} poses {} used {} sphere {:?}",
            accel.method,
            accel.poses,
            accel.poses_used,
            accel.sphere.map(|s| (s.rms, s.poses, s.distinct))
        );
        eprintln!("  still {:?}", report.still);
        eprintln!(
            "  mag model {} reason {} cond {:?}",
            report.mag.fit.model, report.mag.reason, report.mag.fit.conditioning
        );
        eprintln!(
            "  misalignment {:?}",
            report
                .misalignment
                .map(|m| (m.angle_deg(), m.rotation_std, m.dip_spread_deg()))
        );
    }
}

#[test]
#[ignore]
fn diagnose_harsh_full() {
    use ecompass_core::fit::ellipsoid::{fit, mag_of, EllipsoidModel, FitOptions};
    for seed in [1, 2, 3, 4] {
        let (data, report) = run(&Scenario::harsh(seed));
        let samples: Vec<Sample<f64>> = session(&data).into_iter().map(|(s, _)| s).collect();
        let full = fit(
            &mag_of(samples.as_slice()),
            EllipsoidModel::Full,
            &FitOptions::default(),
        )
        .unwrap();
        let truth = &data.truth;
        let true_mag = ecompass_core::MagCalibration::new(truth.mag_matrix, truth.mag_offset);
        // Our accel + full ellipsoid with the true rotation: isolates the ellipsoid's error.
        let w = full.ellipsoid.matrix;
        let p_true = true_mag.matrix();
        // Best rotation mapping W onto P_true/scale (polar of P_true·W⁻¹).
        let r = p_true * w.try_inverse().unwrap();
        let svd = r.svd(true, true);
        let q = svd.u.unwrap() * svd.v_t.unwrap();
        let cal = ecompass_core::Calibration::new(
            report.calibration.accel,
            ecompass_core::MagCalibration::from_parts(&(q * w), &full.ellipsoid.centre),
        );
        let e = heading_error(&data, &Compass::new(cal)).0;
        eprintln!("harsh {seed}: auto {} -> {:.3}°; full (cond {:.4}, cov {:.2}) with true rotation {:.3}°",
            report.mag.fit.model, heading_error(&data, &Compass::new(report.calibration)).0,
            full.conditioning.ratio, full.coverage.fraction(), e);
    }
}

#[test]
#[ignore]
fn diagnose_accel() {
    use ecompass_core::fit::accel::AccelCalibrator;
    for seed in [1, 2, 3, 4] {
        let data = Scenario::clean(seed).generate();
        let samples = session(&data);
        let report = calibrate(
            AccelInput::Fit(samples.as_slice()),
            samples.as_slice(),
            &SessionOptions::default(),
        )
        .unwrap();
        let truth = &data.truth;
        let p_true = ecompass_core::AccelCalibration::new(truth.accel_matrix, truth.accel_offset);
        let mut cal: AccelCalibrator<f64> = AccelCalibrator::new();
        for (s, p) in &samples {
            if let Some(p) = p {
                cal.add(*p, &s.accel).unwrap();
            }
        }
        let eq6 = cal.fit_six_position().unwrap().calibration;
        let describe = |c: &ecompass_core::AccelCalibration<f64>| {
            let r = c.matrix() * p_true.matrix().try_inverse().unwrap();
            let svd = r.svd(true, true);
            let q = svd.u.unwrap() * svd.v_t.unwrap();
            let angle = ((q.trace() - 1.0) / 2.0)
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees();
            let s = q.transpose() * r;
            let mut worst = 0.0f64;
            // |A| error over the sphere of true gravity directions.
            for i in 0..200 {
                let z = 1.0 - 2.0 * (i as f64 + 0.5) / 200.0;
                let a = i as f64 * 2.4;
                let g = Vector3::new(
                    (1.0 - z * z).sqrt() * a.cos(),
                    (1.0 - z * z).sqrt() * a.sin(),
                    z,
                );
                let raw = p_true.matrix().try_inverse().unwrap() * (g - p_true.offset());
                worst = worst.max((c.apply(&raw) - g).norm());
            }
            format!(
                "rot {angle:.3}°, sym-I {:.2e}, worst |A err| {:.2} mg",
                (s - ecompass_core::Matrix3::identity()).norm(),
                worst * 1e3
            )
        };
        eprintln!(
            "seed {seed}: ours {}; eq6 {}",
            describe(&report.calibration.accel),
            describe(&eq6)
        );
        let mixed = ecompass_core::Calibration::new(
            eq6,
            ecompass_core::MagCalibration::new(truth.mag_matrix, truth.mag_offset),
        );
        eprintln!(
            "   heading with eq6 accel + true mag {:.3}",
            heading_error(&data, &Compass::new(mixed)).0
        );
    }
}

/// A rotation that never pauses (white jitter on every sample, positions included, plus smooth
/// hand accelerations): no still segment exists, so the accelerometer's fit joins the
/// quasi-static blocks of the rotation to the six misplaced positions, which then weigh by the
/// scatter they show across their directions (their |A| counts in full). Measured over seeds
/// 1-10 (`cargo bench -p ecompass-core --bench accuracy -- 10 continuous-placement`):
/// 0.53-2.12° RMS, median 0.96°, none refused (0.92-2.27°, median 1.16°, with the scatter on
/// all three components; eq. 6 alone, the first behaviour, gave 1.46-3.95°, median 2.27°).
/// Seeds 1-6 here: limit = worst measured (2.12°) + 25 %; their median, 1.29°, + 12 %.
#[test]
fn continuous_rotation_with_misplaced_positions_uses_the_quasi_static_blocks() {
    let mut accepted = 0;
    let mut errors = Vec::new();
    for seed in 1..=6 {
        let scenario = Scenario::continuous_placement(seed, 0.03);
        let (data, report) = run(&scenario);
        let accel = report.accel.expect("fitted accelerometer");
        assert_eq!(
            accel.method,
            ecompass_core::fit::accel::AccelMethod::Joint,
            "seed {seed}: the rotation's quasi-static blocks must join the positions\n{report}"
        );
        assert!(
            accel.sphere.is_ok(),
            "seed {seed}: the sphere fit must find the rotation's quasi-static poses\n{report}"
        );
        assert_eq!(
            report.still.map(|s| s.segments),
            Some(0),
            "seed {seed}: the scenario must have no still segment"
        );
        if report.verdict.accepted() {
            accepted += 1;
            let (e, _) = heading_error(&data, &Compass::new(report.calibration));
            println!("continuous placement seed {seed}: {e:.3}° RMS");
            errors.push(e);
            assert!(e <= 2.65, "seed {seed}: {e:.3}° RMS\n{report}");
        } else {
            println!("continuous placement seed {seed}: refused\n{report}");
        }
    }
    // Measured: all six accepted (seed 5 was refused before the errors-in-variables
    // correction of the dip fit).
    assert_eq!(accepted, 6, "accepted {accepted} of 6");
    errors.sort_by(f64::total_cmp);
    let median = errors[errors.len() / 2];
    assert!(median <= 1.45, "median {median:.3}° (measured 1.29°)");
    // The previous behaviour (eq. 6 alone) gave a median of 2.27° over seeds 1-10.
}

/// A rotation that never pauses, with exactly placed positions and 0.03 g of hand jitter on
/// every sample: the positions and the rotation's quasi-static blocks in one accelerometer fit,
/// and a dip fit corrected for the jitter's errors-in-variables bias. Measured over seeds 1-10
/// (`cargo bench -p ecompass-core --bench accuracy -- 10 continuous`): 0.21-0.57° RMS, median
/// 0.38°, none refused; before, 0.22-1.39°, median 0.85° (eq. 6 or the sphere fit, and the
/// biased dip fit). Seeds 1-6 here: limit = worst measured + 25 %.
#[test]
fn continuous_rotation_with_exact_positions_is_accurate() {
    let mut errors = Vec::new();
    for seed in 1..=6 {
        let (data, report) = run(&Scenario::continuous(seed, 0.03));
        assert!(report.verdict.accepted(), "seed {seed} refused\n{report}");
        let (e, _) = heading_error(&data, &Compass::new(report.calibration));
        println!("continuous seed {seed}: {e:.3}° RMS");
        assert!(e <= 0.72, "seed {seed}: {e:.3}° RMS\n{report}");
        errors.push(e);
    }
    errors.sort_by(f64::total_cmp);
    let median = errors[errors.len() / 2];
    assert!(
        median <= 0.5,
        "median {median:.3}° (measured 0.38° over ten seeds)"
    );
}

/// Hand jitter of 0.05 g on every sample spreads the per-sample dip by about 3°; the verdict
/// discounts the white part of that spread, so jitter alone is no reason to refuse. Before,
/// 4 of 10 such sessions were refused for "the dip angle varies".
#[test]
fn hand_jitter_alone_does_not_refuse_a_session() {
    for seed in 1..=3 {
        let (_, report) = run(&Scenario::continuous(seed, 0.05));
        assert!(report.verdict.accepted(), "seed {seed}:\n{report}");
        let spread = report.quality.dip_spread.to_degrees();
        println!("jitter 0.05 g seed {seed}: dip spread beyond the white noise {spread:.2}°");
        assert!(spread < 1.5, "seed {seed}: {spread:.2}°");
    }
}

/// A slow hand-turned tumble logged at 3 samples per second, 300 paired samples, no six
/// positions (the shape of a real recording that was refused in both modes before): the
/// accelerometer's sphere fit takes the 2-sample quasi-static blocks, the rotation to the body
/// stays unknown (a limitation, not a refusal), and a pause that happens to lie near an axis
/// is not judged as a misplaced position (seed 2 was refused for that before).
#[test]
fn a_slow_tumble_at_three_samples_per_second_is_calibrated() {
    let mut accepted = 0;
    for seed in 1..=4 {
        let mut scenario = Scenario::clean(seed);
        scenario.dance.rate_hz = 3.0;
        scenario.dance.duration_s = 100.0;
        scenario.dance.angular_rate_rms = 0.3;
        scenario.dance.guidance_rate = 0.4;
        let data = scenario.generate();
        let dance: Vec<(Sample<f64>, Option<Position>)> =
            data.dance.iter().map(to_sample).collect();
        assert_eq!(dance.len(), 300);
        let report = calibrate(
            AccelInput::Fit(dance.as_slice()),
            dance.as_slice(),
            &SessionOptions::for_rate(3.0),
        )
        .unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        let limited = report
            .verdict
            .limitations()
            .any(|p| matches!(p, ecompass_core::fit::session::Problem::BodyAxesUnknown));
        assert!(limited, "seed {seed}:\n{report}");
        if report.verdict.accepted() {
            accepted += 1;
            // No body reference: score with the accelerometer's rotation to the body removed
            // (what six positions or runs would fix), through the true accelerometer.
            let t = &data.truth;
            let truth_accel = ecompass_core::AccelCalibration::new(t.accel_matrix, t.accel_offset);
            let (e, _) = heading_error(
                &data,
                &Compass::new(ecompass_core::Calibration::new(
                    truth_accel,
                    report.calibration.mag,
                )),
            );
            println!("3 Hz tumble seed {seed}: accepted, {e:.3}° RMS with the true accelerometer");
            // Measured 0.27-1.50° over seeds 1-4 (300 samples leave the magnetometer's
            // misalignment and soft iron noisier than a 50 Hz minute); limit worst + 33 %.
            assert!(e < 2.0, "seed {seed}: {e:.3}°\n{report}");
        } else {
            println!("3 Hz tumble seed {seed}: refused\n{report}");
        }
    }
    assert_eq!(accepted, 4, "accepted {accepted} of 4");
}
