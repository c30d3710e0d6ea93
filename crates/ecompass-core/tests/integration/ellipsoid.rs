//! Ellipsoid fit against independent truth: points synthesised on known ellipsoids
//! (rotation × radii × unit directions + centre), with noise, spikes, partial and planar
//! coverage, plus two real recordings.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use ecompass_core::fit::coverage::Coverage;
use ecompass_core::fit::ellipsoid::{
    choose_model, fit, fit_algebraic, fit_auto, mag_of, symmetric_sqrt, EllipsoidError,
    EllipsoidModel, FitOptions, ModelReason, FULL_MIN_RATIO,
};
use ecompass_core::fit::Sample;
use ecompass_core::{Matrix3, Vector3};

// ----------------------------------------------------------------------------------------------
// Test-local synthesis (independent of the crate)
// ----------------------------------------------------------------------------------------------

/// splitmix64 with Box-Muller normals.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
    fn normal(&mut self) -> f64 {
        let u = self.uniform().max(1e-300);
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
    fn unit(&mut self) -> Vector3<f64> {
        loop {
            let v = Vector3::new(self.normal(), self.normal(), self.normal());
            let n = v.norm();
            if n > 1e-6 {
                return v / n;
            }
        }
    }
    /// A direction in the cap of half-angle `half` (radians) around +z, uniform in area.
    fn cap(&mut self, half: f64) -> Vector3<f64> {
        let z = self.range(half.cos(), 1.0);
        let a = self.range(0.0, std::f64::consts::TAU);
        let r = (1.0 - z * z).sqrt();
        Vector3::new(r * a.cos(), r * a.sin(), z)
    }
    fn rotation(&mut self) -> Matrix3<f64> {
        let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            self.normal(),
            self.normal(),
            self.normal(),
            self.normal(),
        ));
        q.to_rotation_matrix().into_inner()
    }
}

/// A known ellipsoid: x = centre + R·diag(radii)·u for unit u; its W is R·diag(1/radii)·Rᵀ.
struct Truth {
    centre: Vector3<f64>,
    rotation: Matrix3<f64>,
    radii: Vector3<f64>,
}

impl Truth {
    fn random(rng: &mut Rng) -> Self {
        Truth {
            centre: Vector3::new(
                rng.range(-2.0, 2.0),
                rng.range(-2.0, 2.0),
                rng.range(-2.0, 2.0),
            ),
            rotation: rng.rotation(),
            radii: Vector3::new(
                rng.range(0.4, 0.6),
                rng.range(0.45, 0.65),
                rng.range(0.5, 0.7),
            ),
        }
    }
    fn w(&self) -> Matrix3<f64> {
        self.rotation
            * Matrix3::from_diagonal(&self.radii.map(|r| 1.0 / r))
            * self.rotation.transpose()
    }
    fn point(&self, u: &Vector3<f64>) -> Vector3<f64> {
        self.centre + self.rotation * u.component_mul(&self.radii)
    }
    /// Points on the surface in directions `u` (body directions before distortion), with
    /// isotropic noise of `noise` × mean radius.
    fn sample(
        &self,
        rng: &mut Rng,
        n: usize,
        noise: f64,
        dir: impl Fn(&mut Rng) -> Vector3<f64>,
    ) -> Vec<Vector3<f64>> {
        let scale = self.radii.mean();
        (0..n)
            .map(|_| {
                let u = dir(rng);
                let e = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * noise * scale;
                self.point(&u) + e
            })
            .collect()
    }
}

fn to_f32(points: &[Vector3<f64>]) -> Vec<Vector3<f32>> {
    points.iter().map(|p| p.cast::<f32>()).collect()
}

fn rel(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    (a - b).norm() / b.norm()
}

// ----------------------------------------------------------------------------------------------
// Recovery of a known ellipsoid
// ----------------------------------------------------------------------------------------------

#[test]
fn exact_points_are_recovered_to_rounding_f64() {
    let mut rng = Rng(1);
    for _ in 0..5 {
        let truth = Truth::random(&mut rng);
        let points = truth.sample(&mut rng, 400, 0.0, |r| r.unit());
        let f = fit(
            points.as_slice(),
            EllipsoidModel::Full,
            &FitOptions::default(),
        )
        .unwrap();
        assert!((f.ellipsoid.centre - truth.centre).norm() < 1e-9, "{f:?}");
        assert!(rel(&f.ellipsoid.matrix, &truth.w()) < 1e-9);
        assert!(rel(&f.ellipsoid.quadric(), &(truth.w() * truth.w())) < 1e-9);
        assert!(f.rms < 1e-9 && f.converged);
        assert_eq!((f.used, f.rejected, f.skipped), (400, 0, 0));
        // The plain algebraic fit is exact on exact data too.
        let a = fit_algebraic(points.as_slice(), EllipsoidModel::Full).unwrap();
        assert!(rel(&a.matrix, &truth.w()) < 1e-8);
    }
}

#[test]
fn noisy_points_are_recovered_within_noise_f64() {
    let mut rng = Rng(2);
    for _ in 0..5 {
        let truth = Truth::random(&mut rng);
        let noise = 0.005;
        let points = truth.sample(&mut rng, 3000, noise, |r| r.unit());
        let f = fit(
            points.as_slice(),
            EllipsoidModel::Full,
            &FitOptions::default(),
        )
        .unwrap();
        let radius = truth.radii.mean();
        // Centre and W to the statistical precision (σ/√n ≈ 1e-4, a few times that).
        assert!((f.ellipsoid.centre - truth.centre).norm() < 1e-3 * radius);
        assert!(rel(&f.ellipsoid.matrix, &truth.w()) < 2e-3);
        // Reconstruction: the true noiseless surface maps onto the unit sphere.
        for k in 0..100 {
            let u = rng.unit();
            let r = f.ellipsoid.residual(&truth.point(&u));
            assert!(r.abs() < 3e-3, "{k}: {r}");
        }
        // The residual scale is the noise, in units of the radius.
        assert!((f.rms / noise - 1.0).abs() < 0.2, "rms {}", f.rms);
        assert!((f.sigma / noise - 1.0).abs() < 0.2, "sigma {}", f.sigma);
        // The reported standard error matches the actual error's order of magnitude.
        let std = f.conditioning.centre_std.norm();
        assert!(std > 2e-5 * radius && std < 5e-4 * radius, "{std}");
        assert!(f.conditioning.ratio > 0.2);
        assert!(f.coverage.fraction() > 0.95);
    }
}

