//! Mapping a chip's axes to the body axes.
//!
//! A sensor chip is soldered in some orientation on the board; its x, y, z need not be the
//! device's forward, right and down. An [`AxisMap`] is the signed permutation that turns a
//! chip reading into body axes: `"+y+x-z"` means body x = +chip y, body y = +chip x,
//! body z = −chip z. Accelerometer and magnetometer get one each (on some chips their axes
//! differ).
//!
//! ## The accelerometer sign
//! The project's accelerometer convention is *gravity-positive*: a level, still device reads
//! `A = (0, 0, +1)` g with z pointing down. A physical accelerometer measures specific force,
//! so the axis of the chip that points **up** reads +1 g. Therefore, if the chip's axes relate
//! to the body by the rotation `+x-y-z` (chip z up, y left), the magnetometer map is `+x-y-z`
//! but the accelerometer map is its negation, `-x+y+z`: a *mirrored* (determinant −1) map.
//! [`AxisMap::gravity_positive`] does that negation; [`AxisMap::parse`] refuses a mirrored
//! string unless asked with [`AxisMap::parse_mirrored`], so a sign typo cannot pass silently.

use crate::Real;
use core::fmt;
use core::str::FromStr;
use nalgebra::Vector3;

/// A signed permutation from chip axes to body axes.
///
/// ```
/// use ecompass_core::{AxisMap, Vector3};
/// let map: AxisMap = "+y+x-z".parse().unwrap();
/// assert_eq!(map.apply(&Vector3::new(1.0, 2.0, 3.0)), Vector3::new(2.0, 1.0, -3.0));
/// assert!(map.is_right_handed());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct AxisMap {
    /// For each body axis: the chip axis (0 = x, 1 = y, 2 = z) it takes.
    source: [u8; 3],
    /// For each body axis: `true` when the chip axis is negated.
    negate: [bool; 3],
}

/// Why a string or a table is not a valid [`AxisMap`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AxisError {
    /// The text is not three signed axes such as `+x-y-z`; the byte offset of the problem.
    Syntax {
        /// Byte offset of the first unexpected character (or the length, when text is missing).
        at: usize,
    },
    /// A chip axis appears twice (the named axis).
    Repeated(char),
    /// The map is a reflection (determinant −1) and was not explicitly allowed.
    Mirrored,
}

impl fmt::Display for AxisError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AxisError::Syntax { at } => write!(
                f,
                "axis map must be three signed axes such as \"+x-y-z\" (problem at character {})",
                at + 1
            ),
            AxisError::Repeated(axis) => {
                write!(
                    f,
                    "axis map uses chip axis {axis} twice; each axis must appear once"
                )
            }
            AxisError::Mirrored => f.write_str(
                "axis map is mirrored (left-handed); a magnetometer map must be a rotation, \
                 and an accelerometer map is mirrored only through the gravity-positive sign \
                 (see AxisMap::gravity_positive)",
            ),
        }
    }
}

/// The name of chip axis `index` (0 = x, 1 = y, 2 = z).
const fn axis_name(index: u8) -> char {
    match index {
        0 => 'x',
        1 => 'y',
        _ => 'z',
    }
}

impl AxisMap {
    /// The identity: body axes are the chip axes.
    pub const IDENTITY: AxisMap = AxisMap {
        source: [0, 1, 2],
        negate: [false; 3],
    };

    /// A map from, per body axis, the chip axis index (0..3) and whether it is negated.
    /// Any signed permutation is accepted, mirrored or not.
    pub const fn new(entries: [(u8, bool); 3]) -> Result<Self, AxisError> {
        let [(a, na), (b, nb), (c, nc)] = entries;
        if a > 2 || b > 2 || c > 2 {
            return Err(AxisError::Syntax { at: 0 });
        }
        if a == b || a == c {
            return Err(AxisError::Repeated(axis_name(a)));
        }
        if b == c {
            return Err(AxisError::Repeated(axis_name(b)));
        }
        Ok(AxisMap {
            source: [a, b, c],
            negate: [na, nb, nc],
        })
    }

    /// Parses `"+y+x-z"`-style text (signs required, case-insensitive); refuses mirrored maps.
    pub fn parse(text: &str) -> Result<Self, AxisError> {
        let map = Self::parse_mirrored(text)?;
        if map.is_right_handed() {
            Ok(map)
        } else {
            Err(AxisError::Mirrored)
        }
    }

