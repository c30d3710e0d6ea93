//! The rotation between the magnetometer and the accelerometer, from the constant dip angle.
//!
//! An ellipsoid fit of the magnetometer gives a hard iron `c` and a symmetric `W` with
//! `|W·(R − c)| = 1`; it fixes the magnetometer's `P` only up to a rotation. The rotation `Q` from
//! the corrected magnetometer frame into the accelerometer (body) frame (seed eq. 8, `Mm`) is
//! recovered here from the one thing every orientation shares: the angle between gravity and the
//! field, the dip δ. For calibrated accelerometer vectors `aᵢ` and corrected magnetometer vectors
//! `mᵢ`,
//!
//! ```text
//! rᵢ(Q, s) = âᵢ·(Q·m̂ᵢ) − s,     s = sin δ,     â = a/|a|, m̂ = m/|m|
//! ```
//!
//! is zero for the true `Q` and δ. The final magnetometer calibration is `P = s·Q·W`
//! ([`Misalignment::mag_calibration`]). Without this step a 2° misalignment costs 2-3° of
//! heading.
//!
//! ## Algorithm ([`fit_misalignment`])
//! 1. **Linear start** (one pass). `âᵀQm̂` is linear in the nine entries of `Q`: with
//!    `φ = [vec(â·m̂ᵀ), −1]`, `φ·[vec Q, s] = rᵢ`. The pass accumulates the weighted 10×10 normal
//!    matrix `N = Σ wᵢφᵢφᵢᵀ` (as 36 + 9 + 1 fixed sums: `vec(â m̂ᵀ) = m̂ ⊗ â`, so the 9×9 block
//!    needs only the products of the symmetric parts of `ââᵀ` and `m̂m̂ᵀ`). The eigenvector of its
//!    smallest eigenvalue, reshaped, is `λ·Q` up to noise; its sign is fixed by `det > 0` and it is
//!    projected onto SO(3) by SVD (nearest rotation). Because `N` is the least-squares cost as a
//!    quadratic form, the start is whichever of that rotation and the identity costs less (the
//!    linear estimate is meaningless when coverage is poor; the identity is then as good a start as
//!    any, and step 3 rejects the data anyway). A start needs no more than
//!    [`MisalignmentOptions::max_samples_per_iteration`] pairs: after that many the pass takes every second
//!    pair, then every fourth, ….
//! 2. **Robust Gauss-Newton** on four parameters: a rotation vector θ (left update
//!    `Q ← exp([θ]×)·Q`) and `s`. The Jacobian of `rᵢ` is `[(Q m̂ᵢ) × âᵢ, −1]`; each pass
//!    accumulates the fixed 4×4 normal equations with iteratively re-weighted robust weights
//!    (Huber or Tukey, [`Loss`]) on the residual scaled by a robust σ = 1.4826 · median |r|. The
//!    median comes from a logarithmic histogram of |r| (104 bins, four per octave from 6·10⁻⁸ to
//!    4, interpolated; a few per cent) filled during the previous pass, so no residual is stored.
//!    The first iteration uses Huber with σ = the RMS residual of the start, the second Huber with
//!    the histogram σ, later ones the chosen loss; σ is frozen once the steps fall below 10⁻³ rad
//!    so that the re-weighting converges (by about 5× per iteration). Solved by Cholesky
//!    (checked). The iterations visit every k-th pair, k = ⌈n / `max_samples_per_iteration`⌉
//!    (k = 1 up to 20 000 pairs by default); after convergence one more Gauss-Newton step on all
//!    pairs gives the result and its statistics.
//! 3. **Observability**. The rotation is observable only when the samples span enough
//!    orientations: for a turn on a table every `J_θ = (Q m̂) × â` is horizontal, and a rotation
//!    about the vertical changes no residual. Each pass computes the Schur complement
//!    `S = H_θθ − h·hᵀ/H_ss` of the 4×4 and the ratio
//!    `observability = 3·λ_min(S) / trace(H_θθ)` ∈ [0, 1] (1 for directions spread evenly over
//!    the sphere, 0 for a planar motion). Below [`MisalignmentOptions::min_observability`] the fit returns
//!    [`MisalignmentError::Unobservable`], never a rotation. A field within 6° of vertical
//!    (mean cos² δ < 0.01) makes every `J_θ` vanish: [`MisalignmentError::FieldNearVertical`].
//!
//! ## Bounds
//! - Passes over the data: at most `2 + max_iterations` (default 22); typically 5-7. Per pair
//!   and pass one square root, one division and about 80 multiply-adds; no transcendental
//!   function.
//! - Cost: 300 000 pairs in `f32` take about 13 ms on a (busy) host core in release (the linear
//!   pass and the final step on every pair, the iterations on 20 000).
//! - Memory: fixed, about 170 floats of sums and histogram plus the 10×10 eigen-decomposition,
//!   on the stack; no heap.
//! - Sums are accumulated in blocks of 256 samples and then added to a running total, so the
//!   rounding error of a sum grows like `(256 + n/256)·ε` rather than `n·ε`; `f32` works for a few
//!   hundred thousand samples.
//! - [`Misalignment::rotation_std`] is the Gauss-Newton standard error of the rotation (worst
//!   axis), assuming independent residuals; hand-motion residuals are correlated in time, so take
//!   it as a lower bound.

