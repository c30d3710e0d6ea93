//! Reliability, round 3 (issue 13, items 7 and 10): survey shots with swapped columns, and a
//! refusal that names a short arc with its measured extent. Each test is a row of the catalogue
//! in docs/RELIABILITY.md, which quotes the messages asserted here.
//!
//! Refusals are checked as in `reliability.rs`: exit 1, the message, no file created in the
//! folder and an existing output byte-identical.

use std::path::Path;

use crate::common::{cli, s, shot_means, Outcome, Tmp};

/// What an existing output holds before a refused run; it must hold it after.
const EXISTING: &[u8] = b"{\"format\": \"an older file, kept byte for byte\"}\n";

/// `fit --mag CSV [extra] -o OUT` with OUT holding [`EXISTING`]: exit 1, each of `needles` in
/// the output (stderr for an error, stdout for a refused verdict), OUT byte-identical, nothing
/// new in the folder.
fn fit_refused(dir: &Tmp, csv: &Path, extra: &[&str], needles: &[&str]) -> Outcome {
    let output = dir.path("calibration.json");
    std::fs::write(&output, EXISTING).unwrap();
    let before = dir.names();
    let mut args = vec!["fit", "--mag", s(csv)];
    args.extend_from_slice(extra);
    args.extend_from_slice(&["-o", s(&output)]);
    let out = cli(&args);
    assert_eq!(out.code, Some(1), "{args:?} should be refused:\n{out:#?}");
    let said = format!("{}{}", out.stdout, out.stderr);
    for needle in needles {
        assert!(
            said.contains(needle),
            "{args:?}: the output should contain {needle:?}:\n{said}"
        );
    }
    assert!(!said.contains("panicked"), "{said}");
    assert_eq!(
        std::fs::read(&output).unwrap(),
        EXISTING,
        "{args:?} changed the output"
    );
    assert_eq!(dir.names(), before, "{args:?} left files behind");
    out
}

/// A recording in `tests/data` (a missing file fails the test).
fn data(relative: &str) -> String {
    let path = format!("{}/../../tests/data/{relative}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{path}: {e} (the recordings ship in tests/data)"))
}

// ---------------------------------------------------------------------------------------------
// 10. A refusal names the real cause: a short arc, with its measured extent
// ---------------------------------------------------------------------------------------------

/// BROAD trial 09's quasi-static samples (as `crates/ecompass-core/tests/integration/truth.rs` selects
/// them: |gyro| below 20°/s, |A| within 5 % of 1 g), in the file's own axes and units, as a
/// sample CSV `t,ax_mps2,…,mx_uT,…`. Returns the CSV and the x range of the field, µT.
fn broad_quasi_static(trial: &str) -> (String, f64) {
    let text = data(&format!("broad-tuberlin/{trial}.csv"));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let names = [
        "t_s", "ax_mps2", "ay_mps2", "az_mps2", "gx_rps", "gy_rps", "gz_rps", "mx_uT", "my_uT",
        "mz_uT",
    ];
    let index: Vec<usize> = names.iter().map(|n| col(n)).collect();
    let mut csv = String::from("t,ax_mps2,ay_mps2,az_mps2,mx_uT,my_uT,mz_uT\n");
    let (mut lo, mut hi) = (f64::MAX, f64::MIN);
    let mut rows = 0;
    for line in lines {
        let fields: Vec<&str> = line.split(',').collect();
        let Some(v) = index
            .iter()
            .map(|&i| fields.get(i)?.trim().parse::<f64>().ok())
            .collect::<Option<Vec<f64>>>()
        else {
            continue;
        };
        let norm = |a: &[f64]| a.iter().map(|x| x * x).sum::<f64>().sqrt();
        let gyro_dps = norm(&v[4..7]).to_degrees();
        let a_g = norm(&v[1..4]) / 9.80665;
        if gyro_dps >= 20.0 || (a_g - 1.0).abs() >= 0.05 {
            continue;
        }
        lo = lo.min(v[7]);
        hi = hi.max(v[7]);
        rows += 1;
        csv.push_str(&format!(
            "{},{},{},{},{},{},{}\n",
            v[0], v[1], v[2], v[3], v[7], v[8], v[9]
        ));
    }
    // 2582 of the trial's 5372 rows.
    assert!(rows > 2000, "{trial}: only {rows} quasi-static rows");
    (csv, hi - lo)
}

