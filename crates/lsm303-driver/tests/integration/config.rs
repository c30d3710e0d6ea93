//! Configuration setters: the bytes written and the waits, transaction-exact.

use crate::common::*;
use embedded_hal_mock::eh1::delay::{CheckedDelay, NoopDelay, Transaction as D};
use embedded_hal_mock::eh1::i2c::Transaction as T;
use lsm303_driver::{
    AccelMode, AccelOdr, AccelScale, Chip, Config, Error, MagGain, MagMode, MagOdr,
};

fn ctrl1(v: u8) -> T {
    T::write(ACC, vec![acc::CTRL_REG1_A, v])
}
fn ctrl4(v: u8) -> T {
    T::write(ACC, vec![acc::CTRL_REG4_A, v])
}

#[test]
fn every_accel_odr_code_in_every_mode() {
    use AccelMode::*;
    use AccelOdr::*;
    let cases = [
        (PowerDown, acc::ODR_POWER_DOWN),
        (Hz1, acc::ODR_1HZ),
        (Hz10, acc::ODR_10HZ),
        (Hz25, acc::ODR_25HZ),
        (Hz50, acc::ODR_50HZ),
        (Hz100, acc::ODR_100HZ),
        (Hz200, acc::ODR_200HZ),
        (Hz400, acc::ODR_400HZ),
        (Hz1344, acc::ODR_1344HZ_5376HZ_LP),
        (Hz1620LowPower, acc::ODR_1620HZ_LP),
        (Hz5376LowPower, acc::ODR_1344HZ_5376HZ_LP),
    ];
    for chip in [Chip::Agr, Chip::Dlhc] {
        for (mode, lp, hr) in [
            (HighResolution, 0, acc::HR),
            (Normal, 0, 0),
            (LowPower, acc::LPEN, 0),
        ] {
            for (odr, code) in cases {
                let allowed = match odr {
                    Hz1344 => mode != LowPower,
                    Hz1620LowPower | Hz5376LowPower => mode == LowPower,
                    _ => true,
                };
                // Power-down leaves LPen clear (CTRL_REG1_A = 0x07, the reset value).
                let lp = if odr == PowerDown { 0 } else { lp };
                let t = if allowed {
                    vec![ctrl4(hr), ctrl1(code | lp | ALL_AXES)]
                } else {
                    vec![]
                };
                let mut s = match chip {
                    Chip::Agr => agr(&t),
                    Chip::Dlhc => dlhc(&t),
                };
                let r = s.set_accel_mode_and_odr(&mut NoopDelay::new(), mode, odr);
                if allowed {
                    r.unwrap();
                    assert_eq!(s.config().accel_odr, odr);
                    assert_eq!(s.config().accel_mode, mode);
                } else {
                    assert!(
                        matches!(r, Err(Error::InvalidConfig(_))),
                        "{mode:?} {odr:?}"
                    );
                    assert_eq!(
                        s.config().accel_odr,
                        AccelOdr::PowerDown,
                        "shadow unchanged"
                    );
                }
                done(s);
            }
        }
    }
}

#[test]
fn accel_mode_changes_wait_the_datasheet_times() {
    // From power-down: LP 1 ms, normal 1.6 ms, HR 7/ODR.
    for (mode, hr, lp, wait) in [
        (AccelMode::LowPower, 0, acc::LPEN, 1_000),
        (AccelMode::Normal, 0, 0, 1_600),
        (AccelMode::HighResolution, acc::HR, 0, 140_000),
    ] {
        let mut s = agr(&[ctrl4(hr), ctrl1(acc::ODR_50HZ | lp | ALL_AXES)]);
        let mut delay = CheckedDelay::new(&[D::delay_us(wait)]);
        s.set_accel_mode_and_odr(&mut delay, mode, AccelOdr::Hz50)
            .unwrap();
        delay.done();
        done(s);
    }
    // After init (HR, 100 Hz): to normal 1/ODR; to LP at 400 Hz 1/ODR = 2.5 ms; back to HR
    // at 25 Hz 7/ODR = 280 ms (CTRL_REG1_A first: LPen cleared before HR is set); same mode,
    // new rate 1/ODR; no change, no wait.
    let mut s = agr_initialised(&[
        ctrl4(acc::BDU),
        ctrl1(acc::ODR_100HZ | ALL_AXES),
        ctrl4(acc::BDU),
        ctrl1(acc::ODR_400HZ | acc::LPEN | ALL_AXES),
        ctrl1(acc::ODR_25HZ | ALL_AXES),
        ctrl4(acc::BDU | acc::HR),
        ctrl4(acc::BDU | acc::HR),
        ctrl1(acc::ODR_10HZ | ALL_AXES),
        ctrl4(acc::BDU | acc::HR),
        ctrl1(acc::ODR_10HZ | ALL_AXES),
    ]);
    let mut delay = CheckedDelay::new(&[
        D::delay_us(10_000),
        D::delay_us(2_500),
        D::delay_us(280_000),
        D::delay_us(100_000),
    ]);
    s.set_accel_mode_and_odr(&mut delay, AccelMode::Normal, AccelOdr::Hz100)
        .unwrap();
    s.set_accel_mode_and_odr(&mut delay, AccelMode::LowPower, AccelOdr::Hz400)
        .unwrap();
    s.set_accel_mode_and_odr(&mut delay, AccelMode::HighResolution, AccelOdr::Hz25)
        .unwrap();
    s.set_accel_mode_and_odr(&mut delay, AccelMode::HighResolution, AccelOdr::Hz10)
        .unwrap();
    s.set_accel_mode_and_odr(&mut delay, AccelMode::HighResolution, AccelOdr::Hz10)
        .unwrap();
    delay.done();
    done(s);
}

