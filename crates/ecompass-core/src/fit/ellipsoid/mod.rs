//! Ellipsoid fit: hard iron (centre) and symmetric soft iron (matrix) from readings of a
//! constant-magnitude vector in many orientations, `|W·(x − c)| = 1`.
//!
//! Used for the magnetometer (seed eq. 9, `M = P·(R − P0)` with `P0 = c` and `P = W` up to a
//! rotation and a scale) and for the accelerometer's `|A| = 1 g` sphere constraint over static
//! pose means (`A = W·R − W·c`, see [`Ellipsoid::accel_calibration`]).
//!
//! ## API
//! ```text
//! pub trait Points<T>: Source<Item: WeightedPoint<T>>    // any replayable source of points
//! pub trait WeightedPoint<T> { fn point(&self) -> (Vector3<T>, T); }   // Vector3 (weight 1), (Vector3, T)
//!     slices and arrays of either, source::from_fn(..), mag_of(&samples), Source::map/step_by
//! pub enum EllipsoidModel { Full, Diagonal, Sphere, Circle }
//! pub struct Ellipsoid<T> { pub centre: Vector3<T>, pub matrix: Matrix3<T> }   // W, symmetric PD
//!     fn apply(&self, x: &Vector3<T>) -> Vector3<T>          // W·(x − c), unit length on the surface
//!     fn residual(&self, x: &Vector3<T>) -> T                // |W·(x − c)| − 1
//!     fn quadric(&self) -> Matrix3<T>                        // W·W
//!     fn field_scale(&self) -> T                             // det(W)^(−1/3), input units
//!     fn scaled_matrix(&self) -> Matrix3<T>                  // field_scale · W
//!     fn radii(&self) -> Vector3<T>                          // semi-axes, ascending, input units
//!     fn mag_calibration(&self) -> MagCalibration<T>         // M = W·(R − c), |M| ≈ 1
//!     fn mag_calibration_scaled(&self) -> MagCalibration<T>  // |M| ≈ field_scale
//!     fn accel_calibration(&self) -> AccelCalibration<T>     // A = W·R − W·c, |A| ≈ 1
//! pub struct FitOptions<T> { rejection_passes, reject, huber, max_iterations, tolerance,
//!                            min_sigma, sigma_updates, subsample } // Default, least_squares()
//! pub struct EllipsoidFit<T> { ellipsoid, model, rms, sigma, used, rejected, skipped,
//!                              iterations, converged, conditioning, coverage, undetermined }
//! pub struct Conditioning<T> { ratio, centre_std, matrix_std }
//! pub enum EllipsoidError { TooFewPoints{..}, Identical, ShortArc{..}, Collinear, Planar, NotAnEllipsoid, Singular }
//! pub fn fit<T: Real, P: Points<T> + ?Sized>(points: &P, model: EllipsoidModel,
//!                                            options: &FitOptions<T>) -> Result<EllipsoidFit<T>, EllipsoidError>
//! pub fn fit_algebraic<T, P>(points: &P, model: EllipsoidModel) -> Result<Ellipsoid<T>, EllipsoidError>
//! pub fn fit_auto<T, P>(points: &P, options: &FitOptions<T>) -> Result<AutoFit<T>, EllipsoidError>
//! pub struct AutoFit<T> { pub fit: EllipsoidFit<T>, pub reason: ModelReason<T>,
//!                         pub input_coverage: Coverage<T> }
//! pub fn choose_model<T>(coverage: &Coverage<T>, full: Option<&Conditioning<T>>)
//!                                            -> (EllipsoidModel, ModelReason<T>)
//! pub fn symmetric_sqrt<T: Real>(m: &Matrix3<T>) -> Option<Matrix3<T>>
//! ```
//!
//! ## Algorithm ([`fit`])
//! Every step visits the points a bounded number of times and keeps only fixed-size sums (9×9
//! normal matrices, a 161-bin histogram, a [`Coverage`]); nothing is stored per point.
//!
//! 1. **Rough pass**: weighted mean `m` and covariance of the points (shifted by the first
//!    point, so f32 keeps its digits with a large hard-iron offset); `s = √trace(cov)`. All later
//!    sums use `y = (x − m)/s`, which are O(1). The covariance's eigenvalues give the typed
//!    refusals: identical, collinear, planar (for the 3-D models).
//! 2. **Algebraic fit** (one pass): the general quadric `v·[x², y², z², 2xy, 2xz, 2yz, 2x, 2y,
//!    2z] = 1` (in `y` coordinates), weighted least squares on the 9×9 normal matrix
//!    (restricted to the model's subspace: diagonal, sphere, or circle in the data plane).
//!    Solved after Jacobi scaling by a symmetric eigen-decomposition; refused as
//!    [`EllipsoidError::Singular`] when the scaled matrix's eigenvalue ratio is below `100·ε`. The
//!    quadric `yᵀA y + 2bᵀy = 1` gives `c = −A⁻¹b`, `A' = A / (1 + cᵀAc)`, which must be
//!    positive definite with semi-axes within `10⁻³..10³` rough radii
//!    ([`EllipsoidError::NotAnEllipsoid`] otherwise), and `W = √A'` ([`symmetric_sqrt`]).
//! 3. **Rejection** (`rejection_passes` passes, default 2): residuals `r = |W(y − c)| − 1` of the
//!    previous fit, standardised to `z = r·√(w/w̄)` (see [`Points`]); points with
//!    `|z| > reject·σ` (default 4σ) are dropped and the algebraic fit is redone. The first σ is the RMS residual of the algebraic fit, read off its normal
//!    equations (no pass; inflated by outliers, so it only removes gross ones); later ones are
//!    `σ = 1.4826 · median |z|` from a histogram of |z| filled in the pass before (4 bins per
//!    octave from 2⁻³² to 2⁸ relative to the unit radius, read from the float's exponent
//!    bits: the median is good to a few percent).
//! 4. **Geometric refinement**: Levenberg-Marquardt on `r_i = |W(y_i − c)| − 1` over the
//!    model's parameters (centre and the 6, 3 or 1 free entries of W), one pass per iteration
//!    accumulating the normal matrix and gradient (fixed 9×9) of a truncated Huber loss of z:
//!    quadratic for `|z| ≤ huber·σ`, linear up to `reject·σ`, constant beyond (those points
//!    count as rejected); Newton weights (ψ' in the matrix, ψ in the gradient). A step is kept
//!    only if the robust cost drops; otherwise the damping grows tenfold and the step is
//!    recomputed from the stored decomposition, without a pass. Stops when the next step is
//!    below 1% of a standard error (`δᵀHδ < 10⁻⁴·σ²`), below `tolerance` in rough radii, or
//!    after `max_iterations` passes; typically 2-3. Then σ is re-estimated at the solution and,
//!    if it moved by more than 25%, refined again (`sigma_updates`, default 2).
//! 5. **Large sets**: above `subsample` points (default 20,000) steps 2-4 use every k-th point
//!    (`k = n / subsample`), and a final pass over all points takes one Newton step from that
//!    solution (a consistent start plus one Newton step is as efficient as iterating to the
//!    end) and gives the reported statistics. Should that step be implausibly large (more
//!    than 25·k·parameters in squared standard errors) the refinement iterates on all points.
//!
//! A fit costs two full passes (rough, final step) plus about six subsampled ones: for
//! 300,000 points about 25 ms (f64) or 20 ms (f32) on a 2020s x86 core. Below `subsample`
//! points, about `4 + iterations` passes.
//!
//! ## Units
//! The fit is normalised to unit radius: `|W·(x − c)| = 1` on the surface, so
//! [`Ellipsoid::mag_calibration`] gives `|M| ≈ 1`. To keep the physical scale, use
//! [`Ellipsoid::field_scale`] `= det(W)^(−1/3)`, the geometric mean of the semi-axes in input
//! units: `P = field_scale·W` ([`Ellipsoid::scaled_matrix`],
//! [`Ellipsoid::mag_calibration_scaled`]) gives `|M| ≈ field_scale` in input units, so a
//! magnetometer read in gauss stays in gauss.
//!
//! ## Example
//! ```
//! use ecompass_core::fit::ellipsoid::{fit, EllipsoidModel, FitOptions};
//! use ecompass_core::{Matrix3, Vector3};
//!
//! // Readings of a 0.5 G field with a (0.2, −0.1, 0.3) G hard-iron offset and some soft iron.
//! let soft = Matrix3::new(1.1, 0.05, 0.0, 0.05, 0.9, 0.02, 0.0, 0.02, 1.0);
//! let centre = Vector3::new(0.2, -0.1, 0.3);
//! let points: Vec<Vector3<f64>> = (0..500)
//!     .map(|i| {
//!         let z = 1.0 - 2.0 * (i as f64 + 0.5) / 500.0; // a spiral over the sphere
//!         let a = i as f64 * 2.399_963;
//!         let r = (1.0 - z * z).sqrt();
//!         centre + soft * Vector3::new(r * a.cos(), r * a.sin(), z) * 0.5
//!     })
//!     .collect();
//!
//! let result = fit(points.as_slice(), EllipsoidModel::Full, &FitOptions::default()).unwrap();
//! assert!((result.ellipsoid.centre - centre).norm() < 1e-9);
//! assert!(result.rms < 1e-9);
//! // Unit radius: |W(x − c)| = 1. With the scale kept, |P(x − c)| ≈ 0.5 G·det(soft)^(1/3).
//! let m = result.ellipsoid.apply(&points[7]);
//! assert!((m.norm() - 1.0).abs() < 1e-9);
//! let field = result.ellipsoid.field_scale();
//! assert!((field - 0.5 * soft.determinant().cbrt()).abs() < 1e-9);
//! ```
//!
//! Weighted points (pose means weighted by their sample count), and a closure as the source:
//! ```
//! use ecompass_core::fit::ellipsoid::{fit, EllipsoidModel, FitOptions};
//! use ecompass_core::fit::source::from_fn;
//! use ecompass_core::Vector3;
//!
//! let poses: [(Vector3<f32>, f32); 6] = [
//!     (Vector3::new(1.02, 0.01, 0.0), 40.0),
//!     (Vector3::new(-0.98, 0.01, 0.0), 35.0),
//!     (Vector3::new(0.02, 1.01, 0.0), 50.0),
//!     (Vector3::new(0.02, -0.99, 0.0), 20.0),
//!     (Vector3::new(0.02, 0.01, 1.0), 60.0),
//!     (Vector3::new(0.02, 0.01, -1.0), 45.0),
//! ];
//! let options = FitOptions::least_squares();
//! let sphere = fit(poses.as_slice(), EllipsoidModel::Diagonal, &options).unwrap();
//! assert!((sphere.ellipsoid.centre - Vector3::new(0.02, 0.01, 0.0)).norm() < 1e-4);
//!
//! // The same points from a closure (e.g. a replayable log in flash).
//! let source = from_fn(|f: &mut dyn FnMut(&(Vector3<f32>, f32))| {
//!     for pose in &poses {
//!         f(pose)
//!     }
//! });
//! let again = fit(&source, EllipsoidModel::Diagonal, &options).unwrap();
//! assert_eq!(again.ellipsoid, sphere.ellipsoid);
//! ```

