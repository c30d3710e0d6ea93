// Calibration exported by ecompass-cli (made 2026-12-13).
// Raw readings must be mapped to body axes first: accelerometer -x+y+z, magnetometer +x-y-z.
use ecompass_core::{AccelCalibration, Calibration, MagCalibration};

/// The accelerometer and magnetometer calibration, with the reference field and dip.
pub const CALIBRATION: Calibration<f32> = Calibration::new(
    AccelCalibration::new(
        [
            [0.0010213, -4.2e-6, 1.87e-5],
            [5.1e-6, 0.0009874, -9.3e-6],
            [-1.68e-5, 1.02e-5, 0.0010051],
        ],
        [0.0213, -0.0147, 0.0382],
    ),
    MagCalibration::new(
        [
            [0.15123, 0.00412, -0.00587],
            [0.00221, 0.14876, 0.00334],
            [0.00663, -0.00298, 0.15402],
        ],
        [143.2, -87.6, 41.9],
    ),
)
.with_reference(48.7, 1.1536627);

/// Accelerometer chip-to-body axis map (`AxisMap::parse_mirrored`).
pub const ACCEL_AXES: &str = "-x+y+z";
/// Magnetometer chip-to-body axis map (`AxisMap::parse`).
pub const MAG_AXES: &str = "+x-y-z";
