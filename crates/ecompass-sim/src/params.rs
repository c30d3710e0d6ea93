//! Physical sensor parameters (seed eq. 1 and 7) and the exact calibration they imply.

use crate::math::{self, from_rows, to_rows, v3, DEG, M3, V3};
use crate::rng::Rng;

/// Accelerometer error model: the chip outputs, in g before quantisation,
/// `S · T · Ra · A_true + b + n` (seed eq. 1 with the vibro-pendulous term neglected, as the seed
/// does for MEMS), where `A_true` is the gravity-positive body-frame reading in g.
#[derive(Debug, Clone, PartialEq)]
pub struct AccelParams {
    /// Per-axis scale factors S (diagonal), e.g. 1 ± 3 %.
    pub scale: [f64; 3],
    /// Non-orthogonality / cross-axis matrix T (row-major, near identity, off-diagonals ~0.5-1 %).
    pub cross_axis: [[f64; 3]; 3],
    /// Misalignment Ra: rotation from body axes into the chip's (package's) axes, row-major.
    /// The magnetometer inherits it (see [`MagParams::misalignment`]).
    pub misalignment: [[f64; 3]; 3],
    /// Bias b in g (tens of mg).
    pub bias_g: [f64; 3],
    /// White-noise standard deviation per axis, g.
    pub noise_g: f64,
    /// Size of one count, g per LSB.
    pub lsb_g: f64,
    /// Full scale in g: counts saturate at ±round(full_scale_g / lsb_g) (and the i16 range).
    pub full_scale_g: f64,
}

/// Magnetometer error model (seed eq. 7): the chip outputs, in field units before quantisation,
/// `S · Mm · Ra · (SI · B_body + h) + n`, where `B_body` is the earth field in body axes, SI the
/// soft iron and h the hard iron of the device (both in body axes), Mm the rotation of the
/// magnetometer die relative to the accelerometer's axes and Ra the accelerometer misalignment
/// ([`AccelParams::misalignment`], the common package/board rotation).
#[derive(Debug, Clone, PartialEq)]
pub struct MagParams {
    /// Soft-iron matrix SI (row-major, near identity; symmetric in the presets).
    pub soft_iron: [[f64; 3]; 3],
    /// Hard-iron field h in body axes, field units (e.g. mG).
    pub hard_iron: [f64; 3],
    /// Per-axis scale factors S (diagonal).
    pub scale: [f64; 3],
    /// Rotation Mm of the magnetometer axes relative to the accelerometer axes, row-major.
    pub misalignment: [[f64; 3]; 3],
    /// White-noise standard deviation per axis, field units.
    pub noise: f64,
    /// Size of one count, field units per LSB (LSM303AGR: 1.5 mG).
    pub lsb: f64,
    /// Full scale, field units: counts saturate at ±round(full_scale / lsb) (and the i16 range).
    pub full_scale: f64,
}

/// The earth's magnetic field at the simulated site.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EarthField {
    /// Total intensity, in the magnetometer's field units (default 480 mG).
    pub strength: f64,
    /// Inclination (dip) in degrees, positive when the field points below the horizon (default 66°).
    pub dip_deg: f64,
}

impl EarthField {
    /// The field vector in earth (NED) axes: strength · (cos δ, 0, sin δ).
    pub fn ned(&self) -> [f64; 3] {
        let d = self.dip_deg * DEG;
        [
            self.strength * libm::cos(d),
            0.0,
            self.strength * libm::sin(d),
        ]
    }
}

impl Default for EarthField {
    fn default() -> Self {
        EarthField {
            strength: 480.0,
            dip_deg: 66.0,
        }
    }
}

/// All physical parameters of the simulated device.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorParams {
    /// Accelerometer error model.
    pub accel: AccelParams,
    /// Magnetometer error model.
    pub mag: MagParams,
    /// Earth field at the site.
    pub field: EarthField,
    /// Fraction of magnetometer samples hit by an outlier spike (glitch, passing steel), 0..1.
    pub spike_fraction: f64,
    /// Spike magnitude range as fractions of the field strength, [min, max] (default [0.2, 1.0]);
    /// each spike is an extra field at the sensor (body axes, before soft and hard iron) with a
    /// uniformly random direction and a magnitude uniform in this range.
    pub spike_range: [f64; 2],
}

