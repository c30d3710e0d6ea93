//! **Baseline only**: the seed paper's calibration *as printed*, kept to measure what the
//! project's fits gain over it. Do not use it to calibrate a compass: it ignores placement errors
//! of the six positions, hand motion, outliers and — most costly — the rotation between the
//! magnetometer and the accelerometer (2-3° of heading for a 2° misalignment). The recommended
//! path is [`accel`](super::accel) (eq. 6 refined by the sphere constraint and Procrustes),
//! [`ellipsoid`](super::ellipsoid) (robust) and [`misalignment`](super::misalignment).
//!
//! Built only with the crate's `baseline` feature (off by default), so that a firmware or an
//! application cannot pick it up by accident.
//!
//! - [`accel_eq6`]: accelerometer, seed eq. 5-6. Plain least squares `Y = w·X` over every sample
//!   of the six positions of Table 1 (each row `w = [Rx Ry Rz 1]`, `Y` the Table 1 gravity), no
//!   refinement.
//! - [`mag_plain_ellipsoid`]: magnetometer, seed eq. 9 with `P` the symmetric ellipsoid matrix:
//!   the algebraic quadric fit `‖D·v − 1‖²` with rows `[x², y², z², 2xy, 2xz, 2yz, 2x, 2y, 2z]`,
//!   centre `c = −A⁻¹b`, `W = (A/(1 + cᵀAc))^½`, `P = field·W`, `P0 = c`. No robust step, no
//!   geometric refinement, no misalignment.
//!
//! Numerics (the only liberty taken with "as printed"): both fits centre and scale the raw data
//! before forming normal equations (the accelerometer by the first sample's norm, in one pass;
//! the magnetometer by the min/max midpoint and half-range of a first pass), accumulate sums in
//! blocks, and solve by Cholesky with a check, so the result does not depend on the raw unit and
//! `f32` works.

use super::misalignment::Sum;
use super::{Position, Samples};
use crate::{c, AccelCalibration, MagCalibration, Real};
use nalgebra::{Cholesky, Matrix3, Matrix4, Matrix4x3, SMatrix, SVector, SymmetricEigen, Vector3};

/// Why a baseline fit failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeedError {
    /// No (finite) sample of this Table 1 position: eq. 6 needs all six.
    MissingPosition(Position),
    /// Fewer finite samples than parameters (9 for the ellipsoid).
    TooFewSamples,
    /// The normal equations are singular or too ill-conditioned to solve.
    Singular,
    /// The fitted quadric is not an ellipsoid (its matrix is not positive definite).
    NotAnEllipsoid,
    /// The result is not finite.
    NonFinite,
}

impl core::fmt::Display for SeedError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::MissingPosition(p) => write!(f, "seed eq. 6: no samples of {p}"),
            Self::TooFewSamples => f.write_str("seed fit: too few finite samples"),
            Self::Singular => f.write_str("seed fit: singular normal equations"),
            Self::NotAnEllipsoid => {
                f.write_str("seed ellipsoid fit: the quadric is not an ellipsoid")
            }
            Self::NonFinite => f.write_str("seed fit: non-finite result"),
        }
    }
}

/// Reciprocal condition number below which normal equations count as singular.
fn min_rcond<T: Real>() -> T {
    T::default_epsilon().sqrt() * c(0.1)
}

/// `λ_min/λ_max` from the eigenvalues of a symmetric positive semi-definite matrix, or `None`.
fn rcond<T: Real>(eigenvalues: &[T]) -> Option<T> {
    let lo = eigenvalues.iter().copied().reduce(|a, b| a.min(b))?;
    let hi = eigenvalues.iter().copied().reduce(|a, b| a.max(b))?;
    (hi > T::zero() && lo.is_finite()).then(|| lo.max(T::zero()) / hi)
}

/// **Baseline**: the accelerometer by seed eq. 6, plain least squares over all samples of the
/// six positions of Table 1, `A = P·R + P0`.
///
/// `samples` yields `(position, raw reading)`; each sample is one row of `w` (so a position
/// with more samples weighs more, as in the paper); non-finite readings are skipped. One pass,
/// fixed memory: the 4×4 `wᵀw` and 4×3 `wᵀY`. Every position must be present, since fewer leave
/// `wᵀw` nearly singular. Error bound: exact for noise-free readings of a linear sensor placed
/// exactly; a placement error of ε rad in a position enters `P` directly, at about ε/6 per
/// position (the reason the project refines it).
pub fn accel_eq6<T: Real, I>(samples: I) -> Result<AccelCalibration<T>, SeedError>
where
    I: IntoIterator<Item = (Position, Vector3<T>)>,
{
    let mut seen = [false; 6];
    let mut scale: Option<T> = None;
    let mut ww = Sum::new(Matrix4::<T>::zeros());
    let mut wy = Sum::new(Matrix4x3::<T>::zeros());
    for (position, raw) in samples {
        let norm = raw.norm();
        if !norm.is_finite() {
            continue;
        }
        // Scale rows by the first sample's norm (≈ 1 g in raw units) for conditioning.
        let k = *scale.get_or_insert_with(|| if norm > T::zero() { norm } else { T::one() });
        let r = raw / k;
        let w = nalgebra::Vector4::new(r.x, r.y, r.z, T::one());
        ww.add(w * w.transpose());
        wy.add(w * position.gravity::<T>().transpose());
        if let Some(s) = seen.get_mut(usize::from(position.number()).saturating_sub(1)) {
            *s = true;
        }
    }
    if let Some(missing) = Position::ALL
        .iter()
        .zip(seen.iter())
        .find_map(|(p, s)| (!s).then_some(*p))
    {
        return Err(SeedError::MissingPosition(missing));
    }
    let k = scale.ok_or(SeedError::TooFewSamples)?;
    let ww = ww.value();
    let eig = SymmetricEigen::try_new(ww, T::default_epsilon(), 1000).ok_or(SeedError::Singular)?;
    if !(rcond(eig.eigenvalues.as_slice()).ok_or(SeedError::Singular)? > min_rcond()) {
        return Err(SeedError::Singular);
    }
    let x = Cholesky::new(ww)
        .ok_or(SeedError::Singular)?
        .solve(&wy.value());
    // X = [Pᵀ; P0ᵀ] for rows scaled by 1/k.
    let p: Matrix3<T> = x.fixed_view::<3, 3>(0, 0).transpose() / k;
    let p0: Vector3<T> = x.fixed_view::<1, 3>(3, 0).transpose();
    let cal = AccelCalibration::from_parts(&p, &p0);
    if cal.is_valid() {
        Ok(cal)
    } else {
        Err(SeedError::NonFinite)
    }
}

