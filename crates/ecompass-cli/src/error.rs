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
}

impl CliError {
    /// An error with a message.
    pub fn new(message: impl Into<String>) -> Self {
        CliError {
            message: message.into(),
            hint: None,
            exit_code: None,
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
