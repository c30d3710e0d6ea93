// Calibration exported by ecompass-cli (made 2026-12-17).
// Raw readings must be mapped to body axes first: accelerometer -x+y+z, magnetometer +x-y-z.
use ecompass_core::{AccelCalibration, Calibration, MagCalibration};

/// The accelerometer and magnetometer calibration, with the reference field and dip.
pub const CALIBRATION: Calibration<f32> = Calibration::new(
    AccelCalibration::new(
        [
            [0.00096818485, 5.390787e-6, -6.054233e-6],
            [1.9906086e-6, 0.0009790768, 1.4606702e-5],
            [4.7185167e-6, -1.3847775e-5, 0.0009753729],
        ],
        [0.032975532, 0.0013487787, 0.036298648],
    ),
    MagCalibration::new(
        [
            [0.14528747, 0.0021121004, 0.0036713828],
            [-0.002041206, 0.15925215, -0.00095014443],
            [-0.0034284745, 0.0022275453, 0.14574143],
        ],
        [156.893, -16.973412, 70.45411],
    ),
)
.with_reference(47.552643, 1.1518875);

/// Accelerometer chip-to-body axis map (`AxisMap::parse_mirrored`).
pub const ACCEL_AXES: &str = "-x+y+z";
/// Magnetometer chip-to-body axis map (`AxisMap::parse`).
pub const MAG_AXES: &str = "+x-y-z";
