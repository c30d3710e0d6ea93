//! The compass: raw readings in, attitude or a typed reason out.

use crate::attitude::{attitude_vector, pitch_beyond, wrap_two_pi, Attitude};
use crate::{c, AxisMap, Calibration, Real};
use core::fmt;
use nalgebra::Vector3;

/// When a reading is trusted. Angles in radians, accelerations in g.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits<T> {
    /// Smallest accepted |A| (below: free fall or low g, seed §4). Default 0.85 g.
    pub accel_min: T,
    /// Largest accepted |A| (above: high g). Default 1.15 g.
    pub accel_max: T,
    /// Largest accepted |pitch|; near ±90° roll and heading are undefined. Default 85°.
    pub max_pitch: T,
    /// Largest accepted relative deviation of |M| from the calibration's reference field.
    /// Default 0.15 (15 %). Used only when the calibration has a [`Reference`](crate::Reference).
    pub field_tolerance: T,
    /// Largest accepted deviation of the dip angle from the reference dip. Default 6°. Used only
    /// when the calibration has a reference.
    pub dip_tolerance: T,
}

impl<T: Real> Default for Limits<T> {
    fn default() -> Self {
        Limits {
            accel_min: c(0.85),
            accel_max: c(1.15),
            max_pitch: crate::radians(c::<T>(85.0)),
            field_tolerance: c(0.15),
            dip_tolerance: crate::radians(c::<T>(6.0)),
        }
    }
}

/// Why a reading gives no trustworthy heading. Angles in radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Invalid<T> {
    /// A reading, the calibration output or the declination is NaN or infinite.
    NonFinite,
    /// |A| is outside the accepted window (free fall, low g or high g).
    Acceleration {
        /// The measured |A| in g.
        magnitude: T,
    },
    /// |pitch| is too close to 90°: roll and heading are undefined.
    NearVertical {
        /// The measured pitch.
        pitch: T,
    },
    /// The magnetic field has no horizontal component (|M| is zero or M is parallel to A).
    NoHorizontalField {
        /// Roll, still valid.
        roll: T,
        /// Pitch, still valid.
        pitch: T,
    },
    /// |M| differs from the calibration's reference field: a magnetic disturbance.
    FieldStrength {
        /// |M| divided by the reference field.
        ratio: T,
        /// Roll, still valid.
        roll: T,
        /// Pitch, still valid.
        pitch: T,
    },
    /// The dip angle differs from the calibration's reference dip: a magnetic disturbance.
    Dip {
        /// The measured dip.
        dip: T,
        /// Roll, still valid.
        roll: T,
        /// Pitch, still valid.
        pitch: T,
    },
}

impl<T: Real> Invalid<T> {
    /// A short machine-readable name (`non_finite`, `acceleration`, `near_vertical`,
    /// `no_horizontal_field`, `field_strength`, `dip`), as used in the CLI's `status` column.
    pub fn code(&self) -> &'static str {
        match self {
            Invalid::NonFinite => "non_finite",
            Invalid::Acceleration { .. } => "acceleration",
            Invalid::NearVertical { .. } => "near_vertical",
            Invalid::NoHorizontalField { .. } => "no_horizontal_field",
            Invalid::FieldStrength { .. } => "field_strength",
            Invalid::Dip { .. } => "dip",
        }
    }

    /// Roll and pitch when they are still valid (magnetic reasons only).
    pub fn tilt(&self) -> Option<(T, T)> {
        match *self {
            Invalid::NoHorizontalField { roll, pitch }
            | Invalid::FieldStrength { roll, pitch, .. }
            | Invalid::Dip { roll, pitch, .. } => Some((roll, pitch)),
            _ => None,
        }
    }
}

impl<T: Real + fmt::Display> fmt::Display for Invalid<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Invalid::NonFinite => f.write_str("reading is not finite (NaN or infinity)"),
            Invalid::Acceleration { magnitude } => write!(
                f,
                "|A| = {:.3} g is outside the accepted window (free fall, low g or high g)",
                magnitude
            ),
            Invalid::NearVertical { pitch } => write!(
                f,
                "pitch {:.1}° is too close to ±90°: roll and heading are undefined",
                crate::degrees(pitch)
            ),
            Invalid::NoHorizontalField { .. } => {
                f.write_str("the magnetic field has no horizontal component")
            }
            Invalid::FieldStrength { ratio, .. } => write!(
                f,
                "|M| is {:.1} % of the calibrated field: magnetic disturbance",
                ratio * c(100.0)
            ),
            Invalid::Dip { dip, .. } => write!(
                f,
                "dip {:.1}° differs from the calibrated dip: magnetic disturbance",
                crate::degrees(dip)
            ),
        }
    }
}

