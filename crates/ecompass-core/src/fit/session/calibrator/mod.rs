//! The pipeline fed one sample at a time, in fixed memory: [`Calibrator`].

mod block;
mod reservoir;

use super::quality::DipSteps;
use super::{accel_step, AccelStep, CalibrateError, Front, Recorded, Report, SessionOptions, Taps};
use crate::fit::accel::{AccelCalibrator, Labelling};
use crate::fit::alignment::{Run, RunSample, RunSamples};
use crate::fit::coverage::{self, CELLS};
use crate::fit::ellipsoid::Ellipsoid;
use crate::fit::field_hold::FieldHold;
use crate::fit::misalignment::{self, gravity_weight, DEFAULT_GRAVITY_TOLERANCE};
use crate::fit::numeric::{at_least, at_most, Welford};
use crate::fit::still::{Event, Segment, StillDetector, StillReport};
use crate::fit::{Position, Sample, Samples, Source};
use crate::{c, radians, AccelCalibration, Calibration, MagCalibration, Real};
use block::{Block, Pending};
use core::fmt;
use nalgebra::Vector3;
use reservoir::{dominant_axis, key_in, key_of, Entry, Reservoir};

/// Blocks a [`Calibrator`] keeps by default: 256 (a `Calibrator<f32>` is then about 15 KiB).
pub const DEFAULT_CAPACITY: usize = 256;

/// Still segments of the rotation a [`Calibrator`] keeps (the longest, when there are more).
const SEGMENTS: usize = 32;

/// Share of the field directions ([`coverage`] cells) at which [`Stage::Ready`] no longer asks
/// for more.
const READY_COVERAGE: f64 = 0.6;

/// Where a [`Calibrator`] stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Stage {
    /// Fewer samples than one still window: nothing judged yet.
    Starting,
    /// Collecting: [`Progress::missing`] says what for.
    Collecting,
    /// Enough for a calibration: the field directions are covered and gravity has been seen
    /// along every body axis both ways (or the accelerometer calibration was given).
    Ready,
}

/// What a [`Calibrator`] still lacks for [`Stage::Ready`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Missing<T> {
    /// Share of field directions still to visit before [`Stage::Ready`] stops asking (0 when
    /// enough are covered).
    pub field_directions: T,
    /// Body axes gravity has not yet pointed along, as the Table 1 positions that would show it
    /// (`true`: not yet seen, still or quasi-static).
    pub gravity: [bool; 6],
}

impl<T: Real> Missing<T> {
    /// Nothing is missing.
    pub fn is_nothing(&self) -> bool {
        !(self.field_directions > T::zero()) && !self.gravity.iter().any(|m| *m)
    }
}

impl<T: Real + fmt::Display> fmt::Display for Missing<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_nothing() {
            return f.write_str("nothing");
        }
        let mut first = true;
        if self.field_directions > T::zero() {
            write!(
                f,
                "{:.0} % more field directions",
                self.field_directions * c(100.0)
            )?;
            first = false;
        }
        if self.gravity.iter().any(|m| *m) {
            f.write_str(if first { "" } else { "; " })?;
            f.write_str("gravity along")?;
            for (p, _) in Position::ALL.iter().zip(self.gravity).filter(|(_, m)| *m) {
                write!(f, " {}", gravity_name(*p))?;
            }
        }
        Ok(())
    }
}

/// The body axis a Table 1 position points down.
fn gravity_name(p: Position) -> &'static str {
    match p {
        Position::ZDown => "+z",
        Position::ZUp => "-z",
        Position::YDown => "+y",
        Position::YUp => "-y",
        Position::XDown => "+x",
        Position::XUp => "-x",
    }
}

/// What [`Calibrator::push`] reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress<T> {
    /// Where the calibrator stands; it only moves forward.
    pub stage: Stage,
    /// Samples pushed.
    pub samples: usize,
    /// Share of field directions seen so far ([`coverage`] cells of the raw field relative to
    /// the running hard-iron estimate); it never decreases.
    pub coverage: T,
    /// Still segments found.
    pub still_segments: usize,
    /// Blocks kept (at most the capacity).
    pub kept: usize,
    /// What is still missing.
    pub missing: Missing<T>,
}

impl<T: Real + fmt::Display> fmt::Display for Progress<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} samples, field directions {:.0} %, {} still poses, {} blocks kept; missing: {}",
            self.samples,
            self.coverage * c(100.0),
            self.still_segments,
            self.kept,
            self.missing
        )
    }
}

/// A still segment of the rotation, as the sphere fit reads it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pose<T> {
    accel: Vector3<T>,
    accel_std: Vector3<T>,
    count: usize,
}

impl<T: Real> Pose<T> {
    fn segment(&self) -> Segment<T> {
        Segment {
            start: 0,
            end: self.count,
            count: self.count,
            accel: self.accel,
            accel_std: self.accel_std,
            mag: Vector3::zeros(),
            mag_std: Vector3::zeros(),
        }
    }
}

/// The running range of the raw field: its midpoint estimates the hard iron, its half-widths the
/// axes' scales, until the fit knows better. The midpoint and the half-widths' reciprocals are
/// kept, since the range stops growing within seconds while every sample reads them.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Extent<T> {
    min: Vector3<T>,
    max: Vector3<T>,
    centre: Vector3<T>,
    /// `1 / half-width` per axis (1 where the range has no width yet).
    inv_half: Vector3<T>,
}

