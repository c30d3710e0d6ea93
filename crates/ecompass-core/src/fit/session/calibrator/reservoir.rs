//! The calibrator's fixed-size store: short block means of the stream, chosen by orientation
//! cell, and the views of them the pipeline's steps read.

use crate::fit::accel::QuasiStatic;
use crate::fit::alignment::Run;
use crate::fit::coverage::{self, CELLS};
use crate::fit::{Position, Sample, Source};
use crate::Real;
use nalgebra::Vector3;

/// Orientation cells: the field direction's [`coverage`] cell times the face gravity points
/// through (the dominant axis of the accelerometer with its sign), so turning about the field
/// line, which leaves the field direction alone, still reaches new cells.
pub(super) const KEYS: usize = CELLS * 6;

/// A short block of consecutive samples, averaged.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Entry<T> {
    /// Mean raw accelerometer reading.
    pub(super) accel: Vector3<T>,
    /// Mean raw magnetometer reading.
    pub(super) mag: Vector3<T>,
    /// Sum over the axes of the accelerometer's squared deviations from its mean.
    pub(super) accel_m2: T,
    /// Samples averaged.
    pub(super) count: u16,
    /// Quasi-static weight of the block (1 still, towards 0 moving).
    pub(super) still: T,
    /// The Table 1 position its samples were labelled with.
    pub(super) position: Option<Position>,
    /// The run its samples belong to.
    pub(super) run: Option<Run>,
    /// Its orientation cell (below [`KEYS`]).
    pub(super) key: u16,
}

impl<T: Real> Entry<T> {
    /// The block as one sample.
    pub(super) fn sample(&self) -> Sample<T> {
        Sample {
            accel: self.accel,
            mag: self.mag,
        }
    }
}

/// The orientation cell of a block: `mag` relative to the current estimate of the hard iron,
/// `accel` raw (zero: no reading). `None` for a zero or non-finite `mag`.
pub(super) fn key_of<T: Real>(accel: &Vector3<T>, mag: &Vector3<T>) -> Option<u16> {
    let cell = coverage::cell_of(mag)?;
    // No accelerometer reading (a magnetometer-only log): the field cell alone.
    let face = dominant_axis(accel).map_or(0, |(axis, negative)| 2 * axis + usize::from(negative));
    u16::try_from(cell * 6 + face).ok()
}

/// The axis (0 x, 1 y, 2 z) of the largest component of `v` and whether it is negative; `None`
/// for a zero or non-finite vector.
pub(super) fn dominant_axis<T: Real>(v: &Vector3<T>) -> Option<(usize, bool)> {
    let (axis, value) = v
        .iter()
        .enumerate()
        .fold((0, T::zero()), |(best, b), (i, x)| {
            if x.abs() > b.abs() {
                (i, *x)
            } else {
                (best, b)
            }
        });
    (value.abs() > T::zero()).then_some((axis, value < T::zero()))
}

/// Up to `N` entries, balanced over the field directions first and the orientation cells
/// within them second. When it is full, a new entry takes the place of the least still entry
/// of the most crowded key of the most crowded field cell, when that cell holds at least two
/// more entries than the new one's; else, within its own field cell, of the most crowded key
/// when that holds two more than its own key; else of its own key's least still entry when it
/// is at least as still. Every field direction visited keeps an entry as long as there is room
/// for one per direction, and within a cell the stillest win.
#[derive(Debug, Clone)]
pub(super) struct Reservoir<T, const N: usize> {
    entries: [Option<Entry<T>>; N],
    len: usize,
    counts: [u16; KEYS],
    cells: [u16; CELLS],
    /// Entries replaced or turned away since the start.
    pub(super) replaced: usize,
}

/// The field cell of a key.
fn cell(key: u16) -> usize {
    usize::from(key) / 6
}

impl<T: Real, const N: usize> Reservoir<T, N> {
    pub(super) fn new() -> Self {
        Reservoir {
            entries: [None; N],
            len: 0,
            counts: [0; KEYS],
            cells: [0; CELLS],
            replaced: 0,
        }
    }

    pub(super) fn len(&self) -> usize {
        self.len
    }

