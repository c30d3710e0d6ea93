//! Coverage of the sphere of directions: the documented cell layout (checked against an
//! independent atan2/asin computation), equal areas, fractions, spread and planarity.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use ecompass_core::fit::coverage::{
    band_sector, cell_centre, cell_index, cell_of, Coverage, BANDS, CELLS, PLANAR_SPREAD, SECTORS,
};
use ecompass_core::Vector3;
use std::f64::consts::{FRAC_PI_2, TAU};

/// splitmix64 with Box-Muller normals.
struct Rng(u64);

impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let u = self.uniform().max(1e-300);
        (-2.0 * u.ln()).sqrt() * (TAU * self.uniform()).cos()
    }
    fn unit(&mut self) -> Vector3<f64> {
        Vector3::new(self.normal(), self.normal(), self.normal()).normalize()
    }
}

/// The layout as documented: band from z in equal steps from +z, sector from the longitude
/// atan2(y, x) in 30° steps centred on +x.
fn expected_cell(d: &Vector3<f64>) -> usize {
    let d = d.normalize();
    let band = (((1.0 - d.z) / 2.0 * BANDS as f64).floor() as usize).min(BANDS - 1);
    let longitude = d.y.atan2(d.x).to_degrees();
    let sector = ((longitude + 15.0).rem_euclid(360.0) / 30.0).floor() as usize % SECTORS;
    band * SECTORS + sector
}

#[test]
fn layout_matches_the_documentation() {
    assert_eq!((BANDS, SECTORS, CELLS), (6, 12, 72));
    assert_eq!(cell_of(&Vector3::new(0.0, 0.0, 1.0)), Some(0));
    assert_eq!(
        band_sector(cell_of(&Vector3::new(0.0, 0.0, -1.0)).unwrap())
            .unwrap()
            .0,
        5
    );
    // The equator (z = 0) is the top of band 3's neighbour: z in [0, 1/3) is band 2.
    assert_eq!(cell_of(&Vector3::new(1.0, 0.0, 0.0)), cell_index(2, 0));
    assert_eq!(cell_of(&Vector3::new(0.0, 1.0, 0.0)), cell_index(2, 3));
    assert_eq!(cell_of(&Vector3::new(-1.0, 0.0, 0.0)), cell_index(2, 6));
    assert_eq!(cell_of(&Vector3::new(0.0, -1.0, 0.0)), cell_index(2, 9));
    assert_eq!(cell_of(&Vector3::new(1.0, 0.0, -0.01)), cell_index(3, 0));
    // Any length, and no cell for zero or non-finite vectors.
    assert_eq!(cell_of(&Vector3::new(0.0, 0.0, 1e-30)), Some(0));
    assert_eq!(cell_of(&Vector3::new(0.0, 0.0, 1e30)), Some(0));
    assert_eq!(cell_of(&Vector3::<f64>::zeros()), None);
    assert_eq!(cell_of(&Vector3::new(f64::NAN, 0.0, 1.0)), None);
    assert_eq!(cell_of(&Vector3::new(f64::INFINITY, 0.0, 1.0)), None);
    let mut rng = Rng(1);
    for _ in 0..100_000 {
        let d = rng.unit() * rng.uniform() * 10.0;
        assert_eq!(cell_of(&d), Some(expected_cell(&d)), "{d}");
    }
}

#[test]
fn cell_indices_and_centres_round_trip() {
    for cell in 0..CELLS {
        let (band, sector) = band_sector(cell).unwrap();
        assert_eq!(cell_index(band, sector), Some(cell));
        let centre: Vector3<f64> = cell_centre(cell).unwrap();
        assert!((centre.norm() - 1.0).abs() < 1e-12);
        assert_eq!(cell_of(&centre), Some(cell));
        assert_eq!(cell_of(&centre.cast::<f32>()), Some(cell));
    }
    assert_eq!(band_sector(CELLS), None);
    assert_eq!(cell_index(BANDS, 0), None);
    assert_eq!(cell_index(0, SECTORS), None);
    assert!(cell_centre::<f64>(CELLS).is_none());
}

