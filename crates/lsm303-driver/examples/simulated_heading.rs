//! The driver against the register model: detect, configure, read raw and scaled, then
//! calibrate and compute a heading with `ecompass-core`.
//!
//! `cargo run -p lsm303-driver --example simulated_heading --features sim`

use ecompass_core::{AccelCalibration, AxisMap, Calibration, Compass, MagCalibration};
use lsm303_driver::sim::{Constant, NoDelay, SimulatedLsm303};
use lsm303_driver::{AccelMode, AccelOdr, Chip, Lsm303, MagOdr};

fn main() {
    // A chip lying face up, X pointing to magnetic north-east, 50 µT field dipping 60°.
    // Chip axes: X forward, Y left, Z up; the field's horizontal part points north.
    let (h, v) = (
        50_000.0 * 60f32.to_radians().cos(),
        50_000.0 * 60f32.to_radians().sin(),
    );
    let (s, c) = 45f32.to_radians().sin_cos();
    let source = Constant {
        accel_mg: [0.0, 0.0, 1000.0],
        mag_nt: [h * c, h * s, -v], // north is 45° to the left of X, i.e. towards +Y
        temperature_c: 24.0,
    };

    for chip in [Chip::Agr, Chip::Dlhc] {
        let mut sensor = Lsm303::detect(SimulatedLsm303::new(chip, source)).expect("detect");
        sensor.init(&mut NoDelay).expect("init");
        sensor
            .set_accel_mode_and_odr(&mut NoDelay, AccelMode::HighResolution, AccelOdr::Hz50)
            .expect("accel");
        let odr = if chip == Chip::Agr {
            MagOdr::Hz50
        } else {
            MagOdr::Hz75
        };
        sensor.set_mag_odr(&mut NoDelay, odr).expect("mag");
        if chip == Chip::Dlhc {
            sensor
                .set_mag_gain(lsm303_driver::MagGain::Gauss1_3)
                .expect("gain");
        }

        let sample = sensor.read_sample().expect("sample");
        let accel_mg = sensor.accel_sensitivity().to_mg(sample.accel);
        let mag_nt = sensor.mag_sensitivity().to_nt(sample.mag);

        // Calibration from counts: accelerometer to g, magnetometer to nT (equal-gain axes
        // through the per-axis sensitivity).
        let g_per_lsb = sensor.accel_sensitivity().mg_per_lsb() / 1000.0;
        let nt = sensor.mag_sensitivity().nt_per_lsb();
        let cal = Calibration::new(
            AccelCalibration::new(
                [
                    [g_per_lsb, 0.0, 0.0],
                    [0.0, g_per_lsb, 0.0],
                    [0.0, 0.0, g_per_lsb],
                ],
                [0.0; 3],
            ),
            // The axis map has moved chip axes into body axes before the matrix applies; for
            // this mounting body x = chip X, y = −chip Y, z = −chip Z, so per-axis scales keep
            // their places.
            MagCalibration::new(
                [[nt[0], 0.0, 0.0], [0.0, nt[1], 0.0], [0.0, 0.0, nt[2]]],
                [0.0; 3],
            ),
        );
        let mag_axes: AxisMap = "+x-y-z".parse().expect("a rotation");
        let compass = Compass::new(cal).with_axes(mag_axes.gravity_positive(), mag_axes);
        let attitude = compass
            .attitude_from_counts(sample.accel, sample.mag)
            .expect("valid attitude");

        println!(
            "{chip}: raw accel {:?} mag {:?} | {:.0?} mg, {:.0?} nT, {:?} °C | heading {:.1}°, roll {:.1}°, pitch {:.1}°",
            sample.accel,
            sample.mag,
            accel_mg,
            mag_nt,
            sample.temperature.and_then(|t| t.degrees_celsius()),
            attitude.heading_deg(),
            attitude.roll_deg(),
            attitude.pitch_deg(),
        );
        assert!((attitude.heading_deg() - 45.0).abs() < 1.0);
    }
}
