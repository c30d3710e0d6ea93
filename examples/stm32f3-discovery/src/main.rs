//! Heading on an STM32F3DISCOVERY: the on-board LSM303 (DLHC on early boards, AGR on board
//! revision E and later) through `lsm303-driver`, calibrated and tilt-compensated by
//! `ecompass-core`, printed with defmt over RTT (`probe-rs run` shows it).
//!
//! The calibration in `calibration.rs` is what `ecompass-cli export --format rust` writes for
//! `data/calibration.json` (an LSM303AGR); replace both with your own board's (README.md). A
//! calibration holds one chip's counts, so on a board with the other chip this prints the
//! raw readings and asks for a calibration instead of printing wrong headings.
#![no_std]
#![no_main]

mod bus;
mod calibration;

use cortex_m_rt::entry;
use defmt::{error, info, warn};
use defmt_rtt as _;
use ecompass_core::{AxisMap, Compass};
use embedded_hal::delay::DelayNs;
use lsm303_driver::{AccelMode, AccelOdr, Chip, Lsm303, MagOdr};
use panic_probe as _;
use stm32f3xx_hal::{i2c::I2c, pac, prelude::*};

/// The chip the exported calibration was made with.
const CALIBRATED_CHIP: Chip = Chip::Agr;

/// Core clock set below, for the busy-wait delay.
const SYSCLK_HZ: u32 = 48_000_000;

#[entry]
fn main() -> ! {
    let Some(dp) = pac::Peripherals::take() else {
        halt("the peripherals were already taken")
    };
    let mut flash = dp.FLASH.constrain();
    let mut rcc = dp.RCC.constrain();
    let clocks = rcc
        .cfgr
        .use_hse(8.MHz())
        .sysclk(48.MHz()) // SYSCLK_HZ
        .pclk1(24.MHz())
        .freeze(&mut flash.acr);

    // I2C1 on PB6 (SCL) and PB7 (SDA), alternate function 4: the LSM303's bus on this board.
    let mut gpiob = dp.GPIOB.split(&mut rcc.ahb);
    let scl =
        gpiob
            .pb6
            .into_af_open_drain::<4>(&mut gpiob.moder, &mut gpiob.otyper, &mut gpiob.afrl);
    let sda =
        gpiob
            .pb7
            .into_af_open_drain::<4>(&mut gpiob.moder, &mut gpiob.otyper, &mut gpiob.afrl);
    let Ok(frequency) = 100.kHz().try_into() else {
        halt("100 kHz is not a valid I2C frequency")
    };
    let i2c = bus::Bus(I2c::new(
        dp.I2C1,
        (scl, sda),
        frequency,
        clocks,
        &mut rcc.apb1,
    ));
    let mut delay = CycleDelay;

    let mut sensor = match Lsm303::detect(i2c) {
        Ok(sensor) => sensor,
        Err(e) => {
            error!("no LSM303 on I2C1: {}", defmt::Display2Format(&e));
            halt("check the board")
        }
    };
    let configured = sensor
        .init(&mut delay)
        .and_then(|()| {
            sensor.set_accel_mode_and_odr(&mut delay, AccelMode::HighResolution, AccelOdr::Hz50)
        })
        .and_then(|()| {
            let rate = match sensor.chip() {
                Chip::Agr => MagOdr::Hz50,
                Chip::Dlhc => MagOdr::Hz75,
            };
            sensor.set_mag_odr(&mut delay, rate)
        });
    if let Err(e) = configured {
        error!("sensor set-up failed: {}", defmt::Display2Format(&e));
        halt("check the board")
    }
    let calibrated = sensor.chip() == CALIBRATED_CHIP;
    if !calibrated {
        warn!(
            "this board carries the {}; the calibration is for the {}: printing raw counts (calibrate this board, see README.md)",
            defmt::Display2Format(&sensor.chip()),
            defmt::Display2Format(&CALIBRATED_CHIP)
        );
    }

    let (Ok(accel_axes), Ok(mag_axes)) = (
        AxisMap::parse_mirrored(calibration::ACCEL_AXES),
        AxisMap::parse(calibration::MAG_AXES),
    ) else {
        halt("the exported axis maps do not parse")
    };
    let compass = Compass::new(calibration::CALIBRATION).with_axes(accel_axes, mag_axes);
    info!("{} ready", defmt::Display2Format(&sensor.chip()));

    loop {
        match (sensor.accel_data_ready(), sensor.mag_data_ready()) {
            (Ok(true), Ok(true)) => {}
            (Err(e), _) | (_, Err(e)) => {
                warn!("status read failed: {}", defmt::Display2Format(&e));
                continue;
            }
            _ => continue,
        }
        let sample = match sensor.read_sample() {
            Ok(sample) => sample,
            Err(e) => {
                warn!("read failed: {}", defmt::Display2Format(&e));
                continue;
            }
        };
        if !calibrated {
            info!("accel {} mag {}", sample.accel, sample.mag);
        } else {
            match compass.attitude_from_counts(sample.accel, sample.mag) {
                Ok(a) => info!(
                    "heading {=f32}  roll {=f32}  pitch {=f32}",
                    a.heading_deg(),
                    a.roll_deg(),
                    a.pitch_deg()
                ),
                // Tilted too far, free fall, a magnet nearby...: no heading, and why.
                Err(reason) => info!("no heading: {}", reason.code()),
            }
        }
        delay.delay_ms(100);
    }
}

/// A busy-wait `DelayNs` from the core clock (the HAL's delay implements embedded-hal 0.2
/// only). Waits at least the time asked for.
struct CycleDelay;

impl DelayNs for CycleDelay {
    fn delay_ns(&mut self, ns: u32) {
        let cycles = u64::from(ns) * u64::from(SYSCLK_HZ) / 1_000_000_000 + 1;
        cortex_m::asm::delay(u32::try_from(cycles).unwrap_or(u32::MAX));
    }
}

fn halt(what: &str) -> ! {
    error!("{}", what);
    loop {
        cortex_m::asm::wfi();
    }
}
