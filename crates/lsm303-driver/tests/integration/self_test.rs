//! LSM303AGR self-test procedures, transaction-exact (ST's procedure: settle, discard one,
//! average 5 (accelerometer) or 50 (magnetometer) samples with self-test off and on).

use crate::common::*;
use embedded_hal_mock::eh1::delay::{CheckedDelay, NoopDelay, Transaction as D};
use embedded_hal_mock::eh1::i2c::Transaction as T;
use lsm303_driver::{Chip, Error};

fn accel_samples(counts: [i16; 3], n: usize) -> Vec<T> {
    let mut bytes = Vec::new();
    for c in counts {
        bytes.extend(((c << 6) as u16).to_le_bytes()); // normal mode: 10-bit, left-justified
    }
    (0..n)
        .flat_map(|_| {
            [
                T::write_read(ACC, vec![acc::STATUS_REG_A], vec![acc::ZYXDA]),
                T::write_read(ACC, vec![acc::OUT_X_L_A | MULTI], bytes.clone()),
            ]
        })
        .collect()
}

fn mag_samples(counts: [i16; 3], n: usize) -> Vec<T> {
    let bytes: Vec<u8> = counts.iter().flat_map(|c| c.to_le_bytes()).collect();
    (0..n)
        .flat_map(|_| {
            [
                T::write_read(MAG, vec![agr_mag::STATUS_REG_M], vec![acc::ZYXDA]),
                T::write_read(MAG, vec![agr_mag::OUTX_L_REG_M], bytes.clone()),
            ]
        })
        .collect()
}

fn accel_self_test_traffic(off: [i16; 3], on: [i16; 3]) -> Vec<T> {
    let mut t = vec![
        T::write(ACC, vec![acc::CTRL_REG4_A, acc::BDU | acc::FS_2G]),
        T::write(ACC, vec![acc::CTRL_REG1_A, acc::ODR_100HZ | ALL_AXES]),
    ];
    t.extend(accel_samples(off, 1 + 5));
    t.push(T::write(
        ACC,
        vec![acc::CTRL_REG4_A, acc::BDU | acc::FS_2G | acc::ST_0],
    ));
    t.extend(accel_samples(on, 1 + 5));
    t.push(T::write(
        ACC,
        vec![acc::CTRL_REG4_A, acc::BDU | acc::FS_2G | acc::HR],
    ));
    t.push(T::write(
        ACC,
        vec![acc::CTRL_REG1_A, acc::ODR_100HZ | ALL_AXES],
    ));
    t
}

#[test]
fn accel_self_test_passes_and_restores_the_configuration() {
    let off = [10, -20, 256];
    let on = [110, 130, 456]; // +100, +150, +200 LSB: within 17.4..369.2 (68..1440 mg)
    let mut s = agr_initialised(&accel_self_test_traffic(off, on));
    let before = *s.config();
    // 90 ms after setup, 90 ms after enabling, then back to HR at 100 Hz: 7/ODR = 70 ms.
    let mut delay = CheckedDelay::new(&[
        D::delay_us(90_000),
        D::delay_us(90_000),
        D::delay_us(70_000),
    ]);
    let report = s.accel_self_test(&mut delay).unwrap();
    delay.done();
    assert!(report.passed);
    assert_eq!(report.delta_lsb, [100.0, 150.0, 200.0]);
    // ST's 68..1440 mg at the driver's 3.9 mg/LSB (normal mode, ±2 g).
    assert_eq!(
        (report.min_lsb, report.max_lsb),
        (68_000.0 / 3_900.0, 1_440_000.0 / 3_900.0)
    );
    assert_eq!(*s.config(), before);
    done(s);
}

