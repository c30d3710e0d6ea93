//! # ecompass-cli
//!
//! The command-line side of ecompass: calibrate an LSM303 compass on a Raspberry Pi or a
//! simulated chip, fit from recorded files, compute headings, export the calibration to
//! firmware. The binary is a thin wrapper around [`run`], so tests can drive every command
//! in-process.
#![deny(missing_docs)]

pub mod args;
pub mod atomic;
pub mod bus;
pub mod calfile;
pub mod capture;
pub mod cmd;
pub mod date;
pub mod error;
pub mod export;
pub mod fitting;
pub mod guide;
pub mod live;
pub mod location;
pub mod output;
pub mod procedure;
pub mod quality;
pub mod report;
pub mod samples;
pub mod signals;
pub mod simulate;
pub mod source;

pub use cmd::run;
