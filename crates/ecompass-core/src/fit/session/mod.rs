//! A whole calibration, one pipeline for every input shape: a session (six positions and a
//! rotation, or a continuous recording), static shots ([`calibrate_shots`]) and
//! magnetometer-only logs (a session with a given accelerometer calibration).
//!
//! The steps, in the order the physics needs; each input shape has its own front (how the
//! accelerometer is fitted, which pairs feed the dip) and shares the rest:
//!
//! 1. **Accelerometer** ([`accel`](crate::fit::accel)): labelled Table 1 samples by eq. 6, or,
//!    without labels, still segments assigned to the nearest position; the still moments of the
//!    rotation (unlabelled samples of the magnetometer set) are added as poses of unknown
//!    orientation, so the |A| = 1 g sphere fixes scale, skew and offset and the positions only
//!    the rotation. Or an accelerometer calibration given by the caller (re-fitting only the
//!    magnetometer after a new enclosure; a magnetometer-only log). Shots: the sphere over the
//!    shot means.
//! 2. **Magnetometer ellipsoid** ([`ellipsoid::fit_auto`]): hard iron and symmetric soft iron,
//!    robust to spikes, with the model chosen from the coverage (full, diagonal, sphere,
//!    circle) and the reason recorded.
//! 3. **Misalignment** ([`fit_misalignment`]): the rotation `Q` from the corrected magnetometer
//!    into the accelerometer frame from the constant dip, so `P = s·Q·W` (seed eq. 9 with its
//!    12 parameters). Unobservable (planar motion) → `Q = I`, said in the report.
//! 4. **Runs** ([`fit_runs`]): the body axes from roll runs and level turns, when recorded.
//! 5. **Reference, quality and verdict**: the reference field and dip stored with the
//!    calibration, the [`Quality`] figures, and the [`Verdict`] of
//!    [`verdict`](crate::fit::verdict) (with an [`Expected`] field when the caller knows one).
//!
//! No heap: the fits visit the sample sets a bounded number of times.

mod accel_step;
mod batch;
mod calibrator;
pub(super) mod pairs;
mod quality;
mod shots;

pub use calibrator::{Calibrator, Missing, Progress, Stage, DEFAULT_CAPACITY};

pub use shots::{calibrate_shots, Shot, ShotOptions, Shots};

use crate::fit::accel::{AccelError, AccelFit, AccelOptions};
use crate::fit::alignment::{fit_runs, AlignError, AlignOptions, Run, RunAlignment, RunSamples};
use crate::fit::coverage::Coverage;
use crate::fit::ellipsoid::{
    self, mag_of, AutoFit, Ellipsoid, EllipsoidError, EllipsoidFit, FitOptions, ModelPolicy, Points,
};
use crate::fit::misalignment::{self, fit_misalignment, Misalignment, MisalignmentError};
use crate::fit::still::{StillConfig, StillReport};
use crate::fit::verdict::{judge, BodyAxes, Evidence, Expected};
use crate::fit::{Position, Sample, Samples, Source};
use crate::{c, degrees, radians, AccelCalibration, Calibration, MagCalibration, Real};
use accel_step::AccelStep;
use core::fmt;
use nalgebra::Matrix3;

pub use crate::fit::verdict::{Acceptance, Problem, Quality, Verdict};

/// One recorded sample and what the recording says about it: the Table 1 position it was
/// taken in, the run it belongs to.
pub trait Recorded<T> {
    /// The readings.
    fn sample(&self) -> &Sample<T>;
    /// The Table 1 position, when labelled.
    fn position(&self) -> Option<Position> {
        None
    }
    /// The roll run or level turn, when in one.
    fn run(&self) -> Option<Run> {
        None
    }
}

impl<T> Recorded<T> for Sample<T> {
    fn sample(&self) -> &Sample<T> {
        self
    }
}

impl<T> Recorded<T> for (Sample<T>, Option<Position>) {
    fn sample(&self) -> &Sample<T> {
        &self.0
    }
    fn position(&self) -> Option<Position> {
        self.1
    }
}

impl<T> Recorded<T> for (Sample<T>, Option<Position>, Option<Run>) {
    fn sample(&self) -> &Sample<T> {
        &self.0
    }
    fn position(&self) -> Option<Position> {
        self.1
    }
    fn run(&self) -> Option<Run> {
        self.2
    }
}

