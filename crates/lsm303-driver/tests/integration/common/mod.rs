//! Test-side register table, written by hand from the ST datasheets, independently of the
//! crate's own constants (LSM303AGR DocID027765 §7-§8; LSM303DLHC DocID018771 Table 17, §7).
#![allow(dead_code)]

use embedded_hal_mock::eh1::i2c::{Mock, Transaction};
use lsm303_driver::Lsm303;

/// 7-bit addresses: accelerometer 0011001b, magnetometer 0011110b.
pub const ACC: u8 = 0b001_1001;
pub const MAG: u8 = 0b001_1110;

/// Sub-address bit 7: multi-byte auto-increment (accelerometer).
pub const MULTI: u8 = 0b1000_0000;

pub mod acc {
    pub const STATUS_REG_AUX_A: u8 = 0x07;
    pub const OUT_TEMP_L_A: u8 = 0x0C;
    pub const OUT_TEMP_H_A: u8 = 0x0D;
    pub const WHO_AM_I_A: u8 = 0x0F;
    pub const TEMP_CFG_REG_A: u8 = 0x1F;
    pub const CTRL_REG1_A: u8 = 0x20;
    pub const CTRL_REG2_A: u8 = 0x21;
    pub const CTRL_REG3_A: u8 = 0x22;
    pub const CTRL_REG4_A: u8 = 0x23;
    pub const CTRL_REG5_A: u8 = 0x24;
    pub const STATUS_REG_A: u8 = 0x27;
    pub const OUT_X_L_A: u8 = 0x28;
    pub const OUT_X_H_A: u8 = 0x29;
    pub const OUT_Z_H_A: u8 = 0x2D;

    pub const WHO_AM_I_A_VALUE: u8 = 0b0011_0011;

    // CTRL_REG1_A: ODR3 ODR2 ODR1 ODR0 LPen Zen Yen Xen
    pub const ODR_POWER_DOWN: u8 = 0b0000_0000;
    pub const ODR_1HZ: u8 = 0b0001_0000;
    pub const ODR_10HZ: u8 = 0b0010_0000;
    pub const ODR_25HZ: u8 = 0b0011_0000;
    pub const ODR_50HZ: u8 = 0b0100_0000;
    pub const ODR_100HZ: u8 = 0b0101_0000;
    pub const ODR_200HZ: u8 = 0b0110_0000;
    pub const ODR_400HZ: u8 = 0b0111_0000;
    pub const ODR_1620HZ_LP: u8 = 0b1000_0000;
    pub const ODR_1344HZ_5376HZ_LP: u8 = 0b1001_0000;
    pub const LPEN: u8 = 0b0000_1000;
    pub const ZEN: u8 = 0b0000_0100;
    pub const YEN: u8 = 0b0000_0010;
    pub const XEN: u8 = 0b0000_0001;

    // CTRL_REG4_A: BDU BLE FS1 FS0 HR ST1 ST0 SPI_ENABLE
    pub const BDU: u8 = 0b1000_0000;
    pub const FS_2G: u8 = 0b0000_0000;
    pub const FS_4G: u8 = 0b0001_0000;
    pub const FS_8G: u8 = 0b0010_0000;
    pub const FS_16G: u8 = 0b0011_0000;
    pub const HR: u8 = 0b0000_1000;
    pub const ST_0: u8 = 0b0000_0010;

    // TEMP_CFG_REG_A: TEMP_EN1 TEMP_EN0 0 0 0 0 0 0
    pub const TEMP_EN: u8 = 0b1100_0000;

    // STATUS_REG_A: ZYXOR ZOR YOR XOR ZYXDA ZDA YDA XDA
    pub const ZYXOR: u8 = 0b1000_0000;
    pub const ZYXDA: u8 = 0b0000_1000;
}

pub mod agr_mag {
    pub const OFFSET_X_REG_L_M: u8 = 0x45;
    pub const OFFSET_Z_REG_H_M: u8 = 0x4A;
    pub const WHO_AM_I_M: u8 = 0x4F;
    pub const CFG_REG_A_M: u8 = 0x60;
    pub const CFG_REG_B_M: u8 = 0x61;
    pub const CFG_REG_C_M: u8 = 0x62;
    pub const STATUS_REG_M: u8 = 0x67;
    pub const OUTX_L_REG_M: u8 = 0x68;

    pub const WHO_AM_I_M_VALUE: u8 = 0b0100_0000;

