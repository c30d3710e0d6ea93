//! Drives ecompass-core's calibration fits from sample files or a live capture, and turns the
//! result into a calibration file and a quality report.

mod stream;

pub use stream::{fit_file, AccelSource, StreamFit, HEAD_ROWS};

use crate::calfile::{AxesRecord, CalibrationFile};
use crate::cli_err;
use crate::error::CliResult;
use crate::location::{compare_fitted, Comparison, FieldModel, Fitted, Judgement, Thresholds};
use crate::quality::Quality;
use crate::samples::{Recording, Row, Scales};
use ecompass_core::fit::alignment::{Run, RunKind, MAX_RUNS};
use ecompass_core::fit::axis_search::{rank_mag_axes, AxisCandidate};
use ecompass_core::fit::session::{
    calibrate_shots, Acceptance, Calibrator, Problem, Report, SessionOptions, Shot, ShotOptions,
};
use ecompass_core::fit::verdict::Expected;
use ecompass_core::fit::{Position, Sample, Source};
use ecompass_core::{AccelCalibration, AxisMap, MagCalibration, Matrix3, Vector3};

/// What a fit needs besides the data.
#[derive(Debug, Clone)]
pub struct FitSettings {
    /// Chip-to-body axis maps (accelerometer, magnetometer) applied to the rows.
    pub axes: (AxisMap, AxisMap),
    /// Take the accelerometer as calibrated by this model instead of fitting it.
    pub accel_given: Option<AccelCalibration<f64>>,
    /// The expected field strength in µT (e.g. from a map), to compare with the fit.
    pub field_ut: Option<f64>,
    /// Sensor name to record.
    pub sensor: Option<String>,
    /// The World Magnetic Model's field where and when the data were taken: the verdict's
    /// expected field, and the comparison's.
    pub model: Option<FieldModel>,
    /// Keep a calibration that disagrees with the model beyond the refusal thresholds (the
    /// mismatch is a limitation instead), or whose field or accelerometer offset is implausible.
    pub accept_mismatch: bool,
    /// Treat every row of the magnetometer file as one static shot (survey style), not as a
    /// continuous recording.
    pub shots: bool,
    /// When the dip is inconsistent and exactly one other magnetometer axis map makes it
    /// constant, refit with that map instead of only naming it.
    pub auto_axes: bool,
}

/// Blocks the CLI's session [`Calibrator`] keeps: 4096 (about 400 KiB in f64, on the heap).
///
/// The one place this capacity is set: `fit`, `calibrate` (its fit and its live progress) and
/// magnetometer-only logs all use [`SessionCalibrator`]. The core's default of 256 is sized for
/// a microcontroller; on a host 4096 costs nothing and keeps the fit within noise of the batch
/// `ecompass_core::fit::session::calibrate` on every scenario of the core's accuracy benchmark
/// (at 256 continuous rotations lose accuracy).
pub const CALIBRATOR_CAPACITY: usize = 4096;

/// The session calibrator of the CLI: f64, [`CALIBRATOR_CAPACITY`] blocks.
pub type SessionCalibrator = Calibrator<f64, CALIBRATOR_CAPACITY>;

/// A [`SessionCalibrator`] on the heap (it is too large for a thread's stack to hold copies
/// of), fitting the accelerometer or taking it as `given`.
pub fn session_calibrator(
    options: SessionOptions<f64>,
    given: Option<AccelCalibration<f64>>,
) -> Box<SessionCalibrator> {
    Box::new(match given {
        Some(accel) => SessionCalibrator::with_accel(options, accel),
        None => SessionCalibrator::new(options),
    })
}

/// One row as a core sample in body axes, with its Table 1 label (a missing magnetometer
/// reading is NaN: the calibrator takes its accelerometer for the positions and nothing else).
fn recorded(row: &Row, axes: (AxisMap, AxisMap)) -> (Sample<f64>, Option<Position>) {
    let accel = axes.0.apply(&Vector3::from(row.accel));
    let mag = row.mag.map_or(Vector3::repeat(f64::NAN), |m| {
        axes.1.apply(&Vector3::from(m))
    });
    (
        Sample { accel, mag },
        row.position.and_then(Position::from_number),
    )
}

/// A refused session of fewer rows than this may be a shot file: the refusal names `--shots`.
pub const FEW_ROWS: usize = 1000;

/// Rows with fewer than this many samples and a `run` column are taken as static shots.
pub const SHOTS_AUTO_MAX_ROWS: usize = 200;

/// The runs of a recording: rows with the same non-empty `run` value form one run; a value
/// starting with `level` (any case) is a turn about body z on a level surface, any other a
/// roll about body x while pointing at one target.
pub fn runs_of(rows: &[Row]) -> CliResult<Vec<Option<Run>>> {
    let mut names = RunNames::default();
    rows.iter().map(|row| names.run_of(row)).collect()
}

