//! The misalignment step's input: a session's raw samples as stillness-weighted, optionally
//! smoothed `(a, m, w)` pairs ([`StillPairs`]).

use crate::fit::misalignment;
use crate::fit::still::{StillConfig, StillDetector};
use crate::fit::{Samples, Source};
use crate::{c, radians, AccelCalibration, MagCalibration, Real};
use core::cell::Cell;
use nalgebra::Vector3;

/// Longest delay line of [`StillPairs`]: half a still window.
const MAX_HALF_WINDOW: usize = 32;

/// Samples either side of a pair that [`StillPairs`] averages into it when smoothing.
const SMOOTH_HALF: usize = 2;

/// [`StillPairs`] averages a pair with its neighbours only where the field turns by at most
/// this angle (degrees) over the span: the direction of a centred mean then moves by about
/// `θ²/8` (0.08° at 6°), against a noise cut by up to five-fold.
const SMOOTH_MAX_TURN_DEG: f64 = 6.0;

/// Length of the delay line of [`StillPairs`]: half a still window plus the smoothing span.
const DELAY_LEN: usize = MAX_HALF_WINDOW + SMOOTH_HALF + 1;

/// Raw samples as misalignment pairs: both calibrations applied on the fly, each pair weighted
/// by its stillness (the still detector's weight of the window centred on it, through a delay
/// line of half a window) times the gravity weight of `| |a| − 1 g |`. Hand motion tilts the
/// accelerometer without changing |a| much, so stillness, not |a| alone, picks the samples whose
/// dip is trustworthy. Fixed memory: the detector's ring plus a delay line of 35 samples.
///
/// With `smooth`, each pair is the centred mean of the [`SMOOTH_HALF`] pairs either side and
/// itself (fewer at the ends). White jitter on the accelerometer biases the dip fit: noise
/// across `â` adds `σ²·(1 − (â·Q m̂)²)` to every squared residual, which a rotation can lower
/// by raising the dip where the coverage is uneven (measured: 0.3-0.6° of misalignment at
/// 0.03 g). Averaging five samples cuts that noise variance, and so the bias, five-fold; a
/// centred mean of a steadily turning vector keeps its direction to second order in the turn
/// over the window, and `a` and `m` are averaged alike.
pub(super) struct StillPairs<S, T> {
    samples: S,
    accel: AccelCalibration<T>,
    mag: MagCalibration<T>,
    still: StillConfig<T>,
    smooth: bool,
    /// Samples averaged into the pairs emitted so far, and those pairs (for the mean taps).
    taps: Cell<usize>,
    pairs: Cell<usize>,
}

impl<S, T> StillPairs<S, T> {
    pub(super) fn new(
        samples: S,
        accel: AccelCalibration<T>,
        mag: MagCalibration<T>,
        still: StillConfig<T>,
        smooth: bool,
    ) -> Self {
        StillPairs {
            samples,
            accel,
            mag,
            still,
            smooth,
            taps: Cell::new(0),
            pairs: Cell::new(0),
        }
    }

    /// Mean number of samples averaged into a pair over the visits so far (1 without smoothing).
    pub(super) fn mean_taps(&self) -> f64 {
        match self.pairs.get() {
            0 => 1.0,
            n => self.taps.get() as f64 / n as f64,
        }
    }
}

impl<S: Samples<T>, T: Real> Source for StillPairs<S, T> {
    type Item = misalignment::Pair<T>;