    // CFG_REG_A_M: COMP_TEMP_EN REBOOT SOFT_RST LP ODR1 ODR0 MD1 MD0
    pub const COMP_TEMP_EN: u8 = 0b1000_0000;
    pub const ODR_10HZ: u8 = 0b0000_0000;
    pub const ODR_20HZ: u8 = 0b0000_0100;
    pub const ODR_50HZ: u8 = 0b0000_1000;
    pub const ODR_100HZ: u8 = 0b0000_1100;
    pub const MD_CONTINUOUS: u8 = 0b00;
    pub const MD_SINGLE: u8 = 0b01;
    pub const MD_IDLE: u8 = 0b11;

    // CFG_REG_B_M: 0 0 0 OFF_CANC_ONE_SHOT INT_on_DataOFF Set_FREQ OFF_CANC LPF
    pub const OFF_CANC_ONE_SHOT: u8 = 0b0001_0000;
    pub const OFF_CANC: u8 = 0b0000_0010;

    // CFG_REG_C_M: 0 INT_MAG_PIN I2C_DIS BDU BLE 0 Self_test INT_MAG
    pub const BDU: u8 = 0b0001_0000;
    pub const SELF_TEST: u8 = 0b0000_0010;
}

pub mod dlhc_mag {
    pub const CRA_REG_M: u8 = 0x00;
    pub const CRB_REG_M: u8 = 0x01;
    pub const MR_REG_M: u8 = 0x02;
    pub const OUT_X_H_M: u8 = 0x03;
    pub const SR_REG_M: u8 = 0x09;
    pub const IRA_REG_M: u8 = 0x0A;
    pub const IRB_REG_M: u8 = 0x0B;
    pub const IRC_REG_M: u8 = 0x0C;
    pub const TEMP_OUT_H_M: u8 = 0x31;
    pub const TEMP_OUT_L_M: u8 = 0x32;

    /// 'H', '4', '3'.
    pub const IRA_VALUE: u8 = 0b0100_1000;
    pub const IRB_VALUE: u8 = 0b0011_0100;
    pub const IRC_VALUE: u8 = 0b0011_0011;

    // CRA_REG_M: TEMP_EN 0 0 DO2 DO1 DO0 0 0
    pub const TEMP_EN: u8 = 0b1000_0000;
    pub const DO_0_75HZ: u8 = 0b000 << 2;
    pub const DO_1_5HZ: u8 = 0b001 << 2;
    pub const DO_3HZ: u8 = 0b010 << 2;
    pub const DO_7_5HZ: u8 = 0b011 << 2;
    pub const DO_15HZ: u8 = 0b100 << 2;
    pub const DO_30HZ: u8 = 0b101 << 2;
    pub const DO_75HZ: u8 = 0b110 << 2;
    pub const DO_220HZ: u8 = 0b111 << 2;

    // CRB_REG_M: GN2 GN1 GN0 0 0 0 0 0
    pub const GN_1_3: u8 = 0b0010_0000;
    pub const GN_1_9: u8 = 0b0100_0000;
    pub const GN_2_5: u8 = 0b0110_0000;
    pub const GN_4_0: u8 = 0b1000_0000;
    pub const GN_4_7: u8 = 0b1010_0000;
    pub const GN_5_6: u8 = 0b1100_0000;
    pub const GN_8_1: u8 = 0b1110_0000;

    // MR_REG_M: 0 0 0 0 0 0 MD1 MD0
    pub const MD_CONTINUOUS: u8 = 0b00;
    pub const MD_SINGLE: u8 = 0b01;
    pub const MD_SLEEP: u8 = 0b11;

    // SR_REG_M: ... LOCK DRDY
    pub const DRDY: u8 = 0b0000_0001;
}

/// Accelerometer sensitivities in µg/LSB: AGR datasheet §2.1 table; DLHC Table 3 (12-bit)
/// scaled by 4 (10-bit) and 16 (8-bit). Index [mode][fs]: mode 0 = HR, 1 = normal, 2 = LP.
pub const AGR_ACCEL_UG: [[u32; 4]; 3] = [
    [980, 1950, 3900, 11720],
    [3900, 7820, 15630, 46900],
    [15630, 31260, 62520, 187580],
];
pub const DLHC_ACCEL_UG: [[u32; 4]; 3] = [
    [1000, 2000, 4000, 12000],
    [4000, 8000, 16000, 48000],
    [16000, 32000, 64000, 192000],
];
/// DLHC gains (Table 75), LSB/gauss: (GN bits, XY, Z).
pub const DLHC_GAINS: [(u8, u16, u16); 7] = [
    (dlhc_mag::GN_1_3, 1100, 980),
    (dlhc_mag::GN_1_9, 855, 760),
    (dlhc_mag::GN_2_5, 670, 600),
    (dlhc_mag::GN_4_0, 450, 400),
    (dlhc_mag::GN_4_7, 400, 355),
    (dlhc_mag::GN_5_6, 330, 295),
    (dlhc_mag::GN_8_1, 230, 205),
];
/// AGR magnetometer: 1.5 mgauss/LSB = 150 nT/LSB.
pub const AGR_MAG_NT_PER_LSB: f32 = 150.0;

