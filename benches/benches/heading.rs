//! Raw sample → calibrated attitude on the host, per reading.
//!
//! Readings: 256 raw count pairs (chip axes): 180 from the simulator's test poses, 76 from its
//! rotation dance
//! (`ecompass-sim`, scenario clean, seed 6), with the device's exact calibration and the axis
//! maps of the firmware test (`-x+y+z`, `+x-y-z`). Every iteration processes one reading,
//! cycling through the 256, so the reported time is per reading.
//!
//! - `compass_update_raw/{f32,f64}`: `Compass::update_raw`, the whole path (axis maps,
//!   calibration, every validity check, vector route).
//! - `trig/{f32,f64}`: axis maps and calibration applied by hand, then `heading_trig` (seed
//!   eq. 15-18 in atan2 form, eq. 17 corrected); no validity checks.
//! - `vector/{f32,f64}`: the same, then `heading_vector` (heading only).
//! - `seed_plain/f64`: the baseline, the seed's formulas written plainly with `std` f64 math:
//!   normalise A, ρ = asin(−Ax), γ = asin(Ay / cos ρ), the corrected eq. 17, ψ = atan2(−Yh, Xh)
//!   wrapped to [0, 2π).
//!
//! `cargo bench -p ecompass-benches --bench heading`; short measurement (2 s, 50 samples) because
//! the benchmark machine is shared.

use criterion::{criterion_group, criterion_main, Criterion};
use ecompass_core::{
    heading_trig, heading_vector, AccelCalibration, AxisMap, Calibration, Compass, MagCalibration,
    Real, Vector3,
};
use ecompass_sim::Scenario;
use std::hint::black_box;
use std::time::Duration;

const SEED: u64 = 6;
const N: usize = 256;

struct Setup {
    raw: Vec<([i16; 3], [i16; 3])>,
    cal: Calibration<f64>,
    accel_axes: AxisMap,
    mag_axes: AxisMap,
}

fn setup() -> Setup {
    let data = Scenario::clean(SEED).generate();
    let t = &data.truth;
    let cal = Calibration::new(
        AccelCalibration::new(t.accel_matrix, t.accel_offset),
        MagCalibration::new(t.mag_matrix, t.mag_offset),
    )
    .with_reference(t.field, t.dip_deg.to_radians());
    let accel_axes = AxisMap::parse_mirrored("-x+y+z").unwrap();
    let mag_axes = AxisMap::parse("+x-y-z").unwrap();
    let (to_chip_a, to_chip_m) = (accel_axes.inverse(), mag_axes.inverse());
    let dance_step = data.dance.len() / 80;
    let body = data
        .test_poses
        .iter()
        .flat_map(|p| p.samples.iter().step_by(10))
        .chain(data.dance.iter().step_by(dance_step));
    let raw: Vec<_> = body
        .map(|s| {
            (
                to_chip_a.apply_array(&s.accel),
                to_chip_m.apply_array(&s.mag),
            )
        })
        .take(N)
        .collect();
    assert_eq!(raw.len(), N);
    Setup {
        raw,
        cal,
        accel_axes,
        mag_axes,
    }
}

fn to_f32(cal: &Calibration<f64>) -> Calibration<f32> {
    let m = |m: [[f64; 3]; 3]| m.map(|r| r.map(|x| x as f32));
    let v = |v: [f64; 3]| v.map(|x| x as f32);
    let r = cal.reference.unwrap();
    Calibration::new(
        AccelCalibration::new(m(cal.accel.matrix), v(cal.accel.offset)),
        MagCalibration::new(m(cal.mag.matrix), v(cal.mag.offset)),
    )
    .with_reference(r.field as f32, r.dip as f32)
}

/// Axis maps and calibration, as a user of the free functions would apply them.
fn calibrated<T: Real>(
    cal: &Calibration<T>,
    axes: (AxisMap, AxisMap),
    raw: &([i16; 3], [i16; 3]),
) -> (Vector3<T>, Vector3<T>) {
    let v = |c: [i16; 3]| Vector3::new(T::from(c[0]), T::from(c[1]), T::from(c[2]));
    (
        cal.accel.apply(&axes.0.apply(&v(raw.0))),
        cal.mag.apply(&axes.1.apply(&v(raw.1))),
    )
}

/// The seed's formulas, written plainly in f64 (the baseline).
mod seed_plain {
    pub struct Cal {
        pub accel_axes: ecompass_core::AxisMap,
        pub mag_axes: ecompass_core::AxisMap,
        pub pa: [[f64; 3]; 3],
        pub oa: [f64; 3],
        pub pm: [[f64; 3]; 3],
        pub om: [f64; 3],
    }

