//! `fit` on a magnetometer file streamed in chunks as it is read ([`StreamFit`]): the rows go
//! into the session calibrator as they arrive, once each, and are not kept.
//!
//! What needs the whole file is decided from its head or gathered on the way: a file of fewer
//! than [`HEAD_ROWS`] rows is fitted exactly as [`fit`] fits it (it is kept whole, so shot files
//! and short sessions take the same path as ever); the sample rate is the median step of the
//! head's times; the accelerometer-unit check takes its medians over every row. `--shots` and
//! `--auto-axes` (which refits every row under another map) keep the whole file and call
//! [`fit`].

use super::{
    check_rows_have_mag, conclude, finish_session, fit, rate_of_steps, recorded, same_recording,
    session_calibrator, session_options_at, FitOutcome, FitSettings, RunNames, SessionCalibrator,
    UnitNorms,
};
use crate::cli_err;
use crate::error::CliResult;
use crate::samples::{
    note_if_headerless, stream_samples, ReadOptions, Recording, Row, Scales, Streamed,
};
use ecompass_core::{AccelCalibration, Matrix3, Vector3};
use std::path::Path;
use std::sync::mpsc::sync_channel;

/// Chunks of rows the reader may be ahead of the fit (about 0.5 MB each).
const CHUNKS_AHEAD: usize = 4;

/// `fit` of the magnetometer file at `path`, read under `options` on a thread of its own while
/// the calibrator takes its rows: the parsing and the fit overlap, and no row is kept (beyond
/// what [`StreamFit`] keeps whole). A read error is the one [`crate::samples::read_samples`]
/// gives; an error of the fit stops the reading.
pub fn fit_file(
    path: &Path,
    options: &ReadOptions,
    accel: AccelSource<'_>,
    settings: &FitSettings,
) -> CliResult<FitOutcome> {
    std::thread::scope(|scope| {
        let (chunks, arrivals) = sync_channel::<(Scales, Vec<Row>)>(CHUNKS_AHEAD);
        let reader = scope.spawn(move || {
            let mut first = true;
            stream_samples(path, options, &mut |scales, rows| {
                if std::mem::take(&mut first) {
                    note_if_headerless(path, &rows, options);
                }
                // The fit stopped (its error is the one reported).
                chunks
                    .send((scales, rows))
                    .map_err(|_| cli_err!(Input, "the fit stopped reading"))
            })
        });
        let mut fit = StreamFit::new(accel, settings);
        let mut failed = None;
        for (scales, rows) in arrivals.iter() {
            if let Err(e) = fit.push(scales, rows) {
                failed = Some(e);
                break;
            }
        }
        drop(arrivals);
        let read = reader
            .join()
            .map_err(|_| cli_err!(Input, "reading {} failed", path.display()))?;
        match failed {
            Some(e) => Err(e),
            None => fit.finish(read?),
        }
    })
}

/// Rows a streamed file is held back for before the session starts: more than any shot file
/// ([`super::SHOTS_AUTO_MAX_ROWS`]) and than a refusal's `--shots` hint considers
/// ([`super::FEW_ROWS`]); enough steps for the rate's median.
pub const HEAD_ROWS: usize = 1024;

/// Where the accelerometer calibration of a streamed fit comes from.
#[derive(Debug, Clone, Copy)]
pub enum AccelSource<'a> {
    /// A separate `--accel` file, read whole.
    File(&'a Recording),
    /// The magnetometer file itself (`--accel` and `--mag` name the same file).
    SameFile,
    /// No file: `settings.accel_given`, or the readings taken as calibrated.
    None,
}

/// A fit fed a magnetometer file chunk by chunk ([`push`](Self::push)), then
/// [`finish`](Self::finish)ed with what the reader saw.
#[derive(Debug)]
pub struct StreamFit<'a> {
    accel: AccelSource<'a>,
    settings: &'a FitSettings,
    state: State,
}

#[derive(Debug)]
enum State {
    /// The first rows, held back until [`HEAD_ROWS`] or the end.
    Head(Vec<Row>),
    /// Every row kept, for [`fit`].
    Whole(Vec<Row>),
    /// A session under way.
    Session(Box<Session>),
}

