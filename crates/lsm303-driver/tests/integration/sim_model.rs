//! The register model: driver + model round trips for both chips, every resolution mode and
//! full scale, DLHC X, Z, Y order, negative values, saturation, data-ready, overrun, single
//! mode, hard-iron offsets, self-test and fault injection.
#![cfg(feature = "sim")]

use std::cell::RefCell;
use std::rc::Rc;

use crate::common::*;
use embedded_hal::i2c::{ErrorKind, I2c, NoAcknowledgeSource};
use lsm303_driver::sim::{Constant, NoDelay, SimulatedLsm303, VectorSource};
use lsm303_driver::{
    AccelMode, AccelOdr, AccelScale, Chip, Device, Error, Lsm303, MagGain, MagMode, MagOdr,
};

/// A source the test can change while the driver owns the model.
#[derive(Clone, Default)]
struct Shared(Rc<RefCell<Constant>>);

impl Shared {
    fn set_accel(&self, mg: [f32; 3]) {
        self.0.borrow_mut().accel_mg = mg;
    }
    fn set_mag(&self, nt: [f32; 3]) {
        self.0.borrow_mut().mag_nt = nt;
    }
    fn set_temperature(&self, c: f32) {
        self.0.borrow_mut().temperature_c = c;
    }
}

impl VectorSource for Shared {
    fn accel_mg(&mut self) -> [f32; 3] {
        self.0.borrow().accel_mg
    }
    fn mag_nt(&mut self) -> [f32; 3] {
        self.0.borrow().mag_nt
    }
    fn temperature_c(&mut self) -> f32 {
        self.0.borrow().temperature_c
    }
}

fn driver(chip: Chip) -> (Lsm303<SimulatedLsm303<Shared>>, Shared) {
    let source = Shared::default();
    let sim = SimulatedLsm303::new(chip, source.clone());
    let mut sensor = Lsm303::detect(sim).unwrap();
    assert_eq!(sensor.chip(), chip);
    sensor.init(&mut NoDelay).unwrap();
    (sensor, source)
}

const MODES: [(AccelMode, usize, i16, i16); 3] = [
    (AccelMode::HighResolution, 0, -2048, 2047),
    (AccelMode::Normal, 1, -512, 511),
    (AccelMode::LowPower, 2, -128, 127),
];
const SCALES: [(AccelScale, usize, f32); 4] = [
    (AccelScale::G2, 0, 2000.0),
    (AccelScale::G4, 1, 4000.0),
    (AccelScale::G8, 2, 8000.0),
    (AccelScale::G16, 3, 16000.0),
];

#[test]
fn accel_round_trips_in_every_mode_and_full_scale() {
    for chip in [Chip::Agr, Chip::Dlhc] {
        let (mut s, source) = driver(chip);
        let table = if chip == Chip::Agr {
            AGR_ACCEL_UG
        } else {
            DLHC_ACCEL_UG
        };
        for (mode, m, lo, hi) in MODES {
            s.set_accel_mode_and_odr(&mut NoDelay, mode, AccelOdr::Hz100)
                .unwrap();
            for (scale, f, _) in SCALES {
                s.set_accel_scale(scale).unwrap();
                let ug = table[m][f] as f32;
                for counts in [
                    [0, 1, -1],
                    [hi, lo, 7],
                    [-100, 100, -(hi / 3)],
                    [lo + 1, hi - 1, 0],
                ] {
                    source.set_accel(counts.map(|c| c as f32 * ug / 1000.0));
                    assert_eq!(
                        s.read_accel_raw().unwrap(),
                        counts,
                        "{chip:?} {mode:?} {scale:?}"
                    );
                    let mg = s.read_accel_mg().unwrap();
                    for (v, c) in mg.iter().zip(counts) {
                        assert!((v - c as f32 * ug / 1000.0).abs() <= 1e-3 * v.abs().max(1.0));
                    }
                }
                // Beyond the full scale the output saturates at the mode's range.
                source.set_accel([1e6, -1e6, 0.0]);
                assert_eq!(
                    s.read_accel_raw().unwrap(),
                    [hi, lo, 0],
                    "{chip:?} {mode:?} {scale:?}"
                );
            }
        }
        assert_eq!(s.destroy().protocol_violations(), 0);
    }
}

#[test]
fn gravity_reads_one_g_at_every_scale() {
    let (mut s, source) = driver(Chip::Agr);
    source.set_accel([0.0, 0.0, 1000.0]);
    for (scale, _, _) in SCALES {
        s.set_accel_scale(scale).unwrap();
        let z = s.read_accel_mg().unwrap()[2];
        let lsb = s.accel_sensitivity_mg_per_lsb();
        assert!((z - 1000.0).abs() <= lsb / 2.0 + 1e-3, "{scale:?}: {z}");
    }
}

