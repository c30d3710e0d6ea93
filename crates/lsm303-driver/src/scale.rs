//! Sensitivities, exactly as the datasheets give them.

use crate::config::{AccelMode, AccelScale, MagGain};
use crate::Chip;

/// Accelerometer sensitivity, held exactly as micro-g per LSB of right-justified counts.
///
/// LSM303AGR values are the datasheet's (AGR §2.1 "Sensor characteristics", LA_So; the same
/// figures appear in ST's `lsm303agr_reg.c` conversion functions):
///
/// | FS    | high resolution | normal      | low-power    |
/// |-------|-----------------|-------------|--------------|
/// | ±2 g  | 0.98 mg         | 3.9 mg      | 15.63 mg     |
/// | ±4 g  | 1.95 mg         | 7.82 mg     | 31.26 mg     |
/// | ±8 g  | 3.9 mg          | 15.63 mg    | 62.52 mg     |
/// | ±16 g | 11.72 mg        | 46.9 mg     | 187.58 mg    |
///
/// The LSM303DLHC datasheet (Table 3, LA_So) gives 1, 2, 4 and 12 mg/LSB for 12-bit data; its
/// normal (10-bit) and low-power (8-bit) values here are those times 4 and 16, derived from
/// the data format, not printed in that datasheet.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct AccelSensitivity {
    micro_g_per_lsb: u32,
}

impl AccelSensitivity {
    /// Sensitivity of `chip` in `mode` at `scale`.
    pub const fn of(chip: Chip, mode: AccelMode, scale: AccelScale) -> Self {
        let micro_g_per_lsb = match chip {
            Chip::Agr => match (mode, scale) {
                (AccelMode::HighResolution, AccelScale::G2) => 980,
                (AccelMode::HighResolution, AccelScale::G4) => 1_950,
                (AccelMode::HighResolution, AccelScale::G8) => 3_900,
                (AccelMode::HighResolution, AccelScale::G16) => 11_720,
                (AccelMode::Normal, AccelScale::G2) => 3_900,
                (AccelMode::Normal, AccelScale::G4) => 7_820,
                (AccelMode::Normal, AccelScale::G8) => 15_630,
                (AccelMode::Normal, AccelScale::G16) => 46_900,
                (AccelMode::LowPower, AccelScale::G2) => 15_630,
                (AccelMode::LowPower, AccelScale::G4) => 31_260,
                (AccelMode::LowPower, AccelScale::G8) => 62_520,
                (AccelMode::LowPower, AccelScale::G16) => 187_580,
            },
            Chip::Dlhc => {
                let twelve_bit = match scale {
                    AccelScale::G2 => 1_000,
                    AccelScale::G4 => 2_000,
                    AccelScale::G8 => 4_000,
                    AccelScale::G16 => 12_000,
                };
                twelve_bit << (AccelMode::HighResolution.bits() - mode.bits())
            }
        };
        Self { micro_g_per_lsb }
    }

    /// Exact sensitivity in µg per LSB.
    pub const fn micro_g_per_lsb(self) -> u32 {
        self.micro_g_per_lsb
    }

    /// Sensitivity in mg per LSB.
    pub fn mg_per_lsb(self) -> f32 {
        self.micro_g_per_lsb as f32 / 1000.0
    }

    /// Converts counts to µg, exactly (saturating at the `i32` range).
    pub fn to_micro_g(self, raw: [i16; 3]) -> [i32; 3] {
        raw.map(|r| saturate_i32(i64::from(r) * i64::from(self.micro_g_per_lsb)))
    }

    /// Converts counts to mg.
    pub fn to_mg(self, raw: [i16; 3]) -> [f32; 3] {
        raw.map(|r| (i64::from(r) * i64::from(self.micro_g_per_lsb)) as f32 / 1000.0)
    }
}

/// Magnetometer sensitivity per axis, held exactly as `nanotesla` nT per `lsb[axis]` LSB.
///
/// LSM303AGR: 1.5 mgauss/LSB = 150 nT/LSB on every axis (AGR §2.1, M_So; ST's
/// `lsm303agr_from_lsb_to_mgauss`). LSM303DLHC: the gain of [`MagGain`] in LSB/gauss
/// (DLHC Table 75), so X and Y differ from Z; 1 gauss = 100 000 nT.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct MagSensitivity {
    nanotesla: u32,
    lsb: [u32; 3],
}

impl MagSensitivity {
    /// The LSM303AGR's fixed sensitivity.
    pub const AGR: Self = Self {
        nanotesla: 150,
        lsb: [1, 1, 1],
    };

    /// The LSM303DLHC's sensitivity at `gain`.
    pub const fn dlhc(gain: MagGain) -> Self {
        let (xy, z) = gain.lsb_per_gauss();
        Self {
            nanotesla: 100_000,
            lsb: [xy as u32, xy as u32, z as u32],
        }
    }

    /// Sensitivity of `chip` (the gain is used only for the DLHC).
    pub const fn of(chip: Chip, gain: MagGain) -> Self {
        match chip {
            Chip::Agr => Self::AGR,
            Chip::Dlhc => Self::dlhc(gain),
        }
    }

    /// The exact ratio for each axis: `(nanotesla, lsb)` means `nanotesla` nT per `lsb` LSB.
    pub const fn ratio(self) -> [(u32, u32); 3] {
        let [x, y, z] = self.lsb;
        [
            (self.nanotesla, x),
            (self.nanotesla, y),
            (self.nanotesla, z),
        ]
    }

    /// Sensitivity in nT per LSB for X, Y, Z.
    pub fn nt_per_lsb(self) -> [f32; 3] {
        self.lsb.map(|d| self.nanotesla as f32 / d as f32)
    }

    /// Converts counts (X, Y, Z) to nT.
    pub fn to_nt(self, raw: [i16; 3]) -> [f32; 3] {
        let [x, y, z] = raw;
        let [dx, dy, dz] = self.lsb;
        let n = i64::from(self.nanotesla);
        [
            (i64::from(x) * n) as f32 / dx as f32,
            (i64::from(y) * n) as f32 / dy as f32,
            (i64::from(z) * n) as f32 / dz as f32,
        ]
    }

    /// Converts counts (X, Y, Z) to µT.
    pub fn to_ut(self, raw: [i16; 3]) -> [f32; 3] {
        self.to_nt(raw).map(|v| v / 1000.0)
    }
}

fn saturate_i32(v: i64) -> i32 {
    i32::try_from(v).unwrap_or(if v < 0 { i32::MIN } else { i32::MAX })
}
