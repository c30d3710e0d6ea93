//! Orthogonal Procrustes and the projection onto SO(3), against rotations built independently
//! (nalgebra's axis-angle constructor) and the simulator's random generator.
#![allow(clippy::unwrap_used, clippy::indexing_slicing, clippy::panic)]

use ecompass_core::fit::procrustes::{
    nearest_rotation, polar, procrustes, procrustes_weighted, rotation_angle, Procrustes,
    ProcrustesError,
};
use ecompass_core::Real;
use ecompass_sim::Rng;
use nalgebra::{Matrix3, Rotation3, Unit, Vector3};

fn cv<T: Real>(x: [f64; 3]) -> Vector3<T> {
    Vector3::new(
        nalgebra::convert(x[0]),
        nalgebra::convert(x[1]),
        nalgebra::convert(x[2]),
    )
}

fn to64<T: Real>(m: &Matrix3<T>) -> Matrix3<f64> {
    m.map(|x| nalgebra::try_convert::<T, f64>(x).unwrap())
}

fn random_rotation(rng: &mut Rng, angle: f64) -> Matrix3<f64> {
    let axis = Unit::new_normalize(Vector3::from(rng.unit_vector()));
    Rotation3::from_axis_angle(&axis, angle).into_inner()
}

fn is_rotation(q: &Matrix3<f64>, tol: f64) -> bool {
    (q.transpose() * q - Matrix3::identity()).amax() < tol && (q.determinant() - 1.0).abs() < tol
}

/// Noisy pairs y = Q·x + n: the fit recovers Q to the noise level, σ/√n per axis.
fn recovers_rotation_from_noisy_pairs<T: Real>(tol: f64) {
    let mut rng = Rng::new(7);
    for trial in 0..20 {
        let angle = rng.uniform_range(0.0, 3.1);
        let q = random_rotation(&mut rng, angle);
        let sigma = 0.01;
        let n = 200;
        let mut acc = Procrustes::<T>::new();
        for _ in 0..n {
            let x = Vector3::from(rng.unit_vector());
            let noise = Vector3::from(rng.normal3()) * sigma;
            let y = q * x + noise;
            acc.add(&cv(x.into()), &cv(y.into()));
        }
        let fit = acc.solve().unwrap();
        let got = to64(&fit.rotation);
        assert!(
            is_rotation(&got, tol),
            "trial {trial}: not a rotation: {got}"
        );
        let err = rotation_angle(&(got * q.transpose()));
        // Each axis is seen by ~2/3 of the pairs with σ per component: σ/√(2n/3) rad.
        let expected = sigma / (2.0 * n as f64 / 3.0).sqrt();
        assert!(
            err < 5.0 * expected + tol,
            "trial {trial}: error {err} rad vs {expected}"
        );
        // The residual RMS is the noise: σ per component, three components.
        let rms: f64 = nalgebra::try_convert(fit.rms).unwrap();
        assert!(
            (rms / (sigma * 3f64.sqrt()) - 1.0).abs() < 0.15,
            "rms {rms}"
        );
        assert!(!fit.reflected);
        assert_eq!(fit.count, n);
    }
}

#[test]
fn noisy_pairs_f64() {
    recovers_rotation_from_noisy_pairs::<f64>(1e-12);
}

#[test]
fn noisy_pairs_f32() {
    recovers_rotation_from_noisy_pairs::<f32>(2e-6);
}

#[test]
fn exact_pairs_and_weights() {
    let mut rng = Rng::new(3);
    let q = random_rotation(&mut rng, 2.0);
    let xs: Vec<Vector3<f64>> = (0..5).map(|_| Vector3::from(rng.unit_vector())).collect();
    let fit = procrustes(xs.iter().map(|x| (*x, q * x))).unwrap();
    assert!((fit.rotation - q).amax() < 1e-12);
    assert!(fit.rms < 1e-7);
    // A heavily weighted outlier pulls the fit; a zero weight ignores it.
    let outlier = (Vector3::x(), Vector3::y());
    let with = |w: f64| {
        procrustes_weighted(
            xs.iter()
                .map(|x| (*x, q * x, 1.0))
                .chain(core::iter::once((outlier.0, outlier.1, w))),
        )
        .unwrap()
    };
    assert!((with(0.0).rotation - q).amax() < 1e-12);
    assert!(rotation_angle(&(with(100.0).rotation * q.transpose())) > 0.5);
}

/// Two non-parallel directions determine the rotation (rank 2 cross-covariance).
#[test]
fn two_directions_suffice() {
    let q = Rotation3::from_euler_angles(0.3, -0.5, 1.1).into_inner();
    let a = Vector3::new(1.0, 0.2, 0.0).normalize();
    let b = Vector3::new(0.0, 1.0, 0.5).normalize();
    let fit = procrustes([(a, q * a), (b, q * b)]).unwrap();
    assert!((fit.rotation - q).amax() < 1e-12);
}

