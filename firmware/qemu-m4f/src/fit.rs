//! On-device calibration (feature `fit`): a stored six-position + rotation session, read straight
//! from flash, pushed one sample at a time into the core's streaming `fit::session::Calibrator`
//! (as a sensor loop would) or given whole to the batch `fit::session::calibrate`, and the stack
//! they need.

use ecompass_core::fit::session::{
    calibrate, AccelInput, CalibrateError, Calibrator, Progress, Report, SessionOptions,
};
use ecompass_core::fit::{Position, Sample, Source};
use ecompass_core::{AccelCalibration, Calibration, MagCalibration, Real, Vector3};

/// The session, generated with the host's calibration of it.
#[rustfmt::skip] // generated: compared byte for byte with the generator's output
#[path = "generated/fit_stream.rs"]
pub mod stream;

/// The host's calibration of [`stream::FIT_STREAM`] in f32 and f64, and the bounds.
#[rustfmt::skip] // generated: compared byte for byte with the generator's output
#[path = "generated/fit_expected.rs"]
pub mod expected;

/// Blocks the streaming calibrator keeps (chosen by the generator, which computed the expected
/// results with the same capacity).
pub const CAPACITY: usize = expected::CAPACITY;

/// The firmware's streaming calibrator.
pub type StreamCalibrator = Calibrator<f32, CAPACITY>;

/// One stored reading: raw counts in body axes, and the Table 1 position (1-6) or 0.
pub struct RawSample {
    /// Accelerometer counts.
    pub accel: [i16; 3],
    /// Magnetometer counts.
    pub mag: [i16; 3],
    /// Seed Table 1 position, 0 when the device is moving (rotation dance, transitions).
    pub position: u8,
}

/// A calibration and its quality figures, as the host generator writes them.
#[derive(Clone, Copy, PartialEq)]
pub struct FitResult<T> {
    /// Accelerometer `P`, row-major.
    pub accel_matrix: [[T; 3]; 3],
    /// Accelerometer `P0`.
    pub accel_offset: [T; 3],
    /// Magnetometer `P`, row-major.
    pub mag_matrix: [[T; 3]; 3],
    /// Magnetometer `P0` (hard iron).
    pub mag_offset: [T; 3],
    /// Reference field.
    pub field: T,
    /// Reference dip, radians.
    pub dip: T,
    /// RMS of |M|/field − 1.
    pub field_rms: T,
    /// Dip spread, radians.
    pub dip_spread: T,
    /// Sphere coverage fraction.
    pub coverage: T,
    /// Estimated heading uncertainty, radians.
    pub heading_uncertainty: T,
    /// Magnetometer samples used.
    pub mag_used: usize,
    /// Magnetometer samples rejected.
    pub mag_rejected: usize,
    /// The verdict.
    pub accepted: bool,
}

impl<T: Real> FitResult<T> {
    /// The figures of a report (`None` without a reference field).
    pub fn of(report: &Report<T>) -> Option<Self> {
        let c = &report.calibration;
        let r = c.reference?;
        let q = &report.quality;
        Some(FitResult {
            accel_matrix: c.accel.matrix,
            accel_offset: c.accel.offset,
            mag_matrix: c.mag.matrix,
            mag_offset: c.mag.offset,
            field: r.field,
            dip: r.dip,
            field_rms: q.field_rms,
            dip_spread: q.dip_spread,
            coverage: q.coverage,
            heading_uncertainty: q.heading_uncertainty,
            mag_used: q.mag_used,
            mag_rejected: q.mag_rejected,
            accepted: report.verdict.accepted(),
        })
    }

    /// The calibration, with its reference.
    pub fn calibration(&self) -> Calibration<T> {
        Calibration::new(
            AccelCalibration::new(self.accel_matrix, self.accel_offset),
            MagCalibration::new(self.mag_matrix, self.mag_offset),
        )
        .with_reference(self.field, self.dip)
    }

    /// Every number, for comparisons (flags and counts as numbers).
    pub fn numbers(&self) -> [T; 33] {
        let mut out = [T::zero(); 33];
        let flat = self
            .accel_matrix
            .iter()
            .flatten()
            .chain(self.accel_offset.iter())
            .chain(self.mag_matrix.iter().flatten())
            .chain(self.mag_offset.iter())
            .copied()
            .chain([
                self.field,
                self.dip,
                self.field_rms,
                self.dip_spread,
                self.coverage,
                self.heading_uncertainty,
            ]);
        for (o, x) in out.iter_mut().zip(flat) {
            *o = x;
        }
        let count = |n: usize| T::from(i16::try_from(n).unwrap_or(i16::MAX));
        out[30] = count(self.mag_used);
        out[31] = count(self.mag_rejected);
        out[32] = if self.accepted { T::one() } else { T::zero() };
        out
    }
}

