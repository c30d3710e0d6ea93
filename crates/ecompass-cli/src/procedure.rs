//! The guided, live capture of `calibrate` on any [`Source`] with its [`Actor`]:
//!
//! 1. Six positions (seed Table 1): for each, which face goes down; the capture starts by
//!    itself once the device is still, shows its progress, and checks the orientation seen.
//! 2. Rotation: a live map of the field directions covered; ends when coverage suffices, on
//!    Enter, or after a time limit.
//! 3. Optional roll runs of [`crate::source::ROLL_STOPS`] stops each.
//!
//! The fit and the files are `calibrate`'s ([`crate::cmd::calibrate`]).

use crate::cli_err;
use crate::error::{CliError, CliResult};
use crate::fitting::{session_calibrator, RunNames, SessionCalibrator};
use crate::guide;
use crate::samples::Row;
use crate::source::{Actor, Source, Step};
use ecompass_core::fit::coverage::Coverage;
use ecompass_core::fit::session::{Progress, SessionOptions, Stage};
use ecompass_core::fit::still::{StillConfig, StillDetector};
use ecompass_core::fit::Position;
use ecompass_core::{AxisMap, Vector3};
use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How the procedure runs.
#[derive(Debug, Clone)]
pub struct Procedure {
    /// Samples captured per position once still.
    pub samples_per_position: usize,
    /// Coverage fraction of the field directions that ends the rotation step.
    pub target_coverage: f64,
    /// Longest rotation step.
    pub max_rotation: Duration,
    /// Longest wait for the device to be still in a position.
    pub max_wait: Duration,
    /// Chip-to-body axis maps (accelerometer, magnetometer).
    pub axes: (AxisMap, AxisMap),
    /// Whether a person is watching a terminal (progress bars, Enter ends the rotation).
    pub interactive: bool,
    /// Set (by Ctrl-C) to stop the capture: it ends with [`CliError::interrupted`] and the
    /// samples so far.
    pub stop: Arc<AtomicBool>,
    /// Wait this long per sample (a simulated chip played at its real rate).
    pub pace: Option<Duration>,
    /// Roll runs to take after the rotation (0: none), each of `roll_stops` stops.
    pub roll_runs: usize,
    /// Stops per roll run.
    pub roll_stops: usize,
    /// The options of the session fit (`crate::fitting::session_options`): the capture feeds
    /// a calibrator made with them as it goes, shows its progress and hands it to the fit.
    pub fit_options: SessionOptions<f64>,
}

/// What the capture collected.
#[derive(Debug, Default, Clone)]
pub struct Capture {
    /// Every sample of the run, body axes, raw counts; `position` set on the captured blocks.
    pub rows: Vec<Row>,
    /// Positions captured, in order.
    pub positions: Vec<Position>,
    /// Field-direction coverage reached in the rotation step.
    pub coverage: f64,
    /// The calibrator fed every row, in order, with its labels, in physical units (g, µT: the
    /// source's scales applied), the accelerometer to be fitted; `None` when a run name could
    /// not be given an id (the fit reports it from the rows).
    pub calibrator: Option<Box<SessionCalibrator>>,
}

/// The calibrator fed as the capture goes: rows are pushed once final (a position's or a roll
/// stop's samples once labelled, a rotation's at once), so the calibrator sees what the fit of
/// the saved rows would.
struct Feed {
    calibrator: Box<SessionCalibrator>,
    scales: ([f64; 3], [f64; 3]),
    fed: usize,
    runs: RunNames,
}

impl Feed {
    /// Pushes `rows[self.fed..]`; on a run-naming error the calibrator is dropped.
    fn settle(feed: &mut Option<Feed>, rows: &[Row]) {
        let Some(f) = feed.as_mut() else { return };
        let (sa, sm) = f.scales;
        for row in &rows[f.fed.min(rows.len())..] {
            let Ok(run) = f.runs.run_of(row) else {
                *feed = None;
                return;
            };
            let accel = Vector3::from([0, 1, 2].map(|i| row.accel[i] * sa[i]));
            let mag = Vector3::from([0, 1, 2].map(|i| row.mag.map_or(f64::NAN, |m| m[i] * sm[i])));
            let position = row.position.and_then(Position::from_number);
            f.calibrator
                .push_recorded(&(ecompass_core::fit::Sample { accel, mag }, position, run));
        }
        f.fed = rows.len();
    }
}

