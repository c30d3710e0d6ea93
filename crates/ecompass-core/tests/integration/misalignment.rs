//! The magnetometer-to-accelerometer misalignment from the constant dip, against synthetic truth
//! written from the README's conventions (C = Rγ·Rρ·Rψ, A = C·(0, 0, 1), M = C·B(cos δ, 0, sin δ)),
//! independently of the crate.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use crate::synth;

use ecompass_core::fit::misalignment::{
    fit_misalignment, gravity_weight, Corrected, GravityWeighted, Loss, Misalignment,
    MisalignmentError, MisalignmentOptions, Pairs, Start,
};
use ecompass_core::fit::still::{self, StillConfig};
use ecompass_core::fit::Sample;
use ecompass_core::{heading_vector, AccelCalibration, MagCalibration};
use nalgebra::{Matrix3, Vector3};
use std::f64::consts::{PI, TAU};
use synth::{angle_diff, c_matrix};

/// splitmix64, with uniform and normal draws.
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
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
    fn normal3(&mut self, sigma: f64) -> Vector3<f64> {
        Vector3::new(self.normal(), self.normal(), self.normal()) * sigma
    }
    fn unit(&mut self) -> Vector3<f64> {
        loop {
            let v = self.normal3(1.0);
            if v.norm() > 1e-6 {
                return v.normalize();
            }
        }
    }
}

/// Rotation by `angle` about `axis` (Rodrigues), as an active rotation of vectors.
fn axis_angle(axis: &Vector3<f64>, angle: f64) -> Matrix3<f64> {
    let k = axis.normalize();
    let kx = Matrix3::new(0.0, -k.z, k.y, k.z, 0.0, -k.x, -k.y, k.x, 0.0);
    Matrix3::identity() + kx * angle.sin() + kx * kx * (1.0 - angle.cos())
}

/// Angle of a rotation matrix, degrees (atan2 form: accurate for small angles, also for an
/// f32 matrix that is orthonormal only to rounding).
fn rotation_angle_deg(r: &Matrix3<f64>) -> f64 {
    let vee = Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    );
    (vee.norm() / 2.0)
        .atan2((r.trace() - 1.0) / 2.0)
        .to_degrees()
}

/// Angle between the fitted and the true misalignment, degrees.
fn error_deg(fit: &Matrix3<f64>, truth: &Matrix3<f64>) -> f64 {
    rotation_angle_deg(&(fit * truth.transpose()))
}

/// How the synthetic rotation samples are made.
#[derive(Clone, Copy)]
struct Synth {
    n: usize,
    dip_deg: f64,
    /// Gravity-positive accelerometer noise, g per axis.
    accel_noise: f64,
    /// Magnetometer noise relative to the field, per axis.
    mag_noise: f64,
    /// Fraction of samples with hand motion, and its per-axis σ in g.
    moving: f64,
    motion: f64,
}

const REALISTIC: Synth = Synth {
    n: 5000,
    dip_deg: 66.0,
    accel_noise: 0.0025,
    mag_noise: 0.005,
    moving: 0.3,
    motion: 0.02,
};

/// A uniformly random attitude (roll, pitch, heading), radians.
fn random_attitude(rng: &mut Rng) -> (f64, f64, f64) {
    (
        rng.range(-PI, PI),
        rng.range(-1.0, 1.0).asin(),
        rng.range(0.0, 2.0 * PI),
    )
}

/// One sample at an attitude: calibrated accelerometer (with hand motion and noise) and the
/// ellipsoid-corrected magnetometer in its own (misaligned) frame, `m = Q_true⁻¹·M + noise`.
fn sample_at(
    rng: &mut Rng,
    cfg: &Synth,
    q_true: &Matrix3<f64>,
    (roll, pitch, heading): (f64, f64, f64),
    dip_deg: f64,
) -> Sample<f64> {
    let c = c_matrix(roll, pitch, heading);
    let dip = dip_deg.to_radians();
    let mut a = c * Vector3::new(0.0, 0.0, 1.0) + rng.normal3(cfg.accel_noise);
    if rng.uniform() < cfg.moving {
        a += rng.normal3(cfg.motion);
    }
    let m_body = c * Vector3::new(dip.cos(), 0.0, dip.sin());
    let m = q_true.transpose() * m_body + rng.normal3(cfg.mag_noise);
    Sample { accel: a, mag: m }
}

fn dance(rng: &mut Rng, cfg: &Synth, q_true: &Matrix3<f64>) -> Vec<Sample<f64>> {
    (0..cfg.n)
        .map(|_| {
            let att = random_attitude(rng);
            sample_at(rng, cfg, q_true, att, cfg.dip_deg)
        })
        .collect()
}

fn to_f32(samples: &[Sample<f64>]) -> Vec<Sample<f32>> {
    samples
        .iter()
        .map(|s| Sample {
            accel: s.accel.cast::<f32>(),
            mag: s.mag.cast::<f32>(),
        })
        .collect()
}

fn fit64(samples: &[Sample<f64>]) -> Misalignment<f64> {
    fit_misalignment(
        &GravityWeighted::new(samples),
        &MisalignmentOptions::default(),
    )
    .unwrap()
}

fn rotation_f64(m: &Misalignment<f32>) -> Matrix3<f64> {
    m.rotation.cast::<f64>()
}