use crate::fit::coverage::Coverage;
use crate::fit::numeric::{eigen_ratio, LogHistogram};
use crate::fit::{Samples, Source};
use crate::{c, AccelCalibration, MagCalibration, Real};
use core::fmt;
use nalgebra::{Matrix3, SMatrix, SVector, SymmetricEigen, Vector3};

mod algebraic;
mod choice;
mod geometric;

use algebraic::{algebraic_pass, check_model, prepare, solve_algebraic, Prepared};
use geometric::{geometric_pass, refine, significance, Accepted, Geometry};

pub use algebraic::fit_algebraic;
pub use choice::{
    choose_model, fit_auto, AutoFit, ModelReason, DIAGONAL_MIN_RATIO, FULL_MIN_FRACTION,
    FULL_MIN_RATIO, FULL_USABLE_RATIO, REDUCED_RMS_RATIO, SPHERE_MAX_FRACTION, SPHERE_MAX_SPREAD,
    SPHERE_MIN_RATIO,
};
pub(crate) use choice::{fit_with_policy, ModelPolicy};

type M9<T> = SMatrix<T, 9, 9>;
/// Histogram of standardised residuals relative to the unit radius: 4 bins per octave over
/// `[2⁻³², 2⁸)`.
type Histogram<T> = LogHistogram<T, -32, { 1 + 4 * 40 }>;
type V9<T> = SVector<T, 9>;

