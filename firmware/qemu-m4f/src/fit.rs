//! On-device calibration (feature `fit`): a stored six-position + rotation session, read straight
//! from flash, through the core's fixed-size fits (`fit::session::calibrate`), and the stack
//! those fits need.

use ecompass_core::fit::session::{calibrate, AccelInput, CalibrateError, Report, SessionOptions};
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

/// The whole calibration of a stored session, as the host runs it.
#[inline(never)]
pub fn run(samples: &[RawSample], rate_hz: f64) -> Result<Report<f32>, CalibrateError<f32>> {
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
    let sp = cortex_m::register::msp::read() as usize;
    // A margin for this frame's own spills below the stack pointer just read.
    let top = sp - 256;
    let bottom = top - DEPTH;
    // SAFETY: [bottom, top) is free stack: below the stack pointer, inside RAM (memory.x gives
    // 4 MiB; the stack grows down from its top and .data/.bss sit at its bottom, far below), and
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