//! ## Weights
//! Only still samples carry the dip reliably: a hand-held linear acceleration tilts `a`. Each
//! pair carries a weight ≥ 0: from the caller (e.g. a stillness detector), or
//! [`gravity_weight`], a biweight of `| |a| − 1 g |` ([`GravityWeighted`], [`Corrected`]).
//! Pairs with a non-finite or zero vector, or a non-finite, zero or negative weight, are skipped.

use crate::fit::numeric::{eigen_ratio, LogHistogram};
use crate::fit::{procrustes, Samples, Source};
use crate::{c, degrees, AccelCalibration, MagCalibration, Real};
use nalgebra::{
    Cholesky, Matrix3, Matrix4, Matrix6, Rotation3, SMatrix, SVector, SymmetricEigen,
    UnitQuaternion, Vector3, Vector4, Vector6,
};

/// One `(a, m, w)` triple of the dip fit: see [`Pairs`].
pub type Pair<T> = (Vector3<T>, Vector3<T>, T);

/// A set of (accelerometer, magnetometer, weight) triples that a fit may visit more than once,
/// in the same order each time: any [`Source`] of `(a, m, w)`.
///
/// `a` is the calibrated, gravity-positive accelerometer vector (in g), `m` the magnetometer
/// vector after the ellipsoid correction `W·(R − c)` (any scale), `w ≥ 0` the weight.
/// Slices and arrays of `(a, m, w)` tuples are pairs; [`GravityWeighted`] and [`Corrected`]
/// adapt a [`Samples`] set, [`from_fn`](crate::fit::source::from_fn) a closure.
pub trait Pairs<T>: Source<Item = Pair<T>> {
    /// Calls `f(a, m, w)` for every pair, in order.
    fn for_each_pair<F: FnMut(&Vector3<T>, &Vector3<T>, T)>(&self, mut f: F)
    where
        T: Copy,
    {
        self.for_each(|(a, m, w)| f(a, m, *w));
    }

    /// Calls `f(a, m, w)` for pairs 0, `stride`, 2·`stride`, … (`stride` ≥ 1), skipping as
    /// cheaply as the source can ([`Source::for_each_every`]).
    fn for_each_pair_every<F: FnMut(&Vector3<T>, &Vector3<T>, T)>(&self, stride: usize, mut f: F)
    where
        T: Copy,
    {
        self.for_each_every(stride, |(a, m, w)| f(a, m, *w));
    }
}

impl<T, P: Source<Item = Pair<T>> + ?Sized> Pairs<T> for P {}

/// The default stillness weight of a calibrated accelerometer vector (in g): a biweight of the
/// deviation of its norm from 1 g,
/// `w = (1 − (e/tolerance)²)²` for `e = | |a| − 1 | < tolerance`, else 0.
///
/// 1 for a still sample, ½ at `e ≈ 0.54·tolerance`, 0 beyond the tolerance (and for non-finite
/// input). It cannot see a linear acceleration perpendicular to gravity (that changes |a| only
/// to second order); a stillness detector on the local variance does better where available.
pub fn gravity_weight<T: Real>(accel: &Vector3<T>, tolerance: T) -> T {
    let e = (accel.norm_squared().fast_sqrt() - T::one()).abs() / tolerance;
    if e.is_finite() && e < T::one() {
        let u = T::one() - e * e;
        u * u
    } else {
        T::zero()
    }
}

/// The tolerance of [`gravity_weight`] used by [`GravityWeighted::new`] and [`Corrected::new`]:
/// 0.05 g.
pub const DEFAULT_GRAVITY_TOLERANCE: f64 = 0.05;

/// A [`Samples`] set whose `accel` is already calibrated (g) and whose `mag` is already
/// ellipsoid-corrected, weighted by [`gravity_weight`].
#[derive(Debug, Clone, Copy)]
pub struct GravityWeighted<'a, S: ?Sized, T> {
    /// The samples.
    pub samples: &'a S,
    /// Tolerance on `| |a| − 1 g |`, in g.
    pub tolerance: T,
}

impl<'a, S: ?Sized, T: Real> GravityWeighted<'a, S, T> {
    /// Weights `samples` with the default tolerance ([`DEFAULT_GRAVITY_TOLERANCE`]).
    pub fn new(samples: &'a S) -> Self {
        Self {
            samples,
            tolerance: c(DEFAULT_GRAVITY_TOLERANCE),
        }
    }
}