#[test]
fn recovers_two_degree_misalignment_f64() {
    for seed in 1..=4u64 {
        let mut rng = Rng(seed);
        let axis = rng.unit();
        let q_true = axis_angle(&axis, 2f64.to_radians());
        let data = dance(&mut rng, &REALISTIC, &q_true);
        let fit = fit64(&data);
        let err = error_deg(&fit.rotation, &q_true);
        let dip_err = fit.dip_deg() - REALISTIC.dip_deg;
        println!(
            "seed {seed}: err {err:.4}° angle {:.4}° dip err {dip_err:.4}° spread {:.3}° \
             std {:.4}° obs {:.3} cond {:.4} it {} used {} start {:?}",
            fit.angle_deg(),
            fit.dip_spread_deg(),
            fit.rotation_std.to_degrees(),
            fit.observability,
            fit.condition,
            fit.iterations,
            fit.samples_used,
            fit.start
        );
        assert!(err < 0.1, "rotation error {err}°");
        assert!((fit.angle_deg() - 2.0).abs() < 0.1);
        assert!(
            fit.axis.dot(&axis) > 0.99,
            "axis {:?} vs {axis:?}",
            fit.axis
        );
        assert!((fit.rotation_vector() - axis * 2f64.to_radians()).norm() < 0.1f64.to_radians());
        assert!(dip_err.abs() < 0.05, "dip error {dip_err}°");
        // The rotation is a proper rotation.
        assert!((fit.rotation * fit.rotation.transpose() - Matrix3::identity()).norm() < 1e-12);
        assert!((fit.rotation.determinant() - 1.0).abs() < 1e-12);
        // Full coverage: observability near 1; spread of the dip of the order of the noise.
        assert!(fit.observability > 0.7);
        assert!(fit.dip_spread_deg() > 0.1 && fit.dip_spread_deg() < 2.0);
        assert!(fit.samples_used > 4900 && fit.samples_used <= 5000);
        assert!(fit.rotation_std.to_degrees() < 0.05);
        // The fitted rotation actually explains the data: applied to m, the dip is constant.
        let spread_after = dip_rms_deg(&data, &fit.rotation, fit.dip);
        let spread_before = dip_rms_deg(&data, &Matrix3::identity(), fit.dip);
        assert!(spread_after < 0.5 * spread_before);
    }
}

/// RMS of asin(â·Q m̂) − dip over the still-weighted samples, degrees (independent of the crate).
fn dip_rms_deg(data: &[Sample<f64>], q: &Matrix3<f64>, dip: f64) -> f64 {
    let (mut s, mut w) = (0.0, 0.0);
    for d in data {
        let wt = if (d.accel.norm() - 1.0).abs() < 0.02 {
            1.0
        } else {
            0.0
        };
        let r = d.accel.normalize().dot(&(q * d.mag.normalize())).asin() - dip;
        s += wt * r * r;
        w += wt;
    }
    (s / w).sqrt().to_degrees()
}

#[test]
fn recovers_two_degree_misalignment_f32() {
    for seed in 11..=13u64 {
        let mut rng = Rng(seed);
        let q_true = axis_angle(&rng.unit(), 2f64.to_radians());
        let data = to_f32(&dance(&mut rng, &REALISTIC, &q_true));
        let fit = fit_misalignment(
            &GravityWeighted::new(data.as_slice()),
            &MisalignmentOptions::default(),
        )
        .unwrap();
        let err = error_deg(&rotation_f64(&fit), &q_true);
        let dip_err = f64::from(fit.dip_deg()) - REALISTIC.dip_deg;
        println!(
            "f32 seed {seed}: err {err:.4}° dip err {dip_err:.4}° it {}",
            fit.iterations
        );
        assert!(err < 0.15, "rotation error {err}°");
        assert!(dip_err.abs() < 0.08, "dip error {dip_err}°");
        assert!(fit.rotation.iter().all(|x| x.is_finite()));
    }
}

#[test]
fn f32_handles_many_samples() {
    let mut rng = Rng(99);
    let q_true = axis_angle(&rng.unit(), 2f64.to_radians());
    let cfg = Synth {
        n: 50_000,
        ..REALISTIC
    };
    let data = to_f32(&dance(&mut rng, &cfg, &q_true));
    let pairs = GravityWeighted::new(data.as_slice());
    // Iterations on every 3rd pair, then a last step on all of them.
    let fit = fit_misalignment(&pairs, &MisalignmentOptions::default()).unwrap();
    let err = error_deg(&rotation_f64(&fit), &q_true);
    let dip_err = f64::from(fit.dip_deg()) - cfg.dip_deg;
    println!("f32 50k: err {err:.4}° dip err {dip_err:.4}°");
    assert!(err < 0.05, "rotation error {err}°");
    assert!(dip_err.abs() < 0.03, "dip error {dip_err}°");
    assert!(fit.samples_used > 49_000);
    // Every pass on every pair: the same answer.
    let all = MisalignmentOptions {
        max_samples_per_iteration: usize::MAX,
        ..MisalignmentOptions::default()
    };
    let full = fit_misalignment(&pairs, &all).unwrap();
    assert!(error_deg(&rotation_f64(&full), &rotation_f64(&fit)) < 0.005);
    assert!((full.dip_deg() - fit.dip_deg()).abs() < 0.002);
    assert_eq!(full.samples_used, fit.samples_used);
}

#[test]
fn large_rotations_need_the_linear_start() {
    for (seed, angle_deg) in [(21u64, 30.0f64), (22, 90.0), (23, 150.0)] {
        let mut rng = Rng(seed);
        let q_true = axis_angle(&rng.unit(), angle_deg.to_radians());
        let data = dance(&mut rng, &REALISTIC, &q_true);
        let fit = fit64(&data);
        let err = error_deg(&fit.rotation, &q_true);
        println!("{angle_deg}°: err {err:.4}° start {:?}", fit.start);
        assert_eq!(fit.start, Start::Linear);
        assert!(
            err < 0.1,
            "rotation error {err}° for a {angle_deg}° misalignment"
        );
        assert!((fit.angle_deg() - angle_deg).abs() < 0.1);
        assert!((fit.dip_deg() - 66.0).abs() < 0.05);
    }
}

