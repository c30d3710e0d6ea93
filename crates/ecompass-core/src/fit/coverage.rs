//! How much of the sphere of directions a set of samples covers.
//!
//! A calibration fit on part of the sphere is ill-conditioned long before it fails outright,
//! so the fits (and the guided procedure of the CLI) look at *where* the samples point: for the
//! magnetometer the direction of `x − centre` (rough or fitted centre), for gravity the
//! accelerometer direction.
//!
//! [`Coverage`] is `O(1)` memory (72 saturating `u16` counters and seven sums) and filled one
//! direction at a time.
//!
//! ## Cell layout
//! The sphere is cut into [`BANDS`] = 6 latitude bands × [`SECTORS`] = 12 longitude sectors =
//! [`CELLS`] = 72 cells of **equal area** (4π/72 sr each, about a 24° square):
//!
//! - band `b` (0..6) holds the directions whose `z` component lies in
//!   `[1 − 2(b+1)/6, 1 − 2b/6)` (band 0 also includes `z = 1`): equal steps in `z` are equal
//!   areas (Archimedes). Band 0 is around **+z**, band 5 around **−z**; the boundaries are at
//!   latitudes ±19.5° and ±41.8° and the equator.
//! - sector `s` (0..12) holds the longitudes `φ = atan2(y, x)` in `[30°·s − 15°, 30°·s + 15°)`
//!   (mod 360°): sector 0 is centred on **+x**, sector 3 on **+y**, 6 on **−x**, 9 on **−y**
//!   (the poles `x = y = 0` are in sector 0).
//! - cell index = `b · 12 + s`, so a terminal map is 6 rows (bands, +z at the top) of 12 columns
//!   (sectors, +x first).
//!
//! In the body frame (x forward, y right, z down) and for the gravity-positive accelerometer,
//! band 0 is "level, top side up", band 5 "upside down", sector 0 of the equator bands "nose
//! down" and sector 3 "right side down".
//!
//! ## Spread
//! [`Coverage::spread`] is the smallest eigenvalue of the scatter (second-moment) matrix
//! `Σ w·d·dᵀ / Σ w` of the unit directions `d`, about the origin: 1/3 for directions spread
//! evenly over the sphere (or a hemisphere), 0 for directions on one great circle (planar data,
//! e.g. a floor robot turning in place) or clustered around one direction. The matching
//! eigenvector, [`Coverage::thinnest_direction`], is the normal of that plane.
//!
//! ## Example
//! ```
//! use ecompass_core::fit::coverage::{Coverage, CELLS};
//! use ecompass_core::Vector3;
//!
//! let mut coverage = Coverage::<f32>::new();
//! // A turn in place, level: directions around the horizon only.
//! for k in 0..360 {
//!     let a = (k as f32).to_radians();
//!     coverage.add(&Vector3::new(a.cos(), a.sin(), 0.0));
//! }
//! assert!(coverage.is_planar());
//! assert!(coverage.fraction() < 0.2);
//! // The normal of the plane is ±z; the missing cells include the poles.
//! let normal = coverage.thinnest_direction().unwrap();
//! assert!(normal.z.abs() > 0.99);
//! assert!(coverage.missing().any(|(cell, centre)| cell == 0 && centre.z > 0.5));
//! assert_eq!(coverage.missing().count() + coverage.covered(), CELLS);
//! ```

use crate::{c, Real};
use core::f64::consts::FRAC_1_SQRT_2;
use nalgebra::{Matrix3, SymmetricEigen, Vector3};

/// Number of latitude bands (rows of the map), equal steps in `z`.
pub const BANDS: usize = 6;
/// Number of longitude sectors (columns of the map), 30° each, sector 0 centred on +x.
pub const SECTORS: usize = 12;
/// Number of cells, `BANDS · SECTORS`; all of equal area.
pub const CELLS: usize = BANDS * SECTORS;

/// Below this [`Coverage::spread`] the directions are called planar (rms angle out of the best
/// plane below about 8°): a 3-D fit cannot determine the centre along the plane's normal.
pub const PLANAR_SPREAD: f64 = 0.02;

/// Which cells of the sphere of directions have been visited, and how the directions scatter.
///
/// See the [module documentation](self) for the cell layout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coverage<T> {
    counts: [u16; CELLS],
    min_count: u16,
    samples: usize,
    weight: T,
    /// Σ w·d·dᵀ: xx, yy, zz, xy, xz, yz.
    moments: [T; 6],
}

impl<T: Real> Default for Coverage<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Real> Coverage<T> {
    /// Empty coverage; a cell counts as covered from its first sample.
    pub fn new() -> Self {
        Self {
            counts: [0; CELLS],
            min_count: 1,
            samples: 0,
            weight: T::zero(),
            moments: [T::zero(); 6],
        }
    }

