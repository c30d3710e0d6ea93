//! Self-test evaluation (LSM303AGR only; the LSM303DLHC datasheet defines none).
//!
//! Procedure and limits follow the LSM303AGR datasheet (§2.1, "Self-test output change":
//! accelerometer 17..360 LSb in normal mode at ±2 g) and ST's published `lsm303agr_self_test`
//! example (accelerometer: normal mode, ±2 g, 100 Hz, wait 90 ms, discard one, average 5 with
//! self-test off and on; magnetometer: continuous 100 Hz with temperature compensation and
//! offset cancellation, wait 20 ms / 60 ms, average 50, limits 15..500 mgauss).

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

const ACCEL_MIN_LSB: i32 = 17;
const ACCEL_MAX_LSB: i32 = 360;
/// Magnetometer limits in mgauss; 1 LSB = 1.5 mgauss = 3/2.
const MAG_MIN_MGAUSS: i32 = 15;
const MAG_MAX_MGAUSS: i32 = 500;

/// Evaluates accelerometer sums of `ACCEL_SAMPLES` samples.
pub(crate) fn accel_report(off: [i32; 3], on: [i32; 3]) -> SelfTestReport {
    let n = ACCEL_SAMPLES;
    report(off, on, n, |d| {
        (ACCEL_MIN_LSB * n..=ACCEL_MAX_LSB * n).contains(&d)
    })
    .with_limits(ACCEL_MIN_LSB as f32, ACCEL_MAX_LSB as f32)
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
    fn accel_limits_are_inclusive() {
        let n = ACCEL_SAMPLES;
        assert!(accel_report([0; 3], [17 * n, -360 * n, 100 * n]).passed);
        assert!(!accel_report([0; 3], [17 * n - 1, 100 * n, 100 * n]).passed);
        assert!(!accel_report([0; 3], [100 * n, 360 * n + 1, 100 * n]).passed);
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