impl<S: Samples<T> + ?Sized, T: Real> Source for GravityWeighted<'_, S, T> {
    type Item = Pair<T>;

    fn for_each<F: FnMut(&Self::Item)>(&self, f: F) {
        self.for_each_every(1, f);
    }

    fn for_each_every<F: FnMut(&Self::Item)>(&self, stride: usize, mut f: F) {
        let tolerance = self.tolerance;
        self.samples.for_each_every(stride, |s| {
            f(&(s.accel, s.mag, gravity_weight(&s.accel, tolerance)));
        });
    }
}

/// Raw [`Samples`] with the accelerometer calibration and the ellipsoid correction applied on
/// the fly (`a = P_a·R_a + P0_a`, `m = W·(R_m − c)` as a [`MagCalibration`]), weighted by
/// [`gravity_weight`]. Nothing is stored.
#[derive(Debug, Clone, Copy)]
pub struct Corrected<'a, S: ?Sized, T> {
    /// The raw samples.
    pub samples: &'a S,
    /// The accelerometer calibration.
    pub accel: AccelCalibration<T>,
    /// The ellipsoid correction of the magnetometer (`P = W`, `P0 = c`).
    pub mag: MagCalibration<T>,
    /// Tolerance on `| |a| − 1 g |`, in g.
    pub tolerance: T,
}

impl<'a, S: ?Sized, T: Real> Corrected<'a, S, T> {
    /// Corrects `samples` with both calibrations, default tolerance
    /// ([`DEFAULT_GRAVITY_TOLERANCE`]).
    pub fn new(samples: &'a S, accel: AccelCalibration<T>, mag: MagCalibration<T>) -> Self {
        Self {
            samples,
            accel,
            mag,
            tolerance: c(DEFAULT_GRAVITY_TOLERANCE),
        }
    }
}

impl<S: Samples<T> + ?Sized, T: Real> Source for Corrected<'_, S, T> {
    type Item = Pair<T>;

    fn for_each<F: FnMut(&Self::Item)>(&self, f: F) {
        self.for_each_every(1, f);
    }

    fn for_each_every<F: FnMut(&Self::Item)>(&self, stride: usize, mut f: F) {
        self.samples.for_each_every(stride, |s| {
            let a = self.accel.apply(&s.accel);
            let m = self.mag.apply(&s.mag);
            f(&(a, m, gravity_weight(&a, self.tolerance)));
        });
    }
}

/// The robust loss of the Gauss-Newton refinement; the tuning constant is in units of the
/// robust residual scale σ (1.4826 · median |r|).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Loss<T> {
    /// Plain least squares (no down-weighting; for comparison).
    LeastSquares,
    /// Huber: weight 1 up to `k·σ`, then `k·σ/|r|`. Convex; 1.345 is the usual constant.
    Huber(T),
    /// Tukey's biweight: weight `(1 − (r/(c·σ))²)²` up to `c·σ`, 0 beyond, so gross outliers
    /// (a magnet nearby, a wrong dip) get no weight at all. 4.685 is the usual constant.
    Tukey(T),
}

/// MisalignmentOptions of [`fit_misalignment`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MisalignmentOptions<T> {
    /// The robust loss; default `Tukey(4.685)` (after two Huber warm-up iterations).
    pub loss: Loss<T>,
    /// Maximum Gauss-Newton iterations before the final step on all pairs (one pass each);
    /// default 20.
    pub max_iterations: u32,
    /// Convergence: the last step rotated `Q` by less than this and moved `sin δ` by less than
    /// this (radians); default `max(1e-5, 100·ε)` (0.0006°; the re-weighted iterations contract
    /// by about 5× per step, so the remaining error is a quarter of the last step).
    pub tolerance: T,
    /// Minimum [`Misalignment::observability`]; default 0.05.
    pub min_observability: T,
    /// Minimum number of pairs with a positive weight; default 16.
    pub min_samples: usize,
    /// The iterations use every k-th pair, k chosen so that at most this many are visited
    /// per iteration, then one last Gauss-Newton step uses them all; default 20 000 (so data
    /// sets up to that size are used whole in every pass).
    pub max_samples_per_iteration: usize,
}

impl<T: Real> Default for MisalignmentOptions<T> {
    fn default() -> Self {
        let eps100 = T::default_epsilon() * c(100.0);
        let tolerance = c::<T>(1e-5).max(eps100);
        Self {
            loss: Loss::Tukey(c(4.685)),
            max_iterations: 20,
            tolerance,
            min_observability: c(0.05),
            min_samples: 16,
            max_samples_per_iteration: 20_000,
        }
    }
}

/// Where the Gauss-Newton iterations started.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// The linear (10×10 eigenvector) estimate projected onto SO(3).
    Linear,
    /// The identity (the linear estimate fitted the data worse).
    Identity,
}

