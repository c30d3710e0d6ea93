//! The LSM303 driver as a [`Source`] on any embedded-hal bus (a Linux I2C bus, or the
//! register-level chip model the simulator feeds), and its errors told in a person's terms.

use crate::cli_err;
use crate::error::{CliError, CliResult};
use crate::source::{Actor, RawSample, Source};
use embedded_hal::delay::DelayNs;
use embedded_hal::i2c::I2c;
use lsm303_driver::{AccelMode, AccelOdr, AccelScale, Chip, Lsm303, MagOdr};

/// Bus errors tolerated in a row before a capture is aborted.
pub const MAX_CONSECUTIVE_ERRORS: u32 = 5;

/// The driver on any embedded-hal bus, polled for data ready.
pub struct DriverSource<I2C, D> {
    sensor: Lsm303<I2C>,
    delay: D,
    where_: String,
    /// Sleep between data-ready polls, µs (0 for the simulated chip).
    poll_us: u32,
    dropped: u64,
}

impl<I2C, D> std::fmt::Debug for DriverSource<I2C, D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DriverSource")
            .field("where", &self.where_)
            .finish()
    }
}

/// The address of a device as `i2cdetect` shows it (lowercase hex).
fn address(device: lsm303_driver::Device) -> &'static str {
    match device {
        lsm303_driver::Device::Accelerometer => "0x19",
        lsm303_driver::Device::Magnetometer => "0x1e",
    }
}

/// The `i2cdetect` command that scans `bus`: `i2cdetect -y 1` for `/dev/i2c-1`.
fn i2cdetect(bus: &str) -> String {
    match bus.strip_prefix("/dev/i2c-") {
        Some(n) if !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()) => {
            format!("`i2cdetect -y {n}`")
        }
        _ => "`i2cdetect -y N` (N of /dev/i2c-N)".to_string(),
    }
}

/// What an identification register of the LSM303 is called, and which chip's value the
/// driver expected in it.
fn id_register(device: lsm303_driver::Device, register: u8) -> (&'static str, &'static str) {
    use lsm303_driver::Device::{Accelerometer, Magnetometer};
    match (device, register) {
        (Accelerometer, 0x0F) => ("WHO_AM_I_A", "an LSM303AGR accelerometer"),
        (Magnetometer, 0x4F) => ("WHO_AM_I_M", "an LSM303AGR magnetometer"),
        (Magnetometer, 0x0A) => ("IRA_REG_M", "an LSM303DLHC magnetometer"),
        (Magnetometer, 0x0B) => ("IRB_REG_M", "an LSM303DLHC magnetometer"),
        (Magnetometer, 0x0C) => ("IRC_REG_M", "an LSM303DLHC magnetometer"),
        _ => ("its identification register", "an LSM303"),
    }
}

/// A byte read, or what the message shows for a failed read.
fn byte(value: Option<u8>) -> String {
    value.map_or("(unreadable)".into(), |v| format!("{v:#04x}"))
}

