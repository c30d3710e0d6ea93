//! Which chip the driver talks to, and how its axes point.

/// The chip behind the driver.
///
/// # Axis orientation
///
/// On both chips the accelerometer and the magnetometer report in **one** right-handed
/// frame fixed to the package: X and Y in the plane of the package along the axis arrows of
/// the datasheet's "direction of detectable accelerations / magnetic field" figure (AGR §1,
/// Figure 2; DLHC §1, Figure 2), Z out of the top face. Every value this crate returns is in
/// X, Y, Z order of that frame; the DLHC's magnetometer registers hold X, Z, Y and the driver
/// reorders them.
///
/// The accelerometer measures specific force: a chip lying still, top face up, reads
/// Z = +1 g. With the package mounted top face up and its X axis pointing forward, the
/// body frame of `ecompass-core` (x forward, y right, z down; gravity-positive accelerometer)
/// is reached by the signed permutations
///
/// | sensor        | body x | body y | body z |
/// |---------------|--------|--------|--------|
/// | accelerometer | −X     | +Y     | +Z     |
/// | magnetometer  | +X     | −Y     | −Z     |
///
/// The accelerometer row differs from the magnetometer row by the overall sign flip that
/// turns specific force into the gravity-positive convention. Other mountings compose the
/// board's rotation with this table.
///
/// That the two sensors share one frame is taken from the datasheet figures and matches how
/// public drivers use them (Lancaster's micro:bit CODAL applies one board mapping to both
/// AGR sensors; Pololu's LSM303 heading code crosses DLHC accelerometer and magnetometer
/// vectors unmapped). Verify the signs on your board with the guided calibration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Chip {
    /// ST LSM303AGR (e.g. STM32F3 Discovery rev. E and later, BBC micro:bit v2).
    Agr,
    /// ST LSM303DLHC (e.g. STM32F3 Discovery up to rev. D).
    Dlhc,
}

impl Chip {
    /// Part name, e.g. `"LSM303AGR"`.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Agr => "LSM303AGR",
            Self::Dlhc => "LSM303DLHC",
        }
    }

    /// Whether the chip has a documented self-test (only the LSM303AGR has).
    pub const fn has_self_test(self) -> bool {
        matches!(self, Self::Agr)
    }
}

impl core::fmt::Display for Chip {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}
