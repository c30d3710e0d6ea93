//! Accelerometer calibration `A = P·R + P0` (seed eq. 4) from stationary readings.
//!
//! Three methods, chosen by [`AccelCalibrator::fit`] from the data it holds, and a fourth for
//! rotations that are never still:
//!
//! 1. **Six-position least squares** (seed eq. 5-6, [`AccelMethod::SixPosition`]): with the
//!    mean raw reading `R̄ᵢ` of every position of known gravity direction `gᵢ` (the six of
//!    Table 1, or more, any direction), solve `gᵢ ≈ P·R̄ᵢ + P0` for the 12 parameters. Each
//!    position's *mean* counts once, whatever its number of samples. Exact when the positions
//!    are exact, but a position placed θ off goes straight into `P` (a skew of order θ).
//! 2. **Sphere + Procrustes** ([`AccelMethod::SphereProcrustes`]): every static reading,
//!    whatever its orientation, satisfies `|A| = 1 g`. Over enough well-spread static poses
//!    (the still moments of a rotation dance, plus the position means) this fixes the
//!    symmetric part `S` of `P = Q·S` and the centre `c` (`A = Q·S·(R − c)`, 9 parameters) with
//!    no knowledge of the orientations. The rotation `Q` left free then comes from the labelled
//!    means by orthogonal Procrustes (`gᵢ ≈ Q·S·(R̄ᵢ − c)`), which averages placement errors
//!    instead of turning them into scale and skew errors.
//! 3. **Sphere only** ([`AccelMethod::SphereOnly`]): no labelled position; `P = S` symmetric.
//!    Scale, cross-axis coupling and offset are calibrated but the sensor-to-body rotation is
//!    not (it is taken as the one that makes `P` symmetric): say so to the user.
//! 4. **Joint** ([`AccelMethod::Joint`], [`AccelCalibrator::fit_joint_with`]): the labelled
//!    means and a recording's quasi-static blocks ([`Blocks`]) in one weighted least squares,
//!    each mean weighing by its noise plus the placement scatter the means show against eq. 6;
//!    used by the session pipeline when the rotation gives no still poses.
//!
//! The sphere fit is used only with at least [`AccelOptions::min_distinct`] distinct
//! directions (poses more than [`AccelOptions::distinct_angle`] apart) whose covariance has
//! smallest eigenvalue at least [`AccelOptions::min_spread`]; otherwise the fit falls back to
//! eq. 6 and [`AccelFit::sphere`] says why.
//!
//! ## Memory and numerics
//! Fixed memory: [`MAX_DIRECTIONS`] labelled directions (per-direction Welford mean and
//! variance: O(1) in the number of samples, stable in f32) and `POSES` unknown-orientation
//! poses (const parameter, default [`DEFAULT_POSES`]); each holds 9 floats and a count.
//! - eq. 6 is solved on centred and scaled means (centre = mean of the position means, scale =
//!   their RMS radius), so its 4×4 normal matrix is O(1)-conditioned for six axis positions
//!   (eigenvalues 6 and about 2); it is rejected as [`AccelError::Degenerate`] below a
//!   reciprocal condition of 1e-4 (nearly coplanar means), then solved by Cholesky. Relative
//!   error of `P` about ε·κ plus the data noise.
//! - the sphere fit is the shared [`ellipsoid::fit`] (model [`EllipsoidModel::Full`]) on the
//!   weighted pose means: its own normalisation, algebraic start, 4σ rejection and robust
//!   Levenberg-Marquardt. It is refused when its Jacobi-scaled conditioning ratio is below 1e-4,
//!   when it did not converge, or when the calibrated pose directions are too few or too
//!   concentrated.
//! - the rotation is [`procrustes`](crate::fit::procrustes) on `(S·(R̄ᵢ − c), gᵢ)`, one pair per
//!   labelled direction, equal weights.
//!
//! Pose weights: `1 / (δ² + v/n)`, `v` the pose's relative variance per sample and `n` its
//! sample count, `δ` = [`AccelOptions::pose_floor`] (an irreducible per-pose error). Poses whose
//! relative RMS deviation exceeds [`AccelOptions::max_pose_rel_std`] are left out: hand motion
//! makes the mean of a moving stretch shorter (rotation) or longer (acceleration) than 1 g.
//! The mean of a still stretch is biased by only ~v/(2n), far below the noise.

use crate::fit::ellipsoid::{self, EllipsoidError, EllipsoidModel, FitOptions};
use crate::fit::numeric::{rcond, Welford};
use crate::fit::procrustes::{polar, Procrustes, ProcrustesError, ProcrustesFit};
use crate::fit::source::from_fn;
use crate::fit::still::{Assignment, Event, Segment, StillConfig, StillReport};
use crate::fit::{Position, Samples};
use crate::{c, AccelCalibration, Real};
use core::fmt;
use nalgebra::{Matrix3, Matrix4, Matrix4x3, SMatrix, SymmetricEigen, Vector3, Vector4};

/// Largest number of distinct known gravity directions (labelled positions).
pub const MAX_DIRECTIONS: usize = 32;

/// Default capacity for static poses of unknown orientation.
pub const DEFAULT_POSES: usize = 128;

/// Smallest reciprocal condition number accepted for a normal matrix.
const MIN_RCOND: f64 = 1e-4;

/// Two known directions closer than this (1 − cos) are the same position (≈ 0.08°).
const SAME_DIRECTION: f64 = 1e-6;

/// Settings of the sphere refinement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AccelOptions<T> {
    /// Fewest distinct static directions for the sphere fit (default 9: one per parameter).
    pub min_distinct: usize,
    /// Poses closer than this angle (radians) count as one direction (default 15°).
    pub distinct_angle: T,
    /// Smallest eigenvalue of the covariance of the pose directions (unit vectors; 1/3 for a
    /// uniform sphere, 1/12 for a full hemisphere, 0 for a plane). Default 0.05.
    pub min_spread: T,
    /// Poses with a relative RMS deviation above this are not used (default 0.02).
    pub max_pose_rel_std: T,
    /// Irreducible per-pose error in the weights, relative to 1 g (default 1e-3).
    pub pose_floor: T,
    /// Huber threshold of the robust sphere fit, in robust standard deviations (default 2.5).
    pub huber: T,
    /// Quasi-static blocks ([`Blocks`]) whose relative RMS deviation exceeds this are not used
    /// (default 0.2: a fast sweep or a shake, not a pose).
    pub max_block_rel_std: T,
}

