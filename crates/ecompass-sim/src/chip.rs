//! Body axes ↔ chip axes, for feeding a register-level chip model.

use crate::sim::Sample;

/// A signed permutation from body axes to chip axes: chip component i = signs\[i\] · body
/// component axes\[i\].
///
/// The direction of a mounting, as the simulator needs it to produce chip counts; the opposite of
/// `ecompass_core::AxisMap`, which maps chip axes to body axes for the compass.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BodyToChip {
    axes: [u8; 3],
    signs: [i8; 3],
}

impl BodyToChip {
    /// Chip axes equal body axes.
    pub const IDENTITY: BodyToChip = BodyToChip {
        axes: [0, 1, 2],
        signs: [1, 1, 1],
    };

    /// A map from axis indices (0 = x, 1 = y, 2 = z; a permutation) and signs (±1);
    /// `None` if it is not a signed permutation.
    pub fn new(axes: [u8; 3], signs: [i8; 3]) -> Option<Self> {
        let mut seen = [false; 3];
        for &a in &axes {
            if a > 2 || seen[a as usize] {
                return None;
            }
            seen[a as usize] = true;
        }
        if signs.iter().any(|&s| s != 1 && s != -1) {
            return None;
        }
        Some(BodyToChip { axes, signs })
    }

    /// The body→chip axis indices.
    pub fn axes(&self) -> [u8; 3] {
        self.axes
    }

    /// The body→chip signs.
    pub fn signs(&self) -> [i8; 3] {
        self.signs
    }

    /// Body-axis counts → chip-axis counts (saturating at the i16 range).
    pub fn body_to_chip(&self, v: [i16; 3]) -> [i16; 3] {
        let f = |i: usize| {
            let x = v[self.axes[i] as usize];
            if self.signs[i] < 0 {
                x.saturating_neg()
            } else {
                x
            }
        };
        [f(0), f(1), f(2)]
    }

    /// Chip-axis counts → body-axis counts (inverse of [`body_to_chip`](Self::body_to_chip)).
    pub fn chip_to_body(&self, v: [i16; 3]) -> [i16; 3] {
        let mut out = [0i16; 3];
        for i in 0..3 {
            let x = if self.signs[i] < 0 {
                v[i].saturating_neg()
            } else {
                v[i]
            };
            out[self.axes[i] as usize] = x;
        }
        out
    }
}

/// How the accelerometer and magnetometer chips sit in the body.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Mounting {
    /// Body → accelerometer chip axes.
    pub accel: BodyToChip,
    /// Body → magnetometer chip axes.
    pub mag: BodyToChip,
}

/// Raw counts as the physical chips would output them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChipCounts {
    /// Accelerometer, chip axes, specific force (a chip whose z points up reads +1 g on z).
    pub accel: [i16; 3],
    /// Magnetometer, chip axes.
    pub mag: [i16; 3],
}

impl Sample {
    /// This sample's counts as chips mounted per `mounting` would output them: the accelerometer
    /// measures specific force, the negated gravity-positive reading, then both are permuted.
    pub fn to_chip(&self, mounting: &Mounting) -> ChipCounts {
        let neg = self.accel.map(i16::saturating_neg);
        ChipCounts {
            accel: mounting.accel.body_to_chip(neg),
            mag: mounting.mag.body_to_chip(self.mag),
        }
    }
}

impl ChipCounts {
    /// Back to body-axis counts (accelerometer gravity-positive); inverse of [`Sample::to_chip`].
    pub fn to_body(&self, mounting: &Mounting) -> ([i16; 3], [i16; 3]) {
        let a = mounting.accel.chip_to_body(self.accel);
        (
            a.map(i16::saturating_neg),
            mounting.mag.chip_to_body(self.mag),
        )
    }
}
