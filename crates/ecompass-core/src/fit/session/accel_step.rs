//! The accelerometer step of a session: eq. 6 on the labelled positions, the |A| = 1 g sphere
//! over the still poses of the rotation (or its quasi-static blocks when it never pauses), and
//! the choice between them.

use super::batch::{all, unlabelled};
use super::{AccelInput, CalibrateError, Labelled, Recorded, SessionOptions};
use crate::fit::accel::{
    AccelCalibrator, AccelError, AccelFit, AccelMethod, Blocks, Labelling, QuasiStatic,
};
use crate::fit::still::{self, StillConfig, StillReport};
use crate::fit::Samples;
use crate::{c, AccelCalibration, Real};
use nalgebra::Vector3;

/// What the accelerometer step gives: the calibration, the fit (`None` when given) and what the
/// still detector found.
pub(super) type AccelStep<T> = (
    AccelCalibration<T>,
    Option<AccelFit<T>>,
    Option<StillReport>,
);

/// The accelerometer calibration of a session: given, or fitted from the labelled positions
/// (or, without labels, the still segments nearest a Table 1 position) and the still moments of
/// the rotation in `mag_data` as poses of unknown orientation.
pub(super) fn fit_accelerometer<T, A, M>(
    accel_input: AccelInput<'_, A, T>,
    mag_data: &M,
    options: &SessionOptions<T>,
) -> Result<AccelStep<T>, CalibrateError<T>>
where
    T: Real,
    A: Labelled<T> + ?Sized,
    M: Labelled<T> + ?Sized,
{
    let data = match accel_input {
        AccelInput::Given(cal) => return Ok((cal, None, None)),
        AccelInput::Fit(data) => data,
    };
    let mut calibrator: AccelCalibrator<T> = AccelCalibrator::with_options(options.accel);
    let mut labelled = 0usize;
    let mut first_error = None;
    data.for_each(|r| {
        if let Some(position) = r.position() {
            labelled += 1;
            if let Err(e) = calibrator.add(position, &r.sample().accel) {
                first_error.get_or_insert(e);
            }
        }
    });
    if let Some(e) = first_error {
        return Err(CalibrateError::Accel(e));
    }
    let mut still = if labelled == 0 {
        Some(calibrator.add_segments(
            &all(data),
            &options.still,
            Labelling::Nearest {
                max_angle: options.position_angle,
            },
        ))
    } else {
        None
    };
    // The still moments of the rotation, as poses of unknown orientation.
    let poses = calibrator.add_segments(&unlabelled(mag_data), &options.still, Labelling::Poses);
    if let Some(report) = still.as_mut() {
        report.unknown += poses.unknown;
        report.segments += poses.segments;
        report.too_short += poses.too_short;
    } else {
        still = Some(poses);
    }
    let rotation = unlabelled(mag_data);
    let blocks = Blocks {
        samples: &rotation,
        len: block_len(&options.still),
    };
    let poses = |f: &mut dyn FnMut(&Vector3<T>)| still_means(&rotation, &options.still, f);
    let fit = fit_collected(&calibrator, &blocks, &poses)?;
    Ok((fit.calibration, Some(fit), still))
}

/// Samples per quasi-static block: a fifth of the still window, at least 2.
pub(super) fn block_len<T>(still: &StillConfig<T>) -> usize {
    (still.window / 5).max(2)
}

