//! The shot front of the pipeline: a whole calibration from a few dozen static shots of a
//! survey instrument, with roll runs and level turns among them and no six positions.

use super::{compose_mag, finish, fit_magnetometer, quality, CalibrateError, Finished, Report};
use crate::fit::accel::{AccelCalibrator, AccelError, AccelOptions};
use crate::fit::alignment::{fit_runs, AlignOptions, Run, RunSample};
use crate::fit::coverage::Coverage;
use crate::fit::ellipsoid::{FitOptions, ModelPolicy};
use crate::fit::misalignment::{self, fit_misalignment};
use crate::fit::verdict::{Acceptance, BodyAxes, Expected};
use crate::fit::Source;
use crate::{c, Calibration, Real};
use nalgebra::Vector3;

/// One static shot of a survey instrument: the mean raw readings over a still interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shot<T> {
    /// Mean raw accelerometer reading, body axes (any unit).
    pub accel: Vector3<T>,
    /// Per-axis standard deviation of the raw accelerometer readings (zero for a single reading).
    pub accel_std: Vector3<T>,
    /// Mean raw magnetometer reading, body axes (any unit).
    pub mag: Vector3<T>,
    /// Number of readings averaged (≥ 1).
    pub count: usize,
    /// The run the shot belongs to, or `None` for a free orientation.
    pub run: Option<Run>,
}

/// A set of shots, visited a bounded number of times in the same order: any [`Source`] of
/// them.
pub trait Shots<T>: Source<Item = Shot<T>> {}

impl<T, S: Source<Item = Shot<T>> + ?Sized> Shots<T> for S {}

/// Settings of [`calibrate_shots`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShotOptions<T> {
    /// Accelerometer sphere fit.
    pub accel: AccelOptions<T>,
    /// Magnetometer ellipsoid fit (default: σ floored at 0.5 % of the field).
    pub ellipsoid: FitOptions<T>,
    /// Dip misalignment fit (default: at least 12 shots).
    pub misalignment: misalignment::MisalignmentOptions<T>,
    /// Run alignment.
    pub align: AlignOptions<T>,
    /// Acceptance thresholds, as for a session.
    pub acceptance: Acceptance<T>,
    /// The field the calibration should measure, when known.
    pub expected: Option<Expected<T>>,
}

impl<T: Real> Default for ShotOptions<T> {
    fn default() -> Self {
        ShotOptions {
            accel: AccelOptions::default(),
            // A few dozen shot means leave the robust σ estimated from 16-50 residuals after
            // 9 parameters shrunk far below the real error: 0.5 % of the field is the floor
            // (a spike or a magnet moves |M| by several per cent).
            ellipsoid: FitOptions {
                min_sigma: c(0.005),
                ..FitOptions::default()
            },
            misalignment: misalignment::MisalignmentOptions {
                min_samples: 12,
                ..misalignment::MisalignmentOptions::default()
            },
            align: AlignOptions::default(),
            acceptance: Acceptance::default(),
            expected: None,
        }
    }
}

