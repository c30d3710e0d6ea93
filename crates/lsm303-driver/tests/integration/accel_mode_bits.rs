//! LPen (CTRL_REG1_A bit 3) and HR (CTRL_REG4_A bit 3) through every accelerometer mode
//! change: never both set on the chip, power-down with LPen clear (0x07), and the exact
//! bytes of the transitions that used to go wrong. Register values from the test-side table
//! (`common`), written from the datasheets.

use std::convert::Infallible;

use crate::common::*;
use embedded_hal::i2c::{ErrorType, I2c, Operation};
use embedded_hal_mock::eh1::delay::NoopDelay;
use embedded_hal_mock::eh1::i2c::Transaction as T;
use lsm303_driver::{AccelMode, AccelOdr, Chip, Config, Lsm303};

/// The accelerometer's CTRL_REG1_A and CTRL_REG4_A as the chip holds them, checked after
/// every write: LPen = 1 with HR = 1 is not an operating mode (AGR and DLHC datasheets,
/// operating mode selection).
#[derive(Debug)]
struct ModeBits {
    ctrl1: u8,
    ctrl4: u8,
    writes: usize,
}

impl ModeBits {
    /// Reset values: CTRL_REG1_A 0x07, CTRL_REG4_A 0x00.
    fn new() -> Self {
        Self {
            ctrl1: 0x07,
            ctrl4: 0x00,
            writes: 0,
        }
    }
}

impl ErrorType for ModeBits {
    type Error = Infallible;
}