#[derive(Debug)]
struct Session {
    calibrator: Box<SessionCalibrator>,
    runs: RunNames,
    /// |A| and |M| of every row, for the unit check when the accelerometer is taken as
    /// calibrated.
    norms: Option<UnitNorms>,
    accel_fitted: bool,
    rows: usize,
}

impl<'a> StreamFit<'a> {
    /// A fit of a magnetometer file under `settings`, its accelerometer from `accel`.
    pub fn new(accel: AccelSource<'a>, settings: &'a FitSettings) -> Self {
        StreamFit {
            accel,
            settings,
            state: State::Head(Vec::with_capacity(HEAD_ROWS)),
        }
    }

    /// The next rows of the file, in order, with its scales.
    pub fn push(&mut self, scales: Scales, rows: Vec<Row>) -> CliResult<()> {
        match &mut self.state {
            State::Head(head) => {
                head.extend(rows);
                if head.len() >= HEAD_ROWS {
                    let head = std::mem::take(head);
                    self.state = if self.settings.shots || self.settings.auto_axes {
                        State::Whole(head)
                    } else {
                        let mut session = self.start(&scales, &head)?;
                        session.push(&head, &scales, self.settings)?;
                        State::Session(session)
                    };
                }
                Ok(())
            }
            State::Whole(all) => {
                all.extend(rows);
                Ok(())
            }
            State::Session(session) => session.push(&rows, &scales, self.settings),
        }
    }

    /// The session calibrator for a file whose first rows are `head`, with the accelerometer
    /// file's rows pushed first (as [`super::fit_with_axes`] does).
    fn start(&self, scales: &Scales, head: &[Row]) -> CliResult<Box<Session>> {
        let settings = self.settings;
        let options = session_options_at(rate_of_steps(head), scales, settings);
        let separate = match self.accel {
            AccelSource::File(a) => Some(a),
            AccelSource::SameFile | AccelSource::None => None,
        };
        let (given, norms) = match (&settings.accel_given, self.accel) {
            (Some(given), _) => (Some(*given), None),
            (None, AccelSource::File(_) | AccelSource::SameFile) => (None, None),
            (None, AccelSource::None) => {
                let to_g = scales.accel_to_g.unwrap_or(1.0);
                let identity =
                    AccelCalibration::from_parts(&(Matrix3::identity() * to_g), &Vector3::zeros());
                (Some(identity), Some(UnitNorms::default()))
            }
        };
        let mut calibrator = session_calibrator(options, given);
        if let Some(accel) = separate.filter(|_| given.is_none()) {
            for row in &accel.rows {
                calibrator.push_recorded(&recorded(row, settings.axes));
            }
        }
        Ok(Box::new(Session {
            calibrator,
            runs: RunNames::default(),
            norms,
            accel_fitted: given.is_none(),
            rows: 0,
        }))
    }

    /// The fit, once the reader has handed on every row (`streamed`: what it saw besides).
    pub fn finish(self, streamed: Streamed) -> CliResult<FitOutcome> {
        let settings = self.settings;
        match self.state {
            State::Head(rows) | State::Whole(rows) => {
                let mag = Recording {
                    rows,
                    scales: streamed.scales,
                    skipped: streamed.skipped,
                };
                let accel = match self.accel {
                    AccelSource::File(a) if !same_recording(a, &mag) => Some(a),
                    AccelSource::File(_) | AccelSource::SameFile => Some(&mag),
                    AccelSource::None => None,
                };
                fit(accel, &mag, settings)
            }
            State::Session(mut session) => {
                if let Some(norms) = session.norms.take() {
                    norms.check(settings)?;
                }
                let result = finish_session(
                    &mut session.calibrator,
                    &streamed.scales,
                    session.rows,
                    settings,
                    session.accel_fitted,
                )?;
                conclude(result, &streamed.scales, settings, None)
            }
        }
    }
}

impl Session {
    fn push(&mut self, rows: &[Row], scales: &Scales, settings: &FitSettings) -> CliResult<()> {
        check_rows_have_mag(rows)?;
        for row in rows {
            let run = self.runs.run_of(row)?;
            if let Some(norms) = self.norms.as_mut() {
                norms.add(row, scales);
            }
            let (sample, position) = recorded(row, settings.axes);
            self.calibrator.push_recorded(&(sample, position, run));
        }
        self.rows += rows.len();
        Ok(())
    }
}
