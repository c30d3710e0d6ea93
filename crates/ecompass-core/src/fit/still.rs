//! Finds the stationary stretches of a continuous recording (no position column needed).
//!
//! [`StillDetector`] is a streaming detector over a moving window of `window` samples: the
//! window is *still* when the RMS deviation of the accelerometer vector about its window mean,
//! relative to the mean's magnitude, is at most `accel_threshold` (a unit-free test: 0.01 is
//! 10 mg whatever the raw unit), and, if `mag_threshold` is set, the RMS deviation of the raw
//! magnetometer vector is at most that (a gyro-free test of rotation about the vertical, which
//! leaves the accelerometer unchanged). A run of still windows is one stationary segment; it is
//! averaged (mean and per-axis standard deviation of both sensors, sample count, start and end
//! index), `trim` samples are dropped at each end (the slow start and stop of a hand), and a
//! segment shorter than `min_samples` is reported as [`Event::TooShort`].
//!
//! Segments can be labelled with the nearest seed Table 1 position ([`assign`]); one whose
//! direction is more than `max_angle` from every axis is not one of the six but remains a
//! static pose of unknown orientation, which the accelerometer fit uses through the |A| = 1 g
//! constraint. [`weights`] gives a stillness weight per sample for fits that use every sample.
//!
//! Memory: a ring buffer of `CAP` samples (default 64: 1.3 s at 50 Hz) plus fixed sums; no heap.
//! Time: O(1) per sample; the window sums are rebuilt from the ring every `window` samples, so
//! rounding cannot accumulate (error ≤ ~`window`·ε·(deviation)² between rebuilds, relative to the
//! sums). The window statistics are centred on a recent sample before squaring, so f32 is fine.

use crate::fit::numeric::{at_least, Welford};
use crate::fit::{Position, Samples};
use crate::{c, Real};
use core::fmt;
use nalgebra::Vector3;

/// Settings of the still detector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StillConfig<T> {
    /// Window length in samples (clamped to 2..=CAP). About 0.5 s is a good choice.
    pub window: usize,
    /// Largest RMS deviation of the accelerometer within a still window, relative to the window
    /// mean's magnitude (0.01 ≈ 10 mg). Sensor noise alone gives about √3·σ per axis.
    pub accel_threshold: T,
    /// Largest RMS deviation of the raw magnetometer within a still window (raw units), or
    /// `None` to ignore the magnetometer.
    pub mag_threshold: Option<T>,
    /// Shortest accepted segment after trimming, in samples.
    pub min_samples: usize,
    /// Samples dropped at each end of a segment (clamped to `window / 2`).
    pub trim: usize,
}

impl<T: Real> StillConfig<T> {
    /// Settings for a sample rate in Hz: 0.5 s window, segments of at least 0.5 s, 0.1 s trimmed
    /// at each end, accelerometer threshold 0.01 (10 mg RMS), magnetometer ignored.
    pub fn for_rate(rate_hz: f64) -> Self {
        let samples = |seconds: f64| {
            let n = rate_hz * seconds + 0.5;
            if n.is_finite() && n > 0.0 {
                n as usize
            } else {
                0
            }
        };
        StillConfig {
            window: samples(0.5).max(2),
            accel_threshold: c(0.01),
            mag_threshold: None,
            min_samples: samples(0.5).max(1),
            trim: samples(0.1),
        }
    }
}

impl<T: Real> Default for StillConfig<T> {
    /// [`for_rate`](Self::for_rate)(50 Hz): window 25, minimum 25 samples, trim 5.
    fn default() -> Self {
        Self::for_rate(50.0)
    }
}

/// A stationary stretch of the recording, averaged.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment<T> {
    /// Index of the first sample (counting every pushed sample from 0).
    pub start: usize,
    /// One past the index of the last sample.
    pub end: usize,
    /// Number of samples averaged (`end − start`).
    pub count: usize,
    /// Mean accelerometer reading.
    pub accel: Vector3<T>,
    /// Per-axis standard deviation of the accelerometer readings.
    pub accel_std: Vector3<T>,
    /// Mean magnetometer reading.
    pub mag: Vector3<T>,
    /// Per-axis standard deviation of the magnetometer readings.
    pub mag_std: Vector3<T>,
}

impl<T: Real> Segment<T> {
    /// RMS deviation of the accelerometer about its mean, relative to |mean|.
    pub fn accel_rel_std(&self) -> T {
        let n = self.accel.norm();
        if n > T::zero() {
            self.accel_std.norm() / n
        } else {
            T::zero()
        }
    }

