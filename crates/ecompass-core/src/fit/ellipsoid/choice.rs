//! Model choice: [`fit_auto`] fits the richest model the data support, [`choose_model`]
//! decides from the coverage and a full fit's conditioning.

use super::algebraic::{prepare, PLANAR_RATIO};
use super::{
    fit_prepared, Conditioning, EllipsoidError, EllipsoidFit, EllipsoidModel, FitOptions, Points,
};
use crate::fit::coverage::Coverage;
use crate::{c, Real};
use core::fmt;

/// Smallest [`Conditioning::ratio`] of a full fit that [`choose_model`] trusts from the
/// coverage alone.
pub const FULL_MIN_RATIO: f64 = 0.02;
/// Smallest [`Conditioning::ratio`] of a full fit that is not degenerate: the calibration
/// pipeline uses the full model down to it where the data show they need it (a reduced model
/// leaving [`REDUCED_RMS_RATIO`] times the full model's residual; or static shots, too few for
/// coverage cells to judge).
pub const FULL_USABLE_RATIO: f64 = 0.005;
/// A reduced model whose RMS residual exceeds the full model's by this factor misses real soft
/// iron.
pub const REDUCED_RMS_RATIO: f64 = 1.3;
/// Smallest covered fraction of the sphere for a full fit.
pub const FULL_MIN_FRACTION: f64 = 0.6;
/// Below this covered fraction, or [`SPHERE_MAX_SPREAD`] spread, only a sphere is fitted.
pub const SPHERE_MAX_FRACTION: f64 = 0.2;
/// Below this [`Coverage::spread`] (and above the planar limit), only a sphere is fitted.
pub const SPHERE_MAX_SPREAD: f64 = 0.05;
/// Smallest [`Conditioning::ratio`] of a diagonal fit that [`fit_auto`] trusts.
pub const DIAGONAL_MIN_RATIO: f64 = 0.02;
/// Smallest [`Conditioning::ratio`] of a sphere fit that [`fit_auto`] trusts (a sphere fit on a
/// cap 60° across is near it; on planar data it is ~10⁻⁴).
pub const SPHERE_MIN_RATIO: f64 = 0.001;

/// Why [`choose_model`] or [`fit_auto`] chose a model. Fractions are of the sphere's area,
/// spreads as [`Coverage::spread`], ratios as [`Conditioning::ratio`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ModelReason<T> {
    /// Coverage and conditioning support the full ellipsoid.
    WellConditioned {
        /// Covered fraction.
        fraction: T,
        /// Conditioning ratio of the full fit.
        ratio: T,
    },
    /// The full fit is ill-conditioned (partial coverage): offset and diagonal scale only.
    IllConditioned {
        /// Covered fraction.
        fraction: T,
        /// Conditioning ratio of the full fit.
        ratio: T,
    },
    /// Too little of the sphere is covered for the full fit.
    PartialCoverage {
        /// Covered fraction.
        fraction: T,
    },
    /// No full fit was available to judge (it was not attempted).
    NoFullFit,
    /// The full fit failed.
    FullFailed(EllipsoidError),
    /// The diagonal fit failed or was ill-conditioned too (`None`: failed): offset only.
    DiagonalUnreliable(Option<T>),
    /// The directions cover a small part of the sphere: offset and radius only.
    SparseCoverage {
        /// Covered fraction.
        fraction: T,
        /// Spread in the worst direction.
        spread: T,
    },
    /// The directions are planar: only a circle in the plane; the offset along its normal is
    /// not determined.
    Planar {
        /// Spread in the worst direction.
        spread: T,
    },
}

impl<T: Real + fmt::Display> fmt::Display for ModelReason<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ModelReason::WellConditioned { fraction, ratio } => write!(
                f,
                "{:.0}% of the sphere covered, conditioning {ratio:.3}: full ellipsoid",
                *fraction * c(100.0)
            ),
            ModelReason::IllConditioned { fraction, ratio } => write!(
                f,
                "full ellipsoid ill-conditioned ({ratio:.4} with {:.0}% of the sphere covered): \
                 offset and axis scales only",
                *fraction * c(100.0)
            ),
            ModelReason::PartialCoverage { fraction } => write!(
                f,
                "only {:.0}% of the sphere covered: offset and axis scales only",
                *fraction * c(100.0)
            ),
            ModelReason::NoFullFit => f.write_str("no full fit to judge: offset and axis scales"),
            ModelReason::FullFailed(e) => {
                write!(
                    f,
                    "full ellipsoid failed ({e}): offset and axis scales only"
                )
            }
            ModelReason::DiagonalUnreliable(Some(ratio)) => write!(
                f,
                "axis-scale fit ill-conditioned ({ratio:.4}): offset and radius only"
            ),
            ModelReason::DiagonalUnreliable(None) => {
                f.write_str("axis-scale fit failed: offset and radius only")
            }
            ModelReason::SparseCoverage { fraction, spread } => write!(
                f,
                "only {:.0}% of the sphere covered (spread {spread:.3}): offset and radius only",
                *fraction * c(100.0)
            ),
            ModelReason::Planar { spread } => write!(
                f,
                "planar data (spread {spread:.4}): circle in the plane; the offset along the \
                 normal is not determined"
            ),
        }
    }
}