impl<T: Real> Extent<T> {
    /// The range of one finite reading.
    fn new(m: &Vector3<T>) -> Self {
        Extent {
            min: *m,
            max: *m,
            centre: *m,
            inv_half: Vector3::repeat(T::one()),
        }
    }
    /// Widens the range to a finite `m`.
    fn add(&mut self, m: &Vector3<T>) {
        let (min, max) = (self.min.zip_map(m, at_most), self.max.zip_map(m, at_least));
        if min != self.min || max != self.max {
            self.min = min;
            self.max = max;
            self.centre = (min + max) * c::<T>(0.5);
            self.inv_half = ((max - min) * c::<T>(0.5)).map(|h| {
                if h > T::zero() {
                    T::one() / h
                } else {
                    T::one()
                }
            });
        }
    }
    fn centre(&self) -> Vector3<T> {
        self.centre
    }
    /// Mean half-width over the axes.
    fn radius(&self) -> T {
        (self.max - self.min).sum() / c(6.0)
    }
    /// `m` relative to the centre, each axis scaled by its half-width (where it has one).
    fn normalised(&self, m: &Vector3<T>) -> Vector3<T> {
        (m - self.centre).component_mul(&self.inv_half)
    }
}

/// The white (sample-to-sample) noise of the raw field, from second differences of consecutive
/// quasi-static samples: a steady turn cancels in `m₊ − 2m + m₋`, white noise of σ per axis
/// leaves `6σ²` on each of the three axes. The blocks average it away, so the ellipsoid over
/// them would see a smaller scatter than the samples have; this is the per-sample figure.
#[derive(Debug, Clone, Copy, PartialEq)]
struct FieldNoise<T> {
    /// The last two raw fields, oldest first.
    previous: [Option<Vector3<T>>; 2],
    /// The newest of them jumped from the one before it.
    jumped: bool,
    sum_w: T,
    sum_d2: T,
    triples: usize,
}

impl<T: Real> FieldNoise<T> {
    fn new() -> Self {
        FieldNoise {
            previous: [None, None],
            jumped: false,
            sum_w: T::zero(),
            sum_d2: T::zero(),
            triples: 0,
        }
    }

    /// Adds a raw field reading (`None`: no reading), whether it jumped from the one before
    /// (the intake's test: a spike or a block-breaking turn breaks the chain), weighted by the
    /// stillness of its window.
    fn add(&mut self, mag: Option<&Vector3<T>>, jumped: bool, weight: T) {
        let Some(m) = mag else {
            self.previous = [None, None];
            return;
        };
        if let ([Some(a), Some(b)], false, false) = (self.previous, self.jumped, jumped) {
            if weight > T::zero() {
                let d = m - b - b + a;
                self.sum_w += weight;
                self.sum_d2 += weight * d.norm_squared();
                self.triples += 1;
            }
        }
        let [_, last] = self.previous;
        self.previous = [last, Some(*m)];
        self.jumped = jumped;
    }

    /// The noise per axis (input units), with at least 16 triples.
    fn value(&self) -> Option<T> {
        if self.triples < 16 || !(self.sum_w > T::zero()) {
            return None;
        }
        let sigma = (self.sum_d2 / self.sum_w / c(18.0)).sqrt();
        sigma.is_finite().then_some(sigma)
    }
}

