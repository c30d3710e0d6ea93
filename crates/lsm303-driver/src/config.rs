//! Configuration values (typed), their register encodings and the datasheet timing.

use crate::Chip;

/// Accelerometer power / resolution mode.
///
/// Selected by LPen (CTRL_REG1_A bit 3) and HR (CTRL_REG4_A bit 3); both set is not allowed
/// (AGR datasheet, "Operating mode selection" table in §3.2). The output registers hold a
/// left-justified two's-complement value of [`bits`](AccelMode::bits) bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum AccelMode {
    /// Low-power mode: 8-bit output.
    LowPower,
    /// Normal mode: 10-bit output.
    Normal,
    /// High-resolution mode: 12-bit output.
    HighResolution,
}

impl AccelMode {
    /// Number of significant bits in the output word.
    pub const fn bits(self) -> u8 {
        match self {
            Self::LowPower => 8,
            Self::Normal => 10,
            Self::HighResolution => 12,
        }
    }

    /// Right shift that turns the 16-bit left-justified word into counts.
    pub const fn shift(self) -> u8 {
        16 - self.bits()
    }

    /// Smallest and largest count of this mode, e.g. `(-2048, 2047)` for high resolution.
    pub const fn count_range(self) -> (i16, i16) {
        let max = (1i16 << (self.bits() - 1)) - 1;
        (-max - 1, max)
    }
}

/// Accelerometer output data rate (CTRL_REG1_A ODR\[3:0\]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum AccelOdr {
    /// Power-down (ODR = 0000).
    PowerDown,
    /// 1 Hz.
    Hz1,
    /// 10 Hz.
    Hz10,
    /// 25 Hz.
    Hz25,
    /// 50 Hz.
    Hz50,
    /// 100 Hz.
    Hz100,
    /// 200 Hz.
    Hz200,
    /// 400 Hz.
    Hz400,
    /// 1.344 kHz (normal and high-resolution modes only; ODR = 1001).
    Hz1344,
    /// 1.620 kHz (low-power mode only; ODR = 1000).
    Hz1620LowPower,
    /// 5.376 kHz (low-power mode only; ODR = 1001).
    Hz5376LowPower,
}

impl AccelOdr {
    /// ODR\[3:0\] field value.
    pub(crate) const fn code(self) -> u8 {
        match self {
            Self::PowerDown => 0b0000,
            Self::Hz1 => 0b0001,
            Self::Hz10 => 0b0010,
            Self::Hz25 => 0b0011,
            Self::Hz50 => 0b0100,
            Self::Hz100 => 0b0101,
            Self::Hz200 => 0b0110,
            Self::Hz400 => 0b0111,
            Self::Hz1620LowPower => 0b1000,
            Self::Hz1344 | Self::Hz5376LowPower => 0b1001,
        }
    }

    /// Output data rate in millihertz (0 for power-down).
    pub const fn millihertz(self) -> u32 {
        match self {
            Self::PowerDown => 0,
            Self::Hz1 => 1_000,
            Self::Hz10 => 10_000,
            Self::Hz25 => 25_000,
            Self::Hz50 => 50_000,
            Self::Hz100 => 100_000,
            Self::Hz200 => 200_000,
            Self::Hz400 => 400_000,
            Self::Hz1344 => 1_344_000,
            Self::Hz1620LowPower => 1_620_000,
            Self::Hz5376LowPower => 5_376_000,
        }
    }

    /// Whether this rate can be used in `mode` (AGR/DLHC CTRL_REG1_A ODR table).
    pub const fn valid_in(self, mode: AccelMode) -> bool {
        match self {
            Self::Hz1344 => !matches!(mode, AccelMode::LowPower),
            Self::Hz1620LowPower | Self::Hz5376LowPower => matches!(mode, AccelMode::LowPower),
            _ => true,
        }
    }

    /// One output period in microseconds, rounded up (0 for power-down).
    pub(crate) const fn period_us(self) -> u32 {
        period_us(self.millihertz())
    }
}