/// The calibrator's progress as one line of the dialogue: stage, coverage, what is missing.
fn progress_line(progress: &Progress<f64>) -> String {
    let stage = match progress.stage {
        Stage::Starting => "starting",
        Stage::Collecting => "collecting",
        Stage::Ready => "ready",
    };
    format!(
        "  calibrator: {stage}, field directions {:.0} %, {} still poses, {} blocks kept; \
         missing: {}",
        progress.coverage * 100.0,
        progress.still_segments,
        progress.kept,
        progress.missing
    )
}

struct Recorder<'a, S: Source + ?Sized> {
    source: &'a mut S,
    pace: Option<Duration>,
    axes: (AxisMap, AxisMap),
    rows: Vec<Row>,
    index: u64,
    rate: f64,
    stop: Arc<AtomicBool>,
    feed: Option<Feed>,
}

impl<S: Source + ?Sized> Recorder<'_, S> {
    /// Feeds the calibrator the rows that are final.
    fn settle(&mut self) {
        Feed::settle(&mut self.feed, &self.rows);
    }

    /// The calibrator's progress line, when it is fed.
    fn progress_line(&self) -> Option<String> {
        self.feed
            .as_ref()
            .map(|f| progress_line(&f.calibrator.progress()))
    }

    fn next(&mut self) -> CliResult<(Vector3<f64>, Vector3<f64>)> {
        if self.stop.load(Ordering::SeqCst) {
            return Err(CliError::interrupted());
        }
        if let Some(pace) = self.pace {
            std::thread::sleep(pace);
        }
        let raw = self.source.next_sample()?;
        let a = self.axes.0.apply_array(&raw.accel).map(f64::from);
        let m = self.axes.1.apply_array(&raw.mag).map(f64::from);
        self.index += 1;
        self.rows.push(Row {
            line: self.index + 1,
            t: Some(self.index as f64 / self.rate),
            accel: a,
            mag: Some(m),
            position: None,
            run: None,
        });
        Ok((Vector3::from(a), Vector3::from(m)))
    }
}

/// Writes a line of the dialogue and flushes it; a failure is the writer's to keep.
pub(crate) fn say(out: &mut dyn Write, text: &str) {
    let _ = writeln!(out, "{text}");
    let _ = out.flush();
}

/// Runs steps 1 and 2. On a capture error the samples so far are returned with the error.
pub fn capture<S: Source + Actor + ?Sized>(
    source: &mut S,
    procedure: &Procedure,
    out: &mut dyn Write,
) -> Result<Capture, (CliError, Capture)> {
    let rate = source.rate_hz();
    let feed = Feed {
        calibrator: session_calibrator(procedure.fit_options, None),
        scales: source.scales(),
        fed: 0,
        runs: RunNames::default(),
    };
    let mut recorder = Recorder {
        source,
        pace: procedure.pace,
        axes: procedure.axes,
        rows: Vec::new(),
        index: 0,
        rate,
        stop: procedure.stop.clone(),
        feed: Some(feed),
    };
    let mut captured: Vec<Position> = Vec::new();
    let result = (|| -> CliResult<f64> {
        say(
            out,
            "Step 1 of 3: six positions (seed Table 1). Hold each still; capture starts by itself.",
        );
        let mut queue: Vec<Position> = Position::ALL.to_vec();
        let mut attempts = 0;
        while let Some(&asked) = queue.first() {
            attempts += 1;
            if attempts > 24 {
                return Err(cli_err!(
                    Device,
                    "the six positions could not be captured after {attempts} attempts"
                ));
            }
            say(
                out,
                &format!(
                    "\n  Position {} of 6: {}\n{}",
                    captured.len() + 1,
                    asked.description(),
                    guide::drawing(asked)
                ),
            );
            recorder.source.act(Step::Position(asked));
            let block = capture_still_block(&mut recorder, procedure, out)?;
            let Some((seen, cos)) = Position::nearest(&block.0) else {
                say(out, "  no acceleration measured; try again");
                continue;
            };
            if cos < 25f64.to_radians().cos() {
                say(
                    out,
                    &format!(
                        "  the device is {:.0}° off any face; put it flat on the asked face",
                        cos.acos().to_degrees()
                    ),
                );
                continue;
            }
            let accepted = if seen == asked {
                say(
                    out,
                    &format!("  ✓ {} captured ({} samples)", seen.description(), block.1),
                );
                Some(seen)
            } else if queue.contains(&seen) {
                say(
                    out,
                    &format!(
                        "  seen {} instead of {}: accepted, the order does not matter",
                        seen.description(),
                        asked.description()
                    ),
                );
                Some(seen)
            } else {
                say(
                    out,
                    &format!(
                        "  seen {} again (already captured); please turn it to {}",
                        seen.description(),
                        asked.description()
                    ),
                );
                None
            };
            if let Some(position) = accepted {
                let start = recorder.rows.len() - block.1;
                for row in &mut recorder.rows[start..] {
                    row.position = Some(position.number());
                }
                captured.push(position);
                queue.retain(|p| *p != position);
            }
            recorder.settle();
            if let Some(line) = recorder.progress_line() {
                say(out, &line);
            }
        }
        say(out, "\nStep 2 of 3: rotate the device slowly through every orientation (all faces up and down, all headings).");
        if procedure.interactive {
            say(out, "  Press Enter to finish early.");
        }
        recorder.source.act(Step::Rotate);
        let coverage = rotation_step(&mut recorder, procedure, out);
        recorder.source.act(Step::Stop);
        let coverage = coverage?;
        for run in 0..procedure.roll_runs {
            roll_run(&mut recorder, procedure, run, out)?;
        }
        Ok(coverage)
    })();
    recorder.settle();
    let rows = std::mem::take(&mut recorder.rows);
    let calibrator = recorder.feed.take().map(|f| f.calibrator);
    match result {
        Ok(coverage) => Ok(Capture {
            rows,
            positions: captured,
            coverage,
            calibrator,
        }),
        Err(e) => Err((
            e,
            Capture {
                rows,
                positions: captured,
                coverage: 0.0,
                calibrator,
            },
        )),
    }
}

