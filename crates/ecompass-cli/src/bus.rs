//! Opening a Linux I2C bus (`/dev/i2c-N`) with the hints a Raspberry Pi user needs.

#[cfg(target_os = "linux")]
use crate::capture::DriverSource;
use crate::cli_err;
use crate::error::CliResult;
#[cfg(target_os = "linux")]
use lsm303_driver::Chip;
use std::path::Path;

/// Checks that `path` can be opened for reading and writing, explaining the usual failures.
pub fn check_device(path: &Path) -> CliResult<()> {
    match std::fs::OpenOptions::new().read(true).write(true).open(path) {
        Ok(_) => Ok(()),
        Err(e) => Err(match e.kind() {
            std::io::ErrorKind::NotFound => cli_err!("{} does not exist", path.display()).hint(
                "enable I2C (on a Raspberry Pi: `sudo raspi-config` → Interface Options → I2C, then reboot), \
                 or pass the right bus with --bus",
            ),
            std::io::ErrorKind::PermissionDenied => cli_err!("permission denied on {}", path.display())
                .hint("add yourself to the i2c group (`sudo adduser $USER i2c`) and log in again"),
            _ => cli_err!("cannot open {}: {e}", path.display()),
        }),
    }
}

/// The driver on a Linux I2C bus.
#[cfg(target_os = "linux")]
pub type BusSource = DriverSource<linux_embedded_hal::I2cdev, linux_embedded_hal::Delay>;

/// Opens the bus, detects (or checks) the chip and configures it.
#[cfg(target_os = "linux")]
pub fn open(path: &Path, chip: Option<Chip>) -> CliResult<BusSource> {
    check_device(path)?;
    let i2c = linux_embedded_hal::I2cdev::new(path)
        .map_err(|e| cli_err!("cannot open {}: {e}", path.display()))?;
    // 0.5 ms between data-ready polls: short against the 20 ms output period.
    DriverSource::open(
        i2c,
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
        assert!(e.to_string().contains("does not exist"), "{e}");
        assert!(e.hint.as_deref().unwrap_or("").contains("raspi-config"));
    }
}
