//! The verdict on a calibration: the [`Acceptance`] thresholds, the [`Problem`]s a calibration
//! can have, and `judge`, the one place that decides. Every input shape (a session, static
//! shots, a magnetometer-only log) is judged by it from the same [`Quality`] figures, so a
//! threshold changes in one place. A caller that knows the local field (the World Magnetic Model
//! at the place and date) passes it as an [`Expected`] field and gets a
//! [`Problem::ReferenceMismatch`] from the same verdict.

use crate::fit::accel::{AccelFit, AccelMethod};
use crate::fit::ellipsoid::EllipsoidModel;
use crate::fit::misalignment::{Misalignment, MisalignmentError};
use crate::fit::Position;
use crate::{c, degrees, radians, Real};
use core::fmt;

/// The field a calibration is expected to measure, known from elsewhere: the World Magnetic
/// Model at the place and date, or a survey.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Expected<T> {
    /// The expected dip (inclination), radians, positive down.
    pub dip: T,
    /// The expected field strength in the magnetometer's input unit (after any scale the caller
    /// applied), when the sensor's unit is known.
    pub field: Option<T>,
}

/// Where the body axes of a calibration come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum BodyAxes {
    /// Six positions, roll runs, or a given accelerometer calibration.
    Known,
    /// Neither positions nor runs: the sensors' own (mapped) axes.
    Unknown,
    /// Runs were recorded, were the only body reference, and could not be used.
    RunsUnusable,
}

/// What `judge` looks at.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Evidence<'a, T> {
    /// The quality figures.
    pub quality: &'a Quality<T>,
    /// The magnetometer model fitted.
    pub model: EllipsoidModel,
    /// The dip misalignment fit.
    pub misalignment: &'a Result<Misalignment<T>, MisalignmentError<T>>,
    /// The accelerometer fit whose labelled positions are judged (`None`: given, or shots).
    pub accel: Option<&'a AccelFit<T>>,
    /// Whether any sample had a usable accelerometer reading (the dip is measured).
    pub gravity: bool,
    /// Where the body axes come from.
    pub body_axes: BodyAxes,
    /// The expected field, when known.
    pub reference: Option<Expected<T>>,
}

/// When a calibration is accepted (every threshold of `judge`, one default each). Relative values are fractions of the field.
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
    /// Largest difference between the measured dip and an expected one ([`Expected`], e.g.
    /// from the World Magnetic Model), radians (default 5°): more is a disturbed place or a
    /// wrong axis map, and refuses the calibration.
    pub max_reference_dip: T,
    /// A dip difference above this (radians, default 2°) and up to
    /// [`max_reference_dip`](Self::max_reference_dip) is a limitation: made in a disturbed
    /// place, usable.
    pub warn_reference_dip: T,
    /// Largest relative difference between the measured and an expected field strength
    /// (default 0.15): more is a wrong sensor scale, a unit mix-up or a disturbance.
    pub max_reference_field: T,
    /// A relative field difference above this (default 0.07) and up to
    /// [`max_reference_field`](Self::max_reference_field) is a limitation.
    pub warn_reference_field: T,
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
            max_reference_dip: radians(c(5.0)),
            warn_reference_dip: radians(c(2.0)),
            max_reference_field: c(0.15),
            warn_reference_field: c(0.07),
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
    /// The measured field disagrees with the expected one ([`Expected`]: the World Magnetic
    /// Model at the place and date, or a value the caller knows). A refusal beyond
    /// [`Acceptance::max_reference_dip`] or [`Acceptance::max_reference_field`], a limitation
    /// beyond the `warn_` thresholds.
    ReferenceMismatch {
        /// The measured dip, radians.
        dip: T,
        /// The expected dip, radians.
        expected_dip: T,
        /// Measured / expected field strength, when both are known.
        field_ratio: Option<T>,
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
                 or a wrong axis map, not a mounting error",
                degrees(angle)
            ),
            Problem::ReferenceMismatch {
                dip,
                expected_dip,
                field_ratio,
            } => {
                write!(
                    f,
                    "the dip is {:.1}° where {:.1}° is expected",
                    degrees(dip),
                    degrees(expected_dip)
                )?;
                if let Some(ratio) = field_ratio {
                    write!(f, " and the field {:.3}× the expected", ratio)?;
                }
                f.write_str(": a disturbed place, a wrong sensor scale or a wrong axis map")
            }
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
    pub(crate) fn new() -> Self {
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

/// Judges a calibration: every acceptance check, in one place. A refusal makes the calibration
/// untrustworthy; a limitation is what a user of an accepted one should know.
pub(crate) fn judge<T: Real>(evidence: &Evidence<'_, T>, acceptance: &Acceptance<T>) -> Verdict<T> {
    let Evidence {
        quality,
        model,
        misalignment,
        accel,
        gravity,
        body_axes,
        reference,
    } = *evidence;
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
    let sphere_only = |fit: &AccelFit<T>| fit.method == AccelMethod::SphereOnly;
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
    if !gravity {
        limit(&mut verdict, Problem::NoGravity);
    }
    match body_axes {
        BodyAxes::Known => {}
        BodyAxes::Unknown => limit(&mut verdict, Problem::BodyAxesUnknown),
        BodyAxes::RunsUnusable => refuse(&mut verdict, Problem::RunsUnusable),
    }
    if let (Some(expected), true) = (reference, gravity) {
        judge_reference(&mut verdict, quality, &expected, acceptance);
    }
    verdict
}

/// The measured dip and field against the expected ones.
fn judge_reference<T: Real>(
    verdict: &mut Verdict<T>,
    quality: &Quality<T>,
    expected: &Expected<T>,
    acceptance: &Acceptance<T>,
) {
    let dip_off = (quality.dip - expected.dip).abs();
    let field_ratio = expected
        .field
        .filter(|f| *f > T::zero())
        .map(|f| quality.field / f);
    let field_off = field_ratio.map(|r| (r - T::one()).abs());
    let problem = Problem::ReferenceMismatch {
        dip: quality.dip,
        expected_dip: expected.dip,
        field_ratio,
    };
    let beyond = |off: T, limit: T| !(off <= limit);
    if beyond(dip_off, acceptance.max_reference_dip)
        || field_off.is_some_and(|off| beyond(off, acceptance.max_reference_field))
    {
        Verdict::push(&mut verdict.refusals, problem);
    } else if beyond(dip_off, acceptance.warn_reference_dip)
        || field_off.is_some_and(|off| beyond(off, acceptance.warn_reference_field))
    {
        Verdict::push(&mut verdict.limitations, problem);
    }
}
