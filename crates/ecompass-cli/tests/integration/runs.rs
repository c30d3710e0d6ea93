//! Roll runs from the command line: a survey-style file of 24 static shots (two roll runs of
//! eight, eight free orientations, no six positions) from a device whose sensors sit 2° off its
//! axes. `fit` aligns the body axes to the runs.

use ecompass_core::{Calibration, Compass, Vector3};
use ecompass_sim::{
    angle_diff_deg, circular_mean_deg, rms, Rng, SensorParams, ShotOptions, Simulator, TestPose,
    TestPoseOptions, Tremor, TruePose,
};
use std::fmt::Write as _;
use std::process::Command;

/// Rotation of `deg` degrees about a unit axis, row-major.
fn rotation(axis: [f64; 3], deg: f64) -> [[f64; 3]; 3] {
    let m = nalgebra::Rotation3::from_axis_angle(
        &nalgebra::Unit::new_normalize(Vector3::from(axis)),
        deg.to_radians(),
    );
    let m = m.matrix();
    [0, 1, 2].map(|i| [0, 1, 2].map(|j| m[(i, j)]))
}

fn mean(samples: &[ecompass_sim::Sample], f: fn(&ecompass_sim::Sample) -> [i16; 3]) -> [f64; 3] {
    let n = samples.len() as f64;
    samples.iter().fold([0.0; 3], |acc, s| {
        let v = f(s);
        [0, 1, 2].map(|i| acc[i] + f64::from(v[i]) / n)
    })
}

fn heading_rms(poses: &[TestPose], calibration: Calibration<f64>) -> f64 {
    let compass = Compass::new(calibration);
    let errors: Vec<f64> = poses
        .iter()
        .map(|pose| {
            let h: Vec<f64> = pose
                .samples
                .iter()
                .filter_map(|s| {
                    let a = Vector3::from(s.accel.map(f64::from));
                    let m = Vector3::from(s.mag.map(f64::from));
                    compass.attitude(&a, &m).ok().map(|x| x.heading_deg())
                })
                .collect();
            angle_diff_deg(circular_mean_deg(&h), pose.truth.heading_deg)
        })
        .collect();
    rms(&errors)
}

#[test]
fn survey_shots_with_roll_runs_align_the_body_axes() {
    let mut params = SensorParams::lsm303agr_like(&mut Rng::new(11));
    params.accel.misalignment = rotation([0.3, -0.8, 0.5], 2.0);
    let mut sim = Simulator::new(params, 11);
    let opts = ShotOptions {
        samples: 100,
        rate_hz: 50.0,
        tremor: Some(Tremor::hand()),
    };
    let mut shots: Vec<(TestPose, &str)> = Vec::new();
    shots.extend(
        sim.roll_run(8, 25.0, 40.0, &opts)
            .into_iter()
            .map(|p| (p, "a")),
    );
    shots.extend(
        sim.roll_run(8, -35.0, 230.0, &opts)
            .into_iter()
            .map(|p| (p, "b")),
    );
    let free = [
        (0.0, 60.0, 10.0),
        (150.0, -50.0, 100.0),
        (-100.0, 15.0, 200.0),
        (80.0, -20.0, 300.0),
        (180.0, 10.0, 45.0),
        (-45.0, -70.0, 135.0),
        (120.0, 40.0, 250.0),
        (-160.0, -30.0, 330.0),
    ]
    .map(|(r, p, h)| TruePose::new(r, p, h));
    shots.extend(sim.static_poses(&free, &opts).into_iter().map(|p| (p, "")));
    let test_poses = sim.test_poses(&TestPoseOptions::default());

    let dir = std::env::temp_dir().join(format!("ecompass-runs-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let write = |name: &str, with_runs: bool| {
        let mut csv = String::from("ax,ay,az,mx,my,mz,run\n");
        for (pose, run) in &shots {
            let a = mean(&pose.samples, |s| s.accel);
            let m = mean(&pose.samples, |s| s.mag);
            let run = if with_runs { *run } else { "" };
            writeln!(
                csv,
                "{},{},{},{},{},{},{run}",
                a[0], a[1], a[2], m[0], m[1], m[2]
            )
            .unwrap();
        }
        let path = dir.join(name);
        std::fs::write(&path, csv).unwrap();
        path
    };
    let with_runs = write("shots.csv", true);
    let cal = dir.join("cal.json");
    let out = Command::new(env!("CARGO_BIN_EXE_ecompass-cli"))
        .args(["fit", "--shots", "--mag"])
        .arg(&with_runs)
        .arg("-o")
        .arg(&cal)
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{report}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("{report}");
    let aligned = ecompass_cli::calfile::read(&cal).unwrap().calibration();
    let ours = heading_rms(&test_poses, aligned);
    let t = sim.truth();
    let truth = Calibration::new(
        ecompass_core::AccelCalibration::new(t.accel_matrix, t.accel_offset),
        ecompass_core::MagCalibration::new(t.mag_matrix, t.mag_offset),
    );
    let floor = heading_rms(&test_poses, truth);
    eprintln!("test-pose heading RMS with the runs {ours:.3}°, true parameters {floor:.3}°");
    // Measured 0.137° (this device, seed 11); 0.123-0.177° over simulator seeds 1-7 and 11.
    // Limit ~1.7× the worst seed.
    assert!(ours <= 0.3, "{ours}° RMS after aligning to the runs");

    // Without the run labels the same shots cannot pin the body axes: calibrated in the
    // sensors' own axes, with that limitation and its remedy stated (exit 0). No `--shots`:
    // a file without times whose orientation jumps from row to row is recognised as shots.
    let without = write("free.csv", false);
    let out = Command::new(env!("CARGO_BIN_EXE_ecompass-cli"))
        .args(["fit", "--mag"])
        .arg(&without)
        .arg("-o")
        .arg(dir.join("free.json"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("free.json")).unwrap()).unwrap();
    let limitations = json["quality"]["limitations"].to_string();
    assert!(
        limitations.contains("no six positions and no roll runs")
            && limitations.contains("roll runs to remove this"),
        "{limitations}"
    );
    assert!(stdout.contains("shots"), "{stdout}");
    std::fs::remove_dir_all(&dir).unwrap();
}
