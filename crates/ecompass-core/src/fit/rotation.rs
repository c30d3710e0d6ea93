//! Rotation and small symmetric-eigen helpers shared by the fits: the cross-product matrix, the
//! exponential map, angles (between vectors, of a rotation, wrapped to (−π, π]) and sorted
//! eigenpairs of a symmetric 3×3 matrix.

use crate::{c, Real};
use nalgebra::{Matrix3, Rotation3, SymmetricEigen, Vector3};

/// The cross-product matrix `[v]×`: `skew(v)·x = v × x`.
pub(crate) fn skew<T: Real>(v: &Vector3<T>) -> Matrix3<T> {
    let o = T::zero();
    Matrix3::new(o, -v.z, v.y, v.z, o, -v.x, -v.y, v.x, o)
}

/// `exp([v]×)`: the rotation by `|v|` radians about `v` (nalgebra's Rodrigues formula,
/// accurate for small `|v|`).
pub(crate) fn exp_so3<T: Real>(v: &Vector3<T>) -> Matrix3<T> {
    Rotation3::new(*v).into_inner()
}

/// The angle between two non-zero vectors, radians in [0, π], as `atan2(|a × b|, a·b)`
/// (accurate near 0 and π, unlike `acos` of the normalised dot product).
pub(crate) fn angle_between<T: Real>(a: &Vector3<T>, b: &Vector3<T>) -> T {
    a.cross(b).norm().atan2(a.dot(b))
}

/// Wraps an angle to (−π, π] by adding or subtracting 2π at most once, so the input must lie in
/// (−3π, 3π] (as a sum or difference of two wrapped angles does); one rounding.
pub(crate) fn wrap_pi<T: Real>(x: T) -> T {
    let pi = T::pi();
    let two_pi = T::two_pi();
    let mut y = x;
    if y > pi {
        y -= two_pi;
    } else if y <= -pi {
        y += two_pi;
    }
    y
}

/// Eigenpairs `(λ, v)` of a symmetric 3×3 matrix (symmetrised first), in ascending order of
/// `λ`; `None` if any value or vector entry is not finite. The decomposition is backward
/// stable: eigenvalues to about `ε·‖m‖`, eigenvectors of close eigenvalues only as a subspace.
pub(crate) fn eigen_sorted<T: Real>(m: &Matrix3<T>) -> Option<[(T, Vector3<T>); 3]> {
    let sym = (m + m.transpose()) * c::<T>(0.5);
    let eigen = SymmetricEigen::new(sym);
    let mut pairs: [(T, Vector3<T>); 3] = core::array::from_fn(|i| {
        (
            eigen.eigenvalues.get(i).copied().unwrap_or_else(T::zero),
            eigen.eigenvectors.column(i).into_owned(),
        )
    });
    if !pairs
        .iter()
        .all(|(l, v)| l.is_finite() && v.iter().all(|x| x.is_finite()))
    {
        return None;
    }
    pairs.sort_unstable_by(|a, b| a.0.partial_cmp(&b.0).unwrap_or(core::cmp::Ordering::Equal));
    Some(pairs)
}

/// The rotation angle of a rotation matrix, in radians, in [0, π]: `acos((tr Q − 1)/2)`,
/// computed as `atan2(|axis|, cos)` for accuracy near 0 and π.
pub fn rotation_angle<T: Real>(q: &Matrix3<T>) -> T {
    let two = c::<T>(2.0);
    let cos = (q.trace() - T::one()) / two;
    let axis = Vector3::new(q.m32 - q.m23, q.m13 - q.m31, q.m21 - q.m12);
    (axis.norm() / two).atan2(cos)
}

/// The angle ([`rotation_angle`]) and unit axis of a rotation matrix; the axis is zero when
/// the antisymmetric part vanishes (no rotation, or exactly π, where the axis is not read off
/// the antisymmetric part).
pub(crate) fn angle_axis<T: Real>(r: &Matrix3<T>) -> (T, Vector3<T>) {
    let angle = rotation_angle(r);
    let w = Vector3::new(r.m32 - r.m23, r.m13 - r.m31, r.m21 - r.m12);
    let n = w.norm();
    let axis = if n > T::zero() && n.is_finite() {
        w / n
    } else {
        Vector3::zeros()
    };
    (angle, axis)
}
