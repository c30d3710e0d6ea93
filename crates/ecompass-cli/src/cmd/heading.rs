//! `heading`: roll, pitch, heading and status for every row of a sample file (`--input`), or
//! live from the simulator or a bus.

use crate::args::{HeadingArgs, SimScenario, SourceArgs};
use crate::calfile::{self, AxesRecord, CalibrationFile};
use crate::cli_err;
use crate::error::CliResult;
use crate::live::LiveSource;
use crate::samples::{read_samples, BadRow, Recording, SkippedRow};
use ecompass_core::{AxisMap, Compass, Invalid, Vector3};
use std::io::Write;

/// Runs `heading`: from `--input`, or live (`--simulate`, `--bus`).
pub fn run(args: &HeadingArgs) -> CliResult<()> {
    let file = calfile::read(&args.calibration)?;
    let declination = match (args.declination, args.location.model()?) {
        (Some(d), _) => Some(d),
        (None, Some(model)) => {
            crate::output::note(&format!(
                "{} declination at {} on {}: {:+.2}° (true heading = magnetic + declination)",
                model.model, model.location, model.date, model.declination_deg
            ));
            Some(model.declination_deg)
        }
        (None, None) => None,
    };
    let compass = compass_for(&file, declination);
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let result = match &args.input {
        Some(input) => {
            let axes = input_axes(&file, args.input_args.explicit_axes()?)?;
            let recording = read_samples(input, &args.input_args.read_options(true))?;
            // A magnetometer-only log (its accelerometer read as NaN): no gravity to level by.
            let mag_only = recording
                .rows
                .iter()
                .all(|r| r.accel.iter().any(|a| a.is_nan()));
            if mag_only && !recording.rows.is_empty() {
                return Err(cli_err!(
                    Input,
                    "{} has no accelerometer columns: a tilt-compensated heading needs the \
                     accelerometer's gravity with every magnetometer reading",
                    input.display()
                )
                .hint("record ax,ay,az with mx,my,mz (a magnetometer-only log can be fitted, not headed)"));
            }
            if !recording.skipped.is_empty() {
                let lines: Vec<u64> = recording.skipped.iter().map(|r| r.line).collect();
                crate::output::note(&format!(
                    "note: {} rows could not be read ({}); their status names why: {}",
                    lines.len(),
                    lines_list(&lines),
                    bad_row_statuses(&recording.skipped)
                ));
            }
            if let Some(median) = accel_off_unit(&file, &recording, axes) {
                crate::output::note(&format!(
                    "note: under the calibration the accelerometer columns read |A| = {median:.4} g \
                     (median), where a still device reads 1 g: rows so far off get the status \
                     `acceleration`; if the file holds mg or counts, pass --accel-scale (e.g. 0.001 \
                     for mg or 1 mg/LSB counts) or name the unit in the columns (ax_mg)"
                ));
            }
            write_headings(&mut out, &compass, &recording, axes)
        }
        None => {
            // The calibration's chip map (checked against explicit ones); else the board default.
            let axes = match (file.axes.as_ref(), args.input_args.explicit_axes()?) {
                (None, None) => None,
                (recorded, explicit) => Some(agreed_axes(recorded, explicit)?.1.to_string()),
            };
            let source = SourceArgs {
                simulate: args.simulate,
                bus: args.bus.clone(),
                chip: None,
                board: None,
                axes,
                scenario: SimScenario::Clean,
                seed: 1,
            };
            let count = args.count.or(args.simulate.then_some(50));
            live(&mut out, &compass, Some(&file), &source, args.rate, count)
        }
    };
    result
}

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

/// The prefix of the status of a row `--skip-bad-rows` skipped: the row keeps its place in
/// the output, its status `bad_row:REASON` (see [`bad_row_status`]).
pub const BAD_ROW: &str = "bad_row";

/// The status of a skipped row: `bad_row:not_a_number` (text or an empty cell),
/// `bad_row:not_finite` (NaN, infinity, an overflow such as `1e999`), `bad_row:too_few_columns`,
/// `bad_row:too_many_columns` (fields against the header), `bad_row:saturated` (a raw count at
/// the sensor's full scale or overflow marker), `bad_row:bad_position` (a label not 1-6).
pub fn bad_row_status(reason: BadRow) -> String {
    format!("{BAD_ROW}:{}", reason.code())
}

