//! Accuracy benchmark: heading error on the simulator's true test poses after calibrating
//! seeded simulated sessions with (a) the simulator's true parameters, (b) the seed paper's
//! method as printed (eq. 6 + a plain ellipsoid, no misalignment), (c) this crate's session.
//!
//! `cargo bench -p ecompass-core --bench accuracy` (add `-- SEEDS` to change the seed count, and
//! scenario names to run only those, e.g. `-- 10 continuous`).
//!
//! Besides the three presets, the continuous rows replace the pauses of the rotation with a
//! never-still hand-held turn (white jitter on every sample plus smooth hand accelerations);
//! their "six-face floor" is the error left by the exact intrinsics when the body axes are
//! known only through the six placed faces (true calibration, then the rotation-only
//! Procrustes alignment of the position means to the faces), the best any method can do with
//! positions placed off. `continuous-white` and `continuous-white-placement` keep the white
//! jitter and drop the smooth hand accelerations (what a jitter-only simulator produces), so
//! the two limits can be told apart. `ACCURACY_VERBOSE=1` prints per seed where the error
//! comes from: our accelerometer with the true magnetometer (and its intrinsics alone, turned
//! onto the true axes), the reverse, our ellipsoid with the true rotation, and the dip fit of
//! the true calibration's own pairs: the rotation it finds where the identity is right is the
//! noise the hand's accelerations put into any dip-based misalignment.
//!
//! Five rows for other recording shapes follow, each on the clean scenario's device:
//! - `tumble`: the continuous row's rotation alone (no six positions, never still), through
//!   `calibrate`: the accelerometer from its quasi-static blocks, in the sensors' own frame,
//!   scored as the shots are (below); the "other" column gives the report's own heading
//!   uncertainty.
//! - `tumble-5hz`: the same rotation logged at 5 Hz (every tenth sample): too slow a log for
//!   the quasi-static weights to see the hand's accelerations.
//! - `shots`: 24 static survey shots at uniformly random orientations (no runs, no six
//!   positions) through `calibrate_shots`. Without a body-axis reference that calibration is in
//!   the sensors' own frame, so it is scored, as the alignment tests score it, after removing
//!   the rotation between its accelerometer frame and the true one (the "other" column gives
//!   that rotation's size); the seed method needs the six positions and does not apply.
//! - `mag-only`: the rotation with the accelerometer columns absent (NaN) and the
//!   accelerometer calibration given as the truth, so the misalignment is not estimated; the
//!   "other" column gives the |M| spread over the rotation (% RMS about the mean).
//! - `flipped-axis`: the clean session recorded with the magnetometer's y (odd seeds) or z
//!   (even seeds) sign flipped, test poses included; `rank_mag_axes` on our first fit, then
//!   the session refitted and the test poses read with the map found. The seed method
//!   calibrates the flipped recording as it is.
//!
//! Score: RMS over the 36 test poses (|roll|, |pitch| ≤ 35°) of the error of the per-pose mean
//! heading; every method is scored by the same plain compass (no disturbance check), so spikes
//! in the harsh test poses count against all three alike.

use ecompass_core::fit::axis_search::rank_mag_axes;
use ecompass_core::fit::procrustes::{nearest_rotation, rotation_angle, Procrustes};
use ecompass_core::fit::seed::{accel_eq6, mag_plain_ellipsoid};
use ecompass_core::fit::session::{calibrate, AccelInput, Calibrator, Report, SessionOptions};
use ecompass_core::fit::session::{calibrate_shots, Shot, ShotOptions as ShotFitOptions};
use ecompass_core::fit::{Position, Sample};
use ecompass_core::{AccelCalibration, AxisMap, Calibration, Compass, MagCalibration, Vector3};
use ecompass_sim::{
    angle_diff_deg, circular_mean_deg, rms, Rng, Scenario, ScenarioData, ShotOptions, TestPose,
    TestPoseOptions, Tremor, TrueCalibration, TruePose,
};
use std::time::Instant;

fn to_sample(s: &ecompass_sim::Sample) -> (Sample<f64>, Option<Position>) {
    (
        Sample {
            accel: Vector3::from(s.accel.map(f64::from)),
            mag: Vector3::from(s.mag.map(f64::from)),
        },
        s.position.and_then(Position::from_number),
    )
}

