//! The calibrator's intake: consecutive samples averaged into short blocks, each held back until
//! the still detector's window centred on it gives its quasi-static weight.

use super::reservoir::Entry;
use crate::fit::alignment::Run;
use crate::fit::numeric::Welford;
use crate::fit::Position;
use crate::{c, Real};
use nalgebra::Vector3;

/// `cos 6°`: a block ends when the field has turned by more than 6° since its first sample
/// (the mean of a turning vector is shorter by about `θ²/24`, and its direction blurs). A
/// constant: the intake compares with it twice a sample, where a cosine would cost more than
/// the rest of the comparison.
const MAX_TURN_COS: f64 = 0.994_521_895_368_273_3;

/// Blocks held back for their weight; when more are waiting (short blocks of a fast turn), the
/// oldest takes the newest window's weight.
pub(super) const PENDING: usize = 8;

/// The block being filled.
#[derive(Debug, Clone, Copy)]
pub(super) struct Block<T> {
    accel: Welford<T>,
    mag: Welford<T>,
    /// Index of its first sample.
    start: usize,
    /// Direction of its first field reading (relative to the hard-iron estimate then).
    first: Vector3<T>,
    position: Option<Position>,
    run: Option<Run>,
    /// Its samples have accelerometer readings (else it is of a magnetometer-only log).
    accel_ok: bool,
}

impl<T: Real> Block<T> {
    pub(super) fn new() -> Self {
        Block {
            accel: Welford::new(),
            mag: Welford::new(),
            start: 0,
            first: Vector3::zeros(),
            position: None,
            run: None,
            accel_ok: true,
        }
    }

    /// Whether a sample with these labels and field direction `direction` (unit) may join:
    /// the same labels, an accelerometer reading as the others have (or not), fewer than `len`
    /// samples, a turn within 6° ([`MAX_TURN_COS`]).
    pub(super) fn admits(
        &self,
        position: Option<Position>,
        run: Option<Run>,
        direction: &Vector3<T>,
        len: usize,
        accel_ok: bool,
    ) -> bool {
        self.accel.n == 0
            || (self.accel.n < len
                && self.position == position
                && self.run == run
                && self.accel_ok == accel_ok
                && self.first.dot(direction) >= c::<T>(MAX_TURN_COS))
    }

    /// Adds sample number `index`.
    #[inline]
    pub(super) fn add(
        &mut self,
        index: usize,
        accel: &Vector3<T>,
        mag: &Vector3<T>,
        direction: &Vector3<T>,
        labels: (Option<Position>, Option<Run>),
        accel_ok: bool,
    ) {
        if self.accel.n == 0 {
            self.start = index;
            self.first = *direction;
            (self.position, self.run) = labels;
            self.accel_ok = accel_ok;
        }
        self.accel.add(accel);
        self.mag.add(mag);
    }

    /// Samples in the block.
    pub(super) fn len(&self) -> usize {
        self.accel.n
    }

    /// Drops the block's samples.
    pub(super) fn clear(&mut self) {
        *self = Block::new();
    }

    /// Closes the block: the entry (without weight or cell yet) and the index of its centre.
    pub(super) fn take(&mut self) -> Option<(Entry<T>, usize)> {
        if self.accel.n == 0 {
            return None;
        }
        let n = self.accel.n;
        let entry = Entry {
            accel: self.accel.mean,
            mag: self.mag.mean,
            accel_m2: self.accel.m2.sum(),
            count: u16::try_from(n).unwrap_or(u16::MAX),
            still: T::zero(),
            position: self.position,
            run: self.run,
            key: 0,
        };
        let centre = self.start + (n - 1) / 2;
        *self = Block::new();
        Some((entry, centre))
    }
}

/// Whether the field relative to the hard-iron estimate moved from `a` to `b` (each with its
/// length) by more than a block may hold: a turn beyond 6° ([`MAX_TURN_COS`]) or a change of
/// length beyond 10 %.
#[inline]
pub(super) fn jumps<T: Real>((a, na): (Vector3<T>, T), (b, nb): (Vector3<T>, T)) -> bool {
    if !(na > T::zero() && nb > T::zero()) {
        return true;
    }
    a.dot(&b) < c::<T>(MAX_TURN_COS) * na * nb || !(nb > c::<T>(0.9) * na && nb < c::<T>(1.1) * na)
}

/// Closed blocks waiting for the window centred on them, oldest first.
#[derive(Debug, Clone, Copy)]
pub(super) struct Pending<T> {
    queue: [Option<(Entry<T>, usize)>; PENDING],
    head: usize,
    len: usize,
}

impl<T: Real> Pending<T> {
    pub(super) fn new() -> Self {
        Pending {
            queue: [None; PENDING],
            head: 0,
            len: 0,
        }
    }

    /// Queues a block; when the queue is full, returns the oldest to be weighed now.
    pub(super) fn push(&mut self, block: (Entry<T>, usize)) -> Option<(Entry<T>, usize)> {
        let evicted = (self.len == PENDING).then(|| self.pop()).flatten();
        if let Some(slot) = self.queue.get_mut((self.head + self.len) % PENDING) {
            *slot = Some(block);
            self.len += 1;
        }
        evicted
    }

    /// The oldest block, when its centre is at or before `centre`.
    pub(super) fn pop_until(&mut self, centre: usize) -> Option<(Entry<T>, usize)> {
        match self.queue.get(self.head) {
            Some(Some((_, c))) if self.len > 0 && *c <= centre => self.pop(),
            _ => None,
        }
    }

    /// The oldest block.
    pub(super) fn pop(&mut self) -> Option<(Entry<T>, usize)> {
        if self.len == 0 {
            return None;
        }
        let block = self.queue.get_mut(self.head).and_then(Option::take);
        self.head = (self.head + 1) % PENDING;
        self.len -= 1;
        block
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::indexing_slicing)]
mod tests {
    use super::*;

    #[test]
    fn the_turn_constant_is_the_cosine_of_the_turn_limit() {
        let exact = 6f64.to_radians().cos();
        assert!(
            (MAX_TURN_COS - exact).abs() < 1e-15,
            "{MAX_TURN_COS} vs {exact}"
        );
    }
}