// ---------------------------------------------------------------------------------------------
// Point sources
// ---------------------------------------------------------------------------------------------

/// A point with its weight, `(point, weight)`.
pub type Weighted<T> = (Vector3<T>, T);

/// A point as a fit reads it: its position and its weight. A bare vector weighs 1.
///
/// Weights are inverse variances up to a common factor (a pose mean of `k` samples has weight
/// `k`): the fits standardise each residual `r` to `r·√(w/w̄)` before rejection and the Huber
/// loss, so a noisier point is not rejected for being noisier. A point with a non-finite
/// coordinate or a non-finite or non-positive weight is skipped and counted in
/// [`EllipsoidFit::skipped`].
pub trait WeightedPoint<T> {
    /// The point and its weight.
    fn point(&self) -> (Vector3<T>, T);
}

impl<T: Real> WeightedPoint<T> for Vector3<T> {
    fn point(&self) -> (Vector3<T>, T) {
        (*self, T::one())
    }
}

impl<T: Real> WeightedPoint<T> for Weighted<T> {
    fn point(&self) -> (Vector3<T>, T) {
        *self
    }
}

/// A set of points that a fit may visit several times, in the same order each time: any
/// [`Source`] of [`WeightedPoint`]s (slices and arrays of vectors or of `(vector, weight)`,
/// [`mag_of`] a sample set, [`from_fn`](crate::fit::source::from_fn) a closure).
pub trait Points<T>: Source<Item: WeightedPoint<T>> {}

impl<T, P: Source + ?Sized> Points<T> for P where P::Item: WeightedPoint<T> {}

/// The magnetometer vectors of a [`Samples`] set, weight 1.
pub fn mag_of<T: Real, S: Samples<T> + ?Sized>(samples: &S) -> impl Points<T> + '_ {
    samples.map(|s| s.mag)
}

/// Calls `f(point, weight)` on every `stride`-th point (the first, then every `stride`-th
/// after it).
pub(super) fn visit<T, P: Points<T> + ?Sized>(
    points: &P,
    stride: usize,
    mut f: impl FnMut(Vector3<T>, T),
) {
    points.for_each_every(stride, |p| {
        let (x, w) = p.point();
        f(x, w)
    });
}

// ---------------------------------------------------------------------------------------------
// Public types
// ---------------------------------------------------------------------------------------------

/// Which ellipsoid family to fit, from most to fewest parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EllipsoidModel {
    /// Centre and a full symmetric W (9 parameters): hard iron and symmetric soft iron. Needs
    /// samples over most of the sphere.
    Full,
    /// Centre and a diagonal W (6): hard iron and per-axis scale, no cross-axis soft iron.
    Diagonal,
    /// Centre and one radius, `W = I/ρ` (4): the classic sphere fit, hard iron only.
    Sphere,
    /// For planar data (a level floor robot turning): a circle in the best plane of the data
    /// (3 parameters: the centre in the plane, `W = I/ρ`). The centre's component along the
    /// plane normal is *not determined* by the data and is set to the mean's (reported in
    /// [`EllipsoidFit::undetermined`]); ρ is the radius of the circle, the field component
    /// perpendicular to the rotation axis, not the field strength.
    Circle,
}

impl EllipsoidModel {
    /// Number of free parameters.
    pub const fn parameters(self) -> usize {
        match self {
            EllipsoidModel::Full => 9,
            EllipsoidModel::Diagonal => 6,
            EllipsoidModel::Sphere => 4,
            EllipsoidModel::Circle => 3,
        }
    }

    /// A short name: `full`, `diagonal`, `sphere` or `circle`.
    pub const fn name(self) -> &'static str {
        match self {
            EllipsoidModel::Full => "full",
            EllipsoidModel::Diagonal => "diagonal",
            EllipsoidModel::Sphere => "sphere",
            EllipsoidModel::Circle => "circle",
        }
    }
}

impl fmt::Display for EllipsoidModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let text = match self {
            EllipsoidModel::Full => "full ellipsoid (centre + symmetric matrix, 9 parameters)",
            EllipsoidModel::Diagonal => "axis-aligned ellipsoid (centre + diagonal, 6 parameters)",
            EllipsoidModel::Sphere => "sphere (centre + radius, 4 parameters)",
            EllipsoidModel::Circle => "circle in the data plane (3 parameters)",
        };
        f.write_str(text)
    }
}

/// An ellipsoid `|W·(x − c)| = 1`: `W` symmetric positive definite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipsoid<T> {
    /// `c`, in input units (the hard-iron offset `P0`).
    pub centre: Vector3<T>,
    /// `W`, symmetric positive definite, in 1/input units; `W·W` is the quadric matrix.
    pub matrix: Matrix3<T>,
}

impl<T: Real> Ellipsoid<T> {
    /// `W·(x − c)`: unit length on the surface.
    #[inline]
    pub fn apply(&self, x: &Vector3<T>) -> Vector3<T> {
        self.matrix * (x - self.centre)
    }

    /// The relative geometric residual `|W·(x − c)| − 1`.
    #[inline]
    pub fn residual(&self, x: &Vector3<T>) -> T {
        self.apply(x).norm() - T::one()
    }

    /// The quadric matrix `W·W`: the surface is `(x − c)ᵀ·W·W·(x − c) = 1`.
    pub fn quadric(&self) -> Matrix3<T> {
        self.matrix * self.matrix
    }

    /// `det(W)^(−1/3)`: the geometric mean of the semi-axes, in input units (the field
    /// strength, when the input is a magnetometer in a known unit).
    pub fn field_scale(&self) -> T {
        self.matrix.determinant().cbrt().recip()
    }

    /// `field_scale · W`: maps the surface onto a sphere of radius [`field_scale`] in input
    /// units (`det = 1`, volume preserving).
    ///
    /// [`field_scale`]: Self::field_scale
    pub fn scaled_matrix(&self) -> Matrix3<T> {
        self.matrix * self.field_scale()
    }

