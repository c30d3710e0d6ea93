//! Reliability, round 2 (issue 13): closed and full output streams, bounded counts and reads,
//! a report that cannot hang, heading with the calibration's axes and every row kept, outputs
//! that are inputs or devices, temporary files on signals, concurrent backups, exports that
//! take no text from the file, axis maps starting with a sign. Each test is a row of the
//! catalogue in docs/RELIABILITY.md, which quotes the messages asserted here.
//!
//! Refusals are checked as in `reliability.rs`: exit code, the message, no file created in the
//! folder and an existing output byte-identical.

use ecompass_cli::args::FloatType;
use ecompass_cli::calfile::{self, AxesRecord, CalibrationFile};
use ecompass_cli::export::{to_c, to_rust};
use ecompass_core::{AccelCalibration, MagCalibration};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use crate::common::{cli, outcome, s, Outcome, Tmp, BIN};

/// What an existing output holds before a refused run; it must hold it after.
const EXISTING: &[u8] = b"{\"format\": \"an older file, kept byte for byte\"}\n";

/// Runs `args`: it must exit with `code`, say each of `needles` on stderr, leave `output`
/// holding what it held and create nothing in `dir`.
fn refused_with(dir: &Tmp, args: &[&str], output: &Path, code: i32, needles: &[&str]) -> Outcome {
    if !output.exists() {
        std::fs::write(output, EXISTING).unwrap();
    }
    let before_bytes = std::fs::read(output).unwrap();
    let before = dir.names();
    let out = cli(args);
    assert_eq!(out.code, Some(code), "{args:?}:\n{out:#?}");
    for needle in needles {
        assert!(
            out.stderr.contains(needle),
            "{args:?}: the message should contain {needle:?}:\n{}",
            out.stderr
        );
    }
    assert!(!out.stderr.contains("panicked"), "{}", out.stderr);
    assert_eq!(
        std::fs::read(output).unwrap(),
        before_bytes,
        "{args:?} changed {}",
        output.display()
    );
    assert_eq!(dir.names(), before, "{args:?} left files behind");
    out
}

fn refused(dir: &Tmp, args: &[&str], output: &Path, needles: &[&str]) -> Outcome {
    refused_with(dir, args, output, 1, needles)
}

/// A simulated calibrate session, made once: (calibration JSON, its samples CSV), in a folder
/// that lives as long as the test binary.
fn session() -> &'static (Vec<u8>, Vec<u8>) {
    static SESSION: OnceLock<(Vec<u8>, Vec<u8>)> = OnceLock::new();
    SESSION.get_or_init(|| {
        let dir = Tmp::new("session");
        let cal = dir.path("good.json");
        let o = cli(&["calibrate", "--simulate", "-o", s(&cal)]);
        assert_eq!(o.code, Some(0), "{o:#?}");
        (
            std::fs::read(&cal).unwrap(),
            std::fs::read(dir.path("good-samples.csv")).unwrap(),
        )
    })
}

/// A 90 s simulated `record` session (unlabelled six positions, then the rotation), made
/// once.
fn recording() -> &'static [u8] {
    static RECORDING: OnceLock<Vec<u8>> = OnceLock::new();
    RECORDING.get_or_init(|| {
        let dir = Tmp::new("recording");
        let rec = dir.path("rec.csv");
        let o = cli(&["record", "--simulate", "--duration", "90", "-o", s(&rec)]);
        assert_eq!(o.code, Some(0), "{o:#?}");
        std::fs::read(&rec).unwrap()
    })
}

/// The session's calibration and samples written into `dir`.
fn session_in(dir: &Tmp) -> (PathBuf, PathBuf) {
    let (cal, samples) = session();
    (dir.write("good.json", cal), dir.write("S.csv", samples))
}

fn dev_full() -> Stdio {
    Stdio::from(std::fs::File::create("/dev/full").unwrap())
}

/// Runs `args` with stdout a pipe whose reader is closed at once.
fn with_closed_stdout(args: &[&str]) -> Outcome {
    let mut child = Command::new(BIN)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    outcome(child.wait_with_output().unwrap())
}

fn run_with(args: &[&str], stdout: Stdio, stderr: Stdio) -> Outcome {
    outcome(
        Command::new(BIN)
            .args(args)
            .stdout(stdout)
            .stderr(stderr)
            .output()
            .unwrap(),
    )
}

// ---------------------------------------------------------------------------------------------
// 1. Closed and full output streams
// ---------------------------------------------------------------------------------------------