/// Chooses the richest model the data support, from the coverage of the directions and the
/// conditioning of a full fit (`None` when no full fit is available):
///
/// | condition | model |
/// |---|---|
/// | [`Coverage::is_planar`] | [`Circle`](EllipsoidModel::Circle) |
/// | fraction < [`SPHERE_MAX_FRACTION`] or spread < [`SPHERE_MAX_SPREAD`] | [`Sphere`](EllipsoidModel::Sphere) |
/// | no full fit, fraction < [`FULL_MIN_FRACTION`] or ratio < [`FULL_MIN_RATIO`] | [`Diagonal`](EllipsoidModel::Diagonal) |
/// | otherwise | [`Full`](EllipsoidModel::Full) |
pub fn choose_model<T: Real>(
    coverage: &Coverage<T>,
    full: Option<&Conditioning<T>>,
) -> (EllipsoidModel, ModelReason<T>) {
    let fraction = coverage.fraction();
    let spread = coverage.spread();
    if coverage.is_planar() {
        return (EllipsoidModel::Circle, ModelReason::Planar { spread });
    }
    if fraction < c(SPHERE_MAX_FRACTION) || spread < c(SPHERE_MAX_SPREAD) {
        return (
            EllipsoidModel::Sphere,
            ModelReason::SparseCoverage { fraction, spread },
        );
    }
    let Some(conditioning) = full else {
        return (EllipsoidModel::Diagonal, ModelReason::NoFullFit);
    };
    let ratio = conditioning.ratio;
    if ratio < c(FULL_MIN_RATIO) {
        return (
            EllipsoidModel::Diagonal,
            ModelReason::IllConditioned { fraction, ratio },
        );
    }
    if fraction < c(FULL_MIN_FRACTION) {
        return (
            EllipsoidModel::Diagonal,
            ModelReason::PartialCoverage { fraction },
        );
    }
    (
        EllipsoidModel::Full,
        ModelReason::WellConditioned { fraction, ratio },
    )
}

/// The result of [`fit_auto`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutoFit<T> {
    /// The fit of the chosen model (`fit.model`).
    pub fit: EllipsoidFit<T>,
    /// Why that model.
    pub reason: ModelReason<T>,
    /// Coverage of the raw directions `x − mean` (all valid points, outliers included).
    pub input_coverage: Coverage<T>,
}

