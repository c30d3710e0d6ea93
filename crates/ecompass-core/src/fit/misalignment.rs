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
//!    any, and step 3 rejects the data anyway).
//! 2. **Robust Gauss-Newton** (one pass per iteration, at most [`Options::max_iterations`]) on
//!    four parameters: a rotation vector θ (left update `Q ← exp([θ]×)·Q`) and `s`. The Jacobian of
//!    `rᵢ` is `[(Q m̂ᵢ) × âᵢ, −1]`; the pass accumulates the fixed 4×4 normal equations with
//!    iteratively re-weighted robust weights (Huber or Tukey, [`Loss`]) on the residual scaled by a
//!    robust σ = 1.4826 · median |r|. The median comes from a 64-bin logarithmic histogram of |r|
//!    (10⁻⁷ to 2, bins 30 % wide, interpolated) filled during the previous pass, so no residual is
//!    stored. The first iteration uses Huber with σ = the RMS residual of the start, the second
//!    Huber with the histogram σ, later ones the chosen loss. Solved by Cholesky (checked).
//! 3. **Observability**. The rotation is observable only when the samples span enough
//!    orientations: for a turn on a table every `J_θ = (Q m̂) × â` is horizontal, and a rotation
//!    about the vertical changes no residual. Each pass computes the Schur complement
//!    `S = H_θθ − h·hᵀ/H_ss` of the 4×4 and the ratio
//!    `observability = 3·λ_min(S) / trace(H_θθ)` ∈ [0, 1] (1 for directions spread evenly over
//!    the sphere, 0 for a planar motion). Below [`Options::min_observability`] the fit returns
//!    [`MisalignmentError::Unobservable`], never a rotation. A field within 6° of vertical
//!    (mean cos² δ < 0.01) makes every `J_θ` vanish: [`MisalignmentError::FieldNearVertical`].
//!
//! ## Bounds
//! - Passes over the data: `1 + max_iterations` at most (default 21); per sample two square roots
//!   and about 100 multiply-adds, no transcendental function.
//! - Memory: fixed, about 130 floats of sums and histogram plus the 10×10 eigen-decomposition,
//!   on the stack; no heap.
//! - Sums are accumulated in blocks of 256 samples and then added to a running total, so the
//!   rounding error of a sum grows like `(256 + n/256)·ε` rather than `n·ε`; `f32` works for a few
//!   hundred thousand samples.
//! - [`Misalignment::rotation_std`] is the Gauss-Newton standard error of the rotation (worst
//!   axis), assuming independent residuals; hand-motion residuals are correlated in time, so take
//!   it as a lower bound.
//!
//! ## Weights
//! Only still samples carry the dip reliably: a hand-held linear acceleration tilts `a`. Each
//! pair carries a weight ≥ 0: from the caller (e.g. a stillness detector), or
//! [`gravity_weight`], a biweight of `| |a| − 1 g |` ([`GravityWeighted`], [`Corrected`]).
//! Pairs with a non-finite or zero vector, or a non-finite, zero or negative weight, are skipped.

use crate::fit::Samples;
use crate::{c, degrees, AccelCalibration, MagCalibration, Real};
use nalgebra::{
    Cholesky, Matrix3, Matrix4, Matrix6, Rotation3, SMatrix, SVector, SymmetricEigen,
    UnitQuaternion, Vector3, Vector4, Vector6,
};

/// A set of (accelerometer, magnetometer, weight) triples that a fit may visit more than once,
/// in the same order each time.
///
/// `a` is the calibrated, gravity-positive accelerometer vector (in g), `m` the magnetometer
/// vector after the ellipsoid correction `W·(R − c)` (any scale), `w ≥ 0` the weight.
/// Implemented for slices and arrays of `(a, m, w)` tuples; [`GravityWeighted`] and
/// [`Corrected`] adapt a [`Samples`] set, [`FromFn`] a closure.
pub trait Pairs<T> {
    /// Calls `f(a, m, w)` for every pair, in order.
    fn for_each_pair<F: FnMut(&Vector3<T>, &Vector3<T>, T)>(&self, f: F);
}