#[test]
fn output_streams_closed_or_full() {
    let dir = Tmp::new("streams");
    let (cal, samples) = session_in(&dir);
    let out = dir.path("c.json");
    let fit = [
        "fit",
        "--accel",
        s(&samples),
        "--mag",
        s(&samples),
        "-o",
        s(&out),
    ];

    // stdout on a full disk: an error, exit 1, nothing written.
    let o = run_with(&fit, dev_full(), Stdio::piped());
    assert_eq!(o.code, Some(1), "{o:#?}");
    assert!(
        o.stderr
            .contains("error: cannot write the output: No space left on device"),
        "{}",
        o.stderr
    );
    assert!(!out.exists(), "a refused fit wrote {}", out.display());

    // stdout closed by its reader: the report is dropped, the calibration written, exit 0.
    let o = with_closed_stdout(&fit);
    assert_eq!(o.code, Some(0), "{o:#?}");
    assert!(!o.stderr.contains("panicked"), "{}", o.stderr);
    calfile::read(&out).unwrap();
    std::fs::remove_file(&out).unwrap();

    // stderr on a full disk: nowhere to complain; the calibration is written, exit 0.
    let o = run_with(&fit, Stdio::null(), dev_full());
    assert_eq!(o.code, Some(0), "{o:#?}");
    calfile::read(&out).unwrap();
    std::fs::remove_file(&out).unwrap();

    // A refusal with stderr on a full disk still exits 1 and writes nothing.
    let o = run_with(
        &["fit", "--mag", "/dev/null", "-o", s(&out)],
        Stdio::null(),
        dev_full(),
    );
    assert_eq!(o.code, Some(1), "{o:#?}");
    assert!(!out.exists());

    // Data output (heading, export): a closed pipe ends quietly, a full disk is an error.
    let heading = ["heading", "-c", s(&cal), "--input", s(&samples)];
    let export = ["export", "-c", s(&cal), "--format", "c"];
    for args in [&heading[..], &export[..]] {
        let o = with_closed_stdout(args);
        assert_eq!(o.code, Some(0), "{args:?}: {o:#?}");
        assert_eq!(o.stderr, "", "{args:?}: a closed pipe is no error");
        let o = run_with(args, dev_full(), Stdio::piped());
        assert_eq!(o.code, Some(1), "{args:?}: {o:#?}");
        assert!(
            o.stderr
                .contains("cannot write the output: No space left on device"),
            "{args:?}: {}",
            o.stderr
        );
    }
    // The help, too: not shown on a full disk (exit 1), quietly cut by a closed pipe.
    let o = run_with(&["--help"], dev_full(), Stdio::piped());
    assert_eq!(o.code, Some(1), "{o:#?}");
    let o = with_closed_stdout(&["fit", "--help"]);
    assert_eq!(o.code, Some(0), "{o:#?}");
    assert!(!o.stderr.contains("panicked"), "{}", o.stderr);
    assert_eq!(dir.names(), ["S.csv", "good.json"]);
}

#[test]
fn calibrate_dialogue_closed_or_full() {
    let dir = Tmp::new("calibrate-streams");
    let cal = dir.path("c.json");
    std::fs::write(&cal, EXISTING).unwrap();
    let args = ["calibrate", "--simulate", "-o", s(&cal)];
    // The dialogue (with the report and verdict) cannot be shown: no calibration is written
    // unseen; the samples are saved.
    let o = run_with(&args, dev_full(), Stdio::piped());
    assert_eq!(o.code, Some(1), "{o:#?}");
    assert!(
        o.stderr
            .contains("error: cannot write the output: No space left on device"),
        "{}",
        o.stderr
    );
    assert!(
        o.stderr
            .contains("the report could not be shown; the samples were saved to"),
        "{}",
        o.stderr
    );
    assert_eq!(std::fs::read(&cal).unwrap(), EXISTING);
    assert_eq!(dir.names(), ["c-samples.csv", "c.json"]);
    // Nobody reads the dialogue (`| head -1`): the calibration is written as usual.
    let o = with_closed_stdout(&args);
    assert_eq!(o.code, Some(0), "{o:#?}");
    calfile::read(&cal).unwrap();
    assert_eq!(std::fs::read(dir.path("c.json.bak")).unwrap(), EXISTING);
}

// ---------------------------------------------------------------------------------------------
// 2. Counts and durations
// ---------------------------------------------------------------------------------------------

#[test]
fn counts_and_durations_are_bounded() {
    let dir = Tmp::new("counts");
    let out = dir.path("r.csv");
    for (duration, shown) in [
        (
            "1e300",
            "--duration 1e300 is not a number of seconds in (0, 40000]",
        ),
        (
            "1e9",
            "--duration 1e9 is not a number of seconds in (0, 40000]",
        ),
        (
            "40001",
            "--duration 40001 is not a number of seconds in (0, 40000]",
        ),
        ("0", "--duration 0 is not a number of seconds in (0, 40000]"),
        (
            "-5",
            "--duration -5 is not a number of seconds in (0, 40000]",
        ),
        (
            "NaN",
            "--duration NaN is not a number of seconds in (0, 40000]",
        ),
        (
            "0.001",
            "--duration 0.001 s at 50 Hz is 0 samples: give between one sample and 2000000",
        ),
    ] {
        refused(
            &dir,
            &[
                "record",
                "--simulate",
                &format!("--duration={duration}"),
                "-o",
                s(&out),
            ],
            &out,
            &[shown],
        );
    }
    let cal = dir.path("c.json");
    for (count, shown) in [
        (
            "18446744073709551615",
            "invalid value '18446744073709551615' for '--samples-per-position",
        ),
        ("10001", "10001 is not in 10..=10000"),
        ("9", "9 is not in 10..=10000"),
    ] {
        refused_with(
            &dir,
            &[
                "calibrate",
                "--simulate",
                "--plain",
                "--samples-per-position",
                count,
                "-o",
                s(&cal),
            ],
            &cal,
            2,
            &[shown],
        );
    }
    let (good, _) = session_in(&dir);
    for rate in ["1e-300", "0", "1e300", "NaN"] {
        let o = cli(&[
            "heading",
            "-c",
            s(&good),
            "--simulate",
            "--rate",
            rate,
            "--count",
            "1",
        ]);
        assert_eq!(o.code, Some(1), "--rate {rate}: {o:#?}");
        assert!(
            o.stderr.contains(&format!(
                "--rate {rate} is not a rate from one row an hour to 1000 Hz"
            )),
            "{}",
            o.stderr
        );
        assert_eq!(o.stdout, "");
    }
}

// ---------------------------------------------------------------------------------------------
// 3. Calibration files are read with a size limit
// ---------------------------------------------------------------------------------------------

