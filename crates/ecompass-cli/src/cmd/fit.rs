//! `fit`: a calibration from recorded sample files.

use crate::args::FitArgs;
use crate::calfile;
use crate::cli_err;
use crate::error::CliResult;
use crate::fitting::{fit_file, AccelSource};
use crate::samples::{note_if_headerless, read_samples};

/// Runs `fit`: reads the files (the magnetometer file streamed into the fit), fits, prints the quality report (text or `--json`) and writes
/// the calibration when the verdict accepts it.
pub fn run(args: &FitArgs) -> CliResult<()> {
    let inputs: Vec<&std::path::Path> = [
        Some(&args.mag),
        args.accel.as_ref(),
        args.accel_from.as_ref(),
    ]
    .into_iter()
    .flatten()
    .map(|p| p.as_path())
    .collect();
    crate::atomic::refuse_same_file(&args.output, &inputs)?;
    let axes = args.input_args.axes()?;
    // One file given as both `--accel` and `--mag` is read once (the fit pushes it once).
    let same_file = args.accel.as_ref().is_some_and(|path| {
        let canonical = |p| std::fs::canonicalize(p).ok();
        path == &args.mag || canonical(path).is_some_and(|a| canonical(&args.mag) == Some(a))
    });
    let accel = match &args.accel {
        Some(_) if same_file => None,
        Some(path) => {
            let options = args.input_args.read_options(false);
            let accel = read_samples(path, &options)?;
            note_if_headerless(path, &accel.rows, &options);
            Some(accel)
        }
        None => None,
    };
    let accel_given = match &args.accel_from {
        Some(path) => Some(calfile::read(path)?.accel),
        None if args.accel.is_none() => {
            crate::output::note(
                "note: no --accel file: the accelerometer is taken as calibrated (readings in g)",
            );
            None
        }
        None => None,
    };
    let settings = crate::fitting::FitSettings {
        axes,
        accel_given,
        field_ut: args.field_ut,
        sensor: None,
        model: args.location.model()?,
        accept_mismatch: args.location.accept_field_mismatch,
        shots: args.shots,
        auto_axes: args.auto_axes,
    };
    let source = match (&accel, same_file) {
        (Some(accel), _) => AccelSource::File(accel),
        (None, true) => AccelSource::SameFile,
        (None, false) => AccelSource::None,
    };
    // The magnetometer file is parsed while the calibrator takes its rows.
    let outcome = fit_file(
        &args.mag,
        &args.input_args.read_options(true),
        source,
        &settings,
    )?;
    if args.json {
        let json = serde_json::to_string_pretty(&outcome.file.quality)
            .map_err(|e| cli_err!(Output, "{e}"))?;
        crate::output::report(&format!("{json}\n"))?;
    } else {
        crate::output::report(&outcome.text)?;
    }
    if !outcome.accepted {
        return Err(cli_err!(Refused,
            "the data do not give a trustworthy calibration; nothing was written"
        )
        .hint("see the reasons above; repeat the recording covering more orientations, away from steel and magnets"));
    }
    calfile::write(&args.output, &outcome.file)?;
    crate::output::note(&format!("wrote {}", args.output.display()));
    Ok(())
}