/// Accelerometer full scale (CTRL_REG4_A FS\[1:0\]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum AccelScale {
    /// ±2 g.
    G2,
    /// ±4 g.
    G4,
    /// ±8 g.
    G8,
    /// ±16 g.
    G16,
}

impl AccelScale {
    /// FS\[1:0\] field value.
    pub(crate) const fn code(self) -> u8 {
        match self {
            Self::G2 => 0b00,
            Self::G4 => 0b01,
            Self::G8 => 0b10,
            Self::G16 => 0b11,
        }
    }

    /// Nominal full scale in g.
    pub const fn g(self) -> u8 {
        match self {
            Self::G2 => 2,
            Self::G4 => 4,
            Self::G8 => 8,
            Self::G16 => 16,
        }
    }
}

/// Magnetometer output data rate.
///
/// The two chips offer different sets: the LSM303AGR 10, 20, 50, 100 Hz (CFG_REG_A_M ODR\[1:0\]);
/// the LSM303DLHC 0.75, 1.5, 3, 7.5, 15, 30, 75, 220 Hz (CRA_REG_M DO\[2:0\]). Asking a chip for a
/// rate it lacks gives [`Error::Unsupported`](crate::Error::Unsupported).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MagOdr {
    /// 0.75 Hz (DLHC).
    Hz0_75,
    /// 1.5 Hz (DLHC).
    Hz1_5,
    /// 3 Hz (DLHC).
    Hz3,
    /// 7.5 Hz (DLHC).
    Hz7_5,
    /// 10 Hz (AGR).
    Hz10,
    /// 15 Hz (DLHC; its reset value).
    Hz15,
    /// 20 Hz (AGR).
    Hz20,
    /// 30 Hz (DLHC).
    Hz30,
    /// 50 Hz (AGR).
    Hz50,
    /// 75 Hz (DLHC).
    Hz75,
    /// 100 Hz (AGR).
    Hz100,
    /// 220 Hz (DLHC).
    Hz220,
}

impl MagOdr {
    /// Register field value on `chip`, or `None` when the chip lacks this rate.
    pub(crate) const fn code(self, chip: Chip) -> Option<u8> {
        match (chip, self) {
            (Chip::Agr, Self::Hz10) => Some(0b00),
            (Chip::Agr, Self::Hz20) => Some(0b01),
            (Chip::Agr, Self::Hz50) => Some(0b10),
            (Chip::Agr, Self::Hz100) => Some(0b11),
            (Chip::Dlhc, Self::Hz0_75) => Some(0b000),
            (Chip::Dlhc, Self::Hz1_5) => Some(0b001),
            (Chip::Dlhc, Self::Hz3) => Some(0b010),
            (Chip::Dlhc, Self::Hz7_5) => Some(0b011),
            (Chip::Dlhc, Self::Hz15) => Some(0b100),
            (Chip::Dlhc, Self::Hz30) => Some(0b101),
            (Chip::Dlhc, Self::Hz75) => Some(0b110),
            (Chip::Dlhc, Self::Hz220) => Some(0b111),
            _ => None,
        }
    }

    /// Whether `chip` offers this rate.
    pub const fn supported_by(self, chip: Chip) -> bool {
        self.code(chip).is_some()
    }

    /// Output data rate in millihertz.
    pub const fn millihertz(self) -> u32 {
        match self {
            Self::Hz0_75 => 750,
            Self::Hz1_5 => 1_500,
            Self::Hz3 => 3_000,
            Self::Hz7_5 => 7_500,
            Self::Hz10 => 10_000,
            Self::Hz15 => 15_000,
            Self::Hz20 => 20_000,
            Self::Hz30 => 30_000,
            Self::Hz50 => 50_000,
            Self::Hz75 => 75_000,
            Self::Hz100 => 100_000,
            Self::Hz220 => 220_000,
        }
    }

    /// One output period in microseconds, rounded up.
    pub(crate) const fn period_us(self) -> u32 {
        period_us(self.millihertz())
    }
}