/// The numbers of "cover only a N° arc (P % of the sphere)".
fn arc_and_coverage(message: &str) -> (u32, u32) {
    let rest = message
        .split("cover only a ")
        .nth(1)
        .unwrap_or_else(|| panic!("no arc named: {message}"));
    let (arc, rest) = rest.split_once("° arc (").unwrap();
    let (coverage, _) = rest.split_once(" % of the sphere)").unwrap();
    (arc.parse().unwrap(), coverage.parse().unwrap())
}

#[test]
fn a_short_arc_refusal_names_the_arc_not_identical_points() {
    let dir = Tmp::new("short-arc");
    let (csv, x_range) = broad_quasi_static("09_undisturbed_fast_rotation_with_breaks_B");
    // Measured: 25.0 µT (-4.0 to 20.9).
    assert!(x_range > 20.0, "the field spans {x_range:.1} µT in x");
    let csv = dir.write("broad09.csv", csv);
    let out = fit_refused(
        &dir,
        &csv,
        &[],
        &[
            "no calibration could be computed: magnetometer: the points trace no surface: \
             their directions cover only a",
            "too short for their scatter about any fitted surface: turn the sensor through all \
             orientations",
        ],
    );
    assert!(!out.stderr.contains("all the same"), "{}", out.stderr);
    // Measured 61°, 10 % (seen from the failed sphere fit's centre; from the factory
    // calibration's own origin the directions span 40-51°). Limits: 40-90°, at most 15 %.
    let (arc, coverage) = arc_and_coverage(&out.stderr);
    assert!((40..=90).contains(&arc), "{arc}°");
    assert!(coverage <= 15, "{coverage} %");

    // Genuinely identical points (one quasi-static reading, 2000 times, with its time): the
    // old message.
    let first = std::fs::read_to_string(&csv).unwrap();
    let mut lines = first.lines();
    let mut same = format!("{}\n", lines.next().unwrap());
    let row = lines.next().unwrap();
    let rest = row.split_once(',').unwrap().1;
    for k in 0..2000 {
        same.push_str(&format!("{:.3},{rest}\n", k as f64 * 0.035));
    }
    let same = dir.write("same.csv", same);
    fit_refused(
        &dir,
        &same,
        &[],
        &["magnetometer: the points trace no surface: they are all the same to within their scatter"],
    );
}

// ---------------------------------------------------------------------------------------------
// 7. Survey shots with swapped columns
// ---------------------------------------------------------------------------------------------

use ecompass_sim::{Rng, SensorParams, ShotOptions, Simulator, TruePose};

/// 24 static shots (shot means of 100 samples at 50 Hz with hand tremor) of a simulated
/// LSM303AGR-like device, in raw counts: two roll runs of eight and eight free orientations.
/// `hard_iron_mg` sets the magnetometer's hard iron (the device's own draw when `None`).
/// Rows: (accel counts, mag counts, run).
fn shots(seed: u64, hard_iron_mg: Option<[f64; 3]>) -> Vec<([f64; 3], [f64; 3], &'static str)> {
    let mut params = SensorParams::lsm303agr_like(&mut Rng::new(seed));
    if let Some(h) = hard_iron_mg {
        params.mag.hard_iron = h;
    }
    let mut sim = Simulator::new(params, seed);
    let opts = ShotOptions {
        samples: 100,
        rate_hz: 50.0,
        tremor: Some(ecompass_sim::Tremor::hand()),
    };
    let mut out = Vec::new();
    for (poses, run) in [
        (sim.roll_run(8, 25.0, 40.0, &opts), "a"),
        (sim.roll_run(8, -35.0, 230.0, &opts), "b"),
    ] {
        out.extend(poses.iter().map(|p| {
            let (a, m) = shot_means(p);
            (a, m, run)
        }));
    }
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
    out.extend(sim.static_poses(&free, &opts).iter().map(|p| {
        let (a, m) = shot_means(p);
        (a, m, "")
    }));
    out
}

/// A shot CSV: `header` names the six columns (in the order accel, mag of the data), the
/// values scaled by `accel_scale` and `mag_scale`, then `run`.
fn shot_csv(
    rows: &[([f64; 3], [f64; 3], &str)],
    header: &str,
    accel_scale: f64,
    mag_scale: f64,
) -> String {
    let mut csv = format!("{header},run\n");
    for (a, m, run) in rows {
        let a = a.map(|x| x * accel_scale);
        let m = m.map(|x| x * mag_scale);
        csv.push_str(&format!(
            "{},{},{},{},{},{},{run}\n",
            a[0], a[1], a[2], m[0], m[1], m[2]
        ));
    }
    csv
}

/// The number after `prefix` in `text`, up to the next space.
fn number_after(text: &str, prefix: &str) -> f64 {
    let rest = text
        .split(prefix)
        .nth(1)
        .unwrap_or_else(|| panic!("no {prefix:?} in {text}"));
    rest.split(' ').next().unwrap().parse().unwrap()
}