impl<T: Copy> Pairs<T> for [(Vector3<T>, Vector3<T>, T)] {
    fn for_each_pair<F: FnMut(&Vector3<T>, &Vector3<T>, T)>(&self, mut f: F) {
        self.iter().for_each(|(a, m, w)| f(a, m, *w));
    }
}

impl<T: Copy, const N: usize> Pairs<T> for [(Vector3<T>, Vector3<T>, T); N] {
    fn for_each_pair<F: FnMut(&Vector3<T>, &Vector3<T>, T)>(&self, f: F) {
        self.as_slice().for_each_pair(f);
    }
}

/// The default stillness weight of a calibrated accelerometer vector (in g): a biweight of the
/// deviation of its norm from 1 g,
/// `w = (1 − (e/tolerance)²)²` for `e = | |a| − 1 | < tolerance`, else 0.
///
/// 1 for a still sample, ½ at `e ≈ 0.54·tolerance`, 0 beyond the tolerance (and for non-finite
/// input). It cannot see a linear acceleration perpendicular to gravity (that changes |a| only
/// to second order); a stillness detector on the local variance does better where available.
pub fn gravity_weight<T: Real>(accel: &Vector3<T>, tolerance: T) -> T {
    let e = (accel.norm() - T::one()).abs() / tolerance;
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

impl<S: Samples<T> + ?Sized, T: Real> Pairs<T> for GravityWeighted<'_, S, T> {
    fn for_each_pair<F: FnMut(&Vector3<T>, &Vector3<T>, T)>(&self, mut f: F) {
        let tolerance = self.tolerance;
        self.samples
            .for_each(|s| f(&s.accel, &s.mag, gravity_weight(&s.accel, tolerance)));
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

impl<S: Samples<T> + ?Sized, T: Real> Pairs<T> for Corrected<'_, S, T> {
    fn for_each_pair<F: FnMut(&Vector3<T>, &Vector3<T>, T)>(&self, mut f: F) {
        self.samples.for_each(|s| {
            let a = self.accel.apply(&s.accel);
            let m = self.mag.apply(&s.mag);
            f(&a, &m, gravity_weight(&a, self.tolerance));
        });
    }
}

/// The callback a [`FromFn`] visitor calls for each pair: `f(a, m, w)`.
pub type Visitor<'a, T> = dyn FnMut(&Vector3<T>, &Vector3<T>, T) + 'a;

/// A closure visitor, `FromFn(|f: &mut Visitor<'_, f32>| for … { f(&a, &m, w) })`, called once
/// per pass; it must visit the same pairs in the same order every time.
#[derive(Debug, Clone, Copy)]
pub struct FromFn<V>(pub V);

impl<T, V> Pairs<T> for FromFn<V>
where
    V: Fn(&mut Visitor<'_, T>),
{
    fn for_each_pair<F: FnMut(&Vector3<T>, &Vector3<T>, T)>(&self, mut f: F) {
        (self.0)(&mut f);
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

/// Options of [`fit_misalignment`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options<T> {
    /// The robust loss; default `Tukey(4.685)` (after two Huber warm-up iterations).
    pub loss: Loss<T>,
    /// Maximum Gauss-Newton iterations (one pass each); default 20.
    pub max_iterations: u32,
    /// Convergence: the last step rotated `Q` by less than this and moved `sin δ` by less than
    /// this (radians); default `max(1e-6, 100·ε)`.
    pub tolerance: T,
    /// Minimum [`Misalignment::observability`]; default 0.05.
    pub min_observability: T,
    /// Minimum number of pairs with a positive weight; default 16.
    pub min_samples: usize,
}

impl<T: Real> Default for Options<T> {
    fn default() -> Self {
        let eps100 = T::default_epsilon() * c(100.0);
        let tolerance = c::<T>(1e-6).max(eps100);
        Self {
            loss: Loss::Tukey(c(4.685)),
            max_iterations: 20,
            tolerance,
            min_observability: c(0.05),
            min_samples: 16,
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
    /// Number of pairs with finite vectors and a positive weight.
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
    /// Gauss-Newton iterations (data passes after the first).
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
        /// Pairs required ([`Options::min_samples`]).
        required: usize,
    },
    /// The samples do not span enough orientations to determine all three rotation axes (e.g.
    /// turns about one axis only).
    Unobservable {
        /// The [`Misalignment::observability`] found.
        observability: T,
        /// The minimum ([`Options::min_observability`]).
        required: T,
    },
    /// The field is within about 6° of vertical: gravity and field are nearly parallel and the
    /// dip constraint says nothing about the rotation.
    FieldNearVertical {
        /// Mean cos² of the apparent dip.
        mean_cos2: T,
    },
    /// The iterations did not converge within [`Options::max_iterations`].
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
            Self::NotConverged { last_step } => write!(
                f,
                "misalignment fit did not converge (last step {last_step} rad)"
            ),
            Self::Numerical => write!(f, "misalignment fit failed numerically"),
        }
    }
}

/// Block size of the two-level sums.
const BLOCK: u32 = 256;

/// A sum accumulated in blocks (see the module documentation, "Bounds").
#[derive(Clone, Copy)]
pub(crate) struct Sum<S> {
    total: S,
    block: S,
    zero: S,
    n: u32,
}

impl<S: Copy + core::ops::AddAssign> Sum<S> {
    pub(crate) fn new(zero: S) -> Self {
        Self {
            total: zero,
            block: zero,
            zero,
            n: 0,
        }
    }

    #[inline(always)]
    pub(crate) fn add(&mut self, x: S) {
        self.block += x;
        self.n += 1;
        if self.n >= BLOCK {
            self.total += self.block;
            self.block = self.zero;
            self.n = 0;
        }
    }

    pub(crate) fn value(&self) -> S {
        let mut t = self.total;
        t += self.block;
        t
    }
}

/// Unit vectors and weight of a usable pair, or `None`.
#[inline(always)]
fn unitize<T: Real>(a: &Vector3<T>, m: &Vector3<T>, w: T) -> Option<(Vector3<T>, Vector3<T>, T)> {
    let (na, nm) = (a.norm(), m.norm());
    let ok = |x: T| x.is_finite() && x > T::zero();
    if ok(na) && ok(nm) && ok(w) {
        Some((a / na, m / nm, w))
    } else {
        None
    }
}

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

/// The nearest rotation (Frobenius norm) to `m`: `U·diag(1, 1, det(U·Vᵀ))·Vᵀ` from its SVD.
///
/// Exact to rounding when `m` has full rank; `None` when the SVD fails or is not finite.
// TODO: switch to crate::fit::procrustes once it lands.
fn nearest_rotation<T: Real>(m: &Matrix3<T>) -> Option<Matrix3<T>> {
    let svd = m.try_svd(true, true, T::default_epsilon(), 200)?;
    let (u, v_t) = (svd.u?, svd.v_t?);
    let d = (u * v_t).determinant();
    let sign = if d < T::zero() { -T::one() } else { T::one() };
    let r = u * Matrix3::from_diagonal(&Vector3::new(T::one(), T::one(), sign)) * v_t;
    r.iter().all(|x| x.is_finite()).then_some(r)
}

/// `⟨A, B⟩ = Σ Aᵢⱼ Bᵢⱼ`.
fn frobenius_dot<T: Real>(a: &Matrix3<T>, b: &Matrix3<T>) -> T {
    a.component_mul(b).sum()
}

/// The sums of the linear pass, normalised by the total weight.
struct Linear<T: Real> {
    /// 9×9 block of `N`: `Σ w (m̂ ⊗ â)(m̂ ⊗ â)ᵀ / Σw`, column-major `vec`.
    n9: SMatrix<T, 9, 9>,
    /// `Σ w â m̂ᵀ / Σw`.
    am: Matrix3<T>,
    used: usize,
    weight: T,
}

fn linear_pass<T: Real, P: Pairs<T> + ?Sized>(pairs: &P) -> Linear<T> {
    let mut s6 = Sum::new(Matrix6::<T>::zeros());
    let mut am = Sum::new(Matrix3::<T>::zeros());
    let mut ws = Sum::new(T::zero());
    let mut used = 0usize;
    pairs.for_each_pair(|a, m, w| {
        if let Some((a, m, w)) = unitize(a, m, w) {
            s6.add(sym6(&a) * (sym6(&m) * w).transpose());
            am.add(a * (m * w).transpose());
            ws.add(w);
            used += 1;
        }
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
        weight,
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
        nearest_rotation(&k)
    }
}

/// Logarithmic histogram of |r| for a robust scale without storing residuals.
struct Histogram<T> {
    /// Bin edges `LO·RATIO^k`, k = 0..=BINS.
    edges: [T; BINS + 1],
    /// Weight per bin: below the first edge, between edges, above the last.
    bins: [T; BINS + 2],
    ratio: T,
}

const BINS: usize = 64;
const HIST_LO: f64 = 1e-7;
const HIST_HI: f64 = 2.0;

impl<T: Real> Histogram<T> {
    fn new() -> Self {
        let lo: T = c(HIST_LO);
        let ratio = c::<T>(HIST_HI / HIST_LO).powf(T::one() / c(BINS as f64));
        let mut edges = [lo; BINS + 1];
        let mut e = lo;
        for edge in edges.iter_mut() {
            *edge = e;
            e *= ratio;
        }
        Self {
            edges,
            bins: [T::zero(); BINS + 2],
            ratio,
        }
    }

    #[inline(always)]
    fn add(&mut self, abs_r: T, w: T) {
        let i = self.edges.partition_point(|e| *e <= abs_r);
        if let Some(b) = self.bins.get_mut(i) {
            *b += w;
        }
    }

    /// Approximate weighted median (geometric interpolation inside the bin; ~±5 %).
    fn median(&self) -> T {
        let total = self.bins.iter().fold(T::zero(), |s, &b| s + b);
        let half = total * c(0.5);
        let mut cum = T::zero();
        for (i, &b) in self.bins.iter().enumerate() {
            if b > T::zero() && cum + b >= half {
                let f = ((half - cum) / b).max(T::zero()).min(T::one());
                return match i.checked_sub(1).and_then(|k| self.edges.get(k)) {
                    None => self.edges.first().copied().unwrap_or_else(T::zero) * f,
                    Some(&lo) if i <= BINS => lo * self.ratio.powf(f),
                    Some(&lo) => lo,
                };
            }
            cum += b;
        }
        T::zero()
    }
}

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

fn gn_pass<T: Real, P: Pairs<T> + ?Sized>(
    pairs: &P,
    q: &Matrix3<T>,
    s: T,
    sigma: T,
    loss: Loss<T>,
) -> Pass<T> {
    let mut h = Sum::new(Matrix4::<T>::zeros());
    let mut g = Sum::new(Vector4::<T>::zeros());
    let mut wr2 = Sum::new(T::zero());
    let mut outlier = Sum::new(T::zero());
    let mut prior = Sum::new(T::zero());
    let mut hist = Histogram::new();
    let mut used = 0usize;
    let inv_sigma = T::one() / sigma;
    let four: T = c(4.0);
    pairs.for_each_pair(|a, m, w| {
        let Some((a, m, w)) = unitize(a, m, w) else {
            return;
        };
        let v = q * m;
        let r = a.dot(&v) - s;
        if !r.is_finite() {
            return;
        }
        used += 1;
        let u = r.abs() * inv_sigma;
        hist.add(r.abs(), w);
        prior.add(w);
        if u > four {
            outlier.add(w);
        }
        let psi = match loss {
            Loss::LeastSquares => T::one(),
            Loss::Huber(k) => {
                if u <= k {
                    T::one()
                } else {
                    k / u
                }
            }
            Loss::Tukey(cc) => {
                if u < cc {
                    let t = u / cc;
                    let t = T::one() - t * t;
                    t * t
                } else {
                    T::zero()
                }
            }
        };
        let wp = w * psi;
        if wp > T::zero() {
            let jt = v.cross(&a);
            let j = Vector4::new(jt.x, jt.y, jt.z, -T::one());
            let jw = j * wp;
            h.add(jw * j.transpose());
            g.add(jw * r);
            wr2.add(wp * r * r);
        }
    });
    Pass {
        h: h.value(),
        g: g.value(),
        wr2: wr2.value(),
        outlier: outlier.value(),
        prior: prior.value(),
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
    let (lmin4, lmax4) = (eig4.eigenvalues.min(), eig4.eigenvalues.max());
    let observability = if trace > T::zero() {
        (c::<T>(3.0) * lambda_min / trace).min(T::one())
    } else {
        T::zero()
    };
    let condition = if lmax4 > T::zero() {
        lmin4.max(T::zero()) / lmax4
    } else {
        T::zero()
    };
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
/// `pairs` is visited `1 + iterations` times (at most `1 + options.max_iterations`). Never
/// returns a non-finite value or a rotation the data do not determine: poor coverage gives
/// [`MisalignmentError::Unobservable`].
pub fn fit_misalignment<T: Real, P: Pairs<T> + ?Sized>(
    pairs: &P,
    options: &Options<T>,
) -> Result<Misalignment<T>, MisalignmentError<T>> {
    let required = options.min_samples.max(4);
    let lin = linear_pass(pairs);
    if lin.used < required || !(lin.weight > T::zero()) {
        return Err(MisalignmentError::TooFewSamples {
            used: lin.used,
            required,
        });
    }
    // Start: the linear estimate or the identity, whichever fits better.
    let identity = Matrix3::identity();
    let (cost_i, _) = lin.cost(&identity);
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
    let floor = c::<T>(HIST_LO).max(T::default_epsilon() * c(8.0));
    let mut sigma = cost0.max(T::zero()).sqrt().max(floor);
    let huber = Loss::Huber(c(1.345));

    let mut iterations = 0u32;
    let mut last_step = T::max_value().unwrap_or_else(T::one);
    let mut final_pass: Option<(Pass<T>, Conditioning<T>, T)> = None;
    while iterations < options.max_iterations.max(1) {
        let loss = match (options.loss, iterations) {
            (Loss::LeastSquares, _) => Loss::LeastSquares,
            (_, 0 | 1) => huber,
            (l, _) => l,
        };
        let pass = gn_pass(pairs, &q, s, sigma, loss);
        iterations += 1;
        let Some(cond) = conditioning(&pass.h) else {
            return Err(MisalignmentError::TooFewSamples {
                used: pass.used,
                required,
            });
        };
        if cond.mean_cos2 < c(0.01) {
            return Err(MisalignmentError::FieldNearVertical {
                mean_cos2: cond.mean_cos2,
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
        last_step = dtheta.norm().max(step.w.abs());
        let sigma_used = sigma;
        sigma = (c::<T>(1.4826) * pass.hist.median()).max(floor);
        final_pass = Some((pass, cond, sigma_used));
        if last_step < options.tolerance {
            break;
        }
    }
    if !(last_step < options.tolerance) {
        return Err(MisalignmentError::NotConverged { last_step });
    }
    let Some((pass, cond, _)) = final_pass else {
        return Err(MisalignmentError::Numerical);
    };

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
        samples_used: lin.used,
        weight: lin.weight,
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