/// A recording for [`calibrate`]: any [`Source`] of [`Recorded`] samples (plain [`Sample`]s,
/// `(Sample, Option<Position>)` or `(Sample, Option<Position>, Option<Run>)`).
pub trait Labelled<T>: Source<Item: Recorded<T>> {}

impl<T, S: Source + ?Sized> Labelled<T> for S where S::Item: Recorded<T> {}

/// Where the accelerometer calibration comes from.
#[derive(Debug)]
pub enum AccelInput<'a, L: ?Sized, T> {
    /// Fit it from these samples (labelled positions, or a continuous recording).
    Fit(&'a L),
    /// Use this calibration as it is.
    Given(AccelCalibration<T>),
}

impl<L: ?Sized, T: Copy> Clone for AccelInput<'_, L, T> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<L: ?Sized, T: Copy> Copy for AccelInput<'_, L, T> {}

/// Settings of [`calibrate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SessionOptions<T> {
    /// Still-segment detection (window, thresholds) at the recording's sample rate.
    pub still: StillConfig<T>,
    /// Largest angle from a Table 1 axis for an unlabelled still segment to count as that
    /// position, radians (default 12°: a device resting on a face is within a few degrees;
    /// a pause of the rotation that happens to be near an axis is usually farther, and is
    /// used as a pose of unknown orientation instead).
    pub position_angle: T,
    /// Accelerometer fit settings.
    pub accel: AccelOptions<T>,
    /// Magnetometer ellipsoid settings.
    pub ellipsoid: FitOptions<T>,
    /// Misalignment settings.
    pub misalignment: misalignment::MisalignmentOptions<T>,
    /// Run alignment (roll runs and level turns among the samples; the misalignment between
    /// the sensors is already fitted from the still samples, so by default the runs fix only
    /// the body rotation).
    pub runs: AlignOptions<T>,
    /// Acceptance thresholds.
    pub acceptance: Acceptance<T>,
    /// The field the calibration should measure, when known (judged by the verdict).
    pub expected: Option<Expected<T>>,
}

impl<T: Real> SessionOptions<T> {
    /// Defaults for a recording at `rate_hz`.
    pub fn for_rate(rate_hz: f64) -> Self {
        SessionOptions {
            still: StillConfig::for_rate(rate_hz),
            position_angle: radians(c(12.0)),
            accel: AccelOptions::default(),
            ellipsoid: FitOptions::default(),
            misalignment: misalignment::MisalignmentOptions::default(),
            runs: AlignOptions {
                misalignment: false,
                ..AlignOptions::default()
            },
            acceptance: Acceptance::default(),
            expected: None,
        }
    }
}

impl<T: Real> Default for SessionOptions<T> {
    /// [`SessionOptions::for_rate`] at 50 Hz.
    fn default() -> Self {
        Self::for_rate(50.0)
    }
}

/// Why [`calibrate`] produced nothing at all.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CalibrateError<T> {
    /// The accelerometer could not be calibrated.
    Accel(AccelError<T>),
    /// No ellipsoid (not even a sphere or a circle) could be fitted to the magnetometer.
    Mag(EllipsoidError),
    /// The combined calibration is not finite or not invertible.
    InvalidResult,
}

impl<T: Real + fmt::Display + fmt::LowerExp> fmt::Display for CalibrateError<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CalibrateError::Accel(e) => write!(f, "accelerometer: {e}"),
            CalibrateError::Mag(e) => write!(f, "magnetometer: {e}"),
            CalibrateError::InvalidResult => {
                f.write_str("the calibration is not finite or not invertible")
            }
        }
    }
}

/// A complete calibration with everything it was made from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Report<T> {
    /// The calibration, with the reference field and dip for the disturbance check.
    pub calibration: Calibration<T>,
    /// The accelerometer fit (`None` when the calibration was given).
    pub accel: Option<AccelFit<T>>,
    /// What the still detector found in the accelerometer data (unlabelled recordings) and in
    /// the rotation.
    pub still: Option<StillReport>,
    /// The magnetometer ellipsoid, with the model chosen and why.
    pub mag: AutoFit<T>,
    /// When the coverage suggested a reduced model but it left clearly more residual than the
    /// full ellipsoid (soft iron off the axes), the reduced model's relative RMS; the full model
    /// was used.
    pub full_model_needed: Option<T>,
    /// The misalignment, or why it could not be determined.
    pub misalignment: Result<Misalignment<T>, MisalignmentError<T>>,
    /// The run alignment (`None` when no run was recorded), or why it could not be applied.
    pub runs: Option<Result<RunAlignment<T>, AlignError<T>>>,
    /// The calibration before the run alignment (equal to `calibration` without one).
    pub unaligned: Calibration<T>,
    /// Samples (or shots) the calibration was made from.
    pub inputs: usize,
    /// The quality figures.
    pub quality: Quality<T>,
    /// Accepted or refused, with reasons.
    pub verdict: Verdict<T>,
}

