//! Readings: the sample shared with the core and the CLI, temperature and status.

use crate::Chip;

/// One reading of both sensors in raw counts, chip axes, X, Y, Z order.
///
/// Accelerometer counts are right-justified for the mode they were taken in (see
/// [`AccelMode`](crate::AccelMode)); convert with the driver's
/// [`accel_sensitivity`](crate::Lsm303::accel_sensitivity) and
/// [`mag_sensitivity`](crate::Lsm303::mag_sensitivity), or feed the counts to a calibration
/// directly.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Sample {
    /// Accelerometer counts.
    pub accel: [i16; 3],
    /// Magnetometer counts.
    pub mag: [i16; 3],
    /// Temperature, when the sensor is enabled.
    pub temperature: Option<Temperature>,
}

/// A temperature reading.
///
/// Neither chip measures absolute temperature precisely: the LSM303AGR's sensor reads
/// 1 LSB/°C at 8 bits (AGR §2.2, TSDr) around a reference ST's driver takes as 25 °C; the
/// LSM303DLHC's reads 8 LSB/°C at 12 bits (DLHC Table 3, TSDr) around an undocumented reference.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Temperature {
    raw: i16,
    chip: Chip,
}

impl Temperature {
    /// A reading of `raw` as returned by [`raw`](Temperature::raw) on `chip`.
    pub const fn new(chip: Chip, raw: i16) -> Self {
        Self { raw, chip }
    }

    /// The register value: on the AGR the left-justified 16-bit OUT_TEMP_H_A:OUT_TEMP_L_A word
    /// (256 LSB/°C); on the DLHC the right-justified 12-bit TEMP_OUT value (8 LSB/°C).
    pub const fn raw(self) -> i16 {
        self.raw
    }

    /// The chip that produced the reading.
    pub const fn chip(self) -> Chip {
        self.chip
    }

    /// Counts per °C of [`raw`](Temperature::raw).
    pub const fn lsb_per_celsius(self) -> u16 {
        match self.chip {
            Chip::Agr => 256,
            Chip::Dlhc => 8,
        }
    }

    /// Temperature relative to the chip's reference, in °C.
    pub fn relative_celsius(self) -> f32 {
        f32::from(self.raw) / f32::from(self.lsb_per_celsius())
    }

    /// Absolute temperature in °C where a reference is known: the AGR's 25 °C (ST's
    /// `lsm303agr_from_lsb_*_to_celsius`); `None` on the DLHC.
    pub fn degrees_celsius(self) -> Option<f32> {
        match self.chip {
            Chip::Agr => Some(25.0 + self.relative_celsius()),
            Chip::Dlhc => None,
        }
    }
}

/// Data status of one sensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DataStatus {
    /// New X, Y, Z data are available (ZYXDA; DLHC magnetometer DRDY).
    pub ready: bool,
    /// New data overwrote data not yet read (ZYXOR; always false on the DLHC magnetometer,
    /// which has no such flag).
    pub overrun: bool,
}
