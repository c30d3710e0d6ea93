//! Argument parsing and dispatch.

use crate::error::CliResult;
use crate::export::{ExportFormat, FloatType};
use crate::samples::{read_samples, ReadOptions};
use crate::{calfile, cli_err, export, heading};
use clap::{Args, Parser, Subcommand};
use ecompass_core::AxisMap;
use std::ffi::OsString;
use std::path::PathBuf;

/// Tilt-compensated electronic compass: calibrate, fit, heading, export.
#[derive(Debug, Parser)]
#[command(name = "ecompass-cli", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Guided live calibration: six positions, a rotation, then the fit (simulated or on a bus).
    #[command(
        after_help = "Examples:\n  ecompass-cli calibrate --simulate\n  ecompass-cli calibrate --bus /dev/i2c-1 -o calibration.json\n\n\
Writes the calibration JSON (atomically; an existing file is kept as NAME.bak) and the raw\n\
samples of the run as CSV (NAME-samples.csv) so `fit` can redo the fit offline."
    )]
    Calibrate(crate::calibrate::CalibrateArgs),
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
    Record(crate::record::RecordArgs),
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
pub(crate) struct InputArgs {
    /// Chip-to-body axis map applied to both sensors' columns, e.g. `+y+x-z`.
    #[arg(long, value_name = "MAP", allow_hyphen_values = true)]
    axes: Option<String>,
    /// Accelerometer axis map (overrides --axes; may be mirrored, e.g. `-x+y+z`).
    #[arg(long, value_name = "MAP", allow_hyphen_values = true)]
    accel_axes: Option<String>,
    /// Magnetometer axis map (overrides --axes; may be mirrored: the fit's dip says which is
    /// right, and `fit` names the map that makes it constant).
    #[arg(long, value_name = "MAP", allow_hyphen_values = true)]
    mag_axes: Option<String>,
    /// Multiply accelerometer columns by this factor to get g.
    #[arg(long, value_name = "FACTOR")]
    accel_scale: Option<f64>,
    /// Multiply magnetometer columns by this factor to get µT.
    #[arg(long, value_name = "FACTOR")]
    mag_scale: Option<f64>,
    /// Skip unreadable rows (a cell that is not a finite number, a wrong field count, a
    /// saturated count, a bad position label) instead of refusing the file; `heading` keeps
    /// their place with the status `bad_row:REASON`.
    #[arg(long)]
    skip_bad_rows: bool,
}

impl InputArgs {
    pub(crate) fn read_options(&self, require_mag: bool) -> ReadOptions {
        ReadOptions {
            accel_scale: self.accel_scale,
            mag_scale: self.mag_scale,
            require_mag,
            skip_bad_rows: self.skip_bad_rows,
        }
    }

    /// The axis maps when any axis option was given.
    pub(crate) fn explicit_axes(&self) -> CliResult<Option<(AxisMap, AxisMap)>> {
        let given = self.axes.is_some() || self.accel_axes.is_some() || self.mag_axes.is_some();
        given.then(|| self.axes()).transpose()
    }

