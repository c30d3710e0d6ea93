//! `export`: a calibration as Rust source (a `const` built by ecompass-core's const
//! constructors), a C header, or normalised JSON.

use crate::calfile::CalibrationFile;

/// Output formats of `export`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ExportFormat {
    /// Rust source: `pub const CALIBRATION: Calibration<f32>` (or f64).
    Rust,
    /// A C header with `static const` arrays.
    C,
    /// The calibration JSON, normalised.
    Json,
}

/// Float type of the exported constants.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FloatType {
    /// 32-bit (`f32` / `float`).
    F32,
    /// 64-bit (`f64` / `double`).
    F64,
}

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

/// Rust source defining `CALIBRATION` (and `ACCEL_AXES`/`MAG_AXES` text when recorded).
pub fn to_rust(file: &CalibrationFile, float: FloatType) -> String {
    let ty = match float {
        FloatType::F32 => "f32",
        FloatType::F64 => "f64",
    };
    let mut out = String::new();
    out.push_str("// Calibration exported by ecompass-cli");
    if let Some(created) = &file.created {
        out.push_str(&format!(" (made {created})"));
    }
    out.push_str(".\n// Raw readings must be mapped to body axes first");
    if let Some(axes) = &file.axes {
        out.push_str(&format!(
            ": accelerometer {}, magnetometer {}",
            axes.accel, axes.mag
        ));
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
    if let Some(axes) = &file.axes {
        out.push_str(&format!(
            "\n/// Accelerometer chip-to-body axis map (`AxisMap::parse_mirrored`).\npub const ACCEL_AXES: &str = {:?};\n",
            axes.accel
        ));
        out.push_str(&format!(
            "/// Magnetometer chip-to-body axis map (`AxisMap::parse`).\npub const MAG_AXES: &str = {:?};\n",
            axes.mag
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
    if let Some(created) = &file.created {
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
    if let Some(axes) = &file.axes {
        out.push_str(&format!(
            "/* Chip-to-body axis maps: accelerometer {}, magnetometer {}. */\n",
            axes.accel, axes.mag
        ));
    }
    out.push_str("\n#endif /* ECOMPASS_CALIBRATION_H */\n");
    out
}