    fn count(&self, key: u16) -> u16 {
        self.counts.get(usize::from(key)).copied().unwrap_or(0)
    }

    fn bump(&mut self, key: u16, up: bool) {
        let step = |n: &mut u16| {
            *n = if up {
                n.saturating_add(1)
            } else {
                n.saturating_sub(1)
            }
        };
        if let Some(n) = self.counts.get_mut(usize::from(key)) {
            step(n);
        }
        if let Some(n) = self.cells.get_mut(cell(key)) {
            step(n);
        }
    }

    /// The most crowded key of field cell `c` and its count.
    fn crowded_key(&self, c: usize) -> (u16, u16) {
        (0..6u16)
            .filter_map(|face| u16::try_from(c * 6).ok().map(|k| k + face))
            .map(|k| (k, self.count(k)))
            .fold(
                (0, 0),
                |best, (k, n)| if n > best.1 { (k, n) } else { best },
            )
    }

    /// Offers an entry; it is kept or turned away as the type's rule says.
    pub(super) fn offer(&mut self, entry: Entry<T>) {
        if let Some(slot) = self.entries.get_mut(self.len) {
            *slot = Some(entry);
            self.len += 1;
            self.bump(entry.key, true);
            return;
        }
        self.replaced += 1;
        let own_cell = cell(entry.key);
        let own = self.cells.get(own_cell).copied().unwrap_or(0);
        let (crowded, most) =
            self.cells
                .iter()
                .enumerate()
                .fold(
                    (0usize, 0u16),
                    |(k, m), (i, n)| if *n > m { (i, *n) } else { (k, m) },
                );
        let target = if most > own.saturating_add(1) {
            self.crowded_key(crowded).0
        } else {
            let (key, n) = self.crowded_key(own_cell);
            if n > self.count(entry.key).saturating_add(1) {
                key
            } else {
                entry.key
            }
        };
        let victim = self
            .entries
            .iter()
            .enumerate()
            .filter_map(|(i, e)| e.filter(|e| e.key == target).map(|e| (i, e.still)))
            .fold(None, |best: Option<(usize, T)>, (i, w)| match best {
                Some((_, bw)) if bw <= w => best,
                _ => Some((i, w)),
            });
        let Some((index, still)) = victim else { return };
        if target == entry.key && still > entry.still {
            return;
        }
        if let Some(slot) = self.entries.get_mut(index) {
            if let Some(old) = slot.replace(entry) {
                self.bump(old.key, false);
            }
            self.bump(entry.key, true);
        }
    }

    /// Recomputes every entry's cell with `key` (after the hard-iron estimate moved).
    pub(super) fn rekey(&mut self, key: impl Fn(&Entry<T>) -> Option<u16>) {
        self.counts = [0; KEYS];
        self.cells = [0; CELLS];
        for i in 0..N {
            let Some(Some(e)) = self.entries.get_mut(i) else {
                continue;
            };
            if let Some(k) = key(e) {
                e.key = k;
            }
            let k = e.key;
            self.bump(k, true);
        }
    }
}

impl<T: Real, const N: usize> Source for Reservoir<T, N> {
    type Item = Entry<T>;

    fn for_each<F: FnMut(&Entry<T>)>(&self, mut f: F) {
        for e in self.entries.iter().flatten() {
            f(e);
        }
    }

    fn count(&self) -> usize {
        self.len
    }
}

/// The unlabelled entries as quasi-static blocks for the accelerometer's sphere fit.
pub(super) struct Blocks<'a, T, const N: usize>(pub(super) &'a Reservoir<T, N>);

impl<T: Real, const N: usize> QuasiStatic<T> for Blocks<'_, T, N> {
    fn for_each_block<F: FnMut(usize, &Vector3<T>, &Vector3<T>)>(&self, mut f: F) {
        let third = T::one() / (T::one() + T::one() + T::one());
        self.0.for_each(|e| {
            if e.position.is_none() && e.count >= 2 && e.accel.norm() > T::zero() {
                let m2 = Vector3::repeat(e.accel_m2 * third);
                f(usize::from(e.count), &e.accel, &m2);
            }
        });
    }
}
