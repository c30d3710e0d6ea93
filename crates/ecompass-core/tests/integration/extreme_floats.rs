//! Every public function on extreme floats, in f32 and f64: subnormals, ±huge, ±0, NaN, ±inf
//! mixed with ordinary values. Nothing may panic, and nothing may hand back a NaN as a
//! success: a `Result` is `Ok` with finite values or `Err`; a plain number is finite and in
//! its documented range whenever the inputs are finite and moderate.
//!
//! This is the test command's stand-in for the cargo-fuzz targets in `fuzz/` (see
//! docs/RELIABILITY.md).

use ecompass_core::fit::accel::AccelCalibrator;
use ecompass_core::fit::coverage::{cell_centre, cell_of, Coverage};
use ecompass_core::fit::ellipsoid::{self, mag_of, EllipsoidModel, FitOptions};
use ecompass_core::fit::misalignment::{self, fit_misalignment, gravity_weight};
use ecompass_core::fit::procrustes::{nearest_rotation, polar, procrustes, rotation_angle};
use ecompass_core::fit::seed::{accel_eq6, mag_plain_ellipsoid};
use ecompass_core::fit::session::{calibrate, AccelInput, SessionOptions};
use ecompass_core::fit::still::{self, StillConfig, StillDetector};
use ecompass_core::fit::{Position, Sample};
use ecompass_core::{
    degrees, heading_from_horizontal, heading_trig, heading_vector, radians, roll_pitch,
    tilt_compensate, true_heading, wrap_two_pi, AccelCalibration, AxisMap, Calibration, Compass,
    Limits, MagCalibration, Matrix3, Real, Vector3,
};
use proptest::prelude::*;

/// Extreme and ordinary f64 values: special classes often, ordinary values too (so the
/// checks past the input validation are reached).
fn ext64() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => -2e3..2e3f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(f64::MAX),
        1 => Just(f64::MIN),
        1 => Just(f64::MIN_POSITIVE),
        1 => Just(-f64::MIN_POSITIVE / 4.0),
        1 => Just(0.0),
        1 => Just(-0.0),
        1 => Just(1e300),
        1 => Just(-1e-310),
        2 => proptest::num::f64::ANY,
    ]
}

/// The same for f32 (f32 overflows much earlier, at 3.4e38).
fn ext32() -> impl Strategy<Value = f32> {
    prop_oneof![
        3 => -2e3..2e3f32,
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(f32::NEG_INFINITY),
        1 => Just(f32::MAX),
        1 => Just(f32::MIN),
        1 => Just(f32::MIN_POSITIVE),
        1 => Just(-f32::MIN_POSITIVE / 4.0),
        1 => Just(0.0),
        1 => Just(-0.0),
        1 => Just(1e30),
        1 => Just(-1e-40),
        2 => proptest::num::f32::ANY,
    ]
}

fn v3<T: Real>(x: &[T]) -> Vector3<T> {
    Vector3::new(x[0], x[1], x[2])
}

fn m3<T: Real>(x: &[T]) -> [[T; 3]; 3] {
    [[x[0], x[1], x[2]], [x[3], x[4], x[5]], [x[6], x[7], x[8]]]
}

fn t<T: Real>(x: f64) -> T {
    nalgebra::convert(x)
}

/// Finite and small enough that squares and cross products cannot overflow.
fn moderate<T: Real>(xs: &[T]) -> bool {
    xs.iter().all(|x| x.is_finite() && x.abs() < t(1e15))
}

fn is_nan<T: Real>(x: T) -> bool {
    x.partial_cmp(&x).is_none()
}

fn in_heading_range<T: Real>(h: T) -> bool {
    h >= T::zero() && h < T::two_pi()
}

// ---------------------------------------------------------------------------------------------
// Attitude functions
// ---------------------------------------------------------------------------------------------

