//! Every command-line argument: the clap structs of each command ([`Cli`], [`Command`], the
//! `*Args`) and their value enums, with the small conversions they need (axis maps, read
//! options, the World Magnetic Model of `--location`). The commands themselves are in
//! [`crate::cmd`].

use crate::cli_err;
use crate::error::CliResult;
use crate::location::{FieldModel, Location, LocationError};
use crate::samples::ReadOptions;
use clap::{Args, Parser, Subcommand, ValueEnum};
use ecompass_core::AxisMap;
use ecompass_sim::Scenario;
use std::path::PathBuf;

/// Tilt-compensated electronic compass: calibrate, fit, heading, export.
#[derive(Debug, Parser)]
#[command(name = "ecompass-cli", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub(crate) command: Command,
}

/// The commands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Guided live calibration: six positions, a rotation, then the fit (simulated or on a bus).
    #[command(
        after_help = "Examples:\n  ecompass-cli calibrate --simulate\n  ecompass-cli calibrate --bus /dev/i2c-1 -o calibration.json\n\n\
Writes the calibration JSON (atomically; an existing file is kept as NAME.bak) and the raw\n\
samples of the run as CSV (NAME-samples.csv) so `fit` can redo the fit offline."
    )]
    Calibrate(CalibrateArgs),
    /// Fit a calibration from recorded sample files.
    #[command(
        after_help = "Examples:\n  ecompass-cli fit --accel positions.csv --mag rotation.csv -o calibration.json\n  \
ecompass-cli fit --mag rotation.csv --accel-from old.json -o calibration.json\n\n\
Exits non-zero, writing nothing, when the data cannot give a trustworthy calibration."
    )]
    Fit(FitArgs),
    /// Record raw samples to CSV from a bus or the simulator.
    #[command(
        after_help = "Examples:\n  ecompass-cli record --simulate --duration 90 -o session.csv\n  ecompass-cli record --bus /dev/i2c-1 --duration 60 -o rotation.csv"
    )]
    Record(RecordArgs),
    /// Roll, pitch and heading for every row of a sample file (CSV to stdout).
    #[command(
        after_help = "Example:\n  ecompass-cli heading -c calibration.json --input samples.csv > headings.csv\n\n\
Output columns: roll_deg,pitch_deg,heading_deg,status (status is `ok` or a reason such as\n\
`acceleration`, `near_vertical`, `field_strength`, `dip`, `no_horizontal_field`).\n\
With --skip-bad-rows every unreadable row keeps its place, empty, with the status\n\
`bad_row:not_a_number` (text or an empty cell), `bad_row:not_finite` (NaN, inf, 1e999),\n\
`bad_row:too_few_columns`, `bad_row:too_many_columns`, `bad_row:saturated` (a raw count at\n\
the sensor's full scale or overflow marker) or `bad_row:bad_position` (a label not 1-6)."
    )]
    Heading(HeadingArgs),
    /// Plots of a calibration against its data: projections, |M|, coverage, residuals (SVG).
    #[command(
        after_help = "Example:\n  ecompass-cli report -c calibration.json --mag rotation.csv --accel positions.csv -o report.svg"
    )]
    Report(ReportArgs),
    /// Write a calibration as Rust source, a C header or JSON.
    #[command(
        after_help = "Examples:\n  ecompass-cli export -c calibration.json --format rust > src/calibration.rs\n  \
ecompass-cli export -c calibration.json --format c --float f32 > calibration.h"
    )]
    Export(ExportArgs),
}

/// Options for reading sample files.
#[derive(Debug, Args, Clone)]
pub struct InputArgs {
    /// Chip-to-body axis map applied to both sensors' columns, e.g. `+y+x-z`.
    #[arg(long, value_name = "MAP", allow_hyphen_values = true)]
    pub(crate) axes: Option<String>,
    /// Accelerometer axis map (overrides --axes; may be mirrored, e.g. `-x+y+z`).
    #[arg(long, value_name = "MAP", allow_hyphen_values = true)]
    pub(crate) accel_axes: Option<String>,
    /// Magnetometer axis map (overrides --axes; may be mirrored: the fit's dip says which is
    /// right, and `fit` names the map that makes it constant).
    #[arg(long, value_name = "MAP", allow_hyphen_values = true)]
    pub(crate) mag_axes: Option<String>,
    /// Multiply accelerometer columns by this factor to get g.
    #[arg(long, value_name = "FACTOR")]
    pub(crate) accel_scale: Option<f64>,
    /// Multiply magnetometer columns by this factor to get µT.
    #[arg(long, value_name = "FACTOR")]
    pub(crate) mag_scale: Option<f64>,
    /// Skip unreadable rows (a cell that is not a finite number, a wrong field count, a
    /// saturated count, a bad position label) instead of refusing the file; `heading` keeps
    /// their place with the status `bad_row:REASON`.
    #[arg(long)]
    pub(crate) skip_bad_rows: bool,
}