/// A streaming calibration of both sensors in fixed memory: `N` blocks of samples (default
/// [`DEFAULT_CAPACITY`], about 42 bytes each in f32) plus about 4.9 KiB (f32) of running
/// statistics: `Calibrator<f32, 128>` is 10 416 bytes.
///
/// [`Calibrator::push`] takes each raw reading (and, with [`Calibrator::push_recorded`], its
/// Table 1 position and run) and does the streaming parts of every step at once:
/// - the labelled positions go into per-position running means (eq. 6 needs nothing else);
/// - the still detector runs over the stream and keeps the still segments' means (the sphere's
///   poses);
/// - consecutive samples are averaged into short blocks (a fifth of the still window, cut short
///   where the field turns by more than 6°), each weighted by the stillness of the window
///   centred on it, and offered to a reservoir of `N` blocks chosen by orientation cell (the
///   field direction's cell times the face gravity points through); a crowded cell gives up its
///   least still block first.
///
/// [`Calibrator::finish`] runs steps 1-5 of the [pipeline](crate::fit::session) over what was kept: the
/// accelerometer from the positions, the still poses and the blocks; the ellipsoid, the dip, the
/// runs and the verdict over the blocks. Memory does not grow with the session: a session of an
/// hour is reduced to the same `N` blocks as one of a minute, chosen for coverage and stillness.
///
/// ```
/// use ecompass_core::fit::session::{Calibrator, SessionOptions, Stage};
/// use ecompass_core::Vector3;
/// # fn reading(k: usize) -> (Vector3<f64>, Vector3<f64>) {
/// #     let t = k as f64 * 0.013;
/// #     let (r, p) = (t * 2.1, (t * 0.7).sin() * 1.3);
/// #     let g = Vector3::new(-p.sin(), r.sin() * p.cos(), r.cos() * p.cos());
/// #     let m = Vector3::new((t * 1.3).cos(), (t * 1.3).sin(), (t * 0.4).sin()).normalize();
/// #     (g * 1000.0, m * 45.0 + Vector3::new(10.0, -4.0, 2.0))
/// # }
/// let mut calibrator: Calibrator<f64> = Calibrator::new(SessionOptions::for_rate(50.0));
/// for k in 0..3000 {
///     let (accel, mag) = reading(k); // raw readings of the sensors, in body axes
///     let progress = calibrator.push(&accel, &mag);
///     if progress.stage == Stage::Ready {
///         break;
///     }
/// }
/// match calibrator.finish() {
///     Ok(report) => println!("{}", report.verdict),
///     Err(e) => println!("no calibration: {e}"),
/// }
/// ```
#[derive(Debug, Clone)]
pub struct Calibrator<T: Real, const N: usize = DEFAULT_CAPACITY> {
    options: SessionOptions<T>,
    given: Option<AccelCalibration<T>>,
    detector: StillDetector<T>,
    /// Half the still window: the lag from a window's newest sample to its centre.
    half: usize,
    block_len: usize,
    positions: [Welford<T>; 6],
    /// Each labelled position's blocks merged into one dip pair.
    position_pairs: [PositionPair<T>; 6],
    poses: [Option<Pose<T>>; SEGMENTS],
    still: StillReport,
    block: Block<T>,
    pending: Pending<T>,
    reservoir: Reservoir<T, N>,
    extent: Option<Extent<T>>,
    keyed_centre: Vector3<T>,
    field_cells: u128,
    /// Field cells the progress reports: those of `field_cells`, or more seen before a
    /// re-keying (kept as a count so that no push counts the bits).
    covered: u32,
    gravity_faces: u8,
    /// Table 1 positions with a labelled sample (bit `position_index`).
    labelled_faces: u8,
    /// The white part of the dip's scatter, accumulated sample by sample under the running
    /// estimates (raw gravity direction, the field relative to [`Extent`]): consecutive
    /// samples are so close in orientation that a calibration error moves both dips alike,
    /// and their difference is the noise.
    white: DipSteps<T>,
    field_noise: FieldNoise<T>,
    last_weight: T,
    last_labelled: Option<usize>,
    has_runs: bool,
    pushed: usize,
    stage: Stage,
    /// Blocks kept since the hard iron was last estimated, and the most field cells reported.
    since_centre: usize,
    coverage_max: u32,
    /// A sphere through the kept blocks has given the hard iron.
    centre_known: bool,
    /// The last two finite fields relative to the hard-iron estimate, with their lengths,
    /// oldest first.
    recent: [Option<(Vector3<T>, T)>; 2],
    /// The open block began with a jump from the sample before it.
    block_jumped: bool,
    spikes: usize,
    /// Samples that repeat a magnetometer reading, held until the next.
    hold: FieldHold<T>,
}

impl<T: Real, const N: usize> Calibrator<T, N> {
    /// A calibrator for a stream at the rate `options` were made for
    /// ([`SessionOptions::for_rate`]).
    pub fn new(options: SessionOptions<T>) -> Self {
        let detector = StillDetector::new(options.still);
        let half = (detector.window_len().saturating_sub(1)) / 2;
        Calibrator {
            options,
            given: None,
            detector,
            half,
            block_len: accel_step::block_len(&options.still),
            positions: [Welford::new(); 6],
            position_pairs: [PositionPair::new(); 6],
            poses: [None; SEGMENTS],
            still: StillReport::default(),
            block: Block::new(),
            pending: Pending::new(),
            reservoir: Reservoir::new(),
            extent: None,
            keyed_centre: Vector3::zeros(),
            field_cells: 0,
            covered: 0,
            gravity_faces: 0,
            labelled_faces: 0,
            white: DipSteps::new(),
            field_noise: FieldNoise::new(),
            last_weight: T::zero(),
            last_labelled: None,
            has_runs: false,
            pushed: 0,
            stage: Stage::Starting,
            recent: [None, None],
            since_centre: 0,
            coverage_max: 0,
            centre_known: false,
            block_jumped: false,
            spikes: 0,
            hold: FieldHold::new(),
        }
    }

    /// A calibrator that takes the accelerometer calibration as given (re-fitting the
    /// magnetometer alone, or a magnetometer-only log with readings already in g).
    pub fn with_accel(options: SessionOptions<T>, accel: AccelCalibration<T>) -> Self {
        let mut calibrator = Self::new(options);
        calibrator.given = Some(accel);
        calibrator
    }

    /// Adds one pair of raw readings (body axes) and reports the progress.
    pub fn push(&mut self, accel: &Vector3<T>, mag: &Vector3<T>) -> Progress<T> {
        self.push_recorded(&Sample {
            accel: *accel,
            mag: *mag,
        })
    }