impl<T: Real> Default for AccelOptions<T> {
    fn default() -> Self {
        AccelOptions {
            min_distinct: 9,
            distinct_angle: crate::radians(c::<T>(15.0)),
            min_spread: c(0.05),
            max_pose_rel_std: c(0.02),
            pose_floor: c(1e-3),
            huber: c(2.5),
            max_block_rel_std: c(0.2),
        }
    }
}

/// Why the sphere refinement was not used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SphereUnavailable<T> {
    /// Too few distinct static directions.
    TooFewPoses {
        /// Distinct directions found.
        distinct: usize,
        /// Required ([`AccelOptions::min_distinct`]).
        needed: usize,
    },
    /// The directions do not spread in three dimensions (e.g. all near one plane or cap).
    PoorSpread {
        /// Smallest eigenvalue of the direction covariance.
        spread: T,
        /// Required ([`AccelOptions::min_spread`]).
        needed: T,
    },
    /// The 9-parameter normal matrix is too ill-conditioned.
    IllConditioned {
        /// Its reciprocal condition number.
        rcond: T,
    },
    /// The iteration did not converge, or produced a non-finite value.
    NoConvergence,
    /// The fitted `S` is not positive definite.
    NotPositiveDefinite,
}

impl<T: Real + fmt::Display + fmt::LowerExp> fmt::Display for SphereUnavailable<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SphereUnavailable::TooFewPoses { distinct, needed } => write!(
                f,
                "only {distinct} distinct static orientations (the |A| = 1 g fit needs {needed})"
            ),
            SphereUnavailable::PoorSpread { spread, needed } => write!(
                f,
                "static orientations too concentrated (spread {spread:.3}, needs {needed:.3})"
            ),
            SphereUnavailable::IllConditioned { rcond } => {
                write!(
                    f,
                    "|A| = 1 g fit ill-conditioned (reciprocal condition {rcond:.1e})"
                )
            }
            SphereUnavailable::NoConvergence => f.write_str("|A| = 1 g fit did not converge"),
            SphereUnavailable::NotPositiveDefinite => {
                f.write_str("|A| = 1 g fit gave a matrix that is not positive definite")
            }
        }
    }
}

/// Why no accelerometer calibration could be computed, or a reading was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AccelError<T> {
    /// A Table 1 position has no samples and too few directions are known without it.
    MissingPosition(Position),
    /// A zero or non-finite gravity direction was given.
    InvalidDirection,
    /// A reading is NaN or infinite (it was not added).
    NonFinite,
    /// More than [`MAX_DIRECTIONS`] distinct known directions.
    TooManyDirections,
    /// The pose capacity is full (the pose was not added).
    TooManyPoses,
    /// The known directions do not determine eq. 6 (nearly coplanar position means).
    Degenerate {
        /// Reciprocal condition number of the 4×4 normal matrix.
        rcond: T,
    },
    /// No labelled position and the sphere fit is unavailable.
    Sphere(SphereUnavailable<T>),
    /// The rotation fit failed.
    Rotation(ProcrustesError),
    /// The result is not finite or `P` is singular.
    InvalidResult,
}

impl<T: Real + fmt::Display + fmt::LowerExp> fmt::Display for AccelError<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AccelError::MissingPosition(p) => write!(f, "no samples in {p}"),
            AccelError::InvalidDirection => f.write_str("gravity direction is zero or not finite"),
            AccelError::NonFinite => f.write_str("accelerometer reading is not finite"),
            AccelError::TooManyDirections => write!(
                f,
                "more than {MAX_DIRECTIONS} distinct known gravity directions"
            ),
            AccelError::TooManyPoses => f.write_str("static pose capacity is full"),
            AccelError::Degenerate { rcond } => write!(
                f,
                "position means nearly coplanar: eq. 6 undetermined (reciprocal condition {rcond:.1e})"
            ),
            AccelError::Sphere(e) => write!(f, "no labelled position, and {e}"),
            AccelError::Rotation(e) => write!(f, "rotation from the positions: {e}"),
            AccelError::InvalidResult => {
                f.write_str("accelerometer fit is not finite or its matrix is singular")
            }
        }
    }
}

/// Which method produced an [`AccelFit`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AccelMethod {
    /// Seed eq. 5-6 least squares over the labelled position means.
    SixPosition,
    /// |A| = 1 g sphere fit over static poses for scale, skew and offset, rotation by
    /// Procrustes from the labelled means.
    SphereProcrustes,
    /// Sphere fit only: `P` symmetric, the sensor-to-body rotation is not calibrated.
    SphereOnly,
    /// One weighted least squares over the labelled means (`P·R̄ᵢ + P0 ≈ gᵢ`, each weighing as
    /// the inverse of its noise plus the placement scatter the means show) and the quasi-static
    /// blocks (`|P·R + P0| = 1 g`): exact positions then count as in eq. 6, misplaced ones only
    /// for the rotation ([`AccelCalibrator::fit_joint_with`]).
    Joint,
}

impl fmt::Display for AccelMethod {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            AccelMethod::SixPosition => "six-position least squares (eq. 6)",
            AccelMethod::SphereProcrustes => "|A| = 1 g sphere fit + Procrustes rotation",
            AccelMethod::SphereOnly => {
                "|A| = 1 g sphere fit only (symmetric P: no rotation information)"
            }
            AccelMethod::Joint => {
                "positions and |A| = 1 g blocks in one fit, weighted by the positions' scatter"
            }
        })
    }
}

/// How [`AccelCalibrator::add_segments`] uses detected still segments.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Labelling<T> {
    /// A segment within `max_angle` (radians) of a Table 1 direction is that position; the
    /// others are poses of unknown orientation. For a six-position recording.
    Nearest {
        /// Largest angle to the axis (20-25° suits hand placement).
        max_angle: T,
    },
    /// Every segment is a pose of unknown orientation. For a rotation dance.
    Poses,
}

/// The symmetric |A| = 1 g fit: `|S·(R − centre)| = 1` over the static poses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SphereFit<T> {
    /// `S`, symmetric positive definite (g per raw unit).
    pub symmetric: Matrix3<T>,
    /// The raw reading of zero acceleration (`P0 = −P·centre`).
    pub centre: Vector3<T>,
    /// RMS of `|A| − 1` over all the poses (outliers included), in g.
    pub rms: T,
    /// Poses given to the fit (labelled means included).
    pub poses: usize,
    /// Distinct directions among them.
    pub distinct: usize,
    /// Smallest eigenvalue of their direction covariance.
    pub spread: T,
    /// Conditioning ratio of the 9-parameter normal matrix at the solution (Jacobi-scaled:
    /// about 0.4 on the whole sphere, towards 0 for a partial one).
    pub rcond: T,
    /// Standard deviation of a calibrated gravity direction (radians) from the fit's
    /// covariance, as the magnetometer's ellipsoid gives it (the centre's, relative to the
    /// radius, and the matrix's), with the poses counted as their distinct directions: the
    /// blocks of a hand-held rotation share its hand accelerations.
    pub direction_std: T,
    /// Poses rejected as outliers by the robust fit.
    pub rejected: usize,
    /// Passes of the geometric refinement.
    pub iterations: u32,
}

