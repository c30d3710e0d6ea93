//! Shared pieces of the firmware binaries: the embedded data, the host-comparable encoding of a
//! compass result, semihosting text output without `core::fmt`, and SysTick instruction counting
//! under QEMU `-icount shift=0`.
#![no_std]

use cortex_m::peripheral::syst::SystClkSource;
use cortex_m::peripheral::SYST;
use cortex_m_semihosting::{debug, hio};
use ecompass_core::{Attitude, AxisMap, Compass, Invalid, Real};

/// Text to the host's stdout through semihosting. Integer formatting is done by hand so that the
/// binaries do not pull in `core::fmt`'s float and padding machinery.
pub struct Out {
    stream: Option<hio::HostStream>,
}

impl Out {
    /// Opens the host's stdout (output is dropped when no debugger/QEMU answers).
    pub fn new() -> Self {
        Out {
            stream: hio::hstdout().ok(),
        }
    }

    /// Writes text.
    pub fn str(&mut self, s: &str) -> &mut Self {
        if let Some(stream) = self.stream.as_mut() {
            // Output is best effort: a failed write must not change the test's verdict.
            let _ = stream.write_all(s.as_bytes());
        }
        self
    }

    /// Writes an unsigned decimal.
    pub fn u32(&mut self, mut v: u32) -> &mut Self {
        let mut buf = [0u8; 10];
        let mut i = buf.len();
        loop {
            i -= 1;
            buf[i] = b'0' + (v % 10) as u8;
            v /= 10;
            if v == 0 {
                break;
            }
        }
        self.bytes(&buf[i..])
    }

    /// Writes a signed decimal.
    pub fn i32(&mut self, v: i32) -> &mut Self {
        if v < 0 {
            self.str("-");
        }
        self.u32(v.unsigned_abs())
    }

    /// Writes `v / 100` with two decimals (`v` in hundredths).
    pub fn centi(&mut self, v: u32) -> &mut Self {
        self.u32(v / 100).str(".");
        if v % 100 < 10 {
            self.str("0");
        }
        self.u32(v % 100)
    }

    /// Writes `0x` and eight hex digits.
    pub fn hex(&mut self, v: u32) -> &mut Self {
        let mut buf = *b"0x00000000";
        for (k, b) in buf[2..].iter_mut().enumerate() {
            let nibble = (v >> (28 - 4 * k)) & 0xF;
            *b = if nibble < 10 {
                b'0' + nibble as u8
            } else {
                b'a' + (nibble - 10) as u8
            };
        }
        self.bytes(&buf)
    }

    fn bytes(&mut self, b: &[u8]) -> &mut Self {
        if let Some(stream) = self.stream.as_mut() {
            let _ = stream.write_all(b);
        }
        self
    }
}

impl Default for Out {
    fn default() -> Self {
        Self::new()
    }
}

/// SysTick as a free-running 24-bit down-counter on the core clock.
///
/// On QEMU's mps2-an386 the core clock is 25 MHz, and with `-icount shift=0` every instruction
/// advances virtual time by 1 ns, so one SysTick tick is exactly 40 instructions.
pub struct Ticks {
    _syst: SYST,
}

/// Instructions per SysTick tick under `-icount shift=0` on mps2-an386 (40 ns at 25 MHz).
pub const INSTRUCTIONS_PER_TICK: u32 = 40;

impl Ticks {
    /// Starts SysTick: core clock, reload 2²⁴ − 1, no interrupt.
    pub fn start(mut syst: SYST) -> Self {
        syst.disable_interrupt();
        syst.set_clock_source(SystClkSource::Core);
        syst.set_reload(0x00FF_FFFF);
        syst.clear_current();
        syst.enable_counter();
        Ticks { _syst: syst }
    }

    /// Ticks spent in `f` (modulo 2²⁴: keep `f` under about 6.7·10⁸ instructions).
    #[inline(never)]
    pub fn measure<F: FnOnce()>(&self, f: F) -> u32 {
        let start = SYST::get_current();
        f();
        let end = SYST::get_current();
        start.wrapping_sub(end) & 0x00FF_FFFF
    }
}

/// The embedded calibration, exactly as `ecompass-cli export --format rust` wrote it.
#[rustfmt::skip] // generated: compared byte for byte with the exporter's output
#[path = "generated/calibration.rs"]
pub mod calibration;

/// Raw readings and the host's results for them.
#[rustfmt::skip] // generated: compared byte for byte with the generator's output
#[path = "generated/heading_cases.rs"]
pub mod heading_cases;