#[test]
fn calibration_files_are_read_with_a_size_limit() {
    let dir = Tmp::new("cal-size");
    let (_, samples) = session_in(&dir);
    let out = dir.path("c.json");
    let message =
        "is not a usable calibration: it is longer than 4 MiB (a calibration is a few KB)";
    for endless in ["/dev/zero", "/dev/urandom"] {
        let o = refused(
            &dir,
            &["export", "-c", endless, "-o", s(&out)],
            &out,
            &[&format!("{endless} {message}")],
        );
        assert_eq!(o.stdout, "");
        let o = refused(
            &dir,
            &["heading", "-c", endless, "--input", s(&samples)],
            &out,
            &[&format!("{endless} {message}")],
        );
        assert_eq!(o.stdout, "");
        refused(
            &dir,
            &[
                "fit",
                "--mag",
                s(&samples),
                "--accel-from",
                endless,
                "-o",
                s(&out),
            ],
            &out,
            &[&format!("{endless} {message}")],
        );
    }
    // A regular file just over the limit: the whole of the good file, then spaces.
    let mut big = session().0.clone();
    big.resize((4 << 20) + 1, b' ');
    let big = dir.write("big.json", big);
    refused(
        &dir,
        &["export", "-c", s(&big), "-o", s(&out)],
        &out,
        &[message],
    );
    // At the limit it is read (JSON allows trailing white space).
    let mut at = session().0.clone();
    at.resize(4 << 20, b' ');
    let at = dir.write("at.json", at);
    let o = cli(&["export", "-c", s(&at), "--format", "json"]);
    assert_eq!(o.code, Some(0), "{}", o.stderr);
}

// ---------------------------------------------------------------------------------------------
// 4. The report cannot hang
// ---------------------------------------------------------------------------------------------

