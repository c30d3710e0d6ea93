//! Numeric building blocks shared by the fits: block-wise sums, normal-equation accumulators,
//! a fixed-bin logarithmic histogram for robust scales, and small linear-algebra checks.
//!
//! Everything here is fixed-size (no heap) and generic over [`Real`]; the fits' results depend
//! on the exact order of the floating-point operations in these helpers, so changes here change
//! every fit's figures.

use crate::{c, Real};
use nalgebra::{SMatrix, SVector};

type M9<T> = SMatrix<T, 9, 9>;
type V9<T> = SVector<T, 9>;

/// Normal equations `Σ w·a·aᵀ`, `Σ w·t·a` accumulated in blocks of 512 points, so rounding
/// grows like `(512 + n/512)·ε` instead of `n·ε` (matters for f32 over 10⁵ points). The block
/// sums are plain arrays updated with zipped iterators, which the compiler unrolls and
/// vectorises (a 9×9 rank-1 update is the inner loop of every pass).
pub(crate) struct Normal<T> {
    h: M9<T>,
    g: V9<T>,
    block_h: [[T; 9]; 9],
    block_g: [T; 9],
    in_block: u32,
}

impl<T: Real> Normal<T> {
    pub(crate) fn new() -> Self {
        Normal {
            h: M9::zeros(),
            g: V9::zeros(),
            block_h: [[T::zero(); 9]; 9],
            block_g: [T::zero(); 9],
            in_block: 0,
        }
    }

    /// `H += weight·a·aᵀ`, `g += weight·target·a`.
    #[inline]
    pub(crate) fn add(&mut self, a: &[T; 9], weight: T, target: T) {
        self.add_split(a, weight, weight * target);
    }

    /// `H += h_weight·a·aᵀ`, `g += g_weight·a`.
    #[inline]
    pub(crate) fn add_split(&mut self, a: &[T; 9], h_weight: T, g_weight: T) {
        if h_weight != T::zero() {
            // The full 81 multiply-adds: fixed trip counts, unrolled and vectorised (an
            // upper-triangle loop is half the arithmetic but does not vectorise).
            for (row, &ai) in self.block_h.iter_mut().zip(a.iter()) {
                let wi = h_weight * ai;
                for (e, &aj) in row.iter_mut().zip(a.iter()) {
                    *e += wi * aj;
                }
            }
        }
        for (e, &ai) in self.block_g.iter_mut().zip(a.iter()) {
            *e += g_weight * ai;
        }
        self.in_block += 1;
        if self.in_block == 512 {
            self.flush();
        }
    }

    fn flush(&mut self) {
        self.h += M9::from_fn(|i, j| {
            self.block_h
                .get(i)
                .and_then(|row| row.get(j))
                .copied()
                .unwrap_or(T::zero())
        });
        self.g += V9::from(self.block_g);
        self.block_h = [[T::zero(); 9]; 9];
        self.block_g = [T::zero(); 9];
        self.in_block = 0;
    }

    pub(crate) fn finish(mut self) -> (M9<T>, V9<T>) {
        self.flush();
        (self.h, self.g)
    }
}

/// Weighted histogram of |r| with 4 bins per octave over `[2⁻³², 2⁸)`, plus an underflow bin
/// (bin 0) and the last bin catching everything above. The bin is read from the exponent and
/// top two mantissa bits of the `f64` value, so filling costs no logarithm.
pub(crate) struct Histogram<T> {
    bins: [T; HIST_BINS],
    total: T,
}

const HIST_MIN_EXP: i64 = -32;
const HIST_OCTAVES: usize = 40;
const HIST_BINS: usize = 1 + 4 * HIST_OCTAVES;

impl<T: Real> Histogram<T> {
    pub(crate) fn new() -> Self {
        Histogram {
            bins: [T::zero(); HIST_BINS],
            total: T::zero(),
        }
    }

    #[inline]
    pub(crate) fn add(&mut self, value: T, weight: T) {
        let v: f64 = nalgebra::try_convert::<T, f64>(value.abs()).unwrap_or(f64::INFINITY);
        if let Some(bin) = self.bins.get_mut(hist_bin(v)) {
            *bin += weight;
        }
        self.total += weight;
    }

    /// The weighted median, interpolated linearly inside its bin; `None` when empty.
    fn median(&self) -> Option<T> {
        if self.total <= T::zero() {
            return None;
        }
        let half = self.total * c::<T>(0.5);
        let mut below = T::zero();
        for (i, &w) in self.bins.iter().enumerate() {
            if w > T::zero() && below + w >= half {
                let (lo, hi) = hist_edges(i);
                let frac = ((half - below) / w).min(T::one()).max(T::zero());
                return Some(c::<T>(lo) + frac * c::<T>(hi - lo));
            }
            below += w;
        }
        None
    }

    /// `1.4826 · median`, at least `floor`; `None` when empty.
    pub(crate) fn sigma(&self, floor: T) -> Option<T> {
        self.median()
            .map(|m| (m * c::<T>(1.4826)).max(floor))
            .filter(|s| s.is_finite())
    }
}

fn hist_bin(v: f64) -> usize {
    if v.is_nan() || v < pow2(HIST_MIN_EXP) {
        return 0;
    }
    if !v.is_finite() {
        return HIST_BINS - 1;
    }
    let bits = v.to_bits();
    let exponent = ((bits >> 52) & 0x7ff) as i64 - 1023;
    let quarter = ((bits >> 50) & 3) as usize;
    let octave = (exponent - HIST_MIN_EXP).max(0) as usize;
    (1 + 4 * octave + quarter).min(HIST_BINS - 1)
}

/// `2^e` for a normal exponent.
fn pow2(e: i64) -> f64 {
    f64::from_bits(((e + 1023) as u64) << 52)
}

fn hist_edges(bin: usize) -> (f64, f64) {
    if bin == 0 {
        return (0.0, pow2(HIST_MIN_EXP));
    }
    let octave = (bin - 1) / 4;
    let quarter = (bin - 1) % 4;
    let base = pow2(HIST_MIN_EXP + octave as i64);
    let lo = base * (1.0 + quarter as f64 / 4.0);
    (lo, lo + base / 4.0)
}