/// On-device calibration: the stored session, the fits, the stack they use.
#[cfg(feature = "fit")]
pub mod fit;

/// One raw reading (chip axes, counts) and what the host computed for it.
pub struct HeadingCase {
    /// Accelerometer counts, chip axes.
    pub accel: [i16; 3],
    /// Magnetometer counts, chip axes.
    pub mag: [i16; 3],
    /// Status: 0 ok, then the reasons in [`CODES`] order.
    pub code: u8,
    /// The host's `Compass<f32>` numbers (see [`encode`]).
    pub host_f32: [f32; 3],
    /// The host's `Compass<f64>` numbers.
    pub host_f64: [f64; 3],
}

/// Status names, indexed by [`HeadingCase::code`] (as in the CLI's `status` column).
pub const CODES: [&str; 7] = [
    "ok",
    "non_finite",
    "acceleration",
    "near_vertical",
    "no_horizontal_field",
    "field_strength",
    "dip",
];

/// A compass result as (code, three numbers), the way the host generator encodes it:
/// ok → roll, pitch, heading; magnetic reasons → roll, pitch and the reason's number (ratio,
/// dip, or 0); acceleration → |A|; near vertical → pitch in the second slot.
pub fn encode(result: &Result<Attitude<f32>, Invalid<f32>>) -> (u8, [f32; 3]) {
    match *result {
        Ok(a) => (0, [a.roll, a.pitch, a.heading]),
        Err(Invalid::NonFinite) => (1, [0.0; 3]),
        Err(Invalid::Acceleration { magnitude }) => (2, [magnitude, 0.0, 0.0]),
        Err(Invalid::NearVertical { pitch }) => (3, [0.0, pitch, 0.0]),
        Err(Invalid::NoHorizontalField { roll, pitch }) => (4, [roll, pitch, 0.0]),
        Err(Invalid::FieldStrength { ratio, roll, pitch }) => (5, [roll, pitch, ratio]),
        Err(Invalid::Dip { dip, roll, pitch }) => (6, [roll, pitch, dip]),
    }
}

/// The exported accelerometer axis map (`calibration::ACCEL_AXES`, "-x+y+z") as a constant:
/// `AxisMap::new` is `const`, so the firmware needs no text parser. [`exported_axes_match`] checks
/// it against the exported text.
pub const ACCEL_AXES: AxisMap = axes(AxisMap::new([(0, true), (1, false), (2, false)]));
/// The exported magnetometer axis map (`calibration::MAG_AXES`, "+x-y-z") as a constant.
pub const MAG_AXES: AxisMap = axes(AxisMap::new([(0, false), (1, true), (2, true)]));

const fn axes(map: Result<AxisMap, ecompass_core::AxisError>) -> AxisMap {
    match map {
        Ok(map) => map,
        Err(_) => panic!("not an axis map"),
    }
}

/// `true` when [`ACCEL_AXES`] and [`MAG_AXES`] are the maps the exported text names.
pub fn exported_axes_match() -> bool {
    AxisMap::parse_mirrored(calibration::ACCEL_AXES) == Ok(ACCEL_AXES)
        && AxisMap::parse(calibration::MAG_AXES) == Ok(MAG_AXES)
}

/// The compass the host used: the embedded calibration with the exported axis maps.
pub fn compass() -> Compass<f32> {
    Compass::new(calibration::CALIBRATION).with_axes(ACCEL_AXES, MAG_AXES)
}

/// `x.sqrt()` as the core computes it (nalgebra's `ComplexField`, `libm-force`: libm's `sqrtf`).
#[inline(never)]
pub fn core_sqrt<T: Real>(x: T) -> T {
    x.sqrt()
}

/// `y.atan2(x)` as the core computes it (libm's `atan2f`).
#[inline(never)]
pub fn core_atan2<T: Real>(y: T, x: T) -> T {
    y.atan2(x)
}

/// Ends the QEMU run with this exit status (semihosting `SYS_EXIT`: QEMU exits 0 on success, 1 on
/// failure). Without a debugger the core just sleeps.
pub fn exit(success: bool) -> ! {
    debug::exit(if success {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    loop {
        cortex_m::asm::wfi();
    }
}

/// Shared by the size probes (`src/bin/size_*.rs`).
pub mod probe {
    /// One raw reading (chip axes) of the embedded test set.
    pub const INPUT: ([i16; 3], [i16; 3]) = ([-478, -339, 902], [297, 257, -131]);

    /// Exits QEMU: success when `bits` is not zero, so the result is used.
    pub fn finish(bits: u32) -> ! {
        super::exit(bits != 0)
    }
}
