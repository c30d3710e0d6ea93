//! Helpers for scoring headings and coverage.

/// Circular mean of angles in degrees, in [0, 360). NaN for an empty slice or a perfectly
/// balanced set.
pub fn circular_mean_deg(angles: &[f64]) -> f64 {
    let (mut s, mut c) = (0.0, 0.0);
    for &a in angles {
        let r = a.to_radians();
        s += libm::sin(r);
        c += libm::cos(r);
    }
    if angles.is_empty() || (s == 0.0 && c == 0.0) {
        return f64::NAN;
    }
    let m = libm::atan2(s, c).to_degrees();
    let m = m.rem_euclid(360.0);
    if m >= 360.0 {
        0.0
    } else {
        m
    }
}

/// The signed difference a − b of two angles in degrees, wrapped to (−180, 180].
pub fn angle_diff_deg(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(360.0);
    if d > 180.0 {
        d - 360.0
    } else {
        d
    }
}

/// Root mean square of the values (0 for an empty slice).
pub fn rms(values: &[f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    libm::sqrt(values.iter().map(|v| v * v).sum::<f64>() / values.len() as f64)
}

/// Index of the equal-area cell of the sphere containing direction `d` (need not be unit):
/// `bands` bands of equal height in z (hence equal area) times `sectors` sectors in azimuth.
pub fn sphere_cell(d: [f64; 3], bands: usize, sectors: usize) -> usize {
    let n = libm::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    let z = if n > 0.0 { d[2] / n } else { 0.0 };
    let band = (((z + 1.0) / 2.0 * bands as f64) as usize).min(bands - 1);
    let az = libm::atan2(d[1], d[0]).rem_euclid(2.0 * core::f64::consts::PI);
    let sector = ((az / (2.0 * core::f64::consts::PI) * sectors as f64) as usize).min(sectors - 1);
    band * sectors + sector
}

/// Fraction of the `bands × sectors` equal-area cells visited by the directions.
pub fn coverage_fraction(dirs: &[[f64; 3]], bands: usize, sectors: usize) -> f64 {
    let mut seen = vec![false; bands * sectors];
    for d in dirs {
        seen[sphere_cell(*d, bands, sectors)] = true;
    }
    seen.iter().filter(|&&s| s).count() as f64 / seen.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angle_diff_wraps() {
        assert_eq!(angle_diff_deg(10.0, 350.0), 20.0);
        assert_eq!(angle_diff_deg(350.0, 10.0), -20.0);
        assert_eq!(angle_diff_deg(0.0, 180.0), 180.0);
        assert_eq!(angle_diff_deg(180.0, 0.0), 180.0);
        assert_eq!(angle_diff_deg(-540.0, 0.0), 180.0);
    }

    #[test]
    fn circular_mean_across_north() {
        let m = circular_mean_deg(&[359.0, 1.0, 3.0]);
        assert!((angle_diff_deg(m, 1.0)).abs() < 1e-9, "{m}");
        assert!(circular_mean_deg(&[]).is_nan());
    }

    #[test]
    fn cells_are_all_reachable() {
        let mut dirs = Vec::new();
        for i in 0..100 {
            for j in 0..100 {
                let z = -1.0 + (i as f64 + 0.5) / 50.0;
                let a = (j as f64 + 0.5) / 100.0 * 2.0 * core::f64::consts::PI;
                let r = (1.0 - z * z).sqrt();
                dirs.push([r * a.cos(), r * a.sin(), z]);
            }
        }
        assert_eq!(coverage_fraction(&dirs, 6, 8), 1.0);
        assert_eq!(coverage_fraction(&[[0.0, 0.0, 1.0]], 6, 8), 1.0 / 48.0);
    }
}