    /// The (accelerometer, magnetometer) axis maps.
    pub(crate) fn axes(&self) -> CliResult<(AxisMap, AxisMap)> {
        let parse = |text: &str, mirrored: bool, what: &str| {
            let parsed = if mirrored {
                AxisMap::parse_mirrored(text)
            } else {
                AxisMap::parse(text)
            };
            parsed.map_err(|e| cli_err!("{what} {text:?}: {e}"))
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

#[derive(Debug, Args)]
struct HeadingArgs {
    /// Calibration file.
    #[arg(short, long, value_name = "FILE")]
    calibration: PathBuf,
    /// Sample file (CSV with ax,ay,az,mx,my,mz); without it, read live.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["simulate", "bus"])]
    input: Option<PathBuf>,
    /// Live from the simulated chip (the virtual user turns the device about).
    #[arg(long)]
    simulate: bool,
    /// Live from this Linux I2C bus (default /dev/i2c-1 when neither --input nor --simulate).
    #[arg(long, value_name = "DEV")]
    bus: Option<PathBuf>,
    /// Live output rate, Hz (the sensor runs at 50 Hz).
    #[arg(long, default_value_t = 5.0)]
    rate: f64,
    /// Live: stop after this many output rows (default: run until interrupted; 50 simulated).
    #[arg(long)]
    count: Option<u64>,
    /// Declination in degrees (east positive): report true heading. Wins over --location.
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    declination: Option<f64>,
    #[command(flatten)]
    input_args: InputArgs,
    #[command(flatten)]
    location: LocationArgs,
}

/// Where and when: the World Magnetic Model gives declination, field strength and dip.
#[derive(Debug, Args, Clone)]
pub(crate) struct LocationArgs {
    /// Where the data are taken: `LAT,LON[,ALT_M]` (degrees, negative south/west; metres).
    #[arg(long, value_name = "LAT,LON[,ALT_M]", allow_hyphen_values = true)]
    pub location: Option<crate::location::Location>,
    /// The date, `YYYY-MM-DD` (default: today, UTC).
    #[arg(long, value_name = "DATE")]
    pub date: Option<String>,
    /// Keep a calibration whose field strength or dip disagrees with the model's.
    #[arg(long)]
    pub accept_field_mismatch: bool,
}

impl LocationArgs {
    /// The model's field at the location and date, when a location was given.
    pub(crate) fn model(&self) -> CliResult<Option<crate::location::FieldModel>> {
        let Some(location) = self.location else {
            if self.date.is_some() {
                return Err(cli_err!("--date needs --location"));
            }
            return Ok(None);
        };
        let date = crate::date::Date::parse_or_today(self.date.as_deref())
            .map_err(crate::location::LocationError::from)?;
        let model = crate::location::model_at(&location, date)?;
        if let Some(warning) = model.warning() {
            crate::output::note(&format!("warning: {warning}"));
        }
        Ok(Some(model))
    }
}

#[derive(Debug, Args)]
struct FitArgs {
    /// Accelerometer file: six positions (`position` column) or a continuous recording.
    #[arg(long, value_name = "FILE")]
    accel: Option<PathBuf>,
    /// Magnetometer file: a rotation through many orientations (its accelerometer columns serve
    /// the misalignment step).
    #[arg(long, value_name = "FILE")]
    mag: PathBuf,
    /// Take the accelerometer calibration from this file instead of fitting it.
    #[arg(long, value_name = "FILE", conflicts_with = "accel")]
    accel_from: Option<PathBuf>,
    /// Output calibration file.
    #[arg(short, long, value_name = "FILE")]
    output: PathBuf,
    /// Expected field strength in µT (e.g. from a magnetic map), compared with the fit.
    #[arg(long, value_name = "UT")]
    field_ut: Option<f64>,
    /// Print the quality report as JSON instead of text.
    #[arg(long)]
    json: bool,
    /// Every row of --mag is one static shot (survey style; automatic for files under 200 rows
    /// with a `run` column).
    #[arg(long)]
    shots: bool,
    /// When the dip is inconsistent and exactly one other magnetometer axis map makes it
    /// constant (a wrong sign or swap, mirrored maps included), refit with that map.
    #[arg(long)]
    auto_axes: bool,
    #[command(flatten)]
    input_args: InputArgs,
    #[command(flatten)]
    location: LocationArgs,
}

#[derive(Debug, Args)]
struct ReportArgs {
    /// Calibration file.
    #[arg(short, long, value_name = "FILE")]
    calibration: PathBuf,
    /// Magnetometer file (the rotation).
    #[arg(long, value_name = "FILE")]
    mag: PathBuf,
    /// Accelerometer file with `position` labels (residual per position).
    #[arg(long, value_name = "FILE")]
    accel: Option<PathBuf>,
    /// Output SVG (or a folder: `report.svg` inside it).
    #[arg(short, long, value_name = "FILE", default_value = "report.svg")]
    output: PathBuf,
    #[command(flatten)]
    input_args: InputArgs,
}

#[derive(Debug, Args)]
struct ExportArgs {
    /// Calibration file.
    #[arg(short, long, value_name = "FILE")]
    calibration: PathBuf,
    /// Output format.
    #[arg(long, value_enum, default_value = "rust")]
    format: ExportFormat,
    /// Float type of the constants.
    #[arg(long, value_enum, default_value = "f32")]
    float: FloatType,
    /// Write to this file (atomically) instead of stdout.
    #[arg(short, long, value_name = "FILE")]
    output: Option<PathBuf>,
}

/// Runs the command line `args` (program name first); returns the process exit code.
///
/// Errors are printed to stderr with their hint; the exit code is 2 for usage errors, 130 after
/// Ctrl-C, and 1 for everything else.
pub fn run<I, T>(args: I) -> i32
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            return match e.print() {
                // `--help > /dev/full`: the help was not shown.
                Err(io) if io.kind() != std::io::ErrorKind::BrokenPipe && !e.use_stderr() => 1,
                _ if e.use_stderr() => 2,
                _ => 0,
            };
        }
    };
    match dispatch(cli) {
        Ok(()) => 0,
        // A closed pipe (`| head`) ends the output; it is not an error.
        Err(e) if e.closed_output => 0,
        Err(e) => {
            crate::output::note(&format!("error: {e}"));
            // 130 after Ctrl-C, as shells report an interrupted command.
            e.exit_code.unwrap_or(1)
        }
    }
}

fn dispatch(cli: Cli) -> CliResult<()> {
    match cli.command {
        Command::Calibrate(args) => crate::calibrate::run(&args),
        Command::Fit(args) => run_fit(&args),
        Command::Record(args) => crate::record::run(&args),
        Command::Heading(args) => run_heading(&args),
        Command::Export(args) => run_export(&args),
        Command::Report(args) => run_report(&args),
    }
}

