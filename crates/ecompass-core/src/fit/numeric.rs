//! Numeric building blocks shared by the fits: block-wise sums ([`Sum`], the 9-parameter
//! normal equations [`Normal`]), a fixed-bin logarithmic histogram for robust scales
//! ([`LogHistogram`]), Welford mean and variance ([`Welford`]), and the reciprocal condition
//! number of a symmetric matrix ([`eigen_ratio`], [`rcond`]).
//!
//! Everything here is fixed-size (no heap) and generic over [`Real`]; the fits' results depend
//! on the exact order of the floating-point operations in these helpers, so changes here change
//! every fit's figures.

use crate::{c, Real};
use nalgebra::{SMatrix, SVector, SymmetricEigen, Vector3};

type M9<T> = SMatrix<T, 9, 9>;
type V9<T> = SVector<T, 9>;

/// `x.max(floor)` by one comparison, NaN giving `floor` as `max` does. `RealField::max` is
/// libm's `fmaxf`, a call on a Cortex-M4F (its FPU has no maximum instruction): this is for
/// the per-sample paths of the streaming calibrator.
#[inline(always)]
pub(crate) fn at_least<T: Real>(x: T, floor: T) -> T {
    if x > floor {
        x
    } else {
        floor
    }
}

/// `x.min(ceiling)` by one comparison, NaN giving `ceiling` as `min` does ([`at_least`]).
#[inline(always)]
pub(crate) fn at_most<T: Real>(x: T, ceiling: T) -> T {
    if x < ceiling {
        x
    } else {
        ceiling
    }
}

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
    /// Empty normal equations.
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

    /// Adds the open block to the totals and empties it.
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

    /// `(H, g)` over every point added.
    pub(crate) fn finish(mut self) -> (M9<T>, V9<T>) {
        self.flush();
        (self.h, self.g)
    }
}

/// Weighted histogram of non-negative values with four bins per octave from `2^MIN_EXP`, for
/// a robust scale without storing residuals. Bin 0 takes everything below `2^MIN_EXP` (and
/// NaN); bins `1..BINS` are a quarter octave wide each, `[2^e·(1 + q/4), 2^e·(1 + (q+1)/4))`,
/// and the last one also takes everything above the range (and ∞). A value's bin is read from
/// the exponent and the top two mantissa bits of its `f64` bits, so adding costs a conversion
/// and a shift, no logarithm.
///
/// Bins are 12-25 % wide, so the interpolated median is good to a few per cent.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LogHistogram<T, const MIN_EXP: i64, const BINS: usize> {
    bins: [T; BINS],
}

impl<T: Real, const MIN_EXP: i64, const BINS: usize> LogHistogram<T, MIN_EXP, BINS> {
    /// An empty histogram.
    pub(crate) fn new() -> Self {
        LogHistogram {
            bins: [T::zero(); BINS],
        }
    }

    /// Adds `weight` to the bin of `|value|`.
    #[inline]
    pub(crate) fn add(&mut self, value: T, weight: T) {
        let v: f64 = nalgebra::try_convert::<T, f64>(value.abs()).unwrap_or(f64::INFINITY);
        if let Some(bin) = self.bins.get_mut(Self::bin(v)) {
            *bin += weight;
        }
    }

    /// The weighted median, interpolated linearly inside its bin; `None` when the total weight
    /// (summed over the bins in order) is not positive.
    pub(crate) fn median(&self) -> Option<T> {
        let total = self.bins.iter().fold(T::zero(), |s, &b| s + b);
        if total <= T::zero() {
            return None;
        }
        let half = total * c::<T>(0.5);
        let mut below = T::zero();
        for (i, &w) in self.bins.iter().enumerate() {
            if w > T::zero() && below + w >= half {
                let (lo, hi) = Self::edges(i);
                let frac = ((half - below) / w).min(T::one()).max(T::zero());
                return Some(c::<T>(lo) + frac * c::<T>(hi - lo));
            }
            below += w;
        }
        None
    }

    /// The normal-consistent scale `1.4826 · median`, at least `floor`; `None` when empty or
    /// not finite.
    pub(crate) fn sigma(&self, floor: T) -> Option<T> {
        self.median()
            .map(|m| (m * c::<T>(1.4826)).max(floor))
            .filter(|s| s.is_finite())
    }

    /// The bin of a non-negative value (see the type's documentation).
    fn bin(v: f64) -> usize {
        if v.is_nan() || v < pow2(MIN_EXP) {
            return 0;
        }
        if !v.is_finite() {
            return BINS - 1;
        }
        let bits = v.to_bits();
        let exponent = ((bits >> 52) & 0x7ff) as i64 - 1023;
        let quarter = ((bits >> 50) & 3) as usize;
        let octave = (exponent - MIN_EXP).max(0) as usize;
        (1 + 4 * octave + quarter).min(BINS - 1)
    }

    /// The lower and upper edge of `bin` (bin 0: from 0; the last bin: its own quarter octave,
    /// though it also holds everything above).
    fn edges(bin: usize) -> (f64, f64) {
        if bin == 0 {
            return (0.0, pow2(MIN_EXP));
        }
        let octave = (bin - 1) / 4;
        let quarter = (bin - 1) % 4;
        let base = pow2(MIN_EXP + octave as i64);
        let lo = base * (1.0 + quarter as f64 / 4.0);
        (lo, lo + base / 4.0)
    }
}

