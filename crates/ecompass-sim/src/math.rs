//! Rotation helpers (crate-internal, except [`dcm`]).
//!
//! All transcendental functions come from `libm` so results do not depend on the platform's C
//! library; nalgebra is used only for plain matrix arithmetic.

use crate::rng::Rng;
use nalgebra::{Matrix3, Vector3};

pub(crate) type M3 = Matrix3<f64>;
pub(crate) type V3 = Vector3<f64>;

pub(crate) const DEG: f64 = core::f64::consts::PI / 180.0;

/// Roll rotation Rγ (about body x), seed eq. 10: maps a vector's coordinates into the rolled frame.
pub(crate) fn rx(a: f64) -> M3 {
    let (s, c) = (libm::sin(a), libm::cos(a));
    M3::new(1.0, 0.0, 0.0, 0.0, c, s, 0.0, -s, c)
}

/// Pitch rotation Rρ (about y), seed eq. 11.
pub(crate) fn ry(a: f64) -> M3 {
    let (s, c) = (libm::sin(a), libm::cos(a));
    M3::new(c, 0.0, -s, 0.0, 1.0, 0.0, s, 0.0, c)
}

/// Heading rotation Rψ (about z), seed eq. 12.
pub(crate) fn rz(a: f64) -> M3 {
    let (s, c) = (libm::sin(a), libm::cos(a));
    M3::new(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0)
}

/// C = Rγ·Rρ·Rψ, mapping earth (NED) vectors into the body frame (angles in radians).
pub(crate) fn dcm_m3(roll: f64, pitch: f64, heading: f64) -> M3 {
    rx(roll) * ry(pitch) * rz(heading)
}

/// The direction-cosine matrix C = Rγ·Rρ·Rψ (seed eq. 10-13) for roll γ, pitch ρ and heading ψ in
/// radians, row-major. `C · v_earth` gives the body-frame (x forward, y right, z down) coordinates
/// of an earth-frame (north, east, down) vector.
pub fn dcm(roll: f64, pitch: f64, heading: f64) -> [[f64; 3]; 3] {
    to_rows(&dcm_m3(roll, pitch, heading))
}

/// (roll, pitch, heading) in radians from C; heading in [0, 2π). Degenerate at pitch ±90°.
pub(crate) fn euler(c: &M3) -> (f64, f64, f64) {
    let roll = libm::atan2(c[(1, 2)], c[(2, 2)]);
    let pitch = libm::asin((-c[(0, 2)]).clamp(-1.0, 1.0));
    let mut heading = libm::atan2(c[(0, 1)], c[(0, 0)]);
    if heading < 0.0 {
        heading += 2.0 * core::f64::consts::PI;
    }
    if heading >= 2.0 * core::f64::consts::PI {
        heading = 0.0;
    }
    (roll, pitch, heading)
}

pub(crate) fn skew(v: &V3) -> M3 {
    M3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Active rotation of vectors by `angle` (right-handed) about the unit vector `axis`.
pub(crate) fn axis_angle(axis: &V3, angle: f64) -> M3 {
    let k = skew(axis);
    M3::identity() + k * libm::sin(angle) + k * k * (1.0 - libm::cos(angle))
}

/// exp([v]×): rotation by |v| about v/|v|.
pub(crate) fn exp_so3(v: &V3) -> M3 {
    let angle = norm(v);
    if angle < 1e-300 {
        return M3::identity();
    }
    axis_angle(&(v / angle), angle)
}

/// The rotation vector v with exp([v]×) = r, |v| ≤ π (r must be a rotation).
pub(crate) fn log_so3(r: &M3) -> V3 {
    let cos = ((r.trace() - 1.0) / 2.0).clamp(-1.0, 1.0);
    let angle = libm::acos(cos);
    let w = V3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    );
    if angle < 1e-9 {
        return w / 2.0;
    }
    if angle > core::f64::consts::PI - 1e-4 {
        // Near π the antisymmetric part vanishes; the symmetric part is cos θ·I + (1 − cos θ)·aaᵀ,
        // so aaᵀ is known exactly: take its largest column, and the sign from the small w.
        let b = ((r + r.transpose()) / 2.0 - M3::identity() * cos) / (1.0 - cos);
        let j = (0..3)
            .max_by(|&i, &k| b[(i, i)].total_cmp(&b[(k, k)]))
            .unwrap_or(0);
        let mut a = V3::new(b[(0, j)], b[(1, j)], b[(2, j)]);
        a /= norm(&a);
        if a.dot(&w) < 0.0 {
            a = -a;
        }
        return a * angle;
    }
    w * (angle / (2.0 * libm::sin(angle)))
}