#[test]
fn other_dips_and_noise_free_data() {
    let clean = Synth {
        n: 600,
        accel_noise: 0.0,
        mag_noise: 0.0,
        moving: 0.0,
        ..REALISTIC
    };
    for (seed, dip) in [(31u64, 0.0f64), (32, -40.0), (33, 20.0), (34, 75.0)] {
        let mut rng = Rng(seed);
        let q_true = axis_angle(&rng.unit(), 3f64.to_radians());
        let cfg = Synth {
            dip_deg: dip,
            ..clean
        };
        let data = dance(&mut rng, &cfg, &q_true);
        let fit = fit64(&data);
        let err = error_deg(&fit.rotation, &q_true);
        // Exact up to the convergence tolerance (1e-6 rad on the last step).
        assert!(err < 1e-4, "noise-free rotation error {err}° at dip {dip}°");
        assert!((fit.dip_deg() - dip).abs() < 1e-4);
        assert!(fit.dip_spread_deg() < 1e-4);
    }
}

/// Samples all taken while turning about one axis: the rotation about it is not observable.
#[test]
fn planar_motion_is_rejected() {
    let mut rng = Rng(41);
    let q_true = axis_angle(&rng.unit(), 2f64.to_radians());
    let cfg = Synth {
        n: 2000,
        ..REALISTIC
    };
    type Attitudes = Box<dyn Fn(&mut Rng) -> (f64, f64, f64)>;
    let cases: [(&str, Attitudes); 4] = [
        (
            "level turn on a table",
            Box::new(|r: &mut Rng| (0.0, 0.0, r.range(0.0, TAU))),
        ),
        (
            "turn on a table tilted 10°",
            Box::new(|r: &mut Rng| (0.17, 0.0, r.range(0.0, TAU))),
        ),
        (
            "level turn with ±2° wobble",
            Box::new(|r: &mut Rng| {
                (
                    r.range(-0.035, 0.035),
                    r.range(-0.035, 0.035),
                    r.range(0.0, TAU),
                )
            }),
        ),
        (
            "roll only",
            Box::new(|r: &mut Rng| (r.range(-PI, PI), 0.0, 0.5)),
        ),
    ];
    for (name, attitude) in &cases {
        let data: Vec<_> = (0..cfg.n)
            .map(|_| {
                let att = attitude(&mut rng);
                sample_at(&mut rng, &cfg, &q_true, att, cfg.dip_deg)
            })
            .collect();
        let result = fit_misalignment(
            &GravityWeighted::new(data.as_slice()),
            &MisalignmentOptions::default(),
        );
        println!("{name}: {result:?}");
        match result {
            Err(MisalignmentError::Unobservable {
                observability,
                required,
            }) => {
                assert!(observability < required && observability >= 0.0);
            }
            other => panic!("{name}: expected Unobservable, got {other:?}"),
        }
        // f32 too.
        let data32 = to_f32(&data);
        let r32 = fit_misalignment(
            &GravityWeighted::new(data32.as_slice()),
            &MisalignmentOptions::default(),
        );
        assert!(
            matches!(r32, Err(MisalignmentError::Unobservable { .. })),
            "{name} f32: {r32:?}"
        );
    }
}

/// Two tilted planes of rotation are enough (a partial dance), and the observability says so.
#[test]
fn partial_coverage_is_accepted_with_lower_observability() {
    let mut rng = Rng(42);
    let q_true = axis_angle(&rng.unit(), 2f64.to_radians());
    let data: Vec<_> = (0..4000)
        .map(|_| {
            let att = (
                rng.range(-0.6, 0.6),
                rng.range(-0.6, 0.6),
                rng.range(0.0, TAU),
            );
            sample_at(&mut rng, &REALISTIC, &q_true, att, 66.0)
        })
        .collect();
    let fit = fit64(&data);
    let err = error_deg(&fit.rotation, &q_true);
    println!("partial: err {err:.4}° obs {:.3}", fit.observability);
    assert!(fit.observability > 0.05 && fit.observability < 0.7);
    assert!(err < 0.2, "rotation error {err}°");
}

/// A magnet near the device while it was in one range of orientations: those samples see a
/// dip 8° off. Least squares is pulled; the robust loss rejects them.
#[test]
fn wrong_dip_outliers_are_down_weighted() {
    let mut rng = Rng(51);
    let q_true = axis_angle(&rng.unit(), 2f64.to_radians());
    let mut outliers = 0;
    let data: Vec<_> = (0..5000)
        .map(|_| {
            let att = random_attitude(&mut rng);
            let disturbed = att.0 > 0.0 && att.0 < 1.2 && att.1 > 0.0;
            outliers += usize::from(disturbed);
            let dip = if disturbed { 74.0 } else { 66.0 };
            sample_at(&mut rng, &REALISTIC, &q_true, att, dip)
        })
        .collect();
    let frac = outliers as f64 / data.len() as f64;
    let robust = fit64(&data);
    let ls = fit_misalignment(
        &GravityWeighted::new(data.as_slice()),
        &MisalignmentOptions {
            loss: Loss::LeastSquares,
            ..MisalignmentOptions::default()
        },
    )
    .unwrap();
    let huber = fit_misalignment(
        &GravityWeighted::new(data.as_slice()),
        &MisalignmentOptions {
            loss: Loss::Huber(1.345),
            ..MisalignmentOptions::default()
        },
    )
    .unwrap();
    let (e_r, e_ls, e_h) = (
        error_deg(&robust.rotation, &q_true),
        error_deg(&ls.rotation, &q_true),
        error_deg(&huber.rotation, &q_true),
    );
    println!(
        "outliers {frac:.3}: tukey {e_r:.4}° dip {:.3}° out {:.3}; huber {e_h:.4}° dip {:.3}; \
         ls {e_ls:.4}° dip {:.3}°",
        robust.dip_deg(),
        robust.outlier_fraction,
        huber.dip_deg(),
        ls.dip_deg()
    );
    assert!(frac > 0.05 && frac < 0.2);
    assert!(e_r < 0.1, "robust rotation error {e_r}°");
    assert!((robust.dip_deg() - 66.0).abs() < 0.05);
    // Least squares is pulled by the outliers (mostly in the dip, which they bias directly).
    assert!(
        (ls.dip_deg() - 66.0).abs() > 0.3,
        "least squares dip {}",
        ls.dip_deg()
    );
    assert!(
        e_ls > 2.0 * e_r,
        "least squares rotation {e_ls}° vs robust {e_r}°"
    );
    assert!((huber.dip_deg() - 66.0).abs() < (ls.dip_deg() - 66.0).abs());
    // The rejected weight is reported.
    assert!((robust.outlier_fraction - frac).abs() < 0.03);
}