const I3: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// Symmetric matrix Q·diag(1 + e)·Qᵀ with a random rotation Q, max |eᵢ| = `distortion`.
fn random_soft_iron(rng: &mut Rng, distortion: f64) -> [[f64; 3]; 3] {
    let q = math::random_rotation(rng);
    let mut e = [
        rng.uniform_range(-1.0, 1.0),
        rng.uniform_range(-1.0, 1.0),
        rng.uniform_range(-1.0, 1.0),
    ];
    let m = e.iter().fold(0.0f64, |a, &x| a.max(x.abs())).max(1e-12);
    for x in &mut e {
        *x *= distortion / m;
    }
    let d = M3::from_diagonal(&V3::new(1.0 + e[0], 1.0 + e[1], 1.0 + e[2]));
    let si = q * d * q.transpose();
    // Exactly symmetric.
    to_rows(&((si + si.transpose()) / 2.0))
}

fn random_vec(rng: &mut Rng, half_width: f64) -> [f64; 3] {
    [
        rng.uniform_range(-half_width, half_width),
        rng.uniform_range(-half_width, half_width),
        rng.uniform_range(-half_width, half_width),
    ]
}

fn random_scale(rng: &mut Rng, tol: f64) -> [f64; 3] {
    let v = random_vec(rng, tol);
    [1.0 + v[0], 1.0 + v[1], 1.0 + v[2]]
}

fn random_cross_axis(rng: &mut Rng, tol: f64) -> [[f64; 3]; 3] {
    let mut t = I3;
    for (i, row) in t.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            if i != j {
                *x = rng.uniform_range(-tol, tol);
            }
        }
    }
    t
}

impl SensorParams {
    /// A perfect device: unit scales, no cross-axis, misalignment, bias, iron or noise; only the
    /// LSM303AGR quantisation (1 mg, 1.5 mG per LSB) and saturation remain. Default earth field.
    pub fn ideal() -> Self {
        SensorParams {
            accel: AccelParams {
                scale: [1.0; 3],
                cross_axis: I3,
                misalignment: I3,
                bias_g: [0.0; 3],
                noise_g: 0.0,
                lsb_g: 0.001,
                full_scale_g: 2.048,
            },
            mag: MagParams {
                soft_iron: I3,
                hard_iron: [0.0; 3],
                scale: [1.0; 3],
                misalignment: I3,
                noise: 0.0,
                lsb: 1.5,
                full_scale: 49_150.0,
            },
            field: EarthField::default(),
            spike_fraction: 0.0,
            spike_range: [0.2, 1.0],
        }
    }

    /// A random LSM303AGR-like device (values drawn from `rng`):
    /// - accelerometer: scale 1 ± 3 %, cross-axis off-diagonals ±0.8 %, misalignment 0-1° about a
    ///   random axis, bias ±40 mg per axis, noise 2.5 mg, 1 mg/LSB, ±2.048 g (12-bit);
    /// - magnetometer: soft iron symmetric with up to 3 % distortion, hard iron 100-300 mG in a
    ///   random direction, scale 1 ± 4 %, exactly 2° misalignment to the accelerometer about a
    ///   random axis, noise 2.5 mG, 1.5 mG/LSB, ±49.15 G (the i16 range);
    /// - field 480 mG, dip 66°; no spikes.
    pub fn lsm303agr_like(rng: &mut Rng) -> Self {
        let accel = AccelParams {
            scale: random_scale(rng, 0.03),
            cross_axis: random_cross_axis(rng, 0.008),
            misalignment: {
                let a = rng.uniform_range(0.0, 1.0) * DEG;
                to_rows(&math::random_rotation_by(rng, a))
            },
            bias_g: random_vec(rng, 0.040),
            noise_g: 0.0025,
            lsb_g: 0.001,
            full_scale_g: 2.048,
        };
        let soft_iron = random_soft_iron(rng, 0.03);
        let hard_iron = {
            let u = rng.unit_vector();
            let m = rng.uniform_range(100.0, 300.0);
            [u[0] * m, u[1] * m, u[2] * m]
        };
        let mag = MagParams {
            soft_iron,
            hard_iron,
            scale: random_scale(rng, 0.04),
            misalignment: to_rows(&math::random_rotation_by(rng, 2.0 * DEG)),
            noise: 2.5,
            lsb: 1.5,
            full_scale: 49_150.0,
        };
        SensorParams {
            accel,
            mag,
            field: EarthField::default(),
            spike_fraction: 0.0,
            spike_range: [0.2, 1.0],
        }
    }

