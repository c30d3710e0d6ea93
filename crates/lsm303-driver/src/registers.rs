//! Register addresses and bit fields of both chips.
//!
//! Sources: ST LSM303AGR datasheet (DocID027765), §6.1.1 "I2C operation", §7 "Register mapping",
//! §8 "Register description"; ST LSM303DLHC datasheet (DocID018771), §5.1.1 "I2C operation",
//! Table 17 "Register address map", §7 "Register description". Cross-checked against ST's
//! `lsm303agr-pid` register header and public LSM303DLHC drivers (see the crate README).
// Some values are used only by the `sim` model.
#![cfg_attr(not(feature = "sim"), allow(dead_code))]

/// 7-bit I2C address of the accelerometer (both chips; SA0 is tied high inside the package).
pub(crate) const ACCEL_ADDR: u8 = 0x19;
/// 7-bit I2C address of the magnetometer (both chips).
pub(crate) const MAG_ADDR: u8 = 0x1E;

/// Sub-address bit 7: auto-increment for multi-byte accelerometer transfers
/// (AGR §6.1.1, DLHC §5.1.1: "SUB(7) must be equal to 1").
pub(crate) const AUTO_INCREMENT: u8 = 0x80;

/// Accelerometer registers shared by both chips (same addresses and layout).
pub(crate) mod accel {
    /// STATUS_REG_AUX_A (AGR only): temperature data available / overrun.
    pub(crate) const STATUS_REG_AUX_A: u8 = 0x07;
    /// OUT_TEMP_L_A (AGR only), followed by OUT_TEMP_H_A at 0x0D.
    pub(crate) const OUT_TEMP_L_A: u8 = 0x0C;
    /// WHO_AM_I_A (AGR; undocumented on the DLHC).
    pub(crate) const WHO_AM_I_A: u8 = 0x0F;
    /// TEMP_CFG_REG_A (AGR only).
    pub(crate) const TEMP_CFG_REG_A: u8 = 0x1F;
    /// CTRL_REG1_A: ODR\[3:0\], LPen, Zen, Yen, Xen. Reset value 0x07.
    pub(crate) const CTRL_REG1_A: u8 = 0x20;
    /// CTRL_REG4_A: BDU, BLE, FS\[1:0\], HR, ST\[1:0\] (AGR) / reserved (DLHC), SPI/SIM. Reset 0x00.
    pub(crate) const CTRL_REG4_A: u8 = 0x23;
    /// STATUS_REG_A: ZYXOR (bit 7) … ZYXDA (bit 3) ….
    pub(crate) const STATUS_REG_A: u8 = 0x27;
    /// OUT_X_L_A; X, Y, Z follow as little-endian pairs up to OUT_Z_H_A (0x2D).
    pub(crate) const OUT_X_L_A: u8 = 0x28;

    /// WHO_AM_I_A content of the LSM303AGR (AGR §8, WHO_AM_I_A).
    pub(crate) const WHO_AM_I_A_VALUE: u8 = 0x33;

    /// CTRL_REG1_A reset value: all axes enabled, power-down.
    pub(crate) const CTRL_REG1_A_RESET: u8 = 0x07;
    /// CTRL_REG1_A bit 3: low-power enable.
    pub(crate) const LPEN: u8 = 1 << 3;
    /// CTRL_REG1_A bits 2:0: Z, Y, X enable.
    pub(crate) const XYZ_EN: u8 = 0b0000_0111;
    /// CTRL_REG1_A ODR field shift (bits 7:4).
    pub(crate) const ODR_SHIFT: u8 = 4;

    /// CTRL_REG4_A bit 7: block data update.
    pub(crate) const BDU: u8 = 1 << 7;
    /// CTRL_REG4_A bit 3: high-resolution output mode.
    pub(crate) const HR: u8 = 1 << 3;
    /// CTRL_REG4_A full-scale field shift (bits 5:4).
    pub(crate) const FS_SHIFT: u8 = 4;
    /// CTRL_REG4_A self-test field (bits 2:1, AGR only): 01 = self-test 0, 10 = self-test 1.
    pub(crate) const ST0: u8 = 0b01 << 1;

    /// TEMP_CFG_REG_A bits 7:6 = 11: temperature sensor enabled (AGR §8, TEMP_CFG_REG_A).
    pub(crate) const TEMP_EN: u8 = 0b1100_0000;

    /// STATUS_REG_A / STATUS_REG_M bit 3: new X, Y and Z data available.
    pub(crate) const ZYXDA: u8 = 1 << 3;
    /// STATUS_REG_A / STATUS_REG_M bit 7: X, Y, Z data overrun.
    pub(crate) const ZYXOR: u8 = 1 << 7;
}

