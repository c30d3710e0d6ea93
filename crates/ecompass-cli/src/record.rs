//! `record`: raw samples to CSV from the bus or the simulator.

use crate::calfile::write_atomic;
use crate::capture::Source;
use crate::cli_err;
use crate::error::CliResult;
use crate::live::SourceArgs;
use crate::samples::{write_samples, Row};
use crate::simulate::Step;
use clap::Args;
use ecompass_core::fit::Position;
use std::path::PathBuf;

/// Options of `record`.
#[derive(Debug, Args)]
pub struct RecordArgs {
    #[command(flatten)]
    source: SourceArgs,
    /// Seconds to record.
    #[arg(long, default_value_t = 60.0)]
    duration: f64,
    /// Output CSV (raw counts in body axes: t,ax,ay,az,mx,my,mz).
    #[arg(short, long, value_name = "FILE")]
    output: PathBuf,
}

/// Runs `record`. With `--simulate` the virtual user performs the six positions (unlabelled,
/// as a person recording a continuous file would) and then the rotation.
pub fn run(args: &RecordArgs) -> CliResult<()> {
    if !(args.duration.is_finite() && args.duration > 0.0) {
        return Err(cli_err!("--duration must be a positive number of seconds"));
    }
    let axes = args.source.axes()?;
    let mut source = args.source.open()?;
    let rate = source.rate_hz();
    let n = (args.duration * rate).round() as usize;
    if let Some(sim) = source.sim_mut() {
        for position in Position::ALL {
            sim.act(Step::Position(position));
        }
        sim.act(Step::Rotate);
    }
    eprintln!(
        "recording {n} samples ({:.0} s) from {}",
        args.duration,
        source.describe()
    );
    let mut rows = Vec::with_capacity(n);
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
    let mut bytes = Vec::new();
    write_samples(&mut bytes, &rows)?;
    write_atomic(&args.output, &bytes, false)?;
    eprintln!(
        "wrote {} samples to {} ({} dropped to bus errors)",
        rows.len(),
        args.output.display(),
        source.dropped()
    );
    match failure {
        Some(e) => Err(e.hint(format!(
            "the {} samples read before the failure were saved",
            rows.len()
        ))),
        None => Ok(()),
    }
}