/// The runs named so far, in the order they first appear (their ids).
#[derive(Debug, Default, Clone)]
pub struct RunNames {
    names: Vec<String>,
}

impl RunNames {
    /// The run of `row` ([`runs_of`]'s rule), naming a new one when its value is new.
    pub fn run_of(&mut self, row: &Row) -> CliResult<Option<Run>> {
        let Some(name) = row.run.as_deref() else {
            return Ok(None);
        };
        let id = match self.names.iter().position(|n| n == name) {
            Some(i) => i,
            None => {
                if self.names.len() >= MAX_RUNS {
                    return Err(cli_err!(
                        Input,
                        "line {}: more than {MAX_RUNS} runs (run {name:?})",
                        row.line
                    ));
                }
                self.names.push(name.to_owned());
                self.names.len() - 1
            }
        };
        let kind = if name.to_ascii_lowercase().starts_with("level") {
            RunKind::Level
        } else {
            RunKind::Roll
        };
        Ok(Some(Run { id: id as u8, kind }))
    }
}

/// A finished fit: the file to write, the core's report, and its text.
#[derive(Debug, Clone)]
pub struct FitOutcome {
    /// The calibration file (not yet written).
    pub file: CalibrationFile,
    /// The core's full report (`None` for a fit of static shots).
    pub report: Option<Report<f64>>,
    /// The quality report as text.
    pub text: String,
    /// `true` when the verdict accepts the calibration.
    pub accepted: bool,
    /// When the verdict refused the dip spread or the axes' disagreement: the fitted
    /// accelerometer and the unit-sphere magnetometer calibration the axis search scores the
    /// other magnetometer maps with (sessions and shots alike).
    pub axes_suspect: Option<(AccelCalibration<f64>, MagCalibration<f64>)>,
    /// Whether the accelerometer was fitted from the data (shots, or an `--accel` file), so
    /// that its offset is a measurement that can be judged.
    pub accel_fitted: bool,
    /// The samples the axis search scores the other magnetometer maps on: a session's kept
    /// blocks ([`Calibrator::kept`], at most [`CALIBRATOR_CAPACITY`]), or the shots.
    pub kept: Vec<Sample<f64>>,
}

/// Rows as core samples in body axes, with their Table 1 labels (`recorded` for each row).
pub fn to_samples(rows: &[Row], axes: (AxisMap, AxisMap)) -> Vec<(Sample<f64>, Option<Position>)> {
    rows.iter().map(|row| recorded(row, axes)).collect()
}

/// The sample rate of a recording from its `t` column (median step), else 50 Hz.
pub fn rate_of(recording: &Recording) -> f64 {
    rate_of_steps(&recording.rows)
}

/// [`rate_of`] of some rows.
fn rate_of_steps(rows: &[Row]) -> f64 {
    let mut steps: Vec<f64> = rows
        .windows(2)
        .filter_map(|w| Some(w[1].t? - w[0].t?))
        .filter(|d| d.is_finite() && *d > 0.0)
        .collect();
    if steps.is_empty() {
        return 50.0;
    }
    steps.sort_by(f64::total_cmp);
    let median = steps[steps.len() / 2];
    (1.0 / median).clamp(1.0, 10_000.0)
}

/// Fits the calibration: the accelerometer from `accel` (or `settings.accel_given`), the
/// magnetometer (and the misalignment, from its accelerometer columns) from `mag`.
pub fn fit(
    accel: Option<&Recording>,
    mag: &Recording,
    settings: &FitSettings,
) -> CliResult<FitOutcome> {
    let result = fit_with_axes(accel, mag, settings)?;
    conclude(result, &mag.scales, settings, Some((accel, mag)))
}

/// `calibrate`'s fit: `calibrator` was fed every row of `mag` during the capture, in order,
/// with its labels ([`session_calibrator`] with `settings`' options, the accelerometer fitted),
/// so the rows are not pushed again. `mag` is kept for what needs the whole recording: a
/// capture that [`fit`] would take as static shots is fitted as such, and its units and
/// scales.
pub fn fit_captured(
    calibrator: &mut SessionCalibrator,
    mag: &Recording,
    settings: &FitSettings,
) -> CliResult<FitOutcome> {
    if settings.accel_given.is_some() || settings.auto_axes || takes_shots(mag, settings)? {
        return fit(Some(mag), mag, settings);
    }
    let result = finish_session(calibrator, &mag.scales, mag.rows.len(), settings, true)?;
    conclude(result, &mag.scales, settings, Some((Some(mag), mag)))
}

/// The options of a session fit of `mag` under `settings` (as [`fit`] makes them).
pub fn session_options(mag: &Recording, settings: &FitSettings) -> SessionOptions<f64> {
    session_options_at(rate_of(mag), &mag.scales, settings)
}