/// An optional roll run: the nose points at one fixed target while the device is rolled about
/// it and held still at each stop; the stops' samples get the run label `rollN`, which the fit
/// uses to align the body x axis (see `ecompass_core::fit::alignment`).
fn roll_run<S: Source + Actor + ?Sized>(
    recorder: &mut Recorder<'_, S>,
    procedure: &Procedure,
    run: usize,
    out: &mut dyn Write,
) -> CliResult<()> {
    say(
        out,
        &format!(
            "\nRoll run {} of {}: point the nose at a fixed mark (a corner, a spot on the wall){}, \
             then roll the device about its nose in steps, holding still at each of {} stops \
             over a whole turn. Keep the nose on the mark.",
            run + 1,
            procedure.roll_runs,
            if run > 0 { ", a different one than before" } else { "" },
            procedure.roll_stops
        ),
    );
    recorder.source.act(Step::RollRun { index: run as u8 });
    let label = format!("roll{}", run + 1);
    let per_stop = (procedure.samples_per_position / 2).max(10);
    let block = Procedure {
        samples_per_position: per_stop,
        ..procedure.clone()
    };
    for stop in 0..procedure.roll_stops {
        let (_, n) = capture_still_block(recorder, &block, out)?;
        let start = recorder.rows.len() - n;
        for row in &mut recorder.rows[start..] {
            row.run = Some(label.clone());
        }
        say(
            out,
            &format!("  stop {} of {} captured", stop + 1, procedure.roll_stops),
        );
    }
    recorder.settle();
    if let Some(line) = recorder.progress_line() {
        say(out, &line);
    }
    recorder.source.act(Step::Stop);
    Ok(())
}

/// Waits for stillness, then captures `samples_per_position` still samples; restarts if the
/// device moves. Returns the mean accelerometer and the number of samples in the block (the
/// last rows of the recorder).
fn capture_still_block<S: Source + Actor + ?Sized>(
    recorder: &mut Recorder<'_, S>,
    procedure: &Procedure,
    out: &mut dyn Write,
) -> CliResult<(Vector3<f64>, usize)> {
    let config = StillConfig::<f64>::for_rate(recorder.rate);
    let mut detector: StillDetector<f64> = StillDetector::new(config);
    let started = Instant::now();
    let mut waited = 0usize;
    let mut announced = false;
    let budget = (procedure.max_wait.as_secs_f64() * recorder.rate) as usize;
    loop {
        let (a, m) = recorder.next()?;
        detector.push(&a, &m);
        waited += 1;
        if detector.window().is_some_and(|w| w.still) {
            break;
        }
        if !announced && waited as f64 > recorder.rate {
            say(out, "  waiting for the device to be still...");
            announced = true;
        }
        if waited > budget || started.elapsed() > procedure.max_wait + Duration::from_secs(5) {
            return Err(cli_err!(
                Device,
                "the device did not keep still for {:.0} s",
                procedure.max_wait.as_secs_f64()
            )
            .hint("rest it on a table in the asked position"));
        }
    }
    let n = procedure.samples_per_position;
    let bar = progress(n as u64, procedure.interactive);
    let mut sum = Vector3::zeros();
    let mut taken = 0;
    while taken < n {
        let (a, m) = recorder.next()?;
        detector.push(&a, &m);
        if !detector.window().is_some_and(|w| w.still) {
            say(out, "  the device moved: hold it still, capture restarts");
            bar.set_position(0);
            sum = Vector3::zeros();
            taken = 0;
            // Wait for stillness again.
            let mut waited = 0usize;
            while !detector.window().is_some_and(|w| w.still) {
                let (a, m) = recorder.next()?;
                detector.push(&a, &m);
                waited += 1;
                if waited > budget {
                    return Err(cli_err!(Device, "the device did not keep still"));
                }
            }
            continue;
        }
        sum += a;
        taken += 1;
        bar.set_position(taken as u64);
    }
    bar.finish_and_clear();
    Ok((sum / n as f64, n))
}