/// Turns a driver error into a message for a person, with the hint a Pi user needs. `bus` is
/// what is read, e.g. `/dev/i2c-1`.
pub fn driver_error<E: std::fmt::Debug + embedded_hal::i2c::Error>(
    e: &lsm303_driver::Error<E>,
    bus: &str,
) -> CliError {
    use lsm303_driver::Error;
    let scan = i2cdetect(bus);
    match e {
        Error::NotFound { device } => cli_err!(Device,
            "nothing answers at {} on {bus}: no LSM303 {}",
            address(*device),
            match device {
                lsm303_driver::Device::Accelerometer => "accelerometer",
                lsm303_driver::Device::Magnetometer => "magnetometer",
            }
        )
        .hint(format!(
            "check the wiring (SDA, SCL, 3.3 V, GND), the power and --bus; {scan} should show 19 and 1e"
        )),
        Error::UnexpectedId {
            device,
            register,
            expected,
            found,
        } => {
            let (name, chip) = id_register(*device, *register);
            cli_err!(Device,
                "the chip at {} on {bus} answers {name}={found:#04x}, which is not {chip} ({expected:#04x})",
                address(*device)
            )
            .hint(format!(
                "another device answers at {}: this program reads the LSM303AGR and LSM303DLHC only; \
                 check which sensor the board carries and that nothing else on the bus uses the address \
                 ({scan} lists those in use)",
                address(*device)
            ))
        }
        Error::UnknownDevice {
            who_am_i_m,
            identification,
        } => {
            let ids = identification.map_or("(unreadable)".into(), |ids| {
                ids.map(|b| format!("{b:#04x}")).join(" ")
            });
            cli_err!(Device,
                "the chip at 0x1e on {bus} is neither an LSM303AGR nor an LSM303DLHC magnetometer: \
                 WHO_AM_I_M={} (LSM303AGR: 0x40), IRA/IRB/IRC_REG_M={ids} (LSM303DLHC: 0x48 0x34 0x33)",
                byte(*who_am_i_m)
            )
            .hint(format!(
                "another device answers at 0x1e: this program reads the LSM303AGR and LSM303DLHC only; \
                 check which sensor the board carries ({scan} lists the addresses in use)"
            ))
        }
        Error::Bus(b) => cli_err!(Device, "I2C error on {bus}: {:?} ({b:?})", b.kind())
            .hint("a loose wire or a too-fast bus: check the connections and pull-ups"),
        other => cli_err!(Device, "sensor error on {bus}: {other}"),
    }
}

impl<I2C, D> DriverSource<I2C, D>
where
    I2C: I2c,
    I2C::Error: std::fmt::Debug,
    D: DelayNs,
{
    /// Detects (or takes `chip`), initialises and configures the sensor for calibration:
    /// accelerometer high-resolution ±2 g at 50 Hz (1 mg/LSB on the AGR), magnetometer at
    /// 50 Hz (AGR) or 75 Hz (DLHC), continuous.
    pub fn open(
        i2c: I2C,
        mut delay: D,
        chip: Option<Chip>,
        where_: &str,
        poll_us: u32,
    ) -> CliResult<Self> {
        let mut sensor = match chip {
            Some(chip) => {
                let mut probe = i2c;
                let found =
                    Lsm303::<I2C>::probe(&mut probe).map_err(|e| driver_error(&e, where_))?;
                if found != chip {
                    return Err(
                        cli_err!(Device, "asked for {chip} but {where_} carries {found}")
                            .hint("drop --chip to use the detected chip"),
                    );
                }
                Lsm303::new(probe, chip)
            }
            None => Lsm303::detect(i2c).map_err(|e| driver_error(&e, where_))?,
        };
        sensor
            .init(&mut delay)
            .map_err(|e| driver_error(&e, where_))?;
        sensor
            .set_accel_mode_and_odr(&mut delay, AccelMode::HighResolution, AccelOdr::Hz50)
            .map_err(|e| driver_error(&e, where_))?;
        sensor
            .set_accel_scale(AccelScale::G2)
            .map_err(|e| driver_error(&e, where_))?;
        let odr = match sensor.chip() {
            Chip::Agr => MagOdr::Hz50,
            Chip::Dlhc => MagOdr::Hz75,
        };
        sensor
            .set_mag_odr(&mut delay, odr)
            .map_err(|e| driver_error(&e, where_))?;
        Ok(DriverSource {
            sensor,
            delay,
            where_: where_.to_string(),
            poll_us,
            dropped: 0,
        })
    }

    /// The chip read.
    pub fn chip(&self) -> Chip {
        self.sensor.chip()
    }

    fn try_read(&mut self) -> Result<RawSample, lsm303_driver::Error<I2C::Error>> {
        // Wait for both sensors (about one output period); the budget bounds a dead sensor.
        let mut polls = 0u32;
        while !(self.sensor.accel_data_ready()? && self.sensor.mag_data_ready()?) {
            polls += 1;
            if polls > 2_000 {
                return Err(lsm303_driver::Error::Timeout);
            }
            self.delay.delay_us(self.poll_us);
        }
        let sample = self.sensor.read_sample()?;
        Ok(RawSample {
            accel: sample.accel,
            mag: sample.mag,
        })
    }
}