/// [`session_options`] for a recording at `rate_hz` in the units `scales` state (a capture
/// not yet taken).
pub fn session_options_at(
    rate_hz: f64,
    scales: &Scales,
    settings: &FitSettings,
) -> SessionOptions<f64> {
    SessionOptions {
        acceptance: acceptance(settings),
        expected: expected(settings, scales),
        ..SessionOptions::for_rate(rate_hz)
    }
}

/// The recordings a fit came from (the accelerometer's, the magnetometer's), for a refit
/// under another axis map.
type Refit<'a> = (Option<&'a Recording>, &'a Recording);

/// The checks after the core's verdict, and the axis suggestion (or, with `--auto-axes` and
/// the recordings in `refit`, the refit with the suggested map, which pushes the rows again
/// under the new map). `scales`: the magnetometer recording's.
fn conclude(
    mut result: FitOutcome,
    scales: &Scales,
    settings: &FitSettings,
    refit: Option<Refit<'_>>,
) -> CliResult<FitOutcome> {
    in_microtesla(&mut result.file, scales);
    refuse_implausible_accel_offset(&mut result, settings);
    refuse_implausible_field(&mut result, scales, settings);
    if result.accepted {
        return Ok(result);
    }
    let Some((accel_cal, unit)) = result.axes_suspect.as_ref() else {
        return Ok(result);
    };
    let found = match axis_finding(accel_cal, unit, &result.kept) {
        AxisFinding::Map(found) => found,
        AxisFinding::NoneBetter(best) => {
            // A wrong map would have one that makes the dip constant: the cause is elsewhere.
            result.text.push_str(&format!(
                "hint: no magnetometer axis map makes the dip constant (the most constant, \
                 {}, leaves {:.2}° RMS): the axis map is likely right, and a magnet or steel \
                 near some of the samples, or a field that changed while recording, the \
                 likelier cause\n",
                settings.axes.1.then(best.map),
                best.spread.to_degrees()
            ));
            return Ok(result);
        }
        AxisFinding::Unknown => {
            result.text.push_str(&format!(
                "hint: the dip spread or the sensors' disagreement may point at a wrong axis \
                 map: {CHECK_AXES}\n"
            ));
            return Ok(result);
        }
    };
    let map = settings.axes.1.then(found.map);
    let found_text = format!(
        "the dip is constant to {:.2}° RMS with the magnetometer axis map {map} (now {}): \
         the axis map is likely wrong",
        found.spread.to_degrees(),
        settings.axes.1
    );
    if let (true, Some((accel, mag))) = (settings.auto_axes, refit) {
        let mut again = settings.clone();
        again.axes.1 = map;
        again.auto_axes = false;
        let mut refit = fit_with_axes(accel, mag, &again)?;
        refit.text = format!(
            "--auto-axes: {found_text}; refitted with --mag-axes={map}\n{}",
            refit.text
        );
        return Ok(refit);
    }
    result.text.push_str(&format!(
        "{found_text}: rerun with --mag-axes={map} (or --auto-axes); otherwise {CHECK_AXES}\n"
    ));
    if let Some(q) = result.file.quality.as_mut() {
        q.suggested_mag_axes = Some(map.to_string());
    }
    Ok(result)
}

/// What to check when the verdict's refusals point at a wrong axis map (the core's texts name
/// no flags).
const CHECK_AXES: &str = "check --axes, --accel-axes and --mag-axes against the board";

/// The verdict's acceptance thresholds: the core's, with the refusal of a mismatch with the
/// model lifted (a limitation instead) by `--accept-field-mismatch`.
fn acceptance(settings: &FitSettings) -> Acceptance<f64> {
    let mut acceptance = Acceptance::default();
    if settings.accept_mismatch {
        acceptance.max_reference_dip = f64::INFINITY;
        acceptance.max_reference_field = f64::INFINITY;
    }
    acceptance
}

/// The verdict's expected field from the model: its dip, and its strength in the
/// magnetometer's input unit when the recording's unit is known.
fn expected(settings: &FitSettings, scales: &Scales) -> Option<Expected<f64>> {
    let model = settings.model.as_ref()?;
    let to_ut = scales.mag_to_ut.filter(|k| k.is_finite() && *k > 0.0);
    Some(Expected {
        dip: model.inclination_deg.to_radians(),
        field: to_ut.map(|k| model.total_ut / k),
    })
}