fn progress(len: u64, interactive: bool) -> indicatif::ProgressBar {
    if !interactive {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(len);
    if let Ok(style) = indicatif::ProgressStyle::with_template("  capturing [{bar:30}] {pos}/{len}")
    {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}

/// The rotation step: samples until the coverage of field directions reaches the target,
/// Enter is pressed, the scripted user stops, or the time limit passes.
fn rotation_step<S: Source + Actor + ?Sized>(
    recorder: &mut Recorder<'_, S>,
    procedure: &Procedure,
    out: &mut dyn Write,
) -> CliResult<f64> {
    let enter = procedure.interactive.then(spawn_enter_listener);
    let started = Instant::now();
    let max_samples = (procedure.max_rotation.as_secs_f64() * recorder.rate) as usize;
    // A running centre of the raw field (mid-range of each axis) is enough to see directions.
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    let mut recent: Vec<Vector3<f64>> = Vec::new();
    let mut coverage = Coverage::<f64>::new();
    let mut n = 0usize;
    let mut last_draw = Instant::now();
    // Lines of the live status last drawn (a status line, the calibrator's, the map).
    let mut drawn: Option<usize> = None;
    let mut last_report = 0usize;
    loop {
        let (_, m) = recorder.next()?;
        recorder.settle();
        n += 1;
        lo = lo.inf(&m);
        hi = hi.sup(&m);
        recent.push(m);
        // Recompute the map from all rotation samples every second (the centre moves early on).
        if n.is_multiple_of(recorder.rate.max(1.0) as usize) {
            let centre = (lo + hi) / 2.0;
            coverage = Coverage::new();
            for v in &recent {
                coverage.add(&(v - centre));
            }
        }
        let fraction: f64 = coverage.fraction();
        let done_coverage =
            fraction >= procedure.target_coverage && n as f64 >= 10.0 * recorder.rate;
        let pressed = enter.as_ref().is_some_and(|rx| rx.try_recv().is_ok());
        let idle = recorder.source.idle();
        if procedure.interactive && last_draw.elapsed() > Duration::from_millis(500) {
            let progress = recorder.progress_line();
            if let Some(lines) = drawn {
                // Back over the previous status lines and map (7 lines), then redraw.
                let _ = write!(out, "\x1b[{lines}A\x1b[J");
            }
            drawn = Some(8 + usize::from(progress.is_some()));
            say(
                out,
                &format!("  {} samples, coverage {:.0} %", n, fraction * 100.0),
            );
            if let Some(line) = progress {
                say(out, &line);
            }
            let _ = write!(out, "{}", guide::coverage_map(&coverage));
            last_draw = Instant::now();
        } else if !procedure.interactive && n - last_report >= 10 * recorder.rate as usize {
            say(
                out,
                &format!(
                    "  {:>5} samples, field-direction coverage {:.0} %",
                    n,
                    fraction * 100.0
                ),
            );
            if let Some(line) = recorder.progress_line() {
                say(out, &line);
            }
            last_report = n;
        }
        if done_coverage
            || pressed
            || idle
            || n >= max_samples
            || started.elapsed() > procedure.max_rotation
        {
            say(
                out,
                &format!(
                    "  rotation done: {} samples, coverage {:.0} % (missing: {})",
                    n,
                    fraction * 100.0,
                    guide::missing_regions(&coverage)
                ),
            );
            if let Some(line) = recorder.progress_line() {
                say(out, &line);
            }
            // The final map stays on screen (the live one, if any, was drawn above the status).
            if !(procedure.interactive && drawn.is_some()) {
                let _ = write!(out, "{}", guide::coverage_map(&coverage));
            }
            return Ok(fraction);
        }
    }
}

fn spawn_enter_listener() -> std::sync::mpsc::Receiver<()> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut line = String::new();
        if std::io::stdin().read_line(&mut line).is_ok() {
            let _ = tx.send(());
        }
    });
    rx
}