/// The fit's view of one labelled direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionReport<T> {
    /// Known gravity direction (unit).
    pub direction: Vector3<T>,
    /// The Table 1 position, if the direction is one.
    pub label: Option<Position>,
    /// Samples averaged.
    pub count: usize,
    /// Mean raw reading.
    pub mean: Vector3<T>,
    /// Per-axis standard deviation of the raw readings (raw units).
    pub noise: Vector3<T>,
    /// RMS over the three axes of the calibrated noise, in mg (cross-axis correlation of the
    /// raw noise ignored).
    pub noise_mg: T,
    /// `P·R̄ + P0 − g`: the model's error at the position mean, in g. With the sphere method
    /// this shows how far the position was placed off.
    pub residual: Vector3<T>,
    /// `|residual|` in mg.
    pub residual_mg: T,
}

/// An accelerometer calibration with what it was made from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AccelFit<T> {
    /// The calibration, `A = P·R + P0`.
    pub calibration: AccelCalibration<T>,
    /// The method used.
    pub method: AccelMethod,
    /// The sphere fit, or why it was not used.
    pub sphere: Result<SphereFit<T>, SphereUnavailable<T>>,
    /// The Procrustes rotation fit (sphere + Procrustes only).
    pub rotation: Option<ProcrustesFit<T>>,
    positions: [Option<PositionReport<T>>; MAX_DIRECTIONS],
    /// Number of labelled directions.
    pub position_count: usize,
    /// Unknown-orientation poses held.
    pub poses: usize,
    /// Of those, the still enough to be used.
    pub poses_used: usize,
    /// Poses refused for lack of capacity.
    pub poses_dropped: usize,
    /// RMS of `|A| − 1` (g) over the labelled means and the used poses, with this calibration
    /// (0 when there are none: see [`sphere`](Self::sphere) for the quasi-static blocks).
    pub magnitude_rms: T,
    /// Largest `||A| − 1|` (g) over the same.
    pub magnitude_max: T,
    /// `det P < 0`: the raw axes are a mirror image of the body axes (a left-handed axis map,
    /// e.g. one axis sign wrong). The calibration corrects it, but the axis map deserves a look.
    pub mirrored: bool,
}

impl<T: Real> AccelFit<T> {
    /// One report per labelled direction, in the order they were first added.
    pub fn positions(&self) -> impl Iterator<Item = &PositionReport<T>> + '_ {
        self.positions.iter().flatten()
    }

    /// The report for a Table 1 position.
    pub fn position(&self, position: Position) -> Option<&PositionReport<T>> {
        self.positions().find(|r| r.label == Some(position))
    }

    /// Largest position residual, in mg (0 without positions).
    pub fn max_residual_mg(&self) -> T {
        self.positions()
            .map(|r| r.residual_mg)
            .fold(T::zero(), |a, b| a.max(b))
    }
}

impl<T: Real + fmt::Display + fmt::LowerExp> fmt::Display for AccelFit<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "accelerometer: {}", self.method)?;
        match &self.sphere {
            Ok(s) => writeln!(
                f,
                "  sphere fit: {} poses ({} distinct), |A| RMS error {:.2} mg",
                s.poses,
                s.distinct,
                s.rms * c::<T>(1000.0)
            )?,
            Err(e) => writeln!(f, "  sphere fit not used: {e}")?,
        }
        // A tumble that never pauses has no static pose: the sphere line above says it all.
        let statics = self.position_count + self.poses_used;
        if statics > 0 {
            writeln!(
                f,
                "  |A| − 1 g over {statics} static poses: RMS {:.2} mg, max {:.2} mg",
                self.magnitude_rms * c::<T>(1000.0),
                self.magnitude_max * c::<T>(1000.0)
            )?;
        }
        for r in self.positions() {
            match r.label {
                Some(p) => write!(f, "  {p}")?,
                None => write!(
                    f,
                    "  direction ({:.3}, {:.3}, {:.3})",
                    r.direction.x, r.direction.y, r.direction.z
                )?,
            }
            writeln!(
                f,
                ": {} samples, noise {:.2} mg, residual {:.2} mg",
                r.count, r.noise_mg, r.residual_mg
            )?;
        }
        if self.mirrored {
            writeln!(
                f,
                "  the raw axes are a mirror image of the body axes (det P < 0): corrected, but \
                 one axis of the accelerometer's map is likely the wrong way round"
            )?;
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Slot<T> {
    direction: Vector3<T>,
    label: Option<Position>,
    stats: Welford<T>,
}

/// Relative variance per sample: `Σ var / |mean|²` (∞ for a zero mean).
fn rel_var<T: Real>(s: &Welford<T>) -> T {
    let n2 = s.mean.norm_squared();
    if n2 > T::zero() {
        s.var().sum() / n2
    } else {
        T::max_value().unwrap_or_else(T::one)
    }
}

/// Distinct directions (none within `angle` of another, up to 64) and the smallest eigenvalue
/// of the covariance of the unit directions, accumulated one point at a time.
struct DirectionSpread<T> {
    cos_limit: T,
    reps: [Vector3<T>; 64],
    distinct: usize,
    sum: Vector3<T>,
    outer: Matrix3<T>,
    n: usize,
}

impl<T: Real> DirectionSpread<T> {
    fn new(angle: T) -> Self {
        DirectionSpread {
            cos_limit: angle.cos(),
            reps: [Vector3::zeros(); 64],
            distinct: 0,
            sum: Vector3::zeros(),
            outer: Matrix3::zeros(),
            n: 0,
        }
    }

    fn add(&mut self, p: &Vector3<T>) {
        let norm = p.norm();
        if !(norm > T::zero()) {
            return;
        }
        let u = p / norm;
        self.sum += u;
        self.outer += u * u.transpose();
        self.n += 1;
        let known = self
            .reps
            .iter()
            .take(self.distinct)
            .any(|r| r.dot(&u) > self.cos_limit);
        if !known {
            if let Some(slot) = self.reps.get_mut(self.distinct) {
                *slot = u;
                self.distinct += 1;
            }
        }
    }

    /// (distinct directions, smallest covariance eigenvalue).
    fn finish(&self) -> (usize, T) {
        if self.n == 0 {
            return (0, T::zero());
        }
        let nf = c::<T>(self.n as f64);
        let mean = self.sum / nf;
        let cov = self.outer / nf - mean * mean.transpose();
        let spread = SymmetricEigen::try_new(cov, T::default_epsilon(), 200)
            .map(|e| e.eigenvalues.min())
            .unwrap_or_else(T::zero);
        (self.distinct, spread)
    }
}

/// Gradient of `u · (P·x + P0)` with respect to the 12 parameters (`P` row by row, then
/// `P0`): `u ⊗ x` and `u`. With `u` a unit axis it is one component of a linear residual; with
/// `u` the direction of `P·x + P0` it is the gradient of `|P·x + P0|`.
fn joint_jacobian<T: Real>(u: &Vector3<T>, x: &Vector3<T>) -> SMatrix<T, 12, 1> {
    SMatrix::from_iterator(
        u.iter()
            .flat_map(|ui| x.iter().map(move |xj| *ui * *xj))
            .chain(u.iter().copied()),
    )
}

/// The quasi-static poses of a recording that may never be still: its samples in consecutive
/// blocks of `len` (at least 2), each averaged into a pose of unknown orientation.
///
/// A still segment needs a stretch in which the device does not move; a hand-held rotation may
/// never give one, yet every short block of it is a pose whose mean lies near the |A| = 1 g
/// sphere: white jitter averages down by √len, a sweep through the block shortens the mean by
/// only about θ²/24 for a turn of θ radians, and a hand acceleration across gravity changes
/// |A| to second order only. Each block weighs `1 / (pose_floor² + rel_var)`, `rel_var` its own
/// relative variance: a still pose outweighs a jittering block by orders of magnitude, and
/// where every block jitters alike they all weigh alike. Nothing is stored: the blocks are
/// recomputed on every visit of the sphere fit.
#[derive(Debug, Clone, Copy)]
pub struct Blocks<'a, S: ?Sized> {
    /// The recording (its accelerometer vectors).
    pub samples: &'a S,
    /// Samples per block (values below 2 count as 2).
    pub len: usize,
}