#[test]
fn noisy_points_are_recovered_f32() {
    let mut rng = Rng(3);
    for _ in 0..2 {
        let truth = Truth::random(&mut rng);
        let points = truth.sample(&mut rng, 8_000, 0.005, |r| r.unit());
        let p32 = to_f32(&points);
        let f = fit(p32.as_slice(), EllipsoidModel::Full, &FitOptions::default()).unwrap();
        let centre = f.ellipsoid.centre.cast::<f64>();
        let w = f.ellipsoid.matrix.cast::<f64>();
        assert!((centre - truth.centre).norm() < 1e-3 * truth.radii.mean());
        assert!(rel(&w, &truth.w()) < 2e-3);
        assert!((f.rms / 0.005 - 1.0).abs() < 0.2);
        // Same answer as f64 to f32 precision.
        let g = fit(
            points.as_slice(),
            EllipsoidModel::Full,
            &FitOptions::default(),
        )
        .unwrap();
        assert!(
            (centre - g.ellipsoid.centre).norm() < 1e-4,
            "{centre} {}",
            g.ellipsoid.centre
        );
    }
}

#[test]
fn large_offset_f32_keeps_its_digits() {
    // Hard iron of 20 radii (as in a badly placed magnetometer), integer counts.
    let mut rng = Rng(4);
    let truth = Truth {
        centre: Vector3::new(9000.0, -6000.0, 4000.0),
        rotation: rng.rotation(),
        radii: Vector3::new(420.0, 450.0, 480.0),
    };
    let points: Vec<Vector3<f64>> = truth
        .sample(&mut rng, 5000, 0.004, |r| r.unit())
        .iter()
        .map(|p| p.map(f64::round))
        .collect();
    let f = fit(
        to_f32(&points).as_slice(),
        EllipsoidModel::Full,
        &FitOptions::default(),
    )
    .unwrap();
    assert!((f.ellipsoid.centre.cast::<f64>() - truth.centre).norm() < 1.0);
    assert!(rel(&f.ellipsoid.matrix.cast::<f64>(), &truth.w()) < 3e-3);
}

#[test]
fn units_field_scale_keeps_the_physical_radius() {
    let mut rng = Rng(5);
    let truth = Truth::random(&mut rng);
    let points = truth.sample(&mut rng, 500, 0.0, |r| r.unit());
    let f = fit(
        points.as_slice(),
        EllipsoidModel::Full,
        &FitOptions::default(),
    )
    .unwrap();
    let e = f.ellipsoid;
    let geometric_mean = (truth.radii.x * truth.radii.y * truth.radii.z).cbrt();
    assert!((e.field_scale() - geometric_mean).abs() < 1e-9);
    assert!((e.scaled_matrix().determinant() - 1.0).abs() < 1e-9);
    let mut radii = [truth.radii.x, truth.radii.y, truth.radii.z];
    radii.sort_by(f64::total_cmp);
    assert!((e.radii() - Vector3::from(radii)).norm() < 1e-9);
    let unit = e.mag_calibration();
    let scaled = e.mag_calibration_scaled();
    for p in points.iter().take(50) {
        assert!((unit.apply(p).norm() - 1.0).abs() < 1e-9);
        assert!((scaled.apply(p).norm() - geometric_mean).abs() < 1e-9);
    }
    let accel = e.accel_calibration();
    assert!((accel.apply(&points[3]).norm() - 1.0).abs() < 1e-9);
}

// ----------------------------------------------------------------------------------------------
// Robustness
// ----------------------------------------------------------------------------------------------

#[test]
fn spikes_are_rejected_and_the_plain_fit_is_worse() {
    let mut rng = Rng(6);
    for passes in [2, 1] {
        let truth = Truth::random(&mut rng);
        let mut points = truth.sample(&mut rng, 3000, 0.004, |r| r.unit());
        let radius = truth.radii.mean();
        // 2% spikes: random readings in a box of ±3 radii around the centre.
        let spikes = points.len() / 50;
        for k in 0..spikes {
            let i = (k * 49 + 7) % points.len();
            let e = Vector3::new(
                rng.range(-3.0, 3.0),
                rng.range(-3.0, 3.0),
                rng.range(-3.0, 3.0),
            );
            points[i] = truth.centre + e * radius;
        }
        let opts = FitOptions {
            rejection_passes: passes,
            ..FitOptions::default()
        };
        let f = fit(points.as_slice(), EllipsoidModel::Full, &opts).unwrap();
        let robust_err = (f.ellipsoid.centre - truth.centre).norm() / radius;
        let robust_w = rel(&f.ellipsoid.matrix, &truth.w());
        assert!(robust_err < 1e-3, "robust {robust_err}");
        assert!(robust_w < 3e-3, "robust {robust_w}");
        // Most spikes are rejected (those landing within 4σ of the surface cannot be told).
        assert!(
            f.rejected >= spikes * 8 / 10 && f.rejected < spikes * 12 / 10,
            "{}",
            f.rejected
        );
        assert!((f.sigma / 0.004 - 1.0).abs() < 0.25, "sigma {}", f.sigma);
        // The plain algebraic fit on the same data is visibly worse (or fails outright).
        match fit_algebraic(points.as_slice(), EllipsoidModel::Full) {
            Ok(plain) => {
                let plain_err = (plain.centre - truth.centre).norm() / radius;
                let plain_w = rel(&plain.matrix, &truth.w());
                println!(
                    "centre error {robust_err:.1e} vs plain {plain_err:.1e}, \
                     W {robust_w:.1e} vs {plain_w:.1e}"
                );
                assert!(plain_w > 10.0 * robust_w, "{plain_w} {robust_w}");
                assert!(plain_err > 10.0 * robust_err, "{plain_err} {robust_err}");
            }
            Err(e) => println!("plain fit failed: {e}"),
        }
    }
}

