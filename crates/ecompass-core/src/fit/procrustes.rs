//! Orthogonal Procrustes: the rotation that best maps one set of directions onto another, and
//! the projection of a 3×3 matrix onto the rotation group SO(3).
//!
//! Given pairs `(xᵢ, yᵢ)` and weights `wᵢ ≥ 0`, [`Procrustes`] finds the proper rotation `Q`
//! (`QᵀQ = I`, `det Q = +1`) minimising `Σ wᵢ |yᵢ − Q·xᵢ|²`. With the cross-covariance
//! `H = Σ wᵢ yᵢ xᵢᵀ = U·Σ·Vᵀ` (SVD), the answer is `Q = U·diag(1, 1, d)·Vᵀ` with
//! `d = sign det(U·Vᵀ)` (Kabsch; Umeyama 1991): when the best orthogonal matrix would be a
//! reflection, the singular direction with the smallest singular value is flipped.
//! [`nearest_rotation`] is the same projection applied to any matrix (the `Q` of the polar
//! decomposition `M = Q·S`, [`polar`]).
//!
//! **Conditioning.** A perturbation `δH` moves `Q` by about `|δH| / (s₂ + s₃)` radians, where
//! `s = (σ₁, σ₂, d·σ₃)` are the singular values with the determinant sign folded in (the
//! smallest pairwise sum of `s` is `s₂ + s₃`). The rotation is unique only when that sum is
//! positive: at least two non-parallel directions for a proper fit (`rank H ≥ 2`), and `σ₂ ≠ σ₃`
//! when a reflection had to be removed. Every result reports `(s₂ + s₃)/σ₁` as
//! `conditioning`; below `√ε` of the float type the input is rejected as
//! [`ProcrustesError::Degenerate`]. In f32 the SVD is accurate to a few ε·σ₁, so a well
//! conditioned rotation (`conditioning` ≳ 0.1) is exact to ~1e-6 rad.
//!
//! Fixed memory: the accumulator holds a 3×3 matrix and three scalars, whatever the number of
//! pairs.

use crate::{c, Real};
use core::fmt;
use nalgebra::{Matrix3, Vector3, SVD};

pub use crate::fit::rotation::rotation_angle;

/// Why no rotation could be found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProcrustesError {
    /// A matrix entry, vector component or weight is NaN or infinite, or a weight is negative.
    NonFinite,
    /// The rotation is not determined: fewer than two non-parallel directions (or no pairs),
    /// or a reflection whose two smallest singular values are equal.
    Degenerate,
    /// The singular value decomposition did not converge.
    NoConvergence,
}

impl fmt::Display for ProcrustesError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ProcrustesError::NonFinite => {
                f.write_str("non-finite input (or a negative weight) to the rotation fit")
            }
            ProcrustesError::Degenerate => {
                f.write_str("rotation not determined: the directions do not span at least a plane")
            }
            ProcrustesError::NoConvergence => f.write_str("singular value decomposition failed"),
        }
    }
}

/// The polar decomposition `M = Q·S` of a 3×3 matrix with `Q` a proper rotation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Polar<T> {
    /// The proper rotation nearest to `M` in the Frobenius norm.
    pub rotation: Matrix3<T>,
    /// `S = Qᵀ·M`, symmetric; positive definite unless `reflected` (or `M` singular).
    pub symmetric: Matrix3<T>,
    /// The singular values of `M`, descending.
    pub singular_values: Vector3<T>,
    /// `det M < 0`: the nearest orthogonal matrix was a reflection and one direction was
    /// flipped to make it a rotation.
    pub reflected: bool,
    /// `(σ₂ + d·σ₃)/σ₁` in [0, 1]: how well `Q` is determined (1 for a multiple of a rotation).
    pub conditioning: T,
}

/// Polar decomposition `M = Q·S` (`Q` proper rotation, `S` symmetric) via the SVD.
///
/// Errors: [`ProcrustesError::NonFinite`] for a NaN or infinite entry,
/// [`ProcrustesError::Degenerate`] when `conditioning < √ε` (rank below 2, or a reflection with
/// `σ₂ = σ₃`), [`ProcrustesError::NoConvergence`] if the SVD fails.
pub fn polar<T: Real>(m: &Matrix3<T>) -> Result<Polar<T>, ProcrustesError> {
    if !m.iter().all(|x| x.is_finite()) {
        return Err(ProcrustesError::NonFinite);
    }
    let scale = m.amax();
    if scale <= T::zero() {
        return Err(ProcrustesError::Degenerate);
    }
    // Scale to unit size first: the SVD's convergence test is absolute.
    let unit = m / scale;
    let svd = SVD::try_new(unit, true, true, T::default_epsilon(), 200)
        .ok_or(ProcrustesError::NoConvergence)?;
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(ProcrustesError::NoConvergence);
    };
    let s = svd.singular_values;
    let d = if (u * v_t).determinant() < T::zero() {
        -T::one()
    } else {
        T::one()
    };
    let sigma1 = s.x;
    if !(sigma1 > T::zero()) {
        return Err(ProcrustesError::Degenerate);
    }
    let conditioning = (s.y + d * s.z) / sigma1;
    if !(conditioning >= T::default_epsilon().sqrt()) {
        return Err(ProcrustesError::Degenerate);
    }
    let flip = Matrix3::from_diagonal(&Vector3::new(T::one(), T::one(), d));
    let rotation = u * flip * v_t;
    let folded = Vector3::new(s.x, s.y, d * s.z) * scale;
    let symmetric = v_t.transpose() * Matrix3::from_diagonal(&folded) * v_t;
    if !rotation
        .iter()
        .chain(symmetric.iter())
        .all(|x| x.is_finite())
    {
        return Err(ProcrustesError::NonFinite);
    }
    Ok(Polar {
        rotation,
        symmetric,
        singular_values: s * scale,
        reflected: d < T::zero(),
        conditioning,
    })
}