impl<I2C, D> Source for DriverSource<I2C, D>
where
    I2C: I2c,
    I2C::Error: std::fmt::Debug,
    D: DelayNs,
{
    fn next_sample(&mut self) -> CliResult<RawSample> {
        let mut failures = 0;
        loop {
            match self.try_read() {
                Ok(sample) => return Ok(sample),
                Err(lsm303_driver::Error::MagOverflow) => {
                    return Err(cli_err!(
                        Device,
                        "the magnetometer overflowed: the field exceeds its range"
                    )
                    .hint("a magnet or steel very close to the sensor; move away from it"))
                }
                Err(e) => {
                    failures += 1;
                    self.dropped += 1;
                    if failures >= MAX_CONSECUTIVE_ERRORS {
                        let mut error = driver_error(&e, &self.where_);
                        error.message = format!(
                            "{}: {failures} reads in a row failed ({} failed reads in all), capture aborted",
                            error.message, self.dropped
                        );
                        return Err(error);
                    }
                }
            }
        }
    }

    fn rate_hz(&self) -> f64 {
        50.0
    }

    fn describe(&self) -> String {
        format!("{} on {}", self.sensor.chip(), self.where_)
    }

    fn scales(&self) -> ([f64; 3], [f64; 3]) {
        let g = f64::from(self.sensor.accel_sensitivity_mg_per_lsb()) * 1e-3;
        let nt = self.sensor.mag_sensitivity_nt_per_lsb();
        ([g; 3], nt.map(|x| f64::from(x) * 1e-3))
    }

    fn dropped(&self) -> u64 {
        self.dropped
    }
}

/// A real device: the person reads the prompts.
impl<I2C, D> Actor for DriverSource<I2C, D> {}

#[cfg(test)]
mod tests {
    use super::driver_error;
    use embedded_hal::i2c::ErrorKind;
    use lsm303_driver::{Device, Error};

    #[test]
    fn messages_name_the_bus_and_its_i2cdetect() {
        let missing: Error<ErrorKind> = Error::NotFound {
            device: Device::Magnetometer,
        };
        let e = driver_error(&missing, "/dev/i2c-11");
        assert_eq!(
            e.message,
            "nothing answers at 0x1e on /dev/i2c-11: no LSM303 magnetometer"
        );
        assert!(e
            .hint
            .unwrap()
            .contains("`i2cdetect -y 11` should show 19 and 1e"));
        // Not a /dev/i2c-N path: the command is shown generically.
        let e = driver_error(&missing, "the test bus");
        assert!(e
            .hint
            .unwrap()
            .contains("`i2cdetect -y N` (N of /dev/i2c-N)"));
    }

    #[test]
    fn unreadable_ids_and_dlhc_registers_are_shown() {
        let unknown: Error<ErrorKind> = Error::UnknownDevice {
            who_am_i_m: None,
            identification: Some([0x48, 0x34, 0x00]),
        };
        assert_eq!(
            driver_error(&unknown, "/dev/i2c-1").message,
            "the chip at 0x1e on /dev/i2c-1 is neither an LSM303AGR nor an LSM303DLHC magnetometer: \
             WHO_AM_I_M=(unreadable) (LSM303AGR: 0x40), IRA/IRB/IRC_REG_M=0x48 0x34 0x00 \
             (LSM303DLHC: 0x48 0x34 0x33)"
        );
        let wrong: Error<ErrorKind> = Error::UnexpectedId {
            device: Device::Magnetometer,
            register: 0x0C,
            expected: 0x33,
            found: 0x00,
        };
        assert_eq!(
            driver_error(&wrong, "/dev/i2c-1").message,
            "the chip at 0x1e on /dev/i2c-1 answers IRC_REG_M=0x00, which is not an LSM303DLHC magnetometer (0x33)"
        );
    }
}