#[test]
fn cells_have_equal_area() {
    let mut rng = Rng(2);
    let mut coverage = Coverage::<f64>::new();
    let n = 144_000;
    for _ in 0..n {
        coverage.add(&rng.unit());
    }
    let mean = n as f64 / CELLS as f64;
    for cell in 0..CELLS {
        let count = coverage.count(cell) as f64;
        // Binomial sd is about 44: ±10% is 4.5 sd.
        assert!((count / mean - 1.0).abs() < 0.1, "cell {cell}: {count}");
    }
    assert_eq!(coverage.samples(), n);
    assert_eq!(coverage.fraction(), 1.0);
    assert!((coverage.spread() - 1.0 / 3.0).abs() < 0.01);
    assert!((coverage.scatter().trace() - 1.0).abs() < 1e-12);
    assert!(!coverage.is_planar());
}

#[test]
fn fractions_of_partial_coverage() {
    let mut rng = Rng(3);
    let mut upper = Coverage::<f64>::new();
    let mut cap = Coverage::<f64>::new();
    for _ in 0..20_000 {
        let d = rng.unit();
        if d.z > 0.0 {
            upper.add(&d);
        }
        if d.z > 2.0 / 3.0 {
            cap.add(&d);
        }
    }
    // The upper hemisphere is bands 0..3 exactly; z > 2/3 is band 0.
    assert_eq!(upper.fraction(), 0.5);
    assert_eq!(upper.covered(), 36);
    assert!((cap.fraction() - 1.0 / 6.0).abs() < 1e-12);
    assert!(upper
        .missing()
        .all(|(cell, c)| band_sector(cell).unwrap().0 >= 3 && c.z < 0.0));
    // A hemisphere spreads evenly about the origin (E[z²] = 1/3); a small cap does not.
    assert!(
        (upper.spread() - 1.0 / 3.0).abs() < 0.02,
        "{}",
        upper.spread()
    );
    let s = cap.spread();
    assert!(s > 0.02 && s < 0.2, "{s}");
}

#[test]
fn planar_directions_have_no_spread_and_name_their_normal() {
    let mut rng = Rng(4);
    // A ring tilted 30° about x, with a little scatter out of its plane.
    let normal = Vector3::new(0.0, -(30f64.to_radians().sin()), 30f64.to_radians().cos());
    let a = Vector3::x();
    let b = normal.cross(&a);
    let mut coverage = Coverage::<f64>::new();
    for _ in 0..5_000 {
        let t = rng.uniform() * TAU;
        coverage.add(&(a * t.cos() + b * t.sin() + normal * 0.02 * rng.normal()));
    }
    assert!(coverage.spread() < 0.001, "{}", coverage.spread());
    assert!(coverage.is_planar() && PLANAR_SPREAD > 0.001);
    let n = coverage.thinnest_direction().unwrap();
    assert!(n.dot(&normal).abs() > 0.999, "{n}");
    assert!(coverage.fraction() < 0.4);
    // Tilting the sensor ±45° out of the plane as well fills the sphere enough.
    for _ in 0..5_000 {
        let t = rng.uniform() * TAU;
        let e = (rng.uniform() - 0.5) * FRAC_PI_2;
        coverage.add(&((a * t.cos() + b * t.sin()) * e.cos() + normal * e.sin()));
    }
    assert!(!coverage.is_planar());
}

#[test]
fn missing_cells_guide_the_user_to_full_coverage() {
    let mut coverage = Coverage::<f64>::new();
    assert_eq!(coverage.missing().count(), CELLS);
    assert_eq!(coverage.fraction(), 0.0);
    assert_eq!(coverage.spread(), 0.0);
    assert!(coverage.thinnest_direction().is_none());
    assert_eq!(coverage.scatter(), ecompass_core::Matrix3::zeros());
    coverage.add(&Vector3::new(0.0, 0.0, 1.0));
    assert_eq!(coverage.missing().count(), CELLS - 1);
    // Visiting the centre of every missing cell covers the sphere.
    let todo: Vec<(usize, Vector3<f64>)> = coverage.missing().collect();
    for (cell, centre) in &todo {
        assert!(!coverage.is_covered(*cell));
        assert_eq!(coverage.add(centre), Some(*cell));
        assert!(coverage.is_covered(*cell));
    }
    assert_eq!(coverage.fraction(), 1.0);
    assert_eq!(coverage.missing().count(), 0);
    assert!(!coverage.is_covered(CELLS));
    assert_eq!(coverage.count(CELLS), 0);
}