#[test]
fn accel_scale_and_bdu() {
    let mut s = agr_initialised(&[
        ctrl4(acc::BDU | acc::FS_4G | acc::HR),
        ctrl4(acc::BDU | acc::FS_8G | acc::HR),
        ctrl4(acc::BDU | acc::FS_16G | acc::HR),
        ctrl4(acc::BDU | acc::FS_2G | acc::HR),
    ]);
    for scale in [
        AccelScale::G4,
        AccelScale::G8,
        AccelScale::G16,
        AccelScale::G2,
    ] {
        s.set_accel_scale(scale).unwrap();
        assert_eq!(s.config().accel_scale, scale);
    }
    // The AGR temperature sensor needs BDU: switching BDU off first is refused.
    assert!(matches!(
        s.set_accel_block_data_update(false),
        Err(Error::InvalidConfig(_))
    ));
    done(s);

    let mut s = dlhc_initialised(&[ctrl4(acc::FS_2G | acc::HR), ctrl4(acc::BDU | acc::HR)]);
    s.set_accel_block_data_update(false).unwrap();
    s.set_accel_block_data_update(true).unwrap();
    done(s);
}

#[test]
fn temperature_sensor_switch() {
    let mut s = agr_initialised(&[
        T::write(ACC, vec![acc::TEMP_CFG_REG_A, 0x00]),
        ctrl4(acc::FS_2G | acc::HR),
        ctrl4(acc::BDU | acc::FS_2G | acc::HR),
        T::write(ACC, vec![acc::TEMP_CFG_REG_A, acc::TEMP_EN]),
    ]);
    s.set_temperature_sensor(false).unwrap();
    s.set_accel_block_data_update(false).unwrap();
    assert!(matches!(
        s.set_temperature_sensor(true),
        Err(Error::InvalidConfig(_))
    ));
    s.set_accel_block_data_update(true).unwrap();
    s.set_temperature_sensor(true).unwrap();
    done(s);

    // DLHC: TEMP_EN lives in CRA_REG_M with the data rate.
    let mut s = dlhc_initialised(&[
        T::write(MAG, vec![dlhc_mag::CRA_REG_M, dlhc_mag::DO_15HZ]),
        T::write(
            MAG,
            vec![dlhc_mag::CRA_REG_M, dlhc_mag::TEMP_EN | dlhc_mag::DO_15HZ],
        ),
    ]);
    s.set_temperature_sensor(false).unwrap();
    s.set_temperature_sensor(true).unwrap();
    done(s);
}

#[test]
fn agr_mag_odr_codes_and_waits() {
    let base = agr_mag::COMP_TEMP_EN | agr_mag::MD_CONTINUOUS;
    let mut s = agr_initialised(&[
        T::write(MAG, vec![agr_mag::CFG_REG_A_M, base | agr_mag::ODR_20HZ]),
        T::write(MAG, vec![agr_mag::CFG_REG_A_M, base | agr_mag::ODR_50HZ]),
        T::write(MAG, vec![agr_mag::CFG_REG_A_M, base | agr_mag::ODR_100HZ]),
        T::write(MAG, vec![agr_mag::CFG_REG_A_M, base | agr_mag::ODR_10HZ]),
    ]);
    // Offset cancellation is on: each change waits one new period.
    let mut delay = CheckedDelay::new(&[
        D::delay_us(50_000),
        D::delay_us(20_000),
        D::delay_us(10_000),
        D::delay_us(100_000),
    ]);
    for odr in [MagOdr::Hz20, MagOdr::Hz50, MagOdr::Hz100, MagOdr::Hz10] {
        s.set_mag_odr(&mut delay, odr).unwrap();
    }
    delay.done();
    for odr in [MagOdr::Hz0_75, MagOdr::Hz15, MagOdr::Hz220] {
        assert_eq!(
            s.set_mag_odr(&mut NoopDelay::new(), odr),
            Err(Error::Unsupported {
                chip: Chip::Agr,
                what: "this magnetometer data rate"
            })
        );
    }
    done(s);
}