/// The accelerometer fit once the positions and still poses are in `calibrator`: still poses
/// first; a rotation that never pauses leaves the sphere fit without enough of them, and its
/// quasi-static `blocks` stand in (with no labelled position either, a tumble, they are the
/// only data: the sphere fit alone, or their error when they cannot make one); then eq. 6
/// or the sphere ([`prefer_exact_positions`]), judged on the rotation's still `poses`.
pub(super) fn fit_collected<T: Real, const N: usize, B: QuasiStatic<T> + ?Sized>(
    calibrator: &AccelCalibrator<T, N>,
    blocks: &B,
    poses: Poses<'_, T>,
) -> Result<AccelFit<T>, CalibrateError<T>> {
    let mut fit = match calibrator.fit() {
        Ok(fit) => fit,
        // The blocks' own reason when they cannot make a sphere either (they are what the
        // recording has: "only 0 distinct static orientations" would say nothing).
        Err(AccelError::Sphere(_)) => calibrator
            .fit_with(Some(blocks))
            .map_err(CalibrateError::Accel)?,
        Err(e) => return Err(CalibrateError::Accel(e)),
    };
    if fit.sphere.is_err() {
        if let Ok(with_blocks) = calibrator.fit_with(Some(blocks)) {
            if with_blocks.sphere.is_ok() {
                fit = with_blocks;
            }
        }
    }
    Ok(prefer_exact_positions(calibrator, fit, blocks, poses))
}

/// `calibration` scaled so the mean |A| over the still segments of `samples` is 1 g (unchanged
/// when there are none, or when the mean is within 1 % of 1 g already).
pub(super) fn unit_scale<T: Real, S: Samples<T> + ?Sized>(
    calibration: &AccelCalibration<T>,
    samples: &S,
    still: &StillConfig<T>,
) -> AccelCalibration<T> {
    unit_scale_over(calibration, &|f| still_means(samples, still, f))
}

/// `calibration` scaled so the mean |A| over `poses` is 1 g (unchanged when there are none, or
/// when the mean is within 1 % of 1 g already).
pub(super) fn unit_scale_over<T: Real>(
    calibration: &AccelCalibration<T>,
    poses: Poses<'_, T>,
) -> AccelCalibration<T> {
    let (mut sum, mut n) = (T::zero(), 0usize);
    poses(&mut |accel| {
        let g = calibration.apply(accel).norm();
        if g.is_finite() {
            sum += g;
            n += 1;
        }
    });
    if n == 0 {
        return *calibration;
    }
    let mean = sum / c::<T>(n as f64);
    if !(mean > T::zero() && mean.is_finite()) || (mean - T::one()).abs() < c(0.01) {
        return *calibration;
    }
    let k = mean.recip();
    AccelCalibration::from_parts(&(calibration.matrix() * k), &(calibration.offset() * k))
}

/// Mean square of `|A| − 1` (g²) under `calibration` over the raw means `visit` passes on, and
/// their number (non-finite errors left out).
fn unit_error_ms<T: Real>(
    calibration: &AccelCalibration<T>,
    visit: impl FnOnce(&mut dyn FnMut(&Vector3<T>)),
) -> (T, usize) {
    let (mut sum2, mut n) = (T::zero(), 0usize);
    visit(&mut |mean| {
        let e = calibration.apply(mean).norm() - T::one();
        if e.is_finite() {
            sum2 += e * e;
            n += 1;
        }
    });
    if n == 0 {
        (T::zero(), 0)
    } else {
        (sum2 / c::<T>(n as f64), n)
    }
}

/// The raw means of the still poses of a recording, visited as often as needed.
pub(super) type Poses<'a, T> = &'a dyn Fn(&mut dyn FnMut(&Vector3<T>));

/// RMS of `|A| − 1` (g) over `poses` under `calibration`, and their number.
fn pose_rms<T: Real>(poses: Poses<'_, T>, calibration: &AccelCalibration<T>) -> (T, usize) {
    let (ms, n) = unit_error_ms(calibration, |f| poses(f));
    (ms.sqrt(), n)
}

/// The still segments of `samples`, as [`Poses`].
pub(super) fn still_means<T: Real, S: Samples<T> + ?Sized>(
    samples: &S,
    still: &StillConfig<T>,
    f: &mut dyn FnMut(&Vector3<T>),
) {
    still::detect(samples, still, |event| {
        if let still::Event::Segment(segment) = event {
            f(&segment.accel);
        }
    });
}

