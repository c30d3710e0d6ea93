//! Reliability: every bad input a user or a broken sensor can produce ends in a correct result
//! or a clear error, and nothing is lost. Each test is one row of the catalogue in
//! docs/RELIABILITY.md, which quotes the message asserted here.
//!
//! Refusals are checked the same way everywhere ([`refused`]): a non-zero exit, the message
//! naming the row, column or reason, no output file written, and an existing file left
//! byte-identical (no temporary file left behind either).

use ecompass_cli::calfile::{self, CalibrationFile};
use ecompass_cli::samples::{
    read_samples_from, read_samples_limited, BadRow, ReadOptions, SkippedRow, MAX_ROWS,
};
use ecompass_core::{Compass, Vector3};
use ecompass_sim::{angle_diff_deg, circular_mean_deg, rms, MagnetEvent, Scenario, ScenarioData};
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use crate::common::{cli, outcome, s, Outcome, Tmp, BIN};

/// What an existing calibration holds before a refused run; it must hold it after.
const EXISTING: &[u8] = b"{\"format\": \"an older calibration, kept byte for byte\"}\n";

/// Runs `args` with `output` holding [`EXISTING`]: the run must exit 1, say every one of
/// `needles` on stderr, leave `output` byte-identical and create nothing in `dir` (no output,
/// no backup, no temporary file). Returns stdout and stderr.
fn refused(dir: &Tmp, args: &[&str], output: &Path, needles: &[&str]) -> Outcome {
    std::fs::write(output, EXISTING).unwrap();
    let before = dir.names();
    let out = cli(args);
    assert_eq!(out.code, Some(1), "{args:?} should be refused:\n{out:#?}");
    for needle in needles {
        assert!(
            out.stderr.contains(needle),
            "{args:?}: the message should contain {needle:?}:\n{}",
            out.stderr
        );
    }
    assert_eq!(
        std::fs::read(output).unwrap(),
        EXISTING,
        "{args:?} changed the existing file"
    );
    assert_eq!(dir.names(), before, "{args:?} left files behind");
    out
}

/// `fit --mag FILE -o OUT` refused with `needles`.
fn fit_refused(dir: &Tmp, csv: &Path, needles: &[&str]) -> Outcome {
    let out = dir.path("calibration.json");
    // The rows' accelerometer is in 1 mg counts: scaled to g, so that the refusal tested is
    // the file's, not the accelerometer unit check's.
    refused(
        dir,
        &[
            "fit",
            "--mag",
            s(csv),
            "--accel-scale",
            "0.001",
            "-o",
            s(&out),
        ],
        &out,
        needles,
    )
}

// ---------------------------------------------------------------------------------------------
// Sample CSV
// ---------------------------------------------------------------------------------------------

const HEADER: &str = "t,ax,ay,az,mx,my,mz,position";
const GOOD_ROW: &str = "0.00,12,-30,1001,231,-12,455,1";

#[test]
fn csv_no_header() {
    let dir = Tmp::new("no-header");
    let csv = dir.write("s.csv", "1,2,3,4,5,6\n7,8,9,10,11,12\n");
    fit_refused(&dir, &csv, &["has no header: its first line is 6 numbers"]);
}

#[test]
fn csv_missing_column() {
    let dir = Tmp::new("missing-column");
    let csv = dir.write("s.csv", "t,ax,ay,az,mx,my\n0,1,2,3,4,5\n");
    fit_refused(
        &dir,
        &csv,
        &["has no column mz (columns found: t,ax,ay,az,mx,my)"],
    );
    let csv = dir.write("s.csv", "t,ax,az,mx,my,mz\n0,1,3,4,5,6\n");
    fit_refused(&dir, &csv, &["has no column ay"]);
}

#[test]
fn csv_duplicate_column() {
    let dir = Tmp::new("duplicate-column");
    let csv = dir.write("s.csv", "ax,ay,az,mx,my,mz,mx_uT\n1,2,3,4,5,6,7\n");
    fit_refused(
        &dir,
        &csv,
        &["columns mx and mx_uT both give mx (columns 4 and 7)"],
    );
    let csv = dir.write("s.csv", "ax,ay,az,mx,my,mz,AZ\n1,2,3,4,5,6,7\n");
    fit_refused(
        &dir,
        &csv,
        &["columns az and AZ both give az (columns 3 and 7)"],
    );
}

#[test]
fn csv_non_numeric_cell() {
    let dir = Tmp::new("non-numeric");
    let csv = dir.write(
        "s.csv",
        format!("{HEADER}\n{GOOD_ROW}\n{GOOD_ROW}\n0.04,12,-30,1001,abc,-12,455,1\n"),
    );
    fit_refused(
        &dir,
        &csv,
        &[
            "s.csv line 4, column mx: \"abc\" is not a number",
            "--skip-bad-rows",
        ],
    );
    let csv = dir.write(
        "s.csv",
        format!("{HEADER}\n{GOOD_ROW}\n0.02,12,,1001,231,-12,455,1\n"),
    );
    fit_refused(&dir, &csv, &["line 3, column ay: \"\" is not a number"]);
}

#[test]
fn csv_nan_and_infinity() {
    let dir = Tmp::new("nan-inf");
    for (cell, column, shown) in [
        ("NaN", "az", "NaN is not finite"),
        ("inf", "my", "inf is not finite"),
        ("-infinity", "ax", "-infinity is not finite"),
        ("1e999", "mz", "1e999 is not finite"),
    ] {
        let row = GOOD_ROW.replacen(
            match column {
                "az" => "1001",
                "my" => "-12",
                "ax" => "12",
                _ => "455",
            },
            cell,
            1,
        );
        let csv = dir.write("s.csv", format!("{HEADER}\n{GOOD_ROW}\n{row}\n"));
        fit_refused(&dir, &csv, &[&format!("line 3, column {column}: {shown}")]);
    }
    // A NaN time is refused too.
    let csv = dir.write(
        "s.csv",
        format!("{HEADER}\n{GOOD_ROW}\nnan,12,-30,1001,231,-12,455,1\n"),
    );
    fit_refused(&dir, &csv, &["line 3, column t: nan is not finite"]);
}