/// The distinct statuses of skipped rows, in the order of [`BadRow::ALL`], joined by `, `.
pub fn bad_row_statuses(skipped: &[SkippedRow]) -> String {
    BadRow::ALL
        .iter()
        .filter(|r| skipped.iter().any(|s| s.reason == **r))
        .map(|r| bad_row_status(*r))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Line numbers for a message: `line 7`, `lines 3, 9, 12`, the first ten then `…`.
pub fn lines_list(lines: &[u64]) -> String {
    let shown: Vec<String> = lines.iter().take(10).map(u64::to_string).collect();
    let more = if lines.len() > shown.len() {
        ", …"
    } else {
        ""
    };
    let word = if lines.len() == 1 { "line" } else { "lines" };
    format!("{word} {}{more}", shown.join(", "))
}

/// The median |A| (g) of `recording`'s rows under the calibration's accelerometer when it is
/// far from 1 g (outside 0.5-2 g): the file is in another unit than the calibration expects, as
/// when a magnetometer-only calibration (accelerometer taken as g) meets raw counts.
fn accel_off_unit(
    file: &CalibrationFile,
    recording: &Recording,
    axes: (AxisMap, AxisMap),
) -> Option<f64> {
    let mut norms: Vec<f64> = recording
        .rows
        .iter()
        .map(|row| {
            file.accel
                .apply(&axes.0.apply(&Vector3::from(row.accel)))
                .norm()
        })
        .filter(|n| n.is_finite())
        .collect();
    norms.sort_by(f64::total_cmp);
    let median = *norms.get(norms.len() / 2)?;
    (!(0.5..=2.0).contains(&median)).then_some(median)
}

/// Writes the heading CSV for a recording (already in body axes, or mapped by `axes`): one
/// output row per input row, in order; a row the reader skipped gets the status
/// [`bad_row_status`] of its reason.
pub fn write_headings<W: Write>(
    out: &mut W,
    compass: &Compass<f64>,
    recording: &Recording,
    axes: (AxisMap, AxisMap),
) -> CliResult<()> {
    let io = |e: std::io::Error| crate::output::write_error(&e);
    writeln!(out, "roll_deg,pitch_deg,heading_deg,status").map_err(io)?;
    let mut skipped = recording.skipped.iter().copied().peekable();
    for row in &recording.rows {
        while let Some(bad) = skipped.next_if(|bad| bad.line < row.line) {
            writeln!(out, ",,,{}", bad_row_status(bad.reason)).map_err(io)?;
        }
        let Some(mag) = row.mag else {
            return Err(cli_err!(Input, "line {}: no magnetometer values", row.line));
        };
        let a = axes.0.apply(&Vector3::from(row.accel));
        let m = axes.1.apply(&Vector3::from(mag));
        writeln!(out, "{}", format_row(&compass.attitude(&a, &m))).map_err(io)?;
    }
    for bad in skipped {
        writeln!(out, ",,,{}", bad_row_status(bad.reason)).map_err(io)?;
    }
    out.flush().map_err(io)
}

/// The axis maps to apply: the `recorded` ones (from the calibration), or identity for a file
/// that records none. `explicit` maps (from `--axes`, `--accel-axes`, `--mag-axes`) must agree
/// with recorded ones.
pub fn agreed_axes(
    recorded: Option<&AxesRecord>,
    explicit: Option<(AxisMap, AxisMap)>,
) -> CliResult<(AxisMap, AxisMap)> {
    let recorded = recorded
        .map(|a| {
            a.maps()
                .map_err(|m| cli_err!(Input, "the calibration's {m}"))
        })
        .transpose()?;
    match (recorded, explicit) {
        (Some(recorded), Some(given)) if recorded != given => Err(cli_err!(Usage,
            "the axis maps given (accelerometer {}, magnetometer {}) disagree with the calibration's (accelerometer {}, magnetometer {})",
            given.0,
            given.1,
            recorded.0,
            recorded.1
        )
        .hint("drop --axes/--accel-axes/--mag-axes: the calibration's maps are applied; or fit again with the new maps")),
        (Some(maps), _) | (None, Some(maps)) => Ok(maps),
        (None, None) => Ok((AxisMap::IDENTITY, AxisMap::IDENTITY)),
    }
}

/// The axis maps `heading --input` applies to a sample file: the ones the calibration was
/// fitted with, checked against `explicit` ones. These are its `input_axes`; else, for a file
/// made live (it names its `sensor`: `calibrate` before `input_axes` was recorded), identity, as
/// `calibrate` saves its samples in body axes; else its `axes` (`fit` records the maps it
/// applied to the files' columns).
pub fn input_axes(
    file: &CalibrationFile,
    explicit: Option<(AxisMap, AxisMap)>,
) -> CliResult<(AxisMap, AxisMap)> {
    let body = AxesRecord {
        accel: AxisMap::IDENTITY.to_string(),
        mag: AxisMap::IDENTITY.to_string(),
    };
    let recorded = match (&file.input_axes, &file.sensor) {
        (Some(maps), _) => Some(maps),
        (None, Some(_)) => Some(&body),
        (None, None) => file.axes.as_ref(),
    };
    agreed_axes(recorded, explicit)
}

/// Slowest live output rate, Hz (one row an hour).
pub const MIN_RATE_HZ: f64 = 1.0 / 3600.0;

/// Fastest live output rate asked for, Hz (above the sensor's rate every sample is a row).
pub const MAX_RATE_HZ: f64 = 1000.0;

/// Live headings: `t,roll_deg,pitch_deg,heading_deg,status` rows at `rate` Hz from a live
/// source (the calibration's axis maps apply), for `count` rows or until the source fails. A
/// calibration made for another chip (`file`'s sensor) is refused.
pub fn live<W: Write>(
    out: &mut W,
    compass: &Compass<f64>,
    file: Option<&CalibrationFile>,
    source: &SourceArgs,
    rate: f64,
    count: Option<u64>,
) -> CliResult<()> {
    use crate::source::{Actor, Source, Step};
    if !(MIN_RATE_HZ..=MAX_RATE_HZ).contains(&rate) {
        let shown = if rate != 0.0 && !(1e-3..1e7).contains(&rate.abs()) {
            format!("{rate:e}")
        } else {
            format!("{rate}")
        };
        return Err(cli_err!(
            Usage,
            "--rate {shown} is not a rate from one row an hour to {MAX_RATE_HZ} Hz"
        )
        .hint("the sensor runs at 50 Hz: a faster rate gives every sample"));
    }
    let axes = source.axes()?;
    let mut live = LiveSource::open(source)?;
    if let Some(file) = file {
        file.check_sensor(&live.describe()).map_err(|m| {
            cli_err!(Input, "{m}")
                .hint("calibrate this sensor, or read the one the calibration was made for")
        })?;
    }
    live.act(Step::Rotate);
    let every = (live.rate_hz() / rate).round().max(1.0) as u64;
    let io = |e: std::io::Error| crate::output::write_error(&e);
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
        writeln!(out, "{t:.2},{}", format_row(&compass.attitude(&a, &m))).map_err(io)?;
        out.flush().map_err(io)?;
        rows += 1;
    }
    Ok(())
}