/// Quasi-static poses of unknown orientation for the sphere fit, each the average of a short
/// block of samples: [`Blocks`] of a recording, or the block means a streaming calibrator keeps.
pub trait QuasiStatic<T> {
    /// Calls `f(count, mean, m2)` for every block, in order: its number of samples, mean raw
    /// reading and per-axis sum of squared deviations from that mean.
    fn for_each_block<F: FnMut(usize, &Vector3<T>, &Vector3<T>)>(&self, f: F);

    /// Calls `f` with the mean of every block, in order.
    fn for_each_mean<F: FnMut(&Vector3<T>)>(&self, mut f: F) {
        self.for_each_block(|_, mean, _| f(mean));
    }
}

impl<T: Real, S: Samples<T> + ?Sized> QuasiStatic<T> for Blocks<'_, S> {
    fn for_each_block<F: FnMut(usize, &Vector3<T>, &Vector3<T>)>(&self, mut f: F) {
        let len = self.len.max(2);
        let mut block = Welford::new();
        self.samples.for_each(|s| {
            if s.accel.iter().all(|x| x.is_finite()) {
                block.add(&s.accel);
            }
            if block.n >= len {
                f(block.n, &block.mean, &block.m2);
                block = Welford::new();
            }
        });
    }
}

/// The blocks of `blocks` as accumulators.
fn each_welford<T: Real, B: QuasiStatic<T> + ?Sized>(blocks: &B, mut f: impl FnMut(&Welford<T>)) {
    blocks.for_each_block(|n, mean, m2| {
        f(&Welford {
            n,
            mean: *mean,
            m2: *m2,
        })
    });
}

/// Collects labelled directions and static poses and fits the accelerometer model.
///
/// `POSES` is the capacity for poses of unknown orientation (default [`DEFAULT_POSES`]).
///
/// ```
/// use ecompass_core::fit::{accel::{AccelCalibrator, AccelMethod}, Position};
/// use nalgebra::Vector3;
/// // A sensor reading 1000 counts per g with a small offset.
/// let mut cal = AccelCalibrator::<f64>::new();
/// for p in Position::ALL {
///     let raw = p.gravity::<f64>() * 1000.0 + Vector3::new(20.0, -10.0, 5.0);
///     cal.add(p, &raw).unwrap();
/// }
/// let fit = cal.fit().unwrap();
/// assert_eq!(fit.method, AccelMethod::SixPosition); // six directions: too few for the sphere
/// let a = fit.calibration.apply(&Vector3::new(20.0, -10.0, 1005.0));
/// assert!((a - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-9);
/// ```
#[derive(Debug, Clone)]
pub struct AccelCalibrator<T, const POSES: usize = DEFAULT_POSES> {
    options: AccelOptions<T>,
    slots: [Option<Slot<T>>; MAX_DIRECTIONS],
    slot_count: usize,
    poses: [Welford<T>; POSES],
    pose_count: usize,
    poses_dropped: usize,
}

impl<T: Real> AccelCalibrator<T> {
    /// An empty calibrator with the default options and pose capacity.
    pub fn new() -> Self {
        Self::with_options(AccelOptions::default())
    }
}

impl<T: Real> Default for AccelCalibrator<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Real, const POSES: usize> AccelCalibrator<T, POSES> {
    /// An empty calibrator with these options (pose capacity `POSES`).
    pub fn with_options(options: AccelOptions<T>) -> Self {
        AccelCalibrator {
            options,
            slots: [None; MAX_DIRECTIONS],
            slot_count: 0,
            poses: [Welford::new(); POSES],
            pose_count: 0,
            poses_dropped: 0,
        }
    }

    /// The options in use.
    pub fn options(&self) -> &AccelOptions<T> {
        &self.options
    }

    /// Number of distinct labelled directions.
    pub fn direction_count(&self) -> usize {
        self.slot_count
    }

    /// Number of unknown-orientation poses held.
    pub fn pose_count(&self) -> usize {
        self.pose_count
    }

    /// Samples added for a Table 1 position (0 if none).
    pub fn count(&self, position: Position) -> usize {
        self.slots
            .iter()
            .flatten()
            .find(|s| s.label == Some(position))
            .map_or(0, |s| s.stats.n)
    }

