//! `--simulate`: the real driver against the register-level chip model, fed by a scripted
//! virtual user who performs the guided moves with realistic hand motion.

use crate::capture::{DriverSource, RawSample, Source};
use crate::error::CliResult;
use ecompass_core::fit::Position;
use ecompass_sim::{
    AxisMap as SimAxisMap, ChipCounts, DanceOptions, Mounting, PositionOptions, Sample, Scenario,
    Simulator, TestPose, TestPoseOptions, TruePose,
};
use lsm303_driver::sim::{NoDelay, SimulatedLsm303, VectorSource};
use lsm303_driver::Chip;
use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;

/// A step of the guided procedure, as the virtual user hears it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// Place the device in a Table 1 position and hold it still.
    Position(Position),
    /// Rotate the device through every orientation.
    Rotate,
}

/// The simulated chip's mounting: package top face up, X forward (chip = x, −y, −z of the
/// body). The matching `--axes` is `+x-y-z` (accelerometer `-x+y+z`).
pub const MOUNTING_AXES: &str = "+x-y-z";

fn mounting() -> Mounting {
    // Body → chip: chip x = body x, chip y = −body y, chip z = −body z.
    let map = SimAxisMap::new([0, 1, 2], [1, -1, -1]).unwrap_or(SimAxisMap::IDENTITY);
    Mounting {
        accel: map,
        mag: map,
    }
}

/// What the chip model converts next: queued chip counts, or the last pose held still.
struct Feed {
    sim: Simulator,
    accel: VecDeque<[i16; 3]>,
    mag: VecDeque<[i16; 3]>,
    hold: TruePose,
    mg_per_count: f64,
    nt_per_count: f64,
}

impl Feed {
    fn push(&mut self, samples: &[Sample]) {
        for s in samples {
            let ChipCounts { accel, mag } = s.to_chip(&mounting());
            self.accel.push_back(accel);
            self.mag.push_back(mag);
            self.hold = s.pose;
        }
    }

    /// Idle user: keeps the device still in the last pose.
    fn refill(&mut self) {
        let (a, m, _) = self.sim.reading_dcm(&self.hold.dcm(), [0.0; 3], [0.0; 3]);
        let s = Sample {
            t: 0.0,
            accel: a,
            mag: m,
            position: None,
            still: true,
            mag_disturbed: false,
            pose: self.hold,
        };
        let ChipCounts { accel, mag } = s.to_chip(&mounting());
        self.accel.push_back(accel);
        self.mag.push_back(mag);
    }
}

/// The chip model's view of the shared feed.
#[derive(Clone)]
struct SharedFeed(Rc<RefCell<Feed>>);

impl VectorSource for SharedFeed {
    fn accel_mg(&mut self) -> [f32; 3] {
        let mut feed = self.0.borrow_mut();
        if feed.accel.is_empty() {
            feed.refill();
        }
        let scale = feed.mg_per_count;
        let counts = feed.accel.pop_front().unwrap_or([0; 3]);
        counts.map(|c| (f64::from(c) * scale) as f32)
    }

    fn mag_nt(&mut self) -> [f32; 3] {
        let mut feed = self.0.borrow_mut();
        if feed.mag.is_empty() {
            feed.refill();
        }
        let scale = feed.nt_per_count;
        let counts = feed.mag.pop_front().unwrap_or([0; 3]);
        counts.map(|c| (f64::from(c) * scale) as f32)
    }
}

/// The simulated session: a scenario's device, the chip model and the driver reading it.
pub struct SimSource {
    feed: Rc<RefCell<Feed>>,
    driver: DriverSource<SimulatedLsm303<SharedFeed>, NoDelay>,
    scenario: Scenario,
    positions: Vec<Sample>,
    dance_done: bool,
}

impl std::fmt::Debug for SimSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimSource")
            .field("scenario", &self.scenario.name)
            .finish()
    }
}