impl InputArgs {
    /// How to read a sample file with these options; `require_mag` for a magnetometer file.
    pub fn read_options(&self, require_mag: bool) -> ReadOptions {
        ReadOptions {
            accel_scale: self.accel_scale,
            mag_scale: self.mag_scale,
            require_mag,
            skip_bad_rows: self.skip_bad_rows,
        }
    }

    /// The axis maps when any axis option was given.
    pub fn explicit_axes(&self) -> CliResult<Option<(AxisMap, AxisMap)>> {
        let given = self.axes.is_some() || self.accel_axes.is_some() || self.mag_axes.is_some();
        given.then(|| self.axes()).transpose()
    }

    /// The (accelerometer, magnetometer) axis maps.
    pub fn axes(&self) -> CliResult<(AxisMap, AxisMap)> {
        let parse = |text: &str, mirrored: bool, what: &str| {
            let parsed = if mirrored {
                AxisMap::parse_mirrored(text)
            } else {
                AxisMap::parse(text)
            };
            parsed.map_err(|e| cli_err!(Usage, "{what} {text:?}: {e}"))
        };
        let both = match &self.axes {
            Some(text) => parse(text, true, "--axes")?,
            None => AxisMap::IDENTITY,
        };
        let accel = match &self.accel_axes {
            Some(text) => parse(text, true, "--accel-axes")?,
            None => both,
        };
        let mag = match &self.mag_axes {
            // Mirrored maps too: a magnetometer die whose frame is left-handed relative to
            // the accelerometer's needs one; the dip consistency of the fit decides.
            Some(text) => parse(text, true, "--mag-axes")?,
            None => both,
        };
        Ok((accel, mag))
    }
}

/// Options of `heading`.
#[derive(Debug, Args)]
pub struct HeadingArgs {
    /// Calibration file.
    #[arg(short, long, value_name = "FILE")]
    pub(crate) calibration: PathBuf,
    /// Sample file (CSV with ax,ay,az,mx,my,mz); without it, read live.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["simulate", "bus"])]
    pub(crate) input: Option<PathBuf>,
    /// Live from the simulated chip (the virtual user turns the device about).
    #[arg(long)]
    pub(crate) simulate: bool,
    /// Live from this Linux I2C bus (default /dev/i2c-1 when neither --input nor --simulate).
    #[arg(long, value_name = "DEV")]
    pub(crate) bus: Option<PathBuf>,
    /// Live output rate, Hz (the sensor runs at 50 Hz).
    #[arg(long, default_value_t = 5.0)]
    pub(crate) rate: f64,
    /// Live: stop after this many output rows (default: run until interrupted; 50 simulated).
    #[arg(long)]
    pub(crate) count: Option<u64>,
    /// Declination in degrees (east positive): report true heading. Wins over --location.
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub(crate) declination: Option<f64>,
    #[command(flatten)]
    pub(crate) input_args: InputArgs,
    #[command(flatten)]
    pub(crate) location: LocationArgs,
}

/// Where and when: the World Magnetic Model gives declination, field strength and dip.
#[derive(Debug, Args, Clone)]
pub struct LocationArgs {
    /// Where the data are taken: `LAT,LON[,ALT_M]` (degrees, negative south/west; metres).
    #[arg(long, value_name = "LAT,LON[,ALT_M]", allow_hyphen_values = true)]
    pub(crate) location: Option<Location>,
    /// The date, `YYYY-MM-DD` (default: today, UTC).
    #[arg(long, value_name = "DATE")]
    pub(crate) date: Option<String>,
    /// Keep a calibration whose field strength or dip disagrees with the model's.
    #[arg(long)]
    pub(crate) accept_field_mismatch: bool,
}

impl LocationArgs {
    /// The model's field at the location and date, when a location was given.
    pub fn model(&self) -> CliResult<Option<FieldModel>> {
        let Some(location) = self.location else {
            if self.date.is_some() {
                return Err(cli_err!(Usage, "--date needs --location"));
            }
            return Ok(None);
        };
        let date =
            crate::date::Date::parse_or_today(self.date.as_deref()).map_err(LocationError::from)?;
        let model = crate::location::model_at(&location, date)?;
        if let Some(warning) = model.warning() {
            crate::output::note(&format!("warning: {warning}"));
        }
        Ok(Some(model))
    }
}

