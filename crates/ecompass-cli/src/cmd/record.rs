//! `record`: raw samples to CSV from the bus or the simulator.

use crate::args::RecordArgs;
use crate::atomic::write_atomic_with;
use crate::cli_err;
use crate::error::CliResult;
use crate::live::LiveSource;
use crate::samples::{write_samples, Row, MAX_ROWS};
use crate::source::{Actor, Source, Step};
use ecompass_core::fit::Position;

/// Longest recording, seconds: [`MAX_ROWS`] samples at 50 Hz (the most `fit` reads).
pub const MAX_DURATION_S: f64 = 40_000.0;

/// A number for a message, exponent form when plain digits would be long.
fn short(x: f64) -> String {
    if x != 0.0 && !(1e-3..1e7).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// Runs `record`. With `--simulate` the virtual user performs the six positions (unlabelled,
/// as a person recording a continuous file would) and then the rotation.
pub fn run(args: &RecordArgs) -> CliResult<()> {
    if !(args.duration.is_finite() && args.duration > 0.0 && args.duration <= MAX_DURATION_S) {
        return Err(cli_err!(
            Usage,
            "--duration {} is not a number of seconds in (0, {MAX_DURATION_S}]",
            short(args.duration)
        )
        .hint(
            "a recording longer than about 11 h is more rows than `fit` reads: record in parts",
        ));
    }
    let axes = args.source.axes()?;
    let mut source = LiveSource::open(&args.source)?;
    let rate = source.rate_hz();
    let n = (args.duration * rate).round();
    if !(1.0..=MAX_ROWS as f64).contains(&n) {
        return Err(cli_err!(
            Usage,
            "--duration {} s at {rate} Hz is {n} samples: give between one sample and {MAX_ROWS}",
            short(args.duration)
        ));
    }
    let n = n as usize;
    for position in Position::ALL {
        source.act(Step::Position(position));
    }
    source.act(Step::Rotate);
    crate::output::note(&format!(
        "recording {n} samples ({:.0} s) from {}",
        args.duration,
        source.describe()
    ));
    // Grown as samples arrive, never reserved from the duration.
    let mut rows = Vec::new();
    let mut failure = None;
    for i in 0..n {
        match source.next_sample() {
            Ok(raw) => rows.push(Row {
                line: i as u64 + 2,
                t: Some(i as f64 / rate),
                accel: axes.0.apply_array(&raw.accel).map(f64::from),
                mag: Some(axes.1.apply_array(&raw.mag).map(f64::from)),
                position: None,
                run: None,
            }),
            Err(e) => {
                failure = Some(e);
                break;
            }
        }
    }
    // Streamed into the temporary file: no second copy of the recording in memory.
    write_atomic_with(&args.output, false, |out| {
        write_samples(out, &rows).map_err(|e| std::io::Error::other(e.message))
    })?;
    crate::output::note(&format!(
        "wrote {} samples to {} ({} dropped to bus errors)",
        rows.len(),
        args.output.display(),
        source.dropped()
    ));
    match failure {
        Some(e) => Err(e.hint(format!(
            "the {} samples read before the failure were saved",
            rows.len()
        ))),
        None => Ok(()),
    }
}