/// The magnetometer-to-accelerometer misalignment found by [`fit_misalignment`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Misalignment<T> {
    /// `Q`: the rotation that maps corrected magnetometer vectors into the accelerometer frame,
    /// `M = Q·W·(R − c)`.
    pub rotation: Matrix3<T>,
    /// The angle of `Q`, radians in [0, π].
    pub angle: T,
    /// The unit axis of `Q` (zero when `angle` is 0).
    pub axis: Vector3<T>,
    /// The dip δ (inclination) in radians, positive when the field points down.
    pub dip: T,
    /// Spread of the dip over the used samples: weighted RMS of the residual, in radians of dip
    /// (`RMS(r)/cos δ`, weights = sample weight × robust weight).
    pub dip_spread: T,
    /// Robust σ of the residual in radians of dip (1.4826 · median |r| / cos δ).
    pub robust_scale: T,
    /// Fraction of the sample weight whose residual is beyond 4 robust σ (outliers).
    pub outlier_fraction: T,
    /// Number of pairs with finite, non-zero vectors and a positive weight (all of them, also
    /// when the iterations used a subset).
    pub samples_used: usize,
    /// Sum of their weights.
    pub weight: T,
    /// `3·λ_min(S)/trace(H_θθ)` in [0, 1]: how evenly the samples constrain the three rotation
    /// axes (1 ideal, 0 for a planar motion). See the module documentation.
    pub observability: T,
    /// Reciprocal condition number `λ_min/λ_max` of the final 4×4 normal matrix.
    pub condition: T,
    /// Standard error of the rotation about its worst-determined axis, radians (a lower bound:
    /// assumes independent residuals).
    pub rotation_std: T,
    /// Gauss-Newton passes (data passes after the first), the final step on all pairs included.
    pub iterations: u32,
    /// Where the iterations started.
    pub start: Start,
}

impl<T: Real> Misalignment<T> {
    /// The misalignment angle in degrees.
    pub fn angle_deg(&self) -> T {
        degrees(self.angle)
    }

    /// The dip in degrees.
    pub fn dip_deg(&self) -> T {
        degrees(self.dip)
    }

    /// [`Self::dip_spread`] in degrees.
    pub fn dip_spread_deg(&self) -> T {
        degrees(self.dip_spread)
    }

    /// The rotation vector `axis · angle`, radians.
    pub fn rotation_vector(&self) -> Vector3<T> {
        self.axis * self.angle
    }

    /// `Q·m`: a corrected magnetometer vector in the accelerometer frame.
    pub fn apply(&self, mag: &Vector3<T>) -> Vector3<T> {
        self.rotation * mag
    }

    /// The complete magnetometer calibration `P = scale·Q·W`, `P0 = c`, from the ellipsoid
    /// correction `ellipsoid` (`P = W`, `P0 = c`) and the field scale (1 keeps |M| = 1).
    pub fn mag_calibration(&self, ellipsoid: &MagCalibration<T>, scale: T) -> MagCalibration<T> {
        MagCalibration::from_parts(
            &(self.rotation * ellipsoid.matrix() * scale),
            &ellipsoid.offset(),
        )
    }
}

/// Why [`fit_misalignment`] found no trustworthy rotation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MisalignmentError<T> {
    /// Fewer usable pairs (finite, positive weight; or weight left after robust rejection) than
    /// required.
    TooFewSamples {
        /// Pairs usable.
        used: usize,
        /// Pairs required ([`MisalignmentOptions::min_samples`]).
        required: usize,
    },
    /// The samples do not span enough orientations to determine all three rotation axes (e.g.
    /// turns about one axis only).
    Unobservable {
        /// The [`Misalignment::observability`] found.
        observability: T,
        /// The minimum ([`MisalignmentOptions::min_observability`]).
        required: T,
    },
    /// The field is within about 6° of vertical: gravity and field are nearly parallel and the
    /// dip constraint says nothing about the rotation.
    FieldNearVertical {
        /// Mean cos² of the apparent dip.
        mean_cos2: T,
    },
    /// The data's dip is well away from vertical, but the robust iterations drifted towards a
    /// vertical field: they found a degenerate fit to part of the samples (typically motion
    /// that tilts the accelerometer), so the misalignment is not determined.
    Degenerate {
        /// Mean cos² of the data's own dip (misalignment taken as none).
        start_cos2: T,
        /// Mean cos² where the iterations were stopped.
        mean_cos2: T,
    },
    /// The iterations did not converge within [`MisalignmentOptions::max_iterations`].
    NotConverged {
        /// The size of the last step, radians.
        last_step: T,
    },
    /// A decomposition failed or produced a non-finite value.
    Numerical,
}

impl<T: core::fmt::Display> core::fmt::Display for MisalignmentError<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::TooFewSamples { used, required } => write!(
                f,
                "too few usable samples for the misalignment fit: {used} (need {required})"
            ),
            Self::Unobservable {
                observability,
                required,
            } => write!(
                f,
                "misalignment not observable: the samples cover too few orientations \
                 (observability {observability}, need {required}); rotate about all axes"
            ),
            Self::FieldNearVertical { mean_cos2 } => write!(
                f,
                "field nearly parallel to gravity (mean cos² dip {mean_cos2}): the dip \
                 constraint cannot determine the misalignment"
            ),
            Self::Degenerate {
                start_cos2,
                mean_cos2,
            } => write!(
                f,
                "the dip fit drifted towards a vertical field (mean cos² dip {start_cos2:.3} in \
                 the data, {mean_cos2:.4} in the fit): the data (likely motion) do not determine the \
                 misalignment"
            ),
            Self::NotConverged { last_step } => write!(
                f,
                "misalignment fit did not converge (last step {last_step} rad)"
            ),
            Self::Numerical => write!(f, "misalignment fit failed numerically"),
        }
    }
}

