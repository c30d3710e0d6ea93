//! Recordings shaped unlike the simulator's sessions, through the binary: a continuous
//! hand-held tumble with no six positions and no pause (the sensors' own axes, a limitation
//! stated), with and without a flipped magnetometer axis.

use crate::common::{cli, s, Tmp};
use ecompass_sim::Scenario;
use std::fmt::Write;

/// The rotation of `Scenario::continuous(seed, 0.03)` alone as raw counts (`t,ax,…,mz`), with
/// the magnetometer's y negated when `flip_y`.
fn tumble_csv(seed: u64, flip_y: bool) -> String {
    let data = Scenario::continuous(seed, 0.03).generate();
    let mut csv = String::from("t,ax,ay,az,mx,my,mz\n");
    for r in &data.dance {
        let my = if flip_y { -r.mag[1] } else { r.mag[1] };
        let (a, m) = (r.accel, r.mag);
        writeln!(
            csv,
            "{:.3},{},{},{},{},{my},{}",
            r.t, a[0], a[1], a[2], m[0], m[2]
        )
        .unwrap();
    }
    csv
}

#[test]
fn a_continuous_tumble_is_calibrated_in_the_sensor_axes() {
    let dir = Tmp::new("tumble");
    let input = dir.write("tumble.csv", tumble_csv(2, false));
    let out = dir.path("cal.json");
    let o = cli(&[
        "fit",
        "--accel",
        s(&input),
        "--mag",
        s(&input),
        "--json",
        "-o",
        s(&out),
    ]);
    assert_eq!(o.code, Some(0), "{o:#?}");
    let json: serde_json::Value = serde_json::from_str(&o.stdout).unwrap();
    let limitations = json["limitations"].as_array().expect("limitations");
    assert!(
        limitations
            .iter()
            .any(|l| l.as_str().is_some_and(|l| l.contains("sensors' own axes"))),
        "{limitations:?}"
    );
    let accel = &json["accel"];
    assert!(
        accel["method"]
            .as_str()
            .unwrap()
            .contains("sphere fit only"),
        "{json}"
    );
    // No still pose: the |A| error is the quasi-static blocks' (measured 30.3 mg: the hand's
    // 0.03 g), not a zero over no poses.
    let rms = accel["magnitude_rms_mg"].as_f64().unwrap();
    assert!((20.0..=45.0).contains(&rms), "{rms} mg");
    assert!(out.is_file());
}

#[test]
fn a_tumble_with_a_flipped_magnetometer_axis_names_the_map_and_auto_axes_applies_it() {
    let dir = Tmp::new("tumble-flip");
    let input = dir.write("flipped.csv", tumble_csv(1, true));
    let out = dir.path("cal.json");
    let fit = |extra: &[&str]| {
        let mut args = vec![
            "fit",
            "--accel",
            s(&input),
            "--mag",
            s(&input),
            "-o",
            s(&out),
        ];
        args.extend_from_slice(extra);
        cli(&args)
    };
    let refused = fit(&[]);
    assert_eq!(refused.code, Some(1), "{refused:#?}");
    assert!(refused.stdout.contains("--mag-axes=+x-y+z"), "{refused:#?}");
    assert!(!out.exists());
    let fixed = fit(&["--auto-axes"]);
    assert_eq!(fixed.code, Some(0), "{fixed:#?}");
    assert!(
        fixed.stdout.contains("verdict: ACCEPTED"),
        "{}",
        fixed.stdout
    );
    assert!(out.is_file());
}
