//! Status, raw and scaled reads, temperature, samples and sensitivities, transaction-exact.

use crate::common::*;
use embedded_hal_mock::eh1::delay::NoopDelay;
use embedded_hal_mock::eh1::i2c::Transaction as T;
use lsm303_driver::{
    AccelMode, AccelOdr, AccelScale, AccelSensitivity, Chip, DataStatus, Error, MagGain,
    MagSensitivity, Sample, Temperature,
};

fn accel_out(bytes: [u8; 6]) -> T {
    T::write_read(ACC, vec![acc::OUT_X_L_A | MULTI], bytes.to_vec())
}

#[test]
fn accel_status_flags() {
    for chip in [Chip::Agr, Chip::Dlhc] {
        let t = [
            T::write_read(ACC, vec![acc::STATUS_REG_A], vec![acc::ZYXDA | 0b0111]),
            T::write_read(ACC, vec![acc::STATUS_REG_A], vec![acc::ZYXOR | acc::ZYXDA]),
            T::write_read(ACC, vec![acc::STATUS_REG_A], vec![0b0000_0111]),
            T::write_read(ACC, vec![acc::STATUS_REG_A], vec![acc::ZYXDA]),
        ];
        let mut s = if chip == Chip::Agr { agr(&t) } else { dlhc(&t) };
        assert_eq!(
            s.accel_status().unwrap(),
            DataStatus {
                ready: true,
                overrun: false
            }
        );
        assert_eq!(
            s.accel_status().unwrap(),
            DataStatus {
                ready: true,
                overrun: true
            }
        );
        assert!(!s.accel_data_ready().unwrap(), "only per-axis flags set");
        assert!(s.accel_data_ready().unwrap());
        done(s);
    }
}

#[test]
fn mag_status_flags() {
    let mut s = agr(&[
        T::write_read(MAG, vec![agr_mag::STATUS_REG_M], vec![acc::ZYXDA]),
        T::write_read(MAG, vec![agr_mag::STATUS_REG_M], vec![acc::ZYXOR]),
        T::write_read(MAG, vec![agr_mag::STATUS_REG_M], vec![0x00]),
    ]);
    assert_eq!(
        s.mag_status().unwrap(),
        DataStatus {
            ready: true,
            overrun: false
        }
    );
    assert_eq!(
        s.mag_status().unwrap(),
        DataStatus {
            ready: false,
            overrun: true
        }
    );
    assert!(!s.mag_data_ready().unwrap());
    done(s);

    let mut s = dlhc(&[
        T::write_read(MAG, vec![dlhc_mag::SR_REG_M], vec![dlhc_mag::DRDY]),
        T::write_read(MAG, vec![dlhc_mag::SR_REG_M], vec![0b10]), // LOCK only
    ]);
    assert!(s.mag_data_ready().unwrap());
    assert_eq!(
        s.mag_status().unwrap(),
        DataStatus {
            ready: false,
            overrun: false
        }
    );
    done(s);
}

#[test]
fn accel_raw_is_right_justified_per_mode() {
    // +1000, -1000, +2047 counts at 12 bits; 10 and 8 bits likewise.
    let hr = |v: i16| ((v << 4) as u16).to_le_bytes();
    let [a, b] = hr(1000);
    let [c, d] = hr(-1000);
    let [e, f] = hr(2047);
    let mut s = agr_initialised(&[accel_out([a, b, c, d, e, f])]);
    assert_eq!(s.read_accel_raw().unwrap(), [1000, -1000, 2047]);
    done(s);

    let t = [
        T::write(ACC, vec![acc::CTRL_REG4_A, acc::BDU]),
        T::write(ACC, vec![acc::CTRL_REG1_A, acc::ODR_100HZ | ALL_AXES]),
        accel_out([0xC0, 0x7F, 0x00, 0x80, 0x40, 0x00]),
        T::write(ACC, vec![acc::CTRL_REG4_A, acc::BDU]),
        T::write(
            ACC,
            vec![acc::CTRL_REG1_A, acc::ODR_100HZ | acc::LPEN | ALL_AXES],
        ),
        accel_out([0x00, 0x7F, 0x00, 0x80, 0x00, 0xFF]),
    ];
    let mut s = agr_initialised(&t);
    let mut d = NoopDelay::new();
    s.set_accel_mode_and_odr(&mut d, AccelMode::Normal, AccelOdr::Hz100)
        .unwrap();
    assert_eq!(s.read_accel_raw().unwrap(), [511, -512, 1]);
    s.set_accel_mode_and_odr(&mut d, AccelMode::LowPower, AccelOdr::Hz100)
        .unwrap();
    assert_eq!(s.read_accel_raw().unwrap(), [127, -128, -1]);
    done(s);
}