/// (RMS, max) of the per-pose mean heading error, degrees.
fn score(poses: &[TestPose], calibration: Calibration<f64>) -> (f64, f64) {
    let compass = Compass::new(Calibration {
        reference: None,
        ..calibration
    });
    let errors: Vec<f64> = poses
        .iter()
        .map(|pose| {
            let h: Vec<f64> = pose
                .samples
                .iter()
                .filter_map(|s| {
                    let (x, _) = to_sample(s);
                    compass
                        .attitude(&x.accel, &x.mag)
                        .ok()
                        .map(|a| a.heading_deg())
                })
                .collect();
            if h.is_empty() {
                180.0
            } else {
                angle_diff_deg(circular_mean_deg(&h), pose.truth.heading_deg)
            }
        })
        .collect();
    (
        rms(&errors),
        errors.iter().fold(0.0f64, |m, e| m.max(e.abs())),
    )
}

/// One printed row: the per-seed scores of each method (`None` in `floor` or `seed_method`:
/// the column does not apply to this recording shape).
struct Row {
    label: String,
    truth: Vec<(f64, f64)>,
    floor: Option<Vec<(f64, f64)>>,
    seed_method: Option<Vec<Option<(f64, f64)>>>,
    ours: Vec<Option<(f64, f64)>>,
    /// The streaming calibrator's accepted results (session rows): 256 blocks, and 4096 (the
    /// command-line tool's capacity).
    streamed: Option<Vec<Option<(f64, f64)>>>,
    streamed_host: Option<Vec<Option<(f64, f64)>>>,
    refused: usize,
    other: String,
}

impl Row {
    fn new(label: &str) -> Self {
        Row {
            label: label.into(),
            truth: Vec::new(),
            floor: None,
            seed_method: None,
            ours: Vec::new(),
            streamed: None,
            streamed_host: None,
            refused: 0,
            other: "—".into(),
        }
    }

    /// Records our result of one seed: scored when accepted, else a refusal.
    fn push_ours(&mut self, accepted: Option<(f64, f64)>) {
        if accepted.is_none() {
            self.refused += 1;
        }
        self.ours.push(accepted);
    }

    fn print(&self, seeds: u64) {
        let some = |v: &[(f64, f64)]| v.iter().map(|x| Some(*x)).collect::<Vec<_>>();
        let (floor, worst_ratio) = match &self.floor {
            Some(floor) => (
                summary(&some(floor)),
                format!(
                    "{:.2}",
                    self.ours
                        .iter()
                        .zip(floor)
                        .filter_map(|(o, f)| o.map(|o| o.0 / f.0))
                        .fold(0.0f64, f64::max)
                ),
            ),
            None => ("—".into(), "—".into()),
        };
        let column = |v: &Option<Vec<Option<(f64, f64)>>>| {
            v.as_ref().map_or("—".to_string(), |v| {
                let refused = v.iter().filter(|x| x.is_none()).count();
                format!("{} ({refused} refused)", summary(v))
            })
        };
        let (streamed, host) = (column(&self.streamed), column(&self.streamed_host));
        println!(
            "| {} | {} | {floor} | {} | {} | {worst_ratio} | {} of {seeds} | {streamed} | {host} | {} |",
            self.label,
            summary(&some(&self.truth)),
            self.seed_method
                .as_ref()
                .map_or("n/a (needs the six positions)".into(), |v| summary(v)),
            summary(&self.ours),
            self.refused,
            self.other
        );
    }
}

fn summary(values: &[Option<(f64, f64)>]) -> String {
    let ok: Vec<(f64, f64)> = values.iter().flatten().copied().collect();
    if ok.is_empty() {
        return "all failed".into();
    }
    let mut rmss: Vec<f64> = ok.iter().map(|v| v.0).collect();
    rmss.sort_by(f64::total_cmp);
    let max = ok.iter().fold(0.0f64, |m, v| m.max(v.1));
    format!(
        "{:.2}-{:.2}° (median {:.2}°), max {:.2}°",
        rmss[0],
        rmss[rmss.len() - 1],
        rmss[rmss.len() / 2],
        max
    )
}

fn verbose() -> bool {
    std::env::var_os("ACCURACY_VERBOSE").is_some()
}