/// The two-level sum (see the module documentation, "Bounds"); also used by `seed`.
pub(crate) use crate::fit::numeric::Sum;

/// The symmetric part of `v vᵀ`: (xx, yy, zz, xy, xz, yz).
#[inline(always)]
fn sym6<T: Real>(v: &Vector3<T>) -> Vector6<T> {
    Vector6::new(
        v.x * v.x,
        v.y * v.y,
        v.z * v.z,
        v.x * v.y,
        v.x * v.z,
        v.y * v.z,
    )
}

/// Index into [`sym6`] of the product `vᵢ·vⱼ`.
const fn sym_index(i: usize, j: usize) -> usize {
    match (i, j) {
        (0, 0) => 0,
        (1, 1) => 1,
        (2, 2) => 2,
        (0, 1) | (1, 0) => 3,
        (0, 2) | (2, 0) => 4,
        _ => 5,
    }
}

/// `⟨A, B⟩ = Σ Aᵢⱼ Bᵢⱼ`.
fn frobenius_dot<T: Real>(a: &Matrix3<T>, b: &Matrix3<T>) -> T {
    a.component_mul(b).sum()
}

/// The sums of the linear pass, normalised by the weight they include.
struct Linear<T: Real> {
    /// 9×9 block of `N`: `Σ w (m̂ ⊗ â)(m̂ ⊗ â)ᵀ / Σw`, column-major `vec`.
    n9: SMatrix<T, 9, 9>,
    /// `Σ w â m̂ᵀ / Σw`.
    am: Matrix3<T>,
    /// Usable pairs (finite, non-zero vectors, positive finite weight), all of them.
    used: usize,
    /// Pairs visited.
    visited: usize,
}

/// `1/(|a|·|m|)` and the weight of a usable pair, or `None`.
#[inline(always)]
fn usable<T: Real>(a: &Vector3<T>, m: &Vector3<T>, w: T) -> Option<(T, T)> {
    let k2 = a.norm_squared() * m.norm_squared();
    if k2.is_finite() && k2 > T::zero() && w.is_finite() && w > T::zero() {
        Some((T::one() / k2.sqrt(), w))
    } else {
        None
    }
}

/// The linear pass. It accumulates every usable pair until `cap` of them are in, then every
/// second, every fourth, … (the stride doubles each time another `cap` are in), so at most about
/// `cap·log₂(n/cap)` pairs are computed. The start needs no more, only a spread of orientations.
fn linear_pass<T: Real, P: Pairs<T> + ?Sized>(pairs: &P, cap: usize) -> Linear<T> {
    let mut s6 = Sum::new(Matrix6::<T>::zeros());
    let mut am = Sum::new(Matrix3::<T>::zeros());
    let mut ws = Sum::new(T::zero());
    let mut used = 0usize;
    let mut visited = 0usize;
    let (mut stride, mut skip, mut taken) = (1usize, 0usize, 0usize);
    pairs.for_each_pair(|a, m, w| {
        visited += 1;
        let Some((k, w)) = usable(a, m, w) else {
            return;
        };
        used += 1;
        if skip > 0 {
            skip -= 1;
            return;
        }
        skip = stride - 1;
        taken += 1;
        if taken >= cap {
            taken = 0;
            stride = stride.saturating_mul(2);
        }
        // sym6(â)·sym6(m̂)ᵀ = sym6(a)·sym6(m)ᵀ·k², â·m̂ᵀ = a·mᵀ·k.
        s6.add(sym6(a) * (sym6(m) * (w * k * k)).transpose());
        am.add(a * (m * (w * k)).transpose());
        ws.add(w);
    });
    let weight = ws.value();
    let inv = if weight > T::zero() {
        T::one() / weight
    } else {
        T::zero()
    };
    let s6 = s6.value() * inv;
    // Entry (j + 3k, l + 3n) of Σ w (m ⊗ a)(m ⊗ a)ᵀ is Σ w a_j a_l m_k m_n.
    let n9 = SMatrix::<T, 9, 9>::from_fn(|r, col| {
        let (j, k, l, n) = (r % 3, r / 3, col % 3, col / 3);
        s6.get((sym_index(j, l), sym_index(k, n)))
            .copied()
            .unwrap_or_else(T::zero)
    });
    Linear {
        n9,
        am: am.value() * inv,
        used,
        visited,
    }
}

impl<T: Real> Linear<T> {
    /// Least-squares cost `Σ w r² / Σw` at rotation `q` with the best `s`, and that `s`.
    fn cost(&self, q: &Matrix3<T>) -> (T, T) {
        let v = SVector::<T, 9>::from_column_slice(q.as_slice());
        let s = frobenius_dot(&self.am, q);
        ((v.transpose() * self.n9 * v).x - s * s, s)
    }

