//! `export`: a calibration as Rust source, a C header or JSON ([`crate::export`] renders it).

use crate::args::ExportArgs;
use crate::calfile;
use crate::cli_err;
use crate::error::CliResult;

/// Runs `export`: to the `-o` file (atomically) or to stdout.
pub fn run(args: &ExportArgs) -> CliResult<()> {
    let file = calfile::read(&args.calibration)?;
    if let Some(path) = &args.output {
        crate::atomic::refuse_same_file(path, &[&args.calibration])?;
    }
    let text = crate::export::render(&file, args.format, args.float).map_err(|m| {
        cli_err!(
            Refused,
            "{} cannot be exported: {m}",
            args.calibration.display()
        )
        .hint("export with --float f64, or check the calibration")
    })?;
    match &args.output {
        Some(path) => crate::atomic::write_atomic(path, text.as_bytes(), false),
        None => crate::output::stdout(&text),
    }
}