/// Re-orthonormalise a nearly orthogonal matrix (Gram-Schmidt on the rows).
pub(crate) fn orthonormalize(m: &M3) -> M3 {
    let r0 = V3::new(m[(0, 0)], m[(0, 1)], m[(0, 2)]);
    let r1 = V3::new(m[(1, 0)], m[(1, 1)], m[(1, 2)]);
    let r0 = r0 / norm(&r0);
    let r1 = r1 - r0 * r0.dot(&r1);
    let r1 = r1 / norm(&r1);
    let r2 = r0.cross(&r1);
    M3::new(r0.x, r0.y, r0.z, r1.x, r1.y, r1.z, r2.x, r2.y, r2.z)
}

pub(crate) fn norm(v: &V3) -> f64 {
    libm::sqrt(v.dot(v))
}

pub(crate) fn v3(a: [f64; 3]) -> V3 {
    V3::new(a[0], a[1], a[2])
}

pub(crate) fn arr(v: &V3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

pub(crate) fn from_rows(m: &[[f64; 3]; 3]) -> M3 {
    M3::new(
        m[0][0], m[0][1], m[0][2], m[1][0], m[1][1], m[1][2], m[2][0], m[2][1], m[2][2],
    )
}

pub(crate) fn to_rows(m: &M3) -> [[f64; 3]; 3] {
    [
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ]
}

/// A rotation by exactly `angle` about a uniformly random axis.
pub(crate) fn random_rotation_by(rng: &mut Rng, angle: f64) -> M3 {
    let axis = v3(rng.unit_vector());
    axis_angle(&axis, angle)
}

/// A uniformly distributed random rotation (from a random unit quaternion).
pub(crate) fn random_rotation(rng: &mut Rng) -> M3 {
    let (w, x, y, z) = loop {
        let q = [rng.normal(), rng.normal(), rng.normal(), rng.normal()];
        let n = libm::sqrt(q.iter().map(|a| a * a).sum::<f64>());
        if n > 1e-9 {
            break (q[0] / n, q[1] / n, q[2] / n, q[3] / n);
        }
    };
    M3::new(
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - w * z),
        2.0 * (x * z + w * y),
        2.0 * (x * y + w * z),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - w * x),
        2.0 * (x * z - w * y),
        2.0 * (y * z + w * x),
        1.0 - 2.0 * (x * x + y * y),
    )
}

#[cfg(test)]
/// The rotation angle of a rotation matrix, radians in [0, π].
#[cfg(test)]
pub(crate) fn rotation_angle(r: &M3) -> f64 {
    libm::acos(((r.trace() - 1.0) / 2.0).clamp(-1.0, 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_log_round_trip_including_near_pi() {
        let mut rng = Rng::new(3);
        for k in 0..200 {
            let axis = v3(rng.unit_vector());
            let angle = if k < 20 {
                core::f64::consts::PI - 1e-7 * k as f64
            } else {
                rng.uniform_range(0.0, core::f64::consts::PI)
            };
            let r = axis_angle(&axis, angle);
            let back = exp_so3(&log_so3(&r));
            assert!((back - r).abs().max() < 1e-6, "angle {angle}");
            assert!((rotation_angle(&r) - angle).abs() < 1e-6);
        }
    }

    #[test]
    fn random_rotation_is_orthonormal() {
        let mut rng = Rng::new(5);
        for _ in 0..50 {
            let r = random_rotation(&mut rng);
            assert!((r * r.transpose() - M3::identity()).abs().max() < 1e-12);
            assert!((r.determinant() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn euler_round_trip() {
        let mut rng = Rng::new(9);
        for _ in 0..200 {
            let g = rng.uniform_range(-3.1, 3.1);
            let p = rng.uniform_range(-1.5, 1.5);
            let h = rng.uniform_range(0.0, core::f64::consts::TAU);
            let (g2, p2, h2) = euler(&dcm_m3(g, p, h));
            assert!((g - g2).abs() < 1e-9 && (p - p2).abs() < 1e-9 && (h - h2).abs() < 1e-9);
        }
    }
}
