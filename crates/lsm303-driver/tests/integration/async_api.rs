//! The async driver: same transactions as the blocking one, against the mock and the model;
//! both drivers in one build.
#![cfg(feature = "async")]

use std::future::Future;
use std::pin::pin;
use std::task::{Context, Poll, Waker};

use crate::common::*;
use embedded_hal::i2c::ErrorKind;
use embedded_hal_mock::eh1::delay::{CheckedDelay, Transaction as D};
use embedded_hal_mock::eh1::i2c::{Mock, Transaction as T};
use lsm303_driver::asynch::Lsm303Async;
use lsm303_driver::{Chip, Error, Lsm303};

/// Runs a future whose I/O completes at once (mocks and the model never pend).
fn block_on<F: Future>(f: F) -> F::Output {
    let mut f = pin!(f);
    let mut cx = Context::from_waker(Waker::noop());
    loop {
        if let Poll::Ready(v) = f.as_mut().poll(&mut cx) {
            return v;
        }
    }
}

#[test]
fn async_detect_init_and_read_are_transaction_exact() {
    let mut t = vec![
        T::write_read(
            MAG,
            vec![agr_mag::WHO_AM_I_M],
            vec![agr_mag::WHO_AM_I_M_VALUE],
        ),
        T::write_read(ACC, vec![acc::WHO_AM_I_A], vec![acc::WHO_AM_I_A_VALUE]),
        T::write_read(ACC, vec![acc::WHO_AM_I_A], vec![acc::WHO_AM_I_A_VALUE]),
        T::write_read(
            MAG,
            vec![agr_mag::WHO_AM_I_M],
            vec![agr_mag::WHO_AM_I_M_VALUE],
        ),
    ];
    t.extend(agr_default_writes());
    t.push(T::write_read(
        ACC,
        vec![acc::STATUS_REG_A],
        vec![acc::ZYXDA],
    ));
    t.push(T::write_read(
        ACC,
        vec![acc::OUT_X_L_A | MULTI],
        vec![0x10, 0, 0x20, 0, 0xF0, 0xFF],
    ));
    t.push(T::write_read(
        MAG,
        vec![agr_mag::OUTX_L_REG_M],
        vec![1, 0, 2, 0, 3, 0],
    ));
    t.push(T::write_read(
        ACC,
        vec![acc::OUT_TEMP_L_A | MULTI],
        vec![0, 0],
    ));
    block_on(async {
        let mut s = Lsm303Async::detect(Mock::new(&t)).await.unwrap();
        assert_eq!(s.chip(), Chip::Agr);
        let mut delay = CheckedDelay::new(&[D::delay_us(5_000), D::delay_us(106_400)]);
        s.init(&mut delay).await.unwrap();
        delay.done();
        assert!(s.accel_data_ready().await.unwrap());
        let sample = s.read_sample().await.unwrap();
        assert_eq!(sample.accel, [1, 2, -1]);
        assert_eq!(sample.mag, [1, 2, 3]);
        s.destroy().done();
    });
}

#[test]
fn async_mode_changes_clear_lpen_first_and_on_power_down() {
    // Reset → LP 100 Hz (0x5F) → HR 100 Hz: CTRL_REG1_A 0x57 before CTRL_REG4_A 0x08 →
    // LP → power-down: CTRL_REG1_A 0x07.
    let t = [
        T::write(ACC, vec![acc::CTRL_REG4_A, 0x00]),
        T::write(ACC, vec![acc::CTRL_REG1_A, 0x5F]),
        T::write(ACC, vec![acc::CTRL_REG1_A, 0x57]),
        T::write(ACC, vec![acc::CTRL_REG4_A, 0x08]),
        T::write(ACC, vec![acc::CTRL_REG4_A, 0x00]),
        T::write(ACC, vec![acc::CTRL_REG1_A, 0x5F]),
        T::write(ACC, vec![acc::CTRL_REG4_A, 0x00]),
        T::write(ACC, vec![acc::CTRL_REG1_A, 0x07]),
    ];
    block_on(async {
        use lsm303_driver::{AccelMode::*, AccelOdr::*};
        let mut s = Lsm303Async::new_agr(Mock::new(&t));
        let mut delay = embedded_hal_mock::eh1::delay::NoopDelay::new();
        for (mode, odr) in [
            (LowPower, Hz100),
            (HighResolution, Hz100),
            (LowPower, Hz100),
            (LowPower, PowerDown),
        ] {
            s.set_accel_mode_and_odr(&mut delay, mode, odr)
                .await
                .unwrap();
        }
        s.destroy().done();
    });
}

#[test]
fn async_bus_errors_propagate() {
    let t = [T::write_read(MAG, vec![dlhc_mag::OUT_X_H_M], vec![0; 6])
        .with_error(ErrorKind::ArbitrationLoss)];
    block_on(async {
        let mut s = Lsm303Async::new_dlhc(Mock::new(&t));
        assert_eq!(
            s.read_mag_raw().await,
            Err(Error::Bus(ErrorKind::ArbitrationLoss))
        );
        s.destroy().done();
    });
}

#[cfg(feature = "sim")]
#[test]
fn both_drivers_in_one_build_agree_on_the_model() {
    use lsm303_driver::sim::{Constant, NoDelay, SimulatedLsm303};
    let source = Constant {
        accel_mg: [12.0, -340.0, 980.0],
        mag_nt: [21_000.0, -4_500.0, -43_000.0],
        temperature_c: 27.0,
    };
    for chip in [Chip::Agr, Chip::Dlhc] {
        let mut blocking = Lsm303::detect(SimulatedLsm303::new(chip, source)).unwrap();
        blocking.init(&mut NoDelay).unwrap();
        let a = blocking.read_sample().unwrap();

        let b = block_on(async {
            let mut s = Lsm303Async::detect(SimulatedLsm303::new(chip, source))
                .await
                .unwrap();
            s.init(&mut NoDelay).await.unwrap();
            if chip == Chip::Agr {
                assert!(s.accel_self_test(&mut NoDelay).await.unwrap().passed);
                assert!(s.mag_self_test(&mut NoDelay).await.unwrap().passed);
            }
            s.read_sample().await.unwrap()
        });
        assert_eq!(a, b, "{chip:?}");
    }
}
