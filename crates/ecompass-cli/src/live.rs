//! The live source options shared by `calibrate`, `record` and `heading`: `--simulate` or
//! `--bus`, `--chip`, and the chip-to-body mapping (`--board` presets or `--axes`).

use crate::cli_err;
use crate::error::CliResult;
use crate::simulate::SimSource;
use crate::source::{Actor, RawSample, Source, Step};
use clap::{Args, ValueEnum};
use ecompass_core::AxisMap;
use ecompass_sim::Scenario;
use std::path::PathBuf;

/// How the package sits on the device. The accelerometer's map is the gravity-positive
/// negation of the magnetometer's (see `ecompass_core::axes`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Board {
    /// Package top face up, its X arrow forward (breakout boards lying flat; the simulator).
    ChipUp,
    /// Package top face up, its Y arrow forward.
    ChipUpYForward,
    /// Package top face down (board mounted upside down), X arrow forward.
    ChipDown,
}

impl Board {
    /// The magnetometer's chip-to-body map (the accelerometer's is its negation).
    pub fn mag_map(self) -> &'static str {
        match self {
            // Chip z up = body −z; chip y left = body −y.
            Board::ChipUp => "+x-y-z",
            // Body x = chip y, body y = chip x, body z = −chip z.
            Board::ChipUpYForward => "+y+x-z",
            // Upside down with X forward: chip y points right, chip z down.
            Board::ChipDown => "+x+y+z",
        }
    }
}

/// Which scripted session the simulator plays.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SimScenario {
    /// Exact placement, 2° misalignment, full coverage.
    Clean,
    /// Positions placed 2.5° off.
    Placement,
    /// 20 % soft iron, large hard iron, 2 % spikes, partial coverage.
    Harsh,
}

/// Where live samples come from.
#[derive(Debug, Args, Clone)]
pub struct SourceArgs {
    /// Use the simulated chip (register-level model, real driver) with a scripted user.
    #[arg(long, conflicts_with = "bus")]
    pub simulate: bool,
    /// Linux I2C bus of the sensor.
    #[arg(long, value_name = "DEV")]
    pub bus: Option<PathBuf>,
    /// Force the chip instead of detecting it.
    #[arg(long, value_enum)]
    pub chip: Option<ChipArg>,
    /// How the chip sits on the device (default: chip-up).
    #[arg(long, value_enum, conflicts_with = "axes")]
    pub board: Option<Board>,
    /// Magnetometer chip-to-body map, e.g. `+x-y-z` (the accelerometer gets its negation).
    #[arg(long, value_name = "MAP", allow_hyphen_values = true)]
    pub axes: Option<String>,
    /// Simulated scenario.
    #[arg(long, value_enum, default_value = "clean")]
    pub scenario: SimScenario,
    /// Simulation seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// `--chip`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ChipArg {
    /// LSM303AGR.
    Agr,
    /// LSM303DLHC.
    Dlhc,
}

impl SourceArgs {
    /// (accelerometer, magnetometer) chip-to-body maps.
    pub fn axes(&self) -> CliResult<(AxisMap, AxisMap)> {
        let text = match (&self.axes, self.board) {
            (Some(text), _) => text.as_str(),
            (None, Some(board)) => board.mag_map(),
            (None, None) => Board::ChipUp.mag_map(),
        };
        let mag = AxisMap::parse(text).map_err(|e| {
            cli_err!("--axes {text:?}: {e}")
                .hint("give the magnetometer's map; the accelerometer's is derived")
        })?;
        Ok((mag.gravity_positive(), mag))
    }

    /// The scenario the simulator plays.
    pub fn scenario(&self) -> Scenario {
        match self.scenario {
            SimScenario::Clean => Scenario::clean(self.seed),
            SimScenario::Placement => Scenario::placement(self.seed),
            SimScenario::Harsh => Scenario::harsh(self.seed),
        }
    }

    /// Opens the source.
    pub fn open(&self) -> CliResult<LiveSource> {
        if self.simulate {
            return Ok(LiveSource::Sim(Box::new(SimSource::new(self.scenario())?)));
        }
        let chip = self.chip.map(|c| match c {
            ChipArg::Agr => lsm303_driver::Chip::Agr,
            ChipArg::Dlhc => lsm303_driver::Chip::Dlhc,
        });
        let path = self
            .bus
            .clone()
            .unwrap_or_else(|| PathBuf::from("/dev/i2c-1"));
        open_bus(&path, chip)
    }
}

#[cfg(target_os = "linux")]
fn open_bus(path: &std::path::Path, chip: Option<lsm303_driver::Chip>) -> CliResult<LiveSource> {
    Ok(LiveSource::Bus(Box::new(crate::bus::open(path, chip)?)))
}

#[cfg(not(target_os = "linux"))]
fn open_bus(path: &std::path::Path, _chip: Option<lsm303_driver::Chip>) -> CliResult<LiveSource> {
    Err(cli_err!("reading {} needs Linux", path.display()).hint("use --simulate"))
}

/// A live source: the simulator or a bus.
pub enum LiveSource {
    /// The simulated chip with its virtual user.
    Sim(Box<SimSource>),
    /// A real sensor on a Linux I2C bus.
    #[cfg(target_os = "linux")]
    Bus(Box<crate::bus::BusSource>),
}

impl std::fmt::Debug for LiveSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.describe())
    }
}

impl LiveSource {
    /// The simulator, when simulating.
    pub fn sim_mut(&mut self) -> Option<&mut SimSource> {
        match self {
            LiveSource::Sim(s) => Some(s),
            #[cfg(target_os = "linux")]
            LiveSource::Bus(_) => None,
        }
    }

    fn inner(&mut self) -> &mut dyn Source {
        match self {
            LiveSource::Sim(s) => s.as_mut(),
            #[cfg(target_os = "linux")]
            LiveSource::Bus(b) => b.as_mut(),
        }
    }

    fn inner_ref(&self) -> &dyn Source {
        match self {
            LiveSource::Sim(s) => s.as_ref(),
            #[cfg(target_os = "linux")]
            LiveSource::Bus(b) => b.as_ref(),
        }
    }
}

impl Source for LiveSource {
    fn next_sample(&mut self) -> CliResult<RawSample> {
        self.inner().next_sample()
    }
    fn rate_hz(&self) -> f64 {
        self.inner_ref().rate_hz()
    }
    fn describe(&self) -> String {
        self.inner_ref().describe()
    }
    fn scales(&self) -> ([f64; 3], [f64; 3]) {
        self.inner_ref().scales()
    }
    fn dropped(&self) -> u64 {
        self.inner_ref().dropped()
    }
}

impl Actor for LiveSource {
    fn act(&mut self, step: Step) {
        if let LiveSource::Sim(s) = self {
            s.act(step);
        }
    }
    fn idle(&self) -> bool {
        match self {
            LiveSource::Sim(s) => s.idle(),
            #[cfg(target_os = "linux")]
            LiveSource::Bus(_) => false,
        }
    }
}