    /// The linear estimate: smallest eigenvector of the 10×10 `N`, projected onto SO(3).
    fn estimate(&self) -> Option<Matrix3<T>> {
        let mut n10 = SMatrix::<T, 10, 10>::zeros();
        n10.fixed_view_mut::<9, 9>(0, 0).copy_from(&self.n9);
        let col = -SVector::<T, 9>::from_column_slice(self.am.as_slice());
        n10.fixed_view_mut::<9, 1>(0, 9).copy_from(&col);
        n10.fixed_view_mut::<1, 9>(9, 0).copy_from(&col.transpose());
        n10.fixed_view_mut::<1, 1>(9, 9).fill(T::one());
        let eig = SymmetricEigen::try_new(n10, T::default_epsilon(), 1000)?;
        let (imin, _) =
            eig.eigenvalues
                .iter()
                .enumerate()
                .fold(
                    (0, T::max_value()?),
                    |best, (i, &l)| {
                        if l < best.1 {
                            (i, l)
                        } else {
                            best
                        }
                    },
                );
        let x = eig.eigenvectors.column(imin);
        let k = Matrix3::from_fn(|j, kk| x.get(j + 3 * kk).copied().unwrap_or_else(T::zero));
        let k = if k.determinant() < T::zero() { -k } else { k };
        procrustes::nearest_rotation(&k).ok()
    }
}

/// Logarithmic histogram of |r| for a robust scale without storing residuals: four bins per
/// octave from 2⁻²⁴ (6·10⁻⁸) to 4, plus an underflow bin and a last bin (from 4) for anything
/// larger, which |r| ≤ 2 never reaches (`s` is kept in [−1, 1]).
type Histogram<T> = LogHistogram<T, -24, { 2 + 26 * 4 }>;
/// Smallest residual scale used (below the histogram's resolution).
const SIGMA_FLOOR: f64 = 1e-7;

/// Number of sums of a Gauss-Newton pass: 10 (upper triangle of H), 4 (g), `Σwψr²`, prior
/// weight, outlier weight.
const GN_SUMS: usize = 17;

/// Largest noise variance across the unit vectors that the errors-in-variables correction of
/// [`gn_pass`] assumes (per component).
const MAX_NOISE_VAR: f64 = 0.01;

/// Result of one Gauss-Newton pass.
struct Pass<T: Real> {
    h: Matrix4<T>,
    g: Vector4<T>,
    /// `Σ w ψ r²`.
    wr2: T,
    /// Weight beyond 4 σ (σ of this pass).
    outlier: T,
    prior: T,
    used: usize,
    hist: Histogram<T>,
}

/// One pass at (`q`, `s`) over every `stride`-th visited pair.
///
/// `noise` is the variance `σ²` of the noise across the unit vectors (per component, both
/// sensors together) for the errors-in-variables correction: noise across `â` or `Q m̂` adds
/// `σ²·(1 − x²)` to the expected square of the residual (`x = â·Q m̂`), which a rotation could
/// lower by raising `x` where the coverage is uneven, a bias of order `σ²·sin δ` over the
/// observability (0.3-0.6° at 0.03 g of hand jitter). The pass minimises
/// `Σ w·((x − s)² + σ²·x²)` instead, whose expectation is the noise-free cost plus a constant.
fn gn_pass<T: Real, P: Pairs<T> + ?Sized>(
    pairs: &P,
    stride: usize,
    q: &Matrix3<T>,
    s: T,
    sigma: T,
    loss: Loss<T>,
    noise: T,
) -> Pass<T> {
    let mut acc = Sum::new(SVector::<T, GN_SUMS>::zeros());
    let mut hist = Histogram::new();
    let mut used = 0usize;
    let inv_sigma = T::one() / sigma;
    let inv_cutoff = match loss {
        Loss::Tukey(cc) => inv_sigma / cc,
        _ => T::zero(),
    };
    let four: T = c(4.0);
    let (zero, one) = (T::zero(), T::one());
    pairs.for_each_pair_every(stride, |a, m, w| {
        // One square root: r = a·(Q m)/(|a||m|) − s, J = (Q m × a)/(|a||m|).
        let Some((k, w)) = usable(a, m, w) else {
            return;
        };
        let v = q * m;
        let r = a.dot(&v) * k - s;
        if !r.is_finite() {
            return;
        }
        used += 1;
        let abs_r = r.abs();
        let u = abs_r * inv_sigma;
        hist.add(abs_r, w);
        let psi = match loss {
            Loss::LeastSquares => one,
            Loss::Huber(h) => {
                if u <= h {
                    one
                } else {
                    h / u
                }
            }
            Loss::Tukey(_) => {
                let t = abs_r * inv_cutoff;
                if t < one {
                    let t = one - t * t;
                    t * t
                } else {
                    zero
                }
            }
        };
        let wp = w * psi;
        let j = v.cross(a) * k;
        let (jx, jy, jz) = (j.x * wp, j.y * wp, j.z * wp);
        let out = if u > four { w } else { zero };
        acc.add(SVector::from([
            jx * j.x,
            jx * j.y,
            jx * j.z,
            -jx,
            jy * j.y,
            jy * j.z,
            -jy,
            jz * j.z,
            -jz,
            wp,
            jx * (r + noise * (r + s)),
            jy * (r + noise * (r + s)),
            jz * (r + noise * (r + s)),
            -wp * r,
            wp * r * r,
            w,
            out,
        ]));
    });
    let [h00, h01, h02, h03, h11, h12, h13, h22, h23, h33, g0, g1, g2, g3, wr2, prior, outlier]: [T;
        GN_SUMS] = acc.value().into();
    Pass {
        h: Matrix4::new(
            h00, h01, h02, h03, h01, h11, h12, h13, h02, h12, h22, h23, h03, h13, h23, h33,
        ),
        g: Vector4::new(g0, g1, g2, g3),
        wr2,
        outlier,
        prior,
        used,
        hist,
    }
}