impl SimSource {
    /// A simulated LSM303AGR with the `clean` scenario's device for `seed`.
    pub fn new(scenario: Scenario) -> CliResult<Self> {
        let mut sim = scenario.simulator();
        let positions = sim.six_positions(&PositionOptions {
            samples_per_position: 200,
            transition_s: 2.0,
            ..scenario.positions.clone()
        });
        let mg_per_count = scenario.params.accel.lsb_g * 1e3;
        // The simulator's field unit is mG: 1 mG = 100 nT.
        let nt_per_count = scenario.params.mag.lsb * 100.0;
        let feed = Rc::new(RefCell::new(Feed {
            sim,
            accel: VecDeque::new(),
            mag: VecDeque::new(),
            hold: TruePose::new(0.0, 0.0, 0.0),
            mg_per_count,
            nt_per_count,
        }));
        let chip = SimulatedLsm303::new(Chip::Agr, SharedFeed(feed.clone()));
        let driver = DriverSource::open(chip, NoDelay, None, "the simulated bus", 0)?;
        Ok(SimSource {
            feed,
            driver,
            scenario,
            positions,
            dance_done: false,
        })
    }

    /// Static test poses with their true attitude (body-axis counts), for scoring.
    pub fn test_poses(&mut self) -> Vec<TestPose> {
        let options = TestPoseOptions::default();
        self.feed.borrow_mut().sim.test_poses(&options)
    }

    /// The scenario simulated.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The virtual user performs `step`.
    pub fn act(&mut self, step: Step) {
        match step {
            Step::Position(position) => {
                // The transition into this position, then the hold.
                let number = position.number();
                let end = self
                    .positions
                    .iter()
                    .rposition(|s| s.position == Some(number))
                    .map_or(0, |i| i + 1);
                let start = self.positions[..end]
                    .iter()
                    .rposition(|s| s.position.is_some() && s.position != Some(number))
                    .map_or(0, |i| i + 1);
                let block = self.positions[start..end].to_vec();
                self.feed.borrow_mut().push(&block);
            }
            Step::Rotate => {
                let options = DanceOptions {
                    ..self.scenario.dance.clone()
                };
                let mut feed = self.feed.borrow_mut();
                let dance = feed.sim.rotation_dance(&options);
                feed.push(&dance);
                self.dance_done = false;
            }
        }
    }

    /// Whether the virtual user has finished what it was asked to do.
    pub fn user_idle(&self) -> bool {
        self.feed.borrow().accel.is_empty()
    }
}

impl Source for SimSource {
    fn next_sample(&mut self) -> CliResult<RawSample> {
        self.driver.next_sample()
    }
    fn rate_hz(&self) -> f64 {
        self.scenario.dance.rate_hz
    }
    fn describe(&self) -> String {
        format!(
            "simulated {} ({} scenario, real driver)",
            self.driver.chip(),
            self.scenario.name
        )
    }
    fn scales(&self) -> ([f64; 3], [f64; 3]) {
        self.driver.scales()
    }
    fn dropped(&self) -> u64 {
        self.driver.dropped()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ecompass_core::AxisMap;

    #[test]
    fn the_driver_reads_what_the_virtual_user_does() {
        let mut source = SimSource::new(Scenario::clean(7)).unwrap();
        let mag_map: AxisMap = MOUNTING_AXES.parse().unwrap();
        let accel_map = mag_map.gravity_positive();
        for position in [Position::ZDown, Position::XUp, Position::YDown] {
            source.act(Step::Position(position));
            // Drain the transition and most of the hold; the last samples are still.
            let mut last = None;
            while !source.user_idle() {
                last = Some(source.next_sample().unwrap());
            }
            let raw = last.unwrap();
            let body = accel_map.apply_array(&raw.accel).map(f64::from);
            let (seen, cos) = Position::nearest(&ecompass_core::Vector3::from(body)).unwrap();
            assert_eq!(seen, position, "body accel {body:?}");
            assert!(cos > 0.95);
        }
        let (g, ut) = source.scales();
        assert!(g[0] > 0.0 && ut[0] > 0.0);
    }
}

impl crate::calibrate::Actor for SimSource {
    fn act(&mut self, step: Step) {
        SimSource::act(self, step);
    }
    fn idle(&self) -> bool {
        self.user_idle()
    }
}
