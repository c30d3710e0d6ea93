//! The algebraic quadric fit (steps 1-3 of the [module documentation](super)): the rough pass
//! that sets the frame, the weighted least-squares quadric restricted to the model's subspace,
//! and the rejection passes that refit it on the inliers.

use super::{
    finite9, model_basis, symmetric_sqrt, to_input_units, valid_point, visit, Ellipsoid,
    EllipsoidError, EllipsoidModel, Frame, Histogram, Layout, Params, Points, Projected, M9, V9,
};
use crate::fit::coverage::Coverage;
use crate::fit::numeric::Normal;
use crate::{c, Real};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};

/// The nine terms of the general quadric for a point: `[x², y², z², 2xy, 2xz, 2yz, 2x, 2y, 2z]`.
#[inline]
fn quadric_row<T: Real>(y: &Vector3<T>) -> [T; 9] {
    let two = y * c::<T>(2.0);
    [
        y.x * y.x,
        y.y * y.y,
        y.z * y.z,
        two.x * y.y,
        two.x * y.z,
        two.y * y.z,
        two.x,
        two.y,
        two.z,
    ]
}

/// Below this ratio of smallest to largest covariance eigenvalue (out-of-plane rms under 1% of
/// the spread), the points are planar for the 3-D models.
pub(super) const PLANAR_RATIO: f64 = 1e-4;

#[derive(Debug, Clone, Copy)]
pub(super) struct Prepared<T> {
    pub(super) frame: Frame<T>,
    pub(super) valid: usize,
    pub(super) skipped: usize,
    /// Pass 2 and the fits before the final step use every `stride`-th point.
    pub(super) stride: usize,
    /// Σw over the valid points of the subsample.
    pub(super) weight: T,
    /// Covariance eigenvalues over the largest, ascending.
    pub(super) relative_eigenvalues: Vector3<T>,
    /// Covariance eigenvectors, columns in ascending eigenvalue order (column 0: plane normal).
    pub(super) axes: Matrix3<T>,
    pub(super) normal: M9<T>,
    pub(super) rhs: V9<T>,
    pub(super) input_coverage: Coverage<T>,
}