/// The reflection case: the best orthogonal map of the data is a mirror; the result is the
/// best *proper* rotation, det +1.
#[test]
fn reflection_gives_a_proper_rotation() {
    let mirror = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0));
    let q = Rotation3::from_euler_angles(0.2, 0.4, -0.7).into_inner();
    // Anisotropic cloud (σ₃ ≠ σ₂), mirrored then rotated.
    let xs = [
        Vector3::new(3.0, 0.0, 0.0),
        Vector3::new(-3.0, 0.0, 0.0),
        Vector3::new(0.0, 2.0, 0.0),
        Vector3::new(0.0, -2.0, 0.0),
        Vector3::new(0.0, 0.0, 1.0),
        Vector3::new(0.0, 0.0, -1.0),
    ];
    let fit = procrustes(xs.iter().map(|x| (*x, q * mirror * x))).unwrap();
    assert!(fit.reflected);
    assert!(is_rotation(&fit.rotation, 1e-12));
    // The best rotation keeps the two large axes and flips the small one: q·diag(1, 1, −1)·mirror
    // = q (the flip undoes the mirror on the smallest axis).
    assert!((fit.rotation - q).amax() < 1e-9, "{}", fit.rotation);

    // nearest_rotation on a matrix with negative determinant.
    let m = Matrix3::from_diagonal(&Vector3::new(3.0f64, 2.0, -1.0));
    let r = nearest_rotation(&m).unwrap();
    assert!((r - Matrix3::identity()).amax() < 1e-12);
    let p = polar(&m).unwrap();
    assert!(p.reflected);
    assert!((p.rotation * p.symmetric - m).amax() < 1e-12);
    assert!((p.conditioning - 1.0 / 3.0).abs() < 1e-12);
}

#[test]
fn nearest_rotation_projects_noisy_matrices() {
    let mut rng = Rng::new(11);
    for _ in 0..50 {
        let angle = rng.uniform_range(0.0, 3.0);
        let q = random_rotation(&mut rng, angle);
        let noise = Matrix3::from_fn(|_, _| rng.normal() * 1e-3);
        let r = nearest_rotation(&(q * 2.5 + noise)).unwrap();
        assert!(is_rotation(&r, 1e-12));
        assert!(rotation_angle(&(r * q.transpose())) < 5e-3);
        // f32: same projection to single precision.
        let r32 = nearest_rotation(&(q * 2.5 + noise).cast::<f32>()).unwrap();
        assert!((to64(&r32) - r).amax() < 1e-5);
    }
}

#[test]
fn polar_decomposition_reconstructs() {
    let q = Rotation3::from_euler_angles(-0.4, 0.1, 2.0).into_inner();
    let s = Matrix3::new(1.03, 0.01, -0.02, 0.01, 0.97, 0.005, -0.02, 0.005, 1.01);
    let p = polar(&(q * s)).unwrap();
    assert!((p.rotation - q).amax() < 1e-12);
    assert!((p.symmetric - s).amax() < 1e-12);
    assert!(!p.reflected);
}

#[test]
fn degenerate_and_invalid_inputs() {
    // All pairs along one direction: the rotation about it is free.
    let q = Rotation3::from_euler_angles(0.1, 0.2, 0.3).into_inner();
    let x = Vector3::new(0.0, 0.0, 1.0);
    assert_eq!(
        procrustes([(x, q * x), (x * 2.0, q * x * 2.0)]).unwrap_err(),
        ProcrustesError::Degenerate
    );
    assert_eq!(
        procrustes::<f64, _>(core::iter::empty()).unwrap_err(),
        ProcrustesError::Degenerate
    );
    assert_eq!(
        nearest_rotation(&Matrix3::<f64>::zeros()).unwrap_err(),
        ProcrustesError::Degenerate
    );
    // Reflection with σ₂ = σ₃: no unique nearest rotation.
    let m = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0));
    assert_eq!(
        nearest_rotation(&m).unwrap_err(),
        ProcrustesError::Degenerate
    );
    let mut bad = Matrix3::<f32>::identity();
    bad.m12 = f32::NAN;
    assert_eq!(
        nearest_rotation(&bad).unwrap_err(),
        ProcrustesError::NonFinite
    );
    let mut acc = Procrustes::<f64>::new();
    acc.add(&Vector3::x(), &Vector3::y());
    acc.add_weighted(&Vector3::y(), &Vector3::z(), -1.0);
    assert_eq!(acc.solve().unwrap_err(), ProcrustesError::NonFinite);
    assert!(ProcrustesError::Degenerate
        .to_string()
        .contains("do not span at least a plane"));
}

#[test]
fn rotation_angle_of_known_rotations() {
    for angle in [0.0f64, 1e-6, 0.5, 2.0, 3.1] {
        let q = Rotation3::from_axis_angle(&Vector3::y_axis(), angle).into_inner();
        assert!((rotation_angle(&q) - angle).abs() < 1e-9, "{angle}");
    }
}