/// Calibrates both sensors. `mag_data` holds the rotation (and may hold labelled positions:
/// all its samples feed the ellipsoid; only unlabelled ones feed the accelerometer's poses; the
/// samples in runs align the body axes).
///
/// # Errors
/// When a fit produces nothing at all. A calibration that was computed but fails the
/// [`Acceptance`] thresholds is returned with a refusing [`Verdict`] instead.
pub fn calibrate<T, A, M>(
    accel_input: AccelInput<'_, A, T>,
    mag_data: &M,
    options: &SessionOptions<T>,
) -> Result<Report<T>, CalibrateError<T>>
where
    T: Real,
    A: Labelled<T> + ?Sized,
    M: Labelled<T> + ?Sized,
{
    run(
        &batch::Batch {
            accel_input,
            data: mag_data,
        },
        options,
    )
}

/// What the pipeline reads from a recording, whatever its shape: a whole recording
/// ([`calibrate`]) or what a [`Calibrator`] kept of a stream.
trait Front<T: Real> {
    /// Step 1: the accelerometer calibration, its fit and what the still detector found.
    fn accelerometer(&self, options: &SessionOptions<T>)
        -> Result<AccelStep<T>, CalibrateError<T>>;
    /// The samples the magnetometer fits, the dip fallback and the coverage read (raw).
    fn samples(&self) -> impl Samples<T> + '_;
    /// `calibration` scaled so the still poses have |A| = 1 g ([`accel_step::unit_scale`]).
    fn unit_scale(
        &self,
        calibration: &AccelCalibration<T>,
        options: &SessionOptions<T>,
    ) -> AccelCalibration<T>;
    /// The misalignment fit's stillness-weighted pairs under these calibrations.
    fn dip_pairs(
        &self,
        accel: AccelCalibration<T>,
        mag: MagCalibration<T>,
        options: &SessionOptions<T>,
    ) -> impl misalignment::Pairs<T> + Taps + '_;
    /// The white (sample-to-sample) part of the dip's scatter of single samples under these
    /// calibrations ([`quality::dip_white_noise`]).
    fn white_noise(
        &self,
        accel: AccelCalibration<T>,
        mag: MagCalibration<T>,
        options: &SessionOptions<T>,
    ) -> Option<T>;
    /// The white (sample-to-sample) noise of the field relative to its strength, and the mean
    /// of `1/k` over the points the ellipsoid is fitted to (`k` samples averaged into each):
    /// `None` when every point is one sample. The ellipsoid over block means sees the noise
    /// divided by `√k`; the rejection and the judged residual are the per-sample ones.
    fn field_white_noise(&self) -> Option<(T, T)> {
        None
    }
    /// The samples behind the fitted points, `(used, rejected)`, a point rejected when its
    /// residual from `ellipsoid` exceeds `limit` (as the fit rejects): `None` when every point
    /// is one sample. A block of `k` samples rejected is `k` samples rejected.
    fn outlier_samples(&self, _ellipsoid: &Ellipsoid<T>, _limit: T) -> Option<(usize, usize)> {
        None
    }
    /// Whether any sample is in a run.
    fn has_runs(&self) -> bool;
    /// The samples in runs, calibrated by `unaligned`.
    fn run_samples(&self, unaligned: Calibration<T>) -> impl RunSamples<T> + '_;
    /// Samples the calibration was made from.
    fn inputs(&self) -> usize;
}

/// Pairs that average several samples each.
trait Taps {
    /// Mean number of samples averaged into a pair over the visits so far.
    fn mean_taps(&self) -> f64;
}