/// Runs `args`, killing the child if it runs longer than `limit` (then the test fails).
fn cli_within(args: &[&str], limit: Duration) -> Outcome {
    let mut child = Command::new(BIN)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > limit {
            child.kill().unwrap();
            let _ = child.wait();
            panic!("{args:?} still running after {limit:?}: a hang");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    outcome(child.wait_with_output().unwrap())
}

#[test]
fn report_refuses_readings_it_cannot_draw() {
    let dir = Tmp::new("report-huge");
    let (cal, _) = session_in(&dir);
    let out = dir.path("r.svg");
    std::fs::write(&out, EXISTING).unwrap();
    let before = dir.names();
    for (cell, shown) in [
        ("1e160", "1.000e160, 0, 0"),
        ("1e150", "1.000e150, 0, 0"),
        ("-1e13", "-1.000e13, 0, 0"),
    ] {
        let csv = dir.write(
            "h.csv",
            format!("ax,ay,az,mx,my,mz\n0,0,1000,{cell},0,0\n0,0,1000,300,20,-400\n"),
        );
        // The test's limit is generous for a debug build on a loaded machine; a hang is
        // unbounded.
        let o = cli_within(
            &["report", "-c", s(&cal), "--mag", s(&csv), "-o", s(&out)],
            Duration::from_secs(60),
        );
        assert_eq!(o.code, Some(1), "{o:#?}");
        let needle = format!("error: line 2: the magnetometer reading ({shown}), calibrated (");
        assert!(o.stderr.contains(&needle), "{}", o.stderr);
        assert!(
            o.stderr.contains("is beyond ±1e12: no sensor reads that"),
            "{}",
            o.stderr
        );
        assert_eq!(std::fs::read(&out).unwrap(), EXISTING);
        std::fs::remove_file(&csv).unwrap();
        assert_eq!(dir.names(), before);
    }
    // The same through the accelerometer file.
    let mag = dir.write(
        "m.csv",
        "ax,ay,az,mx,my,mz\n0,0,1000,300,20,-400\n0,0,1000,310,20,-400\n",
    );
    let accel = dir.write("a.csv", "ax,ay,az,position\n0,0,1e200,1\n");
    let o = cli_within(
        &[
            "report",
            "-c",
            s(&cal),
            "--mag",
            s(&mag),
            "--accel",
            s(&accel),
            "-o",
            s(&out),
        ],
        Duration::from_secs(60),
    );
    assert_eq!(o.code, Some(1), "{o:#?}");
    assert!(
        o.stderr
            .contains("line 2: the accelerometer reading (0, 0, 1.000e200)"),
        "{}",
        o.stderr
    );
    assert_eq!(std::fs::read(&out).unwrap(), EXISTING);
}

// ---------------------------------------------------------------------------------------------
// 8. heading applies the calibration's axis maps
// ---------------------------------------------------------------------------------------------

fn statuses(headings: &str) -> Vec<String> {
    headings
        .lines()
        .skip(1)
        .map(|l| l.rsplit(',').next().unwrap().to_string())
        .collect()
}

fn ok_fraction(headings: &str) -> f64 {
    let all = statuses(headings);
    all.iter().filter(|s| *s == "ok").count() as f64 / all.len() as f64
}

#[test]
fn heading_applies_the_calibration_axes() {
    let dir = Tmp::new("heading-axes");
    let rec = dir.write("rec.csv", recording());
    // The recording's columns taken as chip axes mapped by +y+x-z (a rotation): the fit
    // records the map, and heading must apply it.
    let cal = dir.path("c.json");
    let o = cli(&[
        "fit",
        "--accel",
        s(&rec),
        "--mag",
        s(&rec),
        "--axes",
        "+y+x-z",
        "-o",
        s(&cal),
    ]);
    assert_eq!(o.code, Some(0), "{o:#?}");
    let recorded = calfile::read(&cal).unwrap().axes.unwrap();
    assert_eq!(
        (recorded.accel.as_str(), recorded.mag.as_str()),
        ("+y+x-z", "+y+x-z")
    );
    let implicit = cli(&["heading", "-c", s(&cal), "--input", s(&rec)]);
    let explicit = cli(&[
        "heading",
        "-c",
        s(&cal),
        "--input",
        s(&rec),
        "--axes",
        "+y+x-z",
    ]);
    assert_eq!(implicit.code, Some(0), "{implicit:#?}");
    assert_eq!(implicit.stdout, explicit.stdout);
    // The same calibration on the same rows in body axes (the map applied by hand) gives the
    // same headings: the truth here is the fit's own frame.
    let ok = ok_fraction(&implicit.stdout);
    println!("rows ok with the calibration's maps: {:.1} %", ok * 100.0);
    // Measured 90 %: the rest is the rotation's near-vertical poses; margin 10 points.
    assert!(ok > 0.8, "{ok}");
    // What heading gave before (the columns taken as body axes): mostly wrong.
    let file = calfile::read(&cal).unwrap();
    let rows =
        ecompass_cli::samples::read_samples(&rec, &ecompass_cli::samples::ReadOptions::default())
            .unwrap();
    let mut unmapped = Vec::new();
    let identity = ecompass_core::AxisMap::IDENTITY;
    ecompass_cli::cmd::heading::write_headings(
        &mut unmapped,
        &ecompass_cli::cmd::heading::compass_for(&file, None),
        &rows,
        (identity, identity),
    )
    .unwrap();
    let before = ok_fraction(&String::from_utf8(unmapped).unwrap());
    println!("rows ok without the maps: {:.1} %", before * 100.0);
    // Measured 0.8 %; margin 9 points.
    assert!(before < 0.1, "{before}");
    // An explicit map that disagrees is an error; nothing is written to stdout.
    let o = cli(&[
        "heading",
        "-c",
        s(&cal),
        "--input",
        s(&rec),
        "--axes",
        "+x+y+z",
    ]);
    assert_eq!(o.code, Some(1), "{o:#?}");
    assert!(o.stderr.contains(
        "the axis maps given (accelerometer +x+y+z, magnetometer +x+y+z) disagree with the calibration's (accelerometer +y+x-z, magnetometer +y+x-z)"
    ), "{}", o.stderr);
    assert_eq!(o.stdout, "");
    // Live, too.
    let o = cli(&[
        "heading",
        "-c",
        s(&cal),
        "--simulate",
        "--count",
        "2",
        "--mag-axes",
        "+x-y-z",
    ]);
    assert_eq!(o.code, Some(1), "{o:#?}");
    assert!(
        o.stderr.contains("disagree with the calibration's"),
        "{}",
        o.stderr
    );

    // A calibration made by `calibrate` with its own samples (saved in body axes): its chip
    // map is not applied to them again.
    let (good, samples) = session_in(&dir);
    let file = calfile::read(&good).unwrap();
    assert_eq!(file.axes.as_ref().unwrap().mag, "+x-y-z");
    assert_eq!(file.input_axes.as_ref().unwrap().mag, "+x+y+z");
    let o = cli(&["heading", "-c", s(&good), "--input", s(&samples)]);
    assert_eq!(o.code, Some(0), "{o:#?}");
    let ok = ok_fraction(&o.stdout);
    println!("rows ok, calibrate's own samples: {:.1} %", ok * 100.0);
    // Measured 91 %; margin 10 points.
    assert!(ok > 0.8, "{ok}");
}

// ---------------------------------------------------------------------------------------------
// 9. heading --skip-bad-rows keeps one output row per input row
// ---------------------------------------------------------------------------------------------

#[test]
fn heading_skip_bad_rows_keeps_one_row_per_input_row() {
    let dir = Tmp::new("heading-skip");
    let (cal, samples) = session_in(&dir);
    let text = std::fs::read_to_string(&samples).unwrap();
    let mut lines: Vec<String> = text.lines().take(101).map(str::to_string).collect();
    let clean = dir.write("clean.csv", lines.join("\n") + "\n");
    // File lines 11, 31, 51, 71 and 101 (output rows 10, 30, 50, 70, 100 after the header)
    // made bad each its own way: text, NaN, a missing field, an extra field, an empty cell.
    let header_fields = lines[0].split(',').count();
    let bad: [(usize, &str); 5] = [
        (10, "not_a_number"),
        (30, "not_finite"),
        (50, "too_few_columns"),
        (70, "too_many_columns"),
        (100, "not_a_number"),
    ];
    for (index, reason) in bad {
        let mut cells: Vec<&str> = lines[index].split(',').collect();
        match reason {
            "not_finite" => cells[4] = "NaN",
            "too_few_columns" => {
                cells.pop();
            }
            "too_many_columns" => cells.push("7"),
            _ if index == 10 => cells[4] = "abc",
            _ => cells[4] = "",
        }
        lines[index] = cells.join(",");
    }
    assert_eq!(lines[50].split(',').count(), header_fields - 1);
    let dirty = dir.write("dirty.csv", lines.join("\n") + "\n");
    let good = cli(&["heading", "-c", s(&cal), "--input", s(&clean)]);
    assert_eq!(good.code, Some(0), "{good:#?}");
    let o = cli(&[
        "heading",
        "-c",
        s(&cal),
        "--input",
        s(&dirty),
        "--skip-bad-rows",
    ]);
    assert_eq!(o.code, Some(0), "{o:#?}");
    assert!(
        o.stderr.contains(
            "note: 5 rows could not be read (lines 11, 31, 51, 71, 101); their status names why: \
             bad_row:not_a_number, bad_row:not_finite, bad_row:too_few_columns, \
             bad_row:too_many_columns"
        ),
        "{}",
        o.stderr
    );
    let got: Vec<&str> = o.stdout.lines().collect();
    let want: Vec<&str> = good.stdout.lines().collect();
    assert_eq!(got.len(), 101, "a header and one row per input row");
    for (k, (g, w)) in got.iter().zip(&want).enumerate() {
        match bad.iter().find(|(index, _)| *index == k) {
            Some((_, reason)) => assert_eq!(*g, format!(",,,bad_row:{reason}"), "output row {k}"),
            None => assert_eq!(g, w, "output row {k}"),
        }
    }
    // A saturated raw count and a bad position label (the simulated session's columns are raw
    // counts with a position column).
    let header: Vec<&str> = lines[0].split(',').collect();
    let position = header.iter().position(|h| *h == "position").unwrap();
    let mut more: Vec<String> = text.lines().take(6).map(str::to_string).collect();
    let mut cells: Vec<String> = more[2].split(',').map(str::to_string).collect();
    cells[5] = "32767".into();
    more[2] = cells.join(",");
    let mut cells: Vec<String> = more[4].split(',').map(str::to_string).collect();
    cells[position] = "7".into();
    more[4] = cells.join(",");
    let marked = dir.write("marked.csv", more.join("\n") + "\n");
    let o = cli(&[
        "heading",
        "-c",
        s(&cal),
        "--input",
        s(&marked),
        "--skip-bad-rows",
    ]);
    assert_eq!(o.code, Some(0), "{o:#?}");
    let statuses: Vec<&str> = o
        .stdout
        .lines()
        .skip(1)
        .map(|l| l.rsplit(',').next().unwrap())
        .collect();
    assert_eq!(statuses.len(), 5, "{}", o.stdout);
    assert_eq!(statuses[1], "bad_row:saturated", "{}", o.stdout);
    assert_eq!(statuses[3], "bad_row:bad_position", "{}", o.stdout);
    assert!(
        statuses.iter().all(|s| !s.is_empty() && *s != "bad_row"),
        "{statuses:?}"
    );
    // Without --skip-bad-rows the file is refused, naming the row.
    let o = cli(&["heading", "-c", s(&cal), "--input", s(&dirty)]);
    assert_eq!(o.code, Some(1));
    assert!(
        o.stderr
            .contains("line 11, column mx: \"abc\" is not a number"),
        "{}",
        o.stderr
    );
    assert_eq!(o.stdout, "");
    // A ragged row is still refused without it, as before.
    let mut ragged: Vec<&str> = text.lines().take(50).collect();
    ragged.push(&lines[50]);
    let ragged = dir.write("ragged.csv", ragged.join("\n") + "\n");
    let o = cli(&["heading", "-c", s(&cal), "--input", s(&ragged)]);
    assert_eq!(o.code, Some(1));
    assert!(
        o.stderr.contains(&format!(
            "line 51: {} fields where the header has {header_fields}",
            header_fields - 1
        )),
        "{}",
        o.stderr
    );
}

// ---------------------------------------------------------------------------------------------
// 11, 12. Outputs that are inputs, devices or links
// ---------------------------------------------------------------------------------------------

#[test]
fn export_refuses_an_output_that_is_its_input() {
    let dir = Tmp::new("same-file");
    let (cal, samples) = session_in(&dir);
    let message = "is the input";
    refused(
        &dir,
        &["export", "-c", s(&cal), "-o", s(&cal)],
        &cal,
        &[
            &format!("the output {} is the input {}", s(&cal), s(&cal)),
            "choose another output name (-o)",
        ],
    );
    // By another path: a relative one, a symlink, a hard link.
    let link = dir.path("link.json");
    std::os::unix::fs::symlink(&cal, &link).unwrap();
    let hard = dir.path("hard.json");
    std::fs::hard_link(&cal, &hard).unwrap();
    for other in [
        link.clone(),
        hard.clone(),
        dir.0.join(".").join("good.json"),
    ] {
        refused(
            &dir,
            &["export", "-c", s(&cal), "-o", s(&other)],
            &cal,
            &[message],
        );
    }
    // The report refuses to overwrite its inputs as well.
    let svg_named = dir.path("S.svg");
    std::fs::rename(&samples, &svg_named).unwrap();
    refused(
        &dir,
        &[
            "report",
            "-c",
            s(&cal),
            "--mag",
            s(&svg_named),
            "-o",
            s(&svg_named),
        ],
        &svg_named,
        &[message],
    );
    // So does `fit`: its --mag, --accel or --accel-from file as -o, by any name.
    let samples = svg_named;
    let samples_link = dir.path("samples-link.json");
    std::os::unix::fs::symlink(&samples, &samples_link).unwrap();
    for args in [
        vec!["fit", "--mag", s(&samples), "-o", s(&samples)],
        vec![
            "fit",
            "--accel",
            s(&samples),
            "--mag",
            s(&samples),
            "-o",
            s(&samples_link),
        ],
        vec![
            "fit",
            "--mag",
            s(&samples),
            "--accel-from",
            s(&cal),
            "-o",
            s(&cal),
        ],
    ] {
        let target = if args.contains(&s(&cal)) {
            &cal
        } else {
            &samples
        };
        refused(
            &dir,
            &args,
            target,
            &[message, "choose another output name (-o)"],
        );
    }
}

/// `calibrate` refuses a samples file that is its calibration output: one would overwrite the
/// other (the capture is not started).
#[test]
fn calibrate_refuses_a_samples_file_that_is_its_output() {
    let dir = Tmp::new("same-output");
    let out = dir.path("cal.json");
    let o = refused(
        &dir,
        &[
            "calibrate",
            "--simulate",
            "--plain",
            "-o",
            s(&out),
            "--samples",
            s(&out),
        ],
        &out,
        &[
            "is the calibration output",
            "give --samples and -o different names",
        ],
    );
    assert!(!o.stdout.contains("Step 1"), "{}", o.stdout);
}

#[test]
fn device_and_link_outputs_are_written_in_place() {
    let dir = Tmp::new("devices");
    let (cal, _) = session_in(&dir);
    let null = dir.path("null");
    std::os::unix::fs::symlink("/dev/null", &null).unwrap();
    for args in [
        vec!["export", "-c", s(&cal), "-o", "/dev/null"],
        vec!["export", "-c", s(&cal), "-o", s(&null)],
        vec!["record", "--simulate", "--duration", "1", "-o", "/dev/null"],
        vec!["record", "--simulate", "--duration", "1", "-o", s(&null)],
    ] {
        let o = cli(&args);
        assert_eq!(o.code, Some(0), "{args:?}: {o:#?}");
        use std::os::unix::fs::FileTypeExt;
        let meta = std::fs::metadata("/dev/null").unwrap();
        assert!(meta.file_type().is_char_device(), "/dev/null was replaced");
        assert!(std::fs::symlink_metadata(&null)
            .unwrap()
            .file_type()
            .is_symlink());
    }
    // A FIFO gets the export through it, in place.
    let fifo = dir.path("fifo");
    let made = Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success());
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || {
            let mut text = String::new();
            std::fs::File::open(&fifo)
                .unwrap()
                .read_to_string(&mut text)
                .unwrap();
            text
        })
    };
    let o = cli(&["export", "-c", s(&cal), "--format", "c", "-o", s(&fifo)]);
    assert_eq!(o.code, Some(0), "{o:#?}");
    let through = reader.join().unwrap();
    let direct = cli(&["export", "-c", s(&cal), "--format", "c"]).stdout;
    assert_eq!(through, direct);
    use std::os::unix::fs::FileTypeExt;
    assert!(std::fs::symlink_metadata(&fifo)
        .unwrap()
        .file_type()
        .is_fifo());
    // A symlink to a regular file: the target is replaced, the link stays.
    let target = dir.write("target.rs", EXISTING);
    let link = dir.path("link.rs");
    std::os::unix::fs::symlink(&target, &link).unwrap();
    let o = cli(&["export", "-c", s(&cal), "-o", s(&link)]);
    assert_eq!(o.code, Some(0), "{o:#?}");
    assert!(std::fs::symlink_metadata(&link)
        .unwrap()
        .file_type()
        .is_symlink());
    let rust = cli(&["export", "-c", s(&cal)]).stdout;
    assert_eq!(std::fs::read_to_string(&target).unwrap(), rust);
    // A folder is refused.
    let folder = dir.path("folder");
    std::fs::create_dir(&folder).unwrap();
    let o = cli(&["export", "-c", s(&cal), "-o", s(&folder)]);
    assert_eq!(o.code, Some(1));
    assert!(o.stderr.contains("it is a folder"), "{}", o.stderr);
    assert_eq!(
        dir.names(),
        [
            "S.csv",
            "fifo",
            "folder",
            "good.json",
            "link.rs",
            "null",
            "target.rs"
        ]
    );
}