#[test]
fn dlhc_mag_odr_codes() {
    let cases = [
        (MagOdr::Hz0_75, dlhc_mag::DO_0_75HZ),
        (MagOdr::Hz1_5, dlhc_mag::DO_1_5HZ),
        (MagOdr::Hz3, dlhc_mag::DO_3HZ),
        (MagOdr::Hz7_5, dlhc_mag::DO_7_5HZ),
        (MagOdr::Hz15, dlhc_mag::DO_15HZ),
        (MagOdr::Hz30, dlhc_mag::DO_30HZ),
        (MagOdr::Hz75, dlhc_mag::DO_75HZ),
        (MagOdr::Hz220, dlhc_mag::DO_220HZ),
    ];
    let t: Vec<T> = cases
        .iter()
        .map(|&(_, code)| T::write(MAG, vec![dlhc_mag::CRA_REG_M, dlhc_mag::TEMP_EN | code]))
        .collect();
    let mut s = dlhc_initialised(&t);
    let mut delay = CheckedDelay::new(&[]); // the DLHC documents no magnetometer wait
    for (odr, _) in cases {
        s.set_mag_odr(&mut delay, odr).unwrap();
    }
    for odr in [MagOdr::Hz10, MagOdr::Hz20, MagOdr::Hz50, MagOdr::Hz100] {
        assert!(matches!(
            s.set_mag_odr(&mut delay, odr),
            Err(Error::Unsupported {
                chip: Chip::Dlhc,
                ..
            })
        ));
    }
    delay.done();
    done(s);
}

#[test]
fn agr_mag_modes_with_offset_cancellation() {
    let a = |md| {
        T::write(
            MAG,
            vec![
                agr_mag::CFG_REG_A_M,
                agr_mag::COMP_TEMP_EN | agr_mag::ODR_10HZ | md,
            ],
        )
    };
    let b = |v| T::write(MAG, vec![agr_mag::CFG_REG_B_M, v]);
    let mut s = agr_initialised(&[
        b(agr_mag::OFF_CANC),
        a(agr_mag::MD_IDLE),
        b(agr_mag::OFF_CANC | agr_mag::OFF_CANC_ONE_SHOT),
        a(agr_mag::MD_SINGLE),
        b(agr_mag::OFF_CANC),
        a(agr_mag::MD_CONTINUOUS),
    ]);
    // Idle: no wait. Idle → single: 6.4 ms + 1/ODR. Single → continuous: running already.
    let mut delay = CheckedDelay::new(&[D::delay_us(106_400)]);
    s.set_mag_mode(&mut delay, MagMode::Idle).unwrap();
    s.set_mag_mode(&mut delay, MagMode::Single).unwrap();
    s.set_mag_mode(&mut delay, MagMode::Continuous).unwrap();
    delay.done();
    done(s);
}

#[test]
fn agr_mag_compensation_and_offset_cancellation() {
    let mut s = agr_initialised(&[
        T::write(
            MAG,
            vec![
                agr_mag::CFG_REG_A_M,
                agr_mag::ODR_10HZ | agr_mag::MD_CONTINUOUS,
            ],
        ),
        T::write(MAG, vec![agr_mag::CFG_REG_B_M, 0x00]),
        T::write(MAG, vec![agr_mag::CFG_REG_B_M, agr_mag::OFF_CANC]),
        T::write(
            MAG,
            vec![
                agr_mag::CFG_REG_A_M,
                agr_mag::COMP_TEMP_EN | agr_mag::ODR_10HZ,
            ],
        ),
    ]);
    s.set_mag_temperature_compensation(false).unwrap();
    s.set_mag_offset_cancellation(false).unwrap();
    s.set_mag_offset_cancellation(true).unwrap();
    s.set_mag_temperature_compensation(true).unwrap();
    assert!(matches!(
        s.set_mag_gain(MagGain::Gauss4_0),
        Err(Error::Unsupported {
            chip: Chip::Agr,
            ..
        })
    ));
    done(s);
}

