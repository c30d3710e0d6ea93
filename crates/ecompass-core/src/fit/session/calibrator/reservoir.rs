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
    key_in(coverage::cell_of(mag)?, accel)
}

/// The orientation cell of a block whose field lies in [`coverage`] cell `cell`.
pub(super) fn key_in<T: Real>(cell: usize, accel: &Vector3<T>) -> Option<u16> {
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
///
/// The entries of each field cell are chained (`heads`, `next`), so that finding the one to
/// replace reads one cell's entries, not all `N`: `2 N + 144` bytes buy an offer that costs
/// about `N / cells visited` instead of `N`.
#[derive(Debug, Clone)]
pub(super) struct Reservoir<T, const N: usize> {
    entries: [Option<Entry<T>>; N],
    len: usize,
    counts: [u16; KEYS],
    cells: [u16; CELLS],
    /// The first entry of each field cell's chain ([`END`]: none).
    heads: [u16; CELLS],
    /// The next entry of the same field cell's chain ([`END`]: the last).
    next: [u16; N],
    /// Entries replaced or turned away since the start.
    pub(super) replaced: usize,
    /// The least still entry of one key, while known: `(key, index)`. A still device fills one
    /// key, whose chain then holds nearly every entry: each offer replaced its least still
    /// entry after reading all `N` (at 4096 entries, two thirds of a 300 000-sample fit whose
    /// device lay still for most of it); this keeps the answer of the last search.
    least: Option<(u16, u16)>,
    /// The most crowded field cell (the first of equals) and its count, while known: every
    /// offer to a full reservoir asks for it, and scanning the [`CELLS`] counts each time was
    /// 11 % of a 256-block calibrator's host time. A count that grows keeps it known; a count
    /// of it that shrinks forgets it.
    crowded: Option<(usize, u16)>,
}

/// The end of a chain of entries.
const END: u16 = u16::MAX;

/// The field cell of a key.
fn cell(key: u16) -> usize {
    usize::from(key) / 6
}

impl<T: Real, const N: usize> Reservoir<T, N> {
    /// The chains index entries with `u16`, [`END`] excluded.
    const FITS_U16: () = assert!(
        N < END as usize,
        "a reservoir holds fewer than 65 535 entries"
    );

    pub(super) fn new() -> Self {
        let () = Self::FITS_U16;
        Reservoir {
            entries: [None; N],
            len: 0,
            counts: [0; KEYS],
            cells: [0; CELLS],
            heads: [END; CELLS],
            next: [END; N],
            replaced: 0,
            least: None,
            crowded: None,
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
        let c = cell(key);
        if let Some(n) = self.cells.get_mut(c) {
            step(n);
            self.crowded = match self.crowded {
                Some((i, most)) if up && (*n > most || (*n == most && c < i)) => Some((c, *n)),
                Some((i, _)) if !up && i == c => None,
                known => known,
            };
        }
    }

    /// The most crowded field cell (the first of equals) and its count.
    fn most_crowded(&mut self) -> (usize, u16) {
        let known = self.crowded.unwrap_or_else(|| {
            self.cells
                .iter()
                .enumerate()
                .fold(
                    (0usize, 0u16),
                    |(k, m), (i, n)| if *n > m { (i, *n) } else { (k, m) },
                )
        });
        self.crowded = Some(known);
        known
    }

    /// Puts entry `index` (holding `key`) at the head of its field cell's chain.
    fn link(&mut self, index: usize, key: u16) {
        let (Some(head), Some(next)) = (self.heads.get_mut(cell(key)), self.next.get_mut(index))
        else {
            return;
        };
        *next = *head;
        // `index < N < END`: it fits.
        *head = index as u16;
    }

    /// Takes entry `index` out of the chain of field cell `c`, whose entry `before` precedes
    /// it ([`END`]: it is the head).
    fn unlink(&mut self, index: usize, before: u16, c: usize) {
        let after = self.next.get(index).copied().unwrap_or(END);
        let link = if before == END {
            self.heads.get_mut(c)
        } else {
            self.next.get_mut(usize::from(before))
        };
        if let Some(link) = link {
            *link = after;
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

    /// The least still entry holding `key` (of equals, the first in index order), with the
    /// entry before it in its cell's chain and its weight.
    fn least_still(&self, key: u16) -> Option<(usize, u16, T)> {
        let mut best: Option<(usize, u16, T)> = None;
        let (mut before, mut at) = (END, self.heads.get(cell(key)).copied().unwrap_or(END));
        while let Some(Some(e)) = self.entries.get(usize::from(at)) {
            let i = usize::from(at);
            let better = |(b, _, w): (usize, u16, T)| e.still < w || (e.still == w && i < b);
            if e.key == key && best.is_none_or(better) {
                best = Some((i, before, e.still));
            }
            before = at;
            at = self.next.get(i).copied().unwrap_or(END);
        }
        best
    }

    /// Offers an entry; it is kept or turned away as the type's rule says.
    pub(super) fn offer(&mut self, entry: Entry<T>) {
        if let Some(slot) = self.entries.get_mut(self.len) {
            *slot = Some(entry);
            self.link(self.len, entry.key);
            self.keep_least(self.len, None, &entry);
            self.len += 1;
            self.bump(entry.key, true);
            return;
        }
        self.replaced += 1;
        let own_cell = cell(entry.key);
        let own = self.cells.get(own_cell).copied().unwrap_or(0);
        let (crowded, most) = self.most_crowded();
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
        // Within its own field cell the entry replaced stays on the same chain: no search for
        // its predecessor, and the last search's answer serves while it holds.
        let same_cell = cell(target) == own_cell;
        let known = self
            .least
            .filter(|&(k, _)| same_cell && k == target)
            .and_then(|(_, i)| {
                let e = self.entries.get(usize::from(i)).copied().flatten()?;
                Some((usize::from(i), END, e.still))
            });
        let Some((index, before, still)) = known.or_else(|| self.least_still(target)) else {
            return;
        };
        self.least = u16::try_from(index).ok().map(|i| (target, i));
        if target == entry.key && still > entry.still {
            return;
        }
        if !same_cell {
            self.unlink(index, before, cell(target));
        }
        let old = self
            .entries
            .get_mut(index)
            .and_then(|slot| slot.replace(entry));
        if let Some(old) = &old {
            self.bump(old.key, false);
        }
        self.bump(entry.key, true);
        if !same_cell {
            self.link(index, entry.key);
        }
        self.keep_least(index, old.as_ref(), &entry);
    }

    /// Keeps [`least`](Self::least) true once entry `index`, which held `old`, holds `new`.
    fn keep_least(&mut self, index: usize, old: Option<&Entry<T>>, new: &Entry<T>) {
        let Some((key, at)) = self.least else { return };
        let at = usize::from(at);
        if index == at {
            // The least entry itself: still the least when as still and of the same key.
            let least = old.is_some_and(|o| new.key == key && new.still <= o.still);
            if !least {
                self.least = None;
            }
            return;
        }
        let Some(Some(current)) = self.entries.get(at) else {
            self.least = None;
            return;
        };
        // An entry of the key less still than the least (or as still, before it) is the least;
        // one leaving the key was no less still than it.
        let before = new.still < current.still || (new.still == current.still && index < at);
        if new.key == key && before {
            self.least = u16::try_from(index).ok().map(|i| (key, i));
        }
    }

    /// Recomputes every entry's cell with `key` (after the hard-iron estimate moved).
    pub(super) fn rekey(&mut self, key: impl Fn(&Entry<T>) -> Option<u16>) {
        self.least = None;
        self.counts = [0; KEYS];
        self.cells = [0; CELLS];
        self.crowded = None;
        self.heads = [END; CELLS];
        for i in 0..self.len {
            let Some(Some(e)) = self.entries.get_mut(i) else {
                continue;
            };
            if let Some(k) = key(e) {
                e.key = k;
            }
            let k = e.key;
            self.bump(k, true);
            self.link(i, k);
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

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::indexing_slicing)]
mod tests {
    use super::*;

    /// A small deterministic generator (64-bit LCG, high bits).
    struct Lcg(u64);

    impl Lcg {
        fn next(&mut self) -> u64 {
            self.0 = self
                .0
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            self.0 >> 33
        }
    }

    fn entry(key: u16, still: f64) -> Entry<f64> {
        Entry {
            accel: Vector3::zeros(),
            mag: Vector3::new(f64::from(key), still, 0.0),
            accel_m2: 0.0,
            count: 1,
            still,
            position: None,
            run: None,
            key,
        }
    }

    /// The replacement rule of [`Reservoir::offer`] restated over a plain list, every entry
    /// scanned: the index replaced, or `None` when the entry is turned away.
    fn reference_victim(entries: &[Entry<f64>], new: &Entry<f64>) -> Option<usize> {
        let key_count = |k: u16| entries.iter().filter(|e| e.key == k).count();
        let cell_count = |c: usize| {
            entries
                .iter()
                .filter(|e| usize::from(e.key) / 6 == c)
                .count()
        };
        let crowded_key = |c: usize| {
            (0..6)
                .map(|f| (c * 6 + f) as u16)
                .fold((0u16, 0usize), |b, k| {
                    if key_count(k) > b.1 {
                        (k, key_count(k))
                    } else {
                        b
                    }
                })
        };
        let own_cell = usize::from(new.key) / 6;
        let (crowded, most) = (0..CELLS).fold((0, 0), |b, c| {
            if cell_count(c) > b.1 {
                (c, cell_count(c))
            } else {
                b
            }
        });
        let target = if most > cell_count(own_cell) + 1 {
            crowded_key(crowded).0
        } else {
            let (key, n) = crowded_key(own_cell);
            if n > key_count(new.key) + 1 {
                key
            } else {
                new.key
            }
        };
        let (index, victim) = entries
            .iter()
            .enumerate()
            .filter(|(_, e)| e.key == target)
            .fold(None, |b: Option<(usize, &Entry<f64>)>, (i, e)| match b {
                Some((_, v)) if v.still <= e.still => b,
                _ => Some((i, e)),
            })?;
        (target != new.key || victim.still <= new.still).then_some(index)
    }

    #[test]
    fn the_chained_search_replaces_what_a_scan_of_every_entry_would() {
        const N: usize = 48;
        let mut rng = Lcg(7);
        let mut reservoir: Reservoir<f64, N> = Reservoir::new();
        let mut plain: Vec<Entry<f64>> = Vec::new();
        let mut replaced = 0;
        for step in 0..20_000 {
            // Few cells, so that they crowd; weights on a coarse grid, so that they tie. For a
            // while one key only, as a device lying still gives.
            let key = (rng.next() % 5 * 6 * 7 + rng.next() % 6) as u16;
            let key = if (5_000..8_000).contains(&step) {
                3
            } else {
                key
            };
            let still = (rng.next() % 5) as f64 / 4.0;
            let new = entry(key, still);
            if plain.len() < N {
                plain.push(new);
            } else if let Some(i) = reference_victim(&plain, &new) {
                plain[i] = new;
                replaced += 1;
            }
            reservoir.offer(new);
            if step % 1000 == 999 {
                // Rekeying with the same keys keeps everything and rebuilds the chains.
                reservoir.rekey(|e| Some(e.key));
            }
            let kept: Vec<Entry<f64>> = reservoir.entries.iter().flatten().copied().collect();
            assert_eq!(kept, plain, "step {step}");
        }
        assert!(
            replaced > 1000,
            "the test must exercise replacements: {replaced}"
        );
        // Every entry is on its field cell's chain exactly once.
        let mut seen = [0usize; N];
        for (c, head) in reservoir.heads.iter().enumerate() {
            let mut at = *head;
            while at != END {
                let i = usize::from(at);
                assert_eq!(cell(plain[i].key), c);
                seen[i] += 1;
                at = reservoir.next[i];
            }
        }
        assert_eq!(seen, [1; N]);
    }
}
