//! Writing to stdout and stderr without panicking (`print!` panics when the stream fails).
//!
//! - stdout closed by its reader (`| head`, `| true`): the output ends quietly. For data
//!   output (headings, exported source) the command stops with exit code 0
//!   ([`CliError::output_closed`]); a report beside a file the command writes is dropped and
//!   the command carries on ([`report`]).
//! - stdout failing otherwise (a full disk, `> /dev/full`): an error, exit code 1.
//! - stderr failing: ignored, as there is nowhere left to say so; the exit code still tells.

use crate::cli_err;
use crate::error::{CliError, CliResult};
use std::io::{ErrorKind, Write};

/// The error for a failed write of the command's output: a closed pipe ends the command
/// quietly, anything else is refused naming the cause.
pub fn write_error(e: &std::io::Error) -> CliError {
    if e.kind() == ErrorKind::BrokenPipe {
        CliError::output_closed()
    } else {
        cli_err!("cannot write the output: {e}")
            .hint("check the free space where the output goes, or write to a file with -o")
    }
}

/// Writes `text` to stdout and flushes it; a closed pipe or another failure as
/// [`write_error`] says.
pub fn stdout(text: &str) -> CliResult<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .map_err(|e| write_error(&e))
}

/// Writes a report (text beside a file the command writes) to stdout: a closed pipe drops it
/// and the command carries on; another failure is an error.
pub fn report(text: &str) -> CliResult<()> {
    match stdout(text) {
        Err(e) if e.closed_output => Ok(()),
        other => other,
    }
}

/// Writes a line to stderr; a failure is ignored (there is nowhere left to report it).
pub fn note(text: &str) {
    let mut err = std::io::stderr().lock();
    let _ = writeln!(err, "{text}").and_then(|()| err.flush());
}