/// Observability and conditioning from a 4×4 normal matrix.
struct Conditioning<T> {
    observability: T,
    mean_cos2: T,
    /// `λ_min(S)`.
    lambda_min: T,
    condition: T,
}

fn conditioning<T: Real>(h: &Matrix4<T>) -> Option<Conditioning<T>> {
    let hss = *h.get((3, 3))?;
    if !(hss > T::zero()) {
        return None;
    }
    let htt: Matrix3<T> = h.fixed_view::<3, 3>(0, 0).into_owned();
    let hts: Vector3<T> = h.fixed_view::<3, 1>(0, 3).into_owned();
    let schur = htt - hts * hts.transpose() / hss;
    let trace = htt.trace();
    let eig = SymmetricEigen::try_new(schur, T::default_epsilon(), 200)?;
    let lambda_min = eig.eigenvalues.min().max(T::zero());
    let eig4 = SymmetricEigen::try_new(*h, T::default_epsilon(), 200)?;
    let observability = if trace > T::zero() {
        (c::<T>(3.0) * lambda_min / trace).min(T::one())
    } else {
        T::zero()
    };
    let condition = eigen_ratio(&eig4.eigenvalues);
    let out = Conditioning {
        observability,
        mean_cos2: trace / hss,
        lambda_min,
        condition,
    };
    (out.observability.is_finite() && out.mean_cos2.is_finite() && out.condition.is_finite())
        .then_some(out)
}