    /// Parses like [`AxisMap::parse`] but also accepts mirrored (determinant −1) maps.
    pub fn parse_mirrored(text: &str) -> Result<Self, AxisError> {
        let bytes = text.trim().as_bytes();
        let offset = text.len() - text.trim_start().len();
        let mut entries = [(0u8, false); 3];
        let mut pos = 0;
        for entry in entries.iter_mut() {
            let negate = match bytes.get(pos) {
                Some(b'+') => false,
                Some(b'-') => true,
                _ => return Err(AxisError::Syntax { at: offset + pos }),
            };
            let axis = match bytes.get(pos + 1).map(u8::to_ascii_lowercase) {
                Some(b'x') => 0,
                Some(b'y') => 1,
                Some(b'z') => 2,
                _ => {
                    return Err(AxisError::Syntax {
                        at: offset + pos + 1,
                    })
                }
            };
            *entry = (axis, negate);
            pos += 2;
        }
        if pos != bytes.len() {
            return Err(AxisError::Syntax { at: offset + pos });
        }
        Self::new(entries)
    }

    /// `true` for a rotation (determinant +1), `false` for a reflection.
    pub const fn is_right_handed(&self) -> bool {
        // Parity of the permutation times the product of the signs.
        let [a, b, c] = self.source;
        let even = (a == 0 && b == 1 && c == 2)
            || (a == 1 && b == 2 && c == 0)
            || (a == 2 && b == 0 && c == 1);
        let [n0, n1, n2] = self.negate;
        let odd_negations = n0 ^ n1 ^ n2;
        even != odd_negations
    }

    /// The negated map (`−map`): from a rotation to the accelerometer's gravity-positive map,
    /// see the [module docs](self).
    pub const fn gravity_positive(self) -> Self {
        let [a, b, c] = self.negate;
        AxisMap {
            source: self.source,
            negate: [!a, !b, !c],
        }
    }

    /// `self` followed by `next`: `self.then(next).apply(v) == next.apply(&self.apply(v))`.
    pub const fn then(self, next: AxisMap) -> AxisMap {
        // Body axis i of `next` takes intermediate axis `j`, which `self` took from a chip axis.
        const fn through(map: &AxisMap, j: u8, negate: bool) -> (u8, bool) {
            let [s0, s1, s2] = map.source;
            let [n0, n1, n2] = map.negate;
            match j {
                0 => (s0, negate ^ n0),
                1 => (s1, negate ^ n1),
                _ => (s2, negate ^ n2),
            }
        }
        let [j0, j1, j2] = next.source;
        let [m0, m1, m2] = next.negate;
        let (a, na) = through(&self, j0, m0);
        let (b, nb) = through(&self, j1, m1);
        let (c, nc) = through(&self, j2, m2);
        AxisMap {
            source: [a, b, c],
            negate: [na, nb, nc],
        }
    }

    /// All 48 signed permutations (24 rotations and 24 reflections), the identity first.
    pub fn all() -> impl Iterator<Item = AxisMap> {
        const PERMUTATIONS: [[u8; 3]; 6] = [
            [0, 1, 2],
            [0, 2, 1],
            [1, 0, 2],
            [1, 2, 0],
            [2, 0, 1],
            [2, 1, 0],
        ];
        PERMUTATIONS.into_iter().flat_map(|source| {
            (0u8..8).map(move |signs| AxisMap {
                source,
                negate: [signs & 1 != 0, signs & 2 != 0, signs & 4 != 0],
            })
        })
    }

    /// The inverse map (body axes back to chip axes).
    pub const fn inverse(self) -> Self {
        // Chip axis k comes back from the body axis that took it.
        const fn from_body(map: &AxisMap, chip: u8) -> (u8, bool) {
            let [a, b, _] = map.source;
            let [na, nb, nc] = map.negate;
            if a == chip {
                (0, na)
            } else if b == chip {
                (1, nb)
            } else {
                (2, nc)
            }
        }
        let (x, nx) = from_body(&self, 0);
        let (y, ny) = from_body(&self, 1);
        let (z, nz) = from_body(&self, 2);
        AxisMap {
            source: [x, y, z],
            negate: [nx, ny, nz],
        }
    }

    /// Maps a chip reading into body axes.
    #[inline]
    pub fn apply<T: Real>(&self, chip: &Vector3<T>) -> Vector3<T> {
        Vector3::from(self.apply_array(&[chip.x, chip.y, chip.z]))
    }