    /// The semi-axes (1/eigenvalues of W), ascending, in input units.
    pub fn radii(&self) -> Vector3<T> {
        let e = SymmetricEigen::new(self.matrix)
            .eigenvalues
            .map(|v| v.recip());
        let mut r = [e.x, e.y, e.z];
        r.sort_unstable_by(|a, b| a.partial_cmp(b).unwrap_or(core::cmp::Ordering::Equal));
        Vector3::from(r)
    }

    /// The magnetometer calibration `M = W·(R − c)`, unit field strength.
    pub fn mag_calibration(&self) -> MagCalibration<T> {
        MagCalibration::from_parts(&self.matrix, &self.centre)
    }

    /// The magnetometer calibration `M = field_scale·W·(R − c)`: |M| ≈ the field in input units.
    pub fn mag_calibration_scaled(&self) -> MagCalibration<T> {
        MagCalibration::from_parts(&self.scaled_matrix(), &self.centre)
    }

    /// The accelerometer calibration `A = W·R − W·c`: |A| ≈ 1 (g) on the fitted surface.
    pub fn accel_calibration(&self) -> AccelCalibration<T> {
        AccelCalibration::from_parts(&self.matrix, &-(self.matrix * self.centre))
    }
}

/// Tuning of [`fit`]. All thresholds are relative to the unit radius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions<T> {
    /// Algebraic refits with outlier rejection before the geometric refinement (default 2;
    /// each costs one pass, and one more pass estimates σ first when it is non-zero).
    pub rejection_passes: u8,
    /// Points with `|r| > reject·σ` are dropped (default 4).
    pub reject: T,
    /// Huber threshold in σ: the loss is linear beyond `huber·σ` (default 1.5).
    pub huber: T,
    /// Bound on the geometric refinement's passes (default 25).
    pub max_iterations: u8,
    /// Stop when the parameter step, in rough radii, is below this (default `max(1e-10, 100·ε)`).
    pub tolerance: T,
    /// Floor for σ, so exact data are not over-rejected (default `1000·ε`).
    pub min_sigma: T,
    /// How many times σ may be re-estimated at the solution and the refinement restarted
    /// (default 2).
    pub sigma_updates: u8,
    /// With more points than this, every k-th point (k = n / `subsample`) is used for the
    /// algebraic and rejection passes and the refinement, then one Newton step on all points
    /// gives the final estimate and statistics (default 20,000; 0: always all points).
    pub subsample: usize,
}

impl<T: Real> Default for FitOptions<T> {
    fn default() -> Self {
        let eps = T::default_epsilon();
        FitOptions {
            rejection_passes: 2,
            reject: c(4.0),
            huber: c(1.5),
            max_iterations: 25,
            tolerance: c::<T>(1e-10).max(eps * c(100.0)),
            min_sigma: eps * c(1000.0),
            sigma_updates: 2,
            subsample: 20_000,
        }
    }
}

impl<T: Real> FitOptions<T> {
    /// Plain (weighted) least squares on the geometric residual: no rejection, no Huber
    /// weights. For a few trusted points, such as accelerometer pose means.
    pub fn least_squares() -> Self {
        FitOptions {
            rejection_passes: 0,
            reject: c(1e30),
            huber: c(1e30),
            sigma_updates: 0,
            ..Self::default()
        }
    }
}

/// How well the data determine the parameters, at the solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conditioning<T> {
    /// Smallest over largest eigenvalue of the final normal matrix `JᵀΩJ` after Jacobi scaling
    /// (unit diagonal), over the model's free parameters: 1 for independent parameters, about
    /// 0.4 for a full ellipsoid on the whole sphere, towards 0 when parameters can trade off
    /// against each other (a partial sphere).
    pub ratio: T,
    /// Standard deviation of the centre, in input units, from the covariance `σ²·H⁻¹` (σ the
    /// robust residual scale, H the final normal matrix of the standardised residuals).
    pub centre_std: Vector3<T>,
    /// Largest standard deviation of an entry of W, relative to `det(W)^(1/3)`.
    pub matrix_std: T,
}

/// The result of [`fit`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EllipsoidFit<T> {
    /// The fitted ellipsoid, in input units.
    pub ellipsoid: Ellipsoid<T>,
    /// The model fitted.
    pub model: EllipsoidModel,
    /// Weighted RMS of the residual `|W(x − c)| − 1` over the points used (relative: 0.01 is 1%
    /// of the radius).
    pub rms: T,
    /// Robust residual scale `1.4826 · median |z|` over all valid points, `z = r·√(w/w̄)` the
    /// residual standardised by its weight (w̄ the mean weight; `z = r` for equal weights):
    /// relative to the radius, for a point of mean weight.
    pub sigma: T,
    /// Points used in the final pass.
    pub used: usize,
    /// Points rejected as outliers in the final pass.
    pub rejected: usize,
    /// Points skipped for a non-finite coordinate or a non-finite or non-positive weight.
    pub skipped: usize,
    /// Passes of the geometric refinement.
    pub iterations: u32,
    /// Whether the refinement stopped on a small step (not on the iteration bound).
    pub converged: bool,
    /// How well determined the parameters are.
    pub conditioning: Conditioning<T>,
    /// Coverage of the calibrated directions `W(x − c)` of the points used.
    pub coverage: Coverage<T>,
    /// For [`EllipsoidModel::Circle`]: the plane normal (unit), along which the centre is not
    /// determined by the data. `None` for the 3-D models.
    pub undetermined: Option<Vector3<T>>,
}

/// Why no trustworthy ellipsoid could be fitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EllipsoidError {
    /// Fewer valid points than the model has parameters.
    TooFewPoints {
        /// Valid (finite, positively weighted) points.
        valid: usize,
        /// Points needed.
        needed: usize,
    },
    /// All points are the same: to rounding, or to within their own noise (their rms distance
    /// from their mean is below [`MIN_SPAN`] residual σ, as in a still recording: they trace no
    /// surface).
    Identical,
    /// The points trace no surface, as for [`EllipsoidError::Identical`], but they reach far beyond
    /// their noise ([`SHORT_ARC_MIN_FRACTION`] of them at least [`SHORT_ARC_SPAN`] times it,
    /// the noise measured between consecutive points): they lie along a short arc of
    /// directions, too short for a surface to be fitted through their disturbances.
    ShortArc {
        /// Angular extent of the points' directions from the (untrustworthy) fitted centre,
        /// whole degrees (0-180).
        arc_deg: u16,
        /// Share of the sphere's coverage cells those directions fall in, whole percent.
        coverage_percent: u8,
    },
    /// The points lie on a line.
    Collinear,
    /// The points lie in a plane: a 3-D model cannot determine the centre along its normal
    /// (use [`EllipsoidModel::Circle`]).
    Planar,
    /// The fitted quadric is not an ellipsoid (not positive definite, or absurdly elongated).
    NotAnEllipsoid,
    /// The normal equations are singular or the solution is not finite.
    Singular,
}

