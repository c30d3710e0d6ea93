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
//! positions placed off.
//!
//! Score: RMS over the 36 test poses (|roll|, |pitch| ≤ 35°) of the error of the per-pose mean
//! heading; every method is scored by the same plain compass (no disturbance check), so spikes
//! in the harsh test poses count against all three alike.

use ecompass_core::fit::procrustes::Procrustes;
use ecompass_core::fit::seed::{accel_eq6, mag_plain_ellipsoid};
use ecompass_core::fit::session::{calibrate, AccelInput, Options};
use ecompass_core::fit::{Position, Sample};
use ecompass_core::{AccelCalibration, Calibration, Compass, MagCalibration, Vector3};
use ecompass_sim::{angle_diff_deg, circular_mean_deg, rms, Scenario, ScenarioData};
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
fn score(data: &ScenarioData, calibration: Calibration<f64>) -> (f64, f64) {
    let compass = Compass::new(Calibration {
        reference: None,
        ..calibration
    });
    let errors: Vec<f64> = data
        .test_poses
        .iter()
        .map(|pose| {
            let h: Vec<f64> = pose
                .samples
                .iter()
                .filter_map(|s| {
                    let (x, _) = to_sample(s);
                    compass
                        .update(&x.accel, &x.mag)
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

struct Row {
    truth: Vec<(f64, f64)>,
    floor: Vec<(f64, f64)>,
    seed_method: Vec<Option<(f64, f64)>>,
    ours: Vec<Option<(f64, f64)>>,
    refused: usize,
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
        other => panic!("unknown scenario {other}"),
    }
}

const SCENARIOS: [&str; 6] = [
    "clean",
    "placement",
    "harsh",
    "continuous",
    "continuous-jitter",
    "continuous-placement",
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
    println!("| scenario | true parameters | six-face floor | seed method as printed | ecompass (accepted runs) | worst ecompass / floor | refused |");
    println!("|---|---|---|---|---|---|---|");
    let started = Instant::now();
    for name in names {
        let mut row = Row {
            truth: Vec::new(),
            floor: Vec::new(),
            seed_method: Vec::new(),
            ours: Vec::new(),
            refused: 0,
        };
        for seed in 1..=seeds {
            let data = scenario(name, seed).generate();
            let t = &data.truth;
            row.truth.push(score(
                &data,
                Calibration::new(
                    AccelCalibration::new(t.accel_matrix, t.accel_offset),
                    MagCalibration::new(t.mag_matrix, t.mag_offset),
                ),
            ));
            row.floor.push(score(&data, six_face_floor(&data)));
            let samples: Vec<(Sample<f64>, Option<Position>)> = data
                .positions
                .iter()
                .chain(data.dance.iter())
                .map(to_sample)
                .collect();
            // (b) The seed's method as printed.
            let accel = accel_eq6(samples.iter().filter_map(|(s, p)| p.map(|p| (p, s.accel))));
            let plain: Vec<Sample<f64>> = samples.iter().map(|(s, _)| *s).collect();
            let mag = mag_plain_ellipsoid(plain.as_slice(), 1.0);
            row.seed_method.push(match (accel, mag) {
                (Ok(a), Ok(m)) => Some(score(&data, Calibration::new(a, m))),
                _ => None,
            });
            // (c) Ours.
            let plain: Vec<Sample<f64>> = samples.iter().map(|(s, _)| *s).collect();
            let result = calibrate(
                AccelInput::Fit(samples.as_slice()),
                samples.as_slice(),
                &Options::default(),
            );
            if std::env::var_os("ACCURACY_VERBOSE").is_some() {
                if let Ok(report) = &result {
                    let truth_accel = AccelCalibration::new(t.accel_matrix, t.accel_offset);
                    let truth_mag = MagCalibration::new(t.mag_matrix, t.mag_offset);
                    let ours_accel =
                        score(&data, Calibration::new(report.calibration.accel, truth_mag)).0;
                    let ours_mag =
                        score(&data, Calibration::new(truth_accel, report.calibration.mag)).0;
                    println!("  seed {seed}: our accel + true mag {ours_accel:.3}°, true accel + our mag {ours_mag:.3}°");
                    let unit = report.mag.fit.ellipsoid.mag_calibration();
                    let scale = report.mag.fit.ellipsoid.field_scale();
                    for (what, accel) in [("our", report.calibration.accel), ("true", truth_accel)]
                    {
                        let pairs = ecompass_core::fit::misalignment::Corrected::new(
                            plain.as_slice(),
                            accel,
                            unit,
                        );
                        if let Ok(m) = ecompass_core::fit::misalignment::fit_misalignment(
                            &pairs,
                            &Default::default(),
                        ) {
                            let mag = m.mag_calibration(&unit, scale);
                            println!(
                                "    plain dip fit with {what} accel: {:.3}° (angle {:.2}°)",
                                score(&data, Calibration::new(accel, mag)).0,
                                m.angle_deg()
                            );
                        }
                    }
                    if let Some(inv) = unit.matrix().try_inverse() {
                        if let Ok(r) = ecompass_core::fit::procrustes::nearest_rotation(
                            &(truth_mag.matrix() * inv),
                        ) {
                            let m =
                                MagCalibration::from_parts(&(r * unit.matrix()), &unit.offset());
                            println!("    our ellipsoid + true rotation, true accel: {:.3}°, our accel: {:.3}°; our rotation is {:.3}° off",
                                score(&data, Calibration::new(truth_accel, m)).0,
                                score(&data, Calibration::new(report.calibration.accel, m)).0,
                                ecompass_core::fit::procrustes::rotation_angle(&(report.calibration.mag.matrix() * inv * r.transpose())).to_degrees());
                        }
                    }
                    println!("{report}");
                }
            }
            match result {
                Ok(report) if report.verdict.accepted() => {
                    row.ours.push(Some(score(&data, report.calibration)))
                }
                _ => {
                    row.refused += 1;
                    row.ours.push(None);
                }
            }
            if std::env::var_os("ACCURACY_VERBOSE").is_some() {
                println!(
                    "  {name} seed {seed}: truth {:.3}°, floor {:.3}°, ours {}",
                    row.truth.last().map_or(f64::NAN, |v| v.0),
                    row.floor.last().map_or(f64::NAN, |v| v.0),
                    row.ours
                        .last()
                        .and_then(|v| *v)
                        .map_or("refused".to_string(), |v| format!("{:.3}°", v.0))
                );
            }
        }
        let some = |v: &[(f64, f64)]| v.iter().map(|x| Some(*x)).collect::<Vec<_>>();
        let worst_ratio = row
            .ours
            .iter()
            .zip(&row.floor)
            .filter_map(|(o, f)| o.map(|o| o.0 / f.0))
            .fold(0.0f64, f64::max);
        println!(
            "| {name} | {} | {} | {} | {} | {worst_ratio:.2} | {} of {seeds} |",
            summary(&some(&row.truth)),
            summary(&some(&row.floor)),
            summary(&row.seed_method),
            summary(&row.ours),
            row.refused
        );
    }
    println!("\n({:.1} s)", started.elapsed().as_secs_f64());
}
