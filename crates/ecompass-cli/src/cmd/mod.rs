//! The commands, one module each with its `run`, and [`run`], which parses a command line and
//! dispatches it.

pub mod calibrate;
pub mod export;
pub mod fit;
pub mod heading;
pub mod record;
pub mod report;

use crate::args::{Cli, Command};
use crate::error::{CliResult, ErrorKind};
use clap::Parser;
use std::ffi::OsString;

/// Runs the command line `args` (program name first); returns the process exit code.
///
/// Errors are printed to stderr with their hint; the exit code is 2 for arguments that do not
/// parse, and otherwise the error's kind decides ([`ErrorKind::exit_code`]): 130 after Ctrl-C,
/// 0 (nothing printed) when the output's reader went away, 1 for everything else.
pub fn run<I, T>(args: I) -> i32
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            return match e.print() {
                // `--help > /dev/full`: the help was not shown.
                Err(io) if io.kind() != std::io::ErrorKind::BrokenPipe && !e.use_stderr() => 1,
                _ if e.use_stderr() => 2,
                _ => 0,
            };
        }
    };
    match dispatch(cli) {
        Ok(()) => 0,
        // A closed pipe (`| head`) ends the output; it is not an error.
        Err(e) if e.kind == ErrorKind::ClosedOutput => 0,
        Err(e) => {
            crate::output::note(&format!("error: {e}"));
            e.exit_code()
        }
    }
}

fn dispatch(cli: Cli) -> CliResult<()> {
    match cli.command {
        Command::Calibrate(args) => calibrate::run(&args),
        Command::Fit(args) => fit::run(&args),
        Command::Record(args) => record::run(&args),
        Command::Heading(args) => heading::run(&args),
        Command::Export(args) => export::run(&args),
        Command::Report(args) => report::run(&args),
    }
}
