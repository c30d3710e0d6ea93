//! # lsm303-driver
//!
//! A `no_std` [embedded-hal] 1.0 driver for the ST **LSM303AGR** and **LSM303DLHC**
//! accelerometer + magnetometer packages, through one API. Boards such as the STM32F3
//! Discovery changed from the DLHC to the AGR between revisions; [`Lsm303::detect`] finds out
//! which one is fitted.
//!
//! Features:
//! - Chip detection ([`Lsm303::detect`], [`Lsm303::probe`]) with clear errors, and explicit
//!   constructors ([`Lsm303::new_agr`], [`Lsm303::new_dlhc`]).
//! - Accelerometer: data rate and power/resolution mode
//!   ([`set_accel_mode_and_odr`](Lsm303::set_accel_mode_and_odr): low-power 8-bit, normal
//!   10-bit, high-resolution 12-bit), full scale, block data update.
//! - Magnetometer: data rate, continuous / single / idle mode, DLHC gain, AGR temperature
//!   compensation, offset cancellation and hard-iron offset registers.
//! - Datasheet turn-on and mode-change delays through `DelayNs`.
//! - Control registers shadowed in the driver ([`Config`]): setters never read-modify-write.
//! - Data-ready and overrun status, raw counts per axis (`[i16; 3]`, chip axes, X, Y, Z on both
//!   chips), values in mg and nT from the exact datasheet sensitivities ([`AccelSensitivity`],
//!   [`MagSensitivity`]), temperature, a combined [`Sample`].
//! - DLHC magnetometer overflow reported as [`Error::MagOverflow`], never as a reading.
//! - LSM303AGR accelerometer and magnetometer self-test ([`SelfTestReport`]).
//! - Feature `async`: `asynch::Lsm303Async`, the same API on embedded-hal-async; additive.
//! - Feature `sim`: `sim::SimulatedLsm303`, a register-level model of both chips behind
//!   embedded-hal's `I2c`, with fault injection.
//!
//! The driver owns the bus and [`destroy`](Lsm303::destroy) returns it; share a bus with
//! `embedded-hal-bus`. Axis directions of each chip are described on [`Chip`].
//!
//! ## Usage
//!
//! A firmware loop: detect, configure, read raw and scaled values, then calibrate and get a
//! heading with `ecompass-core` (the calibration below is a placeholder; `ecompass-cli
//! calibrate` produces a real one).
//!
//! ```no_run
//! # fn firmware<I2C, D>(i2c: I2C, mut delay: D) -> Result<(), lsm303_driver::Error<I2C::Error>>
//! # where I2C: embedded_hal::i2c::I2c, D: embedded_hal::delay::DelayNs {
//! use ecompass_core::{AccelCalibration, AxisMap, Calibration, Compass, MagCalibration};
//! use lsm303_driver::{AccelMode, AccelOdr, AccelScale, Chip, Lsm303, MagOdr};
//!
//! // Detect which chip the board carries, then bring it up with the default configuration.
//! let mut sensor = Lsm303::detect(i2c)?;
//! sensor.init(&mut delay)?;
//!
//! // Configure: 50 Hz high-resolution accelerometer at ±4 g; magnetometer rate per chip.
//! sensor.set_accel_mode_and_odr(&mut delay, AccelMode::HighResolution, AccelOdr::Hz50)?;
//! sensor.set_accel_scale(AccelScale::G4)?;
//! let mag_odr = match sensor.chip() {
//!     Chip::Agr => MagOdr::Hz50,
//!     Chip::Dlhc => MagOdr::Hz75,
//! };
//! sensor.set_mag_odr(&mut delay, mag_odr)?;
//!
//! // Calibration (seed eq. 4 and 9) and the chip-to-body axis maps for a chip mounted face
//! // up with X forward (see `Chip`): magnetometer +x-y-z, accelerometer its gravity-positive
//! // negation -x+y+z.
//! const CAL: Calibration<f32> = Calibration::new(
//!     AccelCalibration::new([[0.002, 0.0, 0.0], [0.0, 0.002, 0.0], [0.0, 0.0, 0.002]], [0.0; 3]),
//!     MagCalibration::new([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], [0.0; 3]),
//! );
//! let mag_axes: AxisMap = "+x-y-z".parse().expect("a rotation");
//! let compass = Compass::new(CAL).with_axes(mag_axes.gravity_positive(), mag_axes);
//!
//! loop {
//!     if !(sensor.accel_data_ready()? && sensor.mag_data_ready()?) {
//!         continue;
//!     }
//!     // Raw counts, what the calibration consumes; scaled values from the datasheet.
//!     let sample = sensor.read_sample()?;
//!     let accel_mg = sensor.accel_sensitivity().to_mg(sample.accel);
//!     let mag_nt = sensor.mag_sensitivity().to_nt(sample.mag);
//!     let celsius = sample.temperature.and_then(|t| t.degrees_celsius());
//!     match compass.attitude_from_counts(sample.accel, sample.mag) {
//!         Ok(attitude) => {
//!             let _ = (attitude.heading_deg(), attitude.roll_deg(), attitude.pitch_deg());
//!         }
//!         Err(reason) => {
//!             let _ = reason.code(); // tilted too far, free fall, disturbed field, ...
//!         }
//!     }
//!     let _ = (accel_mg, mag_nt, celsius);
//! #   break;
//! }
//! # let i2c = sensor.destroy();
//! # let _ = i2c; Ok(()) }
//! ```
//!
//! A runnable version against the register model is `examples/simulated_heading.rs`
//! (`cargo run -p lsm303-driver --example simulated_heading --features sim`).
//!
//! ## Errors and the shadow
//!
//! The shadow ([`Config`]) is updated only when every register of a change was written. A bus
//! error in the middle of a multi-register change can leave the chip between the old and
//! new settings: call [`configure`](Lsm303::configure) (or [`init`](Lsm303::init)) to write
//! every register again.
//!
//! [embedded-hal]: https://docs.rs/embedded-hal/1
#![no_std]
#![deny(missing_docs)]
#![deny(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]
#![cfg_attr(
    test,
    allow(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

#[cfg(feature = "async")]
pub mod asynch;
mod chip;
mod config;
mod decode;
mod driver;
mod error;
mod registers;
mod sample;
mod scale;
pub mod selftest;
mod shadow;
#[cfg(feature = "sim")]
pub mod sim;

pub use chip::Chip;
pub use config::{AccelMode, AccelOdr, AccelScale, Config, MagGain, MagMode, MagOdr};
pub use driver::Lsm303;
pub use error::{Device, Error};
pub use sample::{DataStatus, Sample, Temperature};
pub use scale::{AccelSensitivity, MagSensitivity};
pub use selftest::SelfTestReport;