/// The comparison with the model (when one was given and the dip was measured), its text added
/// to `text`, with the refusal when the verdict refused the mismatch.
fn compare_with_model(
    report: &Report<f64>,
    settings: &FitSettings,
    field_ut: Option<f64>,
    text: &mut String,
) -> Option<Comparison> {
    let model = settings.model.as_ref()?;
    report.calibration.reference?;
    let q = &report.quality;
    let comparison = compare_fitted(
        model,
        &Fitted {
            dip_deg: q.dip.to_degrees(),
            dip_spread_deg: Some(q.dip_spread.to_degrees()),
            field_ut,
        },
        &Thresholds::default(),
        Judgement::of(&report.verdict),
    );
    text.push_str(&format!("{comparison}\n"));
    if let Some(e) = comparison.refusal() {
        text.push_str(&format!("verdict: REFUSED by the model comparison: {e}\n"));
    } else if settings.accept_mismatch && comparison.verdict == Judgement::Limitation {
        text.push_str(
            "kept: with --accept-field-mismatch a disagreement with the model is a limitation\n",
        );
    }
    Some(comparison)
}

/// A file whose magnetometer unit is known is calibrated to µT: the calibration's output and
/// its reference field are scaled from the file's unit, so the file's `"field_unit": "uT"`
/// holds for both (a field read from gauss columns is stored as 47.55, not 0.4755).
fn in_microtesla(file: &mut CalibrationFile, scales: &Scales) {
    let Some(k) = scales
        .mag_to_ut
        .filter(|k| *k != 1.0 && k.is_finite() && *k > 0.0)
    else {
        return;
    };
    file.mag = MagCalibration::from_parts(&(file.mag.matrix() * k), &file.mag.offset());
    file.field = file.field.map(|f| f * k);
}

/// Earth's field at the surface, µT: 22-67 µT anywhere (the World Magnetic Model's range),
/// widened for local anomalies and indoor steel.
const PLAUSIBLE_FIELD_UT: core::ops::RangeInclusive<f64> = 15.0..=100.0;

/// The magnetometer units a file may mistakenly carry, as (name, column suffix, µT per unit).
const FIELD_UNITS: [(&str, &str, f64); 4] = [
    ("gauss", "gauss", 100.0),
    ("milligauss", "mG", 0.1),
    ("µT", "uT", 1.0),
    ("nT", "nT", 1e-3),
];

/// A fitted field outside what Earth gives, in the unit the file states, is refused (unless
/// `--accept-field-mismatch`), naming the unit the numbers look like.
fn refuse_implausible_field(result: &mut FitOutcome, scales: &Scales, settings: &FitSettings) {
    let (Some(field), Some("uT")) = (result.file.field, result.file.field_unit.as_deref()) else {
        return;
    };
    if PLAUSIBLE_FIELD_UT.contains(&field) {
        return;
    }
    // The numbers as they are in the file: which unit would make them Earth's field?
    // `field` is in µT already (see `in_microtesla`); the numbers in the file are this much.
    let value = field / scales.mag_to_ut.unwrap_or(1.0);
    let likely = FIELD_UNITS
        .iter()
        .find(|(_, _, k)| (22.0..=67.0).contains(&(value * k)))
        .map_or(String::new(), |(name, suffix, k)| {
            format!(
                "; the numbers look like {name} ({:.1} µT): label the columns mx_{suffix}, my_{suffix}, mz_{suffix}",
                value * k
            )
        });
    let text = format!(
        "the field is {field:.4} µT in the unit the file states; Earth's field is 22-67 µT at the surface{likely}"
    );
    refuse_after_fit(result, settings, text, |q| &mut q.unit_refusal);
}

/// Largest zero-g offset, g, a fitted accelerometer may need: MEMS accelerometers' datasheets
/// give at most about ±0.15 g (LSM303AGR ±90 mg, MPU-6050 ±80 mg, ADXL345 ±150 mg on z); a
/// magnetometer's hard iron, as a fraction of the field, is often larger (0.2-1.5 in the
/// simulator's devices, 1.3 in `tests/data/ck-explorer`).
pub const MAX_ACCEL_OFFSET_G: f64 = 0.25;

/// A fitted accelerometer whose offset is beyond [`MAX_ACCEL_OFFSET_G`] is refused (unless
/// `--accept-field-mismatch`): no accelerometer is that far off, and the likeliest cause is a
/// magnetometer read as the accelerometer (the columns swapped), which the dip cannot tell, as
/// it is the same angle either way round.
fn refuse_implausible_accel_offset(result: &mut FitOutcome, settings: &FitSettings) {
    if !result.accel_fitted {
        return;
    }
    let offset = result.file.accel.offset().norm();
    if !offset.is_finite() || offset <= MAX_ACCEL_OFFSET_G {
        return;
    }
    let text = format!(
        "the accelerometer needs an offset of {offset:.3} g to read 1 g, where an \
         accelerometer's zero-g offset is at most about 0.15 g (limit {MAX_ACCEL_OFFSET_G} g): \
         are the accelerometer and magnetometer columns swapped? (a magnetometer's hard iron \
         is often this large)"
    );
    refuse_after_fit(result, settings, text, |q| &mut q.accel_refusal);
}

