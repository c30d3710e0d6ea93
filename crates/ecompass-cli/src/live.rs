//! The live source of `calibrate`, `record` and `heading`: the simulator or a Linux I2C bus,
//! as the [`SourceArgs`] (`--simulate` or `--bus`, `--chip`, `--scenario`) name it.

use crate::args::{ChipArg, SourceArgs};
use crate::error::CliResult;
use crate::simulate::SimSource;
use crate::source::{Actor, RawSample, Source, Step};
use std::path::PathBuf;

#[cfg(target_os = "linux")]
fn open_bus(path: &std::path::Path, chip: Option<lsm303_driver::Chip>) -> CliResult<LiveSource> {
    Ok(LiveSource::Bus(Box::new(crate::bus::open(path, chip)?)))
}

#[cfg(not(target_os = "linux"))]
fn open_bus(path: &std::path::Path, _chip: Option<lsm303_driver::Chip>) -> CliResult<LiveSource> {
    Err(crate::cli_err!(Device, "reading {} needs Linux", path.display()).hint("use --simulate"))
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
    /// Opens the source `args` name: the simulator, or the bus (default `/dev/i2c-1`).
    pub fn open(args: &SourceArgs) -> CliResult<LiveSource> {
        if args.simulate {
            return Ok(LiveSource::Sim(Box::new(SimSource::new(args.scenario())?)));
        }
        let chip = args.chip.map(|c| match c {
            ChipArg::Agr => lsm303_driver::Chip::Agr,
            ChipArg::Dlhc => lsm303_driver::Chip::Dlhc,
        });
        let path = args
            .bus
            .clone()
            .unwrap_or_else(|| PathBuf::from("/dev/i2c-1"));
        open_bus(&path, chip)
    }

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