#[test]
fn csv_empty_file() {
    let dir = Tmp::new("empty");
    let csv = dir.write("s.csv", "");
    fit_refused(&dir, &csv, &["s.csv is empty: no header line"]);
    let csv = dir.write("s.csv", "\n\n");
    fit_refused(&dir, &csv, &["is empty"]);
}

#[test]
fn csv_header_only() {
    let dir = Tmp::new("header-only");
    let csv = dir.write("s.csv", format!("{HEADER}\n"));
    fit_refused(&dir, &csv, &["has a header but no data rows"]);
}

#[test]
fn csv_one_row() {
    let dir = Tmp::new("one-row");
    let csv = dir.write("s.csv", format!("{HEADER}\n{GOOD_ROW}\n"));
    fit_refused(
        &dir,
        &csv,
        &["no calibration could be computed: magnetometer: "],
    );
}

#[test]
fn csv_ragged_row() {
    let dir = Tmp::new("ragged");
    let csv = dir.write(
        "s.csv",
        format!("{HEADER}\n{GOOD_ROW}\n0.02,12,-30,1001,231\n"),
    );
    fit_refused(
        &dir,
        &csv,
        &["s.csv line 3: 5 fields where the header has 8"],
    );
}

#[test]
fn csv_not_utf8() {
    let dir = Tmp::new("not-utf8");
    let mut bytes = format!("{HEADER}\n{GOOD_ROW}\n").into_bytes();
    bytes.extend_from_slice(b"0.02,12,-30,1001,231,-12,455,\xff\xfe\n");
    let csv = dir.write("s.csv", bytes);
    fit_refused(&dir, &csv, &["s.csv line 3: not valid UTF-8 text"]);
}

#[test]
fn csv_bad_position_label() {
    let dir = Tmp::new("bad-position");
    let csv = dir.write(
        "s.csv",
        format!("{HEADER}\n{GOOD_ROW}\n0.02,12,-30,1001,231,-12,455,7\n"),
    );
    fit_refused(
        &dir,
        &csv,
        &["line 3, column position: \"7\" is not a position 1-6"],
    );
}

#[test]
fn csv_huge_values() {
    let dir = Tmp::new("huge");
    // Finite but absurd readings: the loader takes them, the fit refuses them.
    let mut text = format!("{HEADER}\n");
    for k in 0..400 {
        let x = 1e300 * (1.0 + f64::from(k % 7));
        text.push_str(&format!("{k},{x},-{x},{x},{x},{x},-{x},\n"));
    }
    let csv = dir.write("s.csv", text);
    fit_refused(&dir, &csv, &["no calibration could be computed"]);
    // A scale that makes a finite reading overflow is named with its row and column.
    let csv = dir.write("s.csv", format!("{HEADER}\n{GOOD_ROW}\n"));
    let out = dir.path("calibration.json");
    refused(
        &dir,
        &[
            "fit",
            "--mag",
            s(&csv),
            "--mag-scale",
            "1e307",
            "-o",
            s(&out),
        ],
        &out,
        &["line 2, column mx: 231 times the scale 1e307 is not finite"],
    );
}

#[test]
fn csv_very_long_line() {
    let dir = Tmp::new("long-line");
    let long = "1".repeat(100_000);
    let csv = dir.write(
        "s.csv",
        format!("{HEADER}\n{GOOD_ROW}\n{long},2,3,4,5,6,7,1\n"),
    );
    fit_refused(
        &dir,
        &csv,
        &["s.csv: line 3 is longer than 64 KiB; refused"],
    );
    // A file that is one endless line (no line end at all) is refused the same way.
    let csv = dir.write("s.csv", "a".repeat(200_000));
    fit_refused(&dir, &csv, &["line 1 is longer than 64 KiB"]);
}

#[test]
fn csv_many_gigabytes_refused_by_size() {
    let dir = Tmp::new("gigabytes");
    let path = dir.path("huge.csv");
    {
        let mut file = std::fs::File::create(&path).unwrap();
        file.write_all(format!("{HEADER}\n").as_bytes()).unwrap();
        // Sparse: 3 GiB long, no disk used.
        file.set_len(3 << 30).unwrap();
    }
    fit_refused(
        &dir,
        &path,
        &["huge.csv is 3072 MiB; sample files above 2048 MiB are refused"],
    );
}

/// An endless sample stream (a pipe has no size to check): rows `0,0,1000,200,0,400`.
struct Endless {
    header: bool,
    row: u64,
}

impl Read for Endless {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let line = if self.header {
            self.header = false;
            format!("{HEADER}\n")
        } else {
            self.row += 1;
            format!("{},0,0,1000,200,0,400,\n", self.row)
        };
        let n = line.len().min(buf.len());
        buf[..n].copy_from_slice(&line.as_bytes()[..n]);
        Ok(n)
    }
}

#[test]
fn csv_endless_stream_in_bounded_memory() {
    let stream = Endless {
        header: true,
        row: 0,
    };
    let e = read_samples_limited(stream, "pipe", &ReadOptions::default(), 20_000).unwrap_err();
    assert!(
        e.message
            .contains("pipe has more than 20000 data rows (line 20002); longer files are refused"),
        "{e}"
    );
    // The limit the commands use: about 11 h at 50 Hz, a few hundred MB of rows at most.
    const { assert!(MAX_ROWS == 2_000_000) };
}