fn check_attitude_functions<T: Real>(x: &[T]) {
    let a = v3(&x[0..3]);
    let m = v3(&x[3..6]);
    let (roll, pitch) = roll_pitch(&a);
    let (xh, yh) = tilt_compensate(&m, x[6], x[7]);
    let h_h = heading_from_horizontal(x[8], x[9]);
    let trig = heading_trig(&a, &m);
    let h_v = heading_vector(&a, &m);
    let h_t = true_heading(x[10], x[11]);
    let w = wrap_two_pi(x[12]);
    let _ = (degrees(x[13]), radians(x[13]));
    // Whatever the input, a heading is never outside [0, 2π): NaN at worst.
    for h in [h_h, trig.heading, h_v, h_t, w] {
        assert!(is_nan(h) || in_heading_range(h), "heading {h:?} from {x:?}");
    }
    if x[12].is_finite() {
        assert!(in_heading_range(w), "wrap_two_pi({:?}) = {w:?}", x[12]);
    }
    if x[10].is_finite() && x[11].is_finite() && (x[10] + x[11]).is_finite() {
        assert!(in_heading_range(h_t), "true_heading = {h_t:?}");
    }
    if moderate(&x[0..3]) {
        assert!(
            roll.is_finite() && pitch.is_finite(),
            "{roll:?} {pitch:?} from {a:?}"
        );
        assert!(roll.abs() <= T::pi() && pitch.abs() <= T::frac_pi_2());
    }
    if moderate(&x[3..8]) {
        assert!(xh.is_finite() && yh.is_finite());
    }
    if x[8].is_finite() && x[9].is_finite() {
        assert!(in_heading_range(h_h));
    }
    if moderate(&x[0..6]) {
        assert!(in_heading_range(trig.heading) && in_heading_range(h_v));
    }
}

// ---------------------------------------------------------------------------------------------
// The compass and the models
// ---------------------------------------------------------------------------------------------