#[test]
fn dlhc_mag_round_trips_at_every_gain_in_x_y_z_order() {
    let (mut s, source) = driver(Chip::Dlhc);
    let gains = [
        MagGain::Gauss1_3,
        MagGain::Gauss1_9,
        MagGain::Gauss2_5,
        MagGain::Gauss4_0,
        MagGain::Gauss4_7,
        MagGain::Gauss5_6,
        MagGain::Gauss8_1,
    ];
    for (gain, &(_, xy, z)) in gains.iter().zip(DLHC_GAINS.iter()) {
        s.set_mag_gain(*gain).unwrap();
        let to_nt = |c: i16, lsb: u16| c as f32 * 100_000.0 / lsb as f32;
        for counts in [
            [1, 2, 3],
            [-2048, 2047, -1],
            [300, -400, 500],
            [0, -7, 2047],
        ] {
            let [x, y, zc] = counts;
            source.set_mag([to_nt(x, xy), to_nt(y, xy), to_nt(zc, z)]);
            assert_eq!(s.read_mag_raw().unwrap(), counts, "{gain:?}");
        }
        // The registers hold X, Z, Y big-endian.
        let sim_regs: Vec<u8> = {
            let sim = s.destroy();
            let regs = (dlhc_mag::OUT_X_H_M..dlhc_mag::OUT_X_H_M + 6)
                .map(|r| sim.register(Device::Magnetometer, r))
                .collect();
            s = Lsm303::new_dlhc(sim);
            s.init(&mut NoDelay).unwrap();
            s.set_mag_gain(*gain).unwrap();
            regs
        };
        assert_eq!(
            sim_regs,
            [0x00, 0x00, 0x07, 0xFF, 0xFF, 0xF9],
            "X 0, Z 2047, Y -7"
        );
        // Out of range: overflow, reported as an error.
        source.set_mag([0.0, 3.0 * 100_000.0 * 2048.0 / xy as f32, 0.0]);
        assert_eq!(s.read_mag_raw(), Err(Error::MagOverflow), "{gain:?}");
    }
}

#[test]
fn agr_mag_round_trips_and_saturates() {
    let (mut s, source) = driver(Chip::Agr);
    for counts in [[1, -1, 0], [32767, -32768, 12345], [-300, 400, -500]] {
        source.set_mag(counts.map(|c| c as f32 * AGR_MAG_NT_PER_LSB));
        assert_eq!(s.read_mag_raw().unwrap(), counts);
        assert_eq!(s.read_mag_nt().unwrap(), counts.map(|c| c as f32 * 150.0));
    }
    source.set_mag([1e9, -1e9, 0.0]);
    assert_eq!(s.read_mag_raw().unwrap(), [32767, -32768, 0]);
}

#[test]
fn agr_hard_iron_offsets_are_subtracted_by_the_chip() {
    let (mut s, source) = driver(Chip::Agr);
    s.set_mag_hard_iron_offset([100, -100, 7]).unwrap();
    assert_eq!(s.read_mag_hard_iron_offset().unwrap(), [100, -100, 7]);
    source.set_mag([150.0 * 1000.0, 150.0 * 1000.0, 0.0]);
    assert_eq!(s.read_mag_raw().unwrap(), [900, 1100, -7]);
}

#[test]
fn data_ready_follows_conversions_and_read_out() {
    let (s, _source) = driver(Chip::Agr);
    let mut sim = s.destroy();
    // Two not-ready polls before each new sample.
    sim.set_ready_after_polls(2);
    let mut s = Lsm303::new_agr(sim);
    s.init(&mut NoDelay).unwrap();
    for _ in 0..3 {
        assert!(!s.accel_data_ready().unwrap());
        assert!(!s.accel_data_ready().unwrap());
        assert!(s.accel_data_ready().unwrap());
        assert!(s.accel_data_ready().unwrap(), "stays set until read");
        s.read_accel_raw().unwrap();
    }
    let sim = s.destroy();
    assert_eq!(sim.samples_consumed().accel, 3);
    assert_eq!(sim.samples_consumed().mag, 0);
}

#[test]
fn overrun_is_flagged_and_cleared_by_reading() {
    let (s, _source) = driver(Chip::Dlhc);
    let mut sim = s.destroy();
    sim.elapse(3);
    let mut s = Lsm303::new_dlhc(sim);
    s.init(&mut NoDelay).unwrap();
    // init reconfigured the registers, not the conversion state: still pending and overrun.
    assert_eq!(
        s.accel_status().unwrap(),
        lsm303_driver::DataStatus {
            ready: true,
            overrun: true
        }
    );
    assert!(s.mag_data_ready().unwrap());
    s.read_sample().unwrap();
    let sim = s.destroy();
    assert_eq!(sim.samples_consumed().accel, 3);
    assert_eq!(sim.samples_consumed().mag, 3);
    let mut s = Lsm303::new_dlhc(sim);
    s.init(&mut NoDelay).unwrap();
    let status = s.accel_status().unwrap();
    assert!(!status.overrun);
}