#[test]
fn non_finite_inputs_never_give_non_finite_output() {
    let mut rng = Rng(61);
    let q_true = axis_angle(&rng.unit(), 2f64.to_radians());
    let data = dance(&mut rng, &REALISTIC, &q_true);
    let triples: Vec<(Vector3<f64>, Vector3<f64>, f64)> = data
        .iter()
        .map(|s| (s.accel, s.mag, gravity_weight(&s.accel, 0.05)))
        .collect();
    let used = triples.iter().filter(|t| t.2 > 0.0).count();
    let clean = fit_misalignment(triples.as_slice(), &MisalignmentOptions::default()).unwrap();
    let nan = f64::NAN;
    let inf = f64::INFINITY;
    let mut dirty = Vec::new();
    for (i, t) in triples.iter().enumerate() {
        dirty.push(*t);
        match i % 7 {
            0 => dirty.push((Vector3::new(nan, 0.0, 1.0), t.1, 1.0)),
            1 => dirty.push((t.0, Vector3::new(0.3, inf, 0.1), 1.0)),
            2 => dirty.push((t.0, t.1, nan)),
            3 => dirty.push((t.0, t.1, -1.0)),
            4 => dirty.push((Vector3::zeros(), t.1, 1.0)),
            5 => dirty.push((t.0, Vector3::zeros(), 1.0)),
            _ => dirty.push((t.0, t.1, inf)),
        }
    }
    let fit = fit_misalignment(dirty.as_slice(), &MisalignmentOptions::default()).unwrap();
    assert_eq!(fit.samples_used, used);
    assert_eq!(clean.samples_used, used);
    assert!(error_deg(&fit.rotation, &clean.rotation) < 1e-6);
    assert!((fit.dip - clean.dip).abs() < 1e-9);
    assert!(error_deg(&fit.rotation, &q_true) < 0.1);

    // Nothing usable: a typed error, not NaN.
    let all_nan = vec![
        (
            Vector3::new(nan, nan, nan),
            Vector3::new(nan, nan, nan),
            1.0
        );
        100
    ];
    assert!(matches!(
        fit_misalignment(all_nan.as_slice(), &MisalignmentOptions::default()),
        Err(MisalignmentError::TooFewSamples { used: 0, .. })
    ));
    let none: [(Vector3<f64>, Vector3<f64>, f64); 0] = [];
    assert!(fit_misalignment(&none, &MisalignmentOptions::default()).is_err());
    // Same in f32.
    let dirty32: Vec<(Vector3<f32>, Vector3<f32>, f32)> = dirty
        .iter()
        .map(|(a, m, w)| (a.cast(), m.cast(), *w as f32))
        .collect();
    let fit32 = fit_misalignment(dirty32.as_slice(), &MisalignmentOptions::default()).unwrap();
    assert!(error_deg(&rotation_f64(&fit32), &q_true) < 0.15);
    assert!(fit32.dip.is_finite() && fit32.dip_spread.is_finite());
}

#[test]
fn degenerate_inputs_give_typed_errors() {
    // All samples identical: nothing is observable.
    let one = (
        Vector3::new(0.0, 0.0, 1.0),
        Vector3::new(0.4, 0.0, 0.9),
        1.0,
    );
    let same = vec![one; 500];
    let r = fit_misalignment(same.as_slice(), &MisalignmentOptions::default());
    assert!(
        matches!(r, Err(MisalignmentError::Unobservable { .. })),
        "{r:?}"
    );
    // Too few.
    let few = vec![one; 5];
    let r = fit_misalignment(few.as_slice(), &MisalignmentOptions::default());
    assert!(
        matches!(r, Err(MisalignmentError::TooFewSamples { used: 5, .. })),
        "{r:?}"
    );
    // Field along gravity (at a magnetic pole).
    let mut rng = Rng(71);
    let cfg = Synth {
        dip_deg: 89.0,
        ..REALISTIC
    };
    let data = dance(&mut rng, &cfg, &Matrix3::identity());
    let r = fit_misalignment(
        &GravityWeighted::new(data.as_slice()),
        &MisalignmentOptions::default(),
    );
    assert!(
        matches!(r, Err(MisalignmentError::FieldNearVertical { .. })),
        "{r:?}"
    );
    // Random directions with no common dip: there is no rotation to find, and the fit says so
    // with a typed error (it does not settle: NotConverged) instead of returning one.
    let noise: Vec<_> = (0..2000).map(|_| (rng.unit(), rng.unit(), 1.0)).collect();
    let r = fit_misalignment(noise.as_slice(), &MisalignmentOptions::default());
    assert!(
        matches!(r, Err(MisalignmentError::NotConverged { .. })),
        "{r:?}"
    );
    // Too few iterations allowed: a typed error, not a half-converged rotation.
    let mut rng = Rng(72);
    let q_true = axis_angle(&rng.unit(), 2f64.to_radians());
    let data = dance(&mut rng, &REALISTIC, &q_true);
    let short = MisalignmentOptions {
        max_iterations: 2,
        ..MisalignmentOptions::default()
    };
    let r = fit_misalignment(&GravityWeighted::new(data.as_slice()), &short);
    assert!(
        matches!(r, Err(MisalignmentError::NotConverged { last_step }) if last_step > 0.0),
        "{r:?}"
    );
    // Every error displays a reason.
    for e in [
        MisalignmentError::TooFewSamples {
            used: 1,
            required: 16,
        },
        MisalignmentError::Unobservable {
            observability: 0.01,
            required: 0.05,
        },
        MisalignmentError::FieldNearVertical { mean_cos2: 0.001 },
        MisalignmentError::NotConverged { last_step: 0.1 },
        MisalignmentError::Numerical,
    ] {
        assert!(e.to_string().len() > 10);
    }
}

