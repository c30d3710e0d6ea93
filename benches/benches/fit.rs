//! Calibration fits on the host (f64), at 1k, 10k, 100k and 300k samples, and the whole `fit`
//! command on a 300k-sample file.
//!
//! Data: the simulated device of the firmware test (`ecompass-sim`, scenario clean, seed 6).
//!
//! - `accel_eq6/N`: the accelerometer from six Table 1 positions of N/6 samples each:
//!   `AccelCalibrator::add` per sample, then `fit` (seed eq. 6).
//! - `mag_ellipsoid/N`: the magnetometer from the first N samples of a rotation dance:
//!   `ellipsoid::fit_auto` (model choice, robust geometric refinement).
//! - `session/N`: `fit::session::calibrate` of a whole session, the six positions (1100 samples
//!   with transitions) and a rotation dance, N samples in all (10k and up): accelerometer,
//!   ellipsoid, misalignment, quality.
//! - `calibrator_4096_still_tail/300k`: the streaming calibrator at the CLI's capacity over the
//!   six positions, 10 000 samples of the dance, then the device lying still to 300 000 samples.
//! - `fit_command/300k`: `ecompass-cli fit --accel positions.csv --mag rotation.csv -o
//!   calibration.json`, run in process through `ecompass_cli::run` (the binary's whole main):
//!   parse both CSV files (1100 + 300000 rows), fit, print the quality text, write the JSON.
//! - `read_samples/300k`: `ecompass_cli::samples::read_samples` of that 300k-row rotation file
//!   alone (as `fit --mag` reads it): the host input path, parse only.
//!
//! `cargo bench -p ecompass-benches --bench fit`; `ECOMPASS_BENCH_KEEP=1` keeps the CSV files
//! (their folder is printed) for the peer; short measurements (sample size 10, 2 s)
//! because the benchmark machine is shared.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use ecompass_cli::samples::{read_samples, ReadOptions};
use ecompass_core::fit::accel::AccelCalibrator;
use ecompass_core::fit::ellipsoid::{fit_auto, mag_of, FitOptions};
use ecompass_core::fit::session::{calibrate, AccelInput, Calibrator, SessionOptions};
use ecompass_core::fit::{Position, Sample};
use ecompass_core::Vector3;
use ecompass_sim::Scenario;
use std::hint::black_box;
use std::io::Write;
use std::path::Path;
use std::time::Duration;

const SEED: u64 = 6;
const RATE_HZ: f64 = 50.0;
const SIZES: [usize; 4] = [1_000, 10_000, 100_000, 300_000];

fn sample(s: &ecompass_sim::Sample) -> (Sample<f64>, Option<Position>) {
    (
        Sample {
            accel: Vector3::from(s.accel.map(f64::from)),
            mag: Vector3::from(s.mag.map(f64::from)),
        },
        s.position.and_then(Position::from_number),
    )
}

/// Six positions of `per_position` samples each, no transitions.
fn positions(per_position: usize) -> Vec<(Sample<f64>, Option<Position>)> {
    let mut scenario = Scenario::clean(SEED);
    scenario.positions.samples_per_position = per_position;
    scenario.positions.transition_s = 0.0;
    let mut sim = scenario.simulator();
    sim.six_positions(&scenario.positions)
        .iter()
        .map(sample)
        .filter(|(_, p)| p.is_some())
        .collect()
}

/// The default six positions (with transitions), then a dance of at least `dance` samples.
fn session(dance: usize) -> (Vec<ecompass_sim::Sample>, Vec<ecompass_sim::Sample>) {
    let mut scenario = Scenario::clean(SEED);
    scenario.dance.duration_s = (dance as f64 / RATE_HZ).ceil() + 1.0;
    let data = scenario.generate();
    (data.positions, data.dance)
}

/// `samples` pushed one at a time into a `Calibrator` of `N` blocks, then `finish`.
fn streamed<const N: usize>(
    samples: &[(Sample<f64>, Option<Position>)],
) -> ecompass_core::fit::session::Report<f64> {
    let mut calibrator: Box<Calibrator<f64, N>> =
        Box::new(Calibrator::new(SessionOptions::for_rate(RATE_HZ)));
    for r in samples {
        calibrator.push_recorded(r);
    }
    calibrator.finish().unwrap()
}