/// Smallest spread of the points (rms distance from their mean) in units of the residual σ
/// (as a distance from the surface, in input units) for a fit to count as tracing a surface;
/// below it, [`EllipsoidError::Identical`] (or [`EllipsoidError::ShortArc`]).
pub const MIN_SPAN: f64 = 6.0;

/// Distance from the points' mean, in units of their noise (σ per axis, from consecutive
/// points), that [`SHORT_ARC_MIN_FRACTION`] of the points must exceed for a fit that traces no
/// surface to be a [`EllipsoidError::ShortArc`] rather than [`EllipsoidError::Identical`]. A Gaussian noise
/// cloud puts none of its points beyond 7 σ; the real still recordings in `tests/data`
/// (LSM303DLHC, glitches and all) reach 10 σ at most; BROAD trial 09's quasi-static samples
/// (a short arc) put 1.1 % beyond 15 σ.
pub const SHORT_ARC_SPAN: f64 = 15.0;

/// Share of the points that must lie [`SHORT_ARC_SPAN`] noise σ or more from their mean for a
/// [`EllipsoidError::ShortArc`]: a few spikes in a still recording make no arc.
pub const SHORT_ARC_MIN_FRACTION: f64 = 0.005;

impl fmt::Display for EllipsoidError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EllipsoidError::TooFewPoints { valid, needed } => {
                write!(f, "too few valid points: {valid}, need at least {needed}")
            }
            EllipsoidError::Identical => f.write_str(
                "the points trace no surface: they are all the same to within their scatter \
                 about any fitted surface (a sensor that was not turned, or turned through too \
                 short an arc of directions for its noise and disturbances: turn it through \
                 more orientations)",
            ),
            EllipsoidError::ShortArc {
                arc_deg,
                coverage_percent,
            } => write!(
                f,
                "the points trace no surface: their directions cover only a {arc_deg}° arc \
                 ({coverage_percent} % of the sphere), too short for their scatter about any \
                 fitted surface: turn the sensor through all orientations"
            ),
            EllipsoidError::Collinear => f.write_str("the points lie on a line"),
            EllipsoidError::Planar => f.write_str(
                "the points lie in a plane: the offset along its normal cannot be determined",
            ),
            EllipsoidError::NotAnEllipsoid => f.write_str("the fitted surface is not an ellipsoid"),
            EllipsoidError::Singular => {
                f.write_str("the fit is singular: the data do not determine the parameters")
            }
        }
    }
}

/// Why points trace no surface: [`EllipsoidError::ShortArc`] when at least
/// [`SHORT_ARC_MIN_FRACTION`] of them lie [`SHORT_ARC_SPAN`] times their noise or more from
/// their mean, else [`EllipsoidError::Identical`]. The noise is taken from consecutive points (σ per
/// axis = rms step / √6, steps above three times the rms left out, twice, so that the gaps of a
/// selection or a few spikes do not count): a still sensor's cloud stays within a few σ, a turn
/// reaches far beyond, and only the scatter about any surface (slow disturbances, errors that
/// change with the direction) stopped the fit. The arc is the angular diameter of the
/// directions `W(x − c)` of the failed fit (the direction farthest from their mean, then the
/// largest angle from it); `coverage` is its coverage fraction. `points` in their order; in the
/// rough `frame` their mean is 0.
fn no_surface<T: Real, P: Points<T> + ?Sized>(
    points: &P,
    frame: &Frame<T>,
    ellipsoid: &Ellipsoid<T>,
    coverage: T,
) -> EllipsoidError {
    // Mean squared step between consecutive valid points, steps above `clip` left out.
    let steps = |clip: T| {
        let (mut previous, mut sum, mut n) = (None::<Vector3<T>>, T::zero(), 0usize);
        visit(points, 1, |x, w| {
            if !valid_point(&x, w) {
                return;
            }
            let y = frame.map(&x);
            if let Some(p) = previous {
                let d2 = (y - p).norm_squared();
                if d2 <= clip {
                    sum += d2;
                    n += 1;
                }
            }
            previous = Some(y);
        });
        (n > 0).then(|| sum / c::<T>(n as f64))
    };
    let mut step2 = steps(T::max_value().unwrap_or(c(1e300)));
    for _ in 0..2 {
        step2 = step2.and_then(|m| steps(m * c(9.0)).or(Some(m)));
    }
    let Some(reach) = step2
        .map(|m| (m / c(6.0)).sqrt() * c(SHORT_ARC_SPAN))
        .filter(|r| r.is_finite())
    else {
        return EllipsoidError::Identical;
    };
    let (mut valid, mut far) = (0usize, 0usize);
    visit(points, 1, |x, w| {
        if valid_point(&x, w) {
            valid += 1;
            if frame.map(&x).norm() > reach {
                far += 1;
            }
        }
    });
    if (far as f64) < SHORT_ARC_MIN_FRACTION * valid as f64 || far < 3 {
        return EllipsoidError::Identical;
    }
    let unit = |x: &Vector3<T>| {
        let d = ellipsoid.apply(x);
        let n = d.norm();
        (n.is_finite() && n > T::zero()).then(|| d / n)
    };
    let mut mean = Vector3::zeros();
    visit(points, 1, |x, w| {
        if let Some(u) = unit(&x).filter(|_| valid_point(&x, w)) {
            mean += u;
        }
    });
    if !(mean.norm() > T::zero()) {
        return EllipsoidError::Identical;
    }
    let farthest_from = |from: &Vector3<T>| {
        let (mut best, mut cos) = (*from, T::one());
        visit(points, 1, |x, w| {
            if let Some(u) = unit(&x).filter(|_| valid_point(&x, w)) {
                let k = u.dot(from);
                if k < cos {
                    (best, cos) = (u, k);
                }
            }
        });
        (best, cos.max(-T::one()).acos())
    };
    let (edge, _) = farthest_from(&mean.normalize());
    let (_, arc) = farthest_from(&edge);
    let to_f64 = |v: T| v.to_subset().filter(|v: &f64| v.is_finite()).unwrap_or(0.0);
    EllipsoidError::ShortArc {
        // Rounded to the nearest (no_std has no `f64::round`; both are non-negative).
        arc_deg: (to_f64(arc).to_degrees() + 0.5).clamp(0.0, 180.0) as u16,
        coverage_percent: (to_f64(coverage) * 100.0 + 0.5).clamp(0.0, 100.0) as u8,
    }
}