#[test]
fn weights_select_the_samples() {
    let mut rng = Rng(81);
    let q_true = axis_angle(&rng.unit(), 2f64.to_radians());
    let data = dance(&mut rng, &REALISTIC, &q_true);
    let good: Vec<_> = data
        .iter()
        .map(|s| (s.accel, s.mag, gravity_weight(&s.accel, 0.05)))
        .collect();
    // Garbage with zero weight changes nothing.
    let mut with_garbage = Vec::new();
    for t in &good {
        with_garbage.push(*t);
        with_garbage.push((rng.unit(), rng.unit(), 0.0));
    }
    let a = fit_misalignment(good.as_slice(), &MisalignmentOptions::default()).unwrap();
    let b = fit_misalignment(with_garbage.as_slice(), &MisalignmentOptions::default()).unwrap();
    assert_eq!(a.samples_used, b.samples_used);
    assert!(error_deg(&a.rotation, &b.rotation) < 1e-9);
    // The Samples adapter gives the same as explicit default weights.
    let c = fit64(&data);
    assert!(error_deg(&a.rotation, &c.rotation) < 1e-9);
    assert!((a.dip - c.dip).abs() < 1e-12);
    // A closure visitor too.
    let visit = ecompass_core::fit::source::from_fn(
        |f: &mut dyn FnMut(&ecompass_core::fit::misalignment::Pair<f64>)| {
            for s in &data {
                f(&(s.accel, s.mag, gravity_weight(&s.accel, 0.05)));
            }
        },
    );
    let d = fit_misalignment(&visit, &MisalignmentOptions::default()).unwrap();
    assert!(error_deg(&a.rotation, &d.rotation) < 1e-9);
    // Arrays work as pair sets.
    let arr: [(Vector3<f64>, Vector3<f64>, f64); 64] = core::array::from_fn(|i| good[i]);
    let mut n = 0;
    arr.for_each_pair(|_, _, _| n += 1);
    assert_eq!(n, 64);
}

#[test]
fn gravity_weight_shape() {
    let w = |n: f64| gravity_weight(&Vector3::new(0.0, 0.0, n), 0.05);
    assert_eq!(w(1.0), 1.0);
    assert!((w(1.025) - 0.5625).abs() < 1e-12);
    assert!((w(0.975) - 0.5625).abs() < 1e-12);
    assert_eq!(w(1.05), 0.0);
    assert_eq!(w(0.5), 0.0);
    assert_eq!(w(f64::NAN), 0.0);
    assert_eq!(
        gravity_weight(&Vector3::new(f64::INFINITY, 0.0, 0.0), 0.05),
        0.0
    );
    assert!(w(1.01) > w(1.02) && w(1.02) > w(1.04));
}

/// Raw counts through the calibrations on the fly give the same fit as pre-corrected vectors;
/// the composed `P = s·Q·W` then gives correct headings, `W` alone does not.
#[test]
fn corrected_raw_samples_and_the_composed_calibration() {
    let mut rng = Rng(91);
    let q_true = axis_angle(&rng.unit(), 2f64.to_radians());
    let data = dance(&mut rng, &REALISTIC, &q_true);
    // A distorted sensor: raw = inverse calibration of the corrected vectors.
    let pa = Matrix3::new(1.02e-3, 1e-5, -2e-5, 0.0, 0.98e-3, 3e-5, 1e-5, 0.0, 1.01e-3);
    let oa = Vector3::new(0.02, -0.03, 0.05);
    let w = Matrix3::new(2.1e-3, 5e-5, 0.0, 5e-5, 1.9e-3, -2e-5, 0.0, -2e-5, 2.05e-3);
    let cm = Vector3::new(120.0, -80.0, 40.0);
    let (pa_inv, w_inv) = (pa.try_inverse().unwrap(), w.try_inverse().unwrap());
    let raw: Vec<_> = data
        .iter()
        .map(|s| Sample {
            accel: pa_inv * (s.accel - oa),
            mag: w_inv * s.mag + cm,
        })
        .collect();
    let accel = AccelCalibration::from_parts(&pa, &oa);
    let ellipsoid = MagCalibration::from_parts(&w, &cm);
    let direct = fit64(&data);
    let corrected = fit_misalignment(
        &Corrected::new(raw.as_slice(), accel, ellipsoid),
        &MisalignmentOptions::default(),
    )
    .unwrap();
    assert!(error_deg(&direct.rotation, &corrected.rotation) < 1e-6);
    assert!((direct.dip - corrected.dip).abs() < 1e-9);

    // Headings over fresh test poses.
    let mag = corrected.mag_calibration(&ellipsoid, 48.0);
    let still = Synth {
        accel_noise: 0.0,
        mag_noise: 0.0,
        moving: 0.0,
        ..REALISTIC
    };
    let (mut worst_fixed, mut worst_plain) = (0.0f64, 0.0f64);
    for _ in 0..200 {
        let att = (
            rng.range(-0.6, 0.6),
            rng.range(-0.6, 0.6),
            rng.range(0.0, TAU),
        );
        let s = sample_at(&mut rng, &still, &q_true, att, 66.0);
        let r_m = w_inv * s.mag + cm;
        let a = s.accel;
        let m_fixed = mag.apply(&r_m);
        let m_plain = ellipsoid.apply(&r_m);
        assert!((m_fixed.norm() - 48.0).abs() < 1e-6);
        let e_fixed = angle_diff(heading_vector(&a, &m_fixed), att.2).abs();
        let e_plain = angle_diff(heading_vector(&a, &m_plain), att.2).abs();
        worst_fixed = worst_fixed.max(e_fixed.to_degrees());
        worst_plain = worst_plain.max(e_plain.to_degrees());
    }
    println!("worst heading error: with Q {worst_fixed:.3}°, without {worst_plain:.3}°");
    // Measured 0.054° (noise-free poses: what is left is the fit's own error); limit ~1.9×.
    assert!(worst_fixed < 0.1, "{worst_fixed}°");
    assert!(worst_plain > 2.0);
}

