//! `heading --input FILE`: roll, pitch, heading and status for every row of a sample file.

use crate::calfile::CalibrationFile;
use crate::cli_err;
use crate::error::CliResult;
use crate::samples::Recording;
use ecompass_core::{AxisMap, Compass, Invalid, Vector3};
use std::io::Write;

/// The compass of a calibration file: its reference field, an optional declination (degrees).
pub fn compass_for(file: &CalibrationFile, declination_deg: Option<f64>) -> Compass<f64> {
    let compass = Compass::new(file.calibration());
    match declination_deg {
        Some(d) => compass.with_declination(d.to_radians()),
        None => compass,
    }
}

/// One output row: roll, pitch, heading in degrees (empty when unknown) and a status.
pub fn format_row(result: &Result<ecompass_core::Attitude<f64>, Invalid<f64>>) -> String {
    match result {
        Ok(att) => format!(
            "{:.3},{:.3},{:.3},ok",
            att.roll_deg(),
            att.pitch_deg(),
            att.heading_deg()
        ),
        Err(reason) => match reason.tilt() {
            Some((roll, pitch)) => format!(
                "{:.3},{:.3},,{}",
                roll.to_degrees(),
                pitch.to_degrees(),
                reason.code()
            ),
            None => format!(",,,{}", reason.code()),
        },
    }
}

/// Writes the heading CSV for a recording (already in body axes, or mapped by `axes`).
pub fn write_headings<W: Write>(
    out: &mut W,
    compass: &Compass<f64>,
    recording: &Recording,
    axes: (AxisMap, AxisMap),
) -> CliResult<()> {
    let io = |e: std::io::Error| cli_err!("cannot write the output: {e}");
    writeln!(out, "roll_deg,pitch_deg,heading_deg,status").map_err(io)?;
    for row in &recording.rows {
        let Some(mag) = row.mag else {
            return Err(cli_err!("line {}: no magnetometer values", row.line));
        };
        let a = axes.0.apply(&Vector3::from(row.accel));
        let m = axes.1.apply(&Vector3::from(mag));
        writeln!(out, "{}", format_row(&compass.update(&a, &m))).map_err(io)?;
    }
    out.flush().map_err(io)
}