/// A refusal by a check after the core's verdict: said in the report and recorded in the field
/// `slot` picks of the quality record; only a warning with `--accept-field-mismatch`.
fn refuse_after_fit(
    result: &mut FitOutcome,
    settings: &FitSettings,
    text: String,
    slot: impl FnOnce(&mut Quality) -> &mut Option<String>,
) {
    if settings.accept_mismatch {
        result.text.push_str(&format!(
            "warning: {text} (kept: --accept-field-mismatch)\n"
        ));
        return;
    }
    result.text.push_str(&format!("verdict: REFUSED: {text}\n"));
    result.accepted = false;
    if let Some(q) = result.file.quality.as_mut() {
        q.refuse();
        *slot(q) = Some(text);
    }
}

/// With no accelerometer calibration, the magnetometer file's accelerometer columns are taken
/// as calibrated, in g: a median |A| far from 1 g (raw counts, m/s² without a suffix) is an
/// error naming the likely unit, unless `--accept-field-mismatch`.
fn check_accel_unit(mag: &Recording, settings: &FitSettings) -> CliResult<()> {
    let mut norms = UnitNorms::default();
    for row in &mag.rows {
        norms.add(row, &mag.scales);
    }
    norms.check(settings)
}

/// The rows' |A| (in g, as taken) and |M| (in µT when the unit is known), for
/// [`check_accel_unit`]'s medians.
#[derive(Debug, Default)]
struct UnitNorms {
    accel: Vec<f64>,
    mag: Vec<f64>,
    /// A row labels a Table 1 position: the refusal names `--accel` with the same file.
    labelled: bool,
}

impl UnitNorms {
    fn add(&mut self, row: &Row, scales: &Scales) {
        self.labelled |= row.position.is_some();
        let a = Vector3::from(row.accel).norm() * scales.accel_to_g.unwrap_or(1.0);
        if a.is_finite() {
            self.accel.push(a);
        }
        if let Some(m) = row.mag {
            let m = Vector3::from(m).norm() * scales.mag_to_ut.unwrap_or(1.0);
            if m.is_finite() {
                self.mag.push(m);
            }
        }
    }

    /// [`check_accel_unit`] on the norms added.
    fn check(self, settings: &FitSettings) -> CliResult<()> {
        let (mut norms, mut mag_norms) = (self.accel, self.mag);
        if norms.is_empty() || settings.accept_mismatch {
            return Ok(());
        }
        norms.sort_by(f64::total_cmp);
        let median = norms[norms.len() / 2];
        if (0.8..=1.25).contains(&median) {
            return Ok(());
        }
        // The magnetometer columns' median |M| in g, were they the accelerometer's.
        mag_norms.sort_by(f64::total_cmp);
        accel_unit_error(median, &mag_norms, self.labelled)
    }
}

/// The error of accelerometer columns whose median |A| (`median`, taken as g) is not about
/// 1 g, naming the unit the numbers look like; `mag_norms` sorted. `labelled`: the file labels
/// Table 1 positions, so `--accel` with the same file would fit the accelerometer instead.
fn accel_unit_error(median: f64, mag_norms: &[f64], labelled: bool) -> CliResult<()> {
    let mag_median = mag_norms.get(mag_norms.len() / 2).copied();
    let swapped =
        (15.0..=100.0).contains(&median) && mag_median.is_some_and(|m| (0.8..=1.25).contains(&m));
    let likely = if swapped {
        "the field (µT) while the magnetometer columns read about 1: the accelerometer and \
         magnetometer columns are swapped: rename them"
    } else if (9.0..=10.6).contains(&median) {
        "m/s²: label the columns ax_mps2, ay_mps2, az_mps2"
    } else if (800.0..=1250.0).contains(&median) {
        "mg (or 1 mg/LSB counts): label the columns ax_mg, ay_mg, az_mg"
    } else {
        "raw counts: pass --accel-scale G_PER_COUNT, or fit the accelerometer with --accel FILE"
    };
    Err(cli_err!(
        Input,
        "the accelerometer columns read |A| = {median:.4} (median) taken as g, where a still \
         device reads 1 g: they are not in g"
    )
    .hint(format!(
        "the numbers look like {likely}; or --accept-field-mismatch to keep them{}",
        if labelled && !swapped {
            "; or, as the file labels the six positions, fit the accelerometer from them: \
             --accel with the same file as --mag"
        } else {
            ""
        }
    )))
}

/// What the magnetometer axis maps (relative to the current) say of a session refused for an
/// inconsistent dip or disagreeing axes.
enum AxisFinding {
    /// The one map that makes the dip constant: its spread within the acceptance limit, the
    /// next best at least three times as spread, and not the current map.
    Map(AxisCandidate<f64>),
    /// None does (the most constant given): not the map.
    NoneBetter(AxisCandidate<f64>),
    /// The maps could not be ranked (too few samples), or more than one would do.
    Unknown,
}