    /// The nearest Table 1 position to this segment's mean accelerometer reading (see
    /// [`assign`]).
    pub fn assign(&self, max_angle: T) -> Option<Assignment<T>> {
        assign(&self.accel, max_angle)
    }
}

/// What the detector reports when a stationary stretch ends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event<T> {
    /// An accepted segment.
    Segment(Segment<T>),
    /// A still stretch shorter than `min_samples` (after trimming): rejected.
    TooShort {
        /// Index of the first sample.
        start: usize,
        /// One past the last sample.
        end: usize,
    },
}

/// Statistics of the current window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowStats<T> {
    /// Mean accelerometer reading over the window.
    pub accel: Vector3<T>,
    /// RMS deviation of the accelerometer about the window mean, relative to |mean|.
    pub accel_rel_std: T,
    /// RMS deviation of the magnetometer about the window mean (raw units); 0 when the
    /// magnetometer test is off (`mag_threshold` is `None`), which saves a third of the work.
    pub mag_std: T,
    /// The window passes the thresholds.
    pub still: bool,
    /// [`stillness_weight`] of the window.
    pub weight: T,
}

/// The stillness weight of a window whose relative accelerometer RMS deviation is `rel_std`:
/// `1 / (1 + (rel_std / threshold)⁴)`: ≈ 1 well below the threshold, 0.5 at it, ≈ 0.06 at twice
/// it. Zero for a non-finite input or a non-positive threshold.
pub fn stillness_weight<T: Real>(rel_std: T, threshold: T) -> T {
    if !(rel_std.is_finite() && threshold > T::zero()) {
        return T::zero();
    }
    let r = rel_std / threshold;
    let r2 = r * r;
    T::one() / (T::one() + r2 * r2)
}

/// Running window sums of deviations from a reference point.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sums<T> {
    reference: Vector3<T>,
    sum: Vector3<T>,
    sq: T,
}

impl<T: Real> Sums<T> {
    fn new(reference: Vector3<T>) -> Self {
        Sums {
            reference,
            sum: Vector3::zeros(),
            sq: T::zero(),
        }
    }

    fn add(&mut self, x: &Vector3<T>) {
        let d = x - self.reference;
        self.sum += d;
        self.sq += d.norm_squared();
    }

    fn remove(&mut self, x: &Vector3<T>) {
        let d = x - self.reference;
        self.sum -= d;
        self.sq -= d.norm_squared();
    }