    fn slot_for(&mut self, direction: &Vector3<T>) -> Result<&mut Slot<T>, AccelError<T>> {
        let norm = direction.norm();
        if !(norm.is_finite() && norm > T::zero()) {
            return Err(AccelError::InvalidDirection);
        }
        let d = direction / norm;
        let same = T::one() - c::<T>(SAME_DIRECTION);
        let found = self
            .slots
            .iter()
            .take(self.slot_count)
            .position(|s| s.as_ref().is_some_and(|s| s.direction.dot(&d) >= same));
        let index = match found {
            Some(i) => i,
            None => {
                let i = self.slot_count;
                let label = Position::nearest(&d)
                    .filter(|(_, cos)| *cos >= same)
                    .map(|(p, _)| p);
                let slot = self.slots.get_mut(i).ok_or(AccelError::TooManyDirections)?;
                *slot = Some(Slot {
                    direction: d,
                    label,
                    stats: Welford::new(),
                });
                self.slot_count += 1;
                i
            }
        };
        self.slots
            .get_mut(index)
            .and_then(|s| s.as_mut())
            .ok_or(AccelError::TooManyDirections)
    }

    /// Adds one raw reading taken in Table 1 `position`.
    pub fn add(&mut self, position: Position, raw: &Vector3<T>) -> Result<(), AccelError<T>> {
        self.add_known(&position.gravity(), raw)
    }

    /// Adds one raw reading taken with gravity along `direction` (body axes, gravity-positive,
    /// any length: it is normalised). Readings with the same direction (within 0.08°) are
    /// averaged together; up to [`MAX_DIRECTIONS`] directions. A Table 1 direction is labelled
    /// with its [`Position`].
    pub fn add_known(
        &mut self,
        direction: &Vector3<T>,
        raw: &Vector3<T>,
    ) -> Result<(), AccelError<T>> {
        if !raw.iter().all(|x| x.is_finite()) {
            return Err(AccelError::NonFinite);
        }
        self.slot_for(direction)?.stats.add(raw);
        Ok(())
    }

    /// Adds a still segment taken in Table 1 `position` (its mean, count and spread).
    pub fn add_segment_as(
        &mut self,
        position: Position,
        segment: &Segment<T>,
    ) -> Result<(), AccelError<T>> {
        self.add_known_segment(&position.gravity(), segment)
    }

    /// Adds a still segment taken with gravity along `direction`.
    pub fn add_known_segment(
        &mut self,
        direction: &Vector3<T>,
        segment: &Segment<T>,
    ) -> Result<(), AccelError<T>> {
        let stats = Self::segment_stats(segment)?;
        self.slot_for(direction)?.stats.merge(&stats);
        Ok(())
    }

    fn segment_stats(segment: &Segment<T>) -> Result<Welford<T>, AccelError<T>> {
        let finite = segment
            .accel
            .iter()
            .chain(segment.accel_std.iter())
            .all(|x| x.is_finite());
        if !finite || segment.count == 0 {
            return Err(AccelError::NonFinite);
        }
        Ok(Welford::from_std(
            segment.count,
            &segment.accel,
            &segment.accel_std,
        ))
    }

    /// Adds a static pose of unknown orientation: the mean raw reading of `count` samples with
    /// per-axis standard deviation `std`.
    pub fn add_pose(
        &mut self,
        mean: &Vector3<T>,
        count: usize,
        std: &Vector3<T>,
    ) -> Result<(), AccelError<T>> {
        let finite = mean.iter().chain(std.iter()).all(|x| x.is_finite());
        if !finite || count == 0 {
            return Err(AccelError::NonFinite);
        }
        let stats = Welford::from_std(count, mean, std);
        match self.poses.get_mut(self.pose_count) {
            Some(slot) => {
                *slot = stats;
                self.pose_count += 1;
                Ok(())
            }
            None => {
                self.poses_dropped += 1;
                Err(AccelError::TooManyPoses)
            }
        }
    }

    /// Adds a still segment as a static pose of unknown orientation.
    pub fn add_pose_segment(&mut self, segment: &Segment<T>) -> Result<(), AccelError<T>> {
        self.add_pose(&segment.accel, segment.count, &segment.accel_std)
    }

    /// Runs the still detector over `samples` and adds every accepted segment, labelled as
    /// `labelling` says. Returns what was found; segments refused for lack of capacity are
    /// counted in `dropped`.
    pub fn add_segments<S: Samples<T> + ?Sized>(
        &mut self,
        samples: &S,
        config: &StillConfig<T>,
        labelling: Labelling<T>,
    ) -> StillReport {
        let mut labels = StillReport::default();
        let mut report = crate::fit::still::detect(samples, config, |e| {
            let Event::Segment(s) = e else { return };
            let _ = self.add_segment(s, labelling, &mut labels);
        });
        report.per_position = labels.per_position;
        report.unknown = labels.unknown;
        report.dropped = labels.dropped;
        report
    }

    /// Adds one still segment labelled as `labelling` says, counting it in `labels` (its
    /// `per_position`, `unknown` and, when there is no room, `dropped`).
    ///
    /// # Errors
    /// As [`add_segment_as`](Self::add_segment_as) and [`add_pose`](Self::add_pose).
    pub fn add_segment(
        &mut self,
        s: &Segment<T>,
        labelling: Labelling<T>,
        labels: &mut StillReport,
    ) -> Result<(), AccelError<T>> {
        let added = match labelling {
            Labelling::Nearest { max_angle } => match s.assign(max_angle) {
                Some(a @ Assignment::Position { position, .. }) => {
                    labels.record(&a);
                    self.add_segment_as(position, s)
                }
                Some(a) => {
                    labels.record(&a);
                    self.add_pose_segment(s)
                }
                None => Err(AccelError::NonFinite),
            },
            Labelling::Poses => {
                labels.unknown += 1;
                self.add_pose_segment(s)
            }
        };
        if added.is_err() {
            labels.dropped += 1;
        }
        added
    }

