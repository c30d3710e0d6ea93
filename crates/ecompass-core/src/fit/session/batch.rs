//! The pipeline's front for a whole recording ([`calibrate`](super::calibrate)): every sample at
//! hand, visited as often as a step needs.

use super::{accel_step, pairs, quality, AccelInput, AccelStep, CalibrateError, Front, Labelled};
use super::{Recorded, SessionOptions, Taps};
use crate::fit::alignment::{RunSample, RunSamples};
use crate::fit::field_hold::{FieldHold, Item};
use crate::fit::{misalignment, Samples, Source};
use crate::{AccelCalibration, Calibration, MagCalibration, Real};
use core::marker::PhantomData;

/// Every sample of a recording, labels dropped.
pub(super) fn all<T: Real, L: Labelled<T> + ?Sized>(data: &L) -> impl Samples<T> + '_ {
    data.map(|r| *r.sample())
}

/// Only the unlabelled samples of a recording (the rotation part of a session).
pub(super) fn unlabelled<T: Real, L: Labelled<T> + ?Sized>(data: &L) -> impl Samples<T> + '_ {
    data.filter_map(|r| r.position().is_none().then(|| *r.sample()))
}

/// A recording's samples with the field of those that repeat a magnetometer reading
/// interpolated ([`FieldHold`]), as the streaming calibrator takes them, through `g`: what the
/// magnetometer's steps read.
pub(super) struct Held<'a, L: ?Sized, T, G> {
    data: &'a L,
    g: G,
    real: PhantomData<T>,
}

/// [`Held`] samples of `data` through `g`.
pub(super) fn held<T, L: ?Sized, U, G: Fn(&Item<T>) -> Option<U>>(
    data: &L,
    g: G,
) -> Held<'_, L, T, G> {
    Held {
        data,
        g,
        real: PhantomData,
    }
}

impl<T, L, U, G> Source for Held<'_, L, T, G>
where
    T: Real,
    L: Labelled<T> + ?Sized,
    G: Fn(&Item<T>) -> Option<U>,
{
    type Item = U;

    fn for_each<F: FnMut(&U)>(&self, mut f: F) {
        let mut hold = FieldHold::new();
        let mut out = |item: &Item<T>| {
            if let Some(u) = (self.g)(item) {
                f(&u);
            }
        };
        self.data.for_each(|r| {
            let item = (*r.sample(), r.position(), r.run());
            if let Some(n) = hold.push(&item) {
                release(&hold, n, &mut out);
                out(&item);
            }
        });
        let n = hold.finish();
        release(&hold, n, &mut out);
    }
}

/// Calls `out` on the `n` samples `hold` released.
fn release<T: Real>(hold: &FieldHold<T>, n: usize, out: &mut impl FnMut(&Item<T>)) {
    for k in 0..n {
        if let Some(item) = hold.released(k) {
            out(&item);
        }
    }
}

/// A whole recording and where its accelerometer calibration comes from.
pub(super) struct Batch<'a, A: ?Sized, M: ?Sized, T> {
    pub(super) accel_input: AccelInput<'a, A, T>,
    pub(super) data: &'a M,
}

impl<S: Samples<T>, T: Real> Taps for pairs::StillPairs<S, T> {
    fn mean_taps(&self) -> f64 {
        pairs::StillPairs::mean_taps(self)
    }
}

impl<T, A, M> Front<T> for Batch<'_, A, M, T>
where
    T: Real,
    A: Labelled<T> + ?Sized,
    M: Labelled<T> + ?Sized,
{
    fn accelerometer(
        &self,
        options: &SessionOptions<T>,
    ) -> Result<AccelStep<T>, CalibrateError<T>> {
        accel_step::fit_accelerometer(self.accel_input, self.data, options)
    }

    fn samples(&self) -> impl Samples<T> + '_ {
        held(self.data, |item| Some(item.0))
    }

    fn unit_scale(
        &self,
        calibration: &AccelCalibration<T>,
        options: &SessionOptions<T>,
    ) -> AccelCalibration<T> {
        accel_step::unit_scale(calibration, &unlabelled(self.data), &options.still)
    }

    fn dip_pairs(
        &self,
        accel: AccelCalibration<T>,
        mag: MagCalibration<T>,
        options: &SessionOptions<T>,
    ) -> impl misalignment::Pairs<T> + Taps + '_ {
        let samples = held(self.data, |item| Some(item.0));
        pairs::StillPairs::new(samples, accel, mag, options.still, true)
    }

    fn white_noise(
        &self,
        accel: AccelCalibration<T>,
        mag: MagCalibration<T>,
        options: &SessionOptions<T>,
    ) -> Option<T> {
        let samples = held(self.data, |item| Some(item.0));
        quality::dip_white_noise(&pairs::StillPairs::new(
            &samples,
            accel,
            mag,
            options.still,
            false,
        ))
    }

    fn has_runs(&self) -> bool {
        let mut has_runs = false;
        self.data.for_each(|r| has_runs |= r.run().is_some());
        has_runs
    }

    fn run_samples(&self, unaligned: Calibration<T>) -> impl RunSamples<T> + '_ {
        held(self.data, move |(s, _, run): &Item<T>| {
            run.map(|run| {
                RunSample::new(
                    unaligned.accel.apply(&s.accel),
                    unaligned.mag.apply(&s.mag),
                    Some(run),
                )
            })
        })
    }

    fn inputs(&self) -> usize {
        self.data.count()
    }
}