#[test]
fn csv_crlf_and_bom_give_the_same_calibration() {
    let dir = Tmp::new("crlf-bom");
    let data = Scenario::clean(3).generate();
    let rows = session_rows(&data);
    let lf = dir.write("lf.csv", to_csv(&rows));
    let crlf_text = format!("\u{feff}{}", to_csv(&rows).replace('\n', "\r\n"));
    let crlf = dir.write("crlf.csv", crlf_text);
    let mut files = Vec::new();
    for (csv, out) in [(&lf, "lf.json"), (&crlf, "crlf.json")] {
        let out = dir.path(out);
        let o = cli(&["fit", "--accel", s(csv), "--mag", s(csv), "-o", s(&out)]);
        assert_eq!(o.code, Some(0), "{o:#?}");
        files.push(calfile::read(&out).unwrap());
    }
    assert_eq!(files[0].accel, files[1].accel);
    assert_eq!(files[0].mag, files[1].mag);
}

#[test]
fn csv_skip_bad_rows_keeps_the_good_ones() {
    let text = format!("{HEADER}\n{GOOD_ROW}\nnan,1,2,3,4,5,6,\n{GOOD_ROW}\n");
    let options = ReadOptions {
        skip_bad_rows: true,
        ..ReadOptions::default()
    };
    let r = read_samples_from(text.as_bytes(), "s.csv", &options).unwrap();
    assert_eq!(r.rows.len(), 2);
    assert_eq!(
        r.skipped,
        vec![SkippedRow {
            line: 3,
            reason: BadRow::NotFinite
        }]
    );
}

// ---------------------------------------------------------------------------------------------
// Sensor reality: sessions from the simulator, modified
// ---------------------------------------------------------------------------------------------

/// One row of a session file.
#[derive(Debug, Clone, Copy)]
struct SRow {
    t: f64,
    a: [f64; 3],
    m: [f64; 3],
    p: Option<u8>,
}

fn rows_of(samples: &[ecompass_sim::Sample], t0: f64) -> Vec<SRow> {
    samples
        .iter()
        .enumerate()
        .map(|(k, x)| SRow {
            t: t0 + k as f64 * 0.02,
            a: x.accel.map(f64::from),
            m: x.mag.map(f64::from),
            p: x.position,
        })
        .collect()
}

/// Six positions then the rotation, as `calibrate` saves them.
fn session_rows(data: &ScenarioData) -> Vec<SRow> {
    let mut rows = rows_of(&data.positions, 0.0);
    let t0 = rows.len() as f64 * 0.02;
    rows.extend(rows_of(&data.dance, t0));
    rows
}

fn to_csv(rows: &[SRow]) -> String {
    let mut text = format!("{HEADER}\n");
    for r in rows {
        text.push_str(&format!(
            "{:.2},{},{},{},{},{},{},{}\n",
            r.t,
            r.a[0],
            r.a[1],
            r.a[2],
            r.m[0],
            r.m[1],
            r.m[2],
            r.p.map_or(String::new(), |p| p.to_string())
        ));
    }
    text
}

/// RMS heading error (degrees) of a calibration over the simulator's true test poses.
fn heading_error(file: &CalibrationFile, data: &ScenarioData) -> f64 {
    let compass = Compass::new(file.calibration());
    let errors: Vec<f64> = data
        .test_poses
        .iter()
        .map(|pose| {
            let h: Vec<f64> = pose
                .samples
                .iter()
                .filter_map(|x| {
                    let a = Vector3::from(x.accel.map(f64::from));
                    let m = Vector3::from(x.mag.map(f64::from));
                    compass.attitude(&a, &m).ok().map(|att| att.heading_deg())
                })
                .collect();
            if h.is_empty() {
                180.0
            } else {
                angle_diff_deg(circular_mean_deg(&h), pose.truth.heading_deg)
            }
        })
        .collect();
    rms(&errors)
}

/// Largest heading error (degrees RMS on the true test poses) an accepted session may have: the
/// accepted sessions of these tests measure 0.11-0.21°; the gate is ~2× the worst.
const GATE_DEG: f64 = 0.45;

/// How a session ended: refused with the text shown, or accepted with its heading error.
#[derive(Debug)]
enum Verdict {
    Refused(String),
    Accepted(f64),
}

/// Fits a session file: accepted only with an accurate calibration (heading error within
/// `max_error_deg` on the true test poses); refused only with nothing written and the
/// existing calibration intact.
fn fit_session(dir: &Tmp, rows: &[SRow], data: &ScenarioData, max_error_deg: f64) -> Verdict {
    fit_session_with(dir, rows, data, max_error_deg, &[])
}

/// [`fit_session`] with more arguments for `fit`.
fn fit_session_with(
    dir: &Tmp,
    rows: &[SRow],
    data: &ScenarioData,
    max_error_deg: f64,
    extra: &[&str],
) -> Verdict {
    let csv = dir.write("session.csv", to_csv(rows));
    let out = dir.path("calibration.json");
    std::fs::write(&out, EXISTING).unwrap();
    let mut args = vec!["fit", "--accel", s(&csv), "--mag", s(&csv), "-o", s(&out)];
    args.extend_from_slice(extra);
    let o = cli(&args);
    match o.code {
        Some(0) => {
            let file = calfile::read(&out).unwrap();
            let error = heading_error(&file, data);
            assert!(
                error <= max_error_deg,
                "accepted but {error:.2}° RMS heading error:\n{}\n{}",
                o.stdout,
                o.stderr
            );
            assert!(dir.path("calibration.json.bak").exists(), "no backup");
            eprintln!("accepted: {error:.2}° RMS heading error on the true test poses");
            Verdict::Accepted(error)
        }
        Some(1) => {
            assert_eq!(std::fs::read(&out).unwrap(), EXISTING);
            assert!(
                o.stderr.contains("nothing was written")
                    || o.stderr.contains("no calibration could be computed")
                    || o.stderr.contains("--skip-bad-rows"),
                "{}",
                o.stderr
            );
            Verdict::Refused(format!("{}{}", o.stdout, o.stderr))
        }
        other => panic!("exit {other:?}:\n{o:#?}"),
    }
}

/// The session was accepted (and, by [`fit_session`], within the gate); gives its error.
fn expect_accepted(verdict: Verdict) -> f64 {
    match verdict {
        Verdict::Accepted(e) => e,
        Verdict::Refused(text) => panic!("refused, expected an accepted session:\n{text}"),
    }
}