fn run_fit(args: &FitArgs) -> CliResult<()> {
    let axes = args.input_args.axes()?;
    let mag = read_samples(&args.mag, &args.input_args.read_options(true))?;
    let accel = match &args.accel {
        Some(path) => Some(read_samples(path, &args.input_args.read_options(false))?),
        None => None,
    };
    let accel_given = match &args.accel_from {
        Some(path) => Some(calfile::read(path)?.accel),
        None if args.accel.is_none() => {
            crate::output::note(
                "note: no --accel file: the accelerometer is taken as calibrated (readings in g)",
            );
            None
        }
        None => None,
    };
    let settings = crate::fitting::FitSettings {
        axes,
        accel_given,
        field_ut: args.field_ut,
        sensor: None,
        model: args.location.model()?,
        accept_mismatch: args.location.accept_field_mismatch,
        shots: args.shots,
        auto_axes: args.auto_axes,
    };
    let outcome = crate::fitting::fit(accel.as_ref(), &mag, &settings)?;
    if args.json {
        let json =
            serde_json::to_string_pretty(&outcome.file.quality).map_err(|e| cli_err!("{e}"))?;
        crate::output::report(&format!("{json}\n"))?;
    } else {
        crate::output::report(&outcome.text)?;
    }
    if !outcome.accepted {
        return Err(cli_err!(
            "the data do not give a trustworthy calibration; nothing was written"
        )
        .hint("see the reasons above; repeat the recording covering more orientations, away from steel and magnets"));
    }
    calfile::write(&args.output, &outcome.file)?;
    crate::output::note(&format!("wrote {}", args.output.display()));
    Ok(())
}

fn run_heading(args: &HeadingArgs) -> CliResult<()> {
    let file = calfile::read(&args.calibration)?;
    let declination = match (args.declination, args.location.model()?) {
        (Some(d), _) => Some(d),
        (None, Some(model)) => {
            crate::output::note(&format!(
                "{} declination at {} on {}: {:+.2}° (true heading = magnetic + declination)",
                model.model, model.location, model.date, model.declination_deg
            ));
            Some(model.declination_deg)
        }
        (None, None) => None,
    };
    let compass = heading::compass_for(&file, declination);
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let result = match &args.input {
        Some(input) => {
            let axes = heading::input_axes(&file, args.input_args.explicit_axes()?)?;
            let recording = read_samples(input, &args.input_args.read_options(true))?;
            if !recording.skipped.is_empty() {
                let lines: Vec<u64> = recording.skipped.iter().map(|r| r.line).collect();
                crate::output::note(&format!(
                    "note: {} rows could not be read ({}); their status names why: {}",
                    lines.len(),
                    heading::lines_list(&lines),
                    heading::bad_row_statuses(&recording.skipped)
                ));
            }
            heading::write_headings(&mut out, &compass, &recording, axes)
        }
        None => {
            // The calibration's chip map (checked against explicit ones); else the board default.
            let axes = match (file.axes.as_ref(), args.input_args.explicit_axes()?) {
                (None, None) => None,
                (recorded, explicit) => {
                    Some(heading::agreed_axes(recorded, explicit)?.1.to_string())
                }
            };
            let source = crate::live::SourceArgs {
                simulate: args.simulate,
                bus: args.bus.clone(),
                chip: None,
                board: None,
                axes,
                scenario: crate::live::SimScenario::Clean,
                seed: 1,
            };
            let count = args.count.or(args.simulate.then_some(50));
            heading::live(&mut out, &compass, Some(&file), &source, args.rate, count)
        }
    };
    result
}

fn run_report(args: &ReportArgs) -> CliResult<()> {
    let file = calfile::read(&args.calibration)?;
    let inputs: Vec<&std::path::Path> = [
        Some(&args.calibration),
        Some(&args.mag),
        args.accel.as_ref(),
    ]
    .into_iter()
    .flatten()
    .map(PathBuf::as_path)
    .collect();
    calfile::refuse_same_file(&args.output, &inputs)?;
    let axes = args.input_args.axes()?;
    let mag = read_samples(&args.mag, &args.input_args.read_options(true))?;
    let accel = match &args.accel {
        Some(path) => Some(read_samples(path, &args.input_args.read_options(false))?),
        None => None,
    };
    let summary = crate::report::render_report(&file, &mag, accel.as_ref(), axes, &args.output)?;
    crate::output::note(&summary.to_string());
    Ok(())
}

fn run_export(args: &ExportArgs) -> CliResult<()> {
    let file = calfile::read(&args.calibration)?;
    if let Some(path) = &args.output {
        calfile::refuse_same_file(path, &[&args.calibration])?;
    }
    let text = export::render(&file, args.format, args.float).map_err(|m| {
        cli_err!("{} cannot be exported: {m}", args.calibration.display())
            .hint("export with --float f64, or check the calibration")
    })?;
    match &args.output {
        Some(path) => calfile::write_atomic(path, text.as_bytes(), false),
        None => crate::output::stdout(&text),
    }
}
