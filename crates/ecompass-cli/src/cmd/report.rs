//! `report`: the SVG picture of a calibration against its data ([`crate::report`] draws it).

use crate::args::ReportArgs;
use crate::calfile;
use crate::error::CliResult;
use crate::samples::read_samples;
use std::path::PathBuf;

/// Runs `report`: reads the calibration and the files, draws and writes the picture.
pub fn run(args: &ReportArgs) -> CliResult<()> {
    let file = calfile::read(&args.calibration)?;
    let inputs: Vec<&std::path::Path> = [
        Some(&args.calibration),
        Some(&args.mag),
        args.accel.as_ref(),
    ]
    .into_iter()
    .flatten()
    .map(PathBuf::as_path)
    .collect();
    crate::atomic::refuse_same_file(&args.output, &inputs)?;
    let axes = args.input_args.axes()?;
    let mag = read_samples(&args.mag, &args.input_args.read_options(true))?;
    let accel = match &args.accel {
        Some(path) => Some(read_samples(path, &args.input_args.read_options(false))?),
        None => None,
    };
    let summary = crate::report::render_report(&file, &mag, accel.as_ref(), axes, &args.output)?;
    crate::output::note(&summary.to_string());
    Ok(())
}