pub(super) fn prepare<T: Real, P: Points<T> + ?Sized>(
    points: &P,
    with_coverage: bool,
    subsample: usize,
) -> Result<Prepared<T>, EllipsoidError> {
    // Pass 1: weighted mean and covariance, shifted by the first valid point.
    let mut shift: Option<Vector3<T>> = None;
    let (mut valid, mut skipped) = (0usize, 0usize);
    let mut sw = T::zero();
    let mut s1 = Vector3::<T>::zeros();
    let mut s2 = [T::zero(); 6];
    visit(points, 1, |x, w| {
        if !valid_point(&x, w) {
            skipped += 1;
            return;
        }
        let origin = *shift.get_or_insert(x);
        let d = x - origin;
        valid += 1;
        sw += w;
        let wd = d * w;
        s1 += wd;
        let [xx, yy, zz, xy, xz, yz] = &mut s2;
        *xx += wd.x * d.x;
        *yy += wd.y * d.y;
        *zz += wd.z * d.z;
        *xy += wd.x * d.y;
        *xz += wd.x * d.z;
        *yz += wd.y * d.z;
    });
    let [xx, yy, zz, xy, xz, yz] = s2;
    let s2 = Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz);
    let Some(origin) = shift else {
        return Err(EllipsoidError::TooFewPoints { valid, needed: 1 });
    };
    if !(sw.is_finite() && sw > T::zero()) {
        return Err(EllipsoidError::Singular);
    }
    let delta = s1 / sw;
    let mean = origin + delta;
    let cov = s2 / sw - delta * delta.transpose();
    let cov = (cov + cov.transpose()) * c::<T>(0.5);
    let spread2 = cov.trace();
    if !(spread2.is_finite() && mean.iter().all(|v| v.is_finite())) {
        return Err(EllipsoidError::Singular);
    }
    let eps = T::default_epsilon();
    let spread = spread2.max(T::zero()).sqrt();
    if spread <= eps * c(100.0) * (mean.norm() + spread) || valid < 2 {
        return Err(EllipsoidError::Identical);
    }
    let eigen = SymmetricEigen::new(cov);
    let mut order = [0usize, 1, 2];
    let ev = eigen.eigenvalues;
    let value = |i: usize| match i {
        0 => ev.x,
        1 => ev.y,
        _ => ev.z,
    };
    order.sort_unstable_by(|&a, &b| {
        value(a)
            .partial_cmp(&value(b))
            .unwrap_or(core::cmp::Ordering::Equal)
    });
    let [i0, i1, i2] = order;
    let largest = value(i2);
    let relative = Vector3::new(value(i0), value(i1), largest) / largest;
    let axes = Matrix3::from_columns(&[
        eigen.eigenvectors.column(i0).into_owned(),
        eigen.eigenvectors.column(i1).into_owned(),
        eigen.eigenvectors.column(i2).into_owned(),
    ]);
    // Rounding of the coordinates alone gives relative eigenvalues ~ (ε·|x|/spread)².
    let rounding = eps * c(100.0) * (T::one() + mean.norm() / spread);
    let degenerate = c::<T>(1e-8) + rounding * rounding;
    if relative.y < degenerate {
        return Err(EllipsoidError::Collinear);
    }
    let mean_weight = sw / c::<T>(valid as f64);
    let frame = Frame {
        centre: mean,
        scale: spread,
        inv_scale: spread.recip(),
        mean_weight,
        inv_mean_weight: mean_weight.recip(),
    };

    // Pass 2: the algebraic normal equations and the coverage of the raw directions (on the
    // subsample).
    let total = valid + skipped;
    let stride = if subsample > 0 && total > subsample {
        total / subsample
    } else {
        1
    };
    let mut normal = Normal::new();
    let mut sub_weight = T::zero();
    let mut input_coverage = Coverage::new();
    visit(points, stride, |x, w| {
        if !valid_point(&x, w) {
            return;
        }
        let y = frame.map(&x);
        normal.add(&quadric_row(&y), w, T::one());
        sub_weight += w;
        if with_coverage {
            input_coverage.add_weighted(&y, w);
        }
    });
    let (normal, rhs) = normal.finish();
    Ok(Prepared {
        frame,
        valid,
        skipped,
        stride,
        weight: sub_weight,
        relative_eigenvalues: relative,
        axes,
        normal,
        rhs,
        input_coverage,
    })
}

/// Largest semi-axis ratio to the rough radius accepted from the algebraic fit (both ways).
const AXIS_LIMIT: f64 = 1e3;

/// The ellipsoid of a quadric `v`, and its normalisation `k = 1 + cᵀAc`.
fn ellipsoid_from_quadric<T: Real>(v: &V9<T>) -> Result<(Params<T>, T), EllipsoidError> {
    let [a00, a11, a22, a01, a02, a12, b0, b1, b2]: [T; 9] = (*v).into();
    let a = Matrix3::new(a00, a01, a02, a01, a11, a12, a02, a12, a22);
    let b = Vector3::new(b0, b1, b2);
    let a_inv = a.try_inverse().ok_or(EllipsoidError::NotAnEllipsoid)?;
    let centre = -(a_inv * b);
    let k = T::one() + centre.dot(&(a * centre));
    if !(k.is_finite() && k != T::zero()) {
        return Err(EllipsoidError::NotAnEllipsoid);
    }
    let an = a / k;
    let eigen = SymmetricEigen::new(an);
    let (lo, hi): (T, T) = (
        c(1.0 / (AXIS_LIMIT * AXIS_LIMIT)),
        c(AXIS_LIMIT * AXIS_LIMIT),
    );
    if !eigen
        .eigenvalues
        .iter()
        .all(|&l| l.is_finite() && l > lo && l < hi)
    {
        return Err(EllipsoidError::NotAnEllipsoid);
    }
    let w = symmetric_sqrt(&an).ok_or(EllipsoidError::NotAnEllipsoid)?;
    if !centre.iter().all(|x| x.is_finite()) {
        return Err(EllipsoidError::NotAnEllipsoid);
    }
    Ok((Params { centre, w }, k))
}