#[test]
fn subsample_and_one_newton_step_match_the_full_refinement() {
    let mut rng = Rng(17);
    let truth = Truth::random(&mut rng);
    let mut points = truth.sample(&mut rng, 30_000, 0.004, |r| r.unit());
    for k in 0..300 {
        let i = (k * 97 + 3) % points.len();
        points[i] = truth.centre + rng.unit() * truth.radii.mean() * rng.range(0.0, 2.5);
    }
    let all = FitOptions {
        subsample: 0,
        ..FitOptions::default()
    };
    let sub = FitOptions {
        subsample: 5_000,
        ..FitOptions::default()
    };
    let a = fit(points.as_slice(), EllipsoidModel::Full, &all).unwrap();
    let b = fit(points.as_slice(), EllipsoidModel::Full, &sub).unwrap();
    // Within a small fraction of the standard error, and the statistics are over all points.
    let std = a.conditioning.centre_std.norm();
    assert!(
        (a.ellipsoid.centre - b.ellipsoid.centre).norm() < 0.2 * std,
        "{std}"
    );
    assert!(rel(&a.ellipsoid.matrix, &b.ellipsoid.matrix) < 1e-4);
    assert_eq!(b.used + b.rejected, 30_000);
    assert!((a.used as i64 - b.used as i64).abs() < 30);
    assert!((a.rms / b.rms - 1.0).abs() < 1e-3);
    assert!((a.conditioning.ratio / b.conditioning.ratio - 1.0).abs() < 1e-2);
}

#[test]
fn nan_and_bad_weights_are_skipped() {
    let mut rng = Rng(8);
    let truth = Truth::random(&mut rng);
    let clean = truth.sample(&mut rng, 600, 0.003, |r| r.unit());
    let mut weighted: Vec<(Vector3<f64>, f64)> = clean.iter().map(|p| (*p, 1.0)).collect();
    weighted[5].0.x = f64::NAN;
    weighted[9].0.y = f64::INFINITY;
    weighted[11].1 = f64::NAN;
    weighted[12].1 = 0.0;
    weighted[13].1 = -1.0;
    let f = fit(
        weighted.as_slice(),
        EllipsoidModel::Full,
        &FitOptions::default(),
    )
    .unwrap();
    assert_eq!(f.skipped, 5);
    assert!(f
        .ellipsoid
        .centre
        .iter()
        .chain(f.ellipsoid.matrix.iter())
        .all(|v| v.is_finite()));
    assert!((f.ellipsoid.centre - truth.centre).norm() < 2e-3);
    // All NaN: an error, not NaN.
    let nans = vec![Vector3::new(f64::NAN, 0.0, 0.0); 20];
    assert!(matches!(
        fit(
            nans.as_slice(),
            EllipsoidModel::Full,
            &FitOptions::default()
        ),
        Err(EllipsoidError::TooFewPoints { valid: 0, .. })
    ));
}

#[test]
fn weights_act_like_repeated_points() {
    let mut rng = Rng(9);
    let truth = Truth::random(&mut rng);
    let points = truth.sample(&mut rng, 40, 0.01, |r| r.unit());
    let weighted: Vec<(Vector3<f64>, f64)> = points
        .iter()
        .enumerate()
        .map(|(i, p)| (*p, if i % 4 == 0 { 3.0 } else { 1.0 }))
        .collect();
    let repeated: Vec<Vector3<f64>> = points
        .iter()
        .enumerate()
        .flat_map(|(i, p)| std::iter::repeat_n(*p, if i % 4 == 0 { 3 } else { 1 }))
        .collect();
    let opts = FitOptions::least_squares();
    let a = fit(weighted.as_slice(), EllipsoidModel::Full, &opts).unwrap();
    let b = fit(repeated.as_slice(), EllipsoidModel::Full, &opts).unwrap();
    assert!((a.ellipsoid.centre - b.ellipsoid.centre).norm() < 1e-9);
    assert!(rel(&a.ellipsoid.matrix, &b.ellipsoid.matrix) < 1e-9);
    // And the weights matter.
    let c = fit(points.as_slice(), EllipsoidModel::Full, &opts).unwrap();
    assert!((a.ellipsoid.centre - c.ellipsoid.centre).norm() > 1e-6);
}

#[test]
fn few_weighted_pose_means_like_the_accelerometer() {
    // 14 static poses of an accelerometer (1000 counts/g, scale errors, cross-axis, offset),
    // each the mean of 20-200 samples with noise 3 counts/√count, weighted by the count.
    let mut rng = Rng(18);
    let p = Matrix3::new(1.02, 0.01, -0.005, 0.01, 0.98, 0.008, -0.005, 0.008, 1.01) * 1000.0;
    let truth = Truth {
        centre: Vector3::new(25.0, -40.0, 12.0),
        rotation: Matrix3::identity(),
        radii: Vector3::zeros(),
    };
    let poses: Vec<(Vector3<f64>, f64)> = (0..14)
        .map(|_| {
            let count = rng.range(20.0, 200.0).round();
            let g = rng.unit();
            let noise = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 3.0 / count.sqrt();
            (truth.centre + p * g + noise, count)
        })
        .collect();
    let w_true = symmetric_sqrt(&(p * p.transpose()).try_inverse().unwrap()).unwrap();
    for opts in [FitOptions::default(), FitOptions::least_squares()] {
        let f = fit(poses.as_slice(), EllipsoidModel::Full, &opts).unwrap();
        assert!(
            (f.ellipsoid.centre - truth.centre).norm() < 1.0,
            "{}",
            f.ellipsoid.centre
        );
        assert!(rel(&f.ellipsoid.matrix, &w_true) < 2e-3);
        assert_eq!(f.used, 14);
        let accel = f.ellipsoid.accel_calibration();
        for (x, _) in &poses {
            assert!((accel.apply(x).norm() - 1.0).abs() < 2e-3);
        }
        let f32_poses: Vec<(Vector3<f32>, f32)> =
            poses.iter().map(|(x, w)| (x.cast(), *w as f32)).collect();
        let opts32 = FitOptions::<f32> {
            rejection_passes: opts.rejection_passes,
            reject: opts.reject as f32,
            huber: opts.huber as f32,
            sigma_updates: opts.sigma_updates,
            ..FitOptions::default()
        };
        let g = fit(f32_poses.as_slice(), EllipsoidModel::Full, &opts32).unwrap();
        let d = (g.ellipsoid.centre.cast::<f64>() - f.ellipsoid.centre).norm();
        // Least squares agrees to rounding; the robust fit of 14 points may put one point on
        // the other side of the Huber threshold (σ is a median of 14), well within the
        // standard error.
        let std = f.conditioning.centre_std.norm();
        println!("f32 vs f64 centre: {d} counts, standard error {std} counts");
        assert!(std > 0.05 && std < 1.0, "{std}");
        let limit = if opts.huber > 1e3 { 0.01 } else { 0.5 * std };
        assert!(d < limit, "{d}");
    }
}