/// A whole calibration from a few dozen static shots with roll runs and/or level turns among
/// them, without six positions (the survey-instrument case), through the session's pipeline:
///
/// 1. accelerometer: the |A| = 1 g sphere over the shot means ([`AccelCalibrator::add_pose`],
///    method sphere only: scale, skew and offset; its rotation is left to step 4);
/// 2. magnetometer: the ellipsoid of the shot means weighted by their counts (the full model
///    whenever its fit is well conditioned, else the model [`fit_auto`](crate::fit::ellipsoid::fit_auto) chooses);
/// 3. the magnetometer's rotation into the accelerometer frame from the dip over the shot means
///    ([`fit_misalignment`]; the identity if unobservable);
/// 4. [`fit_runs`] on the calibrated shot means, composed into both models;
/// 5. the quality figures and the verdict, by the session's rules (no runs: the limitation that
///    the body axes are the sensors' own; runs that cannot be used: a refusal).
///
/// The accelerometer needs at least [`AccelOptions::min_distinct`] (9) distinct directions;
/// 24 shots (two roll runs of eight at different pointing directions and eight free ones) are
/// plenty. Each step visits the shots once or a few times; only the accelerometer calibrator
/// holds the shot means (up to its capacity of 128; further shots are left out of the sphere
/// fit only and counted in [`AccelFit::poses_dropped`](crate::fit::accel::AccelFit)).
///
/// On simulated LSM303AGR-like shots (2 s each, hand tremor; accelerometer 2° off the device
/// axes; two roll runs of eight and eight free shots; four seeds) the within-run heading spread of
/// body x goes from 1.5-1.9° to 0.08-0.17° (the true parameters give 0.09-0.19°: the tremor),
/// and the heading RMS over 36 independent test poses from 1.5-1.7° to 0.12-0.18° (true
/// parameters 0.09-0.11°).
///
/// # Errors
/// When the accelerometer or the magnetometer cannot be fitted at all. A failed run alignment
/// is not an error: the report then carries the unaligned calibration and the reason
/// ([`Report::runs`]).
pub fn calibrate_shots<T: Real, S: Shots<T> + ?Sized>(
    shots: &S,
    options: &ShotOptions<T>,
) -> Result<Report<T>, CalibrateError<T>> {
    // 1. Accelerometer.
    let mut calibrator: AccelCalibrator<T> = AccelCalibrator::with_options(options.accel);
    let mut first_error = None;
    let (mut count, mut has_runs) = (0usize, false);
    shots.for_each(|shot| {
        count += 1;
        has_runs |= shot.run.is_some();
        match calibrator.add_pose(&shot.accel, shot.count.max(1), &shot.accel_std) {
            // Beyond the calibrator's capacity a shot only misses the sphere fit (counted in
            // `AccelFit::poses_dropped`); the other steps still use it.
            Ok(()) | Err(AccelError::TooManyPoses) => {}
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    });
    if let Some(e) = first_error {
        return Err(CalibrateError::Accel(e));
    }
    let accel = calibrator.fit().map_err(CalibrateError::Accel)?;
    let accel_cal = accel.calibration;

    // 2. Magnetometer ellipsoid over the shot means, weighted by their counts.
    let points = shots.map(|shot| (shot.mag, c::<T>(shot.count.max(1) as f64)));
    let (mag, _) = fit_magnetometer(&points, &options.ellipsoid, ModelPolicy::WhenConditioned)?;
    let unit_mag = mag.fit.ellipsoid.mag_calibration();

    // 3. Misalignment from the dip over the shot means, gravity-weighted.
    let tolerance = c(misalignment::DEFAULT_GRAVITY_TOLERANCE);
    let weighted = |mag_cal: crate::MagCalibration<T>| {
        shots.map(move |shot| {
            let a = accel_cal.apply(&shot.accel);
            let m = mag_cal.apply(&shot.mag);
            (a, m, misalignment::gravity_weight(&a, tolerance))
        })
    };
    let misalignment = fit_misalignment(&weighted(unit_mag), &options.misalignment);
    let mag_cal = compose_mag(&mag, &misalignment);
    let statistics = quality::dip_statistics(&weighted(mag_cal));
    let dip = match (&misalignment, statistics) {
        (Ok(m), Some((_, spread))) => Some((m.dip, spread)),
        (Ok(m), None) => Some((m.dip, T::zero())),
        (Err(_), statistics) => statistics,
    };

    // 4. Run alignment on the calibrated shot means.
    let unaligned = Calibration::new(accel_cal, mag_cal);
    let run_samples = shots.map(|shot| {
        RunSample::new(
            accel_cal.apply(&shot.accel),
            mag_cal.apply(&shot.mag),
            shot.run,
        )
    });
    let runs = fit_runs(&run_samples, &options.align);
    let body_axes = match (&runs, has_runs) {
        (Ok(_), _) => BodyAxes::Known,
        (Err(_), false) => BodyAxes::Unknown,
        (Err(_), true) => BodyAxes::RunsUnusable,
    };

    // 5. Quality and verdict, by the session's rules.
    let mut coverage = Coverage::new();
    shots.for_each(|shot| {
        coverage.add(&mag_cal.apply(&shot.mag));
    });
    finish(
        Finished {
            accel: Some(accel),
            still: None,
            mag,
            full_model_needed: None,
            misalignment,
            dip,
            coverage,
            runs: Some(runs),
            unaligned,
            inputs: count,
            field: (mag.fit.rms, mag.fit.used, mag.fit.rejected),
        },
        None,
        body_axes,
        options.expected,
        &options.acceptance,
    )
}
