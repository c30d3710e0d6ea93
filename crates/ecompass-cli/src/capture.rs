//! Where live samples come from: the real driver on a Linux I2C bus, or the same driver
//! against the register-level chip model fed by the simulator.

use crate::cli_err;
use crate::error::{CliError, CliResult};
use embedded_hal::delay::DelayNs;
use embedded_hal::i2c::I2c;
use lsm303_driver::{AccelMode, AccelOdr, AccelScale, Chip, Lsm303, MagOdr};

/// One raw reading in *chip* axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawSample {
    /// Accelerometer counts (right-justified), chip axes.
    pub accel: [i16; 3],
    /// Magnetometer counts, chip axes, X, Y, Z.
    pub mag: [i16; 3],
}

/// A stream of live samples.
pub trait Source {
    /// The next sample; waits for the sensor's next conversion.
    fn next_sample(&mut self) -> CliResult<RawSample>;
    /// Output rate, Hz.
    fn rate_hz(&self) -> f64;
    /// What is being read, e.g. `LSM303AGR on /dev/i2c-1`.
    fn describe(&self) -> String;
    /// Sensor scales: g per accelerometer count, µT per magnetometer count (per axis).
    fn scales(&self) -> ([f64; 3], [f64; 3]);
    /// Samples lost to bus errors so far (each retried and then dropped).
    fn dropped(&self) -> u64;
}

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

/// Turns a driver error into a message for a person, with the hint a Pi user needs.
pub fn driver_error<E: std::fmt::Debug + embedded_hal::i2c::Error>(
    e: &lsm303_driver::Error<E>,
    bus: &str,
) -> CliError {
    use lsm303_driver::Error;
    match e {
        Error::NotFound { device } => cli_err!("nothing answers at the {device} on {bus}").hint(
            "check the wiring (SDA, SCL, 3.3 V, GND) and the address; `i2cdetect -y 1` should show 19 and 1e",
        ),
        Error::UnexpectedId { .. } | Error::UnknownDevice { .. } => {
            cli_err!("the chip on {bus} is not an LSM303AGR or LSM303DLHC: {e}")
                .hint("check which sensor the board carries, or force one with --chip")
        }
        Error::Bus(b) => cli_err!("I2C error on {bus}: {:?} ({b:?})", b.kind())
            .hint("a loose wire or a too-fast bus: check the connections and pull-ups"),
        other => cli_err!("sensor error on {bus}: {other}"),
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
                    return Err(cli_err!("asked for {chip} but {where_} carries {found}")
                        .hint("drop --chip to use the detected chip"));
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

    /// Gives the bus back.
    pub fn into_bus(self) -> I2C {
        self.sensor.destroy()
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
impl<I2C, D> crate::calibrate::Actor for DriverSource<I2C, D> {}