// ---------------------------------------------------------------------------------------------
// 13, 14. Signals and concurrent writers (child processes running this test binary)
// ---------------------------------------------------------------------------------------------

/// The environment variable that makes a test its own child process: its value is the job.
const CHILD: &str = "ECOMPASS_REL2_CHILD";

/// Runs this test binary's test `name` as a child with `job` (and `arg`) in the environment.
fn child(name: &str, job: &str, arg: &Path) -> Command {
    // The test's name as the harness knows it: its module path without the binary's name.
    let module = module_path!().split_once("::").map_or("", |(_, m)| m);
    let exact = format!("{module}::{name}");
    let mut command = Command::new(std::env::current_exe().unwrap());
    command
        .args(["--exact", &exact, "--nocapture", "--test-threads", "1"])
        .env(CHILD, job)
        .env("ECOMPASS_REL2_ARG", arg);
    command
}

fn child_arg() -> PathBuf {
    PathBuf::from(std::env::var_os("ECOMPASS_REL2_ARG").unwrap())
}

#[test]
fn signals_remove_the_temporary_file() {
    if std::env::var(CHILD).as_deref() == Ok("hold") {
        // The child: the real handler, and a write that stalls part way (a slow disk) until
        // the signal comes.
        ecompass_cli::signals::install();
        let result = ecompass_cli::atomic::write_atomic_with(&child_arg(), true, |out| {
            out.write_all(b"{\"partial\": ")?;
            out.flush()?;
            // Stall until the signal ends the process (a read of stdin could end early on an
            // end of file under a loaded test run, and finish the write).
            loop {
                std::thread::sleep(Duration::from_millis(50));
            }
        });
        panic!("the signal did not end the process: {result:?}");
    }
    for signal in ["INT", "TERM", "HUP"] {
        let dir = Tmp::new(&format!("signal-{signal}"));
        let out = dir.write("c.json", EXISTING);
        let before = dir.names();
        let mut process = child("signals_remove_the_temporary_file", "hold", &out)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let start = Instant::now();
        let temp = loop {
            let found = dir
                .names()
                .into_iter()
                .find(|n| n.starts_with(".c.json.tmp-"));
            if let Some(name) = found {
                let path = dir.path(&name);
                if std::fs::read(&path).unwrap_or_default() == b"{\"partial\": " {
                    break path;
                }
            }
            assert!(
                start.elapsed() < Duration::from_secs(60),
                "no temporary file"
            );
            std::thread::sleep(Duration::from_millis(5));
        };
        let kill = Command::new("kill")
            .args([&format!("-{signal}"), &process.id().to_string()])
            .status()
            .unwrap();
        assert!(kill.success());
        let status = process.wait().unwrap();
        let mut stderr = String::new();
        process
            .stderr
            .take()
            .unwrap()
            .read_to_string(&mut stderr)
            .unwrap();
        assert_eq!(
            status.code(),
            Some(130),
            "SIG{signal}: {status:?}\n{stderr}"
        );
        assert!(!temp.exists(), "SIG{signal} left {}", temp.display());
        // A signal that lands after the backup step leaves `c.json.bak`: a whole copy of the
        // untouched original, which is allowed; nothing else may appear.
        let names: Vec<_> = dir
            .names()
            .into_iter()
            .filter(|n| {
                !(n.ends_with(".bak")
                    && std::fs::read(out.with_extension("json.bak"))
                        .ok()
                        .as_deref()
                        == Some(EXISTING))
            })
            .collect();
        assert_eq!(names, before, "SIG{signal}");
        assert_eq!(std::fs::read(&out).unwrap(), EXISTING);
        drop(process.stdin.take());
    }
}

