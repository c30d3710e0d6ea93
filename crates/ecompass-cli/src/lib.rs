//! # ecompass-cli
//!
//! The command-line side of ecompass: calibrate an LSM303 compass on a Raspberry Pi or a
//! simulated chip, fit from recorded files, compute headings, export the calibration to
//! firmware. The binary is a thin wrapper around [`run`], so tests can drive every command
//! in-process.
#![deny(missing_docs)]

pub mod bus;
pub mod calfile;
pub mod calibrate;
pub mod capture;
pub mod date;
pub mod error;
pub mod export;
pub mod fitting;
pub mod guide;
pub mod heading;
pub mod live;
pub mod location;
pub mod output;
pub mod record;
pub mod report;
pub mod samples;
pub mod signals;
pub mod simulate;
pub mod source;

pub(crate) mod cli;

pub use cli::run;