/// Thresholds derived once from [`Limits`] and the reference, so that a reading is checked
/// with squares and products only.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Thresholds<T> {
    accel_min2: T,
    accel_max2: T,
    sin2_max_pitch: T,
    cos2_max_pitch: T,
    /// (|M|² low, |M|² high, sin dip low, sin dip high) when a reference exists.
    magnetic: Option<(T, T, T, T)>,
}

/// The calibration with the axis maps folded in, for raw counts in chip axes.
///
/// With `S` the signed permutation of an axis map (body = `S`·chip), `P·(S·R) + P0` is
/// `(P·S)·R + P0` and `P·(S·R − P0)` is `(P·S)·(R − S⁻¹·P0)`. `P·S` only moves and negates
/// entries of `P`, so it is exact; the matrix–vector product then sums over chip axes instead of
/// body axes, which can change the last bit of a component (nothing else), and needs no branch
/// per axis. Negation happens in floating point, so a `−32768` count on a negated axis maps to
/// `+32768` (negating the `i16` would overflow).
#[derive(Debug, Clone, Copy, PartialEq)]
struct RawModel<T> {
    accel_matrix: [[T; 3]; 3],
    accel_offset: [T; 3],
    mag_matrix: [[T; 3]; 3],
    mag_offset: [T; 3],
}

/// `P·S` and `S⁻¹·v` for the signed permutation `S` of `map`, found by mapping the probe
/// `(1, 2, 3)`: body axis `j` is `sign_j · chip[k_j]` with `probe_j = sign_j·(k_j + 1)`.
#[inline]
fn fold<T: Real>(map: &AxisMap, matrix: &[[T; 3]; 3], v: &[T; 3]) -> ([[T; 3]; 3], [T; 3]) {
    let probe = map.apply_array(&[1i8, 2, 3]);
    let mut folded = [[T::zero(); 3]; 3];
    let mut moved = [T::zero(); 3];
    for (j, p) in probe.iter().enumerate() {
        let k = usize::from(p.unsigned_abs() - 1);
        let signed = |x: T| if *p < 0 { -x } else { x };
        for (row_out, row_in) in folded.iter_mut().zip(matrix) {
            if let (Some(out), Some(x)) = (row_out.get_mut(k), row_in.get(j)) {
                *out = signed(*x);
            }
        }
        if let (Some(out), Some(x)) = (moved.get_mut(k), v.get(j)) {
            *out = signed(*x);
        }
    }
    (folded, moved)
}

impl<T: Real> RawModel<T> {
    #[inline]
    fn new(calibration: &Calibration<T>, accel_axes: &AxisMap, mag_axes: &AxisMap) -> Self {
        let (accel_matrix, _) = fold(accel_axes, &calibration.accel.matrix, &[T::zero(); 3]);
        let (mag_matrix, mag_offset) =
            fold(mag_axes, &calibration.mag.matrix, &calibration.mag.offset);
        RawModel {
            accel_matrix,
            accel_offset: calibration.accel.offset,
            mag_matrix,
            mag_offset,
        }
    }

    /// Calibrated A and M (body axes) from raw chip counts.
    #[inline(always)]
    fn apply(&self, accel: &[i16; 3], mag: &[i16; 3]) -> (Vector3<T>, Vector3<T>) {
        let [x, y, z] = accel.map(T::from);
        let [[a, b, c], [d, e, f], [g, h, i]] = self.accel_matrix;
        let [o0, o1, o2] = self.accel_offset;
        let acc = Vector3::new(
            (a * x + b * y + c * z) + o0,
            (d * x + e * y + f * z) + o1,
            (g * x + h * y + i * z) + o2,
        );
        let [o0, o1, o2] = self.mag_offset;
        let [x, y, z] = mag.map(T::from);
        let (x, y, z) = (x - o0, y - o1, z - o2);
        let [[a, b, c], [d, e, f], [g, h, i]] = self.mag_matrix;
        let m = Vector3::new(
            a * x + b * y + c * z,
            d * x + e * y + f * z,
            g * x + h * y + i * z,
        );
        (acc, m)
    }
}

