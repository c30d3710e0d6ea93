//! Bus errors from the mock reach the caller as `Error::Bus` with their kind, from every
//! method that touches the bus; a failed write leaves the shadow unchanged.

use crate::common::*;
use embedded_hal::i2c::{ErrorKind, NoAcknowledgeSource};
use embedded_hal_mock::eh1::delay::NoopDelay;
use embedded_hal_mock::eh1::i2c::{Mock, Transaction as T};
use lsm303_driver::{AccelMode, AccelOdr, AccelScale, Error, Lsm303, MagGain, MagMode, MagOdr};

type Op = fn(&mut Lsm303<Mock>) -> Result<(), Error<ErrorKind>>;

const KINDS: [ErrorKind; 4] = [
    ErrorKind::NoAcknowledge(NoAcknowledgeSource::Data),
    ErrorKind::ArbitrationLoss,
    ErrorKind::Bus,
    ErrorKind::Other,
];

fn d() -> NoopDelay {
    NoopDelay::new()
}

/// (name, first transaction, operation) on an initialised AGR.
fn agr_ops() -> Vec<(&'static str, T, Op)> {
    vec![
        (
            "accel_status",
            T::write_read(ACC, vec![acc::STATUS_REG_A], vec![0]),
            |s| s.accel_status().map(drop),
        ),
        (
            "accel_data_ready",
            T::write_read(ACC, vec![acc::STATUS_REG_A], vec![0]),
            |s| s.accel_data_ready().map(drop),
        ),
        (
            "mag_status",
            T::write_read(MAG, vec![agr_mag::STATUS_REG_M], vec![0]),
            |s| s.mag_status().map(drop),
        ),
        (
            "mag_data_ready",
            T::write_read(MAG, vec![agr_mag::STATUS_REG_M], vec![0]),
            |s| s.mag_data_ready().map(drop),
        ),
        (
            "read_accel_raw",
            T::write_read(ACC, vec![acc::OUT_X_L_A | MULTI], vec![0; 6]),
            |s| s.read_accel_raw().map(drop),
        ),
        (
            "read_accel_mg",
            T::write_read(ACC, vec![acc::OUT_X_L_A | MULTI], vec![0; 6]),
            |s| s.read_accel_mg().map(drop),
        ),
        (
            "read_sample",
            T::write_read(ACC, vec![acc::OUT_X_L_A | MULTI], vec![0; 6]),
            |s| s.read_sample().map(drop),
        ),
        (
            "read_mag_raw",
            T::write_read(MAG, vec![agr_mag::OUTX_L_REG_M], vec![0; 6]),
            |s| s.read_mag_raw().map(drop),
        ),
        (
            "read_mag_nt",
            T::write_read(MAG, vec![agr_mag::OUTX_L_REG_M], vec![0; 6]),
            |s| s.read_mag_nt().map(drop),
        ),
        (
            "read_temperature",
            T::write_read(ACC, vec![acc::OUT_TEMP_L_A | MULTI], vec![0; 2]),
            |s| s.read_temperature().map(drop),
        ),
        (
            "read_mag_hard_iron_offset",
            T::write_read(MAG, vec![agr_mag::OFFSET_X_REG_L_M], vec![0; 6]),
            |s| s.read_mag_hard_iron_offset().map(drop),
        ),
        (
            "set_mag_hard_iron_offset",
            T::write(MAG, vec![agr_mag::OFFSET_X_REG_L_M, 0, 0, 0, 0, 0, 0]),
            |s| s.set_mag_hard_iron_offset([0; 3]),
        ),
        (
            "set_accel_scale",
            T::write(ACC, vec![acc::CTRL_REG4_A, acc::BDU | acc::FS_4G | acc::HR]),
            |s| s.set_accel_scale(AccelScale::G4),
        ),
        (
            "set_accel_block_data_update",
            T::write(ACC, vec![acc::CTRL_REG4_A, acc::BDU | acc::HR]),
            |s| s.set_accel_block_data_update(true),
        ),
        (
            "set_temperature_sensor",
            T::write(ACC, vec![acc::TEMP_CFG_REG_A, 0]),
            |s| s.set_temperature_sensor(false),
        ),
        (
            "set_accel_mode_and_odr",
            T::write(ACC, vec![acc::CTRL_REG4_A, acc::BDU]),
            |s| s.set_accel_mode_and_odr(&mut d(), AccelMode::Normal, AccelOdr::Hz10),
        ),
        (
            "set_mag_odr",
            T::write(
                MAG,
                vec![
                    agr_mag::CFG_REG_A_M,
                    agr_mag::COMP_TEMP_EN | agr_mag::ODR_20HZ,
                ],
            ),
            |s| s.set_mag_odr(&mut d(), MagOdr::Hz20),
        ),
        (
            "set_mag_mode",
            T::write(MAG, vec![agr_mag::CFG_REG_B_M, agr_mag::OFF_CANC]),
            |s| s.set_mag_mode(&mut d(), MagMode::Idle),
        ),
        (
            "set_mag_temperature_compensation",
            T::write(MAG, vec![agr_mag::CFG_REG_A_M, 0]),
            |s| s.set_mag_temperature_compensation(false),
        ),
        (
            "set_mag_offset_cancellation",
            T::write(MAG, vec![agr_mag::CFG_REG_B_M, 0]),
            |s| s.set_mag_offset_cancellation(false),
        ),
        (
            "configure",
            T::write(ACC, vec![acc::CTRL_REG4_A, acc::BDU | acc::HR]),
            |s| {
                let c = *s.config();
                s.configure(&mut d(), c)
            },
        ),
        (
            "verify_id",
            T::write_read(ACC, vec![acc::WHO_AM_I_A], vec![0]),
            |s| s.verify_id(),
        ),
        (
            "init",
            T::write_read(ACC, vec![acc::WHO_AM_I_A], vec![0]),
            |s| s.init(&mut d()),
        ),
        (
            "accel_self_test",
            T::write(ACC, vec![acc::CTRL_REG4_A, acc::BDU]),
            |s| s.accel_self_test(&mut d()).map(drop),
        ),
        (
            "mag_self_test",
            T::write(MAG, vec![agr_mag::CFG_REG_C_M, agr_mag::BDU]),
            |s| s.mag_self_test(&mut d()).map(drop),
        ),
    ]
}

