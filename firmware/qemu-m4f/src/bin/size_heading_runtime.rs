//! Size probe, heading path with a calibration known only at run time (read from storage, or
//! produced by an on-device fit): as `size-heading`, but the calibration passes through
//! `black_box`, so `Compass::new` (thresholds: sin/cos of the limits and the dip) is compiled
//! instead of folded into constants.
#![no_std]
#![no_main]

use core::hint::black_box;
use cortex_m as _; // the critical-section implementation semihosting needs
use cortex_m_rt::entry;
use ecompass_core::Compass;
use qemu_m4f::probe::{finish, INPUT};
use qemu_m4f::{calibration::CALIBRATION, ACCEL_AXES, MAG_AXES};

#[entry]
fn main() -> ! {
    let (accel, mag) = black_box(INPUT);
    let compass = Compass::new(black_box(CALIBRATION)).with_axes(ACCEL_AXES, MAG_AXES);
    let bits = match compass.attitude_from_counts(accel, mag) {
        Ok(a) => a.roll.to_bits() ^ a.pitch.to_bits() ^ a.heading.to_bits(),
        Err(_) => 1,
    };
    finish(black_box(bits))
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    qemu_m4f::exit(false)
}
