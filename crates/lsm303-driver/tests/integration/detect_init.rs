//! Detection, identification and `init`, transaction-exact.

use crate::common::*;
use embedded_hal::i2c::{ErrorKind, NoAcknowledgeSource};
use embedded_hal_mock::eh1::delay::{CheckedDelay, NoopDelay, Transaction as D};
use embedded_hal_mock::eh1::i2c::{Mock, Transaction as T};
use lsm303_driver::{Chip, Device, Error, Lsm303};

const NACK: ErrorKind = ErrorKind::NoAcknowledge(NoAcknowledgeSource::Address);

fn who_am_i_m(value: u8) -> T {
    T::write_read(MAG, vec![agr_mag::WHO_AM_I_M], vec![value])
}

fn identification(ids: [u8; 3]) -> T {
    T::write_read(MAG, vec![dlhc_mag::IRA_REG_M], ids.to_vec())
}

const H43: [u8; 3] = [
    dlhc_mag::IRA_VALUE,
    dlhc_mag::IRB_VALUE,
    dlhc_mag::IRC_VALUE,
];

#[test]
fn detects_agr() {
    let t = [
        who_am_i_m(agr_mag::WHO_AM_I_M_VALUE),
        T::write_read(ACC, vec![acc::WHO_AM_I_A], vec![acc::WHO_AM_I_A_VALUE]),
    ];
    let sensor = Lsm303::detect(Mock::new(&t)).unwrap();
    assert_eq!(sensor.chip(), Chip::Agr);
    done(sensor);
}

#[test]
fn detects_dlhc() {
    let t = [
        who_am_i_m(0x00),
        identification(H43),
        T::write_read(ACC, vec![acc::CTRL_REG1_A], vec![0x07]),
    ];
    let sensor = Lsm303::detect(Mock::new(&t)).unwrap();
    assert_eq!(sensor.chip(), Chip::Dlhc);
    done(sensor);
}

#[test]
fn detects_dlhc_when_who_am_i_m_nacks() {
    let t = [
        who_am_i_m(0).with_error(NACK),
        identification(H43),
        T::write_read(ACC, vec![acc::CTRL_REG1_A], vec![0x27]),
    ];
    let sensor = Lsm303::detect(Mock::new(&t)).unwrap();
    assert_eq!(sensor.chip(), Chip::Dlhc);
    done(sensor);
}

#[test]
fn nothing_on_the_bus_is_not_found() {
    let t = [
        who_am_i_m(0).with_error(NACK),
        identification([0; 3]).with_error(NACK),
    ];
    let mut i2c = Mock::new(&t);
    let err = Lsm303::probe(&mut i2c).unwrap_err();
    assert_eq!(
        err,
        Error::NotFound {
            device: Device::Magnetometer
        }
    );
    assert_eq!(
        err.to_string(),
        "no answer from the LSM303 magnetometer (0x1E)"
    );
    i2c.done();
}

#[test]
fn missing_accelerometer_is_reported() {
    let t = [
        who_am_i_m(agr_mag::WHO_AM_I_M_VALUE),
        T::write_read(ACC, vec![acc::WHO_AM_I_A], vec![0]).with_error(NACK),
    ];
    let mut i2c = Mock::new(&t);
    assert_eq!(
        Lsm303::probe(&mut i2c),
        Err(Error::NotFound {
            device: Device::Accelerometer
        })
    );
    i2c.done();

    let t = [
        who_am_i_m(0x3C),
        identification(H43),
        T::write_read(ACC, vec![acc::CTRL_REG1_A], vec![0]).with_error(NACK),
    ];
    let mut i2c = Mock::new(&t);
    assert_eq!(
        Lsm303::probe(&mut i2c),
        Err(Error::NotFound {
            device: Device::Accelerometer
        })
    );
    i2c.done();
}

#[test]
fn wrong_accelerometer_id_is_reported() {
    let t = [
        who_am_i_m(agr_mag::WHO_AM_I_M_VALUE),
        T::write_read(ACC, vec![acc::WHO_AM_I_A], vec![0x44]),
    ];
    let mut i2c = Mock::new(&t);
    let err = Lsm303::probe(&mut i2c).unwrap_err();
    assert_eq!(
        err,
        Error::UnexpectedId {
            device: Device::Accelerometer,
            register: 0x0F,
            expected: 0x33,
            found: 0x44
        }
    );
    assert!(err
        .to_string()
        .contains("register 0x0f reads 0x44, expected 0x33"));
    i2c.done();
}

#[test]
fn unknown_magnetometer_is_reported_with_what_was_read() {
    let t = [who_am_i_m(0x3D), identification([0x48, 0x34, 0x00])];
    let mut i2c = Mock::new(&t);
    let err = Lsm303::probe(&mut i2c).unwrap_err();
    assert_eq!(
        err,
        Error::UnknownDevice {
            who_am_i_m: Some(0x3D),
            identification: Some([0x48, 0x34, 0x00])
        }
    );
    let text = err.to_string();
    assert!(text.contains("WHO_AM_I_M = 0x3d"), "{text}");
    assert!(text.contains("IRA/IRB/IRC = 0x48 0x34 0x00"), "{text}");
    i2c.done();

    let t = [who_am_i_m(0).with_error(NACK), identification([1, 2, 3])];
    let mut i2c = Mock::new(&t);
    assert_eq!(
        Lsm303::probe(&mut i2c),
        Err(Error::UnknownDevice {
            who_am_i_m: None,
            identification: Some([1, 2, 3])
        })
    );
    i2c.done();
}

