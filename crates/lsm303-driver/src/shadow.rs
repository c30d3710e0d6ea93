//! Register bytes computed from the typed shadow ([`Config`]) — no register is read back.

use crate::config::{
    accel_settle_us, agr_mag_turn_on_us, AccelMode, AccelOdr, AccelScale, Config, MagGain, MagMode,
    MagOdr,
};
use crate::registers::{accel, agr_mag, dlhc_mag, ACCEL_ADDR, MAG_ADDR};
use crate::Chip;

/// A control register the driver shadows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Reg {
    /// CTRL_REG1_A.
    Ctrl1A,
    /// CTRL_REG4_A.
    Ctrl4A,
    /// TEMP_CFG_REG_A (AGR).
    TempCfgA,
    /// CFG_REG_A_M (AGR).
    CfgAM,
    /// CFG_REG_B_M (AGR).
    CfgBM,
    /// CFG_REG_C_M (AGR).
    CfgCM,
    /// CRA_REG_M (DLHC).
    CraM,
    /// CRB_REG_M (DLHC).
    CrbM,
    /// MR_REG_M (DLHC).
    MrM,
}

/// Transient self-test bits, kept apart from the user's configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) struct SelfTestBits {
    /// CTRL_REG4_A ST\[1:0\] field, already shifted.
    pub(crate) accel: u8,
    /// CFG_REG_C_M Self_test.
    pub(crate) mag: bool,
}

/// Registers written by a full configuration from `old` to `new`, in the order written.
///
/// CTRL_REG4_A goes before CTRL_REG1_A unless [`ctrl1_first`] says otherwise.
pub(crate) fn all_regs(chip: Chip, old: &Config, new: &Config) -> &'static [Reg] {
    match (chip, ctrl1_first(old, new)) {
        (Chip::Agr, false) => &[
            Reg::Ctrl4A,
            Reg::TempCfgA,
            Reg::Ctrl1A,
            Reg::CfgCM,
            Reg::CfgBM,
            Reg::CfgAM,
        ],
        (Chip::Agr, true) => &[
            Reg::Ctrl1A,
            Reg::Ctrl4A,
            Reg::TempCfgA,
            Reg::CfgCM,
            Reg::CfgBM,
            Reg::CfgAM,
        ],
        (Chip::Dlhc, false) => &[Reg::Ctrl4A, Reg::Ctrl1A, Reg::CraM, Reg::CrbM, Reg::MrM],
        (Chip::Dlhc, true) => &[Reg::Ctrl1A, Reg::Ctrl4A, Reg::CraM, Reg::CrbM, Reg::MrM],
    }
}

/// CTRL_REG4_A and CTRL_REG1_A in the order to write them when going from `old` to `new`.
pub(crate) fn accel_mode_regs(old: &Config, new: &Config) -> [Reg; 2] {
    if ctrl1_first(old, new) {
        [Reg::Ctrl1A, Reg::Ctrl4A]
    } else {
        [Reg::Ctrl4A, Reg::Ctrl1A]
    }
}

/// Whether CTRL_REG1_A must be written before CTRL_REG4_A: when the chip's CTRL_REG1_A has
/// LPen set and the new CTRL_REG4_A sets HR. Writing CTRL_REG4_A first would pass through
/// LPen = 1 with HR = 1, which the datasheet does not allow ([`AccelMode`]); clearing LPen
/// first passes through normal mode. In the usual order (CTRL_REG4_A first) the chip passes
/// through `(old LPen, new HR)`, valid in every other case.
pub(crate) fn ctrl1_first(old: &Config, new: &Config) -> bool {
    old.lpen() && new.hr()
}

impl Config {
    /// The chip's power-on register state as a configuration (datasheet reset values:
    /// CTRL_REG1_A 0x07, CTRL_REG4_A 0x00, TEMP_CFG_REG_A 0x00; AGR CFG_REG_A/B/C_M 0x03,
    /// 0x00, 0x00; DLHC CRA/CRB/MR_REG_M 0x10, 0x20, 0x03).
    pub const fn reset_for(chip: Chip) -> Self {
        Self {
            accel_mode: AccelMode::Normal,
            accel_odr: AccelOdr::PowerDown,
            accel_scale: AccelScale::G2,
            block_data_update: false,
            temperature: false,
            mag_odr: match chip {
                Chip::Agr => MagOdr::Hz10,
                Chip::Dlhc => MagOdr::Hz15,
            },
            mag_mode: MagMode::Idle,
            mag_gain: MagGain::Gauss1_3,
            mag_temperature_compensation: false,
            mag_offset_cancellation: false,
        }
    }

    /// CTRL_REG1_A LPen under this configuration: set in low-power mode while the
    /// accelerometer runs. Power-down (ODR = 0000) clears it, so a powered-down accelerometer
    /// reads back the reset value 0x07 whatever mode it will resume in.
    pub(crate) const fn lpen(&self) -> bool {
        matches!(self.accel_mode, AccelMode::LowPower)
            && !matches!(self.accel_odr, AccelOdr::PowerDown)
    }

    /// CTRL_REG4_A HR under this configuration: set in high-resolution mode.
    pub(crate) const fn hr(&self) -> bool {
        matches!(self.accel_mode, AccelMode::HighResolution)
    }

