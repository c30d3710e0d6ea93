//! One trait for every set of samples a fit visits: [`Source`], a sequence that can be replayed
//! (visited again, in the same order), with [`map`](Source::map),
//! [`filter_map`](Source::filter_map) and [`step_by`](Source::step_by) adapters that compute on
//! each visit and store nothing.
//!
//! Slices and arrays are sources; firmware implements [`Source`] for samples in flash or a log
//! it can replay, or wraps a closure with [`from_fn`]. The fits name the items they need through
//! the aliases [`Samples`](crate::fit::Samples), [`Labelled`](crate::fit::session::Labelled),
//! [`RunSamples`](crate::fit::alignment::RunSamples) and
//! [`Shots`](crate::fit::session::Shots).
//!
//! ```
//! use ecompass_core::fit::source::{from_fn, Source};
//!
//! let counts: [i16; 4] = [10, 20, 30, 40];
//! let doubled = counts[..].map(|&c| i32::from(c) * 2);
//! let mut seen = [0; 2];
//! let mut n = 0;
//! doubled.step_by(2).for_each(|&x| {
//!     seen[n] = x;
//!     n += 1;
//! });
//! assert_eq!(seen, [20, 60]);
//!
//! // A closure that replays a stream (here an array) on every visit.
//! let replay = from_fn(|f: &mut dyn FnMut(&i16)| counts.iter().for_each(|c| f(c)));
//! assert_eq!(replay.count(), 4);
//! ```

use core::marker::PhantomData;

/// A sequence of items that a fit may visit more than once, in the same order each time.
pub trait Source {
    /// What each visit yields.
    type Item;

    /// Calls `f` on every item, in order.
    fn for_each<F: FnMut(&Self::Item)>(&self, f: F);

    /// Calls `f` on items 0, `stride`, 2·`stride`, … (`stride` ≥ 1; 0 counts as 1). The default
    /// skips inside [`for_each`](Self::for_each); a source may skip cheaper (a [`Map`] skips
    /// before computing).
    fn for_each_every<F: FnMut(&Self::Item)>(&self, stride: usize, mut f: F) {
        let mut skip = 0usize;
        self.for_each(|item| {
            if skip > 0 {
                skip -= 1;
            } else {
                skip = stride.max(1) - 1;
                f(item);
            }
        });
    }

    /// Number of items (one visit).
    fn count(&self) -> usize {
        let mut n = 0usize;
        self.for_each(|_| n += 1);
        n
    }

    /// The items passed through `g`, computed on each visit.
    fn map<U, G: Fn(&Self::Item) -> U>(&self, g: G) -> Map<'_, Self, G> {
        Map { inner: self, g }
    }

    /// The items for which `g` gives `Some`, as what it gives, computed on each visit.
    fn filter_map<U, G: Fn(&Self::Item) -> Option<U>>(&self, g: G) -> FilterMap<'_, Self, G> {
        FilterMap { inner: self, g }
    }

    /// Every `stride`-th item (the first, then every `stride`-th after it).
    fn step_by(&self, stride: usize) -> StepBy<'_, Self> {
        StepBy {
            inner: self,
            stride: stride.max(1),
        }
    }
}

impl<I> Source for [I] {
    type Item = I;

    fn for_each<F: FnMut(&I)>(&self, f: F) {
        self.iter().for_each(f);
    }

    fn for_each_every<F: FnMut(&I)>(&self, stride: usize, f: F) {
        self.iter().step_by(stride.max(1)).for_each(f);
    }

    fn count(&self) -> usize {
        self.len()
    }
}

impl<I, const N: usize> Source for [I; N] {
    type Item = I;

    fn for_each<F: FnMut(&I)>(&self, f: F) {
        self.as_slice().for_each(f);
    }

    fn for_each_every<F: FnMut(&I)>(&self, stride: usize, f: F) {
        self.as_slice().for_each_every(stride, f);
    }

    fn count(&self) -> usize {
        N
    }
}

impl<S: Source + ?Sized> Source for &S {
    type Item = S::Item;

    fn for_each<F: FnMut(&S::Item)>(&self, f: F) {
        (**self).for_each(f);
    }

    fn for_each_every<F: FnMut(&S::Item)>(&self, stride: usize, f: F) {
        (**self).for_each_every(stride, f);
    }
}

/// See [`Source::map`].
#[derive(Debug, Clone, Copy)]
pub struct Map<'a, S: ?Sized, G> {
    inner: &'a S,
    g: G,
}

impl<S: Source + ?Sized, U, G: Fn(&S::Item) -> U> Source for Map<'_, S, G> {
    type Item = U;

    fn for_each<F: FnMut(&U)>(&self, mut f: F) {
        self.inner.for_each(|item| f(&(self.g)(item)));
    }

    fn for_each_every<F: FnMut(&U)>(&self, stride: usize, mut f: F) {
        self.inner.for_each_every(stride, |item| f(&(self.g)(item)));
    }
}

/// See [`Source::filter_map`].
#[derive(Debug, Clone, Copy)]
pub struct FilterMap<'a, S: ?Sized, G> {
    inner: &'a S,
    g: G,
}

impl<S: Source + ?Sized, U, G: Fn(&S::Item) -> Option<U>> Source for FilterMap<'_, S, G> {
    type Item = U;

    fn for_each<F: FnMut(&U)>(&self, mut f: F) {
        self.inner.for_each(|item| {
            if let Some(u) = (self.g)(item) {
                f(&u);
            }
        });
    }
}

/// See [`Source::step_by`].
#[derive(Debug, Clone, Copy)]
pub struct StepBy<'a, S: ?Sized> {
    inner: &'a S,
    stride: usize,
}

impl<S: Source + ?Sized> Source for StepBy<'_, S> {
    type Item = S::Item;

    fn for_each<F: FnMut(&S::Item)>(&self, f: F) {
        self.inner.for_each_every(self.stride, f);
    }

    fn for_each_every<F: FnMut(&S::Item)>(&self, stride: usize, f: F) {
        self.inner
            .for_each_every(self.stride.saturating_mul(stride.max(1)), f);
    }
}

/// A source from a closure that calls its argument once per item, the same items in the same
/// order on every call ([`from_fn`]).
pub struct FromFn<I, V> {
    visit: V,
    item: PhantomData<fn(&I)>,
}

impl<I, V: Clone> Clone for FromFn<I, V> {
    fn clone(&self) -> Self {
        FromFn {
            visit: self.visit.clone(),
            item: PhantomData,
        }
    }
}

impl<I, V> core::fmt::Debug for FromFn<I, V> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("FromFn")
    }
}

/// A [`Source`] from a closure `visit(f)` that calls `f` on every item, in order.
pub fn from_fn<I, V: Fn(&mut dyn FnMut(&I))>(visit: V) -> FromFn<I, V> {
    FromFn {
        visit,
        item: PhantomData,
    }
}

impl<I, V: Fn(&mut dyn FnMut(&I))> Source for FromFn<I, V> {
    type Item = I;

    fn for_each<F: FnMut(&I)>(&self, mut f: F) {
        (self.visit)(&mut f);
    }
}