fn check_compass<T: Real>(x: &[T], raw: [i16; 6], maps: (AxisMap, AxisMap)) {
    let a = v3(&x[0..3]);
    let m = v3(&x[3..6]);
    let accel = AccelCalibration::new(m3(&x[6..15]), [x[15], x[16], x[17]]);
    let mag = MagCalibration::new(m3(&x[18..27]), [x[27], x[28], x[29]]);
    // The models: applying them never panics; is_valid means finite and invertible.
    let _ = (accel.apply(&a), mag.apply(&m));
    if accel.is_valid() {
        assert!(accel.matrix.iter().flatten().all(|v| v.is_finite()));
        assert!(accel.matrix().determinant() != T::zero());
    }
    if mag.is_valid() {
        assert!(mag.offset.iter().all(|v| v.is_finite()));
    }
    let calibration = Calibration::new(accel, mag);
    let with_reference = Calibration::identity().with_reference(x[30], x[31]);
    let limits = Limits {
        accel_min: x[32],
        accel_max: x[33],
        max_pitch: x[34],
        field_tolerance: x[35],
        dip_tolerance: x[36],
    };
    let compasses = [
        Compass::new(Calibration::identity()),
        Compass::new(with_reference),
        Compass::new(calibration.with_reference(x[30], x[31]))
            .with_axes(maps.0, maps.1)
            .with_declination(x[37]),
        Compass::new(with_reference).with_limits(limits),
    ];
    for compass in &compasses {
        let results = [
            compass.attitude_from_calibrated(&a, &m),
            compass.attitude(&a, &m),
            compass.attitude_from_counts([raw[0], raw[1], raw[2]], [raw[3], raw[4], raw[5]]),
        ];
        for att in results.into_iter().flatten() {
            assert!(
                att.roll.is_finite() && att.pitch.is_finite() && att.heading.is_finite(),
                "NaN as success: {att:?} from {x:?}"
            );
            assert!(in_heading_range(att.heading), "{att:?}");
            assert!(att.roll.abs() <= T::pi() && att.pitch.abs() <= T::frac_pi_2());
            let _ = (att.roll_deg(), att.pitch_deg(), att.heading_deg());
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Axis maps
// ---------------------------------------------------------------------------------------------

fn check_axis_map<T: Real>(map: AxisMap, v: &[T]) {
    let x = v3(v);
    let y = map.apply(&x);
    // A signed permutation moves values exactly: the same multiset of magnitudes.
    let back = map.inverse().apply(&y);
    for k in 0..3 {
        assert!(back[k] == x[k] || (is_nan(back[k]) && is_nan(x[k])));
    }
    let _ = map.gravity_positive().apply_array(&[x.x, x.y, x.z]);
    let text = map.to_string();
    assert_eq!(AxisMap::parse_mirrored(&text), Ok(map));
}

// ---------------------------------------------------------------------------------------------
// Fits on small arbitrary sets
// ---------------------------------------------------------------------------------------------

fn samples_of<T: Real>(x: &[T], labels: &[u8]) -> Vec<(Sample<T>, Option<Position>)> {
    x.chunks_exact(6)
        .zip(labels.iter().cycle())
        .map(|(c, &l)| {
            (
                Sample {
                    accel: v3(&c[0..3]),
                    mag: v3(&c[3..6]),
                },
                Position::from_number(l % 8),
            )
        })
        .collect()
}

/// Runs every fit on the set and checks what each one that succeeds returns; gives the source
/// lines of the success checks that ran (a clean set must reach all of them, see
/// `check_fits_reaches_every_success_check`).
fn check_fits<T: Real>(x: &[T], labels: &[u8]) -> Vec<u32> {
    let mut reached = Vec::new();
    let set = samples_of(x, labels);
    let plain: Vec<Sample<T>> = set.iter().map(|(s, _)| *s).collect();
    let points: Vec<Vector3<T>> = plain.iter().map(|s| s.mag).collect();
    let options = FitOptions::<T>::default();
    for model in [
        EllipsoidModel::Full,
        EllipsoidModel::Diagonal,
        EllipsoidModel::Sphere,
        EllipsoidModel::Circle,
    ] {
        if let Ok(fit) = ellipsoid::fit(points.as_slice(), model, &options) {
            reached.push(line!());
            assert!(fit.ellipsoid.mag_calibration().is_valid(), "{fit:?}");
            assert!(fit.rms.is_finite(), "{fit:?}");
        }
        if let Ok(e) = ellipsoid::fit_algebraic(points.as_slice(), model) {
            reached.push(line!());
            assert!(e.mag_calibration().is_valid(), "{e:?}");
        }
    }
    if let Ok(auto) = ellipsoid::fit_auto(&mag_of(plain.as_slice()), &options) {
        reached.push(line!());
        assert!(auto.fit.ellipsoid.mag_calibration().is_valid(), "{auto:?}");
    }
    if let Some(s) = ellipsoid::symmetric_sqrt(&Matrix3::from_row_slice(&x[0..9])) {
        reached.push(line!());
        assert!(s.iter().all(|v| v.is_finite()), "{s:?}");
    }
    // Accelerometer: labelled readings and poses.
    let mut calibrator: AccelCalibrator<T> = AccelCalibrator::new();
    for (s, label) in &set {
        match label {
            Some(p) => {
                let _ = calibrator.add(*p, &s.accel);
            }
            None => {
                let _ = calibrator.add_pose(&s.accel, 10, &s.mag);
            }
        }
    }
    if let Ok(fit) = calibrator.fit() {
        reached.push(line!());
        assert!(fit.calibration.is_valid(), "{:?}", fit.calibration);
    }
    if let Ok(fit) = calibrator.fit_six_position() {
        reached.push(line!());
        assert!(fit.calibration.is_valid(), "{:?}", fit.calibration);
    }
    let _ = calibrator.fit_sphere();
    let _ = calibrator.add_segments(
        plain.as_slice(),
        &StillConfig::for_rate(50.0),
        ecompass_core::fit::accel::Labelling::Poses,
    );
    // The seed's method as printed.
    if let Ok(cal) = accel_eq6(set.iter().filter_map(|(s, l)| l.map(|p| (p, s.accel)))) {
        reached.push(line!());
        assert!(cal.is_valid(), "{cal:?}");
    }
    if let Ok(cal) = mag_plain_ellipsoid(plain.as_slice(), x[0]) {
        reached.push(line!());
        assert!(cal.is_valid(), "{cal:?}");
    }
    // Still detection, coverage, Procrustes, misalignment.
    for rate in [f64::NAN, 50.0, 0.0, -5.0, 1e12, f64::INFINITY] {
        let config = StillConfig::<T>::for_rate(rate);
        let mut detector: StillDetector<T> = StillDetector::new(config);
        for s in &plain {
            let _ = detector.push(&s.accel, &s.mag);
            if let Some(w) = detector.window() {
                assert!(!w.still || w.weight.is_finite());
            }
        }
        let _ = detector.finish();
        let _ = still::detect(plain.as_slice(), &config, |_| {});
        still::weights(plain.as_slice(), &config, |_, w| {
            assert!(is_nan(w) || w >= T::zero(), "weight {w:?}");
        });
    }
    let _ = still::assign(&v3(&x[0..3]), x[3]);
    let _ = still::stillness_weight(x[0], x[1]);
    let mut coverage = Coverage::<T>::new();
    for s in &plain {
        let _ = coverage.add(&s.mag);
        let _ = coverage.add_weighted(&s.accel, s.mag.x);
        let _ = cell_of(&s.mag);
    }
    let fraction = coverage.fraction();
    assert!(
        fraction >= T::zero() && fraction <= T::one(),
        "{fraction:?}"
    );
    let _ = (
        coverage.spread(),
        coverage.thinnest_direction(),
        coverage.is_planar(),
    );
    let _ = cell_centre::<T>(x.len());
    if let Ok(fit) = procrustes(plain.iter().map(|s| (s.accel, s.mag))) {
        reached.push(line!());
        assert!(fit.rotation.iter().all(|v| v.is_finite()), "{fit:?}");
    }
    let m = Matrix3::from_row_slice(&x[0..9]);
    if let Ok(r) = nearest_rotation(&m) {
        reached.push(line!());
        assert!(r.iter().all(|v| v.is_finite()), "{r:?}");
        let angle = rotation_angle(&r);
        assert!(angle.is_finite() && angle >= T::zero() && angle <= T::pi() + t(1e-3));
    }
    if let Ok(p) = polar(&m) {
        reached.push(line!());
        assert!(p.rotation.iter().all(|v| v.is_finite()), "{p:?}");
    }
    let pairs: Vec<(Vector3<T>, Vector3<T>, T)> = plain
        .iter()
        .map(|s| (s.accel, s.mag, gravity_weight(&s.accel, t(0.1))))
        .collect();
    for (_, _, w) in &pairs {
        assert!(*w >= T::zero(), "gravity weight {w:?}");
    }
    if let Ok(mis) = fit_misalignment(
        pairs.as_slice(),
        &misalignment::MisalignmentOptions::default(),
    ) {
        reached.push(line!());
        assert!(mis.rotation.iter().all(|v| v.is_finite()), "{mis:?}");
        assert!(mis.dip.is_finite(), "{mis:?}");
    }
    // The whole session, with and without an accelerometer fit.
    let options = SessionOptions::<T>::default();
    let results = [
        calibrate(AccelInput::Fit(set.as_slice()), set.as_slice(), &options),
        calibrate(
            AccelInput::<'_, [(Sample<T>, Option<Position>)], T>::Given(
                AccelCalibration::identity(),
            ),
            set.as_slice(),
            &options,
        ),
    ];
    for report in results.into_iter().flatten() {
        reached.push(line!());
        assert!(report.calibration.is_valid(), "{:?}", report.calibration);
        let q = report.quality;
        if report.verdict.accepted() {
            for v in [q.field, q.field_rms, q.dip, q.dip_spread, q.coverage] {
                assert!(v.is_finite(), "accepted with a non-finite figure: {q:?}");
            }
            assert!(q.heading_uncertainty.is_finite(), "{q:?}");
        }
    }
    reached
}

/// Points on a field sphere (raw-ish counts) with some values replaced by extremes: the fits
/// get past their input checks and meet the extremes inside.
fn near_sphere<T: Real>(angles: &[(f64, f64)], extremes: &[(usize, T)]) -> Vec<T> {
    let mut out = Vec::new();
    for (k, &(th, ph)) in angles.iter().enumerate() {
        let d = [th.cos() * ph.sin(), th.sin() * ph.sin(), ph.cos()];
        let g = Position::from_number((k % 6) as u8 + 1).map_or([0.0, 0.0, 1.0], |p| {
            let v: Vector3<f64> = p.gravity();
            [v.x, v.y, v.z]
        });
        for v in [
            g[0] * 1000.0,
            g[1] * 1000.0,
            g[2] * 1000.0,
            480.0 * d[0] + 100.0,
            470.0 * d[1] - 50.0,
            500.0 * d[2] + 20.0,
        ] {
            out.push(t(v));
        }
    }
    for &(index, value) in extremes {
        let n = out.len();
        if n > 0 {
            out[index % n] = value;
        }
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, .. ProptestConfig::default() })]

    #[test]
    fn attitude_functions_f64(x in prop::collection::vec(ext64(), 14)) {
        check_attitude_functions(&x);
    }

    #[test]
    fn attitude_functions_f32(x in prop::collection::vec(ext32(), 14)) {
        check_attitude_functions(&x);
    }

    #[test]
    fn compass_f64(
        x in prop::collection::vec(ext64(), 38),
        raw in any::<[i16; 6]>(),
        maps in (0usize..48, 0usize..48),
    ) {
        check_compass(&x, raw, (map(maps.0), map(maps.1)));
    }

    #[test]
    fn compass_f32(
        x in prop::collection::vec(ext32(), 38),
        raw in any::<[i16; 6]>(),
        maps in (0usize..48, 0usize..48),
    ) {
        check_compass(&x, raw, (map(maps.0), map(maps.1)));
    }

    #[test]
    fn axis_maps(index in 0usize..48, x in prop::collection::vec(ext64(), 3), y in prop::collection::vec(ext32(), 3), text in ".{0,12}") {
        check_axis_map(map(index), &x);
        check_axis_map(map(index), &y);
        // Arbitrary text never panics the parsers.
        let _ = AxisMap::parse(&text);
        let _ = AxisMap::parse_mirrored(&text);
        let _ = text.parse::<AxisMap>();
        let _ = Position::nearest(&v3(&x));
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, failure_persistence: None, .. ProptestConfig::default() })]

    #[test]
    fn fits_on_arbitrary_sets_f64(
        x in prop::collection::vec(ext64(), 12..120),
        labels in prop::collection::vec(0u8..8, 1..8),
    ) {
        check_fits(&x, &labels);
    }

    #[test]
    fn fits_on_arbitrary_sets_f32(
        x in prop::collection::vec(ext32(), 12..120),
        labels in prop::collection::vec(0u8..8, 1..8),
    ) {
        check_fits(&x, &labels);
    }

    #[test]
    fn fits_on_spheres_with_extremes_f64(
        angles in prop::collection::vec((0.0..std::f64::consts::TAU, 0.0..std::f64::consts::PI), 20..80),
        extremes in prop::collection::vec((any::<usize>(), ext64()), 0..4),
        labels in prop::collection::vec(0u8..8, 1..8),
    ) {
        check_fits(&near_sphere(&angles, &extremes), &labels);
    }

    #[test]
    fn fits_on_spheres_with_extremes_f32(
        angles in prop::collection::vec((0.0..std::f64::consts::TAU, 0.0..std::f64::consts::PI), 20..80),
        extremes in prop::collection::vec((any::<usize>(), ext32()), 0..4),
        labels in prop::collection::vec(0u8..8, 1..8),
    ) {
        check_fits(&near_sphere(&angles, &extremes), &labels);
    }
}