/// Steps 2-5 after the front's accelerometer step: the one pipeline.
fn run<T: Real, F: Front<T>>(
    front: &F,
    options: &SessionOptions<T>,
) -> Result<Report<T>, CalibrateError<T>> {
    // 1. Accelerometer.
    let (accel_cal, accel_fit, still) = front.accelerometer(options)?;

    // 2. Magnetometer ellipsoid.
    let samples = front.samples();
    // Points that average several samples scatter less than the samples: outliers are judged
    // against the samples' scatter (the white noise as the robust scale's floor), as over the
    // whole recording.
    let field_white = front.field_white_noise();
    let mut ellipsoid_options = options.ellipsoid;
    if let Some((white, _)) = field_white {
        ellipsoid_options.min_sigma = ellipsoid_options.min_sigma.max(white);
    }
    let (mag, full_model_needed) = fit_magnetometer(
        &mag_of(&samples),
        &ellipsoid_options,
        ModelPolicy::WhenItFitsBetter,
    )?;
    let ellipsoid = mag.fit.ellipsoid;
    let unit_mag = ellipsoid.mag_calibration();

    // 3. Misalignment from the dip. The still samples are found by |A| ≈ 1 g; a given
    // accelerometer calibration may carry an overall scale error (readings in m/s² of an
    // uncalibrated chip), which changes no direction, so it is normalised out for the weights.
    let weighting_accel = front.unit_scale(&accel_cal, options);
    let still_pairs = front.dip_pairs(weighting_accel, unit_mag, options);
    let misalignment = fit_dip(&still_pairs, &options.misalignment);
    let mag_cal = compose_mag(&mag, &misalignment);

    // The dip and its spread. No dip at all when no sample has a usable accelerometer reading
    // (a magnetometer-only log): then there is no dip reference either.
    let measured_dip = match misalignment {
        Ok(m) => Some((m.dip, m.dip_spread)),
        Err(_) => quality::dip_statistics(&misalignment::Corrected::new(
            &samples,
            weighting_accel,
            mag_cal,
        )),
    };
    let mut dip = measured_dip;
    // The part of the spread that per-sample noise (hand jitter, sensor noise) explains is no
    // inconsistency of the sensors: only the rest is judged.
    if let (Some((_, spread)), Some(white)) = (
        dip.as_mut(),
        front.white_noise(weighting_accel, mag_cal, options),
    ) {
        // The fit saw the white noise averaged over its pairs' taps (when it ran: otherwise the
        // spread is the raw samples').
        let taps = if misalignment.is_ok() {
            still_pairs.mean_taps()
        } else {
            1.0
        };
        let white = white / c::<T>(taps).sqrt();
        *spread = (*spread * *spread - white * white).max(T::zero()).sqrt();
    }

    // 4. Runs: only their own samples (the misalignment was fitted from the still samples;
    // refitting it here from every sample, moving ones included, would let hand motion in).
    let unaligned = Calibration::new(accel_cal, mag_cal);
    let runs = front
        .has_runs()
        .then(|| fit_runs(&front.run_samples(unaligned), &options.runs));
    let body_axes = match (&runs, &accel_fit) {
        (Some(Ok(_)), _) | (_, None) => BodyAxes::Known,
        (_, Some(fit)) if fit.method != crate::fit::accel::AccelMethod::SphereOnly => {
            BodyAxes::Known
        }
        (Some(Err(_)), Some(_)) => BodyAxes::RunsUnusable,
        (None, Some(_)) => BodyAxes::Unknown,
    };

    // 5. Reference, quality, verdict.
    let mut coverage = Coverage::new();
    samples.for_each(|s| {
        coverage.add(&mag_cal.apply(&s.mag));
    });
    let judged_accel = accel_fit
        .as_ref()
        .filter(|fit| fit.method != crate::fit::accel::AccelMethod::SphereOnly);
    finish(
        Finished {
            accel: accel_fit,
            still,
            mag,
            full_model_needed,
            misalignment,
            dip,
            coverage,
            runs,
            unaligned,
            inputs: front.inputs(),
            field: field_figures(front, &mag.fit, field_white, &ellipsoid_options),
        },
        judged_accel.copied().as_ref(),
        body_axes,
        options.expected,
        &options.acceptance,
    )
}