#[test]
fn closures_and_samples_are_point_sources() {
    let mut rng = Rng(10);
    let truth = Truth::random(&mut rng);
    let points = truth.sample(&mut rng, 300, 0.002, |r| r.unit());
    let opts = FitOptions::default();
    let direct = fit(points.as_slice(), EllipsoidModel::Full, &opts).unwrap();
    let from_fn = ecompass_core::fit::source::from_fn(
        |f: &mut dyn FnMut(&ecompass_core::fit::ellipsoid::Weighted<f64>)| {
            points.iter().for_each(|p| f(&(*p, 1.0)))
        },
    );
    assert_eq!(fit(&from_fn, EllipsoidModel::Full, &opts).unwrap(), direct);
    let samples: Vec<Sample<f64>> = points
        .iter()
        .map(|p| Sample {
            accel: Vector3::z(),
            mag: *p,
        })
        .collect();
    assert_eq!(
        fit(&mag_of(samples.as_slice()), EllipsoidModel::Full, &opts).unwrap(),
        direct
    );
}

// ----------------------------------------------------------------------------------------------
// Degenerate data: typed errors
// ----------------------------------------------------------------------------------------------

#[test]
fn degenerate_inputs_give_typed_errors() {
    let opts = FitOptions::<f64>::default();
    let same = vec![Vector3::new(0.1, 0.2, 0.3); 50];
    assert_eq!(
        fit(same.as_slice(), EllipsoidModel::Full, &opts).unwrap_err(),
        EllipsoidError::Identical
    );
    assert_eq!(
        fit(same.as_slice(), EllipsoidModel::Sphere, &opts).unwrap_err(),
        EllipsoidError::Identical
    );
    let same32 = vec![Vector3::new(1000.0f32, -20.0, 3.0); 50];
    assert_eq!(
        fit(
            same32.as_slice(),
            EllipsoidModel::Full,
            &FitOptions::default()
        )
        .unwrap_err(),
        EllipsoidError::Identical
    );
    let line: Vec<Vector3<f64>> = (0..50)
        .map(|i| Vector3::new(1.0, 2.0, 3.0) * i as f64)
        .collect();
    assert_eq!(
        fit(line.as_slice(), EllipsoidModel::Full, &opts).unwrap_err(),
        EllipsoidError::Collinear
    );
    let empty: Vec<Vector3<f64>> = Vec::new();
    assert!(matches!(
        fit(empty.as_slice(), EllipsoidModel::Full, &opts),
        Err(EllipsoidError::TooFewPoints { .. })
    ));
    let mut rng = Rng(11);
    let truth = Truth::random(&mut rng);
    let few = truth.sample(&mut rng, 8, 0.0, |r| r.unit());
    assert_eq!(
        fit(few.as_slice(), EllipsoidModel::Full, &opts).unwrap_err(),
        EllipsoidError::TooFewPoints {
            valid: 8,
            needed: 9
        }
    );
    // A hyperboloid of one sheet, x² + y² − z² = 1: a quadric, not an ellipsoid.
    let hyperboloid: Vec<Vector3<f64>> = (0..400)
        .map(|i| {
            let t = rng.range(-1.0, 1.0);
            let a = rng.range(0.0, std::f64::consts::TAU);
            let r = (1.0 + t * t).sqrt();
            Vector3::new(r * a.cos(), r * a.sin(), t) + Vector3::new(0.0, 0.0, i as f64 * 0.0)
        })
        .collect();
    assert_eq!(
        fit(hyperboloid.as_slice(), EllipsoidModel::Full, &opts).unwrap_err(),
        EllipsoidError::NotAnEllipsoid
    );
    assert_eq!(
        fit_algebraic(hyperboloid.as_slice(), EllipsoidModel::Full).unwrap_err(),
        EllipsoidError::NotAnEllipsoid
    );
    // Each message says what is wrong with the points, with the numbers.
    for (e, needles) in [
        (EllipsoidError::Identical, &["same", "no surface"][..]),
        (EllipsoidError::Planar, &["plane", "normal"][..]),
        (
            EllipsoidError::TooFewPoints {
                valid: 1,
                needed: 4,
            },
            &["too few", "1", "4"][..],
        ),
    ] {
        let text = e.to_string();
        assert!(needles.iter().all(|n| text.contains(n)), "{e:?}: {text}");
    }
}

#[test]
fn planar_points_are_refused_by_3d_models_and_fitted_as_a_circle() {
    let mut rng = Rng(12);
    // A level turn: a circle of radius 0.2 at height 0.45 above a (3, −1) offset, exactly planar.
    let centre = Vector3::new(3.0, -1.0, 0.45);
    let ring: Vec<Vector3<f64>> = (0..360)
        .map(|_| {
            let a = rng.range(0.0, std::f64::consts::TAU);
            centre + Vector3::new(0.2 * a.cos(), 0.2 * a.sin(), 0.0)
        })
        .collect();
    let opts = FitOptions::default();
    for model in [
        EllipsoidModel::Full,
        EllipsoidModel::Diagonal,
        EllipsoidModel::Sphere,
    ] {
        assert_eq!(
            fit(ring.as_slice(), model, &opts).unwrap_err(),
            EllipsoidError::Planar,
            "{model:?}"
        );
    }
    let circle = fit(ring.as_slice(), EllipsoidModel::Circle, &opts).unwrap();
    assert!((circle.ellipsoid.centre - centre).norm() < 1e-9);
    assert!((circle.ellipsoid.field_scale() - 0.2).abs() < 1e-9);
    let normal = circle.undetermined.unwrap();
    assert!(normal.z.abs() > 1.0 - 1e-9);
    let auto = fit_auto(ring.as_slice(), &opts).unwrap();
    assert_eq!(auto.fit.model, EllipsoidModel::Circle);
    assert!(matches!(auto.reason, ModelReason::Planar { .. }));
    assert!(auto.reason.to_string().contains("not determined"));
}

