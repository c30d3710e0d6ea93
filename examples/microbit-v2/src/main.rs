//! Heading on a BBC micro:bit v2: the on-board LSM303AGR through `lsm303-driver`, calibrated
//! and tilt-compensated by `ecompass-core`, printed over RTT (`probe-rs run` shows it).
//!
//! The calibration in `calibration.rs` is what `ecompass-cli export --format rust` writes for
//! `data/calibration.json`; replace both with your own board's (see README.md).
#![no_std]
#![no_main]

mod calibration;

use cortex_m_rt::entry;
use ecompass_core::{AxisMap, Compass};
use embedded_hal::delay::DelayNs;
use lsm303_driver::{AccelMode, AccelOdr, Chip, Lsm303, MagOdr};
use microbit::hal::twim::{self, Twim};
use microbit::hal::Timer;
use microbit::pac::twim0::frequency::FREQUENCY_A;
use microbit::Board;
use panic_rtt_target as _;
use rtt_target::{rprintln, rtt_init_print};

#[entry]
fn main() -> ! {
    rtt_init_print!();
    let Some(board) = Board::take() else {
        halt("the board peripherals were already taken")
    };
    // The internal I2C bus (P0.08 SCL, P0.16 SDA) carries the LSM303AGR.
    let i2c = Twim::new(
        board.TWIM0,
        twim::Pins::from(board.i2c_internal),
        FREQUENCY_A::K100,
    );
    let mut delay = Timer::new(board.TIMER0);

    let mut sensor = match Lsm303::detect(i2c) {
        Ok(sensor) if sensor.chip() == Chip::Agr => sensor,
        Ok(sensor) => halt_with("expected the LSM303AGR, found", sensor.chip()),
        Err(e) => halt_with("no LSM303 on the internal I2C bus", e),
    };
    let configured = sensor
        .init(&mut delay)
        .and_then(|()| {
            sensor.set_accel_mode_and_odr(&mut delay, AccelMode::HighResolution, AccelOdr::Hz50)
        })
        .and_then(|()| sensor.set_mag_odr(&mut delay, MagOdr::Hz50));
    if let Err(e) = configured {
        halt_with("sensor set-up failed", e);
    }

    let (Ok(accel_axes), Ok(mag_axes)) = (
        AxisMap::parse_mirrored(calibration::ACCEL_AXES),
        AxisMap::parse(calibration::MAG_AXES),
    ) else {
        halt("the exported axis maps do not parse")
    };
    let compass = Compass::new(calibration::CALIBRATION).with_axes(accel_axes, mag_axes);
    rprintln!("{} ready: heading, roll, pitch in degrees", sensor.chip());

    loop {
        match (sensor.accel_data_ready(), sensor.mag_data_ready()) {
            (Ok(true), Ok(true)) => {}
            (Err(e), _) | (_, Err(e)) => {
                rprintln!("status read failed: {}", e);
                continue;
            }
            _ => continue,
        }
        let sample = match sensor.read_sample() {
            Ok(sample) => sample,
            Err(e) => {
                rprintln!("read failed: {}", e);
                continue;
            }
        };
        match compass.attitude_from_counts(sample.accel, sample.mag) {
            Ok(a) => rprintln!(
                "heading {:6.1}  roll {:6.1}  pitch {:6.1}",
                a.heading_deg(),
                a.roll_deg(),
                a.pitch_deg()
            ),
            // Tilted too far, free fall, a magnet nearby...: no heading, and why.
            Err(reason) => rprintln!("no heading: {}", reason.code()),
        }
        delay.delay_ms(100);
    }
}

fn halt_with(what: &str, detail: impl core::fmt::Display) -> ! {
    rprintln!("{}: {}", what, detail);
    loop {
        cortex_m::asm::wfi();
    }
}

fn halt(what: &str) -> ! {
    rprintln!("{}", what);
    loop {
        cortex_m::asm::wfi();
    }
}
