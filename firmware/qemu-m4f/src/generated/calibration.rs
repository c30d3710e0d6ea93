// Calibration exported by ecompass-cli.
// Raw readings must be mapped to body axes first: accelerometer -x+y+z, magnetometer +x-y-z.
use ecompass_core::{AccelCalibration, Calibration, MagCalibration};

/// The accelerometer and magnetometer calibration, with the reference field and dip.
pub const CALIBRATION: Calibration<f32> = Calibration::new(
    AccelCalibration::new(
        [
            [0.0009841764, 1.47499495e-5, 1.4436548e-5],
            [-2.1074302e-6, 0.00097420503, -2.0182624e-6],
            [-1.4478749e-5, 1.7240392e-6, 0.0009776283],
        ],
        [-0.038186852, 0.025047109, -0.03610069],
    ),
    MagCalibration::new(
        [
            [1.5081124, 0.016902586, -0.019024648],
            [-0.008718135, 1.4706038, -0.05356267],
            [0.0015316138, 0.06834175, 1.5719236],
        ],
        [73.756966, -106.699974, -43.764748],
    ),
)
.with_reference(480.0, 1.1519173);

/// Accelerometer chip-to-body axis map (`AxisMap::parse_mirrored`).
pub const ACCEL_AXES: &str = "-x+y+z";
/// Magnetometer chip-to-body axis map (`AxisMap::parse`).
pub const MAG_AXES: &str = "+x-y-z";