/// Magnetometer operating mode (AGR CFG_REG_A_M MD\[1:0\]; DLHC MR_REG_M MD\[1:0\]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MagMode {
    /// Continuous conversion (MD = 00).
    Continuous,
    /// Single conversion, then back to idle (MD = 01).
    Single,
    /// Idle (AGR) / sleep (DLHC) (MD = 11).
    Idle,
}

impl MagMode {
    /// MD\[1:0\] field value.
    pub(crate) const fn code(self) -> u8 {
        match self {
            Self::Continuous => 0b00,
            Self::Single => 0b01,
            Self::Idle => 0b11,
        }
    }
}

/// LSM303DLHC magnetometer gain (CRB_REG_M GN\[2:0\]), named by input range.
///
/// Gains from DLHC datasheet Table 75 "Gain setting"; X and Y share a gain, Z has its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MagGain {
    /// ±1.3 gauss: X, Y 1100 LSB/gauss; Z 980 LSB/gauss (reset value).
    Gauss1_3,
    /// ±1.9 gauss: 855 / 760 LSB/gauss.
    Gauss1_9,
    /// ±2.5 gauss: 670 / 600 LSB/gauss.
    Gauss2_5,
    /// ±4.0 gauss: 450 / 400 LSB/gauss.
    Gauss4_0,
    /// ±4.7 gauss: 400 / 355 LSB/gauss.
    Gauss4_7,
    /// ±5.6 gauss: 330 / 295 LSB/gauss.
    Gauss5_6,
    /// ±8.1 gauss: 230 / 205 LSB/gauss.
    Gauss8_1,
}

impl MagGain {
    /// GN\[2:0\] field value.
    pub(crate) const fn code(self) -> u8 {
        match self {
            Self::Gauss1_3 => 0b001,
            Self::Gauss1_9 => 0b010,
            Self::Gauss2_5 => 0b011,
            Self::Gauss4_0 => 0b100,
            Self::Gauss4_7 => 0b101,
            Self::Gauss5_6 => 0b110,
            Self::Gauss8_1 => 0b111,
        }
    }

    /// Gain as `(x_and_y, z)` in LSB per gauss (DLHC Table 75).
    pub const fn lsb_per_gauss(self) -> (u16, u16) {
        match self {
            Self::Gauss1_3 => (1100, 980),
            Self::Gauss1_9 => (855, 760),
            Self::Gauss2_5 => (670, 600),
            Self::Gauss4_0 => (450, 400),
            Self::Gauss4_7 => (400, 355),
            Self::Gauss5_6 => (330, 295),
            Self::Gauss8_1 => (230, 205),
        }
    }
}

/// The driver's shadow of the control registers, as typed settings.
///
/// Every control-register byte the driver writes is computed from this value, so no setter
/// reads the chip first (no read-modify-write). [`Lsm303::init`](crate::Lsm303::init) writes
/// all of them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Config {
    /// Accelerometer power / resolution mode.
    pub accel_mode: AccelMode,
    /// Accelerometer output data rate.
    pub accel_odr: AccelOdr,
    /// Accelerometer full scale.
    pub accel_scale: AccelScale,
    /// Accelerometer block data update (CTRL_REG4_A BDU).
    pub block_data_update: bool,
    /// Temperature sensor (AGR TEMP_CFG_REG_A; DLHC CRA_REG_M TEMP_EN).
    pub temperature: bool,
    /// Magnetometer output data rate.
    pub mag_odr: MagOdr,
    /// Magnetometer operating mode.
    pub mag_mode: MagMode,
    /// DLHC magnetometer gain (ignored on the AGR).
    pub mag_gain: MagGain,
    /// AGR magnetometer temperature compensation (CFG_REG_A_M COMP_TEMP_EN).
    pub mag_temperature_compensation: bool,
    /// AGR magnetometer offset cancellation (CFG_REG_B_M OFF_CANC).
    pub mag_offset_cancellation: bool,
}

