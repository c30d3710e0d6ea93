//! The QEMU test: every embedded raw reading through `Compass::update_raw` (f32), compared with
//! the host's results, then instruction counts of the heading path. Exits with failure (QEMU's
//! exit status 1) on any mismatch, panic or fault.
#![no_std]
#![no_main]

use core::hint::black_box;
use cortex_m as _; // the critical-section implementation semihosting needs
use cortex_m_rt::{entry, exception, ExceptionFrame};
use ecompass_core::{heading_trig, heading_vector, Vector3};
use qemu_m4f::heading_cases::{F64_BOUND_RAD, HEADING_CASES};
use qemu_m4f::{
    compass, core_atan2, core_sqrt, encode, exit, exported_axes_match, Out, Ticks, ACCEL_AXES,
    CODES, INSTRUCTIONS_PER_TICK, MAG_AXES,
};

#[entry]
fn main() -> ! {
    let mut out = Out::new();
    let passed = check_headings(&mut out);
    // The peripherals are taken once, here, so `take` cannot fail.
    if let Some(cp) = cortex_m::Peripherals::take() {
        costs(&mut out, Ticks::start(cp.SYST));
    }
    out.str(if passed {
        "qemu-m4f: PASS\n"
    } else {
        "qemu-m4f: FAIL\n"
    });
    exit(passed)
}

/// Difference of two angles wrapped to (−π, π], in f64.
fn angle_diff(a: f64, b: f64) -> f64 {
    let tau = core::f64::consts::TAU;
    let mut d = a - b;
    while d > core::f64::consts::PI {
        d -= tau;
    }
    while d <= -core::f64::consts::PI {
        d += tau;
    }
    d
}

fn check_headings(out: &mut Out) -> bool {
    if !exported_axes_match() {
        out.str("FAIL: ACCEL_AXES/MAG_AXES differ from the exported axis maps\n");
        return false;
    }
    let compass = compass();
    let mut counts = [0u32; CODES.len()];
    let (mut bit_exact, mut within) = (0u32, 0u32);
    let mut max_diff = 0f64;
    for (i, case) in HEADING_CASES.iter().enumerate() {
        let (code, values) = encode(&compass.update_raw(case.accel, case.mag));
        counts[code as usize] += 1;
        let same_bits = code == case.code
            && values
                .iter()
                .zip(case.host_f32.iter())
                .all(|(a, b)| a.to_bits() == b.to_bits());
        let mut close = code == case.code;
        for (v, h) in values.iter().zip(case.host_f64.iter()) {
            let d = angle_diff(*v as f64, *h);
            let d = if d < 0.0 { -d } else { d };
            if d > max_diff {
                max_diff = d;
            }
            close &= d <= F64_BOUND_RAD;
        }
        bit_exact += same_bits as u32;
        within += close as u32;
        if !same_bits {
            out.str("case ")
                .u32(i as u32)
                .str(": firmware ")
                .str(CODES[code as usize]);
            for v in values {
                out.str(" ").hex(v.to_bits());
            }
            out.str(", host ").str(CODES[case.code as usize]);
            for v in case.host_f32 {
                out.str(" ").hex(v.to_bits());
            }
            out.str("\n");
        }
    }
    let n = HEADING_CASES.len() as u32;
    out.str("heading cases: ").u32(n).str(" (");
    let mut first = true;
    for (name, count) in CODES.iter().zip(counts) {
        if count > 0 {
            if !first {
                out.str(", ");
            }
            out.u32(count).str(" ").str(name);
            first = false;
        }
    }
    out.str(")\n");
    out.str("bit-exact with host f32: ")
        .u32(bit_exact)
        .str("/")
        .u32(n)
        .str("\n");
    out.str("within ")
        .u32((F64_BOUND_RAD * 1e9) as u32)
        .str(" nrad of host f64: ")
        .u32(within)
        .str("/")
        .u32(n)
        .str(" (largest difference ")
        .u32((max_diff * 1e9) as u32)
        .str(" nrad)\n");
    bit_exact == n && within == n
}

