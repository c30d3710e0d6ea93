//! `--simulate`: the real driver against the register-level chip model, fed by a scripted
//! virtual user who performs the guided moves with realistic hand motion.

use crate::capture::DriverSource;
use crate::error::CliResult;
use crate::source::{Actor, RawSample, Source, Step, ROLL_STOPS};
use ecompass_sim::{
    BodyToChip, ChipCounts, Mounting, PositionOptions, Sample, Scenario, Simulator, TestPose,
    TestPoseOptions, TruePose,
};
use embedded_hal::i2c::{ErrorKind, ErrorType, I2c, Operation};
use lsm303_driver::sim::{NoDelay, SimulatedLsm303, VectorSource};
use lsm303_driver::Chip;
use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;

/// The simulated chip's mounting: package top face up, X forward (chip = x, −y, −z of the
/// body). The matching `--axes` is `+x-y-z` (accelerometer `-x+y+z`).
pub const MOUNTING_AXES: &str = "+x-y-z";

fn mounting() -> Mounting {
    // Body → chip: chip x = body x, chip y = −body y, chip z = −body z.
    let map = BodyToChip::new([0, 1, 2], [1, -1, -1]).unwrap_or(BodyToChip::IDENTITY);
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

/// A fault of the simulated bus or chip, injected with [`SimSource::inject_fault`] through the
/// register model's own fault injection.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// The next `count` I2C transactions fail with `kind` (`NoAcknowledge`, `ArbitrationLoss`,
    /// `Other` for a bus timeout, ...).
    Bus {
        /// Transactions that fail.
        count: u32,
        /// How they fail.
        kind: ErrorKind,
    },
    /// The chip stops converting: its status registers never report data ready again, so
    /// every read times out.
    Dead,
}

/// Faults waiting for their sample, shared by the source and the bus.
#[derive(Debug, Default)]
struct FaultPlan {
    /// Samples asked for so far.
    sample: u64,
    /// `(sample, fault)`: applied when that sample is asked for.
    pending: Vec<(u64, Fault)>,
}

/// The chip model behind a bus that applies the planned faults first.
struct FaultyBus {
    model: SimulatedLsm303<SharedFeed>,
    plan: Rc<RefCell<FaultPlan>>,
}

impl ErrorType for FaultyBus {
    type Error = ErrorKind;
}

impl I2c for FaultyBus {
    fn transaction(
        &mut self,
        address: u8,
        operations: &mut [Operation<'_>],
    ) -> Result<(), Self::Error> {
        let mut plan = self.plan.borrow_mut();
        let now = plan.sample;
        let (due, later): (Vec<_>, Vec<_>) = plan.pending.drain(..).partition(|(at, _)| *at <= now);
        plan.pending = later;
        drop(plan);
        for (_, fault) in due {
            match fault {
                Fault::Bus { count, kind } => self.model.fail_next(count, kind),
                Fault::Dead => self.model.set_ready_after_polls(u32::MAX),
            }
        }
        self.model.transaction(address, operations)
    }
}

/// The simulated session: a scenario's device, the chip model and the driver reading it.
pub struct SimSource {
    feed: Rc<RefCell<Feed>>,
    driver: DriverSource<FaultyBus, NoDelay>,
    faults: Rc<RefCell<FaultPlan>>,
    scenario: Scenario,
    positions: Vec<Sample>,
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
        let faults = Rc::new(RefCell::new(FaultPlan::default()));
        let bus = FaultyBus {
            model: SimulatedLsm303::new(Chip::Agr, SharedFeed(feed.clone())),
            plan: faults.clone(),
        };
        let driver = DriverSource::open(bus, NoDelay, None, "the simulated bus", 0)?;
        Ok(SimSource {
            feed,
            driver,
            faults,
            scenario,
            positions,
        })
    }

    /// Injects `fault` when sample number `at` (counting from 1) is read.
    pub fn inject_fault(&mut self, at: u64, fault: Fault) {
        self.faults.borrow_mut().pending.push((at, fault));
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
}

impl Actor for SimSource {
    /// The virtual user performs `step`.
    fn act(&mut self, step: Step) {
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
                let mut feed = self.feed.borrow_mut();
                let dance = feed.sim.rotation_dance(&self.scenario.dance);
                feed.push(&dance);
            }
            Step::Stop => {
                let mut feed = self.feed.borrow_mut();
                feed.accel.clear();
                feed.mag.clear();
            }
            Step::RollRun { index } => {
                let (pitch, heading) = match index {
                    0 => (25.0, 40.0),
                    1 => (-35.0, 230.0),
                    i => (10.0 * f64::from(i % 5), 75.0 * f64::from(i)),
                };
                let shot = ecompass_sim::ShotOptions {
                    samples: 100,
                    rate_hz: self.scenario.dance.rate_hz,
                    tremor: Some(ecompass_sim::Tremor::hand()),
                };
                let mut feed = self.feed.borrow_mut();
                let stops = feed.sim.roll_run(ROLL_STOPS, pitch, heading, &shot);
                for stop in &stops {
                    feed.push(&stop.samples);
                }
            }
        }
    }

    /// Whether the virtual user has finished what it was asked to do.
    fn idle(&self) -> bool {
        self.feed.borrow().accel.is_empty()
    }
}

