//! The CLI's error: what kind of failure, a message a person can act on, and an optional hint.

use std::fmt;

/// What kind of failure an error is: the commands and [`crate::run`] decide by it (the exit
/// code, whether anything is printed), never by the message's text.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// An option's value or a combination of options is not usable (beyond what the argument
    /// parser checks, whose own errors exit with code 2).
    Usage,
    /// An input file cannot be read or does not hold what it must (samples, a calibration).
    Input,
    /// An output cannot be written (a file, stdout).
    Output,
    /// The sensor, its bus or the live capture failed.
    Device,
    /// The data do not give a calibration that can be trusted (or kept, or exported).
    Refused,
    /// Stopped by Ctrl-C or SIGTERM: exit code 130.
    Interrupted,
    /// The output's reader went away (a closed pipe, as with `| head`): the command ends
    /// quietly with exit code 0, printing nothing.
    ClosedOutput,
}

impl ErrorKind {
    /// The process exit code for this kind: 130 after an interruption (as shells report a
    /// process ended by Ctrl-C), 0 for a closed output, 1 otherwise.
    pub fn exit_code(self) -> i32 {
        match self {
            ErrorKind::Interrupted => crate::signals::INTERRUPTED_EXIT_CODE,
            ErrorKind::ClosedOutput => 0,
            ErrorKind::Usage
            | ErrorKind::Input
            | ErrorKind::Output
            | ErrorKind::Device
            | ErrorKind::Refused => 1,
        }
    }
}

/// An error shown to the user: what went wrong and, where one helps, what to do about it.
#[derive(Debug)]
pub struct CliError {
    /// What kind of failure.
    pub kind: ErrorKind,
    /// What went wrong, naming the file, row, column or reason.
    pub message: String,
    /// What to try.
    pub hint: Option<String>,
}

impl CliError {
    /// An error of `kind` with a message.
    pub fn new(kind: ErrorKind, message: impl Into<String>) -> Self {
        CliError {
            kind,
            message: message.into(),
            hint: None,
        }
    }

    /// The output's reader went away: end quietly, exit code 0 ([`ErrorKind::ClosedOutput`]).
    pub fn output_closed() -> Self {
        CliError::new(
            ErrorKind::ClosedOutput,
            "the output was closed by its reader",
        )
    }

    /// A command stopped by Ctrl-C (or SIGTERM): exit code 130 ([`ErrorKind::Interrupted`]).
    pub fn interrupted() -> Self {
        CliError::new(ErrorKind::Interrupted, "interrupted (Ctrl-C)")
    }

    /// The process exit code this error asks for (see [`ErrorKind::exit_code`]).
    pub fn exit_code(&self) -> i32 {
        self.kind.exit_code()
    }

    /// The same error with `text` added to its hint (or as its hint when it has none).
    pub fn add_hint(mut self, text: &str) -> Self {
        self.hint = Some(match self.hint.take() {
            Some(hint) => format!("{hint}; {text}"),
            None => text.to_string(),
        });
        self
    }

    /// The same error with a hint.
    pub fn hint(mut self, hint: impl Into<String>) -> Self {
        self.hint = Some(hint.into());
        self
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)?;
        if let Some(hint) = &self.hint {
            write!(f, "\n  hint: {hint}")?;
        }
        Ok(())
    }
}

impl std::error::Error for CliError {}

/// `Result` with a [`CliError`].
pub type CliResult<T> = Result<T, CliError>;

/// Builds a [`CliError`] of an [`ErrorKind`] from a format string:
/// `cli_err!(Input, "{name} has no data rows")`.
#[macro_export]
macro_rules! cli_err {
    ($kind:ident, $($arg:tt)*) => {
        $crate::error::CliError::new($crate::error::ErrorKind::$kind, format!($($arg)*))
    };
}