/// The true calibration rotated onto the body axes that the six placed faces define: the
/// exact intrinsics with only a rotation fitted to the (possibly misplaced) positions.
fn six_face_floor(data: &ScenarioData) -> Calibration<f64> {
    let t = &data.truth;
    let accel = AccelCalibration::new(t.accel_matrix, t.accel_offset);
    let mag = MagCalibration::new(t.mag_matrix, t.mag_offset);
    let mut procrustes = Procrustes::new();
    for s in &data.positions {
        if let Some(p) = s.position.and_then(Position::from_number) {
            let (x, _) = to_sample(s);
            procrustes.add(&accel.apply(&x.accel), &p.gravity());
        }
    }
    let r = procrustes.solve().expect("six faces").rotation;
    Calibration::new(
        AccelCalibration::from_parts(&(r * accel.matrix()), &(r * accel.offset())),
        MagCalibration::from_parts(&(r * mag.matrix()), &mag.offset()),
    )
}

fn scenario(name: &str, seed: u64) -> Scenario {
    match name {
        "clean" => Scenario::clean(seed),
        "placement" => Scenario::placement(seed),
        "harsh" => Scenario::harsh(seed),
        "continuous" => Scenario::continuous(seed, 0.03),
        "continuous-jitter" => Scenario::continuous(seed, 0.01 + 0.04 * ((seed % 5) as f64) / 4.0),
        "continuous-placement" => Scenario::continuous_placement(seed, 0.03),
        "continuous-slow-mag" => Scenario::continuous(seed, 0.03),
        "continuous-white" => {
            let mut s = Scenario::continuous(seed, 0.03);
            s.dance.lin_acc_g = 0.0;
            s
        }
        "continuous-white-placement" => {
            let mut s = Scenario::continuous_placement(seed, 0.03);
            s.dance.lin_acc_g = 0.0;
            s
        }
        other => panic!("unknown scenario {other}"),
    }
}

/// How many samples each magnetometer reading lasts in the `continuous-slow-mag` row.
const SLOW_MAG: usize = 5;

/// The simulator's true parameters as a calibration.
fn truth_of(t: &TrueCalibration) -> Calibration<f64> {
    Calibration::new(
        AccelCalibration::new(t.accel_matrix, t.accel_offset),
        MagCalibration::new(t.mag_matrix, t.mag_offset),
    )
}

/// The positions and the rotation of a session, as the fits take them.
fn session_samples(data: &ScenarioData) -> Vec<(Sample<f64>, Option<Position>)> {
    data.positions
        .iter()
        .chain(data.dance.iter())
        .map(to_sample)
        .collect()
}

/// The seed's method as printed (eq. 6 + a plain ellipsoid), scored on `data`'s test poses.
fn seed_method(
    data: &ScenarioData,
    samples: &[(Sample<f64>, Option<Position>)],
) -> Option<(f64, f64)> {
    let accel = accel_eq6(samples.iter().filter_map(|(s, p)| p.map(|p| (p, s.accel))));
    let plain: Vec<Sample<f64>> = samples.iter().map(|(s, _)| *s).collect();
    let mag = mag_plain_ellipsoid(plain.as_slice(), 1.0);
    match (accel, mag) {
        (Ok(a), Ok(m)) => Some(score(&data.test_poses, Calibration::new(a, m))),
        _ => None,
    }
}

