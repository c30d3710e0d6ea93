//! A whole calibration: accelerometer, magnetometer ellipsoid, misalignment, quality, verdict.
//!
//! [`calibrate`] drives the individual fits in the order the physics needs:
//!
//! 1. **Accelerometer** ([`accel`](crate::fit::accel)): labelled Table 1 samples by eq. 6, or,
//!    without labels, still segments assigned to the nearest position; the still moments of the
//!    rotation (unlabelled samples of the magnetometer set) are added as poses of unknown
//!    orientation, so the |A| = 1 g sphere fixes scale, skew and offset and the positions only
//!    the rotation. Or an accelerometer calibration given by the caller (re-fitting only the
//!    magnetometer after a new enclosure).
//! 2. **Magnetometer ellipsoid** ([`ellipsoid::fit_auto`]): hard iron and symmetric soft iron,
//!    robust to spikes, with the model chosen from the coverage (full, diagonal, sphere,
//!    circle) and the reason recorded.
//! 3. **Misalignment** ([`fit_misalignment`]): the rotation `Q` from the corrected magnetometer
//!    into the accelerometer frame from the constant dip, so `P = s·Q·W` (seed eq. 9 with its
//!    12 parameters). Unobservable (planar motion) → `Q = I`, said in the report.
//! 4. **Quality** ([`Quality`]) and a [`Verdict`] against [`Acceptance`] thresholds.
//!
//! No heap: the fits visit the sample sets a bounded number of times.

use crate::fit::accel::{AccelCalibrator, AccelError, AccelFit, AccelOptions, Blocks, Labelling};
use crate::fit::coverage::Coverage;
use crate::fit::ellipsoid::{
    self, AutoFit, EllipsoidFit, EllipsoidModel, FitError, FitOptions, MagOf,
};
use crate::fit::misalignment::{self, fit_misalignment, Misalignment, MisalignmentError, Pairs};
use crate::fit::still::{StillConfig, StillDetector, StillReport};
use crate::fit::{Position, Sample, Samples};
use crate::{c, degrees, radians, AccelCalibration, Calibration, MagCalibration, Real};
use core::cell::Cell;
use core::fmt;
use nalgebra::{Matrix3, Vector3};

/// Samples with an optional Table 1 label, visited in the same order each time.
pub trait Labelled<T> {
    /// Calls `f(sample, label)` for every sample, in order.
    fn for_each_labelled<F: FnMut(&Sample<T>, Option<Position>)>(&self, f: F);
}

impl<T> Labelled<T> for [(Sample<T>, Option<Position>)] {
    fn for_each_labelled<F: FnMut(&Sample<T>, Option<Position>)>(&self, mut f: F) {
        self.iter().for_each(|(s, p)| f(s, *p));
    }
}

impl<T> Labelled<T> for [Sample<T>] {
    fn for_each_labelled<F: FnMut(&Sample<T>, Option<Position>)>(&self, mut f: F) {
        self.iter().for_each(|s| f(s, None));
    }
}

/// All samples of a labelled set, labels dropped.
struct All<'a, L: ?Sized>(&'a L);

impl<T, L: Labelled<T> + ?Sized> Samples<T> for All<'_, L> {
    fn for_each<F: FnMut(&Sample<T>)>(&self, mut f: F) {
        self.0.for_each_labelled(|s, _| f(s));
    }
}

/// Only the unlabelled samples of a labelled set (the rotation part of a session).
struct Unlabelled<'a, L: ?Sized>(&'a L);

impl<T, L: Labelled<T> + ?Sized> Samples<T> for Unlabelled<'_, L> {
    fn for_each<F: FnMut(&Sample<T>)>(&self, mut f: F) {
        self.0.for_each_labelled(|s, label| {
            if label.is_none() {
                f(s)
            }
        });
    }
}

/// Longest delay line of [`StillPairs`]: half a still window.
const MAX_HALF_WINDOW: usize = 32;

/// Samples either side of a pair that [`StillPairs`] averages into it when smoothing.
const SMOOTH_HALF: usize = 2;

/// [`StillPairs`] averages a pair with its neighbours only where the field turns by at most
/// this angle (degrees) over the span: the direction of a centred mean then moves by about
/// `θ²/8` (0.08° at 6°), against a noise cut by up to five-fold.
const SMOOTH_MAX_TURN_DEG: f64 = 6.0;

/// Length of the delay line of [`StillPairs`]: half a still window plus the smoothing span.
const DELAY_LEN: usize = MAX_HALF_WINDOW + SMOOTH_HALF + 1;