/// Options of `fit`.
#[derive(Debug, Args)]
pub struct FitArgs {
    /// Accelerometer file: six positions (`position` column) or a continuous recording.
    #[arg(long, value_name = "FILE")]
    pub(crate) accel: Option<PathBuf>,
    /// Magnetometer file: a rotation through many orientations (its accelerometer columns serve
    /// the misalignment step; a magnetometer-only log, `mx,my,mz` or Magneto's headerless
    /// `x y z`, gives hard and soft iron alone).
    #[arg(long, value_name = "FILE")]
    pub(crate) mag: PathBuf,
    /// Take the accelerometer calibration from this file instead of fitting it.
    #[arg(long, value_name = "FILE", conflicts_with = "accel")]
    pub(crate) accel_from: Option<PathBuf>,
    /// Output calibration file.
    #[arg(short, long, value_name = "FILE")]
    pub(crate) output: PathBuf,
    /// Expected field strength in µT (e.g. from a magnetic map), compared with the fit.
    #[arg(long, value_name = "UT")]
    pub(crate) field_ut: Option<f64>,
    /// Print the quality report as JSON instead of text.
    #[arg(long)]
    pub(crate) json: bool,
    /// Every row of --mag is one static shot (survey style; automatic for files under 200 rows
    /// with a `run` column, or whose orientation turns 10° or more from row to row with no `t`
    /// column or times a second or more apart).
    #[arg(long)]
    pub(crate) shots: bool,
    /// When the dip is inconsistent and exactly one other magnetometer axis map makes it
    /// constant (a wrong sign or swap, mirrored maps included), refit with that map.
    #[arg(long)]
    pub(crate) auto_axes: bool,
    #[command(flatten)]
    pub(crate) input_args: InputArgs,
    #[command(flatten)]
    pub(crate) location: LocationArgs,
}

/// Options of `report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Calibration file.
    #[arg(short, long, value_name = "FILE")]
    pub(crate) calibration: PathBuf,
    /// Magnetometer file (the rotation).
    #[arg(long, value_name = "FILE")]
    pub(crate) mag: PathBuf,
    /// Accelerometer file with `position` labels (residual per position).
    #[arg(long, value_name = "FILE")]
    pub(crate) accel: Option<PathBuf>,
    /// Output SVG (or a folder: `report.svg` inside it).
    #[arg(short, long, value_name = "FILE", default_value = "report.svg")]
    pub(crate) output: PathBuf,
    #[command(flatten)]
    pub(crate) input_args: InputArgs,
}

/// Options of `export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Calibration file.
    #[arg(short, long, value_name = "FILE")]
    pub(crate) calibration: PathBuf,
    /// Output format.
    #[arg(long, value_enum, default_value = "rust")]
    pub(crate) format: ExportFormat,
    /// Float type of the constants.
    #[arg(long, value_enum, default_value = "f32")]
    pub(crate) float: FloatType,
    /// Write to this file (atomically) instead of stdout.
    #[arg(short, long, value_name = "FILE")]
    pub(crate) output: Option<PathBuf>,
}

/// Options of `calibrate`.
#[derive(Debug, Args)]
pub struct CalibrateArgs {
    #[command(flatten)]
    pub(crate) source: SourceArgs,
    /// Output calibration file.
    #[arg(short, long, value_name = "FILE", default_value = "calibration.json")]
    pub(crate) output: PathBuf,
    /// Where to save the raw samples of the run (default: next to the output, NAME-samples.csv).
    #[arg(long, value_name = "FILE")]
    pub(crate) samples: Option<PathBuf>,
    /// Samples captured in each position (10-10000).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u16).range(10..=10_000))]
    pub(crate) samples_per_position: u16,
    /// Expected field strength in µT, compared with the fit.
    #[arg(long, value_name = "UT")]
    pub(crate) field_ut: Option<f64>,
    /// Print the quality report as JSON instead of text.
    #[arg(long)]
    pub(crate) json: bool,
    /// No progress bars or live map, even on a terminal (plain lines, for logs and scripts).
    #[arg(long)]
    pub(crate) plain: bool,
    /// Roll runs after the rotation (0-4): nose on a fixed mark, rolled through a whole turn;
    /// they align the body x axis when the faces are not square to the board.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u8).range(0..=4))]
    pub(crate) roll_runs: u8,
    /// With --simulate: play the scripted user at the sensor's real rate (to watch the guide).
    #[arg(long, requires = "simulate")]
    pub(crate) realtime: bool,
    #[command(flatten)]
    pub(crate) location: LocationArgs,
}

/// Options of `record`.
#[derive(Debug, Args)]
pub struct RecordArgs {
    #[command(flatten)]
    pub(crate) source: SourceArgs,
    /// Seconds to record (at most 40000, the most rows `fit` reads at 50 Hz).
    #[arg(long, default_value_t = 60.0)]
    pub(crate) duration: f64,
    /// Output CSV (raw counts in body axes: t,ax,ay,az,mx,my,mz).
    #[arg(short, long, value_name = "FILE")]
    pub(crate) output: PathBuf,
}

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
            cli_err!(Usage, "--axes {text:?}: {e}")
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
}

/// Output formats of `export`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ExportFormat {
    /// Rust source: `pub const CALIBRATION: Calibration<f32>` (or f64).
    Rust,
    /// A C header with `static const` arrays.
    C,
    /// The calibration JSON, normalised.
    Json,
}

/// Float type of the exported constants.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FloatType {
    /// 32-bit (`f32` / `float`).
    F32,
    /// 64-bit (`f64` / `double`).
    F64,
}