/// `ACCURACY_VERBOSE`: where the error of our session calibration comes from.
fn diagnostics(data: &ScenarioData, report: &Report<f64>, plain: &[Sample<f64>], seed: u64) {
    let truth = truth_of(&data.truth);
    let poses = &data.test_poses;
    let ours_accel = score(poses, Calibration::new(report.calibration.accel, truth.mag)).0;
    let ours_mag = score(poses, Calibration::new(truth.accel, report.calibration.mag)).0;
    println!(
        "  seed {seed}: our accel + true mag {ours_accel:.3}°, true accel + our mag {ours_mag:.3}°"
    );
    // Our accelerometer's intrinsics alone: turned by the rotation that best matches the true
    // matrix, so only its shape (scale, skew) and offset are off.
    let ours = report.calibration.accel;
    if let Some(inv) = ours.matrix().try_inverse() {
        if let Ok(r) = nearest_rotation(&(truth.accel.matrix() * inv)) {
            let turned = AccelCalibration::from_parts(&(r * ours.matrix()), &(r * ours.offset()));
            println!(
                "    our accel's intrinsics with the true rotation + true mag: {:.3}° (our accel's rotation is {:.3}° off)",
                score(poses, Calibration::new(turned, truth.mag)).0,
                rotation_angle(&r).to_degrees()
            );
        }
    }
    // The dip fit's own noise floor: its pairs from the true calibrations (body axes, so the
    // rotation it should find is the identity) over every sample of the rotation; what it finds
    // is what the hand's accelerations alone do to it.
    {
        use ecompass_core::fit::misalignment::MisalignmentOptions as DipOptions;
        use ecompass_core::fit::misalignment::{fit_misalignment, Corrected, Loss};
        let dance: Vec<Sample<f64>> = data.dance.iter().map(|s| to_sample(s).0).collect();
        let pairs = Corrected::new(dance.as_slice(), truth.accel, truth.mag);
        let mut found = String::new();
        for (name, loss) in [
            ("least squares", Loss::LeastSquares),
            ("robust", DipOptions::<f64>::default().loss),
        ] {
            let options = DipOptions {
                loss,
                ..Default::default()
            };
            if let Ok(m) = fit_misalignment(&pairs, &options) {
                found += &format!(", {name} {:.3}°", m.angle.to_degrees());
            }
        }
        println!("    dip fit of the true calibration's pairs (identity expected){found}");
    }
    let unit = report.mag.fit.ellipsoid.mag_calibration();
    let scale = report.mag.fit.ellipsoid.field_scale();
    for (what, accel) in [("our", report.calibration.accel), ("true", truth.accel)] {
        let pairs = ecompass_core::fit::misalignment::Corrected::new(plain, accel, unit);
        if let Ok(m) =
            ecompass_core::fit::misalignment::fit_misalignment(&pairs, &Default::default())
        {
            let mag = m.mag_calibration(&unit, scale);
            println!(
                "    plain dip fit with {what} accel: {:.3}° (angle {:.2}°)",
                score(poses, Calibration::new(accel, mag)).0,
                m.angle_deg()
            );
        }
    }
    if let Some(inv) = unit.matrix().try_inverse() {
        if let Ok(r) = nearest_rotation(&(truth.mag.matrix() * inv)) {
            let m = MagCalibration::from_parts(&(r * unit.matrix()), &unit.offset());
            println!(
                "    our ellipsoid + true rotation, true accel: {:.3}°, our accel: {:.3}°; our rotation is {:.3}° off",
                score(poses, Calibration::new(truth.accel, m)).0,
                score(poses, Calibration::new(report.calibration.accel, m)).0,
                rotation_angle(&(report.calibration.mag.matrix() * inv * r.transpose())).to_degrees()
            );
        }
    }
    println!("{report}");
}