// ---------------------------------------------------------------------------------------------
// The simulator (ecompass-sim): a physical device with a 2° magnetometer misalignment.

use ecompass_sim::{MagnetEvent, Scenario, TrueCalibration};

fn rows(m: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| m[i][j])
}

/// The true rotation and ellipsoid correction of a simulated device: the polar decomposition
/// `P_true = Q·H` (by SVD, here in the test), `W = H/field`.
fn true_polar(truth: &TrueCalibration) -> (Matrix3<f64>, MagCalibration<f64>) {
    let p = rows(&truth.mag_matrix);
    let svd = p.svd(true, true);
    let (u, v_t) = (svd.u.unwrap(), svd.v_t.unwrap());
    assert!((u * v_t).determinant() > 0.0);
    let q = u * v_t;
    let h = v_t.transpose() * Matrix3::from_diagonal(&svd.singular_values) * v_t;
    let w = h / truth.field;
    let c = Vector3::from(truth.mag_offset);
    (q, MagCalibration::from_parts(&w, &c))
}

fn sim_samples(samples: &[ecompass_sim::Sample]) -> Vec<Sample<f64>> {
    samples
        .iter()
        .map(|s| Sample {
            accel: Vector3::from(s.accel.map(f64::from)),
            mag: Vector3::from(s.mag.map(f64::from)),
        })
        .collect()
}

/// Calibrated accelerometer and ellipsoid-corrected magnetometer of the simulated dance, with the
/// caller's stillness weight: the simulator's own `still` flag (1 still, `moving` otherwise).
fn still_weighted(
    data: &ecompass_sim::ScenarioData,
    accel: &AccelCalibration<f64>,
    ellipsoid: &MagCalibration<f64>,
    moving: f64,
) -> Vec<(Vector3<f64>, Vector3<f64>, f64)> {
    data.dance
        .iter()
        .zip(sim_samples(&data.dance))
        .map(|(s, r)| {
            let w = if s.still { 1.0 } else { moving };
            (accel.apply(&r.accel), ellipsoid.apply(&r.mag), w)
        })
        .collect()
}

fn true_accel(truth: &TrueCalibration) -> AccelCalibration<f64> {
    AccelCalibration::from_parts(
        &rows(&truth.accel_matrix),
        &Vector3::from(truth.accel_offset),
    )
}

/// The simulated hand-held dance (60 s at 50 Hz, 25 % pauses with tremor, 0.03 g hand motion):
/// with stillness weights the 2° rotation comes back within 0.15° (the pauses' tremor, about
/// 0.35° of dip per sample and correlated in time, is the limit); weighting by |A| alone lets the
/// hand motion through and costs several tenths of a degree.
#[test]
fn simulator_dance_recovers_the_two_degree_misalignment() {
    for seed in 1..=3u64 {
        let data = Scenario::clean(seed).generate();
        let truth = &data.truth;
        let (q_true, ellipsoid) = true_polar(truth);
        let accel = true_accel(truth);
        assert!((1.0..3.0).contains(&rotation_angle_deg(&q_true)));

        let raw = sim_samples(&data.dance);
        let still = still_weighted(&data, &accel, &ellipsoid, 0.0);
        let fit = fit_misalignment(still.as_slice(), &MisalignmentOptions::default()).unwrap();
        let err = error_deg(&fit.rotation, &q_true);
        let dip_err = fit.dip_deg() - truth.dip_deg;
        println!(
            "sim seed {seed}: true angle {:.3}° fit {:.3}° err {err:.4}° dip err {dip_err:.4}° \
             spread {:.3}° obs {:.3} used {}",
            rotation_angle_deg(&q_true),
            fit.angle_deg(),
            fit.dip_spread_deg(),
            fit.observability,
            fit.samples_used,
        );
        assert!(err < 0.15, "rotation error {err}°");
        assert!((fit.angle_deg() - rotation_angle_deg(&q_true)).abs() < 0.15);
        assert!(dip_err.abs() < 0.05, "dip error {dip_err}°");
        assert!(fit.observability > 0.2);

        // Weights from the still detector (window variance of the raw accelerometer) instead of
        // the simulator's flag: the pipeline as a user runs it.
        let mut w_still = vec![0.0; raw.len()];
        still::weights(raw.as_slice(), &StillConfig::for_rate(50.0), |i, w| {
            w_still[i] = w;
        });
        let detected: Vec<_> = raw
            .iter()
            .zip(&w_still)
            .map(|(r, w)| {
                let a = accel.apply(&r.accel);
                (a, ellipsoid.apply(&r.mag), w * gravity_weight(&a, 0.05))
            })
            .collect();
        let fit_det =
            fit_misalignment(detected.as_slice(), &MisalignmentOptions::default()).unwrap();
        let err_det = error_deg(&fit_det.rotation, &q_true);
        println!("  still detector: err {err_det:.4}°");
        assert!(
            err_det < 0.15,
            "still-detector-weighted rotation error {err_det}°"
        );

        // Moving samples with a little weight: still fine.
        let some = still_weighted(&data, &accel, &ellipsoid, 0.05);
        let fit_some = fit_misalignment(some.as_slice(), &MisalignmentOptions::default()).unwrap();
        assert!(error_deg(&fit_some.rotation, &q_true) < 0.15);

        // The default |A| weighting on raw counts through the calibrations: hand motion gets in.
        let fit_g = fit_misalignment(
            &Corrected::new(raw.as_slice(), accel, ellipsoid),
            &MisalignmentOptions::default(),
        )
        .unwrap();
        let err_g = error_deg(&fit_g.rotation, &q_true);
        println!("  |A|-weighted: err {err_g:.4}°");
        // Measured 0.38°, 0.12°, 0.43° (seeds 1-3): hand motion leaks in; limit ~1.9× the worst.
        assert!(err_g < 0.8, "|A|-weighted rotation error {err_g}°");

        // f32, from the same data.
        let still32: Vec<(Vector3<f32>, Vector3<f32>, f32)> = still
            .iter()
            .map(|(a, m, w)| (a.cast(), m.cast(), *w as f32))
            .collect();
        let fit32 = fit_misalignment(still32.as_slice(), &MisalignmentOptions::default()).unwrap();
        let err32 = error_deg(&rotation_f64(&fit32), &q_true);
        assert!(err32 < 0.15, "f32 rotation error {err32}°");
        assert!((f64::from(fit32.dip_deg()) - truth.dip_deg).abs() < 0.06);
    }
}