#[test]
fn shots_with_swapped_columns_are_refused() {
    let dir = Tmp::new("shots-swapped");
    // Seed 11's device: hard iron 0.56 of the field (the simulator draws 100-300 mG against
    // 480 mG).
    let rows = shots(11, None);
    // Raw counts: 1 mg and 1.5 mG (0.15 µT) per count.
    let (to_g, to_ut) = (0.001, 0.15);

    // The right columns, raw and with units: accepted (the checks below refuse only swaps).
    for (name, header, sa, sm) in [
        ("good.csv", "ax,ay,az,mx,my,mz", 1.0, 1.0),
        (
            "good-units.csv",
            "ax_g,ay_g,az_g,mx_uT,my_uT,mz_uT",
            to_g,
            to_ut,
        ),
    ] {
        let csv = dir.write(name, shot_csv(&rows, header, sa, sm));
        let out = dir.path("accepted.json");
        let o = cli(&["fit", "--mag", s(&csv), "-o", s(&out)]);
        assert_eq!(o.code, Some(0), "{name}: {o:#?}");
        assert!(o.stdout.contains("24 shots"), "{}", o.stdout);
        std::fs::remove_file(&out).unwrap();
    }

    // (a) Accelerometer and magnetometer headers swapped, raw counts (no unit to tell them
    // apart, and the dip is the same angle either way round): the "accelerometer" needs the
    // magnetometer's hard iron as its offset. Recognised as shots, and with --shots.
    let swapped = dir.write(
        "swapped.csv",
        shot_csv(&rows, "mx,my,mz,ax,ay,az", 1.0, 1.0),
    );
    for extra in [&[][..], &["--shots"][..]] {
        let o = fit_refused(
            &dir,
            &swapped,
            extra,
            &[
                "verdict: REFUSED: the accelerometer needs an offset of ",
                "are the accelerometer and magnetometer columns swapped?",
                "the data do not give a trustworthy calibration; nothing was written",
            ],
        );
        // Measured 0.559 g (the right columns: 0.056 g); limits 0.45-0.7 g.
        let offset = number_after(&o.stdout, "needs an offset of ");
        assert!((0.45..=0.7).contains(&offset), "{offset} g");
    }
    // Kept, with a warning, by --accept-field-mismatch.
    let out = dir.path("kept.json");
    let o = cli(&[
        "fit",
        "--mag",
        s(&swapped),
        "--accept-field-mismatch",
        "-o",
        s(&out),
    ]);
    assert_eq!(o.code, Some(0), "{o:#?}");
    assert!(
        o.stdout
            .contains("warning: the accelerometer needs an offset"),
        "{}",
        o.stdout
    );
    std::fs::remove_file(&out).unwrap();

    // (a) Swapped with their unit suffixes: the accelerometer columns, stated in g, read the
    // field; the unit check the session path makes applies to shots too.
    let swapped_units = dir.write(
        "swapped-units.csv",
        shot_csv(&rows, "mx_uT,my_uT,mz_uT,ax_g,ay_g,az_g", to_g, to_ut),
    );
    let o = fit_refused(
        &dir,
        &swapped_units,
        &[],
        &[
            "the accelerometer columns read |A| = ",
            "taken as g, where a still device reads 1 g: they are not in g",
            "the accelerometer and magnetometer columns are swapped: rename them",
        ],
    );
    // Measured 52.00 (the field, µT).
    let norm = number_after(&o.stderr, "read |A| = ");
    assert!((45.0..=60.0).contains(&norm), "{norm}");

    // (b) mx and my swapped (a mirrored magnetometer): the misalignment limit refuses it in
    // the shot path as in a session, and the axis search names the map that fixes it.
    let mirrored = dir.write(
        "mirrored.csv",
        shot_csv(&rows, "ax,ay,az,my,mx,mz", 1.0, 1.0),
    );
    let o = fit_refused(
        &dir,
        &mirrored,
        &[],
        &[
            "the magnetometer's axes are 179° from the accelerometer's: mislabelled positions \
             or a wrong axis map, not a mounting error",
            "the data do not give a trustworthy calibration; nothing was written",
        ],
    );
    assert!(
        o.stdout
            .contains("rerun with --mag-axes=+y+x+z (or --auto-axes)"),
        "{}",
        o.stdout
    );
    // The core's refusal names no flag; the CLI's hint does.
    assert!(
        o.stdout
            .contains("otherwise check --axes, --accel-axes and --mag-axes against the board"),
        "{}",
        o.stdout
    );
    // --auto-axes refits with it: accepted, the misalignment back to the device's 2°.
    let out = dir.path("auto.json");
    let o = cli(&["fit", "--mag", s(&mirrored), "--auto-axes", "-o", s(&out)]);
    assert_eq!(o.code, Some(0), "{o:#?}");
    assert!(
        o.stdout.contains("refitted with --mag-axes=+y+x+z"),
        "{}",
        o.stdout
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let misalignment = json["quality"]["misalignment_deg"].as_f64().unwrap();
    // Measured 2.13° (the right columns give the same); the device's is 2°.
    assert!((1.5..=2.5).contains(&misalignment), "{misalignment}°");
    eprintln!("auto-axes misalignment {misalignment:.3}°");
    assert_eq!(json["axes"]["mag"], "+y+x+z");
}

/// Shots get the World Magnetic Model's check as sessions do, through the same verdict: the
/// place the simulator's field (48 µT, dip 66°) belongs to accepts them; Madrid (dip 55°,
/// 45 µT) refuses them, the JSON's "accepted" agreeing with the exit status; and
/// --accept-field-mismatch keeps them with the mismatch as a limitation.
#[test]
fn shots_are_checked_against_the_world_magnetic_model() {
    let dir = Tmp::new("shots-wmm");
    let rows = shots(11, None);
    let csv = dir.write(
        "units.csv",
        shot_csv(&rows, "ax_g,ay_g,az_g,mx_uT,my_uT,mz_uT", 0.001, 0.15),
    );
    let zlin = ["--location", "49.2231,17.6625,250", "--date", "2026-06-01"];
    let madrid = ["--location", "40.4168,-3.7038,650", "--date", "2026-06-01"];

    let out = dir.path("zlin.json");
    let mut args = vec!["fit", "--mag", s(&csv), "-o", s(&out)];
    args.extend_from_slice(&zlin);
    let o = cli(&args);
    assert_eq!(o.code, Some(0), "{o:#?}");
    assert!(o.stdout.contains("24 shots"), "{}", o.stdout);
    assert!(
        o.stdout.contains("location check: WMM2025 at 49.2231°N"),
        "{}",
        o.stdout
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let comparison = &json["quality"]["model_comparison"];
    assert_eq!(comparison["verdict"], "ok", "{comparison}");
    assert!(comparison["field_ratio"].as_f64().is_some(), "{comparison}");
    assert_eq!(json["location"]["model"], "WMM2025");

    let o = fit_refused(
        &dir,
        &csv,
        &madrid,
        &[
            "verdict: REFUSED\n  - the dip is 66.",
            "verdict: REFUSED by the model comparison: the calibration disagrees with the \
             WMM2025 field at 40.4168°N 3.7038°W 650 m on 2026-06-01",
            "likely cause: a magnet or steel nearby",
            "--accept-field-mismatch",
        ],
    );
    assert!(o.stdout.contains("dip:     66."), "{}", o.stdout);
    let mut args = vec!["fit", "--mag", s(&csv), "--json", "-o", s(&out)];
    args.extend_from_slice(&madrid);
    let o = cli(&args);
    assert_eq!(o.code, Some(1), "{o:#?}");
    let json: serde_json::Value = serde_json::from_str(&o.stdout).unwrap();
    assert_eq!(json["accepted"], false, "{json}");
    assert_eq!(json["model_comparison"]["verdict"], "refused", "{json}");
    // Measured +10.9° (the model's 55.14°).
    let diff = json["model_comparison"]["dip_diff_deg"].as_f64().unwrap();
    assert!((9.5..=12.5).contains(&diff), "{diff}°");
    assert!(
        json["refusals"][0]
            .as_str()
            .unwrap()
            .contains("where 55.1° is expected"),
        "{json}"
    );

    let kept = dir.path("kept.json");
    let mut args = vec![
        "fit",
        "--mag",
        s(&csv),
        "--accept-field-mismatch",
        "-o",
        s(&kept),
    ];
    args.extend_from_slice(&madrid);
    let o = cli(&args);
    assert_eq!(o.code, Some(0), "{o:#?}");
    assert!(
        o.stdout
            .contains("verdict: a limitation — likely cause: a magnet or steel nearby"),
        "{}",
        o.stdout
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&kept).unwrap()).unwrap();
    let quality = &json["quality"];
    assert_eq!(quality["accepted"], true, "{quality}");
    assert!(
        quality["limitations"]
            .as_array()
            .unwrap()
            .iter()
            .any(|l| l.as_str().unwrap().contains("where 55.1° is expected")),
        "{quality}"
    );
}