    /// Adds one recorded sample with its labels (a Table 1 position, a run). A sample that
    /// repeats the magnetometer's reading of the one before (a magnetometer read more slowly
    /// than the accelerometer) waits for the next reading, which gives it an interpolated
    /// field ([`field_hold`](crate::fit::field_hold)); the progress counts it all the same.
    pub fn push_recorded<R: Recorded<T> + ?Sized>(&mut self, recorded: &R) -> Progress<T> {
        let item = (*recorded.sample(), recorded.position(), recorded.run());
        if let Some(held) = self.hold.push(&item) {
            self.take_held(held);
            // `recorded` itself, not `item`: a source without runs (or positions) keeps its
            // label checks folded away (measured: a Cortex-M4F `push` costs 3 % more through
            // the tuple).
            self.take(recorded);
        }
        self.progress()
    }

    /// Takes the `n` samples the hold released.
    fn take_held(&mut self, n: usize) {
        for k in 0..n {
            if let Some(held) = self.hold.released(k) {
                self.take(&held);
            }
        }
    }

    /// Takes one sample into every step.
    fn take<R: Recorded<T> + ?Sized>(&mut self, recorded: &R) {
        let s = *recorded.sample();
        let labels = (recorded.position(), recorded.run());
        let index = self.pushed;
        self.pushed += 1;
        self.has_runs |= labels.1.is_some();
        if let Some(position) = labels.0 {
            self.last_labelled = Some(index);
            // A non-finite reading is skipped like any other (the still detector counts it as
            // motion): one glitch does not cost the position.
            if s.accel.iter().all(|x| x.is_finite()) {
                let i = position_index(position);
                if let Some(w) = self.positions.get_mut(i) {
                    w.add(&s.accel);
                    self.labelled_faces |= 1 << i;
                }
            }
        }

        // Stillness, still segments, the white noise of the dip.
        if let Some(event) = self.detector.push(&s.accel, &s.mag) {
            self.take_event(event);
        }
        if let Some((mean, rel_var)) = self.detector.accel_window() {
            self.last_weight =
                super::pairs::quasi_static_weight(rel_var, self.options.still.accel_threshold);
            let scale = mean.norm_squared().fast_sqrt();
            let extent = self.extent;
            if let (Some(extent), true) = (extent, scale > T::zero()) {
                let a = s.accel / scale;
                let w = self.last_weight * gravity_weight(&a, c(DEFAULT_GRAVITY_TOLERANCE));
                self.white.add(&a, &extent.normalised(&s.mag), w);
            }
            let centre = self.pushed.saturating_sub(1 + self.half);
            while let Some(block) = self.pending.pop_until(centre) {
                self.keep(block.0, self.last_weight);
            }
        }

        // The block.
        // A magnetometer-only log (no accelerometer reading, as NaN) still feeds the ellipsoid:
        // its blocks carry a zero accelerometer, which no gravity step uses.
        let accel_ok = s.accel.iter().all(|x| x.is_finite());
        let accel = if accel_ok { s.accel } else { Vector3::zeros() };
        if s.mag.iter().all(|x| x.is_finite()) {
            match self.extent.as_mut() {
                Some(e) => e.add(&s.mag),
                None => self.extent = Some(Extent::new(&s.mag)),
            }
            let relative = self.extent.map_or(s.mag, |e| s.mag - e.centre());
            let length = relative.norm_squared().fast_sqrt();
            let direction = if length > T::zero() {
                relative / length
            } else {
                Vector3::zeros()
            };
            let relative = (relative, length);
            // A lone sample that jumped away from the one before it and back again with this
            // one is a spike: dropped, not averaged into a block.
            let jumped = self.recent[1].is_some_and(|p| block::jumps(p, relative));
            self.field_noise.add(Some(&s.mag), jumped, self.last_weight);
            let spike = jumped
                && self.block.len() == 1
                && self.recent[0].is_some_and(|p| !block::jumps(p, relative))
                && self.block_jumped;
            if spike {
                self.block.clear();
                self.spikes += 1;
            } else if jumped
                || !self
                    .block
                    .admits(labels.0, labels.1, &direction, self.block_len, accel_ok)
            {
                self.close_block();
            }
            if self.block.len() == 0 {
                self.block_jumped = jumped;
            }
            self.block
                .add(index, &accel, &s.mag, &direction, labels, accel_ok);
            self.recent = [self.recent[1], Some(relative)];
            if spike {
                // The spike is forgotten: the one before it is this sample's predecessor.
                self.recent[0] = None;
            }
        } else {
            self.close_block();
            self.recent = [None, None];
            self.field_noise.add(None, false, T::zero());
        }
    }

    /// Where the calibrator stands.
    pub fn progress(&self) -> Progress<T> {
        let coverage = c::<T>(f64::from(self.covered)) / c(CELLS as f64);
        let field_directions = at_least(c::<T>(READY_COVERAGE) - coverage, T::zero());
        let mut gravity = [false; 6];
        if self.given.is_none() {
            let seen = self.labelled_faces | self.gravity_faces;
            for (i, g) in gravity.iter_mut().enumerate() {
                *g = seen & (1 << i) == 0;
            }
        }
        let missing = Missing {
            field_directions,
            gravity,
        };
        let stage = if self.pushed < self.detector.window_len() {
            Stage::Starting
        } else if missing.is_nothing() {
            Stage::Ready
        } else {
            Stage::Collecting
        };
        Progress {
            stage: stage.max(self.stage),
            samples: self.samples(),
            coverage,
            still_segments: self.still.segments,
            kept: self.reservoir.len(),
            missing,
        }
    }