impl Source for SimSource {
    fn next_sample(&mut self) -> CliResult<RawSample> {
        self.faults.borrow_mut().sample += 1;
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

/// Per-pose mean heading error (degrees) over test poses: RMS and max.
fn score(errors: &[f64]) -> (f64, f64) {
    (
        ecompass_sim::rms(errors),
        errors.iter().fold(0.0f64, |m, e| m.max(e.abs())),
    )
}

/// The error of the per-pose mean heading over `poses`, with `headings(pose)` giving the
/// headings computed from its samples (degrees). A pose with no valid heading counts as 180°.
fn pose_errors(poses: &[TestPose], mut headings: impl FnMut(&TestPose) -> Vec<f64>) -> Vec<f64> {
    poses
        .iter()
        .map(|pose| {
            let h = headings(pose);
            if h.is_empty() {
                180.0
            } else {
                ecompass_sim::angle_diff_deg(
                    ecompass_sim::circular_mean_deg(&h),
                    pose.truth.heading_deg,
                )
            }
        })
        .collect()
}

/// Heading error on the simulator's true test poses before calibration (datasheet scales
/// only), after it (the samples read through the chip model and the real driver), and with
/// the simulator's true parameters (the noise floor), as report lines.
pub fn evaluate(sim: &mut SimSource, file: &crate::calfile::CalibrationFile) -> String {
    use ecompass_core::{AccelCalibration, Calibration, Compass, MagCalibration, Vector3};
    sim.act(Step::Stop);
    let poses = sim.test_poses();
    let mag_map: ecompass_core::AxisMap = MOUNTING_AXES.parse().unwrap_or_default();
    let accel_map = mag_map.gravity_positive();
    let (accel_scale, mag_scale) = sim.scales();
    // Read every pose through the chip model and the driver, in body axes (raw counts).
    let mut read: Vec<Vec<(Vector3<f64>, Vector3<f64>)>> = Vec::new();
    for pose in &poses {
        sim.feed.borrow_mut().push(&pose.samples);
        let mut samples = Vec::new();
        for _ in 0..pose.samples.len() {
            if let Ok(raw) = sim.next_sample() {
                samples.push((
                    Vector3::from(accel_map.apply_array(&raw.accel).map(f64::from)),
                    Vector3::from(mag_map.apply_array(&raw.mag).map(f64::from)),
                ));
            }
        }
        read.push(samples);
    }
    let headings_with = |compass: &Compass<f64>| {
        let mut k = 0;
        pose_errors(&poses, |_| {
            let h = read
                .get(k)
                .map(|samples| {
                    samples
                        .iter()
                        .filter_map(|(a, m)| {
                            compass.attitude(a, m).ok().map(|att| att.heading_deg())
                        })
                        .collect()
                })
                .unwrap_or_default();
            k += 1;
            h
        })
    };
    let datasheet = Calibration::new(
        AccelCalibration::from_parts(
            &ecompass_core::Matrix3::from_diagonal(&Vector3::from(accel_scale)),
            &Vector3::zeros(),
        ),
        MagCalibration::from_parts(
            &ecompass_core::Matrix3::from_diagonal(&Vector3::from(mag_scale)),
            &Vector3::zeros(),
        ),
    );
    let before = score(&headings_with(&Compass::new(datasheet)));
    let after = score(&headings_with(&Compass::new(file.calibration())));
    let truth = sim.feed.borrow().sim.truth();
    let true_cal = Calibration::new(
        AccelCalibration::new(truth.accel_matrix, truth.accel_offset),
        MagCalibration::new(truth.mag_matrix, truth.mag_offset),
    );
    let true_compass = Compass::new(true_cal);
    let floor = score(&pose_errors(&poses, |pose| {
        pose.samples
            .iter()
            .filter_map(|s| {
                let a = Vector3::from(s.accel.map(f64::from));
                let m = Vector3::from(s.mag.map(f64::from));
                true_compass
                    .attitude(&a, &m)
                    .ok()
                    .map(|att| att.heading_deg())
            })
            .collect()
    }));
    format!(
        "\nHeading error on {} simulated test poses (|roll|, |pitch| ≤ 35°; error of the per-pose mean):\n\
         \x20 before calibration (datasheet scales only): RMS {:7.2}°, max {:7.2}°\n\
         \x20 after calibration:                          RMS {:7.2}°, max {:7.2}°\n\
         \x20 simulator's true parameters (noise floor):  RMS {:7.2}°, max {:7.2}°\n",
        poses.len(),
        before.0,
        before.1,
        after.0,
        after.1,
        floor.0,
        floor.1
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use ecompass_core::fit::Position;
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
            while !source.idle() {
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