/// A calibrated compass: applies the axis maps and the calibration to raw readings and returns
/// roll, pitch and heading, or the reason they cannot be trusted.
///
/// Three entry points, by what the readings are: raw chip counts
/// ([`Compass::attitude_from_counts`], through the axis maps), raw readings in body axes
/// ([`Compass::attitude`]) and calibrated vectors ([`Compass::attitude_from_calibrated`]). Each is
/// a pure function of one reading (`&self`): the compass keeps no state between readings, and
/// filters nothing.
///
/// The heading is magnetic unless a declination was set with [`Compass::with_declination`].
///
/// In `f32` the angles come from a polynomial `atan2` (largest error 2.0·10⁻⁷ rad against
/// libm's 2.5·10⁻⁷) and square roots from the FPU on hard-float ARM: on a Cortex-M4F a raw
/// reading costs under 400 instructions. `f64` uses libm throughout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Compass<T> {
    calibration: Calibration<T>,
    accel_axes: AxisMap,
    mag_axes: AxisMap,
    raw: RawModel<T>,
    limits: Limits<T>,
    declination: T,
    thresholds: Thresholds<T>,
}

impl<T: Real> Compass<T> {
    /// A compass with identity axis maps, default [`Limits`] and no declination.
    #[inline]
    pub fn new(calibration: Calibration<T>) -> Self {
        let limits = Limits::default();
        Compass {
            calibration,
            accel_axes: AxisMap::IDENTITY,
            mag_axes: AxisMap::IDENTITY,
            raw: RawModel::new(&calibration, &AxisMap::IDENTITY, &AxisMap::IDENTITY),
            limits,
            declination: T::zero(),
            thresholds: Self::thresholds(&calibration, &limits),
        }
    }

    /// The same compass with chip-to-body axis maps for the raw readings of
    /// [`Compass::attitude_from_counts`] (see [`AxisMap`] for the accelerometer's sign).
    #[inline]
    pub fn with_axes(mut self, accel: AxisMap, mag: AxisMap) -> Self {
        self.accel_axes = accel;
        self.mag_axes = mag;
        self.raw = RawModel::new(&self.calibration, &accel, &mag);
        self
    }

    /// The same compass with other limits.
    pub fn with_limits(mut self, limits: Limits<T>) -> Self {
        self.limits = limits;
        self.thresholds = Self::thresholds(&self.calibration, &limits);
        self
    }

    /// The same compass reporting true heading: magnetic + `declination` (radians, east positive).
    pub fn with_declination(mut self, declination: T) -> Self {
        self.declination = declination;
        self
    }

    /// The calibration in use.
    pub fn calibration(&self) -> &Calibration<T> {
        &self.calibration
    }

    /// The limits in use.
    pub fn limits(&self) -> &Limits<T> {
        &self.limits
    }

    fn thresholds(calibration: &Calibration<T>, limits: &Limits<T>) -> Thresholds<T> {
        let (sin_p, cos_p) = limits.max_pitch.fast_sin_cos();
        let magnetic = calibration.reference.map(|r| {
            let lo = r.field * (T::one() - limits.field_tolerance);
            let hi = r.field * (T::one() + limits.field_tolerance);
            let clamp = |x: T| x.max(-T::frac_pi_2()).min(T::frac_pi_2());
            (
                lo * lo,
                hi * hi,
                clamp(r.dip - limits.dip_tolerance).fast_sin_cos().0,
                clamp(r.dip + limits.dip_tolerance).fast_sin_cos().0,
            )
        });
        Thresholds {
            accel_min2: limits.accel_min * limits.accel_min,
            accel_max2: limits.accel_max * limits.accel_max,
            sin2_max_pitch: sin_p * sin_p,
            cos2_max_pitch: cos_p * cos_p,
            magnetic,
        }
    }