#[test]
fn single_mode_converts_once_then_idles() {
    for chip in [Chip::Agr, Chip::Dlhc] {
        let (mut s, _source) = driver(chip);
        s.set_mag_mode(&mut NoDelay, MagMode::Idle).unwrap();
        s.read_mag_raw().unwrap(); // idle: last data, no conversion
        s.set_mag_mode(&mut NoDelay, MagMode::Single).unwrap();
        assert!(s.mag_data_ready().unwrap());
        s.read_mag_raw().unwrap();
        assert!(
            !s.mag_data_ready().unwrap(),
            "{chip:?}: back to idle after one conversion"
        );
        let sim = s.destroy();
        assert_eq!(sim.samples_consumed().mag, 1, "{chip:?}");
        let mode_reg = if chip == Chip::Agr {
            agr_mag::CFG_REG_A_M
        } else {
            dlhc_mag::MR_REG_M
        };
        assert_eq!(sim.register(Device::Magnetometer, mode_reg) & 0b11, 0b11);
    }
}

#[test]
fn mag_data_rates_and_modes_are_accepted_by_the_model() {
    let (mut s, source) = driver(Chip::Agr);
    source.set_mag([1500.0, 0.0, 0.0]);
    for odr in [MagOdr::Hz10, MagOdr::Hz20, MagOdr::Hz50, MagOdr::Hz100] {
        s.set_mag_odr(&mut NoDelay, odr).unwrap();
        assert_eq!(s.read_mag_raw().unwrap(), [10, 0, 0]);
    }
    s.set_mag_offset_cancellation(false).unwrap();
    s.set_mag_temperature_compensation(false).unwrap();
    assert_eq!(s.destroy().protocol_violations(), 0);
}

#[test]
fn temperature_round_trips() {
    let (mut s, source) = driver(Chip::Agr);
    source.set_temperature(30.5);
    let t = s.read_sample().unwrap().temperature.unwrap();
    assert_eq!(t.degrees_celsius(), Some(30.5));
    // Low-power mode: 8-bit temperature, whole degrees.
    s.set_accel_mode_and_odr(&mut NoDelay, AccelMode::LowPower, AccelOdr::Hz100)
        .unwrap();
    source.set_temperature(19.75);
    let t = s.read_sample().unwrap().temperature.unwrap();
    assert_eq!(t.degrees_celsius(), Some(19.0));

    let (mut s, source) = driver(Chip::Dlhc);
    source.set_temperature(25.0 - 3.125);
    let t = s.read_sample().unwrap().temperature.unwrap();
    assert_eq!(t.relative_celsius(), -3.125);
    assert_eq!(t.degrees_celsius(), None);
}

#[test]
fn agr_self_tests_pass_on_the_model_and_fail_without_response() {
    let (mut s, source) = driver(Chip::Agr);
    source.set_accel([0.0, 0.0, 1000.0]);
    source.set_mag([20_000.0, 0.0, -40_000.0]);
    let before = *s.config();
    let a = s.accel_self_test(&mut NoDelay).unwrap();
    assert!(a.passed, "{a:?}");
    let m = s.mag_self_test(&mut NoDelay).unwrap();
    assert!(m.passed, "{m:?}");
    assert_eq!(*s.config(), before);

    let mut sim = s.destroy();
    sim.set_self_test_response([0.0; 3], [0.0; 3]);
    let mut s = Lsm303::new_agr(sim);
    s.init(&mut NoDelay).unwrap();
    assert!(!s.accel_self_test(&mut NoDelay).unwrap().passed);
    assert!(!s.mag_self_test(&mut NoDelay).unwrap().passed);
    assert_eq!(s.destroy().protocol_violations(), 0);
}

#[test]
fn injected_faults_reach_the_caller_with_their_kind() {
    let (s, _source) = driver(Chip::Agr);
    let mut sim = s.destroy();
    let kinds = [
        ErrorKind::NoAcknowledge(NoAcknowledgeSource::Data),
        ErrorKind::ArbitrationLoss,
        ErrorKind::Other,
    ];
    let mut s = Lsm303::new_agr(sim.clone());
    for kind in kinds {
        sim = s.destroy();
        sim.fail_next(2, kind);
        assert_eq!(sim.pending_faults(), 2);
        s = Lsm303::new_agr(sim);
        assert_eq!(s.read_accel_raw(), Err(Error::Bus(kind)));
        assert_eq!(s.read_mag_raw(), Err(Error::Bus(kind)));
        s.read_accel_raw().unwrap();
    }
    let sim = s.destroy();
    assert_eq!(sim.pending_faults(), 0);
    assert!(sim.transactions() > 0);
}