/// Fits the richest trustworthy model and says why ([`AutoFit::reason`]):
///
/// 1. planar raw directions ([`Coverage::is_planar`] about the mean) or planar points: the
///    circle (if the points are a ring; a small cap also looks planar from its centroid, and
///    goes on to step 2);
/// 2. otherwise the full ellipsoid, then [`choose_model`] on the coverage of its inliers'
///    calibrated directions and its conditioning;
/// 3. a diagonal choice falls to the sphere when the diagonal fit fails or its ratio is below
///    [`DIAGONAL_MIN_RATIO`]; a sphere whose ratio is below [`SPHERE_MIN_RATIO`] falls to the
///    circle when the raw spread is below [`SPHERE_MAX_SPREAD`] (nearly planar) and the points
///    are a ring, and is refused ([`EllipsoidError::Singular`]) otherwise.
///
/// Costs one full fit plus one fit per fallback (the rough and algebraic passes are shared).
///
/// # Errors
/// As [`fit`](super::fit): data errors ([`EllipsoidError::Identical`], [`EllipsoidError::TooFewPoints`],
/// ...) at once, or when not even the last fallback can be fitted.
pub fn fit_auto<T: Real, P: Points<T> + ?Sized>(
    points: &P,
    options: &FitOptions<T>,
) -> Result<AutoFit<T>, EllipsoidError> {
    let prepared = prepare(points, true, options.subsample)?;
    let input_coverage = prepared.input_coverage;
    let done = |fit, reason| {
        Ok(AutoFit {
            fit,
            reason,
            input_coverage,
        })
    };
    // Planar directions about the mean: a ring (a turn in place), or a small cap seen from its
    // own centroid. The circle fits the first; on the second it fails (the points are a disc,
    // not a ring), and the 3-D models are tried.
    let planar_points = prepared.relative_eigenvalues.x < c(PLANAR_RATIO);
    if planar_points || input_coverage.is_planar() {
        let circle = fit_prepared(points, &prepared, EllipsoidModel::Circle, options);
        let spread = input_coverage.spread();
        match circle {
            Ok(fit) => return done(fit, ModelReason::Planar { spread }),
            Err(e) if planar_points => return Err(e),
            Err(_) => {}
        }
    }
    let full = fit_prepared(points, &prepared, EllipsoidModel::Full, options);
    if let Err(EllipsoidError::ShortArc { .. }) = full {
        // The arc as seen from a sphere's centre: four parameters place it better than the
        // full model's nine on a short arc.
        return Err(
            match fit_prepared(points, &prepared, EllipsoidModel::Sphere, options) {
                Err(e @ EllipsoidError::ShortArc { .. }) => e,
                _ => full.err().unwrap_or(EllipsoidError::Identical),
            },
        );
    }
    if let Err(e @ (EllipsoidError::Identical | EllipsoidError::TooFewPoints { .. })) = full {
        return Err(e);
    }
    let (model, reason) = match &full {
        Ok(f) => choose_model(&f.coverage, Some(&f.conditioning)),
        Err(e) => {
            let (model, reason) = choose_model(&input_coverage, None);
            (
                model,
                match reason {
                    ModelReason::NoFullFit => ModelReason::FullFailed(*e),
                    other => other,
                },
            )
        }
    };
    let mut model = model;
    let mut reason = reason;
    if model == EllipsoidModel::Full {
        let fit = full?;
        return done(fit, reason);
    }
    if model == EllipsoidModel::Diagonal {
        match fit_prepared(points, &prepared, EllipsoidModel::Diagonal, options) {
            Ok(d) if d.conditioning.ratio >= c(DIAGONAL_MIN_RATIO) => return done(d, reason),
            Ok(d) => reason = ModelReason::DiagonalUnreliable(Some(d.conditioning.ratio)),
            Err(_) => reason = ModelReason::DiagonalUnreliable(None),
        }
        model = EllipsoidModel::Sphere;
    }
    if model == EllipsoidModel::Sphere {
        let sphere = fit_prepared(points, &prepared, EllipsoidModel::Sphere, options);
        match sphere {
            Ok(s) if s.conditioning.ratio >= c(SPHERE_MIN_RATIO) => return done(s, reason),
            Ok(_) if input_coverage.spread() < c(SPHERE_MAX_SPREAD) => {
                // A sphere through nearly planar data slides along the normal: a circle, if
                // the points are a ring.
                let spread = input_coverage.spread();
                let fit = fit_prepared(points, &prepared, EllipsoidModel::Circle, options)
                    .map_err(|_| EllipsoidError::Singular)?;
                return done(fit, ModelReason::Planar { spread });
            }
            Ok(_) => return Err(EllipsoidError::Singular),
            Err(e) => return Err(e),
        }
    }
    let fit = fit_prepared(points, &prepared, model, options)?;
    done(fit, reason)
}

/// How the magnetometer model is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ModelPolicy {
    /// The model [`fit_auto`] chooses from the coverage; the full one instead when
    /// that was reduced and the full fit is well conditioned and leaves clearly less residual
    /// (a session: thousands of samples, whose coverage cells judge the sphere well).
    WhenItFitsBetter,
    /// The full model whenever its fit is well conditioned, else the one
    /// [`fit_auto`] chooses (a few dozen static shots placed on purpose: too few to
    /// judge coverage by cells, and each one a clean mean).
    WhenConditioned,
}

/// The ellipsoid under `policy`, and, when the full model replaced a reduced one that left
/// clearly more residual, that model's relative RMS.
pub(crate) fn fit_with_policy<T: Real, P: Points<T> + ?Sized>(
    points: &P,
    options: &FitOptions<T>,
    policy: ModelPolicy,
) -> Result<(AutoFit<T>, Option<T>), EllipsoidError> {
    let min_ratio = c::<T>(FULL_USABLE_RATIO);
    if policy == ModelPolicy::WhenConditioned {
        if let Ok(full) = super::fit(points, EllipsoidModel::Full, options) {
            if full.conditioning.ratio >= min_ratio {
                let input_coverage = full.coverage;
                let reason = ModelReason::WellConditioned {
                    fraction: input_coverage.fraction(),
                    ratio: full.conditioning.ratio,
                };
                let auto = AutoFit {
                    fit: full,
                    reason,
                    input_coverage,
                };
                return Ok((auto, None));
            }
        }
    }
    let mut auto = fit_auto(points, options)?;
    // A reduced model cannot represent off-diagonal soft iron: when the full fit explains the
    // data clearly better and is not degenerate, the extra parameters are needed.
    let mut full_model_needed = None;
    let reduced = matches!(
        auto.fit.model,
        EllipsoidModel::Diagonal | EllipsoidModel::Sphere
    );
    if policy == ModelPolicy::WhenItFitsBetter && reduced {
        if let Ok(full) = super::fit(points, EllipsoidModel::Full, options) {
            if full.conditioning.ratio >= min_ratio
                && auto.fit.rms > full.rms * c(REDUCED_RMS_RATIO)
            {
                full_model_needed = Some(auto.fit.rms);
                auto.fit = full;
            }
        }
    }
    Ok((auto, full_model_needed))
}