// ----------------------------------------------------------------------------------------------
// Partial coverage: conditioning and the model choice
// ----------------------------------------------------------------------------------------------

/// Centre error limits of the fallback fit (radii) for the 90° and 45° caps. Measured with this
/// test's seed (13): 0.19 and 0.15; limits about 2×. (Over test seeds 1-11 the same caps give
/// 0.03-0.27 and 0.10-0.58: the 45° cap is where the centre is least determined.)
const CAP_CENTRE_LIMIT: [f64; 2] = [0.4, 0.35];

#[test]
fn partial_coverage_is_ill_conditioned_and_the_chooser_falls_back() {
    let mut rng = Rng(13);
    let opts = FitOptions::default();
    let truth = Truth::random(&mut rng);
    let whole = truth.sample(&mut rng, 3000, 0.004, |r| r.unit());
    let full = fit(whole.as_slice(), EllipsoidModel::Full, &opts).unwrap();
    let whole_ratio = full.conditioning.ratio;
    assert!(whole_ratio > 0.3, "{whole_ratio}");
    let (model, reason) = choose_model(&full.coverage, Some(&full.conditioning));
    assert_eq!(model, EllipsoidModel::Full, "{reason:?}");
    let auto = fit_auto(whole.as_slice(), &opts).unwrap();
    assert_eq!(auto.fit.model, EllipsoidModel::Full);
    assert!(matches!(auto.reason, ModelReason::WellConditioned { .. }));

    // Caps of 180° (a hemisphere) and 90° across.
    for half_deg in [90.0f64, 45.0] {
        let truth = Truth::random(&mut rng);
        let cap = truth.sample(&mut rng, 3000, 0.004, |r| r.cap(half_deg.to_radians()));
        let f = fit(cap.as_slice(), EllipsoidModel::Full, &opts).unwrap();
        let ratio = f.conditioning.ratio;
        assert!(ratio < 0.02 * whole_ratio, "cap {half_deg}: {ratio}");
        assert!(ratio < FULL_MIN_RATIO);
        assert!(f.conditioning.centre_std.norm() > 3.0 * full.conditioning.centre_std.norm());
        let (model, reason) = choose_model(&f.coverage, Some(&f.conditioning));
        assert_ne!(model, EllipsoidModel::Full, "cap {half_deg}: {reason:?}");
        let auto = fit_auto(cap.as_slice(), &opts).unwrap();
        assert_ne!(auto.fit.model, EllipsoidModel::Full);
        assert!(!matches!(auto.reason, ModelReason::WellConditioned { .. }));
        let text = auto.reason.to_string();
        assert!(text.contains("only"), "{text}");
        // The fallback's own fit is well conditioned and near the truth (it ignores the
        // soft iron, so not as near as a full fit on the whole sphere).
        assert!(
            auto.fit.conditioning.ratio > 0.002,
            "{:?}",
            auto.fit.conditioning
        );
        let err = (auto.fit.ellipsoid.centre - truth.centre).norm() / truth.radii.mean();
        println!(
            "cap {half_deg}°: fallback {:?}, centre error {err:.4} radii",
            auto.fit.model
        );
        assert!(
            err < CAP_CENTRE_LIMIT[usize::from(half_deg < 60.0)],
            "cap {half_deg}: {err}"
        );
    }
}

#[test]
fn a_small_cap_is_refused_not_misfitted() {
    // A 60° cap (half-angle 30°, 7% of the sphere): nothing is determined well enough. The
    // directions from its centroid look planar, but it is a disc, not a ring.
    let mut rng = Rng(19);
    let truth = Truth::random(&mut rng);
    let cap = truth.sample(&mut rng, 2000, 0.004, |r| r.cap(30f64.to_radians()));
    let err = fit_auto(cap.as_slice(), &FitOptions::default()).unwrap_err();
    assert_eq!(err, EllipsoidError::Singular);
    let full = fit(cap.as_slice(), EllipsoidModel::Full, &FitOptions::default()).unwrap();
    assert!(full.conditioning.ratio < 1e-4);
}

#[test]
fn chooser_rules() {
    let mut rng = Rng(14);
    let mut whole = Coverage::<f64>::new();
    let mut half = Coverage::<f64>::new();
    let mut small = Coverage::<f64>::new();
    let mut ring = Coverage::<f64>::new();
    for _ in 0..5000 {
        whole.add(&rng.unit());
        half.add(&rng.cap(std::f64::consts::FRAC_PI_2));
        small.add(&rng.cap(0.5));
        let a = rng.range(0.0, std::f64::consts::TAU);
        ring.add(&Vector3::new(a.cos(), a.sin(), 0.01 * rng.normal()));
    }
    let good = ecompass_core::fit::ellipsoid::Conditioning {
        ratio: 0.3,
        centre_std: Vector3::zeros(),
        matrix_std: 0.0,
    };
    let bad = ecompass_core::fit::ellipsoid::Conditioning {
        ratio: 0.001,
        ..good
    };
    assert_eq!(choose_model(&whole, Some(&good)).0, EllipsoidModel::Full);
    assert_eq!(choose_model(&whole, Some(&bad)).0, EllipsoidModel::Diagonal);
    assert_eq!(choose_model(&whole, None).0, EllipsoidModel::Diagonal);
    assert_eq!(choose_model(&half, Some(&good)).0, EllipsoidModel::Diagonal);
    assert_eq!(choose_model(&small, Some(&good)).0, EllipsoidModel::Sphere);
    let (model, reason) = choose_model(&ring, Some(&good));
    assert_eq!(model, EllipsoidModel::Circle);
    assert!(matches!(reason, ModelReason::Planar { .. }));
}

