//! `export`: a calibration as Rust source (a `const` built by ecompass-core's const
//! constructors), a C header, or normalised JSON.

use crate::args::ExportFormat;
use crate::args::FloatType;
use crate::calfile::CalibrationFile;
use ecompass_core::AxisMap;

/// The target language of a literal.
#[derive(Clone, Copy)]
enum Lang {
    Rust,
    C,
}

/// A number as a literal that reads back to the same value in the chosen type.
fn literal(x: f64, float: FloatType, lang: Lang) -> String {
    // `{:?}` prints the shortest text that round-trips (`1.0`, `1e-5`, `-0.0`): valid in both
    // languages; C needs the `f` suffix to keep a `float` literal single precision.
    match (float, lang) {
        (FloatType::F32, Lang::Rust) => format!("{:?}", x as f32),
        (FloatType::F32, Lang::C) => format!("{:?}f", x as f32),
        (FloatType::F64, _) => format!("{x:?}"),
    }
}

/// `[a, b, c]` (Rust) or `{a, b, c}` (C).
fn vector(v: &[f64; 3], float: FloatType, lang: Lang) -> String {
    let [a, b, c] = v.map(|x| literal(x, float, lang));
    match lang {
        Lang::Rust => format!("[{a}, {b}, {c}]"),
        Lang::C => format!("{{{a}, {b}, {c}}}"),
    }
}

/// A row-major 3×3 as nested rows.
fn rows(matrix: &[[f64; 3]; 3], float: FloatType, lang: Lang) -> String {
    let [a, b, c] = matrix.map(|row| vector(&row, float, lang));
    match lang {
        Lang::Rust => format!("[{a}, {b}, {c}]"),
        Lang::C => format!("{{{a}, {b}, {c}}}"),
    }
}

/// The creation date, re-rendered from its parsed value: no text of the file reaches the
/// generated source (a date that does not parse is left out).
fn created(file: &CalibrationFile) -> Option<crate::date::Date> {
    file.created.as_deref()?.parse().ok()
}

/// The axis maps, re-rendered from their parsed values (maps that do not parse are left out).
fn axes(file: &CalibrationFile) -> Option<(AxisMap, AxisMap)> {
    file.axes.as_ref()?.maps().ok()
}

/// Every number the export writes, named for messages.
fn numbers(file: &CalibrationFile) -> Vec<(String, f64)> {
    let mut all = Vec::new();
    for (name, matrix, offset) in [
        ("accel", &file.accel.matrix, &file.accel.offset),
        ("mag", &file.mag.matrix, &file.mag.offset),
    ] {
        for (i, row) in matrix.iter().enumerate() {
            for (j, &x) in row.iter().enumerate() {
                all.push((format!("{name}.matrix row {} entry {}", i + 1, j + 1), x));
            }
        }
        for (k, &x) in offset.iter().enumerate() {
            all.push((format!("{name}.offset entry {}", k + 1), x));
        }
    }
    if let (Some(field), Some(dip)) = (file.field, file.dip_deg) {
        all.push(("field".into(), field));
        all.push(("dip (radians)".into(), dip.to_radians()));
    }
    all
}

/// Checks that every number survives the float type: with `f32`, a value beyond its range
/// (it would become `inf`) or below its smallest normal number (it would lose its precision or
/// become 0) is refused.
pub fn check_float(file: &CalibrationFile, float: FloatType) -> Result<(), String> {
    for (name, x) in numbers(file) {
        if !x.is_finite() {
            return Err(format!("{name} is {x}, not a finite number"));
        }
        if float == FloatType::F32 && x != 0.0 {
            let narrow = x as f32;
            if !narrow.is_finite() {
                return Err(format!(
                    "{name} is {x:e}, beyond the range of f32 (±{:e}): it would become inf",
                    f32::MAX
                ));
            }
            if !narrow.is_normal() {
                return Err(format!(
                    "{name} is {x:e}, below the smallest normal f32 ({:e}): it would lose its precision or become 0",
                    f32::MIN_POSITIVE
                ));
            }
        }
    }
    Ok(())
}

/// The export of a validated calibration in `format`, after [`check_float`].
pub fn render(
    file: &CalibrationFile,
    format: ExportFormat,
    float: FloatType,
) -> Result<String, String> {
    check_float(file, float)?;
    Ok(match format {
        ExportFormat::Rust => to_rust(file, float),
        ExportFormat::C => to_c(file, float),
        ExportFormat::Json => serde_json::to_string_pretty(file).map_err(|e| e.to_string())? + "\n",
    })
}