    fn mat(p: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
        p.map(|row| row[0] * v[0] + row[1] * v[1] + row[2] * v[2])
    }

    /// (roll, pitch, heading) in radians.
    pub fn attitude(cal: &Cal, raw: &([i16; 3], [i16; 3])) -> (f64, f64, f64) {
        let ra = cal.accel_axes.apply_array(&raw.0).map(f64::from);
        let rm = cal.mag_axes.apply_array(&raw.1).map(f64::from);
        // eq. 4 and eq. 9
        let a = mat(&cal.pa, ra);
        let a = [a[0] + cal.oa[0], a[1] + cal.oa[1], a[2] + cal.oa[2]];
        let m = mat(
            &cal.pm,
            [rm[0] - cal.om[0], rm[1] - cal.om[1], rm[2] - cal.om[2]],
        );
        // eq. 15-16 on the normalised acceleration
        let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        let (ax, ay) = (a[0] / n, a[1] / n);
        let pitch = (-ax).asin();
        let roll = (ay / pitch.cos()).asin();
        // eq. 17 (corrected) and eq. 18
        let (sr, cr) = roll.sin_cos();
        let (sp, cp) = pitch.sin_cos();
        let xh = m[0] * cp + (m[1] * sr + m[2] * cr) * sp;
        let yh = m[1] * cr - m[2] * sr;
        let heading = (-yh).atan2(xh).rem_euclid(std::f64::consts::TAU);
        (roll, pitch, heading)
    }
}

fn bench(c: &mut Criterion) {
    let s = setup();
    let axes = (s.accel_axes, s.mag_axes);
    let cal64 = s.cal;
    let cal32 = to_f32(&cal64);
    let raw = &s.raw;
    let mut group = c.benchmark_group("raw_to_attitude");

    let compass64 = Compass::new(cal64).with_axes(axes.0, axes.1);
    let compass32 = Compass::new(cal32).with_axes(axes.0, axes.1);
    let mut i = 0usize;
    let mut next = move || {
        i = (i + 1) & (N - 1);
        i
    };
    group.bench_function("compass_update_raw/f32", |b| {
        b.iter(|| {
            let r = &raw[next()];
            compass32.update_raw(black_box(r.0), black_box(r.1))
        })
    });
    group.bench_function("compass_update_raw/f64", |b| {
        b.iter(|| {
            let r = &raw[next()];
            compass64.update_raw(black_box(r.0), black_box(r.1))
        })
    });
    group.bench_function("trig/f32", |b| {
        b.iter(|| {
            let (a, m) = calibrated(&cal32, axes, black_box(&raw[next()]));
            heading_trig(&a, &m)
        })
    });
    group.bench_function("trig/f64", |b| {
        b.iter(|| {
            let (a, m) = calibrated(&cal64, axes, black_box(&raw[next()]));
            heading_trig(&a, &m)
        })
    });
    group.bench_function("vector/f32", |b| {
        b.iter(|| {
            let (a, m) = calibrated(&cal32, axes, black_box(&raw[next()]));
            heading_vector(&a, &m)
        })
    });
    group.bench_function("vector/f64", |b| {
        b.iter(|| {
            let (a, m) = calibrated(&cal64, axes, black_box(&raw[next()]));
            heading_vector(&a, &m)
        })
    });
    let plain = seed_plain::Cal {
        accel_axes: axes.0,
        mag_axes: axes.1,
        pa: cal64.accel.matrix,
        oa: cal64.accel.offset,
        pm: cal64.mag.matrix,
        om: cal64.mag.offset,
    };
    // The baseline agrees with the compass where the seed's asin form holds (|roll| < 90°).
    let mut upright = 0;
    for r in raw {
        let att = compass64.update_raw(r.0, r.1).unwrap();
        if att.roll.abs() < std::f64::consts::FRAC_PI_2 {
            let (_, _, h) = seed_plain::attitude(&plain, r);
            let d = (att.heading - h).rem_euclid(std::f64::consts::TAU);
            assert!(d.min(std::f64::consts::TAU - d) < 1e-9, "{r:?}");
            upright += 1;
        }
    }
    assert!(upright > N / 2);
    group.bench_function("seed_plain/f64", |b| {
        b.iter(|| seed_plain::attitude(&plain, black_box(&raw[next()])))
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_secs(1))
        .sample_size(50);
    targets = bench
}
criterion_main!(benches);