#[test]
fn a_terminal_map_from_the_layout() {
    let mut coverage = Coverage::<f32>::new();
    let mut rng = Rng(5);
    for _ in 0..5_000 {
        let d = rng.unit().cast::<f32>();
        if d.z > 0.0 && d.x > 0.0 {
            coverage.add(&d);
        }
    }
    let map: Vec<String> = (0..BANDS)
        .map(|band| {
            (0..SECTORS)
                .map(|sector| {
                    if coverage.is_covered(cell_index(band, sector).unwrap()) {
                        '#'
                    } else {
                        '.'
                    }
                })
                .collect()
        })
        .collect();
    // Upper half, x > 0: sectors 0, 1, 2 (partly 3) and 9 (partly), 10, 11 of bands 0..3.
    for row in &map[..3] {
        assert!(row.starts_with("###") && row.ends_with("##"), "{row}");
        assert_eq!(&row[4..9], ".....");
    }
    for row in &map[3..] {
        assert_eq!(row, "............");
    }
}

#[test]
fn min_count_bad_input_and_merge() {
    let mut strict = Coverage::<f64>::new().with_min_count(3);
    let d = Vector3::new(0.3, -0.2, 0.9);
    let cell = cell_of(&d).unwrap();
    strict.add(&d);
    strict.add(&(d * 2.0));
    assert!(!strict.is_covered(cell));
    strict.add(&(d * 0.5));
    assert!(strict.is_covered(cell));
    assert_eq!(strict.count(cell), 3);

    let mut c = Coverage::<f64>::new();
    assert_eq!(c.add(&Vector3::zeros()), None);
    assert_eq!(c.add(&Vector3::new(f64::NAN, 1.0, 0.0)), None);
    assert_eq!(c.add_weighted(&d, 0.0), None);
    assert_eq!(c.add_weighted(&d, -1.0), None);
    assert_eq!(c.add_weighted(&d, f64::NAN), None);
    assert_eq!(c.samples(), 0);

    let mut rng = Rng(6);
    let (mut a, mut b, mut both) = (Coverage::<f64>::new(), Coverage::new(), Coverage::new());
    for i in 0..2_000 {
        let d = rng.unit();
        let w = 1.0 + (i % 3) as f64;
        if i % 2 == 0 {
            a.add_weighted(&d, w)
        } else {
            b.add_weighted(&d, w)
        };
        both.add_weighted(&d, w);
    }
    a.merge(&b);
    assert_eq!(a.samples(), both.samples());
    assert_eq!(a.covered(), both.covered());
    assert!((a.scatter() - both.scatter()).norm() < 1e-12);
    // Counters saturate instead of wrapping.
    let mut full = Coverage::<f32>::new();
    for _ in 0..70_000 {
        full.add(&Vector3::z());
    }
    assert_eq!(full.count(0), u16::MAX);
}

#[test]
fn f32_and_f64_agree() {
    let mut rng = Rng(7);
    let (mut c32, mut c64) = (Coverage::<f32>::new(), Coverage::<f64>::new());
    let mut same = 0;
    let n = 20_000;
    for _ in 0..n {
        let d = rng.unit();
        same += usize::from(c32.add(&d.cast::<f32>()) == c64.add(&d));
    }
    // Only directions within f32 rounding of a boundary may differ.
    assert!(same >= n - 5, "{same}");
    assert!((c32.spread() as f64 - c64.spread()).abs() < 1e-4);
}
