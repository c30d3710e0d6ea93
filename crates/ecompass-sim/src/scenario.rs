//! Preset scenarios matching the project's accuracy targets.

use crate::params::{SensorParams, TrueCalibration};
use crate::rng::{splitmix64, Rng};
use crate::sim::{
    Coverage, DanceOptions, PositionOptions, Sample, Simulator, TestPose, TestPoseOptions,
};

/// A complete simulated calibration session: device, procedure and test.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Short name ("clean", "placement", "harsh").
    pub name: &'static str,
    /// The seed: it draws the device parameters and drives the simulation.
    pub seed: u64,
    /// The device.
    pub params: SensorParams,
    /// The six-position procedure.
    pub positions: PositionOptions,
    /// The rotation dance.
    pub dance: DanceOptions,
    /// The static test poses used for scoring.
    pub test_poses: TestPoseOptions,
}

/// The data a [`Scenario`] produces.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioData {
    /// Six-position samples (labelled 1..=6, transitions `None`).
    pub positions: Vec<Sample>,
    /// Rotation-dance samples.
    pub dance: Vec<Sample>,
    /// Static test poses with their true attitude.
    pub test_poses: Vec<TestPose>,
    /// The exact calibration of the simulated device.
    pub truth: TrueCalibration,
}

impl ScenarioData {
    /// The recording as logged with the magnetometer read on every `every`-th sample only:
    /// each reading repeated until the next (a 10 Hz magnetometer under a 50 Hz loop), in the
    /// positions and the dance; the test poses are left alone.
    pub fn hold_mag(&mut self, every: usize) {
        for samples in [&mut self.positions, &mut self.dance] {
            let mut held = [0i16; 3];
            for (i, s) in samples.iter_mut().enumerate() {
                if i % every.max(1) == 0 {
                    held = s.mag;
                }
                s.mag = held;
            }
        }
    }
}

impl Scenario {
    /// Exact placement, 2° magnetometer-accelerometer misalignment, full coverage, LSM303AGR-like
    /// noise ([`SensorParams::lsm303agr_like`]); six positions of 100 samples with 2 s
    /// transitions, 60 s dance, 36 test poses.
    pub fn clean(seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        Scenario {
            name: "clean",
            seed,
            params: SensorParams::lsm303agr_like(&mut rng),
            positions: PositionOptions {
                transition_s: 2.0,
                ..PositionOptions::default()
            },
            dance: DanceOptions::default(),
            test_poses: TestPoseOptions::default(),
        }
    }

    /// As [`clean`](Self::clean) (same device for the same seed), but each of the six positions
    /// is placed 2.5° off (about a random axis).
    pub fn placement(seed: u64) -> Self {
        let mut s = Self::clean(seed);
        s.name = "placement";
        s.positions.placement_error_deg = 2.5;
        s
    }

    /// [`SensorParams::harsh`]: 20 % soft iron, 300-700 mG hard iron, 2 % spikes (in every
    /// sequence, test poses included); the dance only reaches |roll|, |pitch| ≤ 60°. Placement
    /// exact, otherwise as [`clean`](Self::clean).
    pub fn harsh(seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        let params = SensorParams::harsh(&mut rng);
        let mut s = Self::clean(seed);
        s.name = "harsh";
        s.params = params;
        s.dance.coverage = Coverage::RollPitchLimit {
            max_roll_deg: 60.0,
            max_pitch_deg: 60.0,
        };
        s
    }

    /// The device of [`clean`](Self::clean) (same for the same seed), held in the hand
    /// throughout: six positions, then a *continuous* rotation that never pauses, with white
    /// hand jitter of `jitter_g` per earth axis on every sample (positions included) and, during
    /// the rotation, smooth hand accelerations of 0.03 g RMS per earth axis (peaks about 0.1 g)
    /// with 0.3 s correlation. No window of the recording is still by the default detector's 10 mg
    /// test once `jitter_g` exceeds about 0.01 g.
    pub fn continuous(seed: u64, jitter_g: f64) -> Self {
        let mut s = Self::clean(seed);
        s.name = "continuous";
        s.dance.pause_fraction = 0.0;
        s.dance.jitter_g = jitter_g;
        s.dance.lin_acc_g = 0.03;
        s.positions.jitter_g = jitter_g;
        s
    }

    /// As [`continuous`](Self::continuous), with each of the six positions placed 2.5° off, as
    /// in [`placement`](Self::placement).
    pub fn continuous_placement(seed: u64, jitter_g: f64) -> Self {
        let mut s = Self::continuous(seed, jitter_g);
        s.name = "continuous placement";
        s.positions.placement_error_deg = 2.5;
        s
    }

    /// The three presets for one seed: clean, placement, harsh.
    pub fn presets(seed: u64) -> [Scenario; 3] {
        [Self::clean(seed), Self::placement(seed), Self::harsh(seed)]
    }

    /// A simulator for this scenario's device, seeded from the scenario seed.
    pub fn simulator(&self) -> Simulator {
        let mut s = self.seed ^ 0x0005_EED0_FEC0_3A55;
        Simulator::new(self.params.clone(), splitmix64(&mut s))
    }

    /// Generate the positions, then the dance, then the test poses (deterministic).
    pub fn generate(&self) -> ScenarioData {
        let mut sim = self.simulator();
        let positions = sim.six_positions(&self.positions);
        let dance = sim.rotation_dance(&self.dance);
        let test_poses = sim.test_poses(&self.test_poses);
        ScenarioData {
            positions,
            dance,
            test_poses,
            truth: sim.truth(),
        }
    }
}