/// Instructions per call of `f`, in hundredths: two loops over `inputs` (`LOW` and `HIGH`
/// repetitions) are timed and differenced, so the set-up and the timer reads cancel; the same
/// loop with only `black_box` of the input is subtracted, so the loop overhead cancels too.
fn per_call<I: Copy, R>(ticks: &Ticks, inputs: &[I], f: impl Fn(I) -> R) -> (u32, u32) {
    const LOW: u32 = 10;
    const HIGH: u32 = 50;
    let work = |reps: u32| {
        ticks.measure(|| {
            for _ in 0..reps {
                for &x in inputs {
                    black_box(f(black_box(x)));
                }
            }
        })
    };
    let empty = |reps: u32| {
        ticks.measure(|| {
            for _ in 0..reps {
                for &x in inputs {
                    black_box(black_box(x));
                }
            }
        })
    };
    let calls = (HIGH - LOW) * inputs.len() as u32;
    let scale = |t: u32| t * INSTRUCTIONS_PER_TICK * 100 / calls;
    let gross = scale(work(HIGH) - work(LOW));
    let overhead = scale(empty(HIGH) - empty(LOW));
    (gross.saturating_sub(overhead), overhead)
}

fn report(out: &mut Out, name: &str, (net, overhead): (u32, u32)) {
    out.str("cost ")
        .str(name)
        .str(": ")
        .centi(net)
        .str(" instructions/call (loop overhead ")
        .centi(overhead)
        .str(" subtracted)\n");
}

fn costs(out: &mut Out, ticks: Ticks) {
    let compass = compass();
    let (accel_axes, mag_axes) = (ACCEL_AXES, MAG_AXES);
    let calibration = qemu_m4f::calibration::CALIBRATION;
    let to_f32 = |v: [i16; 3]| Vector3::new(f32::from(v[0]), f32::from(v[1]), f32::from(v[2]));
    // Only readings that pass every check, so every call runs the full path.
    const N: usize = 64;
    let mut raw = [([0i16; 3], [0i16; 3]); N];
    let mut cal = [(Vector3::zeros(), Vector3::zeros()); N];
    let valid = HEADING_CASES.iter().filter(|c| c.code == 0);
    for ((r, c), case) in raw.iter_mut().zip(cal.iter_mut()).zip(valid) {
        *r = (case.accel, case.mag);
        *c = (
            calibration
                .accel
                .apply(&to_f32(accel_axes.apply_array(&case.accel))),
            calibration
                .mag
                .apply(&to_f32(mag_axes.apply_array(&case.mag))),
        );
    }
    report(
        out,
        "Compass::update_raw (raw i16 -> roll, pitch, heading, all checks)",
        per_call(&ticks, &raw, |(a, m)| compass.update_raw(a, m)),
    );
    report(
        out,
        "Compass::evaluate (calibrated A, M -> attitude, all checks)",
        per_call(&ticks, &cal, |(a, m)| compass.evaluate(&a, &m)),
    );
    report(
        out,
        "heading_vector (calibrated A, M -> heading)",
        per_call(&ticks, &cal, |(a, m)| heading_vector(&a, &m)),
    );
    report(
        out,
        "heading_trig (calibrated A, M -> roll, pitch, heading)",
        per_call(&ticks, &cal, |(a, m)| heading_trig(&a, &m)),
    );
    let xs: [f32; 16] = core::array::from_fn(|i| 0.3 + i as f32 * 0.77);
    report(out, "sqrt (libm sqrtf)", per_call(&ticks, &xs, core_sqrt));
    let pairs: [(f32, f32); 16] = core::array::from_fn(|i| (i as f32 - 7.3, 3.1 - i as f32 * 0.4));
    report(
        out,
        "atan2 (libm atan2f)",
        per_call(&ticks, &pairs, |(y, x)| core_atan2(y, x)),
    );
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    Out::new().str("qemu-m4f: FAIL (panic)\n");
    exit(false)
}

// SAFETY: cortex-m-rt declares the HardFault handler `unsafe`; this one only reports and exits,
// so a fault ends the QEMU run with a failure instead of spinning until the timeout.
#[exception]
unsafe fn HardFault(_frame: &ExceptionFrame) -> ! {
    Out::new().str("qemu-m4f: FAIL (hard fault)\n");
    exit(false)
}