/// Fits the rotation `Q` and the dip δ with `âᵢ·(Q m̂ᵢ) = sin δ` (see the module documentation
/// for the algorithm, its bounds and its checks).
///
/// `pairs` is visited `1 + iterations` times (at most `2 + options.max_iterations`). Never
/// returns a non-finite value or a rotation the data do not determine: poor coverage gives
/// [`MisalignmentError::Unobservable`].
pub fn fit_misalignment<T: Real, P: Pairs<T> + ?Sized>(
    pairs: &P,
    options: &MisalignmentOptions<T>,
) -> Result<Misalignment<T>, MisalignmentError<T>> {
    let required = options.min_samples.max(4);
    let cap = options.max_samples_per_iteration.max(required);
    let lin = linear_pass(pairs, cap);
    if lin.used < required {
        return Err(MisalignmentError::TooFewSamples {
            used: lin.used,
            required,
        });
    }
    // Start: the linear estimate or the identity, whichever fits better.
    let identity = Matrix3::identity();
    let (cost_i, s_i) = lin.cost(&identity);
    let (mut q, cost0, start) = match lin.estimate() {
        Some(r) => {
            let (cost_r, _) = lin.cost(&r);
            if cost_r < cost_i || !cost_i.is_finite() {
                (r, cost_r, Start::Linear)
            } else {
                (identity, cost_i, Start::Identity)
            }
        }
        None => (identity, cost_i, Start::Identity),
    };
    if !cost0.is_finite() {
        return Err(MisalignmentError::Numerical);
    }
    let clamp1 = |x: T| x.max(-T::one()).min(T::one());
    let mut s = clamp1(lin.cost(&q).1);
    let floor = c::<T>(SIGMA_FLOOR).max(T::default_epsilon() * c(8.0));
    let mut sigma = cost0.max(T::zero()).sqrt().max(floor);
    let huber = Loss::Huber(c(1.345));
    let max_iterations = options.max_iterations.max(1);
    // Iterate on every `stride`-th pair, then polish once on all of them.
    let stride = lin.visited.div_ceil(cap).max(1);
    let freeze_below: T = c(1e-3);

    let mut iterations = 0u32;
    let mut frozen = false;
    let mut polishing = false;
    // The data's own mean cos² of the dip, as they come (Q = I): whether a vertical field found
    // later is the data's or a fit gone astray.
    let clamped = s_i.max(-T::one()).min(T::one());
    let start_cos2: Option<T> = Some(T::one() - clamped * clamped).filter(|x| x.is_finite());
    let (pass, cond) = loop {
        let loss = match (options.loss, iterations) {
            (Loss::LeastSquares, _) => Loss::LeastSquares,
            (_, 0 | 1) => huber,
            (l, _) => l,
        };
        let this_stride = if polishing { 1 } else { stride };
        // σ² across the vectors from the robust residual scale: r ≈ n·(Q m̂) has variance
        // σ²·cos² δ when the dip is constant.
        // Capped at σ = 0.1 rad per component (twice a 0.05 g hand jitter): a larger scale is model
        // error, as from a poor start, not noise to correct for.
        let cos2 = (T::one() - s * s).max(c(0.01));
        let noise = (sigma * sigma / cos2).min(c(MAX_NOISE_VAR));
        let pass = gn_pass(pairs, this_stride, &q, s, sigma, loss, noise);
        iterations += 1;
        let Some(cond) = conditioning(&pass.h) else {
            return Err(MisalignmentError::TooFewSamples {
                used: pass.used,
                required,
            });
        };
        if cond.mean_cos2 < c(0.01) {
            // With the data's own dip well away from vertical, it is the fit (or its linear
            // start) that has gone wrong.
            return Err(match start_cos2 {
                Some(start_cos2) if start_cos2 >= c(0.02) => MisalignmentError::Degenerate {
                    start_cos2,
                    mean_cos2: cond.mean_cos2,
                },
                _ => MisalignmentError::FieldNearVertical {
                    mean_cos2: cond.mean_cos2,
                },
            });
        }
        if !(cond.observability >= options.min_observability) {
            return Err(MisalignmentError::Unobservable {
                observability: cond.observability,
                required: options.min_observability,
            });
        }
        let step = Cholesky::new(pass.h)
            .map(|ch| -ch.solve(&pass.g))
            .filter(|d| d.iter().all(|x| x.is_finite()))
            .ok_or(MisalignmentError::Numerical)?;
        let dtheta = Vector3::new(step.x, step.y, step.z);
        let rot = UnitQuaternion::from_scaled_axis(dtheta).to_rotation_matrix();
        q = rot.into_inner() * q;
        s = clamp1(s + step.w);
        let last_step = dtheta.norm().max(step.w.abs());
        if polishing {
            break (pass, cond);
        }
        // The scale follows the residuals until the final loss is in use and the steps are
        // small, then stays fixed so that the re-weighting converges.
        let final_loss = matches!(options.loss, Loss::LeastSquares) || iterations > 2;
        if !frozen {
            sigma = (c::<T>(1.4826) * pass.hist.median().unwrap_or(T::zero())).max(floor);
            frozen = final_loss && last_step < freeze_below;
        }
        let converged = final_loss && last_step < options.tolerance;
        if converged && stride == 1 {
            break (pass, cond);
        }
        if converged {
            polishing = true;
        } else if iterations >= max_iterations {
            return Err(MisalignmentError::NotConverged { last_step });
        }
    };
    let sigma = (c::<T>(1.4826) * pass.hist.median().unwrap_or(T::zero())).max(floor);

    // Re-orthonormalise through a unit quaternion, which also gives axis and angle.
    let uq = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(q));
    let rotation = uq.to_rotation_matrix().into_inner();
    let (axis, angle) = uq
        .axis_angle()
        .map_or((Vector3::zeros(), T::zero()), |(ax, an)| {
            (ax.into_inner(), an)
        });
    let dip = s.asin();
    let cos_dip = dip.cos();
    let wpsi = *pass.h.get((3, 3)).ok_or(MisalignmentError::Numerical)?;
    let dip_spread = (pass.wr2 / wpsi).sqrt() / cos_dip;
    let robust_scale = sigma / cos_dip;
    let outlier_fraction = if pass.prior > T::zero() {
        pass.outlier / pass.prior
    } else {
        T::zero()
    };
    let dof = c::<T>((pass.used.saturating_sub(4)).max(1) as f64);
    let rotation_std = if cond.lambda_min > T::zero() {
        (pass.wr2 / dof / cond.lambda_min).sqrt()
    } else {
        T::max_value().unwrap_or_else(T::one)
    };
    let out = Misalignment {
        rotation,
        angle,
        axis,
        dip,
        dip_spread,
        robust_scale,
        outlier_fraction,
        samples_used: pass.used,
        weight: pass.prior,
        observability: cond.observability,
        condition: cond.condition,
        rotation_std,
        iterations,
        start,
    };
    let finite = out.rotation.iter().all(|x| x.is_finite())
        && out.axis.iter().all(|x| x.is_finite())
        && [
            out.angle,
            out.dip,
            out.dip_spread,
            out.robust_scale,
            out.outlier_fraction,
            out.weight,
            out.observability,
            out.condition,
            out.rotation_std,
        ]
        .iter()
        .all(|x| x.is_finite());
    if finite {
        Ok(out)
    } else {
        Err(MisalignmentError::Numerical)
    }
}