    /// Maps a chip reading given as an array (e.g. raw `i16` counts) into body axes.
    #[inline]
    pub fn apply_array<V: Copy + core::ops::Neg<Output = V>>(&self, chip: &[V; 3]) -> [V; 3] {
        let [x, y, z] = *chip;
        let pick = |source: u8, negate: bool| {
            // `source` entries are always < 3 (checked at construction).
            let value = match source {
                0 => x,
                1 => y,
                _ => z,
            };
            if negate {
                -value
            } else {
                value
            }
        };
        let [s0, s1, s2] = self.source;
        let [n0, n1, n2] = self.negate;
        [pick(s0, n0), pick(s1, n1), pick(s2, n2)]
    }
}

impl Default for AxisMap {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl FromStr for AxisMap {
    type Err = AxisError;
    /// Same as [`AxisMap::parse`] (mirrored maps refused).
    fn from_str(text: &str) -> Result<Self, AxisError> {
        Self::parse(text)
    }
}

impl fmt::Display for AxisMap {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (source, negate) in self.source.iter().zip(self.negate.iter()) {
            let sign = if *negate { '-' } else { '+' };
            write!(f, "{sign}{}", axis_name(*source))?;
        }
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::indexing_slicing)]
mod tests {
    use super::*;
    use std::string::ToString;

    #[test]
    fn parses_and_applies() {
        let map = AxisMap::parse("+y+x-z").unwrap();
        assert_eq!(map.apply_array(&[1i16, 2, 3]), [2, 1, -3]);
        assert!(map.is_right_handed());
    }

    #[test]
    fn round_trips_text() {
        let mut text = [0u8; 6];
        for perm in [
            [0, 1, 2],
            [0, 2, 1],
            [1, 0, 2],
            [1, 2, 0],
            [2, 0, 1],
            [2, 1, 0],
        ] {
            for signs in 0..8u8 {
                let entries = [
                    (perm[0], signs & 1 != 0),
                    (perm[1], signs & 2 != 0),
                    (perm[2], signs & 4 != 0),
                ];
                let map = AxisMap::new(entries).unwrap();
                for (i, (axis, neg)) in entries.iter().enumerate() {
                    text[2 * i] = if *neg { b'-' } else { b'+' };
                    text[2 * i + 1] = b"xyz"[*axis as usize];
                }
                let s = core::str::from_utf8(&text).unwrap();
                assert_eq!(AxisMap::parse_mirrored(s).unwrap(), map);
                // Handedness by the determinant of the signed permutation matrix.
                let mut m = nalgebra::Matrix3::<f64>::zeros();
                for (body, (axis, neg)) in entries.iter().enumerate() {
                    m[(body, *axis as usize)] = if *neg { -1.0 } else { 1.0 };
                }
                assert_eq!(map.is_right_handed(), m.determinant() > 0.0, "{s}");
                assert_eq!(AxisMap::parse(s).is_ok(), m.determinant() > 0.0);
                let v = nalgebra::Vector3::new(1.0, -2.0, 3.5);
                assert_eq!(map.apply(&v), m * v);
                assert_eq!(map.inverse().apply(&map.apply(&v)), v);
                assert_eq!(map.gravity_positive().apply(&v), -(m * v));
            }
        }
    }

    #[test]
    fn rejects_bad_text() {
        assert_eq!(AxisMap::parse("+x+x+z"), Err(AxisError::Repeated('x')));
        assert_eq!(AxisMap::parse("x+y+z"), Err(AxisError::Syntax { at: 0 }));
        assert_eq!(AxisMap::parse("+x+y"), Err(AxisError::Syntax { at: 4 }));
        assert_eq!(AxisMap::parse("+x+y+zz"), Err(AxisError::Syntax { at: 6 }));
        assert_eq!(AxisMap::parse("+x+w+z"), Err(AxisError::Syntax { at: 3 }));
        assert_eq!(AxisMap::parse("-x+y+z"), Err(AxisError::Mirrored));
        assert!(AxisMap::parse_mirrored("-x+y+z").is_ok());
        assert_eq!(AxisMap::parse(" +X-y-Z ").unwrap().to_string(), "+x-y-z");
    }

    #[test]
    fn gravity_positive_is_mirrored_for_a_rotation() {
        let mag = AxisMap::parse("+x-y-z").unwrap();
        let accel = mag.gravity_positive();
        assert!(!accel.is_right_handed());
        // Chip z up on a level device: specific force +1 g on chip z -> A = (0, 0, +1).
        assert_eq!(accel.apply_array(&[0i16, 0, 1000]), [0, 0, 1000]);
        assert_eq!(mag.apply_array(&[0i16, 0, 1000]), [0, 0, -1000]);
    }
}