#[test]
fn dlhc_mag_modes_and_gains() {
    let mut t = vec![
        T::write(MAG, vec![dlhc_mag::MR_REG_M, dlhc_mag::MD_SINGLE]),
        T::write(MAG, vec![dlhc_mag::MR_REG_M, dlhc_mag::MD_SLEEP]),
        T::write(MAG, vec![dlhc_mag::MR_REG_M, dlhc_mag::MD_CONTINUOUS]),
    ];
    t.extend(
        DLHC_GAINS
            .iter()
            .rev()
            .map(|&(gn, _, _)| T::write(MAG, vec![dlhc_mag::CRB_REG_M, gn])),
    );
    let mut s = dlhc_initialised(&t);
    let mut delay = CheckedDelay::new(&[]);
    s.set_mag_mode(&mut delay, MagMode::Single).unwrap();
    s.set_mag_mode(&mut delay, MagMode::Idle).unwrap();
    s.set_mag_mode(&mut delay, MagMode::Continuous).unwrap();
    delay.done();
    let gains = [
        MagGain::Gauss1_3,
        MagGain::Gauss1_9,
        MagGain::Gauss2_5,
        MagGain::Gauss4_0,
        MagGain::Gauss4_7,
        MagGain::Gauss5_6,
        MagGain::Gauss8_1,
    ];
    for (gain, &(_, xy, z)) in gains.iter().zip(DLHC_GAINS.iter()).rev() {
        s.set_mag_gain(*gain).unwrap();
        assert_eq!(gain.lsb_per_gauss(), (xy, z));
        let nt = s.mag_sensitivity_nt_per_lsb();
        assert_eq!(
            nt,
            [
                100_000.0 / xy as f32,
                100_000.0 / xy as f32,
                100_000.0 / z as f32
            ]
        );
    }
    for r in [
        s.set_mag_temperature_compensation(true),
        s.set_mag_offset_cancellation(true),
        s.set_mag_hard_iron_offset([1, 2, 3]),
    ] {
        assert!(matches!(
            r,
            Err(Error::Unsupported {
                chip: Chip::Dlhc,
                ..
            })
        ));
    }
    assert!(matches!(
        s.read_mag_hard_iron_offset(),
        Err(Error::Unsupported {
            chip: Chip::Dlhc,
            ..
        })
    ));
    done(s);
}

#[test]
fn agr_hard_iron_offset_registers() {
    // Little-endian X, Y, Z from OFFSET_X_REG_L_M; the magnetometer address auto-increments.
    let mut s = agr(&[
        T::write(
            MAG,
            vec![
                agr_mag::OFFSET_X_REG_L_M,
                0x34,
                0x12,
                0xFF,
                0xFF,
                0x00,
                0x80,
            ],
        ),
        T::write_read(
            MAG,
            vec![agr_mag::OFFSET_X_REG_L_M],
            vec![0x34, 0x12, 0xFF, 0xFF, 0x00, 0x80],
        ),
    ]);
    s.set_mag_hard_iron_offset([0x1234, -1, i16::MIN]).unwrap();
    assert_eq!(
        s.read_mag_hard_iron_offset().unwrap(),
        [0x1234, -1, i16::MIN]
    );
    done(s);
}

#[test]
fn configure_writes_every_shadowed_register() {
    let mut config = Config::default_for(Chip::Agr);
    config.accel_mode = AccelMode::LowPower;
    config.accel_odr = AccelOdr::Hz5376LowPower;
    config.accel_scale = AccelScale::G16;
    config.mag_odr = MagOdr::Hz100;
    config.mag_mode = MagMode::Single;
    let mut s = agr_initialised(&[
        ctrl4(acc::BDU | acc::FS_16G),
        T::write(ACC, vec![acc::TEMP_CFG_REG_A, acc::TEMP_EN]),
        ctrl1(acc::ODR_1344HZ_5376HZ_LP | acc::LPEN | ALL_AXES),
        T::write(MAG, vec![agr_mag::CFG_REG_C_M, agr_mag::BDU]),
        T::write(
            MAG,
            vec![
                agr_mag::CFG_REG_B_M,
                agr_mag::OFF_CANC | agr_mag::OFF_CANC_ONE_SHOT,
            ],
        ),
        T::write(
            MAG,
            vec![
                agr_mag::CFG_REG_A_M,
                agr_mag::COMP_TEMP_EN | agr_mag::ODR_100HZ | agr_mag::MD_SINGLE,
            ],
        ),
    ]);
    // Accel HR → LP: 1/ODR at 5.376 kHz = 187 µs; mag: rate change with offset cancellation
    // 1/ODR = 10 ms. The longer is waited.
    let mut delay = CheckedDelay::new(&[D::delay_us(10_000)]);
    s.configure(&mut delay, config).unwrap();
    delay.done();
    assert_eq!(*s.config(), config);
    assert_eq!(s.accel_sensitivity().micro_g_per_lsb(), AGR_ACCEL_UG[2][3]);

    let mut bad = config;
    bad.mag_odr = MagOdr::Hz15;
    assert!(matches!(
        s.configure(&mut NoopDelay::new(), bad),
        Err(Error::Unsupported { .. })
    ));
    assert_eq!(
        *s.config(),
        config,
        "a refused configuration changes nothing"
    );
    done(s);
}