    fn for_each<F: FnMut(&Self::Item)>(&self, mut f: F) {
        let mut detector: StillDetector<T> = StillDetector::new(self.still);
        let half = ((detector.window_len().saturating_sub(1)) / 2).min(MAX_HALF_WINDOW - 1);
        // The pair emitted lags the newest by at least `lag`: half a window, or the smoothing
        // span when that is longer.
        let span = if self.smooth { SMOOTH_HALF } else { 0 };
        let lag = half.max(span);
        let mut delay = [(Vector3::zeros(), Vector3::zeros()); DELAY_LEN];
        let (mut pushed, mut emitted) = (0usize, 0usize);
        let tolerance = c(misalignment::DEFAULT_GRAVITY_TOLERANCE);
        // The pair `index`, averaged over up to `span` pairs either side (as many on each side,
        // non-finite ones left out), given that `pushed` pairs have arrived.
        let max_turn = radians(c::<T>(SMOOTH_MAX_TURN_DEG)).cos();
        let pair_at =
            |delay: &[(Vector3<T>, Vector3<T>); DELAY_LEN], index: usize, pushed: usize| {
                let mut h = span.min(index).min(pushed.saturating_sub(index + 1));
                // Only over a span the field turns little in: the blur grows with its square.
                while h > 0 {
                    let ends = (
                        delay.get((index - h) % DELAY_LEN),
                        delay.get((index + h) % DELAY_LEN),
                    );
                    let turn = match ends {
                        (Some((_, m0)), Some((_, m1))) => m0.dot(m1) / (m0.norm() * m1.norm()),
                        _ => T::zero(),
                    };
                    if turn >= max_turn {
                        break;
                    }
                    h -= 1;
                }
                self.taps.set(self.taps.get() + 2 * h + 1);
                self.pairs.set(self.pairs.get() + 1);
                let (mut a, mut m, mut n) = (Vector3::zeros(), Vector3::zeros(), 0usize);
                for i in index - h..=index + h {
                    if let Some((pa, pm)) = delay.get(i % DELAY_LEN) {
                        if pa.iter().chain(pm.iter()).all(|x| x.is_finite()) {
                            a += pa;
                            m += pm;
                            n += 1;
                        }
                    }
                }
                match delay.get(index % DELAY_LEN) {
                    Some(p) if n == 0 || h == 0 => *p,
                    _ => {
                        let nf = c::<T>(n as f64);
                        (a / nf, m / nf)
                    }
                }
            };
        let mut emit = |pair: (Vector3<T>, Vector3<T>), still: T| {
            let (a, m) = pair;
            let w = still * misalignment::gravity_weight(&a, tolerance);
            f(&(a, m, w));
        };
        let mut last_weight = T::zero();
        self.samples.for_each(|s| {
            let _ = detector.push(&s.accel, &s.mag);
            let pair = (self.accel.apply(&s.accel), self.mag.apply(&s.mag));
            if let Some(slot) = delay.get_mut(pushed % DELAY_LEN) {
                *slot = pair;
            }
            pushed += 1;
            if let Some((_, rel_var)) = detector.accel_window() {
                last_weight = quasi_static_weight(rel_var, self.still.accel_threshold);
                // The window now ends at `pushed − 1`; its centre is `pushed − 1 − half`.
                while emitted + lag < pushed {
                    emit(pair_at(&delay, emitted, pushed), last_weight);
                    emitted += 1;
                }
            } else if pushed - emitted > lag {
                // Before the first full window: no stillness known yet.
                emit(pair_at(&delay, emitted, pushed), T::zero());
                emitted += 1;
            }
        });
        while emitted < pushed {
            emit(pair_at(&delay, emitted, pushed), last_weight);
            emitted += 1;
        }
    }
}

/// The weight of a sample in the dip fit from the relative variance `rel_var` of the
/// accelerometer about its local mean (the square of its relative RMS deviation `rel_std`,
/// [`StillDetector::accel_window`]): the inverse of the variance it adds to the gravity
/// direction, relative to a still sample's, `1 / (1 + (rel_std / threshold)²)`. A still sample
/// weighs about 1; one that jitters by five times the still threshold weighs 1/26, so where every
/// sample jitters alike they all weigh alike and none of the orientations is thrown away.
pub(super) fn quasi_static_weight<T: Real>(rel_var: T, threshold: T) -> T {
    if !(rel_var.is_finite() && threshold > T::zero()) {
        return T::zero();
    }
    T::one() / (T::one() + rel_var / (threshold * threshold))
}