/// Raw samples as misalignment pairs: both calibrations applied on the fly, each pair weighted
/// by its stillness (the still detector's weight of the window centred on it, through a delay
/// line of half a window) times the gravity weight of `| |a| − 1 g |`. Hand motion tilts the
/// accelerometer without changing |a| much, so stillness, not |a| alone, picks the samples whose
/// dip is trustworthy. Fixed memory: the detector's ring plus a delay line of 35 samples.
///
/// With `smooth`, each pair is the centred mean of the [`SMOOTH_HALF`] pairs either side and
/// itself (fewer at the ends). White jitter on the accelerometer biases the dip fit: noise
/// across `â` adds `σ²·(1 − (â·Q m̂)²)` to every squared residual, which a rotation can lower
/// by raising the dip where the coverage is uneven (measured: 0.3-0.6° of misalignment at
/// 0.03 g). Averaging five samples cuts that noise variance, and so the bias, five-fold; a
/// centred mean of a steadily turning vector keeps its direction to second order in the turn
/// over the window, and `a` and `m` are averaged alike.
struct StillPairs<'a, S: ?Sized, T> {
    samples: &'a S,
    accel: AccelCalibration<T>,
    mag: MagCalibration<T>,
    still: StillConfig<T>,
    smooth: bool,
    /// Samples averaged into the pairs emitted so far, and those pairs (for the mean taps).
    taps: Cell<usize>,
    pairs: Cell<usize>,
}

impl<'a, S: ?Sized, T> StillPairs<'a, S, T> {
    fn new(
        samples: &'a S,
        accel: AccelCalibration<T>,
        mag: MagCalibration<T>,
        still: StillConfig<T>,
        smooth: bool,
    ) -> Self {
        StillPairs {
            samples,
            accel,
            mag,
            still,
            smooth,
            taps: Cell::new(0),
            pairs: Cell::new(0),
        }
    }

    /// Mean number of samples averaged into a pair over the visits so far (1 without smoothing).
    fn mean_taps(&self) -> f64 {
        match self.pairs.get() {
            0 => 1.0,
            n => self.taps.get() as f64 / n as f64,
        }
    }
}

impl<S: Samples<T> + ?Sized, T: Real> Pairs<T> for StillPairs<'_, S, T> {
    fn for_each_pair<F: FnMut(&Vector3<T>, &Vector3<T>, T)>(&self, mut f: F) {
        let mut detector: StillDetector<T> = StillDetector::new(self.still);
        let half = ((detector.window_len().saturating_sub(1)) / 2).min(MAX_HALF_WINDOW - 1);
        // The pair emitted lags the newest by at least `lag`: half a window, or the smoothing
        // span when that is longer.
        let span = if self.smooth { SMOOTH_HALF } else { 0 };
        let lag = half.max(span);
        let mut delay = [(Vector3::zeros(), Vector3::zeros()); DELAY_LEN];
        let (mut pushed, mut emitted) = (0usize, 0usize);
        let tolerance = c(misalignment::DEFAULT_GRAVITY_TOLERANCE);
        // The pair `index`, averaged over up to `span` pairs either side (as many on each side,
        // non-finite ones left out), given that `pushed` pairs have arrived.
        let max_turn = radians(c::<T>(SMOOTH_MAX_TURN_DEG)).cos();
        let pair_at =
            |delay: &[(Vector3<T>, Vector3<T>); DELAY_LEN], index: usize, pushed: usize| {
                let mut h = span.min(index).min(pushed.saturating_sub(index + 1));
                // Only over a span the field turns little in: the blur grows with its square.
                while h > 0 {
                    let ends = (
                        delay.get((index - h) % DELAY_LEN),
                        delay.get((index + h) % DELAY_LEN),
                    );
                    let turn = match ends {
                        (Some((_, m0)), Some((_, m1))) => m0.dot(m1) / (m0.norm() * m1.norm()),
                        _ => T::zero(),
                    };
                    if turn >= max_turn {
                        break;
                    }
                    h -= 1;
                }
                self.taps.set(self.taps.get() + 2 * h + 1);
                self.pairs.set(self.pairs.get() + 1);
                let (mut a, mut m, mut n) = (Vector3::zeros(), Vector3::zeros(), 0usize);
                for i in index - h..=index + h {
                    if let Some((pa, pm)) = delay.get(i % DELAY_LEN) {
                        if pa.iter().chain(pm.iter()).all(|x| x.is_finite()) {
                            a += pa;
                            m += pm;
                            n += 1;
                        }
                    }
                }
                match delay.get(index % DELAY_LEN) {
                    Some(p) if n == 0 || h == 0 => *p,
                    _ => {
                        let nf = c::<T>(n as f64);
                        (a / nf, m / nf)
                    }
                }
            };
        let mut emit = |pair: (Vector3<T>, Vector3<T>), still: T| {
            let (a, m) = pair;
            let w = still * misalignment::gravity_weight(&a, tolerance);
            f(&a, &m, w);
        };
        let mut last_weight = T::zero();
        self.samples.for_each(|s| {
            let _ = detector.push(&s.accel, &s.mag);
            let pair = (self.accel.apply(&s.accel), self.mag.apply(&s.mag));
            if let Some(slot) = delay.get_mut(pushed % DELAY_LEN) {
                *slot = pair;
            }
            pushed += 1;
            if let Some(window) = detector.window() {
                last_weight = quasi_static_weight(window.accel_rel_std, self.still.accel_threshold);
                // The window now ends at `pushed − 1`; its centre is `pushed − 1 − half`.
                while emitted + lag < pushed {
                    emit(pair_at(&delay, emitted, pushed), last_weight);
                    emitted += 1;
                }
            } else if pushed - emitted > lag {
                // Before the first full window: no stillness known yet.
                emit(pair_at(&delay, emitted, pushed), T::zero());
                emitted += 1;
            }
        });
        while emitted < pushed {
            emit(pair_at(&delay, emitted, pushed), last_weight);
            emitted += 1;
        }
    }
}

