//! Size probe, heading path + calibrator: `size-heading-runtime` with the calibration produced on
//! the device by the streaming `fit::session::Calibrator<f32, CAPACITY>`, its samples pushed one
//! at a time, then `finish`. The session here is a few samples behind `black_box`, so the probe
//! holds the calibrator's code, not the test data.
#![no_std]
#![no_main]

use core::hint::black_box;
use cortex_m as _; // the critical-section implementation semihosting needs
use cortex_m_rt::entry;
use ecompass_core::Compass;
use qemu_m4f::fit::{run, RawSample};
use qemu_m4f::probe::{finish, INPUT};
use qemu_m4f::{ACCEL_AXES, MAG_AXES};

static SESSION: [RawSample; 2] = [
    RawSample {
        accel: [-478, -339, 902],
        mag: [297, 257, -131],
        position: 1,
    },
    RawSample {
        accel: [12, 30, -1020],
        mag: [-120, 80, 310],
        position: 0,
    },
];

#[entry]
fn main() -> ! {
    let (accel, mag) = black_box(INPUT);
    let bits = match run(black_box(&SESSION[..]), 25.0) {
        Ok(report) => {
            let compass = Compass::new(report.calibration).with_axes(ACCEL_AXES, MAG_AXES);
            match compass.attitude_from_counts(accel, mag) {
                Ok(a) => a.roll.to_bits() ^ a.pitch.to_bits() ^ a.heading.to_bits(),
                Err(_) => 1,
            }
        }
        Err(_) => 2,
    };
    finish(black_box(bits))
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    qemu_m4f::exit(false)
}