fn expect_refused(verdict: Verdict, reasons: &[&str]) -> String {
    match verdict {
        Verdict::Refused(text) => {
            eprintln!("refused:\n{text}");
            assert!(
                reasons.iter().any(|r| text.contains(r)),
                "refused, but without any of {reasons:?}:\n{text}"
            );
            text
        }
        Verdict::Accepted(e) => panic!("accepted ({e:.2}°), expected a refusal"),
    }
}

#[test]
fn sensor_saturated_readings() {
    let dir = Tmp::new("saturated");
    let data = Scenario::clean(11).generate();
    // A shake during the rotation pins the accelerometer at full scale (12-bit: 2047) and a
    // magnet pins the magnetometer (16-bit: 32767) for a moment: outliers, rejected.
    let mut rows = session_rows(&data);
    let n = rows.len();
    for r in &mut rows[n - 1500..n - 1470] {
        r.a[0] = 2047.0;
        r.m[1] = 32767.0;
    }
    let line = n - 1500 + 2;
    expect_refused(
        fit_session(&dir, &rows, &data, GATE_DEG),
        &[&format!(
            "line {line}, column my: 32767 is the full scale of a 16-bit sensor: the reading is saturated"
        )],
    );
    // Told to skip such rows, the rest is a clean session: accepted and accurate (measured
    // 0.14°).
    expect_accepted(fit_session_with(
        &dir,
        &rows,
        &data,
        GATE_DEG,
        &["--skip-bad-rows"],
    ));
    // An axis pinned at the 12-bit full scale through a whole position: refused.
    let mut rows = session_rows(&data);
    for r in rows.iter_mut().filter(|r| r.p == Some(1)) {
        r.a[2] = 2047.0;
    }
    expect_refused(
        fit_session(&dir, &rows, &data, GATE_DEG),
        &["disagrees with the fit by"],
    );
}

#[test]
fn sensor_dlhc_overflow_value() {
    let dir = Tmp::new("overflow");
    let data = Scenario::clean(12).generate();
    // The DLHC reports −4096 on an overflowed axis; a file taken without the driver keeps it.
    let mut rows = session_rows(&data);
    let n = rows.len();
    for r in &mut rows[n - 900..n - 880] {
        r.m[0] = -4096.0;
    }
    let line = n - 900 + 2;
    expect_refused(
        fit_session(&dir, &rows, &data, GATE_DEG),
        &[&format!(
            "line {line}, column mx: -4096 is the LSM303DLHC's overflow marker"
        )],
    );
    // Skipping the 20 overflowed rows leaves a clean session: accepted (measured 0.12°).
    expect_accepted(fit_session_with(
        &dir,
        &rows,
        &data,
        GATE_DEG,
        &["--skip-bad-rows"],
    ));
}

#[test]
fn sensor_dlhc_overflow_live() {
    use ecompass_cli::capture::DriverSource;
    use ecompass_cli::source::Source;
    use lsm303_driver::sim::{from_fns, NoDelay, SimulatedLsm303};
    // A magnet arrives after 20 samples: the DLHC overflows (−4096) and the driver says so.
    let n = std::cell::Cell::new(0u32);
    let source = from_fns(
        || [0.0, 0.0, 1000.0],
        || {
            n.set(n.get() + 1);
            if n.get() > 20 {
                [900_000.0, 0.0, 0.0]
            } else {
                [20_000.0, 0.0, 40_000.0]
            }
        },
    );
    let chip = SimulatedLsm303::dlhc(source);
    let mut live = DriverSource::open(chip, NoDelay, None, "the test bus", 0).unwrap();
    let mut good = 0;
    let e = loop {
        match live.next_sample() {
            Ok(_) => good += 1,
            Err(e) => break e,
        }
    };
    assert!(good >= 10, "{good} samples before the overflow");
    assert!(
        e.message
            .contains("the magnetometer overflowed: the field exceeds its range"),
        "{e}"
    );
    assert!(e.hint.unwrap_or_default().contains("magnet"));
}

#[test]
fn sensor_stuck_axis() {
    let dir = Tmp::new("stuck");
    let data = Scenario::clean(13).generate();
    let mut rows = session_rows(&data);
    for r in &mut rows {
        r.m[2] = -217.0;
    }
    expect_refused(
        fit_session(&dir, &rows, &data, GATE_DEG),
        &[
            "planar",
            "Planar",
            "varies",
            "circle",
            "no calibration could be computed",
        ],
    );
    let mut rows = session_rows(&data);
    for r in &mut rows {
        r.a[1] = 3.0;
    }
    expect_refused(
        fit_session(&dir, &rows, &data, GATE_DEG),
        &["accelerometer", "disagrees", "varies"],
    );
}

#[test]
fn sensor_all_samples_identical() {
    let dir = Tmp::new("identical");
    let data = Scenario::clean(14).generate();
    let first = session_rows(&data)[0];
    let rows: Vec<SRow> = (0..2000)
        .map(|k| SRow {
            t: f64::from(k) * 0.02,
            ..first
        })
        .collect();
    expect_refused(
        fit_session(&dir, &rows, &data, GATE_DEG),
        &["no calibration could be computed"],
    );
}

#[test]
fn sensor_planar_data() {
    let dir = Tmp::new("planar");
    let scenario = Scenario::clean(15);
    let data = scenario.generate();
    // A device turned on a level table only: the field directions lie on a cone.
    let mut sim = scenario.simulator();
    let shot = ecompass_sim::ShotOptions {
        samples: 50,
        ..ecompass_sim::ShotOptions::default()
    };
    let turn = sim.level_turn(72, 0.0, &shot);
    let samples: Vec<ecompass_sim::Sample> = turn
        .iter()
        .flat_map(|p| p.samples.iter().copied())
        .collect();
    let mut rows = rows_of(&data.positions, 0.0);
    rows.extend(rows_of(&samples, 100.0));
    // The six positions put the field in six more directions, off the level turn's cone, so
    // the magnetometer is determined in 3-D: accepted and accurate (measured 0.11°).
    expect_accepted(fit_session(&dir, &rows, &data, GATE_DEG));
}

