//! Raw sample → calibrated attitude on the host, per reading (criterion).
//!
//! Routes (`ecompass_benches::heading`, shared with `heading_min`):
//! - `compass_attitude_from_counts/{f32,f64}`: `Compass::attitude_from_counts`, the whole path (axis maps,
//!   calibration, every validity check, vector route).
//! - `trig/{f32,f64}`: axis maps and calibration applied by hand, then `heading_trig` (seed
//!   eq. 15-18 in atan2 form, eq. 17 corrected); no validity checks.
//! - `vector/{f32,f64}`: the same, then `heading_vector` (heading only).
//! - `seed_plain/f64`: the baseline, the seed's formulas written plainly with `std` f64 math:
//!   normalise A, ρ = asin(−Ax), γ = asin(Ay / cos ρ), the corrected eq. 17, ψ = atan2(−Yh, Xh)
//!   wrapped to [0, 2π).
//!
//! Every iteration processes one reading, cycling through the 256, so the reported time is per
//! reading. `cargo bench -p ecompass-benches --bench heading`; short measurement (2 s, 50
//! samples) because the benchmark machine is shared.

use criterion::{criterion_group, criterion_main, Criterion};
use ecompass_benches::heading::{Routes, N, ROUTES};
use std::time::Duration;

fn bench(c: &mut Criterion) {
    let routes = Routes::new();
    let mut group = c.benchmark_group("raw_to_attitude");
    for (route, name) in ROUTES.iter().enumerate() {
        let mut i = 0usize;
        group.bench_function(*name, |b| {
            b.iter(|| {
                i = (i + 1) & (N - 1);
                routes.run(route, &routes.raw[i]);
            })
        });
    }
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