#[test]
fn agr_mag_raw_is_little_endian_xyz() {
    let mut s = agr(&[T::write_read(
        MAG,
        vec![agr_mag::OUTX_L_REG_M],
        vec![0x01, 0x02, 0xFE, 0xFF, 0x00, 0x80],
    )]);
    assert_eq!(s.read_mag_raw().unwrap(), [0x0201, -2, i16::MIN]);
    done(s);
}

#[test]
fn dlhc_mag_raw_is_big_endian_x_z_y() {
    // Registers hold X = 0x0102, Z = -3, Y = 0x07FF.
    let mut s = dlhc(&[T::write_read(
        MAG,
        vec![dlhc_mag::OUT_X_H_M],
        vec![0x01, 0x02, 0xFF, 0xFD, 0x07, 0xFF],
    )]);
    assert_eq!(s.read_mag_raw().unwrap(), [0x0102, 0x07FF, -3]);
    done(s);
}

#[test]
fn dlhc_overflow_is_an_error_not_a_reading() {
    for overflowing in 0..3 {
        let mut bytes = vec![0x00, 0x10, 0x00, 0x20, 0x00, 0x30];
        bytes[2 * overflowing] = 0xF0; // -4096 = 0xF000
        bytes[2 * overflowing + 1] = 0x00;
        let mut s = dlhc(&[T::write_read(MAG, vec![dlhc_mag::OUT_X_H_M], bytes)]);
        assert_eq!(s.read_mag_raw(), Err(Error::MagOverflow));
        done(s);
    }
    // -4095 is a reading.
    let mut s = dlhc(&[T::write_read(
        MAG,
        vec![dlhc_mag::OUT_X_H_M],
        vec![0xF0, 0x01, 0, 0, 0, 0],
    )]);
    assert_eq!(s.read_mag_raw().unwrap(), [-4095, 0, 0]);
    done(s);
}

#[test]
fn scaled_values_use_the_datasheet_sensitivities() {
    // AGR HR ±2 g: 0.98 mg/LSB.
    let [a, b] = ((1000i16 << 4) as u16).to_le_bytes();
    let mut s = agr_initialised(&[
        accel_out([a, b, 0, 0, 0, 0]),
        T::write_read(
            MAG,
            vec![agr_mag::OUTX_L_REG_M],
            vec![100, 0, 0x9C, 0xFF, 0, 0],
        ),
    ]);
    assert_eq!(s.read_accel_mg().unwrap(), [980.0, 0.0, 0.0]);
    assert_eq!(
        s.read_mag_nt().unwrap(),
        [100.0 * AGR_MAG_NT_PER_LSB, -100.0 * AGR_MAG_NT_PER_LSB, 0.0]
    );
    done(s);

    // DLHC ±1.3 gauss: X, Y 1100 LSB/gauss, Z 980 LSB/gauss.
    let mut s = dlhc_initialised(&[T::write_read(
        MAG,
        vec![dlhc_mag::OUT_X_H_M],
        vec![0x04, 0x4C, 0x03, 0xD4, 0xFB, 0xB4], // X 1100, Z 980, Y -1100
    )]);
    assert_eq!(s.read_mag_nt().unwrap(), [100_000.0, -100_000.0, 100_000.0]);
    done(s);
}