#[test]
fn other_bus_errors_during_detection_propagate_with_their_kind() {
    for kind in [ErrorKind::ArbitrationLoss, ErrorKind::Bus, ErrorKind::Other] {
        let t = [who_am_i_m(0).with_error(kind)];
        let mut i2c = Mock::new(&t);
        let err = Lsm303::probe(&mut i2c).unwrap_err();
        assert_eq!(err, Error::Bus(kind));
        assert_eq!(err.bus_kind(), Some(kind));
        i2c.done();

        let t = [who_am_i_m(0), identification([0; 3]).with_error(kind)];
        let mut i2c = Mock::new(&t);
        assert_eq!(Lsm303::probe(&mut i2c), Err(Error::Bus(kind)));
        i2c.done();
    }
}

#[test]
fn agr_init_is_exact_and_waits_boot_and_turn_on() {
    let mut t = vec![
        T::write_read(ACC, vec![acc::WHO_AM_I_A], vec![acc::WHO_AM_I_A_VALUE]),
        T::write_read(
            MAG,
            vec![agr_mag::WHO_AM_I_M],
            vec![agr_mag::WHO_AM_I_M_VALUE],
        ),
    ];
    t.extend(agr_default_writes());
    let mut sensor = agr(&t);
    // Boot 5 ms; then the longer of accel HR turn-on 7/ODR = 70 ms at 100 Hz and mag turn-on
    // 6.4 ms + 1/ODR (offset cancellation) = 106.4 ms at 10 Hz.
    let mut delay = CheckedDelay::new(&[D::delay_us(5_000), D::delay_us(106_400)]);
    sensor.init(&mut delay).unwrap();
    delay.done();
    assert_eq!(
        *sensor.config(),
        lsm303_driver::Config::default_for(Chip::Agr)
    );
    done(sensor);
}

#[test]
fn dlhc_init_is_exact() {
    let mut t = vec![
        identification(H43),
        T::write_read(ACC, vec![acc::CTRL_REG1_A], vec![0x07]),
    ];
    t.extend(dlhc_default_writes());
    let mut sensor = dlhc(&t);
    let mut delay = CheckedDelay::new(&[D::delay_us(5_000), D::delay_us(70_000)]);
    sensor.init(&mut delay).unwrap();
    delay.done();
    done(sensor);
}

#[test]
fn init_rejects_the_wrong_chip() {
    // An AGR driver on a DLHC: WHO_AM_I_M does not read 0x40.
    let t = [
        T::write_read(ACC, vec![acc::WHO_AM_I_A], vec![acc::WHO_AM_I_A_VALUE]),
        T::write_read(MAG, vec![agr_mag::WHO_AM_I_M], vec![0x00]),
    ];
    let mut sensor = agr(&t);
    assert_eq!(
        sensor.init(&mut NoopDelay::new()),
        Err(Error::UnexpectedId {
            device: Device::Magnetometer,
            register: 0x4F,
            expected: 0x40,
            found: 0x00
        })
    );
    done(sensor);

    // A DLHC driver with a wrong IRB_REG_M.
    let t = [identification([0x48, 0x35, 0x33])];
    let mut sensor = dlhc(&t);
    assert_eq!(
        sensor.init(&mut NoopDelay::new()),
        Err(Error::UnexpectedId {
            device: Device::Magnetometer,
            register: dlhc_mag::IRB_REG_M,
            expected: 0x34,
            found: 0x35
        })
    );
    done(sensor);

    let t = [T::write_read(ACC, vec![acc::WHO_AM_I_A], vec![0x00]).with_error(NACK)];
    let mut sensor = agr(&t);
    assert_eq!(
        sensor.init(&mut NoopDelay::new()),
        Err(Error::NotFound {
            device: Device::Accelerometer
        })
    );
    done(sensor);
}

#[test]
fn verify_id_reads_only_the_id_registers() {
    let t = [
        T::write_read(ACC, vec![acc::WHO_AM_I_A], vec![acc::WHO_AM_I_A_VALUE]),
        T::write_read(
            MAG,
            vec![agr_mag::WHO_AM_I_M],
            vec![agr_mag::WHO_AM_I_M_VALUE],
        ),
    ];
    let mut sensor = agr(&t);
    sensor.verify_id().unwrap();
    done(sensor);
}

#[test]
fn constructors_touch_nothing_and_start_from_reset_values() {
    let sensor = Lsm303::new(Mock::new(&[]), Chip::Dlhc);
    assert_eq!(sensor.chip(), Chip::Dlhc);
    assert_eq!(
        *sensor.config(),
        lsm303_driver::Config::reset_for(Chip::Dlhc)
    );
    done(sensor);
    done(agr(&[]));
}