/// The weight of a sample in the dip fit from the relative RMS deviation `rel_std` of the
/// accelerometer about its local mean: the inverse of the variance it adds to the gravity
/// direction, relative to a still sample's, `1 / (1 + (rel_std / threshold)²)`. A still sample
/// weighs about 1; one that jitters by five times the still threshold weighs 1/26, so where every
/// sample jitters alike they all weigh alike and none of the orientations is thrown away.
fn quasi_static_weight<T: Real>(rel_std: T, threshold: T) -> T {
    if !(rel_std.is_finite() && threshold > T::zero()) {
        return T::zero();
    }
    let r = rel_std / threshold;
    T::one() / (T::one() + r * r)
}

/// Smallest conditioning ratio of a full ellipsoid fit used when a reduced model leaves
/// structure in the residual (below it the full fit is degenerate, not just ill-conditioned).
const MIN_FULL_RATIO: f64 = 0.005;

/// A reduced model whose RMS residual exceeds the full model's by this factor misses real soft
/// iron.
const REDUCED_RMS_RATIO: f64 = 1.3;

/// Where the accelerometer calibration comes from.
#[derive(Debug, Clone, Copy)]
pub enum AccelInput<'a, L: ?Sized, T> {
    /// Fit it from these samples (labelled positions, or a continuous recording).
    Fit(&'a L),
    /// Use this calibration as it is.
    Given(AccelCalibration<T>),
}

/// When a calibration is accepted. Relative values are fractions of the field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Acceptance<T> {
    /// Largest RMS of `|M|/field − 1` over the samples used (default 0.03, ArduPilot's 16 mG
    /// "fitness" on a 500 mG field is 0.032).
    pub max_field_rms: T,
    /// Largest spread (RMS) of the dip over still samples, radians (default 3°). Real
    /// hand-held recordings of factory-calibrated sensors scatter by 2-2.5° (BROAD's slow
    /// rotation 2.3°, the ck-explorer tumble 2.3°); a wrong axis sign scatters by tens of
    /// degrees and a magnet moved about by several.
    pub max_dip_spread: T,
    /// Largest estimated heading uncertainty from the calibration itself, radians (default 2°).
    pub max_heading_uncertainty: T,
    /// Largest accelerometer residual at a labelled position, g (default 0.06: a position
    /// placed about 3.5° off; a mislabelled position is off by a whole g).
    pub max_position_residual: T,
    /// Largest fraction of magnetometer samples rejected as outliers (default 0.1).
    pub max_rejected_fraction: T,
    /// Largest misalignment between magnetometer and accelerometer, radians (default 20°).
    /// Sensors in one package or on one board are within a few degrees; more means the data
    /// break the file convention (both sensors in body axes, the accelerometer gravity-positive):
    /// a wrong axis map, or mislabelled positions (a swapped pair mirrors the accelerometer,
    /// which the dip fit meets with a rotation of about 180° and a dip of the wrong sign).
    pub max_misalignment: T,
}

impl<T: Real> Default for Acceptance<T> {
    fn default() -> Self {
        Acceptance {
            max_field_rms: c(0.03),
            max_dip_spread: radians(c(3.0)),
            max_heading_uncertainty: radians(c(2.0)),
            max_position_residual: c(0.06),
            max_rejected_fraction: c(0.1),
            max_misalignment: radians(c(20.0)),
        }
    }
}

/// Settings of [`calibrate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options<T> {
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
    pub misalignment: misalignment::Options<T>,
    /// Acceptance thresholds.
    pub acceptance: Acceptance<T>,
}

impl<T: Real> Options<T> {
    /// Defaults for a recording at `rate_hz`.
    pub fn for_rate(rate_hz: f64) -> Self {
        Options {
            still: StillConfig::for_rate(rate_hz),
            position_angle: radians(c(12.0)),
            accel: AccelOptions::default(),
            ellipsoid: FitOptions::default(),
            misalignment: misalignment::Options::default(),
            acceptance: Acceptance::default(),
        }
    }
}