#[test]
fn sensor_collinear_data() {
    let dir = Tmp::new("collinear");
    let data = Scenario::clean(16).generate();
    let mut rows = session_rows(&data);
    for (k, r) in rows.iter_mut().enumerate() {
        let x = (k as f64 * 0.01).sin() * 400.0;
        r.m = [x, 0.5 * x, -0.25 * x];
    }
    expect_refused(
        fit_session(&dir, &rows, &data, GATE_DEG),
        &["no calibration could be computed: magnetometer"],
    );
}

#[test]
fn sensor_five_positions() {
    let dir = Tmp::new("five");
    let data = Scenario::clean(17).generate();
    let rows: Vec<SRow> = session_rows(&data)
        .into_iter()
        .filter(|r| r.p != Some(6))
        .collect();
    // Five positions and the rotation: the sphere fit on the still segments does not need the
    // sixth, so the session is accepted and accurate (measured 0.21°).
    expect_accepted(fit_session(&dir, &rows, &data, GATE_DEG));
}

#[test]
fn sensor_mislabelled_position() {
    let dir = Tmp::new("mislabelled");
    let data = Scenario::clean(18).generate();
    let mut rows = session_rows(&data);
    for r in &mut rows {
        r.p = match r.p {
            Some(3) => Some(4),
            Some(4) => Some(3),
            p => p,
        };
    }
    expect_refused(
        fit_session(&dir, &rows, &data, GATE_DEG),
        &["disagrees with the fit by", "mislabelled"],
    );
}

#[test]
fn sensor_movement_during_a_position() {
    let dir = Tmp::new("movement");
    let data = Scenario::clean(19).generate();
    let mut rows = session_rows(&data);
    let dance = rows_of(&data.dance, 0.0);
    // The middle of position 2 is hand motion (the device was picked up), still labelled 2.
    let block: Vec<usize> = (0..rows.len()).filter(|&k| rows[k].p == Some(2)).collect();
    let mid = &block[block.len() / 4..block.len() * 3 / 4];
    for (j, &k) in mid.iter().enumerate() {
        let d = dance[500 + j];
        rows[k].a = d.a;
        rows[k].m = d.m;
    }
    expect_refused(
        fit_session(&dir, &rows, &data, GATE_DEG),
        &["disagrees with the fit by", "moved"],
    );
}

#[test]
fn sensor_magnet_near_the_sensor_during_the_rotation() {
    let dir = Tmp::new("magnet");
    let mut scenario = Scenario::clean(20);
    scenario.dance.magnet = Some(MagnetEvent {
        start_s: 15.0,
        duration_s: 25.0,
        peak: 250.0,
        turn_rate: 0.3,
    });
    let data = scenario.generate();
    let rows = session_rows(&data);
    // A magnet of up to 250 mG for 25 s of the 60 s rotation bends the field in a large part
    // of the data: the session is refused with the reason (a calibration bent by the magnet
    // must not pass, and redoing the rotation away from the magnet is the right advice).
    expect_refused(
        fit_session(&dir, &rows, &data, GATE_DEG),
        &["dip angle varies", "outliers", "|M| varies"],
    );
}

// ---------------------------------------------------------------------------------------------
// Calibration JSON
// ---------------------------------------------------------------------------------------------

fn good_calibration() -> serde_json::Value {
    serde_json::json!({
        "format": "ecompass-calibration/1",
        "accel": {"matrix": [[0.001, 0.0, 0.0], [0.0, 0.001, 0.0], [0.0, 0.0, 0.001]], "offset": [0.01, 0.0, 0.0]},
        "mag": {"matrix": [[1.0, 0.1, 0.0], [0.1, 1.0, 0.0], [0.0, 0.0, 1.0]], "offset": [5.0, 6.0, 7.0]},
        "field": 48.0,
        "dip_deg": 66.0,
        "sensor": "simulated LSM303AGR (clean scenario, real driver)"
    })
}

/// `export -c FILE -o OUT` refused with `needles`; OUT keeps its content.
fn calibration_refused(dir: &Tmp, text: &str, needles: &[&str]) {
    let cal = dir.write("cal.json", text);
    let out = dir.path("calibration.rs");
    let o = refused(
        dir,
        &["export", "-c", s(&cal), "--format", "rust", "-o", s(&out)],
        &out,
        needles,
    );
    assert!(
        o.stderr.contains("is not a usable calibration"),
        "{}",
        o.stderr
    );
}

fn with(key: &str, value: serde_json::Value) -> String {
    let mut v = good_calibration();
    v[key] = value;
    v.to_string()
}

#[test]
fn json_good_file_is_read() {
    let dir = Tmp::new("json-good");
    let cal = dir.write("cal.json", good_calibration().to_string());
    let o = cli(&["export", "-c", s(&cal), "--format", "c"]);
    assert_eq!(o.code, Some(0), "{o:#?}");
}

#[test]
fn json_unknown_format() {
    let dir = Tmp::new("json-format");
    calibration_refused(
        &dir,
        &with("format", "ecompass-calibration/2".into()),
        &["unknown format \"ecompass-calibration/2\" (this version reads \"ecompass-calibration/1\")"],
    );
    let mut v = good_calibration();
    v.as_object_mut().unwrap().remove("format");
    calibration_refused(&dir, &v.to_string(), &["no \"format\" field"]);
    calibration_refused(
        &dir,
        "{not json",
        &["not JSON (key must be a string at line 1 column 2)"],
    );
    calibration_refused(&dir, "", &["not JSON (EOF while parsing"]);
}