    /// The attitude from raw chip counts: maps the axes, applies the calibration and checks every
    /// validity condition ([`Compass::attitude_from_calibrated`]). The firmware's call.
    #[inline]
    pub fn attitude_from_counts(
        &self,
        accel: [i16; 3],
        mag: [i16; 3],
    ) -> Result<Attitude<T>, Invalid<T>> {
        let (a, m) = self.raw.apply(&accel, &mag);
        self.checked_attitude(&a, &m)
    }

    /// The attitude from raw readings already in body axes (any unit the calibration expects):
    /// applies the calibration and checks every validity condition
    /// ([`Compass::attitude_from_calibrated`]). The axis maps of [`Compass::with_axes`] are not
    /// used.
    #[inline]
    pub fn attitude(
        &self,
        accel: &Vector3<T>,
        mag: &Vector3<T>,
    ) -> Result<Attitude<T>, Invalid<T>> {
        let a = self.calibration.accel.apply(accel);
        let m = self.calibration.mag.apply(mag);
        self.attitude_from_calibrated(&a, &m)
    }

    /// The attitude from calibrated vectors (A in g, gravity-positive; M in the calibrated unit):
    /// checks every validity condition and computes roll, pitch and heading.
    pub fn attitude_from_calibrated(
        &self,
        a: &Vector3<T>,
        m: &Vector3<T>,
    ) -> Result<Attitude<T>, Invalid<T>> {
        self.checked_attitude(a, m)
    }

    /// [`Compass::attitude_from_calibrated`], inlined into [`Compass::attitude_from_counts`].
    #[inline(always)]
    fn checked_attitude(&self, a: &Vector3<T>, m: &Vector3<T>) -> Result<Attitude<T>, Invalid<T>> {
        let all_finite = || a.iter().chain(m.iter()).all(|x| x.is_finite());
        let th = &self.thresholds;
        let a2 = a.norm_squared();
        // Written so that NaN (from an overflowing square) also fails. A non-finite A always
        // fails here, so the finiteness of every component is only examined on this branch
        // (and below, when |M|² is not finite): the reasons are those of checking it first.
        if !(a2 >= th.accel_min2 && a2 <= th.accel_max2) {
            if !all_finite() {
                return Err(Invalid::NonFinite);
            }
            return Err(Invalid::Acceleration {
                magnitude: a2.fast_sqrt(),
            });
        }
        let m2 = m.norm_squared();
        if !m2.is_finite() && !all_finite() {
            return Err(Invalid::NonFinite);
        }
        if pitch_beyond(a, th.sin2_max_pitch, th.cos2_max_pitch) {
            return Err(Invalid::NearVertical {
                pitch: (-a.x).fast_atan2((a.y * a.y + a.z * a.z).fast_sqrt()),
            });
        }
        let norm_a = a2.fast_sqrt();
        let mut attitude = attitude_vector(a, m, norm_a);
        let (roll, pitch) = (attitude.roll, attitude.pitch);
        let east2 = a.cross(m).norm_squared();
        // |A × M|² = |A|²|M|² sin²(angle): no horizontal field when the angle is within ~0.06°.
        if !(east2 > a2 * m2 * c(1e-6)) {
            return Err(Invalid::NoHorizontalField { roll, pitch });
        }
        if let (Some((f_lo2, f_hi2, sin_lo, sin_hi)), Some(reference)) =
            (th.magnetic, self.calibration.reference)
        {
            if !(m2 >= f_lo2 && m2 <= f_hi2) {
                return Err(Invalid::FieldStrength {
                    ratio: m2.fast_sqrt() / reference.field,
                    roll,
                    pitch,
                });
            }
            let sin_dip = a.dot(m) / (norm_a * m2.fast_sqrt());
            if !(sin_dip >= sin_lo && sin_dip <= sin_hi) {
                return Err(Invalid::Dip {
                    // asin by atan2 (no libm asin in firmware): clamped, so 1 − s² ≥ 0.
                    dip: {
                        let s = sin_dip.max(-T::one()).min(T::one());
                        s.fast_atan2(((T::one() - s) * (T::one() + s)).fast_sqrt())
                    },
                    roll,
                    pitch,
                });
            }
        }
        if self.declination != T::zero() {
            attitude.heading = wrap_two_pi(attitude.heading + self.declination);
            // A NaN or infinite declination must not pass as a heading.
            if !attitude.heading.is_finite() {
                return Err(Invalid::NonFinite);
            }
        }
        Ok(attitude)
    }
}
