//! Where live samples come from, and who performs the steps of the guided procedure.
//!
//! [`Source`] is a stream of raw chip readings: the real driver on an I2C bus
//! ([`crate::capture::DriverSource`]) or the same driver against the simulated chip
//! ([`crate::simulate::SimSource`]). [`Actor`] is whoever performs a [`Step`] the procedure
//! asks for: a person reading the prompt (nothing to do in code) or the simulator's scripted
//! user. Both sides implement these traits; the procedure and the commands consume them.

use crate::error::CliResult;
use ecompass_core::fit::Position;

/// One raw reading in *chip* axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawSample {
    /// Accelerometer counts (right-justified), chip axes.
    pub accel: [i16; 3],
    /// Magnetometer counts, chip axes, X, Y, Z.
    pub mag: [i16; 3],
}

/// A stream of live samples.
pub trait Source {
    /// The next sample; waits for the sensor's next conversion.
    fn next_sample(&mut self) -> CliResult<RawSample>;
    /// Output rate, Hz.
    fn rate_hz(&self) -> f64;
    /// What is being read, e.g. `LSM303AGR on /dev/i2c-1`.
    fn describe(&self) -> String;
    /// Sensor scales: g per accelerometer count, µT per magnetometer count (per axis).
    fn scales(&self) -> ([f64; 3], [f64; 3]);
    /// Samples lost to bus errors so far (each retried and then dropped).
    fn dropped(&self) -> u64;
}

/// A step of the guided procedure, as the one performing it hears it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// Place the device in a Table 1 position and hold it still.
    Position(Position),
    /// Rotate the device through every orientation.
    Rotate,
    /// Stop and hold the device still where it is.
    Stop,
    /// Point the nose at a fixed target and roll about it, pausing at [`ROLL_STOPS`] stops
    /// (run `index`, 0-based: each run points elsewhere).
    RollRun {
        /// Which run.
        index: u8,
    },
}

/// Something that can be told to perform a step (the simulated virtual user); for a real
/// device the person reads the prompt, and the defaults do nothing.
pub trait Actor {
    /// Perform `step` (nothing for a real device).
    fn act(&mut self, _step: Step) {}
    /// `true` when a scripted user has finished the current step.
    fn idle(&self) -> bool {
        false
    }
}

/// Stops of a roll run: the device is held still at each while it is rolled through a whole
/// turn about its nose.
pub const ROLL_STOPS: usize = 8;