/// The success checks of `check_fits` are not dead: on a clean, physically consistent session
/// (the six positions in g, each turned about the vertical through a full circle, a field
/// dipping 60° with hard iron and axis scales) every fit succeeds and its check runs: 4
/// ellipsoid models × (robust + algebraic), auto, accelerometer fit and six-position fit, eq. 6,
/// plain ellipsoid, Procrustes, nearest rotation, polar, misalignment and 2 sessions = 19 of the
/// 20 (the symmetric square root takes the first nine numbers as a matrix, which is not
/// positive definite here; `ellipsoid.rs` tests it).
#[test]
fn check_fits_reaches_every_success_check() {
    fn session<T: Real>() -> (Vec<T>, Vec<u8>) {
        // Position 5 first: its gravity has x > 0, so the plain ellipsoid's field (x[0]) is
        // positive.
        let order = [5u8, 6, 1, 2, 3, 4];
        let dip = 60f64.to_radians();
        let (mut x, mut labels) = (Vec::new(), Vec::new());
        for k in 0..240 {
            let p = order[k % 6];
            let g: Vector3<f64> = Position::from_number(p).unwrap().gravity();
            let e1 = g.cross(&Vector3::new(0.3, 0.5, 0.8)).normalize();
            let e2 = g.cross(&e1);
            let theta = k as f64 * 0.1;
            let f = (e1 * theta.cos() + e2 * theta.sin()) * dip.cos() + g * dip.sin();
            for v in [
                g.x,
                g.y,
                g.z,
                480.0 * f.x + 100.0,
                470.0 * f.y - 50.0,
                500.0 * f.z + 20.0,
            ] {
                x.push(t(v));
            }
            labels.push(p);
        }
        (x, labels)
    }
    let (x64, labels) = session::<f64>();
    let (x32, _) = session::<f32>();
    let r64 = check_fits(&x64, &labels);
    let r32 = check_fits(&x32, &labels);
    println!("success checks reached (source lines): f64 {r64:?}, f32 {r32:?}");
    assert_eq!((r64.len(), r32.len()), (19, 19));
}