/// The proper rotation nearest to `m` (Frobenius norm): `U·diag(1, 1, ±1)·Vᵀ` from the SVD
/// `m = U·Σ·Vᵀ`, the sign making the determinant +1.
///
/// Use it to re-orthonormalise a drifting rotation or to project a linear estimate of a
/// rotation onto SO(3). Errors as [`polar`].
pub fn nearest_rotation<T: Real>(m: &Matrix3<T>) -> Result<Matrix3<T>, ProcrustesError> {
    polar(m).map(|p| p.rotation)
}

/// A fitted rotation with its quality.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProcrustesFit<T> {
    /// `Q`, mapping `from` vectors onto `to` vectors: `to ≈ Q·from`.
    pub rotation: Matrix3<T>,
    /// Weighted RMS of `|to − Q·from|` (same unit as the vectors), from the accumulated sums
    /// (`Σw|y|² + Σw|x|² − 2·tr(QᵀH)`; absolute error about ε·(|x|² + |y|²)).
    pub rms: T,
    /// The unconstrained optimum was a reflection (e.g. mirrored or near-coplanar data).
    pub reflected: bool,
    /// `(σ₂ + d·σ₃)/σ₁` of the cross-covariance: how well the rotation is determined.
    pub conditioning: T,
    /// Number of pairs.
    pub count: usize,
}

/// Streaming accumulator for the weighted orthogonal Procrustes problem (fixed memory).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Procrustes<T> {
    h: Matrix3<T>,
    sum_w: T,
    sum_xx: T,
    sum_yy: T,
    count: usize,
    bad: bool,
}

impl<T: Real> Default for Procrustes<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Real> Procrustes<T> {
    /// An empty accumulator.
    pub fn new() -> Self {
        Procrustes {
            h: Matrix3::zeros(),
            sum_w: T::zero(),
            sum_xx: T::zero(),
            sum_yy: T::zero(),
            count: 0,
            bad: false,
        }
    }

    /// Adds a pair with weight 1: `to ≈ Q·from`.
    pub fn add(&mut self, from: &Vector3<T>, to: &Vector3<T>) {
        self.add_weighted(from, to, T::one());
    }

    /// Adds a pair with weight `w ≥ 0`. A non-finite vector or a negative or non-finite weight
    /// makes [`solve`](Self::solve) fail with [`ProcrustesError::NonFinite`].
    pub fn add_weighted(&mut self, from: &Vector3<T>, to: &Vector3<T>, w: T) {
        let finite = from.iter().chain(to.iter()).all(|x| x.is_finite());
        if !(finite && w.is_finite() && w >= T::zero()) {
            self.bad = true;
            return;
        }
        self.h += to * from.transpose() * w;
        self.sum_w += w;
        self.sum_xx += from.norm_squared() * w;
        self.sum_yy += to.norm_squared() * w;
        self.count += 1;
    }

    /// Number of pairs added.
    pub fn count(&self) -> usize {
        self.count
    }

    /// The weighted cross-covariance `H = Σ wᵢ·toᵢ·fromᵢᵀ`.
    pub fn cross_covariance(&self) -> Matrix3<T> {
        self.h
    }

    /// The rotation minimising `Σ wᵢ |toᵢ − Q·fromᵢ|²`. Errors as [`polar`]; no pairs (or zero
    /// total weight) is [`ProcrustesError::Degenerate`].
    pub fn solve(&self) -> Result<ProcrustesFit<T>, ProcrustesError> {
        if self.bad {
            return Err(ProcrustesError::NonFinite);
        }
        if !(self.sum_w > T::zero()) {
            return Err(ProcrustesError::Degenerate);
        }
        let p = polar(&self.h)?;
        // Σw|y − Qx|² = Σw|y|² + Σw|x|² − 2·tr(QᵀH), and tr(QᵀH) = tr(S).
        let sse = self.sum_yy + self.sum_xx - p.symmetric.trace() * c::<T>(2.0);
        let rms = (sse.max(T::zero()) / self.sum_w).sqrt();
        Ok(ProcrustesFit {
            rotation: p.rotation,
            rms,
            reflected: p.reflected,
            conditioning: p.conditioning,
            count: self.count,
        })
    }
}

/// The rotation `Q` minimising `Σ |to − Q·from|²` over `(from, to)` pairs (unit weights).
///
/// ```
/// use ecompass_core::fit::procrustes::procrustes;
/// use nalgebra::{Rotation3, Vector3};
/// let q = Rotation3::from_euler_angles(0.1, -0.2, 0.3).into_inner();
/// let xs = [Vector3::x(), Vector3::y(), Vector3::z()];
/// let fit = procrustes(xs.iter().map(|x| (*x, q * x))).unwrap();
/// assert!((fit.rotation - q).norm() < 1e-12);
/// ```
pub fn procrustes<T: Real, I>(pairs: I) -> Result<ProcrustesFit<T>, ProcrustesError>
where
    I: IntoIterator<Item = (Vector3<T>, Vector3<T>)>,
{
    let mut acc = Procrustes::new();
    for (from, to) in pairs {
        acc.add(&from, &to);
    }
    acc.solve()
}

/// As [`procrustes`], with a weight per pair: items `(from, to, weight)`.
pub fn procrustes_weighted<T: Real, I>(pairs: I) -> Result<ProcrustesFit<T>, ProcrustesError>
where
    I: IntoIterator<Item = (Vector3<T>, Vector3<T>, T)>,
{
    let mut acc = Procrustes::new();
    for (from, to, w) in pairs {
        acc.add_weighted(&from, &to, w);
    }
    acc.solve()
}