#[test]
fn fallback_models_recover_their_own_truth() {
    let mut rng = Rng(15);
    let opts = FitOptions::default();
    // Axis-aligned ellipsoid, on a hemisphere: the diagonal model is right and well posed.
    let truth = Truth {
        centre: Vector3::new(0.3, -0.2, 0.1),
        rotation: Matrix3::identity(),
        radii: Vector3::new(0.45, 0.5, 0.55),
    };
    let cap = truth.sample(&mut rng, 3000, 0.003, |r| {
        r.cap(std::f64::consts::FRAC_PI_2)
    });
    let d = fit(cap.as_slice(), EllipsoidModel::Diagonal, &opts).unwrap();
    assert!(
        (d.ellipsoid.centre - truth.centre).norm() < 3e-3,
        "{}",
        d.ellipsoid.centre
    );
    assert!(rel(&d.ellipsoid.matrix, &truth.w()) < 5e-3);
    assert!(d.ellipsoid.matrix.m12 == 0.0 && d.ellipsoid.matrix.m13 == 0.0);
    // A sphere on a 90° cap.
    let sphere = Truth {
        radii: Vector3::repeat(0.5),
        ..truth
    };
    let cap = sphere.sample(&mut rng, 3000, 0.003, |r| {
        r.cap(std::f64::consts::FRAC_PI_4)
    });
    let s = fit(cap.as_slice(), EllipsoidModel::Sphere, &opts).unwrap();
    assert!(
        (s.ellipsoid.centre - sphere.centre).norm() < 5e-3,
        "{}",
        s.ellipsoid.centre
    );
    assert!((s.ellipsoid.field_scale() - 0.5).abs() < 3e-3);
    let w = s.ellipsoid.matrix;
    assert!((w - Matrix3::identity() * w.m11).norm() < 1e-12);
}

#[test]
fn symmetric_square_root() {
    let mut rng = Rng(16);
    for _ in 0..20 {
        let q = rng.rotation();
        let d = Vector3::new(
            rng.range(0.1, 3.0),
            rng.range(0.1, 3.0),
            rng.range(0.1, 3.0),
        );
        let m = q * Matrix3::from_diagonal(&d) * q.transpose();
        let s = symmetric_sqrt(&m).unwrap();
        assert!((s - s.transpose()).norm() < 1e-14);
        assert!(rel(&(s * s), &m) < 1e-13);
        let expected = q * Matrix3::from_diagonal(&d.map(f64::sqrt)) * q.transpose();
        assert!(rel(&s, &expected) < 1e-13);
        let s32 = symmetric_sqrt(&m.cast::<f32>()).unwrap();
        assert!(rel(&s32.cast::<f64>(), &expected) < 1e-5);
    }
    assert!(symmetric_sqrt(&Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, 2.0))).is_none());
    assert!(symmetric_sqrt(&Matrix3::from_diagonal(&Vector3::new(1.0, 0.0, 2.0))).is_none());
    assert!(symmetric_sqrt(&(Matrix3::identity() * f64::NAN)).is_none());
}

// ----------------------------------------------------------------------------------------------
// Real recordings
// ----------------------------------------------------------------------------------------------

/// The recordings shipped with the repository (`tests/data`, see its README).
const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/data");

/// The named columns of a CSV file with a header, as f64 rows. A missing file fails the test:
/// the recordings are part of the repository. Rows with an unparsable field are kept with NaN
/// there.
fn read_columns(path: &str, names: &[&str]) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{path}: {e} (the recordings ship in tests/data)"));
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .expect("a header line")
        .split(',')
        .map(str::trim)
        .collect();
    let index: Vec<usize> = names
        .iter()
        .map(|n| header.iter().position(|h| h == n).expect("column"))
        .collect();
    lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let fields: Vec<&str> = l.split(',').collect();
            index
                .iter()
                .map(|&i| {
                    fields
                        .get(i)
                        .and_then(|f| f.trim().parse().ok())
                        .unwrap_or(f64::NAN)
                })
                .collect()
        })
        .collect()
}

fn vectors(rows: &[Vec<f64>], first: usize) -> Vec<Vector3<f64>> {
    rows.iter()
        .map(|r| Vector3::new(r[first], r[first + 1], r[first + 2]))
        .collect()
}

/// Relative spread std(|M|)/mean(|M|) of calibrated magnitudes.
fn magnitude_spread(values: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = values.collect();
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
    var.sqrt() / mean
}

#[test]
fn real_tumble_ck_explorer() {
    let path = format!("{DATA}/ck-explorer/acc_mag_log.csv");
    let rows = read_columns(&path, &["mx", "my", "mz"]);
    let mag = vectors(&rows, 0);
    assert!(mag.len() > 10_000);
    let raw_spread = magnitude_spread(mag.iter().map(|m| m.norm()));
    let opts = FitOptions::default();
    let f = fit(mag.as_slice(), EllipsoidModel::Full, &opts).unwrap();
    let plain = fit_algebraic(mag.as_slice(), EllipsoidModel::Full).unwrap();
    let spread = magnitude_spread(mag.iter().map(|m| f.ellipsoid.apply(m).norm()));
    let plain_spread = magnitude_spread(mag.iter().map(|m| plain.apply(m).norm()));
    let field = f.ellipsoid.field_scale();
    println!(
        "ck-explorer: raw |M| spread {:.2}%, plain algebraic {:.2}%, robust fit {:.2}% (rms {:.2}%, \
         σ {:.2}%, used {}, rejected {}, iterations {}), centre {:.4?} G, field {:.4} G, ratio {:.3}",
        raw_spread * 100.0,
        plain_spread * 100.0,
        spread * 100.0,
        f.rms * 100.0,
        f.sigma * 100.0,
        f.used,
        f.rejected,
        f.iterations,
        f.ellipsoid.centre.as_slice(),
        field,
        f.conditioning.ratio
    );
    // Physical consistency: a constant field after calibration.
    assert!(raw_spread > 0.3, "the raw data have a large hard iron");
    assert!(spread <= 0.015, "{spread}");
    assert!(f.rms <= 0.015);
    // The recording's hard iron and field strength, as its README describes them.
    assert!((f.ellipsoid.centre - Vector3::new(0.15, 0.39, -0.06)).norm() < 0.03);
    assert!((field - 0.31).abs() < 0.03, "{field}");
    // A full tumble: well covered and well conditioned, so the chooser keeps the full model.
    assert!(f.coverage.fraction() > 0.9 && !f.coverage.is_planar());
    let auto = fit_auto(mag.as_slice(), &opts).unwrap();
    assert_eq!(auto.fit.model, EllipsoidModel::Full, "{}", auto.reason);
    // f32 gives the same calibration to f32 precision.
    let f32_fit = fit(
        to_f32(&mag).as_slice(),
        EllipsoidModel::Full,
        &FitOptions::default(),
    )
    .unwrap();
    assert!((f32_fit.ellipsoid.centre.cast::<f64>() - f.ellipsoid.centre).norm() < 1e-4);
    assert!(rel(&f32_fit.ellipsoid.matrix.cast::<f64>(), &f.ellipsoid.matrix) < 1e-3);
}