impl<T: Real> Default for Options<T> {
    /// [`Options::for_rate`] at 50 Hz.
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
    Mag(FitError),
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

/// One reason a calibration is limited or refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Problem<T> {
    /// `|M|` varies too much after calibration (relative RMS): disturbances, spikes, or a model
    /// too simple for the soft iron.
    FieldResidual {
        /// Relative RMS.
        rms: T,
    },
    /// The dip varies too much over still samples (radians): misalignment not resolved, a
    /// moving magnet, or accelerometer errors.
    DipSpread {
        /// RMS spread, radians.
        spread: T,
    },
    /// The calibration's own uncertainty gives too large a heading uncertainty (radians).
    HeadingUncertainty {
        /// Estimated 1σ, radians.
        estimate: T,
    },
    /// A labelled position disagrees with the fit: placed off, mislabelled or moved (g).
    PositionResidual {
        /// The position.
        position: Option<Position>,
        /// |residual| in g.
        residual: T,
    },
    /// Too many magnetometer samples were outliers (spikes or a magnet nearby).
    Outliers {
        /// Fraction of samples rejected.
        fraction: T,
    },
    /// The magnetometer directions are planar (e.g. a robot turning on the floor): the model is
    /// a circle and the heading is valid only near the plane of the recording.
    Planar,
    /// Coverage was partial: a reduced model was fitted (see the model reason).
    ReducedModel(EllipsoidModel),
    /// The misalignment between the sensors could not be determined (planar or too little
    /// motion): the magnetometer's rotation is not calibrated.
    MisalignmentUnknown,
    /// The accelerometer's rotation to the body is not calibrated (no labelled positions).
    AccelRotationUnknown,
    /// No six positions and no runs: the calibration is in the sensors' own (mapped) axes,
    /// which may be tilted from the body's by however the board sits in its case.
    BodyAxesUnknown,
    /// Runs were recorded but could not align the body axes (the reason is in the report).
    RunsUnusable,
    /// No sample had a usable accelerometer reading (a magnetometer-only log): hard and soft
    /// iron only; neither the misalignment nor the dip (nor its disturbance check) is known.
    NoGravity,
    /// The magnetometer's axes are far from the accelerometer's: wrong axis maps or mislabelled
    /// positions, not a mounting error (radians).
    AxesDisagree {
        /// The misalignment angle found, radians.
        angle: T,
    },
}

impl<T: Real + fmt::Display> fmt::Display for Problem<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let pct = |x: T| x * c(100.0);
        match *self {
            Problem::FieldResidual { rms } => write!(
                f,
                "|M| varies by {:.2} % RMS after calibration: magnetic disturbances or spikes",
                pct(rms)
            ),
            Problem::DipSpread { spread } => write!(
                f,
                "the dip angle varies by {:.2}° RMS: sensors inconsistent (moving magnet, motion, or misalignment)",
                degrees(spread)
            ),
            Problem::HeadingUncertainty { estimate } => write!(
                f,
                "estimated heading uncertainty {:.2}° from the fit itself",
                degrees(estimate)
            ),
            Problem::PositionResidual { position, residual } => match position {
                Some(p) => write!(
                    f,
                    "{p} disagrees with the fit by {:.0} mg: placed off, mislabelled or moved",
                    residual * c(1000.0)
                ),
                None => write!(
                    f,
                    "a labelled direction disagrees with the fit by {:.0} mg",
                    residual * c(1000.0)
                ),
            },
            Problem::Outliers { fraction } => write!(
                f,
                "{:.1} % of the magnetometer samples were outliers (spikes or a magnet nearby)",
                pct(fraction)
            ),
            Problem::Planar => f.write_str(
                "the field directions are planar (turns about one axis only): only a circle was fitted; \
                 headings are valid only near the attitude of the recording",
            ),
            Problem::ReducedModel(model) => write!(f, "partial coverage: fitted {model}"),
            Problem::MisalignmentUnknown => f.write_str(
                "the misalignment between magnetometer and accelerometer could not be determined",
            ),
            Problem::AccelRotationUnknown => f.write_str(
                "no labelled positions: the accelerometer's rotation to the body is not calibrated \
                 (record the six positions or roll runs to remove this)",
            ),
            Problem::BodyAxesUnknown => f.write_str(
                "no six positions and no roll runs: calibrated in the sensors' own axes; a tilt \
                 of the board in its case is not corrected (record the six positions or roll runs \
                 to remove this)",
            ),
            Problem::RunsUnusable => f.write_str(
                "the runs could not align the body axes (see the run report): repeat them, \
                 turning about one body axis each",
            ),
            Problem::NoGravity => f.write_str(
                "no accelerometer readings: hard and soft iron only; the misalignment to the \
                 accelerometer and the dip are not estimated (record the accelerometer with the \
                 magnetometer to calibrate them)",
            ),
            Problem::AxesDisagree { angle } => write!(
                f,
                "the magnetometer's axes are {:.0}° from the accelerometer's: mislabelled positions \
                 or a wrong axis map (--axes, --accel-axes, --mag-axes), not a mounting error",
                degrees(angle)
            ),
        }
    }
}

/// Largest number of problems a verdict lists.
pub const MAX_PROBLEMS: usize = 8;

/// The outcome: accepted, accepted with limitations, or refused, with the reasons.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Verdict<T> {
    /// Problems that make the calibration untrustworthy.
    pub(crate) refusals: [Option<Problem<T>>; MAX_PROBLEMS],
    /// Limitations a user should know about.
    pub(crate) limitations: [Option<Problem<T>>; MAX_PROBLEMS],
}