/// A session in flash as the fits' sample set: every visit converts the stored counts to `f32`
/// on the fly, so nothing proportional to the sample count lives in RAM.
pub struct Stored<'a>(pub &'a [RawSample]);

impl Source for Stored<'_> {
    type Item = (Sample<f32>, Option<Position>);

    fn for_each<F: FnMut(&Self::Item)>(&self, mut f: F) {
        let v = |c: [i16; 3]| Vector3::new(f32::from(c[0]), f32::from(c[1]), f32::from(c[2]));
        for s in self.0 {
            let sample = Sample {
                accel: v(s.accel),
                mag: v(s.mag),
            };
            f(&(sample, Position::from_number(s.position)));
        }
    }
}

/// A stored reading as the calibrator takes it: `f32` readings and the Table 1 position.
pub fn recorded(s: &RawSample) -> (Sample<f32>, Option<Position>) {
    let v = |c: [i16; 3]| Vector3::new(f32::from(c[0]), f32::from(c[1]), f32::from(c[2]));
    let sample = Sample {
        accel: v(s.accel),
        mag: v(s.mag),
    };
    (sample, Position::from_number(s.position))
}

/// A new streaming calibrator for a stream at `rate_hz`.
#[inline(never)]
pub fn start(rate_hz: f64) -> StreamCalibrator {
    Calibrator::new(SessionOptions::for_rate(rate_hz))
}

/// One sample into the streaming calibrator, as a sensor loop would push it.
#[inline(never)]
pub fn push(calibrator: &mut StreamCalibrator, sample: &RawSample) -> Progress<f32> {
    calibrator.push_recorded(&recorded(sample))
}

/// The streaming calibrator's result.
#[inline(never)]
pub fn finish(calibrator: &mut StreamCalibrator) -> Result<Report<f32>, CalibrateError<f32>> {
    calibrator.finish()
}

/// The streaming calibration of a stored session: every sample pushed in order, then `finish`.
pub fn run(samples: &[RawSample], rate_hz: f64) -> Result<Report<f32>, CalibrateError<f32>> {
    let mut calibrator = start(rate_hz);
    for s in samples {
        push(&mut calibrator, s);
    }
    finish(&mut calibrator)
}

/// The whole calibration of a stored session by the batch `calibrate`, as the host runs it.
#[inline(never)]
pub fn run_batch(samples: &[RawSample], rate_hz: f64) -> Result<Report<f32>, CalibrateError<f32>> {
    let stored = Stored(samples);
    calibrate(
        AccelInput::Fit(&stored),
        &stored,
        &SessionOptions::for_rate(rate_hz),
    )
}

/// Bytes of stack `f` uses, by painting: the stack below the caller's frame is filled with a
/// pattern, `f` runs, and the deepest word no longer holding the pattern marks its high water.
pub fn stack_used<R>(f: impl FnOnce() -> R) -> (R, usize) {
    const PAINT: u32 = 0xC0FF_EE11;
    const DEPTH: usize = 96 * 1024;
    extern "C" {
        // cortex-m-rt's linker script: the first free RAM address after .data and .bss.
        static __sheap: u32;
    }
    let sp = cortex_m::register::msp::read() as usize;
    // A margin for this frame's own spills below the stack pointer just read.
    let top = sp - 256;
    // Only the address of the linker symbol is taken (no read: safe since Rust 1.82).
    let heap = core::ptr::addr_of!(__sheap) as usize;
    // 96 KiB, or down to the end of .bss when the stack is smaller (a 16 KiB micro:bit layout).
    let bottom = top.saturating_sub(DEPTH).max((heap + 3) & !3);
    // SAFETY: [bottom, top) is free stack: below the stack pointer and above the end of .data
    // and .bss (cortex-m-rt puts the stack at the top of RAM, growing down towards them), and
    // no interrupt is enabled that could be using it. Painting it changes nothing live, and the
    // reads after `f` only look at memory `f` may have used as stack.
    #[allow(unsafe_code)]
    unsafe {
        for a in (bottom..top).step_by(4) {
            core::ptr::write_volatile(a as *mut u32, PAINT);
        }
    }
    let result = f();
    let mut lowest = top;
    // SAFETY: as above; reading free stack.
    #[allow(unsafe_code)]
    unsafe {
        for a in (bottom..top).step_by(4) {
            if core::ptr::read_volatile(a as *const u32) != PAINT {
                lowest = a;
                break;
            }
        }
    }
    (result, sp - lowest)
}