#[test]
fn absent_devices_nack_and_detection_says_which() {
    let mut sim = SimulatedLsm303::agr(Constant::default());
    sim.set_present(Device::Accelerometer, false);
    assert_eq!(
        Lsm303::probe(&mut sim),
        Err(Error::NotFound {
            device: Device::Accelerometer
        })
    );
    sim.set_present(Device::Magnetometer, false);
    assert_eq!(
        Lsm303::probe(&mut sim),
        Err(Error::NotFound {
            device: Device::Magnetometer
        })
    );
    let mut buf = [0u8];
    assert_eq!(
        sim.write_read(0x42, &[0], &mut buf),
        Err(ErrorKind::NoAcknowledge(NoAcknowledgeSource::Address))
    );
}

#[test]
fn accelerometer_needs_bit_7_for_auto_increment() {
    let (s, source) = driver(Chip::Agr);
    source.set_accel([0.98, 0.0, 0.0]); // X = 1 count at 0.98 mg/LSB
    let mut sim = s.destroy();
    let mut buf = [0u8; 6];
    sim.write_read(ACC, &[acc::OUT_X_L_A], &mut buf).unwrap();
    assert_eq!(
        buf, [buf[0]; 6],
        "without SUB(7) the same register is read six times"
    );
    assert_eq!(buf[0], 0x10, "X = 1 count, left-justified at 12 bits");
    sim.write_read(ACC, &[acc::OUT_X_L_A | MULTI], &mut buf)
        .unwrap();
    assert_eq!(buf, [0x10, 0x00, 0, 0, 0, 0]);
    // The magnetometer increments without it.
    sim.write_read(MAG, &[agr_mag::WHO_AM_I_M], &mut buf[..1])
        .unwrap();
    assert_eq!(buf[0], agr_mag::WHO_AM_I_M_VALUE);
}

#[test]
fn writes_to_read_only_registers_are_counted_and_ignored() {
    let mut sim = SimulatedLsm303::dlhc(Constant::default());
    sim.write(MAG, &[dlhc_mag::IRA_REG_M, 0x00]).unwrap();
    sim.write(ACC, &[acc::STATUS_REG_A, 0xFF]).unwrap();
    assert_eq!(sim.protocol_violations(), 2);
    assert_eq!(
        sim.register(Device::Magnetometer, dlhc_mag::IRA_REG_M),
        dlhc_mag::IRA_VALUE
    );
    // Reset values.
    assert_eq!(sim.register(Device::Accelerometer, acc::CTRL_REG1_A), 0x07);
    assert_eq!(
        sim.register(Device::Magnetometer, dlhc_mag::CRA_REG_M),
        0x10
    );
    assert_eq!(
        sim.register(Device::Magnetometer, dlhc_mag::CRB_REG_M),
        0x20
    );
    assert_eq!(sim.register(Device::Magnetometer, dlhc_mag::MR_REG_M), 0x03);
    let agr = SimulatedLsm303::agr(Constant::default());
    assert_eq!(
        agr.register(Device::Magnetometer, agr_mag::CFG_REG_A_M),
        0x03
    );
    assert_eq!(agr.register(Device::Accelerometer, acc::WHO_AM_I_A), 0x33);
}

#[test]
fn init_leaves_the_documented_register_values() {
    let (s, _) = driver(Chip::Agr);
    let sim = s.destroy();
    let r = |d, a| sim.register(d, a);
    assert_eq!(
        r(Device::Accelerometer, acc::CTRL_REG1_A),
        acc::ODR_100HZ | ALL_AXES
    );
    assert_eq!(
        r(Device::Accelerometer, acc::CTRL_REG4_A),
        acc::BDU | acc::HR
    );
    assert_eq!(r(Device::Accelerometer, acc::TEMP_CFG_REG_A), acc::TEMP_EN);
    assert_eq!(
        r(Device::Magnetometer, agr_mag::CFG_REG_A_M),
        agr_mag::COMP_TEMP_EN
    );
    assert_eq!(
        r(Device::Magnetometer, agr_mag::CFG_REG_B_M),
        agr_mag::OFF_CANC
    );
    assert_eq!(r(Device::Magnetometer, agr_mag::CFG_REG_C_M), agr_mag::BDU);
    assert_eq!(sim.protocol_violations(), 0);
}