// ---------------------------------------------------------------------------------------------
// Small numeric helpers
// ---------------------------------------------------------------------------------------------

/// The symmetric positive-definite square root of a symmetric positive-definite matrix, by
/// symmetric eigen-decomposition (`Q·diag(√λ)·Qᵀ`); `m` is symmetrised first. `None` if an
/// eigenvalue is not positive or not finite.
///
/// Accuracy: the eigen-decomposition is backward stable, so the result's relative error is
/// about `ε·κ(m)^(1/2)`.
pub fn symmetric_sqrt<T: Real>(m: &Matrix3<T>) -> Option<Matrix3<T>> {
    let sym = (m + m.transpose()) * c::<T>(0.5);
    let eigen = SymmetricEigen::new(sym);
    let values = eigen.eigenvalues;
    if !values.iter().all(|v| v.is_finite() && *v > T::zero()) {
        return None;
    }
    let q = eigen.eigenvectors;
    let root = q * Matrix3::from_diagonal(&values.map(|v| v.sqrt())) * q.transpose();
    let root = (root + root.transpose()) * c::<T>(0.5);
    root.iter().all(|v| v.is_finite()).then_some(root)
}

#[inline]
fn valid_point<T: Real>(x: &Vector3<T>, w: T) -> bool {
    w.is_finite() && w > T::zero() && x.x.is_finite() && x.y.is_finite() && x.z.is_finite()
}

fn finite9<T: Real>(v: &V9<T>) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// `y = (x − centre) / scale`, and the mean weight that standardises residuals.
#[derive(Debug, Clone, Copy)]
struct Frame<T> {
    centre: Vector3<T>,
    scale: T,
    inv_scale: T,
    mean_weight: T,
    inv_mean_weight: T,
}

impl<T: Real> Frame<T> {
    #[inline]
    fn map(&self, x: &Vector3<T>) -> Vector3<T> {
        (x - self.centre) * self.inv_scale
    }