    fn slots(&self) -> impl Iterator<Item = &Slot<T>> + Clone + '_ {
        self.slots.iter().flatten()
    }

    fn used_poses(&self) -> impl Iterator<Item = &Welford<T>> + Clone + '_ {
        let limit = self.options.max_pose_rel_std * self.options.max_pose_rel_std;
        self.poses
            .iter()
            .take(self.pose_count)
            .filter(move |p| p.n > 0 && rel_var(p) <= limit)
    }

    /// Seed eq. 5-6 alone: least squares over the labelled position means, each weighing the
    /// same. Needs at least six directions ([`AccelError::MissingPosition`] names the first
    /// Table 1 position without samples otherwise) spanning three dimensions.
    pub fn fit_six_position(&self) -> Result<AccelFit<T>, AccelError<T>> {
        let (p, p0) = self.solve_eq6()?;
        self.report(
            &p,
            &p0,
            AccelMethod::SixPosition,
            Err(SphereUnavailable::TooFewPoses {
                distinct: 0,
                needed: self.options.min_distinct,
            }),
            None,
        )
    }

    fn missing(&self) -> Option<Position> {
        Position::ALL.into_iter().find(|p| self.count(*p) == 0)
    }

    /// The normalisation of eq. 6, `x = (R − centre) / scale`: the mean of the labelled means
    /// and their rms distance from it. `None` when that scale is zero or not finite.
    fn normalisation(&self) -> Option<(Vector3<T>, T)> {
        let nf = c::<T>(self.slot_count as f64);
        let centre = self.slots().fold(Vector3::zeros(), |a, s| a + s.stats.mean) / nf;
        let scale = (self
            .slots()
            .map(|s| (s.stats.mean - centre).norm_squared())
            .fold(T::zero(), |a, b| a + b)
            / nf)
            .sqrt();
        (scale > T::zero() && scale.is_finite()).then_some((centre, scale))
    }

    fn solve_eq6(&self) -> Result<(Matrix3<T>, Vector3<T>), AccelError<T>> {
        if self.slot_count < 6 {
            return Err(AccelError::MissingPosition(
                self.missing().unwrap_or(Position::ZDown),
            ));
        }
        let Some((centre, scale)) = self.normalisation() else {
            return Err(AccelError::Degenerate { rcond: T::zero() });
        };
        let mut n = Matrix4::<T>::zeros();
        let mut b = Matrix4x3::<T>::zeros();
        for s in self.slots() {
            let x = (s.stats.mean - centre) / scale;
            let w = Vector4::new(x.x, x.y, x.z, T::one());
            n += w * w.transpose();
            b += w * s.direction.transpose();
        }
        let rc = rcond(&n);
        if rc < c(MIN_RCOND) {
            return Err(AccelError::Degenerate { rcond: rc });
        }
        let x = n
            .cholesky()
            .ok_or(AccelError::Degenerate { rcond: rc })?
            .solve(&b);
        let p = x.fixed_rows::<3>(0).transpose() / scale;
        let p0 = x.fixed_rows::<1>(3).transpose() - p * centre;
        Ok((p, p0))
    }

    /// The 9-parameter |A| = 1 g fit over the labelled means and the still poses, by the
    /// shared robust ellipsoid fit ([`ellipsoid::fit`], model [`EllipsoidModel::Full`]) on the
    /// weighted pose means. The diversity checks (distinct directions, spread) run on the raw
    /// directions before the fit and on the calibrated ones after it.
    pub fn fit_sphere(&self) -> Result<SphereFit<T>, SphereUnavailable<T>> {
        self.fit_sphere_with::<Blocks<'_, [crate::fit::Sample<T>]>>(None)
    }

    /// [`fit_sphere`](Self::fit_sphere) with the quasi-static `blocks` of a recording as
    /// further poses of unknown orientation (see [`Blocks`] for their weights).
    pub fn fit_sphere_with<B: QuasiStatic<T> + ?Sized>(
        &self,
        blocks: Option<&B>,
    ) -> Result<SphereFit<T>, SphereUnavailable<T>> {
        let opts = &self.options;
        let floor = opts.pose_floor * opts.pose_floor;
        let weight = |s: &Welford<T>| {
            let n = c::<T>(s.n.max(1) as f64);
            T::one() / (floor + rel_var(s) / n)
        };
        let block_limit = opts.max_block_rel_std * opts.max_block_rel_std;
        let each_block = |f: &mut dyn FnMut(&Welford<T>)| {
            if let Some(blocks) = blocks {
                each_welford(blocks, |b: &Welford<T>| {
                    if rel_var(b) <= block_limit {
                        f(b)
                    }
                });
            }
        };
        // Blocks weigh `block_scale / (floor + rel_var)`; `block_scale` is refined below.
        let points_with = |block_scale: T| {
            from_fn(move |f: &mut dyn FnMut(&ellipsoid::Weighted<T>)| {
                for s in self.slots() {
                    f(&(s.stats.mean, weight(&s.stats)));
                }
                for p in self.used_poses() {
                    f(&(p.mean, weight(p)));
                }
                each_block(&mut |b| f(&(b.mean, block_scale / (floor + rel_var(b)))));
            })
        };
        let fit_options = FitOptions {
            huber: opts.huber,
            ..FitOptions::default()
        };
        let spread_of = |map: &dyn Fn(&Vector3<T>) -> Vector3<T>| {
            let mut spread = DirectionSpread::new(opts.distinct_angle);
            for s in self.slots() {
                spread.add(&map(&s.stats.mean));
            }
            for p in self.used_poses() {
                spread.add(&map(&p.mean));
            }
            each_block(&mut |b| spread.add(&map(&b.mean)));
            spread.finish()
        };
        // Pre-check on the raw directions (about the raw zero, which is within a few percent
        // of g of the zero-acceleration reading for any accelerometer), before fitting.
        let (distinct, spread) = spread_of(&|m| *m);
        if distinct < opts.min_distinct {
            return Err(SphereUnavailable::TooFewPoses {
                distinct,
                needed: opts.min_distinct,
            });
        }
        if spread < opts.min_spread {
            return Err(SphereUnavailable::PoorSpread {
                spread,
                needed: opts.min_spread,
            });
        }
        let mut fitted = ellipsoid::fit(&points_with(T::one()), EllipsoidModel::Full, &fit_options);
        // A block's own variance sees jitter but not a smooth hand acceleration along gravity,
        // which moves |A| of the whole block: the blocks' residuals after a first fit measure
        // that. Their weights are scaled so that a block weighs as the inverse of its actual
        // mean square residual, and the fit repeated.
        if let (Ok(first), Some(_)) = (&fitted, blocks) {
            let (mut sum, mut sum_w, mut n) = (T::zero(), T::zero(), 0usize);
            each_block(&mut |b| {
                let r = first.ellipsoid.residual(&b.mean);
                let w = T::one() / (floor + rel_var(b));
                if r.is_finite() {
                    sum += w * r * r;
                    sum_w += w;
                    n += 1;
                }
            });
            // Σw·r² / n = mean of r²/(floor + rel_var): 1 when the own variance explains it.
            let excess = sum / c::<T>(n.max(1) as f64);
            if n >= opts.min_distinct
                && excess > T::one()
                && excess.is_finite()
                && sum_w > T::zero()
            {
                fitted = ellipsoid::fit(
                    &points_with(excess.recip()),
                    EllipsoidModel::Full,
                    &fit_options,
                );
            }
        }
        let fitted = match fitted {
            Ok(r) => r,
            Err(e) => {
                return Err(match e {
                    EllipsoidError::TooFewPoints { .. } | EllipsoidError::Identical => {
                        SphereUnavailable::TooFewPoses {
                            distinct,
                            needed: opts.min_distinct,
                        }
                    }
                    // Poses along a short arc: too few distinct directions, as above.
                    EllipsoidError::ShortArc { .. } => SphereUnavailable::TooFewPoses {
                        distinct,
                        needed: opts.min_distinct,
                    },
                    EllipsoidError::Collinear | EllipsoidError::Planar => {
                        SphereUnavailable::PoorSpread {
                            spread,
                            needed: opts.min_spread,
                        }
                    }
                    EllipsoidError::NotAnEllipsoid => SphereUnavailable::NotPositiveDefinite,
                    EllipsoidError::Singular => {
                        SphereUnavailable::IllConditioned { rcond: T::zero() }
                    }
                });
            }
        };
        // The same checks on the calibrated directions.
        let e = fitted.ellipsoid;
        let (distinct, spread) = spread_of(&|m| e.apply(m));
        if distinct < opts.min_distinct {
            return Err(SphereUnavailable::TooFewPoses {
                distinct,
                needed: opts.min_distinct,
            });
        }
        if spread < opts.min_spread {
            return Err(SphereUnavailable::PoorSpread {
                spread,
                needed: opts.min_spread,
            });
        }
        let rcond = fitted.conditioning.ratio;
        if !(rcond >= c(MIN_RCOND)) {
            return Err(SphereUnavailable::IllConditioned { rcond });
        }
        if !fitted.converged {
            return Err(SphereUnavailable::NoConvergence);
        }
        let (mut sum_r2, mut used) = (T::zero(), 0usize);
        let mut add = |m: &Vector3<T>| {
            let r = e.residual(m);
            sum_r2 += r * r;
            used += 1;
        };
        for s in self.slots() {
            add(&s.stats.mean);
        }
        for p in self.used_poses() {
            add(&p.mean);
        }
        each_block(&mut |b| add(&b.mean));
        let conditioning = fitted.conditioning;
        let centre_std = conditioning.centre_std.norm() / e.field_scale();
        let per_pose =
            (centre_std * centre_std + conditioning.matrix_std * conditioning.matrix_std).sqrt();
        Ok(SphereFit {
            symmetric: e.matrix,
            centre: e.centre,
            rms: (sum_r2 / c::<T>(used.max(1) as f64)).sqrt(),
            poses: used,
            rejected: fitted.rejected,
            distinct,
            spread,
            rcond,
            direction_std: per_pose,
            iterations: fitted.iterations,
        })
    }

    /// The best calibration the data allow: sphere + Procrustes with enough static poses and
    /// at least two labelled directions, sphere only with fewer (a single direction cannot fix
    /// the rotation and is then only a pose), eq. 6 when the sphere fit is unavailable (the
    /// reason is in [`AccelFit::sphere`]). A mirrored axis map is handled (`P` with a negative
    /// determinant, [`AccelFit::mirrored`]) by eq. 6 and by the Procrustes step alike.
    pub fn fit(&self) -> Result<AccelFit<T>, AccelError<T>> {
        self.fit_with::<Blocks<'_, [crate::fit::Sample<T>]>>(None)
    }

    /// [`fit`](Self::fit) with the quasi-static `blocks` of a recording as further poses for the
    /// sphere fit ([`fit_sphere_with`](Self::fit_sphere_with)).
    pub fn fit_with<B: QuasiStatic<T> + ?Sized>(
        &self,
        blocks: Option<&B>,
    ) -> Result<AccelFit<T>, AccelError<T>> {
        let sphere = self.fit_sphere_with(blocks);
        match sphere {
            Ok(sf) => {
                if self.slot_count >= 2 {
                    let rotation = |sign: T| {
                        let mut acc = Procrustes::new();
                        for slot in self.slots() {
                            let from = sf.symmetric * (slot.stats.mean - sf.centre) * sign;
                            acc.add(&from, &slot.direction);
                        }
                        acc.solve().map_err(AccelError::Rotation)
                    };
                    let mut rot = rotation(T::one())?;
                    let mut q = rot.rotation;
                    if rot.reflected {
                        // The labelled means are a mirror image of the body directions (a
                        // left-handed axis map): Q = −Q' with Q' the rotation for −S·(R̄ − c).
                        let flipped = rotation(-T::one())?;
                        if !flipped.reflected {
                            q = -flipped.rotation;
                            rot = flipped;
                        }
                    }
                    let p = q * sf.symmetric;
                    let p0 = -(p * sf.centre);
                    self.report(&p, &p0, AccelMethod::SphereProcrustes, Ok(sf), Some(rot))
                } else {
                    let p = sf.symmetric;
                    let p0 = -(p * sf.centre);
                    self.report(&p, &p0, AccelMethod::SphereOnly, Ok(sf), None)
                }
            }
            Err(reason) => match self.solve_eq6() {
                Ok((p, p0)) => self.report(&p, &p0, AccelMethod::SixPosition, Err(reason), None),
                Err(AccelError::MissingPosition(_)) if self.slot_count == 0 => {
                    Err(AccelError::Sphere(reason))
                }
                Err(e) => Err(e),
            },
        }
    }

    /// Positions and quasi-static blocks in one weighted least squares ([`AccelMethod::Joint`]),
    /// started from `start` (a sphere + Procrustes fit over the same data).
    ///
    /// The labelled means enter as `P·R̄ᵢ + P0 ≈ gᵢ` (three residuals each, linear), the blocks
    /// and still poses as `|P·R + P0| = 1 g` (one residual each); the 12 parameters of `P` and
    /// `P0` are found by Gauss-Newton. A mean's residual along its direction (its |A|) weighs
    /// `1 / σᵢ²`, the two across it `1 / (σᵢ² + σₚ²)`: `σᵢ²` its own noise (per component, of
    /// the mean), `σₚ²` the placement scatter, estimated from what eq. 6 leaves:
    /// `Σ|rᵢ|² / (3k − 12)` over the `k` means, less their noise. A misplaced position is
    /// turned, which moves its mean across its direction and not along it, so its |A| still
    /// counts in full (measured over 10 seeds: continuous rotation with misplaced positions
    /// 1.16° → 0.96° median, exact positions 0.38° → 0.36°). Exact positions thus
    /// fix all twelve parameters as eq. 6 does, with the blocks' help; positions placed degrees
    /// off weigh little against the blocks in the shape and still fix the rotation, which the
    /// blocks cannot see. A block weighs `1 / (pose_floor² + rel_var)` (the variance of one of
    /// its samples, not of its mean: consecutive blocks share a smooth hand acceleration, so
    /// they are not independent), scaled down by the mean excess of its residuals at `start`
    /// (hand accelerations the block's own variance does not see; measured: scaling up as well
    /// to the blocks' residuals made the continuous scenarios worse), with Huber
    /// down-weighting at [`AccelOptions::huber`]. `None` with fewer than five
    /// labelled directions (no scatter to estimate), or when the normal matrix is singular.
    pub fn fit_joint_with<B: QuasiStatic<T> + ?Sized>(
        &self,
        blocks: &B,
        start: &AccelFit<T>,
    ) -> Option<AccelFit<T>> {
        let k = self.slot_count;
        if k < 5 {
            return None;
        }
        let (p6, p06) = self.solve_eq6().ok()?;
        let (mut ss, mut noise) = (T::zero(), T::zero());
        for slot in self.slots() {
            ss += (p6 * slot.stats.mean + p06 - slot.direction).norm_squared();
            let n = c::<T>(slot.stats.n.max(1) as f64);
            noise += (p6.map(|x| x * x) * slot.stats.var()).sum() / (c::<T>(3.0) * n);
        }
        let kf = c::<T>(k as f64);
        let scatter = (ss / c::<T>((3 * k - 12) as f64) - noise / kf).max(T::zero());
        // Normalised raw readings, as in eq. 6: x = (R − centre) / scale.
        let (centre, scale) = self.normalisation()?;
        let opts = &self.options;
        let floor = opts.pose_floor * opts.pose_floor;
        let block_limit = opts.max_block_rel_std * opts.max_block_rel_std;
        let start_cal = start.calibration;
        let (mut excess, mut count) = (T::zero(), 0usize);
        each_welford(blocks, |b: &Welford<T>| {
            let r = start_cal.apply(&b.mean).norm() - T::one();
            if rel_var(b) <= block_limit && r.is_finite() {
                excess += r * r / (floor + rel_var(b));
                count += 1;
            }
        });
        let block_scale = T::one() / (excess / c::<T>(count.max(1) as f64)).max(T::one());
        let mut pn = start_cal.matrix() * scale;
        let mut p0n = start_cal.offset() + start_cal.matrix() * centre;
        for _ in 0..20 {
            let mut h = SMatrix::<T, 12, 12>::zeros();
            let mut g = SMatrix::<T, 12, 1>::zeros();
            let mut add = |j: &SMatrix<T, 12, 1>, r: T, w: T| {
                h += j * j.transpose() * w;
                g += j * (r * w);
            };
            for slot in self.slots() {
                let x = (slot.stats.mean - centre) / scale;
                let n = c::<T>(slot.stats.n.max(1) as f64);
                let var = (p6.map(|v| v * v) * slot.stats.var()).sum() / (c::<T>(3.0) * n);
                let tiny = floor * c(1e-6);
                let across = T::one() / (var + scatter + tiny);
                let r = pn * x + p0n - slot.direction;
                // A misplaced position is turned: its error lies across its direction `d`,
                // never along it, so |A| along `d` keeps the mean's own noise as its weight
                // and only the two residuals across it (basis t1, t2) carry the scatter.
                let d = slot.direction;
                let helper = if d.x.abs() < c(0.9) {
                    Vector3::x()
                } else {
                    Vector3::y()
                };
                let t1 = d.cross(&helper).normalize();
                let t2 = d.cross(&t1);
                add(&joint_jacobian(&d, &x), d.dot(&r), T::one() / (var + tiny));
                add(&joint_jacobian(&t1, &x), t1.dot(&r), across);
                add(&joint_jacobian(&t2, &x), t2.dot(&r), across);
            }
            let mut sphere = |mean: &Vector3<T>, w: T| {
                let x = (mean - centre) / scale;
                let v = pn * x + p0n;
                let norm = v.norm();
                if !(norm > T::zero()) {
                    return;
                }
                let u = v / norm;
                let r = norm - T::one();
                let z = (r * r * w).sqrt();
                let w = if z > opts.huber {
                    w * opts.huber / z
                } else {
                    w
                };
                add(&joint_jacobian(&u, &x), r, w);
            };
            for p in self.used_poses() {
                let n = c::<T>(p.n.max(1) as f64);
                sphere(&p.mean, T::one() / (floor + rel_var(p) / n));
            }
            each_welford(blocks, |b: &Welford<T>| {
                if rel_var(b) <= block_limit {
                    sphere(&b.mean, block_scale / (floor + rel_var(b)));
                }
            });
            let step = h.cholesky()?.solve(&(-g));
            if !step.iter().all(|v| v.is_finite()) {
                return None;
            }
            pn += Matrix3::from_row_iterator(step.iter().take(9).copied());
            p0n += Vector3::from_iterator(step.iter().skip(9).copied());
            if step.norm() < c(1e-12) {
                break;
            }
        }
        let p = pn / scale;
        let p0 = p0n - p * centre;
        self.report(&p, &p0, AccelMethod::Joint, start.sphere, None)
            .ok()
    }

    fn report(
        &self,
        p: &Matrix3<T>,
        p0: &Vector3<T>,
        method: AccelMethod,
        sphere: Result<SphereFit<T>, SphereUnavailable<T>>,
        rotation: Option<ProcrustesFit<T>>,
    ) -> Result<AccelFit<T>, AccelError<T>> {
        let calibration = AccelCalibration::from_parts(p, p0);
        if !calibration.is_valid() || polar(p).is_err() {
            return Err(AccelError::InvalidResult);
        }
        let thousand = c::<T>(1000.0);
        let mut positions = [None; MAX_DIRECTIONS];
        for (slot, out) in self.slots().zip(positions.iter_mut()) {
            let var = slot.stats.var();
            let noise_sq = p.map(|x| x * x) * var;
            let residual = calibration.apply(&slot.stats.mean) - slot.direction;
            *out = Some(PositionReport {
                direction: slot.direction,
                label: slot.label,
                count: slot.stats.n,
                mean: slot.stats.mean,
                noise: var.map(|v| v.sqrt()),
                noise_mg: (noise_sq.sum() / c(3.0)).sqrt() * thousand,
                residual,
                residual_mg: residual.norm() * thousand,
            });
        }
        let (sum, max, n) = self
            .slots()
            .map(|s| &s.stats)
            .chain(self.used_poses())
            .map(|s| (calibration.apply(&s.mean).norm() - T::one()).abs())
            .fold((T::zero(), T::zero(), 0usize), |(s, m, n), e| {
                (s + e * e, m.max(e), n + 1)
            });
        Ok(AccelFit {
            calibration,
            method,
            sphere,
            rotation,
            positions,
            position_count: self.slot_count,
            poses: self.pose_count,
            poses_used: self.used_poses().count(),
            poses_dropped: self.poses_dropped,
            magnitude_rms: (sum / c::<T>(n.max(1) as f64)).sqrt(),
            magnitude_max: max,
            mirrored: p.determinant() < T::zero(),
        })
    }
}
