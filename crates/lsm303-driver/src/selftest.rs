//! Self-test evaluation (LSM303AGR only; the LSM303DLHC datasheet defines none).
//!
//! Procedure and limits follow ST's published `lsm303agr_self_test` example (accelerometer:
//! normal mode, ±2 g, 100 Hz, wait 90 ms, discard one, average 5 with self-test off and on,
//! limits 68..1440 mg; magnetometer: continuous 100 Hz with temperature compensation and
//! offset cancellation, wait 20 ms / 60 ms, average 50, limits 15..500 mgauss).
//!
//! The accelerometer limits are applied in mg through the driver's own sensitivity of the
//! self-test setting (3.9 mg/LSB, normal mode at ±2 g): 68 / 3.9 = 17.4 LSB to
//! 1440 / 3.9 = 369.2 LSB. (The rounded 17..360 LSB sometimes quoted would refuse a chip
//! whose change is 1404..1440 mg and pass one at 66..68 mg.)

use crate::{AccelMode, AccelScale, AccelSensitivity, Chip};

/// Result of a self-test: the mean output change per axis against the datasheet limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SelfTestReport {
    /// |mean(on) − mean(off)| per axis, in LSB of the self-test configuration
    /// (accelerometer: 10-bit normal-mode counts at ±2 g; magnetometer: 1.5 mgauss counts).
    pub delta_lsb: [f32; 3],
    /// Lower limit, in the same unit.
    pub min_lsb: f32,
    /// Upper limit, in the same unit.
    pub max_lsb: f32,
    /// Every axis is within the limits.
    pub passed: bool,
}

/// Samples averaged with self-test off and on (accelerometer).
pub(crate) const ACCEL_SAMPLES: i32 = 5;
/// Samples averaged with self-test off and on (magnetometer).
pub(crate) const MAG_SAMPLES: i32 = 50;
/// Settling wait after each accelerometer self-test step.
pub(crate) const ACCEL_WAIT_US: u32 = 90_000;
/// Settling wait after configuring the magnetometer.
pub(crate) const MAG_WAIT_OFF_US: u32 = 20_000;
/// Settling wait after enabling the magnetometer self-test.
pub(crate) const MAG_WAIT_ON_US: u32 = 60_000;
/// Interval between data-ready polls.
pub(crate) const POLL_INTERVAL_US: u32 = 1_000;
/// Data-ready polls before giving up with [`Error::Timeout`](crate::Error::Timeout).
pub(crate) const MAX_POLLS: u32 = 200;

/// Accelerometer limits in mg (ST's self-test example).
const ACCEL_MIN_MG: i64 = 68;
const ACCEL_MAX_MG: i64 = 1440;
/// Sensitivity of the self-test setting, µg per LSB (normal mode, ±2 g: 3.9 mg/LSB).
const ACCEL_UG_PER_LSB: u32 =
    AccelSensitivity::of(Chip::Agr, AccelMode::Normal, AccelScale::G2).micro_g_per_lsb();
/// Magnetometer limits in mgauss; 1 LSB = 1.5 mgauss = 3/2.
const MAG_MIN_MGAUSS: i32 = 15;
const MAG_MAX_MGAUSS: i32 = 500;

/// Evaluates accelerometer sums of `ACCEL_SAMPLES` samples.
pub(crate) fn accel_report(off: [i32; 3], on: [i32; 3]) -> SelfTestReport {
    let n = i64::from(ACCEL_SAMPLES);
    let ug = i64::from(ACCEL_UG_PER_LSB);
    // 68 mg ≤ |Δ| / n · 3.9 mg ≤ 1440 mg  ⇔  68 000 n ≤ 3900 |Δ| ≤ 1 440 000 n, exactly.
    let limits_ug = ACCEL_MIN_MG * 1000 * n..=ACCEL_MAX_MG * 1000 * n;
    report(off, on, ACCEL_SAMPLES, |d| {
        limits_ug.contains(&(i64::from(d) * ug))
    })
    .with_limits(
        (ACCEL_MIN_MG * 1000) as f32 / ug as f32,
        (ACCEL_MAX_MG * 1000) as f32 / ug as f32,
    )
}

/// Evaluates magnetometer sums of `MAG_SAMPLES` samples.
pub(crate) fn mag_report(off: [i32; 3], on: [i32; 3]) -> SelfTestReport {
    let n = MAG_SAMPLES;
    // 15 n ≤ 1.5 |Δ| ≤ 500 n  ⇔  30 n ≤ 3 |Δ| ≤ 1000 n, exactly in integers.
    report(off, on, n, |d| {
        (2 * MAG_MIN_MGAUSS * n..=2 * MAG_MAX_MGAUSS * n).contains(&(3 * d))
    })
    .with_limits(MAG_MIN_MGAUSS as f32 / 1.5, MAG_MAX_MGAUSS as f32 / 1.5)
}

fn report(off: [i32; 3], on: [i32; 3], n: i32, ok: impl Fn(i32) -> bool) -> SelfTestReport {
    let [ox, oy, oz] = off;
    let [nx, ny, nz] = on;
    let deltas = [
        nx.saturating_sub(ox).saturating_abs(),
        ny.saturating_sub(oy).saturating_abs(),
        nz.saturating_sub(oz).saturating_abs(),
    ];
    SelfTestReport {
        delta_lsb: deltas.map(|d| d as f32 / n as f32),
        min_lsb: 0.0,
        max_lsb: 0.0,
        passed: deltas.iter().all(|&d| ok(d)),
    }
}

impl SelfTestReport {
    fn with_limits(mut self, min: f32, max: f32) -> Self {
        self.min_lsb = min;
        self.max_lsb = max;
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accel_limits_are_68_to_1440_mg() {
        assert_eq!(ACCEL_SAMPLES, 5);
        // Sums of 5 samples: 88 → 17.6 LSB = 68.64 mg (pass), 87 → 17.4 LSB = 67.86 mg
        // (fail); 1846 → 369.2 LSB = 1439.88 mg (pass), 1847 → 369.4 LSB = 1440.66 mg (fail).
        assert!(accel_report([0; 3], [88, -1846, 500]).passed);
        assert!(!accel_report([0; 3], [87, 500, 500]).passed);
        assert!(!accel_report([0; 3], [500, 1847, 500]).passed);
        let r = accel_report([0; 3], [500; 3]);
        assert!((r.min_lsb - 68.0 / 3.9).abs() < 1e-4, "{}", r.min_lsb);
        assert!((r.max_lsb - 1440.0 / 3.9).abs() < 1e-3, "{}", r.max_lsb);
    }

    #[test]
    fn mag_limits_in_mgauss() {
        let n = MAG_SAMPLES;
        // 10 LSB = 15 mgauss (pass), 333 LSB = 499.5 (pass), 334 LSB = 501 (fail).
        assert!(mag_report([0; 3], [10 * n, 333 * n, -10 * n]).passed);
        assert!(!mag_report([0; 3], [10 * n - 1, 100 * n, 100 * n]).passed);
        assert!(!mag_report([0; 3], [100 * n, 334 * n, 100 * n]).passed);
    }
}