fn write_csv(path: &Path, rows: &[ecompass_sim::Sample]) {
    let mut out = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    writeln!(out, "t,ax,ay,az,mx,my,mz,position").unwrap();
    for s in rows {
        let [ax, ay, az] = s.accel;
        let [mx, my, mz] = s.mag;
        let p = s.position.map_or(String::new(), |p| p.to_string());
        writeln!(out, "{:.3},{ax},{ay},{az},{mx},{my},{mz},{p}", s.t).unwrap();
    }
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("fit");
    group.sample_size(10);

    for n in SIZES {
        let data = positions(n / 6);
        group.bench_with_input(BenchmarkId::new("accel_eq6", n), &data, |b, data| {
            b.iter(|| {
                let mut calibrator: AccelCalibrator<f64> = AccelCalibrator::new();
                for (s, p) in data {
                    if let Some(p) = p {
                        calibrator.add(*p, &s.accel).unwrap();
                    }
                }
                black_box(calibrator.fit().unwrap())
            })
        });
    }

    let (six, dance) = session(*SIZES.last().unwrap());
    let dance: Vec<Sample<f64>> = dance.iter().map(|s| sample(s).0).collect();
    for n in SIZES {
        let points = &dance[..n];
        group.bench_with_input(BenchmarkId::new("mag_ellipsoid", n), points, |b, points| {
            b.iter(|| black_box(fit_auto(&mag_of(points), &FitOptions::default()).unwrap()))
        });
    }

    let whole: Vec<(Sample<f64>, Option<Position>)> = six
        .iter()
        .map(sample)
        .chain(dance.iter().map(|s| (*s, None)))
        .collect();
    for n in SIZES.into_iter().filter(|n| *n >= 10_000) {
        let samples = &whole[..n];
        group.bench_with_input(BenchmarkId::new("session", n), samples, |b, samples| {
            b.iter(|| {
                black_box(
                    calibrate(
                        AccelInput::Fit(samples),
                        samples,
                        &SessionOptions::for_rate(RATE_HZ),
                    )
                    .unwrap(),
                )
            })
        });
    }

    // The streaming calibrator over the same sessions: every sample pushed, then `finish`, at
    // the firmware's capacity and at the command-line tool's.
    for n in SIZES.into_iter().filter(|n| *n >= 10_000) {
        let samples = &whole[..n];
        group.bench_with_input(
            BenchmarkId::new("calibrator_256", n),
            samples,
            |b, samples| b.iter(|| black_box(streamed::<256>(samples))),
        );
        group.bench_with_input(
            BenchmarkId::new("calibrator_4096", n),
            samples,
            |b, samples| b.iter(|| black_box(streamed::<4096>(samples))),
        );
    }

    // The same session with the device left lying still after 10 000 samples of the rotation
    // (a logger left running on the desk): one orientation cell takes nearly every block.
    let mut still_tail: Vec<(Sample<f64>, Option<Position>)> = whole[..six.len() + 10_000].to_vec();
    let rest = 300_000 - still_tail.len();
    let level = ecompass_sim::TruePose::new(0.0, 0.0, 30.0);
    let shot = ecompass_sim::ShotOptions {
        samples: rest,
        rate_hz: RATE_HZ,
        tremor: None,
    };
    for pose in Scenario::clean(SEED)
        .simulator()
        .static_poses(&[level], &shot)
    {
        still_tail.extend(pose.samples.iter().map(|s| (sample(s).0, None)));
    }
    group.bench_with_input(
        BenchmarkId::new("calibrator_4096_still_tail", still_tail.len()),
        &still_tail,
        |b, samples| b.iter(|| black_box(streamed::<4096>(samples))),
    );

    // The fit command on files: six positions, and a 300k-sample rotation.
    let dir = std::env::temp_dir().join(format!("ecompass-bench-fit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (six, dance) = session(300_000);
    write_csv(&dir.join("positions.csv"), &six);
    write_csv(&dir.join("rotation.csv"), &dance[..300_000]);
    let (positions_csv, rotation_csv, output) = (
        dir.join("positions.csv"),
        dir.join("rotation.csv"),
        dir.join("calibration.json"),
    );
    group.bench_function(BenchmarkId::new("fit_command", 300_000), |b| {
        b.iter(|| {
            let status = ecompass_cli::run([
                "ecompass-cli".as_ref(),
                "fit".as_ref(),
                "--accel".as_ref(),
                positions_csv.as_os_str(),
                "--mag".as_ref(),
                rotation_csv.as_os_str(),
                "-o".as_ref(),
                output.as_os_str(),
            ] as [&std::ffi::OsStr; 8]);
            assert_eq!(status, 0);
        })
    });
    let mag_options = ReadOptions {
        require_mag: true,
        ..ReadOptions::default()
    };
    group.bench_function(BenchmarkId::new("read_samples", 300_000), |b| {
        b.iter(|| {
            let recording = read_samples(&rotation_csv, &mag_options).unwrap();
            assert_eq!(recording.rows.len(), 300_000);
            black_box(recording)
        })
    });
    group.finish();
    // ECOMPASS_BENCH_KEEP=1 keeps the files, for the numpy peer (`benches/peer/numpy_peer.py`).
    if std::env::var_os("ECOMPASS_BENCH_KEEP").is_some() {
        eprintln!("kept {}", dir.display());
    } else {
        std::fs::remove_dir_all(&dir).ok();
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_secs(1));
    targets = bench
}
criterion_main!(benches);
