//! The heading on arbitrary floats, f32 and f64: the free functions never panic, and a
//! compass answer is either a reason or finite angles in their ranges.
#![no_main]

use ecompass_core::{
    heading_from_horizontal, heading_trig, heading_vector, roll_pitch, tilt_compensate,
    true_heading, wrap_two_pi, AccelCalibration, Calibration, Compass, MagCalibration, Real,
    Vector3,
};
use libfuzzer_sys::fuzz_target;

fn check<T: Real>(v: &[T], raw: [i16; 6]) {
    let at = |k: usize| v.get(k).copied().unwrap_or_else(T::zero);
    let a = Vector3::new(at(0), at(1), at(2));
    let m = Vector3::new(at(3), at(4), at(5));
    // Free functions: no panic; finite, moderate inputs give finite, wrapped results.
    let moderate = v
        .iter()
        .take(6)
        .all(|x| x.is_finite() && x.abs() < nalgebra::convert(1e6));
    let (roll, pitch) = roll_pitch(&a);
    let (xh, yh) = tilt_compensate(&m, roll, pitch);
    let h1 = heading_from_horizontal(xh, yh);
    let trig = heading_trig(&a, &m);
    let h2 = heading_vector(&a, &m);
    let h3 = true_heading(at(6), at(7));
    let w = wrap_two_pi(at(8));
    for h in [h1, trig.heading, h2, h3, w] {
        assert!(!(h < T::zero()) && !(h >= T::two_pi()), "{h:?}");
    }
    if moderate {
        assert!(roll.is_finite() && pitch.is_finite() && h1.is_finite() && h2.is_finite());
    }
    if at(8).is_finite() {
        assert!(w.is_finite());
    }
    // The compass: identity or a calibration from the floats.
    let cal = Calibration::new(
        AccelCalibration::new(
            [
                [at(9), at(10), at(11)],
                [at(12), at(13), at(14)],
                [at(15), at(16), at(17)],
            ],
            [at(18), at(19), at(20)],
        ),
        MagCalibration::new(
            [
                [at(21), at(22), at(23)],
                [at(24), at(25), at(26)],
                [at(27), at(28), at(29)],
            ],
            [at(30), at(31), at(32)],
        ),
    )
    .with_reference(at(33), at(34));
    for compass in [
        Compass::new(Calibration::identity()),
        Compass::new(Calibration::identity().with_reference(at(33), at(34))),
        Compass::new(cal).with_declination(at(35)),
    ] {
        let results = [
            compass.attitude_from_calibrated(&a, &m),
            compass.attitude(&a, &m),
            compass.attitude_from_counts([raw[0], raw[1], raw[2]], [raw[3], raw[4], raw[5]]),
        ];
        for att in results.into_iter().flatten() {
            assert!(
                att.roll.is_finite() && att.pitch.is_finite() && att.heading.is_finite(),
                "{att:?}"
            );
            assert!(
                att.heading >= T::zero() && att.heading < T::two_pi(),
                "{att:?}"
            );
            assert!(
                att.roll.abs() <= T::pi() && att.pitch.abs() <= T::frac_pi_2(),
                "{att:?}"
            );
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&flags, rest)) = data.split_first() else {
        return;
    };
    let mut raw = [0i16; 6];
    for (r, c) in raw.iter_mut().zip(rest.chunks_exact(2)) {
        *r = i16::from_le_bytes([c[0], c[1]]);
    }
    if flags & 1 == 0 {
        let v: Vec<f64> = rest
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
            .collect();
        check(&v, raw);
    } else {
        let v: Vec<f32> = rest
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap_or([0; 4])))
            .collect();
        check(&v, raw);
    }
});