/// The 48 signed permutations, by index.
fn map(index: usize) -> AxisMap {
    const PERMUTATIONS: [[u8; 3]; 6] = [
        [0, 1, 2],
        [0, 2, 1],
        [1, 0, 2],
        [1, 2, 0],
        [2, 0, 1],
        [2, 1, 0],
    ];
    let p = PERMUTATIONS[index % 6];
    let s = index / 6;
    AxisMap::new([(p[0], s & 1 != 0), (p[1], s & 2 != 0), (p[2], s & 4 != 0)])
        .unwrap_or(AxisMap::IDENTITY)
}

/// Found by the `heading` fuzz target: a NaN declination gave `Ok` with a NaN heading.
#[test]
fn a_non_finite_declination_is_no_heading() {
    let a = Vector3::new(0.0f32, 0.0, 1.0);
    let m = Vector3::new(0.3f32, 0.0, 0.5);
    for d in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let compass = Compass::new(Calibration::identity()).with_declination(d);
        assert_eq!(
            compass.attitude_from_calibrated(&a, &m),
            Err(ecompass_core::Invalid::NonFinite)
        );
    }
    let compass = Compass::new(Calibration::<f64>::identity()).with_declination(f64::NAN);
    assert!(compass
        .attitude(&Vector3::z(), &Vector3::new(0.3, 0.0, 0.5))
        .is_err());
}

#[test]
fn wrap_two_pi_of_huge_finite_angles_is_in_range() {
    for x in [1e300, -1e300, f64::MAX, f64::MIN, 1e17, -7e22] {
        let w = wrap_two_pi(x);
        assert!(in_heading_range(w), "wrap_two_pi({x}) = {w}");
    }
    for x in [1e30f32, -1e30, f32::MAX, f32::MIN, 3e9, -7e12] {
        let w = wrap_two_pi(x);
        assert!(in_heading_range(w), "wrap_two_pi({x}) = {w}");
    }
}