impl<T: Copy> Verdict<T> {
    fn new() -> Self {
        Verdict {
            refusals: [None; MAX_PROBLEMS],
            limitations: [None; MAX_PROBLEMS],
        }
    }

    pub(crate) fn push(list: &mut [Option<Problem<T>>; MAX_PROBLEMS], problem: Problem<T>) {
        if let Some(slot) = list.iter_mut().find(|s| s.is_none()) {
            *slot = Some(problem);
        }
    }

    /// `true` when nothing forbids using the calibration.
    pub fn accepted(&self) -> bool {
        self.refusals.iter().all(Option::is_none)
    }

    /// Why the calibration is refused (empty when accepted).
    pub fn refusals(&self) -> impl Iterator<Item = &Problem<T>> + '_ {
        self.refusals.iter().flatten()
    }

    /// What limits an accepted calibration.
    pub fn limitations(&self) -> impl Iterator<Item = &Problem<T>> + '_ {
        self.limitations.iter().flatten()
    }
}

impl<T: Real + fmt::Display> fmt::Display for Verdict<T> {
    /// `verdict: ACCEPTED` or `verdict: REFUSED` with a line per refusal, then a line per
    /// limitation.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.accepted() {
            writeln!(f, "verdict: ACCEPTED")?;
        } else {
            writeln!(f, "verdict: REFUSED")?;
            for p in self.refusals() {
                writeln!(f, "  - {p}")?;
            }
        }
        for p in self.limitations() {
            writeln!(f, "  limitation: {p}")?;
        }
        Ok(())
    }
}

/// The numbers a user needs to trust a calibration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quality<T> {
    /// Mean |M| after calibration, in the magnetometer's input unit.
    pub field: T,
    /// RMS of `|M|/field − 1` over the samples used.
    pub field_rms: T,
    /// Mean dip, radians (0 when unknown: see [`Problem::NoGravity`]).
    pub dip: T,
    /// RMS spread of the dip over still samples, radians, less (in quadrature) its white
    /// sample-to-sample part: what hand jitter and sensor noise explain is not counted.
    pub dip_spread: T,
    /// Fraction of the sphere of calibrated field directions covered (72 equal cells).
    pub coverage: T,
    /// Estimated 1σ heading error due to the calibration's parameter uncertainty, radians
    /// (from the ellipsoid's parameter standard deviations, the misalignment's rotation
    /// standard error and the accelerometer's position residuals; sensor noise excluded).
    pub heading_uncertainty: T,
    /// Magnetometer samples used and rejected as outliers.
    pub mag_used: usize,
    /// Magnetometer samples rejected as outliers.
    pub mag_rejected: usize,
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
    /// The quality figures.
    pub quality: Quality<T>,
    /// Accepted or refused, with reasons.
    pub verdict: Verdict<T>,
}

