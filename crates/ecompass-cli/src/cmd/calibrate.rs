//! `calibrate`: the guided procedure ([`crate::procedure`]) on a live source, then the fit;
//! the raw samples of the run are saved as CSV so `fit` can redo it offline.

use crate::args::CalibrateArgs;
use crate::cli_err;
use crate::error::{CliError, CliResult};
use crate::live::LiveSource;
use crate::procedure::{capture, say, Procedure};
use crate::source::{Source, ROLL_STOPS};
use ecompass_core::AxisMap;
use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// The samples file next to the calibration: `calibration.json` → `calibration-samples.csv`.
fn samples_path(output: &std::path::Path) -> std::path::PathBuf {
    let stem = output
        .file_stem()
        .map_or("calibration".into(), |s| s.to_string_lossy().into_owned());
    output.with_file_name(format!("{stem}-samples.csv"))
}

/// Runs `calibrate`. Ctrl-C stops the capture: the samples so far are saved, no calibration is
/// written, and the error asks for exit code 130.
pub fn run(args: &CalibrateArgs) -> CliResult<()> {
    let stop = crate::signals::stop_flag();
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    run_with(args, None, &mut out, stop)
}

/// Runs `calibrate` on `source` (default: the one the arguments name), writing the dialogue to
/// `out`; `stop` ends the capture as Ctrl-C does.
pub fn run_with(
    args: &CalibrateArgs,
    source: Option<LiveSource>,
    out: &mut dyn Write,
    stop: Arc<AtomicBool>,
) -> CliResult<()> {
    use crate::samples::{Recording, Scales};
    if let Some(samples) = &args.samples {
        crate::atomic::refuse_samples_at_output(samples, &args.output)?;
    }
    let axes = args.source.axes()?;
    // Checked before the procedure, so a bad --location or --date does not waste a capture.
    let model = args.location.model()?;
    let mut source = match source {
        Some(source) => source,
        None => LiveSource::open(&args.source)?,
    };
    let settings = crate::fitting::FitSettings {
        axes: (AxisMap::IDENTITY, AxisMap::IDENTITY),
        accel_given: None,
        field_ut: args.field_ut,
        sensor: Some(source.describe()),
        model,
        accept_mismatch: args.location.accept_field_mismatch,
        shots: false,
        auto_axes: false,
    };
    // The fit is in physical units (g, µT): the capture's calibrator is fed scaled readings.
    let physical = Scales {
        accel_to_g: Some(1.0),
        mag_to_ut: Some(1.0),
    };
    let fit_options = crate::fitting::session_options_at(source.rate_hz(), &physical, &settings);
    let interactive = !args.plain && std::io::IsTerminal::is_terminal(&std::io::stdout());
    let procedure = Procedure {
        samples_per_position: usize::from(args.samples_per_position),
        target_coverage: 0.85,
        max_rotation: Duration::from_secs(180),
        max_wait: Duration::from_secs(60),
        axes,
        interactive,
        stop: stop.clone(),
        pace: args
            .realtime
            .then(|| Duration::from_secs_f64(1.0 / source.rate_hz())),
        roll_runs: usize::from(args.roll_runs),
        roll_stops: ROLL_STOPS,
        fit_options,
    };
    // The dialogue never fails; a failure to show it is checked before the calibration is written.
    let mut out = crate::output::Dialogue::new(out);
    say(
        &mut out,
        &format!(
            "Calibrating {} (axes: accelerometer {}, magnetometer {}).",
            source.describe(),
            axes.0,
            axes.1
        ),
    );
    let captured = capture(&mut source, &procedure, &mut out);
    let samples_file = args
        .samples
        .clone()
        .unwrap_or_else(|| samples_path(&args.output));
    let (capture, failure) = match captured {
        // Ctrl-C after the last sample still means: no calibration.
        Ok(c) if stop.load(Ordering::SeqCst) => (c, Some(CliError::interrupted())),
        Ok(c) => (c, None),
        Err((e, c)) => (c, Some(e)),
    };
    let dropped = source.dropped();
    let mut bytes = Vec::new();
    crate::samples::write_samples(&mut bytes, &capture.rows)?;
    if let Err(e) = crate::atomic::write_atomic(&samples_file, &bytes, false) {
        return Err(match failure {
            Some(f) => e.add_hint(&format!(
                "the capture had stopped: {}; no calibration was written",
                f.message
            )),
            None => e.add_hint("no calibration was written"),
        });
    }
    say(
        &mut out,
        &format!(
            "\nSaved {} raw samples to {} ({dropped} reads failed on the bus and were retried).",
            capture.rows.len(),
            samples_file.display()
        ),
    );
    if let Some(e) = failure {
        return Err(e.add_hint(&format!(
            "the {} samples captured were saved to {}; no calibration was written",
            capture.rows.len(),
            samples_file.display()
        )));
    }
    say(&mut out, "\nStep 3 of 3: fit.");
    // Fit in physical units (g, µT), then fold the sensor scales back so the calibration takes
    // raw counts, as firmware reads them. The rows are scaled for what needs the whole
    // recording (its units, a fit as shots).
    let (accel_scale, mag_scale) = source.scales();
    let scaled: Vec<crate::samples::Row> = capture
        .rows
        .iter()
        .map(|row| {
            let mut row = row.clone();
            row.accel = [0, 1, 2].map(|i| row.accel[i] * accel_scale[i]);
            row.mag = row.mag.map(|m| [0, 1, 2].map(|i| m[i] * mag_scale[i]));
            row
        })
        .collect();
    let recording = Recording {
        rows: scaled,
        scales: physical,
        skipped: Vec::new(),
    };
    // The calibrator the capture fed (the rows are not pushed again); without one (a run name
    // that got no id), the fit of the rows says why.
    let outcome = match capture.calibrator {
        Some(mut calibrator) => {
            crate::fitting::fit_captured(&mut calibrator, &recording, &settings)?
        }
        None => crate::fitting::fit(Some(&recording), &recording, &settings)?,
    };
    let mut file = outcome.file.clone();
    // The body-axis counts were mapped by `axes`; record them for firmware.
    file.axes = Some(crate::calfile::AxesRecord {
        accel: axes.0.to_string(),
        mag: axes.1.to_string(),
    });
    // The samples file is saved in body axes: `heading --input` applies no map to it.
    file.input_axes = Some(crate::calfile::AxesRecord {
        accel: AxisMap::IDENTITY.to_string(),
        mag: AxisMap::IDENTITY.to_string(),
    });
    crate::fitting::fold_scales(&mut file, accel_scale, mag_scale);
    if let Some(quality) = file.quality.as_mut() {
        quality.failed_reads = Some(dropped);
    }
    if args.json {
        let _ = writeln!(
            out,
            "{}",
            serde_json::to_string_pretty(&file.quality).unwrap_or_default()
        );
    } else {
        let _ = write!(out, "{}", outcome.text);
    }
    if let Some(sim) = source.sim_mut() {
        let _ = write!(out, "{}", crate::simulate::evaluate(sim, &file));
    }
    if !outcome.accepted {
        return Err(cli_err!(Refused, "the calibration is not trustworthy; nothing was written to {}", args.output.display())
            .hint("see the reasons above; redo the rotation covering more orientations, away from steel and magnets"));
    }
    if stop.load(Ordering::SeqCst) {
        return Err(CliError::interrupted().hint(format!(
            "the samples were saved to {}; no calibration was written",
            samples_file.display()
        )));
    }
    if let Some(e) = out.failure() {
        return Err(e.add_hint(&format!(
            "the report could not be shown; the samples were saved to {}; no calibration was written",
            samples_file.display()
        )));
    }
    crate::calfile::write(&args.output, &file)?;
    say(&mut out, &format!("Wrote {}.", args.output.display()));
    Ok(())
}
