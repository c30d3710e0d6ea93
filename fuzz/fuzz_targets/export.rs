//! `export` on arbitrary calibration text: never a panic; for a file the reader accepts, every
//! format either refuses (a value the float type cannot hold) or writes source that takes no
//! text from the file (the same source as from the file stripped of every free-text field, with
//! its date and axis maps re-rendered from their parsed values), whose number literals all hold
//! in the chosen float type, and whose C comments are balanced; the JSON export reads back to
//! the same calibration (numbers within a few ULP, see [`close`]).
#![no_main]

use ecompass_cli::args::{ExportFormat, FloatType};
use ecompass_cli::calfile::{parse, AxesRecord, CalibrationFile};
use ecompass_cli::export::{render, to_c, to_rust};
use libfuzzer_sys::fuzz_target;

/// The file with every free-text field left out or re-rendered from its parsed value.
fn stripped(file: &CalibrationFile) -> CalibrationFile {
    let mut clean = file.clone();
    clean.created = file
        .created
        .as_deref()
        .and_then(|d| d.parse::<ecompass_cli::date::Date>().ok())
        .map(|d| d.to_string());
    clean.axes = file
        .axes
        .as_ref()
        .and_then(|a| a.maps().ok())
        .map(|(accel, mag)| AxesRecord {
            accel: accel.to_string(),
            mag: mag.to_string(),
        });
    clean.input_axes = None;
    clean.sensor = None;
    clean.field_unit = None;
    clean.quality = None;
    clean.location = None;
    clean
}

/// Every token of `source` that reads as a number.
fn numbers(source: &str) -> Vec<f64> {
    source
        .split(|c: char| !(c.is_ascii_digit() || "eE+-.".contains(c)))
        .filter(|t| t.bytes().any(|b| b.is_ascii_digit()))
        .filter_map(|t| t.parse::<f64>().ok())
        .collect()
}

/// The same JSON, numbers within 4 ε (relative; a few ULP): serde_json's default float parser reads a number of
/// more than 17 significant digits up to 1 ULP off, so a file written and read back can move by
/// that much (the first run of this target found it; `float_roundtrip` would make it exact).
fn close(a: &serde_json::Value, b: &serde_json::Value) -> bool {
    use serde_json::Value;
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => match (x.as_f64(), y.as_f64()) {
            (Some(x), Some(y)) => {
                x == y
                    || (x - y).abs()
                        <= 4.0 * f64::EPSILON * x.abs().max(y.abs()).max(f64::MIN_POSITIVE)
            }
            _ => x == y,
        },
        (Value::Array(x), Value::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(x, y)| close(x, y))
        }
        (Value::Object(x), Value::Object(y)) => {
            x.len() == y.len() && x.iter().all(|(k, v)| y.get(k).is_some_and(|w| close(v, w)))
        }
        _ => a == b,
    }
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(file) = parse(text) else {
        return;
    };
    let clean = stripped(&file);
    for float in [FloatType::F32, FloatType::F64] {
        for format in [ExportFormat::Rust, ExportFormat::C, ExportFormat::Json] {
            let Ok(source) = render(&file, format, float) else {
                assert_eq!(float, FloatType::F32, "only f32 can refuse a valid file");
                continue;
            };
            match format {
                ExportFormat::Rust => assert_eq!(source, to_rust(&clean, float)),
                ExportFormat::C => {
                    assert_eq!(source, to_c(&clean, float));
                    assert_eq!(source.matches("/*").count(), source.matches("*/").count());
                }
                ExportFormat::Json => {
                    let back = parse(&source).expect("the JSON export reads back");
                    let (a, b) = (serde_json::to_value(&back), serde_json::to_value(&file));
                    assert!(close(&a.unwrap(), &b.unwrap()), "{source}");
                    continue;
                }
            }
            if float == FloatType::F32 {
                for x in numbers(&source) {
                    let narrow = x as f32;
                    assert!(
                        narrow.is_finite() && (x == 0.0 || narrow.is_normal()),
                        "{x}"
                    );
                }
            }
        }
    }
});