/// Calibrates both sensors. `mag_data` holds the rotation (and may hold labelled positions:
/// all its samples feed the ellipsoid; only unlabelled ones feed the accelerometer's poses).
///
/// # Errors
/// When a fit produces nothing at all. A calibration that was computed but fails the
/// [`Acceptance`] thresholds is returned with a refusing [`Verdict`] instead.
pub fn calibrate<T, A, M>(
    accel_input: AccelInput<'_, A, T>,
    mag_data: &M,
    options: &Options<T>,
) -> Result<Report<T>, CalibrateError<T>>
where
    T: Real,
    A: Labelled<T> + ?Sized,
    M: Labelled<T> + ?Sized,
{
    // 1. Accelerometer.
    let (accel_cal, accel_fit, still) = match accel_input {
        AccelInput::Given(cal) => (cal, None, None),
        AccelInput::Fit(data) => {
            let mut calibrator: AccelCalibrator<T> = AccelCalibrator::with_options(options.accel);
            let mut labelled = 0usize;
            let mut first_error = None;
            data.for_each_labelled(|s, label| {
                if let Some(position) = label {
                    labelled += 1;
                    if let Err(e) = calibrator.add(position, &s.accel) {
                        first_error.get_or_insert(e);
                    }
                }
            });
            if let Some(e) = first_error {
                return Err(CalibrateError::Accel(e));
            }
            let mut still = if labelled == 0 {
                Some(calibrator.add_segments(
                    &All(data),
                    &options.still,
                    Labelling::Nearest {
                        max_angle: options.position_angle,
                    },
                ))
            } else {
                None
            };
            // The still moments of the rotation, as poses of unknown orientation.
            let poses =
                calibrator.add_segments(&Unlabelled(mag_data), &options.still, Labelling::Poses);
            if let Some(report) = still.as_mut() {
                report.unknown += poses.unknown;
                report.segments += poses.segments;
                report.too_short += poses.too_short;
            } else {
                still = Some(poses);
            }
            let rotation = Unlabelled(mag_data);
            let blocks = Blocks {
                samples: &rotation,
                len: (options.still.window / 5).max(2),
            };
            // Still poses first; a rotation that never pauses leaves the sphere fit without
            // enough of them, and its quasi-static blocks stand in.
            let mut fit = calibrator.fit().map_err(CalibrateError::Accel)?;
            if fit.sphere.is_err() {
                if let Ok(with_blocks) = calibrator.fit_with(Some(&blocks)) {
                    if with_blocks.sphere.is_ok() {
                        fit = with_blocks;
                    }
                }
            }
            let fit = prefer_exact_positions(&calibrator, fit, &blocks, &options.still);
            (fit.calibration, Some(fit), still)
        }
    };

    // 2. Magnetometer ellipsoid.
    let samples = All(mag_data);
    let mut auto =
        ellipsoid::fit_auto(&MagOf(&samples), &options.ellipsoid).map_err(CalibrateError::Mag)?;
    // A reduced model cannot represent off-diagonal soft iron: when the full fit explains the
    // data clearly better and is not degenerate, the extra parameters are needed.
    let mut full_model_needed = None;
    if matches!(
        auto.fit.model,
        EllipsoidModel::Diagonal | EllipsoidModel::Sphere
    ) {
        if let Ok(full) = ellipsoid::fit(&MagOf(&samples), EllipsoidModel::Full, &options.ellipsoid)
        {
            if full.conditioning.ratio >= c(MIN_FULL_RATIO)
                && auto.fit.rms > full.rms * c(REDUCED_RMS_RATIO)
            {
                full_model_needed = Some(auto.fit.rms);
                auto.fit = full;
            }
        }
    }
    let ellipsoid = auto.fit.ellipsoid;
    let unit_mag = ellipsoid.mag_calibration();
    let field = ellipsoid.field_scale();

    // 3. Misalignment from the dip. The still samples are found by |A| ≈ 1 g; a given
    // accelerometer calibration may carry an overall scale error (readings in m/s² of an
    // uncalibrated chip), which changes no direction, so it is normalised out for the weights.
    let weighting_accel = unit_scale(&accel_cal, &Unlabelled(mag_data), &options.still);
    let pairs = StillPairs::new(&samples, weighting_accel, unit_mag, options.still, true);
    let misalignment = fit_misalignment(&pairs, &options.misalignment);
    let rotation = misalignment.map_or(Matrix3::identity(), |m| m.rotation);
    let mag_cal =
        MagCalibration::from_parts(&(rotation * ellipsoid.matrix * field), &ellipsoid.centre);

    // Quality over the final calibration.
    // No dip at all when no sample has a usable accelerometer reading (a magnetometer-only
    // log): then there is no dip reference either.
    let measured_dip = match misalignment {
        Ok(m) => Some((m.dip, m.dip_spread)),
        Err(_) => dip_statistics(&samples, &weighting_accel, &mag_cal),
    };
    let (dip, mut dip_spread) = measured_dip.unwrap_or((T::zero(), T::zero()));
    // The part of the spread that per-sample noise (hand jitter, sensor noise) explains is no
    // inconsistency of the sensors: only the rest is judged.
    if let Some(white) = dip_white_noise(&StillPairs::new(
        &samples,
        weighting_accel,
        mag_cal,
        options.still,
        false,
    )) {
        // The fit saw the white noise averaged over its pairs' taps (when it ran: otherwise the
        // spread is the raw samples').
        let taps = if misalignment.is_ok() {
            pairs.mean_taps()
        } else {
            1.0
        };
        let white = white / c::<T>(taps).sqrt();
        dip_spread = (dip_spread * dip_spread - white * white)
            .max(T::zero())
            .sqrt();
    }
    let mut calibration = Calibration::new(accel_cal, mag_cal);
    if field.is_finite() && field > T::zero() && dip.is_finite() && measured_dip.is_some() {
        calibration = calibration.with_reference(field, dip);
    }
    if !calibration.is_valid() {
        return Err(CalibrateError::InvalidResult);
    }
    let mut coverage = Coverage::new();
    samples.for_each(|s| {
        coverage.add(&mag_cal.apply(&s.mag));
    });
    let heading_uncertainty =
        heading_uncertainty(&auto.fit, &misalignment, accel_fit.as_ref(), dip);
    let quality = Quality {
        field,
        field_rms: auto.fit.rms,
        dip,
        dip_spread,
        coverage: coverage.fraction(),
        heading_uncertainty,
        mag_used: auto.fit.used,
        mag_rejected: auto.fit.rejected,
    };
    let mut verdict = judge(
        &quality,
        auto.fit.model,
        &misalignment,
        accel_fit.as_ref(),
        &options.acceptance,
    );
    if measured_dip.is_none() {
        Verdict::push(&mut verdict.limitations, Problem::NoGravity);
    }
    Ok(Report {
        calibration,
        accel: accel_fit,
        still,
        mag: auto,
        full_model_needed,
        misalignment,
        quality,
        verdict,
    })
}