#[test]
fn real_floor_robot_ubot_is_planar() {
    let dir = format!("{DATA}/ubot-lsm303dlhc");
    // By recording time (README): still; one slow turn; slides; many turns.
    let names = ["8_32_451", "15_2_281", "28_56_539", "34_55_410"];
    let turning = [false, true, false, true];
    let opts = FitOptions::default();
    let mut all = Vec::new();
    for (name, turns) in names.iter().zip(turning) {
        let path = format!("{dir}/etc_LSM303__2021_1_9_5_22_{name}.csv");
        let rows = read_columns(&path, &["mx_uT", "my_uT", "mz_uT"]);
        let mag = vectors(&rows, 0);
        let mean = mag.iter().sum::<Vector3<f64>>() / mag.len() as f64;
        let mut coverage = Coverage::<f64>::new();
        for m in &mag {
            coverage.add(&(m - mean));
        }
        let auto = fit_auto(mag.as_slice(), &opts);
        println!(
            "{name}: {} rows, spread {:.4}, covered {:.2}, auto {}",
            mag.len(),
            coverage.spread(),
            coverage.fraction(),
            match &auto {
                Ok(a) => format!(
                    "{:?} ({}), centre {:.2?} µT, radius {:.2} µT, rms {:.3}",
                    a.fit.model,
                    a.reason,
                    a.fit.ellipsoid.centre.as_slice(),
                    a.fit.ellipsoid.field_scale(),
                    a.fit.rms
                ),
                Err(e) => e.to_string(),
            }
        );
        if turns {
            // The axis along which the raw readings vary least is the rotation axis.
            let range = |k: usize| {
                let v = mag.iter().map(|m| m[k]);
                v.clone().fold(f64::MIN, f64::max) - v.fold(f64::MAX, f64::min)
            };
            let axis = (0..3)
                .min_by(|&a, &b| range(a).total_cmp(&range(b)))
                .unwrap();
            assert!(coverage.is_planar(), "{name}: {}", coverage.spread());
            assert!(coverage.fraction() < 0.4);
            assert!(coverage.thinnest_direction().unwrap()[axis].abs() > 0.9);
            let auto = auto.unwrap();
            assert_eq!(auto.fit.model, EllipsoidModel::Circle);
            assert!(matches!(auto.reason, ModelReason::Planar { .. }));
            assert!(auto.fit.undetermined.unwrap()[axis].abs() > 0.9);
            // 3-D models are refused or visibly ill-conditioned.
            for model in [
                EllipsoidModel::Full,
                EllipsoidModel::Diagonal,
                EllipsoidModel::Sphere,
            ] {
                if let Ok(f) = fit(mag.as_slice(), model, &opts) {
                    assert!(
                        f.conditioning.ratio < 0.01,
                        "{name} {model:?}: {:?}",
                        f.conditioning
                    );
                }
            }
        } else {
            // Still or sliding without turning: a noise cluster, no surface to fit.
            assert_eq!(auto.unwrap_err(), EllipsoidError::Identical, "{name}");
        }
        all.extend(mag);
    }
    // All four together: still stretches sit on the circle the turns trace.
    let auto = fit_auto(all.as_slice(), &opts).unwrap();
    println!(
        "all: auto {:?} ({}), centre {:.2?}, radius {:.2}, fitted directions spread {:.4}",
        auto.fit.model,
        auto.reason,
        auto.fit.ellipsoid.centre.as_slice(),
        auto.fit.ellipsoid.field_scale(),
        auto.fit.coverage.spread()
    );
    assert_eq!(auto.fit.model, EllipsoidModel::Circle);
    assert!(auto.fit.coverage.is_planar());
    assert!(auto.fit.ellipsoid.centre.iter().all(|v| v.is_finite()));
}

// ----------------------------------------------------------------------------------------------
// Experiments (run with --ignored --nocapture to print the figures used for the thresholds)
// ----------------------------------------------------------------------------------------------

#[test]
#[ignore]
fn print_conditioning_by_coverage() {
    let mut rng = Rng(7);
    for half_deg in [180.0, 150.0, 120.0, 100.0, 90.0, 70.0, 45.0, 30.0] {
        let truth = Truth::random(&mut rng);
        let half = f64::to_radians(half_deg);
        let points = truth.sample(&mut rng, 3000, 0.004, |r| r.cap(half));
        let opts = FitOptions::default();
        for model in [
            EllipsoidModel::Full,
            EllipsoidModel::Diagonal,
            EllipsoidModel::Sphere,
        ] {
            match fit(points.as_slice(), model, &opts) {
                Ok(f) => println!(
                    "cap {half_deg:>5}° {model:?}: ratio {:.4} centre err {:.4} std {:.4} cover {:.2} spread {:.3} it {}",
                    f.conditioning.ratio,
                    (f.ellipsoid.centre - truth.centre).norm() / truth.radii.mean(),
                    f.conditioning.centre_std.norm() / truth.radii.mean(),
                    f.coverage.fraction(),
                    f.coverage.spread(),
                    f.iterations
                ),
                Err(e) => println!("cap {half_deg:>5}° {model:?}: {e}"),
            }
        }
        let auto = fit_auto(points.as_slice(), &FitOptions::default());
        match auto {
            Ok(a) => println!("   auto: {:?} because {}", a.fit.model, a.reason),
            Err(e) => println!("   auto: {e}"),
        }
    }
}

/// CPU time of this thread (the machine may be shared), from /proc when available.
fn cpu_time() -> std::time::Duration {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .map(std::time::Duration::from_nanos)
        .unwrap_or_default()
}