/// The misalignment from the dip ([`fit_misalignment`]). When the robust re-weighting has
/// starved the fit of orientations (it reports the rotation unobservable) or keeps re-weighting
/// without settling (not converged), although the plain least-squares fit over the same pairs
/// sees enough of them, that fit is used: measured on the streaming calibrator's blocks, where a
/// few still blocks set the robust scale and the moving ones fell beyond it; outliers it lets
/// in show in the dip spread, which the verdict judges.
fn fit_dip<T: Real, P: misalignment::Pairs<T> + ?Sized>(
    pairs: &P,
    options: &misalignment::MisalignmentOptions<T>,
) -> Result<Misalignment<T>, MisalignmentError<T>> {
    let robust = fit_misalignment(pairs, options);
    let starved = matches!(
        robust,
        Err(MisalignmentError::Unobservable { .. } | MisalignmentError::NotConverged { .. })
    );
    if !starved || matches!(options.loss, misalignment::Loss::LeastSquares) {
        return robust;
    }
    let plain = misalignment::MisalignmentOptions {
        loss: misalignment::Loss::LeastSquares,
        ..*options
    };
    fit_misalignment(pairs, &plain).or(robust)
}

/// The magnetometer ellipsoid under `policy` ([`ellipsoid::fit_with_policy`]).
fn fit_magnetometer<T: Real, P: Points<T> + ?Sized>(
    points: &P,
    options: &FitOptions<T>,
    policy: ModelPolicy,
) -> Result<(AutoFit<T>, Option<T>), CalibrateError<T>> {
    ellipsoid::fit_with_policy(points, options, policy).map_err(CalibrateError::Mag)
}

/// The magnetometer calibration `M = Q·s·W·(R − c)`: the ellipsoid, scaled to the field, rotated
/// into the accelerometer frame by the misalignment (the identity when it is unknown).
fn compose_mag<T: Real>(
    mag: &AutoFit<T>,
    misalignment: &Result<Misalignment<T>, MisalignmentError<T>>,
) -> MagCalibration<T> {
    let ellipsoid = mag.fit.ellipsoid;
    let rotation = misalignment.map_or(Matrix3::identity(), |m| m.rotation);
    MagCalibration::from_parts(
        &(rotation * ellipsoid.matrix * ellipsoid.field_scale()),
        &ellipsoid.centre,
    )
}

/// What every input shape has computed when its fits are done.
struct Finished<T> {
    accel: Option<AccelFit<T>>,
    still: Option<StillReport>,
    mag: AutoFit<T>,
    full_model_needed: Option<T>,
    misalignment: Result<Misalignment<T>, MisalignmentError<T>>,
    /// Mean dip and its judged spread; `None` without gravity.
    dip: Option<(T, T)>,
    coverage: Coverage<T>,
    runs: Option<Result<RunAlignment<T>, AlignError<T>>>,
    unaligned: Calibration<T>,
    inputs: usize,
    /// The |M| residual (relative RMS) and the points used and rejected, per sample.
    field: (T, usize, usize),
}

/// The ellipsoid's residual and its used and rejected points as a fit over the samples would
/// count them ([`Front::field_white_noise`], [`Front::outlier_samples`]); a fit over single
/// samples as it is.
fn field_figures<T: Real, F: Front<T>>(
    front: &F,
    fit: &EllipsoidFit<T>,
    white: Option<(T, T)>,
    options: &FitOptions<T>,
) -> (T, usize, usize) {
    // The residual of a single sample: a block mean of `k` has lost `(1 − 1/k)·σ²` of the
    // white noise, which a sample carries.
    let rms = white.map_or(fit.rms, |(white, inv_taps)| {
        let lost = white * white * (T::one() - inv_taps).max(T::zero());
        (fit.rms * fit.rms + lost).sqrt()
    });
    let (used, rejected) = front
        .outlier_samples(&fit.ellipsoid, options.reject * fit.sigma)
        .unwrap_or((fit.used, fit.rejected));
    (rms, used, rejected)
}