    /// (mean, total variance) over `n` samples.
    fn stats(&self, n: usize) -> (Vector3<T>, T) {
        let nf = c::<T>(n as f64);
        let m = self.sum / nf;
        let var = at_least(self.sq / nf - m.norm_squared(), T::zero());
        (self.reference + m, var)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Open<T> {
    start: usize,
    accel: Welford<T>,
    mag: Welford<T>,
}

/// Streaming still-segment detector with a ring buffer of `CAP` samples.
///
/// ```
/// use ecompass_core::fit::still::{Event, StillConfig, StillDetector};
/// use nalgebra::Vector3;
/// let mut det = StillDetector::<f64>::new(StillConfig::for_rate(50.0));
/// let mut found = 0;
/// for k in 0..200 {
///     // Still for 100 samples, then swinging.
///     let a = if k < 100 { Vector3::new(0.0, 0.0, 1000.0) }
///             else { Vector3::new(300.0 * (k as f64 * 0.3).sin(), 0.0, 950.0) };
///     if let Some(Event::Segment(s)) = det.push(&a, &Vector3::zeros()) {
///         assert!(s.start <= 5 && s.end >= 95 && s.end <= 100);
///         found += 1;
///     }
/// }
/// assert_eq!(found, 1);
/// ```
#[derive(Debug, Clone)]
pub struct StillDetector<T, const CAP: usize = 64> {
    config: StillConfig<T>,
    window: usize,
    trim: usize,
    ring: [(Vector3<T>, Vector3<T>); CAP],
    /// Samples pushed so far (the index of the next sample).
    index: usize,
    /// Valid samples in the window (≤ `window`), the newest at `index − 1`.
    len: usize,
    since_rebuild: usize,
    accel: Sums<T>,
    mag: Sums<T>,
    use_mag: bool,
    open: Option<Open<T>>,
    last_end: usize,
    /// (mean, accelerometer variance, magnetometer variance, still) of the last full window.
    raw: Option<(Vector3<T>, T, T, bool)>,
}

impl<T: Real> StillDetector<T> {
    /// A detector with the default ring capacity (64 samples).
    pub fn new(config: StillConfig<T>) -> Self {
        Self::with_capacity(config)
    }
}

impl<T: Real, const CAP: usize> StillDetector<T, CAP> {
    /// A detector with ring capacity `CAP` (the window is clamped to it).
    pub fn with_capacity(config: StillConfig<T>) -> Self {
        let window = config.window.clamp(2, CAP.max(2));
        let trim = config.trim.min(window / 2);
        StillDetector {
            config,
            window,
            trim,
            ring: [(Vector3::zeros(), Vector3::zeros()); CAP],
            index: 0,
            len: 0,
            since_rebuild: 0,
            accel: Sums::new(Vector3::zeros()),
            mag: Sums::new(Vector3::zeros()),
            use_mag: config.mag_threshold.is_some(),
            open: None,
            last_end: 0,
            raw: None,
        }
    }

    /// The settings in use.
    pub fn config(&self) -> &StillConfig<T> {
        &self.config
    }

    /// The effective window length (the configured one clamped to 2..=CAP).
    pub fn window_len(&self) -> usize {
        self.window
    }

    /// Number of samples pushed so far.
    pub fn samples(&self) -> usize {
        self.index
    }

    /// Statistics of the window ending at the last pushed sample; `None` until the window is
    /// full (and after a non-finite sample, until it has refilled).
    pub fn window(&self) -> Option<WindowStats<T>> {
        let (mean, var, mag_var, still) = self.raw?;
        let norm = mean.norm();
        let rel = if norm > T::zero() {
            var.sqrt() / norm
        } else {
            T::max_value().unwrap_or_else(T::one)
        };
        Some(WindowStats {
            accel: mean,
            accel_rel_std: rel,
            mag_std: mag_var.sqrt(),
            still,
            weight: stillness_weight(rel, self.config.accel_threshold),
        })
    }

    /// The current window's mean accelerometer reading and the variance about it relative
    /// to the mean's square (the square of [`WindowStats::accel_rel_std`], without its square
    /// roots: what a per-sample weight needs); `None` until the window is full.
    pub fn accel_window(&self) -> Option<(Vector3<T>, T)> {
        let (mean, var, _, _) = self.raw?;
        let norm2 = mean.norm_squared();
        let rel_var = if norm2 > T::zero() {
            var / norm2
        } else {
            T::max_value().unwrap_or_else(T::one)
        };
        Some((mean, rel_var))
    }

    fn slot(&self, index: usize) -> Option<&(Vector3<T>, Vector3<T>)> {
        self.ring.get(index % CAP.max(1))
    }

    /// Adds the next sample; returns an event when a still stretch has just ended.
    ///
    /// A non-finite reading counts as motion and empties the window.
    pub fn push(&mut self, accel: &Vector3<T>, mag: &Vector3<T>) -> Option<Event<T>> {
        let k = self.index;
        self.index += 1;
        if CAP < 2 {
            return None;
        }
        let finite = accel.iter().chain(mag.iter()).all(|x| x.is_finite());
        if !finite {
            self.len = 0;
            self.raw = None;
            return self.close();
        }
        // Drop the oldest sample of a full window, then store and add the new one.
        if self.len == self.window {
            if let Some((a, m)) = self.slot(k + CAP - self.window).copied() {
                self.accel.remove(&a);
                if self.use_mag {
                    self.mag.remove(&m);
                }
            }
            self.len -= 1;
        }
        if let Some(slot) = self.ring.get_mut(k % CAP) {
            *slot = (*accel, *mag);
        }
        if self.len == 0 {
            self.accel = Sums::new(*accel);
            self.mag = Sums::new(*mag);
            self.since_rebuild = 0;
        }
        self.accel.add(accel);
        if self.use_mag {
            self.mag.add(mag);
        }
        self.len += 1;
        self.since_rebuild += 1;
        if self.since_rebuild >= self.window {
            self.rebuild(k, accel, mag);
        }
        if self.len < self.window {
            self.raw = None;
            return self.close();
        }
        let still = self.evaluate();
        if still {
            self.extend(k);
            None
        } else {
            self.close()
        }
    }

    /// Ends the recording: closes a segment still open (the trimmed tail is kept, since no
    /// motion follows).
    pub fn finish(&mut self) -> Option<Event<T>> {
        let k = self.index;
        if self.open.is_some() {
            // Add the samples held back for trimming.
            let first = k.saturating_sub(self.trim);
            for j in first..k {
                self.add_to_open(j);
            }
        }
        let event = self.emit();
        self.len = 0;
        self.raw = None;
        event
    }

    fn rebuild(&mut self, k: usize, accel: &Vector3<T>, mag: &Vector3<T>) {
        let mut a_sums = Sums::new(*accel);
        let mut m_sums = Sums::new(*mag);
        for j in (k + 1 - self.len)..=k {
            if let Some((a, m)) = self.slot(j) {
                a_sums.add(a);
                if self.use_mag {
                    m_sums.add(m);
                }
            }
        }
        self.accel = a_sums;
        self.mag = m_sums;
        self.since_rebuild = 0;
    }

    /// Tests the full window (squared quantities: no square root or division per sample) and
    /// records its statistics for [`window`](Self::window).
    fn evaluate(&mut self) -> bool {
        let (mean, var) = self.accel.stats(self.len);
        let mag_var = if self.use_mag {
            self.mag.stats(self.len).1
        } else {
            T::zero()
        };
        let t = self.config.accel_threshold;
        let accel_ok = var <= t * t * mean.norm_squared() && mean.norm_squared() > T::zero();
        let mag_ok = self.config.mag_threshold.is_none_or(|t| mag_var <= t * t);
        let still = accel_ok && mag_ok;
        self.raw = Some((mean, var, mag_var, still));
        still
    }

    fn add_to_open(&mut self, j: usize) {
        let sample = self.slot(j).copied();
        if let (Some(open), Some((a, m))) = (self.open.as_mut(), sample) {
            open.accel.add(&a);
            open.mag.add(&m);
        }
    }

    /// The window ending at `k` is still: open a segment or extend it.
    fn extend(&mut self, k: usize) {
        if self.open.is_none() {
            // Never reuse samples of the previous segment (a window can turn still again
            // while it still holds them).
            let start = (k + 1 + self.trim - self.window).max(self.last_end);
            self.open = Some(Open {
                start,
                accel: Welford::new(),
                mag: Welford::new(),
            });
            for j in start..=(k - self.trim) {
                self.add_to_open(j);
            }
        } else {
            self.add_to_open(k - self.trim);
        }
    }

    /// The window is not still (or not full): close an open segment.
    fn close(&mut self) -> Option<Event<T>> {
        self.emit()
    }

    fn emit(&mut self) -> Option<Event<T>> {
        let open = self.open.take()?;
        let count = open.accel.n;
        let end = open.start + count;
        self.last_end = end;
        if count < self.config.min_samples.max(1) {
            return Some(Event::TooShort {
                start: open.start,
                end,
            });
        }
        Some(Event::Segment(Segment {
            start: open.start,
            end,
            count,
            accel: open.accel.mean,
            accel_std: open.accel.std(),
            mag: open.mag.mean,
            mag_std: open.mag.std(),
        }))
    }
}

/// A segment's label: one of the six Table 1 positions, or a pose of unknown orientation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Assignment<T> {
    /// Within `max_angle` of this position's gravity direction.
    Position {
        /// The position.
        position: Position,
        /// Angle between the reading and the position's direction, radians.
        angle: T,
    },
    /// More than `max_angle` from every axis: a static pose of unknown orientation.
    Unknown {
        /// The nearest position anyway.
        nearest: Position,
        /// Angle to it, radians.
        angle: T,
    },
}

/// Labels a (mean) accelerometer reading with the nearest Table 1 position, or as
/// [`Assignment::Unknown`] when the angle to it exceeds `max_angle` (radians; 20-25° suits a
/// hand-placed device: the nearest axis is at most 54.7° away, so anything beyond that is
/// never a position). `None` for a zero or non-finite reading.
///
/// Raw readings work as long as the offset is small against the gravity reading (a 50 mg bias
/// moves the direction by under 3°).
pub fn assign<T: Real>(accel: &Vector3<T>, max_angle: T) -> Option<Assignment<T>> {
    let (position, cos) = Position::nearest(accel)?;
    let angle = cos.min(T::one()).acos();
    Some(if angle <= max_angle {
        Assignment::Position { position, angle }
    } else {
        Assignment::Unknown {
            nearest: position,
            angle,
        }
    })
}

/// What a detection run found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StillReport {
    /// Samples visited.
    pub samples: usize,
    /// Accepted segments.
    pub segments: usize,
    /// Still stretches rejected as shorter than `min_samples`.
    pub too_short: usize,
    /// Accepted segments that did not fit the caller's buffer or capacity.
    pub dropped: usize,
    /// Segments labelled with each Table 1 position, in [`Position::ALL`] order.
    pub per_position: [usize; 6],
    /// Segments farther than `max_angle` from every axis (unknown-orientation poses).
    pub unknown: usize,
}