/// **Baseline**: the magnetometer by a plain algebraic ellipsoid fit, `M = P·(R − P0)` with
/// `P = field·W` symmetric (no misalignment step), so `|M| = field` on the fitted ellipsoid.
///
/// Reads `sample.mag` (raw) of every sample, skipping non-finite ones; two passes (range, then
/// the 9×9 normal equations in coordinates centred on the min/max midpoint and scaled by the
/// half-range). Fails with a typed error when the data do not determine an ellipsoid
/// (reciprocal condition of the 9×9 below `0.1·√ε`, e.g. a planar turn) or the quadric is not
/// one. Error bound: exact for noise-free data on an ellipsoid; with noise, biased towards
/// smaller axes by about σ²/r (the algebraic fit is not the geometric one).
pub fn mag_plain_ellipsoid<T: Real, S: Samples<T> + ?Sized>(
    samples: &S,
    field: T,
) -> Result<MagCalibration<T>, SeedError> {
    let finite = |v: &Vector3<T>| v.iter().all(|x| x.is_finite());
    let mut lo = Vector3::repeat(T::max_value().unwrap_or_else(T::one));
    let mut hi = -lo;
    let mut n = 0usize;
    samples.for_each(|s| {
        if finite(&s.mag) {
            lo = lo.inf(&s.mag);
            hi = hi.sup(&s.mag);
            n += 1;
        }
    });
    if n < 9 {
        return Err(SeedError::TooFewSamples);
    }
    let c0 = (lo + hi) * c::<T>(0.5);
    let r0 = ((hi - lo) * c::<T>(0.5)).max();
    if !(r0 > T::zero() && r0.is_finite()) {
        return Err(SeedError::Singular);
    }
    let inv_r0 = T::one() / r0;
    let mut dd = Sum::new(SMatrix::<T, 9, 9>::zeros());
    let mut d1 = Sum::new(SVector::<T, 9>::zeros());
    samples.for_each(|s| {
        if finite(&s.mag) {
            let u = (s.mag - c0) * inv_r0;
            let two: T = c(2.0);
            let row = SVector::<T, 9>::from([
                u.x * u.x,
                u.y * u.y,
                u.z * u.z,
                two * u.x * u.y,
                two * u.x * u.z,
                two * u.y * u.z,
                two * u.x,
                two * u.y,
                two * u.z,
            ]);
            dd.add(row * row.transpose());
            d1.add(row);
        }
    });
    let dd = dd.value();
    let eig = SymmetricEigen::try_new(dd, T::default_epsilon(), 1000).ok_or(SeedError::Singular)?;
    if !(rcond(eig.eigenvalues.as_slice()).ok_or(SeedError::Singular)? > min_rcond()) {
        return Err(SeedError::Singular);
    }
    let v = Cholesky::new(dd)
        .ok_or(SeedError::Singular)?
        .solve(&d1.value());
    let [a0, a1, a2, a3, a4, a5, b0, b1, b2]: [T; 9] = v.into();
    let a = Matrix3::new(a0, a3, a4, a3, a1, a5, a4, a5, a2);
    let b = Vector3::new(b0, b1, b2);
    let cu = -(a.try_inverse().ok_or(SeedError::NotAnEllipsoid)? * b);
    let k = T::one() + cu.dot(&(a * cu));
    if !(k > T::zero()) {
        return Err(SeedError::NotAnEllipsoid);
    }
    let eig =
        SymmetricEigen::try_new(a / k, T::default_epsilon(), 1000).ok_or(SeedError::NonFinite)?;
    if !(eig.eigenvalues.min() > T::zero()) {
        return Err(SeedError::NotAnEllipsoid);
    }
    let sqrt_l = eig.eigenvalues.map(|l| l.sqrt());
    let wu = eig.eigenvectors * Matrix3::from_diagonal(&sqrt_l) * eig.eigenvectors.transpose();
    // Back to raw units: u = (R − c0)/r0, so W = W_u / r0 and c = c0 + r0·c_u.
    let w = (wu + wu.transpose()) * (c::<T>(0.5) * inv_r0 * field);
    let centre = c0 + cu * r0;
    let cal = MagCalibration::from_parts(&w, &centre);
    if cal.is_valid() {
        Ok(cal)
    } else {
        Err(SeedError::NonFinite)
    }
}