/// The last step of every input shape: the reference stored with the calibration, the run
/// alignment applied, the quality figures and the verdict.
fn finish<T: Real>(
    done: Finished<T>,
    judged_accel: Option<&AccelFit<T>>,
    body_axes: BodyAxes,
    expected: Option<Expected<T>>,
    acceptance: &Acceptance<T>,
) -> Result<Report<T>, CalibrateError<T>> {
    let field = done.mag.fit.ellipsoid.field_scale();
    let (dip, dip_spread) = done.dip.unwrap_or((T::zero(), T::zero()));
    let mut unaligned = done.unaligned;
    if field.is_finite() && field > T::zero() && dip.is_finite() && done.dip.is_some() {
        unaligned = unaligned.with_reference(field, dip);
    }
    if !unaligned.is_valid() {
        return Err(CalibrateError::InvalidResult);
    }
    let calibration = match &done.runs {
        Some(Ok(alignment)) => alignment.apply(&unaligned),
        _ => unaligned,
    };
    if !calibration.is_valid() {
        return Err(CalibrateError::InvalidResult);
    }
    let (field_rms, mag_used, mag_rejected) = done.field;
    let quality = Quality {
        field,
        field_rms,
        dip,
        dip_spread,
        coverage: done.coverage.fraction(),
        heading_uncertainty: quality::heading_uncertainty(
            &done.mag.fit,
            &done.misalignment,
            done.accel.as_ref(),
            dip,
        ),
        mag_used,
        mag_rejected,
    };
    let verdict = judge(
        &Evidence {
            quality: &quality,
            model: done.mag.fit.model,
            misalignment: &done.misalignment,
            accel: judged_accel,
            gravity: done.dip.is_some(),
            body_axes,
            reference: expected,
        },
        acceptance,
    );
    Ok(Report {
        calibration,
        accel: done.accel,
        still: done.still,
        mag: done.mag,
        full_model_needed: done.full_model_needed,
        misalignment: done.misalignment,
        runs: done.runs,
        unaligned,
        inputs: done.inputs,
        quality,
        verdict,
    })
}

impl<T: Real + fmt::Display + fmt::LowerExp> fmt::Display for Report<T> {
    /// The quality report: what each fit did, the figures, and the verdict with its reasons.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let q = &self.quality;
        match &self.accel {
            Some(fit) => write!(f, "{fit}")?,
            None => writeln!(f, "accelerometer: calibration given, not fitted")?,
        }
        if let Some(still) = &self.still {
            let found: usize = still.per_position.iter().sum();
            writeln!(
                f,
                "  still segments: {} found ({} at Table 1 positions, {} other poses, {} too short)",
                still.segments, found, still.unknown, still.too_short
            )?;
        }
        writeln!(f, "magnetometer: {}", self.mag.fit.model)?;
        writeln!(f, "  model choice: {}", self.mag.reason)?;
        if let Some(reduced) = self.full_model_needed {
            writeln!(
                f,
                "  the reduced model left {:.2} % RMS: the soft iron needs the full ellipsoid, used instead",
                reduced * c(100.0)
            )?;
        }
        writeln!(
            f,
            "  |M| residual {:.2} % RMS over {} samples ({} rejected as outliers)",
            q.field_rms * c(100.0),
            q.mag_used,
            q.mag_rejected
        )?;
        match &self.misalignment {
            Ok(m) => writeln!(
                f,
                "  misalignment to the accelerometer: {:.2}° (dip fit over {} samples, observability {:.2})",
                m.angle_deg(),
                m.samples_used,
                m.observability
            )?,
            Err(e) => writeln!(f, "  misalignment not determined: {e}")?,
        }
        match &self.runs {
            Some(Ok(alignment)) => write!(f, "run alignment:\n{alignment}")?,
            Some(Err(e)) => writeln!(f, "run alignment not applied: {e}")?,
            None => {}
        }
        writeln!(
            f,
            "field strength {:.4} (in the magnetometer's input unit)",
            q.field
        )?;
        if self.calibration.reference.is_some() {
            writeln!(
                f,
                "dip {:.2}°, spread {:.2}° RMS",
                degrees(q.dip),
                degrees(q.dip_spread)
            )?;
        } else {
            writeln!(f, "dip not measured")?;
        }
        writeln!(
            f,
            "coverage of field directions {:.0} %",
            q.coverage * c(100.0)
        )?;
        // A misalignment not determined is not in the figure: say so next to it.
        let without = if self.misalignment.is_err() {
            " (the misalignment to the accelerometer not included: not determined)"
        } else {
            ""
        };
        writeln!(
            f,
            "estimated heading uncertainty from the calibration {:.2}°{without}",
            degrees(q.heading_uncertainty)
        )?;
        write!(f, "{}", self.verdict)
    }
}