#[test]
fn accel_self_test_limits_are_68_to_1440_mg() {
    // Changes on X at 3.9 mg/LSB (the other axes +100 and +200 LSB): +17 LSB = 66.3 mg and
    // +370 LSB = 1443 mg fail; +18 LSB = 70.2 mg and +369 LSB = 1439.1 mg pass (the rounded
    // 17..360 LSB limits gave the opposite verdict for +17 and +369).
    for (x, passes) in [(17, false), (18, true), (369, true), (370, false)] {
        let off = [10, -20, 256];
        let on = [off[0] + x, off[1] + 100, off[2] + 200];
        let mut s = agr_initialised(&accel_self_test_traffic(off, on));
        let report = s.accel_self_test(&mut NoopDelay::new()).unwrap();
        println!("+{x} LSB = {:.1} mg: {report:?}", f64::from(x) * 3.9);
        assert_eq!(report.passed, passes, "+{x} LSB: {report:?}");
        assert_eq!(report.delta_lsb[0], f32::from(x));
        done(s);
    }
}

#[test]
fn mag_self_test_passes_and_restores_the_configuration() {
    let off = [100, -200, 300];
    let on = [200, -50, 500]; // +100, +150, +200 LSB = 150..300 mgauss: within 15..500
    let mut t = vec![
        T::write(MAG, vec![agr_mag::CFG_REG_C_M, agr_mag::BDU]),
        T::write(MAG, vec![agr_mag::CFG_REG_B_M, agr_mag::OFF_CANC]),
        T::write(
            MAG,
            vec![
                agr_mag::CFG_REG_A_M,
                agr_mag::COMP_TEMP_EN | agr_mag::ODR_100HZ,
            ],
        ),
    ];
    t.extend(mag_samples(off, 1 + 50));
    t.push(T::write(
        MAG,
        vec![agr_mag::CFG_REG_C_M, agr_mag::BDU | agr_mag::SELF_TEST],
    ));
    t.extend(mag_samples(on, 1 + 50));
    t.push(T::write(MAG, vec![agr_mag::CFG_REG_C_M, agr_mag::BDU]));
    t.push(T::write(MAG, vec![agr_mag::CFG_REG_B_M, agr_mag::OFF_CANC]));
    t.push(T::write(
        MAG,
        vec![
            agr_mag::CFG_REG_A_M,
            agr_mag::COMP_TEMP_EN | agr_mag::ODR_10HZ,
        ],
    ));
    let mut s = agr_initialised(&t);
    // 20 ms, 60 ms, then back to 10 Hz with offset cancellation: one period, 100 ms.
    let mut delay = CheckedDelay::new(&[
        D::delay_us(20_000),
        D::delay_us(60_000),
        D::delay_us(100_000),
    ]);
    let report = s.mag_self_test(&mut delay).unwrap();
    delay.done();
    assert!(report.passed, "{report:?}");
    assert_eq!(report.delta_lsb, [100.0, 150.0, 200.0]);
    assert_eq!(report.min_lsb, 10.0);
    done(s);
}

#[test]
fn self_test_times_out_when_data_never_come() {
    let mut t = vec![
        T::write(ACC, vec![acc::CTRL_REG4_A, acc::BDU | acc::FS_2G]),
        T::write(ACC, vec![acc::CTRL_REG1_A, acc::ODR_100HZ | ALL_AXES]),
    ];
    t.extend((0..200).map(|_| T::write_read(ACC, vec![acc::STATUS_REG_A], vec![0])));
    let mut s = agr_initialised(&t);
    let mut waits = vec![D::delay_us(90_000)];
    waits.extend((0..200).map(|_| D::delay_us(1_000)));
    let mut delay = CheckedDelay::new(&waits);
    assert_eq!(s.accel_self_test(&mut delay).unwrap_err(), Error::Timeout);
    delay.done();
    done(s);
}

#[test]
fn dlhc_has_no_self_test() {
    let mut s = dlhc(&[]);
    for r in [
        s.accel_self_test(&mut NoopDelay::new()),
        s.mag_self_test(&mut NoopDelay::new()),
    ] {
        assert_eq!(
            r.unwrap_err(),
            Error::Unsupported {
                chip: Chip::Dlhc,
                what: "a self-test"
            }
        );
    }
    assert!(!Chip::Dlhc.has_self_test() && Chip::Agr.has_self_test());
    done(s);
}
