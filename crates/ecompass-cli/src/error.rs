//! The CLI's error: a message a person can act on, and an optional hint.

use std::fmt;

/// An error shown to the user: what went wrong and, where one helps, what to do about it.
#[derive(Debug)]
pub struct CliError {
    /// What went wrong, naming the file, row, column or reason.
    pub message: String,
    /// What to try.
    pub hint: Option<String>,
    /// The process exit code this error asks for, when not the usual 1 (130 after Ctrl-C).
    pub exit_code: Option<i32>,
    /// The output's reader went away (a closed pipe, as with `| head`): the command ends
    /// quietly with exit code 0, printing nothing.
    pub closed_output: bool,
}

impl CliError {
    /// An error with a message.
    pub fn new(message: impl Into<String>) -> Self {
        CliError {
            message: message.into(),
            hint: None,
            exit_code: None,
            closed_output: false,
        }
    }

    /// The output's reader went away: end quietly, exit code 0 (see the field `closed_output`).
    pub fn output_closed() -> Self {
        CliError {
            closed_output: true,
            exit_code: Some(0),
            ..CliError::new("the output was closed by its reader")
        }
    }

    /// The same error asking for another exit code (e.g. 130 for an interruption).
    pub fn with_exit_code(mut self, code: i32) -> Self {
        self.exit_code = Some(code);
        self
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

/// Builds a [`CliError`] from a format string.
#[macro_export]
macro_rules! cli_err {
    ($($arg:tt)*) => { $crate::error::CliError::new(format!($($arg)*)) };
}