/// `2^e` for a normal exponent (`−1022 ≤ e ≤ 1023`).
fn pow2(e: i64) -> f64 {
    f64::from_bits(((e + 1023) as u64) << 52)
}

/// Block size of [`Sum`].
const BLOCK: u32 = 256;

/// A sum accumulated in two levels: terms go into a block sum, which is added to the total
/// every 256 terms, so rounding error grows like `(256 + n/256)·ε` rather than `n·ε` (what
/// keeps f32 sums over 10⁵ terms to a few digits). Works for any `Copy + AddAssign` value:
/// scalars, vectors, matrices.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Sum<S> {
    total: S,
    block: S,
    zero: S,
    n: u32,
}

impl<S: Copy + core::ops::AddAssign> Sum<S> {
    /// An empty sum; `zero` is the additive identity of `S`.
    pub(crate) fn new(zero: S) -> Self {
        Self {
            total: zero,
            block: zero,
            zero,
            n: 0,
        }
    }

    /// Adds one term.
    #[inline(always)]
    pub(crate) fn add(&mut self, x: S) {
        self.block += x;
        self.n += 1;
        if self.n >= BLOCK {
            self.total += self.block;
            self.block = self.zero;
            self.n = 0;
        }
    }

    /// The sum so far (total plus the open block).
    pub(crate) fn value(&self) -> S {
        let mut t = self.total;
        t += self.block;
        t
    }
}

/// Welford accumulator of the mean and the per-axis sum of squared deviations of 3-vectors
/// (stable in f32: no large sums are formed), with Chan et al.'s pairwise merge.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Welford<T> {
    /// Number of vectors.
    pub(crate) n: usize,
    /// Their mean.
    pub(crate) mean: Vector3<T>,
    /// Per-axis sum of squared deviations from the mean.
    pub(crate) m2: Vector3<T>,
}

impl<T: Real> Welford<T> {
    /// An empty accumulator.
    pub(crate) fn new() -> Self {
        Welford {
            n: 0,
            mean: Vector3::zeros(),
            m2: Vector3::zeros(),
        }
    }

    /// The accumulator of `n` vectors with this mean and per-axis population standard
    /// deviation (`m2 = std²·n`).
    pub(crate) fn from_std(n: usize, mean: &Vector3<T>, std: &Vector3<T>) -> Self {
        Welford {
            n,
            mean: *mean,
            m2: std.component_mul(std) * c::<T>(n as f64),
        }
    }

    /// Adds one vector.
    pub(crate) fn add(&mut self, x: &Vector3<T>) {
        self.n += 1;
        let delta = x - self.mean;
        self.mean += delta / c::<T>(self.n as f64);
        self.m2 += delta.component_mul(&(x - self.mean));
    }

    /// Merges another accumulator (Chan et al.'s pairwise update).
    pub(crate) fn merge(&mut self, other: &Welford<T>) {
        if other.n == 0 {
            return;
        }
        if self.n == 0 {
            *self = *other;
            return;
        }
        let n = self.n + other.n;
        let (na, nb, nf) = (
            c::<T>(self.n as f64),
            c::<T>(other.n as f64),
            c::<T>(n as f64),
        );
        let delta = other.mean - self.mean;
        self.mean += delta * (nb / nf);
        self.m2 += other.m2 + delta.component_mul(&delta) * (na * nb / nf);
        self.n = n;
    }

    /// Per-axis population variance (0 when empty).
    pub(crate) fn var(&self) -> Vector3<T> {
        if self.n == 0 {
            return Vector3::zeros();
        }
        let n = c::<T>(self.n as f64);
        (self.m2 / n).map(|v| v.max(T::zero()))
    }

    /// Per-axis population standard deviation.
    pub(crate) fn std(&self) -> Vector3<T> {
        self.var().map(|v| v.sqrt())
    }
}

/// `λmin/λmax` of the eigenvalues of a symmetric positive semi-definite matrix: its
/// reciprocal condition number. 0 when the largest is not positive or the smallest is negative
/// or NaN (not PSD).
pub(crate) fn eigen_ratio<T: Real, D: nalgebra::Dim, S: nalgebra::Storage<T, D>>(
    eigenvalues: &nalgebra::Vector<T, D, S>,
) -> T {
    let (min, max) = (eigenvalues.min(), eigenvalues.max());
    if max > T::zero() && min >= T::zero() {
        min / max
    } else {
        T::zero()
    }
}

/// Reciprocal condition number ([`eigen_ratio`]) of a symmetric positive semi-definite matrix,
/// from its symmetric eigen-decomposition (at most 500 sweeps); 0 when an entry is not finite
/// or the decomposition does not converge. The eigenvalues are backward stable, so a ratio
/// below about `ε` means only "numerically singular".
pub(crate) fn rcond<T: Real, const D: usize>(m: &SMatrix<T, D, D>) -> T
where
    nalgebra::Const<D>: nalgebra::DimSub<nalgebra::U1>,
    nalgebra::DefaultAllocator: nalgebra::allocator::Allocator<nalgebra::Const<D>>
        + nalgebra::allocator::Allocator<nalgebra::DimDiff<nalgebra::Const<D>, nalgebra::U1>>,
{
    if !m.iter().all(|x| x.is_finite()) {
        return T::zero();
    }
    SymmetricEigen::try_new(*m, T::default_epsilon(), 500)
        .map_or(T::zero(), |eig| eigen_ratio(&eig.eigenvalues))
}