/// `cargo test -p ecompass-core --release --test integration ellipsoid::print_timing -- --ignored --nocapture`
#[test]
#[ignore]
fn print_timing_300k() {
    let mut rng = Rng(99);
    let truth = Truth::random(&mut rng);
    let points = truth.sample(&mut rng, 300_000, 0.004, |r| r.unit());
    let p32 = to_f32(&points);
    // Ten runs per figure: the CPU clock may tick at 4 ms.
    let time = |f: &mut dyn FnMut()| {
        let t = cpu_time();
        for _ in 0..10 {
            f();
        }
        (cpu_time() - t) / 10
    };
    let passes = std::cell::Cell::new(0);
    let counting = ecompass_core::fit::source::from_fn(|f: &mut dyn FnMut(&Vector3<f64>)| {
        passes.set(passes.get() + 1);
        points.iter().for_each(&mut *f)
    });
    let f = fit(&counting, EllipsoidModel::Full, &FitOptions::default()).unwrap();
    println!("passes: {} ({} iterations)", passes.get(), f.iterations);
    for _ in 0..2 {
        let mut sum = Vector3::zeros();
        let t_sum = time(&mut || points.iter().for_each(|p| sum += p));
        let mut alg = None;
        let t_alg = time(&mut || alg = fit_algebraic(points.as_slice(), EllipsoidModel::Full).ok());
        let centre = alg.unwrap().centre;
        let mut cov = Coverage::<f64>::new();
        let t_cov = time(&mut || {
            points.iter().for_each(|p| {
                cov.add(&(p - centre));
            })
        });
        let mut f = None;
        let t64 = time(&mut || {
            f = fit(
                points.as_slice(),
                EllipsoidModel::Full,
                &FitOptions::default(),
            )
            .ok()
        });
        let mut g = None;
        let t32 = time(&mut || {
            g = fit(p32.as_slice(), EllipsoidModel::Full, &FitOptions::default()).ok()
        });
        let mut a = None;
        let ta = time(&mut || a = fit_auto(points.as_slice(), &FitOptions::default()).ok());
        println!(
            "300k (CPU time): sum {t_sum:?} ({:.1}), algebraic {t_alg:?}, coverage {t_cov:?} ({:.2}), \
             fit f64 {t64:?} ({} it), f32 {t32:?} ({} it), auto f64 {ta:?} ({:?})",
            sum.x,
            cov.fraction(),
            f.unwrap().iterations,
            g.unwrap().iterations,
            a.unwrap().fit.model
        );
    }
}

// ----------------------------------------------------------------------------------------------
// No surface: a short arc is named as one, with its measured extent; a noise cloud is not
// ----------------------------------------------------------------------------------------------

/// A level turn through `arc_deg` about z of a field of 45 (dip 60°), centre (20, −10, 5), `n`
/// points in order: white noise of σ `noise` per axis and a slow disturbance (three sinusoids
/// of a few cycles per turn, `disturbance` each axis: steel nearby, a swaying hand).
fn short_arc(
    rng: &mut Rng,
    arc_deg: f64,
    noise: f64,
    disturbance: f64,
    n: usize,
) -> Vec<Vector3<f64>> {
    let centre = Vector3::new(20.0, -10.0, 5.0);
    let dip = 60f64.to_radians();
    let phases: Vec<f64> = (0..3)
        .map(|_| rng.range(0.0, std::f64::consts::TAU))
        .collect();
    (0..n)
        .map(|k| {
            let s = k as f64 / (n - 1) as f64;
            let h = (s - 0.5) * arc_deg.to_radians();
            let field = Vector3::new(dip.cos() * h.cos(), dip.cos() * h.sin(), dip.sin()) * 45.0;
            let slow = Vector3::from_fn(|i, _| {
                disturbance * (std::f64::consts::TAU * (2.0 + i as f64) * s + phases[i]).sin()
            });
            let white = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * noise;
            centre + field + slow + white
        })
        .collect()
}

#[test]
fn a_short_arc_is_named_with_its_extent_and_a_still_cloud_stays_identical() {
    let opts = FitOptions::<f64>::default();
    let mut rng = Rng(41);
    // A 40° turn (a chord of 15.4) with white noise σ 0.2 and a slow disturbance of 2 per
    // axis: no surface fits through the disturbance, but the points reach far beyond their
    // noise.
    let arc = short_arc(&mut rng, 40.0, 0.2, 2.0, 2000);
    let err = fit_auto(arc.as_slice(), &opts).unwrap_err();
    println!("40° arc: {err:?}: {err}");
    let EllipsoidError::ShortArc {
        arc_deg,
        coverage_percent,
    } = err
    else {
        panic!("a 40° arc gave {err:?}");
    };
    // The arc is seen from the failed fit's sphere centre, not the true one: measured 47°,
    // 4 % (seed 41; 57-60° for other phases of the disturbance); limits 30-75° and at most
    // 10 % (a third of the sphere is 33 %).
    assert!((30..=75).contains(&arc_deg), "{arc_deg}°");
    assert!(coverage_percent <= 10, "{coverage_percent} %");
    let text = err.to_string();
    assert!(
        text.contains(&format!(
            "cover only a {arc_deg}° arc ({coverage_percent} % of the sphere)"
        )) && text.contains("turn the sensor through all orientations")
            && !text.contains("all the same"),
        "{text}"
    );

    // The same turn with white noise alone (σ 1, no disturbance): half the chord is 7.7 σ,
    // short of the 15 σ an arc must reach (`SHORT_ARC_SPAN`), the old message. A still sensor: a noise cloud of
    // 20 000 points (σ 1 per axis) about one reading, and the same with 0.25 % of spikes (too
    // few to make an arc): the old message.
    let noisy = short_arc(&mut rng, 40.0, 1.0, 0.0, 2000);
    assert_eq!(
        fit_auto(noisy.as_slice(), &opts).unwrap_err(),
        EllipsoidError::Identical
    );
    let still: Vec<Vector3<f64>> = (0..20_000)
        .map(|_| {
            Vector3::new(
                30.0 + rng.normal(),
                -5.0 + rng.normal(),
                40.0 + rng.normal(),
            )
        })
        .collect();
    let err = fit_auto(still.as_slice(), &opts).unwrap_err();
    assert_eq!(err, EllipsoidError::Identical, "{err}");
    assert!(err.to_string().contains("all the same"), "{err}");
    let mut spiked = still.clone();
    for p in spiked.iter_mut().step_by(200).take(50) {
        *p += Vector3::new(40.0, 0.0, 0.0);
    }
    let err = fit_auto(spiked.as_slice(), &opts).unwrap_err();
    assert_eq!(err, EllipsoidError::Identical, "{err}");
}