    /// The same, but a cell counts as covered only once it holds `min_count` samples (at least
    /// 1), so that a few stray samples (spikes) do not cover a cell.
    pub fn with_min_count(mut self, min_count: u16) -> Self {
        self.min_count = min_count.max(1);
        self
    }

    /// Adds one direction (any length) with weight 1. Returns its cell, or `None` (and adds
    /// nothing) for a zero or non-finite vector.
    pub fn add(&mut self, direction: &Vector3<T>) -> Option<usize> {
        self.add_weighted(direction, T::one())
    }

    /// Adds one direction with a weight for the scatter matrix (cell counts always grow by 1).
    /// A non-finite or non-positive weight, or a zero or non-finite vector, adds nothing.
    pub fn add_weighted(&mut self, direction: &Vector3<T>, weight: T) -> Option<usize> {
        if !(weight.is_finite() && weight > T::zero()) {
            return None;
        }
        let norm = direction.norm();
        if !(norm.is_finite() && norm > T::zero()) {
            return None;
        }
        let d = direction / norm;
        self.add_unit(&d, weight)
    }

    /// [`add_weighted`](Self::add_weighted) for a vector already of unit length (not checked
    /// beyond finiteness).
    pub(crate) fn add_unit(&mut self, d: &Vector3<T>, weight: T) -> Option<usize> {
        if !(d.x.is_finite() && d.y.is_finite() && d.z.is_finite()) {
            return None;
        }
        let cell = cell_of_unit(d);
        if let Some(count) = self.counts.get_mut(cell) {
            *count = count.saturating_add(1);
        }
        self.samples = self.samples.saturating_add(1);
        self.weight += weight;
        let [xx, yy, zz, xy, xz, yz] = &mut self.moments;
        *xx += weight * d.x * d.x;
        *yy += weight * d.y * d.y;
        *zz += weight * d.z * d.z;
        *xy += weight * d.x * d.y;
        *xz += weight * d.x * d.z;
        *yz += weight * d.y * d.z;
        Some(cell)
    }

    /// Adds everything in `other` (cell counts saturate).
    pub fn merge(&mut self, other: &Self) {
        for (a, b) in self.counts.iter_mut().zip(other.counts.iter()) {
            *a = a.saturating_add(*b);
        }
        self.samples = self.samples.saturating_add(other.samples);
        self.weight += other.weight;
        for (a, b) in self.moments.iter_mut().zip(other.moments.iter()) {
            *a += *b;
        }
    }

    /// Number of directions added.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// Number of samples in `cell` (0 for an index out of range).
    pub fn count(&self, cell: usize) -> u16 {
        self.counts.get(cell).copied().unwrap_or(0)
    }

    /// Whether `cell` holds at least the minimum count (false for an index out of range).
    pub fn is_covered(&self, cell: usize) -> bool {
        self.count(cell) >= self.min_count
    }

    /// Number of covered cells.
    pub fn covered(&self) -> usize {
        self.counts.iter().filter(|&&n| n >= self.min_count).count()
    }

    /// Covered fraction of the sphere, 0..=1 (cells are of equal area, so this is an area).
    pub fn fraction(&self) -> T {
        c(self.covered() as f64 / CELLS as f64)
    }

    /// The cells not covered yet, each with its centre direction, in index order (band by band
    /// from +z, sector by sector from +x).
    pub fn missing(&self) -> impl Iterator<Item = (usize, Vector3<T>)> + '_ {
        (0..CELLS)
            .filter(move |&cell| !self.is_covered(cell))
            .filter_map(|cell| cell_centre(cell).map(|centre| (cell, centre)))
    }

    /// The scatter matrix `Σ w·d·dᵀ / Σ w` of the unit directions (about the origin); zero when
    /// empty. Its trace is 1.
    pub fn scatter(&self) -> Matrix3<T> {
        if self.weight <= T::zero() {
            return Matrix3::zeros();
        }
        let [xx, yy, zz, xy, xz, yz] = self.moments;
        Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz) / self.weight
    }

    /// The spread in the worst direction: the smallest eigenvalue of [`scatter`](Self::scatter),
    /// between 0 (all directions on one great circle, or clustered) and 1/3 (spread evenly).
    /// Zero when empty.
    pub fn spread(&self) -> T {
        self.thinnest()
            .map_or(T::zero(), |(value, _)| value.max(T::zero()))
    }

    /// The unit direction in which the directions spread least (the normal of their plane when
    /// they are planar); `None` when empty.
    pub fn thinnest_direction(&self) -> Option<Vector3<T>> {
        self.thinnest().map(|(_, vector)| vector)
    }

    /// Whether the directions are planar: [`spread`](Self::spread) below [`PLANAR_SPREAD`].
    /// A 3-D ellipsoid or sphere fit cannot determine the centre along the plane's normal.
    pub fn is_planar(&self) -> bool {
        self.spread() < c(PLANAR_SPREAD)
    }

    fn thinnest(&self) -> Option<(T, Vector3<T>)> {
        if self.weight <= T::zero() {
            return None;
        }
        let eigen = SymmetricEigen::new(self.scatter());
        let values = eigen.eigenvalues;
        let mut best = 0;
        let mut value = values.x;
        if values.y < value {
            best = 1;
            value = values.y;
        }
        if values.z < value {
            best = 2;
            value = values.z;
        }
        let vector: Vector3<T> = eigen.eigenvectors.column(best).into_owned();
        value.is_finite().then_some((value, vector))
    }
}