impl I2c for ModeBits {
    fn transaction(&mut self, address: u8, ops: &mut [Operation<'_>]) -> Result<(), Infallible> {
        for op in ops {
            if let (ACC, Operation::Write([reg, value])) = (address, op) {
                match *reg {
                    acc::CTRL_REG1_A => self.ctrl1 = *value,
                    acc::CTRL_REG4_A => self.ctrl4 = *value,
                    _ => {}
                }
                self.writes += 1;
                assert!(
                    self.ctrl1 & acc::LPEN == 0 || self.ctrl4 & acc::HR == 0,
                    "LPen and HR both set: CTRL_REG1_A {:#04x}, CTRL_REG4_A {:#04x}",
                    self.ctrl1,
                    self.ctrl4
                );
            }
        }
        Ok(())
    }
}

const MODES: [AccelMode; 3] = [
    AccelMode::LowPower,
    AccelMode::Normal,
    AccelMode::HighResolution,
];

/// Every rate with its ODR code from the test-side table.
const ODRS: [(AccelOdr, u8); 11] = [
    (AccelOdr::PowerDown, acc::ODR_POWER_DOWN),
    (AccelOdr::Hz1, acc::ODR_1HZ),
    (AccelOdr::Hz10, acc::ODR_10HZ),
    (AccelOdr::Hz25, acc::ODR_25HZ),
    (AccelOdr::Hz50, acc::ODR_50HZ),
    (AccelOdr::Hz100, acc::ODR_100HZ),
    (AccelOdr::Hz200, acc::ODR_200HZ),
    (AccelOdr::Hz400, acc::ODR_400HZ),
    (AccelOdr::Hz1344, acc::ODR_1344HZ_5376HZ_LP),
    (AccelOdr::Hz1620LowPower, acc::ODR_1620HZ_LP),
    (AccelOdr::Hz5376LowPower, acc::ODR_1344HZ_5376HZ_LP),
];

/// The valid (mode, rate) pairs with the CTRL_REG1_A and the HR bit the chip must hold.
fn settings() -> Vec<(AccelMode, AccelOdr, u8, u8)> {
    let mut out = Vec::new();
    for mode in MODES {
        for (odr, code) in ODRS {
            if !odr.valid_in(mode) {
                continue;
            }
            let running = odr != AccelOdr::PowerDown;
            let lpen = if mode == AccelMode::LowPower && running {
                acc::LPEN
            } else {
                0
            };
            let hr = if mode == AccelMode::HighResolution {
                acc::HR
            } else {
                0
            };
            out.push((mode, odr, code | lpen | ALL_AXES, hr));
        }
    }
    out
}

#[test]
fn lpen_and_hr_are_never_set_together_in_any_mode_change() {
    let settings = settings();
    // 1.344 kHz is not a low-power rate; 1.62 and 5.376 kHz are low-power only.
    assert_eq!(
        settings.len(),
        3 * 11 - 1 - 2 - 2,
        "every valid mode and rate"
    );
    let mut transitions = 0;
    for chip in [Chip::Agr, Chip::Dlhc] {
        for &(from_mode, from_odr, ..) in &settings {
            for &(to_mode, to_odr, ctrl1, hr) in &settings {
                // set_accel_mode_and_odr
                let mut s = Lsm303::new(ModeBits::new(), chip);
                let mut delay = NoopDelay::new();
                s.set_accel_mode_and_odr(&mut delay, from_mode, from_odr)
                    .unwrap();
                s.set_accel_mode_and_odr(&mut delay, to_mode, to_odr)
                    .unwrap();
                let bus = s.destroy();
                let what = format!("{chip}: {from_mode:?} {from_odr:?} -> {to_mode:?} {to_odr:?}");
                assert_eq!(bus.ctrl1, ctrl1, "CTRL_REG1_A, {what}");
                assert_eq!(bus.ctrl4 & acc::HR, hr, "HR, {what}");
                assert_eq!(bus.writes, 4, "{what}");

                // configure, the whole register set
                let mut from = Config::default_for(chip);
                from.accel_mode = from_mode;
                from.accel_odr = from_odr;
                let mut to = from;
                to.accel_mode = to_mode;
                to.accel_odr = to_odr;
                let mut s = Lsm303::new(ModeBits::new(), chip);
                s.configure(&mut delay, from).unwrap();
                s.configure(&mut delay, to).unwrap();
                let bus = s.destroy();
                assert_eq!(bus.ctrl1, ctrl1, "CTRL_REG1_A, configure, {what}");
                assert_eq!(bus.ctrl4 & acc::HR, hr, "HR, configure, {what}");
                transitions += 2;
            }
        }
    }
    println!("{transitions} mode changes checked after every register write");
}

#[test]
fn leaving_low_power_for_high_resolution_clears_lpen_first() {
    // After init (HR, 100 Hz, BDU): to low-power 100 Hz clears HR first (0x80), then sets
    // LPen (0x5F); back to HR clears LPen first (0x57), then sets HR (0x88).
    for chip in [Chip::Agr, Chip::Dlhc] {
        let t = [
            T::write(ACC, vec![acc::CTRL_REG4_A, 0x80]),
            T::write(ACC, vec![acc::CTRL_REG1_A, 0x5F]),
            T::write(ACC, vec![acc::CTRL_REG1_A, 0x57]),
            T::write(ACC, vec![acc::CTRL_REG4_A, 0x88]),
        ];
        assert_eq!(0x5F, acc::ODR_100HZ | acc::LPEN | ALL_AXES);
        assert_eq!(0x57, acc::ODR_100HZ | ALL_AXES);
        assert_eq!(0x88, acc::BDU | acc::FS_2G | acc::HR);
        let mut s = match chip {
            Chip::Agr => agr_initialised(&t),
            Chip::Dlhc => dlhc_initialised(&t),
        };
        let mut delay = NoopDelay::new();
        s.set_accel_mode_and_odr(&mut delay, AccelMode::LowPower, AccelOdr::Hz100)
            .unwrap();
        s.set_accel_mode_and_odr(&mut delay, AccelMode::HighResolution, AccelOdr::Hz100)
            .unwrap();
        done(s);
    }
}

#[test]
fn configure_from_low_power_to_high_resolution_clears_lpen_first() {
    let low_power = Config {
        accel_mode: AccelMode::LowPower,
        ..Config::default_for(Chip::Agr)
    };
    let mag = [
        T::write(MAG, vec![agr_mag::CFG_REG_C_M, agr_mag::BDU]),
        T::write(MAG, vec![agr_mag::CFG_REG_B_M, agr_mag::OFF_CANC]),
        T::write(
            MAG,
            vec![
                agr_mag::CFG_REG_A_M,
                agr_mag::COMP_TEMP_EN | agr_mag::ODR_10HZ | agr_mag::MD_CONTINUOUS,
            ],
        ),
    ];
    let temp = T::write(ACC, vec![acc::TEMP_CFG_REG_A, acc::TEMP_EN]);
    let mut t = vec![
        // HR → LP: the usual order, CTRL_REG4_A (HR cleared) before CTRL_REG1_A.
        T::write(ACC, vec![acc::CTRL_REG4_A, 0x80]),
        temp.clone(),
        T::write(ACC, vec![acc::CTRL_REG1_A, 0x5F]),
    ];
    t.extend(mag.clone());
    // LP → HR: CTRL_REG1_A (LPen cleared) first.
    t.push(T::write(ACC, vec![acc::CTRL_REG1_A, 0x57]));
    t.push(T::write(ACC, vec![acc::CTRL_REG4_A, 0x88]));
    t.push(temp);
    t.extend(mag);
    let mut s = agr_initialised(&t);
    let mut delay = NoopDelay::new();
    s.configure(&mut delay, low_power).unwrap();
    s.configure(&mut delay, Config::default_for(Chip::Agr))
        .unwrap();
    done(s);
}

#[test]
fn power_down_from_low_power_clears_lpen() {
    // LP 100 Hz (0x5F) → power-down: CTRL_REG1_A 0x07, the reset value, not 0x0F; waking
    // up in low-power sets LPen again.
    let t = [
        T::write(ACC, vec![acc::CTRL_REG4_A, 0x80]),
        T::write(ACC, vec![acc::CTRL_REG1_A, 0x5F]),
        T::write(ACC, vec![acc::CTRL_REG4_A, 0x80]),
        T::write(ACC, vec![acc::CTRL_REG1_A, 0x07]),
        T::write(ACC, vec![acc::CTRL_REG4_A, 0x80]),
        T::write(ACC, vec![acc::CTRL_REG1_A, 0x5F]),
    ];
    assert_eq!(0x07, acc::ODR_POWER_DOWN | ALL_AXES);
    let mut s = agr_initialised(&t);
    let mut delay = NoopDelay::new();
    s.set_accel_mode_and_odr(&mut delay, AccelMode::LowPower, AccelOdr::Hz100)
        .unwrap();
    s.set_accel_mode_and_odr(&mut delay, AccelMode::LowPower, AccelOdr::PowerDown)
        .unwrap();
    assert_eq!(
        s.config().accel_mode,
        AccelMode::LowPower,
        "the mode to resume in"
    );
    s.set_accel_mode_and_odr(&mut delay, AccelMode::LowPower, AccelOdr::Hz100)
        .unwrap();
    done(s);
}
