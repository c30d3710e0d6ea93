//! Units: a field or a gravity that no sensor on Earth gives is refused, naming the unit the
//! numbers look like, and a field read in a known unit is stored in µT (issue 13, items 5-6).

use ecompass_sim::Scenario;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The simulated LSM303AGR session in physical units: accelerometer 1 mg/LSB (in `accel_unit`
/// per g), magnetometer 1.5 mG/LSB = 0.15 µT (times `mag_per_ut`), under the given suffixes.
fn session(dir: &Path, name: &str, accel: (&str, f64), mag: (&str, f64)) -> PathBuf {
    let data = Scenario::clean(3).generate();
    let (a_suffix, a_per_g) = accel;
    let (m_suffix, m_per_ut) = mag;
    let mut csv = format!(
        "t,ax{a_suffix},ay{a_suffix},az{a_suffix},mx{m_suffix},my{m_suffix},mz{m_suffix},position\n"
    );
    for s in data.positions.iter().chain(&data.dance) {
        let a = s.accel.map(|c| f64::from(c) * 1e-3 * a_per_g);
        let m = s.mag.map(|c| f64::from(c) * 0.15 * m_per_ut);
        let p = s.position.map_or(String::new(), |p| p.to_string());
        writeln!(
            csv,
            "{},{},{},{},{},{},{},{p}",
            s.t, a[0], a[1], a[2], m[0], m[1], m[2]
        )
        .unwrap();
    }
    let path = dir.join(name);
    std::fs::write(&path, csv).unwrap();
    path
}

fn fit(dir: &Path, input: &Path, with_accel: bool, extra: &[&str]) -> (Output, PathBuf) {
    let out = dir.join(format!(
        "{}.json",
        input.file_stem().unwrap().to_string_lossy()
    ));
    let mut command = Command::new(env!("CARGO_BIN_EXE_ecompass-cli"));
    command.arg("fit");
    if with_accel {
        command.arg("--accel").arg(input);
    }
    let output = command
        .arg("--mag")
        .arg(input)
        .arg("-o")
        .arg(&out)
        .args(extra)
        .output()
        .unwrap();
    (output, out)
}

fn text(output: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    )
}

fn temp_dir() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ecompass-units-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn fields_outside_earths_range_are_refused_naming_the_likely_unit() {
    let dir = temp_dir();
    // (suffix, numbers per µT, accepted, the unit named in the refusal).
    let cases = [
        ("_uT", 1.0, true, ""),
        ("_gauss", 0.01, true, ""),
        ("_mG", 10.0, true, ""),
        ("_uT", 0.01, false, "gauss"),
        ("_gauss", 1.0, false, "µT"),
        ("_nT", 0.01, false, "gauss"),
    ];
    for (k, (suffix, per_ut, accepted, named)) in cases.into_iter().enumerate() {
        let input = session(&dir, &format!("s{k}.csv"), ("_g", 1.0), (suffix, per_ut));
        let (output, out) = fit(&dir, &input, true, &[]);
        let all = text(&output);
        assert_eq!(
            output.status.success(),
            accepted,
            "{suffix} ×{per_ut}:\n{all}"
        );
        if accepted {
            // Item 6: stored in µT whatever the column unit, and the calibration outputs µT.
            let json: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
            let field = json["field"].as_f64().unwrap();
            assert_eq!(json["field_unit"], "uT");
            println!("{suffix} ×{per_ut}: field {field:.3} µT");
            // The simulated field: 480 mG = 48 µT, times the device's scale errors (±3 %).
            assert!((44.0..=52.0).contains(&field), "{suffix}: {field} µT");
            let quality_ut = json["quality"]["field_ut"].as_f64().unwrap();
            assert!(
                (quality_ut - field).abs() < 1e-6 * field,
                "{quality_ut} vs {field}"
            );
        } else {
            assert!(
                !out.exists(),
                "{suffix}: a refused fit wrote {}",
                out.display()
            );
            assert!(all.contains("Earth's field is 22-67 µT"), "{all}");
            assert!(
                all.contains(&format!("the numbers look like {named}")),
                "{suffix} ×{per_ut}: {all}"
            );
            // The override keeps it, with a warning.
            let (kept, out) = fit(&dir, &input, true, &["--accept-field-mismatch"]);
            assert!(kept.status.success(), "{}", text(&kept));
            assert!(
                text(&kept).contains("warning: the field is"),
                "{}",
                text(&kept)
            );
            assert!(out.exists());
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn accelerometer_columns_not_in_g_are_refused_without_an_accel_file() {
    let dir = temp_dir().join("accel");
    std::fs::create_dir_all(&dir).unwrap();
    // (suffix, numbers per g, accepted, named).
    let cases = [
        ("", 9.80665, false, "m/s²"),
        ("", 1000.0, false, "mg"),
        ("", 16384.0, false, "raw counts"),
        ("_mps2", 9.80665, true, ""),
        ("", 1.0, true, ""),
    ];
    for (k, (suffix, per_g, accepted, named)) in cases.into_iter().enumerate() {
        let input = session(&dir, &format!("a{k}.csv"), (suffix, per_g), ("_uT", 1.0));
        let (output, out) = fit(&dir, &input, false, &[]);
        let all = text(&output);
        assert_eq!(
            output.status.success(),
            accepted,
            "ax{suffix} ×{per_g}:\n{all}"
        );
        if !accepted {
            assert!(!out.exists());
            assert!(all.contains("not in g"), "{all}");
            assert!(all.contains(named), "{named}: {all}");
            // The file labels the six positions: the refusal names the fit that uses them.
            assert!(
                all.contains("fit the accelerometer from them: --accel with the same file"),
                "{all}"
            );
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}