/// The algebraic solution, and the RMS of its residual estimated from the normal equations
/// alone: `Σw(Dv − 1)² = vᵀHv − 2vᵀg + Σw`, and `Dv − 1 = k·((1 + r)² − 1) ≈ 2k·r` near the
/// surface, with `k = 1 + cᵀAc` the normalisation. Not robust (outliers inflate it): used only
/// as the first rejection threshold.
pub(super) fn solve_algebraic<T: Real>(
    h: &M9<T>,
    g: &V9<T>,
    weight: T,
    model: EllipsoidModel,
    axes: &Matrix3<T>,
) -> Result<(Params<T>, T), EllipsoidError> {
    let (basis, k) = model_basis(model, axes, Layout::QUADRIC);
    let v = Projected::new(h, g, &basis, k)?.solve(T::zero());
    if !finite9(&v) {
        return Err(EllipsoidError::Singular);
    }
    let (params, norm) = ellipsoid_from_quadric(&v)?;
    let sum = (v.dot(&(h * v)) - (v.dot(g) * c(2.0)) + weight).max(T::zero());
    let rms = (sum / weight).sqrt() / (norm.abs() * c(2.0));
    Ok((params, rms))
}

/// One pass: the algebraic normal equations over the points whose residual w.r.t. `current`
/// is within `threshold`, and the histogram of all residuals.
pub(super) fn algebraic_pass<T: Real, P: Points<T> + ?Sized>(
    points: &P,
    frame: &Frame<T>,
    current: &Params<T>,
    threshold: T,
) -> (M9<T>, V9<T>, T, Histogram<T>) {
    let mut normal = Normal::new();
    let mut hist = Histogram::new();
    let mut weight = T::zero();
    visit(points, 1, |x, w| {
        if !valid_point(&x, w) {
            return;
        }
        let y = frame.map(&x);
        let z = current.residual(&y) * frame.standardise(w);
        hist.add(z, T::one());
        if z.abs() <= threshold {
            normal.add(&quadric_row(&y), w, T::one());
            weight += w;
        }
    });
    let (h, g) = normal.finish();
    (h, g, weight, hist)
}

/// The plain algebraic fit of step 2 alone (two passes, no rejection, no refinement): the
/// classic least-squares quadric, for comparison and as a cheap estimate.
///
/// # Errors
/// As [`fit`](super::fit).
pub fn fit_algebraic<T: Real, P: Points<T> + ?Sized>(
    points: &P,
    model: EllipsoidModel,
) -> Result<Ellipsoid<T>, EllipsoidError> {
    let prepared = prepare(points, false, 0)?;
    check_model(&prepared, model)?;
    let (params, _) = solve_algebraic(
        &prepared.normal,
        &prepared.rhs,
        prepared.weight,
        model,
        &prepared.axes,
    )?;
    to_input_units(&prepared.frame, &params)
}

pub(super) fn check_model<T: Real>(
    prepared: &Prepared<T>,
    model: EllipsoidModel,
) -> Result<(), EllipsoidError> {
    let needed = model.parameters();
    if prepared.valid < needed {
        return Err(EllipsoidError::TooFewPoints {
            valid: prepared.valid,
            needed,
        });
    }
    if model != EllipsoidModel::Circle && prepared.relative_eigenvalues.x < c(PLANAR_RATIO) {
        return Err(EllipsoidError::Planar);
    }
    Ok(())
}