impl Config {
    /// The configuration [`init`](crate::Lsm303::init) applies: accelerometer 100 Hz,
    /// high resolution, ±2 g, block data update, temperature sensor on; magnetometer
    /// continuous at 10 Hz (AGR, with temperature compensation and offset cancellation) or
    /// 15 Hz at ±1.3 gauss (DLHC).
    pub const fn default_for(chip: Chip) -> Self {
        Self {
            accel_mode: AccelMode::HighResolution,
            accel_odr: AccelOdr::Hz100,
            accel_scale: AccelScale::G2,
            block_data_update: true,
            temperature: true,
            mag_odr: match chip {
                Chip::Agr => MagOdr::Hz10,
                Chip::Dlhc => MagOdr::Hz15,
            },
            mag_mode: MagMode::Continuous,
            mag_gain: MagGain::Gauss1_3,
            mag_temperature_compensation: matches!(chip, Chip::Agr),
            mag_offset_cancellation: matches!(chip, Chip::Agr),
        }
    }
}

/// `1e9 / millihertz` microseconds, rounded up; 0 for 0 mHz.
const fn period_us(millihertz: u32) -> u32 {
    if millihertz == 0 {
        return 0;
    }
    let us = 1_000_000_000u64.div_ceil(millihertz as u64);
    if us > u32::MAX as u64 {
        u32::MAX
    } else {
        us as u32
    }
}

/// Accelerometer turn-on time from power-down, in microseconds.
///
/// AGR datasheet §3.2, "Turn-on time" table: low-power 1 ms, normal 1.6 ms, high resolution
/// 7/ODR. The DLHC datasheet gives no table; the same values are used for it.
pub(crate) const fn accel_turn_on_us(mode: AccelMode, odr: AccelOdr) -> u32 {
    match mode {
        AccelMode::LowPower => 1_000,
        AccelMode::Normal => 1_600,
        AccelMode::HighResolution => odr.period_us().saturating_mul(7),
    }
}

/// Settling time after changing the accelerometer from `old` to `new` (mode, rate), in µs.
///
/// AGR datasheet §3.2, "Operating mode change" table: into high resolution 7/ODR, into
/// normal or low-power 1/ODR; from power-down the turn-on time. A rate change within one
/// mode waits one new output period (a conservative choice: the datasheet gives no figure).
pub(crate) const fn accel_settle_us(old: (AccelMode, AccelOdr), new: (AccelMode, AccelOdr)) -> u32 {
    let (old_mode, old_odr) = old;
    let (new_mode, new_odr) = new;
    if matches!(new_odr, AccelOdr::PowerDown) {
        return 0;
    }
    if matches!(old_odr, AccelOdr::PowerDown) {
        return accel_turn_on_us(new_mode, new_odr);
    }
    let mode_same = old_mode as u8 == new_mode as u8;
    let odr_same = old_odr as u8 == new_odr as u8;
    if mode_same && odr_same {
        return 0;
    }
    match new_mode {
        AccelMode::HighResolution if !mode_same => new_odr.period_us().saturating_mul(7),
        _ => new_odr.period_us(),
    }
}

/// LSM303AGR magnetometer turn-on time from idle, in microseconds: 6.4 ms in
/// high-resolution mode (LP = 0; the driver never sets LP), plus one output period when
/// offset cancellation is on (AGR datasheet §3.2, magnetometer "Turn-on time"; the extra
/// period follows eldruin's lsm303agr driver).
pub(crate) const fn agr_mag_turn_on_us(odr: MagOdr, offset_cancellation: bool) -> u32 {
    let base = 6_400;
    if offset_cancellation {
        base + odr.period_us()
    } else {
        base
    }
}

/// Boot time after power-up before the registers can be written, in microseconds (5 ms, as
/// ST's LSM303AGR examples wait; the DLHC datasheet gives no figure, the same is used).
pub(crate) const BOOT_US: u32 = 5_000;
