//! Recordings shaped unlike the simulator's sessions, through the binary: a continuous
//! hand-held tumble with no six positions and no pause (the sensors' own axes, a limitation
//! stated), with and without a flipped magnetometer axis; survey shots logged with times.

use crate::common::{cli, s, shot_means, Outcome, Tmp};
use ecompass_sim::{Rng, Scenario, ScenarioData, ShotOptions, TruePose};
use std::fmt::Write;

/// The rotation of `Scenario::continuous(seed, 0.03)` alone as raw counts (`t,ax,…,mz`), with
/// the magnetometer's y negated when `flip_y`.
fn tumble_csv(seed: u64, flip_y: bool) -> String {
    tumble_csv_of(&Scenario::continuous(seed, 0.03).generate(), flip_y)
}

/// [`tumble_csv`] of a scenario's `data`.
fn tumble_csv_of(data: &ScenarioData, flip_y: bool) -> String {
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

/// 24 static shots (means of 2 s held by hand) at random orientations, no runs, as
/// `t,ax,…,mz` rows `interval` seconds apart.
fn timed_shots_csv(seed: u64, interval: f64) -> String {
    let mut sim = Scenario::clean(seed).simulator();
    let mut rng = Rng::new(seed);
    let poses: Vec<TruePose> = (0..24).map(|_| TruePose::uniform(&mut rng)).collect();
    let options = ShotOptions {
        samples: 100,
        rate_hz: 50.0,
        tremor: Some(ecompass_sim::Tremor::hand()),
    };
    let mut csv = String::from("t,ax,ay,az,mx,my,mz\n");
    for (k, shot) in sim.static_poses(&poses, &options).iter().enumerate() {
        let (a, m) = shot_means(shot);
        let t = k as f64 * interval;
        writeln!(
            csv,
            "{t},{},{},{},{},{},{}",
            a[0], a[1], a[2], m[0], m[1], m[2]
        )
        .unwrap();
    }
    csv
}

/// Shots logged with a time column seconds apart are recognised as shots (they were read as
/// a 0.2 Hz session and refused for the accelerometer's unit); the same rows 20 ms apart, a
/// sensor stream, are not.
#[test]
fn survey_shots_with_times_are_recognised() {
    let dir = Tmp::new("timed-shots");
    let out = dir.path("cal.json");
    let shots = dir.write("shots.csv", timed_shots_csv(3, 5.0));
    let o = cli(&["fit", "--mag", s(&shots), "-o", s(&out)]);
    assert_eq!(o.code, Some(0), "{o:#?}");
    assert!(o.stdout.contains("24 shots"), "{}", o.stdout);
    assert!(out.is_file());
    std::fs::remove_file(&out).unwrap();
    let stream = dir.write("stream.csv", timed_shots_csv(3, 0.02));
    let o = cli(&["fit", "--mag", s(&stream), "-o", s(&out)]);
    assert!(!o.stdout.contains("24 shots"), "{o:#?}");
}

/// A magnetometer-only calibration takes the accelerometer as g; `heading` on a file in raw
/// counts (1 mg/LSB) says so once instead of leaving every row's `acceleration` status to
/// explain itself, and `--accel-scale` fixes it.
#[test]
fn heading_names_an_accelerometer_unit_the_calibration_does_not_expect() {
    let dir = Tmp::new("heading-unit");
    let data = Scenario::clean(2).generate();
    let mut mag_only = String::from("mx,my,mz\n");
    for r in &data.dance {
        writeln!(mag_only, "{},{},{}", r.mag[0], r.mag[1], r.mag[2]).unwrap();
    }
    let mag = dir.write("mag.csv", mag_only);
    let cal = dir.path("cal.json");
    let o = cli(&["fit", "--mag", s(&mag), "-o", s(&cal)]);
    assert_eq!(o.code, Some(0), "{o:#?}");
    let poses = dir.write("poses.csv", tumble_csv(2, false));
    let o = cli(&["heading", "-c", s(&cal), "--input", s(&poses)]);
    assert_eq!(o.code, Some(0), "{o:#?}");
    assert!(
        o.stderr.contains("where a still device reads 1 g"),
        "{}",
        o.stderr
    );
    assert!(o.stderr.contains("--accel-scale"), "{}", o.stderr);
    let rows = o.stdout.lines().skip(1).count();
    let acceleration = o
        .stdout
        .lines()
        .filter(|l| l.ends_with(",acceleration"))
        .count();
    assert_eq!(acceleration, rows, "every row is off by 1000×");
    let o = cli(&[
        "heading",
        "-c",
        s(&cal),
        "--input",
        s(&poses),
        "--accel-scale",
        "0.001",
    ]);
    assert_eq!(o.code, Some(0), "{o:#?}");
    assert_eq!(o.stderr, "", "{}", o.stderr);
    let ok = o.stdout.lines().filter(|l| l.ends_with(",ok")).count();
    // The tumble's hand accelerations leave some rows outside the accepted |A| window.
    assert!(ok * 2 > rows, "{ok} of {rows} ok");
}

/// `fit` of `text`, written to `name` in `dir` and given as both files: accepted; what it printed
/// and the calibration file.
fn fit_accepted(dir: &Tmp, name: &str, text: &str) -> (Outcome, std::path::PathBuf) {
    let input = dir.write(name, text);
    let out = dir.path(&format!("{name}.json"));
    let o = cli(&[
        "fit",
        "--mag",
        s(&input),
        "--accel",
        s(&input),
        "-o",
        s(&out),
    ]);
    assert_eq!(o.code, Some(0), "{name}: {o:#?}");
    (o, out)
}

/// `csv` (comma-separated, `t` in seconds with three decimals) with its columns split by
/// `separator` and its time in milliseconds under `time_ms`.
fn other_logger(csv: &str, separator: &str) -> String {
    let mut out = String::new();
    for (i, line) in csv.lines().enumerate() {
        let mut cells: Vec<String> = line.split(',').map(str::to_string).collect();
        if let Some(t) = cells.first_mut() {
            *t = if i == 0 {
                "time_ms".to_string()
            } else {
                // Seconds with three decimals are whole milliseconds.
                t.replace('.', "").trim_start_matches('0').to_string()
            };
            if t.is_empty() {
                *t = "0".to_string();
            }
        }
        writeln!(out, "{}", cells.join(separator)).unwrap();
    }
    out
}

#[test]
fn semicolon_and_tab_files_with_milliseconds_calibrate_as_their_comma_form() {
    let dir = Tmp::new("separators");
    let comma = tumble_csv(3, false);
    let fit = |name: &str, text: &str| {
        let (_, out) = fit_accepted(&dir, name, text);
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
        (json["accel"].clone(), json["mag"].clone())
    };
    // At 25 Hz, not the 50 Hz taken without a time column: a time column not read would show.
    let comma: String = comma
        .lines()
        .enumerate()
        .map(|(i, line)| match (i, line.split_once(',')) {
            (1.., Some((t, rest))) => format!("{:.3},{rest}\n", 2.0 * t.parse::<f64>().unwrap()),
            _ => format!("{line}\n"),
        })
        .collect();
    let reference = fit("comma.csv", &comma);
    let untimed = comma.replacen("t,", "clock,", 1);
    assert_ne!(fit("untimed.csv", &untimed), reference, "the rate matters");
    for (name, separator) in [("semicolon.csv", ";"), ("tab.tsv", "\t")] {
        let text = other_logger(&comma, separator);
        assert!(
            text.starts_with(&format!("time_ms{separator}ax")),
            "{text:.40}"
        );
        // The same rows and the same sample rate: the same calibration, to the bit.
        assert_eq!(fit(name, &text), reference, "{name}");
    }
}

#[test]
fn a_decimal_comma_in_a_semicolon_file_is_named() {
    let dir = Tmp::new("decimal-comma");
    let input = dir.write("comma.csv", "mx;my;mz\n20,5;0;40\n21;0;40\n");
    let out = dir.path("cal.json");
    let o = cli(&["fit", "--mag", s(&input), "-o", s(&out)]);
    assert_eq!(o.code, Some(1), "{o:#?}");
    assert!(
        o.stderr
            .contains("line 2, column mx: \"20,5\" is not a number (a decimal comma"),
        "{}",
        o.stderr
    );
    assert!(!out.exists());
}

#[test]
fn a_magnetometer_read_at_a_fifth_of_the_rate_is_named_and_calibrated() {
    let dir = Tmp::new("slow-mag");
    let mut data = Scenario::continuous(4, 0.03).generate();
    let plain = tumble_csv_of(&data, false);
    // Each magnetometer reading held over five rows, as a sketch logging a 10 Hz magnetometer
    // at 50 Hz writes it.
    data.hold_mag(5);
    let held = tumble_csv_of(&data, false);
    let fit = |name: &str, text: &str| {
        let (o, _) = fit_accepted(&dir, name, text);
        format!("{}{}", o.stdout, o.stderr)
    };
    let note = "samples repeated the magnetometer reading before them";
    let text = fit("held.csv", &held);
    // Four of every five rows repeat a reading (but the last few, which have no next reading).
    let rows = plain.lines().count() - 1;
    let line = text.lines().find(|l| l.contains(note)).expect("the note");
    let count: usize = line
        .strip_prefix("note: ")
        .and_then(|rest| rest.split(' ').next())
        .and_then(|n| n.parse().ok())
        .expect("a count");
    assert!(line.contains(&format!(" of {rows} ")), "{line}");
    assert!((rows * 4 / 5 - 8..=rows * 4 / 5).contains(&count), "{line}");
    assert!(!fit("plain.csv", &plain).contains(note));
}

/// Shots where a magnet came near every fourth one (+150, 0, −100 in the file's unit, about
/// half the field): refused, and the hint names the magnet, not the axis map (no signed
/// permutation of the magnetometer makes such a dip constant; it said "points at a wrong axis
/// map" before).
#[test]
fn shots_near_a_magnet_are_refused_naming_the_magnet_not_the_axis_map() {
    let dir = Tmp::new("magnet-shots");
    let out = dir.path("cal.json");
    let mut text = String::new();
    for (k, line) in timed_shots_csv(3, 5.0).lines().enumerate() {
        let mut cells: Vec<String> = line.split(',').map(str::to_string).collect();
        if k > 0 && k % 4 == 0 {
            for (col, add) in [(4, 150.0), (6, -100.0)] {
                cells[col] = (cells[col].parse::<f64>().unwrap() + add).to_string();
            }
        }
        writeln!(text, "{}", cells.join(",")).unwrap();
    }
    let shots = dir.write("shots.csv", text);
    let o = cli(&["fit", "--mag", s(&shots), "-o", s(&out)]);
    assert_eq!(o.code, Some(1), "{o:?}");
    assert!(!out.exists());
    assert!(o.stdout.contains("the dip angle varies"), "{}", o.stdout);
    assert!(
        o.stdout
            .contains("no magnetometer axis map makes the dip constant")
            && o.stdout
                .contains("a magnet or steel near some of the samples"),
        "{}",
        o.stdout
    );
    assert!(!o.stdout.contains("--mag-axes"), "{}", o.stdout);
}