    /// Runs the pipeline over what was kept: the calibration with its report and verdict.
    /// Pushing may go on afterwards (the block being filled is closed early, nothing is lost).
    ///
    /// # Errors
    /// When a fit produces nothing at all ([`CalibrateError`]); a calibration that fails the
    /// acceptance thresholds comes back with a refusing verdict instead.
    pub fn finish(&mut self) -> Result<Report<T>, CalibrateError<T>> {
        let held = self.hold.finish();
        self.take_held(held);
        self.close_block();
        while let Some(block) = self.pending.pop() {
            self.keep(block.0, self.last_weight);
        }
        if let Some(event) = self.detector.finish() {
            self.take_event(event);
        }
        self.stage = self.progress().stage;
        super::run(&*self, &self.options)
    }

    /// The blocks kept, as samples (their mean raw readings): what the ellipsoid, the dip and
    /// the coverage are fitted over; e.g. for [`axis_search`](crate::fit::axis_search) on a
    /// stream that cannot be replayed.
    pub fn kept(&self) -> impl Samples<T> + '_ {
        self.reservoir.map(|e| e.sample())
    }

    /// The settings it was made with.
    pub fn options(&self) -> &SessionOptions<T> {
        &self.options
    }

    /// Samples pushed so far (those held for the next magnetometer reading included).
    pub fn samples(&self) -> usize {
        self.pushed + self.hold.pending()
    }

    /// Lone magnetometer samples dropped as spikes (away from both neighbours, which agree).
    pub fn spikes(&self) -> usize {
        self.spikes
    }

    /// Blocks offered to the reservoir that it turned away or replaced.
    pub fn replaced(&self) -> usize {
        self.reservoir.replaced
    }

    /// Samples that repeated the magnetometer's reading of the one before and got a field
    /// interpolated to the next reading ([`field_hold`](crate::fit::field_hold)).
    pub fn interpolated(&self) -> usize {
        self.hold.interpolated()
    }

    fn take_event(&mut self, event: Event<T>) {
        match event {
            Event::TooShort { .. } => self.still.too_short += 1,
            Event::Segment(segment) => {
                // Labelled samples went to the positions: a segment of them is no pose.
                if self.last_labelled.is_some_and(|i| i >= segment.start) {
                    return;
                }
                self.still.segments += 1;
                let pose = Pose {
                    accel: segment.accel,
                    accel_std: segment.accel_std,
                    count: segment.count,
                };
                let slot = self
                    .poses
                    .iter_mut()
                    .min_by_key(|p| p.map_or(0, |p| p.count));
                match slot {
                    Some(slot) if slot.is_none_or(|p| p.count < pose.count) => {
                        if slot.is_some() {
                            self.still.dropped += 1;
                        }
                        *slot = Some(pose);
                    }
                    _ => self.still.dropped += 1,
                }
            }
        }
    }

    fn close_block(&mut self) {
        if let Some(block) = self.block.take() {
            if let Some(oldest) = self.pending.push(block) {
                self.keep(oldest.0, self.last_weight);
            }
        }
    }

    /// Weighs a block, marks its cells and offers it to the reservoir.
    fn keep(&mut self, mut entry: Entry<T>, still: T) {
        entry.still = still;
        let Some(extent) = self.extent else { return };
        self.since_centre += 1;
        let kept = self.reservoir.len();
        // Every block while a few are kept, then every third of those kept (the estimate
        // settles as they grow), from RECENTRE_BLOCKS on at a fixed or proportional interval.
        let interval = if kept < RECENTRE_BLOCKS {
            (kept / 3).max(1)
        } else {
            RECENTRE_BLOCKS.max(kept / RECENTRE_SHARE)
        };
        if self.since_centre >= interval {
            self.since_centre = 0;
            let sphere = sphere_centre(&self.reservoir, extent.centre());
            self.centre_known |= sphere.is_some();
            let centre = sphere.unwrap_or_else(|| extent.centre());
            // The hard-iron estimate moved: the kept blocks' cells are stale.
            if (centre - self.keyed_centre).norm() > extent.radius() * c(0.125) {
                self.keyed_centre = centre;
                self.reservoir
                    .rekey(|e| key_of(&e.accel, &(e.mag - centre)));
                // The coverage seen against the better centre; what was reported stays.
                self.coverage_max = self.coverage_max.max(self.field_cells.count_ones());
                if sphere.is_some() {
                    let mut cells = 0u128;
                    self.reservoir.for_each(|e| {
                        if let Some(cell) = coverage::cell_of(&(e.mag - centre)) {
                            cells |= 1u128 << cell;
                        }
                    });
                    self.field_cells = cells;
                }
            }
        }
        // A field at the hard-iron estimate itself has no direction (every reading so far the
        // same): the block is kept all the same, in the first cell, so the ellipsoid step sees
        // the points and names what is wrong with them instead of finding none.
        let cell = coverage::cell_of(&(entry.mag - self.keyed_centre));
        entry.key = cell.and_then(|c| key_in(c, &entry.accel)).unwrap_or(0);
        // Field directions count once the hard iron is known from a sphere through the blocks.
        if let (true, Some(cell)) = (self.centre_known, cell) {
            self.field_cells |= 1u128 << cell;
        }
        if still >= c(0.5) {
            self.gravity_faces |= 1 << face_position(&entry.accel);
        }
        self.covered = self.field_cells.count_ones().max(self.coverage_max);
        if let Some(pair) = entry
            .position
            .and_then(|p| self.position_pairs.get_mut(position_index(p)))
        {
            pair.add(&entry.accel, &entry.mag, entry.count, still);
        }
        self.reservoir.offer(entry);
    }
}

