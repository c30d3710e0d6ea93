//! Accuracy benchmark: heading error on the simulator's true test poses after calibrating
//! seeded simulated sessions with (a) the simulator's true parameters, (b) the seed paper's
//! method as printed (eq. 6 + a plain ellipsoid, no misalignment), (c) this crate's session.
//!
//! `cargo bench -p ecompass-core --bench accuracy` (add `-- SEEDS` to change the seed count).
//!
//! Score: RMS over the 36 test poses (|roll|, |pitch| ≤ 35°) of the error of the per-pose mean
//! heading; every method is scored by the same plain compass (no disturbance check), so spikes
//! in the harsh test poses count against all three alike.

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

fn main() {
    let seeds: u64 = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(10);
    println!("Heading error over {seeds} seeds per scenario (RMS of per-pose mean error, range over seeds):\n");
    println!("| scenario | true parameters | seed method as printed | ecompass (accepted runs) | refused |");
    println!("|---|---|---|---|---|");
    let started = Instant::now();
    for name in ["clean", "placement", "harsh"] {
        let mut row = Row {
            truth: Vec::new(),
            seed_method: Vec::new(),
            ours: Vec::new(),
            refused: 0,
        };
        for seed in 1..=seeds {
            let scenario = match name {
                "clean" => Scenario::clean(seed),
                "placement" => Scenario::placement(seed),
                _ => Scenario::harsh(seed),
            };
            let data = scenario.generate();
            let t = &data.truth;
            row.truth.push(score(
                &data,
                Calibration::new(
                    AccelCalibration::new(t.accel_matrix, t.accel_offset),
                    MagCalibration::new(t.mag_matrix, t.mag_offset),
                ),
            ));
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
            match calibrate(
                AccelInput::Fit(samples.as_slice()),
                samples.as_slice(),
                &Options::default(),
            ) {
                Ok(report) if report.verdict.accepted() => {
                    row.ours.push(Some(score(&data, report.calibration)))
                }
                _ => {
                    row.refused += 1;
                    row.ours.push(None);
                }
            }
        }
        let truth: Vec<Option<(f64, f64)>> = row.truth.iter().map(|v| Some(*v)).collect();
        println!(
            "| {name} | {} | {} | {} | {} of {seeds} |",
            summary(&truth),
            summary(&row.seed_method),
            summary(&row.ours),
            row.refused
        );
    }
    println!("\n({:.1} s)", started.elapsed().as_secs_f64());
}
