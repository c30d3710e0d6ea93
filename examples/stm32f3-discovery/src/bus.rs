//! The embedded-hal 1.0 `I2c` the driver needs, over the HAL's embedded-hal 0.2 blocking I2C
//! (stm32f3xx-hal 0.10 implements only 0.2).

use embedded_hal::i2c::{ErrorKind, ErrorType, I2c, NoAcknowledgeSource, Operation};
use embedded_hal_02::blocking::i2c::{Read, Write, WriteRead};
use stm32f3xx_hal::i2c;

/// An embedded-hal 0.2 I2C bus seen through embedded-hal 1.0.
#[derive(Debug)]
pub struct Bus<T>(pub T);

/// A bus error, or a transaction shape embedded-hal 0.2 cannot express.
#[derive(Debug)]
pub enum BusError {
    /// The HAL's error.
    Hal(i2c::Error),
    /// Anything but one write, one read, or a write then a read: embedded-hal 0.2 has no
    /// general transaction (the driver never asks for one).
    Unsupported,
}

impl embedded_hal::i2c::Error for BusError {
    fn kind(&self) -> ErrorKind {
        match self {
            Self::Hal(i2c::Error::Arbitration) => ErrorKind::ArbitrationLoss,
            Self::Hal(i2c::Error::Bus) => ErrorKind::Bus,
            Self::Hal(i2c::Error::Nack) => ErrorKind::NoAcknowledge(NoAcknowledgeSource::Unknown),
            Self::Hal(_) | Self::Unsupported => ErrorKind::Other,
        }
    }
}

impl<T> ErrorType for Bus<T> {
    type Error = BusError;
}

impl<T> I2c for Bus<T>
where
    T: Write<Error = i2c::Error> + Read<Error = i2c::Error> + WriteRead<Error = i2c::Error>,
{
    fn transaction(
        &mut self,
        address: u8,
        operations: &mut [Operation<'_>],
    ) -> Result<(), BusError> {
        match operations {
            [Operation::Write(bytes)] => self.0.write(address, bytes),
            [Operation::Read(buffer)] => self.0.read(address, buffer),
            [Operation::Write(bytes), Operation::Read(buffer)] => {
                self.0.write_read(address, bytes, buffer)
            }
            _ => return Err(BusError::Unsupported),
        }
        .map_err(BusError::Hal)
    }
}