/// θ₀ of the merged position pairs' weight in [`BlockPairs`], degrees: twice the scatter of an
/// exactly placed position's calibrated gravity about its face under 0.03 g of hand jitter
/// (3 mg over 100 samples, 0.17°), so that such a position keeps most of its weight; one placed
/// 2.5° off weighs a fiftieth. Over 30 seeds of the accuracy benchmark, 0.25° gave the same
/// medians within 0.03° and a worse worst seed of the continuous rotation (0.95° against 0.83°
/// at 256 blocks).
const POSITION_FACE_SCALE_DEG: f64 = 0.35;

/// Blocks between two estimates of the hard iron (from the kept blocks, [`sphere_centre`]).
const RECENTRE_BLOCKS: usize = 32;

/// A large reservoir re-estimates the hard iron after this share of its blocks instead (each
/// estimate reads every kept block: the cost per block stays bounded, about `RECENTRE_SHARE`
/// entries read, at any capacity; from 256 blocks down, every [`RECENTRE_BLOCKS`]).
const RECENTRE_SHARE: usize = 8;

/// The centre of the least-squares sphere `|m − c|² = r²` through the kept blocks' fields (the
/// linear form `2 m·c + k = |m|²`, about `reference`, the range's midpoint, for conditioning):
/// far better than the midpoint while the rotation has swept only arcs. `None` with fewer than
/// ten blocks or a singular system (all fields in one plane). One pass over the blocks: the
/// fit's residual comes from the same sums.
fn sphere_centre<T: Real, const N: usize>(
    reservoir: &Reservoir<T, N>,
    reference: Vector3<T>,
) -> Option<Vector3<T>> {
    let mut n = 0usize;
    let mut normal = nalgebra::Matrix4::<T>::zeros();
    let mut rhs = nalgebra::Vector4::<T>::zeros();
    let mut sum_t2 = T::zero();
    reservoir.for_each(|e| {
        let m = e.mag - reference;
        let x = nalgebra::Vector4::new(m.x + m.x, m.y + m.y, m.z + m.z, T::one());
        let t = m.norm_squared();
        normal += x * x.transpose();
        rhs += x * t;
        sum_t2 += t * t;
        n += 1;
    });
    if n < 10 {
        return None;
    }
    let solution = normal.cholesky()?.solve(&rhs);
    let offset = Vector3::new(solution.x, solution.y, solution.z);
    let centre = reference + offset;
    let r2 = solution.w + offset.norm_squared();
    if !(centre.iter().all(|x| x.is_finite()) && r2 > T::zero()) {
        return None;
    }
    // A sphere through a cluster of noise (the device held in one orientation) is no hard-iron
    // estimate: the fields must lie on it within a tenth of its radius. The residual of the
    // linear form at its least-squares solution is `Σt² − θ·rhs`; each is `|m − c|² − r²`,
    // about `2r` times the distance from the sphere.
    let radius = r2.sqrt();
    let squares = (sum_t2 - solution.dot(&rhs)).max(T::zero());
    let rms = (squares / c::<T>(n as f64)).sqrt() / (radius + radius);
    (rms < radius * c(0.1)).then_some(centre)
}

/// Index of a Table 1 position in [`Position::ALL`].
fn position_index(p: Position) -> usize {
    usize::from(p.number()).saturating_sub(1)
}

/// The index in [`Position::ALL`] of the Table 1 position whose gravity is nearest `accel`.
fn face_position<T: Real>(accel: &Vector3<T>) -> usize {
    // ALL: z+, z-, y+, y-, x+, x-.
    dominant_axis(accel).map_or(0, |(axis, negative)| {
        let base = match axis {
            0 => 4,
            1 => 2,
            _ => 0,
        };
        base + usize::from(negative)
    })
}

