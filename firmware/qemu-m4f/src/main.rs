//! The QEMU test: every embedded raw reading through `Compass::attitude_from_counts` (f32), compared with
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
    let headings_pass = check_headings(&mut out);
    // The peripherals are taken once, here, so `take` cannot fail.
    let fit_pass = match cortex_m::Peripherals::take() {
        Some(cp) => {
            let ticks = Ticks::start(cp.SYST);
            costs(&mut out, &ticks);
            fit(&mut out, &ticks)
        }
        None => false,
    };
    let passed = headings_pass && fit_pass;
    out.str(if passed {
        "qemu-m4f: PASS\n"
    } else {
        "qemu-m4f: FAIL\n"
    });
    exit(passed)
}

/// Difference of two angles wrapped to (−π, π], in f64.
pub(crate) fn angle_diff(a: f64, b: f64) -> f64 {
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
        let (code, values) = encode(&compass.attitude_from_counts(case.accel, case.mag));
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
    let calls = u64::from(HIGH - LOW) * inputs.len() as u64;
    // In u64: in u32, `t · 40 · 100` wraps above about 16 800 instructions per call (the
    // soft-float heading path on a Cortex-M0+ is about 18 700).
    let scale = |t: u32| (u64::from(t) * u64::from(INSTRUCTIONS_PER_TICK) * 100 / calls) as u32;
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

fn costs(out: &mut Out, ticks: &Ticks) {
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
        "Compass::attitude_from_counts (raw i16 -> roll, pitch, heading, all checks)",
        per_call(ticks, &raw, |(a, m)| compass.attitude_from_counts(a, m)),
    );
    report(
        out,
        "Compass::attitude_from_calibrated (calibrated A, M -> attitude, all checks)",
        per_call(ticks, &cal, |(a, m)| {
            compass.attitude_from_calibrated(&a, &m)
        }),
    );
    report(
        out,
        "heading_vector (calibrated A, M -> heading)",
        per_call(ticks, &cal, |(a, m)| heading_vector(&a, &m)),
    );
    report(
        out,
        "heading_trig (calibrated A, M -> roll, pitch, heading)",
        per_call(ticks, &cal, |(a, m)| heading_trig(&a, &m)),
    );
    let xs: [f32; 16] = core::array::from_fn(|i| 0.3 + i as f32 * 0.77);
    report(out, "sqrt (libm sqrtf)", per_call(ticks, &xs, core_sqrt));
    let pairs: [(f32, f32); 16] = core::array::from_fn(|i| (i as f32 - 7.3, 3.1 - i as f32 * 0.4));
    report(
        out,
        "atan2 (libm atan2f)",
        per_call(ticks, &pairs, |(y, x)| core_atan2(y, x)),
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

/// The on-device calibration check, or `true` without the `fit` feature.
#[cfg(feature = "fit")]
fn fit(out: &mut Out, ticks: &Ticks) -> bool {
    on_device::check_fit(out, ticks)
}

#[cfg(not(feature = "fit"))]
fn fit(_: &mut Out, _: &Ticks) -> bool {
    true
}

/// The on-device calibration check (feature `fit`).
#[cfg(feature = "fit")]
mod on_device {
    use super::angle_diff;
    use core::hint::black_box;
    use ecompass_core::fit::accel::AccelCalibrator;
    use ecompass_core::fit::coverage::Coverage;
    use ecompass_core::fit::ellipsoid::{self, mag_of, FitOptions};
    use ecompass_core::fit::session::{CalibrateError, Progress, Report};
    use ecompass_core::fit::still::StillConfig;
    use ecompass_core::fit::still::StillDetector;
    use ecompass_core::fit::Source;
    use ecompass_core::{Calibration, Compass};
    use qemu_m4f::fit::expected::{
        BATCH_F32, BATCH_F64, HEADING_BOUND_RAD, PARAM_BOUND, STREAM_COUNTS, STREAM_F32, STREAM_F64,
    };
    use qemu_m4f::fit::stream::{FIT_RATE_HZ, FIT_STREAM};
    use qemu_m4f::fit::{
        finish, push, run_batch, stack_used, start, FitResult, Stored, StreamCalibrator, CAPACITY,
    };
    use qemu_m4f::heading_cases::HEADING_CASES;
    use qemu_m4f::{Out, Ticks, ACCEL_AXES, INSTRUCTIONS_PER_TICK, MAG_AXES};

    /// Relative differences in the sense of the generator's `PARAM_BOUND`.
    fn param_diff(a: &FitResult<f64>, b: &FitResult<f64>) -> f64 {
        fn rel(x: &[f64], y: &[f64]) -> f64 {
            let scale = x.iter().fold(0f64, |m, v| m.max(v.abs()));
            x.iter()
                .zip(y)
                .fold(0f64, |m, (p, q)| m.max(abs(p - q) / scale))
        }
        let flat = |m: &[[f64; 3]; 3]| {
            let mut out = [0f64; 9];
            for (o, x) in out.iter_mut().zip(m.iter().flatten()) {
                *o = *x;
            }
            out
        };
        [
            rel(&flat(&a.accel_matrix), &flat(&b.accel_matrix)),
            rel(&a.accel_offset, &b.accel_offset),
            rel(&flat(&a.mag_matrix), &flat(&b.mag_matrix)),
            rel(&a.mag_offset, &b.mag_offset),
            abs((a.field - b.field) / a.field),
            abs((a.dip - b.dip) / a.dip),
        ]
        .into_iter()
        .fold(0f64, f64::max)
    }

    fn abs(x: f64) -> f64 {
        if x < 0.0 {
            -x
        } else {
            x
        }
    }

    fn widen(r: &FitResult<f32>) -> FitResult<f64> {
        let m = |m: [[f32; 3]; 3]| m.map(|row| row.map(f64::from));
        let v = |v: [f32; 3]| v.map(f64::from);
        FitResult {
            accel_matrix: m(r.accel_matrix),
            accel_offset: v(r.accel_offset),
            mag_matrix: m(r.mag_matrix),
            mag_offset: v(r.mag_offset),
            field: r.field.into(),
            dip: r.dip.into(),
            field_rms: r.field_rms.into(),
            dip_spread: r.dip_spread.into(),
            coverage: r.coverage.into(),
            heading_uncertainty: r.heading_uncertainty.into(),
            mag_used: r.mag_used,
            mag_rejected: r.mag_rejected,
            accepted: r.accepted,
        }
    }

    /// Largest heading difference of two compasses over the heading cases both accept.
    fn heading_diff(a: Calibration<f32>, b: Calibration<f64>) -> (f64, u32) {
        let ca = Compass::new(a).with_axes(ACCEL_AXES, MAG_AXES);
        let cb = Compass::new(b).with_axes(ACCEL_AXES, MAG_AXES);
        let (mut worst, mut n) = (0f64, 0u32);
        for case in HEADING_CASES.iter() {
            if let (Ok(p), Ok(q)) = (
                ca.attitude_from_counts(case.accel, case.mag),
                cb.attitude_from_counts(case.accel, case.mag),
            ) {
                worst = worst.max(abs(angle_diff(f64::from(p.heading), q.heading)));
                n += 1;
            }
        }
        (worst, n)
    }

    /// Index of the first sample after the last labelled one (the start of the rotation).
    fn first_unlabelled() -> usize {
        FIT_STREAM
            .iter()
            .rposition(|s| s.position != 0)
            .map_or(0, |i| i + 1)
    }

    /// The figures of a report, or why there are none.
    fn figures(
        out: &mut Out,
        name: &str,
        report: &Result<Report<f32>, CalibrateError<f32>>,
    ) -> Option<FitResult<f32>> {
        let fitted = match report {
            Ok(report) => FitResult::of(report),
            Err(_) => None,
        };
        if fitted.is_none() {
            out.str("FAIL: ")
                .str(name)
                .str(" produced no calibration with a reference field\n");
        }
        fitted
    }

    /// `fitted` against the host's f32 result (bit for bit) and f64 result (within the bounds).
    fn compare(
        out: &mut Out,
        name: &str,
        fitted: &FitResult<f32>,
        host_f32: &FitResult<f32>,
        host_f64: &FitResult<f64>,
    ) -> bool {
        let mismatches = fitted
            .numbers()
            .iter()
            .zip(host_f32.numbers().iter())
            .filter(|(a, b)| a.to_bits() != b.to_bits())
            .count() as u32;
        out.str(name)
            .str(": verdict ")
            .str(if fitted.accepted {
                "accepted"
            } else {
                "refused"
            })
            .str("; bit-exact with host f32: ")
            .str(if mismatches == 0 { "yes" } else { "NO" })
            .str(" (")
            .u32(33 - mismatches)
            .str("/33 numbers)\n");
        let params = param_diff(host_f64, &widen(fitted));
        let (heading, compared) = heading_diff(fitted.calibration(), host_f64.calibration());
        out.str(name)
            .str(" vs host f64: parameters within ")
            .u32((params * 1e9) as u32)
            .str("e-9 relative (bound ")
            .u32((PARAM_BOUND * 1e9) as u32)
            .str("e-9), headings within ")
            .u32((heading * 1e9) as u32)
            .str(" nrad over ")
            .u32(compared)
            .str(" readings (bound ")
            .u32((HEADING_BOUND_RAD * 1e9) as u32)
            .str(" nrad)\n");
        mismatches == 0 && params <= PARAM_BOUND && heading <= HEADING_BOUND_RAD && compared > 100
    }

    pub fn check_fit(out: &mut Out, ticks: &Ticks) -> bool {
        let stream = check_stream(out, ticks);
        let batch = check_batch(out, ticks);
        stream && batch
    }

    /// The streaming calibrator, fed one stored sample at a time, then `finish`: the result
    /// against the host's, instructions per `push` and for `finish`, their stack high water.
    fn check_stream(out: &mut Out, ticks: &Ticks) -> bool {
        const SAMPLES: usize = FIT_STREAM.len();
        let samples = SAMPLES as u32;
        // Pass 1, timed call by call: each push, then finish (SysTick: 40 instructions a tick).
        let empty = {
            let mut t: [u32; 16] = core::array::from_fn(|_| ticks.measure(|| {}));
            t.sort_unstable();
            t[8]
        };
        let (started, stack_start) = stack_used(|| start(FIT_RATE_HZ));
        let mut calibrator = started;
        let mut per_push = [0u32; SAMPLES];
        for (t, s) in per_push.iter_mut().zip(FIT_STREAM.iter()) {
            *t = ticks
                .measure(|| {
                    black_box(push(&mut calibrator, black_box(s)));
                })
                .saturating_sub(empty);
        }
        let mut report = None;
        let finish_ticks = ticks
            .measure(|| report = Some(finish(&mut calibrator)))
            .saturating_sub(empty);
        let progress = calibrator.progress();
        let counts = [
            progress.kept,
            progress.still_segments,
            calibrator.spikes(),
            calibrator.replaced(),
        ];
        // Pass 2, a second calibrator: the stack high water of the whole push loop (timed as a
        // whole for the mean) and of finish.
        let mut second = start(FIT_RATE_HZ);
        let (loop_ticks, stack_push) = stack_used(|| {
            ticks.measure(|| {
                for s in FIT_STREAM.iter() {
                    black_box(push(&mut second, black_box(s)));
                }
            })
        });
        let (second_report, stack_finish) = stack_used(|| finish(&mut second));

        let Some(report) = report else {
            return false;
        };
        let (Some(fitted), Some(again)) = (
            figures(out, "Calibrator", &report),
            figures(out, "Calibrator (second run)", &second_report),
        ) else {
            return false;
        };
        let name = "Calibrator<f32, N>";
        out.str("on-device calibration, streaming: ")
            .u32(samples)
            .str(" samples (six positions + rotation) pushed one at a time, N = ")
            .u32(CAPACITY as u32)
            .str("; kept ")
            .u32(counts[0] as u32)
            .str(" blocks, ")
            .u32(counts[1] as u32)
            .str(" still poses, ")
            .u32(counts[2] as u32)
            .str(" spikes, ")
            .u32(counts[3] as u32)
            .str(" replaced (host ")
            .u32(STREAM_COUNTS[0] as u32)
            .str(", ")
            .u32(STREAM_COUNTS[1] as u32)
            .str(", ")
            .u32(STREAM_COUNTS[2] as u32)
            .str(", ")
            .u32(STREAM_COUNTS[3] as u32)
            .str(")\n");
        let pass = compare(out, name, &fitted, &STREAM_F32, &STREAM_F64);
        let same = fitted
            .numbers()
            .iter()
            .zip(again.numbers().iter())
            .all(|(a, b)| a.to_bits() == b.to_bits());
        if !same {
            out.str("FAIL: the second calibrator gave another result\n");
        }
        let total: u64 = per_push.iter().map(|t| u64::from(*t)).sum();
        per_push.sort_unstable();
        let tick = u64::from(INSTRUCTIONS_PER_TICK);
        let instr = |t: u32| (u64::from(t) * tick) as u32;
        out.str("calibrator push: instructions median ")
            .u32(instr(per_push[SAMPLES / 2]))
            .str(", max ")
            .u32(instr(per_push[SAMPLES - 1]))
            .str(", min ")
            .u32(instr(per_push[0]))
            .str(" (one call each, 40-instruction resolution); mean ")
            .u32((total * tick / SAMPLES as u64) as u32)
            .str(" (sum of the calls), ")
            .u32((u64::from(loop_ticks) * tick / SAMPLES as u64) as u32)
            .str(" (the whole loop timed)\n");
        out.str("calibrator finish: ")
            .u32(instr(finish_ticks))
            .str(" instructions\n");
        out.str("calibrator stack high water: push ")
            .u32(stack_push as u32)
            .str(" B, finish ")
            .u32(stack_finish as u32)
            .str(" B, new ")
            .u32(stack_start as u32)
            .str(" B\n");
        out.str("calibrator size_of: Calibrator<f32, ")
            .u32(CAPACITY as u32)
            .str("> ")
            .u32(core::mem::size_of::<StreamCalibrator>() as u32)
            .str(" B, Result<Report<f32>, CalibrateError<f32>> ")
            .u32(core::mem::size_of::<Result<Report<f32>, CalibrateError<f32>>>() as u32)
            .str(" B, Progress<f32> ")
            .u32(core::mem::size_of::<Progress<f32>>() as u32)
            .str(" B\n");
        pass && same && counts == STREAM_COUNTS
    }

    /// The batch `calibrate` over the stored session, as before the streaming calibrator.
    fn check_batch(out: &mut Out, ticks: &Ticks) -> bool {
        let samples = FIT_STREAM.len() as u32;
        let mut report = None;
        let (elapsed, stack) = stack_used(|| {
            ticks.measure(|| {
                report = Some(run_batch(&FIT_STREAM, FIT_RATE_HZ));
            })
        });
        let Some(report) = report else {
            return false;
        };
        let Some(fitted) = figures(out, "calibrate", &report) else {
            return false;
        };
        let instructions = u64::from(elapsed) * u64::from(INSTRUCTIONS_PER_TICK);
        out.str("on-device calibration, batch: ")
            .u32(samples)
            .str(" samples through fit::session::calibrate\n");
        let pass = compare(out, "calibrate", &fitted, &BATCH_F32, &BATCH_F64);
        out.str("cost fit::session::calibrate: ")
            .u32((instructions / 1000) as u32)
            .str(" thousand instructions for ")
            .u32(samples)
            .str(" samples = ")
            .u32((instructions / u64::from(samples)) as u32)
            .str(" instructions/sample\n");
        // Parts, per sample: the magnetometer ellipsoid alone (all its passes), and one step
        // of the streaming still detector (every fit's first stage).
        let stored = Stored(&FIT_STREAM);
        let samples_only = stored.map(|(s, _)| *s);
        let per_sample =
            |ticks: u32| u64::from(ticks) * u64::from(INSTRUCTIONS_PER_TICK) / u64::from(samples);
        let ellipsoid = ticks.measure(|| {
            black_box(ellipsoid::fit_auto(
                &mag_of(&samples_only),
                &FitOptions::default(),
            ))
            .ok();
        });
        let still = ticks.measure(|| {
            let mut detector: StillDetector<f32> =
                StillDetector::new(StillConfig::for_rate(FIT_RATE_HZ));
            stored.for_each(|(s, _)| {
                black_box(detector.push(&s.accel, &s.mag));
            });
        });
        out.str("cost ellipsoid::fit_auto (magnetometer only): ")
            .u32(per_sample(ellipsoid) as u32)
            .str(" instructions/sample; StillDetector::push: ")
            .u32(per_sample(still) as u32)
            .str(" instructions/sample\n");
        // The same calibration on a shorter session (the positions and the first half of the
        // rotation): the stack does not grow with the sample count.
        let short = FIT_STREAM.len() - (FIT_STREAM.len() - first_unlabelled()) / 2;
        let (_, stack_short) =
            stack_used(|| black_box(run_batch(&FIT_STREAM[..short], FIT_RATE_HZ)).is_ok());
        out.str("ram fit::session::calibrate: stack high water ")
            .u32(stack as u32)
            .str(" bytes (")
            .u32(stack_short as u32)
            .str(" with ")
            .u32(short as u32)
            .str(" samples); size_of Report<f32> ")
            .u32(core::mem::size_of::<Report<f32>>() as u32)
            .str(", AccelCalibrator<f32> ")
            .u32(core::mem::size_of::<AccelCalibrator<f32>>() as u32)
            .str(", StillDetector<f32> ")
            .u32(core::mem::size_of::<StillDetector<f32>>() as u32)
            .str(", Coverage<f32> ")
            .u32(core::mem::size_of::<Coverage<f32>>() as u32)
            .str(" bytes\n");
        pass
    }
}