/// LSM303AGR magnetometer registers.
pub(crate) mod agr_mag {
    /// OFFSET_X_REG_L_M; hard-iron offsets X, Y, Z follow as little-endian pairs to 0x4A.
    pub(crate) const OFFSET_X_REG_L_M: u8 = 0x45;
    /// WHO_AM_I_M.
    pub(crate) const WHO_AM_I_M: u8 = 0x4F;
    /// CFG_REG_A_M: COMP_TEMP_EN, REBOOT, SOFT_RST, LP, ODR\[1:0\], MD\[1:0\]. Reset 0x03.
    pub(crate) const CFG_REG_A_M: u8 = 0x60;
    /// CFG_REG_B_M: OFF_CANC_ONE_SHOT, INT_on_DataOFF, Set_FREQ, OFF_CANC, LPF. Reset 0x00.
    pub(crate) const CFG_REG_B_M: u8 = 0x61;
    /// CFG_REG_C_M: INT_MAG_PIN, I2C_DIS, BDU, BLE, Self_test, INT_MAG. Reset 0x00.
    pub(crate) const CFG_REG_C_M: u8 = 0x62;
    /// STATUS_REG_M: same bit layout as STATUS_REG_A.
    pub(crate) const STATUS_REG_M: u8 = 0x67;
    /// OUTX_L_REG_M; X, Y, Z follow as little-endian pairs to OUTZ_H_REG_M (0x6D).
    pub(crate) const OUTX_L_REG_M: u8 = 0x68;

    /// WHO_AM_I_M content (AGR §8, WHO_AM_I_M).
    pub(crate) const WHO_AM_I_M_VALUE: u8 = 0x40;

    /// CFG_REG_A_M reset value: idle mode, 10 Hz.
    pub(crate) const CFG_REG_A_M_RESET: u8 = 0x03;
    /// CFG_REG_A_M bit 7: temperature compensation.
    pub(crate) const COMP_TEMP_EN: u8 = 1 << 7;
    /// CFG_REG_A_M ODR field shift (bits 3:2).
    pub(crate) const ODR_SHIFT: u8 = 2;

    /// CFG_REG_B_M bit 4: offset cancellation in single-measurement mode.
    pub(crate) const OFF_CANC_ONE_SHOT: u8 = 1 << 4;
    /// CFG_REG_B_M bit 1: offset cancellation (set/reset pulses).
    pub(crate) const OFF_CANC: u8 = 1 << 1;

    /// CFG_REG_C_M bit 4: block data update.
    pub(crate) const BDU: u8 = 1 << 4;
    /// CFG_REG_C_M bit 1: self-test.
    pub(crate) const SELF_TEST: u8 = 1 << 1;
}

/// LSM303DLHC magnetometer registers.
pub(crate) mod dlhc_mag {
    /// CRA_REG_M: TEMP_EN (bit 7), DO\[2:0\] (bits 4:2). Reset 0x10 (15 Hz).
    pub(crate) const CRA_REG_M: u8 = 0x00;
    /// CRB_REG_M: GN\[2:0\] (bits 7:5). Reset 0x20 (±1.3 gauss).
    pub(crate) const CRB_REG_M: u8 = 0x01;
    /// MR_REG_M: MD\[1:0\] (bits 1:0). Reset 0x03 (sleep).
    pub(crate) const MR_REG_M: u8 = 0x02;
    /// OUT_X_H_M; the data follow big-endian in the order X, Z, Y up to OUT_Y_L_M (0x08)
    /// (DLHC Table 17).
    pub(crate) const OUT_X_H_M: u8 = 0x03;
    /// SR_REG_M: LOCK (bit 1), DRDY (bit 0).
    pub(crate) const SR_REG_M: u8 = 0x09;
    /// IRA_REG_M; IRB_REG_M and IRC_REG_M follow at 0x0B and 0x0C.
    pub(crate) const IRA_REG_M: u8 = 0x0A;
    /// TEMP_OUT_H_M (TEMP11..TEMP4).
    pub(crate) const TEMP_OUT_H_M: u8 = 0x31;
    /// TEMP_OUT_L_M (TEMP3..TEMP0 in bits 7:4).
    pub(crate) const TEMP_OUT_L_M: u8 = 0x32;

    /// IRA, IRB, IRC contents: ASCII "H43" (DLHC §7.2, IRx_REG_M).
    pub(crate) const IDENTIFICATION: [u8; 3] = [0x48, 0x34, 0x33];

    /// CRA_REG_M reset value.
    pub(crate) const CRA_REG_M_RESET: u8 = 0x10;
    /// CRB_REG_M reset value.
    pub(crate) const CRB_REG_M_RESET: u8 = 0x20;
    /// MR_REG_M reset value.
    pub(crate) const MR_REG_M_RESET: u8 = 0x03;
    /// CRA_REG_M bit 7: temperature sensor enable.
    pub(crate) const TEMP_EN: u8 = 1 << 7;
    /// CRA_REG_M DO field shift (bits 4:2).
    pub(crate) const DO_SHIFT: u8 = 2;
    /// CRB_REG_M GN field shift (bits 7:5).
    pub(crate) const GN_SHIFT: u8 = 5;
    /// SR_REG_M bit 0: data ready.
    pub(crate) const DRDY: u8 = 1 << 0;
    /// Output value the DLHC reports on an axis whose input is out of range.
    pub(crate) const OVERFLOW: i16 = -4096;
}