#[test]
fn json_wrong_shapes() {
    let dir = Tmp::new("json-shapes");
    let accel = |m: serde_json::Value, o: serde_json::Value| {
        with("accel", serde_json::json!({"matrix": m, "offset": o}))
    };
    calibration_refused(
        &dir,
        &accel(
            serde_json::json!([[1, 0], [0, 1]]),
            serde_json::json!([0, 0, 0]),
        ),
        &["accel.matrix: expected 3 rows of 3 numbers, found an array of 2"],
    );
    calibration_refused(
        &dir,
        &accel(
            serde_json::json!([[1, 0, 0], [0, 1, 0], [0, 0]]),
            serde_json::json!([0, 0, 0]),
        ),
        &["accel.matrix row 3: expected 3 numbers, found an array of 2"],
    );
    calibration_refused(
        &dir,
        &accel(
            serde_json::json!([[1, 0, 0], [0, 1, null], [0, 0, 1]]),
            serde_json::json!([0, 0, 0]),
        ),
        &["accel.matrix row 2: entry 3 is null, not a number"],
    );
    calibration_refused(
        &dir,
        &with(
            "mag",
            serde_json::json!({"matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "offset": "0,0,0"}),
        ),
        &["mag.offset: expected 3 numbers, found a string"],
    );
    calibration_refused(
        &dir,
        &with("mag", serde_json::json!(7)),
        &["mag: no \"matrix\" field"],
    );
    let mut v = good_calibration();
    v.as_object_mut().unwrap().remove("accel");
    calibration_refused(&dir, &v.to_string(), &["no \"accel\" field"]);
}

#[test]
fn json_singular_matrix() {
    let dir = Tmp::new("json-singular");
    calibration_refused(
        &dir,
        &with(
            "mag",
            serde_json::json!({"matrix": [[1, 2, 3], [2, 4, 6], [0, 0, 1]], "offset": [0, 0, 0]}),
        ),
        &["mag: the matrix is singular"],
    );
    calibration_refused(
        &dir,
        &with(
            "accel",
            serde_json::json!({"matrix": [[0, 0, 0], [0, 0, 0], [0, 0, 0]], "offset": [0, 0, 0]}),
        ),
        &["accel: the matrix is singular"],
    );
}

#[test]
fn json_non_finite_values() {
    let dir = Tmp::new("json-nonfinite");
    // JSON has no NaN or infinity: an overflowing literal is refused where it stands.
    let text = good_calibration().to_string().replacen("0.01", "1e999", 1);
    calibration_refused(&dir, &text, &["not JSON (number out of range at line 1"]);
    let text = good_calibration().to_string().replacen("0.01", "NaN", 1);
    calibration_refused(&dir, &text, &["not JSON (expected value at line 1"]);
    calibration_refused(
        &dir,
        &with("field", (-48.0).into()),
        &["field -48 is not a positive number"],
    );
    calibration_refused(
        &dir,
        &with("dip_deg", 120.0.into()),
        &["dip_deg 120 is not an angle in [-90, 90]"],
    );
}

#[test]
fn json_from_a_different_chip() {
    // The calibration names its chip; a live reader of another chip is told so.
    let mut v = good_calibration();
    v["sensor"] = "LSM303DLHC on /dev/i2c-1".into();
    let file = calfile::parse(&v.to_string()).unwrap();
    let e = file.check_sensor("LSM303AGR on /dev/i2c-1").unwrap_err();
    assert_eq!(
        e,
        "the calibration was made for an LSM303DLHC, but this is an LSM303AGR: its counts have another scale"
    );
    assert!(file.check_sensor("LSM303DLHC on /dev/i2c-1").is_ok());
    assert!(file.check_sensor("a recorded file").is_ok());
    // Offline, a file of another chip's counts gets no heading: every row says why.
    let dir = Tmp::new("json-chip");
    let data = Scenario::clean(21).generate();
    let rows = session_rows(&data);
    let csv = dir.write("session.csv", to_csv(&rows));
    let good = dir.path("agr.json");
    let o = cli(&["fit", "--accel", s(&csv), "--mag", s(&csv), "-o", s(&good)]);
    assert_eq!(o.code, Some(0), "{o:#?}");
    let mut dlhc = calfile::read(&good).unwrap();
    // The DLHC magnetometer counts 1100 LSB/gauss where the AGR counts 667: its matrix is
    // 0.6 times the AGR's.
    for row in &mut dlhc.mag.matrix {
        for x in row {
            *x *= 667.0 / 1100.0;
        }
    }
    dlhc.sensor = Some("LSM303DLHC on /dev/i2c-1".into());
    let path = dir.path("dlhc.json");
    calfile::write(&path, &dlhc).unwrap();
    let o = cli(&["heading", "-c", s(&path), "--input", s(&csv)]);
    assert_eq!(o.code, Some(0), "{o:#?}");
    let statuses: Vec<&str> = o
        .stdout
        .lines()
        .skip(1)
        .map(|l| l.rsplit(',').next().unwrap())
        .collect();
    assert_eq!(statuses.len(), rows.len());
    let ok = statuses.iter().filter(|s| **s == "ok").count();
    assert!(
        ok * 100 < statuses.len(),
        "{ok} of {} rows ok",
        statuses.len()
    );
    assert!(statuses.iter().filter(|s| **s == "field_strength").count() * 2 > statuses.len());
}

// ---------------------------------------------------------------------------------------------
// Output locations
// ---------------------------------------------------------------------------------------------

/// A session file that fits.
fn good_session(dir: &Tmp) -> PathBuf {
    let data = Scenario::clean(4).generate();
    dir.write("session.csv", to_csv(&session_rows(&data)))
}

#[test]
fn output_folder_read_only() {
    let dir = Tmp::new("read-only");
    let csv = good_session(&dir);
    let locked = dir.path("locked");
    std::fs::create_dir(&locked).unwrap();
    let mut perms = std::fs::metadata(&locked).unwrap().permissions();
    std::os::unix::fs::PermissionsExt::set_mode(&mut perms, 0o555);
    std::fs::set_permissions(&locked, perms).unwrap();
    // Root writes anywhere; sysfs refuses even root.
    let folder = if std::fs::write(locked.join("probe"), b"").is_ok() {
        PathBuf::from("/sys")
    } else {
        locked.clone()
    };
    let out = folder.join("ecompass-reliability-test.json");
    let o = cli(&["fit", "--accel", s(&csv), "--mag", s(&csv), "-o", s(&out)]);
    assert_eq!(o.code, Some(1), "{o:#?}");
    assert!(
        o.stderr.contains(&format!(
            "cannot write {}: Permission denied",
            out.display()
        )),
        "{}",
        o.stderr
    );
    assert!(
        o.stderr
            .contains("hint: choose a folder you can write to (-o)"),
        "{}",
        o.stderr
    );
    assert!(!out.exists());
    let mut perms = std::fs::metadata(&locked).unwrap().permissions();
    std::os::unix::fs::PermissionsExt::set_mode(&mut perms, 0o755);
    std::fs::set_permissions(&locked, perms).unwrap();
}

#[test]
fn output_folder_missing() {
    let dir = Tmp::new("missing-folder");
    let csv = good_session(&dir);
    let out = dir.path("no/such/folder/calibration.json");
    let o = cli(&["fit", "--accel", s(&csv), "--mag", s(&csv), "-o", s(&out)]);
    assert_eq!(o.code, Some(1), "{o:#?}");
    assert!(
        o.stderr.contains("No such file or directory"),
        "{}",
        o.stderr
    );
    assert!(
        o.stderr.contains("the folder does not exist"),
        "{}",
        o.stderr
    );
}

/// Runs the binary with file writes limited to 1 KiB, as on a full disk (the write fails part
/// way; SIGXFSZ is ignored so the write returns an error instead of killing the process).
fn cli_with_full_disk(args: &[&str]) -> Outcome {
    let script = "trap '' XFSZ; ulimit -f 2; exec \"$0\" \"$@\"";
    outcome(
        Command::new("sh")
            .arg("-c")
            .arg(script)
            .arg(BIN)
            .args(args)
            .output()
            .unwrap(),
    )
}

#[test]
fn output_disk_full_keeps_the_existing_calibration() {
    let dir = Tmp::new("full");
    let csv = good_session(&dir);
    let out = dir.path("calibration.json");
    std::fs::write(&out, EXISTING).unwrap();
    let before = dir.names();
    let o = cli_with_full_disk(&["fit", "--accel", s(&csv), "--mag", s(&csv), "-o", s(&out)]);
    assert_eq!(o.code, Some(1), "{o:#?}");
    assert!(
        o.stderr
            .contains(&format!("cannot write {}: File too large", out.display())),
        "{}",
        o.stderr
    );
    assert!(o.stderr.contains("check the free space"), "{}", o.stderr);
    assert_eq!(std::fs::read(&out).unwrap(), EXISTING);
    assert_eq!(dir.names(), before);
}

#[test]
fn calibrate_into_an_unwritable_folder() {
    let dir = Tmp::new("calibrate-unwritable");
    let out = dir.path("no/such/folder/calibration.json");
    let o = cli(&["calibrate", "--simulate", "-o", s(&out)]);
    assert_eq!(o.code, Some(1), "{o:#?}");
    assert!(
        o.stderr
            .contains("calibration-samples.csv: No such file or directory"),
        "{}",
        o.stderr
    );
    assert!(
        o.stderr.contains("no calibration was written"),
        "{}",
        o.stderr
    );
}

// ---------------------------------------------------------------------------------------------
// Faults during capture
// ---------------------------------------------------------------------------------------------

mod capture {
    use super::*;
    use clap::Parser;
    use ecompass_cli::args::CalibrateArgs;
    use ecompass_cli::cmd::calibrate::run_with;
    use ecompass_cli::live::LiveSource;
    use ecompass_cli::simulate::{Fault, SimSource};
    use embedded_hal::i2c::{ErrorKind, NoAcknowledgeSource};
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;

    #[derive(Parser)]
    struct Args {
        #[command(flatten)]
        args: CalibrateArgs,
    }

    /// Runs `calibrate --simulate -o OUT` in-process with `faults` injected; OUT holds
    /// [`EXISTING`] before. Returns the result, the dialogue and the folder.
    fn calibrate_with(
        name: &str,
        faults: &[(u64, Fault)],
        stop: Arc<AtomicBool>,
    ) -> (Result<(), ecompass_cli::error::CliError>, String, Tmp) {
        let mut dialogue = Vec::new();
        let (result, dir) = calibrate_into(name, faults, stop, &mut dialogue);
        (result, String::from_utf8_lossy(&dialogue).into_owned(), dir)
    }

    /// [`calibrate_with`], the dialogue written to `dialogue`.
    fn calibrate_into(
        name: &str,
        faults: &[(u64, Fault)],
        stop: Arc<AtomicBool>,
        dialogue: &mut dyn std::io::Write,
    ) -> (Result<(), ecompass_cli::error::CliError>, Tmp) {
        let dir = Tmp::new(name);
        let out = dir.path("calibration.json");
        std::fs::write(&out, EXISTING).unwrap();
        let args = Args::try_parse_from(["calibrate", "--simulate", "-o", s(&out)])
            .unwrap()
            .args;
        let mut sim = SimSource::new(Scenario::clean(1)).unwrap();
        for &(at, fault) in faults {
            sim.inject_fault(at, fault);
        }
        let result = run_with(&args, Some(LiveSource::Sim(Box::new(sim))), dialogue, stop);
        (result, dir)
    }

    /// A dialogue that sets `stop`, as Ctrl-C would, once it asks for `at`: mid-capture
    /// whatever the machine's speed (a timer raced the simulated capture, which can finish
    /// in under 30 ms).
    struct StopAt {
        text: Vec<u8>,
        at: &'static str,
        stop: Arc<AtomicBool>,
    }

    impl std::io::Write for StopAt {
        fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
            self.text.extend_from_slice(bytes);
            if String::from_utf8_lossy(&self.text).contains(self.at) {
                self.stop.store(true, std::sync::atomic::Ordering::SeqCst);
            }
            Ok(bytes.len())
        }

        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    fn no_stop() -> Arc<AtomicBool> {
        Arc::new(AtomicBool::new(false))
    }

    fn saved_rows(dir: &Tmp) -> usize {
        let path = dir.path("calibration-samples.csv");
        ecompass_cli::samples::read_samples(&path, &ReadOptions::default())
            .map_or(0, |r| r.rows.len())
    }

    #[test]
    fn transient_bus_errors_are_retried_and_counted() {
        let nack = ErrorKind::NoAcknowledge(NoAcknowledgeSource::Data);
        let faults = [
            (
                100,
                Fault::Bus {
                    count: 3,
                    kind: nack,
                },
            ),
            (
                700,
                Fault::Bus {
                    count: 4,
                    kind: ErrorKind::ArbitrationLoss,
                },
            ),
            (
                1500,
                Fault::Bus {
                    count: 2,
                    kind: ErrorKind::Other,
                },
            ),
        ];
        let (result, dialogue, dir) = calibrate_with("transient", &faults, no_stop());
        result.unwrap_or_else(|e| panic!("{e}\n{dialogue}"));
        assert!(
            dialogue.contains("(9 reads failed on the bus and were retried)"),
            "{dialogue}"
        );
        let file = calfile::read(&dir.path("calibration.json")).unwrap();
        assert_eq!(file.quality.unwrap().failed_reads, Some(9));
        assert!(saved_rows(&dir) > 1000);
    }

    #[test]
    fn repeated_bus_errors_abort_and_keep_the_samples() {
        for (name, kind, shown) in [
            (
                "nack",
                ErrorKind::NoAcknowledge(NoAcknowledgeSource::Address),
                "NoAcknowledge",
            ),
            ("arbitration", ErrorKind::ArbitrationLoss, "ArbitrationLoss"),
            ("timeout", ErrorKind::Other, "Other"),
        ] {
            let faults = [(400, Fault::Bus { count: 50, kind })];
            let (result, dialogue, dir) = calibrate_with(name, &faults, no_stop());
            let e = result.unwrap_err();
            assert!(
                e.message
                    .starts_with(&format!("I2C error on the simulated bus: {shown}")),
                "{e}"
            );
            assert!(
                e.message
                    .contains("5 reads in a row failed (5 failed reads in all), capture aborted"),
                "{e}"
            );
            let hint = e.hint.unwrap_or_default();
            assert!(
                hint.contains("the 399 samples captured were saved to"),
                "{hint}"
            );
            assert!(hint.contains("no calibration was written"), "{hint}");
            assert!(dialogue.contains("Saved 399 raw samples"), "{dialogue}");
            assert_eq!(saved_rows(&dir), 399);
            assert_eq!(
                std::fs::read(dir.path("calibration.json")).unwrap(),
                EXISTING
            );
        }
    }

    #[test]
    fn a_sensor_that_stops_converting_times_out() {
        let (result, _, dir) = calibrate_with("dead", &[(250, Fault::Dead)], no_stop());
        let e = result.unwrap_err();
        assert!(
            e.message
                .starts_with("sensor error on the simulated bus: timed out waiting for new data"),
            "{e}"
        );
        assert!(e.message.contains("capture aborted"), "{e}");
        assert_eq!(saved_rows(&dir), 249);
        assert_eq!(
            std::fs::read(dir.path("calibration.json")).unwrap(),
            EXISTING
        );
    }

    #[test]
    fn stop_flag_saves_the_samples_and_writes_no_calibration() {
        let stop = no_stop();
        let mut writer = StopAt {
            text: Vec::new(),
            at: "Position 3 of 6",
            stop: stop.clone(),
        };
        let (result, dir) = calibrate_into("stop", &[], stop, &mut writer);
        let dialogue = String::from_utf8_lossy(&writer.text).into_owned();
        let e = result.unwrap_err();
        assert_eq!(e.message, "interrupted (Ctrl-C)");
        assert_eq!(e.kind, ecompass_cli::error::ErrorKind::Interrupted);
        assert_eq!(e.exit_code(), 130);
        assert!(e
            .hint
            .unwrap_or_default()
            .contains("no calibration was written"));
        assert!(dialogue.contains("raw samples to"), "{dialogue}");
        assert!(dir.path("calibration-samples.csv").exists());
        // Stopped at position 3: the samples of positions 1 and 2 are kept.
        assert!(saved_rows(&dir) > 0, "{dialogue}");
        assert_eq!(
            std::fs::read(dir.path("calibration.json")).unwrap(),
            EXISTING
        );
    }
}

#[test]
fn ctrl_c_during_calibrate() {
    let dir = Tmp::new("sigint");
    let out = dir.path("calibration.json");
    std::fs::write(&out, EXISTING).unwrap();
    let mut child = Command::new(BIN)
        .args(["calibrate", "--simulate", "--realtime", "-o", s(&out)])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    let mut seen = String::new();
    loop {
        let mut line = String::new();
        assert!(
            stdout.read_line(&mut line).unwrap() > 0,
            "no step 1:\n{seen}"
        );
        seen.push_str(&line);
        if line.contains("Step 1 of 3") {
            break;
        }
    }
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let mut rest = String::new();
    stdout.read_to_string(&mut rest).unwrap();
    let mut stderr = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    let status = child.wait().unwrap();
    assert!(!status.success(), "{seen}{rest}\n{stderr}");
    assert_eq!(
        status.code(),
        Some(130),
        "an interrupted calibrate exits 130 (not killed by the signal): {status:?}"
    );
    assert!(stderr.contains("error: interrupted (Ctrl-C)"), "{stderr}");
    assert!(stderr.contains("no calibration was written"), "{stderr}");
    assert!(dir.path("calibration-samples.csv").exists());
    assert_eq!(std::fs::read(&out).unwrap(), EXISTING);
    assert!(!dir.path("calibration.json.bak").exists());
}