pub const ALL_AXES: u8 = acc::ZEN | acc::YEN | acc::XEN;

/// The register writes of `init` with the default configuration, after the ID reads.
pub fn agr_default_writes() -> Vec<Transaction> {
    vec![
        Transaction::write(ACC, vec![acc::CTRL_REG4_A, acc::BDU | acc::FS_2G | acc::HR]),
        Transaction::write(ACC, vec![acc::TEMP_CFG_REG_A, acc::TEMP_EN]),
        Transaction::write(ACC, vec![acc::CTRL_REG1_A, acc::ODR_100HZ | ALL_AXES]),
        Transaction::write(MAG, vec![agr_mag::CFG_REG_C_M, agr_mag::BDU]),
        Transaction::write(MAG, vec![agr_mag::CFG_REG_B_M, agr_mag::OFF_CANC]),
        Transaction::write(
            MAG,
            vec![
                agr_mag::CFG_REG_A_M,
                agr_mag::COMP_TEMP_EN | agr_mag::ODR_10HZ | agr_mag::MD_CONTINUOUS,
            ],
        ),
    ]
}

pub fn dlhc_default_writes() -> Vec<Transaction> {
    vec![
        Transaction::write(ACC, vec![acc::CTRL_REG4_A, acc::BDU | acc::FS_2G | acc::HR]),
        Transaction::write(ACC, vec![acc::CTRL_REG1_A, acc::ODR_100HZ | ALL_AXES]),
        Transaction::write(
            MAG,
            vec![dlhc_mag::CRA_REG_M, dlhc_mag::TEMP_EN | dlhc_mag::DO_15HZ],
        ),
        Transaction::write(MAG, vec![dlhc_mag::CRB_REG_M, dlhc_mag::GN_1_3]),
        Transaction::write(MAG, vec![dlhc_mag::MR_REG_M, dlhc_mag::MD_CONTINUOUS]),
    ]
}

/// An AGR driver over a mock expecting `t`.
pub fn agr(t: &[Transaction]) -> Lsm303<Mock> {
    Lsm303::new_agr(Mock::new(t))
}

/// A DLHC driver over a mock expecting `t`.
pub fn dlhc(t: &[Transaction]) -> Lsm303<Mock> {
    Lsm303::new_dlhc(Mock::new(t))
}

/// An AGR driver already configured by `init` (the init traffic is part of `t`'s prefix).
pub fn agr_initialised(rest: &[Transaction]) -> Lsm303<Mock> {
    let mut t = vec![
        Transaction::write_read(ACC, vec![acc::WHO_AM_I_A], vec![acc::WHO_AM_I_A_VALUE]),
        Transaction::write_read(
            MAG,
            vec![agr_mag::WHO_AM_I_M],
            vec![agr_mag::WHO_AM_I_M_VALUE],
        ),
    ];
    t.extend(agr_default_writes());
    t.extend_from_slice(rest);
    let mut s = agr(&t);
    s.init(&mut embedded_hal_mock::eh1::delay::NoopDelay::new())
        .unwrap();
    s
}

/// A DLHC driver already configured by `init`.
pub fn dlhc_initialised(rest: &[Transaction]) -> Lsm303<Mock> {
    let mut t = vec![
        Transaction::write_read(
            MAG,
            vec![dlhc_mag::IRA_REG_M],
            vec![
                dlhc_mag::IRA_VALUE,
                dlhc_mag::IRB_VALUE,
                dlhc_mag::IRC_VALUE,
            ],
        ),
        Transaction::write_read(ACC, vec![acc::CTRL_REG1_A], vec![0x07]),
    ];
    t.extend(dlhc_default_writes());
    t.extend_from_slice(rest);
    let mut s = dlhc(&t);
    s.init(&mut embedded_hal_mock::eh1::delay::NoopDelay::new())
        .unwrap();
    s
}

/// Checks that every expected transaction happened.
pub fn done(sensor: Lsm303<Mock>) {
    sensor.destroy().done();
}
