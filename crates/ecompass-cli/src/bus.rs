//! Opening a Linux I2C bus (`/dev/i2c-N`) with the hints a Raspberry Pi user needs.
//!
//! The messages for the failures met before the first sample (catalogued in
//! docs/RELIABILITY.md, "Linux I2C bus"): the bus missing, permission denied, a path that is
//! not an I2C bus ([`open_error`]); nothing answering at an address or another chip answering
//! (`capture::driver_error`).

#[cfg(target_os = "linux")]
use crate::capture::DriverSource;
use crate::cli_err;
use crate::error::{CliError, CliResult};
use embedded_hal::i2c::{ErrorKind, NoAcknowledgeSource};
#[cfg(target_os = "linux")]
use lsm303_driver::Chip;
use std::path::Path;

/// `ENOTTY` ("inappropriate ioctl"): the I2C ioctls on something that is not an I2C adapter.
const ENOTTY: i32 = 25;
/// `EREMOTEIO`, which the Raspberry Pi's I2C drivers return for a NACK (i2c-bcm2835 on an
/// error status, i2c-designware on the Pi 5); value of the generic Linux errno table (arm,
/// aarch64, x86, riscv).
const EREMOTEIO: i32 = 121;

/// The message for a failure to open `path` as an I2C bus (the open or its first ioctl).
pub fn open_error(path: &Path, e: &std::io::Error) -> CliError {
    let shown = path.display();
    match e.kind() {
        std::io::ErrorKind::NotFound => cli_err!(Device, "{shown} does not exist").hint(
            "enable I2C (on a Raspberry Pi: `sudo raspi-config` → Interface Options → I2C, then reboot), \
             or pass the right bus with --bus (`ls /dev/i2c-*` lists them)",
        ),
        std::io::ErrorKind::PermissionDenied => cli_err!(Device, "permission denied on {shown}")
            .hint("add yourself to the i2c group (`sudo adduser $USER i2c`) and log in again"),
        std::io::ErrorKind::IsADirectory => not_a_bus(path),
        _ if e.raw_os_error() == Some(ENOTTY) => not_a_bus(path),
        _ => cli_err!(Device, "cannot open {shown}: {e}"),
    }
}

fn not_a_bus(path: &Path) -> CliError {
    cli_err!(Device, "{} is not an I2C bus", path.display()).hint(
        "pass an I2C bus device with --bus, /dev/i2c-N (`ls /dev/i2c-*` lists them; \
         the Raspberry Pi's header pins 3 and 5 are /dev/i2c-1)",
    )
}

/// Checks that `path` can be opened for reading and writing, explaining the usual failures.
pub fn check_device(path: &Path) -> CliResult<()> {
    match std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)
    {
        Ok(_) => Ok(()),
        Err(e) => Err(open_error(path, &e)),
    }
}

/// The embedded-hal kind of a failed Linux I2C transfer with `errno`: `EREMOTEIO` is a NACK
/// (what a Raspberry Pi reports for an address nobody answers), otherwise `fallback` (the
/// kind linux-embedded-hal gives, which knows only `ENXIO` and `ENODEV` as NACKs).
pub fn transfer_error_kind(errno: Option<i32>, fallback: ErrorKind) -> ErrorKind {
    match errno {
        Some(EREMOTEIO) => ErrorKind::NoAcknowledge(NoAcknowledgeSource::Unknown),
        _ => fallback,
    }
}

/// A Linux I2C bus whose errors classify the Raspberry Pi's NACK (`EREMOTEIO`) as one, so
/// an absent chip is reported as absent and not as a bus fault.
#[cfg(target_os = "linux")]
pub struct LinuxBus(linux_embedded_hal::I2cdev);

#[cfg(target_os = "linux")]
impl std::fmt::Debug for LinuxBus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("LinuxBus")
    }
}

/// A [`LinuxBus`] error: linux-embedded-hal's, with the kind of [`transfer_error_kind`].
#[cfg(target_os = "linux")]
#[derive(Debug)]
pub struct LinuxBusError(pub linux_embedded_hal::I2CError);