impl StillReport {
    /// Counts an assignment.
    pub fn record<T>(&mut self, assignment: &Assignment<T>) {
        match assignment {
            Assignment::Position { position, .. } => {
                let i = usize::from(position.number()).saturating_sub(1);
                if let Some(n) = self.per_position.get_mut(i) {
                    *n += 1;
                }
            }
            Assignment::Unknown { .. } => self.unknown += 1,
        }
    }

    /// Segments labelled `position`.
    pub fn count(&self, position: Position) -> usize {
        let i = usize::from(position.number()).saturating_sub(1);
        self.per_position.get(i).copied().unwrap_or(0)
    }

    /// The Table 1 positions with no segment.
    pub fn missing(&self) -> impl Iterator<Item = Position> + '_ {
        Position::ALL
            .into_iter()
            .filter(move |p| self.count(*p) == 0)
    }
}

impl fmt::Display for StillReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} samples: {} still segments ({} rejected as too short",
            self.samples, self.segments, self.too_short
        )?;
        if self.dropped > 0 {
            write!(f, ", {} dropped for lack of room", self.dropped)?;
        }
        f.write_str("); positions")?;
        for (p, n) in Position::ALL.iter().zip(self.per_position.iter()) {
            write!(f, " {}:{}", p.number(), n)?;
        }
        write!(f, ", {} of unknown orientation", self.unknown)
    }
}

