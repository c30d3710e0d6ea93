//! Test-side synthesis of sensor vectors from an attitude, written from the README's conventions
//! (C = Rγ·Rρ·Rψ, seed eq. 10-13) independently of the crate.
#![allow(dead_code)]

use nalgebra::{Matrix3, Vector3};

/// Rotation about x by roll (seed eq. 10), as a frame rotation.
pub fn r_roll(g: f64) -> Matrix3<f64> {
    let (s, c) = g.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, s, 0.0, -s, c)
}
/// Rotation about y by pitch (seed eq. 11).
pub fn r_pitch(p: f64) -> Matrix3<f64> {
    let (s, c) = p.sin_cos();
    Matrix3::new(c, 0.0, -s, 0.0, 1.0, 0.0, s, 0.0, c)
}
/// Rotation about z by heading (seed eq. 12).
pub fn r_heading(h: f64) -> Matrix3<f64> {
    let (s, c) = h.sin_cos();
    Matrix3::new(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0)
}
/// Earth (NED) to body.
pub fn c_matrix(roll: f64, pitch: f64, heading: f64) -> Matrix3<f64> {
    r_roll(roll) * r_pitch(pitch) * r_heading(heading)
}
/// Gravity-positive accelerometer reading (scaled by `g`) and magnetometer reading for an attitude,
/// a dip and a field strength.
pub fn synth(
    roll: f64,
    pitch: f64,
    heading: f64,
    dip: f64,
    field: f64,
    g: f64,
) -> (Vector3<f64>, Vector3<f64>) {
    let c = c_matrix(roll, pitch, heading);
    let a = c * Vector3::new(0.0, 0.0, g);
    let m = c * Vector3::new(dip.cos(), 0.0, dip.sin()) * field;
    (a, m)
}
/// Smallest signed difference of two angles, radians.
pub fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::TAU);
    if d > std::f64::consts::PI {
        d - std::f64::consts::TAU
    } else {
        d
    }
}
