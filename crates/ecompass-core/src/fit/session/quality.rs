//! The quality figures of a calibration that the verdict judges: the dip and its spread, the
//! white part of that spread, and the heading uncertainty from the fit itself.

use crate::fit::accel::{AccelFit, AccelMethod};
use crate::fit::ellipsoid::EllipsoidFit;
use crate::fit::misalignment::{Misalignment, MisalignmentError, Pairs};
use crate::fit::numeric::{at_least, at_most};
use crate::{c, Real};
use nalgebra::Vector3;

/// Weighted mean and RMS spread of the dip over `(a, m, w)` pairs (used when the misalignment
/// fit did not give them, and for shots); `None` when no pair has a usable accelerometer
/// reading.
pub(super) fn dip_statistics<T: Real, P: Pairs<T> + ?Sized>(pairs: &P) -> Option<(T, T)> {
    let (mut w_sum, mut s_sum, mut s2_sum) = (T::zero(), T::zero(), T::zero());
    pairs.for_each_pair(|a, m, w| {
        let denominator = a.norm() * m.norm();
        if w > T::zero() && denominator > T::zero() {
            let sin_dip = (a.dot(m) / denominator).max(-T::one()).min(T::one());
            if sin_dip.is_finite() {
                let dip = sin_dip.asin();
                w_sum += w;
                s_sum += w * dip;
                s2_sum += w * dip * dip;
            }
        }
    });
    if !(w_sum > T::zero()) {
        return None;
    }
    let mean = s_sum / w_sum;
    let var = (s2_sum / w_sum - mean * mean).max(T::zero());
    Some((mean, var.sqrt()))
}

/// The white (sample-to-sample) part of the dip's scatter, radians: from the weighted mean
/// square difference of consecutive samples' dips, half of which is the variance of noise that
/// is independent from sample to sample; a smooth change of the dip (a magnet passing, a
/// misalignment) hardly moves consecutive samples apart. `None` with fewer than 16 pairs.
pub(super) fn dip_white_noise<T: Real, P: Pairs<T> + ?Sized>(pairs: &P) -> Option<T> {
    let mut steps = DipSteps::new();
    pairs.for_each_pair(|a, m, w| steps.add(a, m, w));
    steps.white_noise()
}

/// The running sums of [`dip_white_noise`], one pair of readings at a time (the streaming
/// calibrator feeds it as the samples arrive, the batch pipeline from its pairs).
///
/// The step between consecutive dips δ₀, δ₁ is taken as `sin(δ₁ − δ₀)`
/// (`sin δ₁ cos δ₀ − cos δ₁ sin δ₀`: a square root per reading instead of an arcsine): it is
/// short of the angle by `d³/6`, a relative error below 0.17 % for steps up to 0.1 rad
/// (5.7°), far below the noise figure's own sampling error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct DipSteps<T> {
    /// The last reading's (sin δ, cos δ, weight); `None` after a gap.
    previous: Option<(T, T, T)>,
    sum_w: T,
    sum_d2: T,
    pairs: usize,
}

impl<T: Real> DipSteps<T> {
    /// No readings yet.
    pub(super) fn new() -> Self {
        DipSteps {
            previous: None,
            sum_w: T::zero(),
            sum_d2: T::zero(),
            pairs: 0,
        }
    }

    /// Adds the next reading: gravity direction `a`, field `m` (any scale), weight `w`. A
    /// zero, non-finite or unweighted reading breaks the chain of consecutive pairs.
    #[inline]
    pub(super) fn add(&mut self, a: &Vector3<T>, m: &Vector3<T>, w: T) {
        // Square roots by `Real::fast_sqrt` (correctly rounded like nalgebra's: the same bits;
        // the FPU's instruction on a Cortex-M4F, where this runs once a sample).
        let denominator = (a.norm_squared() * m.norm_squared()).fast_sqrt();
        let sin_dip = a.dot(m) / denominator;
        if !(denominator > T::zero() && sin_dip.is_finite() && w > T::zero()) {
            self.previous = None;
            return;
        }
        let sin_dip = at_most(at_least(sin_dip, -T::one()), T::one());
        let cos_dip = (T::one() - sin_dip * sin_dip).fast_sqrt();
        if let Some((sin0, cos0, w0)) = self.previous {
            let weight = at_most(w, w0);
            let d = sin_dip * cos0 - cos_dip * sin0;
            self.sum_w += weight;
            self.sum_d2 += weight * d * d;
            self.pairs += 1;
        }
        self.previous = Some((sin_dip, cos_dip, w));
    }

    /// The white noise of the dip (radians) from the pairs so far; `None` with fewer than 16.
    pub(super) fn white_noise(&self) -> Option<T> {
        if self.pairs < 16 || !(self.sum_w > T::zero()) {
            return None;
        }
        let white = (self.sum_d2 / self.sum_w / c(2.0)).sqrt();
        white.is_finite().then_some(white)
    }
}

/// The calibration's own heading uncertainty (1σ, radians): an error of the calibrated field
/// direction of angle ε moves the heading by about ε/cos δ; a tilt error τ by about τ·tan δ.
pub(super) fn heading_uncertainty<T: Real>(
    mag: &EllipsoidFit<T>,
    misalignment: &Result<Misalignment<T>, MisalignmentError<T>>,
    accel: Option<&AccelFit<T>>,
    dip: T,
) -> T {
    let cos_dip = dip.cos().abs().max(c(0.05));
    let tan_dip = dip.sin().abs() / cos_dip;
    let conditioning = mag.conditioning;
    // Centre and matrix standard deviations, relative to the radius: direction errors.
    let radius = mag.ellipsoid.field_scale();
    let centre = if radius > T::zero() {
        conditioning.centre_std.norm() / radius
    } else {
        T::zero()
    };
    let matrix = conditioning.matrix_std;
    let rotation = misalignment.map_or(T::zero(), |m| m.rotation_std);
    let direction2 = centre * centre + matrix * matrix + rotation * rotation;
    let tilt = accel.map_or(T::zero(), |fit| {
        if fit.method == AccelMethod::SphereOnly {
            // No positions: the sphere's offset, known to about σ·√(3/n) per axis over n
            // directions with |A| noise σ (the blocks of a hand-held rotation share its hand
            // accelerations, so n counts the distinct directions, not the blocks); or, when
            // larger, the direction error its covariance gives, centre and matrix (few poses
            // far apart: a rotation sampled at a few hertz, 2-5° off where the offset alone
            // promised 1.6-1.8°).
            return fit.sphere.as_ref().map_or(T::zero(), |sphere| {
                let n = c::<T>(sphere.distinct.max(1) as f64);
                let offset = sphere.rms * (c::<T>(3.0) / n).sqrt();
                at_least(sphere.direction_std, offset)
            });
        }
        let n = fit.positions().count();
        if n == 0 {
            return T::zero();
        }
        let sum2 = fit
            .positions()
            .fold(T::zero(), |acc, p| acc + p.residual.norm_squared());
        // Residual RMS over the positions, shrunk by √n for the averaged fit.
        (sum2 / c::<T>(n as f64)).sqrt() / c::<T>(n as f64).sqrt()
    });
    let estimate = (direction2 / (cos_dip * cos_dip) + tilt * tilt * tan_dip * tan_dip).sqrt();
    if estimate.is_finite() {
        estimate
    } else {
        T::max_value().unwrap_or_else(T::one)
    }
}
