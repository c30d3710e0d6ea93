//! A magnetometer read more slowly than the accelerometer (an LSM303DLHC at its 15 Hz default
//! under a 100 Hz loop) repeats its last reading until the next one comes. Paired with the newer
//! accelerometer readings, that field belongs to an earlier orientation: at 90°/s with a
//! magnetometer at a fifth of the rate it lags gravity by 3.6° on average, which the dip fit
//! takes for a misalignment. [`FieldHold`] holds such samples back until the next new reading
//! and gives them the field interpolated linearly between the two readings.
//!
//! Measured on the simulator's continuous rotation with each magnetometer reading repeated over
//! 5 samples (`cargo bench -p ecompass-core --bench accuracy -- 10 continuous-slow-mag`, 10
//! seeds, the whole-recording fit): heading error 0.33-1.05° (median 0.59°) with the repeats
//! taken as they came, 0.19-0.66° (median 0.38°) interpolated; the same rotation without
//! repeats gives 0.36°. Leaving the repeated samples out instead (8 seeds through
//! `ecompass-cli fit`) gave a median of 0.66°: they still carry the orientations between
//! readings.

use super::alignment::Run;
use super::{Position, Sample};
use crate::{c, Real};
use nalgebra::Vector3;

/// Most samples held back for one magnetometer reading. A reading repeated longer than this
/// (a magnetometer at under a thirteenth of the accelerometer's rate, or one that stopped) is
/// passed on as it is.
pub const MAX_HELD: usize = 12;

/// A sample with its labels, as a calibration front takes it.
pub type Item<T> = (Sample<T>, Option<Position>, Option<Run>);

/// Whether `sample` repeats the magnetometer reading of the sample before it, `previous`, while
/// its accelerometer reading is new: the magnetometer was not read again. Both readings
/// repeated (a sample logged twice, a still device at its quantisation step) is no such pair,
/// and a missing accelerometer reading (not finite) repeats a missing one, so a
/// magnetometer-only log's repeats are taken as they are.
pub fn repeats_field<T: Real>(previous: &Sample<T>, sample: &Sample<T>) -> bool {
    let same = |a: &Vector3<T>, b: &Vector3<T>| {
        a.iter()
            .zip(b.iter())
            .all(|(x, y)| x == y || !(x.is_finite() || y.is_finite()))
    };
    sample.mag == previous.mag && !same(&sample.accel, &previous.accel)
}

/// Holds back the samples that repeat a magnetometer reading ([`repeats_field`]) until the next
/// reading, then releases them with the field interpolated: sample `k` of `n` held between
/// readings `m₀` and `m₁` gets `m₀ + (m₁ − m₀)·(k + 1)/(n + 1)`. Fixed memory: [`MAX_HELD`]
/// samples.
///
/// ```
/// use ecompass_core::fit::field_hold::FieldHold;
/// use ecompass_core::fit::Sample;
/// use nalgebra::Vector3;
///
/// let sample = |a: f64, m: f64| (Sample { accel: Vector3::new(a, 0.0, 1.0), mag: Vector3::new(m, 0.0, 0.0) }, None, None);
/// let mut hold = FieldHold::new();
/// assert_eq!(hold.push(&sample(0.0, 10.0)), Some(0)); // new: passed on at once
/// assert_eq!(hold.push(&sample(0.1, 10.0)), None); // the reading again: held
/// assert_eq!(hold.push(&sample(0.2, 10.0)), None);
/// assert_eq!(hold.push(&sample(0.3, 13.0)), Some(2)); // the next reading releases two
/// assert_eq!(hold.released(0).unwrap().0.mag.x, 11.0);
/// assert_eq!(hold.released(1).unwrap().0.mag.x, 12.0);
/// ```
#[derive(Debug, Clone)]
pub struct FieldHold<T> {
    /// The sample taken in last (`None` before the first). The held samples repeat its
    /// magnetometer reading, so it is where their fields start.
    last: Option<Sample<T>>,
    /// The reading in `last` was repeated longer than the hold holds: its repeats go on as
    /// they come.
    overflowed: bool,
    held: [Option<Item<T>>; MAX_HELD],
    /// Samples held (or released, until the next push).
    len: usize,
    /// `held[..len]` was released.
    released: bool,
    /// The released samples get fields interpolated towards `last`'s (a new, finite reading).
    towards_last: bool,
    interpolated: usize,
}

impl<T: Real> Default for FieldHold<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Real> FieldHold<T> {
    /// Nothing held.
    pub fn new() -> Self {
        FieldHold {
            last: None,
            overflowed: false,
            held: [None; MAX_HELD],
            len: 0,
            released: false,
            towards_last: false,
            interpolated: 0,
        }
    }

    /// Takes the next sample. `None`: it repeats the magnetometer reading and is held back.
    /// `Some(n)`: the `n` samples held before it are released ([`released`](Self::released)
    /// `0..n`, to be read before the next push), and `item` itself comes after them, as it is.
    #[inline(always)]
    pub fn push(&mut self, item: &Item<T>) -> Option<usize> {
        if self.released {
            self.len = 0;
            self.released = false;
        }
        let sample = item.0;
        let repeated = self.last.is_some_and(|last| repeats_field(&last, &sample));
        if repeated && !self.overflowed {
            if let Some(slot) = self.held.get_mut(self.len) {
                *slot = Some(*item);
                self.len += 1;
                return None;
            }
            // Held too long: no next reading in sight. What is held goes on as it is, and so
            // does the rest of the repeat.
            self.overflowed = true;
        }
        self.towards_last = false;
        if !repeated {
            self.overflowed = false;
            if self.len > 0 && sample.mag.iter().all(|x| x.is_finite()) {
                self.towards_last = true;
                self.interpolated += self.len;
            }
        }
        self.last = Some(sample);
        self.released = true;
        Some(self.len)
    }

    /// Held sample `k` of those the last push released, its field interpolated (or as it came
    /// when no new reading released it); `None` past the last.
    pub fn released(&self, k: usize) -> Option<Item<T>> {
        if !self.released || k >= self.len {
            return None;
        }
        let mut item = (*self.held.get(k)?)?;
        if let (true, Some(last)) = (self.towards_last, self.last) {
            // Every held sample repeats the reading before `last`'s.
            let (from, to) = (item.0.mag, last.mag);
            let t = c::<T>((k + 1) as f64) / c::<T>((self.len + 1) as f64);
            item.0.mag = from + (to - from) * t;
        }
        Some(item)
    }

    /// The end of the stream: the samples still held are released as they are (there is no
    /// newer reading); returns how many ([`released`](Self::released) `0..n`).
    pub fn finish(&mut self) -> usize {
        if self.released {
            self.len = 0;
        }
        self.towards_last = false;
        self.overflowed = true;
        self.released = true;
        self.len
    }

    /// Samples held now (not yet released).
    pub fn pending(&self) -> usize {
        if self.released {
            0
        } else {
            self.len
        }
    }

    /// Samples whose field was interpolated so far.
    pub fn interpolated(&self) -> usize {
        self.interpolated
    }
}