    /// `√(w / w̄)`: a residual times this has the same variance for every point when weights
    /// are inverse variances (exactly 1, without a square root, for the mean weight).
    #[inline]
    fn standardise(&self, weight: T) -> T {
        if weight == self.mean_weight {
            T::one()
        } else {
            (weight * self.inv_mean_weight).sqrt()
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Model subspaces and the damped solve
// ---------------------------------------------------------------------------------------------

/// Where a 9-parameter vector keeps its three blocks of three, and which comes first among the
/// columns of a model's basis.
#[derive(Debug, Clone, Copy)]
struct Layout {
    /// First index of the diagonal of the matrix (quadric `A` or `W`).
    diagonal: usize,
    /// First index of the linear part (quadric `b` or the centre `c`).
    linear: usize,
    /// The linear columns before the matrix columns.
    linear_first: bool,
}

impl Layout {
    /// The quadric coefficients `[A00, A11, A22, A01, A02, A12, b0, b1, b2]`, matrix columns
    /// first.
    const QUADRIC: Layout = Layout {
        diagonal: 0,
        linear: 6,
        linear_first: false,
    };
    /// The geometric parameters `[c0, c1, c2, W00, W11, W22, W01, W02, W12]`, centre columns
    /// first.
    const GEOMETRIC: Layout = Layout {
        diagonal: 3,
        linear: 0,
        linear_first: true,
    };
}

/// Columns spanning the model's subset of a parameter vector laid out as `layout` says (first
/// `k` columns used, the rest zero): all nine for [`EllipsoidModel::Full`]; the diagonal and
/// the linear part for `Diagonal`; the trace direction (equal diagonal) and the linear part for
/// `Sphere`; for `Circle` the trace and the linear part along `axes` columns 2 and 1 (the data
/// plane; column 0 is its normal). The entries are exact copies of 0, 1 and `axes`, so the
/// basis is the same, bit for bit, however it is assembled; its column order is part of the
/// result (it orders the projected normal matrix).
fn model_basis<T: Real>(
    model: EllipsoidModel,
    axes: &Matrix3<T>,
    layout: Layout,
) -> (M9<T>, usize) {
    if model == EllipsoidModel::Full {
        return (M9::identity(), 9);
    }
    let e = |i: usize| V9::<T>::ith(i, T::one());
    let mut trace = V9::zeros();
    trace.fixed_rows_mut::<3>(layout.diagonal).fill(T::one());
    let linear = |v: Vector3<T>| {
        let mut out = V9::zeros();
        out.fixed_rows_mut::<3>(layout.linear).copy_from(&v);
        out
    };
    // At most three columns of each kind.
    let none = (V9::zeros(), 0usize);
    let (quadratic, linear) = match model {
        EllipsoidModel::Diagonal => (
            (
                [
                    e(layout.diagonal),
                    e(layout.diagonal + 1),
                    e(layout.diagonal + 2),
                ],
                3,
            ),
            (
                [e(layout.linear), e(layout.linear + 1), e(layout.linear + 2)],
                3,
            ),
        ),
        EllipsoidModel::Sphere => (
            ([trace, none.0, none.0], 1),
            (
                [e(layout.linear), e(layout.linear + 1), e(layout.linear + 2)],
                3,
            ),
        ),
        // Circle (Full returned above).
        _ => (
            ([trace, none.0, none.0], 1),
            (
                [
                    linear(axes.column(2).into_owned()),
                    linear(axes.column(1).into_owned()),
                    none.0,
                ],
                2,
            ),
        ),
    };
    let (first, second) = if layout.linear_first {
        (linear, quadratic)
    } else {
        (quadratic, linear)
    };
    let mut b = M9::zeros();
    let columns = first
        .0
        .iter()
        .take(first.1)
        .chain(second.0.iter().take(second.1));
    let mut k = 0;
    for (j, column) in columns.enumerate() {
        b.set_column(j, column);
        k = j + 1;
    }
    (b, k)
}

/// A normal matrix projected onto a model subspace and Jacobi-scaled, decomposed once so that
/// damped solves `(S + λI)⁻¹` cost no further factorisation.
struct Projected<T> {
    basis: M9<T>,
    /// `D = diag(H_B)^(−1/2)` (1 on unused parameters).
    scale: V9<T>,
    /// Eigen-decomposition of `S = D·H_B·D` (identity block on unused parameters).
    values: V9<T>,
    vectors: M9<T>,
    /// `D·Bᵀ·g`.
    rhs: V9<T>,
}

impl<T: Real> Projected<T> {
    /// Fails ([`EllipsoidError::Singular`]) when a used parameter has no information or the scaled
    /// matrix's eigenvalue ratio is below `100·ε` (or not finite).
    fn new(h: &M9<T>, g: &V9<T>, basis: &M9<T>, k: usize) -> Result<Self, EllipsoidError> {
        let mut hb = basis.transpose() * h * basis;
        let gb = basis.transpose() * g;
        let mut scale = V9::from_element(T::one());
        for (i, s) in scale.iter_mut().enumerate() {
            if i >= k {
                continue;
            }
            let d = hb.get((i, i)).copied().unwrap_or(T::zero());
            if !(d.is_finite() && d > T::zero()) {
                return Err(EllipsoidError::Singular);
            }
            *s = d.sqrt().recip();
        }
        for i in k..9 {
            if let Some(v) = hb.get_mut((i, i)) {
                *v = T::one();
            }
        }
        let sm = hb.component_mul(&(scale * scale.transpose()));
        let sm = (sm + sm.transpose()) * c::<T>(0.5);
        if !sm.iter().all(|v| v.is_finite()) {
            return Err(EllipsoidError::Singular);
        }
        let eigen = SymmetricEigen::new(sm);
        let (lo, hi) = (eigen.eigenvalues.min(), eigen.eigenvalues.max());
        if !(lo > hi * T::default_epsilon() * c(100.0)) {
            return Err(EllipsoidError::Singular);
        }
        Ok(Projected {
            basis: *basis,
            scale,
            values: eigen.eigenvalues,
            vectors: eigen.eigenvectors,
            rhs: gb.component_mul(&scale),
        })
    }

    /// `B·(H_B + λ·diag(H_B))⁻¹·Bᵀ·g`: the full parameter vector of the damped solution.
    fn solve(&self, damping: T) -> V9<T> {
        let t = self.vectors.transpose() * self.rhs;
        let t = t.zip_map(&self.values, |a, l| a / (l + damping));
        self.basis * (self.vectors * t).component_mul(&self.scale)
    }

    /// `δᵀ·H_B·δ` for the damped step `δ` of [`solve`](Self::solve): the drop of the weighted
    /// sum of squares the linear model predicts.
    fn predicted(&self, damping: T) -> T {
        let t = self.vectors.transpose() * self.rhs;
        t.iter()
            .zip(self.values.iter())
            .fold(T::zero(), |acc, (&a, &l)| {
                let s = a / (l + damping);
                acc + l * s * s
            })
    }

    /// λmin/λmax of the scaled matrix.
    fn ratio(&self) -> T {
        // `new` established 0 < λmin ≤ λmax, so this is λmin/λmax exactly.
        eigen_ratio(&self.values)
    }

    /// `B·(H_B)⁻¹·Bᵀ`.
    fn covariance(&self) -> M9<T> {
        let inv = self.vectors
            * M9::from_diagonal(&self.values.map(|l| l.recip()))
            * self.vectors.transpose();
        let d = M9::from_diagonal(&self.scale);
        self.basis * d * inv * d * self.basis.transpose()
    }
}

/// Ellipsoid parameters in the rough frame `y`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Params<T> {
    centre: Vector3<T>,
    w: Matrix3<T>,
}

impl<T: Real> Params<T> {
    fn unit_sphere() -> Self {
        Params {
            centre: Vector3::zeros(),
            w: Matrix3::identity(),
        }
    }

    fn to_vector(self) -> V9<T> {
        let (c, w) = (self.centre, self.w);
        V9::from([c.x, c.y, c.z, w.m11, w.m22, w.m33, w.m12, w.m13, w.m23])
    }

    fn from_vector(v: &V9<T>) -> Self {
        let [c0, c1, c2, w00, w11, w22, w01, w02, w12]: [T; 9] = (*v).into();
        Params {
            centre: Vector3::new(c0, c1, c2),
            w: Matrix3::new(w00, w01, w02, w01, w11, w12, w02, w12, w22),
        }
    }

    #[inline]
    fn residual(&self, y: &Vector3<T>) -> T {
        (self.w * (y - self.centre)).norm() - T::one()
    }
}

// ---------------------------------------------------------------------------------------------
// The fit
// ---------------------------------------------------------------------------------------------

/// Fits `model` to `points` with outlier rejection and geometric refinement (see the
/// [module documentation](self) for the algorithm and its cost).
///
/// # Errors
/// [`EllipsoidError::TooFewPoints`] (fewer valid points than parameters), [`EllipsoidError::Identical`],
/// [`EllipsoidError::Collinear`], [`EllipsoidError::Planar`] (for the 3-D models; use
/// [`EllipsoidModel::Circle`]), [`EllipsoidError::NotAnEllipsoid`], [`EllipsoidError::Singular`]. Never a
/// non-finite or non-positive-definite result.
pub fn fit<T: Real, P: Points<T> + ?Sized>(
    points: &P,
    model: EllipsoidModel,
    options: &FitOptions<T>,
) -> Result<EllipsoidFit<T>, EllipsoidError> {
    let prepared = prepare(points, false, options.subsample)?;
    fit_prepared(points, &prepared, model, options)
}

fn to_input_units<T: Real>(
    frame: &Frame<T>,
    params: &Params<T>,
) -> Result<Ellipsoid<T>, EllipsoidError> {
    let centre = frame.centre + params.centre * frame.scale;
    let mut w = params.w * frame.inv_scale;
    // |W d| depends only on W·W: restore the positive-definite root if a sign flipped.
    if SymmetricEigen::new(w)
        .eigenvalues
        .iter()
        .any(|l| !(*l > T::zero()))
    {
        w = symmetric_sqrt(&(w * w)).ok_or(EllipsoidError::NotAnEllipsoid)?;
    }
    let finite = centre.iter().chain(w.iter()).all(|v| v.is_finite());
    if !finite || !(w.determinant() > T::zero()) {
        return Err(EllipsoidError::Singular);
    }
    Ok(Ellipsoid { centre, matrix: w })
}

fn fit_prepared<T: Real, P: Points<T> + ?Sized>(
    points: &P,
    prepared: &Prepared<T>,
    model: EllipsoidModel,
    options: &FitOptions<T>,
) -> Result<EllipsoidFit<T>, EllipsoidError> {
    check_model(prepared, model)?;
    let stride = prepared.stride;
    let view = &points.step_by(stride);
    let frame = &prepared.frame;
    let axes = &prepared.axes;
    let floor = options.min_sigma.max(T::zero());

    // Step 2: algebraic fit (falling back to a sphere, then the rough sphere, as the reference
    // for the first rejection pass only).
    let first = solve_algebraic(
        &prepared.normal,
        &prepared.rhs,
        prepared.weight,
        model,
        axes,
    );
    let mut model_ok = first.is_ok();
    let (mut current, rms) = first
        .or_else(|_| {
            solve_algebraic(
                &prepared.normal,
                &prepared.rhs,
                prepared.weight,
                EllipsoidModel::Sphere,
                axes,
            )
        })
        .unwrap_or_else(|_| (Params::unit_sphere(), c(1e30)));

    // Step 3: rejection passes. The first threshold comes from the (non-robust) RMS of the
    // algebraic fit; each pass's histogram gives σ for the next (and for step 4).
    let big: T = c(1e30);
    let mut sigma = big;
    if options.rejection_passes > 0 {
        sigma = rms.max(floor);
        for _ in 0..options.rejection_passes {
            let (h, g, weight, hist) =
                algebraic_pass(view, frame, &current, options.reject * sigma);
            if let Some(s) = hist.sigma(floor) {
                sigma = sigma.min(s);
            }
            match solve_algebraic(&h, &g, weight, model, axes) {
                Ok((p, _)) => {
                    current = p;
                    model_ok = true;
                }
                Err(_) => break,
            }
        }
    }
    if !model_ok {
        return Err(EllipsoidError::NotAnEllipsoid);
    }

    // Step 4: Levenberg-Marquardt with truncated Huber weights at a fixed σ, σ refreshed at
    // the solution; on the subsample, then one Newton step on all points.
    let (basis, k) = model_basis(model, axes, Layout::GEOMETRIC);
    let geometry = Geometry {
        frame,
        basis: &basis,
        k,
        floor,
    };
    let mut refined = refine(view, &geometry, current, sigma, options)?;
    let (state, params) = if stride > 1 {
        let sigma = refined.sigma;
        let pass = geometric_pass(
            points,
            frame,
            &refined.state.params,
            options.huber * sigma,
            options.reject * sigma,
        );
        let projected = Projected::new(&pass.h, &pass.g, &basis, k)?;
        let step = -projected.solve(T::zero());
        refined.iterations += 1;
        // A consistent start (the subsample's solution, off by about √(stride) standard
        // errors) and one Newton step give the efficient estimate; if the step is far larger
        // than that, iterate on all points instead.
        let significance = significance(&pass, &projected, T::zero(), sigma, floor);
        let expected = c::<T>((25 * k * stride) as f64);
        if finite9(&step) && significance <= expected {
            let params = Params::from_vector(&(refined.state.params.to_vector() + step));
            let state = Accepted {
                params: refined.state.params,
                pass,
                projected,
            };
            (state, params)
        } else {
            let more = refine(points, &geometry, refined.state.params, sigma, options)?;
            refined.iterations += more.iterations;
            refined.converged = more.converged;
            let params = more.state.params;
            (more.state, params)
        }
    } else {
        let params = refined.state.params;
        (refined.state, params)
    };
    let (iterations, converged, sigma) = (refined.iterations, refined.converged, refined.sigma);

    let ellipsoid = to_input_units(frame, &params)?;
    let pass = &state.pass;
    if pass.used < k || !(pass.sum_w > T::zero()) {
        return Err(EllipsoidError::TooFewPoints {
            valid: pass.used,
            needed: k,
        });
    }
    let rms = (pass.sum_r2 / pass.sum_w).sqrt();
    let final_sigma = pass.hist.sigma(floor).unwrap_or(sigma);
    // The residual scale as a distance from the surface (σ times the rms local radius); in
    // the rough frame the points' rms distance from their mean is 1.
    let mean_grad2 = pass.sum_grad2 / c::<T>(pass.used as f64);
    if final_sigma * c(MIN_SPAN) > mean_grad2.sqrt() {
        let coverage = pass.coverage.fraction();
        return Err(no_surface(points, frame, &ellipsoid, coverage));
    }
    let cov = state.projected.covariance() * (final_sigma * final_sigma);
    let diag = cov.diagonal().map(|v| v.max(T::zero()).sqrt());
    let centre_std: Vector3<T> = diag.fixed_rows::<3>(0).into_owned() * frame.scale;
    let w_scale = params.w.determinant().abs().cbrt();
    let matrix_std = diag.iter().skip(3).fold(T::zero(), |m, &v| m.max(v)) / w_scale;
    let conditioning = Conditioning {
        ratio: state.projected.ratio(),
        centre_std,
        matrix_std,
    };
    let all_finite = rms.is_finite()
        && final_sigma.is_finite()
        && conditioning.ratio.is_finite()
        && centre_std.iter().all(|v| v.is_finite())
        && matrix_std.is_finite();
    if !all_finite {
        return Err(EllipsoidError::Singular);
    }
    let undetermined = (model == EllipsoidModel::Circle).then(|| axes.column(0).into_owned());
    Ok(EllipsoidFit {
        ellipsoid,
        model,
        rms,
        sigma: final_sigma,
        used: pass.used,
        rejected: pass.rejected,
        skipped: prepared.skipped,
        iterations,
        converged,
        conditioning,
        coverage: pass.coverage,
        undetermined,
    })
}