#[test]
fn signals_end_the_binary_with_130() {
    // The binary installs the handler for every command: a long `record` ended by SIGTERM
    // exits 130 (not killed by the signal) and leaves nothing.
    let dir = Tmp::new("signal-binary");
    let out = dir.path("r.csv");
    let mut process = Command::new(BIN)
        .args(["record", "--simulate", "--duration", "40000", "-o", s(&out)])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until it is recording (its first line on stderr).
    let mut stderr = std::io::BufReader::new(process.stderr.take().unwrap());
    let mut line = String::new();
    std::io::BufRead::read_line(&mut stderr, &mut line).unwrap();
    assert!(line.starts_with("recording 2000000 samples"), "{line}");
    let kill = Command::new("kill")
        .args(["-TERM", &process.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let status = process.wait().unwrap();
    assert_eq!(status.code(), Some(130), "{status:?}");
    assert!(dir.names().is_empty(), "{:?}", dir.names());
}

/// Writer `id`'s calibration number `k`: the field tells whose and which.
fn numbered(id: u32, k: u32) -> CalibrationFile {
    let mut file = CalibrationFile::new(
        AccelCalibration::new(
            [[1e-3, 0.0, 0.0], [0.0, 1e-3, 0.0], [0.0, 0.0, 1e-3]],
            [0.0; 3],
        ),
        MagCalibration::new(
            [[0.15, 0.0, 0.0], [0.0, 0.15, 0.0], [0.0, 0.0, 0.15]],
            [1.0; 3],
        ),
    );
    file.field = Some(f64::from(id * 1000 + k + 1));
    file.dip_deg = Some(60.0);
    // Long enough that a write takes more than one system call.
    file.quality =
        serde_json::from_value(serde_json::json!({ "padding": "x".repeat(200_000) })).unwrap();
    file
}

#[test]
fn concurrent_writers_keep_a_whole_backup() {
    const WRITERS: u32 = 8;
    const WRITES: u32 = 40;
    if std::env::var(CHILD).as_deref() == Ok("write") {
        let id: u32 = std::env::var("ECOMPASS_REL2_ID").unwrap().parse().unwrap();
        for k in 0..WRITES {
            calfile::write(&child_arg(), &numbered(id, k)).unwrap();
        }
        return;
    }
    let dir = Tmp::new("concurrent");
    let out = dir.path("c.json");
    calfile::write(&out, &numbered(WRITERS + 1, 0)).unwrap();
    calfile::write(&out, &numbered(WRITERS + 1, 1)).unwrap();
    let bak = dir.path("c.json.bak");
    let writers: Vec<_> = (0..WRITERS)
        .map(|id| {
            child("concurrent_writers_keep_a_whole_backup", "write", &out)
                .env("ECOMPASS_REL2_ID", id.to_string())
                .stdout(Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect();
    let waiter = std::thread::spawn(move || {
        writers
            .into_iter()
            .all(|mut w| w.wait().is_ok_and(|status| status.success()))
    });
    // While they write, the file and its backup are always one whole output each.
    let mut checks = 0;
    let mut fields = std::collections::BTreeSet::new();
    while !waiter.is_finished() {
        for path in [&out, &bak] {
            let file = calfile::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            fields.insert(file.field.unwrap() as u64);
            checks += 1;
        }
    }
    assert!(waiter.join().unwrap(), "a writer failed");
    println!(
        "{checks} reads of the file and its backup, all whole ({} different outputs seen)",
        fields.len()
    );
    assert!(fields.len() > 2, "the readers saw the writes: {fields:?}");
    calfile::read(&out).unwrap();
    calfile::read(&bak).unwrap();
    assert_eq!(
        dir.names(),
        ["c.json", "c.json.bak"],
        "no temporary file left"
    );
}

// ---------------------------------------------------------------------------------------------
// 15. Exports take no text from the file; f32 range
// ---------------------------------------------------------------------------------------------

fn good_value() -> serde_json::Value {
    serde_json::from_slice(&session().0).unwrap()
}

#[test]
fn calibration_fields_are_validated_and_exports_take_no_text() {
    let dir = Tmp::new("injection");
    let out = dir.path("out.h");
    let refuse = |value: serde_json::Value, needle: &str| {
        let cal = dir.write("cal.json", value.to_string());
        for format in ["rust", "c"] {
            refused(
                &dir,
                &["export", "-c", s(&cal), "--format", format, "-o", s(&out)],
                &out,
                &["is not a usable calibration", needle],
            );
        }
        std::fs::remove_file(&cal).unwrap();
    };
    let with = |key: &str, value: serde_json::Value| {
        let mut v = good_value();
        v[key] = value;
        v
    };
    refuse(
        with("created", "2026-12-17 */ int backdoor(void); /*".into()),
        "created \"2026-12-17 */ int backdoor(void); /*\" is not a date YYYY-MM-DD",
    );
    refuse(
        with("created", "2026-02-30".into()),
        "created \"2026-02-30\" is not a date",
    );
    refuse(
        with(
            "axes",
            serde_json::json!({"accel": "-x+y+z\npub static BACKDOOR: u8 = 0; //", "mag": "+x-y-z"}),
        ),
        "axes.accel \"-x+y+z\\npub static BACKDOOR: u8 = 0; //\" is not an axis map",
    );
    refuse(
        with(
            "axes",
            serde_json::json!({"accel": "-x+y+z", "mag": "+x+x+z"}),
        ),
        "axes.mag \"+x+x+z\" is not an axis map: axis map uses chip axis x twice",
    );
    refuse(
        with(
            "input_axes",
            serde_json::json!({"accel": "+x+y+q", "mag": "+x+y+z"}),
        ),
        "axes.accel \"+x+y+q\" is not an axis map",
    );
    refuse(
        with("sensor", "LSM303AGR\n#include \"/etc/passwd\"".into()),
        "sensor \"LSM303AGR\\n#include \\\"/etc/passwd\\\"\" is not a name",
    );
    refuse(
        with("field_unit", "furlongs".into()),
        "field_unit \"furlongs\" is not one of uT, nT, mT, gauss, G, mG, raw, counts",
    );
    let mut v = good_value();
    v["location"] = serde_json::json!({
        "model": "WMM2025*/", "location": {"lat_deg": 50.0, "lon_deg": 14.4, "alt_m": 0.0},
        "date": "2026-12-13", "declination_deg": 5.0, "inclination_deg": 66.0, "total_ut": 49.0,
        "horizontal_ut": 20.0, "declination_sigma_deg": 0.4, "inclination_sigma_deg": 0.2,
        "total_sigma_ut": 0.15, "zone": null
    });
    refuse(
        v.clone(),
        "location.model \"WMM2025*/\" is not a model name",
    );
    v["location"]["model"] = "WMM2025".into();
    v["location"]["location"]["lat_deg"] = 91.0.into();
    refuse(v, "location.location:");

    // Code built in memory without validation still gets no free text into the source.
    let mut file: CalibrationFile = serde_json::from_value(good_value()).unwrap();
    file.created = Some("*/ evil(); /*".into());
    file.axes = Some(AxesRecord {
        accel: "+x+y+z\nevil();".into(),
        mag: "+x+y+z */ evil(); /*".into(),
    });
    for source in [to_rust(&file, FloatType::F32), to_c(&file, FloatType::F64)] {
        assert!(!source.contains("evil"), "{source}");
    }

    // Values f32 cannot hold: refused with --float f32, exported with f64.
    let cal_out = dir.path("out.rs");
    for (path, value, needle) in [
        (
            ["mag", "offset"],
            serde_json::json!([1e300, 0.0, 0.0]),
            "mag.offset entry 1 is 1e300, beyond the range of f32 (±3.4028235e38): it would become inf",
        ),
        (
            ["accel", "offset"],
            serde_json::json!([0.0, -1e-50, 0.0]),
            "below the smallest normal f32 (1.1754944e-38): it would lose its precision or become 0",
        ),
    ] {
        let mut v = good_value();
        v[path[0]][path[1]] = value;
        let cal = dir.write("cal.json", v.to_string());
        for format in ["rust", "c"] {
            refused(
                &dir,
                &["export", "-c", s(&cal), "--format", format, "--float", "f32", "-o", s(&cal_out)],
                &cal_out,
                &["cannot be exported", needle, "hint: export with --float f64"],
            );
        }
        let o = cli(&["export", "-c", s(&cal), "--float", "f64"]);
        assert_eq!(o.code, Some(0), "{o:#?}");
        std::fs::remove_file(&cal).unwrap();
    }
    let mut v = good_value();
    v["accel"]["matrix"][0][1] = 1e-50.into();
    let cal = dir.write("cal.json", v.to_string());
    refused(
        &dir,
        &["export", "-c", s(&cal), "-o", s(&cal_out)],
        &cal_out,
        &["accel.matrix row 1 entry 2 is"],
    );
}

// ---------------------------------------------------------------------------------------------
// 16. Axis maps starting with a sign
// ---------------------------------------------------------------------------------------------

#[test]
fn axis_maps_may_start_with_a_sign() {
    let dir = Tmp::new("hyphen");
    // Unlabelled, so a rotated map keeps the still poses consistent.
    let samples = dir.write("rec.csv", recording());
    // As the help's example reads: a space, then a map starting with `-`.
    let out = dir.path("r.csv");
    let o = cli(&[
        "record",
        "--simulate",
        "--duration",
        "1",
        "--axes",
        "-x-y+z",
        "-o",
        s(&out),
    ]);
    assert_eq!(o.code, Some(0), "{o:#?}");
    let cal = dir.path("c.json");
    let o = cli(&[
        "fit",
        "--accel",
        s(&samples),
        "--mag",
        s(&samples),
        "--accel-axes",
        "-x-y+z",
        "--mag-axes",
        "-x-y+z",
        "-o",
        s(&cal),
    ]);
    assert!(!o.stderr.contains("unexpected argument"), "{}", o.stderr);
    assert_eq!(o.code, Some(0), "{o:#?}");
    let axes = calfile::read(&cal).unwrap().axes.unwrap();
    assert_eq!(
        (axes.accel.as_str(), axes.mag.as_str()),
        ("-x-y+z", "-x-y+z")
    );
    let o = cli(&[
        "heading",
        "-c",
        s(&cal),
        "--input",
        s(&samples),
        "--axes",
        "-x-y+z",
    ]);
    assert_eq!(o.code, Some(0), "{o:#?}");
    // A bad map starting with a sign is the map's error, not the parser's.
    let o = cli(&[
        "fit",
        "--mag",
        s(&samples),
        "--mag-axes",
        "-x-x+z",
        "-o",
        s(&cal),
    ]);
    assert_eq!(o.code, Some(1), "{o:#?}");
    assert!(o.stderr.contains("--mag-axes \"-x-x+z\""), "{}", o.stderr);
}
