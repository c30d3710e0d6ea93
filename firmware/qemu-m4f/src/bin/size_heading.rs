//! Size probe, heading path: `size-base` plus the exported calibration, the axis maps parsed
//! as constants, `Compass::new` and `Compass::attitude_from_counts` (f32).
#![no_std]
#![no_main]

use core::hint::black_box;
use cortex_m as _; // the critical-section implementation semihosting needs
use cortex_m_rt::entry;
use qemu_m4f::probe::{finish, INPUT};

#[entry]
fn main() -> ! {
    let (accel, mag) = black_box(INPUT);
    let bits = match qemu_m4f::compass().attitude_from_counts(accel, mag) {
        Ok(a) => a.roll.to_bits() ^ a.pitch.to_bits() ^ a.heading.to_bits(),
        Err(_) => 1,
    };
    finish(black_box(bits))
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    qemu_m4f::exit(false)
}