/// The [`AxisFinding`] of the samples under the unit calibration.
fn axis_finding(
    accel: &AccelCalibration<f64>,
    unit: &MagCalibration<f64>,
    samples: &[Sample<f64>],
) -> AxisFinding {
    let Some([best, second]) = rank_mag_axes(samples, accel, unit) else {
        return AxisFinding::Unknown;
    };
    let limit = SessionOptions::<f64>::default().acceptance.max_dip_spread;
    if best.spread > limit {
        AxisFinding::NoneBetter(best)
    } else if best.map != AxisMap::IDENTITY && second.spread >= 3.0 * best.spread {
        AxisFinding::Map(best)
    } else {
        AxisFinding::Unknown
    }
}

/// Whether a verdict's refusals point at a wrong axis map: the dip spread, or the axes'
/// disagreement (the refusal is printed with [`CHECK_AXES`]).
fn axes_suspect<'a>(mut refusals: impl Iterator<Item = &'a Problem<f64>>) -> bool {
    refusals.any(|p| matches!(p, Problem::DipSpread { .. } | Problem::AxesDisagree { .. }))
}

/// [`fit`] with the axis maps as given.
fn fit_with_axes(
    accel: Option<&Recording>,
    mag: &Recording,
    settings: &FitSettings,
) -> CliResult<FitOutcome> {
    check_rows_have_mag(&mag.rows)?;
    let runs = runs_of(&mag.rows)?;
    if shots_shape(mag, &runs, settings) {
        return fit_shots(mag, &runs, settings);
    }
    let options = session_options(mag, settings);
    let given = match (&settings.accel_given, accel) {
        (Some(given), _) => Some(*given),
        (None, Some(_)) => None,
        // No accelerometer fit: its readings are taken as calibrated, in the file's unit
        // (shots fit it themselves, above).
        (None, None) => {
            check_accel_unit(mag, settings)?;
            let to_g = mag.scales.accel_to_g.unwrap_or(1.0);
            Some(AccelCalibration::from_parts(
                &(Matrix3::identity() * to_g),
                &Vector3::zeros(),
            ))
        }
    };
    let accel_fitted = given.is_none();
    let mut calibrator = session_calibrator(options, given);
    // A separate accelerometer file goes in first: its labelled positions (or, unlabelled, its
    // still segments) fit the accelerometer; its magnetometer columns, when it has them, are
    // the same device's field and join the rotation's. The same file given twice (`calibrate`,
    // `fit --accel X --mag X`) is pushed once.
    if let Some(accel) = accel.filter(|a| given.is_none() && !same_recording(a, mag)) {
        for row in &accel.rows {
            calibrator.push_recorded(&recorded(row, settings.axes));
        }
    }
    // One pass over the rows, each pushed with its labels; the calibrator keeps at most
    // CALIBRATOR_CAPACITY blocks. With their runs: the core aligns the body axes to them.
    for (row, run) in mag.rows.iter().zip(runs) {
        let (sample, position) = recorded(row, settings.axes);
        calibrator.push_recorded(&(sample, position, run));
    }
    finish_session(
        &mut calibrator,
        &mag.scales,
        mag.rows.len(),
        settings,
        accel_fitted,
    )
}

/// A magnetometer file's rows must have magnetometer readings.
fn check_rows_have_mag(rows: &[Row]) -> CliResult<()> {
    if rows.iter().any(|r| r.mag.is_none()) {
        return Err(cli_err!(
            Input,
            "the magnetometer file has no mx,my,mz columns"
        ));
    }
    Ok(())
}

/// The calibration from a fed calibrator, as a [`FitOutcome`] (its kept blocks for the axis
/// search).
fn finish_session(
    calibrator: &mut SessionCalibrator,
    scales: &Scales,
    rows: usize,
    settings: &FitSettings,
    accel_fitted: bool,
) -> CliResult<FitOutcome> {
    let report = calibrator.finish().map_err(|e| {
        let error = cli_err!(Refused, "no calibration could be computed: {e}");
        if rows < FEW_ROWS {
            error.hint("if every row is one static shot (survey style), add --shots")
        } else {
            error
        }
    })?;
    let mut result = outcome(report, scales, settings);
    result.accel_fitted = accel_fitted;
    let interpolated = calibrator.interpolated();
    if interpolated * 10 >= calibrator.samples() && interpolated > 0 {
        result.text.push_str(&format!(
            "note: {interpolated} of {} samples repeated the magnetometer reading before them \
             (a magnetometer read more slowly than the accelerometer): their field was \
             interpolated to the next reading\n",
            calibrator.samples()
        ));
    }
    let mut kept = Vec::with_capacity(CALIBRATOR_CAPACITY);
    calibrator.kept().for_each(|s| kept.push(*s));
    result.kept = kept;
    Ok(result)
}