/// A magnet passing near the device during the dance (8 s of 60, up to 150 mG on 480 mG):
/// least squares is pulled by degrees, the Tukey loss rejects it.
#[test]
fn simulator_magnet_event_is_rejected() {
    let mut scenario = Scenario::clean(7);
    scenario.dance.magnet = Some(MagnetEvent {
        start_s: 20.0,
        duration_s: 8.0,
        peak: 150.0,
        turn_rate: 0.2,
    });
    let data = scenario.generate();
    let truth = &data.truth;
    let (q_true, ellipsoid) = true_polar(truth);
    let pairs = still_weighted(&data, &true_accel(truth), &ellipsoid, 0.0);
    let disturbed = data
        .dance
        .iter()
        .filter(|s| s.still && s.mag_disturbed)
        .count() as f64
        / data.dance.iter().filter(|s| s.still).count() as f64;
    let fit = |loss| {
        fit_misalignment(
            pairs.as_slice(),
            &MisalignmentOptions {
                loss,
                ..MisalignmentOptions::default()
            },
        )
        .unwrap()
    };
    let (robust, huber, ls) = (
        fit(Loss::Tukey(4.685)),
        fit(Loss::Huber(1.345)),
        fit(Loss::LeastSquares),
    );
    let (e_r, e_h, e_ls) = (
        error_deg(&robust.rotation, &q_true),
        error_deg(&huber.rotation, &q_true),
        error_deg(&ls.rotation, &q_true),
    );
    println!(
        "magnet ({disturbed:.3} of still samples disturbed): tukey {e_r:.4}° dip {:.3}° \
         outliers {:.3}; huber {e_h:.4}°; ls {e_ls:.4}° dip {:.3}°",
        robust.dip_deg(),
        robust.outlier_fraction,
        ls.dip_deg()
    );
    assert!(disturbed > 0.05);
    assert!(e_r < 0.1, "robust rotation error {e_r}°");
    assert!((robust.dip_deg() - truth.dip_deg).abs() < 0.05);
    assert!(e_ls > 1.0, "least squares should be pulled: {e_ls}°");
    assert!(e_r < e_h && e_h < e_ls);
    assert!(robust.outlier_fraction > 0.03);
}

// ---------------------------------------------------------------------------------------------
// Real recordings (tests/data, see its README): physical consistency only, no ground truth.

/// The first six numeric columns of a recording in `tests/data`. A missing file fails the test:
/// the recordings are part of the repository.
fn read_csv(relative: &str) -> Vec<[f64; 6]> {
    let path = format!("{}/../../tests/data/{relative}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{path}: {e} (the recordings ship in tests/data)"));
    let rows: Vec<[f64; 6]> = text
        .lines()
        .skip(1)
        .filter_map(|l| {
            let v: Vec<f64> = l.split(',').filter_map(|x| x.trim().parse().ok()).collect();
            (v.len() >= 6).then(|| [v[0], v[1], v[2], v[3], v[4], v[5]])
        })
        .collect();
    assert!(rows.len() > 100, "{path}: only {} rows", rows.len());
    rows
}

/// Dip spread (weighted RMS of asin(â·Q m̂) about its weighted mean), degrees.
fn dip_spread_deg(pairs: &[(Vector3<f64>, Vector3<f64>, f64)], q: &Matrix3<f64>) -> f64 {
    let dips: Vec<(f64, f64)> = pairs
        .iter()
        .map(|(a, m, w)| (a.normalize().dot(&(q * m.normalize())).asin(), *w))
        .collect();
    let wsum: f64 = dips.iter().map(|d| d.1).sum();
    let mean = dips.iter().map(|d| d.0 * d.1).sum::<f64>() / wsum;
    let var = dips.iter().map(|d| (d.0 - mean).powi(2) * d.1).sum::<f64>() / wsum;
    var.sqrt().to_degrees()
}