/// `calibration` scaled so the mean |A| over the still segments of `samples` is 1 g (unchanged
/// when there are none, or when the mean is within 1 % of 1 g already).
fn unit_scale<T: Real, S: Samples<T> + ?Sized>(
    calibration: &AccelCalibration<T>,
    samples: &S,
    still: &StillConfig<T>,
) -> AccelCalibration<T> {
    let (mut sum, mut n) = (T::zero(), 0usize);
    crate::fit::still::detect(samples, still, |event| {
        if let crate::fit::still::Event::Segment(segment) = event {
            let g = calibration.apply(&segment.accel).norm();
            if g.is_finite() {
                sum += g;
                n += 1;
            }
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

/// RMS of `|A| − 1` (g) over the still segments of `samples` under `calibration`, and the
/// number of segments.
fn pose_rms<T: Real, S: Samples<T> + ?Sized>(
    samples: &S,
    calibration: &AccelCalibration<T>,
    still: &StillConfig<T>,
) -> (T, usize) {
    let (mut sum2, mut n) = (T::zero(), 0usize);
    crate::fit::still::detect(samples, still, |event| {
        if let crate::fit::still::Event::Segment(segment) = event {
            let e = calibration.apply(&segment.accel).norm() - T::one();
            if e.is_finite() {
                sum2 += e * e;
                n += 1;
            }
        }
    });
    if n == 0 {
        (T::zero(), 0)
    } else {
        ((sum2 / c::<T>(n as f64)).sqrt(), n)
    }
}

/// Mean square of `|A| − 1` (g²) over the quasi-static blocks of a recording under
/// `calibration`, and the number of blocks.
fn block_ms<T: Real, S: Samples<T> + ?Sized>(
    blocks: &Blocks<'_, S>,
    calibration: &AccelCalibration<T>,
) -> (T, usize) {
    let (mut sum2, mut n) = (T::zero(), 0usize);
    blocks.for_each_mean(|mean| {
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
fn prefer_exact_positions<T: Real, const N: usize, S: Samples<T> + ?Sized>(
    calibrator: &AccelCalibrator<T, N>,
    fit: AccelFit<T>,
    blocks: &Blocks<'_, S>,
    still: &StillConfig<T>,
) -> AccelFit<T> {
    if fit.method != crate::fit::accel::AccelMethod::SphereProcrustes {
        return fit;
    }
    let Ok(eq6) = calibrator.fit_six_position() else {
        return fit;
    };
    let (sphere_rms, n) = pose_rms(blocks.samples, &fit.calibration, still);
    let keep_eq6 = if n >= 3 {
        let (eq6_rms, _) = pose_rms(blocks.samples, &eq6.calibration, still);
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

/// Mean and RMS spread of the dip over gravity-weighted samples (used when the misalignment
/// fit did not give them); `None` when no sample has a usable accelerometer reading.
fn dip_statistics<T: Real, S: Samples<T> + ?Sized>(
    samples: &S,
    accel: &AccelCalibration<T>,
    mag: &MagCalibration<T>,
) -> Option<(T, T)> {
    let tolerance = c(misalignment::DEFAULT_GRAVITY_TOLERANCE);
    let (mut w_sum, mut s_sum, mut s2_sum) = (T::zero(), T::zero(), T::zero());
    samples.for_each(|s| {
        let a = accel.apply(&s.accel);
        let m = mag.apply(&s.mag);
        let w = misalignment::gravity_weight(&a, tolerance);
        let denominator = a.norm() * m.norm();
        if w > T::zero() && denominator > T::zero() {
            let sin_dip = (a.dot(&m) / denominator).max(-T::one()).min(T::one());
            if sin_dip.is_finite() {
                let dip = sin_dip.asin();
                w_sum += w;
                s_sum += w * dip;
                s2_sum += w * dip * dip;
            }
        }
    });
    if !(w_sum > T::zero()) {
        return None;
    }
    let mean = s_sum / w_sum;
    let var = (s2_sum / w_sum - mean * mean).max(T::zero());
    Some((mean, var.sqrt()))
}

/// The white (sample-to-sample) part of the dip's scatter, radians: from the weighted mean
/// square difference of consecutive samples' dips, half of which is the variance of noise that
/// is independent from sample to sample; a smooth change of the dip (a magnet passing, a
/// misalignment) hardly moves consecutive samples apart. `None` with fewer than 16 pairs.
fn dip_white_noise<T: Real, P: Pairs<T> + ?Sized>(pairs: &P) -> Option<T> {
    let (mut sum_w, mut sum_d2, mut n) = (T::zero(), T::zero(), 0usize);
    let mut previous: Option<(T, T)> = None;
    pairs.for_each_pair(|a, m, w| {
        let denominator = a.norm() * m.norm();
        let sin_dip = a.dot(m) / denominator;
        if !(denominator > T::zero() && sin_dip.is_finite() && w > T::zero()) {
            previous = None;
            return;
        }
        let dip = sin_dip.max(-T::one()).min(T::one()).asin();
        if let Some((dip0, w0)) = previous {
            let weight = w.min(w0);
            let d = dip - dip0;
            sum_w += weight;
            sum_d2 += weight * d * d;
            n += 1;
        }
        previous = Some((dip, w));
    });
    if n < 16 || !(sum_w > T::zero()) {
        return None;
    }
    let white = (sum_d2 / sum_w / c(2.0)).sqrt();
    white.is_finite().then_some(white)
}

/// The calibration's own heading uncertainty (1σ, radians): an error of the calibrated field
/// direction of angle ε moves the heading by about ε/cos δ; a tilt error τ by about τ·tan δ.
pub(crate) fn heading_uncertainty<T: Real>(
    mag: &EllipsoidFit<T>,
    misalignment: &Result<Misalignment<T>, MisalignmentError<T>>,
    accel: Option<&AccelFit<T>>,
    dip: T,
) -> T {
    let cos_dip = dip.cos().abs().max(c(0.05));
    let tan_dip = dip.sin().abs() / cos_dip;
    let conditioning = mag.conditioning;
    // Centre and matrix standard deviations, relative to the radius: direction errors.
    let radius = mag.ellipsoid.field_scale();
    let centre = if radius > T::zero() {
        conditioning.centre_std.norm() / radius
    } else {
        T::zero()
    };
    let matrix = conditioning.matrix_std;
    let rotation = misalignment.map_or(T::zero(), |m| m.rotation_std);
    let direction2 = centre * centre + matrix * matrix + rotation * rotation;
    let tilt = accel
        .filter(|fit| fit.method != crate::fit::accel::AccelMethod::SphereOnly)
        .map_or(T::zero(), |fit| {
            let n = fit.positions().count();
            if n == 0 {
                return T::zero();
            }
            let sum2 = fit
                .positions()
                .fold(T::zero(), |acc, p| acc + p.residual.norm_squared());
            // Residual RMS over the positions, shrunk by √n for the averaged fit.
            (sum2 / c::<T>(n as f64)).sqrt() / c::<T>(n as f64).sqrt()
        });
    let estimate = (direction2 / (cos_dip * cos_dip) + tilt * tilt * tan_dip * tan_dip).sqrt();
    if estimate.is_finite() {
        estimate
    } else {
        T::max_value().unwrap_or_else(T::one)
    }
}

pub(crate) fn judge<T: Real>(
    quality: &Quality<T>,
    model: EllipsoidModel,
    misalignment: &Result<Misalignment<T>, MisalignmentError<T>>,
    accel: Option<&AccelFit<T>>,
    acceptance: &Acceptance<T>,
) -> Verdict<T> {
    let mut verdict = Verdict::new();
    let refuse = |v: &mut Verdict<T>, p| Verdict::push(&mut v.refusals, p);
    let limit = |v: &mut Verdict<T>, p| Verdict::push(&mut v.limitations, p);
    if !(quality.field_rms <= acceptance.max_field_rms) {
        refuse(
            &mut verdict,
            Problem::FieldResidual {
                rms: quality.field_rms,
            },
        );
    }
    // A circle fit leaves the field's component along the plane normal undetermined, so its
    // dip means nothing; the planar limitation says so instead.
    let planar = model == EllipsoidModel::Circle;
    if !planar && !(quality.dip_spread <= acceptance.max_dip_spread) {
        refuse(
            &mut verdict,
            Problem::DipSpread {
                spread: quality.dip_spread,
            },
        );
    }
    if !(quality.heading_uncertainty <= acceptance.max_heading_uncertainty) {
        refuse(
            &mut verdict,
            Problem::HeadingUncertainty {
                estimate: quality.heading_uncertainty,
            },
        );
    }
    let total = quality.mag_used + quality.mag_rejected;
    if total > 0 {
        let fraction = c::<T>(quality.mag_rejected as f64) / c::<T>(total as f64);
        if !(fraction <= acceptance.max_rejected_fraction) {
            refuse(&mut verdict, Problem::Outliers { fraction });
        }
    }
    // A sphere-only accelerometer takes no direction from its labelled poses (one lone
    // nearest-axis pause of a tumble is no placed position), so their residuals judge nothing.
    let sphere_only = |fit: &AccelFit<T>| fit.method == crate::fit::accel::AccelMethod::SphereOnly;
    if let Some(fit) = accel.filter(|f| !sphere_only(f)) {
        for p in fit.positions() {
            if !(p.residual.norm() <= acceptance.max_position_residual) {
                refuse(
                    &mut verdict,
                    Problem::PositionResidual {
                        position: p.label,
                        residual: p.residual.norm(),
                    },
                );
            }
        }
    }
    if accel.is_some_and(sphere_only) {
        limit(&mut verdict, Problem::AccelRotationUnknown);
    }
    match model {
        EllipsoidModel::Full => {}
        EllipsoidModel::Circle => limit(&mut verdict, Problem::Planar),
        model => limit(&mut verdict, Problem::ReducedModel(model)),
    }
    match misalignment {
        Err(_) => limit(&mut verdict, Problem::MisalignmentUnknown),
        Ok(m) if !(m.angle <= acceptance.max_misalignment) => {
            refuse(&mut verdict, Problem::AxesDisagree { angle: m.angle })
        }
        Ok(_) => {}
    }
    verdict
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
        writeln!(
            f,
            "estimated heading uncertainty from the calibration {:.2}°",
            degrees(q.heading_uncertainty)
        )?;
        write!(f, "{}", self.verdict)
    }
}