/// Rust source defining `CALIBRATION` (and `ACCEL_AXES`/`MAG_AXES` text when recorded).
pub fn to_rust(file: &CalibrationFile, float: FloatType) -> String {
    let ty = match float {
        FloatType::F32 => "f32",
        FloatType::F64 => "f64",
    };
    let mut out = String::new();
    out.push_str("// Calibration exported by ecompass-cli");
    if let Some(created) = created(file) {
        out.push_str(&format!(" (made {created})"));
    }
    out.push_str(".\n// Raw readings must be mapped to body axes first");
    if let Some((accel, mag)) = axes(file) {
        out.push_str(&format!(": accelerometer {accel}, magnetometer {mag}"));
    }
    out.push_str(".\n");
    out.push_str("use ecompass_core::{AccelCalibration, Calibration, MagCalibration};\n\n");
    out.push_str(
        "/// The accelerometer and magnetometer calibration, with the reference field and dip.\n",
    );
    out.push_str(&format!(
        "pub const CALIBRATION: Calibration<{ty}> = Calibration::new(\n"
    ));
    for (name, matrix, offset) in [
        ("AccelCalibration", &file.accel.matrix, &file.accel.offset),
        ("MagCalibration", &file.mag.matrix, &file.mag.offset),
    ] {
        out.push_str(&format!("    {name}::new(\n        [\n"));
        for row in matrix {
            out.push_str(&format!(
                "            {},\n",
                vector(row, float, Lang::Rust)
            ));
        }
        out.push_str(&format!(
            "        ],\n        {},\n    ),\n",
            vector(offset, float, Lang::Rust)
        ));
    }
    out.push(')');
    if let (Some(field), Some(dip)) = (file.field, file.dip_deg) {
        out.push_str(&format!(
            "\n.with_reference({}, {})",
            literal(field, float, Lang::Rust),
            literal(dip.to_radians(), float, Lang::Rust)
        ));
    }
    out.push_str(";\n");
    if let Some((accel, mag)) = axes(file) {
        out.push_str(&format!(
            "\n/// Accelerometer chip-to-body axis map (`AxisMap::parse_mirrored`).\npub const ACCEL_AXES: &str = \"{accel}\";\n"
        ));
        out.push_str(&format!(
            "/// Magnetometer chip-to-body axis map (`AxisMap::parse`).\npub const MAG_AXES: &str = \"{mag}\";\n"
        ));
    }
    out
}

/// A C header with the calibration as `static const` arrays.
pub fn to_c(file: &CalibrationFile, float: FloatType) -> String {
    let ty = match float {
        FloatType::F32 => "float",
        FloatType::F64 => "double",
    };
    let mut out = String::new();
    out.push_str("/* Calibration exported by ecompass-cli");
    if let Some(created) = created(file) {
        out.push_str(&format!(" (made {created})"));
    }
    out.push_str(
        ".\n * Accelerometer: A = ACCEL_MATRIX * R + ACCEL_OFFSET (g, gravity-positive).\n",
    );
    out.push_str(
        " * Magnetometer:  M = MAG_MATRIX * (R - MAG_OFFSET). Matrices are row-major. */\n",
    );
    out.push_str("#ifndef ECOMPASS_CALIBRATION_H\n#define ECOMPASS_CALIBRATION_H\n\n");
    out.push_str(&format!(
        "static const {ty} ECOMPASS_ACCEL_MATRIX[3][3] = {};\n",
        rows(&file.accel.matrix, float, Lang::C)
    ));
    out.push_str(&format!(
        "static const {ty} ECOMPASS_ACCEL_OFFSET[3] = {};\n",
        vector(&file.accel.offset, float, Lang::C)
    ));
    out.push_str(&format!(
        "static const {ty} ECOMPASS_MAG_MATRIX[3][3] = {};\n",
        rows(&file.mag.matrix, float, Lang::C)
    ));
    out.push_str(&format!(
        "static const {ty} ECOMPASS_MAG_OFFSET[3] = {};\n",
        vector(&file.mag.offset, float, Lang::C)
    ));
    if let (Some(field), Some(dip)) = (file.field, file.dip_deg) {
        out.push_str(&format!(
            "/* Reference for the disturbance check: |M| and dip (radians) at calibration. */\n\
             static const {ty} ECOMPASS_REFERENCE_FIELD = {};\n\
             static const {ty} ECOMPASS_REFERENCE_DIP = {};\n",
            literal(field, float, Lang::C),
            literal(dip.to_radians(), float, Lang::C)
        ));
    }
    if let Some((accel, mag)) = axes(file) {
        out.push_str(&format!(
            "/* Chip-to-body axis maps: accelerometer {accel}, magnetometer {mag}. */\n"
        ));
    }
    out.push_str("\n#endif /* ECOMPASS_CALIBRATION_H */\n");
    out
}