/// A session scenario: positions and rotation, every method.
fn session_row(name: &str, seeds: u64) -> Row {
    let mut row = Row::new(name);
    let (mut floors, mut seed_scores) = (Vec::new(), Vec::new());
    let (mut streamed_scores, mut host_scores) = (Vec::new(), Vec::new());
    for seed in 1..=seeds {
        let mut data = scenario(name, seed).generate();
        if name == "continuous-slow-mag" {
            data.hold_mag(SLOW_MAG);
        }
        let truth = score(&data.test_poses, truth_of(&data.truth));
        let floor = score(&data.test_poses, six_face_floor(&data));
        row.truth.push(truth);
        floors.push(floor);
        let samples = session_samples(&data);
        seed_scores.push(seed_method(&data, &samples));
        let result = calibrate(
            AccelInput::Fit(samples.as_slice()),
            samples.as_slice(),
            &SessionOptions::default(),
        );
        if verbose() {
            if let Ok(report) = &result {
                let plain: Vec<Sample<f64>> = samples.iter().map(|(s, _)| *s).collect();
                diagnostics(&data, report, &plain, seed);
            }
        }
        let ours = result
            .ok()
            .filter(|r| r.verdict.accepted())
            .map(|r| score(&data.test_poses, r.calibration));
        row.push_ours(ours);
        let mut calibrator: Calibrator<f64> = Calibrator::new(SessionOptions::default());
        for r in &samples {
            calibrator.push_recorded(r);
        }
        let stream = calibrator.finish();
        if verbose() {
            if let Ok(report) = &stream {
                let plain: Vec<Sample<f64>> = samples.iter().map(|(s, _)| *s).collect();
                println!("  streamed ({} blocks replaced):", calibrator.replaced());
                diagnostics(&data, report, &plain, seed);
            }
        }
        let streamed = stream
            .as_ref()
            .ok()
            .filter(|r| r.verdict.accepted())
            .map(|r| score(&data.test_poses, r.calibration));
        streamed_scores.push(streamed);
        let mut host: Box<Calibrator<f64, 4096>> =
            Box::new(Calibrator::new(SessionOptions::default()));
        for r in &samples {
            host.push_recorded(r);
        }
        host_scores.push(
            host.finish()
                .ok()
                .filter(|r| r.verdict.accepted())
                .map(|r| score(&data.test_poses, r.calibration)),
        );
        if verbose() {
            println!(
                "  {name} seed {seed}: truth {:.3}°, floor {:.3}°, ours {}, streamed {}",
                truth.0,
                floor.0,
                ours.map_or("refused".to_string(), |v| format!("{:.3}°", v.0)),
                match &stream {
                    Ok(r) if r.verdict.accepted() =>
                        format!("{:.3}°", streamed.map_or(0.0, |v| v.0)),
                    Ok(r) => format!("refused: {}", r.verdict),
                    Err(e) => format!("failed: {e}"),
                }
            );
        }
    }
    row.streamed = Some(streamed_scores);
    row.streamed_host = Some(host_scores);
    row.floor = Some(floors);
    row.seed_method = Some(seed_scores);
    row
}

/// Survey shots: 2 s at 50 Hz held by a steady hand (as in the alignment tests).
fn shot_options() -> ShotOptions {
    ShotOptions {
        samples: 100,
        rate_hz: 50.0,
        tremor: Some(Tremor::hand()),
    }
}

/// A static shot: the mean readings of a pose, and the accelerometer's per-axis spread.
fn to_shot(pose: &TestPose) -> Shot<f64> {
    let n = pose.samples.len() as f64;
    let mean = |f: fn(&ecompass_sim::Sample) -> [i16; 3]| {
        pose.samples.iter().fold(Vector3::zeros(), |acc, s| {
            acc + Vector3::from(f(s).map(f64::from))
        }) / n
    };
    let accel = mean(|s| s.accel);
    let var = pose.samples.iter().fold(Vector3::zeros(), |acc, s| {
        let d = Vector3::from(s.accel.map(f64::from)) - accel;
        acc + d.component_mul(&d)
    }) / n;
    Shot {
        accel,
        accel_std: var.map(f64::sqrt),
        mag: mean(|s| s.mag),
        count: pose.samples.len(),
        run: None,
    }
}

/// `calibration` turned by the rotation that best maps its accelerometer frame onto the true
/// one: the body rotation that shots without runs cannot show, removed (as the alignment tests
/// score them). Also returns that rotation's angle, degrees.
fn frame_removed(
    truth: &Calibration<f64>,
    calibration: &Calibration<f64>,
) -> Option<(Calibration<f64>, f64)> {
    let inv = calibration.accel.matrix().try_inverse()?;
    let g = nearest_rotation(&(truth.accel.matrix() * inv)).ok()?;
    let turned = Calibration::new(
        AccelCalibration::from_parts(
            &(g * calibration.accel.matrix()),
            &(g * calibration.accel.offset()),
        ),
        MagCalibration::from_parts(&(g * calibration.mag.matrix()), &calibration.mag.offset()),
    );
    Some((turned, rotation_angle(&g).to_degrees()))
}

/// Number of static shots in the shots row.
const SHOTS: usize = 24;