    /// A harsh device (values drawn from `rng`): an [`lsm303agr_like`](Self::lsm303agr_like) device
    /// (same draws first), then accelerometer bias ±80 mg, soft iron with 20 % distortion (largest
    /// eigenvalue deviation exactly 20 %), hard iron 300-700 mG (up to more than the 480 mG field),
    /// magnetometer noise 3 mG, and 2 % outlier spikes of 20-100 % of the field.
    pub fn harsh(rng: &mut Rng) -> Self {
        let mut p = Self::lsm303agr_like(rng);
        p.accel.bias_g = random_vec(rng, 0.080);
        p.mag.soft_iron = random_soft_iron(rng, 0.20);
        let u = rng.unit_vector();
        let m = rng.uniform_range(300.0, 700.0);
        p.mag.hard_iron = [u[0] * m, u[1] * m, u[2] * m];
        p.mag.noise = 3.0;
        p.spike_fraction = 0.02;
        p
    }

    /// Ka = S·T·Ra: true gravity-positive body acceleration (g) → chip output before bias (g).
    pub(crate) fn accel_gain(&self) -> M3 {
        let a = &self.accel;
        M3::from_diagonal(&v3(a.scale)) * from_rows(&a.cross_axis) * from_rows(&a.misalignment)
    }

    /// Km = S·Mm·Ra: body field (after soft/hard iron) → chip output (field units).
    pub(crate) fn mag_gain(&self) -> M3 {
        let m = &self.mag;
        M3::from_diagonal(&v3(m.scale))
            * from_rows(&m.misalignment)
            * from_rows(&self.accel.misalignment)
    }

    /// The exact calibration of this device in the project's 12-parameter form (in counts).
    ///
    /// # Panics
    /// If a gain or soft-iron matrix is singular.
    pub fn true_calibration(&self) -> TrueCalibration {
        let ka = self.accel_gain();
        let ka_inv = ka.try_inverse().expect("singular accelerometer gain");
        let accel_matrix = ka_inv * self.accel.lsb_g;
        let accel_offset = -(ka_inv * v3(self.accel.bias_g));
        let km = self.mag_gain();
        let km_inv = km.try_inverse().expect("singular magnetometer gain");
        let si_inv = from_rows(&self.mag.soft_iron)
            .try_inverse()
            .expect("singular soft-iron matrix");
        let mag_matrix = si_inv * km_inv * self.mag.lsb;
        let mag_offset = km * v3(self.mag.hard_iron) / self.mag.lsb;
        TrueCalibration {
            accel_matrix: to_rows(&accel_matrix),
            accel_offset: math::arr(&accel_offset),
            mag_matrix: to_rows(&mag_matrix),
            mag_offset: math::arr(&mag_offset),
            field: self.field.strength,
            dip_deg: self.field.dip_deg,
        }
    }
}

/// The exact inverse of the physical model, in the project's calibration form (README, conventions):
/// `A_body = accel_matrix · R + accel_offset` (g, gravity-positive) and
/// `M_body = mag_matrix · (R − mag_offset)` (field units, e.g. mG), with R the raw body-axis
/// counts of a [`Sample`](crate::Sample). Matrices row-major. Exact up to noise, quantisation,
/// spikes and hand motion.
#[derive(Debug, Clone, PartialEq)]
pub struct TrueCalibration {
    /// Accelerometer matrix P (g per count).
    pub accel_matrix: [[f64; 3]; 3],
    /// Accelerometer offset P0 (g).
    pub accel_offset: [f64; 3],
    /// Magnetometer matrix P (field units per count).
    pub mag_matrix: [[f64; 3]; 3],
    /// Magnetometer hard-iron offset P0 (counts).
    pub mag_offset: [f64; 3],
    /// Earth field strength (field units).
    pub field: f64,
    /// Dip (inclination), degrees.
    pub dip_deg: f64,
}

impl TrueCalibration {
    /// Calibrated gravity-positive acceleration (g) in body axes from raw body-axis counts.
    pub fn accel(&self, raw: [i16; 3]) -> [f64; 3] {
        let r = V3::new(raw[0] as f64, raw[1] as f64, raw[2] as f64);
        math::arr(&(from_rows(&self.accel_matrix) * r + v3(self.accel_offset)))
    }

    /// Calibrated magnetic field (field units) in body axes from raw body-axis counts.
    pub fn mag(&self, raw: [i16; 3]) -> [f64; 3] {
        let r = V3::new(raw[0] as f64, raw[1] as f64, raw[2] as f64);
        math::arr(&(from_rows(&self.mag_matrix) * (r - v3(self.mag_offset))))
    }
}