#[test]
fn sensitivity_tables_match_the_datasheets() {
    let modes = [
        AccelMode::HighResolution,
        AccelMode::Normal,
        AccelMode::LowPower,
    ];
    let scales = [
        AccelScale::G2,
        AccelScale::G4,
        AccelScale::G8,
        AccelScale::G16,
    ];
    for (m, mode) in modes.iter().enumerate() {
        for (f, scale) in scales.iter().enumerate() {
            assert_eq!(
                AccelSensitivity::of(Chip::Agr, *mode, *scale).micro_g_per_lsb(),
                AGR_ACCEL_UG[m][f]
            );
            assert_eq!(
                AccelSensitivity::of(Chip::Dlhc, *mode, *scale).micro_g_per_lsb(),
                DLHC_ACCEL_UG[m][f]
            );
        }
    }
    assert_eq!(MagSensitivity::AGR.nt_per_lsb(), [150.0; 3]);
    assert_eq!(
        MagSensitivity::dlhc(MagGain::Gauss8_1).ratio(),
        [(100_000, 230), (100_000, 230), (100_000, 205)]
    );
    let s = AccelSensitivity::of(Chip::Agr, AccelMode::LowPower, AccelScale::G16);
    assert_eq!(
        s.to_micro_g([127, -128, 1]),
        [127 * 187_580, -128 * 187_580, 187_580]
    );
    assert_eq!(s.mg_per_lsb(), 187.58);
    assert_eq!(MagSensitivity::AGR.to_ut([10, -10, 0]), [1.5, -1.5, 0.0]);
}

#[test]
fn driver_reports_the_sensitivity_of_its_setting() {
    let mut s = agr_initialised(&[T::write(
        ACC,
        vec![acc::CTRL_REG4_A, acc::BDU | acc::FS_8G | acc::HR],
    )]);
    assert_eq!(s.accel_sensitivity_mg_per_lsb(), 0.98);
    s.set_accel_scale(AccelScale::G8).unwrap();
    assert_eq!(s.accel_sensitivity_mg_per_lsb(), 3.9);
    assert_eq!(s.mag_sensitivity(), MagSensitivity::AGR);
    done(s);
}

#[test]
fn agr_temperature() {
    // OUT_TEMP_L_A/H_A, auto-increment; left-justified, 256 LSB/°C around 25 °C.
    let mut s = agr_initialised(&[T::write_read(
        ACC,
        vec![acc::OUT_TEMP_L_A | MULTI],
        vec![0x80, 0xFD],
    )]);
    let t = s.read_temperature().unwrap();
    assert_eq!(t.raw(), -640);
    assert_eq!(t.relative_celsius(), -2.5);
    assert_eq!(t.degrees_celsius(), Some(22.5));
    assert_eq!(t.chip(), Chip::Agr);
    done(s);
}

#[test]
fn dlhc_temperature() {
    // TEMP_OUT_H_M then TEMP_OUT_L_M, 12 bits left-justified, 8 LSB/°C, no absolute reference.
    let mut s = dlhc_initialised(&[
        T::write_read(MAG, vec![dlhc_mag::TEMP_OUT_H_M], vec![0xFF]),
        T::write_read(MAG, vec![dlhc_mag::TEMP_OUT_L_M], vec![0xE0]),
    ]);
    let t = s.read_temperature().unwrap();
    assert_eq!(t.raw(), -2);
    assert_eq!(t.relative_celsius(), -0.25);
    assert_eq!(t.degrees_celsius(), None);
    done(s);
}

#[test]
fn temperature_needs_the_sensor_on() {
    let mut s = agr(&[]);
    assert!(matches!(s.read_temperature(), Err(Error::InvalidConfig(_))));
    done(s);
}

#[test]
fn read_sample_reads_all_three() {
    let [a, b] = ((-16i16 << 4) as u16).to_le_bytes();
    let mut s = agr_initialised(&[
        accel_out([a, b, 0x10, 0, 0, 0x40]),
        T::write_read(MAG, vec![agr_mag::OUTX_L_REG_M], vec![1, 0, 2, 0, 3, 0]),
        T::write_read(ACC, vec![acc::OUT_TEMP_L_A | MULTI], vec![0x00, 0x01]),
    ]);
    assert_eq!(
        s.read_sample().unwrap(),
        Sample {
            accel: [-16, 1, 1024],
            mag: [1, 2, 3],
            temperature: Some(Temperature::new(Chip::Agr, 256)),
        }
    );
    done(s);

    // Without the temperature sensor, two reads only.
    let mut s = dlhc_initialised(&[
        T::write(MAG, vec![dlhc_mag::CRA_REG_M, dlhc_mag::DO_15HZ]),
        accel_out([0; 6]),
        T::write_read(MAG, vec![dlhc_mag::OUT_X_H_M], vec![0, 1, 0, 3, 0, 2]),
    ]);
    s.set_temperature_sensor(false).unwrap();
    let sample = s.read_sample().unwrap();
    assert_eq!(sample.mag, [1, 2, 3]);
    assert_eq!(sample.temperature, None);
    done(s);
}
