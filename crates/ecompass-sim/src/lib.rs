//! Seeded physical simulator of a triaxial accelerometer and triaxial magnetometer, for testing
//! and benchmarking the ecompass calibration (Kuncar, Sysel, Urbanek 2016).
//!
//! Readings are generated from physical parameters per the seed's eq. 1 (accelerometer: scale,
//! cross-axis, misalignment, bias, noise) and eq. 7 (magnetometer: soft and hard iron, scale,
//! misalignment, noise), quantised and saturated like the chip, with optional outlier spikes and
//! magnet disturbances. Motions: the six positions of Table 1, a hand-held rotation dance with
//! linear accelerations and pauses (full or partial coverage), static test poses with their true
//! attitude, roll runs and level turns. Nothing here uses the calibration code's model.
//!
//! Conventions (the README's table): body x forward, y right, z down; roll right side down positive, pitch
//! nose up positive, heading clockwise from magnetic north in [0, 360); C = Rγ·Rρ·Rψ maps earth
//! (NED) vectors into the body frame. Samples are raw counts in body axes with the accelerometer
//! gravity-positive: a still device reads C·(0, 0, 1) g, with hand motion C·(g_down − a_lin).
//!
//! Scenario presets ([`Scenario`]), matching the project's accuracy targets (the README's accuracy table):
//!
//! | preset | device | six positions | dance | test poses |
//! |---|---|---|---|---|
//! | `clean` | [`SensorParams::lsm303agr_like`]: 2° mag-accel misalignment, 2.5 mg / 2.5 mG noise | exact, 100 samples each, 2 s transitions | 60 s, full coverage, 0.03 g hand motion, 25 % pauses | 36, \|roll\|, \|pitch\| ≤ 35°, 50 samples |
//! | `placement` | same device as `clean` | each placed 2.5° off | as `clean` | as `clean` |
//! | `harsh` | [`SensorParams::harsh`]: 20 % soft iron, 300-700 mG hard iron, 2 % spikes | exact | \|roll\|, \|pitch\| ≤ 60° | as `clean` |
//!
//! With the true calibration, the RMS error of the per-pose circular-mean heading over the test
//! poses is about 0.08-0.15° (clean, placement) and 0.65-0.9° (harsh, from the spikes).
//!
//! Everything is deterministic for a seed, on every platform (own xoshiro256** generator,
//! `libm` for transcendental functions).
//!
//! ```
//! use ecompass_sim::{Scenario, angle_diff_deg};
//! let data = Scenario::clean(1).generate();
//! let truth = &data.truth;
//! let s = &data.test_poses[0].samples[0];
//! let a = truth.accel(s.accel); // gravity-positive, g
//! let m = truth.mag(s.mag);     // mG
//! assert!(((a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt() - 1.0).abs() < 0.02);
//! assert!(((m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt() - 480.0).abs() < 20.0);
//! assert!(angle_diff_deg(359.0, 1.0) == -2.0);
//! ```
#![deny(missing_docs)]

mod chip;
mod math;
mod params;
mod rng;
mod scenario;
mod score;
mod sim;

pub use chip::{BodyToChip, ChipCounts, Mounting};
pub use math::dcm;
pub use params::{AccelParams, EarthField, MagParams, SensorParams, TrueCalibration};
pub use rng::{splitmix64, Rng};
pub use scenario::{Scenario, ScenarioData};
pub use score::{angle_diff_deg, circular_mean_deg, coverage_fraction, rms, sphere_cell};
pub use sim::{
    gravity_body, Coverage, DanceOptions, MagnetEvent, PositionOptions, Sample, ShotOptions,
    Simulator, TestPose, TestPoseOptions, Tremor, TruePose,
};
