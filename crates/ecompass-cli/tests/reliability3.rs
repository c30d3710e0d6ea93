//! Reliability, round 3 (issue 13, items 7 and 10): survey shots with swapped columns, and a
//! refusal that names a short arc with its measured extent. Each test is a row of the catalogue
//! in docs/RELIABILITY.md, which quotes the messages asserted here.
//!
//! Refusals are checked as in `reliability.rs`: exit 1, the message, no file created in the
//! folder and an existing output byte-identical.

use std::path::{Path, PathBuf};
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_ecompass-cli");

/// What an existing output holds before a refused run; it must hold it after.
const EXISTING: &[u8] = b"{\"format\": \"an older file, kept byte for byte\"}\n";

/// A temporary folder, removed on drop.
struct Tmp(PathBuf);

impl Tmp {
    fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("ecompass-rel3-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Tmp(dir)
    }

    fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }

    fn write(&self, name: &str, bytes: impl AsRef<[u8]>) -> PathBuf {
        let path = self.path(name);
        std::fs::write(&path, bytes).unwrap();
        path
    }

    fn names(&self) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(&self.0)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }
}

impl Drop for Tmp {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[derive(Debug)]
struct Outcome {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

fn cli(args: &[&str]) -> Outcome {
    let out = Command::new(BIN).args(args).output().unwrap();
    Outcome {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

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

/// BROAD trial 09's quasi-static samples (as `crates/ecompass-core/tests/truth.rs` selects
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