/// The clean scenario's device, 24 static shots at uniformly random orientations (no runs,
/// no six positions), calibrated by `calibrate_shots`; scored after removing the body rotation.
fn shots_row(seeds: u64) -> Row {
    let mut row = Row::new(&format!(
        "shots: {SHOTS} at random orientations, no runs (heading error after removing the body rotation)"
    ));
    let mut frame_errors = Vec::new();
    for seed in 1..=seeds {
        let mut sim = Scenario::clean(seed).simulator();
        let mut rng = Rng::new(seed ^ 0x5_4075);
        let poses: Vec<TruePose> = (0..SHOTS).map(|_| TruePose::uniform(&mut rng)).collect();
        let shots: Vec<Shot<f64>> = sim
            .static_poses(&poses, &shot_options())
            .iter()
            .map(to_shot)
            .collect();
        let test_poses = sim.test_poses(&TestPoseOptions::default());
        let truth = truth_of(&sim.truth());
        row.truth.push(score(&test_poses, truth));
        let result = calibrate_shots(shots.as_slice(), &ShotFitOptions::default());
        let ours = match &result {
            Ok(r) if r.verdict.accepted() => frame_removed(&truth, &r.calibration),
            _ => None,
        };
        if let Some((_, angle)) = ours {
            frame_errors.push(angle);
        }
        let ours = ours.map(|(calibration, _)| score(&test_poses, calibration));
        row.push_ours(ours);
        if verbose() {
            match &result {
                Ok(r) => println!("{r}"),
                Err(e) => println!("  shots seed {seed}: {e}"),
            }
            println!(
                "  shots seed {seed}: truth {:.3}°, ours {}",
                row.truth.last().map_or(f64::NAN, |v| v.0),
                ours.map_or("refused".to_string(), |v| format!("{:.3}°", v.0))
            );
        }
    }
    frame_errors.sort_by(f64::total_cmp);
    if let (Some(lo), Some(hi)) = (frame_errors.first(), frame_errors.last()) {
        row.other = format!(
            "body rotation removed: {lo:.2}-{hi:.2}° (median {:.2}°)",
            frame_errors[frame_errors.len() / 2]
        );
    }
    row
}

/// The continuous scenario's rotation alone (no six positions, no pause, white jitter and
/// smooth hand accelerations on every sample), through `calibrate`; scored, as the shots are,
/// after removing the body rotation the tumble cannot show.
fn tumble_row(seeds: u64, step: usize) -> Row {
    let mut row = Row::new(&if step == 1 {
        "tumble: the continuous rotation alone, no positions (heading error after removing the body rotation)".to_string()
    } else {
        format!(
            "tumble at {} Hz: the same, every {step}th sample ({} in all)",
            50 / step,
            3000 / step
        )
    });
    let rate = 50.0 / step as f64;
    let options = SessionOptions::for_rate(rate);
    let (mut estimates, mut streamed_estimates) = (Vec::new(), Vec::new());
    let (mut streamed, mut streamed_host) = (Vec::new(), Vec::new());
    let mut streamed_refused = 0;
    for seed in 1..=seeds {
        let data = Scenario::continuous(seed, 0.03).generate();
        let truth = truth_of(&data.truth);
        row.truth.push(score(&data.test_poses, truth));
        let tumble: Vec<(Sample<f64>, Option<Position>)> =
            data.dance.iter().step_by(step).map(to_sample).collect();
        let result = calibrate(
            AccelInput::Fit(tumble.as_slice()),
            tumble.as_slice(),
            &options,
        );
        let scored = |report: &Report<f64>| {
            frame_removed(&truth, &report.calibration)
                .map(|(calibration, _)| score(&data.test_poses, calibration))
        };
        let ours = match &result {
            Ok(r) if r.verdict.accepted() => {
                estimates.push(r.quality.heading_uncertainty.to_degrees());
                scored(r)
            }
            _ => None,
        };
        row.push_ours(ours);
        let mut small: Calibrator<f64> = Calibrator::new(options);
        let mut host: Box<Calibrator<f64, 4096>> = Box::new(Calibrator::new(options));
        for r in &tumble {
            small.push_recorded(r);
            host.push_recorded(r);
        }
        let accepted = |r: Result<Report<f64>, _>| r.ok().filter(|r| r.verdict.accepted());
        streamed.push(accepted(small.finish()).and_then(|r| scored(&r)));
        let host = accepted(host.finish());
        if let Some(r) = &host {
            streamed_estimates.push(r.quality.heading_uncertainty.to_degrees());
        } else {
            streamed_refused += 1;
        }
        streamed_host.push(host.and_then(|r| scored(&r)));
        if verbose() {
            match &result {
                Ok(r) => println!("{r}"),
                Err(e) => println!("  tumble seed {seed}: {e}"),
            }
        }
    }
    row.streamed = Some(streamed);
    row.streamed_host = Some(streamed_host);
    let host_estimates = if streamed_estimates.is_empty() {
        String::new()
    } else {
        format!("{}°, ", range(&mut streamed_estimates, 2))
    };
    row.other = format!(
        "the report's own heading uncertainty: {}° (4096 blocks: {host_estimates}refused {streamed_refused} of {seeds})",
        range(&mut estimates, 2),
    );
    row
}