/// (name, first transaction, operation) on an initialised DLHC.
fn dlhc_ops() -> Vec<(&'static str, T, Op)> {
    vec![
        (
            "mag_status",
            T::write_read(MAG, vec![dlhc_mag::SR_REG_M], vec![0]),
            |s| s.mag_status().map(drop),
        ),
        (
            "read_mag_raw",
            T::write_read(MAG, vec![dlhc_mag::OUT_X_H_M], vec![0; 6]),
            |s| s.read_mag_raw().map(drop),
        ),
        (
            "read_temperature",
            T::write_read(MAG, vec![dlhc_mag::TEMP_OUT_H_M], vec![0]),
            |s| s.read_temperature().map(drop),
        ),
        (
            "set_mag_gain",
            T::write(MAG, vec![dlhc_mag::CRB_REG_M, dlhc_mag::GN_4_0]),
            |s| s.set_mag_gain(MagGain::Gauss4_0),
        ),
        (
            "set_mag_mode",
            T::write(MAG, vec![dlhc_mag::MR_REG_M, dlhc_mag::MD_SLEEP]),
            |s| s.set_mag_mode(&mut d(), MagMode::Idle),
        ),
        (
            "set_mag_odr",
            T::write(
                MAG,
                vec![dlhc_mag::CRA_REG_M, dlhc_mag::TEMP_EN | dlhc_mag::DO_75HZ],
            ),
            |s| s.set_mag_odr(&mut d(), MagOdr::Hz75),
        ),
        (
            "init",
            T::write_read(MAG, vec![dlhc_mag::IRA_REG_M], vec![0; 3]),
            |s| s.init(&mut d()),
        ),
    ]
}

#[test]
fn every_method_propagates_bus_errors_with_their_kind() {
    for kind in KINDS {
        for (name, first, op) in agr_ops() {
            let mut s = agr_initialised(&[first.with_error(kind)]);
            let before = *s.config();
            let err = op(&mut s).unwrap_err();
            let expected = if name == "verify_id" || name == "init" {
                // A missing acknowledge on an ID register means "not found"; others are bus errors.
                match kind {
                    ErrorKind::NoAcknowledge(_) => Error::NotFound {
                        device: lsm303_driver::Device::Accelerometer,
                    },
                    _ => Error::Bus(kind),
                }
            } else {
                Error::Bus(kind)
            };
            assert_eq!(err, expected, "AGR {name} with {kind:?}");
            if name != "accel_self_test" && name != "mag_self_test" {
                assert_eq!(
                    *s.config(),
                    before,
                    "AGR {name}: shadow unchanged after a failed write"
                );
            }
            done(s);
        }
        for (name, first, op) in dlhc_ops() {
            let mut s = dlhc_initialised(&[first.with_error(kind)]);
            let err = op(&mut s).unwrap_err();
            let expected = match (name, kind) {
                ("init", ErrorKind::NoAcknowledge(_)) => Error::NotFound {
                    device: lsm303_driver::Device::Magnetometer,
                },
                _ => Error::Bus(kind),
            };
            assert_eq!(err, expected, "DLHC {name} with {kind:?}");
            done(s);
        }
    }
}

#[test]
fn bus_errors_display_their_kind() {
    let e: Error<ErrorKind> = Error::Bus(ErrorKind::ArbitrationLoss);
    assert_eq!(
        e.to_string(),
        format!("I2C bus error: {}", ErrorKind::ArbitrationLoss)
    );
    assert_eq!(e.bus(), Some(&ErrorKind::ArbitrationLoss));
    assert_eq!(Error::<ErrorKind>::MagOverflow.bus_kind(), None);
    // Each message names what happened (and carries the detail it was given).
    let all: [(Error<ErrorKind>, &str); 4] = [
        (Error::MagOverflow, "overflow"),
        (Error::Timeout, "timed out"),
        (
            Error::InvalidConfig("ODR 7"),
            "invalid configuration: ODR 7",
        ),
        (
            Error::Unsupported {
                chip: lsm303_driver::Chip::Dlhc,
                what: "a self-test",
            },
            "does not support a self-test",
        ),
    ];
    for (e, needle) in all {
        let text = e.to_string();
        assert!(text.contains(needle), "{e:?}: {text}");
    }
    assert_eq!(
        Error::<ErrorKind>::Unsupported {
            chip: lsm303_driver::Chip::Dlhc,
            what: "a self-test"
        }
        .to_string(),
        "the LSM303DLHC does not support a self-test"
    );
}

#[test]
fn a_failure_in_the_middle_of_a_multi_register_write_keeps_the_shadow() {
    let mut s = agr_initialised(&[
        T::write(ACC, vec![acc::CTRL_REG4_A, acc::BDU]),
        T::write(ACC, vec![acc::CTRL_REG1_A, acc::ODR_10HZ | ALL_AXES])
            .with_error(ErrorKind::Other),
    ]);
    let before = *s.config();
    assert_eq!(
        s.set_accel_mode_and_odr(&mut d(), AccelMode::Normal, AccelOdr::Hz10),
        Err(Error::Bus(ErrorKind::Other))
    );
    assert_eq!(*s.config(), before);
    done(s);
}
