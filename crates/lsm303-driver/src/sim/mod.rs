//! Register-level model of both chips behind embedded-hal's `I2c` (feature `sim`).
//!
//! [`SimulatedLsm303`] answers at the accelerometer (0x19) and magnetometer (0x1E) addresses
//! like the real part: identification registers, reset values, auto-increment rules (the
//! accelerometer increments only when bit 7 of the sub-address is set; both magnetometers
//! always increment), byte orders (little-endian; DLHC magnetometer big-endian X, Z, Y),
//! left-justified accelerometer data per resolution mode, DLHC overflow (−4096), saturation,
//! data-ready and overrun flags, the AGR's hard-iron offset subtraction and self-test.
//! Writes to read-only or reserved registers are ignored and counted
//! ([`SimulatedLsm303::protocol_violations`]).
//!
//! Values come from a [`VectorSource`] in physical units and chip axes, and are encoded with
//! the configuration the registers hold at the moment of conversion:
//!
//! ```
//! use embedded_hal::i2c::ErrorKind;
//! use lsm303_driver::sim::{Constant, SimulatedLsm303};
//! use lsm303_driver::{Chip, Lsm303};
//!
//! let source = Constant { accel_mg: [0.0, 0.0, 1000.0], mag_nt: [20_000.0, 0.0, -40_000.0], temperature_c: 25.0 };
//! let mut sensor = Lsm303::detect(SimulatedLsm303::dlhc(source)).unwrap();
//! assert_eq!(sensor.chip(), Chip::Dlhc);
//! sensor.init(&mut lsm303_driver::sim::NoDelay).unwrap();
//! let sample = sensor.read_sample().unwrap();
//! assert_eq!(sample.accel, [0, 0, 1000]); // 1 mg/LSB at ±2 g, high resolution
//! assert_eq!(sample.mag, [220, 0, -392]); // X, Y at 1100 LSB/gauss, Z at 980
//!
//! let mut sim = sensor.destroy();
//! sim.fail_next(1, ErrorKind::ArbitrationLoss);
//! assert_eq!(sim.samples_consumed().accel, 1);
//! ```
//!
//! Timing is not modelled: a sensor that is on converts when its status register is polled
//! (after [`set_ready_after_polls`](SimulatedLsm303::set_ready_after_polls) not-ready polls)
//! or when its output is read while no unread sample is pending, so a driver that does not
//! poll still sees a stream of samples. [`elapse`](SimulatedLsm303::elapse) converts
//! without reading, to provoke overrun.

mod model;
mod source;

pub use model::{SampleCounts, SimulatedLsm303};
pub use source::{from_fns, Constant, FnSource, VectorSource};

/// A `DelayNs` that returns at once, for running the driver against the model.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoDelay;

impl embedded_hal::delay::DelayNs for NoDelay {
    fn delay_ns(&mut self, _ns: u32) {}
}

#[cfg(feature = "async")]
impl embedded_hal_async::delay::DelayNs for NoDelay {
    async fn delay_ns(&mut self, _ns: u32) {}
}
