//! The driver's error type.

use core::fmt;

use crate::Chip;

/// Which I2C device of the package an error concerns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Device {
    /// The accelerometer at address 0x19.
    Accelerometer,
    /// The magnetometer at address 0x1E.
    Magnetometer,
}

impl fmt::Display for Device {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Accelerometer => "accelerometer (0x19)",
            Self::Magnetometer => "magnetometer (0x1E)",
        })
    }
}

/// Errors of the driver, generic over the bus error `E`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Error<E> {
    /// The bus reported an error (other than a missing device during detection).
    Bus(E),
    /// Nothing acknowledged at the device's address.
    NotFound {
        /// The silent device.
        device: Device,
    },
    /// The device answered with an identification value other than the chip's.
    UnexpectedId {
        /// The device read.
        device: Device,
        /// Register address read.
        register: u8,
        /// The datasheet value.
        expected: u8,
        /// The value read.
        found: u8,
    },
    /// Detection: a magnetometer answered, but neither as an LSM303AGR nor as an LSM303DLHC.
    UnknownDevice {
        /// WHO_AM_I_M (0x4F) as read, if the read succeeded.
        who_am_i_m: Option<u8>,
        /// IRA/IRB/IRC_REG_M (0x0A..0x0C) as read, if the read succeeded.
        identification: Option<[u8; 3]>,
    },
    /// The DLHC magnetometer reported overflow (−4096) on at least one axis: the field exceeds
    /// the selected gain's range.
    MagOverflow,
    /// The chip lacks the requested feature or setting.
    Unsupported {
        /// The chip.
        chip: Chip,
        /// What was asked for.
        what: &'static str,
    },
    /// The requested combination of settings is not allowed by the datasheet.
    InvalidConfig(&'static str),
    /// Data did not become ready within the driver's polling budget.
    Timeout,
}

impl<E> Error<E> {
    /// The bus error, if this is one.
    pub fn bus(&self) -> Option<&E> {
        match self {
            Self::Bus(e) => Some(e),
            _ => None,
        }
    }
}

impl<E: embedded_hal::i2c::Error> Error<E> {
    /// The embedded-hal kind of a bus error.
    pub fn bus_kind(&self) -> Option<embedded_hal::i2c::ErrorKind> {
        self.bus().map(embedded_hal::i2c::Error::kind)
    }
}

impl<E: embedded_hal::i2c::Error> fmt::Display for Error<E> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Bus(e) => write!(f, "I2C bus error: {}", e.kind()),
            Self::NotFound { device } => write!(f, "no answer from the LSM303 {device}"),
            Self::UnexpectedId {
                device,
                register,
                expected,
                found,
            } => write!(
                f,
                "unexpected identification from the {device}: register {register:#04x} \
                 reads {found:#04x}, expected {expected:#04x}"
            ),
            Self::UnknownDevice {
                who_am_i_m,
                identification,
            } => {
                f.write_str(
                    "a device answers at 0x1E but is neither an LSM303AGR nor an LSM303DLHC",
                )?;
                if let Some(w) = who_am_i_m {
                    write!(f, "; WHO_AM_I_M = {w:#04x} (AGR: 0x40)")?;
                }
                if let Some([a, b, c]) = identification {
                    write!(
                        f,
                        "; IRA/IRB/IRC = {a:#04x} {b:#04x} {c:#04x} (DLHC: 0x48 0x34 0x33)"
                    )?;
                }
                Ok(())
            }
            Self::MagOverflow => {
                f.write_str("magnetometer overflow: field beyond the selected gain's range")
            }
            Self::Unsupported { chip, what } => write!(f, "the {chip} does not support {what}"),
            Self::InvalidConfig(what) => write!(f, "invalid configuration: {what}"),
            Self::Timeout => f.write_str("timed out waiting for new data"),
        }
    }
}

impl<E: embedded_hal::i2c::Error> core::error::Error for Error<E> {}