/// Whether `mag` is fitted as static shots: `--shots`, runs in fewer than
/// [`SHOTS_AUTO_MAX_ROWS`] rows, or a file that [`looks_like_shots`].
fn shots_shape(mag: &Recording, runs: &[Option<Run>], settings: &FitSettings) -> bool {
    let has_runs = runs.iter().any(Option::is_some);
    settings.shots
        || (has_runs && mag.rows.len() < SHOTS_AUTO_MAX_ROWS)
        || looks_like_shots(&mag.rows)
}

/// [`shots_shape`] of a whole recording.
fn takes_shots(mag: &Recording, settings: &FitSettings) -> CliResult<bool> {
    Ok(shots_shape(mag, &runs_of(&mag.rows)?, settings))
}

/// Whether two recordings are the same data (one file given as both `--accel` and `--mag`).
fn same_recording(a: &Recording, b: &Recording) -> bool {
    std::ptr::eq(a, b) || a.rows == b.rows
}

/// Fewest rows a shot file is recognised from.
const SHOTS_AUTO_MIN_ROWS: usize = 9;

/// Smallest median angle between consecutive rows' accelerometer directions for a file
/// without times to count as static shots: a continuous recording moves by a degree or two
/// between samples, a survey moves the instrument between shots.
const SHOTS_AUTO_MIN_STEP_DEG: f64 = 10.0;

/// Smallest median time between consecutive rows, seconds, for a file with times to count as
/// static shots: a sensor log runs at 1 Hz or more, a survey takes its shots seconds apart.
const SHOTS_AUTO_MIN_INTERVAL_S: f64 = 1.0;

/// A survey-style file recognised without `--shots`: few rows (`SHOTS_AUTO_MIN_ROWS` to
/// `SHOTS_AUTO_MAX_ROWS`), no `t` column or times at least `SHOTS_AUTO_MIN_INTERVAL_S` apart
/// (median), and the orientation changing a lot from row to row (median step at least
/// `SHOTS_AUTO_MIN_STEP_DEG`).
fn looks_like_shots(rows: &[Row]) -> bool {
    if !(SHOTS_AUTO_MIN_ROWS..SHOTS_AUTO_MAX_ROWS).contains(&rows.len()) {
        return false;
    }
    if rows.iter().any(|r| r.t.is_some()) {
        let mut intervals: Vec<f64> = rows
            .windows(2)
            .filter_map(|w| Some(w[1].t? - w[0].t?))
            .collect();
        if intervals.len() + 1 < rows.len() {
            return false;
        }
        intervals.sort_by(f64::total_cmp);
        // A NaN median (times not numbers) is no survey either.
        let median = intervals[intervals.len() / 2];
        if median.is_nan() || median < SHOTS_AUTO_MIN_INTERVAL_S {
            return false;
        }
    }
    let mut steps: Vec<f64> = rows
        .windows(2)
        .filter_map(|w| {
            let (a, b) = (Vector3::from(w[0].accel), Vector3::from(w[1].accel));
            let cos = a.dot(&b) / (a.norm() * b.norm());
            cos.is_finite()
                .then(|| cos.clamp(-1.0, 1.0).acos().to_degrees())
        })
        .collect();
    if steps.len() + 1 < SHOTS_AUTO_MIN_ROWS {
        return false;
    }
    steps.sort_by(f64::total_cmp);
    steps[steps.len() / 2] >= SHOTS_AUTO_MIN_STEP_DEG
}

/// A survey-style file: every row one static shot; some consecutive shots form runs.
fn fit_shots(
    mag: &Recording,
    runs: &[Option<Run>],
    settings: &FitSettings,
) -> CliResult<FitOutcome> {
    // The accelerometer is fitted from the shots, so raw counts are fine; but columns that
    // state a unit (or were scaled to g) must read about 1 g, as for a session.
    if mag.scales.accel_to_g.is_some() {
        check_accel_unit(mag, settings)?;
    }
    let shots: Vec<Shot<f64>> = to_samples(&mag.rows, settings.axes)
        .iter()
        .zip(runs)
        .map(|((s, _), run)| Shot {
            accel: s.accel,
            accel_std: Vector3::zeros(),
            mag: s.mag,
            count: 1,
            run: *run,
        })
        .collect();
    let options = ShotOptions {
        acceptance: acceptance(settings),
        expected: expected(settings, &mag.scales),
        ..ShotOptions::default()
    };
    let result = calibrate_shots(shots.as_slice(), &options).map_err(|e| {
        cli_err!(
            Refused,
            "no calibration could be computed from {} shots: {e}",
            shots.len()
        )
    })?;
    let mut file = CalibrationFile::new(result.calibration.accel, result.calibration.mag);
    if let Some(reference) = result.calibration.reference {
        file.field = Some(reference.field);
        file.dip_deg = Some(reference.dip.to_degrees());
    }
    file.field_unit = Some(if mag.scales.mag_to_ut.is_some() {
        "uT".into()
    } else {
        "raw".into()
    });
    file.axes = Some(AxesRecord {
        accel: settings.axes.0.to_string(),
        mag: settings.axes.1.to_string(),
    });
    let accepted = result.verdict.accepted();
    let mut text = format!("{} shots\n{result}", result.inputs);
    let field_ut = mag.scales.mag_to_ut.map(|s| result.quality.field * s);
    let comparison = compare_with_model(&result, settings, field_ut, &mut text);
    file.location = settings.model.clone();
    let mut quality = Quality::of_shots(&result, &text, field_ut);
    quality.model_comparison = comparison;
    file.quality = Some(quality);
    let suspect = axes_suspect(result.verdict.refusals()).then(|| {
        (
            result.calibration.accel,
            result.mag.fit.ellipsoid.mag_calibration(),
        )
    });
    Ok(FitOutcome {
        file,
        report: None,
        text,
        accepted,
        axes_suspect: suspect,
        accel_fitted: true,
        kept: to_samples(&mag.rows, settings.axes)
            .into_iter()
            .map(|(s, _)| s)
            .collect(),
    })
}