/// RMS of `|M|/mean − 1` over `samples` after `mag`, per cent.
fn field_spread(samples: &[Sample<f64>], mag: &MagCalibration<f64>) -> f64 {
    let norms: Vec<f64> = samples.iter().map(|s| mag.apply(&s.mag).norm()).collect();
    let mean = norms.iter().sum::<f64>() / norms.len() as f64;
    let ratios: Vec<f64> = norms.iter().map(|n| n / mean - 1.0).collect();
    rms(&ratios) * 100.0
}

/// "min-max (median)" of `values`.
fn range(values: &mut [f64], digits: usize) -> String {
    values.sort_by(f64::total_cmp);
    match (values.first(), values.last()) {
        (Some(lo), Some(hi)) => format!(
            "{lo:.digits$}-{hi:.digits$} (median {:.digits$})",
            values[values.len() / 2]
        ),
        _ => "—".into(),
    }
}

/// The clean scenario's rotation with its accelerometer columns absent (NaN), the
/// accelerometer calibration given as the truth: hard and soft iron only, no misalignment.
fn mag_only_row(seeds: u64) -> Row {
    let mut row = Row::new(
        "magnetometer only: the clean rotation without accelerometer columns, accelerometer given as the truth, misalignment not estimated (seed method: its plain ellipsoid)",
    );
    let mut seed_scores = Vec::new();
    let (mut truth_spread, mut seed_spread, mut our_spread) = (Vec::new(), Vec::new(), Vec::new());
    for seed in 1..=seeds {
        let data = Scenario::clean(seed).generate();
        let truth = truth_of(&data.truth);
        let samples: Vec<Sample<f64>> = data
            .dance
            .iter()
            .map(|s| Sample {
                accel: Vector3::repeat(f64::NAN),
                ..to_sample(s).0
            })
            .collect();
        row.truth.push(score(&data.test_poses, truth));
        truth_spread.push(field_spread(&samples, &truth.mag));
        // The seed's magnetometer half (its accelerometer half needs the positions).
        let plain = mag_plain_ellipsoid(samples.as_slice(), 1.0).ok();
        seed_scores.push(plain.map(|m| score(&data.test_poses, Calibration::new(truth.accel, m))));
        if let Some(m) = plain {
            seed_spread.push(field_spread(&samples, &m));
        }
        let result = calibrate(
            AccelInput::<[Sample<f64>], f64>::Given(truth.accel),
            samples.as_slice(),
            &SessionOptions::default(),
        );
        let ours = result.ok().filter(|r| r.verdict.accepted());
        if let Some(r) = &ours {
            our_spread.push(field_spread(&samples, &r.calibration.mag));
            if verbose() {
                println!("{r}");
            }
        }
        row.push_ours(ours.map(|r| score(&data.test_poses, r.calibration)));
    }
    row.seed_method = Some(seed_scores);
    row.other = format!(
        "\\|M\\| spread, % RMS: true {}, seed {}, ecompass {}",
        range(&mut truth_spread, 2),
        range(&mut seed_spread, 2),
        range(&mut our_spread, 2)
    );
    row
}

/// `data` as recorded by a magnetometer read through `map`.
fn mag_mapped(data: &ScenarioData, map: AxisMap) -> ScenarioData {
    let remap = |samples: &[ecompass_sim::Sample]| -> Vec<ecompass_sim::Sample> {
        samples
            .iter()
            .map(|s| ecompass_sim::Sample {
                mag: map.apply_array(&s.mag),
                ..*s
            })
            .collect()
    };
    ScenarioData {
        positions: remap(&data.positions),
        dance: remap(&data.dance),
        test_poses: data
            .test_poses
            .iter()
            .map(|p| TestPose {
                truth: p.truth,
                samples: remap(&p.samples),
            })
            .collect(),
        truth: data.truth.clone(),
    }
}

