//! `fit` on a recording whose magnetometer axis map is wrong: refused with the map that makes
//! the dip constant named, or refitted with it under `--auto-axes`, scored against the
//! simulator's truth.

use ecompass_core::{AxisMap, Compass, Vector3};
use ecompass_sim::{angle_diff_deg, circular_mean_deg, rms, Scenario};
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::Command;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ecompass-axes-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn a_flipped_magnetometer_z_is_named_and_fixed_by_auto_axes() {
    let scenario = Scenario::clean(5);
    let data = scenario.generate();
    // The contested LSM303AGR sign: the magnetometer's z recorded negated.
    let wrong = AxisMap::parse_mirrored("+x+y-z").unwrap();
    let mut csv = String::from("t,ax,ay,az,mx,my,mz,position\n");
    for s in data.positions.iter().chain(&data.dance) {
        let m = wrong.apply_array(&s.mag.map(i32::from));
        let p = s.position.map_or(String::new(), |p| p.to_string());
        writeln!(
            csv,
            "{},{},{},{},{},{},{},{p}",
            s.t, s.accel[0], s.accel[1], s.accel[2], m[0], m[1], m[2]
        )
        .unwrap();
    }
    let dir = temp_dir("flip");
    let input = dir.join("session.csv");
    std::fs::write(&input, csv).unwrap();
    let run = |extra: &[&str], out: &str| {
        Command::new(env!("CARGO_BIN_EXE_ecompass-cli"))
            .args(["fit", "--accel"])
            .arg(&input)
            .arg("--mag")
            .arg(&input)
            .arg("-o")
            .arg(dir.join(out))
            .args(extra)
            .output()
            .unwrap()
    };

    let refused = run(&[], "plain.json");
    let text = String::from_utf8_lossy(&refused.stdout);
    assert!(!refused.status.success(), "{text}");
    assert!(!dir.join("plain.json").exists());
    assert!(text.contains("rerun with --mag-axes=+x+y-z"), "{text}");

    let fixed = run(&["--auto-axes"], "auto.json");
    let text = String::from_utf8_lossy(&fixed.stdout);
    assert!(
        fixed.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&fixed.stderr)
    );
    assert!(text.contains("refitted with --mag-axes=+x+y-z"), "{text}");
    let file = ecompass_cli::calfile::read(&dir.join("auto.json")).unwrap();
    assert_eq!(file.axes.as_ref().map(|a| a.mag.as_str()), Some("+x+y-z"));

    // Scored on the simulator's test poses, their magnetometer recorded the same wrong way and
    // mapped back by the calibration's own map.
    let compass = Compass::new(file.calibration());
    let map = AxisMap::parse_mirrored("+x+y-z").unwrap();
    let errors: Vec<f64> = data
        .test_poses
        .iter()
        .map(|pose| {
            let headings: Vec<f64> = pose
                .samples
                .iter()
                .filter_map(|s| {
                    let a = Vector3::from(s.accel.map(f64::from));
                    let recorded = wrong.apply(&Vector3::from(s.mag.map(f64::from)));
                    compass
                        .attitude(&a, &map.apply(&recorded))
                        .ok()
                        .map(|x| x.heading_deg())
                })
                .collect();
            angle_diff_deg(circular_mean_deg(&headings), pose.truth.heading_deg)
        })
        .collect();
    let e = rms(&errors);
    println!("after --auto-axes: {e:.3}° RMS on the test poses");
    // Measured 0.19° (the clean scenario with the right map gives 0.12-0.19°); limit 2×.
    assert!(e < 0.4, "{e:.3}°");
    std::fs::remove_dir_all(&dir).ok();
}