/// Runs the detector (ring capacity `CAP`) over `samples` and calls `f` with every event, in
/// order; returns the counts (assignments are not counted: `per_position` stays zero).
pub fn detect_with<T, S, F, const CAP: usize>(
    samples: &S,
    config: &StillConfig<T>,
    mut f: F,
) -> StillReport
where
    T: Real,
    S: Samples<T> + ?Sized,
    F: FnMut(&Event<T>),
{
    let mut det = StillDetector::<T, CAP>::with_capacity(*config);
    let mut report = StillReport::default();
    let mut handle = |e: Event<T>, report: &mut StillReport| {
        match e {
            Event::Segment(_) => report.segments += 1,
            Event::TooShort { .. } => report.too_short += 1,
        }
        f(&e);
    };
    samples.for_each(|s| {
        if let Some(e) = det.push(&s.accel, &s.mag) {
            handle(e, &mut report);
        }
    });
    if let Some(e) = det.finish() {
        handle(e, &mut report);
    }
    report.samples = det.samples();
    report
}

/// As [`detect_with`] with the default capacity (64).
pub fn detect<T, S, F>(samples: &S, config: &StillConfig<T>, f: F) -> StillReport
where
    T: Real,
    S: Samples<T> + ?Sized,
    F: FnMut(&Event<T>),
{
    detect_with::<T, S, F, 64>(samples, config, f)
}

/// Detects the still segments of `samples` into `buffer` (no heap), labelling each with
/// [`assign`] at `max_angle` (radians). Returns the number stored (the first ones, in order)
/// and the report; segments beyond the buffer are counted as `dropped` (still assigned).
pub fn detect_into<T, S>(
    samples: &S,
    config: &StillConfig<T>,
    max_angle: T,
    buffer: &mut [Segment<T>],
) -> (usize, StillReport)
where
    T: Real,
    S: Samples<T> + ?Sized,
{
    let mut stored = 0;
    let mut dropped = 0;
    let mut labels = StillReport::default();
    let mut report = detect(samples, config, |e| {
        if let Event::Segment(s) = e {
            if let Some(a) = s.assign(max_angle) {
                labels.record(&a);
            }
            match buffer.get_mut(stored) {
                Some(slot) => {
                    *slot = *s;
                    stored += 1;
                }
                None => dropped += 1,
            }
        }
    });
    report.per_position = labels.per_position;
    report.unknown = labels.unknown;
    report.dropped = dropped;
    (stored, report)
}

/// Calls `f(index, weight)` once per sample, in order, with the [`stillness_weight`] of the
/// window *centred* on it (the first and last half-windows take the nearest full window's
/// weight). Weight 0 when the recording is shorter than a window; a non-finite sample gets
/// the weight of the next full window.
pub fn weights<T, S, F>(samples: &S, config: &StillConfig<T>, mut f: F)
where
    T: Real,
    S: Samples<T> + ?Sized,
    F: FnMut(usize, T),
{
    let mut det = StillDetector::<T>::new(*config);
    let half = (det.window_len() - 1) / 2;
    let mut next = 0usize;
    let mut last = None;
    let mut k = 0usize;
    samples.for_each(|s| {
        let _ = det.push(&s.accel, &s.mag);
        if let Some(w) = det.window() {
            let target = k.saturating_sub(half);
            while next <= target {
                f(next, w.weight);
                next += 1;
            }
            last = Some(w.weight);
        }
        k += 1;
    });
    let tail = last.unwrap_or_else(T::zero);
    while next < k {
        f(next, tail);
        next += 1;
    }
}