/// Mean square of `|A| − 1` (g²) over the quasi-static blocks of a recording under
/// `calibration`, and the number of blocks.
fn block_ms<T: Real, B: QuasiStatic<T> + ?Sized>(
    blocks: &B,
    calibration: &AccelCalibration<T>,
) -> (T, usize) {
    unit_error_ms(calibration, |f| blocks.for_each_mean(f))
}

/// Eq. 6 uses every labelled position whole; the sphere fit uses them only for the rotation.
/// When the positions were placed exactly, eq. 6 is the better calibration (the positions are
/// long, clean averages, the rotation's poses are short and shaky); when they were placed
/// off, eq. 6 turns the placement errors into scale and skew errors. The poses of the rotation,
/// which eq. 6 never saw, tell the two apart:
/// - with at least three still segments, eq. 6 is kept when it predicts their |A| = 1 g about as
///   well as the sphere fit that was fitted to them (within a factor of
///   [`EQ6_POSE_RMS_RATIO`], or below [`EQ6_POSE_RMS_FLOOR`] g);
/// - otherwise (a rotation that is never still) there is no choice to make: the positions and
///   the rotation's quasi-static blocks go into one fit
///   ([`AccelCalibrator::fit_joint_with`]), the positions weighted by the placement scatter
///   they show, so exact ones count as in eq. 6 and misplaced ones mostly for the rotation;
/// - and where that fit cannot run (fewer than five positions, a singular system), on the
///   blocks, whose jitter makes both errors large but alike: eq. 6 is kept when its mean square
///   exceeds the sphere fit's by less than [`EQ6_BLOCK_EXCESS`]², or than four times the share
///   of the noise that the sphere's nine parameters absorb (9/n of its mean square): the jitter
///   cancels in the difference; a scale or skew error of a few per cent from misplaced
///   positions does not.
pub(super) fn prefer_exact_positions<T: Real, const N: usize, B: QuasiStatic<T> + ?Sized>(
    calibrator: &AccelCalibrator<T, N>,
    fit: AccelFit<T>,
    blocks: &B,
    poses: Poses<'_, T>,
) -> AccelFit<T> {
    if fit.method != AccelMethod::SphereProcrustes {
        return fit;
    }
    let Ok(eq6) = calibrator.fit_six_position() else {
        return fit;
    };
    let (sphere_rms, n) = pose_rms(poses, &fit.calibration);
    let keep_eq6 = if n >= 3 {
        let (eq6_rms, _) = pose_rms(poses, &eq6.calibration);
        eq6_rms <= (sphere_rms * c(EQ6_POSE_RMS_RATIO)).max(c(EQ6_POSE_RMS_FLOOR))
    } else if let Some(joint) = calibrator.fit_joint_with(blocks, &fit) {
        return joint;
    } else {
        let (sphere_ms, n) = block_ms(blocks, &fit.calibration);
        let (eq6_ms, _) = block_ms(blocks, &eq6.calibration);
        // The sphere fit's nine parameters absorb about 9/n of the blocks' noise; what eq. 6
        // loses against it up to a few times that is noise, not a placement error.
        let excess = c::<T>(EQ6_BLOCK_EXCESS);
        let overfit = sphere_ms * c::<T>(4.0 * 9.0) / c::<T>(n.max(1) as f64);
        n >= 3 && eq6_ms - sphere_ms <= (excess * excess).max(overfit)
    };
    if keep_eq6 {
        // Keep the sphere fit's figures for the report: it was computed, eq. 6 won.
        let mut chosen = eq6;
        chosen.sphere = fit.sphere;
        chosen
    } else {
        fit
    }
}

/// See [`prefer_exact_positions`]: 3 mg.
const EQ6_BLOCK_EXCESS: f64 = 0.003;
/// See [`prefer_exact_positions`].
const EQ6_POSE_RMS_RATIO: f64 = 2.0;
/// See [`prefer_exact_positions`]: 1 mg.
const EQ6_POSE_RMS_FLOOR: f64 = 0.001;
