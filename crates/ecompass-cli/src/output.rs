//! Writing to stdout and stderr without panicking (`print!` panics when the stream fails).
//!
//! - stdout closed by its reader (`| head`, `| true`): the output ends quietly. For data
//!   output (headings, exported source) the command stops with exit code 0
//!   ([`CliError::output_closed`]); a report beside a file the command writes is dropped and
//!   the command carries on ([`report`]).
//! - stdout failing otherwise (a full disk, `> /dev/full`): an error, exit code 1.
//! - stderr failing: ignored, as there is nowhere left to say so; the exit code still tells.

use crate::cli_err;
use crate::error::{CliError, CliResult, ErrorKind};
use std::io::Write;

/// The error for a failed write of the command's output: a closed pipe ends the command
/// quietly, anything else is refused naming the cause.
pub fn write_error(e: &std::io::Error) -> CliError {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        CliError::output_closed()
    } else {
        cli_err!(Output, "cannot write the output: {e}")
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
        Err(e) if e.kind == ErrorKind::ClosedOutput => Ok(()),
        other => other,
    }
}

/// Writes a line to stderr; a failure is ignored (there is nowhere left to report it).
pub fn note(text: &str) {
    let mut err = std::io::stderr().lock();
    let _ = writeln!(err, "{text}").and_then(|()| err.flush());
}

/// A writer for a dialogue (the guided `calibrate`) that never fails: a closed reader drops
/// the rest quietly, another failure is kept for [`Dialogue::failure`] so the command can
/// refuse to write its result unseen.
#[derive(Debug)]
pub struct Dialogue<W> {
    inner: W,
    closed: bool,
    failure: Option<std::io::Error>,
}

impl<W: Write> Dialogue<W> {
    /// Wraps `inner`.
    pub fn new(inner: W) -> Self {
        Dialogue {
            inner,
            closed: false,
            failure: None,
        }
    }

    /// The error of the first failed write other than a closed reader, as [`write_error`].
    pub fn failure(&self) -> Option<CliError> {
        self.failure.as_ref().map(write_error)
    }

    fn absorb(&mut self, result: std::io::Result<()>) {
        match result {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => self.closed = true,
            Err(e) => {
                self.closed = true;
                self.failure.get_or_insert(e);
            }
        }
    }
}

impl<W: Write> Write for Dialogue<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if !self.closed {
            let result = self.inner.write_all(buf);
            self.absorb(result);
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        if !self.closed {
            let result = self.inner.flush();
            self.absorb(result);
        }
        Ok(())
    }
}