/// A full-sphere hand tumble of a real sensor (accelerometer already calibrated by its author,
/// magnetometer raw): after the plain ellipsoid, the fitted rotation makes the dip more constant,
/// is small (both sensors on one board), and moves exactly with an extra known rotation.
#[test]
fn real_tumble_ck_explorer() {
    let rows = read_csv("ck-explorer/acc_mag_log.csv");
    let samples: Vec<Sample<f64>> = rows
        .iter()
        .map(|r| Sample {
            accel: Vector3::new(r[0], r[1], r[2]),
            mag: Vector3::new(r[3], r[4], r[5]),
        })
        .collect();
    let ellipsoid = ecompass_core::fit::seed::mag_plain_ellipsoid(samples.as_slice(), 1.0).unwrap();
    let pairs: Vec<_> = samples
        .iter()
        .map(|s| {
            let w = gravity_weight(&s.accel, 0.05);
            (s.accel, ellipsoid.apply(&s.mag), w)
        })
        .collect();
    let fit = fit_misalignment(pairs.as_slice(), &MisalignmentOptions::default()).unwrap();
    let before = dip_spread_deg(&pairs, &Matrix3::identity());
    let after = dip_spread_deg(&pairs, &fit.rotation);
    println!(
        "ck-explorer: Q {:.3}° about {:?}, dip {:.2}°, spread {before:.3}° -> {after:.3}° \
         (fit {:.3}°), observability {:.3}, used {}",
        fit.angle_deg(),
        fit.axis.as_slice(),
        fit.dip_deg(),
        fit.dip_spread_deg(),
        fit.observability,
        fit.samples_used
    );
    assert!(fit.observability > 0.5);
    // Measured 0.93° (both sensors on one board); limit ~1.6×.
    assert!(fit.angle_deg() < 1.5, "{}°", fit.angle_deg());
    assert!(after < before);
    assert!(fit.dip_spread_deg() < 3.0);
    // An extra known 10° rotation of the magnetometer data is recovered on top.
    let extra = axis_angle(&Vector3::new(0.2, -0.7, 0.4), 10f64.to_radians());
    let rotated: Vec<_> = pairs
        .iter()
        .map(|(a, m, w)| (*a, extra.transpose() * m, *w))
        .collect();
    let fit2 = fit_misalignment(rotated.as_slice(), &MisalignmentOptions::default()).unwrap();
    let err = error_deg(&fit2.rotation, &(fit.rotation * extra));
    assert!(err < 0.01, "extra rotation recovered to {err}°");
    assert!((fit2.dip - fit.dip).abs() < 1e-4);
    // f32 agrees.
    let pairs32: Vec<(Vector3<f32>, Vector3<f32>, f32)> = pairs
        .iter()
        .map(|(a, m, w)| (a.cast(), m.cast(), *w as f32))
        .collect();
    let fit32 = fit_misalignment(pairs32.as_slice(), &MisalignmentOptions::default()).unwrap();
    assert!(error_deg(&rotation_f64(&fit32), &fit.rotation) < 0.02);
}

/// A floor robot turning (nearly level throughout): the rotation is not observable, and the fit
/// says so instead of returning one.
#[test]
fn real_floor_robot_is_unobservable() {
    for file in [
        "ubot-lsm303dlhc/etc_LSM303__2021_1_9_5_22_15_2_281.csv",
        "ubot-lsm303dlhc/etc_LSM303__2021_1_9_5_22_34_55_410.csv",
    ] {
        let rows = read_csv(file);
        // Rough hard-iron centre: min/max midpoint of the magnetometer (the turns are planar).
        let mut lo = Vector3::repeat(f64::MAX);
        let mut hi = Vector3::repeat(f64::MIN);
        for r in &rows {
            let m = Vector3::new(r[3], r[4], r[5]);
            lo = lo.inf(&m);
            hi = hi.sup(&m);
        }
        let centre = (lo + hi) / 2.0;
        let pairs: Vec<_> = rows
            .iter()
            .map(|r| {
                let a = Vector3::new(r[0], r[1], r[2]) / 9.80665;
                (a, Vector3::new(r[3], r[4], r[5]) - centre, 1.0)
            })
            .collect();
        let result = fit_misalignment(pairs.as_slice(), &MisalignmentOptions::default());
        println!("{file}: {result:?}");
        assert!(
            matches!(result, Err(MisalignmentError::Unobservable { .. })),
            "{file}: {result:?}"
        );
    }
}

/// Hand jitter on every accelerometer sample (0.03 g per axis, white) with uneven coverage
/// (tilts within ±35°, headings over half a turn): noise across `â` adds `σ²·(1 − x²)` to every
/// squared residual, which a plain fit lowers by rotating towards a larger dip where the
/// coverage is one-sided. The errors-in-variables correction removes that first-order bias.
/// Measured over seeds 1-6: 0.060-0.200° with the correction, 0.75-0.94° without (the
/// correction's `noise` set to zero); limit = worst with + 0.05°, well under the bias.
#[test]
fn white_accelerometer_jitter_does_not_bias_the_rotation() {
    let jittery = Synth {
        n: 20_000,
        accel_noise: 0.03,
        moving: 0.0,
        ..REALISTIC
    };
    let mut worst = 0.0f64;
    for seed in 1..=6u64 {
        let mut rng = Rng(seed);
        let q_true = axis_angle(&rng.unit(), 2f64.to_radians());
        let data: Vec<_> = (0..jittery.n)
            .map(|_| {
                let att = (
                    rng.range(-0.6, 0.6),
                    rng.range(-0.6, 0.6),
                    rng.range(0.0, PI),
                );
                sample_at(&mut rng, &jittery, &q_true, att, 66.0)
            })
            .collect();
        let fit = fit64(&data);
        let err = error_deg(&fit.rotation, &q_true);
        println!("seed {seed}: jitter 0.03 g, rotation error {err:.4}°");
        worst = worst.max(err);
    }
    assert!(worst < 0.25, "worst rotation error {worst:.4}°");
}