/// The blocks' dip pairs: both calibrations applied, each weighted by its stillness times the
/// gravity weight of `| |a| − 1 g |` times its number of samples: a block weighs what its
/// samples weigh in the whole recording's dip fit, so the robust scale (a weighted median of
/// the residuals) is not drawn to the short blocks of the still positions.
///
/// A labelled position's blocks that the reservoir did not keep come back merged into one
/// pair, weighing what they would weigh kept: the reservoir keeps few blocks of a crowded
/// cell, and a position's blocks all fall in one, so over a long session it keeps one or two of
/// them and the fit would lose the positions' dip, the best measured of a hand-held session
/// (no hand acceleration). A position whose calibrated gravity lies θ off its face (placed
/// off, so the accelerometer's shape there comes from the rotation, with its errors) has its
/// merged pair weighed down by `1 / (1 + (θ / θ₀)²)`, θ₀ = [`POSITION_FACE_SCALE_DEG`].
/// Measured at 256 blocks, the accuracy benchmark over 30 seeds (median heading error):
/// continuous rotation 0.70° → 0.42°, with jitter 0.71° → 0.42°, white jitter only 0.40° →
/// 0.36°, clean 0.17° → 0.16°, misplaced positions 1.19° → 1.21° (within its spread); at 4096
/// blocks a one-minute session keeps every block, unchanged. Over 100 000 samples (the
/// calibrator's long-session test) no seed is worse than on its first 5 000.
struct BlockPairs<'a, T, const N: usize> {
    reservoir: &'a Reservoir<T, N>,
    positions: &'a [PositionPair<T>; 6],
    accel: AccelCalibration<T>,
    mag: MagCalibration<T>,
}

/// A labelled position's blocks (spikes dropped, as in every block) merged into one dip pair:
/// their mean readings, weighted by their samples, and the sum of the blocks' weights
/// (stillness times samples).
#[derive(Debug, Clone, Copy, PartialEq)]
struct PositionPair<T> {
    accel: Vector3<T>,
    mag: Vector3<T>,
    samples: u32,
    weight: T,
}

impl<T: Real> PositionPair<T> {
    fn new() -> Self {
        PositionPair {
            accel: Vector3::zeros(),
            mag: Vector3::zeros(),
            samples: 0,
            weight: T::zero(),
        }
    }

    /// Merges a block of `count` samples with these means and stillness.
    fn add(&mut self, accel: &Vector3<T>, mag: &Vector3<T>, count: u16, still: T) {
        if count == 0 {
            return;
        }
        self.samples = self.samples.saturating_add(u32::from(count));
        let share = c::<T>(f64::from(count)) / c::<T>(f64::from(self.samples));
        self.accel += (accel - self.accel) * share;
        self.mag += (mag - self.mag) * share;
        self.weight += still * c::<T>(f64::from(count));
    }
}

impl<T: Real, const N: usize> Source for BlockPairs<'_, T, N> {
    type Item = misalignment::Pair<T>;

    // Not inlined: in a release build, with this visit inlined into the misalignment fit's
    // linear pass, that pass summed these pairs into an impossible (negative) dip variance
    // and started from a rotation of 50° (measured: the CLI's reliability::sensor_planar_data,
    // release only; the same pairs copied into a slice, or this visit kept out of line, give
    // the debug build's fit). Without this attribute it fails with `codegen-units = 1` and LTO
    // fat, thin or off, and passes with the `quick` profile (16 units); valgrind's memcheck
    // finds no read of uninitialised memory. The cause is not identified; this keeps the fit
    // correct in both builds.
    #[inline(never)]
    fn for_each<F: FnMut(&Self::Item)>(&self, mut f: F) {
        let tolerance = c(DEFAULT_GRAVITY_TOLERANCE);
        // The positions' blocks kept, per position: samples, weight and summed readings.
        let mut kept = [(0u32, T::zero(), Vector3::zeros(), Vector3::zeros()); 6];
        self.reservoir.for_each(|e| {
            let a = self.accel.apply(&e.accel);
            let w = e.still * gravity_weight(&a, tolerance) * c::<T>(f64::from(e.count));
            f(&(a, self.mag.apply(&e.mag), w));
            if let Some(k) = e.position.and_then(|p| kept.get_mut(position_index(p))) {
                let n = c::<T>(f64::from(e.count));
                k.0 += u32::from(e.count);
                k.1 += e.still * n;
                k.2 += e.accel * n;
                k.3 += e.mag * n;
            }
        });
        // The rest of each position's blocks, merged.
        for (i, (pair, (n_kept, w_kept, a_kept, m_kept))) in
            self.positions.iter().zip(kept).enumerate()
        {
            let rest = pair.samples.saturating_sub(n_kept);
            let weight = pair.weight - w_kept;
            if rest == 0 || !(weight > T::zero()) {
                continue;
            }
            let all = c::<T>(f64::from(pair.samples));
            let n = c::<T>(f64::from(rest));
            let raw_a = (pair.accel * all - a_kept) / n;
            let raw_m = (pair.mag * all - m_kept) / n;
            let a = self.accel.apply(&raw_a);
            let mut w = weight * gravity_weight(&a, tolerance);
            // Off its face by θ: weighed by 1 / (1 + (θ / θ₀)²) (sin θ for θ).
            if let Some(face) = Position::ALL.get(i) {
                let cos = a.dot(&face.gravity::<T>()) / a.norm();
                let sin2 = (T::one() - cos * cos).max(T::zero());
                let scale = radians(c::<T>(POSITION_FACE_SCALE_DEG));
                w /= T::one() + sin2 / (scale * scale);
            }
            if w.is_finite() {
                f(&(a, self.mag.apply(&raw_m), w));
            }
        }
    }
}

impl<T: Real, const N: usize> Taps for BlockPairs<'_, T, N> {
    fn mean_taps(&self) -> f64 {
        let (mut samples, mut blocks) = (0usize, 0usize);
        self.reservoir.for_each(|e| {
            samples += usize::from(e.count);
            blocks += 1;
        });
        if blocks == 0 {
            1.0
        } else {
            samples as f64 / blocks as f64
        }
    }
}