#[cfg(target_os = "linux")]
impl embedded_hal::i2c::Error for LinuxBusError {
    fn kind(&self) -> ErrorKind {
        use linux_embedded_hal::i2cdev::linux::LinuxI2CError;
        let errno = match self.0.inner() {
            LinuxI2CError::Errno(e) => Some(*e),
            LinuxI2CError::Io(e) => e.raw_os_error(),
        };
        transfer_error_kind(errno, self.0.kind())
    }
}

#[cfg(target_os = "linux")]
impl embedded_hal::i2c::ErrorType for LinuxBus {
    type Error = LinuxBusError;
}

#[cfg(target_os = "linux")]
impl embedded_hal::i2c::I2c for LinuxBus {
    fn transaction(
        &mut self,
        address: u8,
        operations: &mut [embedded_hal::i2c::Operation<'_>],
    ) -> Result<(), Self::Error> {
        self.0
            .transaction(address, operations)
            .map_err(LinuxBusError)
    }
}

/// The driver on a Linux I2C bus.
#[cfg(target_os = "linux")]
pub type BusSource = DriverSource<LinuxBus, linux_embedded_hal::Delay>;

/// Opens the bus, detects (or checks) the chip and configures it.
#[cfg(target_os = "linux")]
pub fn open(path: &Path, chip: Option<Chip>) -> CliResult<BusSource> {
    check_device(path)?;
    // Opens again and sets a device address (ioctl I2C_SLAVE): fails on a regular file or
    // another device that is not an I2C adapter.
    let i2c = linux_embedded_hal::I2cdev::new(path)
        .map_err(|e| open_error(path, &std::io::Error::from(e)))?;
    // 0.5 ms between data-ready polls: short against the 20 ms output period.
    DriverSource::open(
        LinuxBus(i2c),
        linux_embedded_hal::Delay,
        chip,
        &path.display().to_string(),
        500,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_bus_says_how_to_enable_i2c() {
        let e = check_device(Path::new("/dev/i2c-does-not-exist-77")).unwrap_err();
        assert_eq!(e.message, "/dev/i2c-does-not-exist-77 does not exist");
        assert!(e.hint.as_deref().unwrap_or("").contains("raspi-config"));
    }

    #[test]
    fn permission_denied_says_to_join_the_i2c_group() {
        // EACCES and EPERM both: what open(2) returns for a /dev/i2c-1 of another group.
        for errno in [13, 1] {
            let e = open_error(
                Path::new("/dev/i2c-1"),
                &std::io::Error::from_raw_os_error(errno),
            );
            assert_eq!(
                e.message, "permission denied on /dev/i2c-1",
                "errno {errno}"
            );
            assert!(
                e.hint
                    .as_deref()
                    .unwrap_or("")
                    .contains("sudo adduser $USER i2c"),
                "{e}"
            );
        }
    }

    #[test]
    fn an_ioctl_refused_means_not_an_i2c_bus() {
        for error in [
            std::io::Error::from_raw_os_error(ENOTTY),
            std::io::Error::from(std::io::ErrorKind::IsADirectory),
        ] {
            let e = open_error(Path::new("/dev/ttyS0"), &error);
            assert_eq!(e.message, "/dev/ttyS0 is not an I2C bus");
            assert!(
                e.hint.as_deref().unwrap_or("").contains("/dev/i2c-1"),
                "{e}"
            );
        }
        // Anything else is shown as the system says it.
        let e = open_error(
            Path::new("/dev/i2c-1"),
            &std::io::Error::from_raw_os_error(16),
        );
        assert!(e.message.starts_with("cannot open /dev/i2c-1: "), "{e}");
    }

    #[test]
    fn the_pis_eremoteio_is_a_nack() {
        assert_eq!(
            transfer_error_kind(Some(EREMOTEIO), ErrorKind::Other),
            ErrorKind::NoAcknowledge(NoAcknowledgeSource::Unknown)
        );
        for (errno, kind) in [
            (Some(5), ErrorKind::Bus),
            (Some(11), ErrorKind::ArbitrationLoss),
            (None, ErrorKind::Other),
        ] {
            assert_eq!(transfer_error_kind(errno, kind), kind);
        }
    }
}