fn outcome(report: Report<f64>, scales: &Scales, settings: &FitSettings) -> FitOutcome {
    let q = report.quality;
    let mut file = CalibrationFile::new(report.calibration.accel, report.calibration.mag);
    let in_ut = scales.mag_to_ut;
    file.field = Some(q.field);
    file.field_unit = Some(if in_ut.is_some() {
        "uT".into()
    } else {
        "raw".into()
    });
    // No dip without gravity (a magnetometer-only file): none is stored or compared.
    let dip_known = report.calibration.reference.is_some();
    file.dip_deg = dip_known.then(|| q.dip.to_degrees());
    file.axes = Some(AxesRecord {
        accel: settings.axes.0.to_string(),
        mag: settings.axes.1.to_string(),
    });
    file.sensor = settings.sensor.clone();
    let field_ut = in_ut.map(|s| q.field * s);
    let mut quality = Quality::of_session(&report, field_ut, settings.field_ut);
    file.location = settings.model.clone();
    let mut text = report.to_string();
    if let Some(f) = field_ut {
        text.push_str(&format!("field strength {f:.2} µT"));
        if let Some(expected) = settings.field_ut {
            text.push_str(&format!(
                " ({:+.1} % from the expected {expected:.2} µT)",
                (f / expected - 1.0) * 100.0
            ));
        }
        text.push('\n');
    }
    quality.model_comparison = compare_with_model(&report, settings, field_ut, &mut text);
    file.quality = Some(quality);
    let suspect = axes_suspect(report.verdict.refusals()).then(|| {
        (
            report.calibration.accel,
            report.mag.fit.ellipsoid.mag_calibration(),
        )
    });
    FitOutcome {
        accepted: report.verdict.accepted(),
        file,
        report: Some(report),
        text,
        axes_suspect: suspect,
        accel_fitted: false,
        kept: Vec::new(),
    }
}

/// Folds per-axis sensor scales into a calibration fitted on scaled readings, so that it takes
/// raw counts: `A = P·diag(s)·R + P0`, `M = P·diag(s)·(R − P0/s)`.
pub fn fold_scales(file: &mut CalibrationFile, accel_scale: [f64; 3], mag_scale: [f64; 3]) {
    let sa = Matrix3::from_diagonal(&Vector3::from(accel_scale));
    let sm = Matrix3::from_diagonal(&Vector3::from(mag_scale));
    file.accel = AccelCalibration::from_parts(&(file.accel.matrix() * sa), &file.accel.offset());
    let offset = file.mag.offset().component_div(&Vector3::from(mag_scale));
    file.mag = MagCalibration::from_parts(&(file.mag.matrix() * sm), &offset);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folded_scales_give_the_same_vectors_from_counts() {
        let mut file = CalibrationFile::new(
            AccelCalibration::new(
                [[1.01, 0.01, 0.0], [0.0, 0.99, 0.02], [0.0, 0.0, 1.0]],
                [0.01, 0.02, -0.03],
            ),
            MagCalibration::new(
                [[1.1, 0.05, 0.0], [0.05, 0.9, 0.0], [0.0, 0.0, 1.0]],
                [20.0, -5.0, 3.0],
            ),
        );
        let original = file.clone();
        let (sa, sm) = ([0.001, 0.001, 0.001], [0.0909, 0.0909, 0.102]);
        fold_scales(&mut file, sa, sm);
        let counts = Vector3::new(123.0, -456.0, 789.0);
        let scaled = |s: [f64; 3]| counts.component_mul(&Vector3::from(s));
        assert!((file.accel.apply(&counts) - original.accel.apply(&scaled(sa))).norm() < 1e-12);
        assert!((file.mag.apply(&counts) - original.mag.apply(&scaled(sm))).norm() < 1e-9);
    }
}
