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

/// Live headings: `t,roll_deg,pitch_deg,heading_deg,status` rows at `rate` Hz from a live
/// source (the calibration's axis maps apply), for `count` rows or until the source fails. A
/// calibration made for another chip (`file`'s sensor) is refused.
pub fn live<W: Write>(
    out: &mut W,
    compass: &Compass<f64>,
    file: Option<&CalibrationFile>,
    source: &crate::live::SourceArgs,
    rate: f64,
    count: Option<u64>,
) -> CliResult<()> {
    use crate::capture::Source;
    if !(rate.is_finite() && rate > 0.0) {
        return Err(cli_err!("--rate must be a positive number of Hz"));
    }
    let axes = source.axes()?;
    let mut live = source.open()?;
    if let Some(file) = file {
        file.check_sensor(&live.describe()).map_err(|m| {
            cli_err!("{m}")
                .hint("calibrate this sensor, or read the one the calibration was made for")
        })?;
    }
    if let Some(sim) = live.sim_mut() {
        sim.act(crate::simulate::Step::Rotate);
    }
    let every = (live.rate_hz() / rate).round().max(1.0) as u64;
    let io = |e: std::io::Error| cli_err!("cannot write the output: {e}");
    writeln!(out, "t,roll_deg,pitch_deg,heading_deg,status").map_err(io)?;
    let mut n = 0u64;
    let mut rows = 0u64;
    while count.is_none_or(|c| rows < c) {
        let raw = live.next_sample()?;
        n += 1;
        if !n.is_multiple_of(every) {
            continue;
        }
        let a = Vector3::from(axes.0.apply_array(&raw.accel).map(f64::from));
        let m = Vector3::from(axes.1.apply_array(&raw.mag).map(f64::from));
        let t = n as f64 / live.rate_hz();
        writeln!(out, "{t:.2},{}", format_row(&compass.update(&a, &m))).map_err(io)?;
        out.flush().map_err(io)?;
        rows += 1;
    }
    Ok(())
}