    /// Checks the configuration against the chip's datasheet rules.
    pub(crate) fn check(&self, chip: Chip) -> Result<(), CheckError> {
        if !self.accel_odr.valid_in(self.accel_mode) {
            return Err(CheckError::Invalid(
                "accelerometer data rate not available in this power mode",
            ));
        }
        if !self.mag_odr.supported_by(chip) {
            return Err(CheckError::Unsupported("this magnetometer data rate"));
        }
        match chip {
            Chip::Agr => {
                // AGR §8, TEMP_CFG_REG_A: the temperature sensor needs BDU = 1.
                if self.temperature && !self.block_data_update {
                    return Err(CheckError::Invalid(
                        "the LSM303AGR temperature sensor needs block data update",
                    ));
                }
            }
            Chip::Dlhc => {
                if self.mag_temperature_compensation {
                    return Err(CheckError::Unsupported(
                        "magnetometer temperature compensation",
                    ));
                }
                if self.mag_offset_cancellation {
                    return Err(CheckError::Unsupported("magnetometer offset cancellation"));
                }
            }
        }
        Ok(())
    }

    /// `(i2c address, register, value)` of `reg` under this configuration.
    pub(crate) fn reg_value(&self, chip: Chip, st: SelfTestBits, reg: Reg) -> (u8, u8, u8) {
        match reg {
            Reg::Ctrl1A => {
                let lp = if self.lpen() { accel::LPEN } else { 0 };
                (
                    ACCEL_ADDR,
                    accel::CTRL_REG1_A,
                    (self.accel_odr.code() << accel::ODR_SHIFT) | lp | accel::XYZ_EN,
                )
            }
            Reg::Ctrl4A => {
                let bdu = if self.block_data_update {
                    accel::BDU
                } else {
                    0
                };
                let hr = if self.hr() { accel::HR } else { 0 };
                let st = if matches!(chip, Chip::Agr) {
                    st.accel
                } else {
                    0
                };
                (
                    ACCEL_ADDR,
                    accel::CTRL_REG4_A,
                    bdu | (self.accel_scale.code() << accel::FS_SHIFT) | hr | st,
                )
            }
            Reg::TempCfgA => (
                ACCEL_ADDR,
                accel::TEMP_CFG_REG_A,
                if self.temperature { accel::TEMP_EN } else { 0 },
            ),
            Reg::CfgAM => {
                let comp = if self.mag_temperature_compensation {
                    agr_mag::COMP_TEMP_EN
                } else {
                    0
                };
                let odr = self.mag_odr.code(chip).unwrap_or(0);
                (
                    MAG_ADDR,
                    agr_mag::CFG_REG_A_M,
                    comp | (odr << agr_mag::ODR_SHIFT) | self.mag_mode.code(),
                )
            }
            Reg::CfgBM => {
                let value = if self.mag_offset_cancellation {
                    // AGR §8, CFG_REG_B_M: single mode needs OFF_CANC_ONE_SHOT as well.
                    let one_shot = if matches!(self.mag_mode, MagMode::Single) {
                        agr_mag::OFF_CANC_ONE_SHOT
                    } else {
                        0
                    };
                    agr_mag::OFF_CANC | one_shot
                } else {
                    0
                };
                (MAG_ADDR, agr_mag::CFG_REG_B_M, value)
            }
            Reg::CfgCM => {
                let st = if st.mag { agr_mag::SELF_TEST } else { 0 };
                (MAG_ADDR, agr_mag::CFG_REG_C_M, agr_mag::BDU | st)
            }
            Reg::CraM => {
                let temp = if self.temperature {
                    dlhc_mag::TEMP_EN
                } else {
                    0
                };
                let odr = self.mag_odr.code(chip).unwrap_or(0);
                (
                    MAG_ADDR,
                    dlhc_mag::CRA_REG_M,
                    temp | (odr << dlhc_mag::DO_SHIFT),
                )
            }
            Reg::CrbM => (
                MAG_ADDR,
                dlhc_mag::CRB_REG_M,
                self.mag_gain.code() << dlhc_mag::GN_SHIFT,
            ),
            Reg::MrM => (MAG_ADDR, dlhc_mag::MR_REG_M, self.mag_mode.code()),
        }
    }
}

/// Why a configuration was refused (mapped to [`Error`](crate::Error) by the driver).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum CheckError {
    Invalid(&'static str),
    Unsupported(&'static str),
}

/// Time to wait after going from `old` to `new`, in microseconds: the longer of the
/// accelerometer's and the magnetometer's settling times (they run independently).
pub(crate) fn settle_us(chip: Chip, old: &Config, new: &Config) -> u32 {
    let accel = accel_settle_us(
        (old.accel_mode, old.accel_odr),
        (new.accel_mode, new.accel_odr),
    );
    let mag = match chip {
        Chip::Agr => {
            let running = !matches!(new.mag_mode, MagMode::Idle);
            let was_idle = matches!(old.mag_mode, MagMode::Idle);
            if !running {
                0
            } else if was_idle {
                agr_mag_turn_on_us(new.mag_odr, new.mag_offset_cancellation)
            } else if old.mag_odr != new.mag_odr && new.mag_offset_cancellation {
                new.mag_odr.period_us()
            } else {
                0
            }
        }
        // The DLHC datasheet gives no magnetometer turn-on time; poll data-ready instead.
        Chip::Dlhc => 0,
    };
    accel.max(mag)
}