impl<T: Real, const N: usize> Calibrator<T, N> {
    /// The kept still segments' mean readings.
    fn pose_means(&self, f: &mut dyn FnMut(&Vector3<T>)) {
        for pose in self.poses.iter().flatten() {
            f(&pose.accel);
        }
    }
}

impl<T: Real, const N: usize> Front<T> for Calibrator<T, N> {
    fn accelerometer(
        &self,
        options: &SessionOptions<T>,
    ) -> Result<AccelStep<T>, CalibrateError<T>> {
        if let Some(given) = self.given {
            return Ok((given, None, None));
        }
        let mut calibrator: AccelCalibrator<T, { 2 * SEGMENTS }> =
            AccelCalibrator::with_options(options.accel);
        let mut labelled = false;
        for (position, w) in Position::ALL.iter().zip(self.positions.iter()) {
            if w.n > 0 {
                labelled = true;
                let std = (w.m2 / c::<T>(w.n as f64)).map(|v| v.max(T::zero()).sqrt());
                let segment = Pose {
                    accel: w.mean,
                    accel_std: std,
                    count: w.n,
                }
                .segment();
                calibrator
                    .add_segment_as(*position, &segment)
                    .map_err(CalibrateError::Accel)?;
            }
        }
        // As the whole-recording front does: without labels, the still segments are labelled
        // by the nearest Table 1 position first; all of them are poses of the rotation too.
        let mut report = self.still;
        report.samples = self.pushed;
        let mut labels = StillReport::default();
        let mut rotation = StillReport::default();
        for pose in self.poses.iter().flatten() {
            let segment = pose.segment();
            if !labelled {
                let nearest = Labelling::Nearest {
                    max_angle: options.position_angle,
                };
                let _ = calibrator.add_segment(&segment, nearest, &mut labels);
            }
            let _ = calibrator.add_segment(&segment, Labelling::Poses, &mut rotation);
        }
        report.per_position = labels.per_position;
        report.unknown = labels.unknown + rotation.unknown;
        report.dropped += labels.dropped + rotation.dropped;
        if !labelled {
            report.segments *= 2;
        }
        let blocks = reservoir::Blocks(&self.reservoir);
        let poses = |f: &mut dyn FnMut(&Vector3<T>)| self.pose_means(f);
        let fit = accel_step::fit_collected(&calibrator, &blocks, &poses)?;
        Ok((fit.calibration, Some(fit), Some(report)))
    }

    fn samples(&self) -> impl Samples<T> + '_ {
        self.reservoir.map(|e| e.sample())
    }

    fn unit_scale(
        &self,
        calibration: &AccelCalibration<T>,
        _options: &SessionOptions<T>,
    ) -> AccelCalibration<T> {
        accel_step::unit_scale_over(calibration, &|f| self.pose_means(f))
    }

    fn dip_pairs(
        &self,
        accel: AccelCalibration<T>,
        mag: MagCalibration<T>,
        _options: &SessionOptions<T>,
    ) -> impl misalignment::Pairs<T> + Taps + '_ {
        BlockPairs {
            reservoir: &self.reservoir,
            positions: &self.position_pairs,
            accel,
            mag,
        }
    }

    fn white_noise(
        &self,
        _accel: AccelCalibration<T>,
        _mag: MagCalibration<T>,
        _options: &SessionOptions<T>,
    ) -> Option<T> {
        self.white.white_noise()
    }

    fn field_white_noise(&self) -> Option<(T, T)> {
        let sigma = self.field_noise.value()?;
        let (mut sum_r, mut sum_inv, mut n) = (T::zero(), T::zero(), 0usize);
        self.reservoir.for_each(|e| {
            sum_r += (e.mag - self.keyed_centre).norm();
            sum_inv += T::one() / c::<T>(f64::from(e.count.max(1)));
            n += 1;
        });
        let count = c::<T>(n as f64);
        let relative = sigma / (sum_r / count);
        let inv_taps = sum_inv / count;
        (n > 0 && relative.is_finite()).then_some((relative, inv_taps))
    }

    fn outlier_samples(&self, ellipsoid: &Ellipsoid<T>, limit: T) -> Option<(usize, usize)> {
        let (mut used, mut rejected) = (0usize, 0usize);
        self.reservoir.for_each(|e| {
            let r = ellipsoid.residual(&e.mag);
            if !r.is_finite() {
                return;
            }
            if r.abs() > limit {
                rejected += usize::from(e.count);
            } else {
                used += usize::from(e.count);
            }
        });
        Some((used, rejected))
    }

    fn has_runs(&self) -> bool {
        self.has_runs
    }

    fn run_samples(&self, unaligned: Calibration<T>) -> impl RunSamples<T> + '_ {
        self.reservoir.filter_map(move |e| {
            e.run.map(|run: Run| {
                RunSample::new(
                    unaligned.accel.apply(&e.accel),
                    unaligned.mag.apply(&e.mag),
                    Some(run),
                )
            })
        })
    }

    fn inputs(&self) -> usize {
        self.pushed
    }
}
