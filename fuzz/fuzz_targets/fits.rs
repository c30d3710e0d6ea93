//! The fits on arbitrary sample sets, f32 and f64: never a panic; a result is finite and
//! invertible, and an accepted session has finite quality figures.
//!
//! The first byte picks the float type, the encoding and the accelerometer input. Raw mode
//! reads every value as an IEEE bit pattern (NaN, ±inf, subnormals, ±huge); near mode perturbs
//! points on an ellipsoid by the bytes, so the fits go past their input checks.
#![no_main]

use ecompass_core::fit::ellipsoid::{self, EllipsoidModel, FitOptions, MagOf};
use ecompass_core::fit::session::{calibrate, AccelInput, Options};
use ecompass_core::fit::{Position, Sample};
use ecompass_core::{AccelCalibration, Real, Vector3};
use libfuzzer_sys::fuzz_target;

const MAX_SAMPLES: usize = 600;

fn raw_f64(chunk: &[u8]) -> f64 {
    let mut b = [0u8; 8];
    b[..chunk.len().min(8)].copy_from_slice(&chunk[..chunk.len().min(8)]);
    f64::from_le_bytes(b)
}

fn raw_f32(chunk: &[u8]) -> f32 {
    let mut b = [0u8; 4];
    b[..chunk.len().min(4)].copy_from_slice(&chunk[..chunk.len().min(4)]);
    f32::from_le_bytes(b)
}

/// Samples from the bytes: `near` puts them on a tilted ellipsoid (field 500, hard iron) with a
/// direction and a perturbation from each record, else every value is a raw bit pattern.
fn samples<T: Real>(
    bytes: &[u8],
    near: bool,
    from_bits: impl Fn(&[u8]) -> T,
    width: usize,
) -> Vec<(Sample<T>, Option<Position>)> {
    let t = |x: f64| -> T { nalgebra::convert(x) };
    let record = if near { 7 } else { 6 * width + 1 };
    bytes
        .chunks_exact(record)
        .take(MAX_SAMPLES)
        .map(|r| {
            let label = Position::from_number(r[record - 1] % 8);
            if near {
                let angle = |b: u8| f64::from(b) / 256.0 * std::f64::consts::TAU;
                let (th, ph) = (angle(r[0]), angle(r[1]) / 2.0);
                let dir = [th.cos() * ph.sin(), th.sin() * ph.sin(), ph.cos()];
                let noise = |b: u8| f64::from(b as i8) * 0.5;
                let mag = Vector3::new(
                    t(500.0 * dir[0] * 1.1 + 120.0 + noise(r[2])),
                    t(500.0 * dir[1] * 0.9 - 40.0 + noise(r[3])),
                    t(500.0 * dir[2] + 300.0 + noise(r[4])),
                );
                let g = Position::from_number(r[5] % 6 + 1).map_or(Vector3::z(), |p| p.gravity());
                let accel = g * t(1000.0) + Vector3::repeat(t(f64::from(r[6] as i8)));
                (Sample { accel, mag }, label)
            } else {
                let v = |k: usize| from_bits(&r[k * width..(k + 1) * width]);
                let sample = Sample {
                    accel: Vector3::new(v(0), v(1), v(2)),
                    mag: Vector3::new(v(3), v(4), v(5)),
                };
                (sample, label)
            }
        })
        .collect()
}

fn check<T: Real>(set: &[(Sample<T>, Option<Position>)], flags: u8) {
    let mags: Vec<Sample<T>> = set.iter().map(|(s, _)| *s).collect();
    let model = match flags >> 4 & 3 {
        0 => EllipsoidModel::Full,
        1 => EllipsoidModel::Diagonal,
        2 => EllipsoidModel::Sphere,
        _ => EllipsoidModel::Circle,
    };
    if let Ok(fit) = ellipsoid::fit(&MagOf(mags.as_slice()), model, &FitOptions::default()) {
        let cal = fit.ellipsoid.mag_calibration();
        assert!(cal.is_valid(), "{fit:?}");
        assert!(fit.rms.is_finite(), "{fit:?}");
    }
    let options = Options::<T>::default();
    let result = if flags & 8 != 0 {
        calibrate(AccelInput::Fit(set), set, &options)
    } else {
        calibrate(
            AccelInput::<'_, [(Sample<T>, Option<Position>)], T>::Given(
                AccelCalibration::identity(),
            ),
            set,
            &options,
        )
    };
    if let Ok(report) = result {
        assert!(report.calibration.is_valid(), "{:?}", report.calibration);
        if report.verdict.accepted() {
            let q = report.quality;
            for x in [
                q.field,
                q.field_rms,
                q.dip,
                q.dip_spread,
                q.coverage,
                q.heading_uncertainty,
            ] {
                assert!(x.is_finite(), "{q:?}");
            }
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&flags, rest)) = data.split_first() else {
        return;
    };
    let near = flags & 2 != 0;
    if flags & 1 == 0 {
        check::<f64>(&samples(rest, near, raw_f64, 8), flags);
    } else {
        check::<f32>(&samples(rest, near, raw_f32, 4), flags);
    }
});