/// The cell holding `direction` (any length); `None` for a zero or non-finite vector.
pub fn cell_of<T: Real>(direction: &Vector3<T>) -> Option<usize> {
    let norm = direction.norm_squared().fast_sqrt();
    (norm.is_finite() && norm > T::zero()).then(|| cell_of_unit(&(direction / norm)))
}

/// `(band, sector)` of a cell index; `None` out of range.
pub fn band_sector(cell: usize) -> Option<(usize, usize)> {
    (cell < CELLS).then_some((cell / SECTORS, cell % SECTORS))
}

/// The cell index of `(band, sector)`; `None` out of range.
pub fn cell_index(band: usize, sector: usize) -> Option<usize> {
    (band < BANDS && sector < SECTORS).then_some(band * SECTORS + sector)
}

/// The unit direction at the centre of a cell: the middle `z` of its band and the middle
/// longitude of its sector. `None` out of range.
pub fn cell_centre<T: Real>(cell: usize) -> Option<Vector3<T>> {
    let (band, sector) = band_sector(cell)?;
    let z: T = T::one() - c::<T>((2 * band + 1) as f64 / BANDS as f64);
    let horizontal = (T::one() - z * z).max(T::zero()).sqrt();
    let longitude: T = c(sector as f64 * core::f64::consts::TAU / SECTORS as f64);
    let (sin, cos) = longitude.sin_cos();
    Some(Vector3::new(horizontal * cos, horizontal * sin, z))
}

/// The cell of a unit vector, without trigonometry or branches: the band counts the band
/// boundaries above `z`, the sector counts the half-planes of the six lines at 15°, 45°, ...,
/// 165° that hold `(x, y)`.
#[inline]
fn cell_of_unit<T: Real>(d: &Vector3<T>) -> usize {
    let band = (1..BANDS)
        .filter(|&k| d.z < T::one() - c::<T>(2.0 * k as f64 / BANDS as f64))
        .count();
    band * SECTORS + sector_of(d.x, d.y)
}

/// `(cos θ, sin θ)` of the sector boundary lines θ = 15° + 30°·k.
const LINES: [(f64, f64); 6] = [
    (0.965_925_826_289_068_3, 0.258_819_045_102_520_76),
    (FRAC_1_SQRT_2, FRAC_1_SQRT_2),
    (0.258_819_045_102_520_8, 0.965_925_826_289_068_2),
    (-0.258_819_045_102_520_7, 0.965_925_826_289_068_3),
    (-FRAC_1_SQRT_2, FRAC_1_SQRT_2),
    (-0.965_925_826_289_068_3, 0.258_819_045_102_520_8),
];

#[inline]
fn sector_of<T: Real>(x: T, y: T) -> usize {
    // φ in [θ_k, θ_k + 180°] ⟺ cos θ_k·y − sin θ_k·x ≥ 0. Sectors 0..=6 hold that for the
    // first `sector` lines (counting from θ_0); sectors 7..=11 for the last 12 − sector.
    if x == T::zero() && y == T::zero() {
        return 0;
    }
    let mut count = 0;
    let mut first = false;
    for (k, &(cos, sin)) in LINES.iter().enumerate() {
        let inside = c::<T>(cos) * y - c::<T>(sin) * x >= T::zero();
        count += usize::from(inside);
        if k == 0 {
            first = inside;
        }
    }
    if first || count == 0 {
        count
    } else {
        SECTORS - count
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sectors_match_atan2() {
        for k in 0..3600 {
            let phi = (k as f64 * 0.1 + 0.05).to_radians();
            let (s, c) = phi.sin_cos();
            let expected = ((phi.to_degrees() + 15.0).rem_euclid(360.0) / 30.0) as usize % 12;
            assert_eq!(sector_of(c, s), expected, "phi = {}", phi.to_degrees());
        }
    }
}
