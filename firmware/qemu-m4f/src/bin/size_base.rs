//! Size probe, baseline: the start-up, input, output and exit of `size-heading`, without the
//! core. `size-heading` minus this is the flash and RAM the core's heading path adds.
#![no_std]
#![no_main]

use core::hint::black_box;
use cortex_m as _; // the critical-section implementation semihosting needs
use cortex_m_rt::entry;
use qemu_m4f::probe::{finish, INPUT};

#[entry]
fn main() -> ! {
    let (accel, mag) = black_box(INPUT);
    // Stand-in for the compass: something of the input reaches the output.
    let bits = (accel[0] as u32) ^ (mag[2] as u32);
    finish(black_box(bits))
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    qemu_m4f::exit(false)
}