/// The clean scenario recorded with the magnetometer's y (odd seeds) or z (even seeds) sign
/// flipped, test poses included: the axis search on our first fit, then the session refitted
/// with the map found (and the test poses read through it).
fn flipped_row(seeds: u64) -> Row {
    let mut row = Row::new(
        "clean, magnetometer y (odd seeds) or z (even seeds) flipped: axis search, then refit with the map found",
    );
    let (mut floors, mut seed_scores) = (Vec::new(), Vec::new());
    let (mut first_refused, mut right) = (0, 0);
    for seed in 1..=seeds {
        let data = Scenario::clean(seed).generate();
        row.truth
            .push(score(&data.test_poses, truth_of(&data.truth)));
        floors.push(score(&data.test_poses, six_face_floor(&data)));
        let flip = if seed % 2 == 1 { "+x-y+z" } else { "+x+y-z" };
        let flip = AxisMap::parse_mirrored(flip).expect("a signed permutation");
        let recorded = mag_mapped(&data, flip);
        let samples = session_samples(&recorded);
        // The seed's method has no axis search: it calibrates the data as recorded.
        seed_scores.push(seed_method(&recorded, &samples));
        let first = calibrate(
            AccelInput::Fit(samples.as_slice()),
            samples.as_slice(),
            &SessionOptions::default(),
        );
        let found = first.ok().and_then(|report| {
            if !report.verdict.accepted() {
                first_refused += 1;
            }
            let plain: Vec<Sample<f64>> = samples.iter().map(|(s, _)| *s).collect();
            let unit = report.mag.fit.ellipsoid.mag_calibration();
            rank_mag_axes(plain.as_slice(), &report.calibration.accel, &unit)
        });
        let ours = found.and_then(|[best, _]| {
            if flip.then(best.map) == AxisMap::IDENTITY {
                right += 1;
            }
            let fixed = mag_mapped(&recorded, best.map);
            let samples = session_samples(&fixed);
            calibrate(
                AccelInput::Fit(samples.as_slice()),
                samples.as_slice(),
                &SessionOptions::default(),
            )
            .ok()
            .filter(|r| r.verdict.accepted())
            .map(|r| score(&fixed.test_poses, r.calibration))
        });
        row.push_ours(ours);
        if verbose() {
            println!(
                "  flipped {flip} seed {seed}: map found {}, ours {}",
                found.map_or("none".to_string(), |[best, _]| best.map.to_string()),
                ours.map_or("refused".to_string(), |v| format!("{:.3}°", v.0))
            );
        }
    }
    row.floor = Some(floors);
    row.seed_method = Some(seed_scores);
    row.other = format!(
        "right map found {right} of {seeds}; the flipped recording refused {first_refused} of {seeds} before the search"
    );
    row
}

/// Row names on the command line: the session scenarios, then the other recording shapes.
const SCENARIOS: [&str; 14] = [
    "clean",
    "placement",
    "harsh",
    "continuous",
    "continuous-jitter",
    "continuous-placement",
    "continuous-white",
    "continuous-white-placement",
    "continuous-slow-mag",
    "tumble",
    "tumble-5hz",
    "shots",
    "mag-only",
    "flipped-axis",
];

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let seeds: u64 = args.iter().find_map(|a| a.parse().ok()).unwrap_or(10);
    let chosen: Vec<&str> = SCENARIOS
        .iter()
        .copied()
        .filter(|n| args.iter().any(|a| a == n))
        .collect();
    let names = if chosen.is_empty() {
        SCENARIOS.to_vec()
    } else {
        chosen
    };
    println!("Heading error over {seeds} seeds per scenario (RMS of per-pose mean error, range over seeds):\n");
    println!("| scenario | true parameters | six-face floor | seed method as printed | ecompass (accepted runs) | worst ecompass / floor | refused | streaming Calibrator (256 blocks) | streaming Calibrator (4096 blocks, as the CLI) | other |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let started = Instant::now();
    for name in names {
        let row = match name {
            "tumble" => tumble_row(seeds, 1),
            "tumble-5hz" => tumble_row(seeds, 10),
            "shots" => shots_row(seeds),
            "mag-only" => mag_only_row(seeds),
            "flipped-axis" => flipped_row(seeds),
            session => session_row(session, seeds),
        };
        row.print(seeds);
    }
    println!("\n({:.1} s)", started.elapsed().as_secs_f64());
}
